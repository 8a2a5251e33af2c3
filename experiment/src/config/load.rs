//! Reading a config: the TOML file, the command line's `section.key=value` overrides on
//! top, then the checks of [`super::validate`]; every failure is one line naming the file
//! and the key.

use super::ExperimentConfig;
use std::path::{Path, PathBuf};

/// Why a config could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {}: {source} (pass an existing file with --config)", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("{origin}: {message}")]
    Syntax { origin: String, message: String },
    #[error(
        "override {assignment:?} is not section.key=value (e.g. --set buffer.top_fraction=0.02)"
    )]
    Override { assignment: String },
    #[error("{origin}: {problem}")]
    OutOfRange { origin: String, problem: String },
}

impl ExperimentConfig {
    /// Reads and checks a config file; the error is one line naming the file and the problem.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(Some(path), &[])
    }

    /// The config of `path` (defaults without one) with command-line overrides
    /// `section.key=value` applied, e.g. `buffer.top_fraction=0.02`; values are TOML
    /// (a bare word is taken as a string).
    pub fn load_with(path: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        let (text, origin) = match path {
            Some(path) => (
                std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                    path: path.to_owned(),
                    source,
                })?,
                format!("config {}", path.display()),
            ),
            None => (String::new(), "config".to_owned()),
        };
        let syntax = |e: toml::de::Error| ConfigError::Syntax {
            origin: origin.clone(),
            message: one_line(&e.to_string()),
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(syntax)?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let config: Self = table.try_into().map_err(syntax)?;
        config
            .validate()
            .map_err(|problem| ConfigError::OutOfRange {
                origin: origin.clone(),
                problem,
            })?;
        Ok(config)
    }

    /// Parses and checks config text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let origin = || "config".to_owned();
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Syntax {
            origin: origin(),
            message: one_line(&e.to_string()),
        })?;
        config
            .validate()
            .map_err(|problem| ConfigError::OutOfRange {
                origin: origin(),
                problem,
            })?;
        Ok(config)
    }
}

fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ConfigError> {
    let usage = || ConfigError::Override {
        assignment: assignment.to_owned(),
    };
    let (key, value) = assignment.split_once('=').ok_or_else(usage)?;
    // SECTION.KEY, or deeper: env.gymnasium.layout_seed, env.gymnasium.kwargs.size.
    let path: Vec<&str> = key.trim().split('.').map(str::trim).collect();
    let Some((field, sections)) = path.split_last().filter(|(_, s)| !s.is_empty()) else {
        return Err(usage());
    };
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_owned()));
    let mut at = table;
    for section in sections {
        let entry = at
            .entry(section.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        at = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(usage()),
        };
    }
    at.insert(field.to_string(), parsed);
    Ok(())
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
    use crate::config::*;

    #[test]
    fn parses_sections_and_defaults() {
        let c = ExperimentConfig::parse("[run]\nseed = 3\n[buffer]\nswitch = \"steps\"\n").unwrap();
        assert_eq!(c.run.seed, 3);
        assert_eq!(c.buffer.switch, SwitchRule::Steps);
        assert_eq!(c.buffer.top_fraction, 0.01);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_one_line_errors() {
        let e = ExperimentConfig::parse("[buffer]\ntop_fractoin = 0.1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("top_fractoin"), "{e}");
        assert!(!e.contains('\n'));
        let e = ExperimentConfig::parse("[buffer]\ntop_fraction = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("out of range"), "{e}");
        let e = ExperimentConfig::parse("[nonsense]\n")
            .unwrap_err()
            .to_string();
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
                if path.ends_with("point_maze_b.toml") {
                    // Table 2: lr 1e-4, Δt 8, satisfactory 12; §4.1: f(r) = r. β = 1
                    // instead of Table 2's 0 (the config says why).
                    assert_eq!(c.env.name, "point-maze");
                    assert_eq!((c.ppo.lr, c.dtsil.delta_t), (1e-4, 8));
                    assert_eq!((c.dtsil.sl_beta_start, c.dtsil.sl_beta_end), (1.0, 1.0));
                    assert_eq!(c.buffer.satisfactory_return, 12.0);
                    assert_eq!(
                        c.dtsil.reward_shaping,
                        crate::config::RewardShaping::Identity
                    );
                }
                seen += 1;
            }
        }
        assert!(seen >= 2);
    }

    /// A `[dtsil]` choice key: `default` when unset, `named` when its value is written, and
    /// an unknown value a one-line error naming the value and the choices (`listed`).
    fn check_dtsil_choice<T: PartialEq + std::fmt::Debug>(
        key: &str,
        get: fn(&ExperimentConfig) -> T,
        default: T,
        (value, named): (&str, T),
        (unknown, listed): (&str, &str),
    ) {
        assert_eq!(get(&ExperimentConfig::parse("").unwrap()), default);
        let c = ExperimentConfig::parse(&format!("[dtsil]\n{key} = \"{value}\"\n")).unwrap();
        assert_eq!(get(&c), named);
        let e = ExperimentConfig::parse(&format!("[dtsil]\n{key} = \"{unknown}\"\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(unknown) && e.contains(listed), "{e}");
    }

    #[test]
    fn who_acts_after_the_demonstration_is_random_unless_the_policy_is_named() {
        use crate::config::AfterDemo;
        check_dtsil_choice(
            "after_demo",
            |c| c.dtsil.after_demo,
            AfterDemo::Random,
            ("policy", AfterDemo::Policy),
            ("teleport", "random"),
        );
    }

    #[test]
    fn eq1_takes_the_farthest_match_unless_the_nearest_is_named() {
        use crate::config::DemoMatch;
        check_dtsil_choice(
            "demo_match",
            |c| c.dtsil.demo_match,
            DemoMatch::Farthest,
            ("nearest", DemoMatch::Nearest),
            ("first", "farthest"),
        );
    }

    #[test]
    fn sl_windows_start_at_every_state_unless_chunk_starts_are_named() {
        use crate::config::SlStarts;
        check_dtsil_choice(
            "sl_starts",
            |c| c.dtsil.sl_starts,
            SlStarts::Every,
            ("chunks", SlStarts::Chunks),
            ("random", "every"),
        );
        let c = ExperimentConfig::parse("").unwrap();
        assert!(c.dtsil.restart_chunk_on_return, "the default");
        let c = ExperimentConfig::parse("[dtsil]\nrestart_chunk_on_return = false\n").unwrap();
        assert!(!c.dtsil.restart_chunk_on_return);
        // Toy Montezuma's m − Δt = 6.
        assert_eq!(SlStarts::Chunks.align(6), 6);
        assert_eq!(SlStarts::Every.align(6), 1);
    }

    #[test]
    fn every_env_is_trained_on_unless_fewer_are_named() {
        let c = ExperimentConfig::parse("[actors]\nenvs = 64\n").unwrap();
        assert_eq!(c.actors.trained_envs(), 64);
        let c = ExperimentConfig::parse("[actors]\nenvs = 64\ntrained_envs = 16\n").unwrap();
        assert_eq!(c.actors.trained_envs(), 16);
        for n in [0, 65] {
            let e = ExperimentConfig::parse(&format!("[actors]\nenvs = 64\ntrained_envs = {n}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("actors.trained_envs") && e.contains("64"), "{e}");
        }
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let e = ExperimentConfig::parse("[dtsil]\ndelta_t = 20\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("dtsil.delta_t"), "{e}");
        let e = ExperimentConfig::parse("[actors]\nenvs = 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("actors.envs"), "{e}");
        let e = ExperimentConfig::parse("[ppo]\ngamma = 1.5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ppo.gamma"), "{e}");
        let e = ExperimentConfig::parse("[sil]\nalpha = -1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sil.alpha"), "{e}");
        let e = ExperimentConfig::parse("[sil]\nbatch_segments = 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sil.batch_segments"), "{e}");
        let e = ExperimentConfig::parse("[run]\nhold_steps = 2000000\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("run.hold_steps") && e.contains("run.stop_avg_return"),
            "{e}"
        );
        let held = ExperimentConfig::parse("[run]\nhold_steps = 5\nstop_avg_return = 1.0\n");
        assert_eq!(held.unwrap().run.hold_steps, 5);
    }

    #[test]
    fn overrides_apply_and_are_checked() {
        let sets = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let c = ExperimentConfig::load_with(None, &sets(&["buffer.switch=steps", "run.seed=9"]))
            .unwrap();
        assert_eq!(c.buffer.switch, SwitchRule::Steps);
        assert_eq!(c.run.seed, 9);
        let e = ExperimentConfig::load_with(None, &sets(&["buffer.nope=1"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope"), "{e}");
        let e = ExperimentConfig::load_with(None, &sets(&["seed"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("section.key=value"), "{e}");
        let e = ExperimentConfig::load_with(Some(Path::new("/no/such.toml")), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("/no/such.toml"), "{e}");
    }

    #[test]
    fn gymnasium_sections_are_checked_and_overridden_by_dotted_keys() {
        let config = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/minigrid_doorkey.toml"
        );
        let sets = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let c = ExperimentConfig::load_with(
            Some(Path::new(config)),
            &sets(&[
                "env.gymnasium.layout_seed=7",
                "env.gymnasium.kwargs.env_id=MiniGrid-DoorKey-8x8-v0",
            ]),
        )
        .unwrap();
        let spec = c.env.gymnasium.as_ref().unwrap();
        assert_eq!(spec.layout_seed, 7);
        assert_eq!(spec.kwargs["env_id"], "MiniGrid-DoorKey-8x8-v0");
        assert_eq!(spec.kwargs["max_steps"], 640, "the other kwargs stay");
        // The effective config reads back as itself, as the members read it.
        assert_eq!(
            ExperimentConfig::parse(&toml::to_string(&c).unwrap()).unwrap(),
            c
        );
        let wrong = |sets_: &[&str]| {
            ExperimentConfig::load_with(Some(Path::new(config)), &sets(sets_))
                .unwrap_err()
                .to_string()
        };
        assert!(wrong(&["env.gymnasium.sizes=[16]"]).contains("5 fields and 1 sizes"));
        assert!(wrong(&["env.name=key-door-treasure"]).contains("takes no [env.gymnasium]"));
        let e = ExperimentConfig::parse("[env]\nname = \"gymnasium\"\n").unwrap_err();
        assert!(
            e.to_string().contains("needs an [env.gymnasium] section"),
            "{e}"
        );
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
        let e = ExperimentConfig::parse("[run]\nalgo = \"a2c\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("a2c") && !e.contains('\n'), "{e}");
    }
}
