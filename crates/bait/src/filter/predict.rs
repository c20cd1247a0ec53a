//! The deterministic surrogate prediction of the human trajectory used for the 1-ADE,
//! H-ADE and H-FDE metrics (SPEC §7): the posterior moments (φ̂, ẑ) rolled forward with the
//! expected Boltzmann action and the noise-free OU step. The planner keeps its own surrogate.

use super::Posterior;
use crate::config::HumanModelConfig;
use crate::human::features::FeatureModel;
use crate::human::latent::{clamp_phi, ou_step, z_target};
use crate::human::policy::{full_z, logit};
use crate::sim::{Control, JointState};

/// Predicts the joint state for steps 1 … H = `out.len()` from `start` = s^t.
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
/// φ̂ is held fixed over the horizon. Nothing is allocated; never panics (non-finite inputs
/// give non-finite predictions).
pub fn predict_human(
    features: &FeatureModel,
    human: &HumanModelConfig,
    posterior: &Posterior,
    start: &JointState,
    robot_held: Control,
    robot_plan: &[Control],
    out: &mut [JointState],
) {
    let world = features.world();
    let target = z_target(clamp_phi(posterior.phi), human.z_cons, human.z_aggr);
    let fixed = [posterior.z[2], posterior.z[3], posterior.z[4]];
    let mut z = [posterior.z[0], posterior.z[1]];
    let mut s = *start;
    let mut seen = robot_held;
    for (k, o) in out.iter_mut().enumerate() {
        let a_r = robot_plan
            .get(k)
            .or(robot_plan.last())
            .copied()
            .unwrap_or(robot_held);
        z = ou_step(z, target, human.alpha_ou, 0.0, [0.0; 2]);
        let a_h = expected_action_at(features, &s, seen, &full_z(z, fixed), human.eta);
        s = world.propagate(&s, a_r, a_h);
        *o = s;
        seen = a_r;
    }
}

/// Σ_a π_H(a | s, z)·a with the features computed action by action and an online
/// log-sum-exp (no feature table needed). Equal to `policy::expected_action` on the table of
/// `s`; falls back to the grid mean (the uniform policy) if every logit is −∞ / NaN.
pub fn expected_action_at(
    features: &FeatureModel,
    s: &JointState,
    robot_held: Control,
    z: &[f64; 5],
    eta: f64,
) -> Control {
    let (mut m, mut total, mut steer, mut accel) = (f64::NEG_INFINITY, 0.0, 0.0, 0.0);
    for &a in features.actions() {
        let l = logit(&features.features(s, robot_held, a), z, eta);
        if l.is_nan() || l == f64::NEG_INFINITY {
            continue;
        }
        if l > m {
            let scale = (m - l).exp();
            total = total * scale + 1.0;
            steer = steer * scale + a.steer;
            accel = accel * scale + a.accel;
            m = l;
        } else {
            let w = (l - m).exp();
            total += w;
            steer += w * a.steer;
            accel += w * a.accel;
        }
    }
    if total > 0.0 && total.is_finite() {
        Control::new(steer / total, accel / total)
    } else {
        let n = features.n_actions().max(1) as f64;
        let (s_sum, a_sum) = features
            .actions()
            .iter()
            .fold((0.0, 0.0), |(x, y), a| (x + a.steer, y + a.accel));
        Control::new(s_sum / n, a_sum / n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WorldConfig;
    use crate::human::policy::expected_action;
    use crate::sim::World;

    fn setup() -> (FeatureModel, HumanModelConfig) {
        let human = HumanModelConfig::default();
        (
            FeatureModel::new(&World::new(&WorldConfig::default()), &human),
            human,
        )
    }

    #[test]
    fn online_expected_action_matches_the_table_version() {
        let (fm, human) = setup();
        let mut s = fm.world().reset();
        s.robot.y = 3.0;
        s.robot.x = 9.0;
        let held = Control::new(-0.2, 0.1);
        for z in [
            [0.2, 1.0, 1.0, 1.0, 0.1],
            [1.0, 0.5, 1.0, 1.0, 0.1],
            [3.0, -2.0, 0.0, 5.0, 1.0],
        ] {
            let table = fm.table(&s, held);
            let a = expected_action(&table, fm.actions(), &z, human.eta);
            let b = expected_action_at(&fm, &s, held, &z, human.eta);
            assert!((a.steer - b.steer).abs() < 1e-12 && (a.accel - b.accel).abs() < 1e-12);
        }
    }

    #[test]
    fn rollout_follows_the_documented_recursion() {
        let (fm, human) = setup();
        let post = Posterior {
            phi: 0.8,
            z: [0.3, 0.9, 1.0, 1.0, 0.1],
            b_y: 0.5,
        };
        let start = fm.world().reset();
        let held = Control::new(0.0, 0.1);
        let plan = [Control::new(-0.2, 0.0), Control::new(-0.1, 0.2)];
        let mut out = [JointState::default(); 4];
        predict_human(&fm, &human, &post, &start, held, &plan, &mut out);

        // Hand recursion.
        let tgt = z_target(0.8, human.z_cons, human.z_aggr);
        let mut z = [0.3, 0.9];
        let mut s = start;
        let robot = [plan[0], plan[1], plan[1], plan[1]];
        let seen = [held, plan[0], plan[1], plan[1]];
        for k in 0..4 {
            z = [z[0] + 0.5 * (tgt[0] - z[0]), z[1] + 0.5 * (tgt[1] - z[1])];
            let table = fm.table(&s, seen[k]);
            let a_h = expected_action(&table, fm.actions(), &full_z(z, human.z_fixed), human.eta);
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
        };
        let start = fm.world().reset();
        let held = Control::new(0.1, 0.0);
        let mut out = [JointState::default(); 2];
        predict_human(&fm, &human, &post, &start, held, &[], &mut out);
        let r1 = fm.world().robot.advance(start.robot, held, 1.0, 1);
        assert_eq!(out[0].robot, r1);
        let bad = Posterior {
            phi: f64::NAN,
            z: [f64::NAN; 5],
            b_y: 0.5,
        };
        predict_human(&fm, &human, &bad, &start, held, &[], &mut out);
        predict_human(&fm, &human, &post, &start, held, &[], &mut []);
    }
}
