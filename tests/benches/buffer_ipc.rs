//! Buffer service throughput and latency, end to end with real processes: ingestion in
//! steps/s of 1000-step episodes from 2 publisher processes, the round trip of a demo
//! request (p50/p99) and the time from a weights publish to the subscriber's load of it —
//! first on shared memory (all on one iceoryx2 prefix), then across the bridge (the buffer
//! service and the weights' publisher on a hub's prefix, the publishers, the requests and
//! the weights' subscriber on an actor host's, zenoh over TCP on 127.0.0.1 between their
//! two `dtsil-bridge` processes). Run by `deploy/bench.sh buffer`.

use experiment::config::ExperimentConfig;
use integration_tests::*;
use ipc::{BufferClient, Endpoint};
use policy::Trainer;
use protocol::{BufferRequest, BufferResponse, RunId, SitOut, Stats, Weights};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const EPISODE_LEN: usize = 1000;
/// Weights publishes timed per path, a gap apart (the learner publishes once an update).
const WEIGHTS_PUBLISHES: u64 = 50;
const WEIGHTS_GAP: Duration = Duration::from_millis(100);

/// The figures of one path.
struct Figures {
    steps_per_s: f64,
    ingest_s: f64,
    demo_us: Vec<f64>,
    weights_ms: Vec<f64>,
    stats: Stats,
}

fn main() {
    let episodes_per_publisher: usize = std::env::var("BENCH_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(500);
    let weights = kdt_weights();
    let local = bench_path(episodes_per_publisher, &weights, false);
    let bridged = bench_path(episodes_per_publisher, &weights, true);
    for (name, f) in [("shared memory", &local), ("bridge", &bridged)] {
        report(name, f, episodes_per_publisher, weights.len());
    }
    println!(
        "bridge / shared memory: ingestion {:.2}x, demo p50 {:.1}x, weights p50 {:.1}x",
        bridged.steps_per_s / local.steps_per_s,
        pct(&bridged.demo_us, 0.5) / pct(&local.demo_us, 0.5),
        pct(&bridged.weights_ms, 0.5) / pct(&local.weights_ms, 0.5),
    );
}

/// The encoded weights of Key-Door-Treasure's policy (their size is what matters here).
fn kdt_weights() -> Vec<u8> {
    let config = ExperimentConfig::load_with(Some(Path::new(KDT_CONFIG)), &[]).unwrap();
    let env = envs::make_domain(&config.env.name, None).unwrap();
    let pc = learner::learner::policy_config(&config, env.as_ref());
    Trainer::new(&pc, 0, learner::learner::ppo_hyper(&config)).weights()
}

/// The buffer service (and the weights' publisher) on one prefix; publishers, requests and
/// the weights' subscriber on the same one, or with `bridged` on another one joined to it
/// by a pair of bridges.
fn bench_path(episodes_per_publisher: usize, weights: &[u8], bridged: bool) -> Figures {
    let hub_run = unique_run(if bridged { "bench-hub" } else { "bench" });
    let dir = scratch_dir(&hub_run);
    let mut service = start_buffer(&hub_run, &dir.join("data"), &[], &dir.join("serve.log"));
    let (actor_run, _bridges) = if bridged {
        let (run, bridges) = start_bridges(&hub_run, &dir);
        (run, Some(bridges))
    } else {
        (hub_run.clone(), None)
    };
    let hub = Endpoint::join(&hub_run.parse::<RunId>().unwrap(), "bench").unwrap();
    let actor_side = Endpoint::join(&actor_run.parse::<RunId>().unwrap(), "bench-a").unwrap();
    let mut hub_client = hub.buffer_client(true).unwrap();
    let mut actor_client = actor_side.buffer_client(false).unwrap();
    // The actor side's requests are answered (through the bridges, once they are linked).
    let linked = Instant::now();
    while actor_client
        .request(&BufferRequest::Stats, Duration::from_secs(2))
        .is_err()
    {
        assert!(linked.elapsed() < Duration::from_secs(60), "no answer");
    }

    let (steps_per_s, ingest_s) = ingest(&mut hub_client, &actor_run, &dir, episodes_per_publisher);
    let demo_us = demo_round_trips(&mut actor_client, if bridged { 5_000 } else { 20_000 });
    let weights_ms = weights_latency(&hub, &actor_side, weights);
    let stats = stats(&mut hub_client);
    assert!(service.interrupt().success());
    Figures {
        steps_per_s,
        ingest_s,
        demo_us,
        weights_ms,
        stats,
    }
}

/// `dtsil-bridge hub` on `hub_run` and `dtsil-bridge host` on a new prefix; that prefix.
fn start_bridges(hub_run: &str, dir: &Path) -> (String, [Proc; 2]) {
    let endpoint = {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        format!("tcp/{}", listener.local_addr().unwrap())
    };
    let host_run = unique_run("bench-host");
    let dir_arg = dir.to_str().unwrap();
    let hub = Proc::spawn(
        "dtsil-bridge",
        &[
            "hub",
            "--run",
            hub_run,
            "--listen",
            &endpoint,
            "--run-dir",
            dir_arg,
        ],
        &dir.join("hub-bridge.log"),
    );
    let host = Proc::spawn(
        "dtsil-bridge",
        &[
            "host",
            "--run",
            &host_run,
            "--connect",
            &endpoint,
            "--key",
            hub_run,
        ],
        &dir.join("host-bridge.log"),
    );
    (host_run, [hub, host])
}

fn stats(client: &mut BufferClient) -> Stats {
    match client
        .request(&BufferRequest::Stats, Duration::from_secs(5))
        .unwrap()
    {
        BufferResponse::Stats(s) => s,
        other => panic!("unexpected {other:?}"),
    }
}

/// Two `dtsil-buffer send` processes on `send_run`; env steps per second ingested, from the
/// senders' start to the buffer's last episode (a bridge queues and then relays in bursts,
/// so the buffer's own first-to-last time would flatter it), and those seconds.
fn ingest(
    client: &mut BufferClient,
    send_run: &str,
    dir: &Path,
    episodes_per_publisher: usize,
) -> (f64, f64) {
    let files: Vec<PathBuf> = (0..2u64)
        .map(|p| {
            let lines =
                synthetic_episodes(p + 10, episodes_per_publisher, EPISODE_LEN..=EPISODE_LEN);
            let f = dir.join(format!("p{p}.jsonl"));
            write_lines(&f, &lines);
            f
        })
        .collect();
    let total_episodes = 2 * episodes_per_publisher as u64;
    let started = Instant::now();
    let mut senders: Vec<_> = files
        .iter()
        .enumerate()
        .map(|(i, f)| {
            Proc::spawn(
                "dtsil-buffer",
                &["send", "--run", send_run, f.to_str().unwrap()],
                &dir.join(format!("send{i}.log")),
            )
        })
        .collect();
    let steps = loop {
        let s = stats(client);
        if s.episodes >= total_episodes {
            break s.steps;
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let secs = started.elapsed().as_secs_f64();
    for s in &mut senders {
        assert!(s.wait(Duration::from_secs(120)).success());
    }
    (steps as f64 / secs, secs)
}

/// `n` demo requests one after another against the full buffer, µs each.
fn demo_round_trips(client: &mut BufferClient, n: u64) -> Vec<f64> {
    let mut lat: Vec<f64> = (0..n)
        .map(|seed| {
            let t = Instant::now();
            let r = client
                .request(
                    &BufferRequest::Demo {
                        seed,
                        start: None,
                        sit_out: SitOut::Nothing,
                    },
                    Duration::from_secs(5),
                )
                .unwrap();
            assert!(matches!(r, BufferResponse::Demo(Some(_))));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    lat.sort_by(f64::total_cmp);
    lat
}

/// Milliseconds from each publish on `from` to the moment a subscriber on `to` holds that
/// version, sorted.
fn weights_latency(from: &Endpoint, to: &Endpoint, bytes: &[u8]) -> Vec<f64> {
    let mut publisher = from.weights_publisher().unwrap();
    let subscriber = to.weights_subscriber().unwrap();
    let mut lat: Vec<f64> = (1..=WEIGHTS_PUBLISHES)
        .map(|version| {
            std::thread::sleep(WEIGHTS_GAP);
            let t = Instant::now();
            publisher
                .publish(&Weights {
                    version,
                    incarnation: 1,
                    bytes: bytes.to_vec(),
                })
                .unwrap();
            loop {
                if subscriber
                    .latest()
                    .unwrap()
                    .is_some_and(|w| w.version == version)
                {
                    break t.elapsed().as_secs_f64() * 1e3;
                }
                assert!(t.elapsed() < Duration::from_secs(10), "version {version}");
                std::thread::sleep(Duration::from_micros(50));
            }
        })
        .collect();
    lat.sort_by(f64::total_cmp);
    lat
}

fn pct(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p) as usize]
}

fn report(name: &str, f: &Figures, episodes_per_publisher: usize, weights_bytes: usize) {
    println!(
        "{name}: ingestion {:.0} steps/s ({} episodes of {EPISODE_LEN} steps from 2 publisher processes in {:.3} s; entries {}, bytes held {})",
        f.steps_per_s,
        2 * episodes_per_publisher,
        f.ingest_s,
        f.stats.entries,
        f.stats.bytes_held
    );
    println!(
        "{name}: demo round trip p50 {:.1} µs, p99 {:.1} µs ({} requests)",
        pct(&f.demo_us, 0.5),
        pct(&f.demo_us, 0.99),
        f.demo_us.len()
    );
    println!(
        "{name}: weights publish to load p50 {:.2} ms, p99 {:.2} ms ({} publishes of {weights_bytes} bytes)",
        pct(&f.weights_ms, 0.5),
        pct(&f.weights_ms, 0.99),
        f.weights_ms.len()
    );
    println!(
        "{}",
        serde_json::json!({"bench": "buffer", "path": name, "steps_per_s": f.steps_per_s,
            "demo_p50_us": pct(&f.demo_us, 0.5), "demo_p99_us": pct(&f.demo_us, 0.99),
            "weights_p50_ms": pct(&f.weights_ms, 0.5), "weights_p99_ms": pct(&f.weights_ms, 0.99),
            "weights_bytes": weights_bytes, "entries": f.stats.entries})
    );
}
