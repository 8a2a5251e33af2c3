//! Finds a route through Montezuma's Revenge's first room that takes the key (+100) and
//! then opens a door (+300) without losing a life, by exploring from the best-known state
//! of every cell (Go-Explore's loop over ALE's saved states), and writes its actions as
//! the JSON array `dtsil-actor replay --env montezuma --noops 0 --actions @FILE` takes.
//!
//! `cargo run --release -p envs --features atari --example montezuma_route [OUT]`
//! (default `envs/routes/montezuma_key_door.json`; the ROM from deploy/fetch-atari.sh).

use envs::montezuma::{Montezuma, Snapshot};
use envs::{Env, montezuma::ACTIONS};
use protocol::{Action, Embedding};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// The best way known into a cell: the highest return, then the fewest steps.
struct Cell {
    total: f32,
    actions: Vec<u32>,
    snapshot: Snapshot,
    chosen: u32,
}

/// Steps of one exploration from a chosen cell; the chance to repeat the last action.
const EXPLORE_STEPS: usize = 60;
const REPEAT: f64 = 0.9;
const GOAL: f32 = 400.0;

fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "envs/routes/montezuma_key_door.json".into());
    let mut env = Montezuma::new(None, None)
        .unwrap_or_else(|e| {
            eprintln!("error: {e}");
            std::process::exit(1)
        })
        .without_observation();
    env.fix_noops(0);
    let start = env.reset(0);
    let lives = env.lives();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut archive: HashMap<Embedding, Cell> = HashMap::new();
    archive.insert(
        start,
        Cell {
            total: 0.0,
            actions: Vec::new(),
            snapshot: env.snapshot(),
            chosen: 0,
        },
    );
    let mut steps = 0u64;
    for round in 0.. {
        // Go-Explore's weight 1/√(times chosen + 1), over cells in a fixed order.
        let mut keys: Vec<&Embedding> = archive.keys().collect();
        keys.sort();
        let weights: Vec<f64> = keys
            .iter()
            .map(|k| 1.0 / (f64::from(archive[*k].chosen) + 1.0).sqrt())
            .collect();
        let mut pick = rng.random::<f64>() * weights.iter().sum::<f64>();
        let mut chosen = *keys[0];
        for (k, w) in keys.iter().zip(&weights) {
            pick -= w;
            if pick <= 0.0 {
                chosen = **k;
                break;
            }
        }
        let cell = archive.get_mut(&chosen).expect("chosen from the archive");
        cell.chosen += 1;
        env.restore(&cell.snapshot);
        let (mut total, mut actions) = (cell.total, cell.actions.clone());
        let mut action = rng.random_range(0..ACTIONS);
        for _ in 0..EXPLORE_STEPS {
            if rng.random::<f64>() > REPEAT {
                action = rng.random_range(0..ACTIONS);
            }
            let step = env.step(Action::Discrete(action)).expect("a valid action");
            steps += 1;
            actions.push(action);
            total += step.reward;
            if env.lives() < lives || step.done {
                break;
            }
            let better = archive.get(&step.embedding).is_none_or(|c| {
                total > c.total || (total == c.total && actions.len() < c.actions.len())
            });
            if better {
                let chosen = archive.get(&step.embedding).map_or(0, |c| c.chosen);
                archive.insert(
                    step.embedding,
                    Cell {
                        total,
                        actions: actions.clone(),
                        snapshot: env.snapshot(),
                        chosen,
                    },
                );
            }
            if total >= GOAL {
                let json = serde_json::to_string(&actions).expect("numbers serialise");
                std::fs::write(&out, json + "\n").expect("the route file is writable");
                println!(
                    "return {total} in {} steps after {round} explorations ({steps} steps tried, {} cells); wrote {out}",
                    actions.len(),
                    archive.len()
                );
                return;
            }
        }
        if round % 2_000 == 0 {
            let best = archive.values().map(|c| c.total).fold(0.0, f32::max);
            eprintln!(
                "{round} explorations, {steps} steps, {} cells, best {best}",
                archive.len()
            );
        }
    }
}
