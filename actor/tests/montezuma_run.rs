//! Training runs on Atari Montezuma's Revenge (feature `atari`): dtsil-run starts the buffer
//! service, the learner and the actors with this build's ALE actor; the pixel policy acts
//! on the stacked frames and the learner trains on the frames the rollouts carry.
#![cfg(feature = "atari")]

use integration_tests::{SMALL, dump, processes_of, scratch_dir, unique_run};
use serde_json::Value;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/montezuma.toml");

#[test]
fn ppo_exp_trains_the_pixel_policy_on_the_rollouts_frames() {
    let run = unique_run("atari");
    let dir = scratch_dir(&run).join("run");
    let mut args = vec![
        "--config",
        CONFIG,
        "--algo",
        "ppo-exp",
        "--run",
        &run,
        "--run-dir",
        dir.to_str().unwrap(),
        "--actors",
        "2",
        "--steps",
        "1600",
    ];
    args.extend(SMALL);
    let out = integration_tests::run("dtsil-run", &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["env"], "montezuma");
    assert_eq!(summary["algo"], "ppo-exp");
    // Every rollout passed the learner's checks, frames included, and was trained on.
    assert_eq!(summary["rejected"], serde_json::json!({}), "{summary}");
    assert!(summary["updates"].as_u64().unwrap() >= 2, "{summary}");
    let learner_log = std::fs::read_to_string(dir.join("learner.log")).unwrap();
    assert!(
        learner_log.contains("observation 4 × 84 × 84 through the convolutional torso"),
        "{learner_log}"
    );
    let episodes = dump(&dir, usize::MAX);
    assert!(
        !episodes.is_empty(),
        "random play ends games within the budget"
    );
    for episode in episodes {
        for a in episode["actions"].as_array().unwrap() {
            assert!(a.as_u64().unwrap() < 18, "{a}");
        }
        for e in episode["embeddings"].as_array().unwrap() {
            // (level, room, bin_x, bin_y, keys).
            assert_eq!(e.as_array().unwrap().len(), 5, "{e}");
        }
    }
    assert!(
        dir.join("checkpoint.bin").exists(),
        "the learner checkpointed"
    );
    let left = processes_of(&run);
    assert!(left.is_empty(), "left running: {left}");
}

#[test]
fn dtsil_with_its_sl_term_on_atari_is_refused_in_one_line() {
    let run = unique_run("atari-sl");
    let dir = scratch_dir(&run).join("run");
    let out = integration_tests::run(
        "dtsil-run",
        &[
            "--config",
            CONFIG,
            "--run",
            &run,
            "--run-dir",
            dir.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains("--algo ppo, ppo-exp or ppo-sil"),
        "{stderr}"
    );
    let left = processes_of(&run);
    assert!(left.is_empty(), "left running: {left}");
}
