//! Any human can be driven by the runner: a driver without a known latent state (here one
//! that replays a fixed action pattern, as a log or a live driver would) runs end to end, its
//! records leave the ground truth empty, and Table I keeps only the metrics it can compute.

use bait::control::ControllerKind;
use bait::human::{EpisodeEnd, HumanAgent, HumanView};
use bait::sim::Control;
use bait::sim::JointState;
use bait::Config;
use bait_lab::metrics::table1;
use bait_lab::runner::{build_controller, run_trial, run_trial_with, simulated_subject_on, Robot};

/// Accelerates gently and holds its lane, as a recorded driver might.
struct ReplayedDriver {
    steps: usize,
    /// The last state each episode showed it to act in, and how the runner said it ended.
    ends: Vec<(JointState, EpisodeEnd)>,
    last_seen: JointState,
}

impl HumanAgent for ReplayedDriver {
    fn end_episode(&mut self, end: &EpisodeEnd) {
        self.ends.push((self.last_seen, *end));
    }

    fn act(&mut self, view: &HumanView<'_>) -> usize {
        self.steps += 1;
        self.last_seen = *view.state;
        let accel = if self.steps.is_multiple_of(3) { 0.0 } else { 0.25 };
        view.features
            .nearest_action(Control::new(-0.2 * view.state.human.theta, accel))
    }
}

fn small() -> Config {
    let mut cfg = Config::default();
    cfg.experiment.trials = 1;
    cfg.experiment.episodes = 2;
    cfg.experiment.steps = 15;
    cfg
}

#[test]
fn a_driver_without_ground_truth_runs_end_to_end() {
    let cfg = small();
    let mut driver = ReplayedDriver {
        steps: 0,
        ends: Vec::new(),
        last_seen: JointState::default(),
    };
    let kind = ControllerKind::BaitAdapt;
    let mut controller = build_controller(&cfg, kind, 0);
    let robot = Robot {
        controller: &mut *controller,
        name: kind.name(),
        stream_id: kind.stream_id(),
    };
    let t = run_trial_with(&cfg, robot, 0, &mut driver).unwrap();
    assert_eq!(t.episodes.len(), 2);
    assert_eq!(driver.steps, t.steps.len());
    // Each episode's end tells the driver its outcome and the state after its last action.
    assert_eq!(driver.ends.len(), 2);
    for ((seen, end), e) in driver.ends.iter().zip(&t.episodes) {
        assert_eq!(
            (end.merged, end.collision, end.lane_progress),
            (e.merged, e.collision, e.lane_progress)
        );
        assert!(
            end.state.human.x > seen.human.x,
            "the final state, one step past the last seen"
        );
    }
    assert!(t
        .steps
        .iter()
        .all(|r| r.phi_gt.is_none() && r.z_gt_progress.is_none() && r.overlay.is_empty()));
    assert!(t.steps.iter().all(|r| r.phi_hat.is_finite() && r.b_y.is_finite()));
    let m = table1(&t.steps);
    assert_eq!(m["phi_mse"].n, 0, "no ground truth, no φ error");
    assert_eq!(m["z_cos"].n, 0);
    assert!(m["ade_1"].n > 0 && m["ade_1"].mean.is_finite());
}

#[test]
fn the_simulated_subject_reports_its_ground_truth() {
    let t = run_trial(&small(), ControllerKind::ScriptedMerge, 0).unwrap();
    assert!(t
        .steps
        .iter()
        .all(|r| r.phi_gt.is_some_and(|p| p > 0.0 && p < 1.0)));
    assert!(t.episodes.iter().all(|e| e.phi_gt_end.is_some()));
}

/// The human's actions in trial 0 against `keep-lane` (which uses no randomness), with the
/// robot's random streams under `stream_id`.
fn human_actions_against_keep_lane(cfg: &Config, stream_id: u64) -> Vec<usize> {
    let kind = ControllerKind::KeepLane;
    let mut controller = build_controller(cfg, kind, 0);
    let robot = Robot {
        controller: &mut *controller,
        name: kind.name(),
        stream_id,
    };
    let t = run_trial_with(cfg, robot, 0, &mut simulated_subject_on(cfg, stream_id, 0)).unwrap();
    t.steps.iter().map(|r| r.human_action).collect()
}

/// With `experiment.shared_human_noise` (the default) a subject meets every robot with the
/// same noise, so against the same robot behaviour it drives the same way whatever the
/// robot's stream id; with per-controller noise it does not.
#[test]
fn the_subjects_noise_is_shared_by_every_controller_unless_configured_otherwise() {
    let mut cfg = small();
    cfg.experiment.episodes = 3;
    assert!(cfg.experiment.shared_human_noise);
    let a = human_actions_against_keep_lane(&cfg, 1);
    assert_eq!(a, human_actions_against_keep_lane(&cfg, 2));
    cfg.experiment.shared_human_noise = false;
    let b = human_actions_against_keep_lane(&cfg, 1);
    assert_ne!(b, human_actions_against_keep_lane(&cfg, 2));
}
