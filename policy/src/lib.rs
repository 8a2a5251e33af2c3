//! DTSIL's trajectory-conditioned policy π(a_t | e_≤t, g) (Guo et al., Appendix E) and its
//! training step (PPO, Eq. 2, plus supervised imitation, Eq. 3).
//!
//! Callers see plain slices only; burn stays inside. The actors use [`Inference`] (no
//! autodiff, batched over K envs); the learner uses [`Trainer`] and publishes
//! [`Trainer::weights`], which [`Inference::load_weights`] reads.
//!
//! Network: each embedding's features → dense 64 (ReLU) → a GRU of 128 over the demo chunk
//! (h^g_0..h^g_m) and a separate GRU of 128 over the agent's own embeddings (h_t); Bahdanau
//! attention of h_t over the h^g_i gives c_t; `[c_t, h_t]` → logits (or a Gaussian's means)
//! and value. A pixel policy (Atari) adds the Nature-DQN torso's 512 features of the
//! stacked frames o_t to the head's input.
//!
//! The backend is burn's flex CPU backend; feature `ndarray` selects ndarray instead. The
//! learner may train on a GPU instead ([`ComputeDevice`], features `wgpu` and `cuda`).

#![warn(missing_docs)]

#[cfg(test)]
mod act;
mod adam;
mod attention;
mod backend;
mod batch;
mod categorical;
mod composed;
mod config;
#[cfg(all(test, feature = "wgpu"))]
mod device_tests;
// The device tests include the benches' batch helpers, which name the crate `policy`.
#[cfg(all(test, feature = "wgpu"))]
extern crate self as policy;
mod distribution;
mod error;
mod gaussian;
mod gru;
// burn marks ndarray deprecated; it stays selectable for comparison, and the backend extension
// names it in code generated where an item-level `allow` does not reach.
#[cfg_attr(feature = "ndarray", allow(deprecated))]
mod attention_kernel;
#[cfg_attr(feature = "ndarray", allow(deprecated))]
mod gru_kernel;
#[cfg_attr(feature = "ndarray", allow(deprecated))]
mod host;
mod inference;
mod loss;
mod network;
mod torso;
mod train;
mod weights;

pub use backend::{ComputeDevice, DeviceError, OpenedDevice};
pub use batch::{
    Objectives, PpoHyper, PpoTargets, SequenceBatch, SilHyper, SilTargets, TrainStats,
};
pub use categorical::log_prob;
pub use config::{Head, Observation, PolicyConfig};
pub use error::PolicyError;
pub use gaussian::gaussian_log_prob;
pub use inference::{Inference, StepOutput};
pub use train::Trainer;
/// Under a Gaussian head an SL step counts as predicted (`TrainStats::sl_accuracy`) when the
/// mean, clipped to the action box as the env clips, is this close to the demo's action in
/// every component: a twentieth of the box's width.
pub const SL_MATCH_TOLERANCE: f32 = 0.1;

pub use weights::{CHECKPOINT_MAGIC, WEIGHTS_FORMAT_VERSION, WEIGHTS_MAGIC, decode_weights};
