//! The DTSIL learner: PPO (Eq. 2) + β·SL (Eq. 3), weights published to the actors,
//! checkpoints, metrics.
//!
//! - [`update`]: one update as a plain function of segments, SL batches and the trainer;
//! - [`learner`]: the process around it (rollouts in, SL batches and statistics from the
//!   buffer service, weights out, checkpoints, metrics);
//! - [`batch`], [`gae`]: segments and buffer windows as the trainer's sequences and targets;
//! - [`count_bonus`], [`sil`], [`schedule`]: the EXP variants' bonus, PPO+SIL's replay, β;
//! - [`tensorboard`]: the metrics lines as TensorBoard's event file;
//! - [`explain`]: a checkpoint's policy where imitation episodes leave their demonstration;
//! - [`checkpoint`], [`error`], [`allocator`].

pub mod allocator;
pub mod batch;
pub mod buffer_requests;
pub mod checkpoint;
pub mod count_bonus;
pub mod error;
pub mod explain;
pub mod gae;
pub mod learner;
pub mod schedule;
pub mod sil;
pub mod tensorboard;
pub mod update;
