//! A Gymnasium env stepped in this process's embedded Python interpreter (pyo3).
//!
//! Hand-written because no crate drives a Gymnasium env from Rust: pyo3 is the binding to
//! the interpreter, and this module is the Gymnasium API on top of it (`reset(seed=…)`,
//! `step` → obs, reward, terminated, truncated, info) with the user's embedding function.
//!
//! The interpreter imports from the virtual environment the spec names (else
//! `DTSIL_GYMNASIUM_VENV`, else deploy/fetch-gymnasium.sh's in the cache) and from the
//! spec's `python_path`. A Python exception becomes one line: its type, its message and the
//! last frame of its traceback.

use super::GymDomain;
use crate::render::Canvas;
use crate::{ActionSpace, Domain, Env, EnvError, StepError, Transition};
use protocol::gymnasium::{GymnasiumSpec, Layout, split_function};
use protocol::{Action, Embedding};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

/// The versions deploy/fetch-gymnasium.sh pins, and so the cache folder it fills.
pub const CACHE_SUBDIR: &str = "gymnasium-1.4.0";

/// How many fresh episodes a warm-up may end before the env is refused: a warm-up that
/// ends nearly every episode is a setting to fix, not to retry for ever.
const WARMUP_TRIES: usize = 100;

/// The virtual environment when the spec names none: `DTSIL_GYMNASIUM_VENV`, else the
/// cache's (`DTSIL_CACHE`, else this checkout's `.cache/`), which may not exist.
pub fn default_venv() -> (PathBuf, bool) {
    if let Some(path) = std::env::var_os("DTSIL_GYMNASIUM_VENV") {
        return (PathBuf::from(path), true);
    }
    let cache = std::env::var_os("DTSIL_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.cache"));
    (cache.join(CACHE_SUBDIR), false)
}

/// A Gymnasium env and the user's embedding of its states.
pub struct GymEnv {
    domain: GymDomain,
    env: Py<PyAny>,
    embedding_fn: Py<PyAny>,
    warmup: usize,
    embedding: Embedding,
    return_so_far: f64,
    elapsed: usize,
    done: bool,
    /// `terminated` and `truncated` of the last step, for replays.
    ended: (bool, bool),
}

impl GymEnv {
    /// Makes the env `spec` names in this process's interpreter, checks its action space
    /// against the spec's, and finds the embedding function; `warmup` overrides the spec's.
    pub fn new(spec: &GymnasiumSpec, warmup: Option<usize>) -> Result<GymEnv, EnvError> {
        let domain = GymDomain::new(spec).map_err(EnvError::Python)?;
        Python::initialize();
        Python::attach(|py| {
            add_paths(py, spec)?;
            let env = make(py, spec)?;
            check_actions(&env, spec)?;
            let embedding_fn = function(py, &spec.embedding).map_err(|e| {
                EnvError::Python(format!(
                    "env.gymnasium.embedding = {:?}: {}; {}",
                    spec.embedding,
                    describe(py, &e),
                    IMPORT_FIX
                ))
            })?;
            Ok(GymEnv {
                embedding: Embedding::default(),
                domain,
                env: env.unbind(),
                embedding_fn: embedding_fn.unbind(),
                warmup: warmup.unwrap_or(spec.warmup),
                return_so_far: 0.0,
                elapsed: 0,
                done: true,
                ended: (false, false),
            })
        })
    }

    /// `embedding(obs, info)` as e_t, the return so far appended.
    fn embed(&self, obs: &Bound<'_, PyAny>, info: &Bound<'_, PyAny>) -> Result<Embedding, String> {
        let py = obs.py();
        let named = &self.domain.spec().embedding;
        let result = self.embedding_fn.bind(py).call1((obs, info)).map_err(|e| {
            format!(
                "env.gymnasium.embedding {named} raised {}",
                describe(py, &e)
            )
        })?;
        let refuse = |what: String| {
            format!(
                "env.gymnasium.embedding {named} returned {what}; return a tuple of integers, one per field ({})",
                self.domain.spec().fields.join(", ")
            )
        };
        if !result.is_instance_of::<PyTuple>() {
            return Err(refuse(shown(&result)));
        }
        let values = result
            .try_iter()
            .and_then(|items| {
                items
                    .map(|item| item?.extract::<i64>())
                    .collect::<PyResult<Vec<_>>>()
            })
            .map_err(|_| refuse(shown(&result)))?;
        self.domain
            .embedding(&values, self.return_so_far)
            .map_err(|why| format!("env.gymnasium.embedding {named} {why}"))
    }

    /// `env.reset(seed=…)` and e_0 before the warm-up.
    fn reset_once(&mut self, py: Python<'_>, seed: u64) -> Result<(), String> {
        let layout_seed = match self.domain.spec().layout {
            Layout::Fixed => self.domain.spec().layout_seed,
            Layout::PerEpisode => seed,
        };
        let kwargs = PyDict::new(py);
        let reset = (|| {
            kwargs.set_item("seed", layout_seed)?;
            let out = self.env.bind(py).call_method("reset", (), Some(&kwargs))?;
            out.extract::<(Bound<'_, PyAny>, Bound<'_, PyAny>)>()
        })();
        let (obs, info) = reset.map_err(|e| format!("env.reset raised {}", describe(py, &e)))?;
        self.return_so_far = 0.0;
        self.elapsed = 0;
        self.done = false;
        self.ended = (false, false);
        self.embedding = self.embed(&obs, &info)?;
        Ok(())
    }

    /// `env.step(action)`: reward, terminated, truncated, and e_{t+1}.
    fn step_once(&mut self, py: Python<'_>, action: u32) -> Result<(f64, bool, bool), String> {
        type StepOut<'py> = (Bound<'py, PyAny>, f64, bool, bool, Bound<'py, PyAny>);
        let out = self
            .env
            .bind(py)
            .call_method1("step", (action,))
            .and_then(|out| out.extract::<StepOut<'_>>())
            .map_err(|e| format!("env.step({action}) raised {}", describe(py, &e)))?;
        let (obs, reward, terminated, truncated, info) = out;
        self.return_so_far += reward;
        self.embedding = self.embed(&obs, &info)?;
        Ok((reward, terminated, truncated))
    }

    /// The reset and the warm-up's random actions, drawn from `seed`; a warm-up that ends
    /// the episode starts again from a fresh reset.
    fn start(&mut self, seed: u64) -> Result<Embedding, String> {
        Python::attach(|py| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let n = self.domain.spec().actions;
            'tries: for _ in 0..WARMUP_TRIES {
                self.reset_once(py, seed)?;
                for _ in 0..self.warmup {
                    let (_, terminated, truncated) = self.step_once(py, rng.random_range(0..n))?;
                    if terminated || truncated {
                        continue 'tries;
                    }
                }
                // The warm-up earns nothing and takes none of the time limit.
                self.return_so_far = 0.0;
                let values = &self.embedding.values()[..self.domain.spec().fields.len()];
                let values: Vec<i64> = values.iter().map(|&v| i64::from(v)).collect();
                self.embedding = self.domain.embedding(&values, 0.0)?;
                return Ok(self.embedding);
            }
            Err(format!(
                "the warm-up of {} random actions ended {WARMUP_TRIES} episodes in a row; lower env.warmup",
                self.warmup
            ))
        })
    }
}

/// What a user's import failing most often needs.
const IMPORT_FIX: &str = "check the name, env.gymnasium.python_path (where your module lies) and env.gymnasium.venv (whose packages are imported; deploy/fetch-gymnasium.sh makes one)";

/// The venv's site-packages and the spec's folders on `sys.path`.
fn add_paths(py: Python<'_>, spec: &GymnasiumSpec) -> Result<(), EnvError> {
    let fail = |e: PyErr| {
        EnvError::Python(format!(
            "cannot set up Python's paths: {}",
            describe(py, &e)
        ))
    };
    let (venv, named) = match &spec.venv {
        Some(venv) => (venv.clone(), true),
        None => default_venv(),
    };
    let info = py.version_info();
    let version = (info.major, info.minor);
    let site = venv
        .join("lib")
        .join(format!("python{}.{}", version.0, version.1))
        .join("site-packages");
    if site.is_dir() {
        py.import("site")
            .and_then(|m| m.call_method1("addsitedir", (site.display().to_string(),)))
            .map_err(fail)?;
    } else if named || venv.exists() {
        return Err(EnvError::Python(format!(
            "the Python environment {} has no {}: the actors run Python {}.{}, so make it with that python (python3 -m venv; deploy/fetch-gymnasium.sh makes one) or set env.gymnasium.venv to one of that version",
            venv.display(),
            site.strip_prefix(&venv).unwrap_or(&site).display(),
            version.0,
            version.1
        )));
    }
    let sys_path = py
        .import("sys")
        .and_then(|sys| sys.getattr("path"))
        .map_err(fail)?;
    for dir in spec.python_path.iter().rev() {
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.clone());
        let dir = dir.display().to_string();
        if !sys_path.contains(&dir).map_err(fail)? {
            sys_path.call_method1("insert", (0, dir)).map_err(fail)?;
        }
    }
    Ok(())
}

/// `gymnasium.make(id, **kwargs)` or `factory(**kwargs)`.
fn make<'py>(py: Python<'py>, spec: &GymnasiumSpec) -> Result<Bound<'py, PyAny>, EnvError> {
    let kwargs_json = serde_json::to_string(&spec.kwargs).expect("JSON values serialise");
    let kwargs = py
        .import("json")
        .and_then(|json| json.call_method1("loads", (kwargs_json,)))
        .and_then(|k| Ok(k.cast_into::<PyDict>()?))
        .map_err(|e| EnvError::Python(format!("env.gymnasium.kwargs: {}", describe(py, &e))))?;
    match (&spec.id, &spec.factory) {
        (Some(id), _) => py
            .import("gymnasium")
            .map_err(|e| {
                EnvError::Python(format!(
                    "cannot import gymnasium: {}; {IMPORT_FIX}",
                    describe(py, &e)
                ))
            })?
            .call_method("make", (id,), Some(&kwargs))
            .map_err(|e| {
                EnvError::Python(format!(
                    "env.gymnasium.id = {id:?}: gymnasium.make raised {}",
                    describe(py, &e)
                ))
            }),
        (None, Some(factory)) => {
            let named = |e: PyErr| {
                EnvError::Python(format!(
                    "env.gymnasium.factory = {factory:?}: {}",
                    describe(py, &e)
                ))
            };
            let f = function(py, factory).map_err(|e| {
                EnvError::Python(format!(
                    "env.gymnasium.factory = {factory:?}: {}; {IMPORT_FIX}",
                    describe(py, &e)
                ))
            })?;
            f.call((), Some(&kwargs)).map_err(named)
        }
        (None, None) => unreachable!("GymnasiumSpec::problem requires id or factory"),
    }
}

/// The env's actions are `Discrete(spec.actions)`.
fn check_actions(env: &Bound<'_, PyAny>, spec: &GymnasiumSpec) -> Result<(), EnvError> {
    let py = env.py();
    let space = env.getattr("action_space").map_err(|e| {
        EnvError::Python(format!("the env has no action_space: {}", describe(py, &e)))
    })?;
    match space.getattr("n").and_then(|n| n.extract::<u32>()) {
        Ok(n) if n == spec.actions => Ok(()),
        Ok(n) => Err(EnvError::Python(format!(
            "env.gymnasium.actions = {} but the env's action space is {}; set env.gymnasium.actions = {n}",
            spec.actions,
            shown(&space)
        ))),
        Err(_) => Err(EnvError::Python(format!(
            "the env's action space {} is not Discrete; only discrete actions are supported",
            shown(&space)
        ))),
    }
}

/// The function `module:function` names.
fn function<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    let (module, function) = split_function(name).expect("GymnasiumSpec::problem checked the form");
    py.import(module)?.getattr(function)
}

/// `repr(value)`, cut short, and its type.
fn shown(value: &Bound<'_, PyAny>) -> String {
    let repr = value
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into());
    let repr: String = repr.chars().take(80).collect();
    let kind = value
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into());
    format!("{repr} (a {kind})")
}

/// A Python exception on one line: `Type: message (at file:line in function)`, the last
/// frame of its traceback.
fn describe(py: Python<'_>, e: &PyErr) -> String {
    let kind = e
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".into());
    let message = e.value(py).str().map(|s| s.to_string()).unwrap_or_default();
    let at = e
        .traceback(py)
        .and_then(|tb| last_frame(py, &tb).ok())
        .unwrap_or_default();
    let line = format!("{kind}: {message}{at}");
    line.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn last_frame(py: Python<'_>, tb: &Bound<'_, pyo3::types::PyTraceback>) -> PyResult<String> {
    let frames = py.import("traceback")?.call_method1("extract_tb", (tb,))?;
    let last = frames.get_item(-1)?;
    let file: String = last.getattr("filename")?.extract()?;
    let line: u32 = last.getattr("lineno")?.extract()?;
    let name: String = last.getattr("name")?.extract()?;
    Ok(format!(" (at {file}:{line} in {name})"))
}

impl Domain for GymEnv {
    fn name(&self) -> &'static str {
        self.domain.name()
    }

    fn action_space(&self) -> ActionSpace {
        self.domain.action_space()
    }

    fn embedding_fields(&self) -> &'static [&'static str] {
        self.domain.embedding_fields()
    }

    fn feature_dim(&self) -> usize {
        self.domain.feature_dim()
    }

    fn features(&self, embedding: &Embedding, out: &mut [f32]) {
        self.domain.features(embedding, out)
    }

    fn time_limit(&self) -> usize {
        self.domain.time_limit()
    }

    fn canvas(&self) -> &dyn Canvas {
        self.domain.canvas()
    }
}

impl Env for GymEnv {
    fn warmup(&self) -> usize {
        self.warmup
    }

    /// Panics where the user's env raises; the actor and the replays call
    /// [`Env::try_reset`], which reports it instead.
    fn reset(&mut self, seed: u64) -> Embedding {
        self.try_reset(seed).unwrap_or_else(|e| panic!("{e}"))
    }

    fn try_reset(&mut self, seed: u64) -> Result<Embedding, StepError> {
        self.start(seed).map_err(|e| {
            self.done = true;
            StepError::Failed(e)
        })
    }

    fn step(&mut self, action: Action) -> Result<Transition, StepError> {
        if self.done {
            return Err(StepError::EpisodeOver {
                steps: self.elapsed,
            });
        }
        let space = self.action_space();
        let a = match action {
            Action::Discrete(a) if space.contains(&action) => a,
            _ => return Err(StepError::InvalidAction { action, space }),
        };
        let (reward, terminated, truncated) =
            Python::attach(|py| self.step_once(py, a)).map_err(|e| {
                self.done = true;
                StepError::Failed(e)
            })?;
        self.elapsed += 1;
        self.ended = (terminated, truncated);
        self.done = terminated || truncated || self.elapsed >= self.domain.time_limit();
        Ok(Transition {
            embedding: self.embedding,
            reward: reward as f32,
            done: self.done,
        })
    }

    fn embedding(&self) -> Embedding {
        self.embedding
    }

    fn elapsed(&self) -> usize {
        self.elapsed
    }

    fn is_done(&self) -> bool {
        self.done
    }

    /// The env's own `terminated` and `truncated` of the last step, as 0 or 1.
    fn details(&self) -> Vec<(&'static str, f64)> {
        let (terminated, truncated) = self.ended;
        vec![
            ("terminated", f64::from(u8::from(terminated))),
            ("truncated", f64::from(u8::from(truncated))),
        ]
    }
}
