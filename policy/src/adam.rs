//! Adam with global gradient-norm clipping, as OpenAI baselines' ppo2 does it.
//!
//! burn's optimisers clip each parameter's gradient on its own; ppo2 clips the norm over all
//! parameters together (`tf.clip_by_global_norm`), so the step is written out here. Its state
//! is plain tensors, which also makes the checkpoint format ours to define.

use burn::tensor::Tensor;

/// Adam's β1.
pub(crate) const BETA1: f64 = 0.9;
/// Adam's β2.
pub(crate) const BETA2: f64 = 0.999;
/// Adam's ε, baselines' value (TensorFlow's form, added to √v).
pub(crate) const EPSILON: f64 = 1e-5;

/// First and second moment estimates per parameter, and the number of steps taken.
#[derive(Clone, Debug)]
pub(crate) struct Adam {
    pub m: Vec<Tensor<2>>,
    pub v: Vec<Tensor<2>>,
    pub steps: u64,
}

impl Adam {
    pub fn new(params: &[Tensor<2>]) -> Adam {
        let zeros = || params.iter().map(Tensor::zeros_like).collect();
        Adam {
            m: zeros(),
            v: zeros(),
            steps: 0,
        }
    }

    /// Global L2 norm over all gradients (one read-back).
    pub fn global_norm(grads: &[Tensor<2>]) -> f32 {
        let total = grads
            .iter()
            .map(|g| g.clone().square().sum())
            .reduce(|a, b| a + b)
            .expect("at least one parameter");
        total.into_scalar::<f32>().sqrt()
    }

    /// One step: gradients scaled by `clip_scale`, then
    /// p ← p − lr·√(1 − β2ᵗ)/(1 − β1ᵗ) · m / (√v + ε).
    pub fn step(
        &mut self,
        params: Vec<Tensor<2>>,
        grads: Vec<Tensor<2>>,
        lr: f64,
        clip_scale: f32,
    ) -> Vec<Tensor<2>> {
        self.steps += 1;
        let t = self.steps as i32;
        let lr_t = lr * (1.0 - BETA2.powi(t)).sqrt() / (1.0 - BETA1.powi(t));
        params
            .into_iter()
            .zip(grads)
            .enumerate()
            .map(|(i, (p, g))| {
                let g = if clip_scale < 1.0 {
                    g.mul_scalar(clip_scale)
                } else {
                    g
                };
                let m = self.m[i].clone().mul_scalar(BETA1) + g.clone().mul_scalar(1.0 - BETA1);
                let v = self.v[i].clone().mul_scalar(BETA2) + g.square().mul_scalar(1.0 - BETA2);
                let update = m.clone() / v.clone().sqrt().add_scalar(EPSILON);
                self.m[i] = m;
                self.v[i] = v;
                p - update.mul_scalar(lr_t)
            })
            .collect()
    }
}
