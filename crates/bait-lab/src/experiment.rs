//! Running many trials: (controller, trial) jobs in parallel on a rayon pool, each finished
//! trial saved at once as a shard so a killed run resumes where it stopped, and the final
//! records and summary written atomically in trial order (byte-identical for any thread count
//! and for a resumed run).
//!
//! An output folder holds the run of one configuration and one set of controllers
//! ([`claim_output`]). A folder without `config.toml` is claimed only if no file sits where
//! the run writes its own (a study export's folder is not taken over). Its `config.toml`
//! names the run's controllers (`# controllers:`, so that a second run of other controllers
//! started before the first one's first shard is refused) and must be the run's resolved configuration (which
//! holds the trial and episode counts: `--trials 3` into a folder of `--trials 2` is another
//! configuration) written by this build of the model ([`MODEL_BUILD`]: a run resumed after
//! the code changed would mix the old build's trials into the new one's records), and every trial shard in it must be one the run would write: a shard of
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
//!
//! A run's robots are built-in controllers or robots of one's own ([`OwnRobot`]): both go
//! through the same jobs, shards, records and summary ([`Contender`]).

use crate::records::{
    check_replaceable, foreign_entry, holds_exactly, is_temporary, remove_dead_writers_temporaries,
    write_atomic, write_csv, write_json, write_new_atomic, EpisodeRecord, StepRecord, StepTiming, TimingRow,
    WriteError,
};
use crate::runner::{
    controller_stream, run_trial_against_subject, run_trial_with, Robot, RunError, TrialResult,
};
use crate::summary::{summarise, time_controllers, Summary, Timing};
use bait::control::{Controller, ControllerKind};
use bait::human::HumanAgent;
use bait::rng::StreamRng;
use bait::Config;
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why an experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Writing a file failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A trial of a controller failed.
    #[error("{controller}, {source}")]
    Run {
        /// The controller whose trial it was.
        controller: String,
        /// What went wrong, and where (trial, episode, step).
        source: RunError,
    },
    /// The output folder holds a run with another configuration.
    #[error("{0} holds a run made with a different configuration; choose another --out or delete it")]
    ConfigMismatch(String),
    /// The output folder holds a run made by another build of the model ([`MODEL_BUILD`]),
    /// or by a build from before builds were named: its trial shards would be mixed with
    /// this build's.
    #[error("{out} holds a run of {configuration} made by another build of bait (model build {held}; this build {this}, as `bait --version` names it), whose trials would be mixed with this build's; choose another --out or delete it")]
    BuildMismatch {
        /// The output folder.
        out: String,
        /// "this configuration" or "another configuration": whether the folder's
        /// configuration is this run's, besides the build.
        configuration: &'static str,
        /// The model build its `config.toml` names, or `unnamed`.
        held: String,
        /// This build's.
        this: &'static str,
    },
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
    /// The output folder holds a parameter sweep (its `grid.toml`), whose points a run would
    /// be mixed into.
    #[error("{0} holds a parameter sweep (grid.toml), not a run; choose another --out or delete it")]
    SweepFolder(String),
    /// A file the run writes (`steps.csv`, `summary.json`, …) or its `shards` folder is
    /// taken by something else (a folder where a file goes, a file where the folder goes):
    /// refused before any trial runs, not after all of them.
    #[error("{0}")]
    Blocked(String),
    /// The output folder holds trial shards but no configuration to check them against.
    #[error("{0} holds trial shards but no config.toml, so they cannot be checked against this configuration; choose another --out or delete it")]
    Unclaimed(String),
    /// The output folder holds files but no `config.toml`: not a run's folder (another
    /// program's output, a study export), whose files the run would replace or sit beside.
    #[error("{out} holds {entry} but no config.toml, so it is not a run's folder and its files would be replaced or mixed with the run's; choose another --out or delete it")]
    Occupied {
        /// The folder.
        out: String,
        /// The first file found in it, relative to it.
        entry: String,
    },
    /// The run would not fit in memory.
    #[error(transparent)]
    Memory(#[from] crate::budget::MemoryError),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
    /// A robot of one's own cannot run beside the plan's other robots.
    #[error("robot `{name}`: {why}")]
    OwnRobot {
        /// Its name.
        name: String,
        /// Why not.
        why: String,
    },
    /// Subjects of one's own whose name the run's `config.toml` cannot hold.
    #[error("subjects `{name}`: {why}")]
    OwnSubjects {
        /// Their name.
        name: String,
        /// Why not.
        why: String,
    },
}

impl ExperimentError {
    /// The output folder is not this run's to take (another configuration's or controllers'
    /// run, a sweep, unclaimed shards, a file or folder where the run writes): the user's
    /// choice of `--out`, not a failure.
    pub fn is_folder_refusal(&self) -> bool {
        matches!(
            self,
            ExperimentError::ConfigMismatch(_)
                | ExperimentError::BuildMismatch { .. }
                | ExperimentError::OtherControllers { .. }
                | ExperimentError::Unclaimed(_)
                | ExperimentError::Occupied { .. }
                | ExperimentError::SweepFolder(_)
                | ExperimentError::Blocked(_)
        )
    }
}

/// A robot of one's own, run by [`run_experiment`] like a built-in controller: every trial
/// against the simulated subject of that trial (the same subjects as every other robot's),
/// in parallel, each finished trial saved as a shard (a killed run resumes), its records,
/// its summary and its timing beside the others'.
pub trait OwnRobot: Send + Sync {
    /// Its name: the `controller` column of its records, its key in `summary.json` and its
    /// folder when several robots run together. At most 64 ASCII letters, digits, `-`, `_`
    /// or `.`, not beginning with `.`, no built-in controller's name and no file the run
    /// writes (`config.toml`, `summary.json`, …), whatever the case of its letters.
    ///
    /// The name is all a folder knows of the robot: a run resumes the shards of a robot of
    /// the same name. Give the robot a new name when its code or parameters change
    /// (`my-robot-v2`), or run it into a new folder.
    fn name(&self) -> &str;

    /// The id of its random streams (its controller's, its filter's and, without
    /// `experiment.shared_human_noise`, its subject's noise): neither 0 (the subject's shared
    /// noise) nor a built-in controller's ([`ControllerKind::stream_id`]: small integers;
    /// ids from 1000 on are free), and no other robot's of the run.
    fn stream_id(&self) -> u64;

    /// The robot of one trial; `rng` is its own random stream
    /// ([`crate::runner::controller_stream`] of [`OwnRobot::stream_id`]). Called once per trial, on any
    /// thread, so that a run is the same whatever the number of threads.
    fn build(&self, cfg: &Config, rng: StreamRng) -> Box<dyn Controller + Sync>;
}

/// Humans of one's own for [`run_experiment`], in place of the paper's simulated subjects:
/// every robot of the run meets the human this makes for each trial.
pub trait OwnSubjects: Send + Sync {
    /// Its name, written into the run's `config.toml` (as a comment), so that a run with other
    /// subjects into the same folder is refused instead of resuming shards made with these.
    /// At most 64 ASCII letters, digits, `-`, `_` or `.`, not beginning with `.`. Give the
    /// subjects a new name when their code or parameters change.
    fn name(&self) -> &str;

    /// The human of `trial` facing the robot whose random streams have the id `stream_id`.
    /// A paired design (every robot meets the same human) makes it from the trial alone; its
    /// random streams can be [`bait::rng::stream`] of the configuration's seed, the trial and
    /// either 0 (shared) or `stream_id`. Called once per (robot, trial), on any thread.
    fn subject(&self, cfg: &Config, trial: usize, stream_id: u64) -> Box<dyn HumanAgent>;
}

/// The humans of a run.
#[derive(Clone, Default)]
pub enum Subjects {
    /// The paper's simulated subjects ([`crate::runner::simulated_subject_on`]).
    #[default]
    Simulated,
    /// Humans of one's own.
    Own(Arc<dyn OwnSubjects>),
}

impl std::fmt::Debug for Subjects {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Subjects::Simulated => f.write_str("Simulated"),
            Subjects::Own(s) => f.debug_tuple("Own").field(&s.name()).finish(),
        }
    }
}

/// One robot of a run: a built-in controller or a robot of one's own.
#[derive(Clone)]
pub enum Contender {
    /// A built-in controller.
    BuiltIn(ControllerKind),
    /// A robot of one's own.
    Own(Arc<dyn OwnRobot>),
}

impl std::fmt::Debug for Contender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Contender::BuiltIn(kind) => f.debug_tuple("BuiltIn").field(kind).finish(),
            Contender::Own(robot) => f.debug_tuple("Own").field(&robot.name()).finish(),
        }
    }
}

impl From<ControllerKind> for Contender {
    fn from(kind: ControllerKind) -> Self {
        Contender::BuiltIn(kind)
    }
}

impl Contender {
    /// The name its records carry.
    pub fn name(&self) -> &str {
        match self {
            Contender::BuiltIn(kind) => kind.name(),
            Contender::Own(robot) => robot.name(),
        }
    }

    /// The id of its random streams.
    pub fn stream_id(&self) -> u64 {
        match self {
            Contender::BuiltIn(kind) => kind.stream_id(),
            Contender::Own(robot) => robot.stream_id(),
        }
    }

    /// The built-in controller it is, if it is one.
    pub fn kind(&self) -> Option<ControllerKind> {
        match self {
            Contender::BuiltIn(kind) => Some(*kind),
            Contender::Own(_) => None,
        }
    }

    /// Its controller for `trial`, on its own random stream.
    fn build(&self, cfg: &Config, trial: usize) -> Box<dyn Controller + Sync> {
        let rng = controller_stream(cfg, self.stream_id(), trial);
        match self {
            Contender::BuiltIn(kind) => kind.build(cfg, rng),
            Contender::Own(robot) => robot.build(cfg, rng),
        }
    }

    /// Runs its trial `trial` against that trial's subject.
    fn run_trial(&self, cfg: &Config, subjects: &Subjects, trial: usize) -> Result<TrialResult, RunError> {
        let mut controller = self.build(cfg, trial);
        let robot = Robot {
            controller: &mut *controller,
            name: self.name(),
            stream_id: self.stream_id(),
        };
        match subjects {
            Subjects::Simulated => run_trial_against_subject(cfg, robot, trial),
            Subjects::Own(own) => {
                let mut human = own.subject(cfg, trial, self.stream_id());
                run_trial_with(cfg, robot, trial, &mut *human)
            }
        }
    }
}

/// The longest name of a robot of one's own.
const MAX_OWN_NAME: usize = 64;

/// The names of the files and folders a run writes, each named once here.
pub mod files {
    /// The resolved configuration: the folder's claim.
    pub const CONFIG: &str = "config.toml";
    /// Each controller's totals, merge success and Table I.
    pub const SUMMARY: &str = "summary.json";
    /// Each controller's step times.
    pub const TIMING: &str = "timing.json";
    /// `bait reproduce`'s statistics.
    pub const STATS: &str = "stats.json";
    /// `bait reproduce`'s report.
    pub const REPORT: &str = "report.md";
    /// `bait reproduce`'s timing table.
    pub const TIMING_TABLE: &str = "timing.md";
    /// `bait reproduce`'s figures (a folder).
    pub const FIGURES: &str = "figures";
    /// A controller's episode records.
    pub const EPISODES: &str = "episodes.csv";
    /// A controller's step records.
    pub const STEPS: &str = "steps.csv";
    /// A controller's step times.
    pub const STEP_TIMES: &str = "timing.csv";
    /// A controller's trial shards (a folder).
    pub const SHARDS: &str = "shards";
}

/// The files each controller's folder holds beside its [`files::SHARDS`].
pub const CONTROLLER_FILES: [&str; 3] = [files::EPISODES, files::STEPS, files::STEP_TIMES];

/// The files and folders a run writes in its output folder beside the controllers' folders
/// (`bait reproduce`'s included), which no robot's folder may take (and a labels file may
/// not replace: [`crate::label::output_over_records`]); the [`CONTROLLER_FILES`] are also
/// each controller's.
pub const RUN_FILES: &[&str] = &[
    files::CONFIG,
    files::SUMMARY,
    files::TIMING,
    files::STATS,
    files::REPORT,
    files::TIMING_TABLE,
    files::FIGURES,
    files::EPISODES,
    files::STEPS,
    files::STEP_TIMES,
    files::SHARDS,
];

/// Why `name` cannot name a robot or subjects of one's own (a folder, a records column, a
/// line of `config.toml`), if it cannot.
fn bad_own_name(name: &str) -> Option<String> {
    let allowed = |ch: char| ch.is_ascii_alphanumeric() || matches!(ch, '-' | '_' | '.');
    let bad =
        name.is_empty() || name.len() > MAX_OWN_NAME || name.starts_with('.') || !name.chars().all(allowed);
    if bad {
        return Some(format!(
            "a name must be 1 to {MAX_OWN_NAME} ASCII letters, digits, `-`, `_` or `.`, not beginning with `.`"
        ));
    }
    RUN_FILES
        .iter()
        .any(|f| f.eq_ignore_ascii_case(name))
        .then(|| format!("`{name}` is a file or folder the run writes beside the robots' folders"))
}

/// Refuses a robot of one's own whose name or stream id the records, the folders or the
/// random streams could not tell apart from another robot's of the plan ([`OwnRobot`]), and
/// subjects of one's own whose name `config.toml` cannot hold ([`OwnSubjects`]).
fn check_contenders(plan: &RunPlan) -> Result<(), ExperimentError> {
    if let Subjects::Own(subjects) = &plan.subjects {
        if let Some(why) = bad_own_name(subjects.name()) {
            return Err(ExperimentError::OwnSubjects {
                name: subjects.name().to_string(),
                why,
            });
        }
    }
    for (i, c) in plan.controllers.iter().enumerate() {
        let Contender::Own(robot) = c else { continue };
        let name = robot.name();
        let refuse = |why: String| {
            Err(ExperimentError::OwnRobot {
                name: name.to_string(),
                why,
            })
        };
        if let Some(why) = bad_own_name(name) {
            return refuse(why);
        }
        // Case-insensitively: the folders of two names that differ only in case are one on
        // some file systems.
        if ControllerKind::ALL
            .iter()
            .any(|k| k.name().eq_ignore_ascii_case(name))
        {
            return refuse("the name is a built-in controller's".into());
        }
        let id = robot.stream_id();
        if id == 0 || ControllerKind::ALL.iter().any(|k| k.stream_id() == id) {
            let built_in: Vec<String> = ControllerKind::ALL
                .iter()
                .map(|k| k.stream_id().to_string())
                .collect();
            return refuse(format!(
                "stream id {id} is taken (0 is the subjects' shared noise, the built-in controllers' are {}): \
                 take one from 1000 on",
                built_in.join(", ")
            ));
        }
        for other in &plan.controllers[..i] {
            if other.name().eq_ignore_ascii_case(name) {
                return refuse("two robots of the run have this name".into());
            }
            if other.stream_id() == id {
                return refuse(format!("stream id {id} is also `{}`'s", other.name()));
            }
        }
    }
    Ok(())
}

/// The most worker threads a run accepts (`--threads` of the CLI, `threads` of the Python
/// package): a sanity bound (spawning a pool of millions of threads never finished).
pub const MAX_THREADS: usize = 1024;

/// Where and how to run.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// Robots to run, each for every trial of the configuration: built-in controllers
    /// (`ControllerKind::into()`) or robots of one's own ([`Contender::Own`]).
    pub controllers: Vec<Contender>,
    /// Output folder.
    pub out: PathBuf,
    /// Worker threads (None: one per core).
    pub threads: Option<usize>,
    /// The humans every robot meets ([`Subjects::Simulated`]: the paper's simulated subjects).
    pub subjects: Subjects,
}

impl RunPlan {
    /// The plan of `controllers` (built-in [`ControllerKind`]s or [`Contender`]s) into `out`,
    /// on one thread per core, against the paper's simulated subjects.
    pub fn new<C: Into<Contender>>(
        controllers: impl IntoIterator<Item = C>,
        out: impl Into<PathBuf>,
    ) -> Self {
        Self {
            controllers: controllers.into_iter().map(Into::into).collect(),
            out: out.into(),
            threads: None,
            subjects: Subjects::Simulated,
        }
    }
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
    pub robot: Contender,
    /// Its trials.
    pub trials: Vec<TrialResult>,
}

impl ControllerRun {
    /// The controller's name.
    pub fn name(&self) -> &str {
        self.robot.name()
    }

    /// The built-in controller it is, if it is one.
    pub fn kind(&self) -> Option<ControllerKind> {
        self.robot.kind()
    }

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
pub fn controller_dir(plan: &RunPlan, robot: &Contender) -> PathBuf {
    if plan.controllers.len() == 1 {
        plan.out.clone()
    } else {
        plan.out.join(robot.name())
    }
}

fn shard_path(plan: &RunPlan, robot: &Contender, trial: usize) -> PathBuf {
    controller_dir(plan, robot)
        .join(files::SHARDS)
        .join(format!("trial-{trial:04}.json"))
}

/// The most bytes a trial shard may take per step row (with its timing row) or episode
/// record: ten times what one takes (a shard as written takes about 1.2 kB a step, and
/// about 1.5 kB pretty-printed).
const SHARD_BYTES_PER_ROW: u64 = 16 << 10;

/// The largest trial shard of `cfg` that is read ([`load_shard`], [`shard_controller`]):
/// [`SHARD_BYTES_PER_ROW`] for each step and episode a trial of `cfg` has, and 1 MiB more. A
/// larger file is no shard of `cfg`, and is not read past that: a file in `shards/` that is
/// a link to `/dev/zero`, or a large file put there by mistake, would otherwise be read into
/// memory until the process is killed.
fn max_shard_bytes(cfg: &Config) -> u64 {
    let episodes = cfg.experiment.episodes as u64;
    let rows = episodes
        .saturating_mul(cfg.experiment.steps as u64)
        .saturating_add(episodes);
    rows.saturating_mul(SHARD_BYTES_PER_ROW).saturating_add(1 << 20)
}

/// The shard at `path` if it holds trial `trial` of `name` as `cfg` makes it: every
/// episode, each of at most the configured steps with a lane progress those steps can make,
/// as many step rows as its episodes count, finite numbers in its episode records, and step
/// rows of this trial whose states a session could have been in and whose numbers the
/// records' readers take ([`crate::label::input::check_step_row`]). Anything else
/// (unreadable, larger than [`max_shard_bytes`], another trial, or edited) is run again.
fn load_shard(path: &Path, cfg: &Config, name: &str, trial: usize) -> Option<TrialResult> {
    let bytes = bait::config::read_bounded(path, max_shard_bytes(cfg), "a trial shard").ok()?;
    let t: TrialResult = serde_json::from_slice(&bytes).ok()?;
    let steps = t
        .episodes
        .iter()
        .try_fold(0usize, |sum, e| sum.checked_add(e.steps))?;
    // No step moves the human farther than its top speed allows or costs more than a
    // penalty, so neither can an episode (with a margin for rounding).
    let w = &cfg.world;
    let per_step = (w.human.v_max * w.dt)
        .max(w.collision_penalty)
        .max(w.offroad_penalty);
    let possible = |e: &crate::records::EpisodeRecord| {
        e.lane_progress.abs() <= e.steps as f64 * per_step * (1.0 + 1e-9) + 1e-9
    };
    let consistent = t.controller == name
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
        && t.timing.len() == steps
        && t.steps.iter().all(|s| {
            s.controller == name
                && s.trial == trial
                && s.episode < cfg.experiment.episodes
                && s.step < cfg.experiment.steps
                && s.state().is_in_range()
                && crate::label::input::check_step_row(s).is_ok()
        });
    consistent.then_some(t)
}

/// Whether the shard of (`robot`, `trial`) in the plan's folder holds trial `trial` of `cfg`.
pub fn trial_done(cfg: &Config, plan: &RunPlan, robot: &Contender, trial: usize) -> bool {
    load_shard(&shard_path(plan, robot, trial), cfg, robot.name(), trial).is_some()
}

/// One trial of the plan: loaded from its shard when an earlier run finished it, otherwise
/// run now and saved at once (atomically) as its shard. The folder must have been claimed
/// for `cfg` and the plan ([`claim_output`]).
pub fn run_or_resume_trial(
    cfg: &Config,
    plan: &RunPlan,
    robot: &Contender,
    trial: usize,
) -> Result<(TrialResult, Progress), ExperimentError> {
    let path = shard_path(plan, robot, trial);
    if let Some(done) = load_shard(&path, cfg, robot.name(), trial) {
        return Ok((done, Progress::Resumed));
    }
    let result = robot
        .run_trial(cfg, &plan.subjects, trial)
        .map_err(|source| ExperimentError::Run {
            controller: robot.name().to_string(),
            source,
        })?;
    let bytes = serde_json::to_vec(&result).expect("trial results always serialise");
    write_atomic(&path, &bytes)?;
    Ok((result, Progress::Finished))
}

/// Claims the plan's output folder for `cfg` and the plan's controllers (see the module
/// docs): writes the resolved configuration into a folder without one, and refuses a folder
/// whose `config.toml` is another configuration (read no further than the length of `cfg`'s:
/// [`holds_exactly`]), one with trial shards but no `config.toml` (they cannot be checked
/// against `cfg`), and one holding shards the plan would not write. A claimed folder loses
/// the temporary files a killed run left in it, in its controllers' folders and their shards
/// ([`remove_dead_writers_temporaries`]).
pub fn claim_output(cfg: &Config, plan: &RunPlan) -> Result<(), ExperimentError> {
    claim_folder(cfg, plan)?;
    remove_dead_writers_temporaries(&plan.out, 2);
    Ok(())
}

/// [`claim_output`] but for the temporaries.
fn claim_folder(cfg: &Config, plan: &RunPlan) -> Result<(), ExperimentError> {
    check_contenders(plan)?;
    let out = &plan.out;
    if out.join(crate::sweep::GRID_FILE).exists() {
        return Err(ExperimentError::SweepFolder(out.display().to_string()));
    }
    check_outputs_free(plan)?;
    let path = out.join(files::CONFIG);
    let text = claimed_config(cfg, plan);
    let held = |path: &Path| match holds_exactly(path, text.as_bytes()) {
        Ok(true) => claim_shards(plan, max_shard_bytes(cfg)),
        Ok(false) => match mismatch(path, &text, out) {
            Some(refusal) => Err(refusal),
            // The claim of a run of fewer controllers, which this one adds to.
            None => claim_shards(plan, max_shard_bytes(cfg)),
        },
        Err(source) => Err(ExperimentError::Write(WriteError::Io {
            path: path.display().to_string(),
            source,
        })),
    };
    match std::fs::symlink_metadata(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if let Some(refusal) = unclaimed_refusal(plan)? {
                // A run that got there first has claimed the folder since (and may have
                // written into it): judged by its claim.
                return if path.exists() { held(&path) } else { Err(refusal) };
            }
            // Two runs that claim the folder at once (a sweep's shards, started together):
            // one writes the claim, the other finds it and is judged by it.
            if write_new_atomic(&path, text.as_bytes())? {
                Ok(())
            } else {
                held(&path)
            }
        }
        _ => held(&path),
    }
}

/// Why the folder of `plan`, which holds no `config.toml`, is not to be claimed: it holds
/// trial shards ([`ExperimentError::Unclaimed`]), or a file where the run writes its own (the
/// folder itself and its controllers' folders; [`ExperimentError::Occupied`]). Folders, a
/// killed claim's temporary, and files in folders the run does not write (a run kept inside
/// this one) are left to themselves. None when it may be claimed.
fn unclaimed_refusal(plan: &RunPlan) -> Result<Option<ExperimentError>, ExperimentError> {
    let out = &plan.out;
    if holds_shards(out) {
        return Ok(Some(ExperimentError::Unclaimed(out.display().to_string())));
    }
    let written: Vec<PathBuf> = plan.controllers.iter().map(|c| controller_dir(plan, c)).collect();
    let owns = |rel: &str, is_dir: bool| {
        let path = out.join(rel);
        let folder = path.parent().unwrap_or(out);
        is_dir
            || rel.rsplit('/').next().is_some_and(is_temporary)
            || (folder != out.as_path() && !written.iter().any(|d| d == folder))
    };
    let foreign = foreign_entry(out, owns)
        .map_err(|why| ExperimentError::Blocked(format!("{}: {why}", out.display())))?;
    Ok(foreign.map(|entry| ExperimentError::Occupied {
        out: out.display().to_string(),
        entry: entry.display().to_string(),
    }))
}

/// Refuses a plan whose output files (`summary.json`, `timing.json`, each controller's
/// `episodes.csv`, `steps.csv`, `timing.csv`) exist as something other than a file, or whose
/// `shards` folders exist as something other than a folder ([`ExperimentError::Blocked`]).
/// (`config.toml` is the claim's own: compared, or written where there is none.)
fn check_outputs_free(plan: &RunPlan) -> Result<(), ExperimentError> {
    let blocked = |e: WriteError| ExperimentError::Blocked(e.to_string());
    for file in [files::SUMMARY, files::TIMING] {
        check_replaceable(&plan.out.join(file)).map_err(blocked)?;
    }
    for robot in &plan.controllers {
        let dir = controller_dir(plan, robot);
        for file in CONTROLLER_FILES {
            check_replaceable(&dir.join(file)).map_err(blocked)?;
        }
        check_folder_free(&dir.join(files::SHARDS), "the trial shards")?;
    }
    Ok(())
}

/// Refuses a folder the run writes `what` into (`shards`, `figures`) that exists as
/// something other than a folder: a file, or a link that leads to no folder (a link to a
/// folder is one) ([`ExperimentError::Blocked`]).
pub(crate) fn check_folder_free(folder: &Path, what: &str) -> Result<(), ExperimentError> {
    if std::fs::symlink_metadata(folder).is_ok() && !folder.is_dir() {
        return Err(ExperimentError::Blocked(format!(
            "{}: exists and is not a folder; {what} go there",
            folder.display()
        )));
    }
    Ok(())
}

/// This build's model fingerprint: a hash of the code that decides what a trial records (the
/// `bait` crate's and this crate's record-making Rust sources without their comments and
/// unit tests, and how the two are built from other packages: their manifests' dependencies
/// and the locked versions of their dependency closure; see `build/fingerprint.rs`). A run names it in its folder's `config.toml`, so a killed run
/// resumes only with the trial shards of the same build. Robots and subjects of one's own
/// are outside it: their names stand for their code ([`OwnRobot::name`]).
pub const MODEL_BUILD: &str = env!("BAIT_MODEL_BUILD");

/// The version with the model build, as `bait --version` prints it: `0.1.0 (model build …)`.
pub const VERSION_WITH_BUILD: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (model build ",
    env!("BAIT_MODEL_BUILD"),
    ")"
);

/// How the line of a run's `config.toml` that names its [`MODEL_BUILD`] begins.
const BUILD_LINE: &str = "# model build: ";

/// What a run writes as its folder's `config.toml`: a comment naming the subjects when they
/// are one's own, a comment naming the model build ([`MODEL_BUILD`]), then the resolved
/// configuration. The comments make the folder's claim tell other subjects and other builds
/// apart, and the file still loads as a configuration.
fn claimed_config(cfg: &Config, plan: &RunPlan) -> String {
    let subjects = match &plan.subjects {
        Subjects::Simulated => String::new(),
        Subjects::Own(own) => format!(
            "# subjects: {} (humans of one's own, `bait_lab::experiment::OwnSubjects`)\n",
            own.name()
        ),
    };
    let mut controllers: Vec<&str> = plan.controllers.iter().map(Contender::name).collect();
    controllers.sort_unstable();
    format!(
        "{subjects}{BUILD_LINE}{MODEL_BUILD} (bait {}; a run resumes only the trials of its own build)\n\
         {CONTROLLERS_LINE}{}\n{}",
        env!("CARGO_PKG_VERSION"),
        controllers.join(", "),
        cfg.to_toml_string()
    )
}

/// How a claim names the run's controllers (a folder is claimed for them as for its
/// configuration, so that a second run of other controllers started before the first one's
/// first shard is refused instead of writing the same shard files).
const CONTROLLERS_LINE: &str = "# controllers: ";

/// Whether a run of the controllers `names` adds to a folder claimed for `held` (each a
/// [`CONTROLLERS_LINE`]'s list): both runs of several (each controller in a folder of its
/// own), and every held controller among this run's. Such a run keeps the claim it found.
fn adds_controllers(held: &str, names: &str) -> bool {
    let held: Vec<&str> = held.split(", ").collect();
    let names: Vec<&str> = names.split(", ").collect();
    held.len() > 1 && names.len() > 1 && held.iter().all(|n| names.contains(n))
}

/// The text of the claim at `path`, read to a little more than the length of `claim` (another
/// build's configuration may hold more keys than this one's); None if it cannot be read or
/// is not text.
fn read_claim(path: &Path, claim: &str) -> Option<String> {
    let limit = claim.len() as u64 + 64 * 1024;
    bait::config::read_bounded(path, limit, "a run's config.toml")
        .ok()
        .and_then(|bytes| String::from_utf8(bytes).ok())
}

/// A claim's controllers line (what follows [`CONTROLLERS_LINE`]; None without one) and the
/// rest of its text.
fn split_controllers_line(claim: &str) -> (Option<&str>, String) {
    let (named, rest) = split_lines_after(claim, CONTROLLERS_LINE);
    (named.first().map(|names| names.trim_end()), rest)
}

/// What follows `prefix` on each line of `claim` that begins with it, and the other lines.
fn split_lines_after<'a>(claim: &'a str, prefix: &str) -> (Vec<&'a str>, String) {
    let (lines, rest): (Vec<&str>, Vec<&str>) = claim
        .split_inclusive('\n')
        .partition(|line| line.starts_with(prefix));
    (
        lines.iter().map(|line| &line[prefix.len()..]).collect(),
        rest.concat(),
    )
}

/// A claim's build lines (what follows [`BUILD_LINE`] on each) and the rest of its text.
fn split_build_lines(claim: &str) -> (Vec<&str>, String) {
    let (builds, rest) = split_lines_after(claim, BUILD_LINE);
    let builds = builds
        .iter()
        .map(|line| line.split_whitespace().next().unwrap_or(""))
        .collect();
    (builds, rest)
}

/// Why a folder's `config.toml` at `path` is not this run's `claim`: another build
/// ([`ExperimentError::BuildMismatch`], naming the build it holds, or `unnamed` for a folder
/// written before builds were named, and whether the rest of the file is this run's claim
/// too), or this build with another configuration, or a file that is no claim (unreadable,
/// not UTF-8, longer than this claim by 64 KiB, two build lines:
/// [`ExperimentError::ConfigMismatch`]). The file is read no further than that, as in
/// [`holds_exactly`]. None when it is this run's claim but for fewer controllers, which this
/// run adds to ([`adds_controllers`]); another set of controllers is
/// [`ExperimentError::OtherControllers`].
fn mismatch(path: &Path, claim: &str, out: &Path) -> Option<ExperimentError> {
    let other_config = || Some(ExperimentError::ConfigMismatch(out.display().to_string()));
    let Some(held) = read_claim(path, claim) else {
        return other_config();
    };
    let (held_controllers, held_rest) = split_controllers_line(&held);
    let (controllers, rest) = split_controllers_line(claim);
    if held_rest == rest && held_controllers != controllers {
        if let (Some(held), Some(names)) = (held_controllers, controllers) {
            if adds_controllers(held, names) {
                return None;
            }
        }
        return Some(ExperimentError::OtherControllers {
            out: out.display().to_string(),
            held: held_controllers
                .unwrap_or("controllers it does not name")
                .to_string(),
            planned: controllers.unwrap_or_default().to_string(),
        });
    }
    let (builds, rest) = split_build_lines(&held);
    let held_build = match builds[..] {
        [] => "unnamed",
        [build] if build == MODEL_BUILD => return other_config(),
        [build] => build,
        _ => return other_config(),
    };
    Some(ExperimentError::BuildMismatch {
        out: out.display().to_string(),
        configuration: if rest == split_build_lines(claim).1 {
            "this configuration"
        } else {
            "another configuration"
        },
        held: held_build.to_string(),
        this: MODEL_BUILD,
    })
}

/// The folders whose `shards` a run into `out` may have written: `out` itself (a single
/// controller's) and each folder in it (one per controller of a run of several: a built-in
/// controller's or a robot of one's own, whatever the run now planned), links to folders
/// included. A folder with a `config.toml` of its own is a run of its own kept inside `out`
/// (`bait run --out results/small` beside `--out results`), which claims itself, not `out`.
fn controller_dirs(out: &Path) -> Vec<PathBuf> {
    let subfolders = std::fs::read_dir(out)
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir() && !p.join(files::CONFIG).exists());
    std::iter::once(out.to_path_buf()).chain(subfolders).collect()
}

/// Whether a `shards` folder of one of the [`controller_dirs`] of `out` holds a file.
fn holds_shards(out: &Path) -> bool {
    controller_dirs(out).iter().any(|dir| {
        std::fs::read_dir(dir.join(files::SHARDS)).is_ok_and(|mut entries| entries.next().is_some())
    })
}

/// The controller a trial shard records (the rest of the shard is skipped).
#[derive(serde::Deserialize)]
struct ShardController {
    controller: String,
}

/// How a shard written by [`run_or_resume_trial`] begins: its first field is the controller.
const SHARD_HEAD: &[u8] = b"{\"controller\":";

/// The controller recorded in the shard at `path` (`None` if the file is not a readable
/// shard, or is larger than `limit` bytes: [`max_shard_bytes`]). A claim needs to read a
/// shard in full only if it would refuse the folder for it, so a shard that begins as this
/// crate writes it and names a controller that `expected` accepts is taken at its first
/// bytes; any other (another controller, a damaged shard, a layout reformatted by hand) is
/// parsed whole.
fn shard_controller(path: &Path, limit: u64, expected: impl Fn(&str) -> bool) -> Option<String> {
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
    let bytes = bait::config::read_bounded(path, limit, "a trial shard").ok()?;
    serde_json::from_slice::<ShardController>(&bytes)
        .ok()
        .map(|s| s.controller)
}

/// The controllers recorded in the shards (`*.json`) of `dir/shards` ([`shard_controller`],
/// with `limit` and `expected`); a file that is not a readable shard is left out.
fn shard_controllers(dir: &Path, limit: u64, expected: impl Fn(&str) -> bool) -> BTreeSet<String> {
    let Ok(entries) = std::fs::read_dir(dir.join(files::SHARDS)) else {
        return BTreeSet::new();
    };
    entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter_map(|p| shard_controller(&p, limit, &expected))
        .collect()
}

/// Refuses the plan's folder if a shard in it records a controller the plan does not run,
/// or sits where the plan keeps no shards of that controller ([`controller_dir`]); a file
/// larger than `limit` bytes is no shard ([`shard_controller`]).
fn claim_shards(plan: &RunPlan, limit: u64) -> Result<(), ExperimentError> {
    let mut held = BTreeSet::new();
    let mut foreign = false;
    for dir in controller_dirs(&plan.out) {
        let planned = |name: &str| {
            plan.controllers
                .iter()
                .any(|c| c.name() == name && controller_dir(plan, c) == dir)
        };
        for name in shard_controllers(&dir, limit, planned) {
            foreign |= !planned(&name);
            held.insert(name);
        }
    }
    if !foreign {
        return Ok(());
    }
    let planned: Vec<&str> = plan.controllers.iter().map(Contender::name).collect();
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
    let jobs: Vec<(&Contender, usize)> = plan
        .controllers
        .iter()
        .flat_map(|c| (0..cfg.experiment.trials).map(move |t| (c, t)))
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
            .map(|&(robot, trial)| {
                let (result, how) = run_or_resume_trial(cfg, plan, robot, trial)?;
                progress(how);
                Ok(result)
            })
            .collect()
    });
    let mut runs: Vec<ControllerRun> = plan
        .controllers
        .iter()
        .map(|robot| ControllerRun {
            robot: robot.clone(),
            trials: Vec::new(),
        })
        .collect();
    for r in results {
        let t = r?;
        if let Some(run) = runs.iter_mut().find(|run| run.name() == t.controller) {
            run.trials.push(t);
        }
    }
    for run in &runs {
        let dir = controller_dir(plan, &run.robot);
        write_csv(
            &dir.join(files::EPISODES),
            &run.episodes().cloned().collect::<Vec<_>>(),
        )?;
        write_csv(&dir.join(files::STEPS), &run.steps().cloned().collect::<Vec<_>>())?;
        let timing: Vec<TimingRow> = run
            .trials
            .iter()
            .flat_map(|t| t.steps.iter().zip(&t.timing))
            .map(|(step, timing)| TimingRow::of(step, timing))
            .collect();
        write_csv(&dir.join(files::STEP_TIMES), &timing)?;
    }
    let summary = summarise(&runs);
    write_json(&plan.out.join(files::SUMMARY), &summary)?;
    let timing = time_controllers(&runs);
    write_json(&plan.out.join(files::TIMING), &timing)?;
    Ok(Experiment {
        runs,
        summary,
        timing,
    })
}

#[cfg(test)]
mod tests {
    use super::shard_controller;

    /// A shard size limit far above the test shards.
    const LIMIT: u64 = 1 << 20;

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
    fn a_folder_of_files_without_a_claim_is_not_taken_over() {
        use super::{claim_output, ExperimentError, RunPlan};
        use bait::control::ControllerKind;
        // A study export's condition folder (steps.csv, episodes.csv, live.csv, no
        // config.toml) was claimed and its records replaced by the run's.
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("bait-adapt");
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join("steps.csv"), "a study's steps\n").unwrap();
        std::fs::write(out.join("live.csv"), "x\n").unwrap();
        let cfg = bait::Config::default();
        let plan = RunPlan::new([ControllerKind::BaitAdapt], &out);
        match claim_output(&cfg, &plan) {
            Err(e @ ExperimentError::Occupied { .. }) => {
                assert!(e.is_folder_refusal());
                assert!(e.to_string().contains("no config.toml"), "{e}");
            }
            other => panic!("{other:?}"),
        }
        assert!(!out.join("config.toml").exists());
        assert_eq!(
            std::fs::read_to_string(out.join("steps.csv")).unwrap(),
            "a study's steps\n"
        );
        // The export itself, as the folder of a run of several controllers (each in its own
        // folder, which holds the export's files).
        let several = RunPlan::new([ControllerKind::BaitAdapt, ControllerKind::BaitTrust], tmp.path());
        assert!(matches!(
            claim_output(&cfg, &several),
            Err(ExperimentError::Occupied { .. })
        ));
        // Empty folders (and a folder that does not exist yet) are claimed.
        let empty = tmp.path().join("empty");
        std::fs::create_dir_all(empty.join("shards")).unwrap();
        claim_output(&cfg, &RunPlan::new([ControllerKind::BaitAdapt], &empty)).unwrap();
        claim_output(
            &cfg,
            &RunPlan::new([ControllerKind::BaitAdapt], tmp.path().join("new")),
        )
        .unwrap();
    }

    #[test]
    fn a_folder_is_claimed_for_its_controllers_before_any_shard_is_written() {
        use super::{claim_output, ExperimentError, RunPlan};
        use bait::control::ControllerKind;
        // Two runs of different controllers into one fresh folder both passed the claim until
        // the first trial's shard was written, and wrote the same shard files.
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("race");
        let cfg = bait::Config::default();
        claim_output(&cfg, &RunPlan::new([ControllerKind::BaitAdapt], &out)).unwrap();
        match claim_output(&cfg, &RunPlan::new([ControllerKind::BaitTrust], &out)) {
            Err(e @ ExperimentError::OtherControllers { .. }) => {
                let text = e.to_string();
                assert!(
                    text.contains("a run of bait-adapt (this run: bait-trust)"),
                    "{text}"
                );
            }
            other => panic!("{other:?}"),
        }
        // The same controllers resume.
        claim_output(&cfg, &RunPlan::new([ControllerKind::BaitAdapt], &out)).unwrap();
        // A run of several may add controllers to a folder of several, not take some away.
        let several = tmp.path().join("several");
        let two = [ControllerKind::BaitAdapt, ControllerKind::BaitTrust];
        claim_output(&cfg, &RunPlan::new(two, &several)).unwrap();
        let three = [
            ControllerKind::BaitTrust,
            ControllerKind::BaitInfl,
            ControllerKind::BaitAdapt,
        ];
        claim_output(&cfg, &RunPlan::new(three, &several)).unwrap();
        let fewer = [ControllerKind::BaitAdapt, ControllerKind::BaitInfl];
        assert!(matches!(
            claim_output(&cfg, &RunPlan::new(fewer, &several)),
            Err(ExperimentError::OtherControllers { .. })
        ));
    }

    #[test]
    fn of_runs_that_claim_one_fresh_folder_at_once_exactly_one_writes_its_claim() {
        use super::{claim_output, ExperimentError, RunPlan};
        use bait::control::ControllerKind;
        // Once each found no config.toml and wrote its own: the last rename won, and the
        // other runs went on writing their trials under a claim that was not theirs.
        // Four different configurations: one claim wins, the others are refused by it.
        // Four alike (a sweep's shards): every one is judged by the claim and goes on.
        let claim = |seeds: [u64; 4], out: &std::path::Path| -> Vec<(u64, Result<(), ExperimentError>)> {
            let runs: Vec<(bait::Config, RunPlan)> = seeds
                .into_iter()
                .map(|seed| {
                    let mut cfg = bait::Config::default();
                    cfg.experiment.seed = seed;
                    (cfg, RunPlan::new([ControllerKind::KeepLane], out))
                })
                .collect();
            crate::at_once::run_at_once(&runs, |(cfg, plan)| {
                (cfg.experiment.seed, claim_output(cfg, plan))
            })
        };
        for round in 0..20 {
            let tmp = tempfile::tempdir().unwrap();
            let alike = claim([7; 4], &tmp.path().join("alike"));
            assert!(alike.iter().all(|(_, r)| r.is_ok()), "round {round}: {alike:?}");
            let out = tmp.path().join("out");
            let results = claim([0, 1, 2, 3], &out);
            let won: Vec<u64> = results
                .iter()
                .filter(|(_, r)| r.is_ok())
                .map(|(s, _)| *s)
                .collect();
            assert_eq!(won.len(), 1, "round {round}: {results:?}");
            for (_, r) in &results {
                assert!(
                    matches!(r, Ok(()) | Err(ExperimentError::ConfigMismatch(_))),
                    "{r:?}"
                );
            }
            let held = std::fs::read_to_string(out.join("config.toml")).unwrap();
            assert!(held.lines().any(|l| l == format!("seed = {}", won[0])), "{held}");
        }
    }

    #[test]
    fn an_output_taken_by_something_else_is_refused_before_any_trial_runs() {
        use super::{claim_output, ExperimentError, RunPlan};
        use bait::control::ControllerKind;
        let cfg = bait::Config::default();
        // Each once failed only when the records were written, after every trial had run.
        for (single, taken, make_dir) in [
            (true, "steps.csv", true),
            (true, "summary.json", true),
            (true, "shards", false),
            (false, "keep-lane/timing.csv", true),
            (false, "keep-lane/shards", false),
        ] {
            let tmp = tempfile::tempdir().unwrap();
            let path = tmp.path().join(taken);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            if make_dir {
                std::fs::create_dir(&path).unwrap();
            } else {
                std::fs::write(&path, "x").unwrap();
            }
            let controllers = if single {
                vec![ControllerKind::KeepLane]
            } else {
                vec![ControllerKind::KeepLane, ControllerKind::ScriptedMerge]
            };
            let plan = RunPlan::new(controllers, tmp.path());
            let err = claim_output(&cfg, &plan).unwrap_err();
            assert!(matches!(err, ExperimentError::Blocked(_)), "{taken}: {err}");
            assert!(
                err.to_string().contains(taken.rsplit('/').next().unwrap()),
                "{err}"
            );
            assert!(
                !tmp.path().join("config.toml").exists(),
                "{taken}: nothing written"
            );
        }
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
        assert_eq!(
            shard_controller(&head_only, LIMIT, adapt).as_deref(),
            Some("bait-adapt")
        );
    }

    #[test]
    fn a_shard_that_would_refuse_the_folder_is_parsed_whole() {
        let dir = tempfile::tempdir().unwrap();
        // Another controller's shard refuses the folder only if it is a readable shard: a
        // damaged one is left out, as any file that is no shard.
        let damaged = file_with(&dir, "b.json", r#"{"controller":"keep-lane","trial":5,"#);
        assert_eq!(shard_controller(&damaged, LIMIT, adapt), None);
        let whole = file_with(&dir, "c.json", r#"{"controller":"keep-lane","trial":5}"#);
        assert_eq!(
            shard_controller(&whole, LIMIT, adapt).as_deref(),
            Some("keep-lane")
        );
        let pretty = file_with(
            &dir,
            "d.json",
            "{\n  \"trial\": 3,\n  \"controller\": \"stackelberg\"\n}\n",
        );
        assert_eq!(
            shard_controller(&pretty, LIMIT, adapt).as_deref(),
            Some("stackelberg")
        );
        let escaped = file_with(&dir, "e.json", r#"{"controller":"keep\u002dlane","trial":1}"#);
        assert_eq!(
            shard_controller(&escaped, LIMIT, adapt).as_deref(),
            Some("keep-lane")
        );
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
                shard_controller(&file_with(&dir, name, text), LIMIT, adapt),
                None,
                "{name}"
            );
        }
        assert_eq!(
            shard_controller(&dir.path().join("missing.json"), LIMIT, adapt),
            None
        );
    }

    #[test]
    fn a_shard_is_read_no_further_than_a_shard_of_its_configuration_can_be() {
        use super::{load_shard, max_shard_bytes};
        let mut cfg = bait::Config::default();
        cfg.experiment.episodes = 1;
        cfg.experiment.steps = 6;
        let kind = bait::control::ControllerKind::KeepLane;
        let result = crate::runner::run_trial(&cfg, kind, 0).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trial-0000.json");
        // Trailing whitespace leaves the JSON the same shard, up to the limit.
        let mut bytes = serde_json::to_vec(&result).unwrap();
        let limit = max_shard_bytes(&cfg) as usize;
        assert!(bytes.len() * 10 < limit, "{} of {limit}", bytes.len());
        bytes.resize(limit, b' ');
        std::fs::write(&path, &bytes).unwrap();
        assert!(load_shard(&path, &cfg, kind.name(), 0).is_some());
        bytes.push(b' ');
        std::fs::write(&path, &bytes).unwrap();
        assert!(load_shard(&path, &cfg, kind.name(), 0).is_none());
        // Read whole, /dev/zero would take all the memory.
        #[cfg(unix)]
        assert!(load_shard(std::path::Path::new("/dev/zero"), &cfg, kind.name(), 0).is_none());
    }

    #[test]
    fn a_file_larger_than_a_shard_can_be_names_no_controller() {
        let dir = tempfile::tempdir().unwrap();
        let text = r#"{"controller":"keep-lane","trial":5}"#;
        let shard = file_with(&dir, "k.json", text);
        assert_eq!(
            shard_controller(&shard, text.len() as u64, adapt).as_deref(),
            Some("keep-lane")
        );
        assert_eq!(shard_controller(&shard, text.len() as u64 - 1, adapt), None);
        // Read whole, /dev/zero would take all the memory.
        #[cfg(unix)]
        assert_eq!(
            shard_controller(std::path::Path::new("/dev/zero"), LIMIT, adapt),
            None
        );
    }
}
