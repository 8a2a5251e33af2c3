//! What a run leaves in shared memory: the resources of processes that died (kill -9), its
//! management segment, and files of processes killed half-way through making them.

use crate::{Ipc, IpcError, iox, run_config};
use iceoryx2::prelude::*;
use protocol::RunId;

/// Where iceoryx2 keeps shared memory on Linux.
const SHARED_MEMORY_DIR: &str = "/dev/shm";
/// Where iceoryx2 keeps its node and service files (its default root path).
const ICEORYX_DIR: &str = "/tmp/iceoryx2";

/// Removes the files under `dir` (recursively) whose names start with `prefix`; how many.
fn remove_files_with_prefix(dir: &std::path::Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            removed += remove_files_with_prefix(&path, prefix);
        } else if entry.file_name().to_string_lossy().starts_with(prefix)
            && std::fs::remove_file(&path).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// iceoryx2 makes each run's global management segment readable and writable by every user
/// (mode 0666); a run's shared memory is its user's alone, so that segment is narrowed to
/// its owner (the processes of a run all run as that user). Its other files already are.
pub(crate) fn restrict_to_owner(run: &RunId) {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(SHARED_MEMORY_DIR) else {
        return;
    };
    let prefix = run.prefix();
    for entry in entries.flatten() {
        if !entry
            .file_name()
            .to_string_lossy()
            .starts_with(prefix.as_str())
        {
            continue;
        }
        let Ok(meta) = entry.metadata() else {
            continue;
        };
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0 {
            let owner_only = std::fs::Permissions::from_mode(mode & 0o700);
            if let Err(e) = std::fs::set_permissions(entry.path(), owner_only) {
                tracing::warn!(
                    "cannot make {} private to its owner: {e}",
                    entry.path().display()
                );
            }
        }
    }
}

/// Removes what a run left in shared memory once none of its processes runs any more: the
/// resources of processes that died (kill -9) and the run's global management segment.
/// Returns how many dead processes' resources were removed.
pub fn clean_up_run(run: &RunId) -> Result<usize, IpcError> {
    let config = run_config(run)?;
    let mut alive = 0;
    let mut dead = Vec::new();
    Node::<Ipc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(iox("listing the run's processes"))?;
    if alive > 0 {
        return Err(IpcError::StillRunning {
            run: run.to_string(),
            alive,
        });
    }
    let removed = dead.len();
    for view in dead {
        // One that cannot be taken apart (killed while it was made) goes with the litter
        // below.
        if let Err(e) = view.try_remove_stale_resources() {
            tracing::debug!("removing a dead process's resources: {e:?}");
        }
    }
    // SAFETY: no process of this run is alive (checked above), and no other run shares
    // the prefix, so nobody can be using the segment.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
        .map_err(iox("removing the run's management segment"))?;
    // A process killed while it created its node leaves a node iceoryx2 cannot classify
    // (neither alive nor dead) and so does not remove; with no process of the run left,
    // everything under the run's prefix is the run's litter.
    let prefix = run.prefix();
    let litter = [SHARED_MEMORY_DIR, ICEORYX_DIR]
        .iter()
        .map(|d| remove_files_with_prefix(std::path::Path::new(d), &prefix))
        .sum::<usize>();
    if litter > 0 {
        tracing::warn!("removed {litter} files a process of run '{run}' left half-made");
    }
    Ok(removed)
}
