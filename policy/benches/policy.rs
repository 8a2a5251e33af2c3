//! Costs on the actor's and the learner's hot paths, on the CPU backend or, with
//! `DTSIL_BENCH_DEVICE=wgpu` or `cuda` (and the feature of that name), on that device: the
//! groups' names then end in `@wgpu` or `@cuda`, and the gradient-shard variants are left
//! out (a device takes the whole minibatch at once).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use policy::{
    ComputeDevice, Inference, Observation, OpenedDevice, PolicyConfig, PpoHyper, PpoTargets,
    StepOutput, Trainer,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod batches;
use batches::{batch, uniform};

/// The device of `DTSIL_BENCH_DEVICE` (default: the CPU backend), opened.
fn bench_device() -> (ComputeDevice, OpenedDevice) {
    let name = std::env::var("DTSIL_BENCH_DEVICE").unwrap_or_else(|_| "cpu".into());
    let device: ComputeDevice = name.parse().unwrap_or_else(|e| panic!("{e}"));
    let opened = device.open().unwrap_or_else(|e| panic!("{e}"));
    eprintln!("benchmarking on {}", opened.name);
    (device, opened)
}

/// A group's name: as it always was on the CPU, with the device's name after `@` elsewhere.
fn group_name(base: &str, device: ComputeDevice) -> String {
    match device {
        ComputeDevice::Cpu => base.to_owned(),
        other => format!("{base}@{}", other.as_str()),
    }
}

/// The gradient-shard counts to time: 1 and 2 on the CPU, 1 on a device.
fn shard_counts(device: ComputeDevice) -> &'static [usize] {
    match device {
        ComputeDevice::Cpu => &[1, 2],
        _ => &[1],
    }
}

fn inference(cr: &mut Criterion) {
    let (device, opened) = bench_device();
    let c = PolicyConfig::categorical(5, 5);
    let mut inf = Inference::new(&c, 1);
    inf.to_device(&opened);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let chunk = uniform(&mut rng, c.demo_len * c.feature_dim);
    cr.bench_function(&group_name("encode_demo/1 chunk", device), |b| {
        b.iter(|| black_box(inf.encode_demo(black_box(&chunk), 1)))
    });
    let enc = inf.encode_demo(&chunk, 1);
    let mut group = cr.benchmark_group(group_name("inference_step", device));
    for k in [1usize, 16, 64] {
        let demo = enc.repeat(k);
        let h = uniform(&mut rng, k * c.hidden);
        let x = uniform(&mut rng, k * c.feature_dim);
        let mut out = StepOutput::default();
        group.throughput(Throughput::Elements(k as u64));
        group.bench_with_input(BenchmarkId::from_parameter(k), &k, |b, &k| {
            b.iter(|| inf.step_into(black_box(&demo), black_box(&h), black_box(&x), k, &mut out))
        });
    }
    group.finish();
}

fn training(cr: &mut Criterion) {
    let (device, opened) = bench_device();
    let c = PolicyConfig::categorical(5, 5);
    let mut trainer = Trainer::new(&c, 1, PpoHyper::default());
    trainer.to_device(&opened);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let ppo = batch(&c, 32, 32, &mut rng);
    let n = 32 * 32;
    let targets = PpoTargets {
        old_log_probs: vec![-(5f32.ln()); n],
        advantages: uniform(&mut rng, n),
        returns: uniform(&mut rng, n),
        old_values: vec![0.0; n],
        behaviour_weights: Vec::new(),
    };
    let sl = batch(&c, 32, 8, &mut rng);
    // The learner's minibatches on Key-Door-Treasure (F = 3): B sequences × T steps of PPO
    // plus the SL batch (32 windows × 8), for the shapes the config can give, on 1 or 2
    // gradient shards.
    let kdt = PolicyConfig::categorical(3, 5);
    let mut learner = Trainer::new(&kdt, 1, PpoHyper::default());
    learner.to_device(&opened);
    let sl_small = batch(&kdt, 32, 8, &mut rng);
    let mut group = cr.benchmark_group(group_name("train_step", device));
    group.sample_size(10);
    let shapes = [8usize, 32].into_iter().flat_map(|b| {
        shard_counts(device)
            .iter()
            .map(move |&shards| (b, 32usize, shards))
    });
    for (b, t, shards) in shapes {
        learner.set_shards(shards);
        let ppo_kdt = batch(&kdt, b, t, &mut rng);
        let targets_kdt = PpoTargets {
            old_log_probs: vec![-(5f32.ln()); b * t],
            advantages: uniform(&mut rng, b * t),
            returns: uniform(&mut rng, b * t),
            old_values: vec![0.0; b * t],
            behaviour_weights: Vec::new(),
        };
        group.throughput(Throughput::Elements((b * t) as u64));
        group.bench_function(
            format!("kdt ppo {b}x{t} + sl 32x8, {shards} shards"),
            |bench| {
                bench.iter(|| {
                    black_box(learner.step(Some((&ppo_kdt, &targets_kdt)), Some(&sl_small), 1.0))
                })
            },
        );
    }
    group.throughput(Throughput::Elements(1));
    group.bench_function("ppo 32x32 + sl 32x8", |b| {
        b.iter(|| black_box(trainer.step(Some((&ppo, &targets)), Some(&sl), 1.0)))
    });
    group.bench_function("evaluate 32x32 (forward only)", |b| {
        b.iter(|| black_box(trainer.evaluate(&ppo)))
    });
    group.bench_function("weights", |b| b.iter(|| black_box(trainer.weights())));
    let bytes = trainer.weights();
    let mut inf = Inference::new(&c, 3);
    inf.to_device(&opened);
    group.bench_function("load_weights", |b| {
        b.iter(|| inf.load_weights(black_box(&bytes)).unwrap())
    });
    group.finish();
}

/// The pixel policy at Atari's shapes: 6 embedding features, 18 actions, 84 × 84 × 4 frames
/// through the convolutional torso.
fn pixel_policy(cr: &mut Criterion) {
    let (device, opened) = bench_device();
    let c = PolicyConfig::categorical(6, 18).with_observation(Observation::ATARI);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut group = cr.benchmark_group(group_name("pixel_policy", device));
    group.sample_size(10);
    let mut inf = Inference::new(&c, 1);
    inf.to_device(&opened);
    let chunk = uniform(&mut rng, c.demo_len * c.feature_dim);
    let k = 16;
    let demo = inf.encode_demo(&chunk, 1).repeat(k);
    let h = uniform(&mut rng, k * c.hidden);
    let x = uniform(&mut rng, k * c.feature_dim);
    let frames: Vec<u8> = (0..k * Observation::ATARI.len())
        .map(|_| rng.random())
        .collect();
    let mut out = StepOutput::default();
    group.throughput(Throughput::Elements(k as u64));
    group.bench_function("inference_step/16", |b| {
        b.iter(|| inf.step_frames_into(&demo, &h, &x, black_box(&frames), k, &mut out))
    });
    let mut trainer = Trainer::new(&c, 1, PpoHyper::default());
    trainer.to_device(&opened);
    let (b, t) = (8, 32);
    let ppo = batch(&c, b, t, &mut rng);
    let sl = batch(&c, 32, 8, &mut rng);
    let targets = PpoTargets {
        old_log_probs: vec![-(18f32.ln()); b * t],
        advantages: uniform(&mut rng, b * t),
        returns: uniform(&mut rng, b * t),
        old_values: vec![0.0; b * t],
        behaviour_weights: Vec::new(),
    };
    group.throughput(Throughput::Elements((b * t) as u64));
    for &shards in shard_counts(device) {
        trainer.set_shards(shards);
        group.bench_function(
            format!("montezuma ppo {b}x{t} + sl 32x8, {shards} shards"),
            |bench| bench.iter(|| black_box(trainer.step(Some((&ppo, &targets)), Some(&sl), 1.0))),
        );
    }
    group.bench_function(format!("evaluate {b}x{t} (forward only)"), |bench| {
        bench.iter(|| black_box(trainer.evaluate(&ppo)))
    });
    group.finish();
}

criterion_group!(benches, inference, training, pixel_policy);
criterion_main!(benches);
