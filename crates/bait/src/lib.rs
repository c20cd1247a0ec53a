//! # bait — Belief-Aware Influence and Trust
//!
//! The core library of the reference implementation of BAIT (Mun et al.): the repeated
//! two-lane merge world ([`sim`]), the human model and the simulated human ([`human`]), the
//! hierarchical particle filter ([`filter`]), the belief-aware MPPI planner ([`plan`]) and the
//! controllers ([`control`]), and the one closed loop that every driver (the batch runner, the
//! live study, the vehicle bridge) steps ([`session`]). It performs no file or terminal I/O; all randomness comes from
//! generators the caller seeds ([`rng`]).
//!
//! "SPEC §N" in these docs is section N of the repository's `docs/spec.md` (the paper's gaps,
//! filled); `docs/model.md` records where the implementation departs from it, and why.

pub mod config;
pub mod control;
pub mod filter;
pub mod human;
mod lanes;
pub mod plan;
pub mod rng;
pub mod session;
pub mod sim;
mod validate;

pub use config::{Config, ConfigError};
/// The `rand` whose traits this crate's random streams implement ([`rng::StreamRng`], what
/// [`rng::stream`] gives and the controllers and humans are handed): a crate on another major
/// version of `rand` draws through this one, so that the types match.
///
/// ```
/// use bait::rand::Rng;
///
/// let mut rng = bait::rng::stream(0, 0, 0, bait::rng::Purpose::Filter);
/// let u: f64 = rng.random();
/// assert!((0.0..1.0).contains(&u));
/// ```
pub use rand;

/// Whether work of `size` items runs on the rayon pool under the `threshold` of a
/// `parallel_min_*` setting (`planner.parallel_min_samples`, `filter.parallel_min_particles`):
/// from the threshold on, and never for a threshold of 0.
pub fn runs_in_parallel(threshold: usize, size: usize) -> bool {
    threshold > 0 && size >= threshold
}

/// The instruction set the hot loops (filter likelihood and z layer, rollouts, scoring) run
/// under on this machine: the widest that `pulp` dispatches to, e.g. `"x86-64-v3 (AVX2, FMA)"`.
/// Results are the same bits on every one; their speed is not.
pub fn simd_level() -> &'static str {
    struct Name;
    impl pulp::WithSimd for Name {
        type Output = &'static str;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> &'static str {
            std::any::type_name::<S>()
        }
    }
    let name = pulp::Arch::new().dispatch(Name);
    match name.rsplit("::").next().unwrap_or(name) {
        "V4" => "x86-64-v4 (AVX-512)",
        "V3" => "x86-64-v3 (AVX2, FMA)",
        "Scalar" => "scalar",
        _ => name,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn work_runs_in_parallel_from_its_threshold_on_and_never_at_zero() {
        assert!(!super::runs_in_parallel(0, 1_000_000));
        assert!(!super::runs_in_parallel(3000, 2999));
        assert!(super::runs_in_parallel(3000, 3000));
        assert!(super::runs_in_parallel(1, 1));
    }

    #[test]
    fn the_dispatched_instruction_set_has_a_readable_name() {
        let name = super::simd_level();
        assert!(!name.is_empty());
        #[cfg(target_arch = "x86_64")]
        assert!(name.starts_with("x86-64-v") || name == "scalar", "{name}");
    }
}
