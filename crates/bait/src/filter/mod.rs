//! The hierarchical particle filter over (φ, z) (paper §IV-A, SPEC §4).
//!
//! - [`HierarchicalFilter`]: the belief B^t (eq. pf_state) with its predict / update /
//!   resample steps; [`HierarchicalFilter::posterior`] gives the [`Posterior`] summary;
//! - [`PhiMomentModel`]: the φ layer's mean and variance under the filter's own kernel and
//!   geometric channel, without particles (what the planner's surrogate propagates);
//! - [`TrajectoryPredictor`]: the deterministic surrogate prediction of the human trajectory
//!   used for the ADE / FDE metrics;
//! - [`resample`]: systematic, stratified and multinomial resampling as pure functions;
//! - [`weights`]: log-sum-exp, log-weight normalisation, ESS — all weight math.

mod hierarchical;
mod likelihood;
mod moments;
mod predict;
pub mod resample;
pub mod weights;

pub use hierarchical::{FilterError, HierarchicalFilter, UpdateDiagnostics};
pub use moments::{PhiMomentModel, PhiMoments};
pub use predict::TrajectoryPredictor;

use crate::human::latent::BetaKernel;
use crate::validate::{Checker, ConfigError};
use serde::{Deserialize, Serialize};

/// The longest history window W that `filter.window` accepts.
pub const MAX_WINDOW: usize = 10_000;

/// The most particles N_φ·N_z that `filter.n_phi` and `filter.n_z` accept (2⁴⁰, a sanity
/// bound far above any machine's memory: the particle arrays' lengths must not overflow; the
/// memory check refuses far fewer).
pub const MAX_PARTICLES: usize = 1 << 40;

/// Posterior summary handed to the planner and the metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Posterior {
    /// φ̂ = E\[φ\].
    pub phi: f64,
    /// ẑ = E\[z\], full 5-vector (the three fixed weights included).
    pub z: [f64; 5],
    /// The robot's geometric yield belief b_y (eq. belief_proxy).
    pub b_y: f64,
    /// Var\[φ\], the spread of the φ layer (the second of the moments the planner's surrogate
    /// propagates, [`PhiMoments`]).
    pub phi_var: f64,
}

/// Parameters of the hierarchical filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// Long-term particles N_φ *\[paper: 20\]*.
    pub n_phi: usize,
    /// Short-term particles per φ-particle N_z *\[paper: 50\]*.
    pub n_z: usize,
    /// History window W *\[paper: 5\]*.
    pub window: usize,
    /// Decay ρ of eq. z_logll_history *\[paper: 0.7\]*.
    pub rho: f64,
    /// Soft-inertia rate α_z of eq. z_weight_update *\[paper: 0.8\]*.
    pub alpha_z: f64,
    /// Temperature T_φ of eq. phi_weight_update *\[paper: 3.0\]*.
    pub t_phi: f64,
    /// Beta-kernel concentration κ *\[paper: 50\]*.
    pub kappa: f64,
    /// Beta-kernel reset probability ε *\[paper: 0.02\]*.
    pub reset_prob: f64,
    /// Beta-kernel reset shape c *\[paper: 1.0\]*.
    pub reset_shape: f64,
    /// Std of the geometric likelihood N(b_y; φ, σ²).
    pub geo_sigma: f64,
    /// Resample a layer when ESS < this fraction of its size.
    pub ess_fraction: f64,
    /// Liu–West shrinkage a (logit space).
    pub liu_west_a: f64,
    /// Fraction of a z-ensemble replaced by prior draws at resampling.
    pub z_injection: f64,
    /// Std of the prior p(z | φ) around z_tgt(φ).
    pub z_prior_std: f64,
    /// The robot's yield belief b_y at the start of a trial (eq. belief_proxy) *\[SPEC §4:
    /// 0.5\]*.
    pub initial_yield_belief: f64,
    /// Evaluate the window likelihoods (eq. z_logll_history) on the rayon pool, each run of
    /// ensembles as soon as the calling thread has predicted it, when N_φ·N_z is at least
    /// this (0: always on the calling thread). Results are identical either way.
    pub parallel_min_particles: usize,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            n_phi: 20,
            n_z: 50,
            window: 5,
            rho: 0.7,
            alpha_z: 0.8,
            t_phi: 3.0,
            kappa: 50.0,
            reset_prob: 0.02,
            reset_shape: 1.0,
            geo_sigma: 0.1,
            ess_fraction: 0.5,
            liu_west_a: 0.98,
            z_injection: 0.1,
            z_prior_std: 0.2,
            initial_yield_belief: 0.5,
            parallel_min_particles: 3000,
        }
    }
}

impl FilterConfig {
    /// Whether the window likelihoods of N_φ·N_z particles run on the rayon pool
    /// (`parallel_min_particles`).
    pub fn parallel_likelihoods(&self) -> bool {
        crate::runs_in_parallel(self.parallel_min_particles, self.n_phi.saturating_mul(self.n_z))
    }

    /// The φ layer's mixture-Beta prediction kernel (κ, ε, c).
    pub fn phi_kernel(&self) -> BetaKernel {
        BetaKernel {
            kappa: self.kappa,
            reset_prob: self.reset_prob,
            reset_shape: self.reset_shape,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("filter");
        c.at_least("n_phi", self.n_phi, 1)?;
        c.at_least("n_z", self.n_z, 1)?;
        c.product_at_most("n_z", "n_phi × n_z", self.n_phi, self.n_z, MAX_PARTICLES)?;
        // A sanity bound (the paper: W = 5); the window keeps W feature tables of A rows.
        c.count_in("window", self.window, 1, MAX_WINDOW)?;
        c.in_open_closed("rho", self.rho, 0.0, 1.0)?;
        c.in_open_closed("alpha_z", self.alpha_z, 0.0, 1.0)?;
        c.positive("t_phi", self.t_phi)?;
        c.positive("kappa", self.kappa)?;
        c.in_range("reset_prob", self.reset_prob, 0.0, 1.0)?;
        c.positive("reset_shape", self.reset_shape)?;
        c.positive("geo_sigma", self.geo_sigma)?;
        c.in_range("ess_fraction", self.ess_fraction, 0.0, 1.0)?;
        c.in_range("liu_west_a", self.liu_west_a, 0.0, 1.0)?;
        c.in_range("z_injection", self.z_injection, 0.0, 1.0)?;
        c.in_range("z_prior_std", self.z_prior_std, 0.0, crate::human::MAX_Z_WEIGHT)?;
        c.in_range("initial_yield_belief", self.initial_yield_belief, 0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::FilterConfig;

    #[test]
    fn a_particle_count_beyond_usize_runs_in_parallel_instead_of_overflowing() {
        let cfg = FilterConfig {
            n_phi: usize::MAX,
            n_z: 2,
            ..FilterConfig::default()
        };
        assert!(cfg.parallel_likelihoods());
    }
}
