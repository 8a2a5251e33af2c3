//! What every process of one experiment shares and no message carries: the experiment's
//! TOML config ([`config`]), the command-line options that choose it ([`cli`]), the seeds of
//! its random streams ([`seed`]), how a binary logs and reports a failure ([`report`]), and
//! how an episode follows its demonstration ([`follow`]: Eq. 1, §4.1).

pub mod cli;
pub mod config;
pub mod follow;
pub mod report;
pub mod seed;

pub use config::ExperimentConfig;
