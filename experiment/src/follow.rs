//! Following a demonstration (§3.4, §4.1): the imitation reward of Eq. 1, the soft-order
//! index u, and the chunks of m + 1 embeddings the policy sees. The actors follow their
//! demonstrations with it, and `dtsil-buffer follow` replays it over logged episodes.

use crate::config::DtsilConfig;
pub use crate::config::{AfterDemo, DemoMatch, RewardShaping};
use protocol::Embedding;

/// The constants of Eq. 1 and §4.1.
#[derive(Debug, Clone, Copy)]
pub struct FollowRules {
    /// Δt: how far ahead of u a visited embedding may be.
    pub delta_t: usize,
    /// m: a chunk holds m + 1 embeddings.
    pub m: usize,
    /// r^im.
    pub imitation_reward: f32,
    pub shaping: RewardShaping,
    /// Who acts once the demonstration is complete.
    pub after_demo: AfterDemo,
    /// Which of several matches within Δt u advances to.
    pub demo_match: DemoMatch,
    /// Back on e^g_u without progress, the chunk starts again at u.
    pub restart_on_return: bool,
}

impl FollowRules {
    /// The rules an experiment's `[dtsil]` section sets.
    pub fn of(config: &DtsilConfig) -> Self {
        Self {
            delta_t: config.delta_t,
            m: config.demo_len,
            imitation_reward: config.imitation_reward,
            shaping: config.reward_shaping,
            after_demo: config.after_demo,
            demo_match: config.demo_match,
            restart_on_return: config.restart_chunk_on_return,
        }
    }

    /// m − Δt (at least 1): how far apart an agent that visits one demonstration state per
    /// step starts its chunks, as [`DemoFollower::observe`] switches them; Eq. 3's windows
    /// are this long.
    pub fn chunk_step(&self) -> usize {
        self.m.saturating_sub(self.delta_t).max(1)
    }
}

/// What one step did to the follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Followed {
    /// r^DTSIL_t of Eq. 1.
    pub reward: f32,
    /// The policy now sees the next chunk (its GRU state is reset).
    pub chunk_switched: bool,
    /// The last embedding of the demonstration was reached: from here on the agent
    /// explores, as [`AfterDemo`] says.
    pub completed: bool,
}

/// One env's progress along its demonstration g = {e_0, …, e_|g|}.
#[derive(Debug, Clone)]
pub struct DemoFollower {
    demo: Vec<Embedding>,
    /// Index of the last visited demonstration embedding; −1 before the first.
    u: isize,
    chunk_start: usize,
    rules: FollowRules,
}

impl DemoFollower {
    /// Follows `demo` from an episode that starts at `start`. An agent that starts on one of
    /// the demonstration's states (the domain's random warm-up may have put it on e_0 or
    /// further along) has joined it there: u is that state's index and the first chunk
    /// starts at it. An empty demonstration is §4.1's all-zero one of an empty buffer,
    /// which is never matched and never completed.
    pub fn new(demo: Vec<Embedding>, start: &Embedding, rules: FollowRules) -> Self {
        let joined = join_index(&demo, start);
        Self {
            u: joined.map_or(-1, |i| i as isize),
            chunk_start: joined.unwrap_or(0),
            demo,
            rules,
        }
    }

    pub fn demo(&self) -> &[Embedding] {
        &self.demo
    }

    /// Eq. 1: r^DTSIL_t = f(r_t) + r^im if e_{t+1} = e^g_{u+j} for some 1 ≤ j ≤ Δt (then
    /// u ← u + j, the largest such j or the smallest, as [`DemoMatch`] says), else 0. Then
    /// §4.1's chunking: once u is within the last Δt + 1 positions of the current chunk,
    /// the next chunk starts at u.
    ///
    /// An agent whose episode started off the demonstration joins it at the first of its
    /// states it reaches, wherever that is in the demonstration: the warm-up scatters the
    /// starts around e_0, and an agent that meets the demonstration's path further along
    /// is on it as surely as one that walks back to e_0 (which the policy, conditioned on
    /// chunks that begin at e_0, has no reason to do). The chunk starts again at u where it
    /// joins, so that the policy's GRU state is fresh where the demonstration's own states
    /// begin, as SL teaches them. With the detour in its GRU state instead, the policy may
    /// not recognise e^g_u at all: where a demonstration stays on e_0 for a step (a bump
    /// into a wall), e_0 after a detour looks like e_1, and a policy that waits there waits
    /// for the rest of the episode. For the same reason, with
    /// [`FollowRules::restart_on_return`], an agent back on e^g_u without having moved on
    /// (a bump, or a detour that came back) starts the chunk again at u.
    pub fn observe(&mut self, next: &Embedding, env_reward: f32) -> Followed {
        let mut followed = Followed {
            reward: 0.0,
            chunk_switched: false,
            completed: false,
        };
        if self.is_complete() {
            return followed;
        }
        let joins = self.u < 0;
        let reached = if joins {
            join_index(&self.demo, next)
        } else {
            let u = self.u as usize;
            let mut ahead = u + 1..=u + self.rules.delta_t;
            let matches = |i: &usize| self.demo.get(*i) == Some(next);
            match self.rules.demo_match {
                DemoMatch::Farthest => ahead.rev().find(matches),
                DemoMatch::Nearest => ahead.find(matches),
            }
        };
        if let Some(u) = reached {
            self.u = u as isize;
            followed.reward = self.rules.shaping.apply(env_reward) + self.rules.imitation_reward;
            followed.completed = self.is_complete();
            let window_end = self.chunk_start + self.rules.m;
            let nears_end = u + self.rules.delta_t >= window_end && u <= window_end;
            if !followed.completed && (joins || nears_end) {
                self.chunk_start = u;
                followed.chunk_switched = true;
            }
        } else if self.rules.restart_on_return
            && let Some(u) = self.reached()
            && self.demo.get(u) == Some(next)
        {
            // Back on e^g_u: the chunk starts again there, as where the agent joins.
            self.chunk_start = u;
            followed.chunk_switched = true;
        }
        followed
    }

    /// u: the last demonstration index visited (`None` before the agent is on it).
    pub fn reached(&self) -> Option<usize> {
        usize::try_from(self.u).ok()
    }

    /// Where the chunk the policy sees starts in the demonstration.
    pub fn chunk_start(&self) -> usize {
        self.chunk_start
    }

    /// u = |g|: the whole demonstration has been visited.
    pub fn is_complete(&self) -> bool {
        !self.demo.is_empty() && self.u == self.demo.len() as isize - 1
    }

    /// The demonstration is complete and random actions act from here on (§3.4), not the
    /// policy.
    pub fn hands_over_to_random_actions(&self) -> bool {
        self.is_complete() && self.rules.after_demo == AfterDemo::Random
    }

    /// The chunk the policy sees: m + 1 embeddings from the chunk start, `None` where the
    /// demonstration has ended (zero-padded by the caller) or is the all-zero one.
    pub fn chunk(&self) -> impl Iterator<Item = Option<&Embedding>> + '_ {
        (self.chunk_start..=self.chunk_start + self.rules.m).map(|i| self.demo.get(i))
    }

    /// The imitation success ratio u/|g| (0 without a demonstration).
    pub fn success_ratio(&self) -> f32 {
        if self.demo.len() < 2 {
            return 0.0;
        }
        self.u.max(0) as f32 / (self.demo.len() - 1) as f32
    }

    /// The demonstration's last embedding.
    pub fn target(&self) -> Option<Embedding> {
        self.demo.last().copied()
    }
}

/// Where an agent not yet on `demo` joins it on reaching `e`: the first index holding `e`
/// (at its start, or at any later step).
fn join_index(demo: &[Embedding], e: &Embedding) -> Option<usize> {
    demo.iter().position(|d| d == e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(x: i32) -> Embedding {
        Embedding::new(&[x]).unwrap()
    }

    fn rules(delta_t: usize, m: usize) -> FollowRules {
        FollowRules {
            delta_t,
            m,
            imitation_reward: 0.1,
            shaping: RewardShaping::Clip2,
            after_demo: AfterDemo::Random,
            // The default; the test of the loop below runs both, where they differ.
            demo_match: DemoMatch::default(),
            restart_on_return: false,
        }
    }

    #[test]
    fn eq1_rewards_soft_order_matches_within_delta_t() {
        // Fig. 2's example: Δt = 4.
        let demo: Vec<_> = (0..8).map(e).collect();
        let mut f = DemoFollower::new(demo, &e(0), rules(4, 10));
        // e_1 = g_2 (j = 2 from u = 0, the start): matched.
        let r = f.observe(&e(2), 0.0);
        assert!((r.reward - 0.1).abs() < 1e-6);
        // Off the demonstration: 0, and u stays.
        assert_eq!(f.observe(&e(42), 5.0).reward, 0.0);
        // g_7 is 5 ahead of u = 2: beyond Δt.
        assert_eq!(f.observe(&e(7), 0.0).reward, 0.0);
        // g_6 is within Δt; the env reward is clipped and doubled.
        let r = f.observe(&e(6), 3.0);
        assert!((r.reward - 2.1).abs() < 1e-6);
        assert!(!r.completed);
        let r = f.observe(&e(7), -0.25);
        assert!((r.reward - (-0.5 + 0.1)).abs() < 1e-6);
        assert!(r.completed && f.is_complete());
        assert_eq!(f.success_ratio(), 1.0);
        // After completion nothing is rewarded.
        assert_eq!(f.observe(&e(7), 1.0).reward, 0.0);
    }

    #[test]
    fn back_on_e_u_the_chunk_starts_again_there_when_asked() {
        let demo: Vec<_> = (0..20).map(e).collect();
        let walk = |restart_on_return| {
            let rules = FollowRules {
                restart_on_return,
                ..rules(4, 10)
            };
            let mut f = DemoFollower::new(demo.clone(), &e(0), rules);
            // On to e^g_3, a bump (e^g_3 again), a detour and back, then on.
            [3, 3, 42, 3, 4]
                .into_iter()
                .map(|x| {
                    let r = f.observe(&e(x), 0.0);
                    (r.reward > 0.0, r.chunk_switched, f.chunk_start())
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(
            walk(true),
            [
                (true, false, 0),
                (false, true, 3),
                (false, false, 3),
                (false, true, 3),
                (true, false, 3)
            ]
        );
        // Without it the chunk stays where it began, and nothing but progress switches it.
        assert!(
            walk(false)
                .iter()
                .all(|&(_, switched, start)| !switched && start == 0)
        );
    }

    #[test]
    fn the_farthest_match_cuts_a_loop_the_nearest_rewards_walking_again() {
        // The demonstration steps 1 → 2 → back to 1 before it goes on to 4.
        let demo: Vec<_> = [0, 1, 2, 1, 4, 5].into_iter().map(e).collect();
        let walk = [1, 2, 1, 4, 5];
        let rewarded = |demo_match| {
            let rules = FollowRules {
                demo_match,
                ..rules(4, 10)
            };
            let mut f = DemoFollower::new(demo.clone(), &e(0), rules);
            let rewards: Vec<bool> = walk
                .iter()
                .map(|&x| f.observe(&e(x), 0.0).reward > 0.0)
                .collect();
            (rewards, f.is_complete())
        };
        // Farthest: reaching 1 is being at e_3, past the loop; walking the loop earns nothing.
        assert_eq!(
            rewarded(DemoMatch::Farthest),
            (vec![true, false, false, true, true], true)
        );
        // Nearest: every step of the loop earns r^im.
        assert_eq!(
            rewarded(DemoMatch::Nearest),
            (vec![true, true, true, true, true], true)
        );
        // Skipping the loop completes the demonstration either way.
        for demo_match in [DemoMatch::Farthest, DemoMatch::Nearest] {
            let rules = FollowRules {
                demo_match,
                ..rules(4, 10)
            };
            let mut f = DemoFollower::new(demo.clone(), &e(0), rules);
            let rewarded = [1, 4, 5].map(|x| f.observe(&e(x), 0.0).reward > 0.0);
            assert_eq!(
                (rewarded, f.is_complete()),
                ([true; 3], true),
                "{demo_match:?}"
            );
        }
    }

    #[test]
    fn chunks_switch_when_u_nears_the_chunk_end_and_pad_at_the_end() {
        // m = 10, Δt = 2: following exactly, chunks start at 0, 8, 16, …
        let demo: Vec<_> = (0..20).map(e).collect();
        let mut f = DemoFollower::new(demo, &e(0), rules(2, 10));
        let mut starts = vec![0];
        for t in 1..20 {
            let r = f.observe(&e(t), 0.0);
            if r.chunk_switched {
                starts.push(t);
            }
        }
        assert_eq!(starts, vec![0, 8, 16]);
        assert_eq!(rules(2, 10).chunk_step(), 8);
        assert!(f.is_complete());
        let chunk: Vec<_> = f.chunk().collect();
        assert_eq!(chunk.len(), 11);
        assert_eq!(chunk[0], Some(&e(16)));
        assert_eq!(chunk[3], Some(&e(19)));
        assert!(chunk[4..].iter().all(Option::is_none));
    }

    #[test]
    fn the_empty_demonstration_is_never_matched() {
        let mut f = DemoFollower::new(Vec::new(), &e(0), rules(2, 10));
        assert_eq!(f.observe(&e(0), 1.0).reward, 0.0);
        assert!(!f.is_complete());
        assert!(f.chunk().all(|c| c.is_none()));
        assert_eq!(f.success_ratio(), 0.0);
    }

    #[test]
    fn an_agent_that_starts_off_the_demonstration_gets_a_fresh_chunk_where_it_joins() {
        // The demonstration bumps into a wall at its start: e_0 = e_1 = 5.
        let demo = vec![e(5), e(5), e(6), e(7)];
        // Started on e_0: the start is visited, the bump is e_1, no new chunk.
        let mut f = DemoFollower::new(demo.clone(), &e(5), rules(2, 10));
        let r = f.observe(&e(5), 0.0);
        assert!(r.reward > 0.0 && !r.chunk_switched);
        assert_eq!(f.success_ratio(), 1.0 / 3.0);
        // Started elsewhere: off the demonstration nothing happens; on reaching e_0 the
        // chunk starts again there (the GRU state is reset), and only once.
        let mut f = DemoFollower::new(demo, &e(3), rules(2, 10));
        assert!(!f.observe(&e(4), 0.0).chunk_switched);
        let r = f.observe(&e(5), 0.0);
        assert!(r.reward > 0.0 && r.chunk_switched);
        assert_eq!(f.chunk().next(), Some(Some(&e(5))));
        assert_eq!(f.success_ratio(), 0.0);
        let r = f.observe(&e(5), 0.0);
        assert!(r.reward > 0.0 && !r.chunk_switched);
        assert!(!f.observe(&e(6), 0.0).chunk_switched);
        assert!(f.observe(&e(7), 0.0).completed);
    }

    #[test]
    fn an_agent_joins_wherever_it_first_meets_the_demonstration_and_then_keeps_its_order() {
        let demo: Vec<_> = (0..20).map(e).collect();
        // Started on e_3 (the warm-up walked it along the demonstration's path): joined
        // there before its first step, the first chunk starting at e_3.
        let f = DemoFollower::new(demo.clone(), &e(3), rules(2, 10));
        assert_eq!(f.chunk().next(), Some(Some(&e(3))));
        assert!((f.success_ratio() - 3.0 / 19.0).abs() < 1e-6);
        // Started off it: the first demonstration state it reaches, however far along,
        // joins it; from there on only the next Δt states count.
        let mut f = DemoFollower::new(demo.clone(), &e(42), rules(2, 10));
        let r = f.observe(&e(7), 0.0);
        assert!(r.reward > 0.0 && r.chunk_switched);
        assert_eq!(f.chunk().next(), Some(Some(&e(7))));
        assert_eq!(f.observe(&e(12), 0.0).reward, 0.0);
        assert!(f.observe(&e(9), 0.0).reward > 0.0);
        // Started on the last state: nothing is left to follow.
        assert!(DemoFollower::new(demo, &e(19), rules(2, 10)).is_complete());
    }

    #[test]
    fn joining_past_e0_starts_the_chunk_at_the_joining_index() {
        let demo: Vec<_> = (0..20).map(e).collect();
        let mut f = DemoFollower::new(demo, &e(42), rules(2, 10));
        let r = f.observe(&e(1), 0.0);
        assert!(r.chunk_switched);
        assert_eq!(f.chunk().next(), Some(Some(&e(1))));
        // The next switch comes m − Δt later, as from any chunk start.
        let switches: Vec<i32> = (2..20)
            .filter(|&t| f.observe(&e(t), 0.0).chunk_switched)
            .collect();
        assert_eq!(switches, vec![9, 17]);
    }
}
