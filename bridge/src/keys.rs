//! The zenoh key expressions of one run: `dtsil/<run>/<service>`. A run id is made of
//! `A-Z a-z 0-9 _ -` (see [`protocol::RunId`]), so it is always one valid key chunk.

use protocol::RunId;

/// The keys a run's bridges publish, subscribe and query on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    pub episodes: String,
    pub frames: String,
    pub rollouts: String,
    pub buffer: String,
    pub weights: String,
}

impl Keys {
    pub fn of(run: &RunId) -> Self {
        let key = |service: &str| format!("dtsil/{run}/{service}");
        Self {
            episodes: key("episodes"),
            frames: key("frames"),
            rollouts: key("rollouts"),
            buffer: key("buffer"),
            weights: key("weights"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_service_under_the_run() {
        let keys = Keys::of(&"kdt-s0_1".parse().unwrap());
        assert_eq!(keys.episodes, "dtsil/kdt-s0_1/episodes");
        assert_eq!(keys.weights, "dtsil/kdt-s0_1/weights");
        let all = [
            &keys.episodes,
            &keys.frames,
            &keys.rollouts,
            &keys.buffer,
            &keys.weights,
        ];
        for key in all {
            assert!(
                zenoh::key_expr::KeyExpr::try_from(key.as_str()).is_ok(),
                "{key}"
            );
        }
    }
}
