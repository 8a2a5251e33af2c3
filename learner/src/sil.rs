//! PPO+SIL's replay (Oh et al. 2018, "Self-Imitation Learning", §3.1 and Appendix A): the
//! learner's past steps with the discounted returns their episodes went on to collect, drawn
//! with probability ∝ p^α where p is how much better than expected they did, (R − V)+.
//!
//! The policy is recurrent, so the replay keeps whole rollout segments (with the GRU state
//! the actor started them from) rather than single steps, and a segment's priority is the
//! mean (R − V)+ of its steps.
//!
//! The replay is saved next to each learner checkpoint ([`REPLAY_FILE`]: a
//! [`protocol::framed`] file under `DTSILSIL` whose body is the postcard of the replay's
//! contents), so a resumed PPO+SIL run goes on imitating what it had found instead of
//! starting from an empty replay.

use crate::batch::{Layout, check_segment, segment_sequences};
use crate::error::StateFileError;
use crate::gae::gae;
use experiment::config::SilConfig;
use policy::{SequenceBatch, SilTargets};
use protocol::RolloutSegment;
use protocol::framed::{self, FrameError};
use rand::RngExt;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

/// The replay's file in a run folder.
pub const REPLAY_FILE: &str = "sil_replay.bin";
const KIND: &str = "the PPO+SIL replay";
const MAGIC: &[u8; 8] = b"DTSILSIL";
/// The replay file's format version (its body is the postcard of [`RolloutSegment`]s).
pub const FORMAT_VERSION: u32 = 3;

/// Keeps a never-drawn priority above zero, so every stored segment can be drawn again once
/// the value function has moved.
const MIN_PRIORITY: f32 = 1e-6;

#[derive(Serialize, Deserialize)]
struct Entry {
    segment: RolloutSegment,
    /// R_t per step.
    returns: Vec<f32>,
    /// p^α.
    weight: f64,
}

/// The replayed segments of one training step, and where they came from.
pub struct SilDraw {
    pub sequences: SequenceBatch,
    indices: Vec<usize>,
    /// Per sequence, the importance-sampling weight (N·P(i))^−β / max_j (N·P(j))^−β.
    weights: Vec<f32>,
}

/// The replay file keeps the segments; settings and the step count come from the loader.
#[derive(Serialize, Deserialize)]
pub struct SilReplay {
    #[serde(skip)]
    config: SilConfig,
    #[serde(skip)]
    gamma: f32,
    /// Segments of episodes still running, per (actor, env), oldest first.
    open: BTreeMap<(u32, u32), Vec<RolloutSegment>>,
    entries: VecDeque<Entry>,
    #[serde(skip)]
    steps: usize,
}

impl SilReplay {
    pub fn new(config: SilConfig, gamma: f32) -> Self {
        SilReplay {
            config,
            gamma,
            open: BTreeMap::new(),
            entries: VecDeque::new(),
            steps: 0,
        }
    }

    /// Env steps in the replay.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Writes the replay to `path` atomically.
    pub fn save(&self, path: &Path) -> Result<(), StateFileError> {
        let body = postcard::to_stdvec(self).expect("a replay serialises");
        framed::write(path, MAGIC, FORMAT_VERSION, &body).map_err(|source| StateFileError::Write {
            kind: KIND,
            path: path.to_owned(),
            source,
        })
    }

    /// The replay saved at `path` with these settings: `Ok(None)` when there is no such file,
    /// an error naming the damage when it cannot be read or does not fit `layout`. A replay
    /// larger than `config.capacity_steps` loses its oldest segments.
    pub fn load(
        path: &Path,
        config: SilConfig,
        gamma: f32,
        layout: &Layout,
    ) -> Result<Option<SilReplay>, StateFileError> {
        let corrupt = |why: &str| StateFileError::Corrupt {
            kind: KIND,
            path: path.to_owned(),
            why: why.to_owned(),
            fix: "",
        };
        let body = match framed::read(path, MAGIC, FORMAT_VERSION) {
            Ok(body) => body,
            Err(FrameError::Io(e)) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(FrameError::Io(source)) => {
                return Err(StateFileError::Read {
                    kind: KIND,
                    path: path.to_owned(),
                    source,
                    fix: "",
                });
            }
            Err(FrameError::Damaged(why)) => return Err(corrupt(&why)),
        };
        SilReplay::decode(&body, config, gamma, layout)
            .map(Some)
            .map_err(|why| corrupt(&why))
    }

    /// A replay from the body of its file, checked against `layout`.
    pub fn decode(
        body: &[u8],
        config: SilConfig,
        gamma: f32,
        layout: &Layout,
    ) -> Result<SilReplay, String> {
        let mut replay: SilReplay = postcard::from_bytes(body).map_err(|_| "undecodable")?;
        let segments = replay
            .open
            .values()
            .flatten()
            .chain(replay.entries.iter().map(|e| &e.segment));
        for segment in segments {
            check_segment(segment, layout)?;
        }
        for entry in &replay.entries {
            if entry.returns.len() != entry.segment.len() {
                return Err("a segment's returns do not match its steps".into());
            }
            let finite_returns = entry.returns.iter().all(|r| r.is_finite());
            if !(entry.weight.is_finite() && entry.weight > 0.0 && finite_returns) {
                return Err(
                    "a priority is not positive and finite, or a return is not finite".into(),
                );
            }
        }
        replay.config = config;
        replay.gamma = gamma;
        replay.steps = replay.entries.iter().map(|e| e.segment.len()).sum();
        replay.evict_oldest();
        Ok(replay)
    }

    /// Oh et al. §3.1: store (s_t, a_t, R_t) with R_t = Σ_k γ^(k−t) r_k up to the episode's end.
    /// `segment` is the next one of env `segment.env` of `actor`; a segment joins the replay
    /// once every one of its steps' episodes has ended, the oldest leaving when it is full.
    pub fn add(&mut self, actor: u32, segment: RolloutSegment) {
        if segment.is_empty() {
            return;
        }
        let open = self.open.entry((actor, segment.env)).or_default();
        // A fresh start while an episode is still open (a restarted actor): that episode's
        // end will never come, and its steps must not take the new episode's rewards.
        if segment.reset.first() == Some(&true) {
            open.clear();
        }
        open.push(segment);
        let dones: Vec<bool> = open.iter().flat_map(|s| s.dones.iter().copied()).collect();
        let Some(last_done) = dones.iter().rposition(|&d| d) else {
            return;
        };
        let (mut finished, mut end) = (0, 0);
        for s in open.iter() {
            if end + s.len() > last_done + 1 {
                break;
            }
            end += s.len();
            finished += 1;
        }
        if finished == 0 {
            return;
        }
        let rewards: Vec<f32> = open
            .iter()
            .flat_map(|s| s.rewards.iter().copied())
            .collect();
        // GAE with V ≡ 0 and λ = 1 is the discounted return to each episode's end.
        let zeros = vec![0.0; last_done + 1];
        let (returns, _) = gae(
            &rewards[..=last_done],
            &zeros,
            &dones[..=last_done],
            0.0,
            self.gamma,
            1.0,
        );
        let mut at = 0;
        for segment in open.drain(..finished).collect::<Vec<_>>() {
            let returns = returns[at..at + segment.len()].to_vec();
            at += segment.len();
            let priority = mean_gap(&returns, &segment.values);
            self.steps += segment.len();
            self.entries.push_back(Entry {
                weight: self.priority_weight(priority),
                segment,
                returns,
            });
        }
        self.evict_oldest();
    }

    fn evict_oldest(&mut self) {
        while self.steps > self.config.capacity_steps {
            match self.entries.pop_front() {
                Some(old) => self.steps -= old.segment.len(),
                None => break,
            }
        }
    }

    fn priority_weight(&self, priority: f32) -> f64 {
        f64::from(priority.max(MIN_PRIORITY)).powf(f64::from(self.config.alpha))
    }

    /// Prioritised replay (Schaul et al. 2016) as Oh et al. use it: `sil.batch_segments`
    /// segments drawn with replacement with P(i) = p_i^α / Σ_j p_j^α, each weighted by
    /// (N·P(i))^−β normalised by the largest such weight in the replay. `None` while empty.
    pub fn draw(&self, layout: &Layout, rng: &mut impl RngExt) -> Option<SilDraw> {
        if self.entries.is_empty() {
            return None;
        }
        let total: f64 = self.entries.iter().map(|e| e.weight).sum();
        let n = self.entries.len() as f64;
        let beta = f64::from(self.config.beta);
        let is_weight = |w: f64| (n * w / total).powf(-beta);
        let smallest = self
            .entries
            .iter()
            .map(|e| e.weight)
            .fold(f64::INFINITY, f64::min);
        let largest_is = is_weight(smallest);
        let mut indices = Vec::with_capacity(self.config.batch_segments);
        for _ in 0..self.config.batch_segments {
            let mut u = rng.random::<f64>() * total;
            let mut pick = self.entries.len() - 1;
            for (i, e) in self.entries.iter().enumerate() {
                if u < e.weight {
                    pick = i;
                    break;
                }
                u -= e.weight;
            }
            indices.push(pick);
        }
        let segments: Vec<&RolloutSegment> =
            indices.iter().map(|&i| &self.entries[i].segment).collect();
        let weights = indices
            .iter()
            .map(|&i| (is_weight(self.entries[i].weight) / largest_is) as f32)
            .collect();
        Some(SilDraw {
            sequences: segment_sequences(&segments, layout),
            indices,
            weights,
        })
    }

    /// The targets of a draw given the learner's current values of its steps (batch-major,
    /// as [`policy::Trainer::evaluate`] returns them), and the drawn segments' priorities
    /// updated from them. `None` when no drawn step did better than expected: the SIL terms
    /// would be zero. Also returns the fraction of drawn steps with R > V.
    pub fn targets(&mut self, draw: &SilDraw, values: &[f32]) -> (Option<SilTargets>, f64) {
        let t = draw.sequences.t;
        let n = draw.sequences.b * t;
        let mut targets = SilTargets {
            returns: vec![0.0; n],
            weights: vec![0.0; n],
            count: 0.0,
        };
        let (mut positive, mut real) = (0usize, 0usize);
        for (row, &i) in draw.indices.iter().enumerate() {
            let entry = &self.entries[i];
            let len = entry.segment.len();
            let own_values = &values[row * t..row * t + len];
            for (step, (&r, &v)) in entry.returns.iter().zip(own_values).enumerate() {
                targets.returns[row * t + step] = r;
                targets.weights[row * t + step] = draw.weights[row];
                positive += usize::from(r > v);
                real += 1;
            }
            let priority = mean_gap(&entry.returns, own_values);
            self.entries[i].weight = self.priority_weight(priority);
        }
        let fraction = positive as f64 / real.max(1) as f64;
        if positive == 0 {
            return (None, fraction);
        }
        targets.count = positive.max(self.config.min_steps) as f32;
        (Some(targets), fraction)
    }
}

/// The mean of (R_t − V_t)+ over a segment's steps.
fn mean_gap(returns: &[f32], values: &[f32]) -> f32 {
    let sum: f32 = returns
        .iter()
        .zip(values)
        .map(|(r, v)| (r - v).max(0.0))
        .sum();
    sum / returns.len().max(1) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const LAYOUT: Layout = Layout {
        feature_dim: 1,
        demo_len: 1,
        hidden: 2,
        head: policy::Head::Categorical { n_actions: 5 },
        observation: None,
    };

    /// A segment of env 0 with these rewards and dones, every value 0.
    fn segment(rewards: &[f32], dones: &[bool]) -> RolloutSegment {
        let n = rewards.len();
        RolloutSegment {
            env: 0,
            h0: vec![0.0; 2],
            chunks: vec![vec![0.0]],
            features: (0..n).map(|t| t as f32).collect(),
            frames: protocol::FrameSequence::default(),
            embeddings: vec![protocol::Embedding::new(&[0]).unwrap(); n],
            chunk: vec![0; n],
            reset: vec![false; n],
            actions: vec![protocol::Action::Discrete(1); n],
            log_probs: vec![-1.0; n],
            values: vec![0.0; n],
            rewards: rewards.to_vec(),
            dones: dones.to_vec(),
            bootstrap_value: 0.0,
        }
    }

    fn config(capacity_steps: usize) -> SilConfig {
        SilConfig {
            capacity_steps,
            batch_segments: 4,
            ..SilConfig::default()
        }
    }

    #[test]
    fn segments_wait_for_their_episode_to_end_and_carry_its_discounted_return() {
        let mut replay = SilReplay::new(config(100), 0.5);
        replay.add(0, segment(&[0.0, 1.0], &[false, false]));
        assert_eq!(replay.steps(), 0, "the episode is still running");
        // The episode ends at this segment's first step; its second starts the next one.
        replay.add(0, segment(&[2.0, 4.0], &[true, false]));
        assert_eq!(replay.steps(), 2, "only the first segment is complete");
        let returns: Vec<Vec<f32>> = replay.entries.iter().map(|e| e.returns.clone()).collect();
        // R = 0 + ½(1 + ½·2) = 1, then 1 + ½·2 = 2.
        assert_eq!(returns, vec![vec![1.0, 2.0]]);
        // Another actor's env 0 is another stream.
        replay.add(1, segment(&[3.0], &[true]));
        assert_eq!(replay.steps(), 3);
        replay.add(0, segment(&[8.0], &[true]));
        let last = &replay.entries[2].returns;
        // The second segment: 2 (its episode ended there), then 4 + ½·8 = 8.
        assert_eq!(*last, vec![2.0, 8.0]);
        assert_eq!(replay.entries[1].returns, vec![3.0]);
    }

    #[test]
    fn an_episode_cut_off_by_a_fresh_start_is_dropped() {
        let mut replay = SilReplay::new(config(100), 0.5);
        replay.add(0, segment(&[7.0, 7.0], &[false, false]));
        let mut restarted = segment(&[1.0], &[true]);
        restarted.reset[0] = true;
        replay.add(0, restarted);
        assert_eq!(replay.steps(), 1);
        assert_eq!(replay.entries[0].returns, vec![1.0]);
    }

    #[test]
    fn the_replay_file_keeps_every_segment_and_refuses_damage() {
        let mut replay = SilReplay::new(config(100), 0.5);
        replay.add(0, segment(&[0.0, 1.0], &[false, true]));
        replay.add(1, segment(&[3.0], &[true]));
        replay.add(1, segment(&[5.0], &[false]));
        let dir = std::env::temp_dir().join(format!("dtsil-sil-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(REPLAY_FILE);
        let load = |capacity| SilReplay::load(&path, config(capacity), 0.5, &LAYOUT);
        assert!(load(100).unwrap().is_none(), "no file yet");
        replay.save(&path).unwrap();
        let back = load(100).unwrap().unwrap();
        assert_eq!(back.steps(), 3);
        let returns = |r: &SilReplay| -> Vec<Vec<f32>> {
            r.entries.iter().map(|e| e.returns.clone()).collect()
        };
        assert_eq!(returns(&back), returns(&replay));
        assert_eq!(back.open, replay.open, "the running episode goes on");
        // Smaller capacity now: the oldest segment leaves.
        assert_eq!(returns(&load(1).unwrap().unwrap()), vec![vec![3.0]]);
        // A layout the segments do not fit (another env or config).
        let wider = Layout {
            feature_dim: 2,
            ..LAYOUT
        };
        let e = SilReplay::load(&path, config(100), 0.5, &wider)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("is corrupt (per-step fields"), "{e}");
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = load(100).err().unwrap().to_string();
        assert!(e.contains("corrupt") && e.contains("checksum"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_oldest_segments_leave_a_full_replay() {
        let mut replay = SilReplay::new(config(4), 0.9);
        for r in 0..5 {
            replay.add(0, segment(&[r as f32, 0.0], &[false, true]));
        }
        assert_eq!(replay.steps(), 4);
        let first: Vec<f32> = replay
            .entries
            .iter()
            .map(|e| e.segment.rewards[0])
            .collect();
        assert_eq!(first, vec![3.0, 4.0]);
    }

    #[test]
    fn draws_follow_the_priorities_and_weights_correct_for_them() {
        let mut replay = SilReplay::new(config(100), 0.9);
        // Returns 0 (nothing better than V = 0) and 1.
        replay.add(0, segment(&[0.0], &[true]));
        replay.add(0, segment(&[1.0], &[true]));
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut picks = [0usize; 2];
        for _ in 0..100 {
            let draw = replay.draw(&LAYOUT, &mut rng).unwrap();
            for (&i, &w) in draw.indices.iter().zip(&draw.weights) {
                picks[i] += 1;
                // The rarely drawn segment has the largest weight, 1.
                assert!(w > 0.0 && w <= 1.0);
                assert_eq!(w == 1.0, i == 0, "{i} {w}");
            }
            assert_eq!(draw.sequences.b, 4);
        }
        // p^0.6: 1e-6^0.6 ≈ 2.5e-4 against 1.
        assert!(picks[0] < 5 && picks[1] > 395, "{picks:?}");
    }

    #[test]
    fn targets_count_the_better_steps_and_refresh_priorities() {
        let mut replay = SilReplay::new(config(100), 0.0);
        replay.add(0, segment(&[1.0, 2.0, 3.0], &[false, false, true]));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let draw = replay.draw(&LAYOUT, &mut rng).unwrap();
        // V above every return: nothing to imitate, and the priority falls to the floor.
        let high = vec![10.0; draw.sequences.b * draw.sequences.t];
        let (targets, fraction) = replay.targets(&draw, &high);
        assert!(targets.is_none());
        assert_eq!(fraction, 0.0);
        assert_eq!(replay.entries[0].weight, replay.priority_weight(0.0));
        // V = 1.5 everywhere: steps 2 and 3 did better.
        let mid = vec![1.5; draw.sequences.b * draw.sequences.t];
        let (targets, fraction) = replay.targets(&draw, &mid);
        let targets = targets.unwrap();
        assert!((fraction - 2.0 / 3.0).abs() < 1e-9);
        assert_eq!(targets.count, 64.0, "at least sil.min_steps");
        assert_eq!(targets.returns[..3], [1.0, 2.0, 3.0]);
        assert_eq!(replay.entries[0].weight, replay.priority_weight(2.0 / 3.0));
    }
}
