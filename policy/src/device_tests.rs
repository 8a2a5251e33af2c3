//! The policy on wgpu against the CPU backend: the composed GRU and attention against the host
//! kernels, the training step's losses and gradients at Key-Door-Treasure's and at Atari's
//! shapes, and the actors' inference step. `deploy/test.sh` runs these on Mesa's lavapipe
//! where the machine has no GPU.
//!
//! Tolerances, relative to each tensor's largest magnitude: the devices sum in other orders
//! (tiled matrix products, tree reductions), so values agree to float rounding amplified by
//! the depth of the computation: 1e-4 for the kernels and the forward pass, 1e-3 for the
//! gradients through the whole network and the convolutional torso (on lavapipe the worst
//! measured was 3.3e-5, in the smallest gradients, the attention's). The frames' scaling is
//! exact.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "../benches/batches/mod.rs"]
mod batches;
use batches::uniform;

use crate::composed::tests::{
    ATTENTION_PARTS, GRU_PARTS, assert_close, attention_outputs, gru_outputs,
};
use crate::network::names;
use crate::{
    ComputeDevice, Inference, Objectives, Observation, OpenedDevice, PolicyConfig, PpoHyper,
    PpoTargets, SequenceBatch, StepOutput, Trainer, backend,
};

fn wgpu() -> OpenedDevice {
    ComputeDevice::Wgpu
        .open()
        .unwrap_or_else(|e| panic!("the wgpu tests need an adapter: {e}"))
}

#[test]
fn the_composed_gru_on_wgpu_equals_the_host_kernel() {
    let kernel = gru_outputs(&backend::device(), true);
    let composed = gru_outputs(&wgpu().device, true);
    for ((what, k), c) in GRU_PARTS.iter().zip(&kernel).zip(&composed) {
        assert_close(what, c, k, 1e-4);
    }
}

#[test]
fn the_composed_attention_on_wgpu_equals_the_host_kernel() {
    let kernel = attention_outputs(&backend::device(), true);
    let composed = attention_outputs(&wgpu().device, true);
    for ((what, k), c) in ATTENTION_PARTS.iter().zip(&kernel).zip(&composed) {
        assert_close(what, c, k, 1e-4);
    }
}

/// B sequences of T steps as the benches draw them, with a random initial state and the last
/// three steps padding.
fn batch(c: &PolicyConfig, b: usize, t: usize, rng: &mut ChaCha8Rng) -> SequenceBatch {
    let mut batch = batches::batch(c, b, t, rng);
    batch.h0 = uniform(rng, b * c.hidden);
    batch.mask[b * t - 3..].fill(0.0);
    batch
}

/// One training step's losses and gradients (PPO on `b`×`t`, SL on `sl_b`×8, β = 1) on the
/// CPU and on wgpu, from the same weights, compared; and the forward pass of the PPO batch.
fn compare_training_step(c: &PolicyConfig, b: usize, t: usize, sl_b: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let ppo = batch(c, b, t, &mut rng);
    let n = b * t;
    let targets = PpoTargets {
        old_log_probs: uniform(&mut rng, n).iter().map(|x| x - 2.0).collect(),
        advantages: uniform(&mut rng, n),
        returns: uniform(&mut rng, n),
        old_values: uniform(&mut rng, n),
        behaviour_weights: Vec::new(),
    };
    let sl = batch(c, sl_b, 8, &mut rng);
    let objectives = || Objectives {
        ppo: Some((&ppo, &targets)),
        sl: Some(&sl),
        beta: 1.0,
        sil: None,
    };
    let cpu = Trainer::new(c, 1, PpoHyper::default());
    let mut gpu = Trainer::new(c, 1, PpoHyper::default());
    gpu.to_device(&wgpu());

    let ((cpu_logits, cpu_values), (gpu_logits, gpu_values)) =
        (cpu.evaluate(&ppo), gpu.evaluate(&ppo));
    assert_close("logits", &gpu_logits, &cpu_logits, 1e-4);
    assert_close("values", &gpu_values, &cpu_values, 1e-4);

    let (cpu_stats, cpu_grads) = cpu.gradient_values(objectives());
    let (gpu_stats, gpu_grads) = gpu.gradient_values(objectives());
    let losses = |s: &crate::TrainStats| {
        vec![
            s.policy_loss,
            s.value_loss,
            s.entropy,
            s.sl_loss,
            s.approx_kl,
        ]
    };
    assert_close("losses", &losses(&gpu_stats), &losses(&cpu_stats), 1e-4);
    assert_eq!(gpu_stats.sl_accuracy, cpu_stats.sl_accuracy, "SL accuracy");
    for ((name, g), h) in names(c).iter().zip(&gpu_grads).zip(&cpu_grads) {
        assert_close(&format!("gradient of {name}"), g, h, 1e-3);
    }
    assert!(
        cpu_grads.iter().all(|g| g.iter().any(|&x| x != 0.0)),
        "every parameter gets a gradient"
    );
}

#[test]
fn the_training_step_on_wgpu_equals_the_cpu_at_key_door_treasure_shapes() {
    compare_training_step(&PolicyConfig::categorical(3, 5), 8, 32, 8);
}

#[test]
fn the_training_step_on_wgpu_equals_the_cpu_at_atari_shapes() {
    let c = PolicyConfig::categorical(6, 18).with_observation(Observation::ATARI);
    compare_training_step(&c, 2, 8, 2);
}

#[test]
fn inference_on_wgpu_equals_the_cpu() {
    for c in [
        PolicyConfig::categorical(3, 5),
        PolicyConfig::categorical(6, 18).with_observation(Observation::ATARI),
    ] {
        let cpu = Inference::new(&c, 4);
        let mut gpu = Inference::new(&c, 4);
        gpu.to_device(&wgpu());
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let k = 3;
        let chunks = uniform(&mut rng, k * c.demo_len * c.feature_dim);
        let (cpu_demo, gpu_demo) = (cpu.encode_demo(&chunks, k), gpu.encode_demo(&chunks, k));
        assert_close("demo encoding", &gpu_demo, &cpu_demo, 1e-4);
        let h = uniform(&mut rng, k * c.hidden);
        let x = uniform(&mut rng, k * c.feature_dim);
        let frames: Vec<u8> = (0..k * c.observation.map_or(0, |o| o.len()))
            .map(|_| rng.random())
            .collect();
        let (mut on_cpu, mut on_gpu) = (StepOutput::default(), StepOutput::default());
        cpu.step_frames_into(&cpu_demo, &h, &x, &frames, k, &mut on_cpu);
        gpu.step_frames_into(&cpu_demo, &h, &x, &frames, k, &mut on_gpu);
        assert_close("policy", &on_gpu.policy, &on_cpu.policy, 1e-4);
        assert_close("values", &on_gpu.values, &on_cpu.values, 1e-4);
        assert_close("state", &on_gpu.h, &on_cpu.h, 1e-4);
    }
}

#[test]
fn frames_scaled_on_wgpu_equal_the_cpu_bit_for_bit() {
    let o = Observation {
        channels: 1,
        height: 3,
        width: 5,
    };
    // Every byte value, and a length that leaves the last word partly filled.
    let frames: Vec<u8> = (0..2 * o.len()).map(|i| (i * 37 % 256) as u8).collect();
    let cpu = crate::torso::pixels(&frames, 2, &o, &backend::device());
    let gpu = crate::torso::pixels(&frames, 2, &o, &wgpu().device);
    assert_eq!(gpu.dims(), [2, 1, 3, 5]);
    let bits = |t: burn::tensor::Tensor<4>| -> Vec<u32> {
        crate::composed::tests::values(t)
            .iter()
            .map(|x| x.to_bits())
            .collect()
    };
    assert_eq!(bits(gpu), bits(cpu));
}
