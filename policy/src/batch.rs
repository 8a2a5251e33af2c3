//! The learner's inputs and outputs, as plain vectors.

use crate::{Head, PolicyConfig};

/// B sequences of T steps for training, batch-major (index b·T + t).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SequenceBatch {
    /// Number of sequences B.
    pub b: usize,
    /// Steps per sequence T.
    pub t: usize,
    /// B × T × demo_len × F: the demo chunk in force at each step (zero rows for padding).
    pub demo_features: Vec<f32>,
    /// B × T × F: features of e_t.
    pub features: Vec<f32>,
    /// B × T × C × H × W: the stacked frames o_t of a pixel policy (oldest first, 8-bit
    /// grey); empty for a policy without observation.
    pub frames: Vec<u8>,
    /// B × T: the agent GRU state is zeroed before step t (episode start, chunk switch).
    pub reset: Vec<bool>,
    /// B × hidden: agent GRU state before step 0 (ignored where `reset[b·T]` is set).
    pub h0: Vec<f32>,
    /// B × T: the discrete action taken (behaviour action for PPO, the demo's action for SL)
    /// under a categorical head; empty under a Gaussian one.
    pub actions: Vec<u32>,
    /// B × T × D: the continuous action taken, as sampled (before the env clips it), under a
    /// Gaussian head of D components; empty under a categorical one.
    pub action_vectors: Vec<f32>,
    /// B × T: 1 for real steps, 0 for padding at the end of short sequences.
    pub mask: Vec<f32>,
}

/// Per-step PPO targets for a [`SequenceBatch`], each B × T batch-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PpoTargets {
    /// log π_old(a_t | …) of the behaviour policy.
    pub old_log_probs: Vec<f32>,
    /// Advantage estimates (GAE); normalised per minibatch inside the loss.
    pub advantages: Vec<f32>,
    /// Value targets (advantages + old values).
    pub returns: Vec<f32>,
    /// Value estimates of the behaviour policy, for the clipped value loss.
    pub old_values: Vec<f32>,
    /// Decoupled PPO's importance weights π_prox/π_behav (truncated) when `old_log_probs`
    /// are the proximal policy's rather than the behaviour policy's; empty means on-policy
    /// (every weight 1).
    pub behaviour_weights: Vec<f32>,
}

/// Self-imitation targets for a [`SequenceBatch`] of replayed steps (Oh et al. 2018).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SilTargets {
    /// B × T: R_t, the discounted return of the step's episode from t on.
    pub returns: Vec<f32>,
    /// B × T: the prioritised replay's importance-sampling weight of the step's sequence.
    pub weights: Vec<f32>,
    /// The steps the losses are averaged over (the paper's code: the steps with R > V, but
    /// at least a minimum), the same for every shard of the batch.
    pub count: f32,
}

/// Self-imitation's hyper-parameters (Oh et al. 2018, Appendix A).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SilHyper {
    /// β^sil, the weight of the value term.
    pub value_coef: f32,
    /// (R − V)+ is clipped at this in the policy term.
    pub max_advantage: f32,
}

impl Default for SilHyper {
    fn default() -> Self {
        SilHyper {
            value_coef: 0.01,
            max_advantage: 1.0,
        }
    }
}

/// What one training step minimises: L_PPO (Eq. 2) + β·L_SL (Eq. 3) + L_SIL (Oh et al.
/// 2018), each term present when its batch is.
#[derive(Clone, Copy, Debug, Default)]
pub struct Objectives<'a> {
    /// On-policy sequences and their PPO targets.
    pub ppo: Option<(&'a SequenceBatch, &'a PpoTargets)>,
    /// Buffer trajectories to imitate.
    pub sl: Option<&'a SequenceBatch>,
    /// β of Eq. 3.
    pub beta: f32,
    /// Replayed past sequences and their returns.
    pub sil: Option<(&'a SequenceBatch, &'a SilTargets)>,
}

/// PPO hyper-parameters (Table 2 and OpenAI baselines' ppo2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PpoHyper {
    /// Adam learning rate.
    pub lr: f64,
    /// Clip range ε of the ratio and of the value change.
    pub clip: f32,
    /// Weight of the value loss.
    pub value_coef: f32,
    /// Weight of the entropy bonus.
    pub entropy_coef: f32,
    /// Global gradient-norm limit.
    pub max_grad_norm: f32,
}

impl Default for PpoHyper {
    fn default() -> Self {
        PpoHyper {
            lr: 2.5e-4,
            clip: 0.1,
            value_coef: 0.5,
            entropy_coef: 0.01,
            max_grad_norm: 0.5,
        }
    }
}

/// What one training step measured; terms whose batch was absent are 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrainStats {
    /// Clipped surrogate policy loss.
    pub policy_loss: f32,
    /// Clipped value loss (with its ½).
    pub value_loss: f32,
    /// Mean policy entropy over the PPO batch.
    pub entropy: f32,
    /// Supervised imitation loss (Eq. 3) over the SL batch.
    pub sl_loss: f32,
    /// Fraction of SL steps whose most likely action is the demo's action (under a Gaussian
    /// head: whose mean, clipped to [−1, 1] as the env clips, is within
    /// [`crate::SL_MATCH_TOLERANCE`] of the demo's action in every component).
    pub sl_accuracy: f32,
    /// ½·mean((log π − log π_old)²), as baselines reports it.
    pub approx_kl: f32,
    /// Fraction of PPO steps whose ratio left [1 − ε, 1 + ε].
    pub clip_fraction: f32,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// Self-imitation's policy term over the replayed batch.
    pub sil_policy_loss: f32,
    /// Self-imitation's value term ½((R − V)+)² (before β^sil).
    pub sil_value_loss: f32,
}

impl SequenceBatch {
    /// Panics with the name of the first field whose length does not fit B, T and the sizes,
    /// or whose actions are not the head's kind.
    pub(crate) fn check(&self, c: &PolicyConfig) {
        let n = self.b * self.t;
        assert!(n > 0, "SequenceBatch: b and t must be positive");
        let (discrete, vectors) = match c.head {
            Head::Categorical { .. } => (n, 0),
            Head::Gaussian { dims } => (0, n * dims),
        };
        let fields = [
            (
                "demo_features",
                self.demo_features.len(),
                n * c.demo_len * c.feature_dim,
            ),
            ("features", self.features.len(), n * c.feature_dim),
            (
                "frames",
                self.frames.len(),
                n * c.observation.map_or(0, |o| o.len()),
            ),
            ("reset", self.reset.len(), n),
            ("h0", self.h0.len(), self.b * c.hidden),
            ("actions", self.actions.len(), discrete),
            ("action_vectors", self.action_vectors.len(), vectors),
            ("mask", self.mask.len(), n),
        ];
        for (name, len, expected) in fields {
            assert_eq!(len, expected, "SequenceBatch::{name} has the wrong length");
        }
        for (i, (&a, &m)) in self.actions.iter().zip(&self.mask).enumerate() {
            assert!(
                m == 0.0 || (a as usize) < c.n_actions(),
                "SequenceBatch::actions[{i}] = {a} is out of range"
            );
        }
        let width = c.n_actions();
        for (i, (a, &m)) in self
            .action_vectors
            .chunks(width)
            .zip(&self.mask)
            .enumerate()
        {
            assert!(
                m == 0.0 || a.iter().all(|x| x.is_finite()),
                "SequenceBatch::action_vectors of step {i} are not finite: {a:?}"
            );
        }
    }
}

impl PpoTargets {
    pub(crate) fn check(&self, n: usize) {
        let fields = [
            ("old_log_probs", self.old_log_probs.len()),
            ("advantages", self.advantages.len()),
            ("returns", self.returns.len()),
            ("old_values", self.old_values.len()),
        ];
        for (name, len) in fields {
            assert_eq!(len, n, "PpoTargets::{name} must have b × t entries");
        }
        assert!(
            self.behaviour_weights.is_empty() || self.behaviour_weights.len() == n,
            "PpoTargets::behaviour_weights must be empty or have b × t entries"
        );
    }
}

impl SequenceBatch {
    /// Sequences `range` of this batch, as a batch of their own.
    pub(crate) fn sequences(&self, range: std::ops::Range<usize>) -> SequenceBatch {
        // A field of the same number of values per sequence (none, for the actions of the
        // other head kind), cut to the range.
        fn cut<T: Copy>(v: &[T], b: usize, range: &std::ops::Range<usize>) -> Vec<T> {
            let width = v.len() / b;
            v[range.start * width..range.end * width].to_vec()
        }
        let b = self.b;
        SequenceBatch {
            b: range.len(),
            t: self.t,
            demo_features: cut(&self.demo_features, b, &range),
            features: cut(&self.features, b, &range),
            frames: cut(&self.frames, b, &range),
            reset: cut(&self.reset, b, &range),
            h0: cut(&self.h0, b, &range),
            actions: cut(&self.actions, b, &range),
            action_vectors: cut(&self.action_vectors, b, &range),
            mask: cut(&self.mask, b, &range),
        }
    }
}

impl PpoTargets {
    /// The targets of sequences `range` (of `t` steps each).
    pub(crate) fn sequences(&self, range: std::ops::Range<usize>, t: usize) -> PpoTargets {
        let rows = |v: &[f32]| v[range.start * t..range.end * t].to_vec();
        PpoTargets {
            old_log_probs: rows(&self.old_log_probs),
            advantages: rows(&self.advantages),
            returns: rows(&self.returns),
            old_values: rows(&self.old_values),
            behaviour_weights: if self.behaviour_weights.is_empty() {
                Vec::new()
            } else {
                rows(&self.behaviour_weights)
            },
        }
    }
}

impl SilTargets {
    pub(crate) fn check(&self, n: usize) {
        assert_eq!(
            self.returns.len(),
            n,
            "SilTargets::returns must have b × t entries"
        );
        assert_eq!(
            self.weights.len(),
            n,
            "SilTargets::weights must have b × t entries"
        );
        assert!(self.count > 0.0, "SilTargets::count must be positive");
    }

    /// The targets of sequences `range` (of `t` steps each).
    pub(crate) fn sequences(&self, range: std::ops::Range<usize>, t: usize) -> SilTargets {
        let rows = |v: &[f32]| v[range.start * t..range.end * t].to_vec();
        SilTargets {
            returns: rows(&self.returns),
            weights: rows(&self.weights),
            count: self.count,
        }
    }
}

/// Splits `b` sequences into at most `shards` contiguous, nearly equal ranges (none empty).
pub(crate) fn shard_ranges(b: usize, shards: usize) -> Vec<std::ops::Range<usize>> {
    let shards = shards.clamp(1, b.max(1));
    (0..shards)
        .map(|i| (i * b / shards)..((i + 1) * b / shards))
        .filter(|r| !r.is_empty())
        .collect()
}
