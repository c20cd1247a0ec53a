//! The displacement errors of Table I (1-ADE, H-ADE, H-FDE; SPEC §7) in the step records are
//! those of each step's predicted human positions against the positions the human then
//! reached, computed here from the session's own step reports by the textbook formulas.

use bait::control::ControllerKind;
use bait::Config;
use bait_lab::runner::{
    build_controller, run_trial, run_trial_observed, simulated_subject_on, EpisodeContext, Robot,
    StepContext, TrialObserver,
};

/// One episode as the session reported it: every step's predicted human positions, and the
/// human's position after each step.
#[derive(Default)]
struct Episode {
    predicted: Vec<Vec<(f64, f64)>>,
    reached: Vec<(f64, f64)>,
}

/// Keeps the reports' positions, episode by episode.
#[derive(Default)]
struct Positions {
    episodes: Vec<Episode>,
    open: Episode,
}

impl TrialObserver for Positions {
    fn on_step(&mut self, ctx: &StepContext<'_>) {
        let r = ctx.report;
        self.open
            .predicted
            .push(r.predicted.iter().map(|s| (s.human.x, s.human.y)).collect());
        self.open.reached.push((r.to.human.x, r.to.human.y));
    }
    fn on_episode(&mut self, _ctx: &EpisodeContext<'_>) {
        self.episodes.push(std::mem::take(&mut self.open));
    }
}

fn distance(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

#[test]
fn the_records_errors_are_the_predictions_against_the_positions_reached() {
    let mut cfg = Config::default();
    cfg.experiment.trials = 1;
    cfg.experiment.episodes = 2;
    cfg.experiment.steps = 12;
    let h = cfg.planner.horizon;
    assert!(h >= 2, "the test tells the 1-step error from the H-step ones");
    let kind = ControllerKind::BaitAdapt;

    let mut positions = Positions::default();
    let mut controller = build_controller(&cfg, kind, 0);
    let mut human = simulated_subject_on(&cfg, kind.stream_id(), 0);
    let robot = Robot {
        controller: &mut *controller,
        name: kind.name(),
        stream_id: kind.stream_id(),
    };
    run_trial_observed(&cfg, robot, 0, &mut human, &mut [&mut positions]).unwrap();
    let records = run_trial(&cfg, kind, 0).unwrap().steps;

    let mut rows = records.iter();
    let mut checked = [0usize; 3];
    for ep in &positions.episodes {
        let steps = ep.reached.len();
        for (t, predicted) in ep.predicted.iter().enumerate() {
            let row = rows.next().expect("a record per reported step");
            assert_eq!(predicted.len(), h, "step {t}: H predicted positions");
            // Prediction k of step t is of the position after step t + k.
            let errors: Vec<f64> = predicted
                .iter()
                .enumerate()
                .take_while(|(k, _)| t + k < steps)
                .map(|(k, &p)| distance(p, ep.reached[t + k]))
                .collect();
            let close = |got: Option<f64>, want: f64, what: &str| {
                let got = got.unwrap_or_else(|| panic!("step {t}: {what} missing"));
                assert!(
                    (got - want).abs() <= 1e-12 * want.max(1.0),
                    "step {t}: {what} {got}, want {want}"
                );
            };
            // Every step is followed by the position it predicted first; the H-step errors
            // need the whole horizon inside the episode.
            close(row.ade_1, errors[0], "1-ADE");
            checked[0] += 1;
            if t + h <= steps {
                let mean = errors.iter().sum::<f64>() / h as f64;
                close(row.ade_h, mean, "H-ADE");
                close(row.fde_h, errors[h - 1], "H-FDE");
                checked[1] += 1;
                if errors[0] != errors[h - 1] {
                    checked[2] += 1;
                }
            } else {
                assert_eq!(
                    (row.ade_h, row.fde_h),
                    (None, None),
                    "step {t}: horizon past the end"
                );
            }
        }
    }
    assert!(rows.next().is_none(), "no record without a reported step");
    assert!(
        checked[0] > 10 && checked[1] > 5,
        "enough errors checked: {checked:?}"
    );
    assert!(
        checked[2] > 0,
        "the first and the last error differ somewhere: {checked:?}"
    );
}
