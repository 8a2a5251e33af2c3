//! Episodes as JSON lines, one per line:
//! `{"embeddings": [[..],..], "actions": [..], "rewards": [..]}` with
//! len(embeddings) = len(actions) + 1 = len(rewards) + 1; embeddings[t+1] is the state after
//! actions[t]; actions are integers, or [dx, dy] arrays for continuous domains.

use protocol::{Action, Embedding, Episode, EpisodeHeader, Step};
use serde::Deserialize;
use std::io::BufRead;
use std::path::Path;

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

/// Parses one line (`line_no` counts from 1, for the message).
pub fn parse_line(text: &str, line_no: usize, dim: Option<usize>) -> Result<Episode, String> {
    parse(text, line_no, dim).map(|(episode, _)| episode)
}

/// A line's episode, and whether the line gave its header.
fn parse(text: &str, line_no: usize, dim: Option<usize>) -> Result<(Episode, bool), String> {
    let bad = |why: String| format!("line {line_no}: {why}");
    let raw: JsonEpisode = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
    if raw.embeddings.len() != raw.actions.len() + 1 || raw.rewards.len() != raw.actions.len() {
        return Err(bad(format!(
            "{} embeddings, {} actions and {} rewards: an episode needs one more embedding than actions and one reward per action",
            raw.embeddings.len(),
            raw.actions.len(),
            raw.rewards.len()
        )));
    }
    let has_header = raw.header.is_some();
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
    episode
        .validate(dim)
        .map_err(|why| bad(format!("episode rejected: {why}")))?;
    Ok((episode, has_header))
}

/// Reads every episode of a JSON-lines file; blank lines are skipped. All embeddings must
/// have the dimension of the first.
pub fn read_file(path: &Path) -> Result<Vec<Episode>, String> {
    read(path, None)
}

/// [`read_file`], with the lines that give no header numbered as episodes 0, 1, 2, … of env
/// 0 of `actor` (so that the buffer, which keeps one copy of each, takes them all).
pub fn read_file_numbered(path: &Path, actor: u32) -> Result<Vec<Episode>, String> {
    read(path, Some(actor))
}

fn read(path: &Path, number_as: Option<u32>) -> Result<Vec<Episode>, String> {
    let file =
        std::fs::File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let mut episodes = Vec::new();
    let mut dim = None;
    let mut numbered = 0;
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| format!("{}: line {}: {e}", path.display(), i + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let (mut episode, has_header) =
            parse(&line, i + 1, dim).map_err(|e| format!("{}: {e}", path.display()))?;
        if let Some(actor) = number_as.filter(|_| !has_header) {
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
        assert!(e.starts_with("line 7:"), "{e}");
        assert_eq!(parse_line(&to_line(&ep), 1, None).unwrap(), ep);
        let e = parse_line("{not json", 3, None).unwrap_err();
        assert!(e.starts_with("line 3:"), "{e}");
        let e = parse_line(
            r#"{"embeddings": [[0],[1,2]], "actions": [1], "rewards": [0]}"#,
            4,
            None,
        )
        .unwrap_err();
        assert!(e.contains("wrong_embedding_dim"), "{e}");
    }
}
