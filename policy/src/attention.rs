//! Appendix E: how the agent's state looks up the part of the demo it is at.

use burn::{backend::Dispatch, tensor::Tensor};

use crate::attention_kernel::{AttentionOps, ChunkIndex};

/// Appendix E: Bahdanau (additive) attention of the agent state over the demo's GRU states,
/// score_i = vᵀ tanh(W1·h^g_i + W2·h_t + b), α = softmax(score), c_t = Σ_i α_i h^g_i.
///
/// `keys` holds W1·h^g_i and `values` the demo states h^g_i, each computed once per distinct
/// demo chunk and `[L, n, H]` position-major (position i of chunk c at i·n + c, as the demo
/// GRU produces them); row r of `query` `[rows, H]` holds W2·h_t + b and attends over chunk
/// `chunks[r]`; `v` is `[H, 1]`. Returns the context c_t `[rows, H]` and the weights α
/// `[rows, L]` (the weights carry no gradient). On the CPU backend one operation with a
/// hand-written backward pass ([`crate::attention_kernel`]); on a device the same equations
/// composed from burn operations ([`crate::composed::bahdanau`]).
pub(crate) fn bahdanau(
    keys: Tensor<3>,
    values: Tensor<3>,
    chunks: &ChunkIndex,
    query: Tensor<2>,
    v: Tensor<2>,
) -> (Tensor<2>, Tensor<2>) {
    if crate::backend::on_host(&keys.device()) {
        bahdanau_kernel(keys, values, chunks, query, v)
    } else {
        crate::composed::bahdanau(keys, values, chunks, query, v)
    }
}

/// [`bahdanau`] as the host kernel, on the CPU backend.
fn bahdanau_kernel(
    keys: Tensor<3>,
    values: Tensor<3>,
    chunks: &ChunkIndex,
    query: Tensor<2>,
    v: Tensor<2>,
) -> (Tensor<2>, Tensor<2>) {
    let (context, alpha) = <Dispatch as AttentionOps>::bahdanau_attention(
        keys.into_dispatch(),
        values.into_dispatch(),
        query.into_dispatch(),
        v.into_dispatch(),
        chunks.clone(),
    );
    (Tensor::from_dispatch(context), Tensor::from_dispatch(alpha))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(rng: &mut ChaCha8Rng, shape: &[usize], scale: f32) -> TensorData {
        let len = shape.iter().product();
        let v: Vec<f32> = (0..len).map(|_| rng.random_range(-scale..scale)).collect();
        TensorData::new(v, shape.to_vec())
    }

    #[test]
    fn attention_weights_sum_to_one_and_context_is_their_mixture() {
        let device = crate::backend::device();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (n, l, h) = (4, 11, 8);
        // Rows reading chunks out of order, some more than once.
        let chunks = [2u32, 0, 2, 3, 1, 0];
        let rows = chunks.len();
        let keys = Tensor::<3>::from_data(random(&mut rng, &[l, n, h], 2.0), &device);
        let values_data = random(&mut rng, &[l, n, h], 1.0);
        let values = Tensor::<3>::from_data(values_data.clone(), &device);
        let query = Tensor::<2>::from_data(random(&mut rng, &[rows, h], 2.0), &device);
        let v = Tensor::<2>::from_data(random(&mut rng, &[h, 1], 3.0), &device);
        let index = ChunkIndex::new(chunks.to_vec());
        let (context, alpha) = bahdanau(keys, values, &index, query, v);
        assert_eq!(alpha.dims(), [rows, l]);
        let alpha: Vec<f32> = alpha.into_data().try_into_vec::<f32>().unwrap();
        let context: Vec<f32> = context.into_data().try_into_vec::<f32>().unwrap();
        let values: Vec<f32> = values_data.try_into_vec::<f32>().unwrap();
        let mut spread = 0.0f32;
        for (b, &chunk) in chunks.iter().enumerate() {
            let row = &alpha[b * l..(b + 1) * l];
            assert!(row.iter().all(|&a| a >= 0.0));
            let sum: f32 = row.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "row {b} sums to {sum}");
            spread = spread.max(
                row.iter().cloned().fold(0.0, f32::max) - row.iter().cloned().fold(1.0, f32::min),
            );
            let chunk = chunk as usize;
            for j in 0..h {
                let mix: f32 = (0..l)
                    .map(|i| row[i] * values[(i * n + chunk) * h + j])
                    .sum();
                assert!((mix - context[b * h + j]).abs() < 1e-5);
            }
        }
        // Random scores must not give uniform weights: the scores reach the softmax.
        assert!(spread > 0.05, "attention is uniform");
    }
}
