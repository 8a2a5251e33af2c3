//! The options every binary of a run takes alike: which run, which experiment config, which
//! overrides. Each binary flattens these groups into its own command line, so the names, the
//! help and the loading are the same everywhere.

use crate::config::{ConfigError, ExperimentConfig};
use protocol::RunId;
use std::path::PathBuf;

/// `--config FILE` and `--set SECTION.KEY=VALUE`.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// Experiment config (TOML) [default: the built-in defaults].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override a config value, e.g. --set ppo.lr=1e-4 (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    pub overrides: Vec<String>,
}

impl ConfigArgs {
    /// The config file with the overrides applied, checked.
    pub fn load(&self) -> Result<ExperimentConfig, ConfigError> {
        ExperimentConfig::load_with(self.config.as_deref(), &self.overrides)
    }
}

/// `--run RUN` with the config options: what a process of a running run is started with.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Run id (the iceoryx2 prefix of the run's services).
    #[arg(long)]
    pub run: RunId,
    #[command(flatten)]
    pub config: ConfigArgs,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: RunArgs,
    }

    #[test]
    fn the_run_the_file_and_the_overrides_are_read_in_order() {
        let cli = Cli::try_parse_from([
            "x",
            "--run",
            "r1",
            "--set",
            "run.seed=3",
            "--set",
            "run.seed=4",
        ])
        .unwrap();
        assert_eq!(cli.args.run.as_str(), "r1");
        assert_eq!(cli.args.config.config, None);
        assert_eq!(
            cli.args.config.load().unwrap().run.seed,
            4,
            "the last one wins"
        );
        assert!(Cli::try_parse_from(["x", "--run", "no spaces"]).is_err());
        assert!(Cli::try_parse_from(["x"]).is_err(), "--run is required");
    }
}
