//! The grid domains behave as the paper (§4.2, §4.3, Table 3) and the map files specify.

use envs::grid::{Cell, GridEnv, Pos};
use envs::search::search;
use envs::{
    ActionSpace, Domain, Env, EnvError, MapSource, StepError, key_door_treasure, make_env,
    toy_montezuma,
};
use protocol::{Action, Embedding};
use std::collections::BTreeSet;
use std::path::Path;

fn kdt(warmup: usize) -> GridEnv {
    key_door_treasure::new(None, Some(warmup)).unwrap()
}

fn toy_mr(warmup: usize) -> GridEnv {
    toy_montezuma::new(None, Some(warmup)).unwrap()
}

fn e(values: &[i32]) -> Embedding {
    Embedding::new(values).unwrap()
}

/// Takes `actions` and returns the return and the last transition's `done`.
fn run(env: &mut dyn Env, actions: &[u32]) -> (f32, bool) {
    let mut total = 0.0;
    let mut done = false;
    for &a in actions {
        let t = env.step(Action::Discrete(a)).unwrap();
        total += t.reward;
        done = t.done;
    }
    (total, done)
}

/// One apple on the way up the left corridor, the key, the door, the treasure.
const KDT_ROUTE: [u32; 28] = [
    0, 0, 0, 0, 0, 0, 0, 0, 0, 3, 3, 3, 3, 3, 1, 1, 1, 3, 3, 3, 3, 3, 3, 0, 0, 0, 3, 3,
];

#[test]
fn kdt_route_through_one_apple_key_door_and_treasure_returns_8_within_35_steps() {
    let mut env = kdt(0);
    assert_eq!(env.reset(0), e(&[1, 11, 0]));
    let mut rewards = Vec::new();
    for &a in &KDT_ROUTE {
        let t = env.step(Action::Discrete(a)).unwrap();
        rewards.push((t.reward, t.embedding));
    }
    assert!(KDT_ROUTE.len() <= 35);
    let paid: Vec<_> = rewards.iter().filter(|(r, _)| *r > 0.0).collect();
    assert_eq!(
        paid,
        [
            &(1.0, e(&[1, 7, 1])),  // apple
            &(1.0, e(&[6, 2, 2])),  // key
            &(1.0, e(&[8, 5, 3])),  // door
            &(5.0, e(&[14, 2, 8])), // treasure
        ]
    );
    assert!(env.is_done(), "the treasure ends the episode");
    assert_eq!(
        env.step(Action::Discrete(4)),
        Err(StepError::EpisodeOver { steps: 28 })
    );
}

/// Bits of the objects of `kind` in `env`'s level.
fn bits(env: &GridEnv, kind: Cell) -> u64 {
    env.level()
        .objects()
        .iter()
        .enumerate()
        .filter(|(_, (cell, _))| *cell == kind)
        .fold(0, |mask, (i, _)| mask | 1 << i)
}

#[test]
fn kdt_no_35_step_sequence_returns_more_than_8_and_apples_alone_give_3() {
    let mut env = kdt(0);
    env.reset(0);
    let tree = search(&env, 35);
    let reached = tree.reached();
    assert!(reached.iter().all(|r| r.state.steps <= 35));
    let best = |filter: &dyn Fn(u64) -> bool| {
        reached
            .iter()
            .filter(|r| filter(r.state.taken))
            .map(|r| r.state.return_so_far)
            .max()
            .unwrap()
    };
    let apples = bits(&env, Cell::Apple);
    let treasure = bits(&env, Cell::Treasure);
    assert_eq!(best(&|_| true), 8);
    assert_eq!(best(&|taken| taken & !apples == 0), 3);
    assert_eq!(best(&|taken| taken & treasure == 0), 5);
    // The best route replays to 8 in the env itself.
    let route = tree.route_to(tree.best());
    assert!(route.len() <= 35);
    env.reset(0);
    assert_eq!(run(&mut env, &route), (8.0, true));
}

#[test]
fn kdt_best_return_is_8_from_every_start_three_warmup_actions_reach() {
    let mut env = kdt(0);
    let mut starts = BTreeSet::new();
    for code in 0..125u32 {
        let start = env.reset_with_warmup([code % 5, code / 5 % 5, code / 25]);
        assert_eq!(env.state().taken, 0, "no object is within 3 moves of S");
        starts.insert(start);
        let best = search(&env, 35).best().state.return_so_far;
        assert_eq!(best, 8, "from {start}");
    }
    assert!(starts.len() >= 8, "{starts:?}");
}

#[test]
fn toy_montezuma_has_24_rooms_and_starts_in_room_0_at_level_place_5_1() {
    let mut env = toy_mr(0);
    assert_eq!(env.level().room_count(), 24);
    assert_eq!(env.level().room_place(0), (5, 1));
    assert_eq!(env.reset(0), e(&[0, 5, 1, 0]));
    assert_eq!(env.embedding_dim(), 4);
    assert_eq!(env.time_limit(), 1000);
    // The goal room (level place 1 4) is room 15 in file order.
    assert_eq!(env.level().room_place(15), (1, 4));
    assert_eq!(env.room(&e(&[15, 5, 5, 11600])), Some(15));
    assert_eq!(env.room(&e(&[24, 5, 5, 0])), None, "no room 24");
    assert_eq!(kdt(0).room(&e(&[1, 10, 0])), None, "one room, none named");
}

#[test]
fn toy_montezuma_return_11600_is_reachable_within_1000_steps() {
    let mut env = toy_mr(0);
    env.reset(0);
    let tree = search(&env, 1000);
    let best = tree.best();
    assert_eq!(best.state.return_so_far, 11_600);
    assert!(best.state.done);
    assert_eq!(best.state.keys, 0, "4 keys used on 4 doors");
    assert!(best.state.steps < 400, "the map's README: under 400 steps");
    assert!(
        tree.reached()
            .iter()
            .all(|r| r.state.return_so_far <= 11_600)
    );
    let route = tree.route_to(best);
    env.reset(0);
    assert_eq!(run(&mut env, &route), (11_600.0, true));
    assert_eq!(env.embedding().values()[0], 15, "ends in the goal room");
}

#[test]
fn toy_montezuma_traps_end_the_episode_where_the_agent_stood() {
    let mut env = toy_mr(0);
    env.reset(0);
    // Down the start room's middle corridor to (5, 6), then left into the trap at (4, 6):
    // the episode ends without reward and the agent is still on the cell it moved from.
    assert_eq!(run(&mut env, &[1, 1, 1, 1, 1]), (0.0, false));
    assert_eq!(env.embedding(), e(&[0, 5, 6, 0]));
    let t = env.step(Action::Discrete(2)).unwrap();
    assert_eq!(
        (t.embedding, t.reward, t.done),
        (e(&[0, 5, 6, 0]), 0.0, true)
    );
    assert_eq!(env.embedding(), e(&[0, 5, 6, 0]));
}

#[test]
fn toy_montezuma_doors_are_walls_without_a_key() {
    let mut env = toy_mr(0);
    env.reset(0);
    assert_eq!(run(&mut env, &[2, 2, 2, 2]), (0.0, false));
    assert_eq!(env.embedding(), e(&[0, 1, 1, 0]));
    let t = env.step(Action::Discrete(2)).unwrap();
    assert_eq!((t.embedding, t.reward), (e(&[0, 1, 1, 0]), 0.0));
}

/// Room 0 with a key left of S, room 1 to its right with a door on its entry cell, the
/// goal room right of that, room 3 below room 0, and room 4 (1 cell) below room 3.
const LEVEL: &str = "\
0 0 3 3
000
KS0
000

1 0 3 3
000
D00
000

2 0 3 3
G

0 1 3 3

0 2 1 1
";

fn level(warmup: usize) -> GridEnv {
    let source = MapSource {
        file: "level.txt",
        text: LEVEL,
    };
    toy_montezuma::new(Some(source), Some(warmup)).unwrap()
}

#[test]
fn moving_off_an_edge_enters_the_neighbouring_room_at_the_opposite_edge() {
    let mut env = level(0);
    assert_eq!(env.reset(0), e(&[0, 1, 1, 0]));
    run(&mut env, &[1, 1]);
    assert_eq!(env.embedding(), e(&[3, 1, 0, 0]), "down into room 3");
    run(&mut env, &[0]);
    assert_eq!(env.embedding(), e(&[0, 1, 2, 0]), "back up");
    run(&mut env, &[1, 1, 1, 1]);
    assert_eq!(
        env.embedding(),
        e(&[3, 1, 2, 0]),
        "room 4 has no column 1: stay"
    );
    run(&mut env, &[2, 1]);
    assert_eq!(env.embedding(), e(&[4, 0, 0, 0]), "column 0 exists");
    run(&mut env, &[2, 1, 0]);
    assert_eq!(
        env.embedding(),
        e(&[3, 0, 2, 0]),
        "no room left of or below: stay"
    );
}

#[test]
fn a_door_on_the_entry_cell_of_a_neighbour_needs_a_key_and_the_goal_room_ends_the_episode() {
    let mut env = level(0);
    env.reset(0);
    assert_eq!(run(&mut env, &[3, 3]), (0.0, false));
    assert_eq!(
        env.embedding(),
        e(&[0, 2, 1, 0]),
        "the door stops the agent"
    );
    assert_eq!(run(&mut env, &[2, 2]), (100.0, false));
    assert_eq!(env.state().keys, 1);
    assert_eq!(run(&mut env, &[3, 3, 3]), (300.0, false));
    assert_eq!(env.embedding(), e(&[1, 0, 1, 400]));
    assert_eq!(env.state().keys, 0, "the door used the key");
    run(&mut env, &[2, 3]);
    assert_eq!(env.embedding(), e(&[1, 0, 1, 400]), "the door stays open");
    assert_eq!(run(&mut env, &[3, 3]), (0.0, false));
    let t = env.step(Action::Discrete(3)).unwrap();
    assert_eq!(
        (t.embedding, t.reward, t.done),
        (e(&[2, 0, 1, 10_400]), 10_000.0, true)
    );
}

#[test]
fn the_same_seed_gives_the_same_start_and_different_seeds_differ() {
    for mut env in [kdt(3), toy_mr(5)] {
        let starts: Vec<Embedding> = (0..20).map(|seed| env.reset(seed)).collect();
        let again: Vec<Embedding> = (0..20).map(|seed| env.reset(seed)).collect();
        assert_eq!(starts, again, "{}", env.name());
        let distinct: BTreeSet<_> = starts.iter().collect();
        assert!(distinct.len() >= 5, "{}: {distinct:?}", env.name());
        assert!(starts.iter().all(|s| *s.values().last().unwrap() == 0));
    }
    // Warm-up 0: always the map's start.
    let mut env = kdt(0);
    assert!((0..20).all(|seed| env.reset(seed) == e(&[1, 11, 0])));
}

#[test]
fn the_warmup_earns_nothing_and_leaves_the_full_time_limit() {
    for (mut env, limit) in [(kdt(3), 35), (toy_mr(5), 1000)] {
        for seed in 0..5 {
            let start = env.reset(seed);
            assert_eq!(env.elapsed(), 0);
            assert_eq!(*start.values().last().unwrap(), 0);
            for t in 1..=limit {
                let step = env.step(Action::Discrete(4)).unwrap();
                assert_eq!(step.embedding, start, "no-op");
                assert_eq!(step.done, t == limit, "{} step {t}", env.name());
            }
            assert_eq!(
                env.step(Action::Discrete(4)),
                Err(StepError::EpisodeOver { steps: limit })
            );
        }
    }
}

#[test]
fn the_default_warmups_reach_no_object_trap_or_door() {
    for (env, warmup) in [(kdt(0), 3), (toy_mr(0), 5)] {
        let tree = search(&env, warmup);
        assert!(tree.reached().len() > 1);
        for r in tree.reached() {
            assert_eq!(r.state.taken, 0, "{}: {:?}", env.name(), r.state);
            assert!(!r.state.done, "{}: {:?}", env.name(), r.state);
        }
    }
}

#[test]
fn an_object_touched_in_the_warmup_is_taken_without_reward() {
    let source = MapSource {
        file: "apple.txt",
        text: "#SA.#\n",
    };
    let mut env = key_door_treasure::new(Some(source), Some(1)).unwrap();
    assert_eq!(env.reset_with_warmup([3]), e(&[2, 0, 0]));
    assert_eq!(env.state().taken, 1);
    assert_eq!(run(&mut env, &[2, 3]), (0.0, false), "the apple is gone");
}

#[test]
fn a_warmup_action_that_would_end_the_episode_is_not_taken() {
    let source = MapSource {
        file: "trap.txt",
        text: "0 0 3 1\nST0\n",
    };
    let mut env = toy_montezuma::new(Some(source), Some(1)).unwrap();
    assert_eq!(env.reset_with_warmup([3]), e(&[0, 0, 0, 0]));
    assert!(!env.is_done());
    let source = MapSource {
        file: "treasure.txt",
        text: "ST\n",
    };
    let mut env = key_door_treasure::new(Some(source), Some(1)).unwrap();
    assert_eq!(env.reset_with_warmup([3]), e(&[0, 0, 0]));
    let t = env.step(Action::Discrete(3)).unwrap();
    assert_eq!(
        (t.reward, t.done),
        (5.0, true),
        "the treasure is still there"
    );
}

#[test]
fn invalid_actions_are_refused_and_change_nothing() {
    let mut env = kdt(0);
    env.reset(0);
    assert_eq!(env.action_space(), ActionSpace::Discrete { n: 5 });
    for action in [Action::Discrete(5), Action::Continuous([0.0, 1.0])] {
        let err = env.step(action).unwrap_err();
        assert!(matches!(err, StepError::InvalidAction { .. }));
        assert_eq!(
            err.to_string().split("; ").nth(1),
            Some("use discrete actions 0..=4")
        );
    }
    assert_eq!(env.elapsed(), 0);
    assert_eq!(env.embedding(), e(&[1, 11, 0]));
}

#[test]
fn features_scale_the_embedding_and_mark_the_cell() {
    // KDT: 17 × 13 cells, so (x, y, Σr) scaled, then 17 + 13 one-hot rows.
    let env = kdt(0);
    assert_eq!(env.feature_dim(), 3 + 17 + 13);
    let mut out = vec![0.0; 33];
    env.features(&e(&[16, 6, 5]), &mut out);
    assert_eq!(out[..3], [1.0, 0.5, 0.5]);
    let hot: Vec<usize> = (3..33).filter(|&i| out[i] != 0.0).collect();
    assert_eq!(hot, [3 + 16, 3 + 17 + 6]);
    assert!(hot.iter().all(|&i| out[i] == 1.0));
    // Neighbouring cells share no one-hot row.
    let mut next = vec![0.0; 33];
    env.features(&e(&[15, 6, 5]), &mut next);
    assert_eq!(next[3 + 15], 1.0);
    assert_eq!(next[3 + 16], 0.0);
    // Toy Montezuma: rooms of 11 × 11, the room's place first.
    let env = toy_mr(0);
    let n = env.feature_dim();
    assert_eq!(n, 5 + 11 + 11);
    let mut out = vec![0.0; n];
    // Room 15 (the goal) is at level place (1, 4): X from 1..=9, Y from 1..=4.
    env.features(&e(&[15, 5, 10, 11_600]), &mut out);
    assert_eq!(out[..5], [0.0, 1.0, 0.5, 1.0, 1.0]);
    assert_eq!(out[5 + 5], 1.0);
    assert_eq!(out[5 + 11 + 10], 1.0);
    assert_eq!(out.iter().sum::<f32>(), 0.0 + 1.0 + 0.5 + 1.0 + 1.0 + 2.0);
    env.features(&e(&[99, 5, 10, 0]), &mut out);
    assert_eq!(out, vec![0.0; n], "an embedding of no cell");
}

#[test]
fn make_env_knows_both_domains_and_names_the_valid_ones() {
    let env: Box<dyn Env> = make_env("key-door-treasure", None, None).unwrap();
    assert_eq!(
        (env.name(), env.warmup(), env.time_limit()),
        ("key-door-treasure", 3, 35)
    );
    let env = make_env("toy-montezuma", None, Some(0)).unwrap();
    assert_eq!((env.name(), env.warmup()), ("toy-montezuma", 0));
    let err = make_env("pitfall", None, None).err().unwrap();
    assert!(matches!(err, EnvError::UnknownEnv(_)));
    assert_eq!(
        err.to_string(),
        "unknown env `pitfall`; valid names are: key-door-treasure, toy-montezuma, point-maze, montezuma, gymnasium"
    );
    fn is_send<T: Send>(_: &T) {}
    is_send(&env);
}

#[test]
fn make_env_reads_map_files_and_names_the_file_of_an_error() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let good = dir.join("small_kdt.txt");
    std::fs::write(&good, "; a corridor\n#S..T#\n").unwrap();
    let mut env = make_env("key-door-treasure", Some(&good), Some(0)).unwrap();
    env.reset(0);
    assert_eq!(run(env.as_mut(), &[3, 3, 3]), (5.0, true));

    let bad = dir.join("bad_room.txt");
    std::fs::write(&bad, "5 1 11\n").unwrap();
    let err = make_env("toy-montezuma", Some(&bad), None).err().unwrap();
    assert!(
        err.to_string()
            .starts_with(&format!("{}:1:1: room header", bad.display())),
        "{err}"
    );
    let missing = dir.join("no_such_map.txt");
    let err = make_env("toy-montezuma", Some(&missing), None)
        .err()
        .unwrap();
    assert!(err.to_string().starts_with("cannot read map file"), "{err}");
}

/// The definitions live beside the repository (`../shared/envs`), not in it: a clone
/// without them cannot run this, so it is ignored and `deploy/test.sh` runs it where they are
/// (and says so where they are not).
#[test]
#[ignore = "needs ../shared/envs beside the repository; deploy/test.sh runs it where it is"]
fn the_embedded_maps_equal_the_shared_definitions() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/envs");
    assert!(shared.is_dir(), "{} is missing", shared.display());
    for (file, embedded) in [
        ("key_door_treasure.txt", key_door_treasure::MAP),
        ("toy_montezuma_map.txt", toy_montezuma::MAP),
        ("point_maze_a.txt", envs::point_maze::MAZE_A),
        ("point_maze_b.txt", envs::point_maze::MAZE_B),
    ] {
        let text = std::fs::read_to_string(shared.join(file)).unwrap();
        assert_eq!(
            text, embedded,
            "envs/maps/{file} differs from the shared definition ../shared/envs/{file}"
        );
    }
}

#[test]
fn objects_are_where_the_map_puts_them() {
    let env = kdt(0);
    let objects: Vec<(Cell, u16, u16)> = env
        .level()
        .objects()
        .iter()
        .map(|&(c, Pos { x, y, .. })| (c, x, y))
        .collect();
    assert_eq!(
        objects,
        [
            (Cell::Key, 6, 2),
            (Cell::Treasure, 14, 2),
            (Cell::Door, 8, 5),
            (Cell::Apple, 1, 7),
            (Cell::Apple, 6, 9),
            (Cell::Apple, 7, 11),
        ]
    );
}

#[test]
fn toy_montezuma_random_play_never_stands_on_a_trap() {
    use rand::{RngExt, SeedableRng};
    let mut env = toy_mr(5);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut trap_ends = 0;
    for episode in 0..300 {
        env.reset(episode);
        loop {
            let t = env.step(Action::Discrete(rng.random_range(0..5))).unwrap();
            let pos = env
                .position_of(&t.embedding)
                .expect("a position of the level");
            assert_ne!(env.level().cell(pos), Cell::Trap, "{:?}", t.embedding);
            if t.done {
                // Neither the time limit nor the treasure room: a trap ended it.
                trap_ends += usize::from(env.elapsed() < env.time_limit() && t.reward == 0.0);
                break;
            }
        }
    }
    assert!(trap_ends > 0, "random play never met a trap");
}
