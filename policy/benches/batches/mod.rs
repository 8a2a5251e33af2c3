//! Random batches at a config's shapes, for the benches and for the policy's device tests
//! (which include this file).

use policy::{PolicyConfig, SequenceBatch};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

pub fn uniform(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// B sequences of T steps whose demo chunk switches (with a reset) every 8 steps, as the
/// actors' chunking produces.
pub fn batch(c: &PolicyConfig, b: usize, t: usize, rng: &mut ChaCha8Rng) -> SequenceBatch {
    let (l, f) = (c.demo_len, c.feature_dim);
    let mut demo_features = Vec::with_capacity(b * t * l * f);
    let mut reset = Vec::with_capacity(b * t);
    for _ in 0..b {
        let mut chunk = uniform(rng, l * f);
        for step in 0..t {
            if step % 8 == 0 && step > 0 {
                chunk = uniform(rng, l * f);
            }
            demo_features.extend_from_slice(&chunk);
            reset.push(step % 8 == 0);
        }
    }
    SequenceBatch {
        b,
        t,
        demo_features,
        features: uniform(rng, b * t * f),
        frames: (0..b * t * c.observation.map_or(0, |o| o.len()))
            .map(|_| rng.random())
            .collect(),
        reset,
        h0: vec![0.0; b * c.hidden],
        actions: (0..b * t)
            .map(|_| rng.random_range(0..c.n_actions() as u32))
            .collect(),
        action_vectors: Vec::new(),
        mask: vec![1.0; b * t],
    }
}
