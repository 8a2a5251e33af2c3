//! The diagonal Gaussian head on the host: what actors and learner both read off the means
//! and the log standard deviations.

/// ½·ln(2π), the Gaussian's normalising term per component (also on tensors,
/// [`crate::distribution`]).
pub(crate) const HALF_LN_2PI: f32 = 0.918_938_5;

/// log π(a) = Σ_d −½((a_d − μ_d)/σ_d)² − log σ_d − ½·ln 2π, for an action as sampled (before
/// any clipping).
pub fn gaussian_log_prob(mean: &[f32], log_std: &[f32], action: &[f32]) -> f32 {
    mean.iter()
        .zip(log_std)
        .zip(action)
        .map(|((m, s), a)| {
            let z = (a - m) * (-s).exp();
            -0.5 * z * z - s - HALF_LN_2PI
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_probs_are_those_of_the_normal_density() {
        // N(0, 1) at 0: −½ ln 2π; N(1, e²) at 1 + e: −½ − 1 − ½ ln 2π.
        assert!((gaussian_log_prob(&[0.0], &[0.0], &[0.0]) + HALF_LN_2PI).abs() < 1e-6);
        let e = 1f32.exp();
        let lp = gaussian_log_prob(&[1.0], &[1.0], &[1.0 + e]);
        assert!((lp - (-1.5 - HALF_LN_2PI)).abs() < 1e-5, "{lp}");
        // Components add.
        let two = gaussian_log_prob(&[0.0, 1.0], &[0.0, 1.0], &[0.0, 1.0 + e]);
        assert!((two - (-1.5 - 2.0 * HALF_LN_2PI)).abs() < 1e-5, "{two}");
    }
}
