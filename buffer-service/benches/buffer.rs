//! In-process cost of Alg. 2 (UpdateBuffer) per step and of Alg. 3 (SampleDemo) per draw.

use buffer_service::buffer::TrajectoryBuffer;
use buffer_service::sampling;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use experiment::config::BufferConfig;
use protocol::{Action, Embedding, Episode, EpisodeHeader, SitOut, Step};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const EPISODE_LEN: usize = 1000;

/// Random walks on a 41×41 grid with sparse rewards; embedding (x, y, return).
fn episodes(count: usize, seed: u64) -> Vec<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let (mut x, mut y, mut ret) = (0i32, 0i32, 0i32);
            let e = |x, y, r| Embedding::new(&[x, y, r]).unwrap();
            let start = e(x, y, ret);
            let steps = (0..EPISODE_LEN)
                .map(|_| {
                    let a = rng.random_range(0..5u32);
                    match a {
                        0 => y = (y - 1).max(-20),
                        1 => y = (y + 1).min(20),
                        2 => x = (x - 1).max(-20),
                        3 => x = (x + 1).min(20),
                        _ => {}
                    }
                    let r = i32::from(x == 20 && y == 20 && ret < 3);
                    ret += r;
                    Step {
                        action: Action::Discrete(a),
                        reward: r as f32,
                        embedding: e(x, y, ret),
                    }
                })
                .collect();
            Episode {
                header: EpisodeHeader::default(),
                start,
                steps,
            }
        })
        .collect()
}

fn update_buffer(c: &mut Criterion) {
    let warm = episodes(200, 1);
    let fresh = episodes(64, 2);
    let mut group = c.benchmark_group("alg2_update_buffer");
    group.throughput(Throughput::Elements(EPISODE_LEN as u64));
    group.bench_function("1000_step_episode", |b| {
        let mut buffer = TrajectoryBuffer::new();
        for ep in &warm {
            buffer.update(ep);
        }
        let mut i = 0;
        b.iter(|| {
            buffer.update(black_box(&fresh[i % fresh.len()]));
            i += 1;
        });
    });
    group.finish();
}

fn sample_demo(c: &mut Criterion) {
    let mut buffer = TrajectoryBuffer::new();
    for ep in episodes(200, 3) {
        buffer.update(&ep);
    }
    let explore = BufferConfig {
        satisfactory_return: f64::INFINITY,
        ..BufferConfig::default()
    };
    let imitate = BufferConfig {
        satisfactory_return: 0.0,
        ..BufferConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    // An actor asks for its episode's start.
    let start = buffer.state().from_start.keys().next().copied();
    let mut group = c.benchmark_group("alg3_sample_demo");
    group.bench_function("explore", |b| {
        b.iter(|| {
            sampling::sample_demo(&buffer, &explore, start.as_ref(), SitOut::Nothing, &mut rng)
        })
    });
    group.bench_function("imitate_top_1pct", |b| {
        b.iter(|| {
            sampling::sample_demo(&buffer, &imitate, start.as_ref(), SitOut::Nothing, &mut rng)
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = update_buffer, sample_demo
}
criterion_main!(benches);
