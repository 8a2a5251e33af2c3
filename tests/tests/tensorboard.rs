//! TensorBoard reads what the learner wrote: every field of every `metrics.jsonl` line as a
//! scalar at its env steps, once, also after the learner was killed (SIGKILL) and restarted.
//! The files are read by TensorBoard's own reader: the pinned PyPI package that
//! `deploy/fetch-tensorboard.sh` installs, whose python `deploy/test.sh` passes in
//! `DTSIL_TENSORBOARD_PYTHON`.

use integration_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn metrics_lines(dir: &Path) -> usize {
    protocol::metrics::read_metrics(&dir.join(protocol::run_folder::METRICS_FILE))
        .map_or(0, |lines| lines.len())
}

fn wait_until(what: &str, timeout: Duration, done: impl Fn() -> bool) {
    let started = Instant::now();
    while !done() {
        assert!(started.elapsed() < timeout, "no {what} within {timeout:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn tensorboard_holds_every_metrics_line_once_across_a_learner_restart() {
    let python = std::env::var("DTSIL_TENSORBOARD_PYTHON").unwrap_or_else(|_| {
        panic!(
            "DTSIL_TENSORBOARD_PYTHON is not set: run deploy/fetch-tensorboard.sh and set it to \
             the python it prints (deploy/test.sh does both)"
        )
    });
    let run = unique_run("tboard");
    let scratch = scratch_dir(&run);
    let dir = scratch.join("run");
    let mut args = small_kdt_args(&run, &dir);
    // A checkpoint every third update: the restarted learner goes back to one and writes
    // the updates after it again, as new lines.
    for a in ["--steps", "100000000", "--set", "ppo.checkpoint_every=3"] {
        args.push(a.into());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut supervisor = Proc::spawn("dtsil-run", &refs, &scratch.join("dtsil-run.err"));

    wait_until("4 metrics lines", Duration::from_secs(120), || {
        metrics_lines(&dir) >= 4
    });
    let learner = pid_of(&run, "learner").expect("the learner runs");
    signal(learner, "-KILL");
    let at_kill = metrics_lines(&dir);
    wait_until(
        "3 metrics lines of the restarted learner",
        Duration::from_secs(120),
        || {
            pid_of(&run, "learner").is_some_and(|p| p != learner)
                && metrics_lines(&dir) >= at_kill + 3
        },
    );
    signal(supervisor.pid(), "-INT");
    assert!(supervisor.wait(Duration::from_secs(90)).success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["restarts"]["learner"], 1, "{summary}");

    let checker = Path::new(env!("CARGO_MANIFEST_DIR")).join("tensorboard_matches_metrics.py");
    let out = Command::new(&python)
        .arg(&checker)
        .arg(&dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "TensorBoard's reader disagrees with metrics.jsonl: {}{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = metrics(&dir).len();
    assert!(
        stdout.starts_with(&format!("{lines} metrics lines, ")),
        "{stdout}"
    );
    clean_up_and_check(&run);
}
