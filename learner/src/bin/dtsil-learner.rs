//! `dtsil-learner`: PPO + supervised imitation for a DTSIL run; publishes weights to the
//! actors after every update.

use clap::Parser;
use experiment::config::ExperimentConfig;
use experiment::report as cli;
use protocol::RunId;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dtsil-learner",
    version,
    about = "The DTSIL learner: PPO (Eq. 2) + β·SL (Eq. 3) on the actors' rollouts"
)]
struct Cli {
    /// Run id (the iceoryx2 prefix of the run's services).
    #[arg(long)]
    run: RunId,
    /// Experiment config (TOML).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override a config value, e.g. --set ppo.lr=1e-4 (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    overrides: Vec<String>,
    /// Folder for metrics.jsonl and checkpoint.bin [default: runs/RUN].
    #[arg(long, value_name = "DIR")]
    run_dir: Option<PathBuf>,
    /// Continue from a checkpoint (model, optimiser, counters).
    #[arg(long, value_name = "CHECKPOINT")]
    resume: Option<PathBuf>,
}

fn main() -> ExitCode {
    learner::allocator::keep_freed_memory();
    cli::init_logging();
    let cli = Cli::parse();
    cli::run_main(|| {
        let config = ExperimentConfig::load_with(cli.config.as_deref(), &cli.overrides)
            .map_err(|e| e.to_string())?;
        let run_dir = cli
            .run_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(cli.run.as_str()));
        learner::learner::run_learner(&cli.run, config, &run_dir, cli.resume.as_deref())
            .map_err(|e| e.to_string())
    })
}
