//! `dtsil-probe`: looks into a running buffer service. It only asks; it never changes it.

use buffer_service::report;
use clap::{Parser, Subcommand};
use experiment::report as cli;
use ipc::{BufferClient, Endpoint, IpcError};
use protocol::{BufferRequest, BufferResponse, Embedding, RunId};
use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "dtsil-probe",
    version,
    about = "Inspect a running DTSIL buffer service: statistics, best entries, one entry"
)]
struct Cli {
    /// Run id of the service to inspect.
    #[arg(long, global = true, default_value = "default")]
    run: RunId,
    /// Print JSON (one object; `watch` prints one line per refresh).
    #[arg(long, global = true)]
    json: bool,
    /// How long to wait for the service's answer, in milliseconds.
    #[arg(long, global = true, default_value_t = 2000)]
    timeout_ms: u64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The buffer's statistics.
    Stats,
    /// The N best entries by (return desc, length asc).
    Top { n: u32 },
    /// One entry and its trajectory, by embedding, e.g. `entry 3,5,1`.
    Entry {
        #[arg(value_parser = parse_embedding, allow_hyphen_values = true)]
        embedding: Embedding,
    },
    /// Statistics refreshed every --interval seconds (Ctrl-C to stop).
    Watch {
        #[arg(long, default_value_t = 1.0)]
        interval: f64,
        /// Stop after this many refreshes.
        #[arg(long)]
        count: Option<u64>,
    },
}

fn parse_embedding(text: &str) -> Result<Embedding, String> {
    let values = text
        .split(',')
        .map(|v| v.trim().parse::<i32>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| {
            format!("{text:?} is not an embedding: give integers separated by commas, e.g. 3,5,1")
        })?;
    Embedding::new(&values).map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    cli::init_logging();
    let cli = Cli::parse();
    cli::run_main(|| probe(&cli).map_err(|e| e.to_string()))
}

/// Why the probe could not show what it was asked for.
#[derive(Debug, thiserror::Error)]
enum ProbeError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("the buffer service refused: {0}")]
    Refused(String),
    #[error(
        "the buffer service answered a {request} request with another kind of answer: use the dtsil-probe of the build that runs the service"
    )]
    WrongAnswer { request: &'static str },
    #[error("no entry with embedding {embedding} in run '{run}': see `dtsil-probe top 20`")]
    NoEntry { embedding: Embedding, run: String },
}

fn ask(
    client: &mut BufferClient,
    request: BufferRequest,
    timeout: Duration,
) -> Result<BufferResponse, ProbeError> {
    match client.request(&request, timeout)? {
        BufferResponse::Error(e) => Err(ProbeError::Refused(e)),
        response => Ok(response),
    }
}

fn to_json<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string(value).expect("plain data serialises")
}

fn probe(cli: &Cli) -> Result<(), ProbeError> {
    let timeout = Duration::from_millis(cli.timeout_ms);
    let endpoint = Endpoint::join_existing(&cli.run, "probe")?;
    let mut client = endpoint.buffer_client(true)?;
    let wrong = |request| ProbeError::WrongAnswer { request };
    match &cli.command {
        Command::Stats => {
            let BufferResponse::Stats(s) = ask(&mut client, BufferRequest::Stats, timeout)? else {
                return Err(wrong("stats"));
            };
            println!(
                "{}",
                if cli.json {
                    to_json(&s)
                } else {
                    report::stats_text(&s)
                }
            );
        }
        Command::Top { n } => {
            let BufferResponse::Top(entries) =
                ask(&mut client, BufferRequest::Top { n: *n }, timeout)?
            else {
                return Err(wrong("top"));
            };
            if cli.json {
                println!("{}", to_json(&entries));
            } else {
                // The statistics name the embedding's integers, for the table's header.
                let BufferResponse::Stats(s) = ask(&mut client, BufferRequest::Stats, timeout)?
                else {
                    return Err(wrong("stats"));
                };
                print!("{}", report::entries_text(&entries, &s.embedding_fields));
            }
        }
        Command::Entry { embedding } => {
            let request = BufferRequest::Entry {
                embedding: *embedding,
            };
            let BufferResponse::Entry(entry) = ask(&mut client, request, timeout)? else {
                return Err(wrong("entry"));
            };
            let entry = entry.ok_or_else(|| ProbeError::NoEntry {
                embedding: *embedding,
                run: cli.run.to_string(),
            })?;
            if cli.json {
                println!("{}", to_json(&entry));
            } else {
                print!("{}", report::entry_text(&entry));
            }
        }
        Command::Watch { interval, count } => {
            let mut shown = 0u64;
            loop {
                let BufferResponse::Stats(s) = ask(&mut client, BufferRequest::Stats, timeout)?
                else {
                    return Err(wrong("stats"));
                };
                if cli.json {
                    println!("{}", to_json(&s));
                } else {
                    // Clear the screen and redraw, like `watch`.
                    print!("\x1b[2J\x1b[H{}", report::stats_text(&s));
                }
                let _ = std::io::stdout().flush();
                shown += 1;
                if count.is_some_and(|c| shown >= c)
                    || !endpoint.sleep_while_running(Duration::from_secs_f64(interval.max(0.05)))
                {
                    break;
                }
            }
        }
    }
    Ok(())
}
