//! The library's public API on values a user can pass by hand: a configuration changed after
//! validation, a non-finite state, a cost term that returns NaN or ±∞, a term list changed
//! through the objective's public fields, a controller whose control is out of bounds or not
//! finite. None of them panics, and no NaN reaches the weights, the controls or the records.

use bait::control::{Bait, BaitMode, Controller, ControllerKind, Observation};
use bait::filter::Posterior;
use bait::plan::{CostSummary, CostTerm, PlanDiagnostics, Planner, RegisterError, StepView};
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session, SessionError};
use bait::sim::{Control, World};
use bait::Config;
use std::sync::Arc;

fn cfg() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.steps = 4;
    cfg
}

/// A mid-range posterior, as a filter gives it.
fn posterior() -> Posterior {
    Posterior {
        phi: 0.5,
        z: [0.6, 0.75, 1.0, 1.0, 0.1],
        b_y: 0.5,
        phi_var: 0.01,
    }
}

/// The observation of an episode's first step at `state`.
fn first_step<'a>(state: &'a bait::sim::JointState, posterior: &'a Posterior) -> Observation<'a> {
    Observation {
        episode: 0,
        step: 0,
        state,
        robot_prev: Control::default(),
        posterior,
        interacting: true,
    }
}

/// Drives `controller` itself for `steps` steps (no session: it would refuse a
/// configuration changed after validation), the human holding its lane; the controls chosen.
fn controls_of(cfg: &Config, mut controller: impl Controller, steps: usize) -> Vec<Control> {
    let world = World::new(&cfg.world);
    let posterior = posterior();
    let mut state = world.reset();
    let mut robot_prev = Control::default();
    let mut controls = Vec::new();
    for step in 0..steps {
        let control = controller.act(&Observation {
            step,
            robot_prev,
            ..first_step(&state, &posterior)
        });
        state = world.propagate(&state, control, Control::new(0.0, 0.06));
        robot_prev = control;
        controls.push(control);
    }
    controls
}

/// A session of the keep-lane robot, which plans nothing.
fn keep_lane_session(cfg: &Config) -> Session {
    let c = ControllerKind::KeepLane.build(cfg, stream(0, 0, 0, Purpose::Controller));
    Session::new(cfg, c, stream(0, 0, 0, Purpose::Filter)).unwrap()
}

/// The `costs` column a step of these diagnostics writes.
fn costs_column(diag: &PlanDiagnostics) -> String {
    let mut c = CostSummary::default();
    c.fill_from(diag);
    c.to_string()
}

/// Drives one short episode of `controller` with a human that holds its lane; every control
/// the session applies is returned.
fn episode(cfg: &Config, controller: impl Controller + 'static) -> Result<Vec<Control>, SessionError> {
    let world = World::new(&cfg.world);
    let mut s = Session::new(cfg, controller, stream(0, 0, 5, Purpose::Filter)).unwrap();
    let mut state = world.reset();
    let mut controls = vec![s.begin_episode(state)?.control];
    while !s.episode_over() {
        let human = Control::new(0.0, 0.06);
        let robot = *controls.last().unwrap();
        state = world.propagate(&state, robot, human);
        let report = s.step(state, HumanInput::Continuous(human))?;
        if let Some(costs) = report.costs {
            assert!(!costs.to_string().contains("NaN"), "{costs}");
        }
        if let Some(next) = report.next {
            controls.push(next.control);
        }
    }
    Ok(controls)
}

fn within_bounds(cfg: &Config, c: &Control) -> bool {
    let r = &cfg.world.robot;
    c.steer.abs() <= r.steer_max && c.accel.abs() <= r.accel_max
}

#[test]
fn sizes_zeroed_after_validation_still_plan_for_every_planner() {
    for (field, zero) in [
        (
            "samples",
            (|c: &mut Config| c.planner.samples = 0) as fn(&mut Config),
        ),
        ("horizon", |c: &mut Config| c.planner.horizon = 0),
    ] {
        for kind in [ControllerKind::BaitAdapt, ControllerKind::Stackelberg] {
            let mut cfg = cfg();
            zero(&mut cfg);
            let c = kind.build(&cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
            let controls = controls_of(&cfg, c, 6);
            assert!(
                controls.iter().all(|c| within_bounds(&cfg, c)),
                "{field}, {kind:?}: {controls:?}"
            );
        }
    }
}

#[test]
fn a_temperature_that_is_not_positive_weighs_the_best_samples() {
    for t in [0.0, -1.0, f64::NAN] {
        let mut w = [0.0; 4];
        let min = bait::plan::mppi::mppi_weights(&[2.0, 1.0, f64::INFINITY, 1.0], t, &mut w);
        assert_eq!(min, 1.0);
        assert_eq!(w, [0.0, 0.5, 0.0, 0.5], "temperature {t}");
    }
    let mut cfg = cfg();
    cfg.planner.temperature = 0.0;
    let c = ControllerKind::BaitTrust.build(&cfg, stream(0, 0, 1, Purpose::Controller));
    assert!(controls_of(&cfg, c, 6).iter().all(|c| within_bounds(&cfg, c)));
}

#[test]
fn an_empty_action_grid_does_not_break_the_stackelberg_follower() {
    let mut cfg = cfg();
    cfg.human.accel_grid.clear();
    let kind = ControllerKind::Stackelberg;
    let mut c = kind.build(&cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
    let state = World::new(&cfg.world).reset();
    let posterior = posterior();
    let a = c.act(&first_step(&state, &posterior));
    assert!(within_bounds(&cfg, &a), "{a:?}");
}

#[test]
fn a_state_that_is_not_finite_gets_the_stop_and_says_so() {
    let cfg = cfg();
    let mut planner = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 5, Purpose::Controller));
    let posterior = posterior();
    let good = World::new(&cfg.world).reset();
    let stop = Control::new(0.0, -cfg.world.robot.accel_max);
    let mut rng = stream(0, 0, 5, Purpose::Controller);
    let p: &mut Planner = planner.planner_mut();
    for broken in [f64::NAN, f64::INFINITY] {
        let mut state = good;
        state.human.v = broken;
        assert_eq!(p.plan(&state, Control::default(), &posterior, &mut rng), stop);
        let d = p.mppi.diagnostics();
        assert!(d.fallback && d.gated_fraction == 1.0, "{d:?}");
        let column = costs_column(d);
        assert!(
            !column.contains("NaN") && column.contains("task_risk=inf"),
            "{column}"
        );
        assert_eq!(
            p.plan(&good, Control::new(f64::NAN, 0.0), &posterior, &mut rng),
            stop
        );
        let mut bad = posterior;
        bad.z[1] = broken;
        assert_eq!(p.plan(&good, Control::default(), &bad, &mut rng), stop);
    }
    // A finite input plans again.
    let a = p.plan(&good, Control::default(), &posterior, &mut rng);
    assert!(!p.mppi.diagnostics().fallback && within_bounds(&cfg, &a));
}

/// A cost term of constant value.
#[derive(Debug)]
struct Constant {
    name: &'static str,
    value: f64,
    in_gate: bool,
}

impl CostTerm for Constant {
    fn name(&self) -> &'static str {
        self.name
    }
    fn cost(&self, _: &StepView<'_>) -> f64 {
        self.value
    }
    fn in_gate(&self) -> bool {
        self.in_gate
    }
}

#[test]
fn a_term_that_is_not_finite_makes_its_rollouts_unusable_never_nan() {
    for value in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for in_gate in [false, true] {
            let cfg = cfg();
            let mut robot = Bait::new(BaitMode::Trust, &cfg, stream(0, 0, 1, Purpose::Controller));
            let term = Constant {
                name: "user.broken",
                value,
                in_gate,
            };
            robot.planner_mut().register_term(Arc::new(term)).unwrap();
            let state = World::new(&cfg.world).reset();
            let posterior = posterior();
            let a = robot.act(&first_step(&state, &posterior));
            assert!(within_bounds(&cfg, &a), "{a:?}");
            let d = robot.planner().mppi.diagnostics();
            // No rollout has a finite objective: the least-violating one, flagged.
            assert!(d.fallback, "{value}, gate {in_gate}: {d:?}");
            let w = robot.planner().mppi.weights();
            assert!(w.iter().all(|w| w.is_finite()) && (w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let column = costs_column(d);
            assert!(
                !column.contains("NaN") && column.contains("user.broken=inf"),
                "{column}"
            );
        }
    }
}

#[test]
fn a_term_list_changed_by_hand_is_refitted_before_the_next_plan() {
    let cfg = cfg();
    let mut robot = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 5, Purpose::Controller));
    // Through the objective's own register (not the planner's), and then its public list.
    let term = Constant {
        name: "user.flat",
        value: 0.5,
        in_gate: false,
    };
    robot.planner_mut().objective.register(Arc::new(term)).unwrap();
    let controls = episode(&cfg, robot).unwrap();
    assert!(controls.iter().all(|c| within_bounds(&cfg, c)));

    let mut robot = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 5, Purpose::Controller));
    robot.planner_mut().objective.belief.clear();
    robot.planner_mut().objective.task.pop();
    let state = World::new(&cfg.world).reset();
    let posterior = posterior();
    robot.act(&first_step(&state, &posterior));
    let names = robot.planner().mppi.diagnostics().term_names().to_vec();
    assert_eq!(names, robot.planner().objective.term_names());
}

#[test]
fn term_names_are_new_and_fit_the_costs_column() {
    let cfg = cfg();
    let mut robot = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 5, Purpose::Controller));
    let named = |name| {
        Arc::new(Constant {
            name,
            value: 0.0,
            in_gate: false,
        })
    };
    let p = robot.planner_mut();
    assert_eq!(
        p.register_term(named("task.lane")),
        Err(RegisterError::Duplicate("task.lane"))
    );
    assert_eq!(p.register_term(named("user.a")), Ok(()));
    assert_eq!(
        p.register_term(named("user.a")),
        Err(RegisterError::Duplicate("user.a"))
    );
    for bad in ["", "a;b", "a=b", "a,b", "a b", "a\nb", "a\"b"] {
        assert_eq!(
            p.register_term(named(bad)),
            Err(RegisterError::BadName(bad)),
            "{bad:?}"
        );
    }
    assert_eq!(p.objective.custom.len(), 1);
}

/// A controller that asks for what no car can do.
struct Wild(Control);

impl Controller for Wild {
    fn act(&mut self, _: &Observation<'_>) -> Control {
        self.0
    }
}

#[test]
fn the_session_applies_and_records_only_controls_the_car_can_apply() {
    let cfg = cfg();
    let r = &cfg.world.robot;
    let controls = episode(&cfg, Wild(Control::new(3.0, -1e12))).unwrap();
    assert!(
        controls
            .iter()
            .all(|c| *c == Control::new(r.steer_max, -r.accel_max)),
        "{controls:?}"
    );
    let stop = Control::new(0.0, -r.accel_max);
    for wild in [Control::new(f64::INFINITY, 0.0), Control::new(0.0, f64::NAN)] {
        let controls = episode(&cfg, Wild(wild)).unwrap();
        assert!(controls.iter().all(|c| *c == stop), "{controls:?}");
    }
    // The decision says when the stop stands in for a control that was not finite (a vehicle
    // bridge stops the car on it), and only then.
    let world = World::new(&cfg.world);
    for (controller, not_finite) in [
        (Wild(Control::new(0.0, f64::NAN)), true),
        (Wild(Control::new(3.0, -1e12)), false),
    ] {
        let mut s = Session::new(&cfg, controller, stream(0, 0, 5, Purpose::Filter)).unwrap();
        let first = s.begin_episode(world.reset()).unwrap();
        assert_eq!(first.not_finite, not_finite);
        let report = s.step(world.reset(), HumanInput::Grid(7)).unwrap();
        assert_eq!(report.next.map(|d| d.not_finite), Some(not_finite));
    }
}

#[test]
fn resync_holds_the_applied_control_within_the_robots_bounds() {
    let cfg = cfg();
    let world = World::new(&cfg.world);
    let mut s = keep_lane_session(&cfg);
    s.begin_episode(world.reset()).unwrap();
    s.resync(world.reset(), Control::new(9.0, 9.0)).unwrap();
    assert_eq!(s.robot_held(), world.robot.clip(Control::new(9.0, 9.0)));
}

#[test]
fn one_sample_that_is_the_nominal_is_refused_by_the_configuration() {
    let mut cfg = Config::default();
    cfg.planner.samples = 1;
    assert_eq!(cfg.validate().unwrap_err().field, "planner.samples");
    cfg.planner.keep_nominal_sample = false;
    cfg.validate().unwrap();
}

#[test]
fn huge_finite_states_and_controls_are_refused_or_clipped_never_summed_to_nan() {
    let cfg = cfg();
    let world = World::new(&cfg.world);
    let mut s = keep_lane_session(&cfg);
    s.begin_episode(world.reset()).unwrap();
    let mut far = world.reset();
    far.human.x = 1.7e308;
    assert!(matches!(
        s.step(far, HumanInput::Grid(7)),
        Err(SessionError::NonFiniteState { which: "observed" })
    ));
    far.human.x = 0.0;
    far.robot.v = -2e6;
    assert!(s.step(far, HumanInput::Grid(7)).is_err());
    let mut start = world.reset();
    start.human.theta = 1e7;
    let mut fresh = keep_lane_session(&cfg);
    assert!(fresh.begin_episode(start).is_err());
    // A continuous human control far beyond the car's bounds maps to the grid action its
    // clipped value is nearest to, whatever its sign (not to action 0 by overflow).
    let features = bait::human::FeatureModel::new(&world, &cfg.human);
    let hard_left_full = features.nearest_action(Control::new(1e308, 1e308));
    let hard_right_brake = features.nearest_action(Control::new(-1e308, -1e308));
    assert_eq!(features.actions()[hard_left_full], Control::new(0.1, 0.5));
    assert_eq!(features.actions()[hard_right_brake], Control::new(-0.1, -0.5));
}

/// A cost term that counts its calls.
#[derive(Debug, Default)]
struct Counting(std::sync::atomic::AtomicUsize);

impl CostTerm for Counting {
    fn name(&self) -> &'static str {
        "user.counting"
    }
    fn cost(&self, _: &StepView<'_>) -> f64 {
        self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        0.0
    }
}

#[test]
fn a_registered_term_is_called_once_per_rollout_step_and_no_more() {
    let mut cfg = cfg();
    // Not a multiple of the 8 rollouts scored side by side.
    cfg.planner.samples = 13;
    let mut robot = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 5, Purpose::Controller));
    let term = Arc::new(Counting::default());
    robot.planner_mut().register_term(term.clone()).unwrap();
    let state = World::new(&cfg.world).reset();
    let posterior = posterior();
    robot.act(&first_step(&state, &posterior));
    let h = cfg.planner.horizon;
    let calls = term.0.load(std::sync::atomic::Ordering::Relaxed);
    // The K samples, then the chosen plan's one rollout (twice if it was repaired).
    let repaired = usize::from(robot.planner().mppi.diagnostics().replaced_by.is_some());
    assert_eq!(calls, (13 + 1 + repaired) * h);
}

#[test]
fn zero_physics_substeps_set_after_validation_still_move_the_cars() {
    let mut cfg = cfg();
    cfg.world.sim_substeps = 0;
    let world = World::new(&cfg.world);
    let start = world.reset();
    let next = world.propagate(&start, Control::default(), Control::default());
    assert!(
        next.human.x > start.human.x && next.robot.x > start.robot.x,
        "{next:?}"
    );
}

#[test]
fn a_session_refuses_a_configuration_changed_in_code_naming_the_field() {
    // A Δt set to 0 after loading once ran silently (backwards, or a filter error that named
    // no field).
    for (field, set) in [
        ("world.dt", (|c: &mut Config| c.world.dt = 0.0) as fn(&mut Config)),
        ("world.dt", |c| c.world.dt = f64::NAN),
        ("filter.n_z", |c| c.filter.n_z = 0),
        ("planner.horizon", |c| c.planner.horizon = 0),
    ] {
        let mut cfg = cfg();
        set(&mut cfg);
        let kind = ControllerKind::KeepLane;
        let controller = kind.build(&cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
        match Session::new(&cfg, controller, stream(0, 0, 0, Purpose::Filter)) {
            Err(e @ SessionError::Config(_)) => assert!(e.to_string().contains(field), "{e}"),
            other => panic!("{field}: {:?}", other.map(|_| ())),
        }
    }
}
