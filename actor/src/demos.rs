//! The user's own demonstrations (`dtsil-run --demos FILE`): each replayed in the env and
//! sent to the buffer service before training starts, so its embeddings are in the buffer,
//! and can be demonstrations, from the first episode on.
//!
//! FILE is a JSON array with one object per demonstration: `actions` (as `dtsil-actor
//! replay` takes them: `[3, 3, 0]`, `[[0.5, -1], [1, 0]]`), and optionally `seed` (the
//! reset's seed: the warm-up or the start noise, default 0), `noops` (Atari: exactly this
//! many no-op frames) and `start` (point mazes: the exact start `[x, y]`).

use envs::replay::{ReplayError, replay_observing};
use envs::{EnvError, EnvFiles, make_env_from};
use experiment::config::ExperimentConfig;
use ipc::IpcError;
use protocol::{
    DEMO_ACTOR, DemoMode, Episode, EpisodeFrames, EpisodeHeader, FramePacker, PackedFrames, RunId,
    Step,
};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One demonstration of the file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Demo {
    pub actions: Vec<protocol::Action>,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub noops: Option<usize>,
    #[serde(default)]
    pub start: Option<[f64; 2]>,
}

#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error("cannot read the demonstrations file {}: {source}; pass an existing file to --demos", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the demonstrations file {} is not a JSON array of {{\"actions\": [...], \"seed\"?, \"noops\"?, \"start\"?}} objects: {source}", path.display())]
    Parse {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("the demonstrations file {} holds no demonstration", path.display())]
    Empty { path: PathBuf },
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("demonstration {number} of the file: {why}")]
    Start { number: usize, why: String },
    #[error("demonstration {number} of the file, {source}")]
    Replay { number: usize, source: ReplayError },
    #[error("cannot send the demonstrations to the buffer service: {0}")]
    Send(#[from] IpcError),
}

/// The demonstrations of `path`.
pub fn read(path: &Path) -> Result<Vec<Demo>, DemoError> {
    let text = std::fs::read_to_string(path).map_err(|source| DemoError::Read {
        path: path.to_owned(),
        source,
    })?;
    let demos: Vec<Demo> = serde_json::from_str(&text).map_err(|source| DemoError::Parse {
        path: path.to_owned(),
        source,
    })?;
    if demos.is_empty() {
        return Err(DemoError::Empty {
            path: path.to_owned(),
        });
    }
    Ok(demos)
}

/// A demonstration replayed: the episode the buffer takes and, for a pixel env, o_t before
/// each of its steps (so the SL term can imitate it).
#[derive(Debug, Clone)]
pub struct Replayed {
    pub episode: Episode,
    pub frames: Option<PackedFrames>,
}

/// Each demonstration replayed in the config's env, as the episode the buffer takes:
/// episode i of env 0 of [`DEMO_ACTOR`].
pub fn replay_all(config: &ExperimentConfig, demos: &[Demo]) -> Result<Vec<Replayed>, DemoError> {
    let files = EnvFiles::from(config.env.files());
    demos
        .iter()
        .enumerate()
        .map(|(i, demo)| {
            let number = i + 1;
            // A fresh env each, so one demonstration's start or no-ops stay its own.
            let mut env = make_env_from(&config.env.name, files, config.env.warmup)?;
            let start = |why: String| DemoError::Start { number, why };
            if let Some(position) = demo.start {
                env.fix_start(position).map_err(start)?;
            }
            if let Some(noops) = demo.noops {
                env.fix_noops(noops).map_err(start)?;
            }
            let shape = env.observation_shape();
            let mut packer = shape.map(FramePacker::of_shape);
            let mut observation = vec![0u8; shape.map_or(0, |[c, h, w]| c * h * w)];
            let record = |env: &dyn envs::Env| {
                if let Some(packer) = &mut packer {
                    env.write_observation(&mut observation);
                    packer.push(&observation);
                }
            };
            let replayed = replay_observing(env.as_mut(), demo.seed, &demo.actions, record)
                .map_err(|source| DemoError::Replay { number, source })?;
            let episode = Episode {
                header: EpisodeHeader {
                    actor: DEMO_ACTOR,
                    env: 0,
                    episode: i as u64,
                    demo_target: None,
                    demo_mode: DemoMode::None,
                    imitation_success: 0.0,
                    weight_version: 0,
                    round: None,
                },
                start: replayed.start,
                steps: replayed
                    .steps
                    .iter()
                    .map(|s| Step {
                        action: s.action,
                        reward: s.reward,
                        embedding: s.embedding,
                    })
                    .collect(),
            };
            Ok(Replayed {
                episode,
                frames: packer.as_mut().map(FramePacker::take),
            })
        })
        .collect()
}

/// How long the buffer service may take to take an episode.
const SEND_TIMEOUT: Duration = Duration::from_secs(60);

/// Sends `episodes` to run `run`'s buffer service and waits until it has taken them all,
/// so that nothing samples from the buffer before they are in it.
pub fn send(run: &RunId, demos: &[Replayed]) -> Result<(), DemoError> {
    let endpoint = ipc::Endpoint::join(run, "demos")?;
    let mut sender = endpoint.episode_sender()?;
    let mut frames_sender = None;
    for Replayed { episode, frames } in demos {
        if let Some(frames) = frames {
            if frames_sender.is_none() {
                frames_sender = Some(endpoint.frames_sender()?);
            }
            let message = EpisodeFrames {
                actor: episode.header.actor,
                env: episode.header.env,
                episode: episode.header.episode,
                frames: frames.clone(),
            };
            frames_sender
                .as_mut()
                .expect("made above")
                .send(&message, SEND_TIMEOUT)?;
        }
        sender.send(episode, SEND_TIMEOUT)?;
    }
    sender.flush(SEND_TIMEOUT)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> PathBuf {
        let path = std::env::temp_dir().join(format!("dtsil-demos-{}-{name}", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn a_demonstrations_file_reads_every_kind_of_action_and_names_its_mistakes() {
        let path = file(
            "good.json",
            r#"[{"actions": [3, 3, 0]}, {"actions": [[0.5, -1]], "start": [7, 9], "seed": 2}, {"actions": [], "noops": 0}]"#,
        );
        let demos = read(&path).unwrap();
        assert_eq!(demos.len(), 3);
        assert_eq!(
            demos[0].actions,
            [
                protocol::Action::Discrete(3),
                protocol::Action::Discrete(3),
                protocol::Action::Discrete(0)
            ]
        );
        assert_eq!(
            demos[1].actions,
            [protocol::Action::Continuous([0.5, -1.0])]
        );
        assert_eq!((demos[1].seed, demos[1].start), (2, Some([7.0, 9.0])));
        assert_eq!(demos[2].noops, Some(0));

        let typo = file("typo.json", r#"[{"actoins": [1]}]"#);
        let message = read(&typo).unwrap_err().to_string();
        assert!(
            message.contains("unknown field `actoins`") && message.contains("line 1"),
            "{message}"
        );
        let empty = file("empty.json", "[]");
        assert!(
            read(&empty)
                .unwrap_err()
                .to_string()
                .contains("holds no demonstration")
        );
        let missing = read(Path::new("/no/such/demos.json"))
            .unwrap_err()
            .to_string();
        assert!(
            missing.contains("/no/such/demos.json") && missing.contains("--demos"),
            "{missing}"
        );
    }

    #[test]
    fn a_demonstration_replays_into_an_episode_of_the_demo_actor() {
        let mut config = ExperimentConfig::default();
        config.env.warmup = Some(0);
        let demos = [Demo {
            actions: [0, 0, 0, 0, 0, 0, 0, 0, 0, 3]
                .map(protocol::Action::Discrete)
                .to_vec(),
            seed: 0,
            noops: None,
            start: None,
        }];
        let episodes = replay_all(&config, &demos).unwrap();
        assert!(
            episodes[0].frames.is_none(),
            "Key-Door-Treasure has no frames"
        );
        let e = &episodes[0].episode;
        assert_eq!(
            (e.header.actor, e.header.env, e.header.episode),
            (DEMO_ACTOR, 0, 0)
        );
        assert_eq!(e.steps.len(), 10);
        // The key of Key-Door-Treasure is 4 steps up from the start.
        assert_eq!(e.steps.iter().map(|s| s.reward).sum::<f32>(), 1.0);
        let noops = Demo {
            noops: Some(3),
            ..demos[0].clone()
        };
        let message = replay_all(&config, &[noops]).unwrap_err().to_string();
        assert!(
            message.starts_with("demonstration 1 of the file: ")
                && message.contains("montezuma only"),
            "{message}"
        );
    }
}
