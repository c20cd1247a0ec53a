//! The belief costs of eq. BAIT-adapt (paper §IV-B): eq. cost_infl, eq. cost_tran and the
//! transparent-assertive ablation, and the Belief-Entropy Stackelberg baseline's reward (eq.
//! cost_infl's shape read on b_y, [`BeliefSource::YieldBelief`]), as [`BeliefTerm`]s gated
//! by I_int.

use super::{CostTerm, StepView};
use crate::human::latent::entropy_bits;
use crate::plan::{BeliefWeights, PlannerConfig};

/// eq. cost_infl: C_infl = w_e(1 − H(φ))² + w_d·φ².
#[inline]
pub fn cost_infl(phi: f64, w: BeliefWeights) -> f64 {
    BeliefShape::Influence(w).value(phi)
}

/// eq. cost_tran: C_trust = w_e·H(φ)² + w_d(1 − φ)².
#[inline]
pub fn cost_trust(phi: f64, w: BeliefWeights) -> f64 {
    BeliefShape::Trust(w).value(phi)
}

/// The transparent-assertive ablation (paper §V-C): w_e·H(φ)² + w_d·φ².
#[inline]
pub fn cost_transparent_assertive(phi: f64, w: BeliefWeights) -> f64 {
    BeliefShape::TransparentAssertive(w).value(phi)
}

/// The shape of a belief term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BeliefShape {
    /// eq. cost_infl.
    Influence(BeliefWeights),
    /// eq. cost_tran.
    Trust(BeliefWeights),
    /// The transparent-assertive ablation w_e·H² + w_d·φ².
    TransparentAssertive(BeliefWeights),
    /// The Belief-Entropy Stackelberg baseline's reward: eq. cost_infl's shape, but not one of
    /// eq. BAIT-adapt's arbitrated terms (β leaves it alone).
    EntropyReward(BeliefWeights),
}

impl BeliefShape {
    /// The unweighted value at belief `phi`.
    #[inline]
    pub fn value(&self, phi: f64) -> f64 {
        self.value_given_entropy(phi, entropy_bits(phi))
    }

    /// The unweighted value at belief `phi` whose entropy H(φ) (bits) is `h` (the planner
    /// evaluates H once per step for every term reading the same belief).
    #[inline]
    pub fn value_given_entropy(&self, phi: f64, h: f64) -> f64 {
        match *self {
            BeliefShape::Influence(w) | BeliefShape::EntropyReward(w) => {
                w.w_e * (1.0 - h).powi(2) + w.w_d * phi * phi
            }
            BeliefShape::Trust(w) => w.w_e * h * h + w.w_d * (1.0 - phi).powi(2),
            BeliefShape::TransparentAssertive(w) => w.w_e * h * h + w.w_d * phi * phi,
        }
    }
}

/// Which surrogate belief a belief term reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeliefSource {
    /// φ̂^{t+1}, propagated from the filter's posterior mean (BAIT).
    Phi,
    /// b_y^{t+1}, the geometric moving average alone (Belief-Entropy Stackelberg).
    YieldBelief,
}

/// A belief term `weight · shape(φ^{t+1}) · I_int(s^{t+1})`. With an influence term of weight
/// β and a trust term of weight 1 − β their sum is C_belief of eq. BAIT-adapt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeliefTerm {
    /// The shape.
    pub shape: BeliefShape,
    /// The belief it reads.
    pub source: BeliefSource,
    /// The weight (β or 1 − β for the arbitrated terms, 1 otherwise).
    pub weight: f64,
}

impl BeliefTerm {
    /// The two terms of eq. BAIT-adapt for arbitration `beta`: β·C_infl and (1 − β)·C_trust.
    pub fn arbitrated(cfg: &PlannerConfig, beta: f64) -> Vec<BeliefTerm> {
        vec![
            BeliefTerm {
                shape: BeliefShape::Influence(cfg.influence),
                source: BeliefSource::Phi,
                weight: beta,
            },
            BeliefTerm {
                shape: BeliefShape::Trust(cfg.trust),
                source: BeliefSource::Phi,
                weight: 1.0 - beta,
            },
        ]
    }
}

impl CostTerm for BeliefTerm {
    fn name(&self) -> &'static str {
        match self.shape {
            BeliefShape::Influence(_) => "belief.influence",
            BeliefShape::Trust(_) => "belief.trust",
            BeliefShape::TransparentAssertive(_) => "belief.transparent_assertive",
            BeliefShape::EntropyReward(_) => "belief.entropy",
        }
    }

    #[inline]
    fn cost(&self, st: &StepView<'_>) -> f64 {
        self.cost_given_entropy(st, entropy_bits)
    }
}

impl BeliefTerm {
    /// The belief this term reads at a step.
    #[inline]
    pub fn belief(&self, st: &StepView<'_>) -> f64 {
        match self.source {
            BeliefSource::Phi => st.phi,
            BeliefSource::YieldBelief => st.b_y,
        }
    }

    /// [`CostTerm::cost`] with the belief's entropy taken from `entropy` (called only while
    /// I_int holds, with [`BeliefTerm::belief`]; the planner caches it per step and source).
    #[inline]
    pub fn cost_given_entropy(&self, st: &StepView<'_>, entropy: impl FnOnce(f64) -> f64) -> f64 {
        if !st.interacting {
            return 0.0;
        }
        let phi = self.belief(st);
        self.weight * self.shape.value_given_entropy(phi, entropy(phi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Control, JointState};

    fn w(w_e: f64, w_d: f64) -> BeliefWeights {
        BeliefWeights { w_e, w_d }
    }

    #[test]
    fn belief_costs_match_hand_computation() {
        // H(0.5) = 1 bit.
        assert!((cost_infl(0.5, w(0.8, 0.2)) - 0.2 * 0.25).abs() < 1e-15);
        assert!((cost_trust(0.5, w(0.9, 0.1)) - (0.9 + 0.1 * 0.25)).abs() < 1e-15);
        assert!((cost_transparent_assertive(0.5, w(0.9, 0.1)) - (0.9 + 0.025)).abs() < 1e-15);
        // φ = 0.11: H ≈ 0.499 915 bits.
        let h = entropy_bits(0.11);
        assert!((h - 0.499_915).abs() < 1e-6);
        assert!((cost_infl(0.11, w(0.8, 0.2)) - (0.8 * (1.0 - h).powi(2) + 0.2 * 0.0121)).abs() < 1e-15);
        assert!((cost_trust(0.11, w(0.9, 0.1)) - (0.9 * h * h + 0.1 * 0.89 * 0.89)).abs() < 1e-15);
        // The ends: H → 0.
        assert!((cost_infl(1.0, w(0.8, 0.2)) - 1.0).abs() < 1e-12);
        assert!(cost_trust(1.0, w(0.9, 0.1)).abs() < 1e-12);
        assert!((cost_trust(0.0, w(0.9, 0.1)) - 0.1).abs() < 1e-12);
        assert!((cost_transparent_assertive(1.0, w(0.9, 0.1)) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn belief_terms_are_gated_by_the_interaction_indicator() {
        let cfg = PlannerConfig::default();
        let terms = BeliefTerm::arbitrated(&cfg, 0.25);
        let s = JointState::default();
        let mut view = StepView {
            step: 0,
            before: &s,
            after: &s,
            action: Control::default(),
            prev_action: Control::default(),
            phi: 0.3,
            b_y: 0.9,
            interacting: true,
            terminal: false,
            pursuer: None,
        };
        let total: f64 = terms.iter().map(|t| t.cost(&view)).sum();
        let expect = 0.25 * cost_infl(0.3, cfg.influence) + 0.75 * cost_trust(0.3, cfg.trust);
        assert!((total - expect).abs() < 1e-15, "eq. BAIT-adapt");
        view.interacting = false;
        assert_eq!(terms.iter().map(|t| t.cost(&view)).sum::<f64>(), 0.0);
        // The yield-belief source (the Belief-Entropy Stackelberg baseline) reads b_y.
        view.interacting = true;
        let e = BeliefTerm {
            shape: BeliefShape::EntropyReward(cfg.belief_entropy),
            source: BeliefSource::YieldBelief,
            weight: 1.0,
        };
        assert!((e.cost(&view) - cost_infl(0.9, cfg.belief_entropy)).abs() < 1e-15);
        assert!((e.cost(&view) - cost_infl(0.3, cfg.belief_entropy)).abs() > 0.1);
    }
}
