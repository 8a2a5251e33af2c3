//! The checks before a run starts. Whatever its members will read — the effective config,
//! the env and its map file, their binaries — is checked by the supervisor first, so that
//! bad input is one error line, and not a member that dies at start, is restarted and dies
//! again until the run gives up.

use crate::members::Role;
use crate::{Plan, SupervisorError};
use experiment::config::{ExperimentConfig, LearnerDevice};
use protocol::framed::{self, FrameError};
use protocol::run_folder::{self, CHECKPOINT_MAGIC, CHECKPOINT_VERSION};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

/// Checks what `plan`'s members will read, without writing anything; returns the effective
/// config as the TOML text they read.
pub(crate) fn check(plan: &Plan) -> Result<String, SupervisorError> {
    let text = config_text(&plan.config)?;
    check_env(&plan.config)?;
    check_demos(plan.demos.as_deref())?;
    check_binaries(&plan.bin_dir, plan.cluster.is_some())?;
    if !matches!(plan.cluster, Some(crate::Cluster::Join { .. })) {
        check_device(plan)?;
    }
    check_checkpoint(&plan.run_dir)?;
    Ok(text)
}

/// A run folder being continued holds a checkpoint the learner can resume from: the latest,
/// or else the one before it (the learner falls back on that one itself).
fn check_checkpoint(run_dir: &Path) -> Result<(), SupervisorError> {
    let latest = run_dir.join(run_folder::CHECKPOINT_FILE);
    let previous = run_folder::previous(&latest);
    if !latest.exists() && !previous.exists() {
        return Ok(());
    }
    let damage = |path: &Path| match framed::read(path, CHECKPOINT_MAGIC, CHECKPOINT_VERSION) {
        Ok(_) => None,
        Err(FrameError::Io(e)) => Some(e.to_string()),
        Err(FrameError::Damaged(why)) => Some(why),
    };
    match (damage(&latest), damage(&previous)) {
        (Some(why), Some(_)) => Err(SupervisorError::CorruptCheckpoint { path: latest, why }),
        _ => Ok(()),
    }
}

/// The effective config as TOML, checked to read back as itself: the members read this
/// text, not the supervisor's config.
fn config_text(config: &ExperimentConfig) -> Result<String, SupervisorError> {
    let text = toml::to_string(config)?;
    let read = ExperimentConfig::parse(&text)
        .map_err(|e| SupervisorError::ConfigRoundTrip(e.to_string()))?;
    if read != *config {
        return Err(SupervisorError::ConfigRoundTrip(
            "a value changed on the way through TOML".into(),
        ));
    }
    Ok(text)
}

/// Checks the env as every actor and the learner will make it: its name, its map (read and
/// parsed) or ROM (checksum), its warm-up, and that the policy can see what the env shows.
/// Whether the actor is built with the env's simulator the actor says itself, in its first
/// line.
fn check_env(config: &ExperimentConfig) -> Result<(), SupervisorError> {
    let env = &config.env;
    let files = envs::EnvFiles::from(env.files());
    envs::check_env(&env.name, files, env.warmup).map_err(SupervisorError::Env)
}

/// The demonstrations file can be read (`dtsil-actor demos` checks what it says).
fn check_demos(demos: Option<&Path>) -> Result<(), SupervisorError> {
    match demos.map(std::fs::File::open) {
        Some(Err(e)) => Err(SupervisorError::Demos {
            why: format!(
                "cannot read {}: {e}; pass an existing file to --demos",
                demos.unwrap_or(Path::new("")).display()
            ),
        }),
        _ => Ok(()),
    }
}

/// The learner's device opens: the learner binary itself is asked (`--check-device`), for
/// it, not this one, was built with or without the device's feature. The CPU needs no
/// asking.
fn check_device(plan: &Plan) -> Result<(), SupervisorError> {
    let device = plan.config.learner.device;
    if device == LearnerDevice::Cpu {
        return Ok(());
    }
    let learner = plan.bin_dir.join(Role::BINARIES[1]);
    let output = std::process::Command::new(&learner)
        .args([
            "--run",
            plan.run.as_str(),
            "--check-device",
            device.as_str(),
        ])
        .output()
        .map_err(|e| SupervisorError::Device {
            why: format!("cannot run {} --check-device: {e}", learner.display()),
        })?;
    if output.status.success() {
        let name = String::from_utf8_lossy(&output.stdout);
        tracing::info!("the learner trains on {}", name.trim());
        return Ok(());
    }
    let stderr = String::from_utf8_lossy(&output.stderr);
    let why = stderr
        .lines()
        .rev()
        .find(|line| !line.trim().is_empty())
        .map(|line| line.trim().trim_start_matches("error: ").to_owned())
        .unwrap_or_else(|| {
            format!(
                "{} --check-device failed ({})",
                learner.display(),
                output.status
            )
        });
    Err(SupervisorError::Device { why })
}

/// The member binaries, and the bridge's when the run spans hosts.
fn check_binaries(bin_dir: &Path, with_bridge: bool) -> Result<(), SupervisorError> {
    let bridge = with_bridge.then_some(Role::BRIDGE_BINARY);
    for name in Role::BINARIES.into_iter().chain(bridge) {
        let path = bin_dir.join(name);
        let executable = std::fs::metadata(&path)
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
        if !executable {
            return Err(SupervisorError::MissingBinary { path });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("dtsil-validate-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_missing_or_unexecutable_binary_is_named_with_the_build_command() {
        let dir = scratch("bins");
        for name in Role::BINARIES {
            std::fs::write(dir.join(name), "").unwrap();
            std::fs::set_permissions(dir.join(name), std::fs::Permissions::from_mode(0o755))
                .unwrap();
        }
        check_binaries(&dir, false).unwrap();
        let error = check_binaries(&dir, true).unwrap_err().to_string();
        assert!(error.contains("dtsil-bridge"), "{error}");
        std::fs::set_permissions(
            dir.join("dtsil-learner"),
            std::fs::Permissions::from_mode(0o644),
        )
        .unwrap();
        let error = check_binaries(&dir, false).unwrap_err().to_string();
        assert!(error.contains("dtsil-learner"), "{error}");
        std::fs::remove_file(dir.join("dtsil-actor")).unwrap();
        std::fs::set_permissions(
            dir.join("dtsil-learner"),
            std::fs::Permissions::from_mode(0o755),
        )
        .unwrap();
        let error = check_binaries(&dir, false).unwrap_err().to_string();
        assert!(error.contains("dtsil-actor"), "{error}");
        assert!(
            error.contains("cargo build --release --workspace --bins"),
            "{error}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn montezuma_names_a_bad_rom_a_map_it_has_none_of() {
        let dir = scratch("rom");
        let mut config = ExperimentConfig::default();
        config.env.name = "montezuma".into();
        let rom = dir.join("montezuma_revenge.bin");
        std::fs::write(&rom, b"short").unwrap();
        config.env.rom = Some(rom.clone());
        let error = check_env(&config).unwrap_err().to_string();
        assert!(error.contains(&*rom.to_string_lossy()), "{error}");
        assert!(error.contains("deploy/fetch-atari.sh"), "{error}");
        config.env.map = Some(dir.join("map.txt"));
        let error = check_env(&config).unwrap_err().to_string();
        assert!(error.contains("has no map file"), "{error}");
        config.env.map = None;
        // A ROM means nothing to the other domains.
        let mut grid = ExperimentConfig::default();
        grid.env.rom = Some(rom.clone());
        let error = check_env(&grid).unwrap_err().to_string();
        assert!(error.contains("runs no ROM"), "{error}");
        // The good ROM (deploy/test.sh fetches it) runs.
        config.env.rom = None;
        check_env(&config).expect("the fetched ROM");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_map_that_cannot_be_read_or_parsed_names_its_path() {
        let dir = scratch("map");
        let mut config = ExperimentConfig::default();
        let missing = dir.join("none.txt");
        config.env.map = Some(missing.clone());
        let error = check_env(&config).unwrap_err().to_string();
        assert!(error.contains(&*missing.to_string_lossy()), "{error}");
        assert!(error.contains("env.map"), "{error}");
        let bad = dir.join("bad.txt");
        std::fs::write(&bad, "this is\nnot a map\n").unwrap();
        config.env.map = Some(bad.clone());
        let error = check_env(&config).unwrap_err().to_string();
        assert!(error.contains(&*bad.to_string_lossy()), "{error}");
        config.env.map = None;
        check_env(&config).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_project_configs_read_back_as_themselves() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        for file in [
            "key_door_treasure.toml",
            "toy_montezuma.toml",
            "point_maze_a.toml",
            "point_maze_b.toml",
        ] {
            let config = ExperimentConfig::load(&configs.join(file)).unwrap();
            let text = config_text(&config).unwrap();
            assert_eq!(ExperimentConfig::parse(&text).unwrap(), config, "{file}");
        }
    }

    #[test]
    fn a_run_folder_continues_unless_both_its_checkpoints_are_damaged() {
        let dir = scratch("ckpt");
        assert!(check_checkpoint(&dir).is_ok(), "a new run folder");
        let latest = dir.join(run_folder::CHECKPOINT_FILE);
        let previous = run_folder::previous(&latest);
        framed::write(&previous, CHECKPOINT_MAGIC, CHECKPOINT_VERSION, b"state").unwrap();
        std::fs::write(&latest, b"DTSILLRN torn").unwrap();
        assert!(
            check_checkpoint(&dir).is_ok(),
            "the learner falls back on the previous"
        );
        std::fs::write(&previous, b"not a checkpoint").unwrap();
        let error = check_checkpoint(&dir).unwrap_err().to_string();
        assert!(
            error.contains("checkpoint.bin is corrupt") && error.contains("move both away"),
            "{error}"
        );
        std::fs::remove_file(&previous).unwrap();
        assert!(
            check_checkpoint(&dir).is_err(),
            "no previous to fall back on"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
