//! The DTSIL learner: PPO (Eq. 2) + β·SL (Eq. 3), weights published to the actors,
//! checkpoints, metrics.

pub mod allocator;
pub mod batch;
pub mod checkpoint;
pub mod count_bonus;
pub mod gae;
pub mod learner;
pub mod schedule;
pub mod sil;
