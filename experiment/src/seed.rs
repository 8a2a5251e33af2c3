//! Seeds: every random choice of a run derives from the run seed through here, so the same
//! seed and actor count give the same episodes.

/// SplitMix64's finaliser: consecutive inputs give unrelated outputs.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of one random stream of a run, e.g. `derive(run_seed, &[ACTOR, actor, env])`.
pub fn derive(run_seed: u64, path: &[u64]) -> u64 {
    path.iter().fold(mix(run_seed), |acc, &p| mix(acc ^ mix(p)))
}

/// Names of the streams (first element of a path), so no two uses share a stream.
pub mod stream {
    pub const ENV: u64 = 1;
    pub const POLICY_INIT: u64 = 2;
    pub const LEARNER: u64 = 3;
    pub const SIL_REPLAY: u64 = 4;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_give_distinct_stable_seeds() {
        assert_eq!(derive(7, &[1, 2, 3]), derive(7, &[1, 2, 3]));
        assert_ne!(derive(7, &[1, 2, 3]), derive(7, &[1, 3, 2]));
        assert_ne!(derive(7, &[1, 2, 3]), derive(8, &[1, 2, 3]));
        assert_ne!(derive(7, &[1, 0]), derive(7, &[1]));
    }
}
