//! The member processes of a run: what each is ([`Role`]), the command line it is started
//! with, and its restart when it dies (a member that keeps dying stops the run).

use crate::{Cluster, Plan, SupervisorError};
use protocol::run_folder;
use std::collections::VecDeque;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A process that dies `run.max_deaths_per_minute` times within this stops the run.
const CRASH_WINDOW: Duration = Duration::from_secs(60);

/// What a member process is; its command line follows from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    Buffer,
    Learner,
    /// This host's services carried to and from the run's other hosts (see [`Cluster`]).
    Bridge,
    Actor(usize),
}

impl Role {
    /// The binaries the members of a run on one host run, each next to `dtsil-run`.
    pub(crate) const BINARIES: [&str; 3] = ["dtsil-buffer", "dtsil-learner", "dtsil-actor"];
    /// The binary of [`Role::Bridge`], needed only by a run across hosts.
    pub(crate) const BRIDGE_BINARY: &str = "dtsil-bridge";

    /// Every member of this host's part of the run, in start order: the buffer service
    /// and the learner unless the host joins a hub, the bridge if the run spans hosts,
    /// then this host's actors.
    pub(crate) fn all(plan: &Plan) -> Vec<Role> {
        let mut roles = Vec::new();
        if !matches!(plan.cluster, Some(Cluster::Join { .. })) {
            roles.extend([Role::Buffer, Role::Learner]);
        }
        if plan.cluster.is_some() {
            roles.push(Role::Bridge);
        }
        roles.extend(plan.actors.clone().map(Role::Actor));
        roles
    }

    pub(crate) fn name(self) -> String {
        match self {
            Role::Buffer => "buffer".into(),
            Role::Learner => "learner".into(),
            Role::Bridge => "bridge".into(),
            Role::Actor(i) => format!("actor-{i}"),
        }
    }

    pub(crate) fn is_actor(self) -> bool {
        matches!(self, Role::Actor(_))
    }

    fn binary(self) -> &'static str {
        match self {
            Role::Buffer => Self::BINARIES[0],
            Role::Learner => Self::BINARIES[1],
            Role::Actor(_) => Self::BINARIES[2],
            Role::Bridge => Self::BRIDGE_BINARY,
        }
    }

    /// Where its stderr goes: `<name>.log` in the run folder.
    pub(crate) fn log(self, run_dir: &Path) -> PathBuf {
        run_dir.join(format!("{}.log", self.name()))
    }

    /// Its arguments. The learner resumes from the run's checkpoint when there is one.
    fn args(self, plan: &Plan) -> Vec<String> {
        let dir = &plan.run_dir;
        let path = |p: PathBuf| p.to_string_lossy().into_owned();
        let common = [
            "--run".to_owned(),
            plan.run.as_str().to_owned(),
            "--config".to_owned(),
            path(dir.join(run_folder::CONFIG_FILE)),
        ];
        match self {
            Role::Buffer => {
                let mut args = vec!["serve".to_owned()];
                args.extend(common);
                args.extend([
                    "--data-dir".to_owned(),
                    path(dir.join(run_folder::BUFFER_DIR)),
                ]);
                args
            }
            Role::Learner => {
                let mut args = common.to_vec();
                args.extend(["--run-dir".to_owned(), path(dir.clone())]);
                let checkpoint = dir.join(run_folder::CHECKPOINT_FILE);
                if checkpoint.exists() || run_folder::previous(&checkpoint).exists() {
                    args.extend(["--resume".to_owned(), path(checkpoint)]);
                }
                args
            }
            Role::Bridge => bridge_args(plan),
            Role::Actor(i) => {
                let mut args = vec!["run".to_owned()];
                args.extend(common);
                args.extend([
                    "--actor-id".to_owned(),
                    i.to_string(),
                    "--outbox".to_owned(),
                    path(dir.join(format!("actor-{i}.outbox"))),
                    "--host".to_owned(),
                    plan.host_name.clone(),
                ]);
                args
            }
        }
    }
}

/// `dtsil-bridge hub …` or `dtsil-bridge host …`, with the run's credentials if it has them.
fn bridge_args(plan: &Plan) -> Vec<String> {
    let run = ["--run".to_owned(), plan.run.as_str().to_owned()];
    let mut args = match &plan.cluster {
        Some(Cluster::Hub { listen }) => {
            let mut args = vec!["hub".to_owned()];
            args.extend(run);
            args.extend(["--listen".to_owned(), listen.clone()]);
            args.extend([
                "--run-dir".to_owned(),
                plan.run_dir.to_string_lossy().into_owned(),
            ]);
            args
        }
        Some(Cluster::Join { connect, hub_run }) => {
            let mut args = vec!["host".to_owned()];
            args.extend(run);
            args.extend(["--connect".to_owned(), connect.clone()]);
            args.extend(["--key".to_owned(), hub_run.as_str().to_owned()]);
            args
        }
        None => unreachable!("a bridge runs only in a run across hosts"),
    };
    let cluster = &plan.config.cluster;
    if let (Some(user), Some(file)) = (&cluster.user, &cluster.password_file) {
        args.extend(["--user".to_owned(), user.clone()]);
        args.extend([
            "--password-file".to_owned(),
            file.to_string_lossy().into_owned(),
        ]);
    }
    args
}

pub(crate) struct Member {
    pub(crate) role: Role,
    pub(crate) child: Child,
    /// When it died, within the last [`CRASH_WINDOW`].
    deaths: VecDeque<Instant>,
    pub(crate) restarts: u64,
}

impl Member {
    pub(crate) fn start(plan: &Plan, role: Role) -> Result<Self, SupervisorError> {
        Ok(Self {
            role,
            child: launch(plan, role)?,
            deaths: VecDeque::new(),
            restarts: 0,
        })
    }

    /// Restarts the member if it has exited; an error once it has died
    /// `run.max_deaths_per_minute` times within [`CRASH_WINDOW`], or at all in a sync run.
    pub(crate) fn restart_if_dead(&mut self, plan: &Plan) -> Result<(), SupervisorError> {
        let name = self.role.name();
        let status = self
            .child
            .try_wait()
            .map_err(|source| SupervisorError::Wait {
                name: name.clone(),
                source,
            })?;
        let Some(status) = status else {
            return Ok(());
        };
        let log = self.role.log(&plan.run_dir);
        let last = fs::read_to_string(&log)
            .ok()
            .and_then(|t| t.lines().last().map(str::to_owned))
            .unwrap_or_default();
        let now = Instant::now();
        self.deaths.push_back(now);
        while self
            .deaths
            .front()
            .is_some_and(|&t| now.duration_since(t) > CRASH_WINDOW)
        {
            self.deaths.pop_front();
        }
        // A sync run repeats exactly only if no process starts over: a death ends it.
        if plan.config.run.sync {
            return Err(SupervisorError::DiedInSyncRun {
                name,
                status,
                last,
                log,
            });
        }
        if self.deaths.len() >= plan.config.run.max_deaths_per_minute {
            return Err(SupervisorError::KeepsDying {
                name,
                deaths: self.deaths.len(),
                window_s: CRASH_WINDOW.as_secs(),
                status,
                last,
                log,
            });
        }
        tracing::warn!("{name} exited ({status}): {last}; restarting it");
        // What a process killed hard left in shared memory is removed by iceoryx2 when the
        // new one creates its node and opens its services.
        self.child = launch(plan, self.role)?;
        self.restarts += 1;
        Ok(())
    }
}

/// Starts the process of `role`, its stderr appended to `<name>.log` in the run folder.
fn launch(plan: &Plan, role: Role) -> Result<Child, SupervisorError> {
    let log_path = role.log(&plan.run_dir);
    let log = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|source| SupervisorError::Write {
            path: log_path,
            source,
        })?;
    let path = plan.bin_dir.join(role.binary());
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
        .args(role.args(plan))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .map_err(|source| SupervisorError::Start { path, source })
}
