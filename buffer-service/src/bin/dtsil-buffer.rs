//! `dtsil-buffer`: the trajectory buffer as a service (`serve`), offline (`ingest`), a
//! loader that streams recorded episodes into a running service (`send`), and readers of a
//! run's episode log (`dump`, `follow`).

use buffer_service::buffer::TrajectoryBuffer;
use buffer_service::core::BufferCore;
use buffer_service::{departures, jsonl, report, sampling, service};
use clap::{Parser, Subcommand};
use experiment::cli::{ConfigArgs, RunArgs};
use experiment::config::ExperimentConfig;
use experiment::report as cli;
use ipc::{Endpoint, IpcError};
use protocol::{Embedding, RunId};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::collections::BTreeMap;
use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "dtsil-buffer",
    version,
    about = "The DTSIL trajectory buffer: embedding → best trajectory, visit counts, demonstrations"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the buffer service of a run until Ctrl-C / SIGTERM.
    Serve {
        #[command(flatten)]
        run: RunArgs,
        /// Where the episode log and snapshots live [default: runs/RUN/buffer].
        #[arg(long)]
        data_dir: Option<PathBuf>,
    },
    /// Load episodes from a JSON-lines file and print the buffer's statistics.
    Ingest {
        /// One episode per line: {"embeddings": [[..],..], "actions": [..], "rewards": [..]}.
        file: PathBuf,
        #[command(flatten)]
        config: ConfigArgs,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Also print every entry.
        #[arg(long)]
        entries: bool,
        /// Also draw N exploration samples (Alg. 3) and print the count per embedding.
        #[arg(long, value_name = "N")]
        sample: Option<u64>,
        /// Seed of the samples.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Send the episodes of a JSON-lines file to a running buffer service. The buffer keeps
    /// one copy of each (actor, env, episode): lines with a header (a `dump`) keep theirs;
    /// lines without one become episodes 0, 1, 2, … of env 0 of actor `--actor`.
    Send {
        file: PathBuf,
        #[arg(long)]
        run: RunId,
        /// The actor number of lines without a header [default: 1,000,000 + this process's
        /// id, so two senders never collide; give one to make a second send of the same file
        /// a no-op].
        #[arg(long)]
        actor: Option<u32>,
        /// Give up on an episode nobody takes within this many seconds.
        #[arg(long, default_value_t = 30.0)]
        timeout_s: f64,
    },
    /// Print the logged episodes of a data directory as JSON lines (the `ingest` format with
    /// each episode's header), in the order the buffer took them.
    Dump {
        /// The buffer's data directory (e.g. runs/RUN/buffer).
        data_dir: PathBuf,
        /// Print at most this many episodes.
        #[arg(long)]
        limit: Option<usize>,
    },
    /// Where the last imitation episodes of a run left their demonstration: each followed
    /// by Eq. 1 along the demonstration it was given, its start's best trajectory or the
    /// best to its target (the log replayed through Alg. 2), grouped by the last
    /// demonstration index it reached, with what the demonstration and the agent did there.
    Follow(departures::FollowArgs),
    /// Remove what a stopped run left in shared memory (after a crash, or at the end).
    Cleanup {
        #[arg(long)]
        run: RunId,
    },
}

fn main() -> ExitCode {
    cli::init_logging();
    let cli = Cli::parse();
    cli::run_main(|| run_command(cli.command).map_err(|e| e.to_string()))
}

fn run_command(command: Command) -> Result<(), Box<dyn Error>> {
    match command {
        Command::Serve { run, data_dir } => {
            let config = run.config.load()?;
            let run = run.run;
            let data_dir = data_dir.unwrap_or_else(|| {
                Path::new("runs")
                    .join(run.as_str())
                    .join(protocol::run_folder::BUFFER_DIR)
            });
            let env =
                envs::make_domain_from(&config.env.name, envs::EnvFiles::from(config.env.files()))?;
            Ok(service::serve(&run, config.buffer, env, &data_dir)?)
        }
        Command::Ingest {
            file,
            config,
            json,
            entries,
            sample,
            seed,
        } => ingest(&file, config.load()?, json, entries, sample, seed),
        Command::Send {
            actor,
            file,
            run,
            timeout_s,
        } => send(&file, &run, actor, Duration::from_secs_f64(timeout_s)),
        Command::Dump { data_dir, limit } => {
            let episodes =
                buffer_service::persist::read_log(&data_dir, limit.unwrap_or(usize::MAX))?;
            let mut out = std::io::stdout().lock();
            for episode in &episodes {
                use std::io::Write;
                if writeln!(out, "{}", jsonl::to_line(episode)).is_err() {
                    break;
                }
            }
            Ok(())
        }
        Command::Follow(args) => {
            let config = args.config.load()?;
            let (followed, counts) = departures::last_departures(
                &args.data_dir,
                departures::Replay::of(&config),
                args.window(),
            )?;
            let summary = departures::summarize(&followed);
            if args.json {
                println!(
                    "{}",
                    json!({"log": counts, "summary": summary, "episodes": followed})
                );
            } else {
                print!("{}", departures::text(&summary, &counts, args.rows));
            }
            Ok(())
        }
        Command::Cleanup { run } => {
            let removed = ipc::clean_up_run(&run)?;
            println!("run '{run}': removed the resources of {removed} dead process(es)");
            Ok(())
        }
    }
}

fn ingest(
    file: &Path,
    config: ExperimentConfig,
    json: bool,
    with_entries: bool,
    sample: Option<u64>,
    seed: u64,
) -> Result<(), Box<dyn Error>> {
    let env = envs::make_domain_from(&config.env.name, envs::EnvFiles::from(config.env.files()))?;
    let mut core = BufferCore::new(TrajectoryBuffer::new(), config.buffer);
    core.know_env(env);
    for episode in jsonl::read_file(file)? {
        core.buffer.update(&episode);
    }
    let stats = core.stats();
    let mut entries: Vec<_> = core.buffer.entries().iter().map(|e| e.info()).collect();
    entries.sort_by_key(|e| e.embedding);
    let samples = sample.map(|n| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut counts: BTreeMap<Embedding, u64> = BTreeMap::new();
        for _ in 0..n {
            if let Some(i) = sampling::sample_exploration(&core.buffer, &mut rng) {
                *counts
                    .entry(core.buffer.entries()[i].embedding)
                    .or_default() += 1;
            }
        }
        counts
    });
    if json {
        let mut out = json!({ "stats": stats });
        if with_entries {
            out["entries"] = json!(entries);
        }
        if let Some(counts) = &samples {
            out["samples"] = counts
                .iter()
                .map(|(e, c)| json!({"embedding": e, "count": c}))
                .collect();
        }
        println!("{out}");
    } else {
        print!("{}", report::stats_text(&stats));
        if with_entries {
            print!(
                "\n{}",
                report::entries_text(&entries, &stats.embedding_fields)
            );
        }
        if let Some(counts) = &samples {
            println!("\n{:<28} {:>10}", "embedding", "samples");
            for (e, c) in counts {
                println!("{:<28} {c:>10}", e.to_string());
            }
        }
    }
    Ok(())
}

/// Where `send` stopped, around the IPC error (which names the service and what to start).
#[derive(Debug, thiserror::Error)]
enum SendError {
    #[error("episode {number} of {total}: {source}")]
    Episode {
        number: usize,
        total: usize,
        source: IpcError,
    },
    #[error("waiting for the buffer to take the episodes: {0}")]
    Flush(IpcError),
}

fn send(
    file: &Path,
    run: &RunId,
    actor: Option<u32>,
    timeout: Duration,
) -> Result<(), Box<dyn Error>> {
    let actor = actor.unwrap_or(1_000_000 + std::process::id());
    let episodes = jsonl::read_file_numbered(file, actor)?;
    let endpoint = Endpoint::join(run, "buffer-send")?;
    let mut sender = endpoint.episode_sender()?;
    for (i, episode) in episodes.iter().enumerate() {
        sender
            .send(episode, timeout)
            .map_err(|source| SendError::Episode {
                number: i + 1,
                total: episodes.len(),
                source,
            })?;
    }
    sender.flush(timeout).map_err(SendError::Flush)?;
    tracing::info!("sent {} episodes to run '{run}'", episodes.len());
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
