//! The K envs' inputs laid out for one batched forward pass, and actions drawn from its
//! policy outputs (softmax over logits, or a diagonal Gaussian).

use super::slot::{Mode, Slot};
use envs::ActionSpace;
use policy::Inference;
use protocol::{Action, CONTINUOUS_DIMS};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Encodes, in one batched call, every acting slot whose chunk changed (a slot sitting out
/// keeps its flag until it acts again).
pub fn encode_pending(inference: &Inference, slots: &mut [Slot], feature_dim: usize) {
    let pending: Vec<usize> = (0..slots.len())
        .filter(|&i| slots[i].needs_encoding && !slots[i].sitting_out)
        .collect();
    if pending.is_empty() {
        return;
    }
    let chunk_len = inference.config().demo_len * feature_dim;
    let mut chunks = Vec::with_capacity(pending.len() * chunk_len);
    for &i in &pending {
        chunks.extend_from_slice(&slots[i].chunk_features);
    }
    let encoded = inference.encode_demo(&chunks, pending.len());
    let len = inference.config().demo_encoding_len();
    for (n, &i) in pending.iter().enumerate() {
        slots[i]
            .demo_encoding
            .copy_from_slice(&encoded[n * len..(n + 1) * len]);
        slots[i].needs_encoding = false;
    }
}

/// The batched forward pass's inputs: features of e_t, GRU states, demo encodings and, for
/// a pixel policy, the stacked frames o_t, one row per acting slot.
pub struct BatchInputs {
    /// The slot of each row of the last forward pass, in slot order: the slots sitting out
    /// have none.
    pub rows: Vec<usize>,
    pub x: Vec<f32>,
    pub h: Vec<f32>,
    pub demo: Vec<f32>,
    /// K stacks of [`BatchInputs::observation_len`] bytes; empty without observation.
    pub frames: Vec<u8>,
    pub observation_len: usize,
    pub out: policy::StepOutput,
}

impl BatchInputs {
    /// Inputs for `k` envs; `observation_len` is the bytes of one stacked o_t (0 for a policy
    /// without observation).
    pub fn new(
        k: usize,
        feature_dim: usize,
        hidden: usize,
        encoding_len: usize,
        observation_len: usize,
    ) -> Self {
        Self {
            rows: Vec::with_capacity(k),
            x: vec![0.0; k * feature_dim],
            h: vec![0.0; k * hidden],
            demo: vec![0.0; k * encoding_len],
            frames: vec![0; k * observation_len],
            observation_len,
            out: policy::StepOutput::default(),
        }
    }

    /// Row `i`'s o_t as the last forward pass saw it.
    pub fn observation(&self, i: usize) -> &[u8] {
        &self.frames[i * self.observation_len..(i + 1) * self.observation_len]
    }

    /// Lays the acting slots' inputs out and runs the policy on them (chunks that changed
    /// are encoded first): `out` then holds each row's policy outputs, value and next GRU
    /// state, and `rows` the slot of each row.
    pub fn forward(&mut self, inference: &Inference, slots: &mut [Slot], feature_dim: usize) {
        encode_pending(inference, slots, feature_dim);
        self.rows.clear();
        self.rows
            .extend((0..slots.len()).filter(|&i| !slots[i].sitting_out));
        let hidden = slots[0].h.len();
        let encoding_len = slots[0].demo_encoding.len();
        for (i, slot) in self.rows.iter().map(|&s| &slots[s]).enumerate() {
            slot.env.features(
                &slot.env.embedding(),
                &mut self.x[i * feature_dim..(i + 1) * feature_dim],
            );
            let hi = &mut self.h[i * hidden..(i + 1) * hidden];
            if slot.reset_next {
                hi.fill(0.0);
            } else {
                hi.copy_from_slice(&slot.h);
            }
            self.demo[i * encoding_len..(i + 1) * encoding_len]
                .copy_from_slice(&slot.demo_encoding);
            let o = self.observation_len;
            if o > 0 {
                slot.env
                    .write_observation(&mut self.frames[i * o..(i + 1) * o]);
            }
        }
        let k = self.rows.len();
        if k == 0 {
            return;
        }
        inference.step_frames_into(
            &self.demo[..k * encoding_len],
            &self.h[..k * hidden],
            &self.x[..k * feature_dim],
            &self.frames[..k * self.observation_len],
            k,
            &mut self.out,
        );
    }
}

/// An env's next action and its log-probability under the policy: drawn from the policy's
/// `outputs` for that env (logits, or means beside `log_std`) in [`Mode::Policy`]; uniform
/// over the action space, log-probability 0, in [`Mode::Random`] (after a completed
/// demonstration, §3.4).
pub fn draw_action(
    space: ActionSpace,
    mode: Mode,
    outputs: &[f32],
    log_std: Option<&[f32]>,
    rng: &mut ChaCha8Rng,
) -> (Action, f32) {
    match (mode, space) {
        (Mode::Policy, ActionSpace::Discrete { .. }) => {
            let (a, lp) = sample_categorical(outputs, rng);
            (Action::Discrete(a), lp)
        }
        (Mode::Policy, ActionSpace::Continuous { .. }) => {
            let log_std = log_std.expect("the actor checked that its policy is Gaussian");
            let (a, lp) = sample_gaussian(outputs, log_std, rng);
            (Action::Continuous(a), lp)
        }
        (Mode::Random, ActionSpace::Discrete { n }) => {
            (Action::Discrete(rng.random_range(0..n)), 0.0)
        }
        (Mode::Random, ActionSpace::Continuous { low, high }) => (
            Action::Continuous(std::array::from_fn(|_| rng.random_range(low..=high))),
            0.0,
        ),
    }
}

/// Draws a = μ + σ·ε, ε ~ N(0, I); returns it (unclipped: the env clips) with its
/// log-probability.
pub fn sample_gaussian(
    mean: &[f32],
    log_std: &[f32],
    rng: &mut ChaCha8Rng,
) -> ([f32; CONTINUOUS_DIMS], f32) {
    let action: [f32; CONTINUOUS_DIMS] = std::array::from_fn(|d| {
        let eps: f32 = StandardNormal.sample(rng);
        mean[d] + log_std[d].exp() * eps
    });
    (action, policy::gaussian_log_prob(mean, log_std, &action))
}

/// Draws an action from softmax(logits); returns it with its log-probability.
pub fn sample_categorical(logits: &[f32], rng: &mut ChaCha8Rng) -> (u32, f32) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f32 = logits.iter().map(|l| (l - max).exp()).sum();
    let mut u = rng.random::<f32>() * sum;
    let mut chosen = logits.len() - 1;
    for (a, l) in logits.iter().enumerate() {
        let p = (l - max).exp();
        if u < p {
            chosen = a;
            break;
        }
        u -= p;
    }
    (chosen as u32, policy::log_prob(logits, chosen))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn categorical_sampling_follows_the_softmax() {
        let logits = [0.0f32, (3.0f32).ln(), f32::NEG_INFINITY];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut counts = [0u32; 3];
        for _ in 0..40_000 {
            let (a, lp) = sample_categorical(&logits, &mut rng);
            counts[a as usize] += 1;
            let p = if a == 0 { 0.25f32 } else { 0.75 };
            assert!((lp - p.ln()).abs() < 1e-5);
        }
        assert_eq!(counts[2], 0);
        assert!((9_500..10_500).contains(&counts[0]), "{counts:?}");
    }

    #[test]
    fn gaussian_sampling_has_the_policys_mean_and_spread() {
        let (mean, log_std) = ([0.5f32, -0.25], [0.0f32, 2f32.ln()]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = 40_000;
        let (mut sum, mut sq) = ([0.0f64; 2], [0.0f64; 2]);
        for _ in 0..n {
            let (a, lp) = sample_gaussian(&mean, &log_std, &mut rng);
            assert_eq!(lp, policy::gaussian_log_prob(&mean, &log_std, &a));
            for d in 0..2 {
                sum[d] += f64::from(a[d]);
                sq[d] += f64::from(a[d]) * f64::from(a[d]);
            }
        }
        for d in 0..2 {
            let m = sum[d] / n as f64;
            let sd = (sq[d] / n as f64 - m * m).sqrt();
            assert!((m - f64::from(mean[d])).abs() < 0.03, "mean {d}: {m}");
            let expected = f64::from(log_std[d].exp());
            assert!((sd - expected).abs() < 0.03 * expected, "sd {d}: {sd}");
        }
    }

    #[test]
    fn random_actions_cover_the_action_space() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let space = ActionSpace::Continuous {
            low: -1.0,
            high: 1.0,
        };
        let draws: Vec<[f32; 2]> = (0..2_000)
            .map(
                |_| match draw_action(space, Mode::Random, &[], None, &mut rng) {
                    (Action::Continuous(a), 0.0) => a,
                    other => panic!("{other:?}"),
                },
            )
            .collect();
        assert!(draws.iter().flatten().all(|v| (-1.0..=1.0).contains(v)));
        for d in 0..2 {
            assert!(draws.iter().any(|a| a[d] > 0.9) && draws.iter().any(|a| a[d] < -0.9));
        }
        let (a, lp) = draw_action(
            ActionSpace::Discrete { n: 5 },
            Mode::Random,
            &[],
            None,
            &mut rng,
        );
        assert!(matches!(a, Action::Discrete(0..5)) && lp == 0.0);
    }
}
