//! The categorical policy head on the host: what actors and learner both read off logits.

/// log Σ_a exp(logits_a), taken around the largest logit so no term overflows.
fn log_normaliser(logits: &[f32]) -> f32 {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    max + logits.iter().map(|l| (l - max).exp()).sum::<f32>().ln()
}

/// log π(a) = logits_a − log Σ exp(logits).
pub fn log_prob(logits: &[f32], action: usize) -> f32 {
    logits[action] - log_normaliser(logits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_probs_are_those_of_the_softmax() {
        let logits = [0.0f32, 3f32.ln(), f32::NEG_INFINITY];
        assert!((log_prob(&logits, 0) - 0.25f32.ln()).abs() < 1e-6);
        assert!((log_prob(&logits, 1) - 0.75f32.ln()).abs() < 1e-6);
        assert_eq!(log_prob(&logits, 2), f32::NEG_INFINITY);
        // Large logits do not overflow (f32 resolves 1000 only to about 6e-5).
        let big = [1000.0f32, 1000.0];
        assert!((log_prob(&big, 1) - 0.5f32.ln()).abs() < 1e-4);
    }
}
