//! Named, seedable random streams: one ChaCha8 stream per (trial, controller, purpose).
//!
//! A stream's seed is derived from the master seed and the three indices by SplitMix64, so
//! results do not depend on the order in which trials run or on the number of threads.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator used everywhere.
pub type StreamRng = ChaCha8Rng;

/// What a random stream is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// The simulated human's initial latent state (shared by every controller: paired design).
    HumanInit = 1,
    /// The simulated human's perception, strategy noise and action sampling.
    Human = 2,
    /// The robot's particle filter.
    Filter = 3,
    /// The robot's planner / controller.
    Controller = 4,
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The stream of `purpose` for `trial` under `controller` (a controller's stream id; 0 for
/// streams shared by every controller).
pub fn stream(master_seed: u64, trial: u64, controller: u64, purpose: Purpose) -> StreamRng {
    let mut h = splitmix64(master_seed);
    for part in [trial, controller, purpose as u64] {
        h = splitmix64(h ^ part);
    }
    ChaCha8Rng::seed_from_u64(h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(1, 2, 3, Purpose::Human).random();
        let b: u64 = stream(1, 2, 3, Purpose::Human).random();
        let c: u64 = stream(1, 2, 3, Purpose::Filter).random();
        let d: u64 = stream(1, 3, 3, Purpose::Human).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
