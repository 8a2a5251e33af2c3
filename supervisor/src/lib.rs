//! One run on one host: the buffer service, the learner and N actors as child processes on
//! the run's own iceoryx2 prefix, a one-line progress display, restarts of processes that
//! die (a process that keeps dying stops the run), a clean stop of everything (Ctrl-C, step
//! budget, target return), a summary.
//!
//! Nothing starts before what the members will read has been checked (module `validate`). A
//! restarted actor keeps its id; a restarted learner resumes from the run's checkpoint; a
//! restarted buffer service restores its snapshot and log. A run folder that already holds
//! a checkpoint and a buffer is continued the same way.

mod error;
mod members;
mod progress;
mod stop;
mod summary;
mod validate;

pub use error::SupervisorError;
pub use summary::{End, Summary};

use experiment::config::ExperimentConfig;
use ipc::Endpoint;
use members::{Member, Role};
use progress::{Display, Progress};
use protocol::metrics::MetricsTail;
use protocol::{BufferRequest, BufferResponse, RunId, run_folder};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What to run.
pub struct Plan {
    pub run: RunId,
    pub run_dir: PathBuf,
    /// The effective config (file plus overrides), written to the run folder for all.
    pub config: ExperimentConfig,
    /// Where the project's binaries are.
    pub bin_dir: PathBuf,
    /// The user's demonstrations, put in the buffer before the learner and actors start.
    pub demos: Option<PathBuf>,
    /// This host's part in a run across hosts; `None`: the whole run on this host.
    pub cluster: Option<Cluster>,
    /// The ids of the actors this host runs (all of `actors.count` on one host).
    pub actors: std::ops::Range<usize>,
    /// This host's name in the buffer's per-host figures.
    pub host_name: String,
}

/// A run across hosts, over zenoh: one hub, any number of actor hosts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Cluster {
    /// The host with the buffer service and the learner (and maybe actors), listening.
    Hub { listen: String },
    /// An actor host: its actors feed the hub's run `hub_run` at `connect`.
    Join { connect: String, hub_run: RunId },
}

/// Runs `plan` to its end and writes `summary.json` and the curves into its run folder.
pub fn supervise(plan: &Plan) -> Result<Summary, SupervisorError> {
    let config_text = validate::check(plan)?;
    prepare_run_folder(&plan.run_dir, &config_text)?;
    check_gymnasium(plan)?;
    if let Some(demos) = &plan.demos {
        // A demonstration the env refuses stops the run before any process starts.
        demos_command(plan, demos, DemosStep::Check)?;
    }
    let mut members = Vec::new();
    let mut metrics = MetricsTail::new(&plan.run_dir.join(run_folder::METRICS_FILE));
    let watched = (|| {
        for role in Role::all(plan) {
            members.push(Member::start(plan, role)?);
            if role == Role::Buffer
                && let Some(demos) = &plan.demos
            {
                demos_command(plan, demos, DemosStep::Send)?;
            }
        }
        watch(plan, &mut members, &mut metrics)
    })();
    let (end, mut progress) = match watched {
        Ok(v) => v,
        Err(e) => {
            stop::stop_all(&mut members);
            clean_up(&plan.run);
            return Err(e);
        }
    };
    let final_stats =
        stop::stop_all_and_read(&plan.run, &mut members).or_else(|| progress.stats.clone());
    // The learner may have finished more updates while the actors stopped.
    progress.read_metrics(&mut metrics);
    clean_up(&plan.run);
    let summary = Summary::new(plan, end, &progress, final_stats.as_ref(), &members);
    summary.write(&plan.run_dir)?;
    plot(plan);
    Ok(summary)
}

/// Creates the run folder and writes the effective config every member reads.
fn prepare_run_folder(dir: &Path, config_text: &str) -> Result<(), SupervisorError> {
    fs::create_dir_all(dir).map_err(|source| SupervisorError::CreateRunFolder {
        path: dir.to_owned(),
        source,
    })?;
    let path = dir.join(run_folder::CONFIG_FILE);
    fs::write(&path, config_text).map_err(|source| SupervisorError::Write { path, source })
}

/// What [`demos_command`] does with the user's demonstrations.
#[derive(Clone, Copy, PartialEq, Eq)]
enum DemosStep {
    /// Replay them only (before any process starts).
    Check,
    /// Replay them and send them to the buffer service.
    Send,
}

/// `dtsil-actor demos`: the user's demonstrations replayed and, at [`DemosStep::Send`], in
/// the buffer (its output in `demos.log`). A continued run sends them again, and the
/// buffer's ledger refuses them as duplicates.
fn demos_command(plan: &Plan, demos: &Path, step: DemosStep) -> Result<(), SupervisorError> {
    let log = plan.run_dir.join(DEMOS_LOG);
    let output = actor_tool(plan, "demos", |command| {
        command.args(["--run", plan.run.as_str()]);
        if step == DemosStep::Check {
            command.arg("--check");
        }
        command.arg(demos);
    })?;
    let text = [output.stdout.as_slice(), output.stderr.as_slice()].concat();
    fs::write(&log, &text).map_err(|source| SupervisorError::Write {
        path: log.clone(),
        source,
    })?;
    if output.status.success() {
        if step == DemosStep::Send {
            let stdout = String::from_utf8_lossy(&output.stdout);
            tracing::info!(
                "{} demonstrations in the buffer (see {})",
                stdout.lines().count(),
                log.display()
            );
        }
        return Ok(());
    }
    Err(SupervisorError::Demos {
        why: last_error(&output),
    })
}

/// A Gymnasium env is made, reset and stepped once by `dtsil-actor check-env` before any
/// process starts: the actor, not this binary, embeds the Python that runs it.
fn check_gymnasium(plan: &Plan) -> Result<(), SupervisorError> {
    if plan.config.env.name != envs::gymnasium::NAME {
        return Ok(());
    }
    let output = actor_tool(plan, "check-env", |_| {})?;
    if !output.status.success() {
        return Err(SupervisorError::Env(envs::EnvError::Python(last_error(
            &output,
        ))));
    }
    tracing::info!("{}", String::from_utf8_lossy(&output.stdout).trim());
    Ok(())
}

/// `dtsil-actor SUBCOMMAND --config <the run's config> …`, run to its end.
fn actor_tool(
    plan: &Plan,
    subcommand: &str,
    more: impl FnOnce(&mut Command),
) -> Result<std::process::Output, SupervisorError> {
    let actor = plan.bin_dir.join("dtsil-actor");
    let mut command = Command::new(&actor);
    command
        .arg(subcommand)
        .arg("--config")
        .arg(plan.run_dir.join(run_folder::CONFIG_FILE));
    more(&mut command);
    command.output().map_err(|source| SupervisorError::Start {
        path: actor,
        source,
    })
}

/// The last line a tool wrote on stderr, without its `error: `.
fn last_error(output: &std::process::Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr);
    let last = stderr
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("no message");
    last.trim_start_matches("error: ").to_owned()
}

/// Where `demos_command` keeps what the replay printed.
const DEMOS_LOG: &str = "demos.log";

/// Polls the buffer once a second, restarts members that died and shows the progress
/// until the run ends.
fn watch(
    plan: &Plan,
    members: &mut [Member],
    metrics: &mut MetricsTail,
) -> Result<(End, Progress), SupervisorError> {
    let endpoint = Endpoint::join(&plan.run, "supervisor")?;
    let mut client = endpoint.buffer_client(false)?;
    let mut display = Display::new();
    let mut progress = Progress::new(plan.config.run.stop_avg_return, plan.config.run.hold_steps);
    let started = Instant::now();
    // An actor host's run ends with its hub's: once the hub has answered and then stays
    // silent this long.
    let hub_timeout = matches!(plan.cluster, Some(Cluster::Join { .. }))
        .then(|| Duration::from_secs_f64(plan.config.cluster.hub_timeout_s));
    let mut last_answer: Option<Instant> = None;
    loop {
        if !endpoint.sleep_while_running(Duration::from_millis(1000)) {
            return Ok((End::Interrupted, progress));
        }
        for m in members.iter_mut() {
            m.restart_if_dead(plan)?;
        }
        progress.restarts = members.iter().map(|m| m.restarts).sum();
        let Ok(BufferResponse::Stats(stats)) =
            client.request(&BufferRequest::Stats, Duration::from_secs(5))
        else {
            if let (Some(timeout), Some(t)) = (hub_timeout, last_answer)
                && t.elapsed() >= timeout
            {
                display.finish();
                tracing::warn!(
                    "the hub has not answered for {:.0} s: this host's part of the run ends",
                    t.elapsed().as_secs_f64()
                );
                return Ok((End::HubGone, progress));
            }
            continue;
        };
        last_answer = Some(Instant::now());
        let budget_spent = stats.steps >= plan.config.run.steps;
        progress.observe(stats, started.elapsed().as_secs_f64());
        progress.read_metrics(metrics);
        let end = if budget_spent {
            Some(End::Budget)
        } else if progress.target_done() {
            Some(End::Target)
        } else {
            None
        };
        display.show(&progress.line(plan.config.run.algo.imitates()));
        if let Some(end) = end {
            display.finish();
            return Ok((end, progress));
        }
    }
}

/// Removes what the run left in shared memory (its processes have all stopped).
fn clean_up(run: &RunId) {
    if let Err(e) = ipc::clean_up_run(run) {
        tracing::warn!("cannot clean up the run's shared memory: {e}");
    }
}

/// Draws the learning curves; a run without them is still a run, so failing only warns.
fn plot(plan: &Plan) {
    let metrics = plan.run_dir.join(run_folder::METRICS_FILE);
    let out = plan.run_dir.join(run_folder::CURVES_FILE);
    let status = Command::new(plan.bin_dir.join("dtsil-plot"))
        .args(["curves", "--out"])
        .arg(&out)
        .arg(&metrics)
        .stdout(Stdio::null())
        .status();
    if !matches!(status, Ok(s) if s.success()) {
        tracing::warn!("could not draw {}", out.display());
    }
}
