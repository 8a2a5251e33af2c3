//! Faults as a long run meets them: processes of a live `dtsil-run` killed with SIGKILL, one
//! after another, and what must hold afterwards.

use integration_tests::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::time::{Duration, Instant};

const KILLS: usize = 20;
/// Kills of one process within a minute, below the limit the run is given.
const KILLS_PER_MINUTE: usize = 8;
const ROLES: [&str; 4] = ["buffer", "learner", "actor-0", "actor-1"];

/// The numbers the log lines of `log` carry after `marker`, one per matching line.
fn numbers_after(log: &Path, marker: &str) -> Vec<String> {
    fs::read_to_string(log)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_once(marker).map(|(_, rest)| rest.to_owned()))
        .collect()
}

/// `dtsil-run` of a small Key-Door-Treasure run with no step budget to speak of, its folder
/// `scratch/run`, its stderr `scratch/dtsil-run.err`; `settings` are `--set` overrides.
fn endless_run(run: &str, scratch: &Path, settings: &[&str]) -> Proc {
    let mut args = small_kdt_args(run, &scratch.join("run"));
    args.extend(["--steps".into(), "100000000".into()]);
    for s in settings {
        args.extend(["--set".into(), s.to_string()]);
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    Proc::spawn("dtsil-run", &refs, &scratch.join("dtsil-run.err"))
}

#[test]
fn a_run_killed_20_times_loses_no_episode_and_counts_none_twice() {
    let run = unique_run("chaos");
    let scratch = scratch_dir(&run);
    let dir = scratch.join("run");
    let mut supervisor = endless_run(
        &run,
        &scratch,
        &[
            "ppo.checkpoint_every=2",
            "buffer.snapshot_interval_s=2",
            "run.max_deaths_per_minute=10",
        ],
    );
    let started = Instant::now();
    wait_for_stats(&run, Duration::from_secs(120), |s| {
        s["episodes"].as_u64() > Some(100)
    });
    let killing_started = Instant::now();

    let mut rng = ChaCha8Rng::seed_from_u64(0xC4A05);
    let mut kills: Vec<(usize, Instant)> = Vec::new();
    while kills.len() < KILLS {
        std::thread::sleep(Duration::from_millis(rng.random_range(1000..3000)));
        assert!(
            supervisor.is_running(),
            "dtsil-run stopped after {} kills: {}",
            kills.len(),
            fs::read_to_string(scratch.join("dtsil-run.err")).unwrap_or_default()
        );
        let recent = |role: usize| {
            kills
                .iter()
                .filter(|(r, t)| *r == role && t.elapsed() < Duration::from_secs(62))
                .count()
        };
        let candidates: Vec<usize> = (0..ROLES.len())
            .filter(|&r| recent(r) < KILLS_PER_MINUTE)
            .collect();
        if candidates.is_empty() {
            continue;
        }
        let role = candidates[rng.random_range(0..candidates.len())];
        // A process being restarted right now is not there to kill.
        let Some(pid) = pid_of(&run, ROLES[role]) else {
            continue;
        };
        signal(pid, "-KILL");
        kills.push((role, Instant::now()));
    }
    let killing_took = killing_started.elapsed();

    // Training goes on after the last kill: more episodes in the buffer, more updates.
    let at_last_kill = wait_for_stats(&run, Duration::from_secs(60), |_| true);
    let updates_at_last_kill = updates_so_far(&dir);
    let steps = at_last_kill["steps"].as_u64().unwrap();
    wait_for_stats(&run, Duration::from_secs(90), |s| {
        s["steps"].as_u64() >= Some(steps + 2_000)
    });
    let waited = Instant::now();
    while updates_so_far(&dir) < updates_at_last_kill + 2 {
        assert!(
            waited.elapsed() < Duration::from_secs(90),
            "the learner made no 2 updates after the last kill (at {updates_at_last_kill})"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    signal(supervisor.pid(), "-INT");
    let status = supervisor.wait(Duration::from_secs(90));
    assert!(
        status.success(),
        "{}",
        fs::read_to_string(scratch.join("dtsil-run.err")).unwrap_or_default()
    );
    let summary: Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();

    // Every kill was followed by a restart.
    let restarts: BTreeMap<String, u64> = ROLES
        .iter()
        .map(|r| (r.to_string(), summary["restarts"][r].as_u64().unwrap()))
        .collect();
    for (i, role) in ROLES.iter().enumerate() {
        let killed = kills.iter().filter(|(r, _)| *r == i).count() as u64;
        assert!(
            restarts[*role] >= killed,
            "{role}: {restarts:?}, {killed} kills"
        );
    }

    // Each actor's episodes, per env, are in the buffer's log exactly once: numbers 0 … n − 1
    // without a gap or a repeat, n being what the actor's last start reports it finished.
    let episodes = dump(&dir, usize::MAX);
    let mut numbers: BTreeMap<(u64, u64), Vec<u64>> = BTreeMap::new();
    for e in &episodes {
        let h = &e["header"];
        numbers
            .entry((h["actor"].as_u64().unwrap(), h["env"].as_u64().unwrap()))
            .or_default()
            .push(h["episode"].as_u64().unwrap());
    }
    for actor in 0..2u64 {
        let finished = numbers_after(
            &dir.join(format!("actor-{actor}.log")),
            "episodes finished per env (over all its starts): ",
        );
        let last: Vec<u64> =
            serde_json::from_str(finished.last().expect("a clean stop")).expect("a list of counts");
        assert_eq!(last.len(), 4);
        for (env, &n) in last.iter().enumerate() {
            let mut got = numbers.remove(&(actor, env as u64)).unwrap_or_default();
            got.sort_unstable();
            assert_eq!(got.len() as u64, n, "actor {actor} env {env}");
            assert!(
                got.iter().enumerate().all(|(i, &k)| i as u64 == k),
                "actor {actor} env {env}: episodes {:?}…",
                &got[..got.len().min(20)]
            );
        }
    }
    assert!(
        numbers.is_empty(),
        "episodes of unknown actors: {numbers:?}"
    );
    let rejected = summary["rejected"].as_object().unwrap();
    assert!(
        rejected
            .keys()
            .all(|k| k == "duplicate" || k == "out_of_order"),
        "nothing but resends, and episodes that came before a resend, may be dropped: {rejected:?}"
    );

    // The learner's updates only went forward, except that a restart went back to the
    // last checkpoint (saved every 2 updates), from which they went forward again.
    let starts: Vec<u64> = numbers_after(&dir.join("learner.log"), "), weights version ")
        .iter()
        .map(|rest| rest.split(' ').next().unwrap().parse().unwrap())
        .collect();
    // A learner killed while it started never said it was up.
    assert!(!starts.is_empty() && starts.len() as u64 <= 1 + restarts["learner"]);
    let updates: Vec<u64> = metrics(&dir).iter().map(|l| l.updates).collect();
    let mut resumed_at = vec![updates[0] - 1];
    for w in updates.windows(2) {
        if w[1] != w[0] + 1 {
            assert!(w[1] <= w[0], "updates jumped ahead: {} → {}", w[0], w[1]);
            resumed_at.push(w[1] - 1);
        }
    }
    assert!(
        resumed_at.iter().all(|u| starts.contains(u) && u % 2 == 0),
        "updates restarted from {resumed_at:?}; the learner started at {starts:?}"
    );

    let duplicates = rejected
        .get("duplicate")
        .and_then(Value::as_u64)
        .unwrap_or(0);
    eprintln!(
        "chaos: {} kills in {:.0} s ({}), restarts {restarts:?}, {} episodes from {} actor starts, {duplicates} duplicates dropped, learner started at updates {starts:?}, {} updates at the end, {} s in all",
        kills.len(),
        killing_took.as_secs_f64(),
        ROLES
            .iter()
            .enumerate()
            .map(|(i, r)| format!("{r} {}", kills.iter().filter(|(k, _)| *k == i).count()))
            .collect::<Vec<_>>()
            .join(", "),
        episodes.len(),
        2 + restarts["actor-0"] + restarts["actor-1"],
        updates.last().unwrap(),
        started.elapsed().as_secs()
    );
    assert!(no_process_of(&run));
    assert!(
        leftover_ipc_files(&run).is_empty(),
        "{:?}",
        leftover_ipc_files(&run)
    );
}

#[test]
fn a_process_that_keeps_dying_stops_the_run_with_a_clear_message() {
    let run = unique_run("crashloop");
    let scratch = scratch_dir(&run);
    let mut supervisor = endless_run(&run, &scratch, &["run.max_deaths_per_minute=3"]);
    let err = scratch.join("dtsil-run.err");
    let mut kills = 0;
    let started = Instant::now();
    while supervisor.is_running() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "still running after {kills} kills"
        );
        if let Some(pid) = pid_of(&run, "actor-1") {
            signal(pid, "-KILL");
            kills += 1;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let status = supervisor.wait(Duration::from_secs(1));
    assert_eq!(status.code(), Some(1));
    let text = fs::read_to_string(&err).unwrap();
    let last = text.lines().last().unwrap();
    assert!(
        last.starts_with("error: actor-1 exited 3 times within 60s")
            && last.contains("the run is stopped"),
        "{text}"
    );
    assert_eq!(kills, 3, "{text}");
    assert!(no_process_of(&run));
    assert!(
        leftover_ipc_files(&run).is_empty(),
        "{:?}",
        leftover_ipc_files(&run)
    );
}
