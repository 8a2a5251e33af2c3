//! Harness for tests that run the project's binaries as real processes on a run of their
//! own (a unique iceoryx2 prefix), so tests never see each other or a user's run.
//!
//! The binaries are those built next to the test executable (`cargo build --workspace
//! --bins` first; `deploy/test.sh` does both), and a test refuses one that is older than its
//! sources ([`fresh`]).

pub mod fresh;

use protocol::metrics::Metrics;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Path of one of the project's binaries in the target dir of this test build.
///
/// # Panics
/// If the binary is missing or older than a source it is built from.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows where it runs");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: run `cargo build --workspace --bins --tests` before the tests (deploy/test.sh does)",
        path.display()
    );
    fresh::assert_up_to_date(&path);
    path
}

/// A run id no other test (or process) uses.
pub fn unique_run(tag: &str) -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    format!("t-{tag}-{}-{n}-{nanos:x}", std::process::id())
}

/// A fresh scratch directory for one test.
pub fn scratch_dir(run: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("dtsil-tests").join(run);
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// The last `lines` lines of a text file (empty if it cannot be read).
fn tail(path: &Path, lines: usize) -> String {
    let text = fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// A child process that is killed (-9) when dropped, so a failing test leaves nothing behind.
pub struct Proc {
    pub child: Child,
    pub name: String,
    /// Where its stderr goes: a process that outstays its time shows its last lines.
    pub stderr_file: PathBuf,
}

impl Proc {
    pub fn spawn(name: &str, args: &[&str], stderr_file: &Path) -> Proc {
        let stderr = fs::File::create(stderr_file).unwrap();
        let child = Command::new(bin(name))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Proc {
            child,
            name: name.to_owned(),
            stderr_file: stderr_file.to_owned(),
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends SIGINT (a clean stop) and waits for the exit.
    pub fn interrupt(&mut self) -> ExitStatus {
        signal(self.pid(), "-INT");
        self.wait(Duration::from_secs(20))
    }

    /// kill -9: the process gets no chance to clean up.
    pub fn kill_hard(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let started = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(
                started.elapsed() < timeout,
                "{} did not exit within {timeout:?}; the last lines of {}:\n{}",
                self.name,
                self.stderr_file.display(),
                tail(&self.stderr_file, 12)
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn is_running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.is_running() {
            self.kill_hard();
        }
    }
}

/// The pid of the first process whose command line matches `pattern` (pgrep -f).
pub fn pid_matching(pattern: &str) -> Option<u32> {
    let out = Command::new("pgrep")
        .args(["-f", "--", pattern])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .and_then(|l| l.trim().parse().ok())
}

/// The pid of the process playing `role` in `run`, if one runs now.
pub fn pid_of(run: &str, role: &str) -> Option<u32> {
    let pattern = match role {
        "buffer" => format!("dtsil-buffer serve --run {run} "),
        "learner" => format!("dtsil-learner --run {run} "),
        actor => {
            let id = actor.trim_start_matches("actor-");
            format!("dtsil-actor run --run {run} .*--actor-id {id} ")
        }
    };
    pid_matching(&pattern)
}

/// Updates the learner's metrics show so far (0 before the first).
pub fn updates_so_far(dir: &Path) -> u64 {
    // The file may not exist yet, and its last line may be half-written.
    protocol::metrics::read_metrics(&dir.join(protocol::run_folder::METRICS_FILE))
        .ok()
        .and_then(|lines| lines.last().map(|l| l.updates))
        .unwrap_or(0)
}

pub fn signal(pid: u32, sig: &str) {
    let status = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Runs a binary to completion.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(bin(name))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {name}: {e}"))
}

/// Runs a binary that must succeed and print JSON.
pub fn run_json(name: &str, args: &[&str]) -> Value {
    let out = run(name, args);
    assert!(
        out.status.success(),
        "{name} {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{name} {args:?} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// `dtsil-probe --run RUN --json ARGS…`.
pub fn probe(run: &str, args: &[&str]) -> Value {
    let mut all = vec!["--run", run, "--json"];
    all.extend_from_slice(args);
    run_json("dtsil-probe", &all)
}

/// Polls `probe stats` until `ready` holds (or panics after `timeout`).
pub fn wait_for_stats(run: &str, timeout: Duration, ready: impl Fn(&Value) -> bool) -> Value {
    let started = Instant::now();
    loop {
        let out = run_probe_stats(run);
        if let Some(stats) = out
            && ready(&stats)
        {
            return stats;
        }
        assert!(
            started.elapsed() < timeout,
            "buffer of run {run} not ready within {timeout:?}; last stats: {:?}",
            run_probe_stats(run)
        );
        std::thread::sleep(Duration::from_millis(25));
    }
}

fn run_probe_stats(run: &str) -> Option<Value> {
    let out = self::run("dtsil-probe", &["--run", run, "--json", "stats"]);
    if !out.status.success() {
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

/// Starts `dtsil-buffer serve` for `run` with data in `data_dir`, and waits until it answers.
pub fn start_buffer(run: &str, data_dir: &Path, extra: &[&str], log: &Path) -> Proc {
    let data = data_dir.to_str().unwrap();
    let mut args = vec!["serve", "--run", run, "--data-dir", data];
    args.extend_from_slice(extra);
    let mut proc = Proc::spawn("dtsil-buffer", &args, log);
    let started = Instant::now();
    while run_probe_stats(run).is_none() {
        assert!(
            proc.is_running(),
            "dtsil-buffer serve exited: {}",
            fs::read_to_string(log).unwrap_or_default()
        );
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "buffer did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    proc
}

/// Random-walk episodes on a 2-D grid with sparse rewards, as JSON lines, each of a length
/// drawn from `lengths`; deterministic in `seed`.
pub fn synthetic_episodes(
    seed: u64,
    count: usize,
    lengths: std::ops::RangeInclusive<usize>,
) -> Vec<String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let len = rng.random_range(lengths.clone());
            let (mut x, mut y, mut ret) = (0i32, 0i32, 0i32);
            let mut embeddings = vec![json!([x, y, ret])];
            let mut actions = Vec::with_capacity(len);
            let mut rewards = Vec::with_capacity(len);
            for _ in 0..len {
                let a = rng.random_range(0..5u32);
                match a {
                    0 => y -= 1,
                    1 => y += 1,
                    2 => x -= 1,
                    3 => x += 1,
                    _ => {}
                }
                x = x.clamp(-10, 10);
                y = y.clamp(-10, 10);
                let r = if (x + y) % 7 == 0 && rng.random_range(0..4) == 0 {
                    1
                } else {
                    0
                };
                ret += r;
                actions.push(a);
                rewards.push(r);
                embeddings.push(json!([x, y, ret]));
            }
            json!({"embeddings": embeddings, "actions": actions, "rewards": rewards}).to_string()
        })
        .collect()
}

pub fn write_lines(path: &Path, lines: &[String]) {
    let mut f = fs::File::create(path).unwrap();
    for l in lines {
        writeln!(f, "{l}").unwrap();
    }
}

/// The entries a `top` listing or `ingest --entries` reports, keyed for comparison.
pub fn entry_set(entries: &Value) -> Vec<(String, u64, u64, String)> {
    let mut set: Vec<_> = entries
        .as_array()
        .expect("an array of entries")
        .iter()
        .map(|e| {
            (
                e["embedding"].to_string(),
                e["n"].as_u64().unwrap(),
                e["length"].as_u64().unwrap(),
                e["return"].to_string(),
            )
        })
        .collect();
    set.sort();
    set
}

/// Runs `dtsil-buffer cleanup` for a stopped run and checks that nothing of it is left.
pub fn clean_up_and_check(run: &str) {
    let out = self::run("dtsil-buffer", &["cleanup", "--run", run]);
    assert!(
        out.status.success(),
        "cleanup failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left = leftover_ipc_files(run);
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// Files this run left in shared memory and in iceoryx2's directory.
pub fn leftover_ipc_files(run: &str) -> Vec<PathBuf> {
    let prefix = format!("dtsil_{run}_");
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        collect(Path::new(dir), &prefix, &mut found);
    }
    found
}

fn collect(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect(&path, prefix, found);
        } else if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path);
        }
    }
}

/// Runs `dtsil-run` with `args` (whose run folder is `dir`) to its end, which must be a
/// success, and returns the run's summary.json.
pub fn train(args: &[&str], dir: &Path) -> Value {
    let out = run("dtsil-run", args);
    assert!(
        out.status.success(),
        "dtsil-run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// A small training run of `config`: two actors with [`SMALL`]'s batch, `steps` env steps,
/// `extra` arguments, in a fresh folder of a fresh run tagged `tag`. Returns the run id,
/// its folder and its summary.json.
pub fn train_small(
    tag: &str,
    config: &str,
    steps: u64,
    extra: &[&str],
) -> (String, PathBuf, Value) {
    let run = unique_run(tag);
    let dir = scratch_dir(&run).join("run");
    let steps = steps.to_string();
    let mut args = vec![
        "--config",
        config,
        "--run",
        &run,
        "--run-dir",
        dir.to_str().unwrap(),
        "--actors",
        "2",
        "--steps",
        &steps,
    ];
    args.extend(SMALL);
    args.extend(extra);
    let summary = train(&args, &dir);
    (run, dir, summary)
}

/// The learner's metrics of a run folder, a JSON object per update.
pub fn metrics(dir: &Path) -> Vec<Metrics> {
    protocol::metrics::read_metrics(&dir.join(protocol::run_folder::METRICS_FILE)).unwrap()
}

/// The episodes of a run folder's buffer log (up to `limit`), as `dtsil-buffer dump` prints
/// them.
pub fn dump(dir: &Path, limit: usize) -> Vec<Value> {
    let data = dir.join("buffer");
    let out = run(
        "dtsil-buffer",
        &[
            "dump",
            data.to_str().unwrap(),
            "--limit",
            &limit.to_string(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// An episode's e_0, e_1, … as `dump` prints them, each a list of integers.
pub fn embeddings_of(episode: &Value) -> Vec<Vec<i64>> {
    episode["embeddings"]
        .as_array()
        .expect("an episode has embeddings")
        .iter()
        .map(|e| {
            e.as_array()
                .expect("an embedding is a list")
                .iter()
                .map(|v| v.as_i64().expect("an embedding holds integers"))
                .collect()
        })
        .collect()
}

/// True once no process of `run` is left.
pub fn no_process_of(run: &str) -> bool {
    processes_of(run).is_empty()
}

/// The command lines of processes still running for `run`. The pattern goes after `--`:
/// pgrep takes one that starts with `--` for an option of its own.
pub fn processes_of(run: &str) -> String {
    let out = Command::new("pgrep")
        .args(["-a", "-f", "--", &format!("--run {run}")])
        .output()
        .expect("pgrep runs");
    assert!(
        out.status.code().is_some_and(|c| c <= 1),
        "pgrep failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Small settings so a run of a few ten thousand steps makes several updates even in a
/// debug build. An update takes two rounds of both actors (16 segments, 8 per round), so
/// the actors' staleness bound is met by weights they already hold every other round.
pub const SMALL: [&str; 8] = [
    "--set",
    "actors.envs=4",
    "--set",
    "ppo.batch_segments=16",
    "--set",
    "ppo.minibatches=2",
    "--set",
    "ppo.epochs=2",
];

/// `dtsil-run`'s arguments for a small Key-Door-Treasure run `run` with two actors in folder
/// `dir` (add a budget and settings).
pub fn small_kdt_args(run: &str, dir: &Path) -> Vec<String> {
    let mut args = kdt_args(run, dir);
    args.extend(SMALL.iter().map(|s| s.to_string()));
    args
}

/// `dtsil-run`'s arguments for a Key-Door-Treasure run `run` with two actors in folder `dir`,
/// on the config's own settings (its budget and target).
/// Key-Door-Treasure's best route (return 8) from the map's start, as a demonstrations file.
pub const KDT_BEST: &str =
    r#"[{"actions": [0,0,0,0,0,0,0,0,0,3,3,3,3,3,1,1,1,3,3,3,3,3,3,0,0,0,3,3]}]"#;

pub fn kdt_args(run: &str, dir: &Path) -> Vec<String> {
    let dir = dir.to_str().unwrap();
    let head = [
        "--config",
        KDT_CONFIG,
        "--run",
        run,
        "--run-dir",
        dir,
        "--actors",
        "2",
    ];
    head.iter().map(|s| s.to_string()).collect()
}

/// The Key-Door-Treasure experiment config.
pub const KDT_CONFIG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../configs/key_door_treasure.toml"
);
