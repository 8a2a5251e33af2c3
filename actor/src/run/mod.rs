//! The actor process: demonstrations followed (Eq. 1, §4.1), episodes and rollouts sent.

pub mod follower;
mod link;
pub mod outbox;
mod slot;
pub mod worker;

pub use worker::run_actor;
