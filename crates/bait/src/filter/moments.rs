//! The first two moments of the filter's φ layer, propagated without particles: what the
//! planner's deterministic surrogate carries (paper §IV-B: "a noise-free *deterministic
//! surrogate* of the posterior moments").
//!
//! Each step mirrors the filter's own two φ operations:
//! 1. **prediction**, the mixture-Beta kernel φ' ~ (1 − ε)·Beta(κφ, κ(1 − φ)) + ε·Beta(c, c)
//!    (paper §IV-A, prediction step), whose moments are exact: E[φ'] = (1 − ε)·m + ε/2 and
//!    E[φ'²] = (1 − ε)·(E[φ(1 − φ)]/(κ + 1) + E[φ²]) + ε·(c + 1)/(2(2c + 1)), with
//!    E[φ²] = V + m² over the posterior (mean m, variance V);
//! 2. **the geometric channel** of eq. phi_weight_update, the tempered Gaussian likelihood
//!    N(b_y; φ, σ²)^{1/T_φ}, a Gaussian in φ of variance R = T_φ·σ². Fused with a Gaussian
//!    prior of the predicted moments it moves the mean by the gain K = V/(V + R) toward b_y
//!    and leaves the variance (1 − K)·V (the linear-Gaussian update).
//!
//! The surrogate is noise-free, so the action evidence of eq. phi_logll_history (which needs
//! the human's actual actions) and the clamp into (0, 1) are left out, and the Gaussian
//! update is an approximation near the ends of [0, 1]. docs/model.md §7.1.3 measures how the
//! filter's posterior mean actually follows b_y.

use super::FilterConfig;
use crate::human::latent::BetaKernel;

/// Mean and variance of φ under the filter's posterior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiMoments {
    /// φ̂ = E[φ].
    pub mean: f64,
    /// Var[φ], in [0, 1/4].
    pub var: f64,
}

/// The filter's φ kernel and geometric channel, as they act on [`PhiMoments`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiMomentModel {
    kernel: BetaKernel,
    /// Variance R = T_φ·σ² of the tempered geometric likelihood.
    geometric_var: f64,
}

impl PhiMomentModel {
    /// The model of a filter configuration (κ, ε, c, T_φ and the geometric σ).
    pub fn new(filter: &FilterConfig) -> Self {
        Self {
            kernel: BetaKernel {
                kappa: filter.kappa,
                reset_prob: filter.reset_prob,
                reset_shape: filter.reset_shape,
            },
            geometric_var: filter.t_phi * filter.geo_sigma * filter.geo_sigma,
        }
    }

    /// The moments after the prediction step's mixture-Beta kernel (exact).
    pub fn predict(&self, m: PhiMoments) -> PhiMoments {
        let BetaKernel {
            kappa,
            reset_prob: eps,
            reset_shape: c,
        } = self.kernel;
        let second = m.var + m.mean * m.mean;
        // E[φ(1 − φ)] = m − E[φ²] ≥ 0 for any law on [0, 1].
        let spread = (m.mean - second).max(0.0) / (kappa + 1.0);
        let reset_second = (c + 1.0) / (2.0 * (2.0 * c + 1.0));
        let mean = (1.0 - eps) * m.mean + eps * 0.5;
        let next_second = (1.0 - eps) * (spread + second) + eps * reset_second;
        PhiMoments {
            mean,
            var: (next_second - mean * mean).clamp(0.0, 0.25),
        }
    }

    /// The gain K = V/(V + R) of the geometric channel at prior variance V.
    pub fn gain(&self, var: f64) -> f64 {
        var / (var + self.geometric_var)
    }

    /// The moments after the geometric channel has fused the yield belief `b_y`.
    pub fn fuse(&self, prior: PhiMoments, b_y: f64) -> PhiMoments {
        let k = self.gain(prior.var);
        PhiMoments {
            mean: prior.mean + k * (b_y - prior.mean),
            var: (1.0 - k) * prior.var,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn model() -> PhiMomentModel {
        PhiMomentModel::new(&FilterConfig::default())
    }

    /// The predicted moments are those of the filter's own kernel: a Monte Carlo of
    /// `BetaKernel::sample` on a spread population agrees to its sampling error.
    #[test]
    fn predicted_moments_match_the_filters_kernel() {
        let cfg = FilterConfig::default();
        let kernel = BetaKernel {
            kappa: cfg.kappa,
            reset_prob: cfg.reset_prob,
            reset_shape: cfg.reset_shape,
        };
        let mut rng = StdRng::seed_from_u64(7);
        let n = 400_000;
        // A population with mean 0.8 and a visible spread: φ = 0.7, 0.8, 0.9 in equal shares.
        let start: Vec<f64> = (0..n).map(|i| 0.7 + 0.1 * (i % 3) as f64).collect();
        let m0 = start.iter().sum::<f64>() / n as f64;
        let v0 = start.iter().map(|p| (p - m0).powi(2)).sum::<f64>() / n as f64;
        let next: Vec<f64> = start.iter().map(|&p| kernel.sample(p, &mut rng)).collect();
        let m1 = next.iter().sum::<f64>() / n as f64;
        let v1 = next.iter().map(|p| (p - m1).powi(2)).sum::<f64>() / n as f64;
        let want = model().predict(PhiMoments { mean: m0, var: v0 });
        // Standard errors: sd/√n ≈ 1.8e-4 for the mean, ≈ 2e-5 for the variance.
        assert!((want.mean - m1).abs() < 1e-3, "{} vs {m1}", want.mean);
        assert!((want.var - v1).abs() < 1.5e-4, "{} vs {v1}", want.var);
        // The kernel both pulls the mean toward 1/2 (ε) and widens the population.
        assert!(want.mean < m0 && want.var > v0);
    }

    /// The fusion is the exact posterior of a Gaussian prior and the tempered Gaussian
    /// likelihood: importance weights on a fine grid give the same mean and variance.
    #[test]
    fn fusion_is_the_gaussian_posterior_of_the_geometric_channel() {
        let cfg = FilterConfig::default();
        let prior = PhiMoments { mean: 0.6, var: 0.02 };
        let b_y = 0.9;
        let (mut w, mut wm, mut wv) = (0.0, 0.0, 0.0);
        for i in -20_000..=20_000 {
            // ±1 around the mean: seven prior standard deviations.
            let phi = prior.mean + i as f64 * 5e-5;
            let log_prior = -(phi - prior.mean).powi(2) / (2.0 * prior.var);
            let log_lik = -(b_y - phi).powi(2) / (2.0 * cfg.geo_sigma * cfg.geo_sigma) / cfg.t_phi;
            let wi = (log_prior + log_lik).exp();
            w += wi;
            wm += wi * phi;
            wv += wi * phi * phi;
        }
        let (mean, var) = (wm / w, wv / w - (wm / w).powi(2));
        let got = model().fuse(prior, b_y);
        assert!((got.mean - mean).abs() < 1e-6, "{} vs {mean}", got.mean);
        assert!((got.var - var).abs() < 1e-6, "{} vs {var}", got.var);
        // Default T_φ = 3, σ = 0.1: R = 0.03, so K = 0.02 / 0.05.
        assert!((model().gain(0.02) - 0.4).abs() < 1e-12);
    }

    /// Without spread there is nothing to move: a point mass stays put under the fusion, and
    /// the kernel alone gives it spread again.
    #[test]
    fn a_point_mass_needs_the_kernel_to_move() {
        let m = model();
        let point = PhiMoments { mean: 0.5, var: 0.0 };
        assert_eq!(m.fuse(point, 1.0), point);
        let predicted = m.predict(point);
        assert!(predicted.var > 0.0);
        assert!(m.fuse(predicted, 1.0).mean > 0.5);
    }
}
