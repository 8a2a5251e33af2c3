//! The actor process: demonstrations followed (Eq. 1, §4.1, by `experiment::follow`),
//! episodes and rollouts sent.
//!
//! - [`worker`]: the process, as setup, step and round;
//! - [`slot`]: one env and everything that follows it through an episode;
//! - [`inputs`]: the envs' inputs for one batched forward pass, actions drawn from it;
//! - [`weights`]: waiting for the learner's weights, async mode's staleness bound;
//! - `link`, [`outbox`]: the buffer service, and finished episodes kept until it has them.

pub mod error;
pub mod inputs;
mod link;
pub mod outbox;
mod slot;
pub mod weights;
pub mod worker;

pub use error::ActorError;
pub use worker::run_actor;
