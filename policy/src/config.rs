//! The shape of the network: everything a weights file must agree on.

/// How the network turns its final features `[c_t, h_t]` into an action distribution.
///
/// The grid domains and Atari use a categorical head; the point mazes' continuous `(dx, dy)`
/// actions a diagonal Gaussian. The weights format stores the head as a tag plus its size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Head {
    /// Logits over `n_actions` discrete actions (5 on the grid domains, 18 on Atari).
    Categorical {
        /// Number of discrete actions.
        n_actions: usize,
    },
    /// A diagonal Gaussian over `dims` real components: the head computes the means, the
    /// log standard deviations are parameters of their own, the same in every state (as in
    /// OpenAI baselines' continuous PPO).
    Gaussian {
        /// Components of an action (2 on the point mazes).
        dims: usize,
    },
}

impl Head {
    /// Width of the policy part of the head's output: logits for a categorical head, means
    /// for a Gaussian one.
    pub fn policy_outputs(&self) -> usize {
        match *self {
            Head::Categorical { n_actions } => n_actions,
            Head::Gaussian { dims } => dims,
        }
    }

    pub(crate) fn tag(&self) -> u32 {
        match self {
            Head::Categorical { .. } => 0,
            Head::Gaussian { .. } => 1,
        }
    }

    pub(crate) fn from_tag(tag: u32, size: usize) -> Option<Head> {
        match tag {
            0 => Some(Head::Categorical { n_actions: size }),
            1 => Some(Head::Gaussian { dims: size }),
            _ => None,
        }
    }
}

/// The shape of o_t, the stacked frames a pixel policy reads besides e_≤t (Appendix E: on
/// Atari, "the location information in e_≤t could not guide the agent" past skulls and
/// lasers). Frames are 8-bit grey, stored channel-major: `channels` frames of
/// `height` × `width` pixels, the oldest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Observation {
    /// Frames in the stack (4 on Atari).
    pub channels: usize,
    /// Rows of a frame (84).
    pub height: usize,
    /// Columns of a frame (84).
    pub width: usize,
}

impl Observation {
    /// Atari's stack of the 4 most recent 84 × 84 grey frames (Table 3).
    pub const ATARI: Observation = Observation {
        channels: 4,
        height: 84,
        width: 84,
    };

    /// Bytes of one stacked observation.
    pub fn len(&self) -> usize {
        self.channels * self.height * self.width
    }

    /// Whether a stacked observation has no pixels (never, for a validated config).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Sizes of the trajectory-conditioned policy of Appendix E.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicyConfig {
    /// Length of one embedding's float feature vector, the env's `feature_dim` (33 for
    /// Key-Door-Treasure, 27 for Toy Montezuma: position as one-hot rows and columns).
    pub feature_dim: usize,
    /// The action head.
    pub head: Head,
    /// Embeddings per demo chunk, m + 1 in §4.1 (11).
    pub demo_len: usize,
    /// Units of the fully connected embedding layer (64).
    pub embed: usize,
    /// Units of each GRU, and of the attention layer (128).
    pub hidden: usize,
    /// o_t for a pixel policy: its convolutional features join `[c_t, h_t]` before the head
    /// (`crate::torso`). `None` on the domains whose embedding is all the policy needs.
    pub observation: Option<Observation>,
}

impl PolicyConfig {
    /// Appendix E's sizes (chunk of 11, embedding 64, GRUs of 128) with a categorical head.
    pub fn categorical(feature_dim: usize, n_actions: usize) -> Self {
        PolicyConfig {
            feature_dim,
            head: Head::Categorical { n_actions },
            demo_len: 11,
            embed: 64,
            hidden: 128,
            observation: None,
        }
    }

    /// The same network reading `observation` through the convolutional torso as well.
    pub fn with_observation(self, observation: Observation) -> Self {
        PolicyConfig {
            observation: Some(observation),
            ..self
        }
    }

    /// [`PolicyConfig::categorical`]'s sizes with a Gaussian head over `dims` components.
    pub fn gaussian(feature_dim: usize, dims: usize) -> Self {
        PolicyConfig {
            head: Head::Gaussian { dims },
            ..PolicyConfig::categorical(feature_dim, 1)
        }
    }

    /// Width of the head's policy outputs: the number of discrete actions (the logits) or
    /// of an action's components (the means).
    pub fn n_actions(&self) -> usize {
        self.head.policy_outputs()
    }

    /// Floats per demo chunk in [`crate::Inference::encode_demo`]'s output: for each of the
    /// `demo_len` positions, the demo GRU state h^g_i followed by its attention key W1·h^g_i.
    /// The key is computed once per chunk rather than at every agent step.
    pub fn demo_encoding_len(&self) -> usize {
        self.demo_len * 2 * self.hidden
    }

    /// Checks that every size is usable; a zero size would make empty tensors.
    pub fn validate(&self) -> Result<(), crate::PolicyError> {
        let sizes = [
            ("feature_dim", self.feature_dim),
            ("n_actions", self.n_actions()),
            ("demo_len", self.demo_len),
            ("embed", self.embed),
            ("hidden", self.hidden),
        ];
        for (name, value) in sizes {
            if value == 0 || value > u32::MAX as usize {
                return Err(crate::PolicyError::InvalidConfig(format!(
                    "{name} = {value} is out of range"
                )));
            }
        }
        if let Some(o) = self.observation {
            crate::torso::check_shape(&o).map_err(crate::PolicyError::InvalidConfig)?;
        }
        Ok(())
    }
}
