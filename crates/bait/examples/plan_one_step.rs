//! One planning step: a posterior in, the robot's control out, with the plan's named cost
//! breakdown (paper §IV-B).
//!
//! `cargo run --example plan_one_step`

use bait::control::{Bait, BaitMode, Controller, Observation};
use bait::filter::Posterior;
use bait::human::latent::z_target;
use bait::plan::CostSummary;
use bait::rng::{stream, Purpose};
use bait::sim::{Control, World};
use bait::Config;

fn main() {
    let cfg = Config::default();
    let world = World::new(&cfg.world);
    let state = world.reset();
    // A human believed to be undecided about the robot (φ̂ = 0.5), with the strategy that
    // belief implies and the three fixed weights.
    let phi = 0.5;
    let z = z_target(phi, cfg.human.z_cons, cfg.human.z_aggr);
    let f = cfg.human.z_fixed;
    let posterior = Posterior {
        phi,
        z: [z[0], z[1], f[0], f[1], f[2]],
        b_y: 0.5,
        phi_var: 0.0,
    };
    for mode in [BaitMode::Trust, BaitMode::Influence] {
        let mut robot = Bait::new(mode, &cfg, stream(0, 0, 1, Purpose::Controller));
        let control = robot.act(&Observation {
            episode: 0,
            step: 0,
            state: &state,
            robot_prev: Control::default(),
            posterior: &posterior,
            interacting: world.interacting(&state),
        });
        let mut costs = CostSummary::default();
        costs.fill_from(robot.diagnostics().expect("BAIT plans"));
        println!(
            "{mode:?}: steer {:+.3} rad, accel {:+.3} m/s², plan of {} steps\n  {costs}",
            control.steer,
            control.accel,
            robot.plan().len()
        );
    }
}
