//! From what actors and buffer send to what the trainer takes: rollout segments become PPO
//! sequences with their targets (Eq. 2), buffer windows become SL sequences (Eq. 3).

use crate::gae::gae;
use envs::Domain;
use policy::{Head, PpoTargets, SequenceBatch};
use protocol::{Action, Embedding, RolloutSegment, SlWindow};

/// The sizes a batch is laid out with.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub feature_dim: usize,
    /// m + 1 embeddings per demonstration chunk.
    pub demo_len: usize,
    pub hidden: usize,
    /// The policy's head: which kind of action a step holds.
    pub head: Head,
    /// A pixel policy's observation: every step of a segment carries its stack.
    pub observation: Option<policy::Observation>,
}

impl Layout {
    /// The layout of batches for a policy of shape `c`.
    pub fn of(c: &policy::PolicyConfig) -> Layout {
        Layout {
            feature_dim: c.feature_dim,
            demo_len: c.demo_len,
            hidden: c.hidden,
            head: c.head,
            observation: c.observation,
        }
    }

    /// Whether `action` is of the kind the head takes (and, continuous, finite).
    fn fits(&self, action: &Action) -> bool {
        match (self.head, action) {
            (Head::Categorical { n_actions }, Action::Discrete(a)) => (*a as usize) < n_actions,
            (Head::Gaussian { .. }, Action::Continuous(a)) => a.iter().all(|v| v.is_finite()),
            _ => false,
        }
    }
}

/// log π(a | …) from one row of the head's policy outputs (logits, or a Gaussian's means
/// with its log-std) for an action [`check_segment`] has matched to the head.
pub fn log_prob(outputs: &[f32], log_std: Option<&[f32]>, action: &Action) -> f32 {
    match (action, log_std) {
        (Action::Discrete(a), None) => policy::log_prob(outputs, *a as usize),
        (Action::Continuous(a), Some(log_std)) => policy::gaussian_log_prob(outputs, log_std, a),
        _ => unreachable!("check_segment matches every action to the head"),
    }
}

/// A segment with its GAE advantages and returns.
pub struct Prepared<'a> {
    pub segment: &'a RolloutSegment,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    /// log π_prox(a_t | …): the learner's policy when the update began ([`set_proximal`]);
    /// until then the behaviour policy's.
    pub proximal_log_probs: Vec<f32>,
}

/// Eq. 2's targets of one segment.
pub fn prepare(segment: &RolloutSegment, gamma: f32, lambda: f32) -> Prepared<'_> {
    let (advantages, returns) = gae(
        &segment.rewards,
        &segment.values,
        &segment.dones,
        segment.bootstrap_value,
        gamma,
        lambda,
    );
    Prepared {
        segment,
        advantages,
        returns,
        proximal_log_probs: segment.log_probs.clone(),
    }
}

/// Decoupled PPO (Hilton et al. 2021, "Batch size-invariance for policy optimization"): the
/// clipped ratio is taken against π_prox, the learner's policy at the update's start, and each
/// step's surrogate is weighted by π_prox/π_behav (truncated at `cap` in [`ppo_batch`]), so
/// segments an older policy collected neither get clipped away wholesale nor push the policy
/// further than ε from where it is. `outputs` are the learner's policy outputs (logits, or
/// means beside `log_std`), `width` per step, batch-major over a [`ppo_batch`] of all
/// `prepared` with `t` steps per sequence. Returns the mean ½(log π_prox − log π_behav)² over
/// the steps: how far the actors' policy was behind.
pub fn set_proximal(
    prepared: &mut [Prepared],
    outputs: &[f32],
    log_std: Option<&[f32]>,
    t: usize,
    width: usize,
) -> f64 {
    let (mut kl, mut steps) = (0.0f64, 0usize);
    for (i, p) in prepared.iter_mut().enumerate() {
        for (step, action) in p.segment.actions.iter().enumerate() {
            let at = (i * t + step) * width;
            let log_prox = log_prob(&outputs[at..at + width], log_std, action);
            let d = f64::from(log_prox - p.segment.log_probs[step]);
            kl += 0.5 * d * d;
            steps += 1;
            p.proximal_log_probs[step] = log_prox;
        }
    }
    kl / steps.max(1) as f64
}

/// Checks a segment's sizes against the layout, so a malformed rollout is rejected before
/// it reaches the trainer.
pub fn check_segment(s: &RolloutSegment, layout: &Layout) -> Result<(), String> {
    let n = s.actions.len();
    let chunk_len = layout.demo_len * layout.feature_dim;
    let lengths = [
        s.chunk.len(),
        s.reset.len(),
        s.log_probs.len(),
        s.values.len(),
        s.rewards.len(),
        s.dones.len(),
        s.embeddings.len(),
    ];
    if lengths.iter().any(|&l| l != n) || s.features.len() != n * layout.feature_dim {
        return Err("per-step fields of different lengths".into());
    }
    if s.h0.len() != layout.hidden {
        return Err(format!(
            "h0 has {} floats, expected {}",
            s.h0.len(),
            layout.hidden
        ));
    }
    if s.chunks.iter().any(|c| c.len() != chunk_len) {
        return Err(format!("a demo chunk is not {chunk_len} floats"));
    }
    if s.chunk.iter().any(|&c| c as usize >= s.chunks.len()) {
        return Err("a step points at a missing demo chunk".into());
    }
    if let Some(a) = s.actions.iter().find(|a| !layout.fits(a)) {
        return Err(format!("action {a:?} is not one the policy's head takes"));
    }
    check_frames(s, layout)?;
    let finite = s
        .features
        .iter()
        .chain(&s.h0)
        .chain(&s.log_probs)
        .chain(&s.values);
    if !finite.chain(&s.rewards).all(|v| v.is_finite()) || !s.bootstrap_value.is_finite() {
        return Err("NaN or infinite values".into());
    }
    Ok(())
}

/// A segment's frames: one stack of the policy's observation per step, or none at all for a
/// policy without observation.
fn check_frames(s: &RolloutSegment, layout: &Layout) -> Result<(), String> {
    let f = &s.frames;
    match layout.observation {
        None if f.is_empty() && f.bytes.is_empty() => Ok(()),
        None => Err("frames for a policy that reads no observation".into()),
        Some(o) => {
            if !frames_of(f.frame_len, f.stack, &o) {
                return Err(format!(
                    "frames of {} bytes in stacks of {}, the policy reads {} of {} × {}",
                    f.frame_len, f.stack, o.channels, o.height, o.width
                ));
            }
            if f.len() != s.actions.len() {
                return Err(format!(
                    "frames for {} steps of {}",
                    f.len(),
                    s.actions.len()
                ));
            }
            f.stacks().map(|_| ())
        }
    }
}

/// B segments padded to the longest, batch-major, with PPO targets: the ratio's centre is
/// π_prox and each step is weighted by min(`weight_cap`, π_prox/π_behav) (decoupled PPO, see
/// [`set_proximal`]; 1 on-policy).
pub fn ppo_batch(
    prepared: &[&Prepared],
    layout: &Layout,
    weight_cap: f32,
) -> (SequenceBatch, PpoTargets) {
    let segments: Vec<&RolloutSegment> = prepared.iter().map(|p| p.segment).collect();
    let batch = segment_sequences(&segments, layout);
    let n = batch.b * batch.t;
    let mut targets = PpoTargets {
        old_log_probs: vec![0.0; n],
        advantages: vec![0.0; n],
        returns: vec![0.0; n],
        old_values: vec![0.0; n],
        behaviour_weights: vec![0.0; n],
    };
    for (i, p) in prepared.iter().enumerate() {
        let s = p.segment;
        for step in 0..s.len() {
            let at = i * batch.t + step;
            let proximal = p.proximal_log_probs[step];
            targets.old_log_probs[at] = proximal;
            targets.behaviour_weights[at] = (proximal - s.log_probs[step]).exp().min(weight_cap);
            targets.advantages[at] = p.advantages[step];
            targets.returns[at] = p.returns[step];
            targets.old_values[at] = s.values[step];
        }
    }
    (batch, targets)
}

/// Segments as B sequences padded to the longest, batch-major, replaying what the actor saw:
/// its GRU state at the start, its resets, the demo chunk in force and the action taken.
pub fn segment_sequences(segments: &[&RolloutSegment], layout: &Layout) -> SequenceBatch {
    let t = segments.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
    let (f, d) = (layout.feature_dim, layout.demo_len);
    let mut batch = empty_batch(segments.len(), t, layout);
    for (i, s) in segments.iter().enumerate() {
        batch.h0[i * layout.hidden..(i + 1) * layout.hidden].copy_from_slice(&s.h0);
        // Checked on arrival (check_segment): every step has its stack.
        let stacks = s.frames.stacks().unwrap_or_default();
        let pixels = layout.observation.map_or(0, |o| o.len());
        for step in 0..s.len() {
            let at = i * t + step;
            batch.features[at * f..(at + 1) * f]
                .copy_from_slice(&s.features[step * f..(step + 1) * f]);
            if let Some(stack) = stacks.get(step) {
                batch.frames[at * pixels..(at + 1) * pixels].copy_from_slice(stack);
            }
            batch.demo_features[at * d * f..(at + 1) * d * f]
                .copy_from_slice(&s.chunks[s.chunk[step] as usize]);
            batch.reset[at] = s.reset[step];
            set_action(&mut batch, at, &s.actions[step]);
            batch.mask[at] = 1.0;
        }
    }
    batch
}

/// SL sequences from buffer windows (Eq. 3): the agent is taken to follow the stored
/// trajectory exactly, so at step i it stands at the window's i-th embedding, its GRU was
/// reset at the window start (a chunk start), and the chunk in force is the window's first
/// m + 1 embeddings (zero rows past the trajectory's end); the target is the stored action.
/// For a pixel policy, o_t is the window's frames; a window without them (its episode came
/// back from disk, or its frames were lost on the way) is left out, all masked.
pub fn sl_batch(windows: &[SlWindow], env: &dyn Domain, layout: &Layout) -> SequenceBatch {
    let b = windows.len();
    let t = windows
        .iter()
        .map(|w| w.actions.len())
        .max()
        .unwrap_or(0)
        .max(1);
    let (f, d) = (layout.feature_dim, layout.demo_len);
    let mut batch = empty_batch(b, t, layout);
    let mut chunk = vec![0.0; d * f];
    let pixels = layout.observation.map_or(0, |o| o.len());
    for (i, w) in windows.iter().enumerate() {
        let stacks = match layout.observation {
            Some(o) => match window_stacks(w, &o) {
                Some(stacks) => stacks,
                None => continue,
            },
            None => Vec::new(),
        };
        chunk_features(env, w.embeddings.iter().map(Some), layout, &mut chunk);
        for (step, action) in w.actions.iter().enumerate() {
            // A stored action of another kind (a buffer of another domain) is not imitated.
            if !layout.fits(action) {
                continue;
            }
            let at = i * t + step;
            env.features(
                &w.embeddings[step],
                &mut batch.features[at * f..(at + 1) * f],
            );
            batch.demo_features[at * d * f..(at + 1) * d * f].copy_from_slice(&chunk);
            if let Some(stack) = stacks.get(step) {
                batch.frames[at * pixels..(at + 1) * pixels].copy_from_slice(stack);
            }
            batch.reset[at] = step == 0;
            set_action(&mut batch, at, action);
            batch.mask[at] = 1.0;
        }
    }
    batch
}

/// A chunk's features into `out` (demo_len × F), as the actor feeds them
/// ([`envs::chunk_features`]): a row per embedding, zero rows where the chunk is padded
/// (`None`) or runs out.
pub(crate) fn chunk_features<'e>(
    env: &dyn Domain,
    rows: impl IntoIterator<Item = Option<&'e Embedding>>,
    layout: &Layout,
    out: &mut [f32],
) {
    let rows = rows.into_iter().take(layout.demo_len);
    envs::chunk_features(env, rows, layout.feature_dim, out);
}

/// Whether frames of `frame_len` bytes in stacks of `stack` are observations of shape `o`.
fn frames_of(frame_len: u32, stack: u32, o: &policy::Observation) -> bool {
    (frame_len as usize, stack as usize) == (o.height * o.width, o.channels)
}

/// A window's stacks, one per action, when it carries them in the policy's shape.
fn window_stacks<'a>(w: &'a SlWindow, o: &policy::Observation) -> Option<Vec<&'a [u8]>> {
    let f = &w.frames;
    let shape = frames_of(f.frame_len, f.stack, o);
    let stacks = f.stacks().ok()?;
    (shape && stacks.len() == w.actions.len()).then_some(stacks)
}

/// Step `at`'s action, in the field its kind goes to (one the layout fits).
fn set_action(batch: &mut SequenceBatch, at: usize, action: &Action) {
    match action {
        Action::Discrete(a) => batch.actions[at] = *a,
        Action::Continuous(a) => {
            batch.action_vectors[at * a.len()..(at + 1) * a.len()].copy_from_slice(a)
        }
    }
}

pub(crate) fn empty_batch(b: usize, t: usize, layout: &Layout) -> SequenceBatch {
    let (f, d) = (layout.feature_dim, layout.demo_len);
    let (discrete, vectors) = match layout.head {
        Head::Categorical { .. } => (b * t, 0),
        Head::Gaussian { dims } => (0, b * t * dims),
    };
    SequenceBatch {
        b,
        t,
        demo_features: vec![0.0; b * t * d * f],
        features: vec![0.0; b * t * f],
        frames: vec![0; b * t * layout.observation.map_or(0, |o| o.len())],
        reset: vec![false; b * t],
        h0: vec![0.0; b * layout.hidden],
        actions: vec![0; discrete],
        action_vectors: vec![0.0; vectors],
        mask: vec![0.0; b * t],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use envs::make_env;
    use protocol::Embedding;

    const LAYOUT: Layout = Layout {
        feature_dim: 3,
        demo_len: 11,
        hidden: 4,
        head: Head::Categorical { n_actions: 5 },
        observation: None,
    };

    fn segment(n: usize) -> RolloutSegment {
        RolloutSegment {
            env: 0,
            h0: vec![0.5; 4],
            chunks: vec![vec![1.0; 33], vec![2.0; 33]],
            features: (0..n * 3).map(|v| v as f32).collect(),
            frames: protocol::FrameSequence::default(),
            embeddings: (0..n as i32)
                .map(|t| Embedding::new(&[t, 0, 0]).unwrap())
                .collect(),
            chunk: (0..n).map(|t| (t >= 1) as u16).collect(),
            reset: (0..n).map(|t| t == 1).collect(),
            actions: (0..n as u32).map(Action::Discrete).collect(),
            log_probs: vec![-1.0; n],
            values: vec![0.0; n],
            rewards: vec![1.0; n],
            dones: vec![false; n],
            bootstrap_value: 0.0,
        }
    }

    #[test]
    fn segments_are_padded_and_masked() {
        let (a, b) = (segment(3), segment(1));
        check_segment(&a, &LAYOUT).unwrap();
        let (pa, pb) = (prepare(&a, 0.99, 0.95), prepare(&b, 0.99, 0.95));
        let (batch, targets) = ppo_batch(&[&pa, &pb], &LAYOUT, 1.0);
        assert_eq!((batch.b, batch.t), (2, 3));
        assert_eq!(batch.mask, vec![1.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
        assert_eq!(batch.actions[..3], [0, 1, 2]);
        assert_eq!(batch.features[3..6], [3.0, 4.0, 5.0]);
        // Step 1 uses the second chunk.
        assert_eq!(batch.demo_features[33], 2.0);
        assert_eq!(batch.demo_features[0], 1.0);
        assert!(batch.reset[1] && !batch.reset[0]);
        assert_eq!(targets.old_log_probs[4], 0.0);
        assert!(targets.advantages[0] > targets.advantages[2]);
        // Before `set_proximal` the behaviour policy is the proximal one: weights 1.
        assert_eq!(targets.behaviour_weights[..4], [1.0; 4]);
        assert_eq!(targets.old_log_probs[0], -1.0);
    }

    #[test]
    fn the_proximal_policy_centres_the_ratio_and_weights_the_steps() {
        let (a, b) = (segment(3), segment(1));
        let mut prepared = vec![prepare(&a, 0.99, 0.95), prepare(&b, 0.99, 0.95)];
        // The learner's logits for each (sequence, step) of a 2 × 3 batch, 3 actions.
        let uniform = [0.0f32; 3];
        let peaked = [0.0f32, 2.0f32.ln(), 0.0];
        let mut logits = Vec::new();
        for row in [uniform, peaked, uniform, peaked, uniform, uniform] {
            logits.extend_from_slice(&row);
        }
        let kl = set_proximal(&mut prepared, &logits, None, 3, 3);
        // Segment a took actions 0, 1, 2; segment b took action 0.
        let third = (1.0f32 / 3.0).ln();
        let half = 0.5f32.ln();
        assert!((prepared[0].proximal_log_probs[0] - third).abs() < 1e-6);
        assert!((prepared[0].proximal_log_probs[1] - half).abs() < 1e-6);
        assert!((prepared[1].proximal_log_probs[0] - 0.25f32.ln()).abs() < 1e-6);
        let expected: f64 = [third, half, third, 0.25f32.ln()]
            .iter()
            .map(|&lp| 0.5 * f64::from(lp + 1.0).powi(2))
            .sum::<f64>()
            / 4.0;
        assert!((kl - expected).abs() < 1e-6, "{kl} vs {expected}");
        let members: Vec<&Prepared> = prepared.iter().collect();
        let (_, targets) = ppo_batch(&members, &LAYOUT, 1.2);
        assert!((targets.old_log_probs[1] - half).abs() < 1e-6);
        // π_prox/π_behav = (1/3)/e⁻¹ ≈ 0.906, and 0.5/e⁻¹ ≈ 1.36 truncated at 1.2.
        assert!((targets.behaviour_weights[0] - (third + 1.0).exp()).abs() < 1e-5);
        assert_eq!(targets.behaviour_weights[1], 1.2);
        assert_eq!(targets.behaviour_weights[4], 0.0, "padding");
    }

    #[test]
    fn a_pixel_policys_segments_bring_every_steps_stack() {
        // 2 frames of 36 × 36 per stack; step t's newest frame is filled with t + 1.
        let o = policy::Observation {
            channels: 2,
            height: 36,
            width: 36,
        };
        let layout = Layout {
            observation: Some(o),
            ..LAYOUT
        };
        let frame = |v: u8| vec![v; 36 * 36];
        let mut s = segment(3);
        s.frames = protocol::FrameSequence::new(36 * 36, 2);
        // The episode starts with its first frame twice, then each step shifts one in.
        let stacks: Vec<Vec<u8>> = (0..3u8)
            .map(|t| [frame(t.max(1)), frame(t + 1)].concat())
            .collect();
        for stack in &stacks {
            s.frames.push(stack);
        }
        assert_eq!(s.frames.bytes.len(), 4 * 36 * 36, "each frame carried once");
        check_segment(&s, &layout).unwrap();
        let batch = segment_sequences(&[&s], &layout);
        assert_eq!(
            batch.frames,
            stacks.concat(),
            "each step's stack, step after step"
        );

        // Frames of another shape, for too few steps, or for a policy without observation.
        let mut other = s.clone();
        other.frames.frame_len = 84 * 84;
        assert!(
            check_segment(&other, &layout)
                .unwrap_err()
                .contains("stacks of 2")
        );
        let mut short = s.clone();
        short.frames.whole.pop();
        assert!(
            check_segment(&short, &layout)
                .unwrap_err()
                .contains("frames for 2 steps")
        );
        assert!(check_segment(&s, &LAYOUT).is_err());
        assert!(check_segment(&segment(3), &layout).is_err());
    }

    #[test]
    fn malformed_segments_are_refused() {
        let mut s = segment(2);
        s.chunk[1] = 7;
        assert!(check_segment(&s, &LAYOUT).is_err());
        let mut s = segment(2);
        s.rewards[0] = f32::NAN;
        assert!(check_segment(&s, &LAYOUT).is_err());
        let mut s = segment(2);
        s.actions.push(Action::Discrete(1));
        assert!(check_segment(&s, &LAYOUT).is_err());
        let mut s = segment(2);
        s.actions[1] = Action::Discrete(5);
        assert!(
            check_segment(&s, &LAYOUT)
                .unwrap_err()
                .contains("Discrete(5)")
        );
        // A continuous action for a categorical head, and the other way round.
        let mut s = segment(2);
        s.actions[0] = Action::Continuous([0.5, 0.5]);
        assert!(check_segment(&s, &LAYOUT).is_err());
        assert!(check_segment(&segment(2), &GAUSSIAN).is_err());
        let mut s = continuous_segment(2);
        s.actions[1] = Action::Continuous([f32::NAN, 0.0]);
        assert!(check_segment(&s, &GAUSSIAN).is_err());
    }

    const GAUSSIAN: Layout = Layout {
        head: Head::Gaussian { dims: 2 },
        ..LAYOUT
    };

    /// [`segment`] with continuous actions (t, −t/2), some outside [−1, 1] as samples can be.
    fn continuous_segment(n: usize) -> RolloutSegment {
        RolloutSegment {
            actions: (0..n)
                .map(|t| Action::Continuous([t as f32, -(t as f32) / 2.0]))
                .collect(),
            ..segment(n)
        }
    }

    #[test]
    fn continuous_actions_reach_the_batch_and_the_proximal_policy() {
        let (a, b) = (continuous_segment(3), continuous_segment(1));
        check_segment(&a, &GAUSSIAN).unwrap();
        let mut prepared = vec![prepare(&a, 0.99, 0.95), prepare(&b, 0.99, 0.95)];
        let members: Vec<&Prepared> = prepared.iter().collect();
        let (batch, _) = ppo_batch(&members, &GAUSSIAN, 1.0);
        assert!(batch.actions.is_empty());
        assert_eq!(
            batch.action_vectors,
            [
                0.0, -0.0, 1.0, -0.5, 2.0, -1.0, 0.0, -0.0, 0.0, 0.0, 0.0, 0.0
            ]
        );
        // Means all 0 and σ = 1 in both components: log π(a) = −|a|²/2 − ln 2π.
        let means = vec![0.0f32; 2 * 3 * 2];
        set_proximal(&mut prepared, &means, Some(&[0.0, 0.0]), 3, 2);
        let ln_2pi = (2.0 * std::f32::consts::PI).ln();
        for (step, a) in [[0.0f32, 0.0], [1.0, -0.5], [2.0, -1.0]].iter().enumerate() {
            let expected = -(a[0] * a[0] + a[1] * a[1]) / 2.0 - ln_2pi;
            let found = prepared[0].proximal_log_probs[step];
            assert!((found - expected).abs() < 1e-5, "{found} vs {expected}");
        }
    }

    #[test]
    fn a_pixel_policys_sl_windows_bring_their_frames_or_are_left_out() {
        let env = make_env("key-door-treasure", None, Some(0)).unwrap();
        let o = policy::Observation {
            channels: 2,
            height: 36,
            width: 36,
        };
        let layout = Layout {
            feature_dim: env.feature_dim(),
            observation: Some(o),
            ..LAYOUT
        };
        let e = |y| Embedding::new(&[1, y, 0]).unwrap();
        let mut frames = protocol::FrameSequence::new(36 * 36, 2);
        let stacks = [vec![3u8; o.len()], vec![9u8; o.len()]];
        for stack in &stacks {
            frames.push(stack);
        }
        let with = SlWindow {
            start: 0,
            trajectory_len: 2,
            embeddings: vec![e(11), e(10), e(9)],
            actions: vec![Action::Discrete(0), Action::Discrete(0)],
            frames,
        };
        let without = SlWindow {
            frames: protocol::FrameSequence::default(),
            ..with.clone()
        };
        let batch = sl_batch(&[with, without], env.as_ref(), &layout);
        assert_eq!((batch.b, batch.t), (2, 2));
        assert_eq!(
            batch.mask,
            [1.0, 1.0, 0.0, 0.0],
            "the window without frames is left out"
        );
        assert_eq!(batch.frames[..2 * o.len()], stacks.concat()[..]);
    }

    #[test]
    fn sl_windows_become_sequences_following_the_trajectory() {
        let env = make_env("key-door-treasure", None, Some(0)).unwrap();
        let e = |x, y| Embedding::new(&[x, y, 0]).unwrap();
        let window = SlWindow {
            start: 8,
            trajectory_len: 12,
            embeddings: vec![e(1, 11), e(1, 10), e(1, 9), e(1, 8), e(1, 7)],
            actions: vec![Action::Discrete(0), Action::Discrete(0)],
            frames: protocol::FrameSequence::default(),
        };
        let n = env.feature_dim();
        let layout = Layout {
            feature_dim: n,
            ..LAYOUT
        };
        let batch = sl_batch(&[window], env.as_ref(), &layout);
        assert_eq!((batch.b, batch.t), (1, 2));
        assert_eq!(batch.actions, vec![0, 0]);
        assert!(batch.reset[0] && !batch.reset[1]);
        let mut f = vec![0.0; n];
        env.features(&e(1, 10), &mut f);
        assert_eq!(batch.features[n..2 * n], f);
        // Chunk rows past the window's embeddings are zero.
        assert!(batch.demo_features[5 * n..11 * n].iter().all(|&v| v == 0.0));
        assert_eq!(
            batch.demo_features[..11 * n],
            batch.demo_features[11 * n..22 * n]
        );
    }
}
