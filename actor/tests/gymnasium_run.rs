//! The Gymnasium domain (feature `gymnasium`) through the real binaries and the real
//! interpreter: `dtsil-actor replay` against a plain Python loop stepping the same env, the
//! bad declarations `dtsil-run` refuses before any process starts, an env that raises in
//! the middle of a run, and a whole run that learns the tests' corridor. The Python
//! packages come from deploy/fetch-gymnasium.sh (DTSIL_GYMNASIUM_VENV, else the cache).
#![cfg(feature = "gymnasium")]

use integration_tests::{no_process_of, scratch_dir, train_small, unique_run};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TESTS_PYTHON: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/python");
const SHIPPED_PYTHON: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../python");

/// The corridor of tests/python/tiny_env.py as a config declares it, `extra` lines added
/// to [env.gymnasium] and `kwargs` as its kwargs table.
fn corridor_config(extra: &str, kwargs: &str) -> String {
    format!(
        r#"[run]
stop_avg_return = 1.2
max_deaths_per_minute = 2

[env]
name = "gymnasium"

[env.gymnasium]
factory = "tiny_env:make"
embedding = "tiny_env:embedding"
fields = ["cell"]
sizes = [8]
actions = 3
time_limit = 30
max_return = 1.25
return_scale = 4
layout_seed = 3
warmup = 2
python_path = ["{TESTS_PYTHON}"]
{extra}

[env.gymnasium.kwargs]
length = 8
{kwargs}

[buffer]
satisfactory_return = 1.25
"#
    )
}

fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn dtsil_actor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dtsil-actor"))
        .args(args)
        .output()
        .unwrap()
}

/// `dtsil-actor replay --env gymnasium --config CONFIG --json …`.
fn replay(config: &Path, seed: u64, warmup: usize, actions: &[u32]) -> Value {
    let actions: Vec<String> = actions.iter().map(u32::to_string).collect();
    let (seed, warmup) = (seed.to_string(), warmup.to_string());
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "gymnasium",
        "--config",
        config.to_str().unwrap(),
        "--seed",
        &seed,
        "--warmup",
        &warmup,
        "--actions",
        &actions.join(","),
        "--json",
    ]);
    assert!(out.status.success(), "{out:?}");
    serde_json::from_slice(&out.stdout).unwrap()
}

/// tests/python/loop.py in the venv's Python: the same env, reset seed and actions.
fn python_loop(spec: Value) -> Value {
    let (venv, _) = envs::gymnasium::python::default_venv();
    let python = venv.join("bin/python");
    let out = Command::new(&python)
        .arg(Path::new(TESTS_PYTHON).join("loop.py"))
        .arg(spec.to_string())
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}; run deploy/fetch-gymnasium.sh", python.display()));
    assert!(out.status.success(), "{out:?}");
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The replay and the loop agree on e_0 and, step for step, on the reward, termination,
/// truncation and e_t.
fn assert_same(replay: &Value, reference: &Value, actions: usize) {
    assert_eq!(replay["start"], reference["start"], "e_0");
    let ours = replay["steps"].as_array().unwrap();
    let theirs = reference["steps"].as_array().unwrap();
    assert_eq!(ours.len(), actions, "{replay}");
    assert_eq!(theirs.len(), actions, "{reference}");
    for (t, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert_eq!(a["embedding"], b["embedding"], "t = {t}");
        let (ra, rb) = (a["reward"].as_f64().unwrap(), b["reward"].as_f64().unwrap());
        assert!((ra - rb).abs() < 1e-6, "t = {t}: reward {ra} against {rb}");
        for key in ["terminated", "truncated"] {
            assert_eq!(
                a[key].as_f64() == Some(1.0),
                b[key].as_bool().unwrap(),
                "t = {t}: {key}"
            );
        }
        let ended = b["terminated"].as_bool().unwrap() || b["truncated"].as_bool().unwrap();
        assert_eq!(a["done"].as_bool().unwrap(), ended, "t = {t}");
    }
}

/// Deterministic actions in 0..n for a test, without an RNG crate.
fn actions(n: u32, count: usize, salt: u64) -> Vec<u32> {
    let mut x = salt
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..count)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 33) % u64::from(n)) as u32
        })
        .collect()
}

#[test]
fn replays_match_a_python_loop_step_for_step() {
    let dir = scratch_dir(&unique_run("gym-replay"));
    // The corridor, to its end: rewards of 0.25 and 1, and the termination.
    let corridor = write_config(&dir, "corridor.toml", &corridor_config("", ""));
    // Right, left, stay, then right to the end: 3 + (7 − start) actions.
    let to_the_end = [1, 0, 2, 1, 1, 1, 1, 1, 1, 1];
    let ours = replay(&corridor, 0, 0, &[]);
    let start = ours["start"][0].as_u64().unwrap() as usize;
    let steps = to_the_end.len() - start;
    let ours = replay(&corridor, 0, 0, &to_the_end[..steps]);
    let reference = python_loop(json!({
        "factory": "tiny_env:make", "kwargs": {"length": 8}, "embedding": "tiny_env:embedding",
        "python_path": [TESTS_PYTHON], "seed": 3, "return_scale": 4, "actions": &to_the_end[..steps],
    }));
    assert_same(&ours, &reference, steps);
    assert_eq!(
        ours["steps"].as_array().unwrap().last().unwrap()["done"],
        true
    );
    // MiniGrid through the shipped module: 60 steps of a fixed random walk.
    let minigrid = write_config(
        &dir,
        "minigrid.toml",
        &format!(
            r#"[env]
name = "gymnasium"

[env.gymnasium]
factory = "dtsil_minigrid:make"
embedding = "dtsil_minigrid:embedding"
fields = ["x", "y", "direction", "carrying", "doors_open"]
sizes = [16, 16, 4, 11, 2]
actions = 7
time_limit = 1000
return_scale = 10
layout_seed = 5
python_path = ["{SHIPPED_PYTHON}"]

[env.gymnasium.kwargs]
env_id = "MiniGrid-DoorKey-8x8-v0"
"#
        ),
    );
    let walk = actions(7, 60, 1);
    let ours = replay(&minigrid, 0, 0, &walk);
    let reference = python_loop(json!({
        "factory": "dtsil_minigrid:make", "kwargs": {"env_id": "MiniGrid-DoorKey-8x8-v0"},
        "embedding": "dtsil_minigrid:embedding", "python_path": [SHIPPED_PYTHON], "seed": 5,
        "return_scale": 10, "actions": walk,
    }));
    assert_same(&ours, &reference, walk.len());
    let cells: std::collections::BTreeSet<String> = ours["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| format!("{}", s["embedding"]))
        .collect();
    assert!(cells.len() > 5, "the walk moves the agent: {cells:?}");
}

#[test]
fn the_warm_up_is_the_seeds_and_the_layout_stays() {
    let dir = scratch_dir(&unique_run("gym-warmup"));
    let config = write_config(&dir, "corridor.toml", &corridor_config("", ""));
    let start = |seed| replay(&config, seed, 4, &[])["start"].clone();
    let starts: Vec<Value> = (0..8).map(start).collect();
    assert_eq!(
        starts,
        (0..8).map(start).collect::<Vec<_>>(),
        "a seed repeats its start"
    );
    let distinct: std::collections::BTreeSet<String> =
        starts.iter().map(Value::to_string).collect();
    assert!(
        distinct.len() > 1,
        "the warm-up moves the start: {starts:?}"
    );
    // Without a warm-up every episode starts on the fixed layout's start cell.
    let fixed: std::collections::BTreeSet<String> = (0..8)
        .map(|s| replay(&config, s, 0, &[])["start"].to_string())
        .collect();
    assert_eq!(fixed.len(), 1, "{fixed:?}");
    // A layout per episode: the reset's seed is the episode's, and the starts differ.
    let per_episode = write_config(
        &dir,
        "per-episode.toml",
        &corridor_config("layout = \"per-episode\"", ""),
    );
    let drawn: std::collections::BTreeSet<String> = (0..8)
        .map(|s| replay(&per_episode, s, 0, &[])["start"].to_string())
        .collect();
    assert!(drawn.len() > 1, "{drawn:?}");
}

/// `dtsil-run` with a config, expected to stop before any member starts.
fn refused(dir: &Path, run: &str, name: &str, config: &str) -> String {
    let path = write_config(dir, name, config);
    let run_dir = dir.join(name.replace(".toml", ""));
    let out = integration_tests::run(
        "dtsil-run",
        &[
            "--config",
            path.to_str().unwrap(),
            "--run",
            run,
            "--run-dir",
            run_dir.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(1), "{name}: {out:?}");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let last = err.lines().last().unwrap_or_default().to_owned();
    assert!(last.starts_with("error:"), "{name}: {err}");
    assert!(!err.contains("panicked"), "{name}: {err}");
    assert!(
        !run_dir.join("actor-0.log").exists(),
        "{name}: no member started"
    );
    last
}

#[test]
fn bad_declarations_are_one_line_errors_and_start_nothing() {
    let run = unique_run("gym-bad");
    let dir = scratch_dir(&run);
    let cases = [
        (
            "module.toml",
            corridor_config("", "").replace("tiny_env:make", "no_such_module:make"),
            vec![
                "env.gymnasium.factory",
                "ModuleNotFoundError",
                "no_such_module",
            ],
        ),
        (
            "id.toml",
            corridor_config("", "")
                .replace("factory = \"tiny_env:make\"", "id = \"NoSuchEnv-v0\"")
                .replace("length = 8", ""),
            vec!["env.gymnasium.id", "NoSuchEnv-v0", "gymnasium.make raised"],
        ),
        (
            "list.toml",
            corridor_config("", "").replace("tiny_env:embedding", "tiny_env:a_list"),
            vec![
                "tiny_env:a_list returned [",
                "(a list)",
                "a tuple of integers",
            ],
        ),
        (
            "floats.toml",
            corridor_config("", "").replace("tiny_env:embedding", "tiny_env:floats"),
            vec!["tiny_env:floats returned (", "a tuple of integers"],
        ),
        (
            "growing.toml",
            corridor_config("", "").replace("tiny_env:embedding", "tiny_env:growing"),
            vec!["tiny_env:growing returned 2 integers", "declares 1 (cell)"],
        ),
        (
            "actions.toml",
            corridor_config("", "").replace("actions = 3", "actions = 4"),
            vec!["env.gymnasium.actions = 4", "Discrete(3)", "actions = 3"],
        ),
        (
            "outside.toml",
            corridor_config("", "").replace("sizes = [8]", "sizes = [2]"),
            vec!["outside 0..2", "env.gymnasium.sizes"],
        ),
        (
            "section.toml",
            "[env]\nname = \"gymnasium\"\n".to_owned(),
            vec!["[env.gymnasium]"],
        ),
    ];
    for (name, config, needles) in cases {
        let line = refused(&dir, &run, name, &config);
        for needle in needles {
            assert!(line.contains(needle), "{name}: `{needle}` in {line}");
        }
    }
    assert!(no_process_of(&run));
}

#[test]
fn an_env_that_raises_ends_its_actor_with_the_traceback() {
    let run = unique_run("gym-raise");
    let dir = scratch_dir(&run);
    // No warm-up: the door check's one step (left, from the start cell 2) passes, and the
    // run's first step from cell 3 raises.
    let raising = corridor_config("", "raise_at = 3").replace("warmup = 2", "warmup = 0");
    let config = write_config(&dir, "raise.toml", &raising);
    let run_dir = dir.join("run");
    let out = integration_tests::run(
        "dtsil-run",
        &[
            "--config",
            config.to_str().unwrap(),
            "--run",
            &run,
            "--run-dir",
            run_dir.to_str().unwrap(),
            "--actors",
            "1",
        ],
    );
    // Every restart meets the broken cell again: the restart rule stops the run.
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    let last = err.lines().last().unwrap();
    for needle in [
        "actor-0 exited",
        "RuntimeError: the corridor broke at cell 3",
        "tiny_env.py:",
        "in step",
        "the run is stopped",
    ] {
        assert!(last.contains(needle), "`{needle}` in {last}");
    }
    let log = std::fs::read_to_string(run_dir.join("actor-0.log")).unwrap();
    assert!(
        log.contains("RuntimeError: the corridor broke at cell 3"),
        "{log}"
    );
    assert!(no_process_of(&run));
}

#[test]
fn a_gymnasium_run_learns_the_corridor() {
    let dir = scratch_dir(&unique_run("gym-config"));
    let config = write_config(&dir, "corridor.toml", &corridor_config("", ""));
    let (run, run_dir, summary) = train_small("gym-learn", config.to_str().unwrap(), 200_000, &[]);
    assert_eq!(summary["env"], "gymnasium");
    assert_eq!(summary["rejected"], json!({}), "{summary}");
    assert_eq!(summary["ended_by"], "target return", "{summary}");
    for episode in integration_tests::dump(&run_dir, 200) {
        for e in integration_tests::embeddings_of(&episode) {
            // (cell, return level): the return times 4, so 0, the bonus's 1, and 5 at the end.
            assert!(
                e.len() == 2 && (0..8).contains(&e[0]) && [0, 1, 5].contains(&e[1]),
                "{e:?}"
            );
        }
    }
    assert!(no_process_of(&run));
}
