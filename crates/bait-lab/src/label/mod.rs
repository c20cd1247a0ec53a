//! Pseudo-labels (φ̂^GT, ẑ^GT) for drivers whose latent state is unknown, by joint trajectory
//! optimisation (paper §V "Estimation Robustness", eq. pseudo_label).
//!
//! Each participant × condition sequence (every recorded step of a trial, episodes in play
//! order) is labelled by minimising [`objective::Objective`] with `argmin`'s L-BFGS (Moré–
//! Thuente line search) and the analytic gradient. The feature table r̄(s^t, a_R held, a) of
//! every grid action is rebuilt from the recorded state with the run's human model
//! (`config.toml` of the records folder); the robot action held is the robot's previous
//! action within the episode, zero at its first step (`docs/model.md` §2). Sequences run in
//! parallel (rayon) and each solve is sequential, so labels do not depend on the number of
//! threads.
//!
//! [`label_folder`] reads a records folder (`bait run`, `bait reproduce` or `bait study
//! export` output; what it refuses is in [`input`], and it refuses a folder whose `steps.csv`
//! hold no step at all, as a `bait ros run` that saw no traffic writes: there is no sequence
//! to label), [`write_labels`] writes `labels.csv` and the per-sequence objective and
//! convergence beside it.

pub mod config;
pub mod input;
pub mod objective;

pub use config::LabelConfig;
pub use input::{condition_dirs, read_records, ConditionRecords, StepKey};
pub use objective::{CachedObjective, Objective, SequenceData, Terms, VARS_PER_STEP};

use crate::experiment::files;
use crate::metrics::{table1_defined, MeanStd, TABLE1_METRICS};
use crate::records::{
    check_replaceable, check_writable_folder_of, write_csv, ReadError, StepRecord, WriteError,
};
use argmin::core::{Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use bait::config::Config;
use bait::human::latent::{sigmoid, StrategyModel};
use bait::human::policy::SplitRow;
use bait::human::{FeatureModel, Features, N_FEATURES};
use bait::sim::{Control, World};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why labelling failed as a whole (a single bad sequence is reported, not fatal).
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    /// No `steps.csv` in the folder or its sub-folders.
    #[error("no steps.csv in {0} or its sub-folders")]
    NoRecords(String),
    /// The folder's `steps.csv` hold no recorded step (empty, or a header alone): there is no
    /// sequence to label.
    #[error("{root}: no step could be labelled: no step is recorded in {}", files.join(", "))]
    NoSteps {
        /// The records folder.
        root: String,
        /// Its `steps.csv` files.
        files: Vec<String>,
    },
    /// A records file could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The folder's `config.toml` is invalid.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A row of a records file that cannot be used ([`input`]): one that is no CSV row of the
    /// file (another number of cells than the header, or not UTF-8), a cell that does not
    /// parse, a number that is not finite or beyond its bound in a column that is read, or a
    /// second row of the same step (`steps.csv`).
    #[error("{path}: line {line}: {message}")]
    Row {
        /// The file.
        path: String,
        /// The line of the row.
        line: u64,
        /// What is wrong, naming the column or the step.
        message: String,
    },
    /// Two condition folders of a records root hold rows of the same controller.
    #[error(
        "{first} and {second} both hold rows of controller `{controller}` in their {file}: \
         rows are matched by controller, trial, episode and step, so a controller's rows must \
         be in one condition folder"
    )]
    SplitController {
        /// The controller.
        controller: String,
        /// The file holding the rows (`steps.csv`, `episodes.csv`).
        file: &'static str,
        /// The folder read first.
        first: String,
        /// The other folder.
        second: String,
    },
    /// Writing the output failed.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The human model the likelihood uses: the feature map, the strategy prototypes and η.
#[derive(Debug, Clone)]
pub struct HumanModel {
    /// Feature map and action grid.
    pub features: FeatureModel,
    /// Prototypes, fixed weights.
    pub strategy: StrategyModel,
    /// Rationality η.
    pub eta: f64,
}

impl HumanModel {
    /// The human model of an experiment configuration (the robot's model of the human).
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            features: FeatureModel::new(&World::new(&cfg.world), &cfg.human),
            strategy: StrategyModel::from_config(&cfg.human),
            eta: cfg.human.eta,
        }
    }
}

/// The labels of one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelRecord {
    /// Condition (the records' controller name).
    pub condition: String,
    /// Trial (participant).
    pub trial: usize,
    /// Episode index.
    pub episode: usize,
    /// Step index within the episode.
    pub step: usize,
    /// Pseudo-label φ̂^GT.
    pub phi_label: f64,
    /// Pseudo-label ẑ^GT, progress weight.
    pub z_progress_label: f64,
    /// Pseudo-label ẑ^GT, safety weight.
    pub z_safety_label: f64,
}

/// The objective and convergence of one sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceReport {
    /// Condition.
    pub condition: String,
    /// Trial (participant).
    pub trial: usize,
    /// Steps labelled (0 when the sequence was rejected).
    pub steps: usize,
    /// Final objective J (empty when rejected).
    pub objective: Option<f64>,
    /// Its action NLL term.
    pub nll: Option<f64>,
    /// Its coupling term.
    pub coupling: Option<f64>,
    /// Its anchor term.
    pub anchor: Option<f64>,
    /// Its φ smoothness term.
    pub smooth_phi: Option<f64>,
    /// Its z smoothness term.
    pub smooth_z: Option<f64>,
    /// L-BFGS iterations.
    pub iterations: u64,
    /// Root-mean-square gradient per variable at the end.
    pub grad_rms: Option<f64>,
    /// The solver met a tolerance (not the iteration limit, not an error).
    pub converged: bool,
    /// Why the solver stopped, or why the sequence was rejected.
    pub status: String,
}

/// The labels of one sequence and its report.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceLabels {
    /// Per step, in play order (empty when the sequence was rejected).
    pub labels: Vec<LabelRecord>,
    /// Objective and convergence.
    pub report: SequenceReport,
}

/// Every sequence of a records folder, labelled.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelling {
    /// One entry per (condition, trial), sorted by condition then trial.
    pub sequences: Vec<SequenceLabels>,
}

impl Labelling {
    /// Every step label, sequence by sequence.
    pub fn labels(&self) -> impl Iterator<Item = &LabelRecord> {
        self.sequences.iter().flat_map(|s| &s.labels)
    }

    /// Every sequence report.
    pub fn reports(&self) -> impl Iterator<Item = &SequenceReport> {
        self.sequences.iter().map(|s| &s.report)
    }

    /// Labels keyed by (condition, trial, episode, step).
    pub fn index(&self) -> BTreeMap<StepKey, &LabelRecord> {
        self.labels()
            .map(|l| ((l.condition.clone(), l.trial, l.episode, l.step), l))
            .collect()
    }
}

/// Why one sequence cannot be labelled.
fn reject(condition: &str, trial: usize, status: String) -> SequenceLabels {
    SequenceLabels {
        labels: Vec::new(),
        report: SequenceReport {
            condition: condition.to_string(),
            trial,
            steps: 0,
            objective: None,
            nll: None,
            coupling: None,
            anchor: None,
            smooth_phi: None,
            smooth_z: None,
            iterations: 0,
            grad_rms: None,
            converged: false,
            status,
        },
    }
}

/// Builds the objective's data from the steps of one sequence (sorted by episode, step).
///
/// Errors (a message) for a gap or a repeated step, a missing episode, an action outside the grid, a state,
/// control or b_y that is not finite or beyond ±[`crate::stats::MAX_ABS_VALUE`] (naming the
/// column), or a state whose features are not finite.
pub fn sequence_data(steps: &[&StepRecord], model: &HumanModel) -> Result<SequenceData, String> {
    let n_actions = model.features.n_actions();
    let mut data = SequenceData {
        rows: Vec::with_capacity(steps.len() * n_actions),
        n_actions,
        observed: Vec::with_capacity(steps.len()),
        anchor: Vec::with_capacity(steps.len()),
        episode_start: Vec::with_capacity(steps.len()),
    };
    let mut table: Vec<Features> = vec![[0.0; N_FEATURES]; n_actions];
    let z_fixed = model.strategy.z_fixed;
    for (i, r) in steps.iter().enumerate() {
        let at = format!("episode {} step {}", r.episode, r.step);
        let prev = i.checked_sub(1).map(|j| steps[j]);
        let start = prev.is_none_or(|p| p.episode != r.episode);
        if start && r.step != 0 {
            return Err(format!("{at}: the episode does not start at step 0"));
        }
        // The φ smoothness joins an episode to the one before: an episode missing between
        // them would be bridged as if they were consecutive.
        if let Some(p) = prev.filter(|p| start && r.episode != p.episode + 1) {
            return Err(format!(
                "{at}: follows episode {} (an episode is missing)",
                p.episode
            ));
        }
        if let Some(p) = prev.filter(|_| !start) {
            if r.step == p.step {
                return Err(format!("{at}: recorded twice (a duplicate row)"));
            }
            if r.step != p.step + 1 {
                return Err(format!("{at}: follows step {} (a step is missing)", p.step));
            }
        }
        if r.human_action >= n_actions {
            return Err(format!(
                "{at}: human action {} is outside the grid of {n_actions}",
                r.human_action
            ));
        }
        if let Some((column, why)) = input::unusable_input(r) {
            return Err(format!("{at}: {column} {why}"));
        }
        let state = r.state();
        let held = match prev {
            Some(p) if !start => Control::new(p.robot_steer, p.robot_accel),
            _ => Control::default(),
        };
        model.features.table_into(&state, held, &mut table);
        if table.iter().flatten().any(|f| !f.is_finite()) {
            return Err(format!("{at}: the features of the recorded state are not finite"));
        }
        data.rows
            .extend(table.iter().map(|row| SplitRow::new(row, z_fixed)));
        data.observed.push(r.human_action);
        // b_y recorded at t has seen s^t → s^{t+1}; the belief the human acted on at t is the
        // one after the previous step (the first step's own value at the sequence start).
        data.anchor.push(prev.map_or(r.b_y, |p| p.b_y).clamp(0.0, 1.0));
        data.episode_start.push(start);
    }
    Ok(data)
}

/// The most objective evaluations a solve takes per iteration of `label.max_iters`
/// ([`CachedObjective`]): the Moré–Thuente line search needs a few per iteration (argmin
/// bounds it by nothing), so a solve that reaches this many has stalled, not converged.
pub const EVALUATIONS_PER_ITER: u64 = 50;

/// The starting point: φ̂ = b_y (in logit space, kept off 0 and 1), ẑ = z_tgt(b_y).
pub fn initial_point(data: &SequenceData, strategy: &StrategyModel) -> Vec<f64> {
    let mut x = Vec::with_capacity(VARS_PER_STEP * data.len());
    for &b in &data.anchor {
        let p = b.clamp(1e-3, 1.0 - 1e-3);
        let z = strategy.target(p);
        x.extend([(p / (1.0 - p)).ln(), z[0], z[1]]);
    }
    x
}

/// Solves eq. pseudo_label for one sequence's data. Errors (a message) when the solver
/// fails or ends on parameters that are not finite or on a ẑ beyond
/// ±[`input::MAX_ABS_SQUARED`], the bound of the z columns Table I reads.
pub fn solve(data: &SequenceData, model: &HumanModel, cfg: &LabelConfig) -> Result<SolveResult, String> {
    let objective = Objective {
        data,
        cfg,
        strategy: model.strategy,
        eta: model.eta,
    };
    let x0 = initial_point(data, &model.strategy);
    let n = x0.len().max(1) as f64;
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), cfg.memory)
        .with_tolerance_grad(cfg.tol_grad * n.sqrt())
        .and_then(|s| s.with_tolerance_cost(cfg.tol_cost * data.len().max(1) as f64))
        .map_err(|e| e.to_string())?;
    let budget = cfg.max_iters.saturating_mul(EVALUATIONS_PER_ITER);
    let result = Executor::new(CachedObjective::new(objective, budget), solver)
        .configure(|state| state.param(x0).max_iters(cfg.max_iters))
        .run()
        .map_err(|e| format!("L-BFGS failed: {e}"))?;
    let state = result.state();
    let x = state
        .get_best_param()
        .cloned()
        .ok_or_else(|| "L-BFGS returned no parameters".to_string())?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err("L-BFGS produced non-finite parameters".into());
    }
    // Table I squares the labels' differences from the filter's ẑ, as it does those of z^GT.
    let max = input::MAX_ABS_SQUARED;
    let huge = x
        .chunks_exact(VARS_PER_STEP)
        .flat_map(|c| [c[1], c[2]])
        .find(|z| z.abs() > max);
    if let Some(z) = huge {
        return Err(format!(
            "L-BFGS produced ẑ = {z:e}, beyond ±{max:e} (a recorded state too large to label)"
        ));
    }
    let mut grad = vec![0.0; x.len()];
    let terms = objective.evaluate(&x, Some(&mut grad));
    let grad_rms = (grad.iter().map(|g| g * g).sum::<f64>() / n).sqrt();
    let status = state.get_termination_status();
    // The labels are the best (lowest-cost) iterate, which need not be the last one, where
    // the solver judged convergence: the best one counts as converged when it is the last,
    // or when its own gradient meets the gradient tolerance.
    let converged = matches!(
        status,
        TerminationStatus::Terminated(TerminationReason::SolverConverged)
    ) && (state.get_param() == Some(&x) || grad_rms <= cfg.tol_grad);
    Ok(SolveResult {
        x,
        terms,
        iterations: state.get_iter(),
        grad_rms,
        converged,
        status: status.to_string(),
    })
}

/// The optimum of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveResult {
    /// Parameters (u, ẑ_progress, ẑ_safety) per step.
    pub x: Vec<f64>,
    /// The objective's terms at `x`.
    pub terms: Terms,
    /// Iterations.
    pub iterations: u64,
    /// Root-mean-square gradient per variable at `x`.
    pub grad_rms: f64,
    /// A tolerance was met at `x` (the solver converged, and `x` is its last iterate or
    /// meets the gradient tolerance).
    pub converged: bool,
    /// The solver's termination status.
    pub status: String,
}

impl SolveResult {
    /// φ̂ and ẑ per step.
    pub fn latents(&self) -> impl Iterator<Item = (f64, [f64; 2])> + '_ {
        self.x
            .chunks_exact(VARS_PER_STEP)
            .map(|c| (sigmoid(c[0]), [c[1], c[2]]))
    }
}

/// Labels one (condition, trial) sequence; a bad sequence gives a rejected report.
pub fn label_sequence(
    condition: &str,
    trial: usize,
    steps: &[&StepRecord],
    model: &HumanModel,
    cfg: &LabelConfig,
) -> SequenceLabels {
    let data = match sequence_data(steps, model) {
        Ok(d) if !d.is_empty() => d,
        Ok(_) => return reject(condition, trial, "rejected: no steps".into()),
        Err(e) => return reject(condition, trial, format!("rejected: {e}")),
    };
    let r = match solve(&data, model, cfg) {
        Ok(r) => r,
        Err(e) => return reject(condition, trial, format!("failed: {e}")),
    };
    let labels = steps
        .iter()
        .zip(r.latents())
        .map(|(s, (phi, z))| LabelRecord {
            condition: condition.to_string(),
            trial,
            episode: s.episode,
            step: s.step,
            phi_label: phi,
            z_progress_label: z[0],
            z_safety_label: z[1],
        })
        .collect();
    SequenceLabels {
        labels,
        report: SequenceReport {
            condition: condition.to_string(),
            trial,
            steps: data.len(),
            objective: Some(r.terms.total()),
            nll: Some(r.terms.nll),
            coupling: Some(r.terms.coupling),
            anchor: Some(r.terms.anchor),
            smooth_phi: Some(r.terms.smooth_phi),
            smooth_z: Some(r.terms.smooth_z),
            iterations: r.iterations,
            grad_rms: Some(r.grad_rms),
            converged: r.converged,
            status: r.status,
        },
    }
}

/// Labels every (condition, trial) sequence of a set of step records, in parallel over
/// sequences. Rows are grouped by (controller, trial) and sorted by (episode, step).
pub fn label_steps(steps: &[StepRecord], model: &HumanModel, cfg: &LabelConfig) -> Labelling {
    let mut groups: BTreeMap<(&str, usize), Vec<&StepRecord>> = BTreeMap::new();
    for s in steps {
        groups
            .entry((s.controller.as_str(), s.trial))
            .or_default()
            .push(s);
    }
    let mut groups: Vec<((&str, usize), Vec<&StepRecord>)> = groups.into_iter().collect();
    for (_, rows) in &mut groups {
        rows.sort_by_key(|r| (r.episode, r.step));
    }
    let sequences = groups
        .par_iter()
        .map(|((condition, trial), rows)| label_sequence(condition, *trial, rows, model, cfg))
        .collect();
    Labelling { sequences }
}

/// Labels every sequence of every condition folder, each with its own configuration's
/// human model.
pub fn label_records(records: &[ConditionRecords], cfg: &LabelConfig) -> Labelling {
    let mut sequences = Vec::new();
    for r in records {
        let model = HumanModel::from_config(&r.config);
        sequences.extend(label_steps(&r.steps, &model, cfg).sequences);
    }
    sequences
        .sort_by(|a, b| (&a.report.condition, a.report.trial).cmp(&(&b.report.condition, b.report.trial)));
    Labelling { sequences }
}

/// Reads and labels a records folder; one whose `steps.csv` hold no step is refused
/// ([`LabelError::NoSteps`]).
pub fn label_folder(
    root: &Path,
    cfg: &LabelConfig,
) -> Result<(Vec<ConditionRecords>, Labelling), LabelError> {
    let records = read_records(root)?;
    if records.iter().all(|r| r.steps.is_empty()) {
        return Err(LabelError::NoSteps {
            root: root.display().to_string(),
            files: records
                .iter()
                .map(|r| r.dir.join(files::STEPS).display().to_string())
                .collect(),
        });
    }
    let labelling = label_records(&records, cfg);
    Ok((records, labelling))
}

/// The first of a labels file `out` and its convergence file ([`convergence_path`]) that is an
/// existing file of the records folder `root` or of a folder inside it — one a run writes
/// ([`RUN_FILES`](crate::experiment::RUN_FILES)), one a study export writes
/// ([`EXPORT_TABLES`](crate::study::EXPORT_TABLES), [`LIVE_FILE`](crate::study::LIVE_FILE))
/// or a trial shard (a file in a `shards` folder) — if any: `bait label rec
/// --out rec/steps.csv` replaced the records it had just read.
pub fn output_over_records(root: &Path, out: &Path) -> Option<PathBuf> {
    let root = std::fs::canonicalize(root).ok()?;
    [out.to_path_buf(), convergence_path(out)]
        .into_iter()
        .find(|path| {
            let Ok(real) = std::fs::canonicalize(path) else {
                return false;
            };
            let named = |p: Option<&std::ffi::OsStr>, names: &[&str]| {
                p.and_then(|n| n.to_str()).is_some_and(|n| names.contains(&n))
            };
            let record = named(real.file_name(), crate::experiment::RUN_FILES)
                || named(real.file_name(), &crate::study::EXPORT_TABLES)
                || named(real.file_name(), &[crate::study::LIVE_FILE])
                || named(real.parent().and_then(Path::file_name), &["shards"]);
            record && real.starts_with(&root)
        })
}

/// The convergence file written beside a labels file: `labels.csv` → `labels_convergence.csv`.
pub fn convergence_path(labels: &Path) -> PathBuf {
    let stem = labels
        .file_stem()
        .map_or("labels".into(), |s| s.to_string_lossy().into_owned());
    labels.with_file_name(format!("{stem}_convergence.csv"))
}

/// Refuses a labels file `out`, or its convergence file ([`convergence_path`]), that exists
/// and is not a regular file ([`check_replaceable`]), or whose folder cannot be written
/// ([`check_writable_folder_of`]): [`write_labels`] checks so before it writes either, and a
/// caller that labels for minutes first can check before it starts.
pub fn check_labels_output(out: &Path) -> Result<(), WriteError> {
    check_replaceable(out)?;
    check_replaceable(&convergence_path(out))?;
    check_writable_folder_of(out)
}

/// Writes `labels` (one row per step) and its convergence file, each atomically and with its
/// header line also when it has no rows; neither is written when either path could not be
/// replaced ([`check_labels_output`]).
pub fn write_labels(path: &Path, labelling: &Labelling) -> Result<PathBuf, WriteError> {
    check_labels_output(path)?;
    let conv = convergence_path(path);
    write_csv(path, &labelling.labels().cloned().collect::<Vec<_>>())?;
    write_csv(&conv, &labelling.reports().cloned().collect::<Vec<_>>())?;
    Ok(conv)
}

/// Step records whose ground-truth columns are replaced by the labels (steps without a
/// label lose their ground truth), so [`crate::metrics::table1`] gives Table I against the
/// pseudo-labels, as the paper's in-person rows are computed.
pub fn with_labels_as_truth(steps: &[StepRecord], labels: &Labelling) -> Vec<StepRecord> {
    let index = labels.index();
    steps
        .iter()
        .map(|s| {
            let l = index.get(&(s.controller.clone(), s.trial, s.episode, s.step));
            let mut r = s.clone();
            r.phi_gt = l.map(|l| l.phi_label);
            r.z_gt_progress = l.map(|l| l.z_progress_label);
            r.z_gt_safety = l.map(|l| l.z_safety_label);
            r
        })
        .collect()
}

/// Step records whose estimate columns are replaced by the labels (steps without a label are
/// dropped), so [`crate::metrics::table1`] scores the labels against the ground truth.
pub fn with_labels_as_estimate(steps: &[StepRecord], labels: &Labelling) -> Vec<StepRecord> {
    let index = labels.index();
    steps
        .iter()
        .filter_map(|s| {
            let l = index.get(&(s.controller.clone(), s.trial, s.episode, s.step))?;
            let mut r = s.clone();
            r.phi_hat = l.phi_label;
            r.z_hat_progress = l.z_progress_label;
            r.z_hat_safety = l.z_safety_label;
            Some(r)
        })
        .collect()
}

/// For one condition: the labels scored against the ground truth (where it is known) and
/// Table I of the filter against the ground truth and against the labels.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConditionCheck {
    /// Condition.
    pub condition: String,
    /// Sequences of the condition.
    pub sequences: usize,
    /// Sequences whose solver met a tolerance.
    pub converged: usize,
    /// Labels against the truth: φ MSE, z MSE, z cos (as Table I; None without truth).
    pub labels_vs_truth: Option<BTreeMap<String, MeanStd>>,
    /// Table I of the filter against the truth (None without truth); a metric no step
    /// defines (H-ADE in episodes shorter than the horizon) is left out, shown as –.
    pub table1_truth: Option<BTreeMap<String, MeanStd>>,
    /// Table I of the filter against the labels, likewise.
    pub table1_labels: BTreeMap<String, MeanStd>,
}

/// Scores the labels of every condition (see [`ConditionCheck`]).
pub fn check_labels(records: &[ConditionRecords], labelling: &Labelling) -> Vec<ConditionCheck> {
    let mut out = Vec::new();
    for r in records {
        let mut conditions: Vec<&str> = r.steps.iter().map(|s| s.controller.as_str()).collect();
        conditions.sort_unstable();
        conditions.dedup();
        for condition in conditions {
            let steps: Vec<StepRecord> = r
                .steps
                .iter()
                .filter(|s| s.controller == condition)
                .cloned()
                .collect();
            let reports: Vec<&SequenceReport> = labelling
                .reports()
                .filter(|rep| rep.condition == condition)
                .collect();
            let has_truth = steps.iter().any(|s| s.phi_gt.is_some());
            let as_estimate = with_labels_as_estimate(&steps, labelling);
            out.push(ConditionCheck {
                condition: condition.to_string(),
                sequences: reports.len(),
                converged: reports.iter().filter(|rep| rep.converged).count(),
                labels_vs_truth: has_truth.then(|| table1_defined(&as_estimate)),
                table1_truth: has_truth.then(|| table1_defined(&steps)),
                table1_labels: table1_defined(&with_labels_as_truth(&steps, labelling)),
            });
        }
    }
    out
}

/// The checks as text tables (Markdown).
pub fn render_checks(checks: &[ConditionCheck]) -> String {
    let cell = |m: Option<&MeanStd>| m.map_or("–".to_string(), |m| format!("{:.3} ({:.3})", m.mean, m.std));
    let mut s = String::new();
    if checks.iter().any(|c| c.labels_vs_truth.is_some()) {
        s.push_str("Pseudo-labels against the ground truth (step-wise mean (std)):\n\n");
        s.push_str("| condition | converged | φ MSE | z MSE | z cos |\n|---|---|---|---|---|\n");
        for c in checks {
            let Some(t) = &c.labels_vs_truth else { continue };
            s.push_str(&format!(
                "| {} | {}/{} | {} | {} | {} |\n",
                c.condition,
                c.converged,
                c.sequences,
                cell(t.get("phi_mse")),
                cell(t.get("z_mse")),
                cell(t.get("z_cos"))
            ));
        }
        s.push('\n');
    }
    s.push_str("Table I of the filter, against the pseudo-labels and (where known) the ground truth:\n\n");
    s.push_str("| condition | against | φ BCE | φ MSE | z MSE | z cos | 1-ADE | H-ADE | H-FDE |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for c in checks {
        let mut rows = vec![("labels", &c.table1_labels)];
        if let Some(t) = &c.table1_truth {
            rows.push(("truth", t));
        }
        for (against, t) in rows {
            s.push_str(&format!("| {} | {against} |", c.condition));
            for m in TABLE1_METRICS {
                s.push_str(&format!(" {} |", cell(t.get(m))));
            }
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use bait::human::policy::log_prob_of;
    use bait::sim::JointState;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn strategy() -> StrategyModel {
        StrategyModel::from_config(&bait::config::HumanModelConfig::default())
    }

    fn model() -> HumanModel {
        HumanModel::from_config(&Config::default())
    }

    /// A synthetic sequence of `episodes` × `steps` with random feature rows (spread `spread`)
    /// whose actions are drawn from π(· | z_true); b_y = φ_true plus noise.
    fn synthetic(
        episodes: usize,
        steps: usize,
        spread: f64,
        offset_scale: f64,
        seed: u64,
    ) -> (SequenceData, Vec<f64>, Vec<[f64; 2]>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let s = strategy();
        let eta = 10.0;
        let n_actions = 15;
        let mut data = SequenceData {
            rows: Vec::new(),
            n_actions,
            observed: Vec::new(),
            anchor: Vec::new(),
            episode_start: Vec::new(),
        };
        let (mut phis, mut zs) = (Vec::new(), Vec::new());
        let t_all = (episodes * steps) as f64;
        for e in 0..episodes {
            // a per-episode offset of z from its prototype that only the actions reveal
            let offset = if e % 2 == 0 { [0.25, -0.2] } else { [-0.1, 0.15] };
            let offset = [offset_scale * offset[0], offset_scale * offset[1]];
            for k in 0..steps {
                let t = (e * steps + k) as f64;
                let phi = 0.5 + 0.35 * (std::f64::consts::TAU * t / t_all).sin();
                let tgt = s.target(phi);
                let z = [tgt[0] + offset[0], tgt[1] + offset[1]];
                let rows: Vec<SplitRow> = (0..n_actions)
                    .map(|_| SplitRow {
                        progress: spread * rng.random_range(-1.0..1.0),
                        safety: spread * rng.random_range(-1.0..1.0),
                        fixed: rng.random_range(0.0..0.2),
                    })
                    .collect();
                // inverse-CDF draw from π(· | z)
                let u: f64 = rng.random();
                let mut acc = 0.0;
                let mut a = n_actions - 1;
                for (i, _) in rows.iter().enumerate() {
                    acc += log_prob_of(&rows, i, z, eta).exp();
                    if u < acc {
                        a = i;
                        break;
                    }
                }
                data.rows.extend(rows);
                data.observed.push(a);
                data.anchor
                    .push((phi + 0.03 * rng.random_range(-1.0..1.0)).clamp(0.0, 1.0));
                data.episode_start.push(k == 0);
                phis.push(phi);
                zs.push(z);
            }
        }
        (data, phis, zs)
    }

    fn objective<'a>(data: &'a SequenceData, cfg: &'a LabelConfig) -> Objective<'a> {
        Objective {
            data,
            cfg,
            strategy: strategy(),
            eta: 10.0,
        }
    }

    #[test]
    fn gradient_matches_central_finite_differences() {
        let (data, _, _) = synthetic(3, 6, 0.5, 1.0, 1);
        let cfg = LabelConfig::default();
        let obj = objective(&data, &cfg);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        // a point away from the start, with logits on both sides of 0
        let x: Vec<f64> = initial_point(&data, &obj.strategy)
            .iter()
            .map(|v| v + rng.random_range(-0.6..0.6))
            .collect();
        let mut g = vec![0.0; x.len()];
        obj.evaluate(&x, Some(&mut g));
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for i in 0..x.len() {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[i] += h;
            xm[i] -= h;
            let fd = (obj.evaluate(&xp, None).total() - obj.evaluate(&xm, None).total()) / (2.0 * h);
            let err = (fd - g[i]).abs() / (1.0 + g[i].abs());
            worst = worst.max(err);
        }
        assert!(worst < 1e-6, "worst relative gradient error {worst}");
    }

    #[test]
    fn the_terms_are_the_equation() {
        let (data, _, _) = synthetic(2, 3, 0.5, 1.0, 3);
        let cfg = LabelConfig::default();
        let obj = objective(&data, &cfg);
        let x = initial_point(&data, &obj.strategy);
        let t = obj.evaluate(&x, None);
        // at the start φ̂ = b_y (anchor 0 up to the logit clamp) and ẑ = z_tgt(φ̂) (coupling 0)
        assert!(t.anchor < 1e-9 && t.coupling < 1e-9, "{t:?}");
        let nll: f64 = (0..data.len())
            .map(|k| {
                let rows = &data.rows[k * 15..(k + 1) * 15];
                -log_prob_of(rows, data.observed[k], [x[3 * k + 1], x[3 * k + 2]], 10.0)
            })
            .sum();
        assert!((t.nll - nll).abs() < 1e-9, "{} vs {nll}", t.nll);
        // z smoothness skips the episode boundary (step 3 starts episode 2), φ's does not
        let z_smooth: f64 = [1, 2, 4, 5]
            .iter()
            .map(|&k| {
                let d0 = x[3 * k + 1] - x[3 * (k - 1) + 1];
                let d1 = x[3 * k + 2] - x[3 * (k - 1) + 2];
                cfg.smooth_z * (d0 * d0 + d1 * d1)
            })
            .sum();
        assert!((t.smooth_z - z_smooth).abs() < 1e-9);
        let phi_smooth: f64 = (1..6)
            .map(|k| cfg.smooth_phi * (sigmoid(x[3 * k]) - sigmoid(x[3 * (k - 1)])).powi(2))
            .sum();
        assert!((t.smooth_phi - phi_smooth).abs() < 1e-9);
    }

    /// φ MSE, z MSE, mean z cosine of the labels, and the z MSE of the prototype z_tgt(φ̂).
    fn errors(r: &SolveResult, m: &HumanModel, phis: &[f64], zs: &[[f64; 2]]) -> [f64; 4] {
        let n = phis.len() as f64;
        let mut e = [0.0; 4];
        for ((phi, z), (pt, zt)) in r.latents().zip(phis.iter().zip(zs)) {
            let prior = m.strategy.target(phi);
            e[0] += (phi - pt).powi(2) / n;
            e[1] += ((z[0] - zt[0]).powi(2) + (z[1] - zt[1]).powi(2)) / (2.0 * n);
            e[2] += crate::metrics::cosine(z, *zt) / n;
            e[3] += ((prior[0] - zt[0]).powi(2) + (prior[1] - zt[1]).powi(2)) / (2.0 * n);
        }
        e
    }

    #[test]
    fn a_synthetic_sequence_with_known_latents_is_recovered() {
        // latents that follow the model's hierarchy: z on its prototype z_tgt(φ)
        let (data, phis, zs) = synthetic(4, 75, 0.8, 0.0, 7);
        let m = model();
        let cfg = LabelConfig::default();
        let r = solve(&data, &m, &cfg).unwrap();
        assert!(r.converged, "{}", r.status);
        // The solver moved: its point is better than the one it starts from (which alone is
        // near the latents here, since b_y anchors φ and z starts on its prototype).
        let obj = objective(&data, &cfg);
        let start = obj.evaluate(&initial_point(&data, &obj.strategy), None).total();
        assert!(
            r.terms.total() < start - 1e-3 * start.abs(),
            "the objective {} at the solution against {start} at the start",
            r.terms.total()
        );
        let [phi_mse, z_mse, z_cos, _] = errors(&r, &m, &phis, &zs);
        assert!(phi_mse < 0.002, "φ MSE {phi_mse}");
        // the direction of z is well determined; its scale trades off against η
        assert!(z_cos > 0.99, "z cos {z_cos}");
        assert!(z_mse < 0.04, "z MSE {z_mse}");
    }

    #[test]
    fn a_condition_without_a_labelled_step_has_no_label_errors_not_zeros() {
        let m = model();
        let cfg = LabelConfig::default();
        let mut steps = full_throttle_steps(&m, 5);
        for s in &mut steps {
            s.controller = "keep-lane".into();
            s.phi_gt = Some(0.5);
            s.z_gt_progress = Some(1.0);
            s.z_gt_safety = Some(1.0);
        }
        // An action the grid cannot hold: the only sequence is rejected.
        steps[2].human_action = 99;
        let records = vec![ConditionRecords {
            dir: PathBuf::from("x"),
            steps,
            config: Config::default(),
            config_source: "defaults".into(),
        }];
        let labelling = label_records(&records, &cfg);
        assert!(labelling.reports().all(|r| r.steps == 0));
        let checks = check_labels(&records, &labelling);
        let vs_truth = checks[0].labels_vs_truth.as_ref().unwrap();
        assert!(
            vs_truth.get("phi_mse").is_none() && vs_truth.get("z_cos").is_none(),
            "{vs_truth:?}"
        );
        let text = render_checks(&checks);
        assert!(text.contains("| keep-lane | 0/1 | – | – | – |"), "{text}");
    }

    #[test]
    fn a_labels_file_over_a_file_of_the_records_is_found() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("rec");
        std::fs::create_dir_all(root.join("bait-trust/shards")).unwrap();
        for f in [
            "config.toml",
            "bait-trust/steps.csv",
            "bait-trust/shards/trial-0000.json",
            "notes.csv",
            "likert.csv",
            "participants.csv",
            "report.md",
        ] {
            std::fs::write(root.join(f), "x").unwrap();
        }
        let over = |out: &str| output_over_records(&root, &root.join(out));
        assert!(over("config.toml").is_some());
        // A study export's questionnaires and a run's report are not replaced either.
        assert!(over("likert.csv").is_some() && over("participants.csv").is_some());
        assert!(over("report.md").is_some());
        assert!(over("bait-trust/../bait-trust/steps.csv").is_some());
        assert!(over("bait-trust/shards/trial-0000.json").is_some());
        // Any other name is free: a new file, a file that is no record, `config` (whose
        // convergence file is `config_convergence.csv`).
        assert!(over("labels.csv").is_none() && over("notes.csv").is_none() && over("config").is_none());
        // A records file outside the folder is not this folder's.
        std::fs::write(tmp.path().join("steps.csv"), "x").unwrap();
        assert!(output_over_records(&root, &tmp.path().join("steps.csv")).is_none());
    }

    #[test]
    fn zero_tolerances_end_at_the_evaluation_budget_with_the_best_point() {
        // With both tolerances 0 L-BFGS never converges; once no step lowers the cost,
        // argmin's unbounded line search asked for points without end (a hang).
        let (data, phis, zs) = synthetic(2, 20, 0.8, 0.0, 7);
        let m = model();
        let cfg = LabelConfig {
            tol_grad: 0.0,
            tol_cost: 0.0,
            ..LabelConfig::default()
        };
        let r = solve(&data, &m, &cfg).unwrap();
        assert!(!r.converged);
        assert!(r.status.contains("evaluated"), "{}", r.status);
        assert!(r.x.iter().all(|v| v.is_finite()));
        // The best point is kept: as good as the default solve's.
        let default = solve(&data, &m, &LabelConfig::default()).unwrap();
        assert!(
            r.terms.total() <= default.terms.total() + 1e-9,
            "{} vs {}",
            r.terms.total(),
            default.terms.total()
        );
        let [phi_mse, ..] = errors(&r, &m, &phis, &zs);
        assert!(phi_mse < 0.01, "φ MSE {phi_mse}");
    }

    #[test]
    fn the_actions_move_z_off_its_prototype_when_the_coupling_lets_them() {
        // z off its prototype by a per-episode offset only the actions reveal
        let (data, phis, zs) = synthetic(4, 75, 0.8, 1.0, 7);
        let m = model();
        let r = solve(&data, &m, &LabelConfig::default()).unwrap();
        let [phi_mse, z_mse, _, z_mse_prototype] = errors(&r, &m, &phis, &zs);
        assert!(phi_mse < 0.005, "φ MSE {phi_mse}");
        assert!(
            z_mse < 0.75 * z_mse_prototype,
            "z MSE {z_mse} vs prototype {z_mse_prototype}"
        );
        // with the filter's own z prior as the coupling, z stays nearer its prototype
        let tight = LabelConfig {
            lambda_z: 12.5,
            ..LabelConfig::default()
        };
        let tight = solve(&data, &m, &tight).unwrap();
        let [_, z_mse_tight, _, _] = errors(&tight, &m, &phis, &zs);
        assert!(z_mse < z_mse_tight, "{z_mse} vs {z_mse_tight}");
    }

    /// A recorded-looking episode of `n` steps with real feature tables, always full throttle
    /// straight.
    fn full_throttle_steps(m: &HumanModel, n: usize) -> Vec<StepRecord> {
        let full = m
            .features
            .actions()
            .iter()
            .position(|a| a.accel == 0.5 && a.steer == 0.0)
            .unwrap();
        let mut steps = Vec::new();
        let mut s = m.features.world().reset();
        for k in 0..n {
            let a = m.features.actions()[full];
            steps.push(step_record(k, &s, full, a));
            s = m.features.world().propagate(&s, Control::default(), a);
        }
        steps
    }

    #[test]
    fn an_all_one_action_sequence_gives_finite_labels() {
        let m = model();
        let cfg = LabelConfig::default();
        let mut steps = full_throttle_steps(&m, 30);
        let refs: Vec<&StepRecord> = steps.iter().collect();
        let out = label_sequence("x", 0, &refs, &m, &cfg);
        assert_eq!(out.labels.len(), 30, "{}", out.report.status);
        for l in &out.labels {
            assert!(
                l.phi_label.is_finite() && l.z_progress_label.is_finite() && l.z_safety_label.is_finite()
            );
            assert!((0.0..=1.0).contains(&l.phi_label));
        }
        assert!(out.report.objective.unwrap().is_finite());
        // an action the grid cannot hold is rejected, not labelled
        steps[3].human_action = 99;
        let refs: Vec<&StepRecord> = steps.iter().collect();
        let bad = label_sequence("x", 0, &refs, &m, &cfg);
        assert!(bad.labels.is_empty() && bad.report.status.contains("outside the grid"));
    }

    #[test]
    fn a_repeated_step_or_a_non_finite_input_is_rejected_for_what_it_is() {
        let m = model();
        let cfg = LabelConfig::default();
        let mut steps = full_throttle_steps(&m, 5);
        // Once rejected as "follows step 2 (a step is missing)".
        steps.insert(3, steps[2].clone());
        let refs: Vec<&StepRecord> = steps.iter().collect();
        let twice = label_sequence("x", 0, &refs, &m, &cfg).report.status;
        assert!(
            twice.contains("episode 0 step 2: recorded twice") && !twice.contains("missing"),
            "{twice}"
        );
        steps.remove(3);
        steps[1].human_v = f64::INFINITY;
        let refs: Vec<&StepRecord> = steps.iter().collect();
        let inf = label_sequence("x", 0, &refs, &m, &cfg).report.status;
        assert!(
            inf.contains("episode 0 step 1: human_v inf is not a finite number"),
            "{inf}"
        );
    }

    #[test]
    fn a_missing_episode_is_rejected_not_bridged_by_the_smoothness() {
        let m = model();
        let mut steps = full_throttle_steps(&m, 4);
        for (episode, rows) in [(0, 0..2), (2, 2..4)] {
            for (k, r) in steps[rows].iter_mut().enumerate() {
                (r.episode, r.step) = (episode, k);
            }
        }
        let refs: Vec<&StepRecord> = steps[..4].iter().collect();
        let status = label_sequence("x", 0, &refs, &m, &LabelConfig::default())
            .report
            .status;
        assert!(
            status.contains("episode 2 step 0: follows episode 0 (an episode is missing)"),
            "{status}"
        );
        steps[2].episode = 1;
        steps[3].episode = 1;
        let refs: Vec<&StepRecord> = steps[..4].iter().collect();
        let ok = label_sequence("x", 0, &refs, &m, &LabelConfig::default());
        assert_eq!(ok.labels.len(), 4, "{}", ok.report.status);
    }

    #[test]
    fn labels_and_convergence_without_rows_are_their_header_lines() {
        let tmp = tempfile::Builder::new().prefix("bait-labels-").tempdir().unwrap();
        let written = |name: &str, labelling: &Labelling| {
            let path = tmp.path().join(name);
            let conv = write_labels(&path, labelling).unwrap();
            (
                std::fs::read_to_string(path).unwrap(),
                std::fs::read_to_string(conv).unwrap(),
            )
        };
        let mut labelled = reject("bait-trust", 3, "converged".into());
        labelled.labels.push(LabelRecord {
            condition: "bait-trust".into(),
            trial: 3,
            episode: 0,
            step: 0,
            phi_label: 0.75,
            z_progress_label: 0.5,
            z_safety_label: 0.25,
        });
        let (labels, conv) = written(
            "one.csv",
            &Labelling {
                sequences: vec![labelled],
            },
        );
        let (no_labels, no_conv) = written("none.csv", &Labelling { sequences: vec![] });
        // The very header lines the csv crate writes before a first row.
        let first = |t: &str| format!("{}\n", t.lines().next().unwrap());
        assert_eq!(no_labels, first(&labels));
        assert_eq!(no_conv, first(&conv));
        assert!(
            no_labels.starts_with("condition,trial,episode,step,phi_label,"),
            "{no_labels}"
        );
        assert!(
            no_conv.starts_with("condition,trial,steps,objective,"),
            "{no_conv}"
        );
    }

    fn step_record(step: usize, s: &JointState, action: usize, a: Control) -> StepRecord {
        StepRecord {
            controller: "x".into(),
            trial: 0,
            episode: 0,
            step,
            robot_x: s.robot.x,
            robot_y: s.robot.y,
            robot_theta: s.robot.theta,
            robot_v: s.robot.v,
            human_x: s.human.x,
            human_y: s.human.y,
            human_theta: s.human.theta,
            human_v: s.human.v,
            robot_steer: 0.0,
            robot_accel: 0.0,
            human_action: action,
            human_steer: a.steer,
            human_accel: a.accel,
            phi_gt: None,
            z_gt_progress: None,
            z_gt_safety: None,
            overlay: String::new(),
            b_y: 0.9,
            i_int: 1,
            phi_hat: 0.5,
            z_hat_progress: 0.6,
            z_hat_safety: 0.75,
            ade_1: None,
            ade_h: None,
            fde_h: None,
            beta: None,
            costs: String::new(),
            gated_fraction: None,
        }
    }
}
