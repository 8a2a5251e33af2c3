//! The environments of the paper behind one interface, [`Env`].
//!
//! The paper evaluates DTSIL on four domains (§4.2–§4.5, Table 3): Key-Door-Treasure, Toy
//! Montezuma's Revenge, Atari Montezuma's Revenge and MuJoCo point-mass mazes. Every domain
//! gives the same things to its callers: a seeded reset that includes the domain's random
//! warm-up (the "Stochasticity" row of Table 3), steps that report the state embedding e_t
//! (§3.1), the float features the policy sees for an embedding, an optional observation
//! tensor (Atari frames), a time limit, and pictures ([`render`]); [`replay`] runs a list of
//! actions from a seeded reset.

pub mod grid;
pub mod key_door_treasure;
mod map;
pub mod point_maze;
pub mod render;
pub mod replay;
pub mod search;
pub mod toy_montezuma;

pub use map::{MapError, MapProblem, MapSource};

use crate::render::Canvas;
use protocol::{Action, Embedding};
use std::fmt;
use std::path::{Path, PathBuf};

/// The names [`make_env`] accepts.
pub const ENV_NAMES: [&str; 3] = [
    key_door_treasure::NAME,
    toy_montezuma::NAME,
    point_maze::NAME,
];

/// The actions an env accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActionSpace {
    /// `Action::Discrete(i)` for `i` in `0..n`.
    Discrete { n: u32 },
    /// `Action::Continuous([dx, dy])` with finite components, which the env clips to
    /// `low..=high` (MuJoCo mazes).
    Continuous { low: f32, high: f32 },
}

impl ActionSpace {
    pub fn contains(&self, action: &Action) -> bool {
        match (*self, *action) {
            (ActionSpace::Discrete { n }, Action::Discrete(a)) => a < n,
            (ActionSpace::Continuous { .. }, Action::Continuous(a)) => {
                a.iter().all(|v| v.is_finite())
            }
            _ => false,
        }
    }
}

impl fmt::Display for ActionSpace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ActionSpace::Discrete { n } => write!(f, "discrete actions 0..={}", n - 1),
            ActionSpace::Continuous { low, high } => {
                write!(
                    f,
                    "continuous actions dx:dy, each a finite number (clipped to {low}..={high})"
                )
            }
        }
    }
}

/// What one step did: the embedding e_{t+1} after the action, its reward, whether the episode
/// is over (terminal state or time limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub embedding: Embedding,
    pub reward: f32,
    pub done: bool,
}

/// Why a step was refused; the env is unchanged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// The episode ended after `steps` steps.
    EpisodeOver { steps: usize },
    /// The action is not in the env's action space.
    InvalidAction { action: Action, space: ActionSpace },
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::EpisodeOver { steps } => write!(
                f,
                "the episode already ended after {steps} steps; reset the env or drop the extra actions"
            ),
            StepError::InvalidAction { action, space } => {
                write!(f, "action ")?;
                match action {
                    Action::Discrete(a) => write!(f, "{a}")?,
                    Action::Continuous([dx, dy]) => write!(f, "{dx}:{dy}")?,
                }
                write!(f, " is not valid here; use {space}")
            }
        }
    }
}

impl std::error::Error for StepError {}

/// Why an env could not be made.
#[derive(Debug)]
pub enum EnvError {
    UnknownEnv(String),
    ReadMap {
        path: PathBuf,
        error: std::io::Error,
    },
    Map(MapError),
    /// The env needs a simulator this build left out; `setup` says how to provide it.
    NotBuilt {
        env: &'static str,
        feature: &'static str,
        setup: &'static str,
    },
    /// The env takes no random warm-up actions (its start is randomised otherwise).
    NoWarmup {
        env: &'static str,
        why: &'static str,
    },
    /// The simulator refused the env's model.
    Simulator(String),
}

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EnvError::UnknownEnv(name) => write!(
                f,
                "unknown env `{name}`; valid names are: {}",
                ENV_NAMES.join(", ")
            ),
            EnvError::ReadMap { path, error } => write!(
                f,
                "cannot read map file {}: {error}; set env.map to an existing map file (in the config, --set env.map=FILE, or --map)",
                path.display()
            ),
            EnvError::Map(e) => e.fmt(f),
            EnvError::NotBuilt {
                env,
                feature,
                setup,
            } => write!(
                f,
                "env `{env}` is not in this build; build with `--features {feature}` and {setup}"
            ),
            EnvError::NoWarmup { env, why } => write!(
                f,
                "env `{env}` takes no warm-up actions ({why}); leave the warm-up unset or 0"
            ),
            EnvError::Simulator(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for EnvError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            EnvError::ReadMap { error, .. } => Some(error),
            EnvError::Map(e) => Some(e),
            EnvError::UnknownEnv(_)
            | EnvError::NotBuilt { .. }
            | EnvError::NoWarmup { .. }
            | EnvError::Simulator(_) => None,
        }
    }
}

impl From<MapError> for EnvError {
    fn from(e: MapError) -> Self {
        EnvError::Map(e)
    }
}

/// One environment of the paper. Object safe, so an actor can hold `Vec<Box<dyn Env>>`.
///
/// A new env stands at its map's start with no warm-up taken; call [`Env::reset`] to begin
/// an episode.
pub trait Env: Send {
    /// The name [`make_env`] knows the env by.
    fn name(&self) -> &'static str;

    fn action_space(&self) -> ActionSpace;

    /// How many integers every embedding of this env holds.
    fn embedding_dim(&self) -> usize;

    /// How many floats [`Env::features`] writes.
    fn feature_dim(&self) -> usize;

    /// The policy's float input for an embedding (the "embed the input state e_t" layer of
    /// Appendix E takes these): each component scaled to about 0..1. `out.len()` must be
    /// [`Env::feature_dim`].
    fn features(&self, embedding: &Embedding, out: &mut [f32]);

    /// Shape (height, width, channels) of the observation o_t the policy's convolutional
    /// torso needs (Atari: 84×84×4), or `None` when the embedding is all the policy sees.
    fn observation_shape(&self) -> Option<[usize; 3]> {
        None
    }

    /// Writes o_t; only meaningful when [`Env::observation_shape`] is `Some`, and then
    /// `out.len()` must be the product of the shape.
    fn write_observation(&self, out: &mut [f32]) {
        debug_assert!(out.is_empty(), "this env has no observation tensor");
    }

    /// The most steps an episode has after the warm-up (Table 3, "Time limit").
    fn time_limit(&self) -> usize;

    /// The size of the random warm-up before step 0 (Table 3, "Stochasticity"): the number
    /// of uniformly random actions on the grid domains.
    fn warmup(&self) -> usize;

    /// Starts an episode: back to the map's start, then the warm-up drawn from an RNG
    /// derived from `seed` alone. The warm-up earns nothing and does not count towards the
    /// time limit. Returns e_0.
    fn reset(&mut self, seed: u64) -> Embedding;

    /// Takes one action. Refused (and nothing changes) after the episode ended or for an
    /// action outside [`Env::action_space`].
    fn step(&mut self, action: Action) -> Result<Transition, StepError>;

    /// The current embedding e_t (exact integers).
    fn embedding(&self) -> Embedding;

    /// Steps taken since the last reset, warm-up excluded.
    fn elapsed(&self) -> usize;

    fn is_done(&self) -> bool;

    /// The room an embedding lies in, for domains made of rooms (Toy Montezuma's 24); `None`
    /// for single-room domains and for embeddings that name no place.
    fn room(&self, _embedding: &Embedding) -> Option<u32> {
        None
    }

    /// What a replay reports beside e_t after each step: the continuous position of the
    /// point mazes, say. Empty for the grid domains.
    fn details(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }

    /// Makes every reset start exactly at `position` instead of the map's start and the
    /// domain's noise (replays of a continuous domain); refused by envs whose start is a cell.
    fn fix_start(&mut self, position: [f64; 2]) -> Result<(), String> {
        let [x, y] = position;
        Err(format!(
            "env `{}` starts where its map says; a start position ({x},{y}) applies to point-maze only",
            self.name()
        ))
    }

    /// The env as a grid of cells for pictures: every domain's embedding places the agent
    /// on a grid (Table 3, "State Representation").
    fn canvas(&self) -> &dyn Canvas;

    /// The current state as text, one character per cell.
    fn render_text(&self) -> String {
        render::state_text(self.canvas(), &self.embedding())
    }

    /// The current state as an RGB picture.
    fn render_image(&self) -> image::RgbImage {
        render::state_image(self.canvas(), &self.embedding())
    }
}

/// Makes the env called `name`, from the map file `map` (or the built-in map of the paper)
/// and with `warmup` random actions before each episode (or the domain's default).
pub fn make_env(
    name: &str,
    map: Option<&Path>,
    warmup: Option<usize>,
) -> Result<Box<dyn Env>, EnvError> {
    if !ENV_NAMES.contains(&name) {
        return Err(EnvError::UnknownEnv(name.to_owned()));
    }
    let loaded = match map {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|error| EnvError::ReadMap {
                path: path.to_owned(),
                error,
            })?;
            Some((path.display().to_string(), text))
        }
        None => None,
    };
    let source = loaded.as_ref().map(|(file, text)| MapSource { file, text });
    match name {
        key_door_treasure::NAME => Ok(Box::new(key_door_treasure::new(source, warmup)?)),
        toy_montezuma::NAME => Ok(Box::new(toy_montezuma::new(source, warmup)?)),
        point_maze::NAME if warmup.is_some_and(|n| n > 0) => Err(EnvError::NoWarmup {
            env: point_maze::NAME,
            why: "its start is the seed's noise around `S`",
        }),
        point_maze::NAME => point_maze_env(source),
        _ => Err(EnvError::UnknownEnv(name.to_owned())),
    }
}

/// The point maze on MuJoCo.
#[cfg(feature = "mujoco")]
fn point_maze_env(source: Option<MapSource>) -> Result<Box<dyn Env>, EnvError> {
    let maze = point_maze::load(source)?;
    let physics = point_maze::mujoco::Physics::new(&maze).map_err(EnvError::Simulator)?;
    Ok(Box::new(point_maze::PointMaze::new(maze, physics)))
}

#[cfg(not(feature = "mujoco"))]
fn point_maze_env(source: Option<MapSource>) -> Result<Box<dyn Env>, EnvError> {
    point_maze::load(source)?;
    Err(EnvError::NotBuilt {
        env: point_maze::NAME,
        feature: "mujoco",
        setup: "MUJOCO_DYNAMIC_LINK_DIR set to what deploy/fetch-mujoco.sh prints",
    })
}
