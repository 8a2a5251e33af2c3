//! A termination signal stays seen: whichever check meets it first, every later check of the
//! same endpoint says the process is stopping. (A test binary of its own: the signal goes
//! to the whole process.)

use ipc::Endpoint;
use protocol::RunId;
use std::time::Duration;

#[test]
fn a_signal_seen_once_is_seen_by_every_later_check() {
    let run: RunId = format!("t-signal-{}", std::process::id()).parse().unwrap();
    let endpoint = Endpoint::join(&run, "signal-test").unwrap();
    assert!(endpoint.is_running());
    assert!(endpoint.sleep_while_running(Duration::from_millis(1)));
    // SAFETY: raise(3) only sends a signal to this process, whose SIGINT handler iceoryx2
    // installed at the first check above.
    assert_eq!(unsafe { libc::raise(libc::SIGINT) }, 0);
    // A retry pause meets the signal first…
    assert!(!endpoint.sleep_while_running(Duration::ZERO));
    // …and the loop around it still stops.
    assert!(!endpoint.is_running());
    assert!(!endpoint.sleep_while_running(Duration::from_millis(1)));

    // What the test made in shared memory goes with it.
    drop(endpoint);
    ipc::clean_up_run(&run).unwrap();
    let prefix = run.prefix();
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(&prefix))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}
