//! What a run says of a Gymnasium environment (`[env.gymnasium]` in its config): how each
//! actor makes the env in its Python interpreter, the function that gives e_t, and what the
//! learner, the buffer and the plots must know of the embedding without any Python.
//!
//! The embedding's layout is declared rather than learned from the env: the policy's input
//! size has to be known before any env is stepped (by the learner, which runs no Python),
//! and a range read off the first episodes would change the features, and so the policy,
//! whenever a later episode went further.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The env name of these envs (`env.name`).
pub const NAME: &str = "gymnasium";

/// One layout for the whole run, or a new one every episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// Every reset passes `layout_seed`, so a procedurally generated env keeps one layout
    /// (the setting DTSIL assumes); the episode's randomness is the warm-up's actions.
    #[default]
    Fixed,
    /// Every reset passes the episode's own seed, derived from the run seed: a new layout
    /// each episode.
    PerEpisode,
}

/// `[env.gymnasium]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymnasiumSpec {
    /// `gymnasium.make(id, **kwargs)`; leave out when `factory` names the env.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// `module:function` called with `**kwargs` that returns the env, instead of `id`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub factory: Option<String>,
    /// Keyword arguments for `gymnasium.make` or the factory.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub kwargs: BTreeMap<String, serde_json::Value>,
    /// `module:function` called as `function(obs, info)` after every reset and step; it
    /// returns e_t without the return so far: a tuple of small integers, one per field.
    pub embedding: String,
    /// What each integer of the embedding is, in order (`["x", "y", "carrying"]`); fields
    /// named `x` and `y` place the agent in pictures.
    pub fields: Vec<String>,
    /// How many values each field takes: field i is always in `0..sizes[i]`.
    pub sizes: Vec<u32>,
    /// The env's discrete actions, `0..actions` (checked against its `action_space.n`).
    pub actions: u32,
    /// The most steps an episode has after the warm-up; the env's own truncation ends an
    /// episode earlier.
    pub time_limit: usize,
    /// The largest return an episode can have: it scales the return so far in the policy's
    /// features (the buffer keys on the return itself).
    #[serde(default = "one")]
    pub max_return: f64,
    /// e_t's last integer is the return so far times this, rounded to the nearest integer:
    /// a float reward (MiniGrid's `1 − 0.9 · steps / max_steps`) then keys the buffer by a
    /// few levels (10 makes ten). The rewards learned from and summed into an episode's
    /// return are the env's own.
    #[serde(default = "one")]
    pub return_scale: f64,
    #[serde(default)]
    pub layout: Layout,
    /// The reset seed of a fixed layout.
    #[serde(default)]
    pub layout_seed: u64,
    /// Random actions after every reset, before step 0 (DTSIL's start stochasticity; the
    /// `env.warmup` key overrides it).
    #[serde(default)]
    pub warmup: usize,
    /// Folders put first on Python's `sys.path` (where the user's modules lie); relative
    /// ones are taken from the folder the run starts in.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub python_path: Vec<PathBuf>,
    /// The virtual environment whose packages the actors import (default:
    /// `DTSIL_GYMNASIUM_VENV`, else the one deploy/fetch-gymnasium.sh makes in the cache).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub venv: Option<PathBuf>,
}

fn one() -> f64 {
    1.0
}

impl GymnasiumSpec {
    /// What is wrong with the spec on its own, before any Python runs: one sentence that
    /// names the key and the fix.
    pub fn problem(&self) -> Option<String> {
        let named = |s: &Option<String>| s.as_deref().is_some_and(|s| !s.trim().is_empty());
        if named(&self.id) == named(&self.factory) {
            return Some(
                "env.gymnasium needs exactly one of `id` (gymnasium.make's id) and `factory` (module:function)"
                    .into(),
            );
        }
        if let Some(factory) = &self.factory
            && split_function(factory).is_none()
        {
            return Some(format!(
                "env.gymnasium.factory = {factory:?} is not module:function; write e.g. \"my_envs:make\""
            ));
        }
        if split_function(&self.embedding).is_none() {
            return Some(format!(
                "env.gymnasium.embedding = {:?} is not module:function; write e.g. \"my_envs:embedding\"",
                self.embedding
            ));
        }
        if self.fields.is_empty() || self.fields.len() != self.sizes.len() {
            return Some(format!(
                "env.gymnasium has {} fields and {} sizes; give one size per field, and at least one field",
                self.fields.len(),
                self.sizes.len()
            ));
        }
        // The return so far is one more integer of e_t.
        if self.fields.len() + 1 > crate::embedding::MAX_EMBEDDING_DIM {
            return Some(format!(
                "env.gymnasium has {} fields; at most {} fit an embedding beside its return",
                self.fields.len(),
                crate::embedding::MAX_EMBEDDING_DIM - 1
            ));
        }
        if let Some(i) = self.sizes.iter().position(|&s| s == 0 || s > 4096) {
            return Some(format!(
                "env.gymnasium.sizes[{i}] = {} for field `{}` is out of range; use 1 to 4096",
                self.sizes[i], self.fields[i]
            ));
        }
        if self.actions == 0 {
            return Some(
                "env.gymnasium.actions = 0; give the env's number of discrete actions".into(),
            );
        }
        if self.time_limit == 0 {
            return Some("env.gymnasium.time_limit = 0; give the most steps an episode has".into());
        }
        for (key, v) in [
            ("max_return", self.max_return),
            ("return_scale", self.return_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Some(format!(
                    "env.gymnasium.{key} = {v} must be a positive number"
                ));
            }
        }
        None
    }
}

/// `module:function` as (module, function), both non-empty.
pub fn split_function(name: &str) -> Option<(&str, &str)> {
    let (module, function) = name.split_once(':')?;
    let (module, function) = (module.trim(), function.trim());
    (!module.is_empty() && !function.is_empty()).then_some((module, function))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> GymnasiumSpec {
        GymnasiumSpec {
            id: Some("MiniGrid-Empty-5x5-v0".into()),
            factory: None,
            kwargs: BTreeMap::new(),
            embedding: "m:f".into(),
            fields: vec!["x".into(), "y".into()],
            sizes: vec![5, 5],
            actions: 7,
            time_limit: 100,
            max_return: 1.0,
            return_scale: 1.0,
            layout: Layout::Fixed,
            layout_seed: 0,
            warmup: 0,
            python_path: vec![],
            venv: None,
        }
    }

    #[test]
    fn a_spec_names_what_is_wrong_with_it() {
        assert_eq!(spec().problem(), None);
        type Spoil = fn(&mut GymnasiumSpec);
        let cases: [(Spoil, &str); 6] = [
            (|s| s.factory = Some("m:make".into()), "exactly one"),
            (
                |s| s.embedding = "no_colon".into(),
                "env.gymnasium.embedding",
            ),
            (|s| s.sizes.truncate(1), "2 fields and 1 sizes"),
            (|s| s.sizes[1] = 0, "sizes[1] = 0 for field `y`"),
            (|s| s.actions = 0, "env.gymnasium.actions"),
            (|s| s.return_scale = f64::NAN, "return_scale"),
        ];
        for (spoil, expected) in cases {
            let mut s = spec();
            spoil(&mut s);
            let problem = s.problem().expect("a spoiled spec is refused");
            assert!(problem.contains(expected), "{problem}");
        }
    }

    #[test]
    fn module_and_function_are_split_at_the_colon() {
        assert_eq!(split_function("a.b:c"), Some(("a.b", "c")));
        assert_eq!(split_function("a:"), None);
        assert_eq!(split_function("abc"), None);
    }
}
