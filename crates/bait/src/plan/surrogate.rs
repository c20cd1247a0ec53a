//! The deterministic surrogate of paper §IV-B: a noise-free forward model of the posterior
//! moments that every MPPI rollout follows.
//!
//! A rollout starts from the filter's posterior (φ̂, Var\[φ\], ẑ, b_y) and the current physical
//! state.
//! At each horizon step k it
//!
//! 1. predicts the human action — for BAIT the *expected* action of the Boltzmann policy
//!    π_H(· | s^k, ẑ^k) (eq. boltzmann_policy; the paper writes a_H ~ π_H, we take the mean so
//!    the surrogate stays deterministic *\[ours, SPEC §5\]*); for the Stackelberg baselines the
//!    best response argmin_a zᵀ r̄ of a stationary human with fixed z. The Boltzmann feature
//!    table uses the robot's previous action, held (the human cannot see the simultaneous
//!    choice) — the same convention as the filter and the simulated human; the Stackelberg
//!    follower instead responds to the leader's committed action a_R^k (the leader moves
//!    first; Sadigh et al. 2016);
//! 2. advances both cars with the joint physics step ([`World::propagate`], eq. momdp f_p);
//! 3. reads the yield target y^k = σ(k_g(g − g₀) + k_c·ġ) from the predicted lateral gap g and
//!    its rate, moves b_y by eq. belief_proxy, moves φ̂ as the filter would (below), and moves ẑ
//!    by the noise-free step of eq. z_ou toward z_tgt(φ̂^{k+1}).
//!
//! How φ̂ moves is [`SurrogateBelief`] (`planner.surrogate_belief`):
//! - `moments` (default): the φ layer's mean and variance go through the filter's own
//!   prediction kernel and the geometric channel of eq. phi_weight_update fused with the new
//!   b_y ([`PhiMomentModel`]: a Gaussian-sum update of the kernel's two components), so φ̂
//!   follows b_y at the filter's own gain *\[ours; docs/model.md §7.1.3\]*;
//! - `moving-average`: φ̂ takes the moving average of eq. belief_proxy toward y^k, like b_y.
//!
//! With [`PlannerConfig::gate_latent_by_interaction`](super::PlannerConfig) (default on) step 3
//! moves b_y and fuses it into φ̂ only when I_int holds on s^{k+1}, the way the simulated human
//! updates φ^GT and the filter fuses the geometric channel *\[ours\]*; the prediction kernel
//! acts on every step, as in the filter. ẑ always relaxes toward z_tgt(φ̂).

use super::PlannerConfig;
use crate::filter::{FilterConfig, PhiMomentModel, PhiMoments, Posterior};
use crate::human::features::{FeatureModel, FeatureTable, N_FEATURES};
use crate::human::latent::StrategyModel;
use crate::human::latent::{clamp_phi, ou_step, YieldProxy};
use crate::human::policy::{best_response, expected_action, full_z};
use crate::human::HumanModelConfig;
use crate::sim::vehicle::PreparedControl;
use crate::sim::WorldConfig;
use crate::sim::{Control, JointState, VehicleState, World};
use serde::{Deserialize, Serialize};

/// How a rollout predicts the human's action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HumanPredictor {
    /// The expected action of the Boltzmann policy under the surrogate's ẑ^k, with
    /// rationality η (BAIT; [`crate::human::HumanModelConfig::eta`]).
    ExpectedBoltzmann {
        /// Rationality η.
        eta: f64,
    },
    /// A stationary best responder with fixed weights z (the Stackelberg baselines): the
    /// follower of a Stackelberg game, it plays argmin_a zᵀ r̄(s, a_R^k, a) against the
    /// leader's committed action a_R^k of the same rollout step.
    BestResponse {
        /// The fixed full 5-vector z.
        z: [f64; N_FEATURES],
    },
}

/// The surrogate state carried along one rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurrogateState {
    /// Physical state s^k.
    pub state: JointState,
    /// The robot action the human sees at step k (a_R^{k−1}, held).
    pub held: Control,
    /// Belief estimate φ̂^k.
    pub phi: f64,
    /// Strategy estimate ẑ^k (full 5-vector; only the two adapted entries move).
    pub z: [f64; N_FEATURES],
    /// Geometric yield belief b_y^k.
    pub b_y: f64,
    /// Var\[φ\]^k (moved only under [`SurrogateBelief::Moments`]).
    pub phi_var: f64,
}

/// How the surrogate moves φ̂ over the horizon (`planner.surrogate_belief`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SurrogateBelief {
    /// The φ layer's mean and variance through the filter's prediction kernel and its
    /// geometric channel fused with the predicted b_y ([`PhiMomentModel`]).
    Moments,
    /// The moving average of eq. belief_proxy toward y^k, the same step as b_y's.
    MovingAverage,
}

/// The latent part of a surrogate state after one step (iii).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Latent {
    /// φ̂^{k+1}.
    pub phi: f64,
    /// Var\[φ\]^{k+1}.
    pub phi_var: f64,
    /// b_y^{k+1}.
    pub b_y: f64,
    /// ẑ^{k+1}.
    pub z: [f64; N_FEATURES],
}

/// What one surrogate step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurrogateStep {
    /// The surrogate state at k + 1.
    pub next: SurrogateState,
    /// The predicted human action a_H^k.
    pub human: Control,
    /// I_int on s^{k+1}.
    pub interacting: bool,
}

/// The deterministic forward model of the rollouts.
#[derive(Debug, Clone, PartialEq)]
pub struct Surrogate {
    features: FeatureModel,
    predictor: HumanPredictor,
    proxy: YieldProxy,
    strategy: StrategyModel,
    gate_latent: bool,
    belief: SurrogateBelief,
    moments: PhiMomentModel,
}

impl Surrogate {
    /// The surrogate of a configuration with the given human predictor.
    pub fn new(
        world: &WorldConfig,
        human: &HumanModelConfig,
        filter: &FilterConfig,
        planner: &PlannerConfig,
        predictor: HumanPredictor,
    ) -> Self {
        let world = World::new(world);
        let h = human;
        Self {
            features: FeatureModel::new(&world, h),
            predictor,
            proxy: YieldProxy::from_config(h),
            strategy: StrategyModel::from_config(h),
            gate_latent: planner.gate_latent_by_interaction,
            belief: planner.surrogate_belief,
            moments: PhiMomentModel::new(filter),
        }
    }

    /// The scene.
    pub fn world(&self) -> &World {
        self.features.world()
    }

    /// The feature map (and the human action grid).
    pub fn features(&self) -> &FeatureModel {
        &self.features
    }

    /// The human predictor.
    pub fn predictor(&self) -> HumanPredictor {
        self.predictor
    }

    /// The geometric yield proxy (eq. belief_proxy).
    pub fn proxy(&self) -> &YieldProxy {
        &self.proxy
    }

    /// The rollout start from the current state, the robot's previous action and the
    /// posterior. Non-finite or out-of-range moments are repaired so a rollout never sees a
    /// NaN: φ̂ is clamped into (0, 1), b_y into [0, 1], Var\[φ\] into [0, 1/4] (0 when not
    /// finite), a non-finite ẑ becomes z_tgt(φ̂).
    pub fn start(&self, state: &JointState, robot_prev: Control, posterior: &Posterior) -> SurrogateState {
        let phi = clamp_phi(posterior.phi);
        let b_y = if posterior.b_y.is_finite() {
            posterior.b_y.clamp(0.0, 1.0)
        } else {
            0.5
        };
        let z = if posterior.z.iter().all(|v| v.is_finite()) {
            posterior.z
        } else {
            full_z(self.strategy.target(phi), self.strategy.z_fixed)
        };
        let phi_var = if posterior.phi_var.is_finite() {
            posterior.phi_var.clamp(0.0, 0.25)
        } else {
            0.0
        };
        SurrogateState {
            state: *state,
            held: robot_prev,
            phi,
            z,
            b_y,
            phi_var,
        }
    }

    /// Whether the predicted human action depends on the robot's action of the same step
    /// (the Stackelberg follower does; the Boltzmann human, who sees the previous action,
    /// does not, so rollouts from a common state can share their first human action).
    #[inline]
    pub fn responds_to_commitment(&self) -> bool {
        matches!(self.predictor, HumanPredictor::BestResponse { .. })
    }

    /// A robot action clipped to the robot's bounds, with its state-independent step terms
    /// ([`VehicleParams::prepare`](crate::sim::VehicleParams::prepare)).
    #[inline(always)]
    pub fn robot_action(&self, a_r: Control) -> RobotAction {
        self.robot_actions(&[a_r])[0]
    }

    /// [`Surrogate::robot_action`] of L actions side by side (bit for bit the same; the
    /// preparation's loops run over the lanes).
    #[inline(always)]
    pub fn robot_actions<const L: usize>(&self, a_r: &[Control; L]) -> [RobotAction; L] {
        let robot = &self.world().robot;
        let prepared = robot.prepare_lanes(a_r);
        crate::lanes::from_fn(|i| RobotAction {
            control: robot.clip(a_r[i]),
            prepared: prepared[i],
        })
    }

    /// The predicted human action at `s` when the robot commits to `a_r` at this step (step
    /// (i)); `table` is scratch made for A actions. The Boltzmann human sees the robot's previous
    /// action (`s.held`); the Stackelberg follower best-responds to the leader's committed
    /// action `a_r`.
    #[inline(always)]
    pub fn human_action(&self, s: &SurrogateState, a_r: Control, table: &mut FeatureTable) -> Control {
        let seen = if self.responds_to_commitment() {
            a_r
        } else {
            s.held
        };
        self.human_action_prepared(s, &self.world().robot.prepare(seen), table)
    }

    /// [`Surrogate::human_action`] with the robot action the human responds to already
    /// prepared: `seen` is the prepared `s.held` for the Boltzmann human, the prepared
    /// committed action for the Stackelberg follower.
    #[inline(always)]
    fn human_action_prepared(
        &self,
        s: &SurrogateState,
        seen: &PreparedControl,
        table: &mut FeatureTable,
    ) -> Control {
        let w = self.world();
        self.human_action_after(
            s,
            &w.robot.advance_prepared(s.state.robot, seen, w.dt, w.substeps),
            table,
            false,
        )
    }

    /// [`Surrogate::human_action_prepared`] with the robot car already advanced under the
    /// action the human responds to (`robot_next`). `table_has_human`: `table` already holds
    /// the feature table of a state with the same human car and state before the step (only
    /// the robot car differs), so only its safety lanes are evaluated again.
    #[inline(always)]
    fn human_action_after(
        &self,
        s: &SurrogateState,
        robot_next: &VehicleState,
        table: &mut FeatureTable,
        table_has_human: bool,
    ) -> Control {
        let actions = self.features.actions();
        if actions.is_empty() {
            // No grid to choose from (a configuration emptied after validation): the human
            // is predicted to coast.
            return Control::default();
        }
        if table_has_human {
            self.features.lane_table_safety_after(robot_next, table);
        } else {
            self.features.lane_table_after(&s.state, robot_next, table);
        }
        match self.predictor {
            HumanPredictor::ExpectedBoltzmann { eta } => expected_action(table, actions, &s.z, eta),
            HumanPredictor::BestResponse { z } => actions[best_response(table, &z)],
        }
    }

    /// Step (i) of L rollouts side by side: rollout i's predicted human action at `s[i]`, with
    /// the robot actions prepared: `held[i]` is `s[i].held` prepared by the robot car, `a_r[i]`
    /// the step's action from [`Surrogate::robot_actions`]. The Boltzmann human responds to
    /// `held[i]`, the Stackelberg follower to `a_r[i]`; a rollout passes the previous step's
    /// prepared actions as `held`, so each robot action is prepared once. Only the first `n`
    /// rollouts are evaluated, the rest repeat rollout n − 1. The robot cars the humans respond
    /// to advance in a loop over the lanes, the feature tables one rollout at a time.
    /// `shared_human`: every rollout's human car is the same (the first step of a rollout, or
    /// the second when the first human action is shared), so the human cars' step and every
    /// feature but safety are evaluated for the first rollout only (the same bits).
    #[inline(always)]
    pub fn human_actions<const L: usize>(
        &self,
        s: &[SurrogateState; L],
        held: &[PreparedControl; L],
        a_r: &[RobotAction; L],
        n: usize,
        table: &mut FeatureTable,
        shared_human: bool,
    ) -> [Control; L] {
        let w = self.world();
        let seen = if self.responds_to_commitment() {
            crate::lanes::map(a_r, |a| a.prepared)
        } else {
            *held
        };
        let robots =
            w.robot
                .advance_prepared_lanes(&crate::lanes::map(s, |s| s.state.robot), &seen, w.dt, w.substeps);
        let n = n.clamp(1, L);
        // Shared: the rollouts' human cars are one state (equal, or not finite, which no
        // equality can show: such a state is rolled out as garbage, never compared).
        debug_assert!(
            !shared_human
                || s[..n]
                    .iter()
                    .all(|x| x.state.human == s[0].state.human || !x.state.human.is_finite())
        );
        let mut human = [Control::default(); L];
        for i in 0..n {
            human[i] = self.human_action_after(&s[i], &robots[i], table, shared_human && i > 0);
        }
        for i in n..L {
            human[i] = human[n - 1];
        }
        human
    }

    /// The latent update of step (iii) from the geometry `before → after`: y^k, then b_y by
    /// eq. belief_proxy and φ̂ as [`SurrogateBelief`] says (the geometric parts only if not
    /// gated off), then ẑ by noise-free eq. z_ou.
    #[inline]
    pub fn latent_step(&self, s: &SurrogateState, after: &JointState, interacting: bool) -> Latent {
        self.latent_steps(&[*s], &[*after], &[interacting])[0]
    }

    /// φ̂ and Var[φ] after one step, with `b_y` the yield belief after it (`fuse`: the
    /// geometric channel is open).
    #[inline(always)]
    fn belief_step(&self, s: &SurrogateState, y: f64, b_y: f64, fuse: bool) -> PhiMoments {
        match self.belief {
            SurrogateBelief::Moments => {
                let start = PhiMoments {
                    mean: s.phi,
                    var: s.phi_var,
                };
                let m = if fuse {
                    self.moments.predict_and_fuse(start, b_y)
                } else {
                    self.moments.predict(start)
                };
                PhiMoments {
                    mean: clamp_phi(m.mean),
                    var: m.var,
                }
            }
            SurrogateBelief::MovingAverage => PhiMoments {
                mean: if fuse {
                    clamp_phi(self.proxy.smooth(s.phi, y))
                } else {
                    s.phi
                },
                var: s.phi_var,
            },
        }
    }

    /// [`Surrogate::latent_step`] of L rollouts side by side, bit for bit the result rollout by
    /// rollout: the yield targets (and their logistic function) in a loop over the lanes.
    #[inline(always)]
    pub fn latent_steps<const L: usize>(
        &self,
        s: &[SurrogateState; L],
        after: &[JointState; L],
        interacting: &[bool; L],
    ) -> [Latent; L] {
        let dt = self.world().dt;
        let mut y = [0.0; L];
        for ((y, s), after) in y.iter_mut().zip(s).zip(after) {
            *y = self.proxy.observe(&s.state, after, dt);
        }
        crate::lanes::from_fn(|i| {
            let fuse = interacting[i] || !self.gate_latent;
            let b_y = if fuse {
                self.proxy.smooth(s[i].b_y, y[i])
            } else {
                s[i].b_y
            };
            let phi = self.belief_step(&s[i], y[i], b_y, fuse);
            let adapted = ou_step(
                [s[i].z[0], s[i].z[1]],
                self.strategy.target(phi.mean),
                self.strategy.alpha_ou,
                0.0,
                [0.0, 0.0],
            );
            let mut z = s[i].z;
            z[0] = adapted[0];
            z[1] = adapted[1];
            Latent {
                phi: phi.mean,
                phi_var: phi.var,
                b_y,
                z,
            }
        })
    }

    /// One surrogate step (i)–(iii) with robot action `a_r` (clipped to the robot's bounds).
    #[inline]
    pub fn step(&self, s: &SurrogateState, a_r: Control, table: &mut FeatureTable) -> SurrogateStep {
        let held = self.world().robot.prepare(s.held);
        let a_r = self.robot_action(a_r);
        let human = self.human_actions(&[*s], &[held], &[a_r], 1, table, false)[0];
        self.step_with_human_prepared(s, &a_r, human)
    }

    /// Steps (ii)–(iii) with the human action of step (i) already known: `human` must be
    /// [`Surrogate::human_action`] of `s` and (clipped) `a_r`; unless the predictor
    /// [responds to the commitment](Surrogate::responds_to_commitment) it does not depend on
    /// `a_r`, so rollouts from a common state share it.
    #[inline]
    pub fn step_with_human(&self, s: &SurrogateState, a_r: Control, human: Control) -> SurrogateStep {
        self.step_with_human_prepared(s, &self.robot_action(a_r), human)
    }

    /// [`Surrogate::step_with_human`] with the robot action prepared ([`Surrogate::robot_action`]).
    #[inline(always)]
    pub fn step_with_human_prepared(
        &self,
        s: &SurrogateState,
        a_r: &RobotAction,
        human: Control,
    ) -> SurrogateStep {
        self.step_with_humans(&[*s], &[*a_r], &[human])[0]
    }

    /// [`Surrogate::step_with_human_prepared`] of L rollouts side by side (rollout i from
    /// `s[i]` under `a_r[i]` and `human[i]`), bit for bit the result rollout by rollout: the
    /// human actions' preparation, both cars' physics and the yield targets run in loops over
    /// the lanes, so they vectorise.
    #[inline(always)]
    pub fn step_with_humans<const L: usize>(
        &self,
        s: &[SurrogateState; L],
        a_r: &[RobotAction; L],
        human: &[Control; L],
    ) -> [SurrogateStep; L] {
        let world = self.world();
        let after = world.propagate_prepared_lanes(
            &crate::lanes::map(s, |s| s.state),
            &crate::lanes::map(a_r, |a| a.prepared),
            &world.human.prepare_lanes(human),
        );
        let interacting = crate::lanes::map(&after, |after| world.interacting(&after));
        let latent = self.latent_steps(s, &after, &interacting);
        crate::lanes::from_fn(|i| {
            let Latent { phi, phi_var, b_y, z } = latent[i];
            SurrogateStep {
                next: SurrogateState {
                    state: after[i],
                    held: a_r[i].control,
                    phi,
                    z,
                    b_y,
                    phi_var,
                },
                human: human[i],
                interacting: interacting[i],
            }
        })
    }
}

/// A robot action of a rollout step: clipped, and prepared for the physics
/// ([`Surrogate::robot_action`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotAction {
    /// The action clipped to the robot's bounds.
    pub control: Control,
    /// Its state-independent step terms.
    pub prepared: PreparedControl,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::human::latent::sigmoid;
    use crate::Config;

    /// The BAIT surrogate of a configuration.
    fn surrogate_of(cfg: &Config) -> Surrogate {
        Surrogate::new(
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            &cfg.planner,
            HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
        )
    }

    fn surrogate() -> (Config, Surrogate) {
        let cfg = Config::default();
        let s = surrogate_of(&cfg);
        (cfg, s)
    }

    /// A state merging by 1 m in one step from a gap of 8 m (ġ = −1 m / Δt), its end state, and
    /// its yield target.
    fn merging_step(cfg: &Config, sur: &Surrogate) -> (SurrogateState, JointState, f64) {
        let h = &cfg.human;
        let mut before = sur.world().reset();
        before.robot.y = 8.0;
        let mut after = before;
        after.robot.y = 7.0;
        let s = SurrogateState {
            state: before,
            held: Control::default(),
            phi: 0.3,
            z: [0.4, 0.9, 1.0, 1.0, 0.1],
            b_y: 0.6,
            phi_var: 0.02,
        };
        let y = sigmoid(h.yield_k_gap * (7.0 - h.yield_gap0) + h.yield_k_rate * (7.0 - 8.0) / cfg.world.dt);
        (s, after, y)
    }

    #[test]
    fn latent_step_moves_the_moments_as_the_filter_would_and_z_by_noise_free_ou() {
        // A step of Δt = 0.5 s, so that a gap rate without its Δt shows.
        let mut cfg = Config::default();
        cfg.world.dt = 0.5;
        let sur = surrogate_of(&cfg);
        assert_eq!(cfg.planner.surrogate_belief, SurrogateBelief::Moments);
        let h = &cfg.human;
        let (s, after, y) = merging_step(&cfg, &sur);
        let model = PhiMomentModel::new(&cfg.filter);
        let next = sur.latent_step(&s, &after, true);
        assert!((next.b_y - (0.75 * 0.6 + 0.25 * y)).abs() < 1e-15);
        let start = PhiMoments { mean: 0.3, var: 0.02 };
        let (predicted, fused) = (model.predict(start), model.predict_and_fuse(start, next.b_y));
        assert_eq!((next.phi, next.phi_var), (fused.mean, fused.var));
        // φ̂ moves part of the way toward b_y.
        assert!(next.phi > 0.3 && next.phi < next.b_y);
        let tgt = crate::human::latent::z_target(next.phi, h.z_cons, h.z_aggr);
        assert!((next.z[0] - (0.4 + 0.5 * (tgt[0] - 0.4))).abs() < 1e-15);
        assert!((next.z[1] - (0.9 + 0.5 * (tgt[1] - 0.9))).abs() < 1e-15);
        assert_eq!(&next.z[2..], &[1.0, 1.0, 0.1]);
        // Outside the interaction zone b_y holds and φ̂ only takes the kernel's step; ẑ still
        // relaxes.
        let held = sur.latent_step(&s, &after, false);
        assert_eq!(held.b_y, 0.6);
        assert_eq!((held.phi, held.phi_var), (predicted.mean, predicted.var));
        let tgt = crate::human::latent::z_target(held.phi, h.z_cons, h.z_aggr);
        assert!((held.z[0] - (0.4 + 0.5 * (tgt[0] - 0.4))).abs() < 1e-15);
    }

    #[test]
    fn latent_step_as_a_moving_average_moves_phi_like_b_y() {
        let mut cfg = Config::default();
        cfg.planner.surrogate_belief = SurrogateBelief::MovingAverage;
        cfg.world.dt = 0.5;
        let sur = surrogate_of(&cfg);
        let (s, after, y) = merging_step(&cfg, &sur);
        let next = sur.latent_step(&s, &after, true);
        assert!((next.b_y - (0.75 * 0.6 + 0.25 * y)).abs() < 1e-15);
        assert!((next.phi - (0.75 * 0.3 + 0.25 * y)).abs() < 1e-15);
        assert_eq!(next.phi_var, 0.02);
        let held = sur.latent_step(&s, &after, false);
        assert_eq!((held.phi, held.b_y), (0.3, 0.6));
    }

    #[test]
    fn start_repairs_bad_posteriors() {
        let (_, sur) = surrogate();
        let s0 = sur.world().reset();
        let p = Posterior {
            phi: f64::NAN,
            z: [f64::NAN; 5],
            b_y: 7.0,
            phi_var: 0.0,
        };
        let st = sur.start(&s0, Control::default(), &p);
        assert!(st.phi > 0.0 && st.phi < 1.0);
        assert_eq!(st.b_y, 1.0);
        for (bad, repaired) in [(f64::NAN, 0.0), (-1.0, 0.0), (3.0, 0.25)] {
            let st = sur.start(&s0, Control::default(), &Posterior { phi_var: bad, ..p });
            assert_eq!(st.phi_var, repaired);
        }
        assert!(st.z.iter().all(|v| v.is_finite()));
    }
}
