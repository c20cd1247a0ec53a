//! The first two moments of the filter's φ layer, propagated without particles: what the
//! planner's deterministic surrogate carries (paper §IV-B: "a noise-free *deterministic
//! surrogate* of the posterior moments").
//!
//! Each step mirrors the filter's own two φ operations:
//! 1. **prediction**, the mixture-Beta kernel φ' ~ (1 − ε)·Beta(κφ, κ(1 − φ)) + ε·Beta(c, c)
//!    (paper §IV-A, prediction step). Its two components have exact moments: the drift
//!    component mean m and variance V + E[φ(1 − φ)]/(κ + 1), with E[φ(1 − φ)] = m − V − m² over
//!    the posterior (mean m, variance V); the reset component mean 1/2 and variance
//!    1/(4(2c + 1)).
//! 2. **the geometric channel** of eq. phi_weight_update, the tempered Gaussian likelihood
//!    N(b_y; φ, σ²)^{1/T_φ}, a Gaussian in φ of variance R = T_φ·σ². Each component, taken as a
//!    Gaussian of its moments, takes the linear-Gaussian update (its mean moves by the gain
//!    V_i/(V_i + R) toward b_y, its variance shrinks by 1 − gain), and the components are
//!    reweighted by how well each predicted b_y, N(b_y; m_i, V_i + R) (a Gaussian-sum
//!    update). The result is collapsed to its mean and variance.
//!
//! Keeping the reset component apart matters near the ends of [0, 1]. Its few wide particles
//! would inflate a single Gaussian's variance, and with it the gain, by a factor of three for a
//! population near φ = 0.93 that sees b_y fall. The particle filter gives those particles almost
//! no weight (the `*_matches_the_particles` test below). The surrogate is noise-free, so the
//! action evidence of eq. phi_logll_history (which needs the human's actual actions) and the
//! clamp into (0, 1) are left out. docs/model.md §7.1.3 measures how the filter's posterior mean
//! actually follows b_y.

use super::FilterConfig;
use crate::human::latent::BetaKernel;

/// Mean and variance of φ under the filter's posterior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiMoments {
    /// φ̂ = E\[φ\].
    pub mean: f64,
    /// Var\[φ\], in [0, 1/4].
    pub var: f64,
}

/// The filter's φ kernel and geometric channel, as they act on [`PhiMoments`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiMomentModel {
    kernel: BetaKernel,
    /// The reset component Beta(c, c): mean 1/2, variance 1/(4(2c + 1)).
    reset: PhiMoments,
    /// ln(1 − ε) and ln ε, the components' log weights.
    log_weights: [f64; 2],
    /// Variance R = T_φ·σ² of the tempered geometric likelihood.
    geometric_var: f64,
    /// ln(V_reset + R): the reset component's predictive variance does not depend on the
    /// posterior, so its logarithm is taken once.
    reset_log_var: f64,
}

impl PhiMomentModel {
    /// The model of a filter configuration (κ, ε, c, T_φ and the geometric σ).
    pub fn new(filter: &FilterConfig) -> Self {
        let kernel = filter.phi_kernel();
        let reset = PhiMoments {
            mean: 0.5,
            var: 1.0 / (4.0 * (2.0 * kernel.reset_shape + 1.0)),
        };
        let geometric_var = filter.t_phi * filter.geo_sigma * filter.geo_sigma;
        Self {
            kernel,
            reset,
            log_weights: [(1.0 - kernel.reset_prob).ln(), kernel.reset_prob.ln()],
            geometric_var,
            reset_log_var: (reset.var + geometric_var).ln(),
        }
    }

    /// The kernel's two components after one prediction step, with their weights 1 − ε and
    /// ε: the drift component Beta(κφ, κ(1 − φ)) and the reset component Beta(c, c).
    fn components(&self, m: PhiMoments) -> [(f64, PhiMoments); 2] {
        let eps = self.kernel.reset_prob;
        // E[φ(1 − φ)] = m − V − m² ≥ 0 for any law on [0, 1].
        let spread = (m.mean - m.var - m.mean * m.mean).max(0.0) / (self.kernel.kappa + 1.0);
        [
            (
                1.0 - eps,
                PhiMoments {
                    mean: m.mean,
                    var: m.var + spread,
                },
            ),
            (eps, self.reset),
        ]
    }

    /// The moments after the prediction step's mixture-Beta kernel (exact).
    pub fn predict(&self, m: PhiMoments) -> PhiMoments {
        collapse(self.components(m))
    }

    /// The moments after the prediction step and the geometric channel's fusion of the yield
    /// belief `b_y` (the Gaussian-sum update of the module docs).
    pub fn predict_and_fuse(&self, m: PhiMoments, b_y: f64) -> PhiMoments {
        let r = self.geometric_var;
        let parts = self.components(m);
        let fused = crate::lanes::from_fn::<_, 2>(|i| {
            let c = parts[i].1;
            let s = c.var + r;
            let gain = c.var / s;
            let posterior = PhiMoments {
                mean: c.mean + gain * (b_y - c.mean),
                var: (1.0 - gain) * c.var,
            };
            // log of w · N(b_y; m_i, V_i + R), up to the common constant (component 1 is
            // the reset component, whose ln(V + R) is kept).
            let d = b_y - c.mean;
            let log_var = if i == 1 { self.reset_log_var } else { s.ln() };
            (self.log_weights[i] - 0.5 * (d * d / s + log_var), posterior)
        });
        let top = fused[0].0.max(fused[1].0);
        // The larger log weight's exp(0) = 1 exactly, so only the other is exponentiated.
        collapse(crate::lanes::map(&fused, |(lw, c)| {
            (if lw == top { 1.0 } else { (lw - top).exp() }, c)
        }))
    }
}

/// The mean and variance of a two-component mixture with weights `w` (not necessarily
/// normalised), the variance clamped into [0, 1/4].
fn collapse(parts: [(f64, PhiMoments); 2]) -> PhiMoments {
    let total = parts[0].0 + parts[1].0;
    let mean = parts.iter().map(|(w, c)| w * c.mean).sum::<f64>() / total;
    let second = parts
        .iter()
        .map(|(w, c)| w * (c.var + c.mean * c.mean))
        .sum::<f64>()
        / total;
    PhiMoments {
        mean,
        var: (second - mean * mean).clamp(0.0, 0.25),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::human::latent::clamp_phi;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn model() -> PhiMomentModel {
        PhiMomentModel::new(&FilterConfig::default())
    }

    /// The filter's weight factor of the geometric channel, exp(log N(b_y; φ, σ²) / T_φ)
    /// (eq. phi_weight_update), with the filter's own log-density.
    fn geometric_weight(cfg: &FilterConfig, b_y: f64, phi: f64) -> f64 {
        (crate::filter::weights::log_normal_pdf(b_y, phi, cfg.geo_sigma) / cfg.t_phi).exp()
    }

    /// The predicted moments are those of the filter's own kernel: a Monte Carlo of
    /// `BetaKernel::sample` on a spread population agrees to its sampling error.
    #[test]
    fn predicted_moments_match_the_filters_kernel() {
        let cfg = FilterConfig::default();
        let kernel = cfg.phi_kernel();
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

    /// The fusion is the exact posterior of the two-component Gaussian prior (the kernel's
    /// components, each a Gaussian of its moments) and the tempered geometric likelihood:
    /// importance weights on a fine grid give the same mean and variance.
    #[test]
    fn fusion_is_the_gaussian_sum_posterior_of_the_geometric_channel() {
        let cfg = FilterConfig::default();
        let m = model();
        let start = PhiMoments { mean: 0.6, var: 0.02 };
        let parts = m.components(start);
        let b_y = 0.9;
        let (mut w, mut wm, mut wv) = (0.0, 0.0, 0.0);
        for i in -40_000..=40_000 {
            let phi = 0.5 + i as f64 * 5e-5; // [−1.5, 2.5]: far past every component's tails
            let prior: f64 = parts
                .iter()
                .map(|(pi, c)| pi * (-(phi - c.mean).powi(2) / (2.0 * c.var)).exp() / c.var.sqrt())
                .sum();
            let lik = geometric_weight(&cfg, b_y, phi);
            w += prior * lik;
            wm += prior * lik * phi;
            wv += prior * lik * phi * phi;
        }
        let (mean, var) = (wm / w, wv / w - (wm / w).powi(2));
        let got = m.predict_and_fuse(start, b_y);
        assert!((got.mean - mean).abs() < 1e-6, "{} vs {mean}", got.mean);
        assert!((got.var - var).abs() < 1e-6, "{} vs {var}", got.var);
    }

    /// How far the filter's φ layer (20 particles through `BetaKernel::sample`, reweighted by
    /// the tempered geometric likelihood of eq. phi_weight_update) moves its mean toward b_y,
    /// against the model, over many populations. The returned pair is (particles, model), as
    /// gains: the mean move over the mean distance b_y − φ̂.
    fn gains(mean: f64, sd: f64, offset: f64) -> (f64, f64) {
        let cfg = FilterConfig::default();
        let kernel = cfg.phi_kernel();
        let m = model();
        let mut rng = StdRng::seed_from_u64(11);
        let (mut particles, mut modelled, mut distance) = (0.0, 0.0, 0.0);
        for _ in 0..4000 {
            let start: Vec<f64> = (0..cfg.n_phi)
                .map(|_| clamp_phi(mean + sd * rng.sample::<f64, _>(rand_distr::StandardNormal)))
                .collect();
            let m0 = start.iter().sum::<f64>() / start.len() as f64;
            let v0 = start.iter().map(|p| (p - m0).powi(2)).sum::<f64>() / start.len() as f64;
            let b_y = m0 + offset;
            let next: Vec<f64> = start.iter().map(|&p| kernel.sample(p, &mut rng)).collect();
            let w: Vec<f64> = next.iter().map(|&p| geometric_weight(&cfg, b_y, p)).collect();
            let total: f64 = w.iter().sum();
            particles += next.iter().zip(&w).map(|(p, w)| p * w).sum::<f64>() / total - m0;
            modelled += m.predict_and_fuse(PhiMoments { mean: m0, var: v0 }, b_y).mean - m0;
            distance += offset;
        }
        (particles / distance, modelled / distance)
    }

    /// The model follows b_y at the particle filter's own gain, in the middle of [0, 1] and
    /// near its top. Near the top, with b_y below φ̂ (what a merge does to a robot read as
    /// yielding), one Gaussian of the kernel's collapsed moments would move three times as
    /// far as the particles; the Gaussian sum does not.
    #[test]
    fn the_gain_toward_b_y_matches_the_particles() {
        for (mean, sd, offset) in [
            (0.6, 0.12, 0.05),
            (0.6, 0.12, -0.1),
            (0.93, 0.04, 0.05),
            (0.93, 0.04, -0.1),
        ] {
            let (particles, modelled) = gains(mean, sd, offset);
            assert!(
                (particles - modelled).abs() < 0.06,
                "φ̂ {mean}, b_y − φ̂ = {offset}: particles {particles:.3}, model {modelled:.3}"
            );
        }
        // The single-Gaussian gain at the top, for contrast: V/(V + R) of the collapsed moments.
        let m = model();
        let top = m.predict(PhiMoments {
            mean: 0.93,
            var: 0.04 * 0.04,
        });
        let single = top.var / (top.var + m.geometric_var);
        let (particles, _) = gains(0.93, 0.04, -0.1);
        assert!(
            single > 2.5 * particles,
            "single {single:.3}, particles {particles:.3}"
        );
    }

    /// Without spread the fusion has nothing to move; the kernel's step gives the spread, so
    /// a point mass moves toward b_y all the same.
    #[test]
    fn a_point_mass_moves_by_the_kernels_spread() {
        let m = model();
        let point = PhiMoments { mean: 0.5, var: 0.0 };
        assert!(m.predict(point).var > 0.0);
        let moved = m.predict_and_fuse(point, 1.0);
        assert!(moved.mean > 0.5 && moved.mean < 1.0);
    }
}
