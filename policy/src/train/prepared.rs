//! A [`SequenceBatch`] as the tensors a training step works on, the forward pass over them,
//! and the per-step targets laid out time-major.

use super::*;
use crate::{
    Head, SL_MATCH_TOLERANCE,
    attention_kernel::ChunkIndex,
    distribution::{ActionInputs, Distribution},
    gru_kernel::Resets,
    torso,
};

/// A [`SequenceBatch`] as tensors, time-major (row t·B + b), with each distinct demo chunk
/// encoded once.
pub(super) struct Prepared {
    pub(super) b: usize,
    pub(super) t: usize,
    /// Features of every step, `[T·B, F]`.
    pub(super) features: Tensor<2>,
    /// A pixel policy's observations of every step, `[T·B, C, H, W]` in [0, 1].
    pub(super) pixels: Option<Tensor<4>>,
    h0: Tensor<2>,
    pub(super) keep: Resets,
    /// One encoding per distinct demo chunk.
    pub(super) demo: DemoEncoding,
    /// The chunk in force at each row.
    pub(super) chunks: ChunkIndex,
    /// The taken actions; padding rows hold action 0 (or a zero vector).
    pub(super) actions: ActionInputs,
    /// Host copy of the discrete actions, time-major (empty under a Gaussian head).
    pub(super) actions_host: Vec<u32>,
    /// Host copy of the continuous actions, time-major `[n, D]` (empty under a categorical
    /// head).
    pub(super) action_vectors_host: Vec<f32>,
    pub(super) mask: Tensor<1>,
    pub(super) mask_host: Vec<f32>,
    pub(super) count: f32,
}

impl Prepared {
    /// Time-major row r = t·B + b of batch-major index b·T + t.
    pub(super) fn batch_index(&self, row: usize) -> usize {
        (row % self.b) * self.t + row / self.b
    }
}

/// Reorders per-step values from batch-major (b·T + t) to time-major (t·B + b).
pub(super) fn time_major<T: Copy>(v: &[T], b: usize, t: usize, width: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    for step in 0..t {
        for seq in 0..b {
            let i = (seq * t + step) * width;
            out.extend_from_slice(&v[i..i + width]);
        }
    }
    out
}

pub(super) fn tensor1(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

pub(super) fn tensor2(v: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// The network's output for a prepared batch, split into its parts.
pub(super) struct Output {
    /// π at every row.
    pub(super) policy: Distribution,
    /// `[n]`.
    pub(super) values: Tensor<1>,
    /// `[n, A + 1]`, logits then value.
    pub(super) raw: Tensor<2>,
}

pub(super) fn prepare(
    net: &Net,
    c: &PolicyConfig,
    batch: &SequenceBatch,
    device: &Device,
) -> Prepared {
    batch.check(c);
    let (b, t, l, f) = (batch.b, batch.t, c.demo_len, c.feature_dim);
    let chunk = l * f;

    // Most steps of a sequence share a chunk, so the demo GRU runs once per distinct chunk.
    let mut unique: HashMap<Vec<u32>, u32> = HashMap::new();
    let mut chunks: Vec<&[f32]> = Vec::new();
    let mut index = Vec::with_capacity(b * t);
    for step in 0..t {
        for seq in 0..b {
            let i = seq * t + step;
            let features = &batch.demo_features[i * chunk..(i + 1) * chunk];
            let key: Vec<u32> = features.iter().map(|x| x.to_bits()).collect();
            let id = *unique.entry(key).or_insert_with(|| {
                chunks.push(features);
                (chunks.len() - 1) as u32
            });
            index.push(id);
        }
    }
    // Position-major, as the demo GRU walks them.
    let demo_x: Vec<f32> = (0..l)
        .flat_map(|i| chunks.iter().flat_map(move |c| &c[i * f..(i + 1) * f]))
        .copied()
        .collect();
    let demo = net.encode_demo(tensor2(demo_x, [l * chunks.len(), f], device), l);

    let keep = (0..t)
        .map(|step| {
            let factors: Vec<f32> = (0..b)
                .map(|seq| {
                    if batch.reset[seq * t + step] {
                        0.0
                    } else {
                        1.0
                    }
                })
                .collect();
            factors.contains(&0.0).then_some(factors)
        })
        .collect();
    let keep = Resets::new(keep);

    let mask_host = time_major(&batch.mask, b, t, 1);
    let actions_host = masked_time_major(&batch.actions, b, t, &mask_host);
    let action_vectors_host = masked_time_major(&batch.action_vectors, b, t, &mask_host);
    let count = mask_host.iter().sum::<f32>().max(1.0);
    let actions = match c.head {
        Head::Categorical { .. } => {
            let indices: Vec<i32> = actions_host.iter().map(|&a| a as i32).collect();
            ActionInputs::Discrete(Tensor::<2, Int>::from_data(
                TensorData::new(indices, [b * t, 1]),
                device,
            ))
        }
        Head::Gaussian { dims } => {
            ActionInputs::Continuous(tensor2(action_vectors_host.clone(), [b * t, dims], device))
        }
    };
    let pixels = c.observation.map(|o| {
        let frames = time_major(&batch.frames, b, t, o.len());
        torso::pixels(&frames, b * t, &o, device)
    });
    Prepared {
        b,
        t,
        features: tensor2(time_major(&batch.features, b, t, f), [t * b, f], device),
        pixels,
        h0: tensor2(batch.h0.clone(), [b, c.hidden], device),
        keep,
        demo,
        chunks: ChunkIndex::new(index),
        actions,
        actions_host,
        action_vectors_host,
        mask: tensor1(mask_host.clone(), device),
        mask_host,
        count,
    }
}

pub(super) fn forward(net: &Net, c: &PolicyConfig, p: &Prepared) -> Output {
    let raw = net.sequence(
        &p.demo,
        &p.chunks,
        p.h0.clone(),
        p.features.clone(),
        &p.keep,
        p.pixels.clone(),
    );
    let (n, a) = (p.b * p.t, c.n_actions());
    let values = raw.clone().narrow(1, a, 1).reshape([n]);
    Output {
        policy: Distribution::of(net, c, &raw),
        values,
        raw,
    }
}

/// Advantages normalised over the real steps (mean 0, std 1), as ppo2 does per minibatch;
/// padding gets 0.
pub(super) fn normalise_advantages(adv: &[f32], mask: &[f32]) -> Vec<f32> {
    let count = mask.iter().sum::<f32>().max(1.0);
    let mean = adv.iter().zip(mask).map(|(a, m)| a * m).sum::<f32>() / count;
    let var = adv
        .iter()
        .zip(mask)
        .map(|(a, m)| m * (a - mean) * (a - mean))
        .sum::<f32>()
        / count;
    let std = var.sqrt();
    adv.iter()
        .zip(mask)
        .map(|(a, &m)| {
            if m == 0.0 {
                0.0
            } else {
                (a - mean) / (std + 1e-8)
            }
        })
        .collect()
}

/// A time-major copy of a target with padding zeroed, so garbage there cannot reach the loss.
pub(super) fn target(v: &[f32], p: &Prepared) -> Vec<f32> {
    masked_time_major(v, p.b, p.t, &p.mask_host)
}

/// Batch-major per-step values (any number per step, none for an absent field) time-major,
/// with the padding steps' values zeroed.
fn masked_time_major<T: Copy + Default>(v: &[T], b: usize, t: usize, mask: &[f32]) -> Vec<T> {
    let width = v.len() / (b * t);
    if width == 0 {
        return Vec::new();
    }
    time_major(v, b, t, width)
        .chunks_exact(width)
        .zip(mask)
        .flat_map(|(step, &m)| {
            step.iter()
                .map(move |&x| if m == 0.0 { T::default() } else { x })
        })
        .collect()
}

/// Fraction of real SL steps whose most likely action is the demo's: the arg-max logit, or
/// under a Gaussian head the mean clipped to [−1, 1] (where the env clips) within
/// [`SL_MATCH_TOLERANCE`] of the demo's action in every component.
pub(super) fn sl_accuracy(raw: &[f32], p: &Prepared, c: &PolicyConfig) -> f32 {
    let a = c.n_actions();
    let mut hits = 0.0f32;
    for (row, out) in raw.chunks_exact(a + 1).enumerate() {
        if p.mask_host[row] == 0.0 {
            continue;
        }
        let policy = &out[..a];
        let hit = match c.head {
            Head::Categorical { .. } => {
                let best = (0..a)
                    .max_by(|&i, &j| policy[i].total_cmp(&policy[j]).then(j.cmp(&i)))
                    .expect("at least one action");
                best == p.actions_host[row] as usize
            }
            Head::Gaussian { .. } => policy
                .iter()
                .zip(&p.action_vectors_host[row * a..(row + 1) * a])
                .all(|(mean, demo)| {
                    (mean.clamp(-1.0, 1.0) - demo.clamp(-1.0, 1.0)).abs() <= SL_MATCH_TOLERANCE
                }),
        };
        if hit {
            hits += 1.0;
        }
    }
    hits / p.count
}
