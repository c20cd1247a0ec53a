//! The deterministic surrogate prediction of the human trajectory used for the 1-ADE,
//! H-ADE and H-FDE metrics (SPEC §7): the posterior moments (φ̂, ẑ) rolled forward with the
//! expected Boltzmann action and the noise-free OU step. The planner keeps its own surrogate.

use super::Posterior;
use crate::human::features::{FeatureModel, FeatureTable};
use crate::human::latent::{clamp_phi, ou_step, z_target};
use crate::human::policy::{expected_action, full_z};
use crate::human::HumanModelConfig;
use crate::sim::{Control, JointState};

/// Predicts the joint states for steps 1 … H from `start` = s^t.
///
/// At predicted step k (0-based):
/// 1. ẑ takes the noise-free OU step (eq. z_ou with ξ = 0) toward z_tgt(φ̂) — *before* it is
///    used: the posterior after the update at t−1 is over z^{t−1}, the z that produced the
///    last observed action, while a^t is drawn with z^t = OU(z^{t−1}) (the filter's predict
///    step and the simulated human both move z before acting);
/// 2. the human takes the expected action Σ_a π_H(a | s, ẑ)·a (eq. boltzmann_policy with
///    `human.eta`), seeing the robot's previous action: `robot_held` at k = 0, the planned
///    action of step k − 1 afterwards;
/// 3. both cars take the physics step, the robot with `robot_plan[k]` — the last planned
///    action when the plan is shorter than H, `robot_held` when it is empty.
///
/// φ̂ is held fixed over the horizon. Never panics (non-finite inputs give non-finite
/// predictions); allocates only in [`TrajectoryPredictor::new`].
#[derive(Debug, Clone)]
pub struct TrajectoryPredictor {
    table: FeatureTable,
    out: Vec<JointState>,
}

impl TrajectoryPredictor {
    /// Buffers for `horizon` predicted steps over a grid of `n_actions` actions.
    pub fn new(n_actions: usize, horizon: usize) -> Self {
        Self {
            table: FeatureTable::new(n_actions),
            out: vec![JointState::default(); horizon],
        }
    }

    /// The predicted joint states for steps 1 … H.
    pub fn predict(
        &mut self,
        features: &FeatureModel,
        human: &HumanModelConfig,
        posterior: &Posterior,
        start: &JointState,
        robot_held: Control,
        robot_plan: &[Control],
    ) -> &[JointState] {
        let world = features.world();
        if self.table.n_actions() != features.n_actions() {
            self.table = FeatureTable::new(features.n_actions());
        }
        let target = z_target(clamp_phi(posterior.phi), human.z_cons, human.z_aggr);
        let fixed = [posterior.z[2], posterior.z[3], posterior.z[4]];
        let mut z = [posterior.z[0], posterior.z[1]];
        let mut s = *start;
        let mut seen = robot_held;
        for (k, o) in self.out.iter_mut().enumerate() {
            let a_r = robot_plan
                .get(k)
                .or(robot_plan.last())
                .copied()
                .unwrap_or(robot_held);
            z = ou_step(z, target, human.alpha_ou, 0.0, [0.0; 2]);
            features.lane_table_into(&s, &world.robot.prepare(seen), &mut self.table);
            let a_h = expected_action(&self.table, features.actions(), &full_z(z, fixed), human.eta);
            s = world.propagate(&s, a_r, a_h);
            *o = s;
            seen = a_r;
        }
        &self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::World;
    use crate::sim::WorldConfig;

    fn setup() -> (FeatureModel, HumanModelConfig) {
        let human = HumanModelConfig::default();
        (
            FeatureModel::new(&World::new(&WorldConfig::default()), &human),
            human,
        )
    }

    #[test]
    fn rollout_follows_the_documented_recursion() {
        let (fm, human) = setup();
        // The posterior's fixed weights are not the human model's: the prediction reads them
        // from the posterior.
        let fixed = [0.7, 1.3, 0.25];
        assert_ne!(fixed, human.z_fixed);
        let post = Posterior {
            phi: 0.8,
            z: [0.3, 0.9, fixed[0], fixed[1], fixed[2]],
            b_y: 0.5,
            phi_var: 0.0,
        };
        let start = fm.world().reset();
        let held = Control::new(0.0, 0.1);
        let plan = [Control::new(-0.2, 0.0), Control::new(-0.1, 0.2)];
        let mut predictor = TrajectoryPredictor::new(fm.n_actions(), 4);
        let out = predictor.predict(&fm, &human, &post, &start, held, &plan);
        assert_eq!(out.len(), 4);

        // Hand recursion.
        let tgt = z_target(0.8, human.z_cons, human.z_aggr);
        let mut z = [0.3, 0.9];
        let mut s = start;
        let robot = [plan[0], plan[1], plan[1], plan[1]];
        let seen = [held, plan[0], plan[1], plan[1]];
        for k in 0..4 {
            z = [z[0] + 0.5 * (tgt[0] - z[0]), z[1] + 0.5 * (tgt[1] - z[1])];
            let table = FeatureTable::from_rows(&fm.table(&s, seen[k]));
            let a_h = expected_action(&table, fm.actions(), &full_z(z, fixed), human.eta);
            s = fm.world().propagate(&s, robot[k], a_h);
            assert!((out[k].human.x - s.human.x).abs() < 1e-12 && (out[k].human.y - s.human.y).abs() < 1e-12);
            assert_eq!(out[k].robot, s.robot);
        }
    }

    #[test]
    fn empty_plan_holds_the_held_action_and_nan_does_not_panic() {
        let (fm, human) = setup();
        let post = Posterior {
            phi: 0.5,
            z: [0.6, 0.75, 1.0, 1.0, 0.1],
            b_y: 0.5,
            phi_var: 0.0,
        };
        let start = fm.world().reset();
        let held = Control::new(0.1, 0.0);
        let mut predictor = TrajectoryPredictor::new(fm.n_actions(), 2);
        let out = predictor.predict(&fm, &human, &post, &start, held, &[]);
        // Every step of the horizon, not only the first, holds the robot's action.
        let r1 = fm.world().robot.advance(start.robot, held, 1.0, 1);
        let r2 = fm.world().robot.advance(r1, held, 1.0, 1);
        assert_eq!(out.len(), 2);
        assert_eq!((out[0].robot, out[1].robot), (r1, r2));
        let bad = Posterior {
            phi: f64::NAN,
            z: [f64::NAN; 5],
            b_y: 0.5,
            phi_var: 0.0,
        };
        predictor.predict(&fm, &human, &bad, &start, held, &[]);
        assert!(TrajectoryPredictor::new(fm.n_actions(), 0)
            .predict(&fm, &human, &post, &start, held, &[])
            .is_empty());
    }
}
