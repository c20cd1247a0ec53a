//! Running many trials: (controller, trial) jobs in parallel on a rayon pool, each finished
//! trial saved at once as a shard so a killed run resumes where it stopped, and the final
//! records and summary written atomically in trial order (byte-identical for any thread count
//! and for a resumed run).
//!
//! An output folder holds the run of one configuration and one set of controllers
//! ([`claim_output`]). Its `config.toml` must be the run's resolved configuration (which
//! holds the trial and episode counts: `--trials 3` into a folder of `--trials 2` is another
//! configuration), and every trial shard in it must be one the run would write: a shard of
//! one of its controllers, in that controller's folder ([`controller_dir`]). The shards are
//! the claim because a shard's name carries only its trial, so they are what a run of other
//! controllers would overwrite, and the controller each records says whose run the folder
//! holds: a run of `keep-lane` into a folder of `bait-adapt`'s shards, or of one controller
//! into a `bait reproduce` folder (one sub-folder per controller), is refused naming the
//! controllers the folder holds, while the same command resumes. Folders written before this
//! check are judged by their shards too. A file in `shards/` that is not a readable shard
//! claims nothing (it would be run again). A run of several controllers may add controllers
//! to a folder of several: it keeps every shard there (an interrupted run of the same
//! controllers holds only some of theirs, so the two cannot be told apart).

use crate::records::{
    write_atomic, write_csv, write_json, EpisodeRecord, StepRecord, StepTiming, TimingRow, WriteError,
};
use crate::runner::{run_trial, RunError, TrialResult};
use crate::summary::{summarise, time_controllers, Summary, Timing};
use bait::control::ControllerKind;
use bait::Config;
use rayon::prelude::*;
use std::collections::BTreeSet;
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
    /// The output folder holds trial shards this run would not write: of another controller,
    /// or of one of its controllers laid out for another number of controllers.
    #[error("{out} holds a run of {held} (this run: {planned}); choose another --out or delete it")]
    OtherControllers {
        /// The output folder.
        out: String,
        /// The controllers its shards record, comma-separated.
        held: String,
        /// This run's controllers, comma-separated.
        planned: String,
    },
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

/// The most worker threads a run accepts (`--threads` of the CLI, `threads` of the Python
/// package): a sanity bound (spawning a pool of millions of threads never finished).
pub const MAX_THREADS: usize = 1024;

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
/// for `cfg` and the plan ([`claim_output`]).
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

/// Claims the plan's output folder for `cfg` and the plan's controllers (see the module
/// docs): writes the resolved configuration into a folder without one, and refuses a folder
/// whose `config.toml` is another configuration, one with trial shards but no `config.toml`
/// (they cannot be checked against `cfg`), and one holding shards the plan would not write.
pub fn claim_output(cfg: &Config, plan: &RunPlan) -> Result<(), ExperimentError> {
    let out = &plan.out;
    let path = out.join("config.toml");
    let text = cfg.to_toml_string();
    match std::fs::read(&path) {
        Ok(existing) if existing == text.as_bytes() => claim_shards(plan),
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

/// The folders whose `shards` a run into `out` may write: `out` itself (a single
/// controller's) and one per controller (a run of several).
fn controller_dirs(out: &Path) -> impl Iterator<Item = PathBuf> + '_ {
    std::iter::once(out.to_path_buf()).chain(ControllerKind::ALL.iter().map(|k| out.join(k.name())))
}

/// Whether a `shards` folder of one of the [`controller_dirs`] of `out` holds a file.
fn holds_shards(out: &Path) -> bool {
    controller_dirs(out)
        .any(|dir| std::fs::read_dir(dir.join("shards")).is_ok_and(|mut entries| entries.next().is_some()))
}

/// The controller a trial shard records (the rest of the shard is skipped).
#[derive(serde::Deserialize)]
struct ShardController {
    controller: String,
}

/// How a shard written by [`run_or_resume_trial`] begins: its first field is the controller.
const SHARD_HEAD: &[u8] = b"{\"controller\":";

/// The controller recorded in the shard at `path` (`None` if the file is not a readable
/// shard). A claim needs to read a shard in full only if it would refuse the folder for it,
/// so a shard that begins as this crate writes it and names a controller that `expected`
/// accepts is taken at its first bytes; any other (another controller, a damaged shard, a
/// layout reformatted by hand) is parsed whole.
fn shard_controller(path: &Path, expected: impl Fn(&str) -> bool) -> Option<String> {
    use std::io::Read;
    let mut head = Vec::with_capacity(256);
    std::fs::File::open(path)
        .ok()?
        .take(256)
        .read_to_end(&mut head)
        .ok()?;
    if let Some(rest) = head.strip_prefix(SHARD_HEAD) {
        let mut values = serde_json::Deserializer::from_slice(rest).into_iter::<String>();
        if let Some(Ok(name)) = values.next() {
            if rest.get(values.byte_offset()) == Some(&b',') && expected(&name) {
                return Some(name);
            }
        }
    }
    let bytes = std::fs::read(path).ok()?;
    serde_json::from_slice::<ShardController>(&bytes)
        .ok()
        .map(|s| s.controller)
}

/// The controllers recorded in the shards (`*.json`) of `dir/shards` ([`shard_controller`],
/// with `expected`); a file that is not a readable shard is left out.
fn shard_controllers(dir: &Path, expected: impl Fn(&str) -> bool) -> BTreeSet<String> {
    let Ok(entries) = std::fs::read_dir(dir.join("shards")) else {
        return BTreeSet::new();
    };
    entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter_map(|p| shard_controller(&p, &expected))
        .collect()
}

/// Refuses the plan's folder if a shard in it records a controller the plan does not run,
/// or sits where the plan keeps no shards of that controller ([`controller_dir`]).
fn claim_shards(plan: &RunPlan) -> Result<(), ExperimentError> {
    let mut held = BTreeSet::new();
    let mut foreign = false;
    for dir in controller_dirs(&plan.out) {
        let planned = |name: &str| {
            plan.controllers
                .iter()
                .any(|&k| k.name() == name && controller_dir(plan, k) == dir)
        };
        for name in shard_controllers(&dir, planned) {
            foreign |= !planned(&name);
            held.insert(name);
        }
    }
    if !foreign {
        return Ok(());
    }
    let planned: Vec<&str> = plan.controllers.iter().map(|k| k.name()).collect();
    Err(ExperimentError::OtherControllers {
        out: plan.out.display().to_string(),
        held: held.into_iter().collect::<Vec<_>>().join(", "),
        planned: planned.join(", "),
    })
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
    claim_output(cfg, plan)?;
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
        let timing: Vec<TimingRow> = run
            .trials
            .iter()
            .flat_map(|t| t.steps.iter().zip(&t.timing))
            .map(|(step, timing)| TimingRow::of(step, timing))
            .collect();
        write_csv(&dir.join("timing.csv"), &timing)?;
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

#[cfg(test)]
mod tests {
    use super::shard_controller;

    fn file_with(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    /// A claim that expects bait-adapt's shards.
    fn adapt(name: &str) -> bool {
        name == "bait-adapt"
    }

    #[test]
    fn an_expected_shard_as_written_is_named_from_its_first_bytes() {
        let dir = tempfile::tempdir().unwrap();
        // Whatever follows the controller field is not read: the rest here is not JSON.
        let head_only = file_with(
            &dir,
            "a.json",
            r#"{"controller":"bait-adapt","trial":0,"episodes":[tail"#,
        );
        assert_eq!(shard_controller(&head_only, adapt).as_deref(), Some("bait-adapt"));
    }

    #[test]
    fn a_shard_that_would_refuse_the_folder_is_parsed_whole() {
        let dir = tempfile::tempdir().unwrap();
        // Another controller's shard refuses the folder only if it is a readable shard: a
        // damaged one is left out, as any file that is no shard.
        let damaged = file_with(&dir, "b.json", r#"{"controller":"keep-lane","trial":5,"#);
        assert_eq!(shard_controller(&damaged, adapt), None);
        let whole = file_with(&dir, "c.json", r#"{"controller":"keep-lane","trial":5}"#);
        assert_eq!(shard_controller(&whole, adapt).as_deref(), Some("keep-lane"));
        let pretty = file_with(
            &dir,
            "d.json",
            "{\n  \"trial\": 3,\n  \"controller\": \"stackelberg\"\n}\n",
        );
        assert_eq!(shard_controller(&pretty, adapt).as_deref(), Some("stackelberg"));
        let escaped = file_with(&dir, "e.json", r#"{"controller":"keep\u002dlane","trial":1}"#);
        assert_eq!(shard_controller(&escaped, adapt).as_deref(), Some("keep-lane"));
    }

    #[test]
    fn a_file_that_is_no_shard_names_no_controller() {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in [
            ("f.json", ""),
            ("g.json", "not json"),
            ("h.json", r#"{"controller":3}"#),
            ("i.json", r#"{"controller":"unterminated"#),
            ("j.json", r#"{"trial":0}"#),
        ] {
            assert_eq!(
                shard_controller(&file_with(&dir, name, text), adapt),
                None,
                "{name}"
            );
        }
        assert_eq!(shard_controller(&dir.path().join("missing.json"), adapt), None);
    }
}
