//! zenoh's user/password authentication between real sessions on 127.0.0.1: a hub with
//! credentials answers a peer that presents them, and nobody else.

use bridge::{Credentials, Link};
use std::net::TcpListener;
use std::time::Duration;
use zenoh::{Session, Wait};

fn free_endpoint() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tcp/{}", listener.local_addr().unwrap())
}

fn credentials(password: &str) -> Option<Credentials> {
    Some(Credentials {
        user: "dtsil".into(),
        password: password.into(),
    })
}

/// The first answer to a query on `key`, asking for 5 s while the link comes up.
fn answer(session: &Session, key: &str) -> Option<Vec<u8>> {
    for _ in 0..20 {
        std::thread::sleep(Duration::from_millis(250));
        let replies = session
            .get(key)
            .timeout(Duration::from_millis(250))
            .wait()
            .unwrap();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                return Some(sample.payload().to_bytes().into_owned());
            }
        }
    }
    None
}

#[test]
fn only_a_peer_with_the_credentials_reaches_the_hub() {
    let endpoint = free_endpoint();
    let dir = std::env::temp_dir().join(format!("bridge-auth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let hub = Link {
        endpoint: endpoint.clone(),
        credentials: credentials("right"),
    }
    .listen(&dir)
    .unwrap();
    let key = "dtsil/auth-test/buffer";
    let queryable = hub
        .declare_queryable(key)
        .callback(|query| {
            let _ = query
                .reply(query.key_expr().clone(), b"answer".to_vec())
                .wait();
        })
        .wait()
        .unwrap();

    let peer = |credentials| {
        Link {
            endpoint: endpoint.clone(),
            credentials,
        }
        .connect()
        .unwrap()
    };
    let trusted = peer(credentials("right"));
    assert_eq!(answer(&trusted, key).as_deref(), Some(&b"answer"[..]));
    for (who, credentials) in [
        ("a wrong password", credentials("wrong")),
        ("no credentials", None),
    ] {
        let stranger = peer(credentials);
        assert_eq!(
            answer(&stranger, key),
            None,
            "a peer with {who} was answered"
        );
        stranger.close().wait().unwrap();
    }
    // The dictionary beside the run is for its owner's eyes only.
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(dir.join("bridge-credentials"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o077, 0, "mode {mode:o}");
    drop(queryable);
    trusted.close().wait().unwrap();
    hub.close().wait().unwrap();
    std::fs::remove_dir_all(dir).unwrap();
}
