//! Behaviour of the policy crate through its public API.
//!
//! One file on purpose: every test shares the same small configs, random batches and
//! reference computations (log-softmax, losses by hand), and a test binary per topic would
//! link burn once more each, which the build budget of the suite cannot spare.

use policy::{
    Inference, Objectives, Observation, PolicyConfig, PolicyError, PpoHyper, PpoTargets,
    SequenceBatch, SilHyper, SilTargets, StepOutput, TrainStats, Trainer, WEIGHTS_FORMAT_VERSION,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn config() -> PolicyConfig {
    PolicyConfig::categorical(3, 5)
}

/// A trainer with the default hyper-parameters but the learning rate `lr`.
fn trainer_with_lr(c: &PolicyConfig, seed: u64, lr: f64) -> Trainer {
    Trainer::new(
        c,
        seed,
        PpoHyper {
            lr,
            ..PpoHyper::default()
        },
    )
}

fn uniform(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// A batch with random features, demo chunks that change (with a reset) part-way through some
/// sequences, a non-zero h0 for a sequence that never resets, and padding at the end of one.
fn random_batch(c: &PolicyConfig, b: usize, t: usize, seed: u64) -> SequenceBatch {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (l, f) = (c.demo_len, c.feature_dim);
    let mut demo_features = Vec::new();
    let mut reset = Vec::new();
    for seq in 0..b {
        let switch = if seq % 3 == 2 {
            usize::MAX
        } else {
            2 + seq % (t - 2)
        };
        let mut chunk = uniform(&mut rng, l * f, 1.0);
        // The last chunk of a demo is zero-padded.
        chunk[(l - 3) * f..].iter_mut().for_each(|x| *x = 0.0);
        for step in 0..t {
            if step == switch {
                chunk = uniform(&mut rng, l * f, 1.0);
            }
            demo_features.extend_from_slice(&chunk);
            reset.push(step == 0 && seq % 3 != 2 || step == switch);
        }
    }
    let mut mask = vec![1.0; b * t];
    mask[(b - 1) * t + t - 2..b * t]
        .iter_mut()
        .for_each(|m| *m = 0.0);
    SequenceBatch {
        b,
        t,
        demo_features,
        features: uniform(&mut rng, b * t * f, 1.0),
        frames: (0..b * t * c.observation.map_or(0, |o| o.len()))
            .map(|_| rng.random())
            .collect(),
        reset,
        h0: uniform(&mut rng, b * c.hidden, 0.5),
        actions: (0..b * t)
            .map(|_| rng.random_range(0..c.n_actions() as u32))
            .collect(),
        action_vectors: Vec::new(),
        mask,
    }
}

fn random_targets(n: usize, seed: u64) -> PpoTargets {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    PpoTargets {
        old_log_probs: (0..n).map(|_| rng.random_range(-2.0f32..-1.2)).collect(),
        advantages: uniform(&mut rng, n, 1.0),
        returns: uniform(&mut rng, n, 1.0),
        old_values: uniform(&mut rng, n, 0.2),
        behaviour_weights: Vec::new(),
    }
}

/// Replays a batch through `Inference` as the actors would: K = B envs in lockstep, each
/// demo chunk encoded when it comes into force, the agent state zeroed on reset.
fn replay(inf: &Inference, batch: &SequenceBatch) -> (Vec<f32>, Vec<f32>) {
    let c = *inf.config();
    let (b, t, l, f, hid, a) = (
        batch.b,
        batch.t,
        c.demo_len,
        c.feature_dim,
        c.hidden,
        c.n_actions(),
    );
    let chunk = l * f;
    let mut logits = vec![0.0; b * t * a];
    let mut values = vec![0.0; b * t];
    let mut h = batch.h0.clone();
    let mut demo = vec![0.0; b * c.demo_encoding_len()];
    let mut out = StepOutput::default();
    let pixels = c.observation.map_or(0, |o| o.len());
    for step in 0..t {
        let mut x = Vec::new();
        let mut frames = Vec::new();
        for seq in 0..b {
            let i = seq * t + step;
            let features = &batch.demo_features[i * chunk..(i + 1) * chunk];
            if step == 0 || features != &batch.demo_features[(i - 1) * chunk..i * chunk] {
                let enc = inf.encode_demo(features, 1);
                demo[seq * enc.len()..(seq + 1) * enc.len()].copy_from_slice(&enc);
            }
            if batch.reset[i] {
                h[seq * hid..(seq + 1) * hid]
                    .iter_mut()
                    .for_each(|v| *v = 0.0);
            }
            x.extend_from_slice(&batch.features[i * f..(i + 1) * f]);
            frames.extend_from_slice(&batch.frames[i * pixels..(i + 1) * pixels]);
        }
        inf.step_frames_into(&demo, &h, &x, &frames, b, &mut out);
        for seq in 0..b {
            let i = seq * t + step;
            logits[i * a..(i + 1) * a].copy_from_slice(&out.policy[seq * a..(seq + 1) * a]);
            values[i] = out.values[seq];
        }
        h.clone_from(&out.h);
    }
    (logits, values)
}

fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol, "{what}[{i}]: {x} vs {y}");
    }
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn actor_and_learner_compute_the_same_policy() {
    let c = config();
    let mut trainer = trainer_with_lr(&c, 11, 1e-3);
    let batch = random_batch(&c, 6, 9, 1);
    // Compare trained weights, not only the initial ones.
    for i in 0..3 {
        trainer.step(
            Some((&batch, &random_targets(54, i))),
            Some(&random_batch(&c, 4, 5, 100 + i)),
            1.0,
        );
    }
    let inf = Inference::from_weights(&trainer.weights()).expect("weights load");
    let (logits, values) = trainer.evaluate(&batch);
    let (actor_logits, actor_values) = replay(&inf, &batch);
    assert_close(&actor_logits, &logits, 1e-4, "logits");
    assert_close(&actor_values, &values, 1e-4, "values");
    // The outputs depend on the inputs (the comparison is not between constants).
    let spread = logits.iter().cloned().fold(f32::MIN, f32::max)
        - logits.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread > 1e-3, "logits are constant");

    // K = 1 and K = B agree, and the state handed back is the one the next step needs.
    let single = random_batch(&c, 1, 9, 1);
    let (l1, v1) = replay(&inf, &single);
    let (l2, v2) = trainer.evaluate(&single);
    assert_close(&l1, &l2, 1e-4, "single logits");
    assert_close(&v1, &v2, 1e-4, "single values");
}

#[test]
fn a_reset_in_the_middle_of_a_sequence_restarts_the_agent_state() {
    let c = config();
    let trainer = Trainer::new(&c, 5, PpoHyper::default());
    let mut batch = random_batch(&c, 1, 8, 2);
    batch.reset = vec![false; 8];
    batch.reset[4] = true;
    batch.demo_features = batch.demo_features[..c.demo_len * 3].repeat(8);
    let (with_reset, _) = trainer.evaluate(&batch);
    // The same steps from 4 on, as a fresh sequence from a zero state.
    let a = c.n_actions();
    let tail = SequenceBatch {
        b: 1,
        t: 4,
        demo_features: batch.demo_features[4 * c.demo_len * 3..].to_vec(),
        features: batch.features[4 * 3..].to_vec(),
        frames: Vec::new(),
        reset: vec![true, false, false, false],
        h0: vec![0.0; c.hidden],
        actions: batch.actions[4..].to_vec(),
        action_vectors: Vec::new(),
        mask: vec![1.0; 4],
    };
    let (fresh, _) = trainer.evaluate(&tail);
    assert_close(&with_reset[4 * a..], &fresh, 1e-5, "after reset");
    batch.reset[4] = false;
    let (without, _) = trainer.evaluate(&batch);
    assert!(
        without[4 * a..]
            .iter()
            .zip(&fresh)
            .any(|(x, y)| (x - y).abs() > 1e-5),
        "reset had no effect"
    );
}

#[test]
fn weights_round_trip_and_same_seed_gives_same_weights() {
    let c = config();
    let trainer = Trainer::new(&c, 21, PpoHyper::default());
    let bytes = trainer.weights();
    assert_eq!(&bytes[..8], policy::WEIGHTS_MAGIC.as_slice());
    let from_bytes = Inference::from_weights(&bytes).unwrap();
    let fresh = Inference::new(&c, 21);
    assert_eq!(from_bytes.config(), &c);
    let batch = random_batch(&c, 2, 4, 3);
    let (a, va) = replay(&from_bytes, &batch);
    let (b, vb) = replay(&fresh, &batch);
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(bits(&va), bits(&vb));
    assert_eq!(Trainer::new(&c, 21, PpoHyper::default()).weights(), bytes);
    assert_ne!(Trainer::new(&c, 22, PpoHyper::default()).weights(), bytes);

    // load_weights replaces what an engine computes.
    let mut other = Inference::new(&c, 99);
    assert_ne!(bits(&replay(&other, &batch).0), bits(&a));
    other.load_weights(&bytes).unwrap();
    assert_eq!(bits(&replay(&other, &batch).0), bits(&a));
}

#[test]
fn bad_weights_are_reported_not_loaded() {
    let c = config();
    let good = Trainer::new(&c, 1, PpoHyper::default()).weights();
    let msg = |e: PolicyError| {
        let s = e.to_string();
        assert!(!s.contains('\n') && !s.is_empty());
        s
    };

    let mut wrong_magic = good.clone();
    wrong_magic[0] ^= 0xff;
    let e = Inference::from_weights(&wrong_magic).err().unwrap();
    assert!(matches!(e, PolicyError::BadMagic { .. }));
    assert!(msg(e).contains("magic"));

    let mut wrong_version = good.clone();
    wrong_version[8..12].copy_from_slice(&(WEIGHTS_FORMAT_VERSION + 1).to_le_bytes());
    let e = Inference::from_weights(&wrong_version).err().unwrap();
    assert!(matches!(e, PolicyError::UnsupportedVersion { .. }));
    assert!(msg(e).contains(&format!("{}", WEIGHTS_FORMAT_VERSION + 1)));

    for len in [
        0,
        5,
        11,
        20,
        40,
        good.len() / 2,
        good.len() - 9,
        good.len() - 1,
    ] {
        let e = Inference::from_weights(&good[..len]).err().unwrap();
        assert!(
            matches!(
                e,
                PolicyError::Truncated { .. } | PolicyError::BadMagic { .. }
            ),
            "cut at {len}: {e}"
        );
        let s = msg(e);
        assert!(len < 8 || s.contains("truncated"), "{s}");
    }

    let mut flipped = good.clone();
    let mid = good.len() / 2;
    flipped[mid] ^= 0x10;
    assert_eq!(
        Inference::from_weights(&flipped).err(),
        Some(PolicyError::ChecksumMismatch)
    );

    let mut trailing = good.clone();
    trailing.push(0);
    assert!(matches!(
        Inference::from_weights(&trailing).err(),
        Some(PolicyError::Corrupt(_))
    ));

    // A network of another shape: rejected by load_weights, accepted by from_weights.
    let other = PolicyConfig::categorical(3, 18);
    let other_bytes = Trainer::new(&other, 1, PpoHyper::default()).weights();
    let mut engine = Inference::new(&c, 1);
    let e = engine.load_weights(&other_bytes).err().unwrap();
    assert!(matches!(e, PolicyError::ConfigMismatch { .. }));
    assert!(msg(e).contains("n_actions: 18"));
    assert_eq!(
        Inference::from_weights(&other_bytes).unwrap().config(),
        &other
    );

    // Weights are not a checkpoint, and a checkpoint is not weights.
    assert!(matches!(
        Trainer::from_checkpoint(&good).err(),
        Some(PolicyError::BadMagic { .. })
    ));
    let ckpt = Trainer::new(&c, 1, PpoHyper::default()).checkpoint();
    assert!(matches!(
        Inference::from_weights(&ckpt).err(),
        Some(PolicyError::BadMagic { .. })
    ));
    for len in [0, 10, 30, 60, ckpt.len() / 2, ckpt.len() - 1] {
        assert!(
            Trainer::from_checkpoint(&ckpt[..len]).is_err(),
            "checkpoint cut at {len}"
        );
    }
    let mut flipped = ckpt.clone();
    flipped[ckpt.len() - 100] ^= 1;
    assert!(Trainer::from_checkpoint(&flipped).is_err());
}

#[test]
fn checkpoint_resumes_training_identically() {
    let c = config();
    let hyper = PpoHyper {
        lr: 7e-4,
        clip: 0.2,
        value_coef: 0.4,
        entropy_coef: 0.02,
        max_grad_norm: 0.7,
    };
    let mut a = Trainer::new(&c, 3, hyper);
    let batch = random_batch(&c, 4, 6, 7);
    let sl = random_batch(&c, 3, 5, 8);
    for i in 0..3 {
        a.step(Some((&batch, &random_targets(24, i))), Some(&sl), 2.0);
    }
    let mut b = Trainer::from_checkpoint(&a.checkpoint()).expect("checkpoint loads");
    assert_eq!(b.hyper(), &hyper);
    assert_eq!(b.updates(), 3);
    assert_eq!(b.weights(), a.weights());
    let targets = random_targets(24, 9);
    let sa = a.step(Some((&batch, &targets)), Some(&sl), 2.0);
    let sb = b.step(Some((&batch, &targets)), Some(&sl), 2.0);
    assert_eq!(sa, sb);
    assert_eq!(a.weights(), b.weights());
    // A restored trainer writes the same checkpoint, byte for byte.
    assert_eq!(
        Trainer::from_checkpoint(&a.checkpoint())
            .unwrap()
            .checkpoint(),
        a.checkpoint()
    );
}

#[test]
fn gradient_shards_split_the_step_without_changing_it() {
    let c = config();
    // Uneven shards (7 PPO and 5 SL sequences over 3), padding in one of them.
    let ppo = random_batch(&c, 7, 6, 21);
    let targets = random_targets(42, 22);
    let sl = random_batch(&c, 5, 4, 23);
    let trained = |shards: usize| {
        let mut t = Trainer::new(&c, 5, PpoHyper::default());
        t.set_shards(shards);
        let stats: Vec<TrainStats> = (0..2)
            .map(|_| t.step(Some((&ppo, &targets)), Some(&sl), 2.0))
            .collect();
        (t.evaluate(&ppo), stats)
    };
    let ((logits1, values1), stats1) = trained(1);
    let ((logits3, values3), stats3) = trained(3);
    assert_close(&logits1, &logits3, 1e-5, "logits after sharded steps");
    assert_close(&values1, &values3, 1e-5, "values after sharded steps");
    for (a, b) in stats1.iter().zip(&stats3) {
        let pairs = [
            (a.policy_loss, b.policy_loss, "policy loss"),
            (a.value_loss, b.value_loss, "value loss"),
            (a.entropy, b.entropy, "entropy"),
            (a.sl_loss, b.sl_loss, "sl loss"),
            (a.sl_accuracy, b.sl_accuracy, "sl accuracy"),
            (a.approx_kl, b.approx_kl, "approx kl"),
            (a.clip_fraction, b.clip_fraction, "clip fraction"),
            (a.grad_norm, b.grad_norm, "grad norm"),
        ];
        for (x, y, what) in pairs {
            assert!(
                (x - y).abs() <= 1e-5 * x.abs().max(1.0),
                "{what}: {x} vs {y}"
            );
        }
    }
    // The step learnt something, so the comparison is not between untouched weights.
    let (fresh, _) = Trainer::new(&c, 5, PpoHyper::default()).evaluate(&ppo);
    assert!(
        fresh
            .iter()
            .zip(&logits1)
            .any(|(a, b)| (a - b).abs() > 1e-4),
        "training changed nothing"
    );
}

#[test]
fn same_seed_gives_bit_identical_training() {
    let c = config();
    let run = || {
        let mut t = Trainer::new(&c, 17, PpoHyper::default());
        let batch = random_batch(&c, 8, 8, 4);
        let sl = random_batch(&c, 8, 4, 5);
        let stats: Vec<_> = (0..3)
            .map(|i| t.step(Some((&batch, &random_targets(64, i))), Some(&sl), 1.0))
            .collect();
        (t.weights(), stats)
    };
    let (w1, s1) = run();
    let (w2, s2) = run();
    assert_eq!(w1, w2);
    assert_eq!(s1, s2);
    assert_ne!(
        w1,
        Trainer::new(&c, 17, PpoHyper::default()).weights(),
        "training changed nothing"
    );
}

#[test]
fn behaviour_weights_scale_each_steps_surrogate() {
    let c = config();
    let batch = random_batch(&c, 4, 6, 8);
    let step = |weights: Vec<f32>| {
        let mut t = Trainer::new(&c, 3, PpoHyper::default());
        let targets = PpoTargets {
            behaviour_weights: weights,
            ..random_targets(24, 9)
        };
        (t.step(Some((&batch, &targets)), None, 0.0), t.weights())
    };
    let (plain, plain_weights) = step(Vec::new());
    let (ones, ones_weights) = step(vec![1.0; 24]);
    assert_eq!(plain, ones, "weights of 1 are the on-policy case");
    assert_eq!(plain_weights, ones_weights);
    // The surrogate is linear in the weight: doubling every weight doubles the policy loss
    // and leaves the value and entropy terms alone.
    let (doubled, doubled_weights) = step(vec![2.0; 24]);
    assert!(plain.policy_loss.abs() > 1e-4, "{plain:?}");
    assert!((doubled.policy_loss - 2.0 * plain.policy_loss).abs() < 1e-5);
    assert_eq!(doubled.value_loss, plain.value_loss);
    assert_eq!(doubled.entropy, plain.entropy);
    assert_ne!(doubled_weights, plain_weights);
}

/// Shards per step where the order of the gradient sum shows: float addition is commutative,
/// so two shards give the same sum in either order, but ((g0 + g1) + g2) + g3 and the same
/// shards added as they finish differ in their last bits.
const ORDER_SENSITIVE_SHARDS: usize = 4;

/// Weights and per-step statistics after eight PPO + SL steps on the same batches, split
/// into `shards` gradient shards.
fn sharded_training(shards: usize) -> (Vec<u8>, Vec<TrainStats>) {
    let c = config();
    // A high rate and clipping out of the way, so that eight steps move the losses clearly.
    let mut t = Trainer::new(
        &c,
        17,
        PpoHyper {
            lr: 1e-2,
            max_grad_norm: 10.0,
            ..PpoHyper::default()
        },
    );
    t.set_shards(shards);
    let batch = random_batch(&c, 24, 8, 4);
    let targets = random_targets(24 * 8, 6);
    let sl = random_batch(&c, 24, 8, 5);
    let stats = (0..8)
        .map(|_| t.step(Some((&batch, &targets)), Some(&sl), 1.0))
        .collect();
    (t.weights(), stats)
}

/// FNV-1a over the weights' bytes and the bits of every statistic.
fn digest((weights, stats): &(Vec<u8>, Vec<TrainStats>)) -> String {
    let stat_bytes = stats.iter().flat_map(|s| {
        [
            s.policy_loss,
            s.value_loss,
            s.entropy,
            s.sl_loss,
            s.sl_accuracy,
            s.approx_kl,
            s.clip_fraction,
            s.grad_norm,
        ]
        .into_iter()
        .flat_map(f32::to_le_bytes)
    });
    let hash = weights
        .iter()
        .copied()
        .chain(stat_bytes)
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
    format!("{hash:016x}")
}

#[test]
#[ignore = "run in a child process by sharded_training_is_bit_identical_on_one_core_or_two"]
fn sharded_training_digest_child() {
    println!(
        "DIGEST {}",
        digest(&sharded_training(ORDER_SENSITIVE_SHARDS))
    );
}

/// The digest [`sharded_training_digest_child`] prints, run in a child process started
/// through `launcher` (e.g. `taskset -c 0`) or directly.
fn digest_in_child(launcher: &[&str]) -> String {
    let exe = std::env::current_exe().unwrap();
    let mut command = match launcher {
        [] => std::process::Command::new(&exe),
        [program, args @ ..] => {
            let mut c = std::process::Command::new(program);
            c.args(args).arg(&exe);
            c
        }
    };
    let out = command
        .args([
            "sharded_training_digest_child",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .output()
        .expect("child test runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "child {launcher:?} failed: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // libtest may print the test's name on the same line first.
    stdout
        .lines()
        .find_map(|l| l.split("DIGEST ").nth(1).map(str::to_owned))
        .unwrap_or_else(|| panic!("child {launcher:?} printed no digest: {stdout}"))
}

/// Whether `taskset -c <cpus> true` runs here.
fn taskset_runs(cpus: &str) -> bool {
    std::process::Command::new("taskset")
        .args(["-c", cpus, "true"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Sharded steps race each other on threads of their own; the sum of their gradients must not
/// depend on which finished first, so repeated runs, a process pinned to one core (where the
/// shards run one after another in whatever order the scheduler picks) and one on two cores
/// (where they overlap) all end with the same bits.
#[test]
fn sharded_training_is_bit_identical_on_one_core_or_two() {
    // Every shard count learns: on the repeated batches both losses fall.
    let runs: Vec<_> = [1, 2, ORDER_SENSITIVE_SHARDS]
        .into_iter()
        .map(|shards| (shards, sharded_training(shards)))
        .collect();
    for (shards, (_, stats)) in &runs {
        let (first, last) = (stats[0], stats[stats.len() - 1]);
        assert!(
            last.sl_loss < 0.98 * first.sl_loss && last.policy_loss < first.policy_loss - 0.01,
            "{shards} shards: SL loss went from {} to {}, PPO surrogate from {} to {}",
            first.sl_loss,
            last.sl_loss,
            first.policy_loss,
            last.policy_loss
        );
    }
    // The shard count changes the bits (the order of float sums), so the comparisons below
    // are between runs that could differ.
    let reference = digest(&runs[2].1);
    assert_ne!(digest(&runs[0].1), reference);

    for run in 0..3 {
        assert_eq!(
            digest(&sharded_training(ORDER_SENSITIVE_SHARDS)),
            reference,
            "repeated run {run} in the same process"
        );
    }
    assert_eq!(digest_in_child(&[]), reference, "child process");
    // The one-core and two-core runs are what this test is for: without taskset (Debian's
    // util-linux) or two cores it fails rather than pass having checked less.
    assert!(
        taskset_runs("0"),
        "taskset -c 0 does not run: install util-linux for the one-core run"
    );
    assert_eq!(
        digest_in_child(&["taskset", "-c", "0"]),
        reference,
        "child pinned to core 0"
    );
    assert!(
        taskset_runs("0,1"),
        "taskset -c 0,1 fails: the two-core run needs two cores allowed to this process (README: 2 or more cores)"
    );
    assert_eq!(
        digest_in_child(&["taskset", "-c", "0,1"]),
        reference,
        "child on cores 0 and 1"
    );
}

#[test]
fn masked_steps_contribute_nothing() {
    let c = config();
    let batch = random_batch(&c, 3, 6, 12);
    let targets = random_targets(18, 13);
    let mut garbage = batch.clone();
    let mut garbage_targets = targets.clone();
    for i in 0..18 {
        if batch.mask[i] == 0.0 {
            garbage.actions[i] = 4_000_000;
            garbage.features[i * 3..i * 3 + 3].copy_from_slice(&[9.0, -7.0, 3.0]);
            garbage_targets.old_log_probs[i] = f32::NAN;
            garbage_targets.advantages[i] = 1e6;
            garbage_targets.returns[i] = f32::INFINITY;
            garbage_targets.old_values[i] = -3.0;
        }
    }
    let mut a = Trainer::new(&c, 2, PpoHyper::default());
    let mut b = Trainer::new(&c, 2, PpoHyper::default());
    let sa = a.step(Some((&batch, &targets)), Some(&batch), 1.0);
    let sb = b.step(Some((&garbage, &garbage_targets)), Some(&garbage), 1.0);
    assert!(sa.policy_loss.is_finite() && sa.grad_norm > 0.0);
    assert_eq!(sa, sb);
    assert_eq!(a.weights(), b.weights());
}

fn log_softmax(logits: &[f32]) -> Vec<f32> {
    let max = logits.iter().cloned().fold(f32::MIN, f32::max);
    let lse = max + logits.iter().map(|l| (l - max).exp()).sum::<f32>().ln();
    logits.iter().map(|l| l - lse).collect()
}

#[test]
fn sl_loss_is_the_mean_negative_log_likelihood_of_the_demo_actions() {
    let c = config();
    let mut t = Trainer::new(&c, 8, PpoHyper::default());
    let batch = random_batch(&c, 4, 5, 30);
    let (logits, _) = t.evaluate(&batch);
    let a = c.n_actions();
    let (mut nll, mut n) = (0.0f32, 0.0f32);
    for i in 0..20 {
        if batch.mask[i] != 0.0 {
            nll -= log_softmax(&logits[i * a..(i + 1) * a])[batch.actions[i] as usize];
            n += 1.0;
        }
    }
    let stats = t.step(None, Some(&batch), 1.0);
    assert!(
        (stats.sl_loss - nll / n).abs() < 1e-4,
        "{} vs {}",
        stats.sl_loss,
        nll / n
    );
    assert_eq!(stats.policy_loss, 0.0);
}

/// One self-imitation step on `batch` with every return `value + gap`.
fn sil_step(t: &mut Trainer, batch: &SequenceBatch, gap: f32) -> TrainStats {
    let (_, values) = t.evaluate(batch);
    let targets = SilTargets {
        returns: values.iter().map(|v| v + gap).collect(),
        weights: batch.mask.clone(),
        count: batch.mask.iter().sum(),
    };
    t.step_with(Objectives {
        sil: Some((batch, &targets)),
        ..Objectives::default()
    })
}

#[test]
fn self_imitation_imitates_only_what_returned_more_than_expected() {
    let c = config();
    let batch = random_batch(&c, 4, 6, 40);
    let log_pa = |t: &Trainer| {
        let (logits, _) = t.evaluate(&batch);
        let a = c.n_actions();
        (0..batch.b * batch.t)
            .filter(|&i| batch.mask[i] != 0.0)
            .map(|i| log_softmax(&logits[i * a..(i + 1) * a])[batch.actions[i] as usize])
            .sum::<f32>()
    };
    let mut worse = Trainer::new(&c, 8, PpoHyper::default());
    let before = (worse.weights(), log_pa(&worse));
    // R ≤ V everywhere: nothing to imitate, the step changes nothing.
    let stats = sil_step(&mut worse, &batch, -0.5);
    assert_eq!((stats.sil_policy_loss, stats.sil_value_loss), (0.0, 0.0));
    assert_eq!(worse.weights(), before.0);

    let mut better = trainer_with_lr(&c, 8, 3e-3);
    better.set_sil(SilHyper {
        value_coef: 0.01,
        max_advantage: 1.0,
    });
    let first = sil_step(&mut better, &batch, 2.0);
    // The advantage is clipped at 1 in the policy term: the loss is the mean −log π(a).
    assert!(
        (first.sil_policy_loss + before.1 / 22.0).abs() < 1e-4,
        "{first:?}"
    );
    assert!((first.sil_value_loss - 2.0).abs() < 1e-4, "{first:?}");
    for _ in 0..20 {
        sil_step(&mut better, &batch, 2.0);
    }
    assert!(
        log_pa(&better) > before.1 + 1.0,
        "the replayed actions got likelier: {} → {}",
        before.1,
        log_pa(&better)
    );
}

/// A grid walk: the demo is a path of adjacent cells, the agent stands on the demo's cell t,
/// and the right action is the move to the demo's next cell (noop at the end of the chunk).
fn walk_batch(c: &PolicyConfig, b: usize, rng: &mut ChaCha8Rng) -> SequenceBatch {
    const SIZE: i32 = 10;
    const MOVES: [(i32, i32); 4] = [(0, -1), (0, 1), (-1, 0), (1, 0)];
    let (l, f) = (c.demo_len, c.feature_dim);
    let t = l;
    let mut batch = SequenceBatch {
        b,
        t,
        h0: vec![0.0; b * c.hidden],
        ..SequenceBatch::default()
    };
    for _ in 0..b {
        let mut cell = (rng.random_range(0..SIZE), rng.random_range(0..SIZE));
        let mut path = vec![cell];
        let mut moves = Vec::new();
        while path.len() < l {
            let m = rng.random_range(0..4usize);
            let next = (cell.0 + MOVES[m].0, cell.1 + MOVES[m].1);
            if (0..SIZE).contains(&next.0) && (0..SIZE).contains(&next.1) {
                cell = next;
                path.push(cell);
                moves.push(m as u32);
            }
        }
        moves.push(4);
        let feat = |p: (i32, i32)| [p.0 as f32 / SIZE as f32, p.1 as f32 / SIZE as f32, 1.0];
        let chunk: Vec<f32> = path.iter().flat_map(|&p| feat(p)).collect();
        for step in 0..t {
            batch.demo_features.extend_from_slice(&chunk);
            batch.features.extend_from_slice(&feat(path[step]));
            batch.reset.push(step == 0);
            batch.actions.push(moves[step]);
            batch.mask.push(1.0);
        }
        debug_assert_eq!(chunk.len(), l * f);
    }
    batch
}

#[test]
fn supervised_imitation_learns_to_follow_the_demo() {
    let c = config();
    let mut t = trainer_with_lr(&c, 4, 3e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut recent = Vec::new();
    let mut first = None;
    for step in 0..800 {
        let stats = t.step(None, Some(&walk_batch(&c, 32, &mut rng)), 1.0);
        first.get_or_insert(stats.sl_accuracy);
        recent.push(stats.sl_accuracy);
        if recent.len() > 10 {
            recent.remove(0);
        }
        let mean = recent.iter().sum::<f32>() / recent.len() as f32;
        if recent.len() == 10 && mean > 0.9 {
            println!(
                "SL accuracy {mean:.3} after {step} steps (first {:.3})",
                first.unwrap()
            );
            return;
        }
    }
    panic!("SL accuracy stayed at {:?}", recent);
}

#[test]
fn ppo_raises_the_probability_of_the_advantageous_action() {
    let c = config();
    let mut t = trainer_with_lr(&c, 6, 1e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let b = 64;
    let (l, f) = (c.demo_len, c.feature_dim);
    let batch = |actions: Vec<u32>| SequenceBatch {
        b,
        t: 1,
        demo_features: vec![0.0; b * l * f],
        features: vec![0.5; b * f],
        frames: Vec::new(),
        reset: vec![true; b],
        h0: vec![0.0; b * c.hidden],
        actions,
        action_vectors: Vec::new(),
        mask: vec![1.0; b],
    };
    let probe = batch(vec![0; b]);
    let prob_good = |t: &Trainer| log_softmax(&t.evaluate(&probe).0[..5])[2].exp();
    let before = prob_good(&t);
    assert!(
        (before - 0.2).abs() < 0.05,
        "initial policy is near uniform: {before}"
    );
    for iteration in 0..60 {
        let (logits, values) = t.evaluate(&probe);
        let logp = log_softmax(&logits[..5]);
        let probs: Vec<f32> = logp.iter().map(|l| l.exp()).collect();
        let actions: Vec<u32> = (0..b)
            .map(|_| {
                let mut u = rng.random::<f32>();
                (0..5)
                    .find(|&a| {
                        u -= probs[a];
                        u < 0.0
                    })
                    .unwrap_or(4) as u32
            })
            .collect();
        let targets = PpoTargets {
            old_log_probs: actions.iter().map(|&a| logp[a as usize]).collect(),
            advantages: actions
                .iter()
                .map(|&a| if a == 2 { 1.0 } else { -1.0 })
                .collect(),
            returns: actions
                .iter()
                .map(|&a| if a == 2 { 1.0 } else { -1.0 })
                .collect(),
            old_values: values.clone(),
            behaviour_weights: Vec::new(),
        };
        let stats = t.step(Some((&batch(actions), &targets)), None, 0.0);
        if iteration == 0 {
            assert!(
                (stats.entropy - 5f32.ln()).abs() < 0.01,
                "entropy {}",
                stats.entropy
            );
            assert!(stats.approx_kl.abs() < 1e-6 && stats.clip_fraction == 0.0);
        }
    }
    let after = prob_good(&t);
    assert!(after > 0.6, "π(good) went from {before} to {after}");
}

fn gaussian_config() -> PolicyConfig {
    PolicyConfig::gaussian(3, 2)
}

/// [`random_batch`] with continuous actions of `c`'s Gaussian head instead of indices, some
/// of them outside [−1, 1] as a sampled action can be.
fn random_continuous_batch(c: &PolicyConfig, b: usize, t: usize, seed: u64) -> SequenceBatch {
    let mut batch = random_batch(c, b, t, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1000);
    batch.actions.clear();
    batch.action_vectors = uniform(&mut rng, b * t * c.n_actions(), 1.5);
    batch
}

/// −mean log π(a) over the real steps by the host density, from the trainer's own means.
fn gaussian_nll(t: &Trainer, batch: &SequenceBatch) -> f32 {
    let d = t.config().n_actions();
    let (means, _) = t.evaluate(batch);
    let log_std = t.log_std().expect("a Gaussian head");
    let (mut nll, mut n) = (0.0f32, 0.0f32);
    for i in 0..batch.b * batch.t {
        if batch.mask[i] != 0.0 {
            let (m, a) = (
                &means[i * d..(i + 1) * d],
                &batch.action_vectors[i * d..(i + 1) * d],
            );
            nll -= policy::gaussian_log_prob(m, &log_std, a);
            n += 1.0;
        }
    }
    nll / n
}

#[test]
fn a_gaussian_policy_is_the_same_for_actor_and_learner() {
    let c = gaussian_config();
    let mut trainer = trainer_with_lr(&c, 11, 1e-2);
    assert_eq!(trainer.log_std(), Some(vec![0.0, 0.0]), "σ = 1 at first");
    let batch = random_continuous_batch(&c, 6, 9, 1);
    for i in 0..3 {
        trainer.step(
            Some((&batch, &random_targets(54, i))),
            Some(&random_continuous_batch(&c, 4, 5, 100 + i)),
            1.0,
        );
    }
    let log_std = trainer.log_std().unwrap();
    assert!(
        log_std.iter().all(|s| *s != 0.0),
        "log-std is learned: {log_std:?}"
    );
    let weights = trainer.weights();
    let inf = Inference::from_weights(&weights).expect("weights load");
    assert_eq!(inf.config(), &c);
    assert_eq!(inf.log_std(), Some(log_std.as_slice()));
    let (means, values) = trainer.evaluate(&batch);
    let (actor_means, actor_values) = replay(&inf, &batch);
    assert_close(&actor_means, &means, 1e-4, "means");
    assert_close(&actor_values, &values, 1e-4, "values");
    // A categorical engine refuses Gaussian weights, and the checkpoint keeps the log-std.
    let mut categorical = Inference::new(&PolicyConfig::categorical(3, 2), 1);
    assert!(matches!(
        categorical.load_weights(&weights),
        Err(PolicyError::ConfigMismatch { .. })
    ));
    let restored = Trainer::from_checkpoint(&trainer.checkpoint()).unwrap();
    assert_eq!(restored.log_std(), Some(log_std));
    assert_eq!(restored.weights(), weights);
}

#[test]
fn gaussian_losses_follow_the_normal_density() {
    let c = gaussian_config();
    let mut t = Trainer::new(&c, 8, PpoHyper::default());
    let batch = random_continuous_batch(&c, 4, 5, 30);
    let expected = gaussian_nll(&t, &batch);
    // Garbage on the padding changes nothing.
    let mut garbage = batch.clone();
    for i in 0..batch.b * batch.t {
        if batch.mask[i] == 0.0 {
            garbage.action_vectors[i * 2..i * 2 + 2].copy_from_slice(&[f32::NAN, 1e9]);
        }
    }
    let mut twin = Trainer::new(&c, 8, PpoHyper::default());
    let stats = t.step(None, Some(&batch), 1.0);
    assert_eq!(twin.step(None, Some(&garbage), 1.0), stats);
    assert!(
        (stats.sl_loss - expected).abs() < 1e-4,
        "{} vs {expected}",
        stats.sl_loss
    );
    // Actions up to 1.5 away from means near 0: few within 0.1 in both components.
    assert!((0.0..0.2).contains(&stats.sl_accuracy), "{stats:?}");
    // The entropy of N(μ, I) in two dimensions, 1 + ln 2π, whatever the means.
    let fresh = Trainer::new(&c, 9, PpoHyper::default()).step(
        Some((&batch, &random_targets(20, 3))),
        None,
        0.0,
    );
    let two_d = 1.0 + (2.0 * std::f32::consts::PI).ln();
    assert!((fresh.entropy - two_d).abs() < 1e-4, "{}", fresh.entropy);
}

#[test]
fn ppo_moves_the_gaussian_towards_the_advantageous_actions() {
    let c = gaussian_config();
    let mut t = trainer_with_lr(&c, 6, 3e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (b, l, f) = (64, c.demo_len, c.feature_dim);
    let batch = |action_vectors: Vec<f32>| SequenceBatch {
        b,
        t: 1,
        demo_features: vec![0.0; b * l * f],
        features: vec![0.5; b * f],
        frames: Vec::new(),
        reset: vec![true; b],
        h0: vec![0.0; b * c.hidden],
        actions: Vec::new(),
        action_vectors,
        mask: vec![1.0; b],
    };
    let probe = batch(vec![0.0; 2 * b]);
    let mean = |t: &Trainer| t.evaluate(&probe).0[..2].to_vec();
    let before = mean(&t);
    assert!(before.iter().all(|m| m.abs() < 0.05), "{before:?}");
    // Moving right pays, moving left costs; the vertical component does not matter.
    for _ in 0..60 {
        let (outputs, values) = t.evaluate(&probe);
        let m = &outputs[..2];
        let log_std = t.log_std().unwrap();
        let mut actions = Vec::with_capacity(2 * b);
        let mut old_log_probs = Vec::with_capacity(b);
        for _ in 0..b {
            let a: Vec<f32> = (0..2)
                .map(|d| {
                    let (u1, u2) = (rng.random::<f32>().max(1e-9), rng.random::<f32>());
                    let z = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f32::consts::PI * u2).cos();
                    m[d] + log_std[d].exp() * z
                })
                .collect();
            old_log_probs.push(policy::gaussian_log_prob(m, &log_std, &a));
            actions.extend(a);
        }
        let pays: Vec<f32> = actions
            .chunks(2)
            .map(|a| if a[0] > 0.0 { 1.0 } else { -1.0 })
            .collect();
        let targets = PpoTargets {
            old_log_probs,
            advantages: pays.clone(),
            returns: pays,
            old_values: values.clone(),
            behaviour_weights: Vec::new(),
        };
        t.step(Some((&batch(actions), &targets)), None, 0.0);
    }
    let after = mean(&t);
    assert!(
        after[0] > before[0] + 0.3 && after[0] > 3.0 * after[1].abs(),
        "mean {before:?} → {after:?}"
    );
}

/// A pixel policy small enough for a debug build: 2 frames of 36 × 36, the smallest the
/// torso takes.
fn pixel_config() -> PolicyConfig {
    config().with_observation(Observation {
        channels: 2,
        height: 36,
        width: 36,
    })
}

#[test]
fn a_pixel_policy_is_the_same_for_actor_and_learner() {
    let c = pixel_config();
    let mut trainer = trainer_with_lr(&c, 12, 1e-3);
    let batch = random_batch(&c, 4, 6, 31);
    for i in 0..2 {
        trainer.step(
            Some((&batch, &random_targets(24, i))),
            Some(&random_batch(&c, 3, 5, 200 + i)),
            1.0,
        );
    }
    let bytes = trainer.weights();
    let inf = Inference::from_weights(&bytes).expect("weights load");
    assert_eq!(inf.config(), &c);
    let (logits, values) = trainer.evaluate(&batch);
    let (actor_logits, actor_values) = replay(&inf, &batch);
    assert_close(&actor_logits, &logits, 1e-4, "logits");
    assert_close(&actor_values, &values, 1e-4, "values");

    // The frames reach the output: other pixels, other logits.
    let mut other = batch.clone();
    other.frames.iter_mut().for_each(|p| *p = 255 - *p);
    let (other_logits, _) = trainer.evaluate(&other);
    assert!(
        logits
            .iter()
            .zip(&other_logits)
            .any(|(x, y)| (x - y).abs() > 1e-4),
        "the frames change nothing"
    );

    // A checkpoint restores the torso with the rest.
    let restored = Trainer::from_checkpoint(&trainer.checkpoint()).expect("checkpoint loads");
    assert_eq!(restored.weights(), bytes);
    // Weights of a policy without observation are refused by a pixel policy.
    let mut plain = Inference::new(&c, 1);
    let e = plain
        .load_weights(&Trainer::new(&config(), 1, PpoHyper::default()).weights())
        .unwrap_err();
    assert!(matches!(e, PolicyError::ConfigMismatch { .. }), "{e}");
}

#[test]
fn a_pixel_policy_learns_what_only_the_frames_tell() {
    // Every step has the same embedding and demo; only the frames differ (dark or bright),
    // and the demo's action follows them. Without the torso no policy can tell them apart.
    let c = pixel_config();
    let mut t = trainer_with_lr(&c, 8, 1e-3);
    let (b, l, f, o) = (32, c.demo_len, c.feature_dim, c.observation.unwrap());
    let bright: Vec<bool> = (0..b).map(|i| i % 2 == 0).collect();
    let batch = SequenceBatch {
        b,
        t: 1,
        demo_features: vec![0.0; b * l * f],
        features: vec![0.5; b * f],
        frames: bright
            .iter()
            .flat_map(|&on| vec![if on { 230 } else { 20 }; o.len()])
            .collect(),
        reset: vec![true; b],
        h0: vec![0.0; b * c.hidden],
        actions: bright.iter().map(|&on| if on { 1 } else { 3 }).collect(),
        action_vectors: Vec::new(),
        mask: vec![1.0; b],
    };
    let first = t.step(None, Some(&batch), 1.0);
    assert!(first.sl_accuracy <= 0.5 + 1e-6, "{}", first.sl_accuracy);
    let mut last = first;
    for _ in 0..60 {
        last = t.step(None, Some(&batch), 1.0);
    }
    assert_eq!(
        last.sl_accuracy, 1.0,
        "loss {} → {}",
        first.sl_loss, last.sl_loss
    );
    let (logits, _) = t.evaluate(&batch);
    let argmax = |row: &[f32]| (0..5).max_by(|&i, &j| row[i].total_cmp(&row[j])).unwrap();
    assert_eq!(argmax(&logits[..5]), 1, "bright frame");
    assert_eq!(argmax(&logits[5..10]), 3, "dark frame");
}

#[test]
#[should_panic(expected = "frames")]
fn a_pixel_batch_without_its_frames_is_refused() {
    let c = pixel_config();
    let mut t = Trainer::new(&c, 1, PpoHyper::default());
    let mut batch = random_batch(&c, 2, 3, 1);
    batch.frames.pop();
    t.step(None, Some(&batch), 1.0);
}
