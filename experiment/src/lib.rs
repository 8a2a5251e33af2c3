//! What every process of one experiment shares and no message carries: the experiment's
//! TOML config ([`config`]), the command-line options that choose it ([`cli`]), the seeds of
//! its random streams ([`seed`]), and how a binary logs and reports a failure ([`report`]).

pub mod cli;
pub mod config;
pub mod report;
pub mod seed;

pub use config::ExperimentConfig;
