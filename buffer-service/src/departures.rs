//! Where imitation episodes leave their demonstration (`dtsil-buffer follow`): the buffer's
//! log is replayed through Alg. 2 in the order the buffer took it, and each imitation
//! episode is followed, step by step and by Eq. 1's rules ([`DemoFollower`]), along the
//! demonstration it was given: the best trajectory to its target (led onto by the start's
//! own best where the run did that), or from its start to its target, as the buffer held it
//! when the episode came in (the actor drew it a little earlier; the two differ only where a
//! better trajectory arrived in between). The last index it reached, u, is where it left;
//! what the agent did there, against what the demonstration did, is the question a stalled
//! imitation asks first.

use crate::buffer::TrajectoryBuffer;
use crate::buffer::path_embeddings;
use crate::persist::{self, PersistError};
use crate::sampling::{Demonstration, lead_onto};
use experiment::cli::ConfigArgs;
use experiment::config::{ExperimentConfig, UncoveredStartDemo};
use experiment::follow::{DemoFollower, FollowRules};
use protocol::{Action, DemoMode, Embedding, Episode};
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

/// One imitation episode against its demonstration g = {e_0, …, e_|g|}.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Departure {
    pub actor: u32,
    pub env: u32,
    pub episode: u64,
    /// Whether the env's segments went to the learner (env < `actors.trained_envs`).
    pub trained: bool,
    /// Whether the demonstration was the best trajectory from the episode's own start (else
    /// the target's entry, from whichever start reached it best).
    pub own_start: bool,
    /// Whether the start's own best led onto the entry's (`sampling::led_from_own_start`).
    pub led: bool,
    /// |g|: the demonstration's last index.
    pub demo_last: usize,
    /// u at the episode's end: the last demonstration index it reached (`None`: never on it).
    pub reached: Option<usize>,
    /// The episode step after which u got there (`None`: the episode started there).
    pub reached_at_step: Option<usize>,
    pub steps: usize,
    pub ret: f32,
    pub completed: bool,
    /// Where the chunk in force when the episode left starts, and whether that is where an
    /// agent that follows the demonstration one state per step starts its chunks (multiples
    /// of m − Δt), as Eq. 3's SL windows do.
    pub chunk_start: usize,
    pub chunk_aligned: bool,
    /// The chunks the episode's policy saw (its first, and one per switch), and those that
    /// start off the multiples of m − Δt.
    pub chunks: usize,
    pub misaligned_chunks: usize,
    /// u at the first of those (where the episode's chunks left the multiples; its start
    /// where the first chunk did).
    pub first_misaligned_at: Option<usize>,
    /// The actor's own u/|g| (the episode's header) equals the follower's here.
    pub header_agrees: bool,
    /// e^g_u, the demonstration's action from it, and the state that led to.
    pub demo_at: Option<Embedding>,
    pub demo_action: Option<Action>,
    pub demo_next: Option<Embedding>,
    /// The agent's action right after it reached u, and where it went; `None` where the
    /// episode ended there.
    pub agent_action: Option<Action>,
    pub agent_next: Option<Embedding>,
}

/// What the log held and how many of its imitation episodes could be followed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LogCounts {
    pub episodes: u64,
    pub imitation: u64,
    /// Imitation episodes whose target had no entry when they came in (not followed).
    pub without_demo: u64,
}

/// Which of a log's imitation episodes to follow.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    /// The last this many.
    pub last: usize,
    /// Among the episodes the buffer took before it had taken this many env steps (the
    /// whole log where `None`).
    pub before_steps: Option<u64>,
}

/// How the run gave and followed its demonstrations.
#[derive(Debug, Clone, Copy)]
pub struct Replay {
    /// Eq. 1's rules.
    pub rules: FollowRules,
    /// The envs of each actor whose segments go to the learner.
    pub trained_envs: usize,
    /// What a start without a trajectory of its own was given (`buffer.uncovered_start_demo`).
    pub uncovered_start_demo: UncoveredStartDemo,
}

impl Replay {
    /// As an experiment's config sets it.
    pub fn of(config: &ExperimentConfig) -> Self {
        Self {
            rules: FollowRules::of(&config.dtsil),
            trained_envs: config.actors.trained_envs(),
            uncovered_start_demo: config.buffer.uncovered_start_demo,
        }
    }
}

/// The window's imitation episodes of the log in `data_dir` (oldest first), each followed
/// along its demonstration as `replay` says.
pub fn last_departures(
    data_dir: &Path,
    replay: Replay,
    window: Window,
) -> Result<(Vec<Departure>, LogCounts), PersistError> {
    last_in_log(data_dir, window, |buffer, episode| {
        follow(buffer, episode, replay)
    })
}

/// An imitation episode with the demonstration it was followed along, for a closer look at
/// its departure (the policy's outputs there: `dtsil-explain`).
#[derive(Debug, Clone)]
pub struct FollowedEpisode {
    pub departure: Departure,
    pub episode: Episode,
    /// e^g_0 … e^g_|g|.
    pub demo: Vec<Embedding>,
    /// The demonstration's action from each e^g_i (|g| of them).
    pub demo_actions: Vec<Action>,
}

/// As [`last_departures`], with each episode and its demonstration.
pub fn last_followed(
    data_dir: &Path,
    replay: Replay,
    window: Window,
) -> Result<(Vec<FollowedEpisode>, LogCounts), PersistError> {
    last_in_log(data_dir, window, |buffer, episode| {
        follow_kept(buffer, episode, replay)
    })
}

/// The log replayed through Alg. 2, each of the window's imitation episodes handed to
/// `follow` with the buffer as it was when the episode came in; the last `window.last` of
/// what it gave back, oldest first (`None`: no entry for the episode's target).
fn last_in_log<T>(
    data_dir: &Path,
    window: Window,
    follow: impl Fn(&TrajectoryBuffer, &Episode) -> Option<T>,
) -> Result<(Vec<T>, LogCounts), PersistError> {
    let last = window.last;
    let mut buffer = TrajectoryBuffer::new();
    let mut kept = VecDeque::with_capacity(last.min(1 << 16));
    let mut counts = LogCounts::default();
    persist::for_each_logged(data_dir, |episode| {
        if window
            .before_steps
            .is_some_and(|steps| buffer.steps_ingested() >= steps)
        {
            return;
        }
        counts.episodes += 1;
        if episode.header.demo_mode == DemoMode::Imitate {
            counts.imitation += 1;
            match follow(&buffer, &episode) {
                Some(followed) if last > 0 => {
                    if kept.len() == last {
                        kept.pop_front();
                    }
                    kept.push_back(followed);
                }
                Some(_) => {}
                None => counts.without_demo += 1,
            }
        }
        buffer.update(&episode);
    })?;
    Ok((kept.into(), counts))
}

/// [`follow`], keeping the episode and its demonstration beside the departure.
pub fn follow_kept(
    buffer: &TrajectoryBuffer,
    episode: &Episode,
    replay: Replay,
) -> Option<FollowedEpisode> {
    let departure = follow(buffer, episode, replay)?;
    let (start, steps) =
        demonstration_of(buffer, episode, replay.uncovered_start_demo)?.path(buffer);
    Some(FollowedEpisode {
        departure,
        demo: path_embeddings(start, &steps),
        demo_actions: steps.iter().map(|s| s.action).collect(),
        episode: episode.clone(),
    })
}

/// The demonstration an imitation episode was given, as the buffer holds it: the best
/// trajectory from the episode's start where that ends at the episode's target (Alg. 3
/// gives it to an agent from there, `sampling::imitation_trajectory`), else the target's
/// entry, led onto by the start's own best where the run did that
/// (`sampling::led_from_own_start`); `None` where the buffer has no entry for the target.
pub fn demonstration_of(
    buffer: &TrajectoryBuffer,
    episode: &Episode,
    uncovered_start_demo: UncoveredStartDemo,
) -> Option<Demonstration> {
    let target = episode.header.demo_target?;
    let entry = buffer.entry_index(&target)?;
    let trajectory = buffer
        .best_from_start(&episode.start)
        .filter(|own| buffer.prefix(own).1.last().map(|s| s.embedding) == Some(target))
        .unwrap_or_else(|| buffer.entries()[entry].trajectory());
    let lead = lead_onto(
        buffer,
        uncovered_start_demo,
        Some(&episode.start),
        &trajectory,
    );
    Some(Demonstration {
        mode: DemoMode::Imitate,
        trajectory,
        lead,
    })
}

/// Follows `episode` along its demonstration ([`demonstration_of`]).
pub fn follow(buffer: &TrajectoryBuffer, episode: &Episode, replay: Replay) -> Option<Departure> {
    let rules = replay.rules;
    let trajectory = demonstration_of(buffer, episode, replay.uncovered_start_demo)?;
    let own_start = trajectory.lead.is_none()
        && buffer.best_from_start(&episode.start) == Some(trajectory.trajectory);
    let (demo_start, demo_steps) = trajectory.path(buffer);
    let demo = path_embeddings(demo_start, &demo_steps);
    let demo_last = demo.len().saturating_sub(1);
    let mut follower = DemoFollower::new(demo, &episode.start, rules);
    let mut reached_at_step = None;
    let mut departure_chunk = follower.chunk_start();
    let sl_step = rules.chunk_step();
    // The first chunk starts where the episode starts on its demonstration (the warm-up
    // may put it past e_0), or at e_0.
    let misaligned_start = !follower.chunk_start().is_multiple_of(sl_step);
    let (mut chunks, mut misaligned_chunks) = (1, usize::from(misaligned_start));
    let mut first_misaligned_at = follower.reached().filter(|_| misaligned_start);
    for (t, step) in episode.steps.iter().enumerate() {
        if follower.is_complete() {
            break;
        }
        let before = follower.reached();
        let followed = follower.observe(&step.embedding, step.reward);
        if followed.chunk_switched {
            chunks += 1;
            if !follower.chunk_start().is_multiple_of(sl_step) {
                misaligned_chunks += 1;
                first_misaligned_at = first_misaligned_at.or(follower.reached());
            }
        }
        if follower.reached() != before {
            reached_at_step = Some(t);
            departure_chunk = follower.chunk_start();
        }
    }
    let reached = follower.reached();
    // What the demonstration did from e^g_u, and the agent's first step after it reached u
    // (u's own step + 1, or the episode's first where it started on u).
    let demo_step = reached.and_then(|u| demo_steps.get(u));
    let agent_step = reached
        .filter(|_| !follower.is_complete())
        .and_then(|_| episode.steps.get(reached_at_step.map_or(0, |t| t + 1)));
    Some(Departure {
        actor: episode.header.actor,
        env: episode.header.env,
        episode: episode.header.episode,
        trained: (episode.header.env as usize) < replay.trained_envs,
        own_start,
        led: trajectory.lead.is_some(),
        demo_last,
        reached,
        reached_at_step,
        steps: episode.steps.len(),
        ret: episode.steps.iter().map(|s| s.reward).sum(),
        completed: follower.is_complete(),
        chunk_start: departure_chunk,
        chunk_aligned: departure_chunk.is_multiple_of(sl_step),
        chunks,
        misaligned_chunks,
        first_misaligned_at,
        header_agrees: (follower.success_ratio() - episode.header.imitation_success).abs() < 1e-6,
        demo_at: reached.and_then(|u| follower.demo().get(u)).copied(),
        demo_action: demo_step.map(|s| s.action),
        demo_next: demo_step.map(|s| s.embedding),
        agent_action: agent_step.map(|s| s.action),
        agent_next: agent_step.map(|s| s.embedding),
    })
}

/// The departures at one demonstration index u.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stall {
    /// u (`None`: episodes that never got onto their demonstration).
    pub reached: Option<usize>,
    pub episodes: usize,
    pub mean_return: f64,
    pub demo_at: Option<Embedding>,
    pub demo_action: Option<Action>,
    pub demo_next: Option<Embedding>,
    /// The agent's actions right after u, most taken first ("end": the episode ended there).
    pub agent_actions: Vec<(String, usize)>,
    /// Where those actions led, most frequent first (at most three).
    pub agent_next: Vec<(Embedding, usize)>,
}

/// The episodes of one group (the trained envs, or the envs that only act).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GroupMeans {
    pub episodes: usize,
    pub completed: usize,
    pub mean_return: f64,
    pub mean_success: f64,
}

/// The departures summed up: where the episodes that did not complete their demonstration
/// left it, most frequent first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Departures {
    pub episodes: usize,
    pub completed: usize,
    pub header_agrees: usize,
    /// Chunks of all episodes, and those that start off the multiples of m − Δt.
    pub chunks: usize,
    pub misaligned_chunks: usize,
    pub trained: GroupMeans,
    pub acting_only: GroupMeans,
    /// The episodes whose chunks all started on multiples of m − Δt (where SL's windows
    /// start theirs with `dtsil.sl_starts = "chunks"`), and those with one that did not.
    pub chunks_aligned: GroupMeans,
    pub chunk_misaligned: GroupMeans,
    /// The episodes whose demonstration led from their own start, the others, and those of
    /// the others led onto it by their start's own best.
    pub own_start: GroupMeans,
    pub entry_start: GroupMeans,
    pub led: GroupMeans,
    pub stalls: Vec<Stall>,
}

/// Groups `departures` by where they left their demonstration (each stall's `demo_*` fields
/// are those of its first episode: one demonstration where all imitate the same, as they
/// do from one start).
pub fn summarize(departures: &[Departure]) -> Departures {
    let mut by_index: BTreeMap<Option<usize>, Vec<&Departure>> = BTreeMap::new();
    for d in departures.iter().filter(|d| !d.completed) {
        by_index.entry(d.reached).or_default().push(d);
    }
    let mut stalls: Vec<Stall> = by_index
        .into_iter()
        .map(|(reached, group)| {
            let first = group[0];
            let mut actions: BTreeMap<String, usize> = BTreeMap::new();
            let mut next: BTreeMap<Embedding, usize> = BTreeMap::new();
            for d in &group {
                let action = d.agent_action.map_or("end".into(), |a| action_text(&a));
                *actions.entry(action).or_default() += 1;
                if let Some(e) = d.agent_next {
                    *next.entry(e).or_default() += 1;
                }
            }
            Stall {
                reached,
                episodes: group.len(),
                mean_return: mean(group.iter().map(|d| d.ret as f64)),
                demo_at: first.demo_at,
                demo_action: first.demo_action,
                demo_next: first.demo_next,
                agent_actions: most_first(actions),
                agent_next: most_first(next).into_iter().take(3).collect(),
            }
        })
        .collect();
    stalls.sort_by(|a, b| b.episodes.cmp(&a.episodes).then(a.reached.cmp(&b.reached)));
    Departures {
        episodes: departures.len(),
        completed: departures.iter().filter(|d| d.completed).count(),
        header_agrees: departures.iter().filter(|d| d.header_agrees).count(),
        chunks: departures.iter().map(|d| d.chunks).sum(),
        misaligned_chunks: departures.iter().map(|d| d.misaligned_chunks).sum(),
        trained: group_means(departures.iter().filter(|d| d.trained)),
        acting_only: group_means(departures.iter().filter(|d| !d.trained)),
        chunks_aligned: group_means(departures.iter().filter(|d| d.misaligned_chunks == 0)),
        chunk_misaligned: group_means(departures.iter().filter(|d| d.misaligned_chunks > 0)),
        own_start: group_means(departures.iter().filter(|d| d.own_start)),
        entry_start: group_means(departures.iter().filter(|d| !d.own_start)),
        led: group_means(departures.iter().filter(|d| d.led)),
        stalls,
    }
}

fn group_means<'a>(group: impl Iterator<Item = &'a Departure> + Clone) -> GroupMeans {
    GroupMeans {
        episodes: group.clone().count(),
        completed: group.clone().filter(|d| d.completed).count(),
        mean_return: mean(group.clone().map(|d| d.ret as f64)),
        mean_success: mean(group.map(|d| {
            d.reached
                .map_or(0.0, |u| u as f64 / d.demo_last.max(1) as f64)
        })),
    }
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

fn most_first<K: Ord>(counts: BTreeMap<K, usize>) -> Vec<(K, usize)> {
    let mut v: Vec<_> = counts.into_iter().collect();
    v.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
    v
}

/// An action as the episode files write it: `3`, or `[0.5,-0.1]`.
fn action_text(action: &Action) -> String {
    serde_json::to_string(action).unwrap_or_default()
}

/// The summary as a table for people: the groups, then the stalls (at most `rows`).
pub fn text(summary: &Departures, counts: &LogCounts, rows: usize) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let pct = |n: usize| 100.0 * n as f64 / summary.episodes.max(1) as f64;
    let _ = writeln!(
        out,
        "{} imitation episodes followed (the last of {} in a log of {}; {} without an entry for their target)",
        summary.episodes, counts.imitation, counts.episodes, counts.without_demo
    );
    let _ = writeln!(
        out,
        "completed their demonstration: {} ({:.1}%); the actor's success ratio agrees with the follower's in {} of {}",
        summary.completed,
        pct(summary.completed),
        summary.header_agrees,
        summary.episodes
    );
    let _ = writeln!(
        out,
        "chunks that start off the multiples of m - Δt: {} of {}",
        summary.misaligned_chunks, summary.chunks
    );
    for (name, g) in [
        ("trained envs", &summary.trained),
        ("acting-only envs", &summary.acting_only),
        (
            "every chunk on a multiple of m - Δt",
            &summary.chunks_aligned,
        ),
        ("a chunk off them", &summary.chunk_misaligned),
        ("the demonstration from their own start", &summary.own_start),
        ("from another start", &summary.entry_start),
        ("  led onto it by their own start's best", &summary.led),
    ] {
        let _ = writeln!(
            out,
            "{name}: {} episodes, {} completed, mean return {:.2}, mean u/|g| {:.3}",
            g.episodes, g.completed, g.mean_return, g.mean_success
        );
    }
    let _ = writeln!(
        out,
        "\nwhere the others left (u: the last demonstration index reached)"
    );
    let _ = writeln!(
        out,
        "{:>6} {:>8} {:>6} {:>10}  {:<22} {:<8} {:<22} agent's actions after u (where they led)",
        "u", "episodes", "share", "return", "e^g_u", "demo's", "e^g_u+1"
    );
    for stall in summary.stalls.iter().take(rows) {
        let show = |e: &Option<Embedding>| e.map_or("-".into(), |e| e.to_string());
        let actions: Vec<String> = stall
            .agent_actions
            .iter()
            .take(4)
            .map(|(a, n)| format!("{a}: {n}"))
            .collect();
        let next: Vec<String> = stall
            .agent_next
            .iter()
            .map(|(e, n)| format!("{e} ×{n}"))
            .collect();
        let _ = writeln!(
            out,
            "{:>6} {:>8} {:>5.1}% {:>10.2}  {:<22} {:<8} {:<22} {} ({})",
            stall.reached.map_or("-".into(), |u| u.to_string()),
            stall.episodes,
            pct(stall.episodes),
            stall.mean_return,
            show(&stall.demo_at),
            stall.demo_action.map_or("-".into(), |a| action_text(&a)),
            show(&stall.demo_next),
            actions.join(", "),
            next.join(", ")
        );
    }
    out
}

/// The command line of the tools that read a run's departures (`dtsil-buffer follow`,
/// `dtsil-explain`).
#[derive(Debug, Clone, clap::Args)]
pub struct FollowArgs {
    /// The buffer's data directory (e.g. runs/RUN/buffer).
    pub data_dir: PathBuf,
    /// The run's config (e.g. runs/RUN/config.toml): Δt, m and the match rule of Eq. 1.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// How many of the log's last imitation episodes to follow.
    #[arg(long, default_value_t = 400)]
    pub last: usize,
    /// Read the log only up to this many env steps (the run's `env_steps` in
    /// metrics.jsonl), to look at an earlier part of the run.
    #[arg(long, value_name = "STEPS")]
    pub before_steps: Option<u64>,
    /// Rows of the table: the most frequent places left.
    #[arg(long, default_value_t = 12)]
    pub rows: usize,
    /// Print one JSON object (the summary and every episode) instead of text.
    #[arg(long)]
    pub json: bool,
}

impl FollowArgs {
    pub fn window(&self) -> Window {
        Window {
            last: self.last,
            before_steps: self.before_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::tests::{emb, episode};
    use experiment::follow::{AfterDemo, DemoMatch, RewardShaping};
    use protocol::EpisodeHeader;

    const RULES: FollowRules = FollowRules {
        delta_t: 2,
        m: 10,
        imitation_reward: 0.1,
        shaping: RewardShaping::Clip2,
        after_demo: AfterDemo::Policy,
        demo_match: DemoMatch::Farthest,
        restart_on_return: false,
    };

    /// The test's rules, with `trained_envs` trained envs and the paper's demonstrations.
    fn replay(trained_envs: usize) -> Replay {
        Replay {
            rules: RULES,
            trained_envs,
            uncovered_start_demo: UncoveredStartDemo::Entry,
        }
    }

    /// An imitation episode of env `env` to the demonstration ending at 5, from 0 through
    /// `positions`, each step taking `action`.
    fn imitation(env: u32, positions: &[i32], action: u32) -> Episode {
        let mut ep = episode(0, &positions.iter().map(|&x| (x, 0.0)).collect::<Vec<_>>());
        for step in &mut ep.steps {
            step.action = Action::Discrete(action);
        }
        ep.header = EpisodeHeader {
            env,
            demo_target: Some(emb(&[5])),
            demo_mode: DemoMode::Imitate,
            ..EpisodeHeader::default()
        };
        ep
    }

    /// The buffer's trajectory to 5: 0 → 1 → … → 5, action i + 10 from position i.
    fn buffer() -> TrajectoryBuffer {
        let mut b = TrajectoryBuffer::new();
        let mut demo = episode(0, &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 0.0), (5, 1.0)]);
        for (i, step) in demo.steps.iter_mut().enumerate() {
            step.action = Action::Discrete(10 + i as u32);
        }
        b.update(&demo);
        b
    }

    #[test]
    fn an_episode_that_turns_off_at_3_left_there_doing_what_the_demo_did_not() {
        let b = buffer();
        let ep = imitation(0, &[1, 2, 3, 7, 7], 2);
        let d = follow(&b, &ep, replay(1)).unwrap();
        assert_eq!(d.reached, Some(3));
        assert_eq!(d.reached_at_step, Some(2));
        assert_eq!(d.demo_last, 5);
        assert!(!d.completed && d.trained);
        assert_eq!(d.demo_at, Some(emb(&[3])));
        assert_eq!(d.demo_action, Some(Action::Discrete(13)));
        assert_eq!(d.demo_next, Some(emb(&[4])));
        assert_eq!(d.agent_action, Some(Action::Discrete(2)));
        assert_eq!(d.agent_next, Some(emb(&[7])));
        // The actor's header says 0 here (the test did not set it): no agreement.
        assert!(!d.header_agrees);
        let completed = follow(&b, &imitation(1, &[2, 4, 5], 0), replay(1)).unwrap();
        assert!(completed.completed && !completed.trained);
        assert_eq!((completed.reached, completed.agent_action), (Some(5), None));
    }

    #[test]
    fn an_episode_led_onto_the_entrys_trajectory_is_followed_along_its_lead() {
        let mut b = buffer();
        // Start 7's best (return 2) passes 3, on the trajectory to 5.
        b.update(&episode(7, &[(3, 0.0), (8, 2.0)]));
        let mut from_7 = imitation(0, &[3, 4, 5], 0);
        from_7.start = emb(&[7]);
        let led = Replay {
            uncovered_start_demo: UncoveredStartDemo::LedFromOwnStart,
            ..replay(1)
        };
        let d = follow(&b, &from_7, led).unwrap();
        assert_eq!(
            (d.demo_last, d.completed, d.led, d.own_start),
            (3, true, true, false)
        );
        let demo = demonstration_of(&b, &from_7, led.uncovered_start_demo).unwrap();
        assert_eq!(
            demo.embeddings(&b),
            vec![emb(&[7]), emb(&[3]), emb(&[4]), emb(&[5])]
        );
        // The paper's rule replays the entry's trajectory from 0 for it.
        let d = follow(&b, &from_7, replay(1)).unwrap();
        assert_eq!((d.demo_last, d.led), (5, false));
        assert_eq!(summarize(&[d]).led.episodes, 0);
    }

    #[test]
    fn an_episode_is_followed_along_the_demonstration_from_its_own_start() {
        let mut b = buffer();
        // From start 6 one step reaches 5: Alg. 2's trajectory to 5 is that one now.
        b.update(&episode(6, &[(5, 1.0)]));
        let from_0 = follow(&b, &imitation(0, &[1, 2], 0), replay(1)).unwrap();
        assert_eq!((from_0.demo_last, from_0.reached), (5, Some(2)));
        let mut from_6 = imitation(0, &[5], 0);
        from_6.start = emb(&[6]);
        let d = follow(&b, &from_6, replay(1)).unwrap();
        assert_eq!((d.demo_last, d.completed, d.own_start), (1, true, true));
        assert!(from_0.own_start);
        // A start whose best trajectory ends elsewhere follows the target's entry.
        b.update(&episode(8, &[(9, 4.0)]));
        let mut from_8 = imitation(0, &[5], 0);
        from_8.start = emb(&[8]);
        let d = follow(&b, &from_8, replay(1)).unwrap();
        assert_eq!((d.demo_last, d.own_start), (1, false));
        let summary = summarize(&[from_0, d]);
        assert_eq!(
            (summary.own_start.episodes, summary.entry_start.episodes),
            (1, 1)
        );
        assert_eq!(summary.entry_start.completed, 1);
        assert_eq!(
            demonstration_of(&b, &from_8, UncoveredStartDemo::Entry).map(|d| d.trajectory),
            Some(b.entries()[b.entry_index(&emb(&[5])).unwrap()].trajectory())
        );
    }

    #[test]
    fn the_summary_groups_the_episodes_by_where_they_left() {
        let b = buffer();
        let mut followed: Vec<Departure> = [
            imitation(0, &[1, 2, 3, 7], 2),
            imitation(1, &[1, 2, 3, 8], 3),
            imitation(0, &[1, 2, 3, 7], 2),
            imitation(2, &[1, 9], 4),
            imitation(0, &[1, 2, 4, 5], 0),
        ]
        .iter()
        .map(|ep| follow(&b, ep, replay(1)).unwrap())
        .collect();
        // An episode that ends where it reached u: "end".
        followed.push(follow(&b, &imitation(1, &[1, 2, 3], 0), replay(1)).unwrap());
        let s = summarize(&followed);
        assert_eq!((s.episodes, s.completed), (6, 1));
        assert_eq!(s.trained.episodes, 3);
        assert_eq!(s.acting_only.episodes, 3);
        assert_eq!(s.stalls.len(), 2);
        let at_3 = &s.stalls[0];
        assert_eq!((at_3.reached, at_3.episodes), (Some(3), 4));
        assert_eq!(at_3.demo_action, Some(Action::Discrete(13)));
        assert_eq!(
            at_3.agent_actions,
            vec![("2".into(), 2), ("3".into(), 1), ("end".into(), 1)]
        );
        assert_eq!(at_3.agent_next[0], (emb(&[7]), 2));
        assert_eq!((s.stalls[1].reached, s.stalls[1].episodes), (Some(1), 1));
        let table = text(&s, &LogCounts::default(), 10);
        assert!(
            table.contains("completed their demonstration: 1 (16.7%)"),
            "{table}"
        );
    }

    #[test]
    fn a_skip_that_switches_chunks_off_the_multiples_of_m_minus_delta_t_is_counted() {
        // The trajectory to 20: 0 → 1 → … → 20. Chunks of m + 1 = 11 switch once u is within
        // Δt = 2 of the chunk's end: at 8 for an agent that visits every state.
        let mut b = TrajectoryBuffer::new();
        let steps: Vec<(i32, f32)> = (1..=20).map(|x| (x, 0.0)).collect();
        b.update(&episode(0, &steps));
        let to_20 = |positions: &[i32]| {
            let mut ep = imitation(0, positions, 0);
            ep.header.demo_target = Some(emb(&[20]));
            follow(&b, &ep, replay(1)).unwrap()
        };
        let every: Vec<i32> = (1..=20).collect();
        let d = to_20(&every);
        assert!(d.completed);
        assert_eq!((d.chunks, d.misaligned_chunks), (3, 0));
        // Skipping 8 (j = 2) switches at 9: off the multiples of 8, from there on.
        let skip: Vec<i32> = (1..=7).chain(9..=12).collect();
        let d = to_20(&skip);
        assert_eq!((d.chunks, d.misaligned_chunks), (2, 1));
        assert_eq!((d.first_misaligned_at, d.chunk_start), (Some(9), 9));
        assert!(!d.chunk_aligned);
        let s = summarize(&[to_20(&every), d]);
        assert_eq!(
            (s.chunks_aligned.episodes, s.chunks_aligned.completed),
            (1, 1)
        );
        assert_eq!(
            (s.chunk_misaligned.episodes, s.chunk_misaligned.completed),
            (1, 0)
        );
        assert_eq!((s.chunks, s.misaligned_chunks), (5, 1));
        // An episode that starts on the demonstration at 3 sees its first chunk there.
        let mut from_3 = imitation(0, &[4, 5], 0);
        from_3.start = emb(&[3]);
        from_3.header.demo_target = Some(emb(&[20]));
        let d = follow(&b, &from_3, replay(1)).unwrap();
        assert_eq!((d.chunks, d.misaligned_chunks), (1, 1));
        assert_eq!(d.first_misaligned_at, Some(3));
    }

    #[test]
    fn the_log_is_replayed_so_each_episode_meets_the_demo_of_its_time() {
        let dir = std::env::temp_dir().join(format!("dtsil-departures-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut store, ..) = crate::persist::Store::open(&dir).unwrap();
        let mut append = |ep: &Episode| {
            store.append(&postcard::to_allocvec(ep).unwrap()).unwrap();
        };
        // Before the trajectory to 5 is in, an imitation episode has nothing to follow.
        append(&imitation(0, &[1], 0));
        let mut demo = episode(0, &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 0.0), (5, 1.0)]);
        demo.header.episode = 1;
        append(&demo);
        let mut late = imitation(0, &[1, 2, 3, 7], 2);
        late.header.episode = 2;
        late.header.imitation_success = 3.0 / 5.0;
        append(&late);
        store.sync().unwrap();
        drop(store);
        let all = Window {
            last: 10,
            before_steps: None,
        };
        let (followed, counts) = last_departures(&dir, replay(1), all).unwrap();
        assert_eq!(
            (counts.episodes, counts.imitation, counts.without_demo),
            (3, 2, 1)
        );
        assert_eq!(followed.len(), 1);
        assert_eq!(followed[0].reached, Some(3));
        assert!(followed[0].header_agrees);
        // Up to the demonstration's 6 env steps (the first episode's 1 and its 5): the late
        // episode is left out.
        let early = Window {
            before_steps: Some(6),
            ..all
        };
        let (followed, counts) = last_departures(&dir, replay(1), early).unwrap();
        assert_eq!((counts.episodes, followed.len()), (2, 0));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
