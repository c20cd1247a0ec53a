//! The human's latent dynamics as the robot models them: Bernoulli entropy, the strategy
//! attractor z_tgt(φ), the OU step (eq. z_ou), the mixture-Beta φ kernel, the geometric yield
//! target y^t and its moving average b_y (eq. belief_proxy).

use super::policy::exp_branchless;
use rand::Rng;
use rand_distr::{Beta, Distribution};

/// φ is kept inside [PHI_EPS, 1 − PHI_EPS] so that logs and Beta parameters stay finite.
pub const PHI_EPS: f64 = 1e-6;

/// Clamps a belief into the open unit interval.
#[inline]
pub fn clamp_phi(phi: f64) -> f64 {
    if phi.is_nan() {
        0.5
    } else {
        phi.clamp(PHI_EPS, 1.0 - PHI_EPS)
    }
}

/// Bernoulli entropy H(φ) in bits (1 at φ = 0.5, 0 at φ ∈ {0, 1}).
#[inline]
pub fn entropy_bits(phi: f64) -> f64 {
    let h = |p: f64| if p <= 0.0 { 0.0 } else { -p * p.log2() };
    h(phi) + h(1.0 - phi)
}

/// z_tgt(φ) = (1 − φ)·z_cons + φ·z_aggr on the two adapted dimensions.
#[inline]
pub fn z_target(phi: f64, z_cons: [f64; 2], z_aggr: [f64; 2]) -> [f64; 2] {
    [
        (1.0 - phi) * z_cons[0] + phi * z_aggr[0],
        (1.0 - phi) * z_cons[1] + phi * z_aggr[1],
    ]
}

/// eq. z_ou: z + α_ou·(z_tgt − z) + σ_z·ξ, with ξ given (pass zeros for the noise-free step).
#[inline]
pub fn ou_step(z: [f64; 2], target: [f64; 2], alpha_ou: f64, sigma_z: f64, xi: [f64; 2]) -> [f64; 2] {
    [
        z[0] + alpha_ou * (target[0] - z[0]) + sigma_z * xi[0],
        z[1] + alpha_ou * (target[1] - z[1]) + sigma_z * xi[1],
    ]
}

/// The strategy side of the human model shared by the filter, the planner's surrogate and
/// the simulated human: the prototypes of z_tgt(φ), the fixed weights and the OU step
/// (eq. z_ou).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrategyModel {
    /// Conservative prototype (z_progress, z_safety).
    pub z_cons: [f64; 2],
    /// Aggressive prototype (z_progress, z_safety).
    pub z_aggr: [f64; 2],
    /// Fixed weights of the lane, heading and steering features.
    pub z_fixed: [f64; 3],
    /// Mean-reversion rate α_ou.
    pub alpha_ou: f64,
    /// OU noise σ_z.
    pub sigma_z: f64,
}

impl StrategyModel {
    /// The strategy model of a human model configuration.
    pub fn from_config(cfg: &super::HumanModelConfig) -> Self {
        Self {
            z_cons: cfg.z_cons,
            z_aggr: cfg.z_aggr,
            z_fixed: cfg.z_fixed,
            alpha_ou: cfg.alpha_ou,
            sigma_z: cfg.sigma_z,
        }
    }

    /// z_tgt(φ) of these prototypes.
    #[inline]
    pub fn target(&self, phi: f64) -> [f64; 2] {
        z_target(phi, self.z_cons, self.z_aggr)
    }
}

/// Parameters of the mixture-Beta φ kernel (paper §IV-A, prediction step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BetaKernel {
    /// Concentration κ.
    pub kappa: f64,
    /// Reset probability ε.
    pub reset_prob: f64,
    /// Reset shape c of Beta(c, c).
    pub reset_shape: f64,
}

impl BetaKernel {
    /// φ' ~ (1 − ε)·Beta(κφ, κ(1 − φ)) + ε·Beta(c, c), clamped into (0, 1).
    pub fn sample<R: Rng + ?Sized>(&self, phi: f64, rng: &mut R) -> f64 {
        let phi = clamp_phi(phi);
        let (a, b) = if rng.random::<f64>() < self.reset_prob {
            (self.reset_shape, self.reset_shape)
        } else {
            (self.kappa * phi, self.kappa * (1.0 - phi))
        };
        // Both shapes are > 0 and finite because φ is clamped and κ, c are validated > 0.
        let draw = Beta::new(a, b).map(|d| d.sample(rng)).unwrap_or(phi);
        clamp_phi(draw)
    }
}

/// Parameters of the geometric yield target y^t = σ(k_g·(g − g₀) + k_c·ġ + k_r·(r − r₀)),
/// g the lateral gap, ġ its rate (opening > 0), r the robot's longitudinal lead x_R − x_H.
/// The lead term (k_r = 0 by default) lets a merge that leaves the human room read as
/// accommodating (see docs/model.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YieldProxy {
    /// Gap midpoint g₀ (m).
    pub gap0: f64,
    /// Gap gain k_g (1/m).
    pub k_gap: f64,
    /// Gap-rate gain k_c (s/m).
    pub k_rate: f64,
    /// Lead gain k_r (1/m).
    pub k_lead: f64,
    /// Lead midpoint r₀ (m).
    pub lead0: f64,
    /// Smoothing rate α_φ of eq. belief_proxy.
    pub alpha: f64,
}

impl YieldProxy {
    /// The proxy of a human model (g₀, k_g, k_c, α_φ).
    pub fn from_config(cfg: &super::HumanModelConfig) -> Self {
        Self {
            gap0: cfg.yield_gap0,
            k_gap: cfg.yield_k_gap,
            k_rate: cfg.yield_k_rate,
            k_lead: cfg.yield_k_lead,
            lead0: cfg.yield_lead0,
            alpha: cfg.alpha_phi,
        }
    }

    /// Instantaneous yield target from the lateral gap g, its rate ġ (opening > 0) and the
    /// robot's longitudinal lead r.
    #[inline]
    pub fn target(&self, gap: f64, gap_rate: f64, lead: f64) -> f64 {
        sigmoid(self.k_gap * (gap - self.gap0) + self.k_rate * gap_rate + self.k_lead * (lead - self.lead0))
    }

    /// The yield target of the step `prev → now` of length `dt`: the gap, lead and gap rate
    /// of `now`.
    #[inline]
    pub fn observe(&self, prev: &crate::sim::JointState, now: &crate::sim::JointState, dt: f64) -> f64 {
        let gap = now.lateral_gap();
        self.target(gap, (gap - prev.lateral_gap()) / dt, now.robot.x - now.human.x)
    }

    /// eq. belief_proxy: b ← (1 − α_φ)·b + α_φ·y.
    #[inline]
    pub fn smooth(&self, b: f64, y: f64) -> f64 {
        (1.0 - self.alpha) * b + self.alpha * y
    }
}

/// The logistic function, with the branch-free [`exp_branchless`] (within 2 ulp of the
/// library `exp`; the surrogate evaluates it on every rollout step): 1/(1 + e^−x) for x ≥ 0,
/// e^x/(1 + e^x) below. One exponential of −|x| serves both, and both quotients are evaluated
/// and one selected, so a loop over lanes vectorises.
#[inline(always)]
pub fn sigmoid(x: f64) -> f64 {
    let e = exp_branchless(-x.abs());
    let pos = 1.0 / (1.0 + e);
    let neg = e / (1.0 + e);
    if x >= 0.0 {
        pos
    } else {
        neg
    }
}

/// Cubic smoothstep of `t` clamped to [0, 1].
#[inline]
pub fn smoothstep(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn entropy_is_one_bit_at_half_and_zero_at_ends() {
        assert!((entropy_bits(0.5) - 1.0).abs() < 1e-15);
        assert_eq!(entropy_bits(0.0), 0.0);
        assert_eq!(entropy_bits(1.0), 0.0);
        // H(0.11) ≈ 0.4999 bits.
        assert!((entropy_bits(0.11) - 0.499_915).abs() < 1e-5);
    }

    proptest! {
        #[test]
        fn entropy_is_symmetric_and_bounded(p in 0.0f64..=1.0) {
            let h = entropy_bits(p);
            prop_assert!((h - entropy_bits(1.0 - p)).abs() < 1e-12);
            prop_assert!((0.0..=1.0 + 1e-12).contains(&h));
        }

        #[test]
        fn beta_kernel_keeps_phi_inside_the_unit_interval(phi in -0.5f64..1.5, seed in any::<u64>()) {
            let k = BetaKernel { kappa: 50.0, reset_prob: 0.02, reset_shape: 1.0 };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..20 {
                let next = k.sample(phi, &mut rng);
                prop_assert!(next > 0.0 && next < 1.0, "{next}");
            }
        }
    }

    #[test]
    fn beta_kernel_drift_is_centred_on_phi() {
        let k = BetaKernel {
            kappa: 50.0,
            reset_prob: 0.0,
            reset_shape: 1.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let mean: f64 = (0..n).map(|_| k.sample(0.3, &mut rng)).sum::<f64>() / n as f64;
        assert!((mean - 0.3).abs() < 0.005, "{mean}");
    }

    #[test]
    fn z_target_interpolates_prototypes() {
        let cons = [0.2, 1.0];
        let aggr = [1.0, 0.5];
        assert_eq!(z_target(0.0, cons, aggr), cons);
        assert_eq!(z_target(1.0, cons, aggr), aggr);
        let mid = z_target(0.5, cons, aggr);
        assert!((mid[0] - 0.6).abs() < 1e-12 && (mid[1] - 0.75).abs() < 1e-12);
    }

    #[test]
    fn ou_step_moves_halfway_without_noise() {
        let z = ou_step([0.0, 1.0], [1.0, 0.0], 0.5, 0.1, [0.0, 0.0]);
        assert_eq!(z, [0.5, 0.5]);
    }

    #[test]
    fn yield_target_reads_closing_as_assertive() {
        let y = YieldProxy {
            gap0: 5.0,
            k_gap: 1.0,
            k_rate: 2.0,
            k_lead: 0.5,
            lead0: 13.0,
            alpha: 0.25,
        };
        assert!((y.target(5.0, 0.0, 13.0) - 0.5).abs() < 1e-12);
        assert!(y.target(10.0, 0.0, 13.0) > 0.99);
        assert!(y.target(5.0, -1.0, 13.0) < 0.2, "closing fast reads as assertive");
        assert!(
            (y.target(0.0, 0.0, 23.0) - 0.5).abs() < 1e-12,
            "room offsets a close merge"
        );
        assert_eq!(y.smooth(0.5, 1.0), 0.625);
    }
}
