//! Buffer service throughput and latency, end to end over iceoryx2 with real processes:
//! ingestion in steps/s of 1000-step episodes from 2 publisher processes, and the round
//! trip of a demo request (p50/p99). Run by `deploy/bench.sh buffer`.

use integration_tests::*;
use protocol::ipc::Endpoint;
use protocol::{BufferRequest, BufferResponse, RunId};
use std::time::{Duration, Instant};

const EPISODE_LEN: usize = 1000;

fn main() {
    let episodes_per_publisher: usize = std::env::var("BENCH_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(500);
    let run = unique_run("bench");
    let dir = scratch_dir(&run);
    let files: Vec<_> = (0..2u64)
        .map(|p| {
            let lines =
                synthetic_episodes(p + 10, episodes_per_publisher, EPISODE_LEN..=EPISODE_LEN);
            let f = dir.join(format!("p{p}.jsonl"));
            write_lines(&f, &lines);
            f
        })
        .collect();
    let total_episodes = 2 * episodes_per_publisher as u64;
    let total_steps = total_episodes * EPISODE_LEN as u64;

    let mut service = start_buffer(&run, &dir.join("data"), &[], &dir.join("serve.log"));
    let run_id: RunId = run.parse().unwrap();
    let endpoint = Endpoint::join(&run_id, "bench").unwrap();
    let mut client = endpoint.buffer_client(true).unwrap();
    let stats = |client: &mut protocol::ipc::BufferClient| match client
        .request(&BufferRequest::Stats, Duration::from_secs(5))
        .unwrap()
    {
        BufferResponse::Stats(s) => s,
        other => panic!("unexpected {other:?}"),
    };

    let mut senders: Vec<_> = files
        .iter()
        .enumerate()
        .map(|(i, f)| {
            Proc::spawn(
                "dtsil-buffer",
                &["send", "--run", &run, f.to_str().unwrap()],
                &dir.join(format!("send{i}.log")),
            )
        })
        .collect();
    let mut first = None;
    let last;
    loop {
        let s = stats(&mut client);
        let now = Instant::now();
        if s.episodes > 0 && first.is_none() {
            first = Some((now, s.steps));
        }
        if s.episodes >= total_episodes {
            last = (now, s.steps);
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    for s in &mut senders {
        assert!(s.wait(Duration::from_secs(120)).success());
    }
    let (t0, steps0) = first.unwrap();
    let (t1, steps1) = last;
    let secs = (t1 - t0).as_secs_f64();
    let steps_per_s = (steps1 - steps0) as f64 / secs;

    // Demo round trips against the full buffer.
    let n = 20_000;
    let mut lat = Vec::with_capacity(n);
    for seed in 0..n as u64 {
        let t = Instant::now();
        let r = client
            .request(&BufferRequest::Demo { seed }, Duration::from_secs(5))
            .unwrap();
        lat.push(t.elapsed().as_secs_f64() * 1e6);
        assert!(matches!(r, BufferResponse::Demo(Some(_))));
    }
    lat.sort_by(f64::total_cmp);
    let pct = |p: f64| lat[((lat.len() - 1) as f64 * p) as usize];
    let s = stats(&mut client);
    println!(
        "buffer ingestion: {:.0} steps/s ({} steps of {}-step episodes from 2 publisher processes in {:.3} s); entries {}, bytes held {}",
        steps_per_s,
        steps1 - steps0,
        EPISODE_LEN,
        secs,
        s.entries,
        s.bytes_held
    );
    println!(
        "demo round trip: p50 {:.1} µs, p99 {:.1} µs ({n} requests)",
        pct(0.5),
        pct(0.99)
    );
    println!(
        "{}",
        serde_json::json!({"bench": "buffer", "steps_per_s": steps_per_s, "total_steps": total_steps,
            "demo_p50_us": pct(0.5), "demo_p99_us": pct(0.99), "entries": s.entries})
    );
    assert!(service.interrupt().success());
}
