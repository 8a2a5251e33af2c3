//! The K envs' inputs laid out for one batched forward pass, and actions drawn from its
//! logits.

use super::slot::Slot;
use policy::Inference;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Encodes, in one batched call, every slot whose chunk changed.
pub fn encode_pending(inference: &Inference, slots: &mut [Slot], feature_dim: usize) {
    let pending: Vec<usize> = (0..slots.len())
        .filter(|&i| slots[i].needs_encoding)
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

/// The batched forward pass's inputs: features of e_t, GRU states, demo encodings.
pub struct BatchInputs {
    pub x: Vec<f32>,
    pub h: Vec<f32>,
    pub demo: Vec<f32>,
    pub out: policy::StepOutput,
}

impl BatchInputs {
    pub fn new(k: usize, feature_dim: usize, hidden: usize, encoding_len: usize) -> Self {
        Self {
            x: vec![0.0; k * feature_dim],
            h: vec![0.0; k * hidden],
            demo: vec![0.0; k * encoding_len],
            out: policy::StepOutput::default(),
        }
    }

    /// Lays the slots' inputs out and runs the policy on them (chunks that changed are
    /// encoded first): `out` then holds every env's logits, value and next GRU state.
    pub fn forward(&mut self, inference: &Inference, slots: &mut [Slot], feature_dim: usize) {
        encode_pending(inference, slots, feature_dim);
        let hidden = slots[0].h.len();
        let encoding_len = slots[0].demo_encoding.len();
        for (i, slot) in slots.iter().enumerate() {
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
        }
        inference.step_into(&self.demo, &self.h, &self.x, slots.len(), &mut self.out);
    }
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
}
