//! Activations composed from burn's `exp`, which flex vectorises (its own `tanh` is several
//! times slower, docs/design.md §16). The kernels compute theirs on the host
//! ([`crate::host`]); these stay as the composed forms the tests check the GRU
//! ([`crate::gru_kernel`]) and attention ([`crate::attention_kernel`]) against.

use burn::tensor::Tensor;

/// tanh(x) = 1 − 2 / (exp(2x) + 1), clamped so that `exp` stays finite; at |x| = 15 the
/// result is already ±1 in f32.
pub(crate) fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let e = x.clamp(-15.0, 15.0).mul_scalar(2.0).exp();
    e.add_scalar(1.0).recip().mul_scalar(-2.0).add_scalar(1.0)
}

/// sigmoid(x) = 1 / (1 + exp(−x)), clamped so that neither `exp` nor its gradient overflows;
/// at |x| = 30 the result is 0 or 1 to f32 precision.
pub(crate) fn sigmoid<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    x.clamp(-30.0, 30.0).neg().exp().add_scalar(1.0).recip()
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn apply(f: fn(Tensor<1>) -> Tensor<1>, xs: &[f32]) -> Vec<f32> {
        let t = Tensor::<1>::from_data(
            TensorData::new(xs.to_vec(), [xs.len()]),
            &crate::backend::device(),
        );
        f(t).into_data().try_into_vec::<f32>().unwrap()
    }

    #[test]
    fn activations_match_std() {
        let xs: Vec<f32> = (-400..=400).map(|i| i as f32 * 0.1).collect();
        for (x, y) in xs.iter().zip(apply(tanh, &xs)) {
            assert!((x.tanh() - y).abs() < 1e-6, "tanh({x}) = {y}");
        }
        for (x, y) in xs.iter().zip(apply(sigmoid, &xs)) {
            let expected = 1.0 / (1.0 + (-x).exp());
            assert!((expected - y).abs() < 1e-6, "sigmoid({x}) = {y}");
        }
    }

    /// Prints how long burn's activations take against these forms (`--ignored`).
    #[test]
    #[ignore = "timing report, not a check"]
    fn activation_timings() {
        use burn::tensor::activation;
        let device = crate::backend::device();
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.3f32; 16 * 384], [16, 384]), &device);
        let time = |name: &str, f: &dyn Fn(Tensor<2>) -> Tensor<2>| {
            let _ = f(x.clone()).into_data();
            let start = std::time::Instant::now();
            for _ in 0..2000 {
                let _ = f(x.clone()).into_data();
            }
            println!(
                "{name}: {:.2} µs per 16×384",
                start.elapsed().as_secs_f64() * 1e6 / 2000.0
            );
        };
        time("burn tanh", &|t| activation::tanh(t));
        time("exp tanh", &|t| tanh(t));
        time("burn sigmoid", &|t| activation::sigmoid(t));
        time("exp sigmoid", &|t| sigmoid(t));
    }
}
