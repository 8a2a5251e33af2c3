//! The learner's objectives, over time-major rows of one batch.

use burn::tensor::Tensor;

/// Mean of `x` over the real steps; `count` is the number of ones in `mask` (at least 1).
fn masked_mean(x: Tensor<1>, mask: &Tensor<1>, count: f32) -> Tensor<1> {
    (x * mask.clone()).sum().div_scalar(count)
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
/// `log_pa` is log π(a_t | …) `[n]`, `entropy` the entropy of π at each step `[n]`.
pub(crate) fn ppo_loss(
    log_pa: Tensor<1>,
    entropy: Tensor<1>,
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

    let entropy = masked_mean(entropy, mask, *count);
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

/// Self-imitation learning's per-batch constants, time-major `[n]`.
pub(crate) struct SilInputs {
    /// R_t: the discounted return of the step's episode from t on.
    pub returns: Tensor<1>,
    /// The replay's importance-sampling weight of each step (0 on padding).
    pub weights: Tensor<1>,
    /// The steps the means divide by.
    pub count: f32,
}

/// The two self-imitation terms, each a one-element tensor.
pub(crate) struct SilTerms {
    pub policy: Tensor<1>,
    pub value: Tensor<1>,
}

/// Oh et al. 2018 ("Self-Imitation Learning"), Eq. 2–3: L^sil_policy = −log π(a|s)·(R − V(s))+
/// and L^sil_value = ½((R − V(s))+)², weighted by the prioritised replay's importance weights.
/// (R − V)+ is a constant in the policy term, clipped at `max_advantage` as in the paper's
/// code; steps whose return is no better than their value contribute nothing to either term.
pub(crate) fn sil_loss(
    log_pa: Tensor<1>,
    values: Tensor<1>,
    inputs: &SilInputs,
    max_advantage: f32,
) -> SilTerms {
    let gap = (inputs.returns.clone() - values).clamp_min(0.0);
    let advantage = gap.clone().detach().clamp_max(max_advantage);
    let policy = (log_pa.neg() * advantage * inputs.weights.clone())
        .sum()
        .div_scalar(inputs.count);
    let value = (gap.square() * inputs.weights.clone())
        .sum()
        .div_scalar(inputs.count)
        .mul_scalar(0.5);
    SilTerms { policy, value }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend;
    use burn::tensor::TensorData;

    fn tensor(v: &[f32]) -> Tensor<1> {
        Tensor::from_data(
            TensorData::new(v.to_vec(), [v.len()]),
            &backend::autodiff_device(),
        )
    }

    fn scalar(t: Tensor<1>) -> f32 {
        crate::network::to_vec(t)[0]
    }

    /// The SIL terms and their gradients with respect to log π(a) and V.
    fn sil(log_pa: &[f32], values: &[f32], returns: &[f32], weights: &[f32]) -> [Vec<f32>; 4] {
        let lp = tensor(log_pa).require_grad();
        let v = tensor(values).require_grad();
        let inputs = SilInputs {
            returns: tensor(returns),
            weights: tensor(weights),
            count: 2.0,
        };
        let terms = sil_loss(lp.clone(), v.clone(), &inputs, 1.0);
        let (p, val) = (scalar(terms.policy.clone()), scalar(terms.value.clone()));
        let grads = (terms.policy + terms.value).backward();
        let grad = |t: &Tensor<1>| crate::network::to_vec(t.grad(&grads).expect("a gradient"));
        [vec![p], vec![val], grad(&lp), grad(&v)]
    }

    #[test]
    fn self_imitation_is_zero_when_no_return_beats_its_value() {
        let [policy, value, d_logp, d_v] = sil(&[-0.5, -2.0], &[1.0, 3.0], &[1.0, 2.5], &[1.0; 2]);
        assert_eq!((policy[0], value[0]), (0.0, 0.0));
        assert!(
            d_logp.iter().chain(&d_v).all(|&g| g == 0.0),
            "{d_logp:?} {d_v:?}"
        );
    }

    #[test]
    fn self_imitation_pulls_towards_the_better_returns_only() {
        // Step 0: R − V = 0.5; step 1: R < V; step 2: R − V = 3, clipped at 1 in the policy term.
        let [policy, value, d_logp, d_v] = sil(
            &[-0.5, -2.0, -1.0],
            &[1.0, 3.0, 0.0],
            &[1.5, 2.0, 3.0],
            &[1.0, 1.0, 0.5],
        );
        // (0.5·0.5·1 + 1·1·0.5) / 2 and ½(0.25·1 + 9·0.5) / 2.
        assert!((policy[0] - 0.375).abs() < 1e-6, "{policy:?}");
        assert!((value[0] - 1.1875).abs() < 1e-6, "{value:?}");
        // ∂/∂log π = −w·min((R − V)+, 1)/count; ∂/∂V = −w·(R − V)+/count.
        let expect_logp = [-0.25, 0.0, -0.25];
        let expect_v = [-0.25, 0.0, -0.75];
        for (g, e) in d_logp
            .iter()
            .zip(expect_logp)
            .chain(d_v.iter().zip(expect_v))
        {
            assert!((g - e).abs() < 1e-6, "{d_logp:?} {d_v:?}");
        }
    }
}
