//! A GRU whose state can be reset to zero at any step of a sequence.
//!
//! burn's own GRU runs a whole sequence from one initial state; the agent GRU must restart at
//! every episode start and demo-chunk switch in the middle of a training sequence, exactly as
//! the actors did when they acted. The input side is one matrix product over all steps; the
//! recurrence is [`crate::gru_kernel`]'s hand-written operation.

use burn::tensor::Tensor;

use crate::gru_kernel::{Resets, gru_sequence};

/// Weights of one GRU. The three gates (r, z, n, in that order) are packed side by side so a
/// step costs one matrix product per input.
#[derive(Clone, Debug)]
pub(crate) struct Gru {
    /// Input weights, `[input, 3·hidden]`.
    pub wx: Tensor<2>,
    /// Input bias, `[1, 3·hidden]`.
    pub bx: Tensor<2>,
    /// Recurrent weights, `[hidden, 3·hidden]`.
    pub wh: Tensor<2>,
    /// Recurrent bias, `[1, 3·hidden]`; kept apart from `bx` because it sits inside r ⊙ (·)
    /// for the candidate gate.
    pub bh: Tensor<2>,
}

impl Gru {
    /// Input-side gate pre-activations for any number of rows at once, `[rows, 3·hidden]`.
    /// They do not depend on the state, so a whole sequence is projected in one product.
    pub fn input_gates(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.wx.clone()) + self.bx.clone()
    }

    /// The states after each of T steps of B sequences, `[T·B, hidden]` time-major (row
    /// t·B + b), from the input gates `gx` `[T·B, 3·hidden]` and initial states `h0`
    /// `[B, hidden]`, each state multiplied by its factor in `keep` before step t:
    /// r = σ(x_r + h_r), z = σ(x_z + h_z), n = tanh(x_n + r ⊙ h_n), h' = (1 − z) ⊙ n + z ⊙ h.
    pub fn sequence(&self, gx: Tensor<2>, h0: Tensor<2>, keep: &Resets) -> Tensor<2> {
        gru_sequence(gx, h0, self.wh.clone(), self.bh.clone(), keep.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn t2(v: Vec<f32>, r: usize, c: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v, [r, c]), &crate::backend::device())
    }

    /// One step against the GRU equations written out in scalars.
    #[test]
    fn step_matches_scalar_equations() {
        let (i, h) = (2usize, 3usize);
        let val = |s: usize| ((s * 7919 % 101) as f32 / 101.0) - 0.5;
        let wx: Vec<f32> = (0..i * 3 * h).map(val).collect();
        let wh: Vec<f32> = (0..h * 3 * h).map(|s| val(s + 1000)).collect();
        let bx: Vec<f32> = (0..3 * h).map(|s| val(s + 2000)).collect();
        let bh: Vec<f32> = (0..3 * h).map(|s| val(s + 3000)).collect();
        let x = [0.3f32, -0.8];
        let h0 = [0.1f32, -0.2, 0.5];
        let gru = Gru {
            wx: t2(wx.clone(), i, 3 * h),
            bx: t2(bx.clone(), 1, 3 * h),
            wh: t2(wh.clone(), h, 3 * h),
            bh: t2(bh.clone(), 1, 3 * h),
        };
        let out: Vec<f32> = gru
            .sequence(
                gru.input_gates(t2(x.to_vec(), 1, i)),
                t2(h0.to_vec(), 1, h),
                &Resets::none(1),
            )
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let sig = |v: f32| 1.0 / (1.0 + (-v).exp());
        for j in 0..h {
            let gxs = |g: usize| {
                bx[g * h + j]
                    + (0..i)
                        .map(|a| x[a] * wx[a * 3 * h + g * h + j])
                        .sum::<f32>()
            };
            let ghs = |g: usize| {
                bh[g * h + j]
                    + (0..h)
                        .map(|a| h0[a] * wh[a * 3 * h + g * h + j])
                        .sum::<f32>()
            };
            let r = sig(gxs(0) + ghs(0));
            let z = sig(gxs(1) + ghs(1));
            let n = (gxs(2) + r * ghs(2)).tanh();
            let expected = (1.0 - z) * n + z * h0[j];
            assert!(
                (out[j] - expected).abs() < 1e-5,
                "unit {j}: {} vs {expected}",
                out[j]
            );
        }
    }
}
