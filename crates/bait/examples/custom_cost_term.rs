//! User-defined cost terms: comfort costs on the robot's lateral acceleration and on its jerk
//! (the change of its acceleration command from the action before), written outside `bait`,
//! registered on BAIT-adapt's objective, and visible by name in the per-step cost breakdown
//! (the `costs` column of `steps.csv`) of a closed-loop episode.
//!
//! `cargo run --example custom_cost_term`

use bait::control::{Bait, BaitMode};
use bait::plan::{CostTerm, StepView};
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{Control, World};
use bait::Config;
use std::sync::Arc;

/// Squared lateral acceleration of the robot, v²·sin β / l_r with β = atan(½·tan δ), weighted:
/// a soft comfort cost outside the CVaR gate.
#[derive(Debug)]
struct LateralComfort {
    weight: f64,
    half_length: f64,
}

impl CostTerm for LateralComfort {
    fn name(&self) -> &'static str {
        "comfort.lateral"
    }

    fn cost(&self, step: &StepView<'_>) -> f64 {
        let beta = (0.5 * step.action.steer.tan()).atan();
        let a_lat = step.after.robot.v.powi(2) * beta.sin() / self.half_length;
        self.weight * a_lat * a_lat
    }
}

/// Squared jerk of the robot's acceleration command, ((a^t − a^{t−1})/Δt)², weighted: the
/// action before the step's is the rollout's previous one, or at its first step the action
/// the robot last applied.
#[derive(Debug)]
struct Jerk {
    weight: f64,
    dt: f64,
}

impl CostTerm for Jerk {
    fn name(&self) -> &'static str {
        "comfort.jerk"
    }

    fn cost(&self, step: &StepView<'_>) -> f64 {
        let jerk = (step.action.accel - step.prev_action.accel) / self.dt;
        self.weight * jerk * jerk
    }
}

fn main() {
    let mut cfg = Config::default();
    cfg.experiment.steps = 6;
    let world = World::new(&cfg.world);
    let mut robot = Bait::new(BaitMode::Adapt, &cfg, stream(0, 0, 5, Purpose::Controller));
    robot
        .planner_mut()
        .register_term(Arc::new(LateralComfort {
            weight: 2.0,
            half_length: 0.5 * world.robot.length,
        }))
        .expect("a new name without separators");
    robot
        .planner_mut()
        .register_term(Arc::new(Jerk {
            weight: 0.5,
            dt: cfg.world.dt,
        }))
        .expect("a new name without separators");
    let mut session =
        Session::new(&cfg, robot, stream(0, 0, 5, Purpose::Filter)).expect("a valid configuration");

    let mut state = world.reset();
    let mut control = session.begin_episode(state).expect("a fresh session").control;
    // The human holds its lane at a steady speed.
    let human = Control::new(0.0, 0.06);
    loop {
        state = world.propagate(&state, control, human);
        let report = session
            .step(state, HumanInput::Continuous(human))
            .expect("finite states");
        let costs = report.costs.expect("BAIT plans");
        let term = |wanted: &str| {
            costs
                .terms
                .iter()
                .find(|(name, _)| *name == wanted)
                .map(|&(_, v)| v)
                .expect("a registered term is in the breakdown")
        };
        println!(
            "step {}: comfort.lateral = {:.6}, comfort.jerk = {:.6}\n  costs: {costs}",
            report.step,
            term("comfort.lateral"),
            term("comfort.jerk")
        );
        match report.next {
            Some(next) => control = next.control,
            None => break,
        }
    }
    session.end_episode().expect("the episode is open");
}
