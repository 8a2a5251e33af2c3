//! The learner's update as a plain function: segments and SL batches in, a trained trainer
//! and the update's figures out, with no process and no IPC.

use experiment::config::PpoConfig;
use learner::batch::{Layout, segment_sequences};
use learner::checkpoint::LearnerState;
use learner::schedule::BetaSchedule;
use learner::update::{self, Queued, UpdateInputs, UpdateReport, UpdateState};
use policy::{PolicyConfig, PpoHyper, SequenceBatch, Trainer};
use protocol::{Action, Embedding, RolloutSegment};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FEATURES: usize = 3;
const ACTIONS: usize = 5;

fn policy_config() -> PolicyConfig {
    let mut c = PolicyConfig::categorical(FEATURES, ACTIONS);
    // Small GRUs keep the test quick; the update does not depend on the sizes.
    c.embed = 8;
    c.hidden = 8;
    c.demo_len = 3;
    c
}

fn layout(c: &PolicyConfig) -> Layout {
    Layout::of(c)
}

/// A segment of `n` steps acted by a uniform policy, with rewards at some steps and a
/// demonstration chunk change half-way.
fn segment(c: &PolicyConfig, env: u32, n: usize, seed: u64) -> RolloutSegment {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let chunk_len = c.demo_len * c.feature_dim;
    RolloutSegment {
        env,
        h0: vec![0.0; c.hidden],
        chunks: vec![
            (0..chunk_len).map(|_| rng.random()).collect(),
            (0..chunk_len).map(|_| rng.random()).collect(),
        ],
        features: (0..n * c.feature_dim).map(|_| rng.random()).collect(),
        frames: protocol::FrameSequence::default(),
        embeddings: (0..n)
            .map(|t| Embedding::new(&[env as i32, t as i32]).unwrap())
            .collect(),
        chunk: (0..n).map(|t| u16::from(t >= n / 2)).collect(),
        reset: vec![false; n],
        actions: (0..n)
            .map(|_| Action::Discrete(rng.random_range(0..ACTIONS as u32)))
            .collect(),
        log_probs: vec![-(ACTIONS as f32).ln(); n],
        values: vec![0.0; n],
        rewards: (0..n).map(|t| if t % 4 == 3 { 1.0 } else { 0.0 }).collect(),
        dones: (0..n).map(|t| t + 1 == n).collect(),
        bootstrap_value: 0.0,
    }
}

fn batch(c: &PolicyConfig) -> Vec<Queued> {
    (0..8)
        .map(|env| Queued {
            actor: env % 2,
            version: 0,
            segment: segment(c, env, 8, u64::from(env)),
        })
        .collect()
}

fn ppo() -> PpoConfig {
    PpoConfig {
        epochs: 2,
        minibatches: 2,
        ..PpoConfig::default()
    }
}

fn learner_state() -> LearnerState {
    LearnerState {
        trainer: Vec::new(),
        updates: 0,
        round: 0,
        beta: BetaSchedule {
            start: 10.0,
            end: 1.0,
            threshold: 0.0,
            switched: false,
        },
        steps_trained: 0,
        visits: Default::default(),
    }
}

/// One update from a fresh trainer; the SL batch of every step is `sl` (cloned).
fn run(
    sl: Option<&SequenceBatch>,
    count_bonus: bool,
) -> (UpdateReport, LearnerState, Vec<u8>, Vec<u8>) {
    let c = policy_config();
    let mut trainer = Trainer::new(&c, 7, PpoHyper::default());
    let before = trainer.weights();
    let mut state = learner_state();
    let queued = update::trainable(batch(&c));
    let plan = update::plan(queued.len(), &ppo(), 11);
    let sl: Vec<Option<SequenceBatch>> = plan.iter().map(|_| sl.cloned()).collect();
    let report = update::update(
        &mut trainer,
        UpdateState {
            learner: &mut state,
            sil: None,
            count_bonus,
        },
        UpdateInputs {
            batch: queued,
            plan: &plan,
            sl: &sl,
            sil_seed: 3,
        },
        &ppo(),
        &layout(&c),
    );
    (report, state, before, trainer.weights())
}

fn sl_batch() -> SequenceBatch {
    let c = policy_config();
    let demo: Vec<RolloutSegment> = (0..4)
        .map(|e| segment(&c, e, 6, 100 + u64::from(e)))
        .collect();
    let refs: Vec<&RolloutSegment> = demo.iter().collect();
    segment_sequences(&refs, &layout(&c))
}

#[test]
fn a_plan_covers_every_segment_once_per_epoch_and_repeats_for_its_seed() {
    let ppo = PpoConfig {
        epochs: 3,
        minibatches: 4,
        ..PpoConfig::default()
    };
    let plan = update::plan(10, &ppo, 5);
    // 10 segments in minibatches of ⌈10/4⌉ = 3: four steps an epoch.
    assert_eq!(plan.len(), 12);
    for epoch in plan.chunks(4) {
        let mut seen: Vec<usize> = epoch.iter().flat_map(|s| s.segments.clone()).collect();
        seen.sort();
        assert_eq!(seen, (0..10).collect::<Vec<_>>());
    }
    assert_eq!(plan, update::plan(10, &ppo, 5));
    let other = update::plan(10, &ppo, 6);
    assert_ne!(plan, other);
    let seeds: std::collections::BTreeSet<u64> = plan.iter().map(|s| s.sl_seed).collect();
    assert_eq!(seeds.len(), plan.len(), "each step draws its own SL seed");
}

#[test]
fn an_update_trains_on_rollouts_and_sl_batches_and_reports_it() {
    let sl = sl_batch();
    let (report, state, before, after) = run(Some(&sl), false);
    assert_ne!(before, after, "the weights moved");
    assert_eq!(state.updates, 1);
    assert_eq!(state.steps_trained, 64);
    assert_eq!((report.segments, report.steps), (8, 64));
    assert!(report.policy_loss.is_finite() && report.value_loss > 0.0);
    assert!(report.entropy > 0.0 && report.grad_norm > 0.0);
    let accuracy = report.sl_accuracy.expect("every step had an SL batch");
    assert!((0.0..=1.0).contains(&accuracy));
    assert!(report.sl_loss > 0.0);
    assert_eq!(report.beta, 10.0, "the β trained with");
    // The schedule saw an accuracy above its threshold of 0.
    assert!(state.beta.switched);
    // The segments were acted uniformly, not by the learner's initial policy.
    assert!(report.behaviour_kl > 0.0);
    assert_eq!(report.count_bonus_mean, None);
    assert_eq!(report.sil, None);

    // The same inputs give the same update, bit for bit.
    let (again, _, _, after_again) = run(Some(&sl), false);
    assert_eq!(report, again);
    assert_eq!(after, after_again);
}

#[test]
fn without_sl_batches_the_update_is_ppo_alone() {
    let (report, state, _, with_none) = run(None, false);
    assert_eq!(report.sl_accuracy, None);
    assert_eq!(report.sl_loss, 0.0);
    assert!(!state.beta.switched, "no accuracy observed");
    let (_, _, _, with_sl) = run(Some(&sl_batch()), false);
    assert_ne!(with_none, with_sl, "the SL term changes the gradient");
}

#[test]
fn the_count_bonus_rewards_first_visits() {
    let (report, state, _, _) = run(None, true);
    // Every step's embedding (env, t) is distinct: each earns 1/sqrt(1).
    assert_eq!(report.count_bonus_mean, Some(1.0));
    assert_eq!(state.visits.len(), 64);
}
