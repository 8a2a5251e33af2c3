//! A run across hosts, on one machine: the hub (buffer service, learner, one actor) on one
//! run id and an actor host (one actor) on another, so that their processes share no
//! iceoryx2 service and nothing passes between them but zenoh over TCP on 127.0.0.1.

use integration_tests::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs;
use std::net::TcpListener;
use std::path::Path;
use std::time::Duration;
use zenoh::Wait;

/// Messages of garbage put on each of two keys of the run.
const GARBAGE: usize = 50;

/// A port on 127.0.0.1 that nothing listens on now.
fn free_endpoint() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tcp/{}", listener.local_addr().unwrap())
}

/// `dtsil-run` on the small Key-Door-Treasure settings, `extra` appended.
fn start_run(run: &str, dir: &Path, extra: &[&str], log: &Path) -> Proc {
    let mut args = small_kdt_args(run, dir);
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

#[test]
fn a_run_across_two_hosts_trains_on_both_and_holds_every_episode_once() {
    let hub_run = unique_run("hub");
    let host_run = unique_run("host");
    let hub_dir = scratch_dir(&hub_run).join("run");
    let host_dir = scratch_dir(&host_run).join("run");
    let endpoint = free_endpoint();
    // The hub's end reaches the actor host as 3 s without an answer at the latest.
    let budget = ["--steps", "30000", "--set", "cluster.hub_timeout_s=3"];
    let hub_log = hub_dir.with_extension("stderr");
    let host_log = host_dir.with_extension("stderr");
    let mut hub = start_run(
        &hub_run,
        &hub_dir,
        &[
            &["--hub", "--listen", &endpoint, "--host-actors", "1"][..],
            &budget,
        ]
        .concat(),
        &hub_log,
    );
    let mut host = start_run(
        &host_run,
        &host_dir,
        &[
            &[
                "--join",
                &endpoint,
                "--hub-run",
                &hub_run,
                "--first-actor",
                "1",
                "--host-actors",
                "1",
            ][..],
            &budget,
        ]
        .concat(),
        &host_log,
    );

    // Garbage on the run's zenoh keys, from a peer that is neither bridge: counted as
    // rejected where it lands, and nothing else changes.
    wait_for_stats(&hub_run, Duration::from_secs(120), |s| {
        s["episodes"].as_u64().unwrap_or(0) >= 20
    });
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

    let status = hub.wait(Duration::from_secs(20 * 60));
    assert!(
        status.success(),
        "the hub failed: {}",
        fs::read_to_string(&hub_log).unwrap_or_default()
    );
    // The actor host's part ends with the hub's run, by itself.
    let status = host.wait(Duration::from_secs(60));
    assert!(
        status.success(),
        "the actor host failed: {}",
        fs::read_to_string(&host_log).unwrap_or_default()
    );

    let read = |dir: &Path| -> Value {
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
    };
    let summary = read(&hub_dir);
    assert_eq!(summary["ended_by"], "step budget", "{summary}");
    assert!(summary["updates"].as_u64().unwrap() >= 3, "{summary}");
    assert_eq!(
        summary["rejected"]["undecodable"].as_u64(),
        Some(GARBAGE as u64),
        "{summary}"
    );
    let host_summary = read(&host_dir);
    assert!(
        ["step budget", "hub stopped answering"]
            .contains(&host_summary["ended_by"].as_str().unwrap()),
        "{host_summary}"
    );
    // Both hosts' actors fed the buffer, each (actor, env) episode exactly once, in order.
    let slots = episodes_by_slot(&hub_dir);
    for actor in 0..2 {
        for env in 0..4 {
            let numbers = slots
                .get(&(actor, env))
                .unwrap_or_else(|| panic!("no episode of actor {actor}, env {env}"));
            let expected: Vec<u64> = (0..numbers.len() as u64).collect();
            assert_eq!(numbers, &expected, "actor {actor}, env {env}");
        }
    }
    assert_eq!(slots.len(), 8, "{:?}", slots.keys().collect::<Vec<_>>());
    // The remote actor acted by the learner's newer weights: they crossed the other way.
    let remote_versions: Vec<u64> = dump(&hub_dir, usize::MAX)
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
    // The actor host's bridge carried them; nothing of either run is left.
    let bridge_log = fs::read_to_string(host_dir.join("bridge.log")).unwrap();
    assert!(bridge_log.contains("host bridge stopped"), "{bridge_log}");
    for run in [&hub_run, &host_run] {
        assert!(no_process_of(run), "{}", processes_of(run));
        assert!(leftover_ipc_files(run).is_empty(), "{run}");
    }
}
