//! Appendix E's convolutional features of the observation o_t, for the pixel policy Atari
//! needs: the torso of Mnih et al. (2015)'s Nature DQN, the one OpenAI baselines' PPO uses
//! on Atari (`nature_cnn`): 32 filters 8 × 8 at stride 4, 64 of 4 × 4 at stride 2, 64 of
//! 3 × 3 at stride 1, each with a ReLU, then a dense layer of 512 with a ReLU. Pixels enter
//! scaled to [0, 1].
//!
//! Its parameters are stored like every other as 2-D tensors: a filter bank
//! `[filters, channels·k·k]` is reshaped to burn's `[filters, channels, k, k]` at use.

use burn::tensor::{
    Device, Int, Tensor, TensorData, activation::relu, module::conv2d, ops::ConvOptions,
};

use crate::{Observation, network::Linear};

/// (filters, kernel side, stride) of the three convolutions.
const CONVS: [(usize, usize, usize); 3] = [(32, 8, 4), (64, 4, 2), (64, 3, 1)];

/// Units of the dense layer: the width of the features the head reads.
pub(crate) const FEATURES: usize = 512;

/// Names of the torso's parameters, in storage order.
const NAMES: [&str; 8] = [
    "torso.conv1.w",
    "torso.conv1.b",
    "torso.conv2.w",
    "torso.conv2.b",
    "torso.conv3.w",
    "torso.conv3.b",
    "torso.fc.w",
    "torso.fc.b",
];

/// The side of a valid convolution's output, `None` when the input is smaller than the
/// kernel.
fn output_side(side: usize, kernel: usize, stride: usize) -> Option<usize> {
    (side >= kernel).then(|| (side - kernel) / stride + 1)
}

/// Rows × columns of the last convolution's output for an observation, `None` when a layer
/// gets less than its kernel.
fn final_grid(o: &Observation) -> Option<(usize, usize)> {
    CONVS
        .iter()
        .try_fold((o.height, o.width), |(h, w), &(_, k, s)| {
            Some((output_side(h, k, s)?, output_side(w, k, s)?))
        })
}

/// Why an observation shape cannot feed the torso, if it cannot.
pub(crate) fn check_shape(o: &Observation) -> Result<(), String> {
    // From the wire the sides can be anything: their product must not overflow.
    let len = o
        .channels
        .checked_mul(o.height)
        .and_then(|n| n.checked_mul(o.width));
    if o.channels == 0 || len.is_none_or(|n| n > u32::MAX as usize) {
        return Err(format!(
            "observation of {} × {} × {} is out of range",
            o.channels, o.height, o.width
        ));
    }
    match final_grid(o) {
        Some(_) => Ok(()),
        None => Err(format!(
            "observation of {} × {} pixels is smaller than the convolutional torso's 36 × 36",
            o.height, o.width
        )),
    }
}

/// Name, `[rows, columns]` and Glorot fan sum (fan-in + fan-out) of each parameter, in
/// storage order; biases have no fan (they start at zero).
pub(crate) fn specs(o: &Observation) -> Vec<(&'static str, [usize; 2], Option<usize>)> {
    let (gh, gw) = final_grid(o).expect("a validated observation");
    let mut channels = o.channels;
    let mut specs = Vec::with_capacity(NAMES.len());
    for (i, &(filters, k, _)) in CONVS.iter().enumerate() {
        let fan = (channels + filters) * k * k;
        specs.push((NAMES[2 * i], [filters, channels * k * k], Some(fan)));
        specs.push((NAMES[2 * i + 1], [1, filters], None));
        channels = filters;
    }
    let flat = channels * gh * gw;
    specs.push((NAMES[6], [flat, FEATURES], Some(flat + FEATURES)));
    specs.push((NAMES[7], [1, FEATURES], None));
    specs
}

/// One convolution's filter bank `[filters, channels·k·k]` and biases `[1, filters]`.
#[derive(Clone, Debug)]
pub(crate) struct Conv {
    pub w: Tensor<2>,
    pub b: Tensor<2>,
    kernel: usize,
    stride: usize,
}

/// The torso's parameters.
#[derive(Clone, Debug)]
pub(crate) struct Torso {
    pub convs: [Conv; 3],
    pub fc: Linear,
}

impl Torso {
    /// Builds the torso from its 8 tensors in storage order.
    pub fn from_tensors(t: [Tensor<2>; 8]) -> Torso {
        let [w1, b1, w2, b2, w3, b3, fw, fb] = t;
        let conv = |w, b, i: usize| Conv {
            w,
            b,
            kernel: CONVS[i].1,
            stride: CONVS[i].2,
        };
        Torso {
            convs: [conv(w1, b1, 0), conv(w2, b2, 1), conv(w3, b3, 2)],
            fc: Linear { w: fw, b: fb },
        }
    }

    /// The tensors in storage order (cheap handles).
    pub fn tensors(&self) -> Vec<Tensor<2>> {
        let mut v: Vec<Tensor<2>> = self
            .convs
            .iter()
            .flat_map(|c| [c.w.clone(), c.b.clone()])
            .collect();
        v.extend([self.fc.w.clone(), self.fc.b.clone()]);
        v
    }

    /// Appendix E's convolutional features of o_t: `pixels` `[n, C, H, W]` in [0, 1] →
    /// `[n, 512]`.
    pub fn forward(&self, pixels: Tensor<4>) -> Tensor<2> {
        let mut x = pixels;
        for c in &self.convs {
            let [filters, fan_in] = c.w.dims();
            let channels = fan_in / (c.kernel * c.kernel);
            let w = c.w.clone().reshape([filters, channels, c.kernel, c.kernel]);
            let options = ConvOptions::new([c.stride, c.stride], [0, 0], [1, 1], 1);
            x = relu(conv2d(x, w, Some(c.b.clone().reshape([filters])), options));
        }
        let n = x.dims()[0];
        relu(self.fc.forward(x.reshape([n as i32, -1])))
    }
}

/// `n` stacked observations of shape `o`, 8-bit, as the torso's input `[n, C, H, W]` in
/// [0, 1]. On the CPU they are scaled in place; to a device they cross as bytes, a quarter
/// of the floats' size, and are scaled there ([`device_pixels`]).
///
/// # Panics
/// If `frames` does not hold `n` observations.
pub(crate) fn pixels(frames: &[u8], n: usize, o: &Observation, device: &Device) -> Tensor<4> {
    assert_eq!(
        frames.len(),
        n * o.len(),
        "frames must be n × channels × height × width bytes"
    );
    let shape = [n, o.channels, o.height, o.width];
    if !crate::backend::on_host(device) {
        return device_pixels(frames, device).reshape(shape);
    }
    let scaled: Vec<f32> = frames.iter().map(|&p| f32::from(p) / 255.0).collect();
    Tensor::from_data(TensorData::new(scaled, shape), device)
}

/// Bytes scaled to [0, 1] on `device`, the same values as on the host. They travel four to
/// a 32-bit word and are unpacked there by shifts: burn's wgpu runtime uploads an 8-bit
/// tensor but cannot cast one to floats (its shader fails to compile on Vulkan).
fn device_pixels(frames: &[u8], device: &Device) -> Tensor<1> {
    let words: Vec<i32> = frames
        .chunks(4)
        .map(|c| {
            let mut word = [0u8; 4];
            word[..c.len()].copy_from_slice(c);
            i32::from_le_bytes(word)
        })
        .collect();
    let count = words.len();
    let words = Tensor::<1, Int>::from_data(TensorData::new(words, [count]), device);
    let bytes: Vec<Tensor<1, Int>> = (0..4)
        .map(|k| {
            words
                .clone()
                .bitwise_right_shift_scalar(8 * k)
                .bitwise_and_scalar(255)
        })
        .collect();
    Tensor::stack::<2>(bytes, 1)
        .reshape([4 * count])
        .narrow(0, 0, frames.len())
        .float()
        .div_scalar(255.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atari_frames_give_the_nature_dqn_shapes() {
        let specs = specs(&Observation::ATARI);
        let shapes: Vec<[usize; 2]> = specs.iter().map(|s| s.1).collect();
        assert_eq!(
            shapes,
            vec![
                [32, 4 * 64],
                [1, 32],
                [64, 32 * 16],
                [1, 64],
                [64, 64 * 9],
                [1, 64],
                [64 * 7 * 7, 512],
                [1, 512]
            ]
        );
    }

    #[test]
    fn too_small_frames_are_refused_with_the_minimum() {
        let small = Observation {
            channels: 4,
            height: 35,
            width: 84,
        };
        let e = check_shape(&small).unwrap_err();
        assert!(e.contains("35 × 84") && e.contains("36 × 36"), "{e}");
        let smallest = Observation {
            channels: 1,
            height: 36,
            width: 36,
        };
        assert!(check_shape(&smallest).is_ok());
        assert_eq!(final_grid(&smallest), Some((1, 1)));
        let none = Observation {
            channels: 0,
            ..Observation::ATARI
        };
        assert!(check_shape(&none).is_err());
        let huge = Observation {
            channels: 0xFFFF_0000,
            height: 0xFFFF_FFFF,
            width: 255,
        };
        assert!(check_shape(&huge).unwrap_err().contains("out of range"));
    }
}
