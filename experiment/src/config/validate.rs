//! The ranges a config's values must lie in, checked once it is read: a value out of range
//! is an error naming its key and what to use instead.

use super::{ExperimentConfig, SwitchRule};

impl ExperimentConfig {
    /// The first value out of range, as a message naming its key.
    pub(super) fn validate(&self) -> Result<(), String> {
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
        self.validate_gymnasium()?;
        if self.run.hold_steps > 0 && self.run.stop_avg_return.is_none() {
            return Err(format!(
                "run.hold_steps = {} needs a target to hold: set run.stop_avg_return too",
                self.run.hold_steps
            ));
        }
        if self.actors.count > protocol::run::MAX_ACTORS {
            return Err(format!(
                "actors.count = {} is out of range: at most {} actors",
                self.actors.count,
                protocol::run::MAX_ACTORS
            ));
        }
        if let Some(n) = self.actors.trained_envs
            && !(1..=self.actors.envs).contains(&n)
        {
            return Err(format!(
                "actors.trained_envs = {n} is out of range: use 1 to actors.envs = {}, or leave it out to train on every env",
                self.actors.envs
            ));
        }
        if self.cluster.user.is_some() != self.cluster.password_file.is_some() {
            return Err(
                "cluster.user and cluster.password_file go together: set both or neither".into(),
            );
        }
        if !(self.cluster.hub_timeout_s.is_finite() && self.cluster.hub_timeout_s > 0.0) {
            return Err(format!(
                "cluster.hub_timeout_s = {} is out of range: use a number of seconds above 0",
                self.cluster.hub_timeout_s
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
        let weights = [
            ("dtsil.sl_beta_start", self.dtsil.sl_beta_start),
            ("dtsil.sl_beta_end", self.dtsil.sl_beta_end),
            ("sil.value_coef", self.sil.value_coef),
            ("sil.alpha", self.sil.alpha),
            ("sil.beta", self.sil.beta),
            ("sil.max_advantage", self.sil.max_advantage),
        ];
        for (key, value) in weights {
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

impl ExperimentConfig {
    /// `[env.gymnasium]` is there exactly when `env.name` is `gymnasium`, and well formed.
    fn validate_gymnasium(&self) -> Result<(), String> {
        let is_gym = self.env.name == protocol::gymnasium::NAME;
        match &self.env.gymnasium {
            None if is_gym => Err(
                "env.name = \"gymnasium\" needs an [env.gymnasium] section: the env's id or factory, its embedding function, fields, sizes, actions and time_limit (docs/usage.md#your-own-env-gymnasium)"
                    .into(),
            ),
            Some(_) if !is_gym => Err(format!(
                "env.name = {:?} takes no [env.gymnasium] section; remove it, or set env.name = \"gymnasium\"",
                self.env.name
            )),
            Some(spec) => spec.problem().map_or(Ok(()), Err),
            None => Ok(()),
        }
    }
}
