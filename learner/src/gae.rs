//! The advantage Â_t of Eq. 2, estimated with GAE(γ, λ) as in OpenAI baselines' ppo2.

/// Advantages and value targets (returns) of one segment. A step marked done ends its
/// episode (no bootstrapping across it); after the last step, `bootstrap` is V(s_T).
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    bootstrap: f32,
    gamma: f32,
    lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    let mut advantages = vec![0.0; n];
    let mut next_advantage = 0.0;
    for t in (0..n).rev() {
        let next_value = if t + 1 < n { values[t + 1] } else { bootstrap };
        let continues = if dones[t] { 0.0 } else { 1.0 };
        let delta = rewards[t] + gamma * next_value * continues - values[t];
        next_advantage = delta + gamma * lambda * continues * next_advantage;
        advantages[t] = next_advantage;
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    (advantages, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_one_gives_discounted_returns_minus_values() {
        let (adv, ret) = gae(
            &[1.0, 0.0, 2.0],
            &[0.5, 0.5, 0.5],
            &[false; 3],
            1.0,
            0.5,
            1.0,
        );
        // Returns: 1 + 0.5·0 + 0.25·2 + 0.125·1 = 1.625; 0 + 0.5·2 + 0.25·1 = 1.25; 2.5.
        let expected = [1.625f32, 1.25, 2.5];
        for t in 0..3 {
            assert!((ret[t] - expected[t]).abs() < 1e-6, "{ret:?}");
            assert!((adv[t] - (expected[t] - 0.5)).abs() < 1e-6);
        }
    }

    #[test]
    fn nothing_flows_back_across_a_done() {
        let (adv, _) = gae(&[0.0, 10.0], &[0.0, 0.0], &[true, false], 100.0, 0.99, 0.95);
        // Step 0 ended its episode: neither step 1's reward nor the bootstrap reach it.
        assert_eq!(adv[0], 0.0);
        assert!((adv[1] - (10.0 + 0.99 * 100.0)).abs() < 1e-4);
    }

    #[test]
    fn lambda_zero_is_the_one_step_td_error() {
        let (adv, _) = gae(&[1.0, 1.0], &[2.0, 3.0], &[false, false], 4.0, 0.9, 0.0);
        assert!((adv[0] - (1.0 + 0.9 * 3.0 - 2.0)).abs() < 1e-6);
        assert!((adv[1] - (1.0 + 0.9 * 4.0 - 3.0)).abs() < 1e-6);
    }
}
