//! The point mazes on real MuJoCo 3.17.0 (feature `mujoco`) follow the spec's reference
//! kinematics and earn the same events at the same steps.
#![cfg(feature = "mujoco")]

use envs::point_maze::kinematics::Kinematics;
use envs::point_maze::mujoco::{Physics, model_xml};
use envs::point_maze::{MAZE_A, MAZE_B, Maze, PointMaze, load, routes};
use envs::replay::parse_actions;
use envs::{Env, EnvError, MapSource, make_env};
use protocol::Action;
use std::sync::Arc;

fn maze(text: &'static str) -> Arc<Maze> {
    load(Some(MapSource {
        file: "maze.txt",
        text,
    }))
    .unwrap()
}

/// How far MuJoCo's centre may end from the reference's after a door that stopped the disc
/// opened: the soft contact lets the disc sink about 0.0013 into it first, and the offset
/// stays (POINT_MAZES.md allows contact softness; the events must not change).
const DOOR_CONTACT: f64 = 0.005;

/// The MuJoCo env and the reference env of `text`, both started at (x, y).
fn pair(text: &'static str, start: [f64; 2]) -> (PointMaze<Physics>, PointMaze<Kinematics>) {
    let m = maze(text);
    let mut sim = PointMaze::new(Arc::clone(&m), Physics::new(&m).unwrap());
    let mut reference = PointMaze::new(Arc::clone(&m), Kinematics::new(m));
    for env in [&mut sim as &mut dyn Env, &mut reference] {
        env.fix_start(start).unwrap();
        env.reset(0);
    }
    (sim, reference)
}

/// What following a list of actions gave: the paying steps (1-based) and rewards of the
/// MuJoCo env, those of the reference, and the largest distance between the two centres.
struct Followed {
    sim: Vec<(usize, f32)>,
    reference: Vec<(usize, f32)>,
    apart: f64,
}

impl Followed {
    /// The same rewards at the same steps. The routes keep the centre 0.125 off every cell
    /// boundary, where MuJoCo's 3.99999… against the reference's 4.0 could put it in another
    /// cell a step early (POINT_MAZES.md).
    fn assert_same_events(&self) {
        assert_eq!(
            self.sim, self.reference,
            "MuJoCo's events vs the reference's"
        );
    }
}

/// Steps both envs through `actions` (each until its episode ends); the centres are compared
/// while both run.
fn follow(
    sim: &mut PointMaze<Physics>,
    reference: &mut PointMaze<Kinematics>,
    actions: &[Action],
) -> Followed {
    let mut followed = Followed {
        sim: Vec::new(),
        reference: Vec::new(),
        apart: 0.0,
    };
    for (t, &a) in actions.iter().enumerate() {
        let both_on = !sim.is_done() && !reference.is_done();
        for (env, paid) in [
            (sim as &mut dyn Env, &mut followed.sim),
            (reference as &mut dyn Env, &mut followed.reference),
        ] {
            if !env.is_done() {
                let step = env.step(a).unwrap();
                if step.reward != 0.0 {
                    paid.push((t + 1, step.reward));
                }
            }
        }
        if both_on {
            let [sx, sy] = sim.centre();
            let [rx, ry] = reference.centre();
            followed.apart = followed.apart.max((sx - rx).hypot(sy - ry));
        }
    }
    followed
}

/// MuJoCo walks `route` from `start` on the maze `text` with the reference's events, ends
/// the episode, and stays within [`DOOR_CONTACT`] of the reference's centre.
fn assert_follows_best_route(
    text: &'static str,
    start: [f64; 2],
    route: &str,
    events: &[(usize, f32)],
) {
    let (mut sim, mut reference) = pair(text, start);
    let followed = follow(&mut sim, &mut reference, &parse_actions(route).unwrap());
    assert_eq!(followed.reference, events);
    followed.assert_same_events();
    assert!(sim.is_done());
    assert!(
        followed.apart < DOOR_CONTACT,
        "centres {} apart",
        followed.apart
    );
}

#[test]
fn mujoco_follows_the_reference_on_maze_a_best_route_and_earns_9() {
    assert_follows_best_route(
        MAZE_A,
        [7.0, 9.0],
        routes::MAZE_A_BEST,
        &[(14, 1.0), (244, 2.0), (254, 6.0)],
    );
}

#[test]
fn mujoco_follows_the_reference_on_maze_b_best_route_and_earns_12() {
    assert_follows_best_route(
        MAZE_B,
        [9.0, 9.0],
        routes::MAZE_B_BEST,
        &[(22, 1.0), (109, 1.0), (308, 2.0), (324, 2.0), (342, 6.0)],
    );
}

#[test]
fn a_closed_door_stops_the_simulated_disc_at_its_face() {
    // Maze A's lure spends the key; the lower door (2,6) then holds the disc at x = 6 + 0.4.
    let (mut sim, mut reference) = pair(MAZE_A, [7.0, 9.0]);
    let mut actions = parse_actions(routes::MAZE_A_LURE).unwrap();
    actions.extend([Action::Continuous([0.0, 1.0]); 3]);
    actions.extend(&parse_actions(routes::MAZE_A_BEST).unwrap()[17..241]);
    actions.extend([Action::Continuous([-1.0, 0.0]); 30]);
    let followed = follow(&mut sim, &mut reference, &actions);
    assert_eq!(followed.reference, [(14, 1.0), (20, 2.0)]);
    followed.assert_same_events();
    let [x, y] = sim.centre();
    assert!(
        (x - 6.4).abs() < 0.02,
        "x {x}: the disc passed or stopped short of the door"
    );
    assert!((y - 13.125).abs() < 0.05, "y {y}");
    assert!(!sim.is_done());
}

#[test]
fn the_disc_slides_along_a_wall_it_is_pushed_into() {
    // Down-left from S: the wall below row 4 stops y, x goes on as in the reference.
    let (mut sim, mut reference) = pair(MAZE_A, [7.0, 9.0]);
    let followed = follow(
        &mut sim,
        &mut reference,
        &[Action::Continuous([-0.5, 1.0]); 8],
    );
    let [x, y] = sim.centre();
    assert_eq!(reference.centre(), [6.0, 9.6]);
    // Contact softness: MuJoCo's disc rests a little in the wall and drags a little.
    assert!((x - 6.0).abs() < 0.02, "x {x}");
    assert!((y - 9.6).abs() < 0.02, "y {y}: the wall below is at y = 10");
    assert!(followed.apart < 0.02, "centres {} apart", followed.apart);
}

#[test]
fn the_same_seed_and_actions_give_the_same_trajectory() {
    let trajectory = |seed: u64| {
        let mut env = make_env("point-maze", None, None).unwrap();
        let start = env.reset(seed);
        let mut centres = vec![start.values().to_vec()];
        let mut details = Vec::new();
        for a in parse_actions(routes::MAZE_A_BEST).unwrap() {
            let step = env.step(a).unwrap();
            centres.push(step.embedding.values().to_vec());
            details.push(env.details());
            if step.done {
                break;
            }
        }
        (centres, details)
    };
    let first = trajectory(3);
    assert_eq!(first, trajectory(3));
    assert_ne!(
        first.1,
        trajectory(4).1,
        "the start noise depends on the seed"
    );
}

#[test]
fn make_env_builds_the_mujoco_maze_and_names_a_bad_map() {
    let env = make_env("point-maze", None, None).unwrap();
    assert_eq!(env.name(), "point-maze");
    assert_eq!(env.time_limit(), 1000);
    let dir = std::env::temp_dir().join(format!("point-maze-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.txt");
    std::fs::write(
        &path,
        "; params: cell=2 speed=0.25 radius=0.4 touch=0.1 limit=1000 sigma=0.2\n###\n#S?\n###\n",
    )
    .unwrap();
    let err = make_env("point-maze", Some(&path), None).err().unwrap();
    assert!(matches!(err, EnvError::Map(_)));
    assert_eq!(
        err.to_string(),
        format!(
            "{}:3:3: unknown character '?'; use one of `#` `.` `k` `g` `D` `G` `T` `S`",
            path.display()
        )
    );
    std::fs::remove_dir_all(dir).unwrap();
    let err = make_env("point-maze", None, Some(3)).err().unwrap();
    assert_eq!(
        err.to_string(),
        "env `point-maze` takes no warm-up actions (its start is the seed's noise around `S`); leave the warm-up unset or 0"
    );
    assert!(make_env("point-maze", None, Some(0)).is_ok());
}

#[test]
fn the_model_has_every_wall_and_door_of_the_map() {
    let m = maze(MAZE_B);
    let xml = model_xml(&m);
    let walls = (0..m.height)
        .flat_map(|r| (0..m.width).map(move |c| (c, r)))
        .filter(|&(c, r)| m.cell(c, r) == envs::point_maze::MazeCell::Wall)
        .count();
    assert_eq!(xml.matches("<geom name=\"wall-").count(), walls);
    assert_eq!(xml.matches("mocap=\"true\"").count(), m.doors.len());
    assert_eq!(m.doors.len(), 3);
}
