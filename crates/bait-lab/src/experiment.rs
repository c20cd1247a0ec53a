//! Running many trials: (controller, trial) jobs in parallel on a rayon pool, each finished
//! trial saved at once as a shard so a killed run resumes where it stopped, and the final
//! records and summary written atomically in trial order (byte-identical for any thread count
//! and for a resumed run).

use crate::records::{
    write_atomic, write_csv, write_json, EpisodeRecord, StepRecord, StepTiming, WriteError,
};
use crate::runner::{run_trial, RunError, TrialResult};
use crate::summary::{summarise, time_controllers, Summary, Timing};
use bait::control::ControllerKind;
use bait::Config;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Why an experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Writing a file failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A trial failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The output folder holds a run with another configuration.
    #[error("{0} holds a run made with a different configuration; choose another --out or delete it")]
    ConfigMismatch(String),
    /// The run would not fit in memory.
    #[error(transparent)]
    Memory(#[from] crate::budget::MemoryError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
}

/// Where and how to run.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// Controllers to run, each for every trial of the configuration.
    pub controllers: Vec<ControllerKind>,
    /// Output folder.
    pub out: PathBuf,
    /// Worker threads (None: one per core).
    pub threads: Option<usize>,
}

/// Progress events for a progress bar.
#[derive(Debug, Clone, Copy)]
pub enum Progress {
    /// A trial was loaded from an earlier, interrupted run.
    Resumed,
    /// A trial finished now.
    Finished,
}

/// All trials of one controller, in trial order.
#[derive(Debug, Clone)]
pub struct ControllerRun {
    /// The controller.
    pub kind: ControllerKind,
    /// Its trials.
    pub trials: Vec<TrialResult>,
}

impl ControllerRun {
    /// Every episode record, trial by trial.
    pub fn episodes(&self) -> impl Iterator<Item = &EpisodeRecord> {
        self.trials.iter().flat_map(|t| &t.episodes)
    }

    /// Every step record, trial by trial.
    pub fn steps(&self) -> impl Iterator<Item = &StepRecord> {
        self.trials.iter().flat_map(|t| &t.steps)
    }

    /// Every step timing.
    pub fn timing(&self) -> impl Iterator<Item = &StepTiming> + Clone {
        self.trials.iter().flat_map(|t| &t.timing)
    }
}

/// The folder a controller's records go to: `out` itself for a single-controller run,
/// `out/<name>` when several controllers run together.
pub fn controller_dir(plan: &RunPlan, kind: ControllerKind) -> PathBuf {
    if plan.controllers.len() == 1 {
        plan.out.clone()
    } else {
        plan.out.join(kind.name())
    }
}

fn shard_path(plan: &RunPlan, kind: ControllerKind, trial: usize) -> PathBuf {
    controller_dir(plan, kind)
        .join("shards")
        .join(format!("trial-{trial:04}.json"))
}

fn load_shard(path: &Path, kind: ControllerKind, trial: usize) -> Option<TrialResult> {
    let bytes = std::fs::read(path).ok()?;
    let t: TrialResult = serde_json::from_slice(&bytes).ok()?;
    (t.controller == kind.name() && t.trial == trial).then_some(t)
}

/// Whether the shard of (`kind`, `trial`) in the plan's folder holds a finished trial.
pub fn trial_done(plan: &RunPlan, kind: ControllerKind, trial: usize) -> bool {
    load_shard(&shard_path(plan, kind, trial), kind, trial).is_some()
}

/// One trial of the plan: loaded from its shard when an earlier run finished it, otherwise
/// run now and saved at once (atomically) as its shard. The folder must have been claimed
/// for `cfg` ([`claim_output`]).
pub fn run_or_resume_trial(
    cfg: &Config,
    plan: &RunPlan,
    kind: ControllerKind,
    trial: usize,
) -> Result<(TrialResult, Progress), ExperimentError> {
    let path = shard_path(plan, kind, trial);
    if let Some(done) = load_shard(&path, kind, trial) {
        return Ok((done, Progress::Resumed));
    }
    let result = run_trial(cfg, kind, trial)?;
    let bytes = serde_json::to_vec(&result).expect("trial results always serialise");
    write_atomic(&path, &bytes)?;
    Ok((result, Progress::Finished))
}

/// Checks (or writes) the resolved configuration of the output folder: a folder holds the
/// runs of one configuration only.
pub fn claim_output(cfg: &Config, out: &Path) -> Result<(), ExperimentError> {
    let path = out.join("config.toml");
    let text = cfg.to_toml_string();
    match std::fs::read_to_string(&path) {
        Ok(existing) if existing == text => Ok(()),
        Ok(_) => Err(ExperimentError::ConfigMismatch(out.display().to_string())),
        Err(_) => Ok(write_atomic(&path, text.as_bytes())?),
    }
}

/// What [`run_experiment`] ran and summarised.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// Every controller's trials.
    pub runs: Vec<ControllerRun>,
    /// Their summary (`summary.json`).
    pub summary: Summary,
    /// Their step timing (`timing.json`).
    pub timing: Timing,
}

/// Runs (or resumes) every trial of every controller and writes the records:
/// per controller `episodes.csv`, `steps.csv`, `timing.csv`; `config.toml`, `summary.json`
/// and `timing.json` in `out` (the timings, wall-clock, are the only files that differ from
/// run to run).
pub fn run_experiment(
    cfg: &Config,
    plan: &RunPlan,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Experiment, ExperimentError> {
    let threads = plan.threads.unwrap_or_else(rayon::current_num_threads);
    crate::budget::check(cfg, plan.controllers.len(), threads)?;
    claim_output(cfg, &plan.out)?;
    let jobs: Vec<(ControllerKind, usize)> = plan
        .controllers
        .iter()
        .flat_map(|&k| (0..cfg.experiment.trials).map(move |t| (k, t)))
        .collect();
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = plan.threads {
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| ExperimentError::Pool(e.to_string()))?;
    let results: Vec<Result<TrialResult, ExperimentError>> = pool.install(|| {
        jobs.par_iter()
            .map(|&(kind, trial)| {
                let (result, how) = run_or_resume_trial(cfg, plan, kind, trial)?;
                progress(how);
                Ok(result)
            })
            .collect()
    });
    let mut runs: Vec<ControllerRun> = plan
        .controllers
        .iter()
        .map(|&kind| ControllerRun {
            kind,
            trials: Vec::new(),
        })
        .collect();
    for r in results {
        let t = r?;
        if let Some(run) = runs.iter_mut().find(|run| run.kind.name() == t.controller) {
            run.trials.push(t);
        }
    }
    for run in &runs {
        let dir = controller_dir(plan, run.kind);
        write_csv(
            &dir.join("episodes.csv"),
            &run.episodes().cloned().collect::<Vec<_>>(),
        )?;
        write_csv(&dir.join("steps.csv"), &run.steps().cloned().collect::<Vec<_>>())?;
        write_csv(
            &dir.join("timing.csv"),
            &run.timing().copied().collect::<Vec<_>>(),
        )?;
    }
    let summary = summarise(&runs);
    write_json(&plan.out.join("summary.json"), &summary)?;
    let timing = time_controllers(&runs);
    write_json(&plan.out.join("timing.json"), &timing)?;
    Ok(Experiment {
        runs,
        summary,
        timing,
    })
}
