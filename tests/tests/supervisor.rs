//! `dtsil-run` as a process: bad input is stopped before any member starts, and the members'
//! logs in the run folder are plain text.

use integration_tests::*;
use std::fs;
use std::path::Path;
use std::process::Output;

/// The member logs a started run leaves in its folder.
const MEMBER_LOGS: [&str; 3] = ["buffer.log", "learner.log", "actor-0.log"];

/// `dtsil-run` on the Key-Door-Treasure config for `run` in `dir`, with `extra` arguments.
fn dtsil_run(run: &str, dir: &Path, extra: &[&str]) -> Output {
    let mut args = small_kdt_args(run, dir);
    args.extend(extra.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    integration_tests::run("dtsil-run", &refs)
}

/// `dtsil-run` with `map_setting` (a `--set` value) exits 1 with one line on stderr, an
/// `error:` naming `path`, before it has started anything.
fn assert_rejected_before_start(tag: &str, map_setting: &str, path: &Path) {
    let run = unique_run(tag);
    let dir = scratch_dir(&run).join("run");
    let out = dtsil_run(&run, &dir, &["--steps", "3000", "--set", map_setting]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{map_setting}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{map_setting}: not one line: {err}");
    assert!(lines[0].starts_with("error:"), "{map_setting}: {err}");
    assert!(
        lines[0].contains(&*path.to_string_lossy()),
        "{map_setting}: the error does not name {}: {err}",
        path.display()
    );
    assert!(out.stdout.is_empty(), "{map_setting}: printed a run folder");
    for log in MEMBER_LOGS {
        assert!(!dir.join(log).exists(), "{map_setting}: {log} was written");
    }
    assert!(
        !dir.exists(),
        "{map_setting}: the run folder was created for a run that cannot start"
    );
    let left = processes_of(&run);
    assert!(left.is_empty(), "{map_setting}: left running: {left}");
    let files = leftover_ipc_files(&run);
    assert!(
        files.is_empty(),
        "{map_setting}: shared memory used: {files:?}"
    );
}

#[test]
fn a_map_file_that_does_not_exist_stops_the_run_before_it_starts() {
    let path = Path::new("/no/such/map.txt");
    // A bare path and a TOML string name the same file.
    assert_rejected_before_start("nomap", "env.map=/no/such/map.txt", path);
    assert_rejected_before_start("nomapq", "env.map=\"/no/such/map.txt\"", path);
}

#[test]
fn a_malformed_map_file_stops_the_run_before_it_starts() {
    let run = unique_run("badmap");
    let map = scratch_dir(&run).join("bad_map.txt");
    // `X` is no cell of the Key-Door-Treasure legend.
    fs::write(&map, "#####\n#S.X#\n#####\n").unwrap();
    let setting = format!("env.map={}", map.display());
    assert_rejected_before_start("badmap-run", &setting, &map);
}

#[test]
fn member_logs_hold_no_terminal_colour_codes() {
    let run = unique_run("plainlog");
    let dir = scratch_dir(&run).join("run");
    let out = dtsil_run(&run, &dir, &["--steps", "3000"]);
    assert!(
        out.status.success(),
        "dtsil-run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let learner = fs::read(dir.join("learner.log")).unwrap();
    assert!(!learner.is_empty(), "the learner logged nothing to look at");
    for log in MEMBER_LOGS {
        let bytes = fs::read(dir.join(log)).unwrap();
        if let Some(at) = bytes.iter().position(|&b| b == 0x1b) {
            panic!(
                "{log} holds an ESC byte at {at}: {}",
                String::from_utf8_lossy(&bytes)
            );
        }
    }
    // dtsil-run's own stderr here is a pipe, not a terminal, so it is plain too.
    assert!(
        !out.stderr.contains(&0x1b),
        "dtsil-run's stderr has colour codes"
    );
    let left = processes_of(&run);
    assert!(left.is_empty(), "left running: {left}");
}

/// The episodes of the user's demonstrations in a run's buffer log.
fn demo_episodes(dir: &Path) -> Vec<serde_json::Value> {
    dump(dir, usize::MAX)
        .into_iter()
        .filter(|e| e["header"]["actor"] == protocol::DEMO_ACTOR)
        .collect()
}

#[test]
fn demonstrations_are_in_the_buffer_before_training_and_once_in_a_continued_run() {
    let run = unique_run("demos");
    let scratch = scratch_dir(&run);
    let dir = scratch.join("run");
    let demos = scratch.join("demos.json");
    fs::write(&demos, KDT_BEST).unwrap();
    let demo_arg = demos.to_str().unwrap();
    let start = ["--set", "env.warmup=0", "--demos", demo_arg];
    let out = dtsil_run(&run, &dir, &[&start[..], &["--steps", "2000"]].concat());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let first = dump(&dir, 1);
    assert_eq!(
        first[0]["header"]["actor"],
        protocol::DEMO_ACTOR,
        "the demo comes first"
    );
    let rewards: f64 = first[0]["rewards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .sum();
    assert_eq!(rewards, 8.0);
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["best_return"], 8.0);
    assert!(
        fs::read_to_string(dir.join("demos.log"))
            .unwrap()
            .contains("demonstration 1: return 8 in 28 steps")
    );
    // The same command again continues the folder: the buffer refuses the second copy.
    let out = dtsil_run(&run, &dir, &[&start[..], &["--steps", "4000"]].concat());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(demo_episodes(&dir).len(), 1);
    let left = processes_of(&run);
    assert!(left.is_empty(), "left running: {left}");
}

#[test]
fn a_demonstration_the_env_refuses_stops_the_run_with_one_line() {
    let run = unique_run("baddemo");
    let scratch = scratch_dir(&run);
    let dir = scratch.join("run");
    let demos = scratch.join("demos.json");
    // Key-Door-Treasure has actions 0..=4.
    fs::write(&demos, r#"[{"actions": [0, 7]}]"#).unwrap();
    let out = dtsil_run(
        &run,
        &dir,
        &["--steps", "2000", "--demos", demos.to_str().unwrap()],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("demonstration 1 of the file")
            && lines[0].contains("action 7 is not valid here"),
        "{err}"
    );
    let left = processes_of(&run);
    assert!(left.is_empty(), "left running: {left}");
    // A file that is not there is refused before anything starts.
    let out = dtsil_run(&run, &dir, &["--demos", "/no/such/demos.json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("/no/such/demos.json"), "{err}");
}
