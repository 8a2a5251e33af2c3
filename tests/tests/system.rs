//! The whole system as processes: `dtsil-run` starts the buffer service, the learner and two
//! actors on a run of their own, for a short budget.

use integration_tests::*;
use protocol::metrics::Metrics;
use serde_json::Value;
use std::fs;
use std::path::{Path, PathBuf};

fn dtsil_run(run: &str, dir: &Path, extra: &[&str]) -> Value {
    let mut args = small_kdt_args(run, dir);
    args.extend(extra.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = integration_tests::run("dtsil-run", &refs);
    assert!(
        out.status.success(),
        "dtsil-run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        dir.to_str().unwrap()
    );
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn the_system_trains_and_stops_cleanly() {
    let run = unique_run("sys");
    let dir = scratch_dir(&run).join("run");
    let summary = dtsil_run(&run, &dir, &["--steps", "40000"]);

    // Episodes flowed and the buffer grew.
    assert!(
        summary["env_steps"].as_u64().unwrap() >= 40_000,
        "{summary}"
    );
    assert!(summary["episodes"].as_u64().unwrap() > 500, "{summary}");
    assert!(
        summary["distinct_embeddings"].as_u64().unwrap() > 20,
        "{summary}"
    );
    assert_eq!(summary["ended_by"], "step budget");
    // The learner updated, and the actors picked up newer weights as it did.
    let updates = summary["updates"].as_u64().unwrap();
    assert!(updates >= 3, "{summary}");
    let episodes = dump(&dir, usize::MAX);
    let versions: Vec<u64> = episodes
        .iter()
        .map(|e| e["header"]["weight_version"].as_u64().unwrap())
        .collect();
    assert_eq!(versions[0], 0);
    assert!(
        *versions.iter().max().unwrap() >= 2,
        "versions seen: {:?}",
        versions.last()
    );
    for actor in 0..2 {
        let mine: Vec<u64> = episodes
            .iter()
            .filter(|e| e["header"]["actor"] == actor)
            .map(|e| e["header"]["weight_version"].as_u64().unwrap())
            .collect();
        assert!(!mine.is_empty());
        assert!(
            mine.windows(2).all(|w| w[0] <= w[1]),
            "actor {actor} went back in versions"
        );
    }
    // Metrics, a checkpoint, the curves.
    let lines = metrics(&dir);
    assert_eq!(lines.len() as u64, updates);
    assert_eq!(summary["algo"], "dtsil");
    assert!(
        lines.iter().all(|l| l.count_bonus_mean.is_none()),
        "DTSIL has no count bonus"
    );
    assert!(dir.join("checkpoint.bin").exists());
    assert!(dir.join("curves.png").exists());
    // Everything stopped and nothing is left in shared memory.
    assert!(no_process_of(&run));
    assert!(
        leftover_ipc_files(&run).is_empty(),
        "{:?}",
        leftover_ipc_files(&run)
    );
}

#[test]
fn envs_beyond_the_trained_ones_feed_the_buffer_alone() {
    let run = unique_run("wide");
    let dir = scratch_dir(&run).join("run");
    let extra = [
        "--steps",
        "20000",
        "--set",
        "actors.envs=8",
        "--set",
        "actors.trained_envs=2",
    ];
    let summary = dtsil_run(&run, &dir, &extra);
    let env_steps = summary["env_steps"].as_u64().unwrap();
    // Every env of both actors sent episodes to the buffer.
    let episodes = dump(&dir, usize::MAX);
    for actor in 0..2 {
        for env in 0..8 {
            assert!(
                episodes
                    .iter()
                    .any(|e| e["header"]["actor"] == actor && e["header"]["env"] == env),
                "no episode of actor {actor}'s env {env}"
            );
        }
    }
    // The learner trained on two envs in eight: at most a quarter of the steps acted (give
    // or take the rounds in flight at the stop), where all eight would give nearly all.
    let lines = metrics(&dir);
    assert!(lines.len() >= 3, "{} updates", lines.len());
    let trained: u64 = lines.iter().map(|l| l.steps_trained).sum();
    assert!(
        trained * 10 <= env_steps * 3,
        "{trained} steps trained on of {env_steps} acted"
    );
    assert!(no_process_of(&run));
    assert!(leftover_ipc_files(&run).is_empty());
}

/// A 20,000-step run with 6 envs per actor, 2 of them trained, where return 1 (an apple)
/// turns imitation on within the first episodes; its episodes in the buffer's order.
fn untrained_envs_run(run: &str, sit_out: &str, extra: &[&str]) -> Vec<Value> {
    let dir = scratch_dir(run).join("run");
    let sit_out = format!("actors.untrained_envs_sit_out={sit_out}");
    let mut args = vec![
        "--steps",
        "20000",
        "--set",
        "actors.envs=6",
        "--set",
        "actors.trained_envs=2",
        "--set",
        "buffer.satisfactory_return=1",
        "--set",
        &sit_out,
    ];
    args.extend(extra);
    dtsil_run(run, &dir, &args);
    assert!(no_process_of(run));
    assert!(leftover_ipc_files(run).is_empty());
    dump(&dir, usize::MAX)
}

/// Per env (of either actor): its episodes, and its imitation ones.
fn imitation_per_env(episodes: &[Value]) -> [(u32, u32); 6] {
    let mut per_env = [(0u32, 0u32); 6];
    for e in episodes {
        let env = e["header"]["env"].as_u64().unwrap() as usize;
        per_env[env].0 += 1;
        if e["header"]["demo_mode"] == "imitate" {
            per_env[env].1 += 1;
        }
    }
    per_env
}

fn return_of(episode: &Value) -> f64 {
    let rewards = episode["rewards"].as_array().unwrap();
    rewards.iter().map(|r| r.as_f64().unwrap()).sum()
}

#[test]
fn envs_beyond_the_trained_ones_sit_out_imitation_when_asked_to() {
    let sat_out = imitation_per_env(&untrained_envs_run(&unique_run("sitout"), "imitation", &[]));
    assert!(
        sat_out[..2].iter().all(|&(_, imitate)| imitate > 20),
        "{sat_out:?}"
    );
    // The others acted their episodes until the switch, and nothing after it.
    assert!(
        sat_out[2..]
            .iter()
            .all(|&(episodes, imitate)| episodes > 0 && imitate == 0),
        "{sat_out:?}"
    );
    // By default they imitate as the trained envs do.
    let acted = imitation_per_env(&untrained_envs_run(
        &unique_run("untrainedim"),
        "nothing",
        &[],
    ));
    assert!(acted.iter().all(|&(_, imitate)| imitate > 20), "{acted:?}");
}

#[test]
fn envs_beyond_the_trained_ones_imitate_only_from_starts_without_a_best_of_their_own() {
    // Sync: a draw in round k sees exactly the episodes of the rounds before k.
    let run = unique_run("sitownstart");
    let episodes = untrained_envs_run(&run, "own_start_imitation", &["--sync"]);
    let round = |e: &Value| e["header"]["round"].as_u64().unwrap();
    let start = |e: &Value| embeddings_of(e)[0].clone();
    // Whether every draw of round k from `from` would have led from it: an episode from
    // there returned the most of any before round k.
    let covered = |k: u64, from: &[i64]| {
        let before = episodes.iter().filter(|e| round(e) < k);
        let best = before
            .clone()
            .map(return_of)
            .fold(f64::NEG_INFINITY, f64::max);
        let own = before
            .filter(|e| start(e) == from)
            .map(return_of)
            .fold(f64::NEG_INFINITY, f64::max);
        own >= best
    };
    let (mut untrained_imitation, mut previous_end) = (0, std::collections::HashMap::new());
    for e in &episodes {
        let env = (
            e["header"]["actor"].as_u64(),
            e["header"]["env"].as_u64().unwrap(),
        );
        // The episode was drawn between its env's last episode's round and its own.
        let drawn_from = previous_end.insert(env, round(e)).unwrap_or(0);
        if env.1 < 2 || e["header"]["demo_mode"] != "imitate" {
            continue;
        }
        untrained_imitation += 1;
        let from = start(e);
        assert!(
            (drawn_from..=round(e)).any(|k| !covered(k, &from)),
            "an untrained env imitated from {from:?}, which had its best, in rounds \
             {drawn_from}..={}",
            round(e)
        );
    }
    // Some starts still had none, and the trained envs imitated from every start.
    let per_env = imitation_per_env(&episodes);
    assert!(untrained_imitation > 0, "{per_env:?}");
    let trained: u32 = per_env[..2].iter().map(|&(_, imitate)| imitate).sum();
    assert!(untrained_imitation < trained * 2, "{per_env:?}");
}

/// A 20,000-step run of a baseline `algo`, checked to have asked for no demonstration and
/// trained on no SL batch; its run id, folder and metrics lines.
fn baseline_run(algo: &str) -> (String, PathBuf, Vec<Metrics>) {
    let run = unique_run(algo);
    let dir = scratch_dir(&run).join("run");
    let summary = dtsil_run(&run, &dir, &["--algo", algo, "--steps", "20000"]);
    assert_eq!(summary["algo"], algo);
    let episodes = dump(&dir, usize::MAX);
    assert!(episodes.len() > 200, "{summary}");
    assert!(
        episodes.iter().all(|e| e["header"]["demo_mode"] == "none"),
        "{algo} asked for a demonstration"
    );
    let lines = metrics(&dir);
    assert!(lines.len() >= 5, "{} updates", lines.len());
    assert!(
        lines.iter().all(|l| l.sl_accuracy.is_none()),
        "{algo} trained on SL batches"
    );
    (run, dir, lines)
}

#[test]
fn a_baseline_runs_without_demonstrations_and_with_the_count_bonus() {
    let (run, _, lines) = baseline_run("ppo-exp");
    let bonus: Vec<f64> = lines.iter().map(|l| l.count_bonus_mean.unwrap()).collect();
    assert!(bonus.iter().all(|&b| b > 0.0 && b <= 1.0), "{bonus:?}");
    // Visits accumulate over the run, so the bonus falls as the embeddings grow familiar.
    assert!(bonus.last().unwrap() < &(bonus[0] * 0.5), "{bonus:?}");
    assert!(no_process_of(&run));
    assert!(leftover_ipc_files(&run).is_empty());
}

#[test]
fn ppo_sil_replays_its_own_better_than_expected_steps() {
    let (run, dir, lines) = baseline_run("ppo-sil");
    assert!(lines.iter().all(|l| l.count_bonus_mean.is_none()));
    let replay: Vec<u64> = lines.iter().map(|l| l.sil_replay_steps.unwrap()).collect();
    // Segments join as their episodes end; the replay only grows until it is full.
    assert!(replay.windows(2).all(|w| w[0] <= w[1]), "{replay:?}");
    assert!(*replay.last().unwrap() > 5_000, "{replay:?}");
    let better: Vec<f64> = lines
        .iter()
        .map(|l| l.sil_better_fraction.unwrap())
        .collect();
    assert!(better.iter().all(|f| (0.0..=1.0).contains(f)), "{better:?}");
    // The apples pay before V has learned them: some replayed steps beat their value and
    // the policy term pulls towards them.
    assert!(
        lines.iter().any(|l| l.sil_policy_loss.unwrap() > 0.0),
        "no self-imitation happened"
    );
    // The buffer pictures of Fig. 5, rebuilt from the run's episode log.
    let pictures = dir.with_file_name("coverage");
    let out = integration_tests::run(
        "dtsil-plot",
        &[
            "coverage",
            "--at",
            "15000,2000",
            "--out-dir",
            pictures.to_str().unwrap(),
            dir.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let entries: Vec<u64> = stdout
        .lines()
        .map(|l| {
            l.split(" (")
                .nth(1)
                .unwrap()
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap()
        })
        .collect();
    assert!(entries.len() == 2 && entries[0] < entries[1], "{stdout}");
    // KDT has one room: cells and the best return, no room count.
    assert!(
        stdout
            .lines()
            .all(|l| l.contains(" cells, best return ") && !l.contains("rooms")),
        "{stdout}"
    );
    for steps in [2000, 15000] {
        let png = fs::read(pictures.join(format!("coverage-{steps}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
    let out = integration_tests::run(
        "dtsil-plot",
        &["coverage", "--at", "999999999", dir.to_str().unwrap()],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("ask for points up to"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");

    // Continued, the run's learner resumes with the replay it had, not an empty one.
    assert!(
        dir.join("sil_replay.bin").exists(),
        "no replay saved; the learner's log:\n{}",
        fs::read_to_string(dir.join("learner.log")).unwrap_or_default()
    );
    let before = *replay.last().unwrap();
    let first: Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let second = dtsil_run(&run, &dir, &["--algo", "ppo-sil", "--steps", "26000"]);
    let continued = metrics(&dir);
    let first_after = continued[lines.len()].sil_replay_steps.unwrap();
    assert!(
        first_after >= before,
        "{before} steps before, {first_after} after"
    );
    let log = fs::read_to_string(dir.join("learner.log")).unwrap();
    assert!(log.contains("PPO+SIL replay of"), "{log}");
    // A best the first start reached keeps its moment, with no wall time of the second.
    if second["best_return"] == first["best_return"] {
        let at = second["steps_to_best"].as_u64().unwrap();
        assert!(
            at < second["env_steps_at_start"].as_u64().unwrap(),
            "{second}"
        );
        assert!(second["wall_s_to_best"].is_null(), "{second}");
    }
    assert!(no_process_of(&run));
    assert!(leftover_ipc_files(&run).is_empty());
}

#[test]
fn sync_mode_repeats_the_run_episode_for_episode() {
    let first = unique_run("sync-a");
    let second = unique_run("sync-b");
    let (da, db) = (
        scratch_dir(&first).join("run"),
        scratch_dir(&second).join("run"),
    );
    let opts = ["--sync", "--seed", "5", "--steps", "20000"];
    dtsil_run(&first, &da, &opts);
    dtsil_run(&second, &db, &opts);
    let (a, b) = (dump(&da, 200), dump(&db, 200));
    assert_eq!(a.len(), 200);
    assert_eq!(b.len(), 200);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "episode {i} differs");
    }
    // Weights changed during those episodes, so the learner took part in the repetition.
    assert!(
        a.iter()
            .any(|e| e["header"]["weight_version"].as_u64().unwrap() >= 2)
    );
    // On-policy: before each update's first gradient step the learner's policy is the one
    // the actors acted by, demo encodings included, so log π matches to rounding.
    let kls: Vec<f64> = metrics(&da).iter().map(|l| l.behaviour_kl).collect();
    assert!(kls.len() >= 10, "{} updates", kls.len());
    assert!(
        kls.iter().all(|&kl| kl < 1e-9),
        "behaviour KL per update: {kls:?}"
    );
    assert!(leftover_ipc_files(&first).is_empty() && leftover_ipc_files(&second).is_empty());
}

/// Env steps by which the shipped config's sync run of seed 2 must reach its target: the
/// slowest of the five sync seeds measured (docs/results.md, Key-Door-Treasure) took
/// 259,654; the bound leaves half as much again.
const SHIPPED_CONFIG_BOUND: u64 = 390_000;

/// The shipped config as a user runs it: its warm-up's random starts, its own budget and
/// target, on one seed whose target came at the median of the measured seeds. Sync, so the
/// run is the same on every try.
#[test]
fn the_shipped_config_learns_to_its_target() {
    let run = unique_run("shipped");
    let dir = scratch_dir(&run).join("run");
    let mut args = kdt_args(&run, &dir);
    let budget = SHIPPED_CONFIG_BOUND.to_string();
    args.extend(["--sync", "--seed", "2", "--steps", &budget].map(String::from));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let summary = train(&refs, &dir);
    assert_eq!(summary["ended_by"], "target return", "{summary}");
    assert_eq!(summary["best_return"], 8.0, "{summary}");
    assert!(
        summary["avg_return_last40_at_target"].as_f64().unwrap() >= 7.5,
        "{summary}"
    );
    assert!(
        summary["steps_to_target"].as_u64().unwrap() <= SHIPPED_CONFIG_BOUND,
        "{summary}"
    );
    follow_the_last_imitation_episodes(&dir);
}

/// `dtsil-buffer follow` on a run that reached its target: replaying the log gives each of
/// the last imitation episodes the demonstration its actor followed (the same u/|g| as the
/// episode's own), and at the target most of them completed it.
fn follow_the_last_imitation_episodes(dir: &Path) {
    let buffer = dir.join(protocol::run_folder::BUFFER_DIR);
    let config = dir.join(protocol::run_folder::CONFIG_FILE);
    let (buffer, config) = (buffer.to_str().unwrap(), config.to_str().unwrap());
    let args = ["follow", buffer, "--config", config, "--last", "200"];
    let out = run_json("dtsil-buffer", &[&args[..], &["--json"]].concat());
    let summary = &out["summary"];
    let followed = summary["episodes"].as_u64().unwrap();
    assert!(
        out["log"]["imitation"].as_u64().unwrap() >= followed,
        "{out}"
    );
    assert!(followed > 0 && followed <= 200, "{summary}");
    assert!(
        summary["header_agrees"].as_u64().unwrap() * 10 >= followed * 9,
        "{summary}"
    );
    assert!(
        summary["completed"].as_u64().unwrap() * 2 >= followed,
        "{summary}"
    );
    assert_eq!(out["episodes"].as_array().unwrap().len() as u64, followed);
    let text = run("dtsil-buffer", &args);
    assert!(text.status.success());
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("completed their demonstration"), "{text}");
    // A folder that holds no log: one line naming it, exit 1.
    let missing = run(
        "dtsil-buffer",
        &["follow", "/nonexistent/buffer", "--config", config],
    );
    assert_eq!(missing.status.code(), Some(1));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("/nonexistent/buffer"), "{err}");
    explain_the_departures(
        dir,
        buffer,
        config,
        followed - summary["completed"].as_u64().unwrap(),
    );
}

/// `dtsil-explain` on the same episodes with the run's last checkpoint.
fn explain_the_departures(dir: &Path, buffer: &str, config: &str, left: u64) {
    let checkpoint = dir.join(protocol::run_folder::CHECKPOINT_FILE);
    let checkpoint = checkpoint.to_str().unwrap();
    let args = [
        buffer,
        "--config",
        config,
        "--checkpoint",
        checkpoint,
        "--last",
        "200",
    ];
    let out = run_json("dtsil-explain", &[&args[..], &["--json"]].concat());
    let departures = out["departures"].as_array().unwrap();
    // Each episode that left with an action after u is read (one that ended on u is not).
    assert!(departures.len() as u64 <= left, "{out}");
    assert_eq!(
        out["summary"]["all"]["departures"].as_u64().unwrap(),
        departures.len() as u64
    );
    let demo = &out["demo"];
    let states = demo["states"].as_u64().unwrap();
    assert!(states > 0, "{demo}");
    for key in ["in_sl_windows", "at_chunk_starts"] {
        assert!(demo[key].as_u64().unwrap() <= states, "{demo}");
    }
    // The imitation that reached the target: SL's windows teach most of its actions.
    assert!(
        demo["in_sl_windows"].as_u64().unwrap() * 2 >= states,
        "{demo}"
    );
    for d in departures {
        for context in ["acting", "demo_from_chunk_start", "sl_window"] {
            let p = d[context]["demo"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&p), "{d}");
        }
        let own = d["own_actions_mean"].as_f64();
        assert!(own.is_none_or(|p| (0.0..=1.0).contains(&p)), "{d}");
    }
    let text = run("dtsil-explain", &args);
    assert!(text.status.success());
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("in SL's windows"), "{text}");
    // A file that is not a checkpoint: one line naming it, exit 1.
    let wrong = [buffer, "--config", config, "--checkpoint", config];
    let out = run("dtsil-explain", &wrong);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("config.toml"), "{err}");
}

#[test]
fn bad_input_is_a_one_line_error() {
    let run = unique_run("bad");
    let dir = scratch_dir(&run);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--set".into(), "ppo.typo=1".into()], "typo"),
        (vec!["--set".into(), "ppo.gamma=3".into()], "ppo.gamma"),
        (
            vec!["--set".into(), "env.map=/no/such/map.txt".into()],
            "/no/such/map.txt",
        ),
    ];
    for (args, needle) in cases {
        let mut all = vec![
            "--config".to_string(),
            KDT_CONFIG.into(),
            "--run".into(),
            run.clone(),
        ];
        all.push("--run-dir".into());
        all.push(dir.join("r").to_string_lossy().into_owned());
        all.extend(args);
        let refs: Vec<&str> = all.iter().map(String::as_str).collect();
        let out = integration_tests::run("dtsil-run", &refs);
        assert_eq!(out.status.code(), Some(1), "{refs:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.lines().last().unwrap().starts_with("error:") && err.contains(needle),
            "{err}"
        );
    }
    // A corrupt checkpoint stops the learner at once.
    let ckpt = dir.join("checkpoint.bin");
    fs::write(&ckpt, b"DTSILLRN this is not a checkpoint").unwrap();
    let out = integration_tests::run(
        "dtsil-learner",
        &[
            "--run",
            &run,
            "--run-dir",
            dir.to_str().unwrap(),
            "--resume",
            ckpt.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("is corrupt"), "{err}");
    assert!(no_process_of(&run));
}
