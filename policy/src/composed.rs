//! The GRU recurrence and Bahdanau attention composed from burn operations, for the device
//! backends (wgpu, CUDA).
//!
//! The hand-written kernels ([`crate::gru_kernel`], [`crate::attention_kernel`]) read their
//! inputs on the host; on a GPU that is a copy to the host and back at every call. Composed,
//! the same equations stay on the device and burn's autodiff differentiates them as any other
//! composition (its kernel fusion merges the element-wise runs). On the CPU the kernels stay:
//! there the composed form is the slower one (see the kernels' module documentation). The two
//! forms are tested against each other, values and gradients, on the CPU backend here and on
//! wgpu in `policy/src/device_tests.rs`.

use burn::tensor::{
    Int, Tensor, TensorData,
    activation::{sigmoid, softmax},
};

use crate::attention_kernel::ChunkIndex;
use crate::gru_kernel::Resets;

/// The GRU over a whole sequence, as [`crate::gru_kernel::gru_sequence`] computes it: states
/// `[T·B, H]` time-major from the input gates `gx` `[T·B, 3H]`, `h0` `[B, H]`, `wh`
/// `[H, 3H]`, `bh` `[1, 3H]`, each state multiplied by its factor in `keep` before its step.
/// h̃ = h ⊙ keep_t, gh = h̃·W_h + b_h, r = σ(gx_r + gh_r), z = σ(gx_z + gh_z),
/// n = tanh(gx_n + r ⊙ gh_n), h' = n + z ⊙ (h̃ − n).
pub(crate) fn gru_sequence(
    gx: Tensor<2>,
    h0: Tensor<2>,
    wh: Tensor<2>,
    bh: Tensor<2>,
    keep: &Resets,
) -> Tensor<2> {
    let [b, h] = h0.dims();
    let steps = keep.len();
    let device = gx.device();
    // All reset factors in one upload, `[T·B, 1]`, sliced per step where a step has any.
    let factors: Vec<f32> = (0..steps)
        .flat_map(|t| match keep.step(t) {
            Some(k) => k.to_vec(),
            None => vec![1.0; b],
        })
        .collect();
    let factors = Tensor::<2>::from_data(TensorData::new(factors, [steps * b, 1]), &device);
    let mut state = h0;
    let mut states = Vec::with_capacity(steps);
    for t in 0..steps {
        if keep.step(t).is_some() {
            state = state * factors.clone().narrow(0, t * b, b);
        }
        let x = gx.clone().narrow(0, t * b, b);
        let gh = state.clone().matmul(wh.clone()) + bh.clone();
        let gate = |g: usize| {
            (
                x.clone().narrow(1, g * h, h),
                gh.clone().narrow(1, g * h, h),
            )
        };
        let ((xr, hr), (xz, hz), (xn, hn)) = (gate(0), gate(1), gate(2));
        let r = sigmoid(xr + hr);
        let z = sigmoid(xz + hz);
        let n = (xn + r * hn).tanh();
        state = n.clone() + z * (state - n);
        states.push(state.clone());
    }
    Tensor::cat(states, 0)
}

/// Appendix E's Bahdanau attention, as [`crate::attention::bahdanau`] computes it: row r of
/// `query` `[rows, H]` (W2·h_t + b) attends over chunk `chunks[r]` of `keys` (W1·h^g_i) and
/// `values` (h^g_i), both `[L, n, H]` position-major, with `v` `[H, 1]`:
/// score_i = vᵀ tanh(key_i + query), α = softmax(score), c_t = Σ_i α_i h^g_i.
/// Returns the context `[rows, H]` and the weights α `[rows, L]`, which carry no gradient.
pub(crate) fn bahdanau(
    keys: Tensor<3>,
    values: Tensor<3>,
    chunks: &ChunkIndex,
    query: Tensor<2>,
    v: Tensor<2>,
) -> (Tensor<2>, Tensor<2>) {
    let [l, _, h] = keys.dims();
    let rows = chunks.len();
    let device = keys.device();
    let index: Vec<i32> = (0..rows).map(|r| chunks.chunk(r) as i32).collect();
    let index = Tensor::<1, Int>::from_data(TensorData::new(index, [rows]), &device);
    let keys = keys.select(1, index.clone());
    let values = values.select(1, index);
    let energies = (keys + query.unsqueeze_dim::<3>(0)).tanh();
    let scores = energies.reshape([l * rows, h]).matmul(v).reshape([l, rows]);
    let alpha = softmax(scores, 0);
    let context = (values * alpha.clone().unsqueeze_dim::<3>(2))
        .sum_dim(0)
        .reshape([rows, h]);
    (context, alpha.detach().transpose())
}

#[cfg(test)]
pub(crate) mod tests {
    //! The composed forms against the kernels on the CPU backend; `policy/src/device_tests.rs`
    //! runs the same comparison with the composed forms on wgpu.

    use super::*;
    use crate::backend;
    use burn::tensor::Device;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    pub(crate) fn random(rng: &mut ChaCha8Rng, shape: &[usize], scale: f32) -> TensorData {
        let len = shape.iter().product();
        let v: Vec<f32> = (0..len).map(|_| rng.random_range(-scale..scale)).collect();
        TensorData::new(v, shape.to_vec())
    }

    pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    pub(crate) fn assert_close(what: &str, a: &[f32], b: &[f32], tolerance: f32) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = b.iter().fold(f32::MIN_POSITIVE, |m, x| m.max(x.abs()));
        let worst = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        eprintln!("{what}: differs by at most {worst:.1e} (largest magnitude {scale:.1e})");
        assert!(
            worst <= tolerance * scale,
            "{what}: differs by {worst} (scale {scale}, tolerance {tolerance})"
        );
    }

    /// The GRU's states and the gradients of Σ states·w (w fixed, random) with respect to all
    /// four inputs, on `device`: `routed`, through the function the network calls (the
    /// kernel on the CPU, the composed form on a device); otherwise the composed form.
    pub(crate) fn gru_outputs(device: &Device, routed: bool) -> Vec<Vec<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (t, b, h) = (7, 5, 6);
        let leaf = |rng: &mut ChaCha8Rng, shape: &[usize], s| {
            Tensor::<2>::from_data(random(rng, shape, s), &device.clone().autodiff()).require_grad()
        };
        let gx = leaf(&mut rng, &[t * b, 3 * h], 1.5);
        let h0 = leaf(&mut rng, &[b, h], 1.0);
        let wh = leaf(&mut rng, &[h, 3 * h], 0.8);
        let bh = leaf(&mut rng, &[1, 3 * h], 0.5);
        let weights = Tensor::<2>::from_data(
            random(&mut rng, &[t * b, h], 1.0),
            &device.clone().autodiff(),
        );
        // Resets at steps 2 and 5, for some sequences only.
        let keep = Resets::new(
            (0..t)
                .map(|s| match s {
                    2 => Some(vec![0.0, 1.0, 1.0, 0.0, 1.0]),
                    5 => Some(vec![1.0, 0.0, 1.0, 1.0, 1.0]),
                    _ => None,
                })
                .collect(),
        );
        let states = if routed {
            crate::gru_kernel::gru_sequence(gx.clone(), h0.clone(), wh.clone(), bh.clone(), keep)
        } else {
            gru_sequence(gx.clone(), h0.clone(), wh.clone(), bh.clone(), &keep)
        };
        let grads = (states.clone() * weights).sum().backward();
        let mut out = vec![values(states)];
        for leaf in [gx, h0, wh, bh] {
            out.push(values(leaf.grad(&grads).expect("a gradient")));
        }
        out
    }

    /// Attention's context and weights and the gradients of Σ context·w with respect to
    /// keys, values, query and v, on `device`, `routed` as for [`gru_outputs`].
    pub(crate) fn attention_outputs(device: &Device, routed: bool) -> Vec<Vec<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (n, l, h) = (4, 10, 8);
        let chunks = ChunkIndex::new(vec![2, 0, 2, 3, 1, 0, 0]);
        let rows = chunks.len();
        let ad = device.clone().autodiff();
        let keys = Tensor::<3>::from_data(random(&mut rng, &[l, n, h], 2.0), &ad).require_grad();
        let vals = Tensor::<3>::from_data(random(&mut rng, &[l, n, h], 1.0), &ad).require_grad();
        let query = Tensor::<2>::from_data(random(&mut rng, &[rows, h], 2.0), &ad).require_grad();
        let v = Tensor::<2>::from_data(random(&mut rng, &[h, 1], 3.0), &ad).require_grad();
        let weights = Tensor::<2>::from_data(random(&mut rng, &[rows, h], 1.0), &ad);
        let attend = if routed {
            crate::attention::bahdanau
        } else {
            bahdanau
        };
        let (context, alpha) = attend(
            keys.clone(),
            vals.clone(),
            &chunks,
            query.clone(),
            v.clone(),
        );
        let grads = (context.clone() * weights).sum().backward();
        let mut out = vec![values(context), values(alpha)];
        out.push(values(keys.grad(&grads).expect("a gradient")));
        out.push(values(vals.grad(&grads).expect("a gradient")));
        out.push(values(query.grad(&grads).expect("a gradient")));
        out.push(values(v.grad(&grads).expect("a gradient")));
        out
    }

    pub(crate) const GRU_PARTS: [&str; 5] = ["states", "d gx", "d h0", "d wh", "d bh"];
    pub(crate) const ATTENTION_PARTS: [&str; 6] =
        ["context", "alpha", "d keys", "d values", "d query", "d v"];

    #[test]
    fn the_composed_gru_equals_the_kernel_values_and_gradients() {
        let device = backend::device();
        let kernel = gru_outputs(&device, true);
        let composed = gru_outputs(&device, false);
        for ((what, k), c) in GRU_PARTS.iter().zip(&kernel).zip(&composed) {
            assert_close(what, c, k, 1e-5);
        }
        assert!(kernel[2].iter().any(|&g| g != 0.0), "h0 gets a gradient");
    }

    #[test]
    fn the_composed_attention_equals_the_kernel_values_and_gradients() {
        let device = backend::device();
        let kernel = attention_outputs(&device, true);
        let composed = attention_outputs(&device, false);
        for ((what, k), c) in ATTENTION_PARTS.iter().zip(&kernel).zip(&composed) {
            assert_close(what, c, k, 1e-5);
        }
    }
}
