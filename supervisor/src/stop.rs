//! Stopping a run's members in order: the actors, then the learner, then the bridge (it
//! carries the last episodes and answers of a host's actors), then the buffer service (so
//! that it takes the last episodes), each with SIGINT, the clean stop, and SIGKILL if it
//! has not stopped after a grace period.

use crate::members::{Member, Role};
use ipc::Endpoint;
use protocol::{BufferRequest, BufferResponse, RunId, Stats};
use std::time::{Duration, Instant};

/// How long a member may take over its clean stop.
const GRACE: Duration = Duration::from_secs(30);

/// Stops every member.
pub(crate) fn stop_all(members: &mut [Member]) {
    stop(members, Role::is_actor);
    stop(members, |r| r == Role::Learner);
    stop(members, |r| r == Role::Bridge);
    stop(members, |r| r == Role::Buffer);
}

/// Stops every member and returns the buffer's final statistics, asked for once every
/// episode has reached it (the actors and the learner have stopped, the buffer has not).
pub(crate) fn stop_all_and_read(run: &RunId, members: &mut [Member]) -> Option<Stats> {
    stop(members, Role::is_actor);
    stop(members, |r| r == Role::Learner);
    let stats = Endpoint::join(run, "supervisor-end").ok().and_then(|e| {
        let mut client = e.buffer_client(true).ok()?;
        match client.request(&BufferRequest::Stats, Duration::from_secs(10)) {
            Ok(BufferResponse::Stats(s)) => Some(s),
            _ => None,
        }
    });
    stop(members, |r| r == Role::Bridge);
    stop(members, |r| r == Role::Buffer);
    stats
}

fn stop(members: &mut [Member], which: impl Fn(Role) -> bool) {
    for m in members.iter_mut().filter(|m| which(m.role)) {
        interrupt(m);
    }
    let started = Instant::now();
    for m in members.iter_mut().filter(|m| which(m.role)) {
        loop {
            match m.child.try_wait() {
                Ok(Some(_)) | Err(_) => break,
                Ok(None) if started.elapsed() > GRACE => {
                    tracing::warn!(
                        "{} did not stop within {GRACE:?}; killing it",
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

/// SIGINT to a member that has not been reaped yet. A reaped child's pid may already belong
/// to another process, so it gets no signal; an unreaped one (running or a zombie) still
/// holds its pid.
fn interrupt(m: &mut Member) {
    if !matches!(m.child.try_wait(), Ok(None)) {
        return;
    }
    let Ok(pid) = libc::pid_t::try_from(m.child.id()) else {
        return;
    };
    // SAFETY: kill(2) only sends a signal; the pid is that of our own unreaped child.
    if unsafe { libc::kill(pid, libc::SIGINT) } != 0 {
        tracing::warn!(
            "cannot interrupt {}: {}",
            m.role.name(),
            std::io::Error::last_os_error()
        );
    }
}
