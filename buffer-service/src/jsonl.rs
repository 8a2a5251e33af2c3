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
    Ok(episode)
}

/// Reads every episode of a JSON-lines file; blank lines are skipped. All embeddings must
/// have the dimension of the first.
pub fn read_file(path: &Path) -> Result<Vec<Episode>, String> {
    let file =
        std::fs::File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let mut episodes = Vec::new();
    let mut dim = None;
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| format!("{}: line {}: {e}", path.display(), i + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let episode =
            parse_line(&line, i + 1, dim).map_err(|e| format!("{}: {e}", path.display()))?;
        dim.get_or_insert(episode.start.dim());
        episodes.push(episode);
    }
    Ok(episodes)
}

#[cfg(test)]
mod tests {
    use super::*;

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
