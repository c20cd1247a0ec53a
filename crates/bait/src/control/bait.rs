//! The BAIT controllers (paper §IV-B, §V-B; SPEC §6): the belief-aware MPPI planner with the
//! arbitrated belief cost of eq. BAIT-adapt, in four modes.
//!
//! - `bait-trust`: β = 0 (eq. cost_tran only);
//! - `bait-infl`: β = 1 (eq. cost_infl only);
//! - `bait-adapt`: β ∈ {0, 1} chosen between episodes by the [`AdaptArbiter`] — β = 1 if the
//!   merge success rate over the last `window` episodes is below `min_success_rate` or φ̂ at
//!   the end of the episode exceeds `phi_threshold`; β = 0 once both conditions clear;
//!   starts at `initial_beta`;
//! - `transparent-assertive`: the ablation of paper §V-C, belief cost w_e·H(φ̂)² + w_d·φ̂².
//!
//! Every mode rolls the filter's posterior forward with the expected Boltzmann human
//! ([`HumanPredictor::ExpectedBoltzmann`], η of the human model) and shares the task cost and
//! CVaR gate with the baselines.

use super::{BaitAdaptConfig, Controller, Observation};
use crate::config::Config;
use crate::filter::Posterior;
use crate::plan::{BeliefShape, BeliefSource, BeliefTerm, HumanPredictor, PlanDiagnostics, Planner};
use crate::rng::StreamRng;
use crate::sim::{Control, EpisodeOutcome};
use std::collections::VecDeque;

/// β of pure trust (`bait-trust`; eq. BAIT-adapt) *\[paper\]*.
pub const TRUST_BETA: f64 = 0.0;
/// β of pure influence (`bait-infl`; eq. BAIT-adapt) *\[paper\]*.
pub const INFLUENCE_BETA: f64 = 1.0;

/// Which BAIT variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaitMode {
    /// β = 0.
    Trust,
    /// β = 1.
    Influence,
    /// β switched between episodes by the [`AdaptArbiter`].
    Adapt,
    /// The transparent-assertive ablation (no β).
    TransparentAssertive,
}

/// The episode-level β arbiter of `bait-adapt` (paper §V-B, Baselines).
///
/// With fewer than `window` finished episodes the success rate is taken over the episodes
/// played so far *\[ours\]*.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptArbiter {
    cfg: BaitAdaptConfig,
    history: VecDeque<bool>,
    beta: f64,
}

impl AdaptArbiter {
    /// A fresh arbiter at β = `initial_beta`.
    pub fn new(cfg: &BaitAdaptConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            history: VecDeque::with_capacity(cfg.window + 1),
            beta: cfg.initial_beta,
        }
    }

    /// β in force.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Merge success rate over the remembered episodes (None before the first episode).
    pub fn success_rate(&self) -> Option<f64> {
        if self.history.is_empty() {
            None
        } else {
            Some(self.history.iter().filter(|&&m| m).count() as f64 / self.history.len() as f64)
        }
    }

    /// Records an episode (merge success, φ̂ at its end) and returns the new β.
    pub fn record(&mut self, merged: bool, phi_end: f64) -> f64 {
        self.history.push_back(merged);
        while self.history.len() > self.cfg.window {
            self.history.pop_front();
        }
        let failing = self.success_rate().is_some_and(|r| r < self.cfg.min_success_rate);
        let exploitable = phi_end > self.cfg.phi_threshold;
        self.beta = if failing || exploitable {
            INFLUENCE_BETA
        } else {
            TRUST_BETA
        };
        self.beta
    }
}

/// A BAIT controller: belief-aware MPPI with the belief cost of its mode.
#[derive(Debug)]
pub struct Bait {
    mode: BaitMode,
    planner: Planner,
    rng: StreamRng,
    arbiter: Option<AdaptArbiter>,
}

impl Bait {
    /// The controller of `mode` for one trial, drawing its noise from `rng`.
    pub fn new(mode: BaitMode, cfg: &Config, rng: StreamRng) -> Self {
        let p = &cfg.planner;
        let arbiter = (mode == BaitMode::Adapt).then(|| AdaptArbiter::new(&cfg.controllers.bait_adapt));
        let belief = match mode {
            BaitMode::Trust => BeliefTerm::arbitrated(p, TRUST_BETA),
            BaitMode::Influence => BeliefTerm::arbitrated(p, INFLUENCE_BETA),
            BaitMode::Adapt => BeliefTerm::arbitrated(p, cfg.controllers.bait_adapt.initial_beta),
            BaitMode::TransparentAssertive => vec![BeliefTerm {
                shape: BeliefShape::TransparentAssertive(p.transparent_assertive),
                source: BeliefSource::Phi,
                weight: 1.0,
            }],
        };
        let predictor = HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta };
        Self {
            mode,
            planner: Planner::new(
                &cfg.planner,
                &cfg.world,
                &cfg.human,
                &cfg.filter,
                predictor,
                belief,
            ),
            rng,
            arbiter,
        }
    }

    /// The mode.
    pub fn mode(&self) -> BaitMode {
        self.mode
    }

    /// The planner (for inspection).
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The planner, to register a cost term ([`Planner::register_term`]).
    pub fn planner_mut(&mut self) -> &mut Planner {
        &mut self.planner
    }

    /// The arbiter of `bait-adapt`.
    pub fn arbiter(&self) -> Option<&AdaptArbiter> {
        self.arbiter.as_ref()
    }
}

impl Controller for Bait {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        if obs.step == 0 {
            // The physical state has just reset: a warm start from the last episode is stale.
            self.planner.reset();
        }
        self.planner
            .plan(obs.state, obs.robot_prev, obs.posterior, &mut self.rng)
    }

    fn plan(&self) -> &[Control] {
        self.planner.mppi.nominal()
    }

    fn end_episode(&mut self, outcome: &EpisodeOutcome, posterior: &Posterior) {
        if let Some(arbiter) = &mut self.arbiter {
            let beta = arbiter.record(outcome.merged, posterior.phi);
            self.planner.objective.set_beta(beta);
        }
    }

    fn beta(&self) -> Option<f64> {
        match self.mode {
            BaitMode::Trust => Some(TRUST_BETA),
            BaitMode::Influence => Some(INFLUENCE_BETA),
            BaitMode::Adapt => self.arbiter.as_ref().map(AdaptArbiter::beta),
            BaitMode::TransparentAssertive => None,
        }
    }

    fn begin_episode(&mut self) {
        self.planner.reset();
    }

    fn diagnostics(&self) -> Option<&PlanDiagnostics> {
        Some(self.planner.mppi.diagnostics())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arbiter_switches_to_influence_on_failure_or_exploitable_belief_and_back() {
        let mut a = AdaptArbiter::new(&BaitAdaptConfig::default());
        assert_eq!(a.beta(), 0.0);
        assert_eq!(a.record(true, 0.5), 0.0, "1/1 merged, φ̂ low");
        assert_eq!(a.record(true, 0.75), 1.0, "φ̂ > 0.7");
        assert_eq!(a.record(true, 0.5), 0.0, "both clear");
        assert_eq!(a.record(false, 0.5), 0.0, "3/4 = 0.75");
        assert_eq!(a.record(false, 0.5), 0.0, "3/5 = 0.6 is not below 0.6");
        assert_eq!(a.record(false, 0.5), 1.0, "2/5 < 0.6");
        assert_eq!(a.record(true, 0.5), 1.0, "2/5");
        assert_eq!(a.record(true, 0.5), 1.0, "2/5 (window slides)");
        assert_eq!(a.record(true, 0.5), 0.0, "3/5");
        assert_eq!(a.success_rate(), Some(0.6));
    }

    #[test]
    fn arbiter_switches_on_a_belief_just_above_the_threshold_only() {
        // φ̂ > 0.7 (strictly), with the success rate clear (every episode merged).
        let mut a = AdaptArbiter::new(&BaitAdaptConfig::default());
        assert_eq!(a.record(true, 0.70), 0.0, "0.70 is not above 0.7");
        assert_eq!(a.record(true, 0.71), 1.0, "0.71 is");
        assert_eq!(a.record(true, 0.69), 0.0, "cleared");
    }
}
