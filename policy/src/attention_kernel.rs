//! Appendix E's Bahdanau attention, together with the lookup of each row's demo chunk, as one
//! differentiable burn operation, forward and backward written by hand on host memory.
//!
//! Why hand-written: composed from burn operations, attention over a learner minibatch first
//! copies each row's chunk encoding out to `[rows, L, H]` (a select, whose backward is a
//! scatter-add), then runs a dozen element-wise passes over those copies (the broadcast add,
//! the `exp` inside tanh, its clamp and reciprocal, the product with v, softmax, the weighted
//! sum), each a tensor of its own with an autodiff node, and the backward pass as many again.
//! Here one row at a time reads its chunk's keys and values in place, its `[L, H]` energies
//! stay in cache from the tanh to the context, and the backward pass accumulates the chunks'
//! gradients directly.
//!
//! The operation is a burn backend extension: flex and ndarray run [`forward`] directly, and
//! their autodiff wrappers also register [`AttentionBackward`].

use std::sync::Arc;

#[cfg(feature = "flex")]
use burn::backend::Flex;
#[cfg(feature = "ndarray")]
use burn::backend::NdArray;
use burn::backend::{
    Autodiff, AutodiffBackend, Backend, TensorMetadata,
    autodiff::{
        NodeId,
        checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
        grads::Gradients,
        ops::{Backward, Ops, OpsKind},
    },
    backend_extension,
    tensor::FloatTensor,
};
use burn::tensor::TensorData;

use crate::host::{Host, HostRead, exp, tanh};

/// Which demo chunk each row attends over: row r reads chunk `index[r]` of the encodings.
/// A constant: no gradient flows into it.
#[derive(Clone, Debug)]
pub(crate) struct ChunkIndex(Arc<[u32]>);

impl ChunkIndex {
    /// Rows reading the given chunks (rows may share one).
    pub fn new(index: Vec<u32>) -> ChunkIndex {
        ChunkIndex(index.into())
    }

    /// Row r reading chunk r, for `n` rows.
    pub fn identity(n: usize) -> ChunkIndex {
        let n = u32::try_from(n).expect("chunk count fits u32");
        ChunkIndex((0..n).collect())
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// The chunk row `row` reads.
    pub fn chunk(&self, row: usize) -> usize {
        self.0[row] as usize
    }
}

/// Bahdanau attention as a backend operation (see the module documentation).
#[backend_extension(Autodiff, Flex: cfg(feature = "flex"), NdArray: cfg(feature = "ndarray"))]
pub(crate) trait AttentionOps: Backend {
    /// The context `[rows, H]` and weights α `[rows, L]` of every row of `query` `[rows, H]`
    /// over its chunk of `keys` and `values`, with `v` `[H, 1]` (the equations at
    /// [`crate::attention::bahdanau`]). Keys and values are `[L, n, H]`, position-major as
    /// the demo GRU produces them, so that neither they nor their gradients are transposed.
    /// The weights carry no gradient.
    fn bahdanau_attention(
        keys: FloatTensor<Self>,
        values: FloatTensor<Self>,
        query: FloatTensor<Self>,
        v: FloatTensor<Self>,
        chunks: ChunkIndex,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

#[cfg(feature = "flex")]
impl AttentionOps for Flex {
    fn bahdanau_attention(
        keys: FloatTensor<Self>,
        values: FloatTensor<Self>,
        query: FloatTensor<Self>,
        v: FloatTensor<Self>,
        chunks: ChunkIndex,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (context, alpha, _) = forward::<Self>((keys, values, query, v), chunks, false);
        (context, alpha)
    }
}

#[cfg(feature = "ndarray")]
impl AttentionOps for NdArray {
    fn bahdanau_attention(
        keys: FloatTensor<Self>,
        values: FloatTensor<Self>,
        query: FloatTensor<Self>,
        v: FloatTensor<Self>,
        chunks: ChunkIndex,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let (context, alpha, _) = forward::<Self>((keys, values, query, v), chunks, false);
        (context, alpha)
    }
}

impl<B: HostRead, C: CheckpointStrategy> AttentionOps for Autodiff<B, C> {
    fn bahdanau_attention(
        keys: FloatTensor<Self>,
        values: FloatTensor<Self>,
        query: FloatTensor<Self>,
        v: FloatTensor<Self>,
        chunks: ChunkIndex,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let nodes = [keys.node(), values.node(), query.node(), v.node()];
        let inner = (
            keys.into_primitive(),
            values.into_primitive(),
            query.into_primitive(),
            v.into_primitive(),
        );
        match AttentionBackward
            .prepare::<C>(nodes)
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (context, alpha, trace) = forward::<B>(inner, chunks, true);
                (
                    prep.finish(Arc::new(trace), context),
                    Self::from_inner(alpha),
                )
            }
            OpsKind::UnTracked(prep) => {
                let (context, alpha, _) = forward::<B>(inner, chunks, false);
                (prep.finish(context), Self::from_inner(alpha))
            }
        }
    }
}

/// Rows, chunks, demo positions and hidden width.
#[derive(Clone, Copy, Debug)]
struct Dims {
    rows: usize,
    n: usize,
    l: usize,
    h: usize,
}

/// What the backward pass needs from a forward pass.
#[derive(Debug)]
struct Trace {
    dims: Dims,
    chunks: ChunkIndex,
    /// `[L, n, H]`.
    values: Host,
    /// `[H]`.
    v: Host,
    /// `[rows, L]`.
    alpha: Vec<f32>,
    /// tanh(K_i + q) of every row, `[rows, L, H]`: kept rather than recomputed, since writing
    /// and reading them back costs less than a second pass of tanh. Empty when no backward
    /// pass will run.
    energy: Vec<f32>,
}

/// The four inputs' gradients, each laid out as its input; `None` where not asked for.
struct InputGrads {
    keys: Option<Vec<f32>>,
    values: Option<Vec<f32>>,
    query: Option<Vec<f32>>,
    v: Option<Vec<f32>>,
}

/// Σ a_i·b_i in eight independent partial sums, so that the loop vectorises (a single running
/// sum is a chain the compiler may not reorder).
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = a8
        .remainder()
        .iter()
        .zip(b8.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0f32; 8];
    for (x, y) in a8.zip(b8) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// y ← y + s·x.
#[inline(always)]
fn axpy(s: f32, x: &[f32], y: &mut [f32]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += s * x);
}

/// Runs attention on the host and returns the context and weights as tensors of `B`, with
/// the trace the backward pass reads (its energies only when `keep_energy`).
fn forward<B: HostRead>(
    (keys, values, query, v): (
        FloatTensor<B>,
        FloatTensor<B>,
        FloatTensor<B>,
        FloatTensor<B>,
    ),
    chunks: ChunkIndex,
    keep_energy: bool,
) -> (FloatTensor<B>, FloatTensor<B>, Trace) {
    let device = query.device();
    let [l, n, h] = keys.shape().dims::<3>();
    let rows = query.shape().dims::<2>()[0];
    let mut trace = Trace {
        dims: Dims { rows, n, l, h },
        chunks,
        values: B::host(values),
        v: B::host(v),
        alpha: vec![0.0; rows * l],
        energy: Vec::new(),
    };
    let context = trace.run(B::host(keys).f32s(), B::host(query).f32s(), keep_energy);
    let context = B::float_from_data(TensorData::new(context, [rows, h]), &device);
    let alpha = B::float_from_data(TensorData::new(trace.alpha.clone(), [rows, l]), &device);
    (context, alpha, trace)
}

impl Dims {
    /// Where position i of chunk c lies in a position-major `[L, n, H]` tensor.
    fn at(self, i: usize, c: usize) -> std::ops::Range<usize> {
        let start = (i * self.n + c) * self.h;
        start..start + self.h
    }
}

impl Trace {
    /// Appendix E's attention for every row r, with K_i, V_i the key and value of position i
    /// of chunk `idx[r]` and q = `query[r]`:
    /// e_i = tanh(K_i + q), score_i = e_i·v, α = softmax(score), c = Σ_i α_i V_i.
    /// Fills `alpha` (and `energy` when `keep_energy`) and returns the contexts `[rows, H]`.
    fn run(&mut self, keys: &[f32], query: &[f32], keep_energy: bool) -> Vec<f32> {
        let dims = self.dims;
        let Dims { rows, n, l, h } = dims;
        let lh = l * h;
        assert_eq!(keys.len(), n * lh, "keys must be [L, n, H]");
        assert_eq!(self.values.f32s().len(), n * lh, "values must be [L, n, H]");
        assert_eq!(query.len(), rows * h, "query must be [rows, H]");
        assert_eq!(self.v.f32s().len(), h, "v must be [H, 1]");
        assert_eq!(self.chunks.len(), rows, "one chunk index per row");
        assert!(
            (0..rows).all(|r| self.chunks.chunk(r) < n),
            "chunk index out of range"
        );
        let (values, v) = (self.values.f32s(), self.v.f32s());
        let mut scratch = vec![0.0f32; lh];
        if keep_energy {
            self.energy.reserve_exact(rows * lh);
        }
        let mut context = vec![0.0f32; rows * h];
        for (r, (q, ctx)) in query
            .chunks_exact(h)
            .zip(context.chunks_exact_mut(h))
            .enumerate()
        {
            let c = self.chunks.chunk(r);
            // Kept energies grow row by row: zeroing one row's worth while it is in cache
            // costs less than zeroing all of them up front.
            let energy = if keep_energy {
                let start = self.energy.len();
                self.energy.resize(start + lh, 0.0);
                &mut self.energy[start..]
            } else {
                &mut scratch[..]
            };
            let alpha = &mut self.alpha[r * l..(r + 1) * l];
            for (i, (e, score)) in energy.chunks_exact_mut(h).zip(alpha.iter_mut()).enumerate() {
                e.iter_mut()
                    .zip(&keys[dims.at(i, c)])
                    .zip(q)
                    .for_each(|((e, k), q)| *e = tanh(k + q));
                *score = dot(e, v);
            }
            let max = alpha.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            alpha.iter_mut().for_each(|a| *a = exp(*a - max));
            let total: f32 = alpha.iter().sum();
            alpha.iter_mut().for_each(|a| *a /= total);
            for (i, &a) in alpha.iter().enumerate() {
                axpy(a, &values[dims.at(i, c)], ctx);
            }
        }
        context
    }

    /// The gradients from `d_context` `[rows, H]`, row by row (g = `d_context[r]`):
    /// dα_i = g·V_i, d_score_i = α_i (dα_i − Σ_k α_k dα_k),
    /// d_e_i = d_score_i v, d_a_i = d_e_i ⊙ (1 − e_i²) for a_i = K_i + q;
    /// d_q = Σ_i d_a_i, d_v = Σ_rows Σ_i d_score_i e_i, and each chunk's d_K_i = Σ d_a_i and
    /// d_V_i = Σ α_i g over the rows that read it.
    fn backward(&self, d_context: &[f32], want: [bool; 4]) -> InputGrads {
        let dims = self.dims;
        let Dims { rows, n, l, h } = dims;
        let lh = l * h;
        assert_eq!(
            d_context.len(),
            rows * h,
            "context gradient must be [rows, H]"
        );
        assert_eq!(
            self.energy.len(),
            rows * lh,
            "the forward pass kept the energies"
        );
        let [want_keys, want_values, want_query, want_v] = want;
        let (values, v) = (self.values.f32s(), self.v.f32s());
        let mut d_keys = vec![0.0f32; if want_keys { n * lh } else { 0 }];
        let mut d_values = vec![0.0f32; if want_values { n * lh } else { 0 }];
        let mut d_query = vec![0.0f32; rows * h];
        let mut d_v = vec![0.0f32; h];
        let mut d_alpha = vec![0.0f32; l];
        for (r, (g, d_q)) in d_context
            .chunks_exact(h)
            .zip(d_query.chunks_exact_mut(h))
            .enumerate()
        {
            let c = self.chunks.chunk(r);
            let alpha = &self.alpha[r * l..(r + 1) * l];
            let energy = &self.energy[r * lh..(r + 1) * lh];
            for (i, da) in d_alpha.iter_mut().enumerate() {
                *da = dot(g, &values[dims.at(i, c)]);
            }
            if want_values {
                for (i, &a) in alpha.iter().enumerate() {
                    axpy(a, g, &mut d_values[dims.at(i, c)]);
                }
            }
            let mean: f32 = alpha.iter().zip(&d_alpha).map(|(a, da)| a * da).sum();
            for (i, ((&a, &da), e)) in alpha
                .iter()
                .zip(&d_alpha)
                .zip(energy.chunks_exact(h))
                .enumerate()
            {
                let d_score = a * (da - mean);
                axpy(d_score, e, &mut d_v);
                if want_keys {
                    let d_k = &mut d_keys[dims.at(i, c)];
                    for (((d_k, d_q), e), v) in d_k.iter_mut().zip(d_q.iter_mut()).zip(e).zip(v) {
                        let d_a = d_score * v * (1.0 - e * e);
                        *d_k += d_a;
                        *d_q += d_a;
                    }
                } else {
                    for ((d_q, e), v) in d_q.iter_mut().zip(e).zip(v) {
                        *d_q += d_score * v * (1.0 - e * e);
                    }
                }
            }
        }
        InputGrads {
            keys: want_keys.then_some(d_keys),
            values: want_values.then_some(d_values),
            query: want_query.then_some(d_query),
            v: want_v.then_some(d_v),
        }
    }
}

/// The autodiff step of [`AttentionOps::bahdanau_attention`]: parents keys, values, query, v.
#[derive(Debug)]
struct AttentionBackward;

impl<B: HostRead> Backward<B, 4> for AttentionBackward {
    type State = Arc<Trace>;

    fn backward(
        self,
        ops: Ops<Self::State, 4>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let grad = grads.consume::<B>(&ops.node);
        let device = grad.device();
        let trace = ops.state;
        let parents = ops.parents.map(|parent| parent.map(|node| node.id));
        let g = trace.backward(B::host(grad).f32s(), parents.map(|p| p.is_some()));
        let Dims { rows, n, l, h } = trace.dims;
        let [keys, values, query, v] = parents;
        let mut register = |id: Option<NodeId>, values: Option<Vec<f32>>, shape: Vec<usize>| {
            if let (Some(id), Some(values)) = (id, values) {
                let tensor = B::float_from_data(TensorData::new(values, shape), &device);
                grads.register::<B>(id, tensor);
            }
        };
        register(keys, g.keys, vec![l, n, h]);
        register(values, g.values, vec![l, n, h]);
        register(query, g.query, vec![rows, h]);
        register(v, g.v, vec![h, 1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{act, attention::bahdanau};
    use burn::tensor::{Device, Int, Tensor, activation::softmax};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Attention composed from burn operations over selected copies of each row's chunk: the
    /// form the kernel replaces, here as the reference. Keys and values are `[L, n, H]`.
    fn composed(
        keys: Tensor<3>,
        values: Tensor<3>,
        chunks: &[u32],
        query: Tensor<2>,
        v: Tensor<2>,
    ) -> (Tensor<2>, Tensor<2>) {
        let [l, n, h] = keys.dims();
        let rows = chunks.len();
        let device = keys.device();
        let index: Vec<i32> = chunks.iter().map(|&c| c as i32).collect();
        let index = Tensor::<1, Int>::from_data(TensorData::new(index, [rows]), &device);
        let select = |t: Tensor<3>| {
            t.swap_dims(0, 1)
                .reshape([n, l * h])
                .select(0, index.clone())
                .reshape([rows, l, h])
        };
        let (keys, values) = (select(keys), select(values));
        let energy = act::tanh(keys + query.unsqueeze_dim::<3>(1));
        let scores = energy.reshape([rows * l, h]).matmul(v).reshape([rows, l]);
        let alpha = softmax(scores, 1);
        let context = (alpha.clone().unsqueeze_dim::<3>(2) * values)
            .sum_dim(1)
            .reshape([rows, h]);
        (context, alpha)
    }

    struct Case {
        n: usize,
        l: usize,
        h: usize,
        chunks: Vec<u32>,
        keys: Vec<f32>,
        values: Vec<f32>,
        query: Vec<f32>,
        v: Vec<f32>,
        /// Weights of the test loss Σ context ⊙ w.
        w: Vec<f32>,
    }

    /// Random inputs whose rows read the chunks in a shuffled order, most of them more than
    /// once; one chunk is read by no row.
    fn case(rows: usize, n: usize, l: usize, h: usize, seed: u64) -> Case {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let chunks = (0..rows)
            .map(|_| rng.random_range(0..(n - 1) as u32))
            .collect();
        let mut u = |len: usize, s: f32| -> Vec<f32> {
            (0..len).map(|_| rng.random_range(-s..s)).collect()
        };
        Case {
            n,
            l,
            h,
            chunks,
            keys: u(n * l * h, 2.0),
            values: u(n * l * h, 1.0),
            query: u(rows * h, 1.0),
            v: u(h, 3.0 / (h as f32).sqrt()),
            w: u(rows * h, 1.0),
        }
    }

    struct Leaves {
        keys: Tensor<3>,
        values: Tensor<3>,
        query: Tensor<2>,
        v: Tensor<2>,
    }

    impl Case {
        fn rows(&self) -> usize {
            self.chunks.len()
        }

        fn leaves(&self, device: &Device, grad: bool) -> Leaves {
            fn leaf<const D: usize>(v: &[f32], s: [usize; D], d: &Device, g: bool) -> Tensor<D> {
                let t = Tensor::<D>::from_data(TensorData::new(v.to_vec(), s), d);
                if g { t.require_grad() } else { t }
            }
            let (n, l, h) = (self.n, self.l, self.h);
            Leaves {
                keys: leaf(&self.keys, [l, n, h], device, grad),
                values: leaf(&self.values, [l, n, h], device, grad),
                query: leaf(&self.query, [self.rows(), h], device, grad),
                v: leaf(&self.v, [h, 1], device, grad),
            }
        }

        /// Context and weights from the kernel or the composed reference; keys and values go
        /// through a product first, so that gradients have an upstream graph to reach.
        fn attend(&self, l: &Leaves, kernel: bool) -> (Tensor<2>, Tensor<2>) {
            let through = |t: &Tensor<3>| t.clone() * 1.5;
            let (keys, values) = (through(&l.keys), through(&l.values));
            if kernel {
                bahdanau(
                    keys,
                    values,
                    &ChunkIndex::new(self.chunks.clone()),
                    l.query.clone(),
                    l.v.clone(),
                )
            } else {
                composed(keys, values, &self.chunks, l.query.clone(), l.v.clone())
            }
        }
    }

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    /// Largest |a − b| over the largest |b| (at least 1).
    fn relative_error(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        a.iter()
            .zip(b)
            .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
            / scale
    }

    #[test]
    fn forward_matches_the_composed_attention() {
        for (rows, n, l, h, seed) in [(13, 4, 11, 8, 1), (40, 6, 11, 128, 2), (1, 2, 3, 5, 3)] {
            let c = case(rows, n, l, h, seed);
            for device in [crate::backend::device(), crate::backend::autodiff_device()] {
                let leaves = c.leaves(&device, false);
                let (kc, ka) = c.attend(&leaves, true);
                let (rc, ra) = c.attend(&leaves, false);
                assert_eq!((kc.dims(), ka.dims()), ([rows, h], [rows, l]));
                for (what, k, r) in [("context", kc, rc), ("alpha", ka, ra)] {
                    for (i, (x, y)) in values(k).iter().zip(&values(r)).enumerate() {
                        assert!(
                            (x - y).abs() < 1e-5,
                            "{rows}×{l}×{h} {what}[{i}]: {x} vs {y}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn gradients_match_the_composed_attention() {
        for (rows, n, l, h, seed) in [(13, 4, 11, 8, 4), (40, 6, 11, 128, 5)] {
            let c = case(rows, n, l, h, seed);
            let device = crate::backend::autodiff_device();
            let w = Tensor::<2>::from_data(TensorData::new(c.w.clone(), [rows, h]), &device);
            let grads = |kernel: bool| {
                let leaves = c.leaves(&device, true);
                let loss = (c.attend(&leaves, kernel).0 * w.clone()).sum();
                let g = loss.backward();
                let g2 = |p: &Tensor<2>| values(p.grad(&g).expect("a gradient"));
                let g3 = |p: &Tensor<3>| values(p.grad(&g).expect("a gradient"));
                [
                    ("keys", g3(&leaves.keys)),
                    ("values", g3(&leaves.values)),
                    ("query", g2(&leaves.query)),
                    ("v", g2(&leaves.v)),
                ]
            };
            let (kernel, reference) = (grads(true), grads(false));
            for ((name, k), (_, r)) in kernel.iter().zip(&reference) {
                assert!(r.iter().any(|v| v.abs() > 1e-3), "{name}: gradient is zero");
                let e = relative_error(k, r);
                assert!(e < 1e-4, "{rows}×{l}×{h} d{name}: relative error {e}");
            }
            // The chunk no row reads gets a zero gradient.
            let dims = Dims { rows, n, l, h };
            for i in 0..l {
                assert!(kernel[0].1[dims.at(i, n - 1)].iter().all(|&x| x == 0.0));
                assert!(kernel[1].1[dims.at(i, n - 1)].iter().all(|&x| x == 0.0));
            }
        }
    }

    /// Only the inputs that require a gradient get one.
    #[test]
    fn constant_inputs_get_no_gradient() {
        let c = case(6, 3, 4, 8, 6);
        let device = crate::backend::autodiff_device();
        let mut l = c.leaves(&device, false);
        l.values = l.values.require_grad();
        let g = c.attend(&l, true).0.sum().backward();
        assert!(l.values.grad(&g).is_some());
        assert!(l.keys.grad(&g).is_none() && l.query.grad(&g).is_none() && l.v.grad(&g).is_none());
    }

    #[test]
    fn dot_matches_the_sum() {
        let a: Vec<f32> = (0..21).map(|i| i as f32 * 0.25 - 2.0).collect();
        let b: Vec<f32> = (0..21).map(|i| 1.0 - i as f32 * 0.125).collect();
        let expected: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - expected).abs() < 1e-5);
    }
}
