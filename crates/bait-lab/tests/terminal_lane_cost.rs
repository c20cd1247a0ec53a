//! The terminal lane cost is what lets `bait-trust` merge (docs/model.md §7): with the default
//! weight the trust planner completes its first-episode merge, while the subject is still
//! unsure of it (in later episodes the human, who has read it as yielding, may block it:
//! docs/model.md §7.1); with the weight at 0 its 5-step horizon never sees a merge pay off
//! against the trust cost of crossing φ̂ = 0.5, and the robot stays out of the human's lane in
//! every episode.

use bait::control::ControllerKind;
use bait::Config;
use bait_lab::runner::run_trial;

fn episodes_of_trust(lane_terminal: f64) -> Vec<(bool, f64)> {
    let mut cfg = Config::default();
    cfg.experiment.episodes = 2;
    cfg.planner.task.lane_terminal = lane_terminal;
    let trial = run_trial(&cfg, ControllerKind::BaitTrust, 0).expect("trial runs");
    trial
        .episodes
        .iter()
        .map(|e| {
            let closest = trial
                .steps
                .iter()
                .filter(|s| s.episode == e.episode)
                .map(|s| s.robot_y.abs())
                .fold(f64::INFINITY, f64::min);
            (e.merged, closest)
        })
        .collect()
}

#[test]
fn bait_trust_merges_with_the_terminal_lane_cost_and_not_without() {
    assert_eq!(Config::default().planner.task.lane_terminal, 7.0);
    let with = episodes_of_trust(7.0);
    let without = episodes_of_trust(0.0);
    assert!(with[0].0, "with the terminal cost, first episode: {with:?}");
    assert!(
        without.iter().all(|&(merged, closest)| !merged && closest > 5.0),
        "without it the robot keeps out of the human's lane (|y_R| > 5 m): {without:?}"
    );
}
