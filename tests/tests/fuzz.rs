//! Fuzzing of every decoder that reads what another process or a disk gives: IPC messages
//! (episodes, episodes' frames, buffer requests and answers, rollouts, weights), the
//! buffer's log records and snapshots, the actors' outbox files, learner and trainer checkpoints, PPO+SIL's replay
//! file, framed files and experiment configs. Each takes `FUZZ_INPUTS` inputs (default 100,000 in the test suite;
//! `deploy/fuzz.sh` runs 1,000,000 each, optimised): mutations of
//! valid ones (bit flips, odd bytes, cuts, insertions, repeats, huge length prefixes) with
//! their checksums made right again half of the time so that decoding goes past them, and
//! random bytes. No input may panic, none may make the decoder allocate more than 64 bytes
//! per input byte plus 4 MiB at once, and each decoder must accept at least its share of
//! inputs in [`MIN_ACCEPTED_PER_MILLION`]: a decoder that rejects nearly everything is only
//! being fuzzed on its first check.
//!
//! One file for all decoders: they share the mutator, the allocation meter and the report,
//! and deploy/fuzz.sh runs this file alone.

use buffer_service::buffer::TrajectoryBuffer;
use buffer_service::ledger::Ledger;
use buffer_service::persist::{self, Snapshot};
use buffer_service::sampling;
use experiment::config::{BufferConfig, ExperimentConfig, SilConfig};
use learner::batch::{Layout, check_segment};
use learner::sil::SilReplay;
use policy::{PolicyConfig, PpoHyper, Trainer};
use protocol::{
    Action, ActorLedger, BufferRequest, BufferResponse, Demo, DemoMode, Embedding, Episode,
    EpisodeHeader, Rollout, RolloutSegment, SitOut, Stats, Step, Weights, codec, framed,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Counts the bytes allocated now and the most since the last reset.
struct Counting;

static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: AllocLayout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            let now = CURRENT.fetch_add(new_size - layout.size(), Ordering::Relaxed) + new_size
                - layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        } else {
            CURRENT.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// The allocation counter is process-wide: one target at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The fewest inputs per million each decoder must accept, about 40 % of what it accepted
/// when measured (100,000 inputs in the test suite, 1,000,000 in `deploy/fuzz.sh`; the
/// share is the same). Normal variation stays far above it; a seed that no longer decodes,
/// or a checksum repair that no longer makes checksums right, falls to near zero.
const MIN_ACCEPTED_PER_MILLION: [(&str, usize); 15] = [
    ("episode", 24_000),            // measured 60,920
    ("buffer request", 6_500),      // 16,260
    ("buffer answer", 12_500),      // 31,000
    ("rollout", 33_000),            // 84,060 with the segment check
    ("episode frames", 16_000),     // 40,540
    ("weights message", 700),       // 1,800: the weights inside keep their own checksum
    ("policy weights", 28_000),     // 69,850
    ("trainer checkpoint", 16_500), // 41,850
    ("learner checkpoint", 44_000), // 111,230
    ("framed file", 17_500),        // 44,410
    ("log record", 21_000),         // 53,460 through Alg. 2
    ("snapshot", 31_000),           // 77,700 with the checks and serving
    ("outbox", 8_000),              // 19,800
    ("sil replay", 22_000),         // 55,720
    ("config", 56_000),             // 140,740
];

/// The fewest of `n` inputs decoder `name` must accept.
fn min_accepted(name: &str, n: usize) -> usize {
    let per_million = MIN_ACCEPTED_PER_MILLION
        .iter()
        .find(|(decoder, _)| *decoder == name)
        .unwrap_or_else(|| panic!("fuzz {name}: no entry in MIN_ACCEPTED_PER_MILLION"))
        .1;
    per_million * n / 1_000_000
}

fn inputs() -> usize {
    std::env::var("FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000)
}

fn allocation_bound(input_len: usize) -> usize {
    64 * input_len + (4 << 20)
}

/// 1 to 4 random edits of `seed`, or random bytes.
fn mutate(seed: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    if rng.random_range(0..10) == 0 {
        let len = rng.random_range(0..64);
        return (0..len).map(|_| rng.random()).collect();
    }
    let mut bytes = seed.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = bytes.len();
        let at = if len == 0 {
            0
        } else {
            rng.random_range(0..len)
        };
        match rng.random_range(0..7) {
            0 if len > 0 => bytes[at] ^= 1 << rng.random_range(0..8),
            1 if len > 0 => bytes[at] = [0x00, 0xff, 0x7f, 0x80, 0x01][rng.random_range(0..5)],
            2 => bytes.truncate(at),
            3 => {
                let extra: Vec<u8> = (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
                bytes.splice(at..at, extra);
            }
            4 if len > 0 => {
                let end = (at + rng.random_range(1..32)).min(len);
                bytes.drain(at..end);
            }
            5 if len > 0 => {
                let end = (at + rng.random_range(1..32)).min(len);
                let piece = bytes[at..end].to_vec();
                let to = rng.random_range(0..=bytes.len());
                bytes.splice(to..to, piece);
            }
            // A huge varint: a length prefix asking for everything.
            _ => {
                let n = rng.random_range(1..10).min(len.saturating_sub(at));
                bytes[at..at + n].fill(0xff);
            }
        }
    }
    bytes
}

/// Runs `decode` on `inputs()` inputs made from `seeds`; `repair` (run on half of them)
/// makes checksums right again. `decode` says whether it accepted the input; at least
/// [`min_accepted`] of them must be.
fn fuzz(name: &str, seeds: &[Vec<u8>], repair: impl Fn(&mut [u8]), decode: impl Fn(&[u8]) -> bool) {
    let _guard = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rng = ChaCha8Rng::seed_from_u64(name.bytes().map(u64::from).sum());
    let (mut accepted, mut most, mut most_len) = (0usize, 0usize, 0usize);
    let started = Instant::now();
    let n = inputs();
    let floor = min_accepted(name, n);
    for i in 0..n {
        let seed = &seeds[rng.random_range(0..seeds.len())];
        let mut input = mutate(seed, &mut rng);
        if rng.random() {
            repair(input.as_mut_slice());
        }
        let base = CURRENT.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let result = catch_unwind(AssertUnwindSafe(|| decode(&input)));
        let used = PEAK.load(Ordering::Relaxed).saturating_sub(base);
        let hex: String = input.iter().take(256).map(|b| format!("{b:02x}")).collect();
        match result {
            Ok(ok) => accepted += usize::from(ok),
            Err(_) => panic!(
                "fuzz {name}: input {i} ({} bytes) panicked: {hex}",
                input.len()
            ),
        }
        assert!(
            used <= allocation_bound(input.len()),
            "fuzz {name}: input {i} ({} bytes) allocated {used} bytes: {hex}",
            input.len()
        );
        if used > most {
            (most, most_len) = (used, input.len());
        }
    }
    eprintln!(
        "fuzz {name}: {n} inputs in {:.1} s, {accepted} accepted (at least {floor} required), at most {most} bytes allocated at once (for a {most_len}-byte input)",
        started.elapsed().as_secs_f64()
    );
    assert!(
        accepted >= floor,
        "fuzz {name}: only {accepted} of {n} inputs accepted, fewer than {floor}: its seeds no longer decode or its checksum repair no longer makes checksums right, so fuzzing stops at the first check"
    );
}

fn e(v: &[i32]) -> Embedding {
    Embedding::new(v).unwrap()
}

fn episodes(rng: &mut ChaCha8Rng, count: usize) -> Vec<Episode> {
    (0..count)
        .map(|i| {
            let continuous = i % 5 == 4;
            let len = rng.random_range(0..40);
            let mut pos = [0i32, 0, 0];
            Episode {
                header: EpisodeHeader {
                    actor: rng.random_range(0..4),
                    env: rng.random_range(0..16),
                    episode: i as u64,
                    demo_target: (i % 2 == 0).then(|| e(&[1, 2, 0])),
                    demo_mode: [DemoMode::None, DemoMode::Explore, DemoMode::Imitate][i % 3],
                    imitation_success: 0.5,
                    weight_version: 7,
                    round: (i % 4 == 0).then_some(3),
                },
                start: e(&pos),
                steps: (0..len)
                    .map(|_| {
                        pos[rng.random_range(0..2)] += rng.random_range(-1..=1);
                        let reward = if rng.random_range(0..8) == 0 {
                            1.0
                        } else {
                            0.0
                        };
                        pos[2] += reward as i32;
                        Step {
                            action: if continuous {
                                Action::Continuous([0.5, -0.25])
                            } else {
                                Action::Discrete(rng.random_range(0..5))
                            },
                            reward,
                            embedding: e(&pos),
                        }
                    })
                    .collect(),
            }
        })
        .collect()
}

/// Makes a record's checksum right for the length it claims.
fn repair_record(bytes: &mut [u8]) {
    if bytes.len() < 8 {
        return;
    }
    let len = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
    if let Some(body) = bytes.get(8..8 + len) {
        let crc = crc32fast::hash(body);
        bytes[4..8].copy_from_slice(&crc.to_le_bytes());
    }
}

/// Makes a framed file's length and checksum right.
fn repair_frame(bytes: &mut [u8]) {
    if bytes.len() < 24 {
        return;
    }
    let crc = crc32fast::hash(&bytes[24..]);
    let len = (bytes.len() - 24) as u64;
    bytes[12..16].copy_from_slice(&crc.to_le_bytes());
    bytes[16..24].copy_from_slice(&len.to_le_bytes());
}

/// Makes a policy file's FNV-1a trailer right.
fn repair_policy_file(bytes: &mut [u8]) {
    if bytes.len() < 8 {
        return;
    }
    let end = bytes.len() - 8;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in &bytes[..end] {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    bytes[end..].copy_from_slice(&hash.to_le_bytes());
}

fn no_repair(_: &mut [u8]) {}

#[test]
fn ipc_episodes() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let seeds: Vec<Vec<u8>> = episodes(&mut rng, 40).iter().map(codec::encode).collect();
    fuzz("episode", &seeds, no_repair, |b| {
        codec::decode::<Episode>(b).is_ok_and(|ep| ep.validate(None).is_ok())
    });
}

#[test]
fn ipc_buffer_requests_and_answers() {
    let requests = [
        BufferRequest::Demo {
            seed: 3,
            start: None,
            sit_out: SitOut::Nothing,
        },
        BufferRequest::Demo {
            seed: 4,
            start: Some(Embedding::new(&[1, 2, 3]).unwrap()),
            sit_out: SitOut::OwnStartImitation,
        },
        BufferRequest::Demo {
            seed: 5,
            start: None,
            sit_out: SitOut::Imitation,
        },
        BufferRequest::SlBatch {
            seed: 1,
            batch: 64,
            window: 8,
            lookahead: 2,
            align: 8,
        },
        BufferRequest::Stats,
        BufferRequest::Top { n: 10 },
        BufferRequest::Entry {
            embedding: e(&[1, 2, 3]),
        },
        BufferRequest::Received { sender: 77 },
        BufferRequest::Commit { round: 5 },
        BufferRequest::Ledger {
            actor: 1,
            host: "east".into(),
        },
    ];
    let seeds: Vec<Vec<u8>> = requests.iter().map(codec::encode).collect();
    fuzz("buffer request", &seeds, no_repair, |b| {
        codec::decode::<BufferRequest>(b).is_ok()
    });

    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let ep = &episodes(&mut rng, 3)[1];
    let answers = [
        BufferResponse::Demo(Some(Demo {
            mode: DemoMode::Explore,
            embeddings: ep.embeddings().collect(),
            ret: 2.0,
        })),
        BufferResponse::Demo(None),
        BufferResponse::SitOut,
        BufferResponse::SlBatch(vec![protocol::SlWindow {
            start: 0,
            trajectory_len: ep.len() as u32,
            embeddings: ep.embeddings().collect(),
            actions: ep.steps.iter().map(|s| s.action).collect(),
            frames: protocol::FrameSequence::default(),
        }]),
        BufferResponse::Stats(Stats {
            rejected: [("undecodable".to_owned(), 3)].into(),
            hosts: vec![protocol::HostFigures {
                host: "east".into(),
                actors: vec![1, 2],
                env_steps: 5_000,
                steps_per_s: 420.0,
            }],
            ..Stats::default()
        }),
        BufferResponse::Entry(Some(protocol::EntryDetail {
            embedding: e(&[1, 1, 0]),
            n: 3,
            length: ep.len() as u32,
            ret: 1.0,
            start: ep.start,
            steps: ep.steps.clone(),
        })),
        BufferResponse::Received(9),
        BufferResponse::Committed(4),
        BufferResponse::Ledger(ActorLedger {
            incarnation: 5,
            ingested: [(0, 3), (1, 4)].into(),
            durable: [(0, 2)].into(),
        }),
        BufferResponse::Error("no".into()),
    ];
    let seeds: Vec<Vec<u8>> = answers.iter().map(codec::encode).collect();
    fuzz("buffer answer", &seeds, no_repair, |b| {
        codec::decode::<BufferResponse>(b).is_ok()
    });
}

const ROLLOUT_LAYOUT: Layout = Layout {
    feature_dim: 3,
    demo_len: 2,
    hidden: 4,
    head: policy::Head::Categorical { n_actions: 5 },
    observation: None,
};

/// A segment of `n` steps that fits [`ROLLOUT_LAYOUT`], its episode ending at the last one.
fn segment(n: usize) -> RolloutSegment {
    let mut dones = vec![false; n];
    if let Some(last) = dones.last_mut() {
        *last = true;
    }
    RolloutSegment {
        env: 1,
        h0: vec![0.0; 4],
        chunks: vec![vec![0.5; 6]],
        features: vec![0.25; 3 * n],
        frames: protocol::FrameSequence::default(),
        embeddings: vec![e(&[1, 2, 0]); n],
        chunk: vec![0; n],
        reset: vec![false; n],
        actions: vec![protocol::Action::Discrete(2); n],
        log_probs: vec![-1.0; n],
        values: vec![0.5; n],
        rewards: vec![1.0; n],
        dones,
        bootstrap_value: 0.1,
    }
}

#[test]
fn ipc_rollouts() {
    let layout = ROLLOUT_LAYOUT;
    let seeds: Vec<Vec<u8>> = [0, 1, 5]
        .iter()
        .map(|&n| {
            codec::encode(&Rollout {
                actor: 1,
                round: 2,
                weight_version: 3,
                env_steps: 4,
                segments: vec![segment(n), segment(2)],
            })
        })
        .collect();
    fuzz("rollout", &seeds, no_repair, |b| {
        codec::decode::<Rollout>(b)
            .is_ok_and(|r| r.segments.iter().all(|s| check_segment(s, &layout).is_ok()))
    });
}

#[test]
fn ipc_episode_frames() {
    let seeds: Vec<Vec<u8>> = [1usize, 3, 6]
        .iter()
        .map(|&steps| {
            let mut packer = protocol::FramePacker::new(16, 4);
            for t in 0..steps as u8 {
                let stack: Vec<u8> = (0..4u8).flat_map(|i| [t + i; 16]).collect();
                packer.push(&stack);
            }
            codec::encode(&protocol::EpisodeFrames {
                actor: 1,
                env: 2,
                episode: 3,
                frames: packer.take(),
            })
        })
        .collect();
    fuzz("episode frames", &seeds, no_repair, |b| {
        codec::decode::<protocol::EpisodeFrames>(b).is_ok_and(|f| {
            let steps = f.frames.len();
            f.frames.check(steps).is_ok() && f.frames.window(0..steps).is_ok()
        })
    });
}

fn tiny_trainer() -> Trainer {
    let mut pc = PolicyConfig::categorical(3, 5);
    pc.demo_len = 2;
    pc.embed = 4;
    pc.hidden = 4;
    let hyper = PpoHyper {
        lr: 1e-3,
        clip: 0.2,
        value_coef: 0.5,
        entropy_coef: 0.01,
        max_grad_norm: 0.5,
    };
    Trainer::new(&pc, 1, hyper)
}

#[test]
fn ipc_weights_and_policy_files() {
    let trainer = tiny_trainer();
    let weights = trainer.weights();
    let seeds = vec![codec::encode(&Weights {
        version: 3,
        incarnation: 9,
        bytes: weights.clone(),
    })];
    fuzz("weights message", &seeds, no_repair, |b| {
        codec::decode::<Weights>(b).is_ok_and(|w| policy::decode_weights(&w.bytes).is_ok())
    });
    fuzz("policy weights", &[weights], repair_policy_file, |b| {
        policy::decode_weights(b).is_ok()
    });
    fuzz(
        "trainer checkpoint",
        &[trainer.checkpoint()],
        repair_policy_file,
        |b| Trainer::from_checkpoint(b).is_ok(),
    );
}

#[test]
fn learner_checkpoints() {
    let state = learner::checkpoint::LearnerState {
        trainer: vec![1, 2, 3, 4],
        updates: 7,
        round: 2,
        beta: learner::schedule::BetaSchedule {
            start: 10.0,
            end: 1.0,
            threshold: 0.85,
            switched: false,
        },
        steps_trained: 100,
        visits: Default::default(),
    };
    let body = postcard::to_stdvec(&state).unwrap();
    fuzz(
        "learner checkpoint",
        std::slice::from_ref(&body),
        no_repair,
        |b| learner::checkpoint::decode(b).is_ok(),
    );
    let dir = std::env::temp_dir().join(format!("dtsil-fuzz-frame-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("framed.bin");
    framed::write(&path, b"DTSILLRN", 2, &body).unwrap();
    let file = std::fs::read(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    fuzz("framed file", &[file], repair_frame, |b| {
        framed::parse(b, b"DTSILLRN", 2).is_ok_and(|body| learner::checkpoint::decode(body).is_ok())
    });
}

#[test]
fn ppo_sil_replay_files() {
    let mut replay = SilReplay::new(SilConfig::default(), 0.9);
    for n in [3, 1, 4] {
        replay.add(0, segment(n));
    }
    let mut running = segment(2);
    running.dones = vec![false; 2];
    replay.add(1, running);
    let dir = std::env::temp_dir().join(format!("dtsil-fuzz-sil-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(learner::sil::REPLAY_FILE);
    replay.save(&path).unwrap();
    let file = std::fs::read(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    fuzz("sil replay", &[file], repair_frame, |b| {
        framed::parse(b, b"DTSILSIL", learner::sil::FORMAT_VERSION).is_ok_and(|body| {
            SilReplay::decode(body, SilConfig::default(), 0.9, &ROLLOUT_LAYOUT).is_ok()
        })
    });
}

#[test]
fn buffer_log_records_and_snapshots() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let eps = episodes(&mut rng, 30);
    let discrete: Vec<&Episode> = eps
        .iter()
        .filter(|e| {
            e.steps
                .iter()
                .all(|s| matches!(s.action, Action::Discrete(_)))
        })
        .collect();
    let records: Vec<Vec<u8>> = eps
        .iter()
        .map(|ep| framed::record(&postcard::to_stdvec(ep).unwrap()))
        .collect();
    fuzz("log record", &records, repair_record, |b| {
        persist::decode_record(b).is_ok_and(|(ep, _)| {
            // A replayed record goes through Alg. 2 like a live episode.
            TrajectoryBuffer::new().update(&ep);
            true
        })
    });

    let mut snapshots = Vec::new();
    for n in [1, 5, discrete.len()] {
        let mut buffer = TrajectoryBuffer::new();
        let mut ledger = Ledger::default();
        for ep in &discrete[..n] {
            buffer.update(ep);
            ledger.note(&ep.header);
        }
        snapshots.push(
            postcard::to_stdvec(&Snapshot {
                log_offset: 12,
                state: buffer.state().clone(),
                ledger,
            })
            .unwrap(),
        );
    }
    let config = BufferConfig::default();
    fuzz("snapshot", &snapshots, no_repair, |b| {
        let Ok(snapshot) = persist::decode_snapshot(b) else {
            return false;
        };
        // What passed the checks must serve: statistics, demos, SL windows, every entry.
        let buffer = TrajectoryBuffer::from_state(snapshot.state);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let _ = (buffer.best(), buffer.recent_means(), buffer.total_visits());
        let start = buffer.state().from_start.keys().next().copied();
        for sit_out in [SitOut::Nothing, SitOut::OwnStartImitation] {
            let _ = sampling::sample_demo(&buffer, &config, start.as_ref(), sit_out, &mut rng);
        }
        let shape = sampling::WindowShape {
            window: 4,
            lookahead: 2,
            align: 4,
        };
        let _ = sampling::sl_batch(&buffer, &config, 8, shape, &mut rng);
        for entry in buffer.entries() {
            let _ = buffer.detail(&entry.embedding);
        }
        true
    });
}

#[test]
fn actor_outbox_files() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let dir = std::env::temp_dir().join(format!("dtsil-fuzz-outbox-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("actor-0.outbox");
    let mut outbox = actor::run::outbox::Outbox::open(Some(&path), 100).unwrap();
    for ep in episodes(&mut rng, 6) {
        outbox.push(&ep, codec::encode(&ep)).unwrap();
    }
    drop(outbox);
    let file = std::fs::read(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    fuzz("outbox", &[file], repair_record, |b| {
        actor::run::outbox::decode_spool(b).2.is_none()
    });
}

#[test]
fn experiment_configs() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/");
    let seeds: Vec<Vec<u8>> = ["key_door_treasure.toml", "toy_montezuma.toml"]
        .iter()
        .map(|f| std::fs::read(format!("{root}{f}")).unwrap())
        .chain(std::iter::once(
            toml::to_string(&ExperimentConfig::default())
                .unwrap()
                .into_bytes(),
        ))
        .collect();
    fuzz("config", &seeds, no_repair, |b| {
        ExperimentConfig::parse(&String::from_utf8_lossy(b)).is_ok()
    });
}
