//! The experiment configuration: one TOML file per experiment, read by every process of a
//! run. Unknown keys and out-of-range values are errors, so a typo never goes unnoticed.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// One experiment, as in `configs/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    pub run: RunConfig,
    pub env: EnvConfig,
    pub actors: ActorsConfig,
    pub dtsil: DtsilConfig,
    pub ppo: PpoConfig,
    pub sil: SilConfig,
    pub buffer: BufferConfig,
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
    /// `key-door-treasure` or `toy-montezuma`.
    pub name: String,
    /// A map file of the domain's format instead of the paper's.
    pub map: Option<std::path::PathBuf>,
    /// Random actions before step 0 instead of the domain's number.
    pub warmup: Option<usize>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            name: "key-door-treasure".into(),
            map: None,
            warmup: None,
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

impl Default for ActorsConfig {
    fn default() -> Self {
        Self {
            count: 2,
            envs: 16,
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
            fsync_interval_ms: 20,
            snapshot_interval_s: 60,
        }
    }
}

impl ExperimentConfig {
    /// Reads and checks a config file; the error is one line naming the file and the problem.
    pub fn load(path: &Path) -> Result<Self, String> {
        Self::load_with(Some(path), &[])
    }

    /// The config of `path` (defaults without one) with command-line overrides
    /// `section.key=value` applied, e.g. `buffer.top_fraction=0.02`; values are TOML
    /// (a bare word is taken as a string).
    pub fn load_with(path: Option<&Path>, overrides: &[String]) -> Result<Self, String> {
        let (text, origin) = match path {
            Some(path) => (
                std::fs::read_to_string(path).map_err(|e| {
                    format!(
                        "cannot read config {}: {e} (pass an existing file with --config)",
                        path.display()
                    )
                })?,
                format!("config {}", path.display()),
            ),
            None => (String::new(), "config".to_owned()),
        };
        let mut table: toml::Table =
            toml::from_str(&text).map_err(|e| format!("{origin}: {}", one_line(&e.to_string())))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let config: Self = table
            .try_into()
            .map_err(|e: toml::de::Error| format!("{origin}: {}", one_line(&e.to_string())))?;
        config.validate().map_err(|e| format!("{origin}: {e}"))?;
        Ok(config)
    }

    /// Parses and checks config text.
    pub fn parse(text: &str) -> Result<Self, String> {
        let config: Self = toml::from_str(text).map_err(|e| one_line(&e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), String> {
        let positive = [
            ("actors.count", self.actors.count),
            ("actors.envs", self.actors.envs),
            ("actors.rollout_len", self.actors.rollout_len),
            ("actors.outbox_episodes", self.actors.outbox_episodes),
            ("run.max_deaths_per_minute", self.run.max_deaths_per_minute),
            ("dtsil.delta_t", self.dtsil.delta_t),
            ("dtsil.demo_len", self.dtsil.demo_len),
            ("dtsil.sl_batch", self.dtsil.sl_batch),
            ("ppo.epochs", self.ppo.epochs),
            ("ppo.minibatches", self.ppo.minibatches),
            ("ppo.batch_segments", self.ppo.batch_segments),
            ("ppo.gradient_shards", self.ppo.gradient_shards),
            ("sil.capacity_steps", self.sil.capacity_steps),
            ("sil.batch_segments", self.sil.batch_segments),
        ];
        for (key, value) in positive {
            if value == 0 {
                return Err(format!("{key} = 0 is out of range: it must be at least 1"));
            }
        }
        if self.actors.count > protocol::ipc::MAX_ACTORS {
            return Err(format!(
                "actors.count = {} is out of range: at most {} actors",
                self.actors.count,
                protocol::ipc::MAX_ACTORS
            ));
        }
        if self.dtsil.delta_t > self.dtsil.demo_len {
            return Err(format!(
                "dtsil.delta_t = {} is out of range: it must not exceed dtsil.demo_len = {}",
                self.dtsil.delta_t, self.dtsil.demo_len
            ));
        }
        if self.ppo.minibatches > self.ppo.batch_segments {
            return Err(format!(
                "ppo.minibatches = {} is out of range: at most ppo.batch_segments = {}",
                self.ppo.minibatches, self.ppo.batch_segments
            ));
        }
        let unit = [
            ("ppo.gamma", self.ppo.gamma),
            ("ppo.lambda", self.ppo.lambda),
            (
                "dtsil.sl_accuracy_threshold",
                self.dtsil.sl_accuracy_threshold,
            ),
        ];
        for (key, value) in unit {
            if !(0.0..=1.0).contains(&value) {
                return Err(format!(
                    "{key} = {value} is out of range: use a value in [0, 1]"
                ));
            }
        }
        if !(self.ppo.lr > 0.0 && self.ppo.lr < 1.0) {
            return Err(format!(
                "ppo.lr = {} is out of range: use a value in (0, 1)",
                self.ppo.lr
            ));
        }
        if !(self.ppo.behaviour_weight_cap > 0.0 && self.ppo.behaviour_weight_cap.is_finite()) {
            return Err(format!(
                "ppo.behaviour_weight_cap = {} is out of range: use a positive number, e.g. 1",
                self.ppo.behaviour_weight_cap
            ));
        }
        let sil = [
            ("sil.value_coef", self.sil.value_coef),
            ("sil.alpha", self.sil.alpha),
            ("sil.beta", self.sil.beta),
            ("sil.max_advantage", self.sil.max_advantage),
        ];
        for (key, value) in sil {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(format!(
                    "{key} = {value} is out of range: use a number of at least 0"
                ));
            }
        }
        let b = &self.buffer;
        if !(b.top_fraction > 0.0 && b.top_fraction <= 1.0) {
            return Err(format!(
                "buffer.top_fraction = {} is out of range: use a fraction in (0, 1], e.g. 0.01",
                b.top_fraction
            ));
        }
        if !b.satisfactory_return.is_finite() {
            return Err("buffer.satisfactory_return must be a finite number".into());
        }
        if b.switch == SwitchRule::Steps && b.total_steps == 0 {
            return Err(
                "buffer.total_steps = 0 with switch = \"steps\": give the run's total env steps"
                    .into(),
            );
        }
        if b.snapshot_interval_s == 0 {
            return Err("buffer.snapshot_interval_s must be at least 1".into());
        }
        Ok(())
    }
}

fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let usage = || {
        format!(
            "override {assignment:?} is not section.key=value (e.g. --set buffer.top_fraction=0.02)"
        )
    };
    let (key, value) = assignment.split_once('=').ok_or_else(usage)?;
    let (section, field) = key.trim().split_once('.').ok_or_else(usage)?;
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_owned()));
    let section = table
        .entry(section.to_owned())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    match section {
        toml::Value::Table(t) => {
            t.insert(field.to_owned(), parsed);
            Ok(())
        }
        _ => Err(usage()),
    }
}

/// toml's messages span several lines (a source excerpt); keep them on one.
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.chars().all(|c| "|^ ".contains(c)))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sections_and_defaults() {
        let c = ExperimentConfig::parse("[run]\nseed = 3\n[buffer]\nswitch = \"steps\"\n").unwrap();
        assert_eq!(c.run.seed, 3);
        assert_eq!(c.buffer.switch, SwitchRule::Steps);
        assert_eq!(c.buffer.top_fraction, 0.01);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_one_line_errors() {
        let e = ExperimentConfig::parse("[buffer]\ntop_fractoin = 0.1\n").unwrap_err();
        assert!(e.contains("top_fractoin"), "{e}");
        assert!(!e.contains('\n'));
        let e = ExperimentConfig::parse("[buffer]\ntop_fraction = 2.0\n").unwrap_err();
        assert!(e.contains("out of range"), "{e}");
        let e = ExperimentConfig::parse("[nonsense]\n").unwrap_err();
        assert!(e.contains("nonsense"), "{e}");
    }

    #[test]
    fn the_shipped_configs_parse() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut seen = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let c = ExperimentConfig::load(&path).unwrap();
                if path.ends_with("toy_montezuma.toml") {
                    // Table 2 and 3: Δt 4, satisfactory 11,600.
                    assert_eq!(c.env.name, "toy-montezuma");
                    assert_eq!(c.dtsil.delta_t, 4);
                    assert_eq!(c.buffer.satisfactory_return, 11_600.0);
                }
                seen += 1;
            }
        }
        assert!(seen >= 2);
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let e = ExperimentConfig::parse("[dtsil]\ndelta_t = 20\n").unwrap_err();
        assert!(e.contains("dtsil.delta_t"), "{e}");
        let e = ExperimentConfig::parse("[actors]\nenvs = 0\n").unwrap_err();
        assert!(e.contains("actors.envs"), "{e}");
        let e = ExperimentConfig::parse("[ppo]\ngamma = 1.5\n").unwrap_err();
        assert!(e.contains("ppo.gamma"), "{e}");
        let e = ExperimentConfig::parse("[sil]\nalpha = -1\n").unwrap_err();
        assert!(e.contains("sil.alpha"), "{e}");
        let e = ExperimentConfig::parse("[sil]\nbatch_segments = 0\n").unwrap_err();
        assert!(e.contains("sil.batch_segments"), "{e}");
    }

    #[test]
    fn overrides_apply_and_are_checked() {
        let sets = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let c = ExperimentConfig::load_with(None, &sets(&["buffer.switch=steps", "run.seed=9"]))
            .unwrap();
        assert_eq!(c.buffer.switch, SwitchRule::Steps);
        assert_eq!(c.run.seed, 9);
        let e = ExperimentConfig::load_with(None, &sets(&["buffer.nope=1"])).unwrap_err();
        assert!(e.contains("nope"), "{e}");
        let e = ExperimentConfig::load_with(None, &sets(&["seed"])).unwrap_err();
        assert!(e.contains("section.key=value"), "{e}");
        let e = ExperimentConfig::load_with(Some(Path::new("/no/such.toml")), &[]).unwrap_err();
        assert!(e.contains("/no/such.toml"), "{e}");
    }

    #[test]
    fn algos_parse_by_name_and_say_what_they_use() {
        let c = ExperimentConfig::parse("[run]\nalgo = \"ppo-exp\"\n").unwrap();
        assert_eq!(c.run.algo, Algo::PpoExp);
        assert_eq!(ExperimentConfig::default().run.algo, Algo::Dtsil);
        for algo in Algo::ALL {
            assert_eq!(algo.name().parse::<Algo>(), Ok(algo));
        }
        let flags = |a: Algo| (a.imitates(), a.count_bonus(), a.self_imitates());
        assert_eq!(flags(Algo::Dtsil), (true, false, false));
        assert_eq!(flags(Algo::DtsilExp), (true, true, false));
        assert_eq!(flags(Algo::Ppo), (false, false, false));
        assert_eq!(flags(Algo::PpoExp), (false, true, false));
        assert_eq!(flags(Algo::PpoSil), (false, false, true));
        let e = "ppo-sill".parse::<Algo>().unwrap_err();
        assert!(
            e.contains("ppo-sill") && e.contains("dtsil, dtsil-exp, ppo, ppo-exp, ppo-sil"),
            "{e}"
        );
        let e = ExperimentConfig::parse("[run]\nalgo = \"a2c\"\n").unwrap_err();
        assert!(e.contains("a2c") && !e.contains('\n'), "{e}");
    }
}
