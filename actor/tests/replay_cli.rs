//! `dtsil-actor replay` as a user runs it.

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn dtsil_actor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dtsil-actor"))
        .args(args)
        .output()
        .unwrap()
}

fn json(output: &Output) -> Value {
    assert!(output.status.success(), "{output:?}");
    let stdout = String::from_utf8(output.stdout.clone()).unwrap();
    assert_eq!(
        stdout.lines().count(),
        1,
        "exactly one JSON object: {stdout}"
    );
    serde_json::from_str(&stdout).unwrap()
}

/// The one line of stderr of a failed run, and its exit code.
fn failure(output: &Output) -> (i32, String) {
    let stderr = String::from_utf8(output.stderr.clone()).unwrap();
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    (output.status.code().unwrap(), stderr)
}

const KDT_ROUTE: &str = "0,0,0,0,0,0,0,0,0,3,3,3,3,3,1,1,1,3,3,3,3,3,3,0,0,0,3,3";

#[test]
fn replay_prints_the_key_door_treasure_route_as_json() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--warmup",
        "0",
        "--actions",
        KDT_ROUTE,
        "--json",
    ]);
    let v = json(&out);
    let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["return", "start", "steps"]);
    assert_eq!(v["return"], 8);
    // e_0 on the map's S, one cell below the first step's.
    assert_eq!(v["start"], serde_json::json!([1, 11, 0]));
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 28);
    assert_eq!(
        steps[0],
        serde_json::json!({"t": 0, "action": 0, "embedding": [1, 10, 0], "reward": 0, "done": false})
    );
    assert_eq!(steps[3]["embedding"], serde_json::json!([1, 7, 1]));
    assert_eq!(steps[3]["reward"], 1);
    assert_eq!(
        steps[27],
        serde_json::json!({"t": 27, "action": 3, "embedding": [14, 2, 8], "reward": 5, "done": true})
    );
    assert!(steps[..27].iter().all(|s| s["done"] == false));
}

#[test]
fn replay_walks_toy_montezuma_into_a_trap() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "toy-montezuma",
        "--warmup",
        "0",
        "--actions",
        "1,1,1,1,1,2",
        "--json",
    ]);
    let v = json(&out);
    assert_eq!(v["return"], 0);
    // The trap at (4, 6) ends the episode with the agent still on (5, 6).
    let last = &v["steps"][5];
    assert_eq!(last["embedding"], serde_json::json!([0, 5, 6, 0]));
    assert_eq!(last["done"], true);
}

#[test]
fn replay_warmup_follows_the_seed() {
    let start = |seed: &str| {
        let out = dtsil_actor(&[
            "replay",
            "--env",
            "toy-montezuma",
            "--seed",
            seed,
            "--actions",
            "4",
            "--json",
        ]);
        json(&out)["steps"][0]["embedding"].clone()
    };
    assert_eq!(start("7"), start("7"));
    let starts: std::collections::BTreeSet<String> =
        (0..10).map(|s| start(&s.to_string()).to_string()).collect();
    assert!(starts.len() > 1, "{starts:?}");
}

#[test]
fn replay_prints_a_table_and_a_text_picture() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--warmup",
        "0",
        "--actions",
        "0,3",
        "--picture",
    ]);
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("start (1, 11, 0)"), "{stdout}");
    assert!(stdout.contains("(2, 10, 0)"), "{stdout}");
    assert!(stdout.contains("return 0 after 2 steps"), "{stdout}");
    assert!(stdout.contains("\n#*@.....#"), "{stdout}");
    assert!(stdout.contains("\n#S.....A#"), "{stdout}");
}

#[test]
fn an_action_after_the_episode_ended_is_an_error() {
    let actions = format!("{KDT_ROUTE},4");
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--warmup",
        "0",
        "--actions",
        &actions,
        "--json",
    ]);
    assert!(out.stdout.is_empty());
    let (code, message) = failure(&out);
    assert_eq!(code, 1);
    assert!(message.contains("t = 28"), "{message}");
    assert!(
        message.contains("already ended after 28 steps"),
        "{message}"
    );
}

#[test]
fn an_invalid_action_is_an_error() {
    let out = dtsil_actor(&["replay", "--env", "toy-montezuma", "--actions", "1,7"]);
    let (code, message) = failure(&out);
    assert_eq!(code, 1);
    assert!(
        message.contains("action 7 is not valid here; use discrete actions 0..=4"),
        "{message}"
    );
}

#[test]
fn command_line_mistakes_exit_2_with_one_line() {
    for args in [
        &["replay", "--env", "pong", "--actions", "1"][..],
        &["replay", "--env", "toy-montezuma"],
        &["replay", "--env", "toy-montezuma", "--actions", "1,up"],
        &[
            "replay",
            "--env",
            "toy-montezuma",
            "--actions",
            "1",
            "--seed",
            "x",
        ],
        &["fly"],
        &[],
    ] {
        let (code, message) = failure(&dtsil_actor(args));
        assert_eq!(code, 2, "{args:?}: {message}");
    }
    let (_, message) = failure(&dtsil_actor(&["replay", "--env", "pong", "--actions", "1"]));
    assert!(
        message.contains("valid names are: key-door-treasure, toy-montezuma, point-maze"),
        "{message}"
    );
}

#[test]
fn a_malformed_map_names_file_line_and_column() {
    let map = Path::new(env!("CARGO_TARGET_TMPDIR")).join("ragged_kdt.txt");
    std::fs::write(&map, "#####\n#S..#\n#..#\n").unwrap();
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--map",
        map.to_str().unwrap(),
        "--actions",
        "1",
    ]);
    let (code, message) = failure(&out);
    assert_eq!(code, 1);
    assert!(
        message.contains(&format!("{}:3:5: row has 4 cells", map.display())),
        "{message}"
    );
}

#[test]
fn png_writes_a_picture_of_the_trajectory() {
    let png = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay_kdt.png");
    let _ = std::fs::remove_file(&png);
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--warmup",
        "0",
        "--actions",
        KDT_ROUTE,
        "--png",
        png.to_str().unwrap(),
        "--json",
    ]);
    json(&out);
    let picture = image::open(&png).unwrap().to_rgb8();
    assert_eq!(picture.dimensions(), (17 * 32, 13 * 32));

    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--actions",
        "1",
        "--png",
        "/no/such/dir/x.png",
    ]);
    let (code, message) = failure(&out);
    assert_eq!(code, 1);
    assert!(
        message.contains("cannot write picture /no/such/dir/x.png"),
        "{message}"
    );
}

#[test]
fn help_works() {
    let out = dtsil_actor(&["replay", "--help"]);
    assert!(out.status.success());
    let help = String::from_utf8(out.stdout).unwrap();
    assert!(
        help.contains("--actions") && help.contains("--warmup"),
        "{help}"
    );
}

/// `envs/routes/NAME.json`, as a user passes it: `@PATH`.
fn route_file(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../envs/routes/{name}.json"));
    format!("@{}", path.display())
}

#[cfg(feature = "mujoco")]
#[test]
fn replay_walks_maze_a_best_route_on_mujoco_for_9() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "point-maze",
        "--start",
        "7,9",
        "--actions",
        &route_file("point_maze_a_best"),
        "--json",
    ]);
    let v = json(&out);
    assert_eq!(v["return"], 9);
    let steps = v["steps"].as_array().unwrap();
    let paid: Vec<(usize, i64)> = steps
        .iter()
        .filter(|s| s["reward"] != 0)
        .map(|s| {
            (
                s["t"].as_u64().unwrap() as usize,
                s["reward"].as_i64().unwrap(),
            )
        })
        .collect();
    // The reference kinematics' events, at t = 13, 243, 253 (t counts from 0).
    assert_eq!(paid.iter().map(|p| p.1).collect::<Vec<_>>(), [1, 2, 6]);
    assert_eq!(paid.iter().map(|p| p.0).collect::<Vec<_>>(), [13, 243, 253]);
    assert_eq!(steps.last().unwrap()["done"], true);
    let first = &steps[0];
    // The keys in the order the line prints them.
    let stdout = String::from_utf8(out.stdout.clone()).unwrap();
    let first_step = &stdout[stdout.find("\"steps\":[{").unwrap()..];
    let first_step = &first_step[..first_step.find('}').unwrap()];
    let keys: Vec<&str> = first_step
        .split('"')
        .skip(3)
        .step_by(2)
        .filter(|k| !k.is_empty() && !k.starts_with(':') && !k.starts_with(','))
        .collect();
    assert_eq!(
        keys,
        ["t", "action", "embedding", "reward", "done", "x", "y"],
        "{first_step}"
    );
    assert_eq!(first["action"], serde_json::json!([0.5, 0.5]));
    assert!(
        (first["x"].as_f64().unwrap() - 7.125).abs() < 1e-9,
        "{first}"
    );
    assert!(
        (first["y"].as_f64().unwrap() - 9.125).abs() < 1e-9,
        "{first}"
    );
    assert_eq!(first["embedding"], serde_json::json!([7, 9, 0]));
}

#[cfg(feature = "mujoco")]
#[test]
fn replay_of_maze_b_best_route_earns_12_and_its_lure_3() {
    let maze_b = Path::new(env!("CARGO_MANIFEST_DIR")).join("../envs/maps/point_maze_b.txt");
    let total = |route: &str| {
        let out = dtsil_actor(&[
            "replay",
            "--env",
            "point-maze",
            "--map",
            maze_b.to_str().unwrap(),
            "--start",
            "9,9",
            "--actions",
            &route_file(route),
            "--json",
        ]);
        json(&out)["return"].clone()
    };
    assert_eq!(total("point_maze_b_best"), 12);
    assert_eq!(total("point_maze_b_lure"), 3);
}

#[cfg(feature = "mujoco")]
#[test]
fn point_maze_mistakes_are_one_line_errors() {
    let replay = |extra: &[&str]| {
        let mut args = vec!["replay", "--env", "point-maze"];
        args.extend(extra);
        failure(&dtsil_actor(&args))
    };
    let (code, message) = replay(&["--start", "1,1", "--actions", "[[1,0]]"]);
    assert_eq!(code, 1);
    assert!(message.contains("start 1,1 is not free floor"), "{message}");
    let (code, message) = replay(&["--actions", "[[1,0],[1]]"]);
    assert_eq!(code, 2);
    assert!(message.contains("item 2) is not an action"), "{message}");
    let (code, message) = replay(&["--actions", "@/nonexistent/route.json"]);
    assert_eq!(code, 2);
    assert!(
        message.contains("cannot read the actions file /nonexistent/route.json"),
        "{message}"
    );
    let (code, message) = replay(&["--actions", "1"]);
    assert_eq!(code, 1);
    assert!(
        message.contains("is not valid here; use continuous actions"),
        "{message}"
    );
}

#[cfg(not(feature = "mujoco"))]
#[test]
fn point_maze_without_mujoco_says_how_to_build_it() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "point-maze",
        "--actions",
        &route_file("point_maze_a_best"),
    ]);
    let (code, message) = failure(&out);
    assert_eq!(code, 1);
    assert!(
        message.contains("env `point-maze` is not in this build; build with `--features mujoco`"),
        "{message}"
    );
}

#[test]
fn a_start_position_is_refused_by_the_grid_domains() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--start",
        "1,1",
        "--actions",
        "1",
    ]);
    let (code, message) = failure(&out);
    assert_eq!(code, 1);
    assert!(message.contains("applies to point-maze only"), "{message}");
}

/// Appendix D's bin of a RAM coordinate, written out again from MONTEZUMA.md.
#[cfg(feature = "atari")]
fn spec_bin(v: i64, lo: i64, hi: i64) -> i64 {
    ((v - lo) * 9).div_euclid(hi - lo + 1).clamp(0, 8)
}

#[cfg(feature = "atari")]
#[test]
fn replay_takes_montezumas_first_key_then_a_door_with_the_spec_embedding_at_every_step() {
    let out = dtsil_actor(&[
        "replay",
        "--env",
        "montezuma",
        "--noops",
        "0",
        "--actions",
        &route_file("montezuma_key_door"),
        "--json",
    ]);
    let v = json(&out);
    assert_eq!(v["return"], 400);
    let steps = v["steps"].as_array().unwrap();
    let paid: Vec<i64> = steps
        .iter()
        .filter(|s| s["reward"] != 0)
        .map(|s| s["reward"].as_i64().unwrap())
        .collect();
    assert_eq!(paid, [100, 300], "the key, then a door");
    let mut k = 0;
    for s in steps {
        let at = |name: &str| s[name].as_f64().unwrap() as i64;
        match s["reward"].as_i64().unwrap() {
            100 => k += 1,
            300 => k -= 1,
            _ => {}
        }
        let expected = serde_json::json!([
            at("level"),
            at("room"),
            spec_bin(at("x"), 1, 152),
            spec_bin(at("y"), 134, 254),
            k
        ]);
        assert_eq!(s["embedding"], expected, "step {}", s["t"]);
        assert_eq!(at("lives"), 6, "no life lost, step {}", s["t"]);
    }
    assert_eq!(steps.last().unwrap()["done"], false);
    // The key lies in room 1, down on the left.
    let key = steps.iter().find(|s| s["reward"] == 100).unwrap();
    assert_eq!(key["room"], 1.0);
    assert!(key["x"].as_f64().unwrap() < 40.0, "{key}");
}

#[cfg(feature = "atari")]
#[test]
fn montezuma_noops_are_applied_and_mistakes_are_one_line_errors() {
    let first = |noops: &str| {
        let v = json(&dtsil_actor(&[
            "replay",
            "--env",
            "montezuma",
            "--noops",
            noops,
            "--actions",
            "0",
            "--json",
        ]));
        v["steps"][0].clone()
    };
    assert_eq!(first("0")["embedding"], serde_json::json!([0, 1, 4, 7, 0]));
    // The table's header says which no-op count the replay took.
    let table = dtsil_actor(&[
        "replay",
        "--env",
        "montezuma",
        "--noops",
        "30",
        "--actions",
        "0",
    ]);
    let header = String::from_utf8(table.stdout).unwrap();
    assert!(
        header.starts_with("montezuma: seed 0, warm-up 30 raw no-op frames"),
        "{header}"
    );

    let (code, message) = failure(&dtsil_actor(&[
        "replay",
        "--env",
        "montezuma",
        "--rom",
        "/nonexistent/montezuma_revenge.bin",
        "--actions",
        "0",
    ]));
    assert_eq!(code, 1);
    assert!(
        message.contains("/nonexistent/montezuma_revenge.bin")
            && message.contains("deploy/fetch-atari.sh"),
        "{message}"
    );
    let (code, message) = failure(&dtsil_actor(&[
        "replay",
        "--env",
        "montezuma",
        "--actions",
        "18",
    ]));
    assert_eq!(code, 1);
    assert!(message.contains("use discrete actions 0..=17"), "{message}");
}

#[cfg(not(feature = "atari"))]
#[test]
fn montezuma_without_ale_says_how_to_build_it() {
    let (code, message) = failure(&dtsil_actor(&[
        "replay",
        "--env",
        "montezuma",
        "--actions",
        "0",
    ]));
    assert_eq!(code, 1);
    // The ROM (deploy/test.sh fetches it) passes its check; the emulator is what is missing.
    assert!(
        message.contains("env `montezuma` is not in this build; build with `--features atari`"),
        "{message}"
    );
}

#[test]
fn noops_are_refused_by_the_other_domains() {
    let (code, message) = failure(&dtsil_actor(&[
        "replay",
        "--env",
        "key-door-treasure",
        "--noops",
        "3",
        "--actions",
        "1",
    ]));
    assert_eq!(code, 1);
    assert!(message.contains("applies to montezuma only"), "{message}");
}
