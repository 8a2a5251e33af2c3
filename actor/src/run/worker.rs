//! The actor process (DESIGN §5): K envs stepped in lockstep with one batched forward pass
//! per step, demonstrations from the buffer at every episode start, Eq. 1's reward,
//! episodes to the buffer, one rollout per round to the learner, newest weights between
//! rounds.

use super::follower::{FollowRules, RewardShaping};
use super::link::BufferLink;
use super::outbox::Outbox;
use super::slot::{Mode, Slot};
use envs::{ActionSpace, make_env};
use experiment::config::ExperimentConfig;
use experiment::seed::{self, stream};
use policy::Inference;
use protocol::ipc::{Endpoint, WeightsSubscriber};
use protocol::{Action, DemoMode, Embedding, EpisodeHeader, Rollout, RunId};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

/// How long a message to the buffer or the learner may take before the actor gives up.
const IPC_TIMEOUT: Duration = Duration::from_secs(60);
/// How long an actor waits for the learner's first weights.
const FIRST_WEIGHTS_TIMEOUT: Duration = Duration::from_secs(300);

/// Runs actor `actor_id` of `run` until a termination signal. With `outbox`, finished
/// episodes are also kept in that file until the buffer has them on disk, so a restarted
/// actor sends what it had not had confirmed.
pub fn run_actor(
    run: &RunId,
    config: &ExperimentConfig,
    actor_id: u32,
    outbox: Option<&std::path::Path>,
) -> Result<(), String> {
    let endpoint = Endpoint::join(run, &format!("actor-{actor_id}")).map_err(|e| e.to_string())?;
    let sync = config.run.sync;
    let outbox = Outbox::open(outbox, config.actors.outbox_episodes)?;
    let Some((mut buffer, next_episodes)) =
        BufferLink::connect(&endpoint, actor_id, outbox, sync.then_some(IPC_TIMEOUT))?
    else {
        return Ok(());
    };
    let mut rollouts = endpoint.rollout_sender().map_err(|e| e.to_string())?;
    let weights = endpoint.weights_subscriber().map_err(|e| e.to_string())?;

    let k = config.actors.envs;
    let t_len = config.actors.rollout_len;
    let rules = FollowRules {
        delta_t: config.dtsil.delta_t,
        m: config.dtsil.demo_len,
        imitation_reward: config.dtsil.imitation_reward,
        shaping: RewardShaping::Clip2,
    };
    let imitates = config.run.algo.imitates();

    let (mut inference, mut version, mut incarnation) =
        match wait_for_weights(&endpoint, &weights, None, None, FIRST_WEIGHTS_TIMEOUT)? {
            Some(w) => (
                Inference::from_weights(&w.bytes).map_err(|e| e.to_string())?,
                w.version,
                w.incarnation,
            ),
            None => return Ok(()),
        };
    // The staleness bound counts rounds and updates from where this actor and this learner
    // met: a resumed learner, or one that has run for a while before a restarted actor
    // joins, is already past update 0.
    let mut met = (0u64, version);
    let policy_config = *inference.config();
    let hidden = policy_config.hidden;
    let encoding_len = policy_config.demo_encoding_len();

    let mut slots = Vec::with_capacity(k);
    for env_index in 0..k {
        let env = make_env(
            &config.env.name,
            config.env.map.as_deref(),
            config.env.warmup,
        )
        .map_err(|e| e.to_string())?;
        // A restarted actor goes on from its next episode with fresh draws, not the ones
        // its first start made.
        let first_episode = next_episodes.get(&(env_index as u32)).copied().unwrap_or(0);
        let seed = seed::derive(
            config.run.seed,
            &[
                stream::ENV,
                actor_id as u64,
                env_index as u64,
                first_episode,
            ],
        );
        slots.push(Slot {
            env,
            rng: ChaCha8Rng::seed_from_u64(seed),
            follower: super::follower::DemoFollower::new(Vec::new(), rules),
            demo_mode: DemoMode::None,
            mode: Mode::Policy,
            chunk_features: Vec::new(),
            demo_encoding: vec![0.0; encoding_len],
            needs_encoding: true,
            h: vec![0.0; hidden],
            reset_next: true,
            episode: protocol::Episode {
                header: EpisodeHeader::default(),
                start: Embedding::default(),
                steps: Vec::new(),
            },
            episodes_done: first_episode,
            last_demo: None,
            segment: Default::default(),
            segment_chunk: None,
        });
    }
    let feature_dim = slots[0].env.feature_dim();
    if feature_dim != policy_config.feature_dim {
        return Err(format!(
            "the learner's policy expects {} features per embedding but env {} gives {feature_dim}: start the learner with the same config",
            policy_config.feature_dim, config.env.name
        ));
    }
    let n_actions = match slots[0].env.action_space() {
        ActionSpace::Discrete { n } => n,
        ActionSpace::Continuous { .. } => {
            return Err(format!(
                "env {} has continuous actions; this actor drives discrete ones",
                config.env.name
            ));
        }
    };

    let mut round: u64 = 0;
    for (env_index, slot) in slots.iter_mut().enumerate() {
        let demo = next_demo(&mut buffer, slot, imitates)?;
        let header = header(actor_id, env_index, slot.episodes_done);
        let reset_seed = slot.rng.random();
        slot.begin_episode(reset_seed, demo, rules, header, feature_dim);
        slot.next_segment(env_index as u32);
    }

    let mut x = vec![0.0f32; k * feature_dim];
    let mut h = vec![0.0f32; k * hidden];
    let mut demo = vec![0.0f32; k * encoding_len];
    let mut out = policy::StepOutput::default();
    let started = Instant::now();
    let mut env_steps: u64 = 0;
    tracing::info!(
        "actor {actor_id} of run '{run}': {k} envs of {}, rounds of {t_len} steps, {}",
        config.env.name,
        if sync { "sync" } else { "async" }
    );

    'acting: while endpoint.is_running() {
        let episode_round = sync.then_some(round);
        for _ in 0..t_len {
            encode_pending(&inference, &mut slots, feature_dim);
            gather(&slots, feature_dim, hidden, &mut x, &mut h, &mut demo);
            inference.step_into(&demo, &h, &x, k, &mut out);
            for (i, slot) in slots.iter_mut().enumerate() {
                let logits = &out.logits[i * n_actions as usize..(i + 1) * n_actions as usize];
                let (action, log_prob) = match slot.mode {
                    Mode::Policy => sample_categorical(logits, &mut slot.rng),
                    Mode::Random => (slot.rng.random_range(0..n_actions), 0.0),
                };
                let embedding = slot.env.embedding();
                let transition = slot
                    .env
                    .step(Action::Discrete(action))
                    .map_err(|e| format!("env {i}: {e}"))?;
                env_steps += 1;
                slot.record_step(
                    Action::Discrete(action),
                    transition.reward,
                    transition.embedding,
                );
                if slot.mode == Mode::Policy {
                    let chunk = slot.chunk_index();
                    let followed = slot
                        .follower
                        .observe(&transition.embedding, transition.reward);
                    // The baselines have no demonstration: their reward is f(r_t) alone.
                    let reward = if imitates {
                        followed.reward
                    } else {
                        rules.shaping.apply(transition.reward)
                    };
                    let seg = &mut slot.segment;
                    // x holds the features of e_t, the state this action was taken in.
                    seg.features
                        .extend_from_slice(&x[i * feature_dim..(i + 1) * feature_dim]);
                    seg.embeddings.push(embedding);
                    seg.chunk.push(chunk);
                    seg.reset.push(slot.reset_next);
                    seg.actions.push(action);
                    seg.log_probs.push(log_prob);
                    seg.values.push(out.values[i]);
                    seg.rewards.push(reward);
                    seg.dones.push(transition.done || followed.completed);
                    slot.h.copy_from_slice(&out.h[i * hidden..(i + 1) * hidden]);
                    slot.reset_next = false;
                    if followed.completed {
                        slot.mode = Mode::Random;
                    } else if followed.chunk_switched {
                        slot.load_chunk(feature_dim);
                    }
                }
                if transition.done {
                    let episode = slot.finish_episode(version, episode_round);
                    if !buffer.finish(&episode)? {
                        break 'acting;
                    }
                    let demo = next_demo(&mut buffer, slot, imitates)?;
                    let header = header(actor_id, i, slot.episodes_done);
                    let reset_seed = slot.rng.random();
                    slot.begin_episode(reset_seed, demo, rules, header, feature_dim);
                }
            }
        }

        // Bootstrap values: V of each env's state after its last step, by the weights that
        // acted (before any newer ones are picked up).
        encode_pending(&inference, &mut slots, feature_dim);
        gather(&slots, feature_dim, hidden, &mut x, &mut h, &mut demo);
        inference.step_into(&demo, &h, &x, k, &mut out);
        let mut segments = Vec::with_capacity(k);
        for (i, slot) in slots.iter_mut().enumerate() {
            let last_done = slot.segment.dones.last().copied().unwrap_or(true);
            slot.segment.bootstrap_value = if last_done || slot.mode == Mode::Random {
                0.0
            } else {
                out.values[i]
            };
            segments.push(slot.next_segment(i as u32));
        }
        if sync {
            // Every episode of this round must be in the buffer before the learner commits
            // the round.
            buffer.flush(IPC_TIMEOUT)?;
        }
        buffer.check_in()?;
        let rollout = Rollout {
            actor: actor_id,
            round,
            weight_version: version,
            env_steps: (k * t_len) as u64,
            segments,
        };
        match rollouts.send(&rollout, IPC_TIMEOUT) {
            Ok(()) => {}
            Err(protocol::IpcError::Terminated) => break,
            Err(e) => return Err(e.to_string()),
        }
        round += 1;

        let wanted = if sync {
            Some(round)
        } else {
            staleness_bound(config, round - met.0).map(|updates| met.1 + updates)
        }
        // Weights already loaded may be new enough: no new version will come for them.
        .filter(|&v| v > version);
        let timeout = if wanted.is_some() {
            IPC_TIMEOUT * 10
        } else {
            Duration::ZERO
        };
        match wait_for_weights(&endpoint, &weights, Some(incarnation), wanted, timeout)? {
            Some(w) if w.version > version || w.incarnation != incarnation => {
                if w.incarnation != incarnation {
                    // The learner restarted from a checkpoint: its versions count from there.
                    tracing::info!(
                        "the learner restarted: weights version {} (held {version})",
                        w.version
                    );
                    incarnation = w.incarnation;
                    met = (round, w.version);
                }
                inference
                    .load_weights(&w.bytes)
                    .map_err(|e| e.to_string())?;
                version = w.version;
                // A chunk's encoding is part of the policy: the old weights' encodings would
                // make the actor act by a policy the learner never computes.
                for slot in &mut slots {
                    slot.needs_encoding = true;
                }
            }
            Some(_) => {}
            None if wanted.is_some() => break,
            None => {}
        }
    }
    // Episodes the buffer has not confirmed are sent again by the next start (from the
    // outbox file), or lost with the process when there is none.
    let unconfirmed = buffer.drain(Duration::from_secs(10));
    if unconfirmed > 0 {
        tracing::warn!("actor {actor_id} stops with {unconfirmed} episodes unconfirmed");
    }
    let secs = started.elapsed().as_secs_f64();
    let finished: Vec<u64> = slots.iter().map(|s| s.episodes_done).collect();
    tracing::info!(
        "actor {actor_id} stopped after {round} rounds, {env_steps} env steps ({:.0} steps/s); episodes finished per env (over all its starts): {finished:?}",
        env_steps as f64 / secs.max(1e-9)
    );
    Ok(())
}

/// Async mode's bounded staleness: before round `next_round`, the weights must have seen
/// the updates that all rounds up to `next_round − max_rounds_ahead` of every actor feed
/// (`batch_segments` segments per update, `envs` per round and actor). `None` when no wait
/// is needed yet.
fn staleness_bound(config: &ExperimentConfig, next_round: u64) -> Option<u64> {
    let ahead = config.actors.max_rounds_ahead as u64;
    let rounds = next_round.checked_sub(ahead)?;
    let segments = rounds * (config.actors.count * config.actors.envs) as u64;
    let updates = segments / config.ppo.batch_segments as u64;
    (updates > 0).then_some(updates)
}

fn header(actor: u32, env: usize, episode: u64) -> EpisodeHeader {
    EpisodeHeader {
        actor,
        env: env as u32,
        episode,
        ..EpisodeHeader::default()
    }
}

/// Alg. 3 through the buffer service: a demonstration for the slot's next episode, drawn
/// with a seed from the slot's own RNG so the draw is reproducible; while the buffer is
/// away, the slot's last one again. The baselines (`imitates` false) follow none.
fn next_demo(
    buffer: &mut BufferLink,
    slot: &mut Slot,
    imitates: bool,
) -> Result<Option<(DemoMode, Vec<Embedding>)>, String> {
    if !imitates {
        return Ok(None);
    }
    let seed: u64 = slot.rng.random();
    if let Some(demo) = buffer.demo(seed)? {
        slot.last_demo = demo.map(|d| (d.mode, d.embeddings));
    }
    Ok(slot.last_demo.clone())
}

/// Waits for weights: any (when `at_least` is None and `timeout` is zero, just looks), or
/// at least version `at_least`, or any of a learner other than `incarnation` (restarted).
/// `None` when a termination signal came first.
fn wait_for_weights(
    endpoint: &Endpoint,
    weights: &WeightsSubscriber,
    incarnation: Option<u64>,
    at_least: Option<u64>,
    timeout: Duration,
) -> Result<Option<protocol::Weights>, String> {
    let started = Instant::now();
    let mut newest: Option<protocol::Weights> = None;
    loop {
        if let Some(w) = weights.latest().map_err(|e| e.to_string())? {
            newest = Some(w);
        }
        let enough = match (&newest, at_least) {
            (Some(w), _) if incarnation.is_some_and(|i| i != w.incarnation) => true,
            (Some(w), Some(v)) => w.version >= v,
            (Some(_), None) => true,
            (None, _) => false,
        };
        if enough || (timeout.is_zero() && at_least.is_none()) {
            return Ok(newest);
        }
        if started.elapsed() >= timeout {
            return Err(format!(
                "no weights{} from the learner within {timeout:?}: is dtsil-learner running for this run?",
                at_least.map_or(String::new(), |v| format!(" of version {v}"))
            ));
        }
        if !endpoint.sleep_while_running(Duration::from_millis(1)) {
            return Ok(None);
        }
    }
}

/// Encodes, in one batched call, every slot whose chunk changed.
fn encode_pending(inference: &Inference, slots: &mut [Slot], feature_dim: usize) {
    let pending: Vec<usize> = (0..slots.len())
        .filter(|&i| slots[i].needs_encoding)
        .collect();
    if pending.is_empty() {
        return;
    }
    let chunk_len = inference.config().demo_len * feature_dim;
    let mut chunks = Vec::with_capacity(pending.len() * chunk_len);
    for &i in &pending {
        chunks.extend_from_slice(&slots[i].chunk_features);
    }
    let encoded = inference.encode_demo(&chunks, pending.len());
    let len = inference.config().demo_encoding_len();
    for (n, &i) in pending.iter().enumerate() {
        slots[i]
            .demo_encoding
            .copy_from_slice(&encoded[n * len..(n + 1) * len]);
        slots[i].needs_encoding = false;
    }
}

/// Lays the slots' inputs out as the batched forward pass wants them.
fn gather(
    slots: &[Slot],
    feature_dim: usize,
    hidden: usize,
    x: &mut [f32],
    h: &mut [f32],
    demo: &mut [f32],
) {
    let encoding_len = slots[0].demo_encoding.len();
    for (i, slot) in slots.iter().enumerate() {
        slot.env.features(
            &slot.env.embedding(),
            &mut x[i * feature_dim..(i + 1) * feature_dim],
        );
        let hi = &mut h[i * hidden..(i + 1) * hidden];
        if slot.reset_next {
            hi.fill(0.0);
        } else {
            hi.copy_from_slice(&slot.h);
        }
        demo[i * encoding_len..(i + 1) * encoding_len].copy_from_slice(&slot.demo_encoding);
    }
}

/// Draws an action from softmax(logits); returns it with its log-probability.
pub fn sample_categorical(logits: &[f32], rng: &mut ChaCha8Rng) -> (u32, f32) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f32 = logits.iter().map(|l| (l - max).exp()).sum();
    let mut u = rng.random::<f32>() * sum;
    let mut chosen = logits.len() - 1;
    for (a, l) in logits.iter().enumerate() {
        let p = (l - max).exp();
        if u < p {
            chosen = a;
            break;
        }
        u -= p;
    }
    (chosen as u32, policy::log_prob(logits, chosen))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actors_run_at_most_the_allowed_rounds_ahead() {
        let mut config = ExperimentConfig::default();
        config.actors.count = 2;
        config.actors.envs = 16;
        config.ppo.batch_segments = 32;
        config.actors.max_rounds_ahead = 2;
        // One update per round of both actors: round r needs the updates of rounds < r − 1.
        assert_eq!(staleness_bound(&config, 0), None);
        assert_eq!(staleness_bound(&config, 2), None);
        assert_eq!(staleness_bound(&config, 3), Some(1));
        assert_eq!(staleness_bound(&config, 10), Some(8));
        config.actors.count = 1;
        assert_eq!(staleness_bound(&config, 10), Some(4));
    }

    #[test]
    fn categorical_sampling_follows_the_softmax() {
        let logits = [0.0f32, (3.0f32).ln(), f32::NEG_INFINITY];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut counts = [0u32; 3];
        for _ in 0..40_000 {
            let (a, lp) = sample_categorical(&logits, &mut rng);
            counts[a as usize] += 1;
            let p = if a == 0 { 0.25f32 } else { 0.75 };
            assert!((lp - p.ln()).abs() < 1e-5);
        }
        assert_eq!(counts[2], 0);
        assert!((9_500..10_500).contains(&counts[0]), "{counts:?}");
    }
}
