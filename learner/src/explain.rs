//! The policy where imitation leaves its demonstration (`dtsil-explain`). For each of a
//! run's last imitation episodes that left its demonstration (found as `dtsil-buffer follow`
//! finds them), a checkpoint's action probabilities at e^g_u, the state it left from, in
//! three contexts that each differ from the next by one thing:
//!
//! - **acting**: what the actor fed the policy there: the chunk in force, and the GRU run
//!   over the agent's own states since that chunk began (the actor resets it at each chunk);
//! - **the demonstration from the agent's chunk start**: the same chunk, the GRU run over
//!   the demonstration's states from that start instead (what an SL window starting there
//!   teaches);
//! - **SL's window**: the window of Eq. 3 that holds u with `dtsil.sl_starts = "chunks"`,
//!   which starts at the multiple of m − Δt at or before u.
//!
//! Where acting and the second differ, the agent's path inside the chunk is what the policy
//! does not know; where the second and the third differ, the chunk's start is. Beside them,
//! over the whole demonstration: how many of its actions the policy takes (its most probable
//! action) in SL's windows (what the run's SL accuracy measures) and right after a chunk
//! switch at each state (where an agent that skipped a state or joined late stands).
//!
//! Categorical policies without frames only (Key-Door-Treasure, Toy Montezuma): a pixel
//! policy needs o_t, which the episode log does not keep, and a Gaussian head has no single
//! probability of an action to compare.

use crate::batch::{Layout, chunk_features, empty_batch};
use buffer_service::departures::FollowedEpisode;
use envs::Domain;
use experiment::follow::{DemoFollower, FollowRules};
use policy::{Head, PolicyConfig, Trainer};
use protocol::{Action, Embedding};
use serde::Serialize;
use std::collections::BTreeMap;

/// The policy's distribution over actions at one state, read against two actions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Odds {
    /// π(the demonstration's action).
    pub demo: f32,
    /// π(the action the agent took there).
    pub agent: f32,
    /// The most probable action.
    pub argmax: u32,
    /// H(π) in nats.
    pub entropy: f32,
}

/// One departure with the policy's odds in the three contexts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Explained {
    pub actor: u32,
    pub env: u32,
    pub episode: u64,
    /// u, and the episode step the agent acted from it.
    pub reached: usize,
    pub step: usize,
    /// Where the chunk in force starts, and where SL's window around u starts.
    pub chunk_start: usize,
    pub sl_window_start: usize,
    /// The agent's states since the chunk began are the demonstration's, one per step
    /// (then acting and `demo_from_chunk_start` see the same inputs).
    pub on_demo_since_chunk_start: bool,
    /// Mean π of the agent's own actions at the steps before `step`, in its acting
    /// context, and how many of them had π below 0.05: how well this checkpoint accounts for
    /// what the agent did (it acted by the weights of its episode's `weight_version`).
    pub own_actions_mean: Option<f32>,
    pub own_actions_unlikely: usize,
    pub weight_version: u64,
    pub demo_action: u32,
    pub agent_action: u32,
    pub acting: Odds,
    pub demo_from_chunk_start: Odds,
    pub sl_window: Odds,
}

/// The demonstration's actions the policy takes, over all its states.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DemoAgreement {
    pub states: usize,
    /// The most probable action is the demonstration's, in SL's windows.
    pub in_sl_windows: usize,
    /// … with a chunk (and a fresh GRU state) that starts at the state itself.
    pub at_chunk_starts: usize,
}

/// A context: the states the policy is stepped along, each with the chunk it sees and
/// whether the GRU state is reset before it.
struct Context {
    steps: Vec<ContextStep>,
    chunks: Vec<Vec<Option<Embedding>>>,
}

struct ContextStep {
    state: Embedding,
    chunk: usize,
    reset: bool,
}

impl Context {
    /// The demonstration's own states from `start` to `at`, with the chunk from `start`.
    fn along_demo(demo: &[Embedding], start: usize, at: usize, m: usize) -> Context {
        Context {
            steps: demo[start..=at]
                .iter()
                .enumerate()
                .map(|(i, &state)| ContextStep {
                    state,
                    chunk: 0,
                    reset: i == 0,
                })
                .collect(),
            chunks: vec![(start..=start + m).map(|i| demo.get(i).copied()).collect()],
        }
    }

    /// The states since the last reset: what the policy's output at the last one depends on.
    fn since_reset(&self) -> Vec<Embedding> {
        let from = self.steps.iter().rposition(|s| s.reset).unwrap_or(0);
        self.steps[from..].iter().map(|s| s.state).collect()
    }
}

/// Whether a policy of shape `c` is one these contexts can be read with.
pub fn check_policy(c: &PolicyConfig) -> Result<(), String> {
    if c.observation.is_some() {
        return Err("the policy takes frames, which the episode log does not keep: dtsil-explain reads policies of domains without them (key-door-treasure, toy-montezuma)".into());
    }
    if !matches!(c.head, Head::Categorical { .. }) {
        return Err("the policy's head is a Gaussian: dtsil-explain reads categorical policies (key-door-treasure, toy-montezuma)".into());
    }
    Ok(())
}

/// The policy's logits at every step of each context, in one forward pass.
fn logits_along(trainer: &Trainer, env: &dyn Domain, contexts: &[Context]) -> Vec<Vec<Vec<f32>>> {
    let layout = Layout::of(trainer.config());
    let (f, d) = (layout.feature_dim, layout.demo_len);
    let t = contexts.iter().map(|c| c.steps.len()).max().unwrap_or(1);
    let mut batch = empty_batch(contexts.len(), t, &layout);
    for (b, context) in contexts.iter().enumerate() {
        let chunks: Vec<Vec<f32>> = context
            .chunks
            .iter()
            .map(|embeddings| {
                let mut chunk = vec![0.0; d * f];
                chunk_features(
                    env,
                    embeddings.iter().map(Option::as_ref),
                    &layout,
                    &mut chunk,
                );
                chunk
            })
            .collect();
        for (step, s) in context.steps.iter().enumerate() {
            let at = b * t + step;
            env.features(&s.state, &mut batch.features[at * f..(at + 1) * f]);
            batch.demo_features[at * d * f..(at + 1) * d * f].copy_from_slice(&chunks[s.chunk]);
            batch.reset[at] = s.reset;
            batch.mask[at] = 1.0;
        }
    }
    let (logits, _) = trainer.evaluate(&batch);
    let a = logits.len() / (contexts.len() * t).max(1);
    contexts
        .iter()
        .enumerate()
        .map(|(b, c)| {
            (0..c.steps.len())
                .map(|step| logits[(b * t + step) * a..(b * t + step + 1) * a].to_vec())
                .collect()
        })
        .collect()
}

/// The policy's logits at the last step of each context.
fn logits_at_ends(trainer: &Trainer, env: &dyn Domain, contexts: &[Context]) -> Vec<Vec<f32>> {
    logits_along(trainer, env, contexts)
        .into_iter()
        .map(|mut along| along.pop().unwrap_or_default())
        .collect()
}

fn odds(logits: &[f32], demo: u32, agent: u32) -> Odds {
    let p: Vec<f32> = (0..logits.len())
        .map(|a| policy::log_prob(logits, a).exp())
        .collect();
    let argmax = (0..p.len())
        .max_by(|&x, &y| p[x].total_cmp(&p[y]))
        .unwrap_or(0);
    Odds {
        demo: p[demo as usize],
        agent: p[agent as usize],
        argmax: argmax as u32,
        entropy: -p
            .iter()
            .filter(|&&q| q > 0.0)
            .map(|q| q * q.ln())
            .sum::<f32>(),
    }
}

fn discrete(action: &Action) -> Option<u32> {
    match action {
        Action::Discrete(a) => Some(*a),
        Action::Continuous(_) => None,
    }
}

/// The actor's context up to `step`: the follower replayed over the episode, each state
/// with the chunk in force and the GRU reset at the start and at each chunk switch; and
/// where the chunk in force at `step` starts.
fn acting_context(followed: &FollowedEpisode, rules: FollowRules, step: usize) -> (Context, usize) {
    let episode = &followed.episode;
    let mut follower = DemoFollower::new(followed.demo.clone(), &episode.start, rules);
    let chunk_of = |f: &DemoFollower| f.chunk().map(|e| e.copied()).collect::<Vec<_>>();
    let mut context = Context {
        steps: vec![ContextStep {
            state: episode.start,
            chunk: 0,
            reset: true,
        }],
        chunks: vec![chunk_of(&follower)],
    };
    for s in episode.steps.iter().take(step) {
        let switched = follower.observe(&s.embedding, s.reward).chunk_switched;
        if switched {
            context.chunks.push(chunk_of(&follower));
        }
        context.steps.push(ContextStep {
            state: s.embedding,
            chunk: context.chunks.len() - 1,
            reset: switched,
        });
    }
    (context, follower.chunk_start())
}

/// π(the agent's own actions) at the steps before it left, in its acting context: how well
/// the checkpoint accounts for what the agent did (it acted by weights a few updates older).
/// The mean is `None` where the agent left at its first step.
fn own_actions(logits: &[Vec<f32>], episode: &protocol::Episode) -> (Option<f32>, usize) {
    let p: Vec<f32> = logits
        .iter()
        .zip(&episode.steps)
        .filter_map(|(l, s)| Some(policy::log_prob(l, discrete(&s.action)? as usize).exp()))
        .collect();
    let mean = (!p.is_empty()).then(|| p.iter().fold(0.0, |sum, q| sum + q) / p.len() as f32);
    (mean, p.iter().filter(|&&q| q < UNLIKELY).count())
}

/// An action the policy takes less often than this is one it did not choose.
const UNLIKELY: f32 = 0.05;

/// The policy's odds at the departures among `followed` (those that left their
/// demonstration with an action after u).
pub fn explain(
    trainer: &Trainer,
    env: &dyn Domain,
    rules: FollowRules,
    followed: &[FollowedEpisode],
) -> Vec<Explained> {
    let m = rules.m;
    let sl_step = rules.chunk_step();
    followed
        .iter()
        .filter_map(|f| {
            let d = &f.departure;
            let u = d.reached.filter(|_| !d.completed)?;
            let step = d.reached_at_step.map_or(0, |t| t + 1);
            let agent_action = discrete(&f.episode.steps.get(step)?.action)?;
            let demo_action = discrete(f.demo_actions.get(u)?)?;
            let (acting, chunk_start) = acting_context(f, rules, step);
            let sl_start = u / sl_step * sl_step;
            let demo_from_chunk = Context::along_demo(&f.demo, chunk_start.min(u), u, m);
            let on_demo = acting.since_reset() == demo_from_chunk.since_reset();
            let sl = Context::along_demo(&f.demo, sl_start, u, m);
            let along = logits_along(trainer, env, &[acting, demo_from_chunk, sl]);
            let (own_mean, own_unlikely) = own_actions(&along[0][..step], &f.episode);
            let logits: Vec<&Vec<f32>> = along.iter().map(|l| l.last().expect("a step")).collect();
            let read = |l: &[f32]| odds(l, demo_action, agent_action);
            Some(Explained {
                actor: f.episode.header.actor,
                env: f.episode.header.env,
                episode: f.episode.header.episode,
                weight_version: f.episode.header.weight_version,
                reached: u,
                step,
                chunk_start,
                sl_window_start: sl_start,
                on_demo_since_chunk_start: on_demo,
                own_actions_mean: own_mean,
                own_actions_unlikely: own_unlikely,
                demo_action,
                agent_action,
                acting: read(logits[0]),
                demo_from_chunk_start: read(logits[1]),
                sl_window: read(logits[2]),
            })
        })
        .collect()
}

/// Over every state of `demo`: how often the policy's most probable action is the
/// demonstration's, in SL's windows and at chunk starts.
pub fn demo_agreement(
    trainer: &Trainer,
    env: &dyn Domain,
    rules: FollowRules,
    demo: &[Embedding],
    actions: &[Action],
) -> DemoAgreement {
    let (m, sl_step) = (rules.m, rules.chunk_step());
    let states: Vec<(usize, u32)> = actions
        .iter()
        .enumerate()
        .filter_map(|(i, a)| Some((i, discrete(a)?)))
        .collect();
    let agree = |contexts: Vec<Context>| {
        logits_at_ends(trainer, env, &contexts)
            .iter()
            .zip(&states)
            .filter(|(l, (_, a))| odds(l, *a, *a).argmax == *a)
            .count()
    };
    let windows = states
        .iter()
        .map(|&(i, _)| Context::along_demo(demo, i / sl_step * sl_step, i, m))
        .collect();
    let starts = states
        .iter()
        .map(|&(i, _)| Context::along_demo(demo, i, i, m))
        .collect();
    DemoAgreement {
        states: states.len(),
        in_sl_windows: agree(windows),
        at_chunk_starts: agree(starts),
    }
}

/// Means over a group of departures.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OddsMeans {
    pub departures: usize,
    /// Mean π(demonstration's action): acting, the demonstration from the chunk start, SL's
    /// window.
    pub acting: f64,
    pub demo_from_chunk_start: f64,
    pub sl_window: f64,
    /// Departures whose most probable action, acting, is the demonstration's.
    pub acting_argmax_is_demo: usize,
    pub on_demo_since_chunk_start: usize,
    /// Departures whose chunk starts where SL's window does.
    pub chunk_is_sl_window: usize,
    /// The agent's own actions before it left: mean π (over the departures with such
    /// steps), and how many had π < 0.05.
    pub own_actions_mean: f64,
    pub own_actions_unlikely: usize,
}

/// [`OddsMeans`] over all departures and per u (most departures first).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub all: OddsMeans,
    pub by_u: Vec<(usize, OddsMeans)>,
}

fn means<'a>(group: impl Iterator<Item = &'a Explained> + Clone) -> OddsMeans {
    let n = group.clone().count();
    let mean = |f: fn(&Explained) -> f32| {
        group.clone().map(|e| f(e) as f64).sum::<f64>() / n.max(1) as f64
    };
    OddsMeans {
        departures: n,
        acting: mean(|e| e.acting.demo),
        demo_from_chunk_start: mean(|e| e.demo_from_chunk_start.demo),
        sl_window: mean(|e| e.sl_window.demo),
        acting_argmax_is_demo: group
            .clone()
            .filter(|e| e.acting.argmax == e.demo_action)
            .count(),
        on_demo_since_chunk_start: group
            .clone()
            .filter(|e| e.on_demo_since_chunk_start)
            .count(),
        chunk_is_sl_window: group
            .clone()
            .filter(|e| e.chunk_start == e.sl_window_start)
            .count(),
        own_actions_mean: {
            let own: Vec<f64> = group
                .clone()
                .filter_map(|e| e.own_actions_mean)
                .map(f64::from)
                .collect();
            own.iter().sum::<f64>() / own.len().max(1) as f64
        },
        own_actions_unlikely: group.map(|e| e.own_actions_unlikely).sum(),
    }
}

pub fn summarize(explained: &[Explained]) -> Summary {
    let mut by_u: BTreeMap<usize, Vec<&Explained>> = BTreeMap::new();
    for e in explained {
        by_u.entry(e.reached).or_default().push(e);
    }
    let mut by_u: Vec<(usize, OddsMeans)> = by_u
        .into_iter()
        .map(|(u, group)| (u, means(group.into_iter())))
        .collect();
    by_u.sort_by(|a, b| b.1.departures.cmp(&a.1.departures).then(a.0.cmp(&b.0)));
    Summary {
        all: means(explained.iter()),
        by_u,
    }
}

/// The summary for people: the whole demonstration, all departures, then the most frequent
/// places (at most `rows`).
pub fn text(summary: &Summary, agreement: Option<&DemoAgreement>, rows: usize) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    if let Some(a) = agreement {
        let _ = writeln!(
            out,
            "the best trajectory's {} actions: the policy's most probable in {} of them in SL's windows, in {} with a chunk starting at the state",
            a.states, a.in_sl_windows, a.at_chunk_starts
        );
    }
    let row = |out: &mut String, label: &str, g: &OddsMeans| {
        let _ = writeln!(
            out,
            "{label:>6} {:>10} {:>8.3} {:>12.3} {:>9.3} {:>14} {:>10} {:>10} {:>10.3} {:>8}",
            g.departures,
            g.acting,
            g.demo_from_chunk_start,
            g.sl_window,
            g.acting_argmax_is_demo,
            g.on_demo_since_chunk_start,
            g.chunk_is_sl_window,
            g.own_actions_mean,
            g.own_actions_unlikely
        );
    };
    let _ = writeln!(
        out,
        "π(the demonstration's action) at e^g_u, where the episode left: acting; the same chunk over the demonstration's states; SL's window"
    );
    let _ = writeln!(
        out,
        "{:>6} {:>10} {:>8} {:>12} {:>9} {:>14} {:>10} {:>10}",
        "u",
        "departures",
        "acting",
        "demo, chunk",
        "SL window",
        "argmax = demo",
        "on demo",
        "chunk = SL"
    );
    row(&mut out, "all", &summary.all);
    for (u, g) in summary.by_u.iter().take(rows) {
        row(&mut out, &u.to_string(), g);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use buffer_service::buffer::TrajectoryBuffer;
    use buffer_service::departures::{Replay, follow_kept};
    use experiment::config::UncoveredStartDemo;
    use experiment::follow::{AfterDemo, DemoMatch, RewardShaping};
    use policy::{Inference, PpoHyper};
    use protocol::{DemoMode, Episode, EpisodeHeader, Step};

    const RULES: FollowRules = FollowRules {
        delta_t: 2,
        m: 4,
        imitation_reward: 0.1,
        shaping: RewardShaping::Clip2,
        after_demo: AfterDemo::Random,
        demo_match: DemoMatch::Farthest,
        restart_on_return: false,
    };

    fn cell(x: i32, y: i32) -> Embedding {
        Embedding::new(&[x, y, 0]).unwrap()
    }

    fn episode(start: Embedding, path: &[Embedding], action: u32) -> Episode {
        Episode {
            header: EpisodeHeader {
                demo_target: None,
                demo_mode: DemoMode::Imitate,
                ..EpisodeHeader::default()
            },
            start,
            steps: path
                .iter()
                .map(|&embedding| Step {
                    action: Action::Discrete(action),
                    reward: 0.0,
                    embedding,
                })
                .collect(),
        }
    }

    /// A demonstration along row 5 of Key-Door-Treasure (action 3 throughout) in a buffer,
    /// and a trainer with fresh weights.
    fn setup() -> (Box<dyn Domain>, Trainer, TrajectoryBuffer, Vec<Embedding>) {
        let env = envs::make_domain("key-door-treasure", None).unwrap();
        let mut pc = PolicyConfig::categorical(env.feature_dim(), 4);
        pc.demo_len = RULES.m + 1;
        let trainer = Trainer::new(&pc, 7, PpoHyper::default());
        let demo: Vec<Embedding> = (1..=12).map(|x| cell(x, 5)).collect();
        let mut buffer = TrajectoryBuffer::new();
        buffer.update(&episode(demo[0], &demo[1..], 3));
        (env, trainer, buffer, demo)
    }

    fn followed(
        buffer: &TrajectoryBuffer,
        demo: &[Embedding],
        path: &[Embedding],
    ) -> FollowedEpisode {
        let mut ep = episode(demo[0], path, 1);
        ep.header.demo_target = demo.last().copied();
        follow_kept(
            buffer,
            &ep,
            Replay {
                rules: RULES,
                trained_envs: 1,
                uncovered_start_demo: UncoveredStartDemo::Entry,
            },
        )
        .unwrap()
    }

    /// The actor's own computation: the inference network stepped along the episode, the
    /// GRU reset at the start and at each chunk switch; its π at `step`.
    fn actors_probabilities(
        trainer: &Trainer,
        env: &dyn Domain,
        f: &FollowedEpisode,
        step: usize,
    ) -> Vec<f32> {
        let inference = Inference::from_weights(&trainer.weights()).unwrap();
        let c = *inference.config();
        let mut follower = DemoFollower::new(f.demo.clone(), &f.episode.start, RULES);
        let encode = |follower: &DemoFollower| {
            let mut chunk = vec![0.0; c.demo_len * c.feature_dim];
            for (row, e) in follower.chunk().enumerate() {
                if let Some(e) = e {
                    env.features(
                        e,
                        &mut chunk[row * c.feature_dim..(row + 1) * c.feature_dim],
                    );
                }
            }
            inference.encode_demo(&chunk, 1)
        };
        let mut demo = encode(&follower);
        let mut h = vec![0.0; c.hidden];
        let mut x = vec![0.0; c.feature_dim];
        for k in 0..=step {
            let e = if k == 0 {
                f.episode.start
            } else {
                f.episode.steps[k - 1].embedding
            };
            env.features(&e, &mut x);
            let out = inference.step(&demo, &h, &x, 1);
            if k == step {
                return (0..out.policy.len())
                    .map(|a| policy::log_prob(&out.policy, a).exp())
                    .collect();
            }
            h = out.h;
            let s = &f.episode.steps[k];
            if follower.observe(&s.embedding, s.reward).chunk_switched {
                demo = encode(&follower);
                h.fill(0.0);
            }
        }
        unreachable!()
    }

    #[test]
    fn acting_odds_are_those_the_actor_computed() {
        let (env, trainer, buffer, demo) = setup();
        // Along the demonstration to e^g_7 (a chunk switch at 2, then at 4 and 6), then off
        // it, taking action 1 where the demonstration takes 3.
        let mut path = demo[1..=7].to_vec();
        path.push(cell(8, 6));
        let f = followed(&buffer, &demo, &path);
        let explained = explain(&trainer, env.as_ref(), RULES, std::slice::from_ref(&f));
        assert_eq!(explained.len(), 1);
        let e = &explained[0];
        assert_eq!(
            (e.reached, e.step, e.demo_action, e.agent_action),
            (7, 7, 3, 1)
        );
        assert_eq!((e.chunk_start, e.sl_window_start), (6, 6));
        assert!(e.on_demo_since_chunk_start);
        let p = actors_probabilities(&trainer, env.as_ref(), &f, 7);
        assert!(
            (e.acting.demo - p[3]).abs() < 1e-4,
            "{} vs {}",
            e.acting.demo,
            p[3]
        );
        assert!((e.acting.agent - p[1]).abs() < 1e-4);
        // The agent's own actions (1 throughout) before it left, as the actor saw them.
        let own: f32 = (0..7)
            .map(|k| actors_probabilities(&trainer, env.as_ref(), &f, k)[1])
            .sum::<f32>()
            / 7.0;
        let read = e.own_actions_mean.unwrap();
        assert!((read - own).abs() < 1e-4, "{read} vs {own}");
        // The same inputs in the other two contexts.
        assert_eq!(e.acting, e.demo_from_chunk_start);
        assert_eq!(e.acting, e.sl_window);
    }

    #[test]
    fn a_detour_inside_the_chunk_is_seen_in_the_acting_context_only() {
        let (env, trainer, buffer, demo) = setup();
        // e^g_1, off the row, then e^g_3 (a skip of e^g_2: u 1 → 3, the chunk switches at
        // 3, off the multiples of m − Δt = 2), e^g_4, then back off the row.
        let path = [demo[1], cell(2, 6), demo[3], demo[4], cell(5, 6)];
        let f = followed(&buffer, &demo, &path);
        let e = &explain(&trainer, env.as_ref(), RULES, std::slice::from_ref(&f))[0];
        assert_eq!(
            (e.reached, e.step, e.chunk_start, e.sl_window_start),
            (4, 4, 3, 4)
        );
        assert!(e.on_demo_since_chunk_start, "e^g_3, e^g_4 since the switch");
        let p = actors_probabilities(&trainer, env.as_ref(), &f, 4);
        assert!((e.acting.demo - p[3]).abs() < 1e-4);
        assert_eq!(e.acting, e.demo_from_chunk_start);
        assert_ne!(e.acting, e.sl_window, "another chunk start, another input");

        // Off the row inside the chunk: the agent's history is not the demonstration's.
        let path = [demo[1], demo[2], cell(3, 6), demo[3], cell(4, 6)];
        let f = followed(&buffer, &demo, &path);
        let e = &explain(&trainer, env.as_ref(), RULES, std::slice::from_ref(&f))[0];
        assert_eq!((e.reached, e.step, e.chunk_start), (3, 4, 2));
        assert!(!e.on_demo_since_chunk_start);
        let p = actors_probabilities(&trainer, env.as_ref(), &f, 4);
        assert!((e.acting.demo - p[3]).abs() < 1e-4);
        assert_ne!(e.acting, e.demo_from_chunk_start);
        let summary = summarize(std::slice::from_ref(e));
        assert_eq!(summary.all.departures, 1);
        assert_eq!(summary.all.on_demo_since_chunk_start, 0);
        assert_eq!(summary.by_u[0].0, 3);
    }

    #[test]
    fn agreement_over_the_demonstration_counts_its_states() {
        let (env, trainer, buffer, demo) = setup();
        let entry = buffer.entry_index(demo.last().unwrap()).unwrap();
        let actions: Vec<Action> = buffer
            .trajectory(entry)
            .1
            .iter()
            .map(|s| s.action)
            .collect();
        let a = demo_agreement(&trainer, env.as_ref(), RULES, &demo, &actions);
        assert_eq!(a.states, 11);
        assert!(a.in_sl_windows <= 11 && a.at_chunk_starts <= 11);
        // At a multiple of m − Δt both contexts are the same: the counts differ by at most
        // the other states.
        assert!(a.in_sl_windows.abs_diff(a.at_chunk_starts) <= 5);
    }

    #[test]
    fn policies_it_cannot_read_are_named() {
        let with_frames = PolicyConfig::categorical(4, 4).with_observation(policy::Observation {
            channels: 4,
            height: 84,
            width: 84,
        });
        let err = check_policy(&with_frames).unwrap_err();
        assert!(err.contains("frames"), "{err}");
        let err = check_policy(&PolicyConfig::gaussian(4, 2)).unwrap_err();
        assert!(err.contains("Gaussian"), "{err}");
        assert!(check_policy(&PolicyConfig::categorical(4, 4)).is_ok());
    }
}
