//! `dtsil-learner`: PPO + supervised imitation for a DTSIL run; publishes weights to the
//! actors after every update.

use clap::Parser;
use experiment::cli::RunArgs;
use experiment::config::LearnerDevice;
use experiment::report as cli;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dtsil-learner",
    version,
    about = "The DTSIL learner: PPO (Eq. 2) + β·SL (Eq. 3) on the actors' rollouts"
)]
struct Cli {
    #[command(flatten)]
    run: RunArgs,
    /// Folder for metrics.jsonl and checkpoint.bin [default: runs/RUN].
    #[arg(long, value_name = "DIR")]
    run_dir: Option<PathBuf>,
    /// Continue from a checkpoint (model, optimiser, counters).
    #[arg(long, value_name = "CHECKPOINT")]
    resume: Option<PathBuf>,
    /// Open DEVICE (as `learner.device` would), print what it is and exit: 0 when it
    /// trains, 1 with the reason and the fix. dtsil-run asks this before a run starts.
    #[arg(long, value_name = "DEVICE", value_enum)]
    check_device: Option<LearnerDevice>,
}

fn main() -> ExitCode {
    learner::allocator::keep_freed_memory();
    cli::init_logging();
    let cli = Cli::parse();
    cli::run_main(|| {
        if let Some(device) = cli.check_device {
            let opened = learner::learner::open_device(device).map_err(|e| e.to_string())?;
            println!("{}", opened.name);
            return Ok(());
        }
        let config = cli.run.config.load().map_err(|e| e.to_string())?;
        let run_dir = cli
            .run_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(cli.run.run.as_str()));
        learner::learner::run_learner(&cli.run.run, config, &run_dir, cli.resume.as_deref())
            .map_err(|e| e.to_string())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
