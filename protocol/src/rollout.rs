//! What actors send the learner (rollout segments for PPO, Eq. 2) and what the learner sends
//! back (policy weights).

use serde::{Deserialize, Serialize};

/// One env's on-policy steps of one round, as the learner needs them to recompute the
/// behaviour policy's sequence exactly: the agent GRU state at the start, where it was
/// reset, and the demonstration chunk in force at every step. Steps taken with random
/// actions after a completed demonstration are not in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RolloutSegment {
    pub env: u32,
    /// The agent GRU state before the first step.
    pub h0: Vec<f32>,
    /// Demonstration chunks ((m + 1) × F features each, zero rows where padded).
    pub chunks: Vec<Vec<f32>>,
    /// Per step: the features of e_t (F floats each, concatenated).
    pub features: Vec<f32>,
    /// Per step, for a pixel env: o_t, each frame carried once (empty otherwise).
    pub frames: crate::FrameSequence,
    /// Per step: e_t itself, for the count bonus 1/sqrt(N(e_t)) of the EXP variants.
    pub embeddings: Vec<crate::Embedding>,
    /// Per step: index into `chunks`.
    pub chunk: Vec<u16>,
    /// Per step: the GRU state was zeroed before this step.
    pub reset: Vec<bool>,
    /// Per step: the action as the policy sampled it (a continuous one before the env
    /// clips it, since its log-probability is of the sample).
    pub actions: Vec<crate::Action>,
    /// log π_behaviour(a_t | …).
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    /// r^DTSIL of Eq. 1 (plus the exploration bonus of the EXP variants).
    pub rewards: Vec<f32>,
    /// The step ended the policy's episode (env done, or demonstration completed).
    pub dones: Vec<bool>,
    /// V of the state after the last step, for bootstrapping (0 when that step is done).
    pub bootstrap_value: f32,
}

impl RolloutSegment {
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// One actor's round: a segment per env.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Rollout {
    pub actor: u32,
    /// Rounds count from 0 per actor; in sync mode round k was acted with weights k.
    pub round: u64,
    /// Version of the weights that acted.
    pub weight_version: u64,
    /// All env steps of the round, random ones included.
    pub env_steps: u64,
    pub segments: Vec<RolloutSegment>,
}

/// Policy weights; `version` counts the learner's updates (0: the initial weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    pub version: u64,
    /// Differs between two starts of the learner: a learner restarted from a checkpoint
    /// counts its versions again from the checkpoint's, so a version alone may go back.
    pub incarnation: u64,
    pub bytes: Vec<u8>,
}
