//! The experiment configuration: one TOML file per experiment, read by every process of a
//! run. Unknown keys and out-of-range values are errors, so a typo never goes unnoticed.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// One experiment, as in `configs/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    pub run: RunConfig,
    pub buffer: BufferConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// The run seed: every random choice derives from it.
    pub seed: u64,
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
}
