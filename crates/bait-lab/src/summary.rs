//! The per-controller summary written to `summary.json` and printed by `bait run`: task
//! outcomes (lane progress per trial and per episode, merge success, collisions) and the Table I
//! metrics, all of them a function of the configuration alone; and, apart from it, the wall
//! time of the control steps written to `timing.json`, the one thing that differs from run to run.

use crate::experiment::ControllerRun;
use crate::metrics::{table1_defined, MeanStd};
use crate::records::StepTiming;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write;

/// Median and 99th percentile of a timing sample (ms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
}

impl Percentiles {
    /// Nearest-rank percentiles of `values` (zeros when empty).
    pub fn of(mut values: Vec<f64>) -> Self {
        if values.is_empty() {
            return Self {
                median: 0.0,
                p99: 0.0,
            };
        }
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values[((q * values.len() as f64).ceil() as usize).clamp(1, values.len()) - 1];
        Self {
            median: at(0.5),
            p99: at(0.99),
        }
    }
}

/// Mean and standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSe {
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean.
    pub se: f64,
}

impl From<MeanStd> for MeanSe {
    fn from(m: MeanStd) -> Self {
        Self {
            mean: m.mean,
            se: m.se(),
        }
    }
}

/// Summary of one controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    /// Trials run.
    pub trials: usize,
    /// Episodes per trial.
    pub episodes: usize,
    /// Total human lane progress per trial (sum over its episodes): mean and SE over trials.
    pub lane_progress_total: MeanSe,
    /// Mean human lane progress of each episode index over trials.
    pub lane_progress_per_episode: Vec<f64>,
    /// Fraction of all episodes with a successful merge.
    pub merge_success_rate: f64,
    /// Merge success rate of each episode index over trials.
    pub merge_success_per_episode: Vec<f64>,
    /// Number of episodes that ended in a collision.
    pub collisions: usize,
    /// Mean φ^GT at the end of each episode index over trials (humans with a known latent
    /// state only).
    pub phi_gt_end_per_episode: Option<Vec<f64>>,
    /// Mean β of each episode index (controllers with an arbiter).
    pub beta_per_episode: Option<Vec<f64>>,
    /// Table I: metric → mean (std) over all steps. A metric no step defines (H-ADE and H-FDE
    /// when the episodes are shorter than the planner horizon) is left out: absent from
    /// `summary.json`, "—" in the tables.
    pub table1: BTreeMap<String, MeanStd>,
}

/// The whole summary: controller name → summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Per controller, in run order of names (sorted).
    pub controllers: BTreeMap<String, ControllerSummary>,
}

/// Wall time of one controller's control steps on this machine (ms; differs from run to run).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerTiming {
    /// One control step: filter plus planner.
    pub step_time_ms: Percentiles,
    /// The filter update.
    pub filter_time_ms: Percentiles,
    /// The controller's decision.
    pub plan_time_ms: Percentiles,
}

impl ControllerTiming {
    /// The percentiles of the steps timed in `steps`.
    pub fn of<'a>(steps: impl Iterator<Item = &'a StepTiming> + Clone) -> Self {
        Self {
            step_time_ms: Percentiles::of(steps.clone().map(|t| t.filter_ms + t.plan_ms).collect()),
            filter_time_ms: Percentiles::of(steps.clone().map(|t| t.filter_ms).collect()),
            plan_time_ms: Percentiles::of(steps.map(|t| t.plan_ms).collect()),
        }
    }
}

/// The step timing of every controller (`timing.json`): controller name → timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Per controller, in run order of names (sorted).
    pub controllers: BTreeMap<String, ControllerTiming>,
}

/// The step timing of every controller's recorded steps.
pub fn time_controllers(runs: &[ControllerRun]) -> Timing {
    Timing {
        controllers: runs
            .iter()
            .map(|run| (run.name().to_string(), ControllerTiming::of(run.timing())))
            .collect(),
    }
}

/// Mean of `f` for each episode index over the trials that have a value (0 where none has).
fn per_episode(
    run: &ControllerRun,
    n: usize,
    f: impl Fn(&crate::records::EpisodeRecord) -> Option<f64>,
) -> Vec<f64> {
    let mut sums = vec![0.0; n];
    let mut counts = vec![0usize; n];
    for e in run.episodes() {
        if let Some(v) = f(e).filter(|_| e.episode < n) {
            sums[e.episode] += v;
            counts[e.episode] += 1;
        }
    }
    sums.iter()
        .zip(&counts)
        .map(|(s, &c)| if c == 0 { 0.0 } else { s / c as f64 })
        .collect()
}

/// Summarises one controller's trials.
pub fn summarise_controller(run: &ControllerRun) -> ControllerSummary {
    let episodes = run.trials.iter().map(|t| t.episodes.len()).max().unwrap_or(0);
    let totals: Vec<f64> = run
        .trials
        .iter()
        .map(|t| t.episodes.iter().map(|e| e.lane_progress).sum())
        .collect();
    let n_eps = run.episodes().count().max(1);
    let merged = run.episodes().filter(|e| e.merged).count();
    let has_beta = run.episodes().any(|e| e.beta.is_some());
    let has_truth = run.episodes().any(|e| e.phi_gt_end.is_some());
    ControllerSummary {
        trials: run.trials.len(),
        episodes,
        lane_progress_total: MeanStd::of(&totals).into(),
        lane_progress_per_episode: per_episode(run, episodes, |e| Some(e.lane_progress)),
        merge_success_rate: merged as f64 / n_eps as f64,
        merge_success_per_episode: per_episode(run, episodes, |e| Some(f64::from(u8::from(e.merged)))),
        collisions: run.episodes().filter(|e| e.collision).count(),
        phi_gt_end_per_episode: has_truth.then(|| per_episode(run, episodes, |e| e.phi_gt_end)),
        beta_per_episode: has_beta.then(|| per_episode(run, episodes, |e| e.beta)),
        table1: table1_defined(run.steps()),
    }
}

/// Summarises every controller.
pub fn summarise(runs: &[ControllerRun]) -> Summary {
    Summary {
        controllers: runs
            .iter()
            .map(|r| (r.name().to_string(), summarise_controller(r)))
            .collect(),
    }
}

/// A plain-text table of the summary and the step timing for the terminal.
pub fn render(summary: &Summary, timing: &Timing) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<28} {:>16} {:>8} {:>6} {:>16} {:>9} {:>9}",
        "controller", "progress ± SE", "merge", "coll", "step ms median", "p99", "filter"
    );
    for (name, c) in &summary.controllers {
        let t = timing.controllers.get(name);
        let ms = |of: fn(&ControllerTiming) -> f64| t.map_or("—".to_string(), |t| format!("{:.3}", of(t)));
        let _ = writeln!(
            s,
            "{:<28} {:>9.1} ± {:<4.1} {:>8.3} {:>6} {:>16} {:>9} {:>9}",
            name,
            c.lane_progress_total.mean,
            c.lane_progress_total.se,
            c.merge_success_rate,
            c.collisions,
            ms(|t| t.step_time_ms.median),
            ms(|t| t.step_time_ms.p99),
            ms(|t| t.filter_time_ms.median),
        );
    }
    let _ = writeln!(s, "\nTable I, step-wise mean (std):");
    let _ = write!(s, "{:<28}", "controller");
    for m in crate::metrics::TABLE1_METRICS {
        let _ = write!(s, " {m:>15}");
    }
    let _ = writeln!(s);
    for (name, c) in &summary.controllers {
        let _ = write!(s, "{name:<28}");
        for m in crate::metrics::TABLE1_METRICS {
            let cell = c
                .table1
                .get(m)
                .map_or("—".to_string(), |v| format!("{:.3} ({:.3})", v.mean, v.std));
            let _ = write!(s, " {cell:>15}");
        }
        let _ = writeln!(s);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let p = Percentiles::of((1..=100).map(f64::from).collect());
        assert_eq!(p.median, 50.0);
        assert_eq!(p.p99, 99.0);
        assert_eq!(Percentiles::of(vec![3.0]).p99, 3.0);
    }

    #[test]
    fn a_controller_summary_is_its_episodes_counted_by_hand() {
        use crate::records::EpisodeRecord;
        let kind = bait::control::ControllerKind::KeepLane;
        let episode = |trial, episode, lane_progress, merged, collision, phi_gt_end, beta| EpisodeRecord {
            controller: kind.name().into(),
            trial,
            episode,
            lane_progress,
            merged,
            collision,
            min_distance: 3.0,
            phi_gt_end,
            phi_hat_end: 0.5,
            beta,
            offroad_steps: 0,
            steps: 75,
        };
        let trial = |trial, episodes| crate::runner::TrialResult {
            controller: kind.name().into(),
            trial,
            episodes,
            steps: Vec::new(),
            timing: Vec::new(),
        };
        // Trial 0 has two episodes, trial 1 three: the third episode's means are trial 1's.
        let run = ControllerRun {
            robot: kind.into(),
            trials: vec![
                trial(
                    0,
                    vec![
                        episode(0, 0, 10.0, true, false, Some(0.5), Some(1.0)),
                        episode(0, 1, 20.0, false, false, Some(0.7), Some(0.0)),
                    ],
                ),
                trial(
                    1,
                    vec![
                        episode(1, 0, 30.0, true, true, Some(0.9), Some(1.0)),
                        episode(1, 1, 40.0, true, false, Some(0.3), Some(1.0)),
                        episode(1, 2, 5.0, false, false, None, None),
                    ],
                ),
            ],
        };
        let c = summarise_controller(&run);
        assert_eq!((c.trials, c.episodes, c.collisions), (2, 3, 1));
        // Totals 30 and 75: mean 52.5, std 45/√2, SE std/√2 = 22.5.
        assert_eq!(c.lane_progress_total.mean, 52.5);
        assert!(
            (c.lane_progress_total.se - 22.5).abs() < 1e-12,
            "{:?}",
            c.lane_progress_total
        );
        assert_eq!(c.merge_success_rate, 3.0 / 5.0);
        assert_eq!(c.lane_progress_per_episode, [20.0, 30.0, 5.0]);
        assert_eq!(c.merge_success_per_episode, [1.0, 0.5, 0.0]);
        // Episode 2 has no φ^GT and no β: 0, not a mean over the episodes that lack them.
        assert_eq!(c.phi_gt_end_per_episode.unwrap(), [0.7, 0.5, 0.0]);
        assert_eq!(c.beta_per_episode.unwrap(), [1.0, 0.5, 0.0]);
    }

    #[test]
    fn a_metric_no_step_defines_is_left_out_and_shown_as_a_dash() {
        // Two-step episodes, shorter than the planner horizon: no step has an H-step
        // prediction to score. H-ADE and H-FDE once read `0.000 (0.000)`, with
        // `{"mean": 0.0, "std": 0.0, "n": 0}` in summary.json.
        let mut cfg = bait::Config::default();
        cfg.experiment.episodes = 1;
        cfg.experiment.steps = 2;
        assert!(cfg.experiment.steps < cfg.planner.horizon);
        let kind = bait::control::ControllerKind::ScriptedMerge;
        let run = ControllerRun {
            robot: kind.into(),
            trials: vec![crate::runner::run_trial(&cfg, kind, 0).unwrap()],
        };
        let summary = summarise(&[run]);
        let t1 = &summary.controllers[kind.name()].table1;
        assert!(t1["ade_1"].n > 0, "{t1:?}");
        assert!(!t1.contains_key("ade_h") && !t1.contains_key("fde_h"), "{t1:?}");
        let json = serde_json::to_value(&summary).unwrap();
        let keys: Vec<&String> = json["controllers"][kind.name()]["table1"]
            .as_object()
            .unwrap()
            .keys()
            .collect();
        assert_eq!(keys, ["ade_1", "phi_bce", "phi_mse", "z_cos", "z_mse"]);
        let text = render(
            &summary,
            &Timing {
                controllers: BTreeMap::new(),
            },
        );
        let row = text.lines().last().unwrap();
        let cells: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cells[0], kind.name());
        assert_eq!(cells[cells.len() - 2..], ["—", "—"], "{text}");
    }
}
