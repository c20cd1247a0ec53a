//! A robot and an observer of the loop written outside `bait`: a robot that keeps its own lane
//! at a steady speed ([`Controller`]), driven by the batch runner against the simulated
//! subject, and an observer ([`TrialObserver`]) that counts the interacting steps and the
//! merges as the trial runs. A robot that never leaves its lane never merges; the example
//! checks that it did not. Then the same robot runs in a whole experiment beside the built-in
//! `scripted-merge` ([`OwnRobot`], [`run_experiment`]): trials in parallel, shards that resume,
//! the records and `summary.json` of both.
//!
//! `cargo run -p bait-lab --example custom_robot`

use bait::control::{Controller, ControllerKind, Observation};
use bait::rng::StreamRng;
use bait::sim::Control;
use bait::Config;
use bait_lab::experiment::{run_experiment, Contender, OwnRobot, RunPlan};
use bait_lab::runner::{
    run_trial_observed, simulated_subject_on, EpisodeContext, Robot, StepContext, TrialObserver,
};

/// Steers back to the centre of its own lane (y = `lane_y`) and holds its speed.
struct LaneKeeper {
    lane_y: f64,
}

impl LaneKeeper {
    /// The lane keeper of the robot's lane in `cfg`'s scene.
    fn of(cfg: &Config) -> Self {
        Self {
            lane_y: cfg.world.robot.y0,
        }
    }
}

impl Controller for LaneKeeper {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        let robot = &obs.state.robot;
        Control::new(-0.05 * (robot.y - self.lane_y) - robot.theta, 0.0)
    }
}

/// The lane keeper as a robot of the batch experiment: its name, its random streams' id and
/// how to build it for a trial.
struct LaneKeeperRobot;

impl OwnRobot for LaneKeeperRobot {
    fn name(&self) -> &str {
        "lane-keeper"
    }

    /// A stream id of its own, none of the built-in controllers' (ids from 1000 on are free).
    fn stream_id(&self) -> u64 {
        1000
    }

    fn build(&self, cfg: &Config, _rng: StreamRng) -> Box<dyn Controller + Sync> {
        Box::new(LaneKeeper::of(cfg))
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
    // One trial, driven by hand with an observer: the robot, its name and stream id.
    let stream_id = LaneKeeperRobot.stream_id();
    let mut robot = LaneKeeper::of(&cfg);
    let mut counts = Counts::default();
    let robot_ref = Robot {
        controller: &mut robot,
        name: LaneKeeperRobot.name(),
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

    // The same robot in a whole experiment, beside a built-in controller.
    cfg.experiment.trials = 2;
    cfg.experiment.episodes = 2;
    let out = std::env::temp_dir().join(format!("bait-custom-robot-{}", std::process::id()));
    let plan = RunPlan::new(
        [
            ControllerKind::ScriptedMerge.into(),
            Contender::Own(std::sync::Arc::new(LaneKeeperRobot)),
        ],
        &out,
    );
    let done = run_experiment(&cfg, &plan, &|_| {});
    let _ = std::fs::remove_dir_all(&out);
    let done = done?;
    for (name, c) in &done.summary.controllers {
        println!(
            "{name}: lane progress {:.1} ± {:.1} over {} trials, merge success {:.2}",
            c.lane_progress_total.mean, c.lane_progress_total.se, c.trials, c.merge_success_rate
        );
    }
    let keeper = &done.summary.controllers["lane-keeper"];
    assert_eq!(keeper.trials, 2);
    assert_eq!(
        keeper.merge_success_rate, 0.0,
        "a robot that keeps its lane never merges"
    );
    Ok(())
}
