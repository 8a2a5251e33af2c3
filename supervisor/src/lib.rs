//! One run on one host: the buffer service, the learner and N actors as child processes on
//! the run's own iceoryx2 prefix, a one-line progress display, restarts of processes that
//! die (a process that keeps dying stops the run), a clean stop of everything (Ctrl-C, step
//! budget, target return), a summary.
//!
//! A restarted actor keeps its id; a restarted learner resumes from the run's checkpoint; a
//! restarted buffer service restores its snapshot and log. A run folder that already holds
//! a checkpoint and a buffer is continued the same way.

use experiment::config::ExperimentConfig;
use protocol::ipc::{self, Endpoint};
use protocol::{BufferRequest, BufferResponse, RunId, Stats, run_folder};
use serde_json::{Value, json};
use std::collections::VecDeque;
use std::fs;
use std::io::{IsTerminal, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A process that dies `run.max_deaths_per_minute` times within this stops the run.
const CRASH_WINDOW: Duration = Duration::from_secs(60);

/// What to run.
pub struct Plan {
    pub run: RunId,
    pub run_dir: PathBuf,
    /// The effective config (file plus overrides), written to the run folder for all.
    pub config: ExperimentConfig,
    /// Where the project's binaries are.
    pub bin_dir: PathBuf,
}

/// What a member process is; its command line follows from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Buffer,
    Learner,
    Actor(usize),
}

impl Role {
    fn name(self) -> String {
        match self {
            Role::Buffer => "buffer".into(),
            Role::Learner => "learner".into(),
            Role::Actor(i) => format!("actor-{i}"),
        }
    }

    /// Where its stderr goes: `<name>.log` in the run folder.
    fn log(self, run_dir: &Path) -> PathBuf {
        run_dir.join(format!("{}.log", self.name()))
    }
}

struct Member {
    role: Role,
    child: Child,
    /// When it died, within the last [`CRASH_WINDOW`].
    deaths: VecDeque<Instant>,
    restarts: u64,
}

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    Budget,
    Target,
    Interrupted,
}

pub fn supervise(plan: &Plan) -> Result<Value, String> {
    let dir = &plan.run_dir;
    fs::create_dir_all(dir)
        .map_err(|e| format!("cannot create run folder {}: {e}", dir.display()))?;
    let config_path = dir.join(run_folder::CONFIG_FILE);
    let text = toml_text(&plan.config)?;
    fs::write(&config_path, text)
        .map_err(|e| format!("cannot write {}: {e}", config_path.display()))?;
    let mut members = Vec::new();
    let result = (|| {
        let roles = [Role::Buffer, Role::Learner]
            .into_iter()
            .chain((0..plan.config.actors.count).map(Role::Actor));
        for role in roles {
            members.push(Member {
                role,
                child: launch(plan, role)?,
                deaths: VecDeque::new(),
                restarts: 0,
            });
        }
        watch(plan, &mut members)
    })();
    let (end, mut progress) = match result {
        Ok(v) => v,
        Err(e) => {
            stop_all(&mut members);
            clean_up(&plan.run);
            return Err(e);
        }
    };
    let final_stats = stop_all_and_read(plan, &mut members, &progress);
    // The learner may have finished more updates while the actors stopped.
    read_updates(&plan.run_dir, &mut progress);
    clean_up(&plan.run);
    let summary = summarize(plan, end, &progress, final_stats.as_ref(), &members);
    let summary_path = dir.join(run_folder::SUMMARY_FILE);
    fs::write(&summary_path, format!("{:#}\n", summary))
        .map_err(|e| format!("cannot write {}: {e}", summary_path.display()))?;
    plot(plan);
    Ok(summary)
}

/// Removes what the run left in shared memory (its processes have all stopped).
fn clean_up(run: &RunId) {
    if let Err(e) = ipc::clean_up_run(run) {
        tracing::warn!("cannot clean up the run's shared memory: {e}");
    }
}

fn toml_text(config: &ExperimentConfig) -> Result<String, String> {
    toml::to_string(config).map_err(|e| format!("cannot write the effective config: {e}"))
}

/// Starts the process of `role`, its stderr appended to `<name>.log` in the run folder. The
/// learner resumes from the run's checkpoint when there is one.
fn launch(plan: &Plan, role: Role) -> Result<Child, String> {
    let dir = &plan.run_dir;
    let run = plan.run.as_str().to_owned();
    let config = dir
        .join(run_folder::CONFIG_FILE)
        .to_string_lossy()
        .into_owned();
    let common = ["--run".to_owned(), run, "--config".to_owned(), config];
    let (bin, args): (&str, Vec<String>) = match role {
        Role::Buffer => (
            "dtsil-buffer",
            [
                vec!["serve".to_owned()],
                common.to_vec(),
                vec![
                    "--data-dir".to_owned(),
                    dir.join(run_folder::BUFFER_DIR)
                        .to_string_lossy()
                        .into_owned(),
                ],
            ]
            .concat(),
        ),
        Role::Learner => {
            let mut args = common.to_vec();
            args.extend(["--run-dir".to_owned(), dir.to_string_lossy().into_owned()]);
            let checkpoint = dir.join(run_folder::CHECKPOINT_FILE);
            if checkpoint.exists() || run_folder::previous(&checkpoint).exists() {
                args.extend([
                    "--resume".to_owned(),
                    checkpoint.to_string_lossy().into_owned(),
                ]);
            }
            ("dtsil-learner", args)
        }
        Role::Actor(i) => (
            "dtsil-actor",
            [
                vec!["run".to_owned()],
                common.to_vec(),
                vec![
                    "--actor-id".to_owned(),
                    i.to_string(),
                    "--outbox".to_owned(),
                    dir.join(format!("actor-{i}.outbox"))
                        .to_string_lossy()
                        .into_owned(),
                ],
            ]
            .concat(),
        ),
    };
    let log_path = role.log(dir);
    let log = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| format!("cannot open {}: {e}", log_path.display()))?;
    let path = plan.bin_dir.join(bin);
    let mut command = Command::new(&path);
    // A supervisor that dies (kill -9) takes its processes along: each gets SIGINT, the
    // clean stop, instead of running on with nobody watching.
    // SAFETY: prctl is async-signal-safe and touches nothing of the parent's memory.
    unsafe {
        use std::os::unix::process::CommandExt;
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGINT) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .map_err(|e| {
            format!(
                "cannot start {}: {e} (build the binaries with `cargo build --release`)",
                path.display()
            )
        })
}

/// What the supervisor saw while the run went on.
#[derive(Default)]
struct Progress {
    stats: Option<Stats>,
    best: Option<f64>,
    steps_to_best: Option<u64>,
    wall_to_best: Option<f64>,
    updates: u64,
    metrics_offset: u64,
    wall_s: f64,
    /// Env steps the buffer held when the supervisor first asked (a continued run's).
    steps_at_start: Option<u64>,
    /// The best return in the metrics file so far and the env steps of its first line: the
    /// moment of a best an earlier start of a continued run reached.
    metrics_best: Option<(f64, u64)>,
    /// Restarts of all members so far.
    restarts: u64,
}

fn watch(plan: &Plan, members: &mut [Member]) -> Result<(End, Progress), String> {
    let endpoint = Endpoint::join(&plan.run, "supervisor").map_err(|e| e.to_string())?;
    let mut client = endpoint.buffer_client(false).map_err(|e| e.to_string())?;
    let tty = std::io::stderr().is_terminal();
    let mut progress = Progress::default();
    let started = Instant::now();
    let mut last_line = Instant::now();
    let budget = plan.config.run.steps;
    loop {
        if !endpoint.sleep_while_running(Duration::from_millis(1000)) {
            return Ok((End::Interrupted, progress));
        }
        for m in members.iter_mut() {
            restart_if_dead(plan, m)?;
        }
        progress.restarts = members.iter().map(|m| m.restarts).sum();
        let Ok(BufferResponse::Stats(stats)) =
            client.request(&BufferRequest::Stats, Duration::from_secs(5))
        else {
            continue;
        };
        progress.wall_s = started.elapsed().as_secs_f64();
        progress.steps_at_start.get_or_insert(stats.steps);
        if let Some(best) = stats.best
            && progress.best.is_none_or(|b| best.ret > b)
        {
            progress.best = Some(best.ret);
            progress.steps_to_best = Some(stats.steps);
            progress.wall_to_best = Some(progress.wall_s);
        }
        read_updates(&plan.run_dir, &mut progress);
        let line = progress_line(&stats, &progress, plan.config.run.algo.imitates());
        if tty {
            eprint!("\r\x1b[2K{line}");
        } else if last_line.elapsed() >= Duration::from_secs(10) {
            eprintln!("{line}");
            last_line = Instant::now();
        }
        let target = plan.config.run.stop_avg_return.is_some_and(|t| {
            stats.imitation_probability > 0.0 && stats.avg_return_last40.is_some_and(|a| a >= t)
        });
        let done = if stats.steps >= budget {
            Some(End::Budget)
        } else if target {
            Some(End::Target)
        } else {
            None
        };
        progress.stats = Some(stats);
        if let Some(end) = done {
            if tty {
                eprintln!();
            }
            return Ok((end, progress));
        }
    }
}

/// Restarts `m` if it has exited; an error once it has died `run.max_deaths_per_minute`
/// times within [`CRASH_WINDOW`].
fn restart_if_dead(plan: &Plan, m: &mut Member) -> Result<(), String> {
    let Some(status) = m.child.try_wait().map_err(|e| e.to_string())? else {
        return Ok(());
    };
    let log = m.role.log(&plan.run_dir);
    let name = m.role.name();
    let last = fs::read_to_string(&log)
        .ok()
        .and_then(|t| t.lines().last().map(str::to_owned))
        .unwrap_or_default();
    let now = Instant::now();
    m.deaths.push_back(now);
    while m
        .deaths
        .front()
        .is_some_and(|&t| now.duration_since(t) > CRASH_WINDOW)
    {
        m.deaths.pop_front();
    }
    // A sync run repeats exactly only if no process starts over: a death ends it.
    if plan.config.run.sync {
        return Err(format!(
            "{} exited ({status}): {last} (see {}); sync runs are not restarted",
            name,
            log.display()
        ));
    }
    if m.deaths.len() >= plan.config.run.max_deaths_per_minute {
        return Err(format!(
            "{} exited {} times within {}s, last ({status}): {last} (see {}); the run is stopped",
            name,
            m.deaths.len(),
            CRASH_WINDOW.as_secs(),
            log.display()
        ));
    }
    tracing::warn!("{name} exited ({status}): {last}; restarting it");
    // What a process killed hard left in shared memory is removed by iceoryx2 when the new
    // one creates its node and opens its services.
    m.child = launch(plan, m.role)?;
    m.restarts += 1;
    Ok(())
}

/// The one-line progress display; the baselines follow no demonstrations, so theirs has no
/// imitation probability.
fn progress_line(s: &Stats, p: &Progress, imitates: bool) -> String {
    let rate = s.steps.saturating_sub(p.steps_at_start.unwrap_or(0)) as f64 / p.wall_s.max(1e-9);
    let mut line = format!(
        "steps {} ({:.0}/s) | best {} | avg40 {} | distinct {} | updates {}",
        s.steps,
        rate,
        s.best.map_or("-".into(), |b| format!("{}", b.ret)),
        s.avg_return_last40
            .map_or("-".into(), |a| format!("{a:.2}")),
        s.entries,
        p.updates,
    );
    if imitates {
        line.push_str(&format!(" | imitate p {:.2}", s.imitation_probability));
    }
    if p.restarts > 0 {
        line.push_str(&format!(" | restarts {}", p.restarts));
    }
    line
}

/// Counts the learner's updates, and notes when its best return first rose, from the new
/// lines of its metrics file.
fn read_updates(run_dir: &Path, p: &mut Progress) {
    let Ok(mut f) = fs::File::open(run_dir.join(run_folder::METRICS_FILE)) else {
        return;
    };
    if f.seek(SeekFrom::Start(p.metrics_offset)).is_err() {
        return;
    }
    let mut text = String::new();
    if f.read_to_string(&mut text).is_err() {
        return;
    }
    // Only whole lines count; a half-written last line is read next time.
    let whole = text.rfind('\n').map_or(0, |i| i + 1);
    for line in text[..whole].lines() {
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        if let Some(u) = v["updates"].as_u64() {
            p.updates = u;
        }
        if let (Some(best), Some(steps)) = (v["best_return"].as_f64(), v["env_steps"].as_u64())
            && p.metrics_best.is_none_or(|(b, _)| best > b)
        {
            p.metrics_best = Some((best, steps));
        }
    }
    p.metrics_offset += whole as u64;
}

fn interrupt(member: &Member) {
    let _ = Command::new("kill")
        .args(["-INT", &member.child.id().to_string()])
        .status();
}

/// Stops members in order (actors, then the learner, then the buffer so that it takes the
/// last episodes), each with SIGINT and, after a grace period, SIGKILL.
fn stop_members(members: &mut [Member], which: impl Fn(Role) -> bool) {
    let grace = Duration::from_secs(30);
    for m in members.iter().filter(|m| which(m.role)) {
        interrupt(m);
    }
    let started = Instant::now();
    for m in members.iter_mut().filter(|m| which(m.role)) {
        loop {
            match m.child.try_wait() {
                Ok(Some(_)) | Err(_) => break,
                Ok(None) if started.elapsed() > grace => {
                    tracing::warn!(
                        "{} did not stop within {grace:?}; killing it",
                        m.role.name()
                    );
                    let _ = m.child.kill();
                    let _ = m.child.wait();
                    break;
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }
}

fn is_actor(role: Role) -> bool {
    matches!(role, Role::Actor(_))
}

fn stop_all(members: &mut [Member]) {
    stop_members(members, is_actor);
    stop_members(members, |r| r == Role::Learner);
    stop_members(members, |r| r == Role::Buffer);
}

fn stop_all_and_read(plan: &Plan, members: &mut [Member], progress: &Progress) -> Option<Stats> {
    stop_members(members, is_actor);
    stop_members(members, |r| r == Role::Learner);
    // The buffer has every episode now: its statistics are the run's final ones.
    let stats = Endpoint::join(&plan.run, "supervisor-end")
        .ok()
        .and_then(|e| {
            let mut client = e.buffer_client(true).ok()?;
            match client.request(&BufferRequest::Stats, Duration::from_secs(10)) {
                Ok(BufferResponse::Stats(s)) => Some(s),
                _ => None,
            }
        });
    stop_members(members, |r| r == Role::Buffer);
    stats.or_else(|| progress.stats.clone())
}

/// Env steps and wall seconds (of this start) at which the run first had its final best
/// return `best`. Both the supervisor's polls and the learner's metrics see a new best a
/// little after it happened, so the earlier of the two counts; a best that an earlier start
/// of a continued run reached has steps from the metrics and no wall time of this start.
fn when_best_reached(p: &Progress, best: Option<f64>) -> (Option<u64>, Option<f64>) {
    let from_metrics = p
        .metrics_best
        .filter(|&(b, _)| best.is_some_and(|best| b >= best))
        .map(|(_, steps)| steps);
    let steps = match (p.steps_to_best, from_metrics) {
        (Some(polled), Some(logged)) => Some(polled.min(logged)),
        (polled, logged) => polled.or(logged),
    };
    let before_this_start = steps
        .zip(p.steps_at_start)
        .is_some_and(|(steps, start)| steps < start);
    (steps, p.wall_to_best.filter(|_| !before_this_start))
}

fn summarize(
    plan: &Plan,
    end: End,
    p: &Progress,
    stats: Option<&Stats>,
    members: &[Member],
) -> Value {
    let steps = stats.map_or(0, |s| s.steps);
    let best = stats.and_then(|s| s.best.map(|b| b.ret));
    let (steps_to_best, wall_s_to_best) = when_best_reached(p, best);
    let restarts: serde_json::Map<String, Value> = members
        .iter()
        .map(|m| (m.role.name(), m.restarts.into()))
        .collect();
    json!({
        "env_steps": steps,
        "wall_s": p.wall_s,
        "env_steps_at_start": p.steps_at_start,
        "env_steps_per_s": steps.saturating_sub(p.steps_at_start.unwrap_or(0)) as f64 / p.wall_s.max(1e-9),
        "best_return": best,
        "steps_to_best": steps_to_best,
        "wall_s_to_best": wall_s_to_best,
        "avg_return_last40": stats.and_then(|s| s.avg_return_last40),
        "imitation_success_last40": stats.and_then(|s| s.imitation_success_last40),
        "distinct_embeddings": stats.map(|s| s.entries),
        "episodes": stats.map(|s| s.episodes),
        // Messages the buffer dropped, by reason (duplicates: resends after restarts).
        "rejected": stats.map(|s| s.rejected.clone()),
        "updates": p.updates,
        "restarts": restarts,
        "ended_by": match end { End::Budget => "step budget", End::Target => "target return", End::Interrupted => "interrupt" },
        "seed": plan.config.run.seed,
        "actors": plan.config.actors.count,
        "sync": plan.config.run.sync,
        "algo": plan.config.run.algo.name(),
        "env": plan.config.env.name,
    })
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_of_an_earlier_start_keeps_its_moment() {
        // A fresh run: the poll saw the best at 5,000, the metrics at 6,144.
        let fresh = Progress {
            steps_at_start: Some(100),
            steps_to_best: Some(5_000),
            wall_to_best: Some(4.0),
            metrics_best: Some((8.0, 6_144)),
            ..Progress::default()
        };
        assert_eq!(
            when_best_reached(&fresh, Some(8.0)),
            (Some(5_000), Some(4.0))
        );
        // Continued at 2M with the best from 500k: the first poll sees it at once.
        let continued = Progress {
            steps_at_start: Some(2_000_000),
            steps_to_best: Some(2_000_000),
            wall_to_best: Some(1.0),
            metrics_best: Some((800.0, 500_000)),
            ..Progress::default()
        };
        assert_eq!(
            when_best_reached(&continued, Some(800.0)),
            (Some(500_000), None)
        );
        // A better return found after the continuation: this start's moment.
        let improved = Progress {
            steps_to_best: Some(2_400_000),
            wall_to_best: Some(300.0),
            metrics_best: Some((1_100.0, 2_401_024)),
            ..continued
        };
        assert_eq!(
            when_best_reached(&improved, Some(1_100.0)),
            (Some(2_400_000), Some(300.0))
        );
        // Metrics behind the final best (its line not written yet): the poll alone.
        assert_eq!(
            when_best_reached(&improved, Some(1_200.0)),
            (Some(2_400_000), Some(300.0))
        );
    }
}
