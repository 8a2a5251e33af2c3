//! The rules on the spec's reference kinematics: events, lures, start noise, observation,
//! map errors. The MuJoCo model is held against the same routes in `tests/point_maze.rs`.

use super::kinematics::Kinematics;
use super::*;
use crate::replay::parse_actions;

fn maze(text: &'static str) -> Arc<Maze> {
    load(Some(MapSource {
        file: "maze.txt",
        text,
    }))
    .unwrap()
}

fn reference(text: &'static str) -> PointMaze<Kinematics> {
    let maze = maze(text);
    let mut env = PointMaze::new(Arc::clone(&maze), Kinematics::new(maze));
    let [x, y] = start_centre(env.maze());
    env.fix_start_at([x, y]).unwrap();
    env.reset(0);
    env
}

/// (step number from 1, reward) of every paying step, the total, and whether it ended.
fn run(env: &mut dyn Env, route: &str) -> (Vec<(usize, i32)>, i32, bool) {
    let mut paid = Vec::new();
    let mut total = 0;
    let mut done = false;
    for (t, action) in parse_actions(route).unwrap().into_iter().enumerate() {
        let step = env.step(action).unwrap();
        if step.reward != 0.0 {
            paid.push((t + 1, step.reward as i32));
        }
        total += step.reward as i32;
        done = step.done;
    }
    (paid, total, done)
}

#[test]
fn maze_a_best_route_takes_key_lower_door_and_treasure_for_9() {
    let mut env = reference(MAZE_A);
    let (paid, total, done) = run(&mut env, routes::MAZE_A_BEST);
    assert_eq!(paid, [(14, 1), (244, 2), (254, 6)]);
    assert_eq!((total, done), (9, true));
    assert_eq!(env.maze().max_return(), 9);
}

#[test]
fn maze_b_best_route_takes_both_keys_both_lower_doors_and_treasure_for_12() {
    let mut env = reference(MAZE_B);
    let (paid, total, done) = run(&mut env, routes::MAZE_B_BEST);
    assert_eq!(paid, [(22, 1), (109, 1), (308, 2), (324, 2), (342, 6)]);
    assert_eq!((total, done), (12, true));
    assert_eq!(env.maze().max_return(), 12);
}

#[test]
fn maze_a_lure_uses_the_key_and_the_lower_door_then_stops_the_agent() {
    let mut env = reference(MAZE_A);
    let (paid, total, _) = run(&mut env, routes::MAZE_A_LURE);
    assert_eq!((paid, total), (vec![(14, 1), (20, 2)], 3));
    // The rest of the best route after the lure: the lower door (2,6) stays shut and the
    // disc rests against it, 0.4 from its face at x = 6.
    env.reset(0);
    let lure = parse_actions(routes::MAZE_A_LURE).unwrap();
    let best = parse_actions(routes::MAZE_A_BEST).unwrap();
    let mut total = 0.0;
    for &a in lure
        .iter()
        .chain(&[Action::Continuous([0.0, 1.0]); 3])
        .chain(&best[17..])
    {
        total += env.step(a).unwrap().reward;
    }
    for _ in 0..20 {
        total += env.step(Action::Continuous([-1.0, 0.0])).unwrap().reward;
    }
    assert_eq!(total, 3.0);
    assert!((env.centre()[0] - 6.4).abs() < 1e-9, "{:?}", env.centre());
    assert!(!env.is_done());
}

#[test]
fn maze_b_lure_caps_the_total_at_6() {
    let mut env = reference(MAZE_B);
    let (paid, total, _) = run(&mut env, routes::MAZE_B_LURE);
    assert_eq!((paid, total), (vec![(22, 1), (92, 2)], 3));
    // Back to column 7, then the best route from the green key on: green door yes, the lower
    // blue door no.
    let best = parse_actions(routes::MAZE_B_BEST).unwrap();
    let mut total = total as f32;
    for &a in [Action::Continuous([1.0, 0.0]); 3]
        .iter()
        .chain(&[Action::Continuous([0.0, -1.0]); 8])
        .chain(&best[97..])
    {
        if env.is_done() {
            break;
        }
        total += env.step(a).unwrap().reward;
    }
    assert_eq!(total, 6.0);
    assert!(!env.is_done());
}

#[test]
fn actions_are_clipped_and_non_finite_ones_refused() {
    let mut env = reference(MAZE_A);
    env.step(Action::Continuous([5.0, 0.0])).unwrap();
    assert_eq!(env.centre(), [7.25, 9.0]);
    for bad in [
        Action::Continuous([f32::NAN, 0.0]),
        Action::Continuous([0.0, f32::INFINITY]),
        Action::Discrete(1),
    ] {
        let err = env.step(bad).unwrap_err();
        assert!(matches!(err, StepError::InvalidAction { .. }), "{err}");
    }
    assert_eq!(env.elapsed(), 1);
    assert_eq!(env.centre(), [7.25, 9.0]);
}

#[test]
fn an_episode_ends_at_the_time_limit() {
    let mut env = reference(MAZE_A);
    for t in 1..=1000 {
        let step = env.step(Action::Continuous([0.0, 0.0])).unwrap();
        assert_eq!(step.done, t == 1000);
    }
    assert_eq!(
        env.step(Action::Continuous([0.0, 0.0])),
        Err(StepError::EpisodeOver { steps: 1000 })
    );
}

#[test]
fn start_noise_is_seeded_clipped_and_about_sigma() {
    let maze = maze(MAZE_A);
    let mut env = PointMaze::new(Arc::clone(&maze), Kinematics::new(maze));
    let [cx, cy] = start_centre(env.maze());
    let mut offsets = Vec::new();
    for seed in 0..4000 {
        env.reset(seed);
        let [x, y] = env.centre();
        offsets.extend([x - cx, y - cy]);
    }
    env.reset(7);
    let again = env.centre();
    env.reset(7);
    assert_eq!(env.centre(), again);
    assert!(offsets.iter().all(|d| d.abs() <= START_NOISE_CLIP + 1e-12));
    let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
    let sd = (offsets.iter().map(|d| d * d).sum::<f64>() / offsets.len() as f64).sqrt();
    assert!(mean.abs() < 0.01, "mean {mean}");
    // N(0, 0.2²) clipped at ±0.45 (2.25σ) keeps about 98.8% of the spread.
    assert!((sd - 0.197).abs() < 0.006, "sd {sd}");
}

#[test]
fn the_observation_sees_key_and_walls_from_the_start() {
    let env = reference(MAZE_A);
    let o = env.observation();
    assert_eq!((o[0], o[1]), (7.0 / 22.0, 9.0 / 22.0));
    let ray = |j: usize| &o[2 + j * RAY_CHANNELS..2 + (j + 1) * RAY_CHANNELS];
    assert_eq!(ray(0), [0.0; 6], "nothing within 6 units east");
    let wall = (1.0 - 1.0 / 6.0) as f32;
    assert_eq!(ray(2), [wall, 0.0, 0.0, 0.0, 0.0, 0.0], "the wall below");
    assert_eq!(ray(6), [wall, 0.0, 0.0, 0.0, 0.0, 0.0], "the wall above");
    assert_eq!(
        ray(4),
        [0.0, 0.0, 0.0, 0.5, 0.0, 0.0],
        "the blue key 3 units west"
    );
}

#[test]
fn embeddings_and_features_place_the_agent_on_the_unit_grid() {
    let mut env = reference(MAZE_A);
    assert_eq!(env.embedding().values(), [7, 9, 0]);
    for _ in 0..13 {
        env.step(Action::Continuous([-1.0, 0.0])).unwrap();
    }
    assert_eq!(env.embedding().values(), [3, 9, 1]);
    let mut f = vec![0.0; env.feature_dim()];
    env.features(&env.embedding(), &mut f);
    assert_eq!(f.len(), 3 + 22 + 22);
    assert_eq!(&f[..3], [3.0 / 21.0, 9.0 / 21.0, 1.0 / 9.0]);
    assert_eq!(f[3 + 3], 1.0);
    assert_eq!(f[3 + 22 + 9], 1.0);
    assert_eq!(f.iter().sum::<f32>(), 2.0 + f[0] + f[1] + f[2]);
}

#[test]
fn a_start_in_a_wall_is_refused() {
    let mut env = reference(MAZE_A);
    let err = env.fix_start_at([1.0, 1.0]).unwrap_err();
    assert!(err.contains("not free floor"), "{err}");
    assert!(
        env.fix_start_at([2.3, 3.0]).is_err(),
        "touching the border wall"
    );
    assert!(env.fix_start_at([3.0, 3.0]).is_ok());
}

#[test]
fn malformed_maps_name_file_line_and_column() {
    let error = |text: &str| {
        parse(&MapSource {
            file: "m.txt",
            text,
        })
        .unwrap_err()
        .to_string()
    };
    let params = "; params: cell=2 speed=0.25 radius=0.4 touch=0.1 limit=1000 sigma=0.2\n";
    assert_eq!(
        error(&format!("{params}####\n#S.#\n#.x#\n####\n")),
        "m.txt:4:3: unknown character 'x'; use one of `#` `.` `k` `g` `D` `G` `T` `S`"
    );
    assert_eq!(
        error(&format!("{params}####\n#S..\n####\n")),
        "m.txt:3:4: the maze's border must be wall; put `#` all around the maze"
    );
    assert_eq!(
        error(&format!("{params}####\n#S.#\n#..\n####\n")),
        "m.txt:4:4: row has 3 cells but the map is 4 wide; make every row 4 characters"
    );
    assert!(
        error("####\n#S.#\n####\n")
            .starts_with("m.txt: the maze's parameters: no `; params:` line")
    );
    assert!(
        error("; params: cell=2 speed=0.25 radius=0.4 touch=0.1 limit=1000\n####\n#S.#\n####\n")
            .starts_with("m.txt:1:1: the maze's parameters: `sigma` is missing")
    );
    assert!(error(&format!("{params}####\n#..#\n####\n")).contains("no start"));
}
