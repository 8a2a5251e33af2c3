//! The actor process of a training run ([`run`]): K environments of the [`envs`] crate
//! stepped in lockstep by one batched policy, episodes to the buffer service, rollouts to the
//! learner, weights from it.

pub mod demos;
pub mod run;
