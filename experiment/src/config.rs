//! The experiment configuration: one TOML file per experiment, read by every process of a
//! run. Unknown keys and out-of-range values are errors, so a typo never goes unnoticed.

mod load;
mod validate;

pub use load::ConfigError;

use protocol::SitOut;
use serde::{Deserialize, Serialize};

/// One experiment, as in `configs/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    pub run: RunConfig,
    pub env: EnvConfig,
    pub actors: ActorsConfig,
    pub dtsil: DtsilConfig,
    pub ppo: PpoConfig,
    pub learner: LearnerConfig,
    pub sil: SilConfig,
    pub buffer: BufferConfig,
    pub cluster: ClusterConfig,
}

/// A run across hosts (`dtsil-run --hub` and `--join`): the credentials every host's bridge
/// presents (zenoh's user/password authentication). Without them the hub listens on
/// loopback only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    pub user: Option<String>,
    /// A file whose first line is the password: the password stays out of the config,
    /// which is copied into the run folder.
    pub password_file: Option<std::path::PathBuf>,
    /// An actor host whose hub has not answered for this long (its run ended, or the link
    /// has been cut that long) ends its part of the run.
    pub hub_timeout_s: f64,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self {
            user: None,
            password_file: None,
            hub_timeout_s: 120.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// The run seed: every random choice derives from it.
    pub seed: u64,
    /// Env steps (all actors together) after which the run stops.
    pub steps: u64,
    /// The run stops early once the mean return of the last 40 episodes reaches this.
    pub stop_avg_return: Option<f64>,
    /// Env steps the run goes on for after it reached `stop_avg_return`, before it stops:
    /// `summary.json`'s `hold` then says whether the imitation holds (0: stop at once).
    pub hold_steps: u64,
    /// Actors wait for the weights of update k before segment k + 1 (on-policy PPO as in
    /// the paper, reproducible episode for episode); otherwise they never wait.
    pub sync: bool,
    /// The method: DTSIL or one of the paper's baselines (§4.2).
    pub algo: Algo,
    /// A process of the run (buffer, learner, an actor) that dies this many times within a
    /// minute stops the run instead of being restarted again.
    pub max_deaths_per_minute: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            steps: 3_000_000,
            stop_avg_return: None,
            hold_steps: 0,
            sync: false,
            algo: Algo::Dtsil,
            max_deaths_per_minute: 5,
        }
    }
}

/// The methods the paper compares, on the same actors, learner and buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algo {
    /// DTSIL: demonstrations from the buffer (Alg. 3), Eq. 1's reward, PPO + β·SL.
    Dtsil,
    /// DTSIL with the count bonus 1/sqrt(N(e_t)) added to Eq. 1's reward (§4.4).
    DtsilExp,
    /// PPO on f(r_t): no demonstration (its input stays all zeros), no imitation reward, no SL.
    Ppo,
    /// PPO with the count bonus: f(r_t) + 1/sqrt(N(e_t)).
    PpoExp,
    /// PPO plus self-imitation learning (Oh et al. 2018) from a prioritised replay of the
    /// learner's past steps.
    PpoSil,
}

impl Algo {
    pub const ALL: [Algo; 5] = [
        Algo::Dtsil,
        Algo::DtsilExp,
        Algo::Ppo,
        Algo::PpoExp,
        Algo::PpoSil,
    ];

    /// The config and command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Dtsil => "dtsil",
            Algo::DtsilExp => "dtsil-exp",
            Algo::Ppo => "ppo",
            Algo::PpoExp => "ppo-exp",
            Algo::PpoSil => "ppo-sil",
        }
    }

    /// Follows demonstrations from the buffer and learns from them with SL.
    pub fn imitates(self) -> bool {
        matches!(self, Algo::Dtsil | Algo::DtsilExp)
    }

    /// Adds the count-based exploration bonus to the reward.
    pub fn count_bonus(self) -> bool {
        matches!(self, Algo::DtsilExp | Algo::PpoExp)
    }

    /// Adds the self-imitation loss on replayed past steps.
    pub fn self_imitates(self) -> bool {
        self == Algo::PpoSil
    }
}

impl std::fmt::Display for Algo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Algo {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Algo::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Algo::ALL.iter().map(|a| a.name()).collect();
                format!("unknown algo '{s}': use one of {}", names.join(", "))
            })
    }
}

/// The domain (Table 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// `key-door-treasure`, `toy-montezuma`, `point-maze`, `montezuma` or `gymnasium`.
    pub name: String,
    /// A map file of the domain's format instead of the paper's.
    pub map: Option<std::path::PathBuf>,
    /// Atari: the ROM `montezuma_revenge.bin` (default: where deploy/fetch-atari.sh puts it).
    pub rom: Option<std::path::PathBuf>,
    /// Random actions before step 0 instead of the domain's number (Atari: the most raw
    /// no-op frames, 30 by default).
    pub warmup: Option<usize>,
    /// `[env.gymnasium]`: the Gymnasium env of `name = "gymnasium"` and its embedding.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gymnasium: Option<protocol::gymnasium::GymnasiumSpec>,
}

/// What an env is made from beside its name: the map file, the ROM, the Gymnasium
/// declaration (envs::EnvFiles takes these, `config.env.files().into()`).
pub type EnvSources<'a> = (
    Option<&'a std::path::Path>,
    Option<&'a std::path::Path>,
    Option<&'a protocol::gymnasium::GymnasiumSpec>,
);

impl EnvConfig {
    pub fn files(&self) -> EnvSources<'_> {
        (
            self.map.as_deref(),
            self.rom.as_deref(),
            self.gymnasium.as_ref(),
        )
    }
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            name: "key-door-treasure".into(),
            map: None,
            rom: None,
            warmup: None,
            gymnasium: None,
        }
    }
}

/// The actor processes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorsConfig {
    /// Actor processes (deploy/local.sh's --actors overrides it).
    pub count: usize,
    /// Envs one actor process steps in lockstep, with one batched forward pass per step.
    pub envs: usize,
    /// How many of an actor's envs (the first ones) send their rollout segments to the
    /// learner; unset, all of them. The others act by the same weights and feed only the
    /// buffer (Alg. 2): where the learner sets the pace, they buy exploration for the
    /// actors' spare CPU without adding policy lag.
    pub trained_envs: Option<usize>,
    /// Which of the episodes Alg. 3 draws for imitation those other envs sit out
    /// (`"nothing"`, `"own_start_imitation"`, `"imitation"`): such an episode teaches the
    /// learner nothing and its steps take the learner's CPU, but one from a start without
    /// a trajectory of its own is how that start comes by one (docs/results.md, "Imitation
    /// by the trained envs").
    pub untrained_envs_sit_out: SitOut,
    /// T: steps per env in one rollout segment.
    pub rollout_len: usize,
    /// Async mode: how many rounds an actor may run ahead of what the learner has trained
    /// on before it waits for newer weights (bounded staleness; keeps the policy lag small
    /// and leaves the CPU to the learner instead of acting steps nobody learns from).
    pub max_rounds_ahead: usize,
    /// Finished episodes an actor keeps until the buffer service has them on disk; while
    /// the buffer is away and this many wait, the actor waits too.
    pub outbox_episodes: usize,
}

impl ActorsConfig {
    /// The envs per actor whose segments the learner trains on.
    pub fn trained_envs(&self) -> usize {
        self.trained_envs.unwrap_or(self.envs)
    }
}

impl Default for ActorsConfig {
    fn default() -> Self {
        Self {
            count: 2,
            envs: 16,
            trained_envs: None,
            untrained_envs_sit_out: SitOut::Nothing,
            rollout_len: 32,
            max_rounds_ahead: 1,
            outbox_episodes: 1024,
        }
    }
}

/// DTSIL's own hyper-parameters (§3.4, §4.1, Table 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DtsilConfig {
    /// Δt of Eq. 1: how far ahead in the demonstration a visited embedding may be.
    pub delta_t: usize,
    /// m: the policy sees m + 1 demonstration embeddings at a time.
    pub demo_len: usize,
    /// r^im of Eq. 1.
    pub imitation_reward: f32,
    /// β of the SL loss before and after the accuracy threshold (Table 2: 10 → 1).
    pub sl_beta_start: f32,
    pub sl_beta_end: f32,
    pub sl_accuracy_threshold: f32,
    /// Windows of buffer trajectories per SL batch.
    pub sl_batch: usize,
    /// f of Eq. 1, the env reward as the agent's reward sees it (the baselines' too).
    pub reward_shaping: RewardShaping,
    /// Who acts once the demonstration's last state has been visited.
    pub after_demo: AfterDemo,
    /// Which j of Eq. 1 u advances to when several of the next Δt embeddings match.
    pub demo_match: DemoMatch,
    /// Where Eq. 3's SL windows start in their trajectories.
    pub sl_starts: SlStarts,
    /// An agent back on e^g_u without having moved on (it bumped into a wall, or left the
    /// demonstration and came back) starts the chunk again at u with a fresh GRU state, as
    /// at a chunk switch (the default): the context an SL window starting at u teaches,
    /// where the policy's state after the detour is one SL never taught, and where a
    /// deterministic policy that bumped once bumps for the rest of the episode
    /// (docs/results.md, "Where imitation leaves its demonstration").
    pub restart_chunk_on_return: bool,
}

/// Where an SL window (Eq. 3) starts: the policy's GRU is reset and the chunk in force begins
/// at the window's first state, as at a chunk switch (§4.1) when acting, so a window teaches
/// the policy to follow from a chunk that starts where the window does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlStarts {
    /// At multiples of m − Δt: where an agent that visits one demonstration state per step
    /// switches chunks.
    Chunks,
    /// At every state (the default): §4.1 starts the next part at u, wherever u is, and an
    /// acting agent's chunks start off those multiples after a skip of Eq. 1's soft order or
    /// where it joins its demonstration past e_0 (the warm-up's starts). A chunk that starts
    /// where no window does is one SL never taught, and a policy that has become
    /// deterministic follows it wherever it happens to generalise, with PPO unable to find
    /// the demonstration's action there (docs/results.md, "Where imitation leaves its
    /// demonstration").
    #[default]
    Every,
}

impl SlStarts {
    /// Windows start at multiples of this; `step` = m − Δt.
    pub fn align(self, step: usize) -> usize {
        match self {
            SlStarts::Chunks => step,
            SlStarts::Every => 1,
        }
    }
}

/// Eq. 1 has u ← u + j for a j with e^g_{u+j} = e_{t+1}, 1 ≤ j ≤ Δt, and leaves open which
/// when several match: a demonstration that bumps into a wall or steps back and forth holds
/// the same embedding at several of the next Δt places.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DemoMatch {
    /// The largest j, as the authors' published code takes it: the agent that stands where
    /// the demonstration comes back to within Δt steps is past the loop, and earns r^im
    /// again only by going on, so following a demonstration cuts its short loops out.
    #[default]
    Farthest,
    /// The smallest j: u stops at the loop's first visit, and the agent earns r^im for each
    /// step of the loop it walks again.
    Nearest,
}

/// Who acts between a completed demonstration and the episode's end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AfterDemo {
    /// §3.4 and Fig. 2: uniformly random actions, which the learner does not train on.
    #[default]
    Random,
    /// The authors' published code: the policy goes on acting, conditioned on the
    /// demonstration's last chunk, with reward 0 (nothing is left to match), and PPO trains
    /// on those steps as on the rest of the episode.
    Policy,
}

/// f(r_t) of Eq. 1 (§4.1): 2·clip(r, −1, 1) on the grid domains and Atari, r itself on the
/// point mazes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardShaping {
    /// f(r) = 2·clip(r, −1, 1).
    #[default]
    Clip2,
    /// f(r) = r.
    Identity,
}

impl RewardShaping {
    /// f(r).
    pub fn apply(self, r: f32) -> f32 {
        match self {
            RewardShaping::Clip2 => 2.0 * r.clamp(-1.0, 1.0),
            RewardShaping::Identity => r,
        }
    }
}

impl Default for DtsilConfig {
    fn default() -> Self {
        Self {
            delta_t: 2,
            demo_len: 10,
            imitation_reward: 0.1,
            sl_beta_start: 10.0,
            sl_beta_end: 1.0,
            sl_accuracy_threshold: 0.85,
            sl_batch: 32,
            reward_shaping: RewardShaping::Clip2,
            after_demo: AfterDemo::Random,
            demo_match: DemoMatch::Farthest,
            sl_starts: SlStarts::Every,
            restart_chunk_on_return: true,
        }
    }
}

/// PPO (Eq. 2), with the official code's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    pub lr: f64,
    pub clip: f32,
    pub epochs: usize,
    pub minibatches: usize,
    pub gamma: f32,
    pub lambda: f32,
    pub entropy_coef: f32,
    pub value_coef: f32,
    pub max_grad_norm: f32,
    /// Rollout segments (of T steps) per update.
    pub batch_segments: usize,
    /// Updates between two checkpoints.
    pub checkpoint_every: u64,
    /// Gradient shards per training step, each on a thread of its own. Part of the run's
    /// definition: the float sums (and so the run) depend on it, not on the machine.
    pub gradient_shards: usize,
    /// Decoupled PPO's truncation ρ̄ of the importance weight π_prox/π_behav, for segments
    /// an older policy collected (async mode); on-policy segments have weight 1.
    pub behaviour_weight_cap: f32,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            lr: 2.5e-4,
            clip: 0.1,
            epochs: 4,
            minibatches: 4,
            gamma: 0.99,
            lambda: 0.95,
            entropy_coef: 0.01,
            value_coef: 0.5,
            max_grad_norm: 0.5,
            batch_segments: 32,
            checkpoint_every: 50,
            gradient_shards: 2,
            behaviour_weight_cap: 1.0,
        }
    }
}

/// The learner process.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// Where the training step runs. Not part of the run's definition in the way
    /// `ppo.gradient_shards` is: another device sums in another order, so a run continued on
    /// another device goes on from the same state but not bit for bit as it would have.
    pub device: LearnerDevice,
}

/// `learner.device`: the CPU backend (the default, and what the actors infer on), or a GPU
/// through burn's wgpu runtime (Vulkan, Metal, DX12) or CUDA runtime, each needing a
/// `dtsil-learner` built with the feature of that name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LearnerDevice {
    #[default]
    Cpu,
    Wgpu,
    Cuda,
}

impl LearnerDevice {
    /// The config's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            LearnerDevice::Cpu => "cpu",
            LearnerDevice::Wgpu => "wgpu",
            LearnerDevice::Cuda => "cuda",
        }
    }
}

/// Self-imitation learning (Oh et al. 2018, "Self-Imitation Learning", §3 and Appendix A),
/// with the hyper-parameters of its code; used by `algo = "ppo-sil"` only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SilConfig {
    /// Replay capacity in env steps (the oldest segments leave first).
    pub capacity_steps: usize,
    /// Replayed segments (of T steps) added to every PPO minibatch step.
    pub batch_segments: usize,
    /// β^sil: weight of the value term ½((R − V)+)².
    pub value_coef: f32,
    /// Priority exponent α: a segment is drawn with probability ∝ p^α.
    pub alpha: f32,
    /// Importance-sampling exponent β of the prioritised replay.
    pub beta: f32,
    /// (R − V)+ is clipped at this in the policy term (rewards are clipped too).
    pub max_advantage: f32,
    /// The losses are means over the steps with R > V, but over at least this many.
    pub min_steps: usize,
}

impl Default for SilConfig {
    fn default() -> Self {
        Self {
            capacity_steps: 100_000,
            batch_segments: 16,
            value_coef: 0.01,
            alpha: 0.6,
            beta: 0.1,
            max_advantage: 1.0,
            min_steps: 64,
        }
    }
}

/// When Alg. 3 switches from exploration to imitation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SwitchRule {
    /// Imitate once a trajectory with the satisfactory return (Table 2) is in the buffer.
    Threshold,
    /// Imitate with probability p = steps so far / total steps (Appendix I).
    Steps,
}

/// What an imitation episode follows from a start none of whose episodes has returned as
/// much as the entry Alg. 3 drew.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UncoveredStartDemo {
    /// The drawn entry's trajectory, from whichever start reached it best (Alg. 2).
    Entry,
    /// The start's own best trajectory up to the first of its states on the entry's
    /// trajectory, then the entry's from there (the entry's alone where they share no
    /// state): the agent begins on a route it has walked, where the entry's may begin out
    /// of its reach (docs/results.md, "Starts without a trajectory of their own").
    LedFromOwnStart,
}

/// The trajectory buffer and its service.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BufferConfig {
    pub switch: SwitchRule,
    /// Table 2's satisfactory episode reward (for `switch = "threshold"`).
    pub satisfactory_return: f64,
    /// x_total of Appendix I (for `switch = "steps"`).
    pub total_steps: u64,
    /// Fraction of entries imitation samples from (Appendix E: the top 1%).
    pub top_fraction: f64,
    /// What imitation gives a start without a trajectory of its own as good as the drawn
    /// entry's (default: led onto the entry's by its own best).
    pub uncovered_start_demo: UncoveredStartDemo,
    /// Longest time between two fsyncs of the episode log, in milliseconds.
    pub fsync_interval_ms: u64,
    /// Time between two snapshots, in seconds.
    pub snapshot_interval_s: u64,
}

impl Default for BufferConfig {
    fn default() -> Self {
        Self {
            switch: SwitchRule::Threshold,
            satisfactory_return: 8.0,
            total_steps: 3_000_000,
            top_fraction: 0.01,
            uncovered_start_demo: UncoveredStartDemo::LedFromOwnStart,
            fsync_interval_ms: 20,
            snapshot_interval_s: 60,
        }
    }
}
