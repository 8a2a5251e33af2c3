//! A whole training run on the MuJoCo point maze A (feature `mujoco`): dtsil-run starts the
//! buffer service, the learner and two actors with this build's MuJoCo actor, and the
//! episodes, rollouts and updates carry continuous actions end to end.
#![cfg(feature = "mujoco")]

use integration_tests::{dump, processes_of, train_small};

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/point_maze_a.toml");
const MAP: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../envs/maps/point_maze_a.txt");

#[test]
fn a_point_maze_run_trains_on_continuous_actions_end_to_end() {
    let map = format!("env.map={MAP}");
    let (run, dir, summary) = train_small("maze", CONFIG, 8000, &["--set", &map]);
    assert_eq!(summary["env"], "point-maze");
    assert_eq!(summary["rejected"], serde_json::json!({}), "{summary}");
    assert!(summary["updates"].as_u64().unwrap() >= 2, "{summary}");
    let episodes = dump(&dir, usize::MAX);
    assert!(episodes.len() >= 8, "{} episodes", episodes.len());
    for episode in &episodes {
        let actions = episode["actions"].as_array().unwrap();
        assert_eq!(actions.len(), 1000, "the maze's time limit");
        for a in actions {
            let a = a.as_array().expect("a continuous action is a pair");
            assert_eq!(a.len(), 2);
            assert!(a.iter().all(|v| v.as_f64().unwrap().is_finite()), "{a:?}");
        }
        for e in integration_tests::embeddings_of(episode) {
            assert!(
                e.len() == 3 && (0..22).contains(&e[0]) && (0..22).contains(&e[1]),
                "{e:?}"
            );
            // Maze A's totals: nothing, the key, key and a door, all three.
            assert!([0, 1, 3, 9].contains(&e[2]), "{e:?}");
        }
        // A step's events: the key 1, a door 2, the treasure 6. An agent step is 10
        // physics steps, so the key and the upper door right above it can fall in one
        // (1 + 2), as can the lower door and the treasure beside it (2 + 6).
        for r in episode["rewards"].as_array().unwrap() {
            assert!(
                [0.0, 1.0, 2.0, 3.0, 6.0, 8.0].contains(&r.as_f64().unwrap()),
                "{r}"
            );
        }
    }
    assert!(
        dir.join("checkpoint.bin").exists(),
        "the learner checkpointed"
    );
    let left = processes_of(&run);
    assert!(left.is_empty(), "left running: {left}");
}
