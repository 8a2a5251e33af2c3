//! A run across hosts, on one machine: the hub (buffer service, learner, one actor) on one
//! run id and an actor host (one actor) on another, so that their processes share no
//! iceoryx2 service and nothing passes between them but zenoh over TCP on 127.0.0.1.

use actor::run::outbox::Outbox;
use integration_tests::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::Duration;
use zenoh::Wait;

/// Messages of garbage put on each of two keys of the run.
const GARBAGE: usize = 50;

/// A port on 127.0.0.1 that nothing listens on now.
fn free_endpoint() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tcp/{}", listener.local_addr().unwrap())
}

/// How a test's Key-Door-Treasure run is set up: `kdt_args` or `small_kdt_args`.
type Base = fn(&str, &Path) -> Vec<String>;

/// `dtsil-run` on `base`'s Key-Door-Treasure settings, `extra` appended.
fn start_run(base: Base, run: &str, dir: &Path, extra: &[&str], log: &Path) -> Proc {
    let mut args = base(run, dir);
    args.extend(extra.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    Proc::spawn("dtsil-run", &refs, log)
}

/// Per (actor, env), the episode numbers of a buffer log, in log order.
fn episodes_by_slot(dir: &Path) -> BTreeMap<(u64, u64), Vec<u64>> {
    let mut slots: BTreeMap<(u64, u64), Vec<u64>> = BTreeMap::new();
    for e in dump(dir, usize::MAX) {
        let h = &e["header"];
        let key = (h["actor"].as_u64().unwrap(), h["env"].as_u64().unwrap());
        slots
            .entry(key)
            .or_default()
            .push(h["episode"].as_u64().unwrap());
    }
    slots
}

/// A hub with actor 0 and an actor host with actor 1 of a Key-Door-Treasure run.
struct TwoHosts {
    hub_run: String,
    host_run: String,
    hub_dir: PathBuf,
    host_dir: PathBuf,
    endpoint: String,
    hub: Proc,
    host: Proc,
}

impl TwoHosts {
    /// Starts both on `base` with the same `settings` (dtsil-run options).
    fn start(base: Base, settings: &[&str]) -> Self {
        let hub_run = unique_run("hub");
        let host_run = unique_run("host");
        let hub_dir = scratch_dir(&hub_run).join("run");
        let host_dir = scratch_dir(&host_run).join("run");
        let endpoint = free_endpoint();
        let hub_args = [
            "--hub",
            "--listen",
            &endpoint,
            "--host-actors",
            "1",
            "--host-name",
            "hub",
        ];
        let hub = start_run(
            base,
            &hub_run,
            &hub_dir,
            &[&hub_args[..], settings].concat(),
            &hub_dir.with_extension("stderr"),
        );
        let host_args = [
            "--join",
            &endpoint,
            "--hub-run",
            &hub_run,
            "--first-actor",
            "1",
            "--host-actors",
            "1",
            "--host-name",
            "east",
        ];
        let host = start_run(
            base,
            &host_run,
            &host_dir,
            &[&host_args[..], settings].concat(),
            &host_dir.with_extension("stderr"),
        );
        Self {
            hub_run,
            host_run,
            hub_dir,
            host_dir,
            endpoint,
            hub,
            host,
        }
    }

    /// Waits for the hub's run to end and then the actor host's, both cleanly; their
    /// summaries.
    fn finish(&mut self) -> (Value, Value) {
        for (proc, dir, limit) in [
            (&mut self.hub, &self.hub_dir, 20 * 60),
            (&mut self.host, &self.host_dir, 120),
        ] {
            let status = proc.wait(Duration::from_secs(limit));
            assert!(
                status.success(),
                "{} failed: {}",
                dir.display(),
                fs::read_to_string(dir.with_extension("stderr")).unwrap_or_default()
            );
        }
        let read = |dir: &Path| -> Value {
            serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
        };
        (read(&self.hub_dir), read(&self.host_dir))
    }

    /// Every episode each actor says it finished is in the hub's buffer log exactly once,
    /// in order — but for the last ones of the remote actor, which may have finished after
    /// the hub's buffer stopped: those must still be in its outbox, for a later start.
    /// Nothing of either run is left.
    fn assert_every_episode_once(&self) {
        let slots = episodes_by_slot(&self.hub_dir);
        let config: toml::Value =
            toml::from_str(&fs::read_to_string(self.hub_dir.join("config.toml")).unwrap()).unwrap();
        let envs = config["actors"]["envs"].as_integer().unwrap() as usize;
        for (actor, dir) in [(0, &self.hub_dir), (1, &self.host_dir)] {
            let finished = finished_per_env(&dir.join(format!("actor-{actor}.log")));
            assert_eq!(finished.len(), envs, "actor {actor}");
            let outbox =
                Outbox::open(Some(&dir.join(format!("actor-{actor}.outbox"))), 1 << 20).unwrap();
            for (env, &n) in finished.iter().enumerate() {
                let numbers = slots.get(&(actor, env as u64)).cloned().unwrap_or_default();
                let held: Vec<u64> = (0..numbers.len() as u64).collect();
                assert_eq!(numbers, held, "actor {actor}, env {env}: in order, once");
                let kept: Vec<u64> = outbox
                    .pending()
                    .filter(|&(e, k)| e == env as u32 && k >= held.len() as u64)
                    .map(|(_, k)| k)
                    .collect();
                let rest: Vec<u64> = (held.len() as u64..n).collect();
                assert_eq!(
                    kept, rest,
                    "actor {actor}, env {env}: the rest in the outbox"
                );
                assert!(actor == 1 || rest.is_empty(), "the hub's actor drains");
            }
        }
        assert_eq!(
            slots.len(),
            2 * envs,
            "{:?}",
            slots.keys().collect::<Vec<_>>()
        );
        for run in [&self.hub_run, &self.host_run] {
            assert!(no_process_of(run), "{}", processes_of(run));
            assert!(leftover_ipc_files(run).is_empty(), "{run}");
        }
    }
}

/// What an actor's last clean stop says it finished, per env.
fn finished_per_env(log: &Path) -> Vec<u64> {
    let marker = "episodes finished per env (over all its starts): ";
    let text = fs::read_to_string(log).unwrap();
    let last = text
        .lines()
        .filter_map(|l| l.split_once(marker).map(|(_, rest)| rest.to_owned()))
        .next_back()
        .unwrap_or_else(|| panic!("{} has no clean stop", log.display()));
    serde_json::from_str(&last).unwrap()
}

fn episodes(run: &str) -> u64 {
    probe(run, &["stats"])["episodes"].as_u64().unwrap()
}

#[test]
fn a_run_across_two_hosts_learns_on_both_and_holds_every_episode_once() {
    // The config's own settings, to its target, but for the warm-up: every episode starts on
    // the map's start cell. What this test asks is whether learning works across hosts; with
    // the warm-up's starts it also asks how soon the policy learns to reach the
    // demonstration from a start off it, which is the learning's own question and in some
    // runs takes longer than this test's 20 minutes (results.md, Key-Door-Treasure). The
    // hub's end reaches the actor host as 20 s without an answer (a loaded hub leaves some
    // of its answers late: a shorter wait could end the actor host early).
    let mut hosts = TwoHosts::start(
        kdt_args,
        &["--set", "cluster.hub_timeout_s=20", "--set", "env.warmup=0"],
    );
    let (hub_run, endpoint) = (hosts.hub_run.clone(), hosts.endpoint.clone());
    // Garbage on the run's zenoh keys, from a peer that is neither bridge: counted as
    // rejected where it lands, and nothing else changes.
    wait_for_stats(&hub_run, Duration::from_secs(120), |s| {
        s["episodes"].as_u64().unwrap_or(0) >= 20
    });
    // Each host's actors and env steps/s, as the probe shows them.
    let hosts_seen = wait_for_stats(&hub_run, Duration::from_secs(60), |s| {
        s["hosts"].as_array().is_some_and(|hosts| {
            hosts.len() == 2
                && hosts
                    .iter()
                    .all(|h| h["steps_per_s"].as_f64().is_some_and(|r| r > 0.0))
        })
    });
    let hosts_seen = &hosts_seen["hosts"];
    assert_eq!(hosts_seen[0]["host"], "east", "{hosts_seen}");
    assert_eq!(
        hosts_seen[0]["actors"],
        serde_json::json!([1]),
        "{hosts_seen}"
    );
    assert_eq!(hosts_seen[1]["host"], "hub", "{hosts_seen}");
    assert_eq!(
        hosts_seen[1]["actors"],
        serde_json::json!([0]),
        "{hosts_seen}"
    );
    let out = run("dtsil-probe", &["--run", &hub_run, "stats"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("host east") && text.contains("host hub"),
        "{text}"
    );
    let intruder = bridge::Link {
        endpoint: endpoint.clone(),
        credentials: None,
    }
    .connect()
    .unwrap();
    for i in 0..GARBAGE {
        let junk = vec![i as u8; 1 + i % 97];
        intruder
            .put(format!("dtsil/{hub_run}/episodes"), junk.clone())
            .wait()
            .unwrap();
        intruder
            .put(format!("dtsil/{hub_run}/rollouts"), junk)
            .wait()
            .unwrap();
    }
    intruder.close().wait().unwrap();

    let (summary, host_summary) = hosts.finish();
    assert_eq!(summary["ended_by"], "target return", "{summary}");
    assert_eq!(summary["best_return"], 8.0, "{summary}");
    let at_target = metrics(&hosts.hub_dir)
        .into_iter()
        .find(|m| m.imitation_probability > 0.0 && m.avg_return_last40.is_some_and(|a| a >= 7.5));
    assert!(at_target.is_some(), "no update at avg40 ≥ 7.5: {summary}");
    assert_eq!(
        summary["rejected"]["undecodable"].as_u64(),
        Some(GARBAGE as u64),
        "{summary}"
    );
    assert!(
        ["step budget", "hub stopped answering"]
            .contains(&host_summary["ended_by"].as_str().unwrap()),
        "{host_summary}"
    );
    hosts.assert_every_episode_once();
    // The summary splits the env steps by host.
    let by_host: Vec<u64> = summary["hosts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["env_steps"].as_u64().unwrap())
        .collect();
    assert!(by_host.len() == 2 && !by_host.contains(&0), "{summary}");
    assert_eq!(
        Some(by_host.iter().sum::<u64>()),
        summary["env_steps"].as_u64(),
        "{summary}"
    );
    // The remote actor acted by the learner's newer weights: they crossed the other way.
    let remote_versions: Vec<u64> = dump(&hosts.hub_dir, usize::MAX)
        .iter()
        .filter(|e| e["header"]["actor"] == 1)
        .map(|e| e["header"]["weight_version"].as_u64().unwrap())
        .collect();
    assert!(
        remote_versions.iter().max().unwrap() >= &2,
        "the remote actor's last versions: {:?}",
        &remote_versions[remote_versions.len().saturating_sub(5)..]
    );
    assert!(
        remote_versions.windows(2).all(|w| w[0] <= w[1]),
        "the remote actor went back in versions"
    );
    let bridge_log = fs::read_to_string(hosts.host_dir.join("bridge.log")).unwrap();
    assert!(bridge_log.contains("host bridge stopped"), "{bridge_log}");
}

#[test]
fn a_killed_bridge_and_a_cut_link_lose_no_episode_and_count_none_twice() {
    // The actor host outlasts the 30 s cut below, and ends within 45 s of the hub's end.
    let mut hosts = TwoHosts::start(
        small_kdt_args,
        &["--steps", "90000", "--set", "cluster.hub_timeout_s=45"],
    );
    let (hub_run, host_run) = (hosts.hub_run.clone(), hosts.host_run.clone());
    wait_for_stats(&hub_run, Duration::from_secs(120), |s| {
        s["episodes"].as_u64().unwrap_or(0) >= 20
    });

    // The actor host's bridge killed hard: its supervisor starts another.
    let host_bridge = format!("dtsil-bridge host --run {host_run}");
    let first = pid_matching(&host_bridge).expect("the actor host runs a bridge");
    signal(first, "-KILL");
    let before = episodes(&hub_run);
    wait_for_stats(&hub_run, Duration::from_secs(120), |s| {
        s["episodes"].as_u64().unwrap_or(0) >= before + 40
    });
    assert!(pid_matching(&host_bridge).is_some_and(|p| p != first));

    // The hub's bridge stopped for 30 s: the link is cut, the actors act on.
    let hub_bridge = pid_matching(&format!("dtsil-bridge hub --run {hub_run}")).unwrap();
    signal(hub_bridge, "-STOP");
    std::thread::sleep(Duration::from_secs(30));
    signal(hub_bridge, "-CONT");

    let (summary, host_summary) = hosts.finish();
    assert_eq!(summary["ended_by"], "step budget", "{summary}");
    assert!(
        host_summary["restarts"]["bridge"].as_u64().unwrap() >= 1,
        "{host_summary}"
    );
    assert_eq!(host_summary["restarts"]["actor-1"], 0, "{host_summary}");
    hosts.assert_every_episode_once();
}
