//! The environments of the paper behind one interface, [`Env`].
//!
//! The paper evaluates DTSIL on four domains (§4.2–§4.5, Table 3): Key-Door-Treasure, Toy
//! Montezuma's Revenge, Atari Montezuma's Revenge and MuJoCo point-mass mazes. Every domain
//! gives the same things to its callers: a seeded reset that includes the domain's random
//! warm-up (the "Stochasticity" row of Table 3), steps that report the state embedding e_t
//! (§3.1), the float features the policy sees for an embedding, an optional observation
//! tensor (Atari frames), a time limit, and pictures ([`render`]); [`replay`] runs a list of
//! actions from a seeded reset. Beside them, [`gymnasium`]: any Gymnasium env with the
//! user's embedding, stepped in an embedded Python.

pub mod grid;
pub mod gymnasium;
pub mod key_door_treasure;
mod map;
pub mod montezuma;
pub mod point_maze;
pub mod render;
pub mod replay;
pub mod search;
pub mod toy_montezuma;

pub use map::{MapError, MapProblem, MapSource};

use crate::render::Canvas;
use protocol::gymnasium::GymnasiumSpec;
use protocol::{Action, Embedding};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The names [`make_env`] accepts.
pub const ENV_NAMES: [&str; 5] = [
    key_door_treasure::NAME,
    toy_montezuma::NAME,
    point_maze::NAME,
    montezuma::NAME,
    gymnasium::NAME,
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

/// Why a step was refused; the env is unchanged, but for [`StepError::Failed`].
#[derive(Debug, Clone, PartialEq)]
pub enum StepError {
    /// The episode ended after `steps` steps.
    EpisodeOver { steps: usize },
    /// The action is not in the env's action space.
    InvalidAction { action: Action, space: ActionSpace },
    /// The env itself failed (a Python env raised): what happened, on one line. The
    /// episode is over.
    Failed(String),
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
            StepError::Failed(why) => f.write_str(why),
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
    /// The Atari ROM is missing or not the pinned one.
    Rom(montezuma::rom::RomError),
    /// A map file was named for a domain that has none.
    NoMap {
        env: &'static str,
    },
    /// A ROM was named for a domain that runs none.
    NoRom {
        env: String,
    },
    /// A Gymnasium env could not be made, or its `[env.gymnasium]` is missing or wrong.
    Python(String),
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
            EnvError::Rom(e) => e.fmt(f),
            EnvError::NoMap { env } => write!(
                f,
                "env `{env}` has no map file; leave env.map (--map) unset and name the ROM with env.rom (--rom)"
            ),
            EnvError::NoRom { env } => write!(
                f,
                "env `{env}` runs no ROM; leave env.rom (--rom) unset (it is for montezuma)"
            ),
            EnvError::Python(why) => f.write_str(why),
        }
    }
}

impl std::error::Error for EnvError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            EnvError::ReadMap { error, .. } => Some(error),
            EnvError::Map(e) => Some(e),
            EnvError::Rom(e) => Some(e),
            EnvError::UnknownEnv(_)
            | EnvError::NoMap { .. }
            | EnvError::NoRom { .. }
            | EnvError::NotBuilt { .. }
            | EnvError::NoWarmup { .. }
            | EnvError::Simulator(_)
            | EnvError::Python(_) => None,
        }
    }
}

impl From<MapError> for EnvError {
    fn from(e: MapError) -> Self {
        EnvError::Map(e)
    }
}

/// What a domain is without being stepped: its name, action space, sizes, the features of
/// its embeddings and its picture. A process that only reads embeddings (the learner, the
/// plots) needs this much and no simulator; [`make_domain`] gives it.
pub trait Domain: Send {
    /// The name [`make_env`] knows the env by.
    fn name(&self) -> &'static str;

    fn action_space(&self) -> ActionSpace;

    /// What each integer of this env's embeddings is, in order (Table 3, "State
    /// Representation"), for tables users read: `["x", "y", "return_so_far"]` on
    /// Key-Door-Treasure.
    fn embedding_fields(&self) -> &'static [&'static str];

    /// How many integers every embedding of this env holds.
    fn embedding_dim(&self) -> usize {
        self.embedding_fields().len()
    }

    /// How many floats [`Domain::features`] writes.
    fn feature_dim(&self) -> usize;

    /// The policy's float input for an embedding (the "embed the input state e_t" layer of
    /// Appendix E takes these): each component scaled to about 0..1. `out.len()` must be
    /// [`Domain::feature_dim`].
    fn features(&self, embedding: &Embedding, out: &mut [f32]);

    /// Shape (channels, height, width) of the observation o_t the policy's convolutional
    /// torso needs (Atari: 4 frames of 84 × 84), or `None` when the embedding is all the
    /// policy sees.
    fn observation_shape(&self) -> Option<[usize; 3]> {
        None
    }

    /// The most steps an episode has after the warm-up (Table 3, "Time limit").
    fn time_limit(&self) -> usize;

    /// The room an embedding lies in, for domains made of rooms (Toy Montezuma's 24); `None`
    /// for single-room domains and for embeddings that name no place.
    fn room(&self, _embedding: &Embedding) -> Option<u32> {
        None
    }

    /// The env as a grid of cells for pictures: every domain's embedding places the agent
    /// on a grid (Table 3, "State Representation").
    fn canvas(&self) -> &dyn Canvas;
}

/// One environment of the paper, to be stepped. Object safe, so an actor can hold
/// `Vec<Box<dyn Env>>`.
///
/// A new env stands at its map's start with no warm-up taken; call [`Env::reset`] to begin
/// an episode.
pub trait Env: Domain {
    /// Writes o_t as 8-bit grey frames, channel-major with the oldest frame first (the
    /// newest is the last `height × width` bytes); only meaningful when
    /// [`Domain::observation_shape`] is `Some`, and then `out.len()` must be the product of
    /// the shape.
    fn write_observation(&self, out: &mut [u8]) {
        debug_assert!(out.is_empty(), "this env has no observation tensor");
    }

    /// The size of the random warm-up before step 0 (Table 3, "Stochasticity"): the number
    /// of uniformly random actions on the grid domains.
    fn warmup(&self) -> usize;

    /// Starts an episode: back to the map's start, then the warm-up drawn from an RNG
    /// derived from `seed` alone. The warm-up earns nothing and does not count towards the
    /// time limit. Returns e_0.
    fn reset(&mut self, seed: u64) -> Embedding;

    /// [`Env::reset`] for an env that can fail (a Python env that raises): the actor and
    /// the replays start episodes through this.
    fn try_reset(&mut self, seed: u64) -> Result<Embedding, StepError> {
        Ok(self.reset(seed))
    }

    /// Takes one action. Refused (and nothing changes) after the episode ended or for an
    /// action outside [`Domain::action_space`].
    fn step(&mut self, action: Action) -> Result<Transition, StepError>;

    /// The current embedding e_t (exact integers).
    fn embedding(&self) -> Embedding;

    /// Steps taken since the last reset, warm-up excluded.
    fn elapsed(&self) -> usize;

    fn is_done(&self) -> bool;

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

    /// Makes every reset take exactly `noops` no-op frames instead of the seed's draw
    /// (replays of Atari); refused by the other domains.
    fn fix_noops(&mut self, noops: usize) -> Result<(), String> {
        Err(format!(
            "env `{}` has no no-op frames; --noops {noops} applies to montezuma only",
            self.name()
        ))
    }

    /// The current state as text, one character per cell.
    fn render_text(&self) -> String {
        render::state_text(self.canvas(), &self.embedding())
    }

    /// The current state as an RGB picture.
    fn render_image(&self) -> image::RgbImage {
        render::state_image(self.canvas(), &self.embedding())
    }
}

/// The policy's input for a demonstration chunk (§4.1's g_{u+1..u+m}), row by row in `out`:
/// [`Domain::features`] of each embedding, `feature_dim` floats, and zeros where the chunk
/// has none (past the demonstration's end); as many rows as `out` holds. The actor feeds
/// these when acting and the learner when it replays an SL window, so both see one input.
pub fn chunk_features<'e>(
    env: &dyn Domain,
    rows: impl IntoIterator<Item = Option<&'e Embedding>>,
    feature_dim: usize,
    out: &mut [f32],
) {
    out.fill(0.0);
    for (row, e) in out.chunks_exact_mut(feature_dim).zip(rows) {
        if let Some(e) = e {
            env.features(e, row);
        }
    }
}

/// What an env is made from beside its name: a map file (grid domains, point mazes), a ROM
/// (Atari), a Gymnasium declaration; `None` for the paper's map and the cached ROM.
#[derive(Debug, Clone, Copy, Default)]
pub struct EnvFiles<'a> {
    pub map: Option<&'a Path>,
    pub rom: Option<&'a Path>,
    pub gymnasium: Option<&'a GymnasiumSpec>,
}

impl<'a> EnvFiles<'a> {
    pub fn map(map: Option<&'a Path>) -> Self {
        Self {
            map,
            ..Self::default()
        }
    }
}

/// All three, as a config's `[env]` names them (`config.env.files().into()`).
impl<'a>
    From<(
        Option<&'a Path>,
        Option<&'a Path>,
        Option<&'a GymnasiumSpec>,
    )> for EnvFiles<'a>
{
    fn from(
        (map, rom, gymnasium): (
            Option<&'a Path>,
            Option<&'a Path>,
            Option<&'a GymnasiumSpec>,
        ),
    ) -> Self {
        Self {
            map,
            rom,
            gymnasium,
        }
    }
}

/// Makes the env called `name`, from the map file `map` (or the built-in map of the paper)
/// and with `warmup` random actions before each episode (or the domain's default; on
/// Atari, the most no-op frames).
pub fn make_env(
    name: &str,
    map: Option<&Path>,
    warmup: Option<usize>,
) -> Result<Box<dyn Env>, EnvError> {
    make_env_from(name, EnvFiles::map(map), warmup)
}

/// [`make_env`] with a ROM as well as a map.
pub fn make_env_from(
    name: &str,
    files: EnvFiles,
    warmup: Option<usize>,
) -> Result<Box<dyn Env>, EnvError> {
    check_warmup(name, warmup)?;
    no_rom(name, files.rom)?;
    if name == montezuma::NAME {
        no_map(name, files.map)?;
        return montezuma_env(files.rom, warmup);
    }
    if name == gymnasium::NAME {
        return gymnasium_env(gymnasium_spec(files)?, warmup);
    }
    let map = files.map;
    let loaded = read_map(name, map)?;
    let source = loaded.as_ref().map(|(file, text)| MapSource { file, text });
    match name {
        key_door_treasure::NAME => Ok(Box::new(key_door_treasure::new(source, warmup)?)),
        toy_montezuma::NAME => Ok(Box::new(toy_montezuma::new(source, warmup)?)),
        point_maze::NAME => point_maze_env(source),
        _ => Err(EnvError::UnknownEnv(name.to_owned())),
    }
}

/// What [`make_env`] would refuse of `name`, `map` and `warmup`, found without a simulator
/// (a build without the env's feature refuses the env itself, which this cannot see; a
/// Gymnasium env's Python is checked by `dtsil-actor check-env`).
pub fn check_env(name: &str, files: EnvFiles, warmup: Option<usize>) -> Result<(), EnvError> {
    check_warmup(name, warmup)?;
    no_rom(name, files.rom)?;
    if name == montezuma::NAME {
        no_map(name, files.map)?;
        return montezuma::rom::check(files.rom)
            .map(drop)
            .map_err(EnvError::Rom);
    }
    make_domain_from(name, files).map(drop)
}

/// The `[env.gymnasium]` a Gymnasium env needs, and that no other env takes.
fn gymnasium_spec<'a>(files: EnvFiles<'a>) -> Result<&'a GymnasiumSpec, EnvError> {
    if files.map.is_some() {
        return Err(EnvError::Python(
            "env `gymnasium` has no map file; leave env.map (--map) unset and declare the env in [env.gymnasium]".into(),
        ));
    }
    files.gymnasium.ok_or_else(|| {
        EnvError::Python(
            "env `gymnasium` needs an [env.gymnasium] section: the env's id or factory, its embedding function, fields, sizes, actions and time limit (docs/usage.md#your-own-env-gymnasium)".into(),
        )
    })
}

fn no_map(name: &str, map: Option<&Path>) -> Result<(), EnvError> {
    match map {
        Some(_) if name == montezuma::NAME => Err(EnvError::NoMap {
            env: montezuma::NAME,
        }),
        _ => Ok(()),
    }
}

/// Only Atari runs a ROM.
fn no_rom(name: &str, rom: Option<&Path>) -> Result<(), EnvError> {
    match rom {
        Some(_) if name != montezuma::NAME => Err(EnvError::NoRom {
            env: name.to_owned(),
        }),
        _ => Ok(()),
    }
}

fn check_warmup(name: &str, warmup: Option<usize>) -> Result<(), EnvError> {
    if name == point_maze::NAME && warmup.is_some_and(|n| n > 0) {
        return Err(EnvError::NoWarmup {
            env: point_maze::NAME,
            why: "its start is the seed's noise around `S`",
        });
    }
    Ok(())
}

/// The domain called `name` on the map file `map` (or the paper's map), with no simulator
/// behind it: what the learner and the plots need, in any build. (The point maze's is the
/// reference kinematics, which nothing can step through a [`Domain`].)
pub fn make_domain(name: &str, map: Option<&Path>) -> Result<Box<dyn Domain>, EnvError> {
    make_domain_from(name, EnvFiles::map(map))
}

/// [`make_domain`] from all an env is made from: a Gymnasium env's domain is its
/// declaration, without Python.
pub fn make_domain_from(name: &str, files: EnvFiles) -> Result<Box<dyn Domain>, EnvError> {
    if name == gymnasium::NAME {
        let spec = gymnasium_spec(files)?;
        return Ok(Box::new(
            gymnasium::GymDomain::new(spec).map_err(EnvError::Python)?,
        ));
    }
    let map = files.map;
    if name == montezuma::NAME {
        no_map(name, map)?;
        return Ok(Box::new(montezuma::Rules));
    }
    let loaded = read_map(name, map)?;
    let source = loaded.as_ref().map(|(file, text)| MapSource { file, text });
    match name {
        point_maze::NAME => {
            let maze = point_maze::load(source)?;
            let motion = point_maze::kinematics::Kinematics::new(Arc::clone(&maze));
            Ok(Box::new(point_maze::PointMaze::new(maze, motion)))
        }
        _ => Ok(make_env(name, map, None)? as Box<dyn Domain>),
    }
}

/// The text of the map file `map` of env `name` with its file name, or `None` for the
/// paper's map; an unknown env or an unreadable file is an error.
fn read_map(name: &str, map: Option<&Path>) -> Result<Option<(String, String)>, EnvError> {
    if !ENV_NAMES.contains(&name) {
        return Err(EnvError::UnknownEnv(name.to_owned()));
    }
    map.map(|path| {
        let text = std::fs::read_to_string(path).map_err(|error| EnvError::ReadMap {
            path: path.to_owned(),
            error,
        })?;
        Ok((path.display().to_string(), text))
    })
    .transpose()
}

/// A Gymnasium env in this process's Python.
#[cfg(feature = "gymnasium")]
fn gymnasium_env(spec: &GymnasiumSpec, warmup: Option<usize>) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(gymnasium::python::GymEnv::new(spec, warmup)?))
}

#[cfg(not(feature = "gymnasium"))]
fn gymnasium_env(spec: &GymnasiumSpec, _warmup: Option<usize>) -> Result<Box<dyn Env>, EnvError> {
    gymnasium::GymDomain::new(spec).map_err(EnvError::Python)?;
    Err(EnvError::NotBuilt {
        env: gymnasium::NAME,
        feature: "gymnasium",
        setup: "the Python packages deploy/fetch-gymnasium.sh installs (deploy/local.sh does both)",
    })
}

/// Montezuma's Revenge on ALE.
#[cfg(feature = "atari")]
fn montezuma_env(rom: Option<&Path>, noop_max: Option<usize>) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(montezuma::Montezuma::new(rom, noop_max)?))
}

#[cfg(not(feature = "atari"))]
fn montezuma_env(rom: Option<&Path>, _noop_max: Option<usize>) -> Result<Box<dyn Env>, EnvError> {
    montezuma::rom::check(rom).map_err(EnvError::Rom)?;
    Err(EnvError::NotBuilt {
        env: montezuma::NAME,
        feature: "atari",
        setup: "cmake installed (deploy/fetch-atari.sh installs it and the ROM)",
    })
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
