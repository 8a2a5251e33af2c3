//! Alg. 3 (SampleDemo), its switch between exploration and imitation (Table 2's threshold or
//! Appendix I's schedule), and the trajectory windows for Eq. 3's supervised loss.

use crate::buffer::{StoredPrefix, TrajectoryBuffer, path_embeddings};
use experiment::config::{BufferConfig, SwitchRule, UncoveredStartDemo};
use protocol::{Demo, DemoMode, Embedding, FrameSequence, SitOut, SlWindow, Step};
use rand::{Rng, RngExt};
use std::borrow::Cow;
use std::collections::HashMap;
use std::ops::Range;

/// The probability that the next demonstration is an imitation one.
pub fn imitation_probability(buffer: &TrajectoryBuffer, config: &BufferConfig) -> f64 {
    match config.switch {
        SwitchRule::Threshold => match buffer.best() {
            Some(best) if best.ret >= config.satisfactory_return => 1.0,
            _ => 0.0,
        },
        // Appendix I: p = x_current / x_total.
        SwitchRule::Steps => (buffer.steps_ingested() as f64 / config.total_steps as f64).min(1.0),
    }
}

/// Draws the mode of the next demonstration.
pub fn draw_mode(buffer: &TrajectoryBuffer, config: &BufferConfig, rng: &mut impl Rng) -> DemoMode {
    let p = imitation_probability(buffer, config);
    // p = 0 and p = 1 decide without a draw, so the threshold rule consumes no randomness.
    let imitate = p >= 1.0 || (p > 0.0 && rng.random::<f64>() < p);
    if imitate {
        DemoMode::Imitate
    } else {
        DemoMode::Explore
    }
}

/// Exploration: an entry drawn with probability ∝ 1/sqrt(n).
pub fn sample_exploration(buffer: &TrajectoryBuffer, rng: &mut impl Rng) -> Option<usize> {
    buffer.weights().sample(rng.random::<f64>())
}

/// Imitation (Alg. 3's "trajectories reaching near-optimal score", Appendix E's top 1%): an
/// entry drawn uniformly among the top `fraction` by (return desc, length asc), leaving out
/// those below `floor` (the satisfactory return that switched to imitation) as long as one
/// reaches it. Without the floor, on a small buffer the top 1% would hold the suboptimal
/// runners-up (on Key-Door-Treasure: 3 entries of 335, one of return 8, two of return 3).
pub fn sample_imitation(
    buffer: &TrajectoryBuffer,
    fraction: f64,
    floor: Option<f64>,
    rng: &mut impl Rng,
) -> Option<usize> {
    if buffer.is_empty() {
        return None;
    }
    let ranking = buffer.ranking();
    let top = ranking.top_count(fraction);
    let k = match floor {
        Some(floor) => ranking.count_at_least(top, floor).max(1),
        None => top,
    };
    ranking.iter().nth(rng.random_range(0..k))
}

/// Imitation from the agent's own start: an episode that starts at e_0 imitates the best
/// trajectory of the episodes that started there where it returns at least as much as the
/// drawn entry's, else the entry's. Alg. 2 keeps one trajectory per embedding, from
/// whichever start reached it best, so a single best trajectory from a start the warm-up
/// rarely gives would otherwise be every agent's demonstration, joined from elsewhere or
/// not at all (docs/results.md, "Imitation from the agent's own start").
pub fn imitation_trajectory(
    buffer: &TrajectoryBuffer,
    entry: usize,
    start: Option<&Embedding>,
) -> StoredPrefix {
    let drawn = buffer.entries()[entry].trajectory();
    start
        .and_then(|start| buffer.best_from_start(start))
        .filter(|own| own.ret >= drawn.ret)
        .unwrap_or(drawn)
}

/// Where a start's own trajectory leads onto a held one
/// ([`UncoveredStartDemo::LedFromOwnStart`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lead {
    /// The start's own best trajectory.
    pub own: StoredPrefix,
    /// Its steps before the first of its states the held trajectory visits.
    pub steps: usize,
    /// The held trajectory's index of that state (its first visit there).
    pub joins_at: usize,
}

/// The lead of the start's `own` trajectory onto `route`: up to the first of its states
/// that `route` visits before its end; `None` where they share no such state (a lead onto
/// the route's last state would leave nothing of it to follow).
pub fn led_from_own_start(
    buffer: &TrajectoryBuffer,
    own: &StoredPrefix,
    route: &StoredPrefix,
) -> Option<Lead> {
    let route_embeddings = buffer.prefix_embeddings(route);
    let mut on_route = HashMap::with_capacity(route_embeddings.len());
    // In reverse, so that a state the route visits twice maps to its first visit.
    let before_end = route_embeddings.len().saturating_sub(1);
    for (k, e) in route_embeddings[..before_end].iter().enumerate().rev() {
        on_route.insert(*e, k);
    }
    buffer
        .prefix_embeddings(own)
        .iter()
        .enumerate()
        .find_map(|(t, e)| on_route.get(e).map(|&k| (t, k)))
        .map(|(steps, joins_at)| Lead {
            own: *own,
            steps,
            joins_at,
        })
}

/// The lead an imitation episode from `start` gets onto `trajectory` as `uncovered` says:
/// where the trajectory is not the start's own best, that best's lead onto it.
pub fn lead_onto(
    buffer: &TrajectoryBuffer,
    uncovered: UncoveredStartDemo,
    start: Option<&Embedding>,
    trajectory: &StoredPrefix,
) -> Option<Lead> {
    (uncovered == UncoveredStartDemo::LedFromOwnStart)
        .then(|| start.and_then(|start| buffer.best_from_start(start)))
        .flatten()
        .filter(|own| own != trajectory)
        .and_then(|own| led_from_own_start(buffer, &own, trajectory))
}

/// A demonstration as the buffer holds it: the trajectory Alg. 3 gave, led onto by the
/// start's own steps where [`UncoveredStartDemo::LedFromOwnStart`] says so.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demonstration {
    pub mode: DemoMode,
    pub trajectory: StoredPrefix,
    pub lead: Option<Lead>,
}

impl Demonstration {
    /// The held trajectories it is made of, each with the range of its steps it takes.
    fn pieces(&self) -> Vec<(StoredPrefix, Range<usize>)> {
        let all = |t: &StoredPrefix| 0..t.length as usize;
        match self.lead {
            None => vec![(self.trajectory, all(&self.trajectory))],
            Some(lead) => vec![
                (lead.own, 0..lead.steps),
                (self.trajectory, lead.joins_at..all(&self.trajectory).end),
            ],
        }
    }

    /// e_0 and the steps from it (the held trajectory's own, where nothing leads onto it).
    pub fn path<'a>(&self, buffer: &'a TrajectoryBuffer) -> (Embedding, Cow<'a, [Step]>) {
        let Some(lead) = self.lead else {
            let (start, steps) = buffer.prefix(&self.trajectory);
            return (start, Cow::Borrowed(steps));
        };
        let steps = self
            .pieces()
            .into_iter()
            .flat_map(|(t, range)| buffer.prefix(&t).1[range].iter().copied())
            .collect();
        (buffer.prefix(&lead.own).0, Cow::Owned(steps))
    }

    /// e_0 … e_|g|.
    pub fn embeddings(&self, buffer: &TrajectoryBuffer) -> Vec<Embedding> {
        let (start, steps) = self.path(buffer);
        path_embeddings(start, &steps)
    }

    /// o_t before steps `range` of the path, where they all come from one held episode that
    /// kept its frames.
    fn frames(&self, buffer: &TrajectoryBuffer, range: Range<usize>) -> Option<FrameSequence> {
        let mut offset = 0;
        for (t, piece) in self.pieces() {
            let len = piece.len();
            if range.start >= offset && range.end <= offset + len {
                let from = piece.start + range.start - offset;
                return buffer
                    .prefix_frames(&t)?
                    .window(from..from + range.len())
                    .ok();
            }
            offset += len;
        }
        None
    }
}

/// A start drawn as the env draws them: e_0 with probability N(e_0) / episodes, among the
/// starts whose episodes took a step (`None` for the rest).
fn draw_start(buffer: &TrajectoryBuffer, rng: &mut impl Rng) -> Option<Embedding> {
    let mut left = rng.random::<f64>() * buffer.episodes_ingested() as f64;
    for (start, visits) in buffer.starts() {
        left -= visits as f64;
        if left < 0.0 {
            return Some(*start);
        }
    }
    None
}

/// Alg. 3's answer to one episode's request.
#[derive(Debug, Clone, PartialEq)]
pub enum DemoDraw {
    /// The buffer is empty: the episode follows the all-zero demonstration of §4.1.
    Empty,
    Drawn(Demo),
    /// An imitation draw of the kind the env sits out (its request's [`SitOut`]).
    SitOut,
}

impl DemoDraw {
    /// The demonstration, where one was drawn.
    pub fn drawn(self) -> Option<Demo> {
        match self {
            DemoDraw::Drawn(demo) => Some(demo),
            DemoDraw::Empty | DemoDraw::SitOut => None,
        }
    }
}

/// Alg. 3: SampleDemo for an episode that starts at `start`, of an env that sits out the
/// imitation draws `sit_out` names (one whose steps the learner does not train on).
pub fn sample_demo(
    buffer: &TrajectoryBuffer,
    config: &BufferConfig,
    start: Option<&Embedding>,
    sit_out: SitOut,
    rng: &mut impl Rng,
) -> DemoDraw {
    let Some(demo) = sample_trajectory(buffer, config, rng, |_| start.copied()) else {
        return DemoDraw::Empty;
    };
    let sits_out = demo.mode == DemoMode::Imitate
        && match sit_out {
            SitOut::Nothing => false,
            SitOut::OwnStartImitation => {
                demo.lead.is_none()
                    && start.is_some_and(|start| buffer.prefix(&demo.trajectory).0 == *start)
            }
            SitOut::Imitation => true,
        };
    if sits_out {
        return DemoDraw::SitOut;
    }
    DemoDraw::Drawn(Demo {
        mode: demo.mode,
        embeddings: demo.embeddings(buffer),
        ret: demo.trajectory.ret,
    })
}

/// Alg. 3's draw, and the demonstration it gives an episode from `start` (asked for only
/// in imitation, where it matters).
fn sample_trajectory<R: Rng>(
    buffer: &TrajectoryBuffer,
    config: &BufferConfig,
    rng: &mut R,
    start: impl FnOnce(&mut R) -> Option<Embedding>,
) -> Option<Demonstration> {
    if buffer.is_empty() {
        return None;
    }
    let mode = draw_mode(buffer, config, rng);
    let (trajectory, lead) = match mode {
        DemoMode::Imitate => {
            let floor =
                (config.switch == SwitchRule::Threshold).then_some(config.satisfactory_return);
            let i = sample_imitation(buffer, config.top_fraction, floor, rng)?;
            let start = start(rng);
            let trajectory = imitation_trajectory(buffer, i, start.as_ref());
            let lead = lead_onto(
                buffer,
                config.uncovered_start_demo,
                start.as_ref(),
                &trajectory,
            );
            (trajectory, lead)
        }
        _ => (
            buffer.entries()[sample_exploration(buffer, rng)?].trajectory(),
            None,
        ),
    };
    Some(Demonstration {
        mode,
        trajectory,
        lead,
    })
}

/// The shape of the windows of an SL batch.
#[derive(Debug, Clone, Copy)]
pub struct WindowShape {
    /// Most actions per window.
    pub window: usize,
    /// Embeddings past the last action.
    pub lookahead: usize,
    /// Windows start at multiples of this.
    pub align: usize,
}

/// The most frame bytes one SL answer carries (the learner's 32 windows of 8 Atari steps
/// take about 2 MB).
pub const MAX_SL_FRAME_BYTES: usize = 64 << 20;

/// Windows of stored trajectories for the supervised objective (Eq. 3): the trajectories are
/// drawn as Alg. 3 draws demonstrations (in imitation, for a start drawn as the env draws
/// them, so that SL teaches the demonstrations agents get), each window starts at a
/// uniformly drawn multiple of `align` within its trajectory and holds up to `window`
/// actions, its embeddings running on `lookahead` further states (the demonstration chunk
/// ahead) where the trajectory has them.
pub fn sl_batch(
    buffer: &TrajectoryBuffer,
    config: &BufferConfig,
    batch: usize,
    shape: WindowShape,
    rng: &mut impl Rng,
) -> Vec<SlWindow> {
    let WindowShape {
        window,
        lookahead,
        align,
    } = shape;
    let (window, align) = (window.max(1), align.max(1));
    let mut out = Vec::with_capacity(batch);
    let mut frame_bytes = 0usize;
    for _ in 0..batch {
        let Some(demo) = sample_trajectory(buffer, config, rng, |rng| draw_start(buffer, rng))
        else {
            break;
        };
        let (start, steps) = demo.path(buffer);
        let len = steps.len();
        let s = align * rng.random_range(0..=(len - 1) / align);
        let w = window.min(len - s);
        let embedding_at = |t: usize| {
            if t == 0 {
                start
            } else {
                steps[t - 1].embedding
            }
        };
        let end = (s + w + lookahead).min(len);
        out.push(SlWindow {
            start: s as u32,
            trajectory_len: len as u32,
            embeddings: (s..=end).map(embedding_at).collect(),
            actions: steps[s..s + w].iter().map(|st| st.action).collect(),
            // Checked when the episode was taken, so they unpack; past the answer's
            // bound, or across a lead's junction, the windows go without (the learner
            // leaves them out).
            frames: (frame_bytes < MAX_SL_FRAME_BYTES)
                .then(|| demo.frames(buffer, s..s + w))
                .flatten()
                .inspect(|f| frame_bytes += f.bytes.len())
                .unwrap_or_default(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::tests::{emb, episode};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashMap;

    fn explore_only() -> BufferConfig {
        BufferConfig {
            satisfactory_return: f64::INFINITY,
            ..BufferConfig::default()
        }
    }

    /// Pearson's chi-square statistic of observed counts against expected probabilities.
    fn chi_square(observed: &[u64], expected_p: &[f64]) -> f64 {
        let total: u64 = observed.iter().sum();
        observed
            .iter()
            .zip(expected_p)
            .map(|(&o, &p)| {
                let e = p * total as f64;
                (o as f64 - e).powi(2) / e
            })
            .sum()
    }

    #[test]
    fn exploration_frequencies_follow_inverse_sqrt_counts() {
        let mut b = TrajectoryBuffer::new();
        // Visits: e=1 → 1, e=2 → 4, e=3 → 9, e=4 → 16, e=5 → 25.
        for (x, n) in [(1, 1), (2, 4), (3, 9), (4, 16), (5, 25)] {
            for _ in 0..n {
                b.update(&episode(0, &[(x, 0.0)]));
            }
        }
        let weights: Vec<f64> = (1..=5).map(|k| 1.0 / k as f64).collect();
        let sum: f64 = weights.iter().sum();
        let p: Vec<f64> = weights.iter().map(|w| w / sum).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut counts = [0u64; 5];
        let config = explore_only();
        for _ in 0..100_000 {
            let demo = sample_demo(&b, &config, None, SitOut::Nothing, &mut rng)
                .drawn()
                .unwrap();
            assert_eq!(demo.mode, DemoMode::Explore);
            counts[(demo.target().values()[0] - 1) as usize] += 1;
        }
        // 4 degrees of freedom: the 0.999 quantile is 18.47.
        let stat = chi_square(&counts, &p);
        assert!(stat < 18.47, "chi-square {stat}, counts {counts:?}");
        // And the test is able to fail: uniform frequencies are rejected.
        let stat_uniform = chi_square(&counts, &[0.2; 5]);
        assert!(
            stat_uniform > 18.47,
            "uniform fits too well: {stat_uniform}"
        );
    }

    #[test]
    fn imitation_samples_among_the_top_one_percent() {
        let mut b = TrajectoryBuffer::new();
        // 300 entries with returns 0..299 reached in one step: top 1% = the best 3.
        for x in 0..300 {
            b.update(&episode(-1, &[(x, x as f32)]));
        }
        // Same return as the best but longer: ranks below it.
        b.update(&episode(-1, &[(1000, 0.0), (1001, 299.0)]));
        let config = BufferConfig {
            satisfactory_return: 100.0,
            ..BufferConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut seen: HashMap<i32, u64> = HashMap::new();
        for _ in 0..3000 {
            let demo = sample_demo(&b, &config, None, SitOut::Nothing, &mut rng)
                .drawn()
                .unwrap();
            assert_eq!(demo.mode, DemoMode::Imitate);
            *seen.entry(demo.target().values()[0]).or_default() += 1;
        }
        let mut keys: Vec<i32> = seen.keys().copied().collect();
        keys.sort();
        assert_eq!(keys, vec![298, 299, 1001]);
        assert!(seen.values().all(|&c| c > 800), "{seen:?}");
    }

    #[test]
    fn imitation_leaves_out_the_top_entries_below_the_satisfactory_return() {
        let mut b = TrajectoryBuffer::new();
        // 335 entries as on Key-Door-Treasure: one trajectory reaches 8, many others 3.
        for x in 0..334 {
            b.update(&episode(-1, &[(x, if x % 2 == 0 { 3.0 } else { 1.0 })]));
        }
        b.update(&episode(-1, &[(1000, 3.0), (1001, 5.0)]));
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let draws = |config: &BufferConfig, rng: &mut ChaCha8Rng| {
            let mut seen: HashMap<i32, u64> = HashMap::new();
            for _ in 0..300 {
                let demo = sample_demo(&b, config, None, SitOut::Nothing, rng)
                    .drawn()
                    .unwrap();
                assert_eq!(demo.mode, DemoMode::Imitate);
                *seen.entry(demo.target().values()[0]).or_default() += 1;
            }
            seen
        };
        let threshold = BufferConfig {
            satisfactory_return: 8.0,
            ..BufferConfig::default()
        };
        assert_eq!(
            draws(&threshold, &mut rng).keys().collect::<Vec<_>>(),
            vec![&1001]
        );
        // The steps schedule has no satisfactory return: the top 1% (3 entries) as they are.
        let steps = BufferConfig {
            switch: SwitchRule::Steps,
            total_steps: 1,
            ..BufferConfig::default()
        };
        assert_eq!(draws(&steps, &mut rng).len(), 3);
    }

    #[test]
    fn at_least_one_trajectory_is_imitated() {
        let mut b = TrajectoryBuffer::new();
        b.update(&episode(0, &[(1, 1.0), (2, 5.0)]));
        let config = BufferConfig {
            satisfactory_return: 6.0,
            ..BufferConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let demo = sample_demo(&b, &config, None, SitOut::Nothing, &mut rng)
            .drawn()
            .unwrap();
        assert_eq!(demo.mode, DemoMode::Imitate);
        assert_eq!(demo.embeddings, vec![emb(&[0]), emb(&[1]), emb(&[2])]);
        assert_eq!(demo.ret, 6.0);
    }

    /// A start the warm-up seldom gives (7) reaches 5 in one step; from the usual start (0)
    /// it takes three; from start 4 the best return is 1.
    fn buffer_with_two_ways_to_five() -> TrajectoryBuffer {
        let mut b = TrajectoryBuffer::new();
        for _ in 0..3 {
            b.update(&episode(0, &[(1, 0.0), (2, 0.0), (9, 5.0)]));
        }
        b.update(&episode(7, &[(9, 5.0)]));
        b.update(&episode(4, &[(1, 1.0)]));
        b
    }

    fn satisfied_at(ret: f64) -> BufferConfig {
        BufferConfig {
            satisfactory_return: ret,
            ..BufferConfig::default()
        }
    }

    #[test]
    fn an_imitation_episode_follows_the_best_trajectory_from_its_own_start() {
        let b = buffer_with_two_ways_to_five();
        // Alg. 2 keeps the one-step trajectory from 7 for e = 9.
        let nine = b.entry_index(&emb(&[9])).unwrap();
        assert_eq!(b.trajectory_embeddings(nine), vec![emb(&[7]), emb(&[9])]);
        let config = satisfied_at(5.0);
        let demo_from = |start: Option<i32>| {
            let start = start.map(|x| emb(&[x]));
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let demo = sample_demo(&b, &config, start.as_ref(), SitOut::Nothing, &mut rng)
                .drawn()
                .unwrap();
            assert_eq!((demo.mode, demo.ret), (DemoMode::Imitate, 5.0));
            demo.embeddings
                .iter()
                .map(|e| e.values()[0])
                .collect::<Vec<_>>()
        };
        assert_eq!(demo_from(Some(0)), vec![0, 1, 2, 9]);
        assert_eq!(demo_from(Some(7)), vec![7, 9]);
        // A start whose best returns less, one never seen, or none: the entry's.
        assert_eq!(demo_from(Some(4)), vec![7, 9]);
        assert_eq!(demo_from(Some(3)), vec![7, 9]);
        assert_eq!(demo_from(None), vec![7, 9]);
        // Exploration draws by 1/sqrt(n) alone, whatever the start.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let explore = sample_demo(
            &b,
            &explore_only(),
            Some(&emb(&[0])),
            SitOut::Nothing,
            &mut rng,
        )
        .drawn()
        .unwrap();
        let entry = b.entry_index(&explore.target()).unwrap();
        assert_eq!(explore.embeddings, b.trajectory_embeddings(entry));
    }

    #[test]
    fn a_start_without_a_trajectory_of_its_own_is_led_onto_the_entrys_by_its_own() {
        let mut b = buffer_with_two_ways_to_five();
        // Start 6's best (return 1) passes 7, where the entry's trajectory (7, 9) begins.
        b.update(&episode(6, &[(7, 0.0), (3, 1.0)]));
        let demo_from = |config: &BufferConfig, start: i32, sit_out| {
            let mut rng = ChaCha8Rng::seed_from_u64(8);
            let demo = sample_demo(&b, config, Some(&emb(&[start])), sit_out, &mut rng)
                .drawn()
                .unwrap();
            assert_eq!((demo.mode, demo.ret), (DemoMode::Imitate, 5.0));
            let path: Vec<i32> = demo.embeddings.iter().map(|e| e.values()[0]).collect();
            path
        };
        // The default.
        let led = satisfied_at(5.0);
        assert_eq!(
            led.uncovered_start_demo,
            UncoveredStartDemo::LedFromOwnStart
        );
        let entry = BufferConfig {
            uncovered_start_demo: UncoveredStartDemo::Entry,
            ..satisfied_at(5.0)
        };
        assert_eq!(demo_from(&led, 6, SitOut::Nothing), vec![6, 7, 9]);
        // An env that sits out its own start's imitation acts it: it is not that start's best.
        assert_eq!(demo_from(&led, 6, SitOut::OwnStartImitation), vec![6, 7, 9]);
        // Start 4's best (4, 1) shares no state with (7, 9): the entry's, as without a lead.
        assert_eq!(demo_from(&led, 4, SitOut::Nothing), vec![7, 9]);
        // A start with its own 5 keeps its own.
        assert_eq!(demo_from(&led, 0, SitOut::Nothing), vec![0, 1, 2, 9]);
        // The paper's rule: the entry's.
        assert_eq!(demo_from(&entry, 6, SitOut::Nothing), vec![7, 9]);
        // SL teaches the lead too: windows from start 6 begin on its own step to 7.
        let shape = WindowShape {
            window: 8,
            lookahead: 0,
            align: 1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let windows = sl_batch(&b, &led, 600, shape, &mut rng);
        let from_six: Vec<_> = windows
            .iter()
            .filter(|w| w.embeddings[0] == emb(&[6]))
            .collect();
        // Start 6 in 1 of 6 episodes, and half its windows start at its step 0.
        assert!(from_six.len() > 25, "{} of 600", from_six.len());
        for w in from_six {
            assert_eq!(w.embeddings, vec![emb(&[6]), emb(&[7]), emb(&[9])]);
            assert_eq!(w.trajectory_len, 2);
        }
        let unled = sl_batch(&b, &entry, 600, shape, &mut rng);
        assert!(unled.iter().all(|w| w.embeddings[0] != emb(&[6])));
    }

    #[test]
    fn a_lead_joins_the_route_at_its_first_shared_state_and_its_first_visit_there() {
        let mut b = TrajectoryBuffer::new();
        // The route visits 5 twice (steps 1 and 3); the own trajectory reaches 6, then 5.
        b.update(&episode(
            0,
            &[(5, 0.0), (4, 0.0), (5, 0.0), (6, 0.0), (9, 9.0)],
        ));
        b.update(&episode(1, &[(2, 0.0), (6, 0.0), (5, 1.0)]));
        let route = b.best_from_start(&emb(&[0])).unwrap();
        let own = b.best_from_start(&emb(&[1])).unwrap();
        let lead = led_from_own_start(&b, &own, &route).unwrap();
        assert_eq!((lead.steps, lead.joins_at), (2, 4));
        let demo = Demonstration {
            mode: DemoMode::Imitate,
            trajectory: route,
            lead: Some(lead),
        };
        let path: Vec<i32> = demo.embeddings(&b).iter().map(|e| e.values()[0]).collect();
        assert_eq!(path, vec![1, 2, 6, 9]);
        let (_, steps) = demo.path(&b);
        assert_eq!(steps.iter().map(|s| s.reward).sum::<f32>(), 9.0);
        // A start on the route's last state: nothing of the route to follow, no lead.
        b.update(&episode(9, &[(8, 2.0)]));
        let at_end = b.best_from_start(&emb(&[9])).unwrap();
        assert_eq!(led_from_own_start(&b, &at_end, &route), None);
        // No shared state, no lead.
        b.update(&episode(3, &[(8, 1.0)]));
        let apart = b.best_from_start(&emb(&[3])).unwrap();
        assert_eq!(led_from_own_start(&b, &apart, &route), None);
    }

    #[test]
    fn an_env_that_sits_out_own_start_imitation_acts_only_from_starts_without_a_trajectory() {
        let b = buffer_with_two_ways_to_five();
        let draw = |config: &BufferConfig, start: Option<i32>, sit_out, seed| {
            let start = start.map(|x| emb(&[x]));
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            sample_demo(&b, config, start.as_ref(), sit_out, &mut rng)
        };
        let imitation = satisfied_at(5.0);
        for seed in 0..20 {
            // Start 0 has its own 5, and the entry's trajectory leads from 7: both sit out.
            for start in [0, 7] {
                let draw = draw(&imitation, Some(start), SitOut::OwnStartImitation, seed);
                assert_eq!(draw, DemoDraw::SitOut, "start {start}");
            }
            // Start 4's best returns less, 3 was never seen, and no start at all: each
            // gets the very demonstration a trained env gets, the entry's from 7.
            for start in [Some(4), Some(3), None] {
                let drawn = draw(&imitation, start, SitOut::OwnStartImitation, seed);
                assert_eq!(drawn, draw(&imitation, start, SitOut::Nothing, seed));
                let demo = drawn.drawn().unwrap();
                assert_eq!(demo.embeddings.first(), Some(&emb(&[7])), "{start:?}");
            }
            // Exploration is drawn as for a trained env, from its own start too.
            let explore = draw(&explore_only(), Some(0), SitOut::OwnStartImitation, seed);
            assert_eq!(
                explore,
                draw(&explore_only(), Some(0), SitOut::Nothing, seed)
            );
            assert_eq!(explore.drawn().unwrap().mode, DemoMode::Explore);
        }
    }

    #[test]
    fn imitation_sl_windows_come_from_the_starts_as_often_as_episodes_do() {
        let b = buffer_with_two_ways_to_five();
        let shape = WindowShape {
            window: 8,
            lookahead: 0,
            align: 1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut from: HashMap<i32, u64> = HashMap::new();
        for w in sl_batch(&b, &satisfied_at(5.0), 5_000, shape, &mut rng) {
            assert_eq!(w.embeddings.last().unwrap(), &emb(&[9]));
            let start = if w.trajectory_len == 3 { 0 } else { 7 };
            *from.entry(start).or_default() += 1;
        }
        // Starts 0, 7, 4 in 3, 1 and 1 of 5 episodes; start 4's best returns 1, so its
        // windows are the entry's (from 7): 3/5 from 0, 2/5 from 7.
        let stat = chi_square(&[from[&0], from[&7]], &[0.6, 0.4]);
        assert!(stat < 10.83, "chi-square {stat}, {from:?}");
        let stat_entry_only = chi_square(&[from[&0], from[&7]], &[0.01, 0.99]);
        assert!(stat_entry_only > 10.83, "{from:?}");
    }

    #[test]
    fn steps_schedule_imitates_in_proportion() {
        let mut b = TrajectoryBuffer::new();
        for _ in 0..10 {
            b.update(&episode(0, &[(1, 0.0), (2, 1.0)]));
        }
        // 20 steps of 80 total: p = 0.25.
        let config = BufferConfig {
            switch: SwitchRule::Steps,
            total_steps: 80,
            ..BufferConfig::default()
        };
        assert_eq!(imitation_probability(&b, &config), 0.25);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let imitate = (0..20_000)
            .filter(|_| draw_mode(&b, &config, &mut rng) == DemoMode::Imitate)
            .count();
        assert!((4_600..5_400).contains(&imitate), "{imitate}");
    }

    #[test]
    fn sl_windows_carry_the_frames_their_episode_came_with() {
        // Stacks of two 1-byte frames: o_t is [t, t + 1], so each step adds one frame.
        let steps: Vec<(i32, f32)> = (1..=20).map(|x| (x, 0.0)).collect();
        let mut packer = protocol::FramePacker::new(1, 2);
        for t in 0..20u8 {
            packer.push(&[t, t + 1]);
        }
        let mut b = TrajectoryBuffer::new();
        b.update_with_frames(&episode(0, &steps), Some(packer.take()));
        // A second episode without frames: its entries' windows carry none.
        b.update(&episode(100, &[(101, 0.0), (102, 0.0)]));
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let shape = WindowShape {
            window: 4,
            lookahead: 1,
            align: 1,
        };
        let (mut with, mut without) = (0, 0);
        for w in sl_batch(&b, &explore_only(), 200, shape, &mut rng) {
            if w.embeddings[0].values()[0] >= 100 {
                assert!(w.frames.is_empty());
                without += 1;
                continue;
            }
            let stacks = w.frames.stacks().unwrap();
            assert_eq!(stacks.len(), w.actions.len());
            for (k, stack) in stacks.iter().enumerate() {
                let t = (w.start as usize + k) as u8;
                assert_eq!(*stack, [t, t + 1], "o_t of step {t}");
            }
            with += 1;
        }
        assert!(with > 0 && without > 0, "{with} {without}");
    }

    #[test]
    fn sl_windows_are_consistent_slices_of_trajectories() {
        let mut b = TrajectoryBuffer::new();
        let steps: Vec<(i32, f32)> = (1..=50).map(|x| (x, 0.0)).collect();
        b.update(&episode(0, &steps));
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let shape = WindowShape {
            window: 8,
            lookahead: 2,
            align: 8,
        };
        let batch = sl_batch(&b, &explore_only(), 64, shape, &mut rng);
        assert_eq!(batch.len(), 64);
        let mut starts = std::collections::BTreeSet::new();
        for w in batch {
            let len = w.trajectory_len as usize;
            let s = w.start as usize;
            starts.insert(s);
            assert_eq!(s % 8, 0);
            assert_eq!(w.actions.len(), 8.min(len - s));
            assert_eq!(w.embeddings[0], emb(&[s as i32]));
            assert_eq!(w.embeddings.len(), (s + 8 + 2).min(len) - s + 1);
            for (k, e) in w.embeddings.iter().enumerate() {
                assert_eq!(e.values()[0], (s + k) as i32);
            }
        }
        // Every chunk start of the 50-step trajectory is drawn.
        assert_eq!(
            starts.into_iter().collect::<Vec<_>>(),
            vec![0, 8, 16, 24, 32, 40, 48]
        );
    }

    #[test]
    fn same_seed_same_draws() {
        let mut b = TrajectoryBuffer::new();
        for x in 0..50 {
            b.update(&episode(0, &[(x, 0.0), (x + 100, 0.0)]));
        }
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..20)
                .map(|_| {
                    sample_demo(&b, &explore_only(), None, SitOut::Nothing, &mut rng)
                        .drawn()
                        .unwrap()
                        .target()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(draw(9), draw(9));
        assert_ne!(draw(9), draw(10));
    }

    #[test]
    fn an_env_that_sits_out_imitation_sits_out_its_draws_and_keeps_the_exploration_ones() {
        let mut b = TrajectoryBuffer::new();
        for x in 0..50 {
            b.update(&episode(0, &[(x, x as f32), (x + 100, 0.0)]));
        }
        assert_eq!(
            sample_demo(
                &TrajectoryBuffer::new(),
                &explore_only(),
                None,
                SitOut::Imitation,
                &mut ChaCha8Rng::seed_from_u64(0)
            ),
            DemoDraw::Empty
        );
        // Table 2's threshold reached: every draw is imitation, which such an env sits out.
        let satisfied = satisfied_at(49.0);
        for seed in 0..20 {
            let draw = |sit_out| {
                sample_demo(
                    &b,
                    &satisfied,
                    None,
                    sit_out,
                    &mut ChaCha8Rng::seed_from_u64(seed),
                )
            };
            assert_eq!(draw(SitOut::Imitation), DemoDraw::SitOut);
            assert!(matches!(
                draw(SitOut::Nothing),
                DemoDraw::Drawn(Demo {
                    mode: DemoMode::Imitate,
                    ..
                })
            ));
        }
        // Appendix I's schedule halfway: the env sits out the imitation half and gets the
        // very demonstration a trained env gets from the same seed in the other half.
        let halfway = BufferConfig {
            switch: SwitchRule::Steps,
            total_steps: 2 * b.steps_ingested(),
            ..BufferConfig::default()
        };
        let mut sat_out = 0;
        for seed in 0..2_000 {
            let draw = |sit_out| {
                sample_demo(
                    &b,
                    &halfway,
                    None,
                    sit_out,
                    &mut ChaCha8Rng::seed_from_u64(seed),
                )
            };
            match (draw(SitOut::Imitation), draw(SitOut::Nothing)) {
                (DemoDraw::SitOut, DemoDraw::Drawn(trained)) => {
                    assert_eq!(trained.mode, DemoMode::Imitate);
                    sat_out += 1;
                }
                (DemoDraw::Drawn(own), DemoDraw::Drawn(trained)) => {
                    assert_eq!(own.mode, DemoMode::Explore);
                    assert_eq!(own, trained);
                }
                other => panic!("{other:?}"),
            }
        }
        assert!(
            (900..1_100).contains(&sat_out),
            "{sat_out} of 2,000 sat out"
        );
    }
}
