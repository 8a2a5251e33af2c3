//! Draws the optimal trajectories of both grid domains (found by exhaustive search, as the
//! red line of the paper's Fig. 6) and the cells visited by random episodes (like the buffer
//! pictures of Fig. 5), as PNG files and text.
//!
//! `cargo run -p actor --example render_trajectories [DIR]` (default `target/pictures`).

use envs::grid::GridEnv;
use envs::render;
use envs::search::search;
use envs::{Domain, Env, key_door_treasure, toy_montezuma};
use protocol::{Action, Embedding};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

/// The highest-return route from the map's start within the time limit, as e_0, e_1, ….
fn optimal(env: &mut GridEnv) -> Vec<Embedding> {
    let mut trajectory = vec![env.reset_with_warmup([])];
    let tree = search(env, env.time_limit());
    for action in tree.route_to(tree.best()) {
        let step = env
            .step(Action::Discrete(action))
            .expect("a searched route replays");
        trajectory.push(step.embedding);
    }
    trajectory
}

/// Episodes of uniformly random actions after a seeded reset.
fn random_episodes(env: &mut GridEnv, count: u64) -> Vec<Vec<Embedding>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..count)
        .map(|seed| {
            let mut trajectory = vec![env.reset(seed)];
            while !env.is_done() {
                let action = Action::Discrete(rng.random_range(0..5));
                trajectory.push(env.step(action).expect("valid action").embedding);
            }
            trajectory
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/pictures"));
    std::fs::create_dir_all(&dir)?;
    let domains = [
        ("kdt", key_door_treasure::new(None, None)?, 200),
        ("toy_montezuma", toy_montezuma::new(None, None)?, 50),
    ];
    for (name, mut env, episodes) in domains {
        let start = env.reset_with_warmup([]);
        render::save_png(
            &render::state_image(env.canvas(), &start),
            &dir.join(format!("{name}_state.png")),
        )?;

        let best = optimal(&mut env);
        let path = dir.join(format!("{name}_trajectory.png"));
        render::save_png(&render::trajectory_image(env.canvas(), &best), &path)?;
        println!(
            "{}: optimal return {} in {} steps -> {}",
            env.name(),
            best.last().map_or(0, |e| *e.values().last().unwrap_or(&0)),
            best.len() - 1,
            path.display()
        );
        print!("{}", render::trajectory_text(env.canvas(), &best));

        let visits = random_episodes(&mut env, episodes);
        env.reset_with_warmup([]);
        let path = dir.join(format!("{name}_visits.png"));
        render::save_png(&render::visits_image(env.canvas(), &visits), &path)?;
        println!("{episodes} random episodes -> {}", path.display());
        print!("{}", render::visits_text(env.canvas(), &visits));
    }
    println!("{}", render::TEXT_LEGEND);
    Ok(())
}
