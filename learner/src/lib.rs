//! The DTSIL learner: PPO (Eq. 2) + β·SL (Eq. 3), weights published to the actors,
//! checkpoints, metrics and their plots.

pub mod allocator;
pub mod batch;
pub mod checkpoint;
pub mod count_bonus;
pub mod coverage;
pub mod gae;
pub mod learner;
pub mod metrics;
pub mod plot;
pub mod schedule;
pub mod sil;
pub mod supervise;
