//! Episodes as JSON lines, one per line:
//! `{"embeddings": [[..],..], "actions": [..], "rewards": [..]}` with
//! len(embeddings) = len(actions) + 1 = len(rewards) + 1; embeddings[t+1] is the state after
//! actions[t]; actions are integers, or [dx, dy] arrays for continuous domains.

use protocol::episode::MAX_EPISODE_STEPS;
use protocol::{Action, Embedding, Episode, EpisodeHeader, Rejection, Step};
use serde::Deserialize;
use std::io::{self, BufRead};
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
struct JsonEpisode {
    embeddings: Vec<Embedding>,
    actions: Vec<Action>,
    rewards: Vec<f32>,
    #[serde(default)]
    header: Option<EpisodeHeader>,
}

/// One episode as a line of the same format (with its header).
pub fn to_line(episode: &Episode) -> String {
    let embeddings: Vec<Embedding> = episode.embeddings().collect();
    let actions: Vec<Action> = episode.steps.iter().map(|s| s.action).collect();
    let rewards: Vec<f32> = episode.steps.iter().map(|s| s.reward).collect();
    serde_json::json!({
        "embeddings": embeddings,
        "actions": actions,
        "rewards": rewards,
        "header": episode.header,
    })
    .to_string()
}

/// Why a line is not an episode.
#[derive(Debug, thiserror::Error)]
pub enum LineProblem {
    #[error(
        "not an episode ({0}): write one JSON object per line, {{\"embeddings\": [[..],..], \"actions\": [..], \"rewards\": [..]}}"
    )]
    Json(serde_json::Error),
    #[error(
        "{embeddings} embeddings, {actions} actions and {rewards} rewards: an episode needs one more embedding than actions and one reward per action"
    )]
    Lengths {
        embeddings: usize,
        actions: usize,
        rewards: usize,
    },
    #[error("episode rejected: {0}: {fix}", fix = fix_for(*.0))]
    Rejected(Rejection),
}

/// What to change in a line the buffer would reject.
fn fix_for(why: Rejection) -> String {
    match why {
        Rejection::WrongEmbeddingDim => {
            "give every embedding of the file the dimension of the first".into()
        }
        Rejection::NonFinite => {
            "write rewards, actions and imitation_success as finite numbers".into()
        }
        Rejection::TooLong => {
            format!("split it into episodes of at most {MAX_EPISODE_STEPS} steps")
        }
        Rejection::MixedActions => {
            "use integer actions or [dx, dy] arrays in one episode, not both".into()
        }
        Rejection::Undecodable
        | Rejection::WrongVersion
        | Rejection::Duplicate
        | Rejection::BadFrames
        | Rejection::OutOfOrder => "write the line as `dtsil-buffer dump` does".into(),
    }
}

/// A line that is not an episode (`line` counts from 1).
#[derive(Debug, thiserror::Error)]
#[error("line {line}: {problem}")]
pub struct LineError {
    pub line: usize,
    pub problem: LineProblem,
}

/// Why a JSON-lines file could not be read; names the file and, for a bad line, its number.
#[derive(Debug, thiserror::Error)]
pub enum JsonlError {
    #[error("cannot open {}: {source}: give the path of a JSON-lines file of episodes", path.display())]
    Open { path: PathBuf, source: io::Error },
    #[error("{}: line {line}: {source}: the file must be UTF-8 text, one episode per line", path.display())]
    Read {
        path: PathBuf,
        line: usize,
        source: io::Error,
    },
    #[error("{}: {source}", path.display())]
    Line { path: PathBuf, source: LineError },
}

/// Parses one line (`line_no` counts from 1, for the message).
pub fn parse_line(text: &str, line_no: usize, dim: Option<usize>) -> Result<Episode, LineError> {
    parse(text, dim)
        .map(|line| line.episode)
        .map_err(|problem| LineError {
            line: line_no,
            problem,
        })
}

/// A line's episode, and whether the line gave its header.
struct ParsedLine {
    episode: Episode,
    gave_header: bool,
}

fn parse(text: &str, dim: Option<usize>) -> Result<ParsedLine, LineProblem> {
    let raw: JsonEpisode = serde_json::from_str(text).map_err(LineProblem::Json)?;
    if raw.embeddings.len() != raw.actions.len() + 1 || raw.rewards.len() != raw.actions.len() {
        return Err(LineProblem::Lengths {
            embeddings: raw.embeddings.len(),
            actions: raw.actions.len(),
            rewards: raw.rewards.len(),
        });
    }
    let gave_header = raw.header.is_some();
    let episode = Episode {
        header: raw.header.unwrap_or_default(),
        start: raw.embeddings[0],
        steps: raw
            .actions
            .iter()
            .zip(&raw.rewards)
            .zip(&raw.embeddings[1..])
            .map(|((&action, &reward), &embedding)| Step {
                action,
                reward,
                embedding,
            })
            .collect(),
    };
    episode.validate(dim).map_err(LineProblem::Rejected)?;
    Ok(ParsedLine {
        episode,
        gave_header,
    })
}

/// What becomes of the lines that give no header.
#[derive(Clone, Copy)]
enum Headerless {
    /// The default header (actor 0, env 0, episode 0).
    KeepDefault,
    /// Episodes 0, 1, 2, … of env 0 of this actor.
    NumberFor(u32),
}

/// Reads every episode of a JSON-lines file; blank lines are skipped. All embeddings must
/// have the dimension of the first.
pub fn read_file(path: &Path) -> Result<Vec<Episode>, JsonlError> {
    read(path, Headerless::KeepDefault)
}

/// [`read_file`], with the lines that give no header numbered as episodes 0, 1, 2, … of env
/// 0 of `actor` (so that the buffer, which keeps one copy of each, takes them all).
pub fn read_file_numbered(path: &Path, actor: u32) -> Result<Vec<Episode>, JsonlError> {
    read(path, Headerless::NumberFor(actor))
}

fn read(path: &Path, headerless: Headerless) -> Result<Vec<Episode>, JsonlError> {
    let file = std::fs::File::open(path).map_err(|source| JsonlError::Open {
        path: path.to_owned(),
        source,
    })?;
    let mut episodes = Vec::new();
    let mut dim = None;
    let mut numbered = 0;
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|source| JsonlError::Read {
            path: path.to_owned(),
            line: i + 1,
            source,
        })?;
        if line.trim().is_empty() {
            continue;
        }
        let ParsedLine {
            mut episode,
            gave_header,
        } = parse(&line, dim).map_err(|problem| JsonlError::Line {
            path: path.to_owned(),
            source: LineError {
                line: i + 1,
                problem,
            },
        })?;
        if let (Headerless::NumberFor(actor), false) = (headerless, gave_header) {
            episode.header.actor = actor;
            episode.header.episode = numbered;
            numbered += 1;
        }
        dim.get_or_insert(episode.start.dim());
        episodes.push(episode);
    }
    Ok(episodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_without_a_header_are_numbered_for_the_sender() {
        let path = std::env::temp_dir().join(format!("dtsil-jsonl-{}.jsonl", std::process::id()));
        let plain = r#"{"embeddings": [[0,0],[1,0]], "actions": [3], "rewards": [0]}"#;
        let headed = r#"{"embeddings": [[0,0],[1,0]], "actions": [3], "rewards": [0], "header": {"actor": 1, "env": 2, "episode": 9, "demo_target": null, "demo_mode": "none", "imitation_success": 0.0, "weight_version": 0, "round": null}}"#;
        std::fs::write(&path, format!("{plain}\n{headed}\n{plain}\n")).unwrap();
        let keys = |eps: Vec<Episode>| -> Vec<(u32, u32, u64)> {
            eps.iter()
                .map(|e| (e.header.actor, e.header.env, e.header.episode))
                .collect()
        };
        assert_eq!(
            keys(read_file_numbered(&path, 77).unwrap()),
            [(77, 0, 0), (1, 2, 9), (77, 0, 1)]
        );
        assert_eq!(
            keys(read_file(&path).unwrap()),
            [(0, 0, 0), (1, 2, 9), (0, 0, 0)]
        );
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn parses_and_names_bad_lines() {
        let ep = parse_line(
            r#"{"embeddings": [[0,0],[1,0],[1,1]], "actions": [3, 1], "rewards": [0, 1.5]}"#,
            1,
            None,
        )
        .unwrap();
        assert_eq!(ep.len(), 2);
        assert_eq!(ep.total_return(), 1.5);
        assert_eq!(ep.steps[1].embedding.values(), &[1, 1]);
        let e = parse_line(
            r#"{"embeddings": [[0]], "actions": [1], "rewards": [0]}"#,
            7,
            None,
        )
        .unwrap_err();
        assert!(matches!(e.problem, LineProblem::Lengths { .. }), "{e}");
        assert!(
            e.to_string().starts_with("line 7: 1 embeddings, 1 actions"),
            "{e}"
        );
        assert_eq!(parse_line(&to_line(&ep), 1, None).unwrap(), ep);
        let e = parse_line("{not json", 3, None).unwrap_err();
        assert!(matches!(e.problem, LineProblem::Json(_)), "{e}");
        assert!(e.to_string().starts_with("line 3: not an episode"), "{e}");
        let e = parse_line(
            r#"{"embeddings": [[0],[1,2]], "actions": [1], "rewards": [0]}"#,
            4,
            None,
        )
        .unwrap_err();
        assert!(
            matches!(
                e.problem,
                LineProblem::Rejected(Rejection::WrongEmbeddingDim)
            ),
            "{e}"
        );
        assert!(e.to_string().contains("wrong_embedding_dim"), "{e}");
    }

    #[test]
    fn a_bad_line_of_a_file_is_named_by_file_and_number() {
        let path =
            std::env::temp_dir().join(format!("dtsil-jsonl-bad-{}.jsonl", std::process::id()));
        let good = r#"{"embeddings": [[0,0],[1,0]], "actions": [3], "rewards": [0]}"#;
        let other_dim = r#"{"embeddings": [[0],[1]], "actions": [3], "rewards": [0]}"#;
        std::fs::write(&path, format!("{good}\n\n{other_dim}\n")).unwrap();
        let e = read_file(&path).unwrap_err();
        assert!(
            matches!(&e, JsonlError::Line { source, .. } if source.line == 3),
            "{e}"
        );
        let text = e.to_string();
        assert!(
            text.starts_with(&format!("{}: line 3: episode rejected", path.display())),
            "{text}"
        );
        assert!(text.ends_with("dimension of the first"), "{text}");
        std::fs::remove_file(&path).unwrap();
        let e = read_file(&path).unwrap_err();
        assert!(matches!(e, JsonlError::Open { .. }), "{e}");
    }
}
