//! The buffer service as a process: two publisher processes and the probe on a run of
//! their own; restarts after kill -9; garbage on its services.

use integration_tests::*;
use ipc::Endpoint;
use protocol::{
    Action, BufferRequest, BufferResponse, Embedding, Episode, EpisodeHeader, RunId, SitOut, Step,
    codec,
};
use serde_json::Value;
use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::time::Duration;

const WAIT: Duration = Duration::from_secs(60);

fn stats_of_ingest(file: &std::path::Path) -> Value {
    run_json(
        "dtsil-buffer",
        &["ingest", file.to_str().unwrap(), "--json", "--entries"],
    )
}

#[test]
fn every_episode_of_two_publishers_is_ingested_and_the_probe_agrees() {
    let run = unique_run("pub2");
    let dir = scratch_dir(&run);
    let a = synthetic_episodes(1, 400, 1..=120);
    let b = synthetic_episodes(2, 400, 1..=120);
    let (fa, fb) = (dir.join("a.jsonl"), dir.join("b.jsonl"));
    write_lines(&fa, &a);
    write_lines(&fb, &b);

    // The publishers start before the service exists: nothing may be lost while the
    // connection is being set up.
    let send = |f: &std::path::Path, log: &str| {
        Proc::spawn(
            "dtsil-buffer",
            &["send", "--run", &run, f.to_str().unwrap()],
            &dir.join(log),
        )
    };
    let mut pa = send(&fa, "send-a.log");
    let mut pb = send(&fb, "send-b.log");
    std::thread::sleep(Duration::from_millis(300));
    let mut service = start_buffer(&run, &dir.join("data"), &[], &dir.join("serve.log"));
    // Cleaning up while the service runs is refused.
    let out = integration_tests::run("dtsil-buffer", &["cleanup", "--run", &run]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("still run"));
    assert!(
        pa.wait(WAIT).success(),
        "{}",
        fs::read_to_string(dir.join("send-a.log")).unwrap()
    );
    assert!(
        pb.wait(WAIT).success(),
        "{}",
        fs::read_to_string(dir.join("send-b.log")).unwrap()
    );

    // The run's shared memory and service files are its user's alone.
    let ipc = leftover_ipc_files(&run);
    assert!(!ipc.is_empty());
    for file in &ipc {
        // iceoryx2 removes files of nodes and ports that have ended while this looks, so a
        // file listed a moment ago may be gone: a removed file leaves nothing to read.
        let mode = match fs::metadata(file) {
            Ok(meta) => meta.permissions().mode(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => panic!("{}: {e}", file.display()),
        };
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", file.display());
    }

    let stats = probe(&run, &["stats"]);
    // Alg. 2's (return, length, n) per embedding do not depend on the order episodes
    // arrive in, so the offline ingest of both files must agree with the live service.
    let both = dir.join("both.jsonl");
    write_lines(&both, &[a, b].concat());
    let offline = stats_of_ingest(&both);
    for key in ["episodes", "steps", "entries", "total_visits"] {
        assert_eq!(stats[key], offline["stats"][key], "{key}: {stats}");
    }
    assert_eq!(stats["episodes"], 800);
    assert_eq!(stats["best"]["return"], offline["stats"]["best"]["return"]);
    assert_eq!(stats["best"]["length"], offline["stats"]["best"]["length"]);
    let entries = stats["entries"].as_u64().unwrap().to_string();
    let top = probe(&run, &["top", &entries]);
    assert_eq!(entry_set(&top), entry_set(&offline["entries"]));

    // One entry in full: its trajectory ends at its embedding with its length.
    let best = &top[0];
    let emb = best["embedding"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let entry = probe(&run, &["entry", &emb]);
    assert_eq!(
        entry["steps"].as_array().unwrap().len() as u64,
        best["length"]
    );
    assert_eq!(
        entry["steps"].as_array().unwrap().last().unwrap()["embedding"],
        best["embedding"]
    );

    assert!(service.interrupt().success());
    clean_up_and_check(&run);
}

#[test]
fn after_kill_9_every_durably_logged_episode_is_back() {
    let run = unique_run("kill");
    let dir = scratch_dir(&run);
    let data = dir.join("data");
    let lines = synthetic_episodes(3, 3000, 1..=200);
    let file = dir.join("eps.jsonl");
    write_lines(&file, &lines);
    // No periodic snapshot: recovery comes from the log alone.
    let opts = ["--set", "buffer.snapshot_interval_s=3600"];
    let mut service = start_buffer(&run, &data, &opts, &dir.join("serve1.log"));
    let mut sender = Proc::spawn(
        "dtsil-buffer",
        &["send", "--run", &run, file.to_str().unwrap()],
        &dir.join("send.log"),
    );
    let before = wait_for_stats(&run, WAIT, |s| {
        s["durable_episodes"].as_u64().unwrap() >= 300
    });
    service.kill_hard();
    sender.kill_hard();
    let durable = before["durable_episodes"].as_u64().unwrap();
    assert!(durable < 3000, "the kill came too late to be mid-stream");

    let mut service = start_buffer(&run, &data, &opts, &dir.join("serve2.log"));
    let after = probe(&run, &["stats"]);
    let restored = after["episodes"].as_u64().unwrap();
    assert!(
        restored >= durable,
        "{restored} restored, {durable} were durable"
    );
    // One sender, so the log holds the file's first `restored` episodes in order: the
    // restored buffer must be exactly what ingesting them gives.
    let prefix = dir.join("prefix.jsonl");
    write_lines(&prefix, &lines[..restored as usize]);
    let offline = stats_of_ingest(&prefix);
    for key in ["episodes", "steps", "entries", "total_visits", "best"] {
        assert_eq!(after[key], offline["stats"][key], "{key}");
    }
    let top = probe(&run, &["top", &after["entries"].to_string()]);
    assert_eq!(entry_set(&top), entry_set(&offline["entries"]));

    // A torn tail (a record cut short, as a crash mid-write leaves it) is reported and cut.
    service.kill_hard();
    let log = data.join("episodes.log");
    let len = fs::metadata(&log).unwrap().len();
    fs::OpenOptions::new()
        .write(true)
        .open(&log)
        .unwrap()
        .set_len(len - 5)
        .unwrap();
    let mut service = start_buffer(&run, &data, &opts, &dir.join("serve3.log"));
    let stats = probe(&run, &["stats"]);
    assert_eq!(stats["episodes"].as_u64().unwrap(), restored - 1);
    let serve_log = fs::read_to_string(dir.join("serve3.log")).unwrap();
    assert!(
        serve_log.contains("torn record") && serve_log.contains("cut"),
        "{serve_log}"
    );
    assert!(fs::read_dir(&data).unwrap().any(|e| {
        e.unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("episodes.log.cut-at-")
    }));

    // A corrupt snapshot is set aside with a warning; the log alone rebuilds the same buffer.
    assert!(service.interrupt().success());
    let snapshot = data.join("snapshot.bin");
    let mut bytes = fs::read(&snapshot).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    fs::write(&snapshot, bytes).unwrap();
    let mut service = start_buffer(&run, &data, &opts, &dir.join("serve4.log"));
    assert_eq!(
        probe(&run, &["stats"])["episodes"].as_u64().unwrap(),
        restored - 1
    );
    assert!(service.interrupt().success());
    let serve_log = fs::read_to_string(dir.join("serve4.log")).unwrap();
    assert!(
        serve_log.contains("is corrupt (checksum mismatch)")
            && serve_log.contains("rebuilding the buffer from episodes.log"),
        "{serve_log}"
    );
    assert!(data.join("snapshot.bin.corrupt").exists());
    // What the killed processes left behind is cleaned up.
    clean_up_and_check(&run);
}

fn episode(values: &[[i32; 2]], reward: f32) -> Episode {
    let e = |v: &[i32; 2]| Embedding::new(v).unwrap();
    Episode {
        header: EpisodeHeader::default(),
        start: e(&values[0]),
        steps: values[1..]
            .iter()
            .map(|v| Step {
                action: Action::Discrete(1),
                reward,
                embedding: e(v),
            })
            .collect(),
    }
}

#[test]
fn garbage_on_the_services_is_counted_and_the_service_keeps_serving() {
    let run = unique_run("garbage");
    let dir = scratch_dir(&run);
    let mut service = start_buffer(&run, &dir.join("data"), &[], &dir.join("serve.log"));
    let run_id: RunId = run.parse().unwrap();
    let endpoint = Endpoint::join(&run_id, "garbage-test").unwrap();
    let mut sender = endpoint.episode_sender().unwrap();
    let timeout = Duration::from_secs(10);

    let good = episode(&[[0, 0], [0, 1], [1, 1]], 1.0);
    sender.send(&good, timeout).unwrap();
    // The same (actor, env, episode) again: a resend, dropped.
    sender.send(&good, timeout).unwrap();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    for i in 0..50 {
        // xorshift: random bytes of random length, never a valid envelope by chance.
        let bytes: Vec<u8> = (0..(i * 37 % 500 + 1))
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                seed as u8
            })
            .collect();
        sender.send_bytes(&bytes, timeout).unwrap();
    }
    for _ in 0..5 {
        sender
            .send_bytes(&codec::encode_with_version(&good, 999), timeout)
            .unwrap();
    }
    sender
        .send(&episode(&[[0, 0], [5, 5]], f32::NAN), timeout)
        .unwrap();
    let mut wrong_dim = episode(&[[0, 0], [5, 5]], 0.0);
    wrong_dim.steps[0].embedding = Embedding::new(&[1, 2, 3]).unwrap();
    sender.send(&wrong_dim, timeout).unwrap();
    let mut second = episode(&[[0, 0], [2, 2]], 0.0);
    second.header.episode = 1;
    sender.send(&second, timeout).unwrap();
    sender.flush(timeout).unwrap();

    // Garbage on the request service gets an error answer, not a crash.
    let mut client = endpoint.buffer_client(true).unwrap();
    let answer = client.request_bytes(b"\x00\x01garbage", timeout).unwrap();
    assert!(matches!(
        codec::decode::<BufferResponse>(&answer),
        Ok(BufferResponse::Error(_))
    ));

    let stats = probe(&run, &["stats"]);
    assert_eq!(stats["episodes"], 2, "{stats}");
    assert_eq!(stats["rejected"]["undecodable"], 51, "{stats}");
    assert_eq!(stats["rejected"]["wrong_version"], 5);
    assert_eq!(stats["rejected"]["non_finite"], 1);
    assert_eq!(stats["rejected"]["wrong_embedding_dim"], 1);
    assert_eq!(stats["rejected"]["duplicate"], 1);
    assert_eq!(stats["best"]["return"], 2.0);
    assert!(service.is_running());
    assert!(service.interrupt().success());
    drop((client, sender));
    drop(endpoint);
    clean_up_and_check(&run);
}

/// Alg. 3's imitation demonstration for an episode's start, asked over the service.
fn demo_from(client: &mut ipc::BufferClient, start: Option<[i32; 2]>) -> Vec<Vec<i32>> {
    let request = BufferRequest::Demo {
        seed: 1,
        start: start.map(|v| Embedding::new(&v).unwrap()),
        sit_out: SitOut::Nothing,
    };
    match client.request(&request, Duration::from_secs(10)).unwrap() {
        BufferResponse::Demo(Some(demo)) => {
            assert_eq!(demo.mode, protocol::DemoMode::Imitate);
            demo.embeddings
                .iter()
                .map(|e| e.values().to_vec())
                .collect()
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn an_imitation_demonstration_leads_from_the_episodes_own_start_and_survives_a_kill_9() {
    let run = unique_run("ownstart");
    let dir = scratch_dir(&run);
    let data = dir.join("data");
    let set = ["--set", "buffer.satisfactory_return=3"];
    let mut service = start_buffer(&run, &data, &set, &dir.join("serve.log"));
    let run_id: RunId = run.parse().unwrap();
    let endpoint = Endpoint::join(&run_id, "own-start-test").unwrap();
    let mut sender = endpoint.episode_sender().unwrap();
    let timeout = Duration::from_secs(10);
    // From (0, 0) three steps reach (9, 9) with 3; from (7, 7), a start the warm-up seldom
    // gives, one step does, so Alg. 2 keeps that one for (9, 9).
    let mut usual = episode(&[[0, 0], [0, 1], [1, 1], [9, 9]], 1.0);
    let mut rare = episode(&[[7, 7], [9, 9]], 3.0);
    rare.header.episode = 1;
    sender.send(&usual, timeout).unwrap();
    sender.send(&rare, timeout).unwrap();
    sender.flush(timeout).unwrap();
    let mut client = endpoint.buffer_client(true).unwrap();
    let from_usual = vec![vec![0, 0], vec![0, 1], vec![1, 1], vec![9, 9]];
    let from_rare = vec![vec![7, 7], vec![9, 9]];
    let answers = |client: &mut ipc::BufferClient| {
        [
            demo_from(client, Some([0, 0])),
            demo_from(client, Some([7, 7])),
            demo_from(client, Some([3, 3])),
            demo_from(client, None),
        ]
    };
    let expected = [
        from_usual.clone(),
        from_rare.clone(),
        from_rare.clone(),
        from_rare.clone(),
    ];
    assert_eq!(answers(&mut client), expected);
    // An env the learner does not train on sits out what it is asked to: every imitation
    // draw, or those that lead from its own start.
    let untrained = |start: [i32; 2], sit_out| BufferRequest::Demo {
        seed: 1,
        start: Some(Embedding::new(&start).unwrap()),
        sit_out,
    };
    for (start, sit_out) in [
        ([0, 0], SitOut::Imitation),
        ([0, 0], SitOut::OwnStartImitation),
        ([7, 7], SitOut::OwnStartImitation),
    ] {
        let answer = client.request(&untrained(start, sit_out), timeout).unwrap();
        assert_eq!(answer, BufferResponse::SitOut, "{start:?}, {sit_out:?}");
    }
    match client
        .request(&untrained([3, 3], SitOut::OwnStartImitation), timeout)
        .unwrap()
    {
        BufferResponse::Demo(Some(demo)) => assert_eq!(demo.embeddings[0].values(), [7, 7]),
        other => panic!("{other:?}"),
    }

    // Killed and started again, the service restores the starts' trajectories from its
    // log, and again after a snapshot of them.
    let started = std::time::Instant::now();
    while probe(&run, &["stats"])["durable_episodes"] != 2 {
        assert!(
            started.elapsed() < WAIT,
            "the two episodes never became durable"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    service.kill_hard();
    drop((client, sender));
    let mut service = start_buffer(&run, &data, &set, &dir.join("serve-2.log"));
    let mut client = endpoint.buffer_client(true).unwrap();
    assert_eq!(answers(&mut client), expected);
    let mut sender = endpoint.episode_sender().unwrap();
    usual.header.episode = 2;
    sender.send(&usual, timeout).unwrap();
    sender.flush(timeout).unwrap();
    assert!(service.interrupt().success());
    drop(client);
    let mut service = start_buffer(&run, &data, &set, &dir.join("serve-3.log"));
    let mut client = endpoint.buffer_client(true).unwrap();
    assert_eq!(answers(&mut client), expected);
    assert_eq!(probe(&run, &["stats"])["episodes"], 3);
    assert!(service.interrupt().success());
    drop((client, sender));
    drop(endpoint);
    clean_up_and_check(&run);
}

#[test]
fn the_probe_says_clearly_when_no_service_runs() {
    let run = unique_run("none");
    for args in [
        vec!["stats"],
        vec!["top", "3"],
        vec!["watch", "--count", "1"],
    ] {
        let mut all = vec!["--run", run.as_str()];
        all.extend(args);
        let out = integration_tests::run("dtsil-probe", &all);
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains("no buffer service is running for run"),
            "{err}"
        );
    }
    assert!(
        leftover_ipc_files(&run).is_empty(),
        "{:?}",
        leftover_ipc_files(&run)
    );
    let out = integration_tests::run("dtsil-probe", &["--run", "bad/run", "stats"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn the_probe_names_the_embeddings_integers_and_counts_the_rooms_found() {
    let run = unique_run("rooms");
    let dir = scratch_dir(&run);
    // One Toy Montezuma episode, (room, x, y, return), through three rooms of the level.
    let episode = serde_json::json!({
        "embeddings": [[0, 5, 1, 0], [0, 5, 2, 0], [1, 5, 1, 0], [2, 5, 1, 100]],
        "actions": [1, 1, 1],
        "rewards": [0, 0, 100],
    });
    let file = dir.join("toy.jsonl");
    write_lines(&file, &[episode.to_string()]);
    let toy = ["--set", "env.name=toy-montezuma"];
    let mut service = start_buffer(&run, &dir.join("data"), &toy, &dir.join("serve.log"));
    let mut sender = Proc::spawn(
        "dtsil-buffer",
        &["send", "--run", &run, file.to_str().unwrap()],
        &dir.join("send.log"),
    );
    assert!(sender.wait(WAIT).success());

    let stats = probe(&run, &["stats"]);
    assert_eq!(stats["rooms"], 3, "{stats}");
    assert_eq!(
        stats["embedding_fields"],
        serde_json::json!(["room", "x", "y", "return_so_far"])
    );
    let out = integration_tests::run("dtsil-probe", &["--run", &run, "stats"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["rooms", "found", "3"]),
        "{text}"
    );
    assert!(text.contains("4 (room, x, y, return_so_far)"), "{text}");

    // `top` as text: a column per integer of the embedding, named as the env names them.
    let out = integration_tests::run("dtsil-probe", &["--run", &run, "top", "2"]);
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(
        rows,
        [
            vec!["room", "x", "y", "return_so_far", "return", "length", "n"],
            vec!["2", "5", "1", "100", "100", "3", "1"],
            vec!["0", "5", "2", "0", "0", "1", "1"],
        ],
        "{text}"
    );
    assert!(service.interrupt().success());
    clean_up_and_check(&run);
}
