//! The learner (docs/design.md §5): rollouts in, PPO (Eq. 2) + β·SL (Eq. 3) updates (or a
//! baseline's), weights out after every update, checkpoints, metrics.

use crate::batch::{self, Layout};
use crate::buffer_requests::BufferRequests;
use crate::checkpoint::{self, LearnerState};
use crate::error::LearnerError;
use crate::schedule::BetaSchedule;
use crate::sil::{self, SilReplay};
use crate::tensorboard::TensorboardLog;
use crate::update::{self, Queued, UpdateInputs, UpdateState};
use envs::{ActionSpace, Domain, EnvFiles, make_domain_from};
use experiment::config::{ExperimentConfig, LearnerDevice};
use experiment::seed::{self, stream};
use ipc::{Endpoint, IpcError, WeightsPublisher};
use policy::{
    ComputeDevice, OpenedDevice, PolicyConfig, PpoHyper, SequenceBatch, SilHyper, Trainer,
};
use protocol::metrics::{Metrics, MetricsLog};
use protocol::run_folder::{CHECKPOINT_FILE, METRICS_FILE};
use protocol::{Rollout, RunId, Weights, codec, framed};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub struct Learner<'a> {
    config: ExperimentConfig,
    env: Box<dyn Domain>,
    layout: Layout,
    trainer: Trainer,
    state: LearnerState,
    buffer: BufferRequests<'a>,
    weights: WeightsPublisher,
    metrics: MetricsLog,
    /// The same lines for TensorBoard.
    tensorboard: TensorboardLog,
    run_dir: PathBuf,
    started: Instant,
    steps_at_start: Option<u64>,
    rejected_rollouts: u64,
    /// This start of the learner, sent with its weights (versions restart from a checkpoint).
    incarnation: u64,
    /// PPO+SIL's replay of past steps (`algo = "ppo-sil"` only).
    sil: Option<SilReplay>,
}

/// PPO's hyper-parameters as the config gives them (Table 2).
pub fn ppo_hyper(config: &ExperimentConfig) -> PpoHyper {
    PpoHyper {
        lr: config.ppo.lr,
        clip: config.ppo.clip,
        value_coef: config.ppo.value_coef,
        entropy_coef: config.ppo.entropy_coef,
        max_grad_norm: config.ppo.max_grad_norm,
    }
}

/// The policy shape a config implies (Appendix E with the env's sizes).
pub fn policy_config(config: &ExperimentConfig, env: &dyn Domain) -> PolicyConfig {
    let mut pc = match env.action_space() {
        ActionSpace::Discrete { n } => PolicyConfig::categorical(env.feature_dim(), n as usize),
        ActionSpace::Continuous { .. } => {
            PolicyConfig::gaussian(env.feature_dim(), protocol::CONTINUOUS_DIMS)
        }
    };
    pc.demo_len = config.dtsil.demo_len + 1;
    if let Some([channels, height, width]) = env.observation_shape() {
        pc = pc.with_observation(policy::Observation {
            channels,
            height,
            width,
        });
    }
    pc
}

/// The policy's shape in words, for the log.
fn describe(pc: &PolicyConfig) -> String {
    let head = match pc.head {
        policy::Head::Categorical { n_actions } => format!("{n_actions} actions"),
        policy::Head::Gaussian { dims } => format!("a Gaussian over {dims} components"),
    };
    let pixels = match pc.observation {
        Some(o) => format!(
            ", observation {} × {} × {} through the convolutional torso",
            o.channels, o.height, o.width
        ),
        None => String::new(),
    };
    format!("{} features per embedding, {head}{pixels}", pc.feature_dim)
}

/// Opens `learner.device`, checked by running an operation there; a device that is not
/// there (no driver, no adapter, a build without its feature) is one error line naming what
/// to install or set.
pub fn open_device(device: LearnerDevice) -> Result<OpenedDevice, LearnerError> {
    let device = match device {
        LearnerDevice::Cpu => ComputeDevice::Cpu,
        LearnerDevice::Wgpu => ComputeDevice::Wgpu,
        LearnerDevice::Cuda => ComputeDevice::Cuda,
    };
    Ok(device.open()?)
}

/// Runs the learner of `run` until a termination signal; `resume` continues from a
/// checkpoint.
pub fn run_learner(
    run: &RunId,
    config: ExperimentConfig,
    run_dir: &Path,
    resume: Option<&Path>,
) -> Result<(), LearnerError> {
    let device = open_device(config.learner.device)?;
    std::fs::create_dir_all(run_dir).map_err(|source| LearnerError::RunFolder {
        path: run_dir.to_owned(),
        source,
    })?;
    let env = make_domain_from(&config.env.name, EnvFiles::from(config.env.files()))?;
    let pc = policy_config(&config, env.as_ref());
    let hyper = ppo_hyper(&config);
    let (mut trainer, state) = match resume {
        Some(path) => {
            let state = checkpoint::load(path)?;
            let mut trainer = Trainer::from_checkpoint(&state.trainer).map_err(|source| {
                LearnerError::Policy {
                    path: path.to_owned(),
                    source,
                }
            })?;
            if *trainer.config() != pc {
                return Err(LearnerError::CheckpointMismatch {
                    path: path.to_owned(),
                    found: Box::new(*trainer.config()),
                    needed: Box::new(pc),
                });
            }
            tracing::info!(
                "resumed from {} at update {}",
                path.display(),
                state.updates
            );
            // The run's config, not the checkpoint, says how to train from here: a continued
            // run's `--set ppo.lr=…` applies (a restart after a crash has the same values).
            if *trainer.hyper() != hyper {
                tracing::info!(
                    "the config's PPO hyper-parameters {hyper:?} replace the checkpoint's {:?}",
                    trainer.hyper()
                );
                trainer.set_hyper(hyper);
            }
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

    tracing::info!("training on {}", device.name);
    trainer.to_device(&device);
    trainer.set_shards(config.ppo.gradient_shards);
    trainer.set_sil(SilHyper {
        value_coef: config.sil.value_coef,
        max_advantage: config.sil.max_advantage,
    });
    let layout = Layout::of(&pc);
    let sil = config
        .run
        .algo
        .self_imitates()
        .then(|| open_replay(&config, &layout, resume));
    let metrics_path = run_dir.join(METRICS_FILE);
    let (metrics, lines) = MetricsLog::open_reading(&metrics_path)?;
    let tensorboard = TensorboardLog::open(run_dir, &lines)?;
    let endpoint = Endpoint::join(run, "learner")?;
    let rollouts = endpoint.rollout_receiver()?;
    let mut learner = Learner {
        layout,
        env,
        trainer,
        state,
        buffer: BufferRequests::new(endpoint.buffer_client(false)?, config.run.sync),
        weights: endpoint.weights_publisher()?,
        metrics,
        tensorboard,
        run_dir: run_dir.to_owned(),
        started: Instant::now(),
        steps_at_start: None,
        rejected_rollouts: 0,
        incarnation: protocol::run::incarnation(),
        sil,
        config,
    };
    learner.publish()?;
    tracing::info!(
        "learner of run '{run}' is up ({} mode), weights version {} published; policy: {}",
        if learner.config.run.sync {
            "sync"
        } else {
            "async"
        },
        learner.state.updates,
        describe(&pc)
    );

    let batch_segments = learner.config.ppo.batch_segments;
    let mut queue: VecDeque<Queued> = VecDeque::new();
    let mut rounds: BTreeMap<u64, Vec<Rollout>> = BTreeMap::new();
    while endpoint.is_running() {
        let mut arrived = Vec::new();
        rollouts.drain(64, |_, bytes| arrived.push(codec::decode::<Rollout>(bytes)))?;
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
                if let Err(e) = learner.buffer.commit(round) {
                    return stopped_or(&endpoint, e.into(), &mut learner);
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
            learner.weights.serve_newcomers()?;
            endpoint.sleep_while_running(Duration::from_millis(1));
        }
    }
    learner.stop()
}

/// An update that failed because a termination signal cut its requests short ends the run
/// cleanly (that update is dropped); any other failure is an error.
fn stopped_or(
    endpoint: &Endpoint,
    error: LearnerError,
    learner: &mut Learner,
) -> Result<(), LearnerError> {
    // The request that saw the signal may have been the only one to see it.
    let signalled = matches!(error, LearnerError::Ipc(IpcError::Terminated));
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

    fn publish(&mut self) -> Result<(), LearnerError> {
        self.weights.publish(&Weights {
            version: self.state.updates,
            incarnation: self.incarnation,
            bytes: self.trainer.weights(),
        })?;
        Ok(())
    }

    /// Eq. 3's batch for one training step: buffer windows as sequences.
    fn sl_batch(&mut self, seed: u64) -> Result<Option<SequenceBatch>, IpcError> {
        let windows = self.buffer.sl_windows(seed, &self.config.dtsil)?;
        Ok(windows
            .map(|w| batch::sl_batch(&w, self.env.as_ref(), &self.layout))
            // A pixel policy's windows without frames leave nothing to imitate.
            .filter(|b| b.mask.iter().any(|&m| m > 0.0)))
    }

    /// One update: its plan drawn, the SL batch of each planned step fetched from the
    /// buffer service, [`update::update`] trained, the new weights published, the metrics
    /// line written.
    fn update(&mut self, batch: Vec<Queued>) -> Result<(), LearnerError> {
        let update_started = Instant::now();
        self.buffer.start_update(update_started);
        let batch = update::trainable(batch);
        let version = self.state.updates;
        let run_seed = self.config.run.seed;
        let plan = update::plan(
            batch.len(),
            &self.config.ppo,
            seed::derive(run_seed, &[stream::LEARNER, version]),
        );
        let mut sl = Vec::with_capacity(plan.len());
        // β = 0 (the point mazes, Table 2) trains no SL term: no batch is fetched for it.
        let imitates = self.config.run.algo.imitates() && self.state.beta.beta() > 0.0;
        for step in &plan {
            sl.push(if imitates {
                self.sl_batch(step.sl_seed)?
            } else {
                None
            });
        }
        let report = update::update(
            &mut self.trainer,
            UpdateState {
                learner: &mut self.state,
                sil: self.sil.as_mut(),
                count_bonus: self.config.run.algo.count_bonus(),
            },
            UpdateInputs {
                batch,
                plan: &plan,
                sl: &sl,
                sil_seed: seed::derive(run_seed, &[stream::SIL_REPLAY, version]),
            },
            &self.config.ppo,
            &self.layout,
        );
        self.publish()?;

        let stats = self.buffer.stats()?;
        let start = *self.steps_at_start.get_or_insert(stats.steps);
        let wall = self.started.elapsed().as_secs_f64();
        let sil = report.sil.as_ref();
        let metrics = Metrics {
            updates: self.state.updates,
            env_steps: stats.steps,
            wall_s: wall,
            env_steps_per_s: (stats.steps - start) as f64 / wall.max(1e-9),
            episodes: stats.episodes,
            avg_return_last40: stats.avg_return_last40,
            best_return: stats.best.map(|b| b.ret),
            best_length: stats.best.map(|b| b.length),
            distinct_embeddings: stats.entries,
            rooms_found: stats.rooms,
            imitation_success_last40: stats.imitation_success_last40,
            imitation_probability: stats.imitation_probability,
            policy_loss: report.policy_loss,
            value_loss: report.value_loss,
            entropy: report.entropy,
            sl_loss: report.sl_loss,
            sl_accuracy: report.sl_accuracy,
            beta: report.beta,
            approx_kl: report.approx_kl,
            behaviour_kl: report.behaviour_kl,
            count_bonus_mean: report.count_bonus_mean,
            sil_policy_loss: sil.map(|s| s.policy_loss),
            sil_value_loss: sil.map(|s| s.value_loss),
            sil_better_fraction: sil.map(|s| s.better_fraction),
            sil_replay_steps: sil.map(|s| s.replay_steps),
            clip_fraction: report.clip_fraction,
            grad_norm: report.grad_norm,
            policy_lag: report.policy_lag,
            segments: report.segments,
            steps_trained: report.steps,
            rollouts_rejected: self.rejected_rollouts,
            buffer_away: self.buffer.away_during_update(),
            update_s: update_started.elapsed().as_secs_f64(),
        };
        self.metrics.write(&metrics)?;
        self.tensorboard.write(&metrics)?;
        if self
            .state
            .updates
            .is_multiple_of(self.config.ppo.checkpoint_every)
        {
            self.save_checkpoint()?;
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), LearnerError> {
        self.save_checkpoint()?;
        tracing::info!(
            "learner stopped after {} updates; checkpoint in {}",
            self.state.updates,
            self.run_dir.join(CHECKPOINT_FILE).display()
        );
        Ok(())
    }

    fn save_checkpoint(&mut self) -> Result<(), LearnerError> {
        self.state.trainer = self.trainer.checkpoint();
        let result = checkpoint::save(&self.run_dir.join(CHECKPOINT_FILE), &self.state);
        self.state.trainer = Vec::new();
        result?;
        if let Some(replay) = &self.sil {
            replay.save(&self.run_dir.join(sil::REPLAY_FILE))?;
        }
        Ok(())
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
            head: policy::Head::Categorical { n_actions: 5 },
            observation: None,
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
