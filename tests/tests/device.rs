//! The learner on a device, as processes: a device that is not there stops `dtsil-run` before
//! anything starts, and Key-Door-Treasure learns with the learner on wgpu, to an average
//! return five times the untrained policy's (deploy/test.sh builds the binaries with feature
//! `wgpu` and runs it on Mesa's lavapipe where the machine has no GPU).

use integration_tests::*;

/// The tests' binaries never have the `cuda` feature (deploy/test.sh only checks that it
/// builds), so asking for CUDA is asking for a device this build cannot open.
#[test]
fn a_learner_device_that_is_not_there_is_one_line_and_nothing_starts() {
    let run = unique_run("nocuda");
    let dir = scratch_dir(&run).join("run");
    let mut args = kdt_args(&run, &dir);
    args.extend(["--set", "learner.device=cuda"].map(String::from));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = integration_tests::run("dtsil-run", &refs);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(
        errors[0].contains("learner.device = \"cuda\"") && errors[0].contains("learner.device=cpu"),
        "{err}"
    );
    assert!(err.lines().last().unwrap().starts_with("error:"), "{err}");
    assert!(!dir.exists(), "the run folder was made");
    assert!(leftover_ipc_files(&run).is_empty(), "a member started");
}

/// The average return of the last 40 episodes the run must reach: the untrained policy
/// earns about 0.4 from the start, the route 8. On lavapipe, where an update takes about
/// 14 s, the shipped target (7.5) took 66,117 env steps (65 updates, 537 s); 2 came at
/// 15,685 (15 updates, 273 s) with SL's accuracy at 0.95, so the test shows the device's
/// training at work in half the time. That a step on the device is the CPU's step is
/// policy's device_tests' part.
const WGPU_RUN_TARGET: &str = "run.stop_avg_return=2";

/// Env steps within which the run must reach [`WGPU_RUN_TARGET`]: the bound leaves about
/// four times the 15,685 it took, and fails the test well before CI's limit.
const WGPU_RUN_BOUND: u64 = 60_000;

/// Key-Door-Treasure with the learner on wgpu, one gradient shard (a device takes the whole
/// minibatch at once), from the best route as a demonstration and without the warm-up's
/// random starts, so that the run is short: the policy the device trains must learn to
/// follow the route until the last 40 episodes average five times what it earned untrained.
#[test]
#[cfg_attr(
    not(feature = "wgpu"),
    ignore = "needs the tests built with --features wgpu"
)]
fn key_door_treasure_learns_to_its_target_with_the_learner_on_wgpu() {
    let run = unique_run("wgpu");
    let scratch = scratch_dir(&run);
    let dir = scratch.join("run");
    let demos = scratch.join("demos.json");
    std::fs::write(&demos, KDT_BEST).unwrap();
    let mut args = kdt_args(&run, &dir);
    let budget = WGPU_RUN_BOUND.to_string();
    args.extend(
        [
            "--set",
            "learner.device=wgpu",
            "--set",
            "ppo.gradient_shards=1",
            "--set",
            "env.warmup=0",
            "--set",
            WGPU_RUN_TARGET,
            "--demos",
            demos.to_str().unwrap(),
            "--steps",
            &budget,
        ]
        .map(String::from),
    );
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let summary = train(&refs, &dir);
    assert_eq!(summary["ended_by"], "target return", "{summary}");
    assert_eq!(summary["best_return"], 8.0, "{summary}");
    let log = std::fs::read_to_string(dir.join("learner.log")).unwrap();
    assert!(log.contains("training on wgpu"), "{log}");
}
