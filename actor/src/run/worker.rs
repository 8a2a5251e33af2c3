//! The actor process (docs/design.md §4): K envs stepped in lockstep with one batched forward
//! pass per step, demonstrations from the buffer at every episode start, Eq. 1's reward,
//! episodes to the buffer, one rollout per round to the learner, newest weights between
//! rounds.
//!
//! [`run_actor`] is [`Actor::setup`], then [`Actor::round`] until a signal, then
//! [`Actor::stop`]; a round is `rollout_len` calls of [`Actor::step`].

use super::error::ActorError;
use super::inputs::{BatchInputs, draw_action};
use super::link::{BufferLink, DemoReply, Flow};
use super::outbox::{Outbox, RESEND_AFTER};
use super::slot::{Mode, Slot};
use super::weights::{staleness_bound, wait_for_weights};
use envs::{ActionSpace, EnvFiles, make_env_from};
use experiment::config::ExperimentConfig;
use experiment::follow::FollowRules;
use experiment::seed::{self, stream};
use ipc::{Endpoint, FramesSender, IpcError, RolloutSender, WeightsSubscriber};
use policy::Inference;
use protocol::{EpisodeFrames, EpisodeHeader, Rollout, RunId, SitOut};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

/// How long a message to the buffer or the learner may take before the actor gives up.
const IPC_TIMEOUT: Duration = Duration::from_secs(60);
/// How long an episode's frames may wait for room at the buffer service before they are
/// dropped (the episode is kept without them).
const FRAMES_TIMEOUT: Duration = Duration::from_millis(500);
/// How long an actor waits for the learner's first weights.
const FIRST_WEIGHTS_TIMEOUT: Duration = Duration::from_secs(300);
/// Async mode: how long an actor waits at the staleness bound before it meets the learner
/// again where both are. Rollouts lost on the way (a bridge killed, a link cut) never feed
/// an update, so the updates the bound counts on may never come; far longer than an update
/// takes, so only a learner short of rollouts is met again.
const RESYNC_AFTER: Duration = Duration::from_secs(60);

/// Runs actor `actor_id` of `run` until a termination signal. With `outbox`, finished
/// episodes are also kept in that file until the buffer has them on disk, so a restarted
/// actor sends what it had not had confirmed.
pub fn run_actor(
    run: &RunId,
    config: &ExperimentConfig,
    actor_id: u32,
    host: &str,
    outbox: Option<&std::path::Path>,
) -> Result<(), ActorError> {
    let endpoint = Endpoint::join(run, &format!("actor-{actor_id}"))?;
    let Some(mut actor) = Actor::setup(&endpoint, config, actor_id, host, outbox)? else {
        return Ok(());
    };
    tracing::info!(
        "actor {actor_id} of run '{run}': {} envs of {}, rounds of {} steps, {}",
        config.actors.envs,
        config.env.name,
        config.actors.rollout_len,
        if config.run.sync { "sync" } else { "async" }
    );
    while endpoint.is_running() && actor.round()? == Flow::Continue {}
    actor.stop();
    Ok(())
}

/// The weights an actor acts by.
struct ActingPolicy {
    inference: Inference,
    version: u64,
    /// The learner start that published them.
    incarnation: u64,
    /// (round, version) where this actor and this learner met: the staleness bound counts
    /// rounds and updates from there, since a resumed learner, or one that has run for a
    /// while before a restarted actor joins, is already past update 0.
    met: (u64, u64),
}

/// One actor process: its envs, its links to the buffer service and the learner, and the
/// policy it acts by.
pub struct Actor<'a> {
    endpoint: &'a Endpoint,
    config: &'a ExperimentConfig,
    id: u32,
    buffer: BufferLink<'a>,
    rollouts: RolloutSender<'a>,
    /// Where a pixel env's episodes' frames go.
    frames: Option<FramesSender<'a>>,
    weights: WeightsSubscriber,
    policy: ActingPolicy,
    slots: Vec<Slot>,
    inputs: BatchInputs,
    rules: FollowRules,
    imitates: bool,
    /// The first `trained_envs` envs' segments go to the learner; the rest feed the buffer.
    trained_envs: usize,
    feature_dim: usize,
    action_space: ActionSpace,
    round: u64,
    env_steps: u64,
    started: Instant,
}

impl<'a> Actor<'a> {
    /// Connects to the buffer service (and learns where each env's episodes go on), waits
    /// for the learner's first weights, makes the envs and starts their first episodes.
    /// `None` when a termination signal came first.
    pub fn setup(
        endpoint: &'a Endpoint,
        config: &'a ExperimentConfig,
        id: u32,
        host: &str,
        outbox: Option<&std::path::Path>,
    ) -> Result<Option<Self>, ActorError> {
        let sync = config.run.sync;
        let outbox = Outbox::open(outbox, config.actors.outbox_episodes)?
            .resending_after((!config.run.sync).then_some(RESEND_AFTER));
        let Some((buffer, next_episodes)) =
            BufferLink::connect(endpoint, id, host, outbox, sync.then_some(IPC_TIMEOUT))?
        else {
            return Ok(None);
        };
        let rollouts = endpoint.rollout_sender()?;
        let weights = endpoint.weights_subscriber()?;
        let Some(first) = wait_for_weights(endpoint, &weights, None, None, FIRST_WEIGHTS_TIMEOUT)?
        else {
            return Ok(None);
        };
        let policy = ActingPolicy {
            inference: Inference::from_weights(&first.bytes)?,
            version: first.version,
            incarnation: first.incarnation,
            met: (0, first.version),
        };
        let policy_config = *policy.inference.config();
        let rules = FollowRules::of(&config.dtsil);

        let k = config.actors.envs;
        let mut slots = Vec::with_capacity(k);
        for env_index in 0..k {
            let files = EnvFiles::from(config.env.files());
            let env = make_env_from(&config.env.name, files, config.env.warmup)?;
            // A restarted actor goes on from its next episode with fresh draws, not the
            // ones its first start made.
            let first_episode = next_episodes.get(&(env_index as u32)).copied().unwrap_or(0);
            let seed = seed::derive(
                config.run.seed,
                &[stream::ENV, id as u64, env_index as u64, first_episode],
            );
            slots.push(Slot::new(
                env,
                ChaCha8Rng::seed_from_u64(seed),
                rules,
                policy_config.demo_encoding_len(),
                policy_config.hidden,
                first_episode,
            ));
        }
        let feature_dim = slots[0].env.feature_dim();
        if feature_dim != policy_config.feature_dim {
            return Err(ActorError::FeatureMismatch {
                expected: policy_config.feature_dim,
                found: feature_dim,
                env: config.env.name.clone(),
            });
        }
        let shape = slots[0].env.observation_shape();
        let reads = policy_config
            .observation
            .map(|o| [o.channels, o.height, o.width]);
        if shape != reads {
            return Err(ActorError::ObservationMismatch {
                expected: reads,
                found: shape,
                env: config.env.name.clone(),
            });
        }
        let action_space = slots[0].env.action_space();
        let fits = match (action_space, policy_config.head) {
            (ActionSpace::Discrete { n }, policy::Head::Categorical { n_actions }) => {
                n as usize == n_actions
            }
            (ActionSpace::Continuous { .. }, policy::Head::Gaussian { dims }) => {
                dims == protocol::CONTINUOUS_DIMS
            }
            _ => false,
        };
        if !fits {
            return Err(ActorError::HeadMismatch {
                head: policy_config.head,
                space: action_space,
                env: config.env.name.clone(),
            });
        }
        let frames = match shape {
            Some(_) => Some(endpoint.frames_sender()?),
            None => None,
        };
        let mut actor = Actor {
            endpoint,
            config,
            id,
            buffer,
            rollouts,
            frames,
            weights,
            policy,
            inputs: BatchInputs::new(
                k,
                feature_dim,
                policy_config.hidden,
                policy_config.demo_encoding_len(),
                policy_config.observation.map_or(0, |o| o.len()),
            ),
            slots,
            rules,
            imitates: config.run.algo.imitates(),
            trained_envs: config.actors.trained_envs(),
            feature_dim,
            action_space,
            round: 0,
            env_steps: 0,
            started: Instant::now(),
        };
        for env_index in 0..k {
            actor.begin_episode(env_index)?;
            actor.slots[env_index].next_segment(env_index as u32);
        }
        Ok(Some(actor))
    }

    /// Env `i`'s next episode: the seeded reset, then Alg. 3 through the buffer service for
    /// the start it gave, drawn with a seed from the slot's own RNG so the draw is
    /// reproducible (while the buffer is away, the slot's last demonstration again; the
    /// baselines follow none). The draw's seed is taken from the RNG before the reset's.
    /// An env the learner does not train on sits out the imitation draws
    /// `actors.untrained_envs_sit_out` names, until the next round.
    fn begin_episode(&mut self, i: usize) -> Result<(), ActorError> {
        let sit_out = if i >= self.trained_envs {
            self.config.actors.untrained_envs_sit_out
        } else {
            SitOut::Nothing
        };
        let slot = &mut self.slots[i];
        let demo_seed: Option<u64> = self.imitates.then(|| slot.rng.random());
        let reset_seed = slot.rng.random();
        let start = slot
            .reset(reset_seed)
            .map_err(|source| ActorError::Step { env: i, source })?;
        let demo = match demo_seed {
            Some(seed) => {
                match self.buffer.demo(seed, start, sit_out)? {
                    DemoReply::Drawn(d) => slot.last_demo = Some((d.mode, d.embeddings)),
                    DemoReply::Empty => slot.last_demo = None,
                    DemoReply::Away => {}
                    DemoReply::SitOut => {
                        slot.sitting_out = true;
                        return Ok(());
                    }
                }
                slot.last_demo.clone()
            }
            None => None,
        };
        slot.sitting_out = false;
        let header = EpisodeHeader {
            actor: self.id,
            env: i as u32,
            episode: slot.episodes_done,
            ..EpisodeHeader::default()
        };
        slot.begin_episode(start, demo, self.rules, header, self.feature_dim);
        Ok(())
    }

    /// One step of every acting env: one batched forward pass, an action per env (the
    /// policy's, or a random one after a completed demonstration), Eq. 1's reward, the
    /// rollout segment extended; a finished episode goes to the buffer and the next one
    /// begins.
    pub fn step(&mut self) -> Result<Flow, ActorError> {
        let episode_round = self.config.run.sync.then_some(self.round);
        let feature_dim = self.feature_dim;
        let inference = &self.policy.inference;
        let width = inference.config().n_actions();
        self.inputs.forward(inference, &mut self.slots, feature_dim);
        // Row r of the forward pass is env i's.
        for r in 0..self.inputs.rows.len() {
            let i = self.inputs.rows[r];
            let slot = &mut self.slots[i];
            let out = &self.inputs.out;
            let (action, log_prob) = draw_action(
                self.action_space,
                slot.mode,
                &out.policy[r * width..(r + 1) * width],
                self.policy.inference.log_std(),
                &mut slot.rng,
            );
            let embedding = slot.env.embedding();
            if let Some(frames) = &mut slot.episode_frames {
                frames.push(self.inputs.observation(r));
            }
            let transition = slot
                .env
                .step(action)
                .map_err(|source| ActorError::Step { env: i, source })?;
            self.env_steps += 1;
            slot.record_step(action, transition.reward, transition.embedding);
            if slot.mode == Mode::Policy {
                // Only a trained env's segment is kept (and its chunks numbered).
                let trained = i < self.trained_envs;
                let chunk = if trained { slot.chunk_index() } else { 0 };
                let followed = slot
                    .follower
                    .observe(&transition.embedding, transition.reward);
                // The baselines have no demonstration: their reward is f(r_t) alone.
                let reward = if self.imitates {
                    followed.reward
                } else {
                    self.rules.shaping.apply(transition.reward)
                };
                let hidden = slot.h.len();
                // Random actions after a completed demonstration are not the policy's: its
                // segment ends there. A policy that acts on is trained on to the episode's end.
                let hands_over = followed.completed && slot.follower.hands_over_to_random_actions();
                if trained {
                    let seg = &mut slot.segment;
                    // x holds the features of e_t, the state this action was taken in.
                    seg.features
                        .extend_from_slice(&self.inputs.x[r * feature_dim..(r + 1) * feature_dim]);
                    seg.embeddings.push(embedding);
                    if self.inputs.observation_len > 0 {
                        seg.frames.push(self.inputs.observation(r));
                    }
                    seg.chunk.push(chunk);
                    seg.reset.push(slot.reset_next);
                    seg.actions.push(action);
                    seg.log_probs.push(log_prob);
                    seg.values.push(out.values[r]);
                    seg.rewards.push(reward);
                    seg.dones.push(transition.done || hands_over);
                }
                slot.h.copy_from_slice(&out.h[r * hidden..(r + 1) * hidden]);
                slot.reset_next = false;
                if hands_over {
                    slot.mode = Mode::Random;
                } else if followed.chunk_switched {
                    slot.load_chunk(feature_dim);
                }
            }
            if transition.done {
                let episode = slot.finish_episode(self.policy.version, episode_round);
                if let (Some(packer), Some(sender)) = (&mut slot.episode_frames, &mut self.frames) {
                    let frames = EpisodeFrames {
                        actor: self.id,
                        env: i as u32,
                        episode: episode.header.episode,
                        frames: packer.take(),
                    };
                    // Best effort, and never in the episode's way: the episode goes to the
                    // outbox below whatever becomes of its frames.
                    if let Err(e) = sender.send(&frames, FRAMES_TIMEOUT) {
                        tracing::warn!(
                            "env {i}'s episode {} goes without its frames: {e}",
                            episode.header.episode
                        );
                    }
                }
                if self.buffer.finish(&episode)? == Flow::Stop {
                    return Ok(Flow::Stop);
                }
                self.begin_episode(i)?;
            }
        }
        Ok(Flow::Continue)
    }

    /// One round: `rollout_len` steps, bootstrap values by the weights that acted, the
    /// rollout to the learner, then the weights the next round must act by.
    pub fn round(&mut self) -> Result<Flow, ActorError> {
        // Envs that sat out draw again, in env order (reproducible in sync mode).
        for i in 0..self.slots.len() {
            if self.slots[i].sitting_out {
                self.begin_episode(i)?;
            }
        }
        let steps_before = self.env_steps;
        for _ in 0..self.config.actors.rollout_len {
            if self.step()? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
        // Bootstrap values: V of each env's state after its last step, by the weights that
        // acted (before any newer ones are picked up).
        self.inputs
            .forward(&self.policy.inference, &mut self.slots, self.feature_dim);
        // The other envs' segments stay empty (`step` keeps none): nothing to send or start.
        // The trained envs never sit out, so they are the first rows.
        let mut segments = Vec::with_capacity(self.trained_envs);
        for (i, slot) in self.slots.iter_mut().enumerate().take(self.trained_envs) {
            debug_assert_eq!(self.inputs.rows[i], i);
            let last_done = slot.segment.dones.last().copied().unwrap_or(true);
            slot.segment.bootstrap_value = if last_done || slot.mode == Mode::Random {
                0.0
            } else {
                self.inputs.out.values[i]
            };
            segments.push(slot.next_segment(i as u32));
        }
        if self.config.run.sync {
            // Every episode of this round must be in the buffer before the learner commits
            // the round.
            self.buffer.flush(IPC_TIMEOUT)?;
        }
        self.buffer.check_in()?;
        let rollout = Rollout {
            actor: self.id,
            round: self.round,
            weight_version: self.policy.version,
            env_steps: self.env_steps - steps_before,
            segments,
        };
        match self.rollouts.send(&rollout, IPC_TIMEOUT) {
            Ok(()) => {}
            Err(IpcError::Terminated) => return Ok(Flow::Stop),
            Err(e) => return Err(e.into()),
        }
        self.round += 1;
        self.pick_up_weights()
    }

    /// Sync mode waits for the weights of the update this round feeds; async mode for the
    /// staleness bound's, and otherwise takes newer weights if there are any.
    fn pick_up_weights(&mut self) -> Result<Flow, ActorError> {
        let policy = &mut self.policy;
        let mut wanted = if self.config.run.sync {
            Some(self.round)
        } else {
            staleness_bound(self.config, self.round - policy.met.0).map(|u| policy.met.1 + u)
        }
        // Weights already loaded may be new enough: no new version will come for them.
        .filter(|&v| v > policy.version);
        let sync = self.config.run.sync;
        let timeout = match (wanted, sync) {
            (None, _) => Duration::ZERO,
            (Some(_), true) => IPC_TIMEOUT * 10,
            (Some(_), false) => RESYNC_AFTER,
        };
        let incarnation = Some(policy.incarnation);
        let newest = match wait_for_weights(
            self.endpoint,
            &self.weights,
            incarnation,
            wanted,
            timeout,
        ) {
            Err(ActorError::NoWeights { version, .. }) if !sync => {
                tracing::warn!(
                    "actor {}: no weights of version {} within {} s (rollouts lost on the way?): meeting the learner again at round {}, version {}",
                    self.id,
                    version.unwrap_or(0),
                    RESYNC_AFTER.as_secs(),
                    self.round,
                    policy.version
                );
                policy.met = (self.round, policy.version);
                wanted = None;
                wait_for_weights(
                    self.endpoint,
                    &self.weights,
                    incarnation,
                    None,
                    Duration::ZERO,
                )?
            }
            other => other?,
        };
        match newest {
            Some(w) if w.version > policy.version || w.incarnation != policy.incarnation => {
                if w.incarnation != policy.incarnation {
                    // The learner restarted from a checkpoint: its versions count from there.
                    tracing::info!(
                        "the learner restarted: weights version {} (held {})",
                        w.version,
                        policy.version
                    );
                    policy.incarnation = w.incarnation;
                    policy.met = (self.round, w.version);
                }
                policy.inference.load_weights(&w.bytes)?;
                policy.version = w.version;
                // A chunk's encoding is part of the policy: the old weights' encodings would
                // make the actor act by a policy the learner never computes.
                for slot in &mut self.slots {
                    slot.needs_encoding = true;
                }
                Ok(Flow::Continue)
            }
            Some(_) => Ok(Flow::Continue),
            None if wanted.is_some() => Ok(Flow::Stop),
            None => Ok(Flow::Continue),
        }
    }

    /// Waits a little for the buffer to confirm the last episodes and says how far the
    /// actor got. Episodes the buffer has not confirmed are sent again by the next start
    /// (from the outbox file), or lost with the process when there is none.
    pub fn stop(mut self) {
        let unconfirmed = self.buffer.drain(Duration::from_secs(10));
        let id = self.id;
        if unconfirmed > 0 {
            tracing::warn!("actor {id} stops with {unconfirmed} episodes unconfirmed");
        }
        let secs = self.started.elapsed().as_secs_f64();
        let finished: Vec<u64> = self.slots.iter().map(|s| s.episodes_done).collect();
        tracing::info!(
            "actor {id} stopped after {} rounds, {} env steps ({:.0} steps/s); episodes finished per env (over all its starts): {finished:?}",
            self.round,
            self.env_steps,
            self.env_steps as f64 / secs.max(1e-9)
        );
    }
}
