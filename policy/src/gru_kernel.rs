//! The GRU recurrence over a whole sequence as one differentiable burn operation, forward and
//! backward (backpropagation through time) written by hand on host memory.
//!
//! Why hand-written: burn's own GRU runs a sequence from one initial state and cannot zero the
//! state in the middle of it, which the agent GRU needs at every episode start and demo-chunk
//! switch; and composed from burn operations, one step costs some forty small operations, each
//! with its own autodiff node, whose fixed overhead dwarfs the arithmetic on these small
//! tensors. Here a whole sequence is one node: the inputs are read to the host once, every step
//! runs on plain slices with one matrix product (single-threaded `sgemm`: each gradient shard
//! already has a thread of its own), and the backward pass walks the steps in reverse with the
//! values the forward pass kept.
//!
//! The operation is a burn backend extension: flex and ndarray run [`forward`] directly, and
//! their autodiff wrappers also register [`GruBackward`].

use std::sync::Arc;

#[cfg(feature = "flex")]
use burn::backend::Flex;
#[cfg(feature = "ndarray")]
use burn::backend::NdArray;
use burn::backend::{
    Autodiff, Backend, Dispatch, TensorMetadata,
    autodiff::{
        NodeId,
        checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
        grads::Gradients,
        ops::{Backward, Ops, OpsKind},
    },
    backend_extension,
    tensor::FloatTensor,
};
use burn::tensor::{Tensor, TensorData};

use crate::host::{Host, HostRead, exp, tanh};

/// Per-step state resets of `b` sequences over `t` steps: before step t every state is
/// multiplied by its sequence's factor (0 to reset, 1 to keep), or left alone when the step has
/// none. Constants: no gradient flows into them.
#[derive(Clone, Debug)]
pub(crate) struct Resets(Arc<[Option<Box<[f32]>>]>);

impl Resets {
    /// `t` steps without a reset.
    pub fn none(t: usize) -> Resets {
        Resets((0..t).map(|_| None).collect())
    }

    /// Resets from per-step factors, each `None` or one factor per sequence.
    pub fn new(steps: Vec<Option<Vec<f32>>>) -> Resets {
        Resets(
            steps
                .into_iter()
                .map(|s| s.map(Vec::into_boxed_slice))
                .collect(),
        )
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// The factors before step `t`, or `None` where no sequence resets there.
    pub fn step(&self, t: usize) -> Option<&[f32]> {
        self.0[t].as_deref()
    }
}

/// The GRU recurrence as a backend operation (see the module documentation).
#[backend_extension(Autodiff, Flex: cfg(feature = "flex"), NdArray: cfg(feature = "ndarray"))]
pub(crate) trait GruOps: Backend {
    /// States after every step, `[T·B, H]` time-major (row t·B + b), from input-side gate
    /// pre-activations `gx` `[T·B, 3H]`, initial states `h0` `[B, H]`, recurrent weights `wh`
    /// `[H, 3H]` and bias `bh` `[1, 3H]`, with `keep` applied before each step.
    fn gru_sequence(
        gx: FloatTensor<Self>,
        h0: FloatTensor<Self>,
        wh: FloatTensor<Self>,
        bh: FloatTensor<Self>,
        keep: Resets,
    ) -> FloatTensor<Self>;
}

#[cfg(feature = "flex")]
impl GruOps for Flex {
    fn gru_sequence(
        gx: FloatTensor<Self>,
        h0: FloatTensor<Self>,
        wh: FloatTensor<Self>,
        bh: FloatTensor<Self>,
        keep: Resets,
    ) -> FloatTensor<Self> {
        forward::<Self>(gx, h0, wh, bh, keep).0
    }
}

#[cfg(feature = "ndarray")]
impl GruOps for NdArray {
    fn gru_sequence(
        gx: FloatTensor<Self>,
        h0: FloatTensor<Self>,
        wh: FloatTensor<Self>,
        bh: FloatTensor<Self>,
        keep: Resets,
    ) -> FloatTensor<Self> {
        forward::<Self>(gx, h0, wh, bh, keep).0
    }
}

impl<B: HostRead, C: CheckpointStrategy> GruOps for Autodiff<B, C> {
    fn gru_sequence(
        gx: FloatTensor<Self>,
        h0: FloatTensor<Self>,
        wh: FloatTensor<Self>,
        bh: FloatTensor<Self>,
        keep: Resets,
    ) -> FloatTensor<Self> {
        let nodes = [gx.node(), h0.node(), wh.node(), bh.node()];
        let inner = (
            gx.into_primitive(),
            h0.into_primitive(),
            wh.into_primitive(),
            bh.into_primitive(),
        );
        let run = |(gx, h0, wh, bh)| forward::<B>(gx, h0, wh, bh, keep);
        match GruBackward.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (states, trace) = run(inner);
                prep.finish(Arc::new(trace), states)
            }
            OpsKind::UnTracked(prep) => prep.finish(run(inner).0),
        }
    }
}

/// The GRU over a whole sequence (see [`GruOps::gru_sequence`]) on any backend's tensors,
/// differentiable when they are: this kernel on the CPU backend, the same equations composed
/// from burn operations ([`crate::composed::gru_sequence`]) on a device.
pub(crate) fn gru_sequence(
    gx: Tensor<2>,
    h0: Tensor<2>,
    wh: Tensor<2>,
    bh: Tensor<2>,
    keep: Resets,
) -> Tensor<2> {
    if !crate::backend::on_host(&gx.device()) {
        return crate::composed::gru_sequence(gx, h0, wh, bh, &keep);
    }
    Tensor::from_dispatch(<Dispatch as GruOps>::gru_sequence(
        gx.into_dispatch(),
        h0.into_dispatch(),
        wh.into_dispatch(),
        bh.into_dispatch(),
        keep,
    ))
}

/// Runs the recurrence on the host and returns the states as a tensor of `B` along with what
/// the backward pass needs.
fn forward<B: HostRead>(
    gx: FloatTensor<B>,
    h0: FloatTensor<B>,
    wh: FloatTensor<B>,
    bh: FloatTensor<B>,
    keep: Resets,
) -> (FloatTensor<B>, Trace) {
    let device = gx.device();
    let [b, h] = h0.shape().dims::<2>();
    let mut trace = Trace::run(
        Dims {
            t: keep.len(),
            b,
            h,
        },
        B::host(gx).f32s(),
        B::host(h0).f32s(),
        B::host(wh),
        B::host(bh).f32s(),
        keep,
    );
    let states = std::mem::take(&mut trace.states);
    let states = B::float_from_data(TensorData::new(states, [trace.dims.rows(), h]), &device);
    (states, trace)
}

/// Sequence length, batch and hidden width.
#[derive(Clone, Copy, Debug)]
struct Dims {
    t: usize,
    b: usize,
    h: usize,
}

impl Dims {
    fn rows(self) -> usize {
        self.t * self.b
    }
}

/// A forward pass's inputs and intermediate values, all `[T·B, H]` time-major unless noted.
#[derive(Debug)]
struct Trace {
    dims: Dims,
    /// `[H, 3H]`.
    wh: Host,
    keep: Resets,
    /// The state entering each step, after its reset.
    h_prev: Vec<f32>,
    r: Vec<f32>,
    z: Vec<f32>,
    n: Vec<f32>,
    /// The recurrent candidate pre-activation h·W_hn + b_hn, which r scales.
    gh_n: Vec<f32>,
    /// The states after each step: the operation's output, moved out of the trace once the
    /// forward pass is done (the backward pass does not read it).
    states: Vec<f32>,
}

/// Gradients of the four inputs, each laid out as its input; those of `wh` and `bh` only when
/// asked for.
struct InputGrads {
    gx: Vec<f32>,
    h0: Vec<f32>,
    wh: Option<Vec<f32>>,
    bh: Option<Vec<f32>>,
}

/// σ(x) = 1 / (1 + e^−x).
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// The r, z and n thirds of a `[3H]` gate row.
fn thirds(row: &[f32], h: usize) -> (&[f32], &[f32], &[f32]) {
    let (r, zn) = row[..3 * h].split_at(h);
    let (z, n) = zn.split_at(h);
    (r, z, n)
}

/// [`thirds`] of a mutable row.
fn thirds_mut(row: &mut [f32], h: usize) -> (&mut [f32], &mut [f32], &mut [f32]) {
    let (r, zn) = row[..3 * h].split_at_mut(h);
    let (z, n) = zn.split_at_mut(h);
    (r, z, n)
}

impl Trace {
    /// The GRU equations, step by step for t = 0..T:
    /// h̃ = h ⊙ keep_t, gh = h̃·W_h + b_h,
    /// r = σ(gx_r + gh_r), z = σ(gx_z + gh_z), n = tanh(gx_n + r ⊙ gh_n),
    /// h' = (1 − z) ⊙ n + z ⊙ h̃ (computed as n + z ⊙ (h̃ − n)).
    fn run(dims: Dims, gx: &[f32], h0: &[f32], wh: Host, bh: &[f32], keep: Resets) -> Trace {
        let Dims { t, b, h } = dims;
        let (rows, g3) = (dims.rows(), 3 * h);
        assert_eq!(gx.len(), rows * g3, "gx must be [T·B, 3H]");
        assert_eq!(h0.len(), b * h, "h0 must be [B, H]");
        assert_eq!(wh.f32s().len(), h * g3, "wh must be [H, 3H]");
        assert_eq!(bh.len(), g3, "bh must be [1, 3H]");
        assert!(
            (0..t).all(|s| keep.step(s).is_none_or(|k| k.len() == b)),
            "keep holds one factor per sequence"
        );
        let zeros = || vec![0.0f32; rows * h];
        let mut tr = Trace {
            dims,
            wh,
            keep,
            h_prev: zeros(),
            r: zeros(),
            z: zeros(),
            n: zeros(),
            gh_n: zeros(),
            states: zeros(),
        };
        let mut gh = vec![0.0f32; b * g3];
        for step in 0..t {
            let start = step * b * h;
            let h_prev = &mut tr.h_prev[start..start + b * h];
            if step == 0 {
                h_prev.copy_from_slice(h0);
            } else {
                h_prev.copy_from_slice(&tr.states[start - b * h..start]);
            }
            if let Some(keep) = tr.keep.step(step) {
                for (row, &k) in h_prev.chunks_exact_mut(h).zip(keep) {
                    row.iter_mut().for_each(|v| *v *= k);
                }
            }
            for row in gh.chunks_exact_mut(g3) {
                row.copy_from_slice(bh);
            }
            gemm(
                [b, h, g3],
                (&*h_prev, h, 1),
                (tr.wh.f32s(), g3, 1),
                1.0,
                &mut gh,
            );
            for seq in 0..b {
                let row = step * b + seq;
                let (gx_r, gx_z, gx_n) = thirds(&gx[row * g3..], h);
                let (ghr, ghz, ghn) = thirds(&gh[seq * g3..], h);
                let out = row * h..(row + 1) * h;
                let (hp, r, z, n, gh_n, s) = (
                    &tr.h_prev[out.clone()],
                    &mut tr.r[out.clone()],
                    &mut tr.z[out.clone()],
                    &mut tr.n[out.clone()],
                    &mut tr.gh_n[out.clone()],
                    &mut tr.states[out],
                );
                for j in 0..h {
                    let rj = sigmoid(gx_r[j] + ghr[j]);
                    let zj = sigmoid(gx_z[j] + ghz[j]);
                    let nj = tanh(gx_n[j] + rj * ghn[j]);
                    r[j] = rj;
                    z[j] = zj;
                    n[j] = nj;
                    gh_n[j] = ghn[j];
                    s[j] = nj + zj * (hp[j] - nj);
                }
            }
        }
        tr
    }

    /// Backpropagation through time from `d_states` `[T·B, H]`, the loss's gradient with
    /// respect to the states. With δ the gradient reaching h' (from the loss at this step and
    /// from step t + 1), in reverse over t:
    /// dn = δ ⊙ (1 − z), dz = δ ⊙ (h̃ − n),
    /// da_n = dn ⊙ (1 − n²), da_z = dz ⊙ z(1 − z), da_r = da_n ⊙ gh_n ⊙ r(1 − r);
    /// d_gx = [da_r, da_z, da_n], d_gh = [da_r, da_z, r ⊙ da_n];
    /// dh̃ = δ ⊙ z + d_gh·W_hᵀ, and the δ of step t − 1 is dh̃ ⊙ keep_t (d_h0 after t = 0).
    /// Over all steps at once: d_W_h = Σ_t h̃_tᵀ·d_gh_t, d_b_h = Σ_rows d_gh.
    fn backward(&self, d_states: &[f32], want_wh: bool, want_bh: bool) -> InputGrads {
        let Dims { t, b, h } = self.dims;
        let (rows, g3) = (self.dims.rows(), 3 * h);
        assert_eq!(d_states.len(), rows * h, "state gradient must be [T·B, H]");
        let mut d_gx = vec![0.0f32; rows * g3];
        let mut d_gh = vec![0.0f32; rows * g3];
        let mut delta = vec![0.0f32; b * h];
        for step in (0..t).rev() {
            for seq in 0..b {
                let row = step * b + seq;
                let at = row * h..(row + 1) * h;
                let (hp, r, z, n, gh_n, ds) = (
                    &self.h_prev[at.clone()],
                    &self.r[at.clone()],
                    &self.z[at.clone()],
                    &self.n[at.clone()],
                    &self.gh_n[at.clone()],
                    &d_states[at],
                );
                let (dx_r, dx_z, dx_n) = thirds_mut(&mut d_gx[row * g3..], h);
                let (dh_r, dh_z, dh_n) = thirds_mut(&mut d_gh[row * g3..], h);
                let delta = &mut delta[seq * h..(seq + 1) * h];
                for j in 0..h {
                    let d = delta[j] + ds[j];
                    let (rj, zj, nj) = (r[j], z[j], n[j]);
                    let da_n = d * (1.0 - zj) * (1.0 - nj * nj);
                    let da_z = d * (hp[j] - nj) * zj * (1.0 - zj);
                    let da_r = da_n * gh_n[j] * rj * (1.0 - rj);
                    dx_r[j] = da_r;
                    dx_z[j] = da_z;
                    dx_n[j] = da_n;
                    dh_r[j] = da_r;
                    dh_z[j] = da_z;
                    dh_n[j] = rj * da_n;
                    delta[j] = d * zj;
                }
            }
            // δ += d_gh_t·W_hᵀ: W_h is [H, 3H], so its transpose has strides (1, 3H).
            gemm(
                [b, g3, h],
                (&d_gh[step * b * g3..(step + 1) * b * g3], g3, 1),
                (self.wh.f32s(), 1, g3),
                1.0,
                &mut delta,
            );
            if let Some(keep) = self.keep.step(step) {
                for (row, &k) in delta.chunks_exact_mut(h).zip(keep) {
                    row.iter_mut().for_each(|v| *v *= k);
                }
            }
        }
        let d_wh = want_wh.then(|| {
            let mut d_wh = vec![0.0f32; h * g3];
            // h̃ᵀ of the stored [T·B, H] has strides (1, H).
            gemm(
                [h, rows, g3],
                (&self.h_prev, 1, h),
                (&d_gh, g3, 1),
                0.0,
                &mut d_wh,
            );
            d_wh
        });
        let d_bh = want_bh.then(|| {
            let mut d_bh = vec![0.0f32; g3];
            for row in d_gh.chunks_exact(g3) {
                d_bh.iter_mut().zip(row).for_each(|(s, v)| *s += v);
            }
            d_bh
        });
        InputGrads {
            gx: d_gx,
            h0: delta,
            wh: d_wh,
            bh: d_bh,
        }
    }
}

/// Below this many rows of `a`, [`gemm`] multiplies row by row itself: sgemm packs all of `b`
/// and works in tiles of many rows, which for an actor's single state cost several times the
/// product.
const SMALL_GEMM_ROWS: usize = 4;

/// c ← a·b + beta·c (beta 0 or 1), with c `[m, n]` row-major and a `[m, k]`, b `[k, n]` given
/// as slices with (row stride, column stride), so that a transpose is a swap of strides.
fn gemm(
    [m, k, n]: [usize; 3],
    (a, rsa, csa): (&[f32], usize, usize),
    (b, rsb, csb): (&[f32], usize, usize),
    beta: f32,
    c: &mut [f32],
) {
    assert!(beta == 0.0 || beta == 1.0, "gemm: beta is 0 or 1");
    let c = &mut c[..m * n];
    if m == 0 || n == 0 {
        return;
    }
    if beta == 0.0 {
        c.fill(0.0);
    }
    if k == 0 {
        return;
    }
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(last(m, k, rsa, csa) < a.len(), "gemm: a holds [m, k]");
    assert!(last(k, n, rsb, csb) < b.len(), "gemm: b holds [k, n]");
    if m < SMALL_GEMM_ROWS && csb == 1 {
        // c_i += a_ik · b_k for each row k of b: contiguous, and vectorised.
        for (i, c) in c.chunks_exact_mut(n).enumerate() {
            for kk in 0..k {
                let s = a[i * rsa + kk * csa];
                let b = &b[kk * rsb..kk * rsb + n];
                c.iter_mut().zip(b).for_each(|(c, b)| *c += s * b);
            }
        }
        return;
    }
    let stride = |s: usize| isize::try_from(s).expect("gemm: stride fits isize");
    // SAFETY: the asserts above keep every element sgemm reads inside `a` and `b`, and c is
    // exactly [m, n] with strides (n, 1), which do not alias.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            stride(rsa),
            stride(csa),
            b.as_ptr(),
            stride(rsb),
            stride(csb),
            1.0,
            c.as_mut_ptr(),
            stride(n),
            1,
        );
    }
}

/// The autodiff step of [`GruOps::gru_sequence`]: parents gx, h0, W_h, b_h.
#[derive(Debug)]
struct GruBackward;

impl<B: HostRead> Backward<B, 4> for GruBackward {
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
        let [gx, h0, wh, bh] = ops.parents.map(|parent| parent.map(|node| node.id));
        let g = trace.backward(B::host(grad).f32s(), wh.is_some(), bh.is_some());
        let Dims { b, h, .. } = trace.dims;
        let mut register = |id: Option<NodeId>, values: Option<Vec<f32>>, shape: [usize; 2]| {
            if let (Some(id), Some(values)) = (id, values) {
                let tensor = B::float_from_data(TensorData::new(values, shape), &device);
                grads.register::<B>(id, tensor);
            }
        };
        register(gx, Some(g.gx), [trace.dims.rows(), 3 * h]);
        register(h0, Some(g.h0), [b, h]);
        register(wh, g.wh, [h, 3 * h]);
        register(bh, g.bh, [1, 3 * h]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::act;
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The recurrence composed from burn operations, one step at a time: the form the kernel
    /// replaces, here as the reference.
    fn composed(
        gx: Tensor<2>,
        h0: Tensor<2>,
        wh: Tensor<2>,
        bh: Tensor<2>,
        keep: &[Option<Vec<f32>>],
    ) -> Tensor<2> {
        let [b, hidden] = h0.dims();
        let device = h0.device();
        let mut h = h0;
        let mut states = Vec::with_capacity(keep.len());
        for (step, keep) in keep.iter().enumerate() {
            if let Some(keep) = keep {
                h = h * Tensor::<2>::from_data(TensorData::new(keep.clone(), [b, 1]), &device);
            }
            let gx = gx.clone().narrow(0, step * b, b);
            let gh = h.clone().matmul(wh.clone()) + bh.clone();
            let gate = |t: &Tensor<2>, i: usize| t.clone().narrow(1, i * hidden, hidden);
            let r = act::sigmoid(gate(&gx, 0) + gate(&gh, 0));
            let z = act::sigmoid(gate(&gx, 1) + gate(&gh, 1));
            let n = act::tanh(gate(&gx, 2) + r * gate(&gh, 2));
            h = n.clone() + z * (h - n);
            states.push(h.clone());
        }
        Tensor::cat(states, 0)
    }

    #[derive(Clone)]
    struct Case {
        t: usize,
        b: usize,
        i: usize,
        h: usize,
        x: Vec<f32>,
        wx: Vec<f32>,
        bx: Vec<f32>,
        h0: Vec<f32>,
        wh: Vec<f32>,
        bh: Vec<f32>,
        keep: Vec<Option<Vec<f32>>>,
        /// Weights of the test loss Σ states ⊙ w.
        w: Vec<f32>,
    }

    /// Random inputs with resets of some sequences at some steps (and none at others).
    fn case(t: usize, b: usize, i: usize, h: usize, seed: u64) -> Case {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut u =
            |n: usize, s: f32| -> Vec<f32> { (0..n).map(|_| rng.random_range(-s..s)).collect() };
        let keep = (0..t)
            .map(|step| (step % 3 == 2).then(|| (0..b).map(|j| ((j + step) % 2) as f32).collect()))
            .collect();
        Case {
            t,
            b,
            i,
            h,
            x: u(t * b * i, 1.0),
            wx: u(i * 3 * h, 1.0),
            bx: u(3 * h, 0.5),
            h0: u(b * h, 1.0),
            wh: u(h * 3 * h, 3.0 / (h as f32).sqrt()),
            bh: u(3 * h, 0.5),
            keep,
            w: u(t * b * h, 1.0),
        }
    }

    struct Leaves {
        x: Tensor<2>,
        wx: Tensor<2>,
        bx: Tensor<2>,
        h0: Tensor<2>,
        wh: Tensor<2>,
        bh: Tensor<2>,
    }

    impl Case {
        fn leaves(&self, device: &Device, grad: bool) -> Leaves {
            let t = |v: &Vec<f32>, shape: [usize; 2]| {
                let t = Tensor::<2>::from_data(TensorData::new(v.clone(), shape), device);
                if grad { t.require_grad() } else { t }
            };
            let (rows, g3) = (self.t * self.b, 3 * self.h);
            Leaves {
                x: t(&self.x, [rows, self.i]),
                wx: t(&self.wx, [self.i, g3]),
                bx: t(&self.bx, [1, g3]),
                h0: t(&self.h0, [self.b, self.h]),
                wh: t(&self.wh, [self.h, g3]),
                bh: t(&self.bh, [1, g3]),
            }
        }

        /// The states from the kernel (or the composed reference), gx computed from x so that
        /// gradients have an upstream graph to reach.
        fn states(&self, l: &Leaves, kernel: bool) -> Tensor<2> {
            let gx = l.x.clone().matmul(l.wx.clone()) + l.bx.clone();
            if kernel {
                gru_sequence(
                    gx,
                    l.h0.clone(),
                    l.wh.clone(),
                    l.bh.clone(),
                    Resets::new(self.keep.clone()),
                )
            } else {
                composed(gx, l.h0.clone(), l.wh.clone(), l.bh.clone(), &self.keep)
            }
        }
    }

    /// Both of gemm's paths, with plain and transposed operands, against the sums written out.
    #[test]
    fn gemm_matches_the_sums() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (m, k, n) in [(1, 7, 5), (3, 4, 9), (6, 5, 3), (17, 33, 10)] {
            let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
            let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let c0: Vec<f32> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            // a stored [m, k] or as its transpose [k, m]; b likewise.
            let at: Vec<f32> = (0..k * m).map(|i| a[(i % m) * k + i / m]).collect();
            let bt: Vec<f32> = (0..n * k).map(|i| b[(i % k) * n + i / k]).collect();
            for beta in [0.0, 1.0] {
                let expected: Vec<f32> = (0..m * n)
                    .map(|i| {
                        let (r, col) = (i / n, i % n);
                        beta * c0[i] + (0..k).map(|j| a[r * k + j] * b[j * n + col]).sum::<f32>()
                    })
                    .collect();
                let operands = [
                    ((&a, k, 1), (&b, n, 1)),
                    ((&at, 1, m), (&b, n, 1)),
                    ((&a, k, 1), (&bt, 1, k)),
                ];
                for ((a, rsa, csa), (b, rsb, csb)) in operands {
                    let mut c = c0.clone();
                    gemm([m, k, n], (a, rsa, csa), (b, rsb, csb), beta, &mut c);
                    for (x, y) in c.iter().zip(&expected) {
                        assert!((x - y).abs() < 1e-5, "{m}×{k}×{n}: {x} vs {y}");
                    }
                }
            }
        }
    }

    #[test]
    fn host_sigmoid_matches_std() {
        for i in -20_000..=20_000 {
            let x = i as f32 * 0.005;
            let s = 1.0 / (1.0 + (-x).exp());
            assert!(
                (sigmoid(x) - s).abs() < 1e-6,
                "sigmoid({x}) = {}",
                sigmoid(x)
            );
        }
        assert!(sigmoid(-1e30) < 1e-38 && sigmoid(1e30) == 1.0);
    }

    fn values(t: Tensor<2>) -> Vec<f32> {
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
    fn forward_matches_the_composed_cells() {
        for (t, b, i, h, seed) in [(7, 3, 2, 5, 1), (6, 5, 3, 40, 2), (1, 1, 3, 16, 3)] {
            let c = case(t, b, i, h, seed);
            for device in [crate::backend::device(), crate::backend::autodiff_device()] {
                let l = c.leaves(&device, false);
                let kernel = values(c.states(&l, true));
                let reference = values(c.states(&l, false));
                assert_eq!(kernel.len(), t * b * h);
                for (k, (x, y)) in kernel.iter().zip(&reference).enumerate() {
                    assert!((x - y).abs() < 1e-5, "T {t} B {b} H {h} [{k}]: {x} vs {y}");
                }
            }
        }
    }

    /// A factor 0 restarts its sequence from a zero state; a factor 1 leaves the other alone.
    #[test]
    fn a_reset_restarts_from_a_zero_state() {
        let (b, i, h) = (2, 2, 6);
        let mut c = case(4, b, i, h, 4);
        c.keep = vec![None, None, Some(vec![0.0, 1.0]), None];
        let device = crate::backend::device();
        let all = values(c.states(&c.leaves(&device, false), true));
        // Sequence 0's steps 2 and 3 on their own, from a zero state.
        let tail = Case {
            t: 2,
            b: 1,
            x: [2, 3]
                .iter()
                .flat_map(|&s| c.x[s * b * i..(s * b + 1) * i].to_vec())
                .collect(),
            h0: vec![0.0; h],
            keep: vec![None, None],
            ..c.clone()
        };
        let tail = values(tail.states(&tail.leaves(&device, false), true));
        let mut no_reset = c.clone();
        no_reset.keep[2] = None;
        let without = values(no_reset.states(&no_reset.leaves(&device, false), true));
        for s in 0..2 {
            let row = (2 + s) * b;
            for j in 0..h {
                let (x, y) = (all[row * h + j], tail[s * h + j]);
                assert!((x - y).abs() < 1e-6, "step {} unit {j}: {x} vs {y}", 2 + s);
                // Sequence 1 was kept: as if there were no reset at all.
                let (x, y) = (all[(row + 1) * h + j], without[(row + 1) * h + j]);
                assert_eq!(x.to_bits(), y.to_bits(), "kept sequence changed");
            }
        }
    }

    #[test]
    fn gradients_match_the_composed_cells() {
        for (t, b, i, h, seed) in [(7, 3, 2, 5, 5), (6, 5, 3, 40, 6)] {
            let c = case(t, b, i, h, seed);
            let device = crate::backend::autodiff_device();
            let w = Tensor::<2>::from_data(TensorData::new(c.w.clone(), [t * b, h]), &device);
            let grads = |kernel: bool| {
                let l = c.leaves(&device, true);
                let loss = (c.states(&l, kernel) * w.clone()).sum();
                let g = loss.backward();
                let grad = |p: &Tensor<2>| values(p.grad(&g).expect("a gradient"));
                [
                    ("x", grad(&l.x)),
                    ("wx", grad(&l.wx)),
                    ("bx", grad(&l.bx)),
                    ("h0", grad(&l.h0)),
                    ("wh", grad(&l.wh)),
                    ("bh", grad(&l.bh)),
                ]
            };
            let (kernel, reference) = (grads(true), grads(false));
            for ((name, k), (_, r)) in kernel.iter().zip(&reference) {
                assert!(r.iter().any(|v| v.abs() > 1e-3), "{name}: gradient is zero");
                let e = relative_error(k, r);
                assert!(e < 1e-4, "T {t} B {b} H {h} d{name}: relative error {e}");
            }
        }
    }

    /// Only the inputs that require a gradient get one.
    #[test]
    fn constant_inputs_get_no_gradient() {
        let c = case(3, 2, 2, 4, 7);
        let device = crate::backend::autodiff_device();
        let mut l = c.leaves(&device, false);
        l.wh = l.wh.require_grad();
        let g = c.states(&l, true).sum().backward();
        assert!(l.wh.grad(&g).is_some());
        assert!(l.h0.grad(&g).is_none() && l.bh.grad(&g).is_none() && l.wx.grad(&g).is_none());
    }
}
