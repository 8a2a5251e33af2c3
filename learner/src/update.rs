//! One learner update as a plain function: rollout segments, the SL batches fetched for it
//! and the trainer in; the trained trainer and the update's figures out. No process, no
//! IPC: [`plan`] says which SL batches the update needs before it starts, the caller
//! fetches them, then [`update`] trains.

use crate::batch::{self, Layout, Prepared};
use crate::checkpoint::LearnerState;
use crate::sil::SilReplay;
use experiment::config::PpoConfig;
use policy::{Objectives, SequenceBatch, SilTargets, TrainStats, Trainer};
use protocol::RolloutSegment;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A segment waiting for an update, with the actor and the weight version that acted.
#[derive(Debug, Clone)]
pub struct Queued {
    pub actor: u32,
    pub version: u64,
    pub segment: RolloutSegment,
}

/// The segments an update trains on, in order: an env whose whole round came after its demo
/// was complete has nothing for PPO.
pub fn trainable(mut batch: Vec<Queued>) -> Vec<Queued> {
    batch.retain(|q| !q.segment.is_empty());
    batch
}

/// One training step of an update: the segments of its minibatch and the seed of its SL
/// draw from the buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedStep {
    pub segments: Vec<usize>,
    pub sl_seed: u64,
}

/// `epochs` passes over shuffled minibatches of `segments` segments, each step with the seed
/// of its SL draw: all of an update's random choices, drawn from the update's own stream
/// (`seed`) before it trains, so the SL batches can be fetched first. The seeds are drawn
/// whether or not the algorithm imitates, so the minibatch order does not depend on it.
pub fn plan(segments: usize, ppo: &PpoConfig, seed: u64) -> Vec<PlannedStep> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut order: Vec<usize> = (0..segments).collect();
    let per_minibatch = segments.div_ceil(ppo.minibatches).max(1);
    let mut steps = Vec::with_capacity(ppo.epochs * ppo.minibatches);
    for _ in 0..ppo.epochs {
        order.shuffle(&mut rng);
        for chunk in order.chunks(per_minibatch) {
            steps.push(PlannedStep {
                segments: chunk.to_vec(),
                sl_seed: rng.random(),
            });
        }
    }
    steps
}

/// What an update changes besides the trainer: the learner's counters and schedules, and
/// PPO+SIL's replay.
pub struct UpdateState<'a> {
    pub learner: &'a mut LearnerState,
    /// PPO+SIL only.
    pub sil: Option<&'a mut SilReplay>,
    /// The count bonus of the EXP variants is added to the rewards.
    pub count_bonus: bool,
}

/// What an update trains on.
pub struct UpdateInputs<'a> {
    /// The update's non-empty segments in order (see [`trainable`]).
    pub batch: Vec<Queued>,
    /// The update's training steps ([`plan`]).
    pub plan: &'a [PlannedStep],
    /// The SL batch of each planned step (`None` where there is none).
    pub sl: &'a [Option<SequenceBatch>],
    /// The seed of PPO+SIL's draws from its replay.
    pub sil_seed: u64,
}

/// What an update did, for its metrics line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UpdateReport {
    /// Means over the training steps (SL and SIL terms over the steps that had them).
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub grad_norm: f64,
    pub sl_loss: f64,
    /// `None` when no step had an SL batch.
    pub sl_accuracy: Option<f64>,
    /// The β the update trained with (before this update's accuracy moved the schedule).
    pub beta: f64,
    /// Mean ½(log π_learner − log π_behaviour)² at the update's start.
    pub behaviour_kl: f64,
    /// Mean updates between the weights that acted and the learner's.
    pub policy_lag: f64,
    pub count_bonus_mean: Option<f64>,
    /// PPO+SIL only.
    pub sil: Option<SilReport>,
    /// Non-empty segments trained on, and their steps.
    pub segments: u64,
    pub steps: u64,
}

/// PPO+SIL's part of an update.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SilReport {
    pub policy_loss: f64,
    pub value_loss: f64,
    /// Fraction of replayed steps whose return beat their value.
    pub better_fraction: f64,
    pub replay_steps: u64,
}

/// Sums of the trainer's per-step figures, and how many steps had each term.
#[derive(Default)]
struct Totals {
    sum: TrainStats,
    steps: usize,
    sl_steps: usize,
    sil_steps: usize,
    sil_better: f64,
    sil_draws: usize,
}

impl Totals {
    fn add(&mut self, s: &TrainStats, with_sl: bool, with_sil: bool) {
        let sum = &mut self.sum;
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
        self.steps += 1;
        self.sl_steps += usize::from(with_sl);
        self.sil_steps += usize::from(with_sil);
    }
}

/// The mean of a sum over `n` steps (0 for none), widened for the metrics line.
fn mean(sum: f32, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        f64::from(sum / n as f32)
    }
}

/// One update (Alg. 1's policy step): GAE per segment, the learner's current
/// log-probabilities as decoupled PPO's proximal policy, then the `plan`'s training steps,
/// each minimising L_PPO (Eq. 2) + β·L_SL (Eq. 3, with that step's SL batch) or, for PPO+SIL,
/// L_PPO + L_SIL over a batch replayed by priority. The β schedule observes the update's SL
/// accuracy; counters move on by one update.
pub fn update(
    trainer: &mut Trainer,
    state: UpdateState,
    inputs: UpdateInputs,
    ppo: &PpoConfig,
    layout: &Layout,
) -> UpdateReport {
    let UpdateInputs {
        mut batch,
        plan,
        sl,
        sil_seed,
    } = inputs;
    debug_assert_eq!(plan.len(), sl.len(), "one SL slot per planned step");
    let UpdateState {
        learner,
        mut sil,
        count_bonus,
    } = state;
    debug_assert!(batch.iter().all(|q| !q.segment.is_empty()));
    let version = learner.updates;
    let lag = batch
        .iter()
        .map(|q| version.saturating_sub(q.version) as f64)
        .sum::<f64>()
        / batch.len().max(1) as f64;
    let steps: usize = batch.iter().map(|q| q.segment.len()).sum();
    if let Some(replay) = sil.as_deref_mut() {
        for q in &batch {
            replay.add(q.actor, q.segment.clone());
        }
    }
    let count_bonus_mean = count_bonus.then(|| {
        let total: f64 = batch
            .iter_mut()
            .map(|q| learner.visits.add_bonus(&mut q.segment))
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
        let seqs = batch::segment_sequences(&segments, layout);
        let (outputs, _) = trainer.evaluate(&seqs);
        let log_std = trainer.log_std();
        let width = trainer.config().n_actions();
        batch::set_proximal(&mut prepared, &outputs, log_std.as_deref(), seqs.t, width)
    };

    let beta = learner.beta.beta();
    let mut sil_rng = ChaCha8Rng::seed_from_u64(sil_seed);
    let mut totals = Totals::default();
    for (step, sl) in plan.iter().zip(sl) {
        let members: Vec<&Prepared> = step.segments.iter().map(|&i| &prepared[i]).collect();
        let (seqs, targets) = batch::ppo_batch(&members, layout, ppo.behaviour_weight_cap);
        let replayed = sil
            .as_deref_mut()
            .and_then(|replay| sil_batch(replay, trainer, layout, &mut sil_rng, &mut totals));
        let stats = trainer.step_with(Objectives {
            ppo: Some((&seqs, &targets)),
            sl: sl.as_ref(),
            beta,
            sil: replayed.as_ref().map(|(s, t)| (s, t)),
        });
        totals.add(&stats, sl.is_some(), replayed.is_some());
    }

    let sl_accuracy =
        (totals.sl_steps > 0).then(|| totals.sum.sl_accuracy / totals.sl_steps as f32);
    if let Some(accuracy) = sl_accuracy {
        learner.beta.observe(accuracy);
    }
    learner.updates += 1;
    learner.steps_trained += steps as u64;
    let (sum, n) = (&totals.sum, totals.steps);
    UpdateReport {
        policy_loss: mean(sum.policy_loss, n),
        value_loss: mean(sum.value_loss, n),
        entropy: mean(sum.entropy, n),
        approx_kl: mean(sum.approx_kl, n),
        clip_fraction: mean(sum.clip_fraction, n),
        grad_norm: mean(sum.grad_norm, n),
        sl_loss: mean(sum.sl_loss, totals.sl_steps),
        sl_accuracy: sl_accuracy.map(f64::from),
        beta: f64::from(beta),
        behaviour_kl,
        policy_lag: lag,
        count_bonus_mean,
        sil: sil.map(|replay| SilReport {
            policy_loss: mean(sum.sil_policy_loss, totals.sil_steps),
            value_loss: mean(sum.sil_value_loss, totals.sil_steps),
            better_fraction: totals.sil_better / totals.sil_draws.max(1) as f64,
            replay_steps: replay.steps() as u64,
        }),
        segments: batch.len() as u64,
        steps: steps as u64,
    }
}

/// PPO+SIL's replayed batch for one training step: drawn by priority, valued by the current
/// policy (which also refreshes the drawn priorities), and left out when none of its steps
/// returned more than its value. Counts the draw and its fraction of steps with R > V.
fn sil_batch(
    replay: &mut SilReplay,
    trainer: &Trainer,
    layout: &Layout,
    rng: &mut ChaCha8Rng,
    totals: &mut Totals,
) -> Option<(SequenceBatch, SilTargets)> {
    let draw = replay.draw(layout, rng)?;
    let (_, values) = trainer.evaluate(&draw.sequences);
    let (targets, fraction) = replay.targets(&draw, &values);
    totals.sil_better += fraction;
    totals.sil_draws += 1;
    targets.map(|t| (draw.sequences, t))
}
