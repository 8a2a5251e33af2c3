//! What every binary of the project does the same way: log lines and one-line errors.

use std::io::IsTerminal;
use std::process::ExitCode;
use tracing_subscriber::EnvFilter;

/// Log lines with `tracing` on stderr; `RUST_LOG` overrides the level (default `info`).
/// Colours only on a terminal: a member's stderr is its log file in the run folder.
pub fn init_logging() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}

/// Prints `error: message` as one line on stderr and returns the failure exit code.
pub fn fail(message: impl std::fmt::Display) -> ExitCode {
    let text = message.to_string().replace('\n', " ");
    eprintln!("error: {text}");
    ExitCode::FAILURE
}

/// Runs a binary's main body: `Ok` exits 0, `Err` prints one line and exits 1.
pub fn run_main(body: impl FnOnce() -> Result<(), String>) -> ExitCode {
    match body() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}
