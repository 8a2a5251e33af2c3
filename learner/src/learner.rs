//! The learner process (DESIGN §6): rollouts in, PPO (Eq. 2) + β·SL (Eq. 3) updates (or a
//! baseline's), weights out after every update, checkpoints, metrics.

use crate::batch::{self, Layout, Prepared};
use crate::checkpoint::{self, LearnerState};
use crate::schedule::BetaSchedule;
use crate::sil::{self, SilReplay};
use envs::{ActionSpace, Env, make_env};
use experiment::config::ExperimentConfig;
use experiment::seed::{self, stream};
use policy::{
    Objectives, PolicyConfig, PpoHyper, SequenceBatch, SilHyper, SilTargets, TrainStats, Trainer,
};
use protocol::ipc::{BufferClient, Endpoint, WeightsPublisher};
use protocol::metrics::{Metrics, MetricsLog};
use protocol::run_folder::{CHECKPOINT_FILE, METRICS_FILE};
use protocol::{
    BufferRequest, BufferResponse, Rollout, RolloutSegment, RunId, Stats, Weights, codec, framed,
};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const IPC_TIMEOUT: Duration = Duration::from_secs(60);
/// Async mode: how long a request to the buffer may take before the learner goes on without
/// it (SL batches left out, the last statistics reported) until the next update.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);

/// A segment waiting for an update, with the actor and the weight version that acted.
struct Queued {
    actor: u32,
    version: u64,
    segment: RolloutSegment,
}

pub struct Learner<'a> {
    config: ExperimentConfig,
    env: Box<dyn Env>,
    layout: Layout,
    trainer: Trainer,
    state: LearnerState,
    buffer: BufferClient<'a>,
    weights: WeightsPublisher,
    metrics: MetricsLog,
    run_dir: PathBuf,
    started: Instant,
    steps_at_start: Option<u64>,
    rejected_rollouts: u64,
    /// This start of the learner, sent with its weights (versions restart from a checkpoint).
    incarnation: u64,
    /// Async mode: since when the buffer service has not answered.
    buffer_away_since: Option<Instant>,
    /// The last statistics the buffer gave.
    last_stats: Stats,
    /// When the update in progress started.
    update_started: Instant,
    /// PPO+SIL's replay of past steps (`algo = "ppo-sil"` only).
    sil: Option<SilReplay>,
}

/// The policy shape a config implies (Appendix E with the env's sizes).
pub fn policy_config(config: &ExperimentConfig, env: &dyn Env) -> Result<PolicyConfig, String> {
    let n = match env.action_space() {
        ActionSpace::Discrete { n } => n as usize,
        ActionSpace::Continuous { .. } => {
            return Err(format!(
                "env {} has continuous actions: not supported by this learner",
                env.name()
            ));
        }
    };
    let mut pc = PolicyConfig::categorical(env.feature_dim(), n);
    pc.demo_len = config.dtsil.demo_len + 1;
    Ok(pc)
}

/// Runs the learner of `run` until a termination signal; `resume` continues from a
/// checkpoint.
pub fn run_learner(
    run: &RunId,
    config: ExperimentConfig,
    run_dir: &Path,
    resume: Option<&Path>,
) -> Result<(), String> {
    std::fs::create_dir_all(run_dir)
        .map_err(|e| format!("cannot create run folder {}: {e}", run_dir.display()))?;
    let env = make_env(
        &config.env.name,
        config.env.map.as_deref(),
        config.env.warmup,
    )
    .map_err(|e| e.to_string())?;
    let pc = policy_config(&config, env.as_ref())?;
    let hyper = PpoHyper {
        lr: config.ppo.lr,
        clip: config.ppo.clip,
        value_coef: config.ppo.value_coef,
        entropy_coef: config.ppo.entropy_coef,
        max_grad_norm: config.ppo.max_grad_norm,
    };
    let (mut trainer, state) = match resume {
        Some(path) => {
            let state = checkpoint::load(path)?;
            let trainer = Trainer::from_checkpoint(&state.trainer)
                .map_err(|e| format!("checkpoint {}: {e}", path.display()))?;
            if *trainer.config() != pc {
                return Err(format!(
                    "checkpoint {} holds a policy for another env or config ({:?}, this config needs {:?})",
                    path.display(),
                    trainer.config(),
                    pc
                ));
            }
            tracing::info!(
                "resumed from {} at update {}",
                path.display(),
                state.updates
            );
            (trainer, state)
        }
        None => {
            let seed = seed::derive(config.run.seed, &[stream::POLICY_INIT]);
            let state = LearnerState {
                trainer: Vec::new(),
                updates: 0,
                round: 0,
                beta: BetaSchedule {
                    start: config.dtsil.sl_beta_start,
                    end: config.dtsil.sl_beta_end,
                    threshold: config.dtsil.sl_accuracy_threshold,
                    switched: false,
                },
                steps_trained: 0,
                visits: Default::default(),
            };
            (Trainer::new(&pc, seed, hyper), state)
        }
    };

    trainer.set_shards(config.ppo.gradient_shards);
    trainer.set_sil(SilHyper {
        value_coef: config.sil.value_coef,
        max_advantage: config.sil.max_advantage,
    });
    let layout = Layout {
        feature_dim: pc.feature_dim,
        demo_len: pc.demo_len,
        hidden: pc.hidden,
    };
    let sil = config
        .run
        .algo
        .self_imitates()
        .then(|| open_replay(&config, &layout, resume));
    let endpoint = Endpoint::join(run, "learner").map_err(|e| e.to_string())?;
    let rollouts = endpoint.rollout_receiver().map_err(|e| e.to_string())?;
    let mut learner = Learner {
        layout,
        env,
        trainer,
        state,
        buffer: endpoint.buffer_client(false).map_err(|e| e.to_string())?,
        weights: endpoint.weights_publisher().map_err(|e| e.to_string())?,
        metrics: MetricsLog::open(&run_dir.join(METRICS_FILE)).map_err(|e| e.to_string())?,
        run_dir: run_dir.to_owned(),
        started: Instant::now(),
        steps_at_start: None,
        rejected_rollouts: 0,
        incarnation: protocol::run::incarnation(),
        buffer_away_since: None,
        update_started: Instant::now(),
        last_stats: Stats::default(),
        sil,
        config,
    };
    learner.publish()?;
    tracing::info!(
        "learner of run '{run}' is up ({} mode), weights version {} published",
        if learner.config.run.sync {
            "sync"
        } else {
            "async"
        },
        learner.state.updates
    );

    let batch_segments = learner.config.ppo.batch_segments;
    let mut queue: VecDeque<Queued> = VecDeque::new();
    let mut rounds: BTreeMap<u64, Vec<Rollout>> = BTreeMap::new();
    while endpoint.is_running() {
        let mut arrived = Vec::new();
        rollouts
            .drain(64, |_, bytes| arrived.push(codec::decode::<Rollout>(bytes)))
            .map_err(|e| e.to_string())?;
        let idle = arrived.is_empty();
        for rollout in arrived {
            let Some(rollout) = learner.accept(rollout) else {
                continue;
            };
            if learner.config.run.sync {
                rounds.entry(rollout.round).or_default().push(rollout);
            } else {
                // Empty segments count too: the actors' staleness bound counts env rounds.
                for segment in rollout.segments {
                    queue.push_back(Queued {
                        actor: rollout.actor,
                        version: rollout.weight_version,
                        segment,
                    });
                }
            }
        }

        if learner.config.run.sync {
            let round = learner.state.round;
            if rounds
                .get(&round)
                .is_some_and(|r| r.len() >= learner.config.actors.count)
            {
                let mut round_rollouts = rounds.remove(&round).unwrap_or_default();
                round_rollouts.sort_by_key(|r| r.actor);
                if let Err(e) = learner.commit(round) {
                    return stopped_or(&endpoint, e, &mut learner);
                }
                let batch = round_rollouts
                    .into_iter()
                    .flat_map(|r| {
                        let (actor, version) = (r.actor, r.weight_version);
                        r.segments.into_iter().map(move |segment| Queued {
                            actor,
                            version,
                            segment,
                        })
                    })
                    .collect();
                if let Err(e) = learner.update(batch) {
                    return stopped_or(&endpoint, e, &mut learner);
                }
                learner.state.round += 1;
                continue;
            }
        } else if queue.len() >= batch_segments {
            let batch = queue.drain(..batch_segments).collect();
            if let Err(e) = learner.update(batch) {
                return stopped_or(&endpoint, e, &mut learner);
            }
            continue;
        }
        if idle {
            learner
                .weights
                .serve_newcomers()
                .map_err(|e| e.to_string())?;
            endpoint.sleep_while_running(Duration::from_millis(1));
        }
    }
    learner.stop()
}

/// An update that failed because a termination signal cut its requests short ends the run
/// cleanly (that update is dropped); any other failure is an error.
fn stopped_or(endpoint: &Endpoint, error: String, learner: &mut Learner) -> Result<(), String> {
    // The request that saw the signal may have been the only one to see it.
    let signalled = error == protocol::IpcError::Terminated.to_string();
    if signalled || !endpoint.is_running() {
        learner.stop()
    } else {
        Err(error)
    }
}

impl Learner<'_> {
    /// A decoded, well-formed rollout, or `None` (counted, logged) for garbage.
    fn accept(&mut self, rollout: Result<Rollout, protocol::Rejection>) -> Option<Rollout> {
        let problem = match &rollout {
            Err(why) => Some(why.to_string()),
            Ok(r) => r
                .segments
                .iter()
                .find_map(|s| batch::check_segment(s, &self.layout).err()),
        };
        match problem {
            None => rollout.ok(),
            Some(why) => {
                self.rejected_rollouts += 1;
                if self.rejected_rollouts <= 10 || self.rejected_rollouts.is_power_of_two() {
                    tracing::warn!(
                        "dropped a rollout message: {why} ({} so far)",
                        self.rejected_rollouts
                    );
                }
                None
            }
        }
    }

    fn publish(&mut self) -> Result<(), String> {
        self.weights
            .publish(&Weights {
                version: self.state.updates,
                incarnation: self.incarnation,
                bytes: self.trainer.weights(),
            })
            .map_err(|e| e.to_string())
    }

    fn ask(&mut self, request: &BufferRequest) -> Result<BufferResponse, String> {
        self.buffer
            .request(request, IPC_TIMEOUT)
            .map_err(|e| e.to_string())
    }

    /// Async mode asks once per update while the buffer service is away (killed,
    /// restarting) and goes on without its answer (`None`); sync mode waits for it.
    fn ask_unless_away(
        &mut self,
        request: &BufferRequest,
    ) -> Result<Option<BufferResponse>, String> {
        if self.config.run.sync {
            return self.ask(request).map(Some);
        }
        if self
            .buffer_away_since
            .is_some_and(|t| t > self.update_started)
        {
            return Ok(None);
        }
        match self.buffer.request(request, ANSWER_TIMEOUT) {
            Ok(answer) => {
                if let Some(since) = self.buffer_away_since.take() {
                    tracing::info!(
                        "the buffer service is back after {:.1} s",
                        since.elapsed().as_secs_f64()
                    );
                }
                Ok(Some(answer))
            }
            Err(protocol::IpcError::Terminated) => Err(protocol::IpcError::Terminated.to_string()),
            Err(e) => {
                if self.buffer_away_since.is_none() {
                    tracing::warn!(
                        "the buffer service does not answer ({e}): updating without SL batches until it is back"
                    );
                }
                self.buffer_away_since = Some(Instant::now());
                Ok(None)
            }
        }
    }

    fn buffer_stats(&mut self) -> Result<Stats, String> {
        match self.ask_unless_away(&BufferRequest::Stats)? {
            Some(BufferResponse::Stats(s)) => {
                self.last_stats = s.clone();
                Ok(s)
            }
            None => Ok(self.last_stats.clone()),
            Some(other) => Err(format!(
                "the buffer answered a stats request with {other:?}"
            )),
        }
    }

    /// Sync mode: the buffer ingests the round's episodes before anyone samples from it.
    fn commit(&mut self, round: u64) -> Result<(), String> {
        match self.ask(&BufferRequest::Commit { round })? {
            BufferResponse::Committed(_) => Ok(()),
            other => Err(format!("the buffer answered a commit with {other:?}")),
        }
    }

    /// Eq. 3's batch: windows of buffer trajectories starting at chunk starts.
    fn sl_batch(&mut self, seed: u64) -> Result<Option<policy::SequenceBatch>, String> {
        let d = &self.config.dtsil;
        let step = (d.demo_len - d.delta_t).max(1) as u32;
        let request = BufferRequest::SlBatch {
            seed,
            batch: d.sl_batch as u32,
            window: step,
            lookahead: d.delta_t as u32,
            align: step,
        };
        match self.ask_unless_away(&request)? {
            None => Ok(None),
            Some(BufferResponse::SlBatch(windows)) if windows.is_empty() => Ok(None),
            Some(BufferResponse::SlBatch(windows)) => Ok(Some(batch::sl_batch(
                &windows,
                self.env.as_ref(),
                &self.layout,
            ))),
            Some(other) => Err(format!("the buffer answered an SL request with {other:?}")),
        }
    }

    /// PPO+SIL's replayed batch for one training step: drawn by priority, valued by the
    /// current policy (which also refreshes the drawn priorities), and left out when none of
    /// its steps returned more than its value. Adds the draw's fraction of steps with R > V
    /// to `better` and counts the draw.
    fn sil_batch(
        &mut self,
        rng: &mut ChaCha8Rng,
        better: &mut (f64, usize),
    ) -> Option<(SequenceBatch, SilTargets)> {
        let replay = self.sil.as_mut()?;
        let draw = replay.draw(&self.layout, rng)?;
        let (_, values) = self.trainer.evaluate(&draw.sequences);
        let (targets, fraction) = replay.targets(&draw, &values);
        better.0 += fraction;
        better.1 += 1;
        targets.map(|t| (draw.sequences, t))
    }

    /// One update: GAE per segment, the learner's current log-probabilities as decoupled
    /// PPO's proximal policy, then `epochs` passes over shuffled minibatches of segments, each
    /// step minimising L_PPO + β·L_SL (DTSIL) or L_PPO + L_SIL (PPO+SIL); then the new
    /// weights go out.
    fn update(&mut self, mut batch: Vec<Queued>) -> Result<(), String> {
        let update_started = Instant::now();
        self.update_started = update_started;
        // An env whose whole round came after its demo was complete has nothing for PPO.
        batch.retain(|q| !q.segment.is_empty());
        let ppo = self.config.ppo.clone();
        let version = self.state.updates;
        let lag = batch
            .iter()
            .map(|q| version.saturating_sub(q.version) as f64)
            .sum::<f64>()
            / batch.len().max(1) as f64;
        let steps: usize = batch.iter().map(|q| q.segment.len()).sum();
        if let Some(replay) = &mut self.sil {
            for q in &batch {
                replay.add(q.actor, q.segment.clone());
            }
        }
        let bonus_mean = self.config.run.algo.count_bonus().then(|| {
            let total: f64 = batch
                .iter_mut()
                .map(|q| self.state.visits.add_bonus(&mut q.segment))
                .sum();
            total / steps.max(1) as f64
        });
        let mut prepared: Vec<Prepared> = batch
            .iter()
            .map(|q| batch::prepare(&q.segment, ppo.gamma, ppo.lambda))
            .collect();
        let behaviour_kl = if prepared.is_empty() {
            0.0
        } else {
            let segments: Vec<&RolloutSegment> = prepared.iter().map(|p| p.segment).collect();
            let seqs = batch::segment_sequences(&segments, &self.layout);
            let (logits, _) = self.trainer.evaluate(&seqs);
            let n_actions = self.trainer.config().n_actions();
            batch::set_proximal(&mut prepared, &logits, seqs.t, n_actions)
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed::derive(
            self.config.run.seed,
            &[stream::LEARNER, version],
        ));
        let mut sil_rng = ChaCha8Rng::seed_from_u64(seed::derive(
            self.config.run.seed,
            &[stream::SIL_REPLAY, version],
        ));
        let mut order: Vec<usize> = (0..prepared.len()).collect();
        let per_minibatch = prepared.len().div_ceil(ppo.minibatches).max(1);
        let mut sum = TrainStats::default();
        let (mut steps_taken, mut sl_steps, mut sil_steps) = (0usize, 0usize, 0usize);
        let mut sil_better = (0.0f64, 0usize);
        for _ in 0..ppo.epochs {
            order.shuffle(&mut rng);
            for chunk in order.chunks(per_minibatch) {
                let members: Vec<&Prepared> = chunk.iter().map(|&i| &prepared[i]).collect();
                let (seqs, targets) =
                    batch::ppo_batch(&members, &self.layout, ppo.behaviour_weight_cap);
                // The draw's seed is taken either way, so the minibatch order does not
                // depend on the algo.
                let sl_seed = rng.random();
                let sl = if self.config.run.algo.imitates() {
                    self.sl_batch(sl_seed)?
                } else {
                    None
                };
                let sil = self.sil_batch(&mut sil_rng, &mut sil_better);
                let stats = self.trainer.step_with(Objectives {
                    ppo: Some((&seqs, &targets)),
                    sl: sl.as_ref(),
                    beta: self.state.beta.beta(),
                    sil: sil.as_ref().map(|(s, t)| (s, t)),
                });
                add(&mut sum, &stats, sl.is_some());
                steps_taken += 1;
                sl_steps += usize::from(sl.is_some());
                sil_steps += usize::from(sil.is_some());
            }
        }
        let mean = |v: f32, n: usize| if n == 0 { 0.0 } else { (v / n as f32) as f64 };
        let sl_accuracy = if sl_steps == 0 {
            0.0
        } else {
            sum.sl_accuracy / sl_steps as f32
        };
        let beta = self.state.beta.beta();
        if sl_steps > 0 {
            self.state.beta.observe(sl_accuracy);
        }
        self.state.updates += 1;
        self.state.steps_trained += steps as u64;
        self.publish()?;

        let stats = self.buffer_stats()?;
        let start = *self.steps_at_start.get_or_insert(stats.steps);
        let wall = self.started.elapsed().as_secs_f64();
        let line = Metrics {
            updates: self.state.updates,
            env_steps: stats.steps,
            wall_s: wall,
            env_steps_per_s: (stats.steps - start) as f64 / wall.max(1e-9),
            episodes: stats.episodes,
            avg_return_last40: stats.avg_return_last40,
            best_return: stats.best.map(|b| b.ret),
            best_length: stats.best.map(|b| b.length),
            distinct_embeddings: stats.entries,
            imitation_success_last40: stats.imitation_success_last40,
            imitation_probability: stats.imitation_probability,
            policy_loss: mean(sum.policy_loss, steps_taken),
            value_loss: mean(sum.value_loss, steps_taken),
            entropy: mean(sum.entropy, steps_taken),
            sl_loss: mean(sum.sl_loss, sl_steps),
            sl_accuracy: (sl_steps > 0).then_some(sl_accuracy as f64),
            beta: beta as f64,
            approx_kl: mean(sum.approx_kl, steps_taken),
            behaviour_kl,
            count_bonus_mean: bonus_mean,
            sil_policy_loss: self
                .sil
                .is_some()
                .then(|| mean(sum.sil_policy_loss, sil_steps)),
            sil_value_loss: self
                .sil
                .is_some()
                .then(|| mean(sum.sil_value_loss, sil_steps)),
            sil_better_fraction: self
                .sil
                .is_some()
                .then(|| sil_better.0 / sil_better.1.max(1) as f64),
            sil_replay_steps: self.sil.as_ref().map(|r| r.steps() as u64),
            clip_fraction: mean(sum.clip_fraction, steps_taken),
            grad_norm: mean(sum.grad_norm, steps_taken),
            policy_lag: lag,
            segments: batch.len() as u64,
            steps_trained: steps as u64,
            rollouts_rejected: self.rejected_rollouts,
            buffer_away: self.buffer_away_since.is_some_and(|t| t > update_started),
            update_s: update_started.elapsed().as_secs_f64(),
        };
        self.metrics.write(&line).map_err(|e| e.to_string())?;
        if self
            .state
            .updates
            .is_multiple_of(self.config.ppo.checkpoint_every)
        {
            self.save_checkpoint()?;
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), String> {
        self.save_checkpoint()?;
        tracing::info!(
            "learner stopped after {} updates; checkpoint in {}",
            self.state.updates,
            self.run_dir.join(CHECKPOINT_FILE).display()
        );
        Ok(())
    }

    fn save_checkpoint(&mut self) -> Result<(), String> {
        self.state.trainer = self.trainer.checkpoint();
        let result = checkpoint::save(&self.run_dir.join(CHECKPOINT_FILE), &self.state);
        self.state.trainer = Vec::new();
        result?;
        match &self.sil {
            Some(replay) => replay.save(&self.run_dir.join(sil::REPLAY_FILE)),
            None => Ok(()),
        }
    }
}

/// PPO+SIL's replay: when the learner resumes, the one saved next to its checkpoint, else
/// empty. A damaged replay file is set aside with a warning: the replay is past experience,
/// which refills, not something the run cannot go on without.
fn open_replay(config: &ExperimentConfig, layout: &Layout, resume: Option<&Path>) -> SilReplay {
    let (settings, gamma) = (config.sil.clone(), config.ppo.gamma);
    let Some(path) = resume.map(|checkpoint| checkpoint.with_file_name(sil::REPLAY_FILE)) else {
        return SilReplay::new(settings, gamma);
    };
    match SilReplay::load(&path, settings.clone(), gamma, layout) {
        Ok(Some(replay)) => {
            tracing::info!(
                "PPO+SIL replay of {} env steps read from {}",
                replay.steps(),
                path.display()
            );
            replay
        }
        Ok(None) => {
            tracing::warn!("no PPO+SIL replay at {}: it starts empty", path.display());
            SilReplay::new(settings, gamma)
        }
        Err(error) => {
            match framed::set_aside(&path) {
                Ok(aside) => tracing::warn!(
                    "{error}: set aside as {}; the replay starts empty",
                    aside.display()
                ),
                Err(_) => tracing::warn!("{error}; the replay starts empty"),
            }
            SilReplay::new(settings, gamma)
        }
    }
}

fn add(sum: &mut TrainStats, s: &TrainStats, with_sl: bool) {
    sum.policy_loss += s.policy_loss;
    sum.value_loss += s.value_loss;
    sum.entropy += s.entropy;
    sum.approx_kl += s.approx_kl;
    sum.clip_fraction += s.clip_fraction;
    sum.grad_norm += s.grad_norm;
    if with_sl {
        sum.sl_loss += s.sl_loss;
        sum.sl_accuracy += s.sl_accuracy;
    }
    sum.sil_policy_loss += s.sil_policy_loss;
    sum.sil_value_loss += s.sil_value_loss;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_damaged_replay_is_set_aside_and_the_replay_starts_empty() {
        let dir = std::env::temp_dir().join(format!("dtsil-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let checkpoint = dir.join(CHECKPOINT_FILE);
        let file = dir.join(sil::REPLAY_FILE);
        std::fs::write(&file, b"not a replay").unwrap();
        let layout = Layout {
            feature_dim: 1,
            demo_len: 1,
            hidden: 2,
        };
        let config = ExperimentConfig::default();
        let replay = open_replay(&config, &layout, Some(&checkpoint));
        assert_eq!(replay.steps(), 0);
        assert!(!file.exists());
        let aside = std::fs::read(dir.join("sil_replay.bin.corrupt")).unwrap();
        assert_eq!(aside, b"not a replay", "kept for a look");
        // No replay next to the checkpoint: empty too.
        assert_eq!(open_replay(&config, &layout, Some(&checkpoint)).steps(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
