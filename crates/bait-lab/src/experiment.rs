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
    /// The output folder holds trial shards but no configuration to check them against.
    #[error("{0} holds trial shards but no config.toml, so they cannot be checked against this configuration; choose another --out or delete it")]
    Unclaimed(String),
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

/// The shard at `path` if it holds trial `trial` of `kind` as `cfg` makes it: every
/// episode, each of at most the configured steps with a lane progress those steps can make,
/// as many step rows as its episodes count, and finite numbers in its episode records.
/// Anything else (unreadable, another trial, or edited) is run again.
fn load_shard(path: &Path, cfg: &Config, kind: ControllerKind, trial: usize) -> Option<TrialResult> {
    let bytes = std::fs::read(path).ok()?;
    let t: TrialResult = serde_json::from_slice(&bytes).ok()?;
    let steps: usize = t.episodes.iter().map(|e| e.steps).sum();
    // No step moves the human farther than its top speed allows or costs more than a
    // penalty, so neither can an episode (with a margin for rounding).
    let w = &cfg.world;
    let per_step = (w.human.v_max * w.dt)
        .max(w.collision_penalty)
        .max(w.offroad_penalty);
    let possible = |e: &crate::records::EpisodeRecord| {
        e.lane_progress.abs() <= e.steps as f64 * per_step * (1.0 + 1e-9) + 1e-9
    };
    let consistent = t.controller == kind.name()
        && t.trial == trial
        && t.episodes.len() == cfg.experiment.episodes
        && t.episodes.iter().enumerate().all(|(i, e)| {
            e.episode == i
                && e.steps <= cfg.experiment.steps
                && possible(e)
                && [e.lane_progress, e.min_distance, e.phi_hat_end]
                    .into_iter()
                    .chain(e.phi_gt_end)
                    .chain(e.beta)
                    .all(f64::is_finite)
        })
        && t.steps.len() == steps
        && t.timing.len() == steps;
    consistent.then_some(t)
}

/// Whether the shard of (`kind`, `trial`) in the plan's folder holds trial `trial` of `cfg`.
pub fn trial_done(cfg: &Config, plan: &RunPlan, kind: ControllerKind, trial: usize) -> bool {
    load_shard(&shard_path(plan, kind, trial), cfg, kind, trial).is_some()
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
    if let Some(done) = load_shard(&path, cfg, kind, trial) {
        return Ok((done, Progress::Resumed));
    }
    let result = run_trial(cfg, kind, trial)?;
    let bytes = serde_json::to_vec(&result).expect("trial results always serialise");
    write_atomic(&path, &bytes)?;
    Ok((result, Progress::Finished))
}

/// Checks (or writes) the resolved configuration of the output folder: a folder holds the
/// runs of one configuration only. A folder with trial shards but no `config.toml` is
/// refused: its shards cannot be checked against `cfg`.
pub fn claim_output(cfg: &Config, out: &Path) -> Result<(), ExperimentError> {
    let path = out.join("config.toml");
    let text = cfg.to_toml_string();
    match std::fs::read(&path) {
        Ok(existing) if existing == text.as_bytes() => Ok(()),
        Ok(_) => Err(ExperimentError::ConfigMismatch(out.display().to_string())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if holds_shards(out) {
                return Err(ExperimentError::Unclaimed(out.display().to_string()));
            }
            Ok(write_atomic(&path, text.as_bytes())?)
        }
        Err(source) => Err(ExperimentError::Write(WriteError::Io {
            path: path.display().to_string(),
            source,
        })),
    }
}

/// Whether a `shards` folder in `out` (a single-controller run's) or in one of its
/// controllers' folders holds a file.
fn holds_shards(out: &Path) -> bool {
    std::iter::once(out.to_path_buf())
        .chain(ControllerKind::ALL.iter().map(|k| out.join(k.name())))
        .any(|dir| std::fs::read_dir(dir.join("shards")).is_ok_and(|mut entries| entries.next().is_some()))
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
