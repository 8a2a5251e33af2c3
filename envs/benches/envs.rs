//! Raw env steps per second of the grid domains, through `Box<dyn Env>` as actors use them.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use envs::{Env, make_env};
use protocol::Action;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const STEPS: usize = 4096;

fn envs(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actions: Vec<Action> = (0..STEPS)
        .map(|_| Action::Discrete(rng.random_range(0..5)))
        .collect();
    for name in ["key-door-treasure", "toy-montezuma"] {
        let mut env: Box<dyn Env> = make_env(name, None, None).expect("built-in map");
        let mut group = c.benchmark_group(name);
        group.throughput(Throughput::Elements(STEPS as u64));
        // Episodes restart without warm-up so the figure is the step alone.
        let mut plain: Box<dyn Env> = make_env(name, None, Some(0)).expect("built-in map");
        plain.reset(0);
        group.bench_function("step", |b| {
            b.iter(|| {
                for &a in &actions {
                    let t = plain.step(a).expect("valid action");
                    if t.done {
                        plain.reset(0);
                    }
                    black_box(t);
                }
            })
        });
        let mut seed = 0;
        env.reset(seed);
        group.bench_function("step with seeded warm-up resets", |b| {
            b.iter(|| {
                for &a in &actions {
                    let t = env.step(a).expect("valid action");
                    if t.done {
                        seed += 1;
                        env.reset(seed);
                    }
                    black_box(t);
                }
            })
        });
        group.throughput(Throughput::Elements(1));
        group.bench_function("reset", |b| {
            b.iter(|| {
                seed += 1;
                black_box(env.reset(seed))
            })
        });
        group.finish();
    }
}

criterion_group!(benches, envs);
criterion_main!(benches);
