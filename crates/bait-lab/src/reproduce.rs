//! `bait reproduce`: the paper's simulation experiment in one call — every controller of
//! SPEC §6 plus the transparent-assertive ablation, the statistics on the trial totals, the
//! figures and the report.
//!
//! Outputs in the folder: `config.toml`, `<controller>/{episodes,steps,timing}.csv` (and the
//! per-trial shards that make a killed run resumable), `summary.json`, `stats.json`,
//! `report.md`, `timing.json`, `timing.md`, `figures/*.{svg,png}`. Everything but the
//! wall-clock timings (the files named `timing.*`) is byte-identical for a given
//! configuration, whatever the thread count and however often the run was interrupted and
//! resumed.

use crate::experiment::{
    files, run_experiment, ControllerRun, Experiment, ExperimentError, Progress, RunPlan,
};
use crate::records::{write_atomic, write_json};
use crate::stats::{bonferroni, pairwise_paired_t_each, rm_anova, LongTable, PairwiseT, RmAnova, StatsError};
use crate::summary::{Summary, Timing};
use bait::control::ControllerKind;
use bait::Config;
use serde::Serialize;
use std::path::PathBuf;

/// The controllers compared by the repeated-measures ANOVA (the paper's Fig. "lane progress").
pub const ANOVA_CONTROLLERS: [ControllerKind; 5] = [
    ControllerKind::Stackelberg,
    ControllerKind::BeliefEntropyStackelberg,
    ControllerKind::BaitTrust,
    ControllerKind::BaitInfl,
    ControllerKind::BaitAdapt,
];

/// The ablation run beside them.
pub const ABLATION: ControllerKind = ControllerKind::TransparentAssertive;

/// The ablation's paired tests (against bait-trust and bait-infl), the family its
/// Bonferroni correction counts.
pub const ABLATION_PAIRS: usize = 2;

/// Every controller `bait reproduce` runs, in report order.
pub fn paper_controllers() -> Vec<ControllerKind> {
    ANOVA_CONTROLLERS
        .iter()
        .copied()
        .chain(std::iter::once(ABLATION))
        .collect()
}

/// The statistics written to `stats.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    /// What was tested.
    pub dependent_variable: String,
    /// Conditions of the ANOVA, in order.
    pub conditions: Vec<String>,
    /// Repeated-measures one-way ANOVA on the trial totals (subjects = trials); `None` when it
    /// is undefined for these data (listed in `undefined`).
    pub rm_anova: Option<RmAnova>,
    /// Bonferroni-corrected paired t-tests between every pair of ANOVA conditions (the
    /// family is every pair; a pair whose test is undefined is left out and listed in
    /// `undefined`).
    pub posthoc: Vec<PairwiseT>,
    /// Paired t-tests of the ablation against bait-trust and bait-infl (Bonferroni over 2).
    pub ablation: Vec<PairwiseT>,
    /// The tests that are undefined for these data (zero variance: a tiny configuration in
    /// which two controllers give the same total in every trial, say), with the reason.
    pub undefined: Vec<UndefinedTest>,
}

/// A test of [`Stats`] that is undefined for the data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UndefinedTest {
    /// `rm_anova`, or the pair as `a vs b`.
    pub test: String,
    /// Why, in words.
    pub reason: String,
}

impl Stats {
    /// Whether the test of the pair `a`, `b` (either order) is undefined for these data.
    pub fn pair_undefined(&self, a: &str, b: &str) -> bool {
        let (ab, ba) = (format!("{a} vs {b}"), format!("{b} vs {a}"));
        self.undefined.iter().any(|u| u.test == ab || u.test == ba)
    }
}

/// Why a reproduction failed.
#[derive(Debug, thiserror::Error)]
pub enum ReproduceError {
    /// Running the trials failed.
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
    /// The statistics could not be computed.
    #[error("statistics: {0}")]
    Stats(#[from] StatsError),
    /// The figures could not be drawn.
    #[error("figures: {0}")]
    Plot(#[from] crate::plot::PlotError),
    /// Writing an output failed.
    #[error(transparent)]
    Write(#[from] crate::records::WriteError),
}

/// Trial totals of the given controllers as a subjects × conditions table; a controller
/// without a run is an error, never silently left out.
pub fn totals_table(runs: &[ControllerRun], kinds: &[ControllerKind]) -> Result<LongTable, StatsError> {
    let chosen: Vec<&ControllerRun> = kinds
        .iter()
        .map(|&k| {
            runs.iter()
                .find(|r| r.kind() == Some(k))
                .ok_or_else(|| StatsError::Shape(format!("no run of `{}` to compare", k.name())))
        })
        .collect::<Result<_, _>>()?;
    let n_trials = chosen.iter().map(|r| r.trials.len()).min().unwrap_or(0);
    let subjects = (0..n_trials).map(|t| format!("trial-{t}")).collect();
    let conditions = chosen.iter().map(|r| r.name().to_string()).collect();
    let values = (0..n_trials)
        .map(|t| {
            chosen
                .iter()
                .map(|r| r.trials[t].episodes.iter().map(|e| e.lane_progress).sum())
                .collect()
        })
        .collect();
    LongTable::from_matrix(subjects, conditions, values)
}

/// The ANOVA, post-hoc and ablation tests on total lane progress. A test that is undefined
/// for these data is listed in [`Stats::undefined`] and the others are still computed; only
/// invalid data (a controller without a run, a value that is not finite) is an error.
pub fn compute_stats(runs: &[ControllerRun]) -> Result<Stats, StatsError> {
    let table = totals_table(runs, &ANOVA_CONTROLLERS)?;
    let mut undefined = Vec::new();
    // An undefined test is listed and left out; any other error is invalid data.
    let mut list_undefined = |e: StatsError, test: String| {
        if e.is_undefined() {
            undefined.push(UndefinedTest {
                test,
                reason: e.to_string(),
            });
            Ok(())
        } else {
            Err(e)
        }
    };
    let rm = match rm_anova(&table) {
        Ok(rm) => Some(rm),
        Err(e) => {
            list_undefined(e, "rm_anova".into())?;
            None
        }
    };
    // The defined pairs of a table, Bonferroni-corrected over the table's pairs.
    let mut pairs = |table: &LongTable| -> Result<Vec<PairwiseT>, StatsError> {
        let mut out = Vec::new();
        for t in pairwise_paired_t_each(table)? {
            match t {
                Ok(t) => out.push(t),
                Err(StatsError::Pair { a, b, source }) => list_undefined(*source, format!("{a} vs {b}"))?,
                Err(e) => return Err(e),
            }
        }
        Ok(out)
    };
    let posthoc = pairs(&table)?;
    let ablation_pairs: [(ControllerKind, ControllerKind); ABLATION_PAIRS] = [
        (ControllerKind::BaitTrust, ABLATION),
        (ControllerKind::BaitInfl, ABLATION),
    ];
    let mut ablation = Vec::new();
    for &(a, b) in &ablation_pairs {
        for mut t in pairs(&totals_table(runs, &[a, b])?)? {
            t.p_bonferroni = bonferroni(t.p, ablation_pairs.len());
            ablation.push(t);
        }
    }
    Ok(Stats {
        dependent_variable: "total human lane progress per trial".into(),
        conditions: table.conditions.clone(),
        rm_anova: rm,
        posthoc,
        ablation,
        undefined,
    })
}

/// What a reproduction produced.
#[derive(Debug)]
pub struct Reproduction {
    /// Every controller's trials.
    pub runs: Vec<ControllerRun>,
    /// The summary.
    pub summary: Summary,
    /// The step timing.
    pub timing: Timing,
    /// The statistics.
    pub stats: Stats,
    /// The figure files.
    pub figures: Vec<PathBuf>,
}

/// Runs (or resumes) the paper's experiment into `out` and writes every output.
pub fn reproduce(
    cfg: &Config,
    out: PathBuf,
    threads: Option<usize>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Reproduction, ReproduceError> {
    let plan = RunPlan {
        threads,
        ..RunPlan::new(paper_controllers(), &out)
    };
    check_report_outputs_free(&out)?;
    let Experiment {
        runs,
        summary,
        timing,
    } = run_experiment(cfg, &plan, progress)?;
    let stats = compute_stats(&runs)?;
    write_json(&out.join(files::STATS), &stats)?;
    let figures = crate::plot::write_figures(&runs, &summary, &out.join(files::FIGURES))?;
    let order: Vec<&str> = plan.controllers.iter().map(|c| c.name()).collect();
    let report = crate::report::render_report(cfg, &summary, &stats, &figures, &out, &order);
    write_atomic(&out.join(files::REPORT), report.as_bytes())?;
    let timing_md = crate::report::render_timing(cfg, &timing, &order);
    write_atomic(&out.join(files::TIMING_TABLE), timing_md.as_bytes())?;
    Ok(Reproduction {
        runs,
        summary,
        timing,
        stats,
        figures,
    })
}

/// Refuses, before any trial runs, a folder where the statistics, the report, the timing
/// table or the figures folder are taken by something else (a folder where a file goes, a
/// file where the folder goes): the run's own files are checked by [`run_experiment`]; these
/// were found only once every trial had run.
fn check_report_outputs_free(out: &std::path::Path) -> Result<(), ExperimentError> {
    let blocked = |e: crate::records::WriteError| ExperimentError::Blocked(e.to_string());
    for file in [files::STATS, files::REPORT, files::TIMING_TABLE] {
        crate::records::check_replaceable(&out.join(file)).map_err(blocked)?;
    }
    crate::experiment::check_folder_free(&out.join(files::FIGURES), "the figures")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_output_taken_by_something_else_is_refused_before_any_trial() {
        let tmp = tempfile::tempdir().unwrap();
        let mut cfg = Config::default();
        cfg.experiment.trials = 2;
        for (taken, folder) in [
            (files::STATS, true),
            (files::REPORT, true),
            (files::FIGURES, false),
        ] {
            let out = tmp.path().join(taken);
            std::fs::create_dir_all(&out).unwrap();
            if folder {
                std::fs::create_dir(out.join(taken)).unwrap();
            } else {
                std::fs::write(out.join(taken), "").unwrap();
            }
            match reproduce(&cfg, out.clone(), Some(1), &|_| {}) {
                Err(ReproduceError::Experiment(e @ ExperimentError::Blocked(_))) => {
                    assert!(e.is_folder_refusal() && e.to_string().contains(taken), "{e}");
                }
                other => panic!("{taken}: {:?}", other.err()),
            }
            assert!(!out.join("bait-adapt").exists(), "{taken}: a trial ran");
        }
    }

    #[test]
    fn a_controller_without_a_run_is_an_error_not_a_missing_column() {
        let runs = vec![ControllerRun {
            robot: ControllerKind::BaitTrust.into(),
            trials: Vec::new(),
        }];
        let err = totals_table(&runs, &[ControllerKind::BaitTrust, ControllerKind::BaitInfl]).unwrap_err();
        assert!(err.to_string().contains("bait-infl"), "{err}");
    }
}
