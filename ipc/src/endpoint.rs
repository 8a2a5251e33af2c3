//! One process's membership in a run: an iceoryx2 node under the run's prefix, which also
//! learns of termination signals (Ctrl-C, SIGTERM).

use crate::cleanup::restrict_to_owner;
use crate::qos::BUFFER;
use crate::{Ipc, IpcError, iox, run_config};
use iceoryx2::prelude::*;
use protocol::RunId;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// One process's membership in a run: an iceoryx2 node under the run's prefix.
pub struct Endpoint {
    node: Node<Ipc>,
    run: RunId,
    /// A termination signal has been seen. iceoryx2 hands a signal to the first check that
    /// asks for it and then forgets it, so without this a process that saw the signal in
    /// one place (a retry pause, say) would find itself running at the next check.
    terminated: AtomicBool,
}

impl Endpoint {
    /// Joins run `run` as `role` (used as the node name, visible in iceoryx2 tools).
    pub fn join(run: &RunId, role: &str) -> Result<Self, IpcError> {
        let config = run_config(run)?;
        let name = NodeName::new(role).map_err(iox("node name"))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(iox("creating the node"))?;
        restrict_to_owner(run);
        Ok(Self {
            node,
            run: run.clone(),
            terminated: AtomicBool::new(false),
        })
    }

    /// Joins a run that must already have live processes (the probe: looking must not
    /// create anything, not even the run's shared-memory management segment).
    pub fn join_existing(run: &RunId, role: &str) -> Result<Self, IpcError> {
        let config = run_config(run)?;
        let mut alive = 0;
        // Listing reads the node directory and creates nothing.
        let _ = Node::<Ipc>::list(&config, |state| {
            if matches!(state, NodeState::Alive(_)) {
                alive += 1;
            }
            CallbackProgression::Continue
        });
        if alive == 0 {
            return Err(IpcError::NoService {
                run: run.to_string(),
                service: BUFFER,
            });
        }
        Self::join(run, role)
    }

    pub fn run(&self) -> &RunId {
        &self.run
    }

    /// False once a termination signal has arrived, here or at any earlier check; returns
    /// at once.
    pub fn is_running(&self) -> bool {
        self.sleep_while_running(Duration::ZERO)
    }

    /// Sleeps up to `period` (less if a signal arrives); false once a termination signal
    /// has arrived, here or at any earlier check.
    pub fn sleep_while_running(&self, period: Duration) -> bool {
        if self.terminated.load(Ordering::Relaxed) {
            return false;
        }
        let running = self.node.wait(period).is_ok();
        if !running {
            self.terminated.store(true, Ordering::Relaxed);
        }
        running
    }

    pub(crate) fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    pub(crate) fn no_service(&self, service: &'static str) -> IpcError {
        IpcError::NoService {
            run: self.run.to_string(),
            service,
        }
    }

    pub(crate) fn timeout(&self, service: &'static str, waited: Duration) -> IpcError {
        IpcError::Timeout {
            run: self.run.to_string(),
            service,
            waited,
        }
    }
}
