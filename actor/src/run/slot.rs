//! One env of an actor process with everything that follows it through an episode: its RNG,
//! its demonstration, the policy's GRU state, the episode and the rollout segment so far.

use envs::Env;
use experiment::follow::{DemoFollower, FollowRules};
use protocol::{Action, DemoMode, Embedding, Episode, EpisodeHeader, RolloutSegment, Step};
use rand_chacha::ChaCha8Rng;

/// Who chooses the env's actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// π, conditioned on the demonstration; steps go into PPO rollouts.
    Policy,
    /// Uniformly random, after the demonstration was completed (§3.4); kept out of PPO.
    Random,
}

pub struct Slot {
    pub env: Box<dyn Env>,
    pub rng: ChaCha8Rng,
    pub follower: DemoFollower,
    pub demo_mode: DemoMode,
    pub mode: Mode,
    /// The demo chunk's features, (m + 1) × F, zero rows where padded.
    pub chunk_features: Vec<f32>,
    /// The policy's encoding of the chunk (the demo GRU's states and attention keys).
    pub demo_encoding: Vec<f32>,
    /// The chunk changed and must be encoded before the next step.
    pub needs_encoding: bool,
    /// The agent GRU state before the next step.
    pub h: Vec<f32>,
    /// The GRU state is zeroed before the next step (episode start, chunk switch).
    pub reset_next: bool,
    pub episode: Episode,
    /// Number of the env's next episode (counted from 0 over all starts of the actor).
    pub episodes_done: u64,
    /// The demonstration of the last episode, followed again while the buffer is away.
    pub last_demo: Option<(DemoMode, Vec<Embedding>)>,
    /// The env sits out this round (it drew imitation of the kind
    /// `actors.untrained_envs_sit_out` names): it takes no step and asks for a
    /// demonstration again when the next round begins.
    pub sitting_out: bool,
    pub segment: RolloutSegment,
    /// Index of the current chunk in `segment.chunks`, once a step of this segment used it.
    pub segment_chunk: Option<u16>,
    /// A pixel env's o_t before each step of the running episode, for the buffer's SL
    /// windows.
    pub episode_frames: Option<protocol::FramePacker>,
}

impl Slot {
    /// A slot for `env` whose next episode is number `first_episode`, drawing from `rng`;
    /// [`Slot::begin_episode`] starts it.
    pub fn new(
        env: Box<dyn Env>,
        rng: ChaCha8Rng,
        rules: FollowRules,
        encoding_len: usize,
        hidden: usize,
        first_episode: u64,
    ) -> Self {
        let episode_frames = env.observation_shape().map(protocol::FramePacker::of_shape);
        Slot {
            env,
            rng,
            follower: DemoFollower::new(Vec::new(), &Embedding::default(), rules),
            demo_mode: DemoMode::None,
            mode: Mode::Policy,
            chunk_features: Vec::new(),
            demo_encoding: vec![0.0; encoding_len],
            needs_encoding: true,
            h: vec![0.0; hidden],
            reset_next: true,
            episode: Episode {
                header: EpisodeHeader::default(),
                start: Embedding::default(),
                steps: Vec::new(),
            },
            episodes_done: first_episode,
            last_demo: None,
            sitting_out: false,
            segment: RolloutSegment::default(),
            segment_chunk: None,
            episode_frames,
        }
    }

    /// Fills `chunk_features` from the follower's current chunk.
    pub fn load_chunk(&mut self, feature_dim: usize) {
        let rows = self.follower.chunk().count();
        self.chunk_features.resize(rows * feature_dim, 0.0);
        let env: &dyn envs::Domain = &*self.env;
        envs::chunk_features(
            env,
            self.follower.chunk(),
            feature_dim,
            &mut self.chunk_features,
        );
        self.needs_encoding = true;
        self.segment_chunk = None;
        self.reset_next = true;
    }

    /// The seeded reset (with the domain's warm-up) of a new episode: its start e_0; `Err`
    /// where the env failed to reset (a Python env raised).
    pub fn reset(&mut self, reset_seed: u64) -> Result<Embedding, envs::StepError> {
        self.env.try_reset(reset_seed)
    }

    /// Starts the episode that [`Slot::reset`] put at `start`, with a new demonstration to
    /// follow.
    pub fn begin_episode(
        &mut self,
        start: Embedding,
        demo: Option<(DemoMode, Vec<Embedding>)>,
        rules: FollowRules,
        header: EpisodeHeader,
        feature_dim: usize,
    ) {
        let (demo_mode, demo) = demo.unwrap_or((DemoMode::None, Vec::new()));
        self.follower = DemoFollower::new(demo, &start, rules);
        self.demo_mode = demo_mode;
        // A start on the demonstration's last state has nothing left to follow: it explores
        // from there, as after any completed demonstration.
        self.mode = if self.follower.hands_over_to_random_actions() {
            Mode::Random
        } else {
            Mode::Policy
        };
        self.episode = Episode {
            header,
            start,
            steps: Vec::with_capacity(self.env.time_limit()),
        };
        self.load_chunk(feature_dim);
    }

    /// Records one env step in the episode.
    pub fn record_step(&mut self, action: Action, reward: f32, embedding: Embedding) {
        self.episode.steps.push(Step {
            action,
            reward,
            embedding,
        });
    }

    /// The finished episode, with its header completed.
    pub fn finish_episode(&mut self, weight_version: u64, round: Option<u64>) -> Episode {
        let mut episode = std::mem::replace(
            &mut self.episode,
            Episode {
                header: EpisodeHeader::default(),
                start: self.env.embedding(),
                steps: Vec::new(),
            },
        );
        episode.header.demo_target = self.follower.target();
        episode.header.demo_mode = self.demo_mode;
        episode.header.imitation_success = self.follower.success_ratio();
        episode.header.weight_version = weight_version;
        episode.header.round = round;
        self.episodes_done += 1;
        episode
    }

    /// The segment's index of the chunk in force, adding the chunk on first use.
    pub fn chunk_index(&mut self) -> u16 {
        match self.segment_chunk {
            Some(i) => i,
            None => {
                self.segment.chunks.push(self.chunk_features.clone());
                let i = (self.segment.chunks.len() - 1) as u16;
                self.segment_chunk = Some(i);
                i
            }
        }
    }

    /// Starts the next round's segment; the GRU state carries over as its h0.
    pub fn next_segment(&mut self, env_index: u32) -> RolloutSegment {
        let h0 = if self.reset_next {
            vec![0.0; self.h.len()]
        } else {
            self.h.clone()
        };
        self.segment_chunk = None;
        std::mem::replace(
            &mut self.segment,
            RolloutSegment {
                env: env_index,
                h0,
                frames: self.env.observation_shape().map_or_else(
                    protocol::FrameSequence::default,
                    protocol::FrameSequence::of_shape,
                ),
                ..RolloutSegment::default()
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const RULES: FollowRules = FollowRules {
        delta_t: 2,
        m: 10,
        imitation_reward: 0.1,
        shaping: experiment::config::RewardShaping::Clip2,
        after_demo: experiment::config::AfterDemo::Random,
        demo_match: experiment::config::DemoMatch::Farthest,
        restart_on_return: false,
    };

    /// A slot on Key-Door-Treasure without warm-up, so every episode starts on the map's
    /// start cell, which it returns beside another cell.
    fn slot_at_start(rules: FollowRules) -> (Slot, Embedding, Embedding) {
        let env = envs::make_env("key-door-treasure", None, Some(0)).unwrap();
        let mut slot = Slot::new(env, ChaCha8Rng::seed_from_u64(0), rules, 0, 0, 0);
        let start = slot.env.reset(0);
        (slot, start, Embedding::new(&[5, 5, 0]).unwrap())
    }

    fn begin(slot: &mut Slot, rules: FollowRules, demo: Vec<Embedding>) {
        let features = slot.env.feature_dim();
        let header = EpisodeHeader::default();
        let start = slot.reset(0).unwrap();
        slot.begin_episode(
            start,
            Some((DemoMode::Explore, demo)),
            rules,
            header,
            features,
        );
    }

    #[test]
    fn a_start_on_the_demonstrations_last_state_explores_from_the_first_step() {
        let (mut slot, start, elsewhere) = slot_at_start(RULES);
        begin(&mut slot, RULES, vec![elsewhere, start]);
        assert_eq!(slot.mode, Mode::Random);
        begin(&mut slot, RULES, vec![start, elsewhere]);
        assert_eq!(slot.mode, Mode::Policy);
    }

    #[test]
    fn with_the_policy_acting_after_the_demonstration_a_start_on_its_end_stays_the_policys() {
        let rules = FollowRules {
            after_demo: experiment::config::AfterDemo::Policy,
            ..RULES
        };
        let (mut slot, start, elsewhere) = slot_at_start(rules);
        begin(&mut slot, rules, vec![elsewhere, start]);
        assert!(slot.follower.is_complete());
        assert_eq!(slot.mode, Mode::Policy);
    }
}
