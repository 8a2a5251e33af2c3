//! `dtsil-explain`: a checkpoint's policy where a run's imitation episodes leave their
//! demonstration (learner::explain).

use buffer_service::departures::{self, FollowArgs};
use clap::Parser;
use experiment::follow::FollowRules;
use experiment::report as cli;
use policy::Trainer;
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dtsil-explain",
    version,
    about = "A checkpoint's action probabilities where a run's last imitation episodes left their demonstration: acting, along the demonstration from the same chunk start, and in SL's window"
)]
struct Cli {
    /// The log, the config and which episodes (`--json`: the summary and every departure).
    #[command(flatten)]
    follow: FollowArgs,
    /// The learner checkpoint whose policy is read (e.g. runs/RUN/checkpoint.bin).
    #[arg(long, value_name = "FILE")]
    checkpoint: PathBuf,
}

fn main() -> ExitCode {
    cli::init_logging();
    let cli = Cli::parse();
    cli::run_main(|| run(&cli))
}

fn run(cli: &Cli) -> Result<(), String> {
    let args = &cli.follow;
    let config = args.config.load().map_err(|e| e.to_string())?;
    let state = learner::checkpoint::load(&cli.checkpoint).map_err(|e| {
        e.with_fix(": give --checkpoint the checkpoint.bin of a run folder")
            .to_string()
    })?;
    let trainer = Trainer::from_checkpoint(&state.trainer).map_err(|e| {
        format!(
            "checkpoint {}: {e}: give the checkpoint.bin of a run folder",
            cli.checkpoint.display()
        )
    })?;
    learner::explain::check_policy(trainer.config())?;
    let env = envs::make_domain_from(&config.env.name, envs::EnvFiles::from(config.env.files()))
        .map_err(|e| e.to_string())?;
    let rules = FollowRules::of(&config.dtsil);
    let (followed, _) = departures::last_followed(
        &args.data_dir,
        departures::Replay::of(&config),
        args.window(),
    )
    .map_err(|e| e.to_string())?;
    let explained = learner::explain::explain(&trainer, env.as_ref(), rules, &followed);
    let summary = learner::explain::summarize(&explained);
    // The demonstration of the newest episode: the best trajectory imitation follows.
    let agreement = followed.last().map(|f| {
        learner::explain::demo_agreement(&trainer, env.as_ref(), rules, &f.demo, &f.demo_actions)
    });
    if args.json {
        println!(
            "{}",
            json!({"updates": state.updates, "demo": agreement, "summary": summary, "departures": explained})
        );
    } else {
        println!(
            "checkpoint of update {}; {} imitation episodes followed, {} left their demonstration",
            state.updates,
            followed.len(),
            explained.len()
        );
        print!(
            "{}",
            learner::explain::text(&summary, agreement.as_ref(), args.rows)
        );
    }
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
