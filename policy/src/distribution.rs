//! The action distribution π(· | e_≤t, g) that the head's outputs define, on tensors: the
//! log-probability of the taken actions and the entropy, for a categorical head (softmax
//! over the logits) or a diagonal Gaussian (the head's means, the learned log-std).

use burn::tensor::{Int, Tensor, activation::log_softmax};

use crate::{Head, PolicyConfig, gaussian::HALF_LN_2PI, network::Net};

/// The actions a batch took, as the head's kind needs them.
pub(crate) enum ActionInputs {
    /// `[n, 1]` indices.
    Discrete(Tensor<2, Int>),
    /// `[n, D]` components.
    Continuous(Tensor<2>),
}

/// π over the rows of one forward pass.
// One value per forward pass, never stored in bulk: boxing the larger variant buys nothing.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Distribution {
    /// log softmax(logits), `[n, A]`.
    Categorical { log_probs: Tensor<2> },
    /// Means `[n, D]` and log standard deviations `[1, D]`, the same for every row.
    Gaussian { mean: Tensor<2>, log_std: Tensor<2> },
}

impl Distribution {
    /// The distribution of the head's raw output `[n, A + 1]` (policy part, then the value).
    pub(crate) fn of(net: &Net, c: &PolicyConfig, raw: &Tensor<2>) -> Distribution {
        let a = c.n_actions();
        let policy = raw.clone().narrow(1, 0, a);
        match c.head {
            Head::Categorical { .. } => Distribution::Categorical {
                log_probs: log_softmax(policy, 1),
            },
            Head::Gaussian { .. } => Distribution::Gaussian {
                mean: policy,
                log_std: net
                    .log_std
                    .clone()
                    .expect("a Gaussian head has its log-std"),
            },
        }
    }

    /// log π(a_t | …) of the taken actions, `[n]`: the chosen log-softmax entry, or
    /// Σ_d −½((a_d − μ_d)/σ_d)² − log σ_d − ½·ln 2π.
    pub(crate) fn log_prob(&self, actions: &ActionInputs) -> Tensor<1> {
        match (self, actions) {
            (Distribution::Categorical { log_probs }, ActionInputs::Discrete(a)) => {
                let n = log_probs.dims()[0];
                log_probs.clone().gather(1, a.clone()).reshape([n])
            }
            (Distribution::Gaussian { mean, log_std }, ActionInputs::Continuous(a)) => {
                let [n, d] = mean.dims();
                let z = (a.clone() - mean.clone()) * log_std.clone().neg().exp();
                (z.square().mul_scalar(-0.5) - log_std.clone())
                    .sum_dim(1)
                    .reshape([n])
                    .sub_scalar(d as f32 * HALF_LN_2PI)
            }
            _ => unreachable!("SequenceBatch::check matches the actions to the head"),
        }
    }

    /// The entropy of π at each row, `[n]`: −Σ_a π_a·log π_a, or Σ_d log σ_d + ½(1 + ln 2π)
    /// (the same at every row).
    pub(crate) fn entropy(&self) -> Tensor<1> {
        match self {
            Distribution::Categorical { log_probs } => {
                let n = log_probs.dims()[0];
                (log_probs.clone().exp() * log_probs.clone())
                    .sum_dim(1)
                    .reshape([n])
                    .neg()
            }
            Distribution::Gaussian { mean, log_std } => {
                let [n, d] = mean.dims();
                log_std
                    .clone()
                    .sum_dim(1)
                    .reshape([1])
                    .add_scalar(d as f32 * (0.5 + HALF_LN_2PI))
                    .expand([n])
            }
        }
    }
}
