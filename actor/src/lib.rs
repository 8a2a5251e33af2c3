//! The environments of the DTSIL paper ("Efficient Exploration with Self-Imitation Learning
//! via Trajectory-Conditioned Policy") and the actor process that steps them.
//!
//! - [`env`]: the [`env::Env`] interface and the grid domains of §4.2 (Key-Door-Treasure) and
//!   §4.3 (Toy Montezuma's Revenge), made by [`env::make_env`].
//! - [`render`]: pictures of states, trajectories and buffers, as PNG and text.
//! - [`replay`]: running a list of actions from a seeded reset.
//! - [`run`]: the actor process of a training run.

pub mod env;
pub mod render;
pub mod replay;
pub mod run;
