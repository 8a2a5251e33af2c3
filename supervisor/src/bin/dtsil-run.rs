//! `dtsil-run`: one DTSIL run on this host — buffer service, learner and N actors as
//! processes, a progress line, a clean stop, `summary.json` and `curves.png` in the run
//! folder. `deploy/local.sh` builds the binaries and calls it.

use clap::{CommandFactory, FromArgMatches, Parser};
use experiment::cli::ConfigArgs;
use experiment::config::ExperimentConfig;
use experiment::report as cli;
use protocol::RunId;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use supervisor::{Cluster, Plan, SupervisorError, supervise};

/// The main job's config, `--config`'s default.
const DEFAULT_CONFIG: &str = "configs/key_door_treasure.toml";

#[derive(Parser)]
#[command(
    name = "dtsil-run",
    version,
    about = "Run DTSIL on one host: buffer service, learner and N actors (default: Key-Door-Treasure)"
)]
struct Cli {
    /// `--config` (here with a default: Key-Door-Treasure) and `--set`.
    #[command(flatten)]
    config: ConfigArgs,
    /// Actor processes [default: the config's actors.count].
    #[arg(long, conflicts_with = "actors_per_core")]
    actors: Option<usize>,
    /// Actor processes per core of this machine, e.g. 0.5 or 2 (rounded, at least one).
    #[arg(long, value_name = "K", value_parser = positive_fraction)]
    actors_per_core: Option<f64>,
    /// The run seed [default: the config's run.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Env-step budget [default: the config's run.steps].
    #[arg(long)]
    steps: Option<u64>,
    /// Actors wait for the weights of update k before round k + 1 (reproducible).
    #[arg(long)]
    sync: bool,
    /// The method: dtsil, dtsil-exp, ppo, ppo-exp or ppo-sil [default: the config's run.algo].
    #[arg(long)]
    algo: Option<experiment::config::Algo>,
    /// The run folder [default: runs/<config>-s<seed>-<time>].
    #[arg(long, value_name = "DIR")]
    run_dir: Option<PathBuf>,
    /// Run id (iceoryx2 prefix) [default: made from the run folder's name].
    #[arg(long)]
    run: Option<RunId>,
    /// Demonstrations to start from: a JSON array of {"actions": [...], "seed"?, "noops"?,
    /// "start"?}, each replayed in the env and put in the buffer before training starts.
    #[arg(long, value_name = "FILE")]
    demos: Option<PathBuf>,
    /// Be the hub of a run across hosts: run the buffer service and the learner, and take
    /// actor hosts' traffic at --listen.
    #[arg(long, requires = "listen", conflicts_with = "join")]
    hub: bool,
    /// The hub's zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (loopback only unless
    /// the config sets cluster.user and cluster.password_file).
    #[arg(long, value_name = "ENDPOINT", requires = "hub")]
    listen: Option<String>,
    /// Be an actor host of the hub at ENDPOINT (e.g. tcp/hub.example:7447): run actors only.
    #[arg(
        long,
        value_name = "ENDPOINT",
        requires = "hub_run",
        conflicts_with = "demos"
    )]
    join: Option<String>,
    /// With --join: the hub's run id (its `dtsil-run` prints it at the start).
    #[arg(long, value_name = "RUN", requires = "join")]
    hub_run: Option<RunId>,
    /// Actors on this host, of the run's actors.count [default: all of them, or with
    /// --join all from --first-actor on].
    #[arg(long, value_name = "N")]
    host_actors: Option<usize>,
    /// The id of this host's first actor: each host of a run takes its own ids.
    #[arg(long, value_name = "K", default_value_t = 0)]
    first_actor: usize,
    /// This host's name on the progress line and in `dtsil-probe stats` [default: the
    /// machine's host name].
    #[arg(long, value_name = "NAME", value_parser = host_name)]
    host_name: Option<String>,
}

/// A host name as the per-host figures show it: 1 to 64 bytes of visible characters.
fn host_name(s: &str) -> Result<String, String> {
    let visible = |c: char| !c.is_whitespace() && !c.is_control();
    if s.is_empty() || s.len() > protocol::MAX_HOST_NAME || !s.chars().all(visible) {
        return Err(format!(
            "host name {s:?} is not valid: use 1 to {} characters without spaces",
            protocol::MAX_HOST_NAME
        ));
    }
    Ok(s.to_owned())
}

fn main() -> ExitCode {
    cli::init_logging();
    // The shared `--config` takes the main job's config as its default here.
    let command = Cli::command().mut_arg("config", |a| {
        a.default_value(DEFAULT_CONFIG)
            .help("Experiment config (TOML)")
    });
    let cli = Cli::from_arg_matches(&command.get_matches()).unwrap_or_else(|e| e.exit());
    cli::run_main(|| {
        let run_dir = run(&cli).map_err(|e| e.to_string())?;
        println!("{}", run_dir.display());
        Ok(())
    })
}

/// Runs the run the command line asks for; returns its folder.
fn run(cli: &Cli) -> Result<PathBuf, SupervisorError> {
    let mut overrides = cli.config.overrides.clone();
    if let Some(seed) = cli.seed {
        overrides.push(format!("run.seed={seed}"));
    }
    if let Some(steps) = cli.steps {
        overrides.push(format!("run.steps={steps}"));
    }
    if cli.sync {
        overrides.push("run.sync=true".into());
    }
    if let Some(algo) = cli.algo {
        overrides.push(format!("run.algo=\"{algo}\""));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let per_core = |k: f64| ((k * cores as f64).round() as usize).max(1);
    if let Some(n) = cli.actors.or(cli.actors_per_core.map(per_core)) {
        overrides.push(format!("actors.count={n}"));
    }
    let config_file = cli
        .config
        .config
        .as_deref()
        .unwrap_or(Path::new(DEFAULT_CONFIG));
    let config = ExperimentConfig::load_with(Some(config_file), &overrides)?;
    let stem = config_file
        .file_stem()
        .map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let run_dir = cli.run_dir.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("{stem}-s{}-{stamp}", config.run.seed))
    });
    let run = match &cli.run {
        Some(r) => r.clone(),
        None => run_id_for(&run_dir).map_err(SupervisorError::RunId)?,
    };
    let exe = std::env::current_exe().map_err(SupervisorError::BinDir)?;
    let bin_dir = exe
        .parent()
        .map_or_else(|| PathBuf::from("."), PathBuf::from);
    let cluster = match (&cli.listen, &cli.join, &cli.hub_run) {
        (Some(listen), _, _) => Some(Cluster::Hub {
            listen: listen.clone(),
        }),
        (_, Some(connect), Some(hub_run)) => Some(Cluster::Join {
            connect: connect.clone(),
            hub_run: hub_run.clone(),
        }),
        _ => None,
    };
    let total = config.actors.count;
    let first = cli.first_actor;
    let count = cli.host_actors.unwrap_or(total.saturating_sub(first));
    if first + count > total || (count == 0 && cluster.is_none()) {
        return Err(SupervisorError::HostActors {
            first,
            count,
            total,
        });
    }
    let plan = Plan {
        run,
        run_dir: run_dir.clone(),
        config,
        bin_dir,
        demos: cli.demos.clone(),
        cluster,
        actors: first..first + count,
        host_name: cli
            .host_name
            .clone()
            .unwrap_or_else(protocol::run::this_host),
    };
    let summary = supervise(&plan)?;
    eprintln!("{}", summary.to_json());
    Ok(run_dir)
}

/// A valid run id from the run folder's name (its last 48 usable characters).
fn run_id_for(run_dir: &std::path::Path) -> Result<RunId, String> {
    let name: String = run_dir
        .file_name()
        .map_or("run".into(), |n| n.to_string_lossy().into_owned())
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let start = name.len().saturating_sub(protocol::run::MAX_RUN_ID_LEN);
    name[start..].parse()
}

/// A number above zero, for `--actors-per-core`.
fn positive_fraction(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(k) if k > 0.0 && k.is_finite() => Ok(k),
        _ => Err(format!(
            "{text:?} is not a number above 0 (e.g. 0.5, 1 or 2)"
        )),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
