//! The terminal lane cost is what lets `bait-trust` merge (docs/model.md §7): without it its
//! 5-step horizon rarely sees a merge pay off against the trust cost of crossing φ̂ = 0.5, so
//! over three subjects' first two episodes the trust planner merges and reaches the human's
//! lane more often with the default weight than with the weight at 0 (in later episodes the
//! human, who has read it as yielding, may block it: docs/model.md §7.1).

use bait::control::ControllerKind;
use bait::Config;
use bait_lab::runner::run_trial;

/// (merged, closest |y_R| to the human's lane centre) per episode of `trial`.
fn episodes_of_trust(lane_terminal: f64, trial: usize) -> Vec<(bool, f64)> {
    let mut cfg = Config::default();
    cfg.experiment.episodes = 2;
    cfg.planner.task.lane_terminal = lane_terminal;
    let trial = run_trial(&cfg, ControllerKind::BaitTrust, trial).expect("trial runs");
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
fn bait_trust_merges_more_with_the_terminal_lane_cost() {
    assert_eq!(Config::default().planner.task.lane_terminal, 7.0);
    // Three subjects (trials), each with its own random streams: merges (ahead of the human)
    // and episodes that reach the human's lane (|y_R| < 2.5 m), with the cost and without.
    let count = |lane_terminal: f64| {
        (0..3)
            .flat_map(|trial| episodes_of_trust(lane_terminal, trial))
            .fold((0, 0), |(m, r), (merged, closest)| {
                (m + usize::from(merged), r + usize::from(closest < 2.5))
            })
    };
    let (with_merged, with_reached) = count(7.0);
    let (without_merged, without_reached) = count(0.0);
    eprintln!(
        "with: {with_merged} merged, {with_reached} reached; without: {without_merged}, {without_reached}"
    );
    assert!(
        with_merged > without_merged && with_reached > without_reached,
        "with the terminal cost {with_merged} merges ({with_reached} reach the lane), \
         without {without_merged} ({without_reached}) of 6 episodes"
    );
}
