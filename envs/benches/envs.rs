//! Raw env steps per second of the grid domains, through `Box<dyn Env>` as actors use them;
//! with feature `mujoco`, the point maze on MuJoCo (10 physics steps per agent step) beside
//! the spec's reference kinematics on the same random actions; with feature `atari`,
//! Montezuma's Revenge on ALE (4 emulator frames per agent step) with and without building
//! the observation.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use envs::{Env, make_env};
use protocol::Action;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const STEPS: usize = 4096;

/// Takes `actions` in `env`, resetting with the next seed whenever an episode ends.
fn step_through(env: &mut dyn Env, actions: &[Action], seed: &mut u64) {
    for &a in actions {
        let t = env.step(a).expect("valid action");
        if t.done {
            *seed += 1;
            env.reset(*seed);
        }
        black_box(t);
    }
}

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
            b.iter(|| step_through(env.as_mut(), &actions, &mut seed))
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

/// Maze A with random actions in [−1, 1]²: MuJoCo, and the reference kinematics as the
/// figure the simulator is measured against.
#[cfg(feature = "mujoco")]
fn point_maze(c: &mut Criterion) {
    use envs::point_maze::kinematics::Kinematics;
    use envs::point_maze::{PointMaze, load};
    use std::sync::Arc;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actions: Vec<Action> = (0..STEPS)
        .map(|_| Action::Continuous([rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)]))
        .collect();
    let maze = load(None).expect("built-in maze");
    let mut group = c.benchmark_group("point-maze");
    group.throughput(Throughput::Elements(STEPS as u64));
    let mut run = |name: &str, env: &mut dyn Env| {
        env.reset(0);
        group.bench_function(name, |b| {
            b.iter(|| {
                for &a in &actions {
                    let t = env.step(a).expect("valid action");
                    if t.done {
                        env.reset(0);
                    }
                    black_box(t);
                }
            })
        });
    };
    run(
        "step mujoco",
        make_env("point-maze", None, None)
            .expect("built-in maze")
            .as_mut(),
    );
    run(
        "step reference kinematics",
        &mut PointMaze::new(Arc::clone(&maze), Kinematics::new(maze)),
    );
    group.finish();
}

#[cfg(not(feature = "mujoco"))]
fn point_maze(_: &mut Criterion) {}

/// Montezuma's Revenge with uniformly random actions of the 18, no-op frames drawn at each
/// reset: the agent step with o_t (two screens converted, pooled, shrunk, stacked) and
/// without (ALE's four frames and the RAM).
#[cfg(feature = "atari")]
fn montezuma(c: &mut Criterion) {
    use envs::montezuma::{ACTIONS, Montezuma};
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actions: Vec<Action> = (0..STEPS)
        .map(|_| Action::Discrete(rng.random_range(0..ACTIONS)))
        .collect();
    let mut group = c.benchmark_group("montezuma");
    group.throughput(Throughput::Elements(STEPS as u64));
    group.sample_size(10);
    let with = Montezuma::new(None, None).expect("the ROM from deploy/fetch-atari.sh");
    let without = Montezuma::new(None, None)
        .expect("the ROM from deploy/fetch-atari.sh")
        .without_observation();
    for (name, mut env) in [
        ("step with observation", with),
        ("step without observation", without),
    ] {
        let mut seed = 0;
        env.reset(seed);
        group.bench_function(name, |b| {
            b.iter(|| step_through(&mut env, &actions, &mut seed))
        });
    }
    group.finish();
}

#[cfg(not(feature = "atari"))]
fn montezuma(_: &mut Criterion) {}

criterion_group!(benches, envs, point_maze, montezuma);
criterion_main!(benches);
