//! The Stackelberg baselines (paper §V-B, SPEC §6), on the same sampler, horizon, physics and
//! task cost as BAIT.
//!
//! - `stackelberg`: the human is a stationary best responder with fixed weights
//!   z = z_tgt(φ_fixed) (default φ_fixed = 0.5): at every rollout step k it plays
//!   argmin_a zᵀ r̄(s^k, a_R^k, a) over the action grid against the leader's *committed*
//!   action a_R^k of that step ([`HumanPredictor::BestResponse`]; the follower of the
//!   Stackelberg game, as in Sadigh et al. 2016, per step to the current planned action).
//!   Task cost and CVaR gate only; the filter is ignored.
//! - `belief-entropy-stackelberg`: the same plus the belief-entropy reward, eq. cost_infl's
//!   shape w_e(1 − H(φ̂))² + w_d·φ̂² with `planner.belief_entropy`'s weights (as a cost, gated
//!   by I_int like C_belief; the paper's "similar to our influence cost"; docs/model.md
//!   §7.1.4), where φ̂ is the geometric moving average b_y *alone*: the controller keeps its
//!   own b_y by eq. belief_proxy from the observed geometry (initialised once per trial,
//!   carried across episodes, updated only while I_int holds when
//!   `gate_latent_by_interaction` is on — the same convention as the surrogate) and the
//!   rollouts propagate it by eq. belief_proxy. It does not read the filter's posterior
//!   *\[ours: keeps the baseline independent of the particle filter\]*.

use super::{Controller, Observation};
use crate::config::Config;
use crate::filter::Posterior;
use crate::human::latent::{z_target, YieldProxy};
use crate::human::policy::full_z;
use crate::plan::{BeliefShape, BeliefSource, BeliefTerm, HumanPredictor, PlanDiagnostics, Planner};
use crate::rng::StreamRng;
use crate::sim::{Control, JointState};

/// The robot's own geometric yield belief b_y (eq. belief_proxy), for the baseline that uses
/// it instead of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YieldBelief {
    proxy: YieldProxy,
    dt: f64,
    gate: bool,
    b_y: f64,
    prev: Option<JointState>,
}

impl YieldBelief {
    /// b_y = `initial` at the start of a trial.
    pub fn new(proxy: YieldProxy, dt: f64, gate_by_interaction: bool, initial: f64) -> Self {
        Self {
            proxy,
            dt,
            gate: gate_by_interaction,
            b_y: initial,
            prev: None,
        }
    }

    /// The current b_y.
    pub fn value(&self) -> f64 {
        self.b_y
    }

    /// Forgets the previous state (the physical state resets, or the loop lost it for a
    /// while; b_y itself carries over): the next state observed starts a new rate.
    pub fn forget_previous(&mut self) {
        self.prev = None;
    }

    /// Observes the current state: from the second state of an episode on, y^t from the
    /// lateral gap and its rate, then eq. belief_proxy (only while `interacting` if gated).
    pub fn observe(&mut self, now: &JointState, interacting: bool) {
        if let Some(prev) = self.prev {
            if interacting || !self.gate {
                let y = self.proxy.observe(&prev, now, self.dt);
                self.b_y = self.proxy.smooth(self.b_y, y);
            }
        }
        self.prev = Some(*now);
    }
}

/// A Stackelberg planner, optionally with the belief-entropy reward.
#[derive(Debug)]
pub struct Stackelberg {
    planner: Planner,
    rng: StreamRng,
    z: [f64; 5],
    yield_belief: Option<YieldBelief>,
}

impl Stackelberg {
    /// `stackelberg` (`entropy_reward = false`) or `belief-entropy-stackelberg` (`true`) for
    /// one trial, drawing its noise from `rng`.
    pub fn new(cfg: &Config, entropy_reward: bool, rng: StreamRng) -> Self {
        let sc = &cfg.controllers.stackelberg;
        let h = &cfg.human;
        let z = full_z(z_target(sc.phi, h.z_cons, h.z_aggr), h.z_fixed);
        let belief = if entropy_reward {
            vec![BeliefTerm {
                shape: BeliefShape::EntropyReward(cfg.planner.belief_entropy),
                source: BeliefSource::YieldBelief,
                weight: 1.0,
            }]
        } else {
            Vec::new()
        };
        let planner = Planner::new(
            &cfg.planner,
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            HumanPredictor::BestResponse { z },
            belief,
        );
        let yield_belief = entropy_reward.then(|| {
            YieldBelief::new(
                *planner.surrogate.proxy(),
                cfg.world.dt,
                cfg.planner.gate_latent_by_interaction,
                sc.initial_yield_belief,
            )
        });
        Self {
            planner,
            rng,
            z,
            yield_belief,
        }
    }

    /// The planner (for inspection).
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The planner, to register a cost term ([`Planner::register_term`]).
    pub fn planner_mut(&mut self) -> &mut Planner {
        &mut self.planner
    }

    /// The controller's own b_y (belief-entropy variant only).
    pub fn yield_belief(&self) -> Option<f64> {
        self.yield_belief.as_ref().map(YieldBelief::value)
    }
}

impl Controller for Stackelberg {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        if obs.step == 0 {
            self.planner.reset();
            if let Some(yb) = &mut self.yield_belief {
                yb.forget_previous();
            }
        }
        let b_y = match &mut self.yield_belief {
            Some(yb) => {
                yb.observe(obs.state, obs.interacting);
                yb.value()
            }
            None => obs.posterior.b_y,
        };
        // The best-responder surrogate ignores φ̂ and ẑ; only b_y matters (to the entropy term).
        let own = Posterior {
            phi: b_y,
            z: self.z,
            b_y,
            phi_var: 0.0,
        };
        self.planner.plan(obs.state, obs.robot_prev, &own, &mut self.rng)
    }

    fn plan(&self) -> &[Control] {
        self.planner.mppi.nominal()
    }

    fn begin_episode(&mut self) {
        self.planner.reset();
        if let Some(yb) = &mut self.yield_belief {
            yb.forget_previous();
        }
    }

    fn resync(&mut self) {
        if let Some(yb) = &mut self.yield_belief {
            yb.forget_previous();
        }
    }

    fn diagnostics(&self) -> Option<&PlanDiagnostics> {
        Some(self.planner.mppi.diagnostics())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::human::features::FeatureTable;
    use crate::human::policy::best_response;
    use crate::plan::{BeliefWeights, Surrogate};

    /// Only `belief-entropy-stackelberg` carries the belief-entropy reward: eq. cost_infl's
    /// shape with `planner.belief_entropy`'s weights, read on its own b_y (that β leaves it
    /// alone is `plan::cost`'s `beta_leaves_the_entropy_reward_alone`).
    #[test]
    fn the_entropy_reward_takes_the_configured_weights_on_b_y() {
        let mut cfg = Config::default();
        cfg.planner.belief_entropy = BeliefWeights { w_e: 0.7, w_d: 0.3 };
        let rng = || crate::rng::stream(0, 0, 0, crate::rng::Purpose::Controller);
        let plain = Stackelberg::new(&cfg, false, rng());
        assert!(plain.planner().objective.belief.is_empty());
        let with_reward = Stackelberg::new(&cfg, true, rng());
        assert_eq!(
            with_reward.planner().objective.belief,
            [BeliefTerm {
                shape: BeliefShape::EntropyReward(BeliefWeights { w_e: 0.7, w_d: 0.3 }),
                source: BeliefSource::YieldBelief,
                weight: 1.0,
            }]
        );
    }

    /// The follower of the Stackelberg surrogate best-responds to the action the leader
    /// commits to at the same step, not to the leader's previous action.
    #[test]
    fn follower_best_responds_to_the_committed_action() {
        let cfg = Config::default();
        let h = &cfg.human;
        let z = full_z(
            z_target(cfg.controllers.stackelberg.phi, h.z_cons, h.z_aggr),
            h.z_fixed,
        );
        let sur = Surrogate::new(
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            &cfg.planner,
            HumanPredictor::BestResponse { z },
        );
        // The robot half into the human's lane, just ahead of it, with a held zero action.
        let mut state = sur.world().reset();
        state.robot.x = state.human.x + 9.0;
        state.robot.y = 4.5;
        state.robot.theta = -0.3;
        let start = sur.start(
            &state,
            Control::default(),
            &Posterior {
                phi: 0.5,
                z,
                b_y: 0.5,
                phi_var: 0.0,
            },
        );
        let mut table = FeatureTable::new(sur.features().n_actions());
        let held = sur.features().actions()[best_response(
            &FeatureTable::from_rows(&sur.features().table(&state, start.held)),
            &z,
        )];
        let mut differs = false;
        for &(steer, accel) in &[(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.0, -0.5)] {
            let committed = Control::new(steer, accel);
            let step = sur.step(&start, committed, &mut table);
            let expected = sur.features().actions()[best_response(
                &FeatureTable::from_rows(&sur.features().table(&state, committed)),
                &z,
            )];
            assert_eq!(step.human, expected, "committed {committed:?}");
            differs |= step.human != held;
        }
        assert!(differs, "some committed action changes the follower's response");
    }
}
