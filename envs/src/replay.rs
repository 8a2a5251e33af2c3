//! Replaying a list of actions from a seeded reset: to check a map, a demonstration or a
//! claim about the best return by hand.

use crate::{Env, StepError};
use protocol::{Action, Embedding};
use serde::Serialize;
use serde_json::{Value, json};
use std::fmt;

/// One replayed step: `embedding` is the state after `action`, `details` what the env
/// reports beside it ([`Env::details`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStep {
    pub t: usize,
    pub action: Action,
    pub embedding: Embedding,
    pub reward: f32,
    pub done: bool,
    pub details: Vec<(&'static str, f64)>,
}

/// A replayed episode (or its beginning).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Replay {
    /// e_0, after the warm-up.
    pub start: Embedding,
    pub steps: Vec<ReplayStep>,
}

impl Replay {
    /// The undiscounted return Σ r_t.
    pub fn total_return(&self) -> f64 {
        self.steps
            .iter()
            .fold(0.0, |sum, s| sum + f64::from(s.reward))
    }

    /// e_0, e_1, …, e_T.
    pub fn embeddings(&self) -> Vec<Embedding> {
        std::iter::once(self.start)
            .chain(self.steps.iter().map(|s| s.embedding))
            .collect()
    }

    /// `{"return": R, "start": e_0, "steps": [{"t", "action", "embedding", "reward", "done",
    /// details…}, …]}`,
    /// whole numbers written as integers, keys in that order (details by name).
    pub fn to_json(&self) -> String {
        #[derive(Serialize)]
        struct JsonStep {
            t: usize,
            action: Action,
            embedding: Embedding,
            reward: Value,
            done: bool,
            #[serde(flatten)]
            details: serde_json::Map<String, Value>,
        }
        #[derive(Serialize)]
        struct JsonReplay {
            #[serde(rename = "return")]
            total: Value,
            start: Embedding,
            steps: Vec<JsonStep>,
        }
        let replay = JsonReplay {
            total: number(self.total_return()),
            start: self.start,
            steps: self
                .steps
                .iter()
                .map(|s| JsonStep {
                    t: s.t,
                    action: s.action,
                    embedding: s.embedding,
                    reward: number(f64::from(s.reward)),
                    done: s.done,
                    details: s
                        .details
                        .iter()
                        .map(|&(name, v)| (name.to_owned(), json!(v)))
                        .collect(),
                })
                .collect(),
        };
        serde_json::to_string(&replay).expect("numbers, strings and arrays always serialise")
    }
}

fn number(v: f64) -> Value {
    if v.fract() == 0.0 && v.abs() < 9.0e15 {
        json!(v as i64)
    } else {
        json!(v)
    }
}

/// A step of the replay was refused, or the reset failed (`t` is `None`); `replay` holds
/// the steps before it.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayError {
    pub replay: Replay,
    pub t: Option<usize>,
    pub error: StepError,
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.t {
            Some(t) => write!(f, "action {} of the list (t = {t}): {}", t + 1, self.error),
            None => write!(f, "the reset: {}", self.error),
        }
    }
}

impl std::error::Error for ReplayError {}

/// Resets `env` with `seed` and takes `actions` in order.
pub fn replay(env: &mut dyn Env, seed: u64, actions: &[Action]) -> Result<Replay, ReplayError> {
    replay_observing(env, seed, actions, |_| {})
}

/// [`replay`], handing the env to `observe` before each action (to record o_t).
pub fn replay_observing(
    env: &mut dyn Env,
    seed: u64,
    actions: &[Action],
    mut observe: impl FnMut(&dyn Env),
) -> Result<Replay, ReplayError> {
    let start = env.try_reset(seed).map_err(|error| ReplayError {
        replay: Replay::default(),
        t: None,
        error,
    })?;
    let mut replay = Replay {
        start,
        steps: Vec::with_capacity(actions.len()),
    };
    for (t, &action) in actions.iter().enumerate() {
        observe(&*env);
        match env.step(action) {
            Ok(step) => replay.steps.push(ReplayStep {
                t,
                action,
                embedding: step.embedding,
                reward: step.reward,
                done: step.done,
                details: env.details(),
            }),
            Err(error) => {
                return Err(ReplayError {
                    replay,
                    t: Some(t),
                    error,
                });
            }
        }
    }
    Ok(replay)
}

/// Parses `3,3,0,…` (discrete), `0.5:-1,…` (continuous dx:dy), or a JSON array of either
/// (`[3,3,0]`, `[[0.5,-1],[1,0]]`); empty means no actions.
pub fn parse_actions(list: &str) -> Result<Vec<Action>, String> {
    let list = list.trim();
    if list.is_empty() {
        return Ok(Vec::new());
    }
    if list.starts_with('[') {
        return parse_json_actions(list);
    }
    list.split(',')
        .enumerate()
        .map(|(i, item)| {
            let item = item.trim();
            let bad = || {
                format!(
                    "`{item}` (item {}) is not an action; write integers like 3 (or dx:dy for continuous actions), separated by commas",
                    i + 1
                )
            };
            match item.split_once(':') {
                None => item.parse::<u32>().map(Action::Discrete).map_err(|_| bad()),
                Some((dx, dy)) => {
                    let dx: f32 = dx.trim().parse().map_err(|_| bad())?;
                    let dy: f32 = dy.trim().parse().map_err(|_| bad())?;
                    if dx.is_finite() && dy.is_finite() {
                        Ok(Action::Continuous([dx, dy]))
                    } else {
                        Err(bad())
                    }
                }
            }
        })
        .collect()
}

/// A JSON array of actions: integers, or [dx, dy] pairs of numbers.
fn parse_json_actions(list: &str) -> Result<Vec<Action>, String> {
    let items: Vec<Value> = serde_json::from_str(list).map_err(|e| {
        format!("the actions are not a JSON array ({e}); write e.g. [[0.5,-1],[1,0]] or [3,3,0]")
    })?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let bad = || {
                format!(
                    "`{item}` (item {}) is not an action; write an integer like 3 or a pair [dx, dy] of two numbers",
                    i + 1
                )
            };
            if let Some(a) = item.as_u64() {
                return u32::try_from(a).map(Action::Discrete).map_err(|_| bad());
            }
            match item.as_array().map(Vec::as_slice) {
                Some([dx, dy]) => match (dx.as_f64(), dy.as_f64()) {
                    (Some(dx), Some(dy)) => Ok(Action::Continuous([dx as f32, dy as f32])),
                    _ => Err(bad()),
                },
                _ => Err(bad()),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_action_lists() {
        assert_eq!(
            parse_actions("3, 3,0").unwrap(),
            vec![
                Action::Discrete(3),
                Action::Discrete(3),
                Action::Discrete(0)
            ]
        );
        assert_eq!(
            parse_actions("0.5:-1").unwrap(),
            vec![Action::Continuous([0.5, -1.0])]
        );
        assert_eq!(parse_actions("").unwrap(), vec![]);
        assert!(parse_actions("3,,1").unwrap_err().contains("item 2"));
        assert!(parse_actions("-1").is_err());
        assert!(parse_actions("up").is_err());
        assert!(parse_actions("nan:1").is_err());
    }

    #[test]
    fn parses_json_action_lists() {
        assert_eq!(
            parse_actions("[[0.5, -1], [1, 0]]").unwrap(),
            vec![
                Action::Continuous([0.5, -1.0]),
                Action::Continuous([1.0, 0.0])
            ]
        );
        assert_eq!(
            parse_actions("[3, 0]").unwrap(),
            vec![Action::Discrete(3), Action::Discrete(0)]
        );
        assert!(
            parse_actions("[[1, 0], [1]]")
                .unwrap_err()
                .contains("item 2")
        );
        assert!(
            parse_actions("[[1, \"a\"]]")
                .unwrap_err()
                .contains("item 1")
        );
        assert!(
            parse_actions("[[1, 0]")
                .unwrap_err()
                .contains("not a JSON array")
        );
    }

    #[test]
    fn json_writes_whole_numbers_as_integers() {
        assert_eq!(number(8.0), json!(8));
        assert_eq!(number(0.5), json!(0.5));
    }
}
