//! What the hand-written kernels ([`crate::gru_kernel`], [`crate::attention_kernel`]) share:
//! reading a backend's tensors on the host, and activations written so that loops over them
//! vectorise.

#[cfg(feature = "ndarray")]
use burn::backend::NdArray;
use burn::backend::{Backend, tensor::FloatTensor};
#[cfg(feature = "flex")]
use burn::backend::{Flex, flex::FlexTensor};
use burn::tensor::{TensorData, try_read_sync};

/// A backend tensor's f32 values on the host.
#[derive(Debug)]
pub(crate) enum Host {
    Copied(TensorData),
    /// A contiguous flex tensor, read in place: the weights are shared with the network, so
    /// reading them out would copy them, and that copy was a sizeable part of an actor's step.
    #[cfg(feature = "flex")]
    Flex(FlexTensor),
}

impl Host {
    pub(crate) fn f32s(&self) -> &[f32] {
        match self {
            Host::Copied(data) => data.as_slice::<f32>().expect("kernel tensors are f32"),
            #[cfg(feature = "flex")]
            Host::Flex(t) => t.as_slice::<f32>().expect("a contiguous f32 tensor"),
        }
    }
}

/// How a backend's tensors reach the kernel (the backends here are CPU ones: reads are
/// immediate).
pub(crate) trait HostRead: Backend {
    fn host(t: FloatTensor<Self>) -> Host {
        Host::Copied(
            try_read_sync(Self::float_into_data(t))
                .expect("CPU backends read synchronously")
                .expect("a readable tensor"),
        )
    }
}

#[cfg(feature = "flex")]
impl HostRead for Flex {
    fn host(t: FloatTensor<Self>) -> Host {
        if t.as_slice::<f32>().is_some() {
            Host::Flex(t)
        } else {
            Host::Copied(t.into_data())
        }
    }
}

#[cfg(feature = "ndarray")]
impl HostRead for NdArray {}

/// e^x without a libm call (nor `mul_add`, itself a libm call without FMA), so that the loops
/// over it vectorise: libm's `expf` and `tanhf` took most of the kernels' time. x = k·ln 2 + f
/// with |f| ≤ ln 2 / 2 (ln 2 split in two so that k·ln 2 is exact), e^f = 1 + f + f²·P(f) with
/// Cephes' degree-5 P (relative error about 1e-7), and k added to the exponent bits. x is
/// clamped to [−86, 88], where e^x and the scaled polynomial stay normal f32 numbers.
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    // 1.5·2²³: adding it leaves round(x·log₂e) in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-86.0, 88.0);
    let shifted = x * std::f32::consts::LOG2_E + ROUND;
    let k = shifted - ROUND;
    let f = (x - k * 0.693_359_4) + k * 2.121_944_4e-4;
    let p = ((((1.987_569_1e-4 * f + 1.398_199_9e-3) * f + 8.333_452e-3) * f + 4.166_579_6e-2) * f
        + 0.166_666_65)
        * f
        + 0.5;
    let e = p * (f * f) + f + 1.0;
    let k_bits = (shifted.to_bits() as i32 - ROUND.to_bits() as i32) << 23;
    f32::from_bits((e.to_bits() as i32 + k_bits) as u32)
}

/// tanh(x) = 1 − 2 / (e^2x + 1), with x clamped to ±15 where tanh is ±1 in f32.
#[inline(always)]
pub(crate) fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x.clamp(-15.0, 15.0)) + 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_activations_match_std() {
        for i in -20_000..=20_000 {
            let x = i as f32 * 0.005;
            if (-86.0..=88.0).contains(&x) {
                let e = x.exp();
                assert!(
                    (exp(x) - e).abs() <= 3e-7 * e,
                    "exp({x}) = {} vs {e}",
                    exp(x)
                );
            }
            assert!((tanh(x) - x.tanh()).abs() < 1e-6, "tanh({x}) = {}", tanh(x));
        }
        assert_eq!((tanh(-1e30), tanh(1e30)), (-1.0, 1.0));
    }
}
