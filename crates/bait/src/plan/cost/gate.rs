//! The CVaR gate of eq. task_constraint: M·𝟙[μ + η_r·σ > τ] on a rollout's task costs.

use crate::plan::CvarConfig;

/// The CVaR gate of eq. task_constraint: M·𝟙[μ + η_r·σ > τ] on a rollout's task costs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvarGate {
    /// Risk aversion η_r.
    pub eta_r: f64,
    /// Threshold τ.
    pub tau: f64,
    /// Penalty M.
    pub penalty: f64,
}

/// The gate's reading of one rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Risk {
    /// μ: mean task cost per step.
    pub mean: f64,
    /// σ: population standard deviation of the per-step task cost.
    pub std: f64,
    /// μ + η_r·σ (+∞ if not finite).
    pub value: f64,
    /// Whether the rollout is gated (value > τ).
    pub gated: bool,
}

impl CvarGate {
    /// The gate of a configuration.
    pub fn new(cfg: &CvarConfig) -> Self {
        Self {
            eta_r: cfg.eta_r,
            tau: cfg.tau,
            penalty: cfg.penalty,
        }
    }

    /// Reads the per-step task costs of one rollout.
    pub fn risk(&self, task: &[f64]) -> Risk {
        let n = task.len() as f64;
        let mean = task.iter().sum::<f64>() / n;
        let var = task.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / n;
        let std = var.sqrt();
        let value = mean + self.eta_r * std;
        if !value.is_finite() {
            // A non-finite step cost (+∞ from a registered term, NaN from a broken state) gates
            // the rollout; its reading is +∞ throughout, never NaN.
            return Risk {
                mean: f64::INFINITY,
                std: f64::INFINITY,
                value: f64::INFINITY,
                gated: true,
            };
        }
        Risk {
            mean,
            std,
            value,
            gated: value > self.tau,
        }
    }

    /// The penalty the gate adds to a rollout's objective.
    #[inline]
    pub fn penalty_of(&self, risk: &Risk) -> f64 {
        if risk.gated {
            self.penalty
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cvar_gate_matches_hand_computation() {
        let g = CvarGate {
            eta_r: 1.0,
            tau: 2.5,
            penalty: 1e9,
        };
        // [1, 1, 1, 1, 1]: μ = 1, σ = 0.
        let r = g.risk(&[1.0; 5]);
        assert_eq!((r.mean, r.std, r.gated), (1.0, 0.0, false));
        // [0, 0, 0, 0, 5]: μ = 1, σ = 2 → 3 > 2.5.
        let r = g.risk(&[0.0, 0.0, 0.0, 0.0, 5.0]);
        assert!((r.mean - 1.0).abs() < 1e-15 && (r.std - 2.0).abs() < 1e-15);
        assert!(r.gated);
        assert_eq!(g.penalty_of(&r), 1e9);
        let r = g.risk(&[2.5; 5]);
        assert!(!r.gated, "exactly τ is not above τ");
        assert!(g.risk(&[f64::NAN; 5]).gated);
        let r = g.risk(&[0.0, f64::INFINITY, 1.0, 0.0, 0.0]);
        assert_eq!(
            (r.mean, r.std, r.value, r.gated),
            (f64::INFINITY, f64::INFINITY, f64::INFINITY, true)
        );
        assert!(!g.risk(&[f64::NAN; 5]).std.is_nan());
    }
}
