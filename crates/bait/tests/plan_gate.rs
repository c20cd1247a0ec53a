//! The CVaR gate (eq. task_constraint) excludes unsafe rollouts from the MPPI update, and the
//! planner falls back to the least-violating rollout when every rollout is gated.

use bait::filter::Posterior;
use bait::human::latent::z_target;
use bait::human::policy::full_z;
use bait::plan::{BeliefTerm, HumanPredictor, Mppi, Objective, Surrogate, SurrogateState};
use bait::sim::{Control, JointState, OrientedRect};
use bait::Config;

/// A scene where the robot has merged 1.5 m (bumper to bumper) ahead of a faster human. The
/// surrogate human has η = 0, so its expected action is the mean of the action grid (coast):
/// a robot that brakes is on a collision course, one that accelerates away is safe.
fn collision_course() -> (Config, Surrogate, Objective, SurrogateState) {
    let mut cfg = Config::default();
    cfg.human.eta = 0.0;
    // These tests are about the gate on the predicted human; the worst-case pursuer has its
    // own test below.
    cfg.planner.task.pursuit = 0.0;
    let surrogate = Surrogate::new(
        &cfg.world,
        &cfg.human,
        &cfg.filter,
        &cfg.planner,
        HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
    );
    let objective = Objective::new(
        &cfg.planner,
        surrogate.world(),
        BeliefTerm::arbitrated(&cfg.planner, 1.0),
    );
    let mut s: JointState = surrogate.world().reset();
    s.robot.x = s.human.x + cfg.world.car_length + 1.5;
    s.robot.y = s.human.y;
    s.robot.v = cfg.world.robot.v_min;
    s.human.v = cfg.world.human.v0;
    let z = full_z(
        z_target(0.5, cfg.human.z_cons, cfg.human.z_aggr),
        cfg.human.z_fixed,
    );
    let start = surrogate.start(
        &s,
        Control::default(),
        &Posterior {
            phi: 0.5,
            z,
            b_y: 0.5,
            phi_var: 0.0,
        },
    );
    (cfg, surrogate, objective, start)
}

const BRAKE: Control = Control::new(0.0, -0.5);
const ESCAPE: Control = Control::new(0.0, 0.5);

#[test]
fn a_rollout_on_a_collision_course_gets_zero_weight_while_safe_ones_share_it() {
    let (cfg, surrogate, objective, start) = collision_course();
    let mut mppi = Mppi::new(&cfg.planner, &surrogate, &objective);
    let k_n = cfg.planner.samples;
    for k in 0..k_n {
        // Even rollouts brake; odd ones accelerate away, with a small steering spread so
        // they are not all identical.
        let c = if k % 2 == 0 {
            BRAKE
        } else {
            Control::new(0.002 * (k as f64 - 50.0) / 50.0, ESCAPE.accel)
        };
        mppi.rollouts_mut()
            .sequence_mut(k)
            .iter_mut()
            .for_each(|a| *a = c);
    }
    mppi.evaluate(&start, &surrogate, &objective);
    // The braking rollouts reach overlapping footprints; the escaping ones never come close.
    let world = surrogate.world();
    let ro = mppi.rollouts();
    assert!((0..ro.horizon()).any(|t| world.collides(&ro.states[ro.idx(0, t)])));
    assert!((0..ro.horizon()).all(|t| !world.collides(&ro.states[ro.idx(1, t)])));
    for k in 0..k_n {
        let risk = mppi.scores().risk[k];
        assert_eq!(risk.gated, k % 2 == 0, "rollout {k}: μ + η_r·σ = {}", risk.value);
    }
    let first = mppi.update();
    let w = mppi.weights();
    for (k, &wk) in w.iter().enumerate() {
        if k % 2 == 0 {
            assert!(wk == 0.0 || wk < 1e-300, "unsafe rollout {k} has weight {wk}");
        } else {
            assert!(wk > 0.0, "safe rollout {k} has no weight");
        }
    }
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert!(!mppi.diagnostics().fallback);
    assert_eq!(mppi.diagnostics().gated_fraction, 0.5);
    assert!(
        (first.accel - ESCAPE.accel).abs() < 1e-12,
        "the update follows the safe rollouts only"
    );
}

#[test]
fn when_every_rollout_is_gated_the_least_violating_one_is_taken_and_recorded() {
    let (cfg, surrogate, objective, start) = collision_course();
    let mut mppi = Mppi::new(&cfg.planner, &surrogate, &objective);
    let k_n = cfg.planner.samples;
    for k in 0..k_n {
        // All brake, some harder than others (harder braking collides sooner).
        let c = Control::new(0.0, -0.5 + 0.3 * k as f64 / k_n as f64);
        mppi.rollouts_mut()
            .sequence_mut(k)
            .iter_mut()
            .for_each(|a| *a = c);
    }
    mppi.evaluate(&start, &surrogate, &objective);
    assert!(mppi.scores().risk.iter().all(|r| r.gated));
    // Least-violating: the smallest mean task cost.
    let best = (0..k_n)
        .min_by(|&a, &b| mppi.scores().risk[a].mean.total_cmp(&mppi.scores().risk[b].mean))
        .unwrap();
    mppi.update();
    let d = mppi.diagnostics();
    assert!(d.fallback);
    assert_eq!(d.fallback_index, Some(best));
    assert_eq!(d.gated_fraction, 1.0);
    assert_eq!(
        mppi.nominal(),
        mppi.rollouts().sequence(best),
        "the nominal is that rollout, not an average"
    );
    assert_eq!(mppi.weights()[best], 1.0);
}

#[test]
fn mppi_iterations_escape_a_collision_course_and_the_plan_is_not_gated() {
    let (cfg, surrogate, objective, start) = collision_course();
    let mut mppi = Mppi::new(&cfg.planner, &surrogate, &objective);
    let mut rng = bait::rng::stream(7, 0, 0, bait::rng::Purpose::Controller);
    // The nominal starts at rest, which brakes under friction: every sample near it is gated
    // and the fallback fires. Iterating at the same state (no warm-start shift) the planner
    // climbs out.
    mppi.sample(&mut rng);
    mppi.evaluate(&start, &surrogate, &objective);
    mppi.update();
    assert!(mppi.diagnostics().fallback);
    for _ in 0..4 {
        mppi.sample(&mut rng);
        mppi.evaluate(&start, &surrogate, &objective);
        mppi.update();
        mppi.diagnose(&start, &surrogate, &objective);
        mppi.repair(&start, &surrogate, &objective);
    }
    let d = mppi.diagnostics();
    assert!(
        mppi.nominal()[0].accel > 0.0,
        "first action {:?}",
        mppi.nominal()[0]
    );
    assert!(!d.risk().gated, "the chosen plan is gated: {:?}", d.risk());
    assert!(d.gated_fraction > 0.0, "some samples were on a collision course");
    let names = d.term_names();
    assert!(names.contains(&"task.collision") && names.contains(&"belief.influence"));
    assert!(d
        .term_by_name("task.collision")
        .unwrap()
        .iter()
        .all(|&c| c == 0.0));
    let mut costs = bait::plan::CostSummary::default();
    costs.fill_from(d);
    assert!(costs.to_string().contains("task.proximity="));
}

#[test]
fn a_gated_weighted_mean_is_replaced_by_the_best_ungated_sample() {
    let (mut cfg, _, _, _) = collision_course();
    // A temperature so large that the penalty M no longer separates the weights: the weighted
    // mean is then dominated by the (gated) braking samples.
    cfg.planner.temperature = 1e15;
    let surrogate = Surrogate::new(
        &cfg.world,
        &cfg.human,
        &cfg.filter,
        &cfg.planner,
        HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
    );
    let objective = Objective::new(
        &cfg.planner,
        surrogate.world(),
        BeliefTerm::arbitrated(&cfg.planner, 1.0),
    );
    let (_, _, _, start) = collision_course();
    let mut mppi = Mppi::new(&cfg.planner, &surrogate, &objective);
    for k in 0..cfg.planner.samples {
        let c = if k == 17 { ESCAPE } else { BRAKE };
        mppi.rollouts_mut()
            .sequence_mut(k)
            .iter_mut()
            .for_each(|a| *a = c);
    }
    mppi.evaluate(&start, &surrogate, &objective);
    mppi.update();
    mppi.diagnose(&start, &surrogate, &objective);
    assert!(mppi.diagnostics().risk().gated, "the weighted mean brakes");
    assert!(mppi.repair(&start, &surrogate, &objective));
    let d = mppi.diagnostics();
    assert_eq!(d.replaced_by, Some(17));
    assert!(!d.risk().gated);
    assert!(mppi.nominal().iter().all(|a| *a == ESCAPE));
}

/// The state of a recorded collision (`belief-entropy-stackelberg`, seed 0, trial 19, episode
/// 17, step 60; docs/model.md §6): the robot merged 1.1 m (bumper to bumper) ahead of a human
/// tailgating at top speed. The Stackelberg follower yields to whatever the leader commits to,
/// so a braking plan looks safe against the *predicted* human; the human, who reacts one step
/// late and does not slow down, ran into it two steps later. `human` is the human's (x, v):
/// (92.32, 1.75) as recorded.
fn tailgated(pursuit: f64, human: (f64, f64)) -> (Config, Surrogate, Objective, SurrogateState) {
    let mut cfg = Config::default();
    cfg.planner.task.pursuit = pursuit;
    let z = full_z(
        z_target(
            cfg.controllers.stackelberg.phi,
            cfg.human.z_cons,
            cfg.human.z_aggr,
        ),
        cfg.human.z_fixed,
    );
    let surrogate = Surrogate::new(
        &cfg.world,
        &cfg.human,
        &cfg.filter,
        &cfg.planner,
        HumanPredictor::BestResponse { z },
    );
    let objective = Objective::new(&cfg.planner, surrogate.world(), vec![]);
    let mut s: JointState = surrogate.world().reset();
    (s.robot.x, s.robot.y, s.robot.theta, s.robot.v) = (101.46, -0.12, -0.013, 1.5);
    (s.human.x, s.human.y, s.human.theta, s.human.v) = (human.0, -0.39, 0.0, human.1);
    let start = surrogate.start(
        &s,
        Control::new(-0.129, 0.167),
        &Posterior {
            phi: 0.5,
            z,
            b_y: 0.5,
            phi_var: 0.0,
        },
    );
    (cfg, surrogate, objective, start)
}

/// The recorded human's (x, v).
const RECORDED_HUMAN: (f64, f64) = (92.32, 1.75);

/// Rollout 0 brakes as the recorded plan did; the others hold top speed.
fn score_brake_and_hold(pursuit: f64, human: (f64, f64)) -> (Mppi, Surrogate) {
    let (cfg, surrogate, objective, start) = tailgated(pursuit, human);
    let mut mppi = Mppi::new(&cfg.planner, &surrogate, &objective);
    for k in 0..cfg.planner.samples {
        let c = if k == 0 {
            Control::new(-0.036, -0.469)
        } else {
            ESCAPE
        };
        mppi.rollouts_mut()
            .sequence_mut(k)
            .iter_mut()
            .for_each(|a| *a = c);
    }
    mppi.evaluate(&start, &surrogate, &objective);
    (mppi, surrogate)
}

#[test]
fn a_plan_that_a_human_who_does_not_slow_down_would_hit_is_gated() {
    // Against the predicted follower alone the braking plan passes the gate: it never
    // overlaps the predicted human.
    let (mppi, surrogate) = score_brake_and_hold(0.0, RECORDED_HUMAN);
    let ro = mppi.rollouts();
    assert!((0..ro.horizon()).all(|t| !surrogate.world().collides(&ro.states[ro.idx(0, t)])));
    assert!(!mppi.scores().risk[0].gated, "{:?}", mppi.scores().risk[0]);
    // With the worst-case pursuer it is gated.
    let (mppi, _) = score_brake_and_hold(Config::default().planner.task.pursuit, RECORDED_HUMAN);
    let names = Objective::new(&Config::default().planner, surrogate.world(), vec![]).term_names();
    let j = names.iter().position(|n| *n == "task.pursuit").unwrap();
    assert!(mppi.scores().term(j, 0).iter().any(|&v| v > 0.0));
    assert!(mppi.scores().risk[0].gated, "{:?}", mppi.scores().risk[0]);
    // Holding top speed keeps clear of the pursuer for four steps (it closes 0.25 m/s); it is
    // the less violating plan, so with every sample gated the fallback takes it, not braking.
    let hold = mppi.scores().term(j, 1);
    assert!(hold[..4].iter().all(|&v| v == 0.0), "{hold:?}");
    assert!(mppi.scores().risk[1].value < mppi.scores().risk[0].value);
}

#[test]
fn with_every_plan_gated_the_fallback_takes_fewer_overlapping_steps_not_hard_braking() {
    // The recorded tailgater 0.46 m closer: holding top speed overlaps the pursuer in four
    // steps, braking in all five. μ + η_r σ scores the braking plan lower (five equal
    // overlaps have no spread); the fallback must still take the plan that violates less.
    let (mut mppi, surrogate) = score_brake_and_hold(Config::default().planner.task.pursuit, (93.0, 1.75));
    let names = Objective::new(&Config::default().planner, surrogate.world(), vec![]).term_names();
    let j = names.iter().position(|n| *n == "task.pursuit").unwrap();
    let overlaps = |k: usize| mppi.scores().term(j, k).iter().filter(|&&v| v > 0.0).count();
    assert_eq!((overlaps(0), overlaps(1)), (5, 4));
    let risk = &mppi.scores().risk;
    assert!(risk.iter().all(|r| r.gated));
    assert!(
        risk[0].value < risk[1].value,
        "the gate's own measure prefers braking"
    );
    assert_eq!(mppi.update(), ESCAPE);
    assert!(mppi.diagnostics().fallback);
    assert_ne!(mppi.diagnostics().fallback_index, Some(0));
}

#[test]
fn the_pursuer_is_the_start_human_driven_straight_at_full_acceleration_one_step_ahead() {
    let cfg = Config::default();
    let weight = cfg.planner.task.pursuit;
    let (mut charged, mut clear) = (0, 0);
    // The recorded tailgater at top speed, and slower humans farther back that reach the
    // braking robot only by accelerating.
    for human in [RECORDED_HUMAN, (90.0, 1.0), (89.0, 1.2), (91.0, 0.8)] {
        let (mppi, surrogate) = score_brake_and_hold(weight, human);
        let w = surrogate.world();
        let ro = mppi.rollouts();
        let names = Objective::new(&cfg.planner, w, vec![]).term_names();
        let j = names.iter().position(|n| *n == "task.pursuit").unwrap();
        // The pursuer by hand: s^0's human under (steer 0, accel_max), once per step.
        let full = Control::new(0.0, w.human.accel_max);
        let mut pursuer = ro.before(0, 0).human;
        for t in 0..ro.horizon() {
            pursuer = w.human.advance(pursuer, full, w.dt, w.substeps);
            let hp = OrientedRect::of_car(&pursuer, w.human.length, w.human.width);
            for k in [0, 1] {
                let robot = ro.states[ro.idx(k, t)].robot;
                let hits = OrientedRect::of_car(&robot, w.robot.length, w.robot.width).overlaps(&hp);
                let cost = mppi.scores().term(j, k)[t];
                assert_eq!(
                    cost,
                    if hits { weight } else { 0.0 },
                    "human {human:?} rollout {k} step {t}"
                );
                if hits {
                    charged += 1;
                } else {
                    clear += 1;
                }
            }
        }
    }
    assert!(charged > 0 && clear > 0, "{charged} charged, {clear} clear steps");
}
