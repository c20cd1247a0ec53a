//! A robot and an observer of the loop written outside `bait`: a robot that keeps its own lane
//! at a steady speed ([`Controller`]), driven by the batch runner against the simulated
//! subject, and an observer ([`TrialObserver`]) that counts the interacting steps and the
//! merges as the trial runs. A robot that never leaves its lane never merges; the example
//! checks that it did not.
//!
//! `cargo run -p bait-lab --example custom_robot`

use bait::control::{Controller, Observation};
use bait::sim::Control;
use bait::Config;
use bait_lab::runner::{
    run_trial_observed, simulated_subject_on, EpisodeContext, Robot, StepContext, TrialObserver,
};

/// Steers back to the centre of its own lane (y = `lane_y`) and holds its speed.
struct LaneKeeper {
    lane_y: f64,
}

impl Controller for LaneKeeper {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        let robot = &obs.state.robot;
        Control::new(-0.05 * (robot.y - self.lane_y) - robot.theta, 0.0)
    }
}

/// Counts what the loop tells it.
#[derive(Default)]
struct Counts {
    interacting_steps: usize,
    episodes: usize,
    merges: usize,
}

impl TrialObserver for Counts {
    fn on_step(&mut self, ctx: &StepContext<'_>) {
        self.interacting_steps += usize::from(ctx.report.interacting);
    }

    fn on_episode(&mut self, ctx: &EpisodeContext<'_>) {
        self.episodes += 1;
        self.merges += usize::from(ctx.summary.outcome.merged);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = Config::default();
    cfg.experiment.episodes = 3;
    // A stream id of its own, none of the built-in controllers' (`ControllerKind::stream_id`:
    // 1 to the number of kinds).
    let stream_id = 1000;
    let mut robot = LaneKeeper {
        lane_y: cfg.world.robot.y0,
    };
    let mut counts = Counts::default();
    let robot_ref = Robot {
        controller: &mut robot,
        name: "lane-keeper",
        stream_id,
    };
    run_trial_observed(
        &cfg,
        robot_ref,
        0,
        &mut simulated_subject_on(&cfg, stream_id, 0),
        &mut [&mut counts],
    )?;
    println!(
        "lane-keeper: {} episodes, {} interacting steps, {} merges",
        counts.episodes, counts.interacting_steps, counts.merges
    );
    assert_eq!(counts.episodes, 3);
    assert_eq!(counts.merges, 0, "a robot that keeps its lane never merges");
    Ok(())
}
