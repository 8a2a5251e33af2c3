//! The learner's objectives, over time-major rows of one batch.

use burn::tensor::{Int, Tensor};

/// Mean of `x` over the real steps; `count` is the number of ones in `mask` (at least 1).
fn masked_mean(x: Tensor<1>, mask: &Tensor<1>, count: f32) -> Tensor<1> {
    (x * mask.clone()).sum().div_scalar(count)
}

/// log π(a | …) of the taken actions, `[n]`, from log-probabilities `[n, A]` and actions
/// `[n, 1]`.
pub(crate) fn action_log_probs(log_probs: Tensor<2>, actions: Tensor<2, Int>) -> Tensor<1> {
    let n = log_probs.dims()[0];
    log_probs.gather(1, actions).reshape([n])
}

/// PPO's per-batch constants, time-major `[n]`.
pub(crate) struct PpoInputs {
    pub old_log_probs: Tensor<1>,
    /// Already normalised over the minibatch.
    pub advantages: Tensor<1>,
    pub returns: Tensor<1>,
    pub old_values: Tensor<1>,
    pub mask: Tensor<1>,
    pub count: f32,
}

/// The three PPO terms, each a one-element tensor.
pub(crate) struct PpoTerms {
    pub policy: Tensor<1>,
    pub value: Tensor<1>,
    pub entropy: Tensor<1>,
}

/// Eq. 2: PPO's clipped surrogate for the policy-gradient objective, in OpenAI baselines'
/// ppo2 form: mean(max(−Â·ρ, −Â·clip(ρ, 1 − ε, 1 + ε))) with ρ = π/π_old, the clipped value
/// loss ½·mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²)), and the mean entropy.
/// `log_pa` is log π(a_t | …) `[n]`, `log_probs` all log-probabilities `[n, A]`.
pub(crate) fn ppo_loss(
    log_pa: Tensor<1>,
    log_probs: Tensor<2>,
    values: Tensor<1>,
    inputs: &PpoInputs,
    clip: f32,
) -> PpoTerms {
    let PpoInputs {
        old_log_probs,
        advantages,
        returns,
        old_values,
        mask,
        count,
    } = inputs;
    // Padding rows hold zeros; masking the log-ratio keeps their ratio at exactly 1.
    let ratio = ((log_pa - old_log_probs.clone()) * mask.clone()).exp();
    let neg_adv = advantages.clone().neg();
    let unclipped = neg_adv.clone() * ratio.clone();
    let clipped = neg_adv * ratio.clamp(1.0 - clip, 1.0 + clip);
    let policy = masked_mean(unclipped.max_pair(clipped), mask, *count);

    let value_clipped =
        old_values.clone() + (values.clone() - old_values.clone()).clamp(-clip, clip);
    let err = (values - returns.clone()).square();
    let err_clipped = (value_clipped - returns.clone()).square();
    let value = masked_mean(err.max_pair(err_clipped), mask, *count).mul_scalar(0.5);

    let n = log_probs.dims()[0];
    let entropy_per_step = (log_probs.clone().exp() * log_probs)
        .sum_dim(1)
        .reshape([n])
        .neg();
    let entropy = masked_mean(entropy_per_step, mask, *count);
    PpoTerms {
        policy,
        value,
        entropy,
    }
}

/// Eq. 3: supervised imitation loss, mean over the real steps of −log π(a_t | e_≤t, g) for
/// the buffer trajectory's own actions.
pub(crate) fn sl_loss(log_pa: Tensor<1>, mask: &Tensor<1>, count: f32) -> Tensor<1> {
    masked_mean(log_pa.neg(), mask, count)
}
