//! Parameter sweeps: a grid of configuration overrides × controllers × trials, cut into
//! deterministic work units that any number of machines run as shards, then merged into
//! exactly the files one machine running the whole grid writes.
//!
//! A grid file is a configuration file (the base) plus a `[grid]` table. Each `[grid]` key
//! is a quoted dotted configuration path and its value the list of values to sweep; an
//! optional `controllers` list in `[grid]` names the controllers (default: the six of
//! `bait reproduce`):
//!
//! ```toml
//! [experiment]
//! trials = 2
//! [grid]
//! "planner.samples" = [50, 100]
//! "human.alpha_phi" = [0.2, 0.25]
//! controllers = ["bait-trust", "bait-adapt"]
//! ```
//!
//! The grid points are the Cartesian product of the axes (keys in sorted order, the last
//! varying fastest; each point's configuration is validated like a file, so a bad value
//! names its field). The work units are (point, controller, trial) in that nesting order,
//! and each is seeded exactly as `bait run` seeds that trial of that controller under the
//! point's configuration ([`crate::runner::run_trial`]). Shard K of N ([`Shard`]) runs every
//! N-th unit from unit K. A unit is saved atomically the moment it finishes, so a finished
//! unit is never recomputed and a killed shard, run again, resumes.
//!
//! The output folder:
//!
//! - `grid.toml`: the grid file (every shard and the merge check that they share one grid);
//! - `points/NNNN/config.toml`: the resolved configuration of grid point NNNN;
//! - `points/NNNN/<controller>/shards/trial-TTTT.json`: the finished work units;
//!
//! and after [`merge`], per point the files of `bait reproduce` without its figures
//! (`<controller>/{episodes,steps,timing}.csv`, `summary.json`, and `stats.json` when the
//! point ran all six controllers with at least two trials), plus `sweep.csv`: the tidy
//! table, one row per (point, controller, trial) with the point's override values. All but
//! the wall-clock timings (`timing.csv`, `timing.json`, and the trial shards, which keep each
//! trial's step times for them) are byte-identical however the units were sharded,
//! interrupted and resumed.

use crate::experiment::{
    claim_output, files, run_experiment, run_or_resume_trial, trial_done, Experiment, ExperimentError,
    Progress, RunPlan,
};
use crate::metrics::{table1, TABLE1_METRICS};
use crate::records::{self, write_atomic, write_json, WriteError};
use crate::reproduce::{compute_stats, paper_controllers};
use crate::stats::StatsError;
use bait::control::ControllerKind;
use bait::Config;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};

/// The copy of the grid file in a sweep's output folder.
pub const GRID_FILE: &str = "grid.toml";

/// The tidy table of a merged sweep.
pub const TABLE_FILE: &str = "sweep.csv";

/// The most grid points a sweep accepts (a sanity bound: every point's configuration is
/// built when the grid is read).
pub const MAX_POINTS: usize = 100_000;

/// The most work units (points × controllers × trials) a sweep accepts: every unit is listed
/// when the sweep is sharded.
pub const MAX_UNITS: usize = 10_000_000;

/// Why a sweep could not run or merge.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The grid file is malformed or names a bad value.
    #[error("{0}")]
    Grid(String),
    /// A `--shard` that is not K/N with 0 ≤ K < N.
    #[error("invalid value for `--shard`: `{0}` is not K/N with 0 <= K < N (e.g. 0/4)")]
    Shard(String),
    /// The argument `arg` (`--out` of a sweep, `DIR` of `bait sweep merge`) is, or lies in,
    /// something that is not a folder (a file, a broken symbolic link), or, for a merge, is
    /// missing.
    #[error("invalid value for `{arg}`: {reason}")]
    NotAFolder {
        /// The argument, as the command line names it.
        arg: &'static str,
        /// Which path is not a folder, and what it is instead.
        reason: String,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The output folder holds a run (its `config.toml`), not a sweep.
    #[error("{0} holds a run (config.toml), not a sweep; choose another --out or delete it")]
    RunFolder(String),
    /// The output folder holds a sweep of another grid.
    #[error("{0} holds a sweep of a different grid; choose another --out or delete it")]
    GridMismatch(String),
    /// `merge` found work units that no shard has finished.
    #[error(
        "{missing} of {total} work units are not finished (first: {first}); run the missing shards first"
    )]
    Incomplete {
        /// Unfinished units.
        missing: usize,
        /// All units.
        total: usize,
        /// The first unfinished unit.
        first: String,
    },
    /// Running or loading the trials failed.
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
    /// Writing a file failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The statistics of a point could not be computed.
    #[error("statistics: {0}")]
    Stats(#[from] StatsError),
    /// The caller's stop flag was set ([`run_shard_until`], [`merge_until`]) before the work
    /// was done; every unit finished is saved, and a rerun resumes.
    #[error("interrupted")]
    Interrupted,
}

impl SweepError {
    /// The error is the user's input (a bad grid file, shard, or folder), not a failure.
    pub fn is_input(&self) -> bool {
        match self {
            SweepError::Experiment(e) => e.is_folder_refusal(),
            other => matches!(
                other,
                SweepError::Grid(_)
                    | SweepError::Shard(_)
                    | SweepError::NotAFolder { .. }
                    | SweepError::Read { .. }
                    | SweepError::GridMismatch(_)
                    | SweepError::RunFolder(_)
                    | SweepError::Incomplete { .. }
            ),
        }
    }
}

/// One swept parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Dotted configuration path.
    pub path: String,
    /// The values it takes, in file order.
    pub values: Vec<toml::Value>,
}

/// One grid point: its overrides and the resolved configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Index in the grid (the folder `points/NNNN`).
    pub index: usize,
    /// (path, value) of every axis.
    pub overrides: Vec<(String, toml::Value)>,
    /// The base configuration with the overrides applied, validated.
    pub config: Config,
}

/// One work unit: a trial of a controller at a grid point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unit {
    /// Grid point index.
    pub point: usize,
    /// Controller.
    pub controller: ControllerKind,
    /// Trial index.
    pub trial: usize,
}

impl std::fmt::Display for Unit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "point {}, {}, trial {}",
            self.point,
            self.controller.name(),
            self.trial
        )
    }
}

/// Shard K of N: the units whose index is K modulo N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K, from 0.
    pub index: usize,
    /// N, at least 1.
    pub count: usize,
}

impl Shard {
    /// The whole grid as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether unit number `unit` belongs to this shard.
    pub fn contains(&self, unit: usize) -> bool {
        unit % self.count == self.index
    }
}

impl FromStr for Shard {
    type Err = SweepError;

    /// Parses `K/N`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || SweepError::Shard(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// A parsed grid file.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The base configuration (the file without `[grid]`).
    pub base: Config,
    /// The swept parameters, in sorted path order.
    pub axes: Vec<Axis>,
    /// The controllers run at every point.
    pub controllers: Vec<ControllerKind>,
    /// Every grid point, in index order.
    pub points: Vec<Point>,
    source: String,
    /// The file the grid was read from ([`Grid::load`]), which its errors name.
    file: Option<PathBuf>,
}

/// A grid error `msg`, after the grid file it is about when there is one
/// (`grids/big.toml: grid point 3: …`).
fn grid_error(file: Option<&Path>, msg: impl std::fmt::Display) -> SweepError {
    SweepError::Grid(match file {
        Some(path) => format!("{}: {msg}", path.display()),
        None => msg.to_string(),
    })
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Splits a grid file into its base configuration (the file without `[grid]`, validated) and
/// its `[grid]` table. The base is deserialized from the parsed file itself, not from a
/// document rewritten without `[grid]`, so an error in it names the line and column of the
/// user's file and quotes its text, as `bait run --config` does.
fn split_grid_file(text: &str) -> Result<(Config, toml::Table), SweepError> {
    use serde::Deserialize;
    let bad = |msg: String| SweepError::Grid(msg);
    let mut root = toml::de::DeTable::parse(text).map_err(|e| bad(e.to_string()))?;
    let grid = match root.get_mut().remove("grid") {
        Some(value) if value.get_ref().is_table() => {
            toml::Table::deserialize(toml::de::ValueDeserializer::from(value)).map_err(|mut e| {
                e.set_input(Some(text));
                bad(e.to_string())
            })?
        }
        Some(_) => return Err(bad("`grid` must be a table".into())),
        None => {
            return Err(bad(
                "no [grid] table: a grid file is a config file plus a [grid] table".into(),
            ))
        }
    };
    let base = Config::from_toml_document(toml::de::Deserializer::from(root), text)
        .map_err(|e| bad(format!("base configuration: {e}")))?;
    Ok((base, grid))
}

/// Refuses an axis that lists one value twice, which would run the same points twice. The
/// values are compared as the resolved configurations hold them, not as written: `1`, `1.0`
/// and `1e0` of a floating-point parameter are one value. Entry `i` of an axis is compared at
/// the point that takes entry `i` there and the first entry of every other axis (every point
/// is valid by now).
fn check_duplicates(axes: &[Axis], points: &[Point]) -> Result<(), String> {
    // The distance, in points, between consecutive entries of an axis: the product of the
    // lengths of the axes after it (the last varies fastest).
    let mut strides = vec![1; axes.len()];
    for i in (1..axes.len()).rev() {
        strides[i - 1] = strides[i] * axes[i].values.len();
    }
    for (axis, &stride) in axes.iter().zip(&strides) {
        let mut seen = std::collections::HashMap::new();
        for entry in 0..axis.values.len() {
            let Some(held) = points
                .get(entry * stride)
                .and_then(|p| p.config.get_path(&axis.path))
            else {
                continue;
            };
            if let Some(first) = seen.insert(held.to_string(), entry) {
                return Err(format!(
                    "`grid.\"{}\"` lists {} twice (entries {} and {})",
                    axis.path,
                    value_text(&held),
                    first + 1,
                    entry + 1
                ));
            }
        }
    }
    Ok(())
}

impl Grid {
    /// Parses and validates a grid file: the base configuration, every axis, every point.
    pub fn from_toml_str(text: &str) -> Result<Self, SweepError> {
        let bad = |msg: String| SweepError::Grid(msg);
        let (base, grid) = split_grid_file(text)?;
        let mut controllers = paper_controllers();
        let mut axes = Vec::new();
        for (key, value) in grid {
            if key == "controllers" {
                let names = value.as_array().filter(|a| !a.is_empty()).ok_or_else(|| {
                    bad("`grid.controllers` must be a non-empty list of controller names".into())
                })?;
                controllers = names
                    .iter()
                    .map(|n| {
                        n.as_str().and_then(ControllerKind::from_name).ok_or_else(|| {
                            let all: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
                            bad(format!(
                                "`grid.controllers`: unknown controller {n}; one of: {}",
                                all.join(", ")
                            ))
                        })
                    })
                    .collect::<Result<_, _>>()?;
                let mut seen = controllers.clone();
                seen.sort();
                seen.dedup();
                if seen.len() != controllers.len() {
                    return Err(bad("`grid.controllers` names a controller twice".into()));
                }
                continue;
            }
            let values = match value {
                toml::Value::Array(a) if !a.is_empty() => a,
                // `planner.samples = [..]` unquoted is TOML for a table `planner`.
                toml::Value::Table(t) => {
                    let inner = t.keys().next().map_or("…", String::as_str);
                    return Err(bad(format!(
                        "`grid.{key}` is a table: quote a parameter's dotted name, as in \
                         `\"{key}.{inner}\" = [...]`"
                    )));
                }
                _ => {
                    return Err(bad(format!(
                        "`grid.\"{key}\"` must be a non-empty list of values"
                    )))
                }
            };
            match base.get_path(&key) {
                // An optional parameter the base leaves unset (`simulated_human.alpha_phi`) is
                // in no serialised table, but can be set.
                None if base.is_unset_parameter(&key) => {}
                None => return Err(bad(format!("`grid.\"{key}\"`: unknown parameter `{key}`"))),
                Some(toml::Value::Table(_)) => {
                    return Err(bad(format!(
                        "`grid.\"{key}\"`: `{key}` is a section; sweep its parameters one by one"
                    )))
                }
                Some(_) => {}
            }
            axes.push(Axis { path: key, values });
        }
        let n_points = axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| {
                bad(format!(
                    "the grid has more than {MAX_POINTS} points (the product of its axes' lengths); split it"
                ))
            })?;
        let too_many_units = || {
            bad(format!(
                "the grid has more than {MAX_UNITS} units (points × controllers × trials); split it"
            ))
        };
        // Unless `experiment.trials` is an axis, every point has the base's trials: a grid of
        // too many units is refused before its points are built (100 000 of them took 19 s).
        if !axes.iter().any(|a| a.path == "experiment.trials") {
            let units = n_points
                .checked_mul(base.experiment.trials)
                .and_then(|u| u.checked_mul(controllers.len()));
            if units.is_none_or(|u| u > MAX_UNITS) {
                return Err(too_many_units());
            }
        }
        let mut points = Vec::with_capacity(n_points);
        for index in 0..n_points {
            let mut rest = index;
            let mut picks = vec![0; axes.len()];
            for (pick, axis) in picks.iter_mut().zip(&axes).rev() {
                *pick = rest % axis.values.len();
                rest /= axis.values.len();
            }
            let mut config = base.clone();
            let mut overrides = Vec::with_capacity(axes.len());
            for (axis, &pick) in axes.iter().zip(&picks) {
                let value = axis.values[pick].clone();
                // The error names the parameter, and the value (of the wrong type, or out of
                // its range) itself.
                config = config
                    .with_path(&axis.path, value.clone())
                    .map_err(|e| bad(format!("grid point {index}: {e}")))?;
                overrides.push((axis.path.clone(), value));
            }
            points.push(Point {
                index,
                overrides,
                config,
            });
        }
        check_duplicates(&axes, &points).map_err(bad)?;
        // Every unit (point × controller × trial) is listed when the sweep is sharded.
        let units = points.iter().try_fold(0usize, |n, p| {
            p.config
                .experiment
                .trials
                .checked_mul(controllers.len())
                .and_then(|u| n.checked_add(u))
        });
        if units.is_none_or(|u| u > MAX_UNITS) {
            return Err(too_many_units());
        }
        Ok(Grid {
            base,
            axes,
            controllers,
            points,
            source: text.to_string(),
            file: None,
        })
    }

    /// Reads and parses a grid file.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let text = bait::config::read_config_file(path).map_err(|source| SweepError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let grid = Self::from_toml_str(&text).map_err(|e| match e {
            SweepError::Grid(msg) => grid_error(Some(path), msg),
            other => other,
        })?;
        Ok(Grid {
            file: Some(path.to_path_buf()),
            ..grid
        })
    }

    /// Refuses the grid, naming its file and the first point too large, if a point (a run of
    /// its own, of the grid's controllers on `workers` threads, as `bait run` checks it) would
    /// not fit in `available` bytes (None: unchecked).
    fn check_memory(&self, workers: usize, available: Option<u64>) -> Result<(), SweepError> {
        let Some(available) = available else {
            return Ok(());
        };
        let controllers = self.controllers.len();
        for point in &self.points {
            crate::budget::check_against(&point.config, controllers, workers, available).map_err(|e| {
                grid_error(
                    self.file.as_deref(),
                    format_args!("grid point {}: {e}", point.index),
                )
            })?;
        }
        Ok(())
    }

    /// The number of work units, [`Grid::units`]'s length without listing them (at most
    /// [`MAX_UNITS`] for a grid that was loaded).
    pub fn unit_count(&self) -> usize {
        let controllers = self.controllers.len();
        self.points
            .iter()
            .map(|p| p.config.experiment.trials.saturating_mul(controllers))
            .fold(0, usize::saturating_add)
    }

    /// Every work unit, in order: point, then controller, then trial.
    pub fn units(&self) -> Vec<Unit> {
        self.points
            .iter()
            .flat_map(|p| {
                self.controllers.iter().flat_map(move |&controller| {
                    (0..p.config.experiment.trials).map(move |trial| Unit {
                        point: p.index,
                        controller,
                        trial,
                    })
                })
            })
            .collect()
    }

    /// The run plan of one grid point: its folder under `out`, the grid's controllers.
    pub fn plan(&self, out: &Path, point: usize, threads: Option<usize>) -> RunPlan {
        RunPlan {
            threads,
            ..RunPlan::new(self.controllers.iter().copied(), point_dir(out, point))
        }
    }
}

/// The folder of grid point `index`.
pub fn point_dir(out: &Path, index: usize) -> PathBuf {
    out.join("points").join(format!("{index:04}"))
}

/// What one shard did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardReport {
    /// Units in the shard.
    pub units: usize,
    /// Units run now.
    pub finished: usize,
    /// Units an earlier run had finished.
    pub resumed: usize,
}

/// Refuses an output folder `out` that is not one ([`records::check_output_folder`]).
fn check_out_folder(out: &Path) -> Result<(), SweepError> {
    records::check_output_folder(out).map_err(|reason| SweepError::NotAFolder { arg: "--out", reason })
}

/// Checks, writing nothing, that `out` can hold the sweep of `grid`: it is a folder or can be
/// made one ([`SweepError::NotAFolder`]), it holds no run ([`SweepError::RunFolder`]), and the
/// grid file of an earlier run in it is the
/// same grid ([`SweepError::GridMismatch`]; read no further than the length of `grid`'s:
/// [`records::holds_exactly`]). Ok(true) when it holds that copy already.
pub fn check_out(grid: &Grid, out: &Path) -> Result<bool, SweepError> {
    check_out_folder(out)?;
    // A run's folder (`bait run`, `reproduce`): the sweep's points would be mixed into it.
    if out.join(files::CONFIG).exists() {
        return Err(SweepError::RunFolder(out.display().to_string()));
    }
    let path = out.join(GRID_FILE);
    match records::holds_exactly(&path, grid.source.as_bytes()) {
        Ok(true) => Ok(true),
        Ok(false) => Err(SweepError::GridMismatch(out.display().to_string())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        // A grid file that is there but cannot be read is no reason to write over it.
        Err(source) => Err(SweepError::Read {
            path: path.display().to_string(),
            source,
        }),
    }
}

/// Writes the grid file into `out` or checks that the copy there is the same grid
/// ([`check_out`]). Shards that claim a fresh folder at once (started together) race: the
/// file is published only where none is ([`records::write_new_atomic`]), so exactly one
/// writes it and the others are judged by it.
fn claim_grid(grid: &Grid, out: &Path) -> Result<(), SweepError> {
    if !check_out(grid, out)? && !records::write_new_atomic(&out.join(GRID_FILE), grid.source.as_bytes())? {
        check_out(grid, out)?;
    }
    remove_root_temporaries(out);
    Ok(())
}

/// Removes the temporaries a killed process left in the sweep's own folder and its `slurm`
/// folder (the grid file, `sweep.csv`, the scripts); the points' folders are cleaned as each
/// is claimed.
fn remove_root_temporaries(out: &Path) {
    records::remove_dead_writers_temporaries(out, 0);
    records::remove_dead_writers_temporaries(&out.join("slurm"), 0);
}

fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool, SweepError> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        builder = builder.num_threads(n);
    }
    builder
        .build()
        .map_err(|e| SweepError::Experiment(ExperimentError::Pool(e.to_string())))
}

/// Runs (or resumes) the units of `shard` into `out` on `threads` worker threads (None: one
/// per core), telling `progress` about each. A grid with a point too large for the memory
/// available is refused first, nothing written ([`SweepError::Grid`], naming the grid file
/// and the point).
pub fn run_shard(
    grid: &Grid,
    out: &Path,
    shard: Shard,
    threads: Option<usize>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<ShardReport, SweepError> {
    run_shard_until(grid, out, shard, threads, progress, &AtomicBool::new(false))
}

/// [`run_shard`], starting no unit once `stop` is set (the units in flight finish and are
/// saved): [`SweepError::Interrupted`] if a unit was left out so.
pub fn run_shard_until(
    grid: &Grid,
    out: &Path,
    shard: Shard,
    threads: Option<usize>,
    progress: &(dyn Fn(Progress) + Sync),
    stop: &AtomicBool,
) -> Result<ShardReport, SweepError> {
    // A point too large for memory is refused before anything is written.
    let workers = threads.unwrap_or_else(rayon::current_num_threads);
    grid.check_memory(workers, crate::budget::available_memory())?;
    claim_grid(grid, out)?;
    let plans: Vec<RunPlan> = grid
        .points
        .iter()
        .map(|p| grid.plan(out, p.index, threads))
        .collect();
    for (point, plan) in grid.points.iter().zip(&plans) {
        claim_output(&point.config, plan)?;
    }
    let units: Vec<Unit> = grid
        .units()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| shard.contains(*i))
        .map(|(_, u)| u)
        .collect();
    let outcomes: Vec<Result<Progress, SweepError>> = pool(threads)?.install(|| {
        units
            .par_iter()
            .map(|u| {
                if stop.load(Ordering::Relaxed) {
                    return Err(SweepError::Interrupted);
                }
                let cfg = &grid.points[u.point].config;
                let (_, how) = run_or_resume_trial(cfg, &plans[u.point], &u.controller.into(), u.trial)?;
                progress(how);
                Ok(how)
            })
            .collect()
    });
    let mut report = ShardReport {
        units: units.len(),
        finished: 0,
        resumed: 0,
    };
    for o in outcomes {
        match o? {
            Progress::Finished => report.finished += 1,
            Progress::Resumed => report.resumed += 1,
        }
    }
    Ok(report)
}

/// What a merge wrote.
#[derive(Debug, Clone)]
pub struct Merged {
    /// The grid.
    pub grid: Grid,
    /// Per point, its summary (in point order).
    pub summaries: Vec<crate::summary::Summary>,
    /// Per point, its step timing (in point order).
    pub timings: Vec<crate::summary::Timing>,
    /// The tidy table.
    pub table: PathBuf,
}

/// Collects the finished units of the sweep in `out` into per-point records and summaries
/// and the tidy table `sweep.csv`. Fails, naming the first, if any unit is unfinished, and
/// first if `out` is no folder ([`SweepError::NotAFolder`]).
pub fn merge(out: &Path, threads: Option<usize>) -> Result<Merged, SweepError> {
    merge_until(out, threads, &AtomicBool::new(false))
}

/// [`merge`], starting no grid point once `stop` is set: [`SweepError::Interrupted`] then,
/// the table unwritten.
pub fn merge_until(out: &Path, threads: Option<usize>, stop: &AtomicBool) -> Result<Merged, SweepError> {
    if !out.is_dir() {
        // Said as `bait sweep merge DIR` names it (a file said only "Not a directory").
        return Err(SweepError::NotAFolder {
            arg: "DIR",
            reason: format!(
                "{} {}; expected the output folder of a sweep (the --out of `bait sweep`)",
                out.display(),
                records::what_is(out)
            ),
        });
    }
    let grid = Grid::load(&out.join(GRID_FILE))?;
    remove_root_temporaries(out);
    let units = grid.units();
    let missing: Vec<&Unit> = units
        .iter()
        .filter(|u| {
            let cfg = &grid.points[u.point].config;
            !trial_done(cfg, &grid.plan(out, u.point, None), &u.controller.into(), u.trial)
        })
        .collect();
    if let Some(first) = missing.first() {
        return Err(SweepError::Incomplete {
            missing: missing.len(),
            total: units.len(),
            first: first.to_string(),
        });
    }
    let mut table = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = vec!["point".into()];
    header.extend(grid.axes.iter().map(|a| a.path.clone()));
    header.extend(
        [
            "controller",
            "trial",
            "episodes",
            "lane_progress",
            "merges",
            "collisions",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    header.extend(TABLE1_METRICS.iter().map(|m| m.to_string()));
    let csv_err = |e: csv::Error| {
        SweepError::Write(WriteError::Io {
            path: out.join(TABLE_FILE).display().to_string(),
            source: std::io::Error::other(e.to_string()),
        })
    };
    table.write_record(&header).map_err(csv_err)?;
    let paper = paper_controllers();
    let mut summaries = Vec::with_capacity(grid.points.len());
    let mut timings = Vec::with_capacity(grid.points.len());
    for point in &grid.points {
        if stop.load(Ordering::Relaxed) {
            return Err(SweepError::Interrupted);
        }
        let plan = grid.plan(out, point.index, threads);
        let Experiment {
            runs,
            summary,
            timing,
        } = run_experiment(&point.config, &plan, &|_| {})?;
        if paper.iter().all(|k| grid.controllers.contains(k)) && point.config.experiment.trials >= 2 {
            let stats = compute_stats(&runs)?;
            write_json(&plan.out.join(files::STATS), &stats)?;
        }
        for run in &runs {
            for t in &run.trials {
                let mut row = vec![point.index.to_string()];
                row.extend(point.overrides.iter().map(|(_, v)| value_text(v)));
                row.push(run.name().to_string());
                row.push(t.trial.to_string());
                row.push(t.episodes.len().to_string());
                row.push(
                    t.episodes
                        .iter()
                        .map(|e| e.lane_progress)
                        .sum::<f64>()
                        .to_string(),
                );
                row.push(t.episodes.iter().filter(|e| e.merged).count().to_string());
                row.push(t.episodes.iter().filter(|e| e.collision).count().to_string());
                let metrics = table1(&t.steps);
                row.extend(TABLE1_METRICS.iter().map(|m| match metrics.get(*m) {
                    Some(v) if v.n > 0 => v.mean.to_string(),
                    _ => String::new(),
                }));
                table.write_record(&row).map_err(csv_err)?;
            }
        }
        summaries.push(summary);
        timings.push(timing);
    }
    let bytes = table
        .into_inner()
        .map_err(|e| csv_err(csv::Error::from(e.into_error())))?;
    let path = out.join(TABLE_FILE);
    write_atomic(&path, &bytes)?;
    Ok(Merged {
        grid,
        summaries,
        timings,
        table: path,
    })
}

/// The files of a Slurm submission of a sweep (see [`slurm_scripts`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SlurmScripts {
    /// `shard.sbatch`: the array job, one shard per task.
    pub shard: String,
    /// `merge.sbatch`: the merge, run once every task has succeeded.
    pub merge: String,
    /// `submit.sh`: submits the array and the dependent merge job.
    pub submit: String,
}

/// `s` quoted for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The log file `pattern` (a file name, with Slurm's `%` patterns) in the folder `dir` as the
/// value of an `#SBATCH --output` line: in double quotes (sbatch splits a directive's
/// arguments at white space outside quotes), each `%` of the folder doubled (a literal `%` in
/// Slurm's file name patterns). `dir` must hold no character such a line cannot carry
/// ([`unfit_for_sbatch`]).
fn sbatch_log(dir: &Path, pattern: &str) -> String {
    format!("\"{}/{pattern}\"", dir.display().to_string().replace('%', "%%"))
}

/// The first character of `path` that an `#SBATCH` line cannot carry even quoted: a double
/// quote (it would end the quotes), a backslash, `#` or a control character (a line end).
fn unfit_for_sbatch(path: &str) -> Option<char> {
    path.chars()
        .find(|&c| matches!(c, '"' | '\\' | '#') || c.is_control())
}

/// The Slurm scripts of a sweep of the grid file `grid` into `out` as an array of
/// `array_size` tasks (task K runs shard K/`array_size`, with the task's CPUs as threads)
/// plus a merge job that depends on all of them; `bait` is the command to run. Paths should
/// be absolute, since the jobs run wherever Slurm starts them.
pub fn slurm_scripts(grid: &Path, out: &Path, array_size: usize, bait: &Path) -> SlurmScripts {
    let q = |p: &Path| shell_quote(&p.display().to_string());
    let (grid, outq, bait) = (q(grid), q(out), q(bait));
    let logs = out.join("slurm").join("logs");
    let last = array_size.saturating_sub(1);
    let shard = format!(
        "#!/usr/bin/env bash
#SBATCH --job-name=bait-sweep
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task=1
#SBATCH --output={shard_log}
# One shard of the sweep per array task: task K runs the work units K, K + {array_size}, K + 2*{array_size}, ...
# A task that is killed or requeued resumes: finished units are never recomputed.
set -euo pipefail
exec {bait} sweep {grid} --out {outq} --shard \"${{SLURM_ARRAY_TASK_ID}}/{array_size}\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"
",
        shard_log = sbatch_log(&logs, "shard-%a.out"),
    );
    let merge = format!(
        "#!/usr/bin/env bash
#SBATCH --job-name=bait-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --output={merge_log}
# Collects the shards into per-point summaries and the tidy table sweep.csv.
set -euo pipefail
exec {bait} sweep merge {outq}
",
        merge_log = sbatch_log(&logs, "merge.out"),
    );
    let slurm = out.join("slurm");
    let submit = format!(
        "#!/usr/bin/env bash
# Submits the sweep: the array job, then the merge once every array task has succeeded.
set -euo pipefail
mkdir -p {logs}
array=$(sbatch --parsable {shard_file})
array=${{array%%;*}}
merge=$(sbatch --parsable --dependency=afterok:\"$array\" {merge_file})
echo \"submitted array job $array and merge job ${{merge%%;*}}\"
",
        logs = shell_quote(&logs.display().to_string()),
        shard_file = shell_quote(&slurm.join("shard.sbatch").display().to_string()),
        merge_file = shell_quote(&slurm.join("merge.sbatch").display().to_string()),
    );
    SlurmScripts { shard, merge, submit }
}

/// Checks the grid, copies it to `out/grid.toml` (the copy the jobs read), writes the Slurm
/// scripts of [`slurm_scripts`] to `out/slurm/` and returns the path of `submit.sh`.
pub fn write_slurm(
    grid_path: &Path,
    out: &Path,
    array_size: usize,
    bait: &Path,
) -> Result<PathBuf, SweepError> {
    let grid = Grid::load(grid_path)?;
    // A task beyond the grid's units would run an empty shard (and a count near usize::MAX
    // was written into the script as an array Slurm refuses).
    let units = grid.unit_count();
    if !(1..=units).contains(&array_size) {
        return Err(SweepError::Grid(format!(
            "invalid value for `--array-size`: must be from 1 to {units} (the grid's units: points × controllers × trials)"
        )));
    }
    if let Some(c) = unfit_for_sbatch(&out.display().to_string()) {
        return Err(SweepError::Grid(format!(
            "invalid value for `--out`: {} holds {c:?}, which an #SBATCH --output line cannot carry; choose a folder without it",
            out.display()
        )));
    }
    claim_grid(&grid, out)?;
    let scripts = slurm_scripts(&out.join(GRID_FILE), out, array_size, bait);
    let dir = out.join("slurm");
    write_atomic(&dir.join("shard.sbatch"), scripts.shard.as_bytes())?;
    write_atomic(&dir.join("merge.sbatch"), scripts.merge.as_bytes())?;
    let submit = dir.join("submit.sh");
    write_atomic(&submit, scripts.submit.as_bytes())?;
    Ok(submit)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRID: &str = r#"
[experiment]
trials = 3
[grid]
"planner.samples" = [50, 100]
"human.alpha_phi" = [0.2, 0.25, 0.3]
controllers = ["keep-lane", "scripted-merge"]
"#;

    #[test]
    fn a_killed_writers_temporaries_in_the_sweeps_own_folders_are_removed() {
        // Only the points' folders were cleaned: a killed merge's sweep.csv temporary, or a
        // killed `sweep slurm`'s script temporary, stayed for good.
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("sw");
        std::fs::create_dir_all(out.join("slurm")).unwrap();
        let grid = Grid::from_toml_str(GRID).unwrap();
        claim_grid(&grid, &out).unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let host = records::host_tag();
        let left = [
            out.join(format!("sweep.csv.{host:016x}-{dead}-0.tmp")),
            out.join("slurm")
                .join(format!("submit.sh.{host:016x}-{dead}-1.tmp")),
        ];
        for f in &left {
            std::fs::write(f, "x").unwrap();
        }
        claim_grid(&grid, &out).unwrap();
        if host == 0 {
            return; // no host name: no writer can be told dead
        }
        for f in &left {
            assert!(!f.exists(), "{}", f.display());
        }
        assert!(out.join(GRID_FILE).is_file());
    }

    #[test]
    fn a_grid_of_too_many_units_is_refused_whether_or_not_it_sweeps_the_trials() {
        let samples: Vec<String> = (2..=2001).map(|k| k.to_string()).collect();
        let axis = format!("\"planner.samples\" = [{}]\n", samples.join(", "));
        // 2 000 points × 1 000 trials × 6 controllers, the trials the base's (refused before
        // the points are built) or an axis of their own (after).
        for text in [
            format!("[experiment]\ntrials = 1000\n[grid]\n{axis}"),
            format!("[grid]\n{axis}\"experiment.trials\" = [999, 1000]\n"),
        ] {
            let err = Grid::from_toml_str(&text).unwrap_err().to_string();
            assert!(err.contains(&format!("more than {MAX_UNITS} units")), "{err}");
        }
    }

    #[test]
    fn an_optional_parameter_the_base_leaves_unset_can_be_swept() {
        // `simulated_human.alpha_phi` (unset: the modelled human's) was an unknown parameter
        // to the grid unless the base file set it.
        let grid = Grid::from_toml_str(
            "[grid]\n\"simulated_human.alpha_phi\" = [0.2, 0.3]\ncontrollers = [\"keep-lane\"]\n",
        )
        .unwrap();
        let set: Vec<Option<f64>> = grid
            .points
            .iter()
            .map(|p| p.config.simulated_human.alpha_phi)
            .collect();
        assert_eq!(set, [Some(0.2), Some(0.3)]);
        let err = Grid::from_toml_str("[grid]\n\"simulated_human.alpha_ph\" = [0.2]\n").unwrap_err();
        assert!(
            err.to_string()
                .contains("unknown parameter `simulated_human.alpha_ph`"),
            "{err}"
        );
    }

    #[test]
    fn points_are_the_product_of_the_axes_last_key_fastest() {
        let g = Grid::from_toml_str(GRID).unwrap();
        assert_eq!(g.axes[0].path, "human.alpha_phi", "axes in sorted order");
        assert_eq!(g.points.len(), 6);
        let p = &g.points[1];
        assert_eq!((p.config.human.alpha_phi, p.config.planner.samples), (0.2, 100));
        let p = &g.points[4];
        assert_eq!((p.config.human.alpha_phi, p.config.planner.samples), (0.3, 50));
        assert_eq!(g.base.experiment.trials, 3);
        assert_eq!(g.units().len(), 6 * 2 * 3);
        assert_eq!(g.unit_count(), g.units().len());
        assert_eq!(
            g.units()[7],
            Unit {
                point: 1,
                controller: ControllerKind::KeepLane,
                trial: 1
            }
        );
    }

    #[test]
    fn controllers_default_to_the_six_of_reproduce() {
        let g = Grid::from_toml_str("[grid]\n\"planner.samples\" = [10]\n").unwrap();
        assert_eq!(g.controllers, paper_controllers());
        assert_eq!(g.controllers.len(), 6);
    }

    #[test]
    fn bad_grids_name_the_field() {
        let err = |text: &str| Grid::from_toml_str(text).unwrap_err().to_string();
        assert!(err("[grid]\n\"planner.sample\" = [1]\n").contains("planner.sample"));
        assert!(err("[grid]\n\"human.alpha_phi\" = [0.2, 1.5]\n").contains("human.alpha_phi"));
        assert!(err("[grid]\n\"planner.samples\" = []\n").contains("non-empty"));
        assert!(err("[grid]\n\"planner.cvar\" = [1]\n").contains("section"));
        // The parameter and the value once each, whether of the wrong type or out of range.
        assert_eq!(
            err("[grid]\n\"world.dt\" = [\"x\"]\n"),
            "grid point 0: invalid value for `world.dt` = \"x\": invalid type: string \"x\", expected f64"
        );
        assert_eq!(
            err("[grid]\n\"world.dt\" = [-1.0]\n"),
            "grid point 0: invalid value for `world.dt`: must lie in [0.001, 60], got -1"
        );
        // Sizes that once overflowed an allocation or never finished listing their units.
        let axis = |name: &str| {
            let values: Vec<String> = (1..=1000).map(|i| (f64::from(i) / 1000.0).to_string()).collect();
            format!("\"{name}\" = [{}]\n", values.join(", "))
        };
        let huge = format!("[grid]\n{}{}", axis("human.alpha_phi"), axis("human.eta"));
        assert!(err(&huge).contains("100000 points"), "{}", err(&huge));
        let many = "[experiment]\ntrials = 10000000000000\n[grid]\n\"human.eta\" = [8.0]\n";
        assert!(err(many).contains("units"), "{}", err(many));
        assert!(err("[grid]\ncontrollers = [\"nope\"]\n").contains("nope"));
        assert!(
            err("[grid]\n\"planner.samples\" = [50, 80, 50]\n").contains("lists 50 twice (entries 1 and 3)")
        );
        assert!(err("[grid]\nplanner.samples = [50]\n").contains("\"planner.samples\" = [...]"));
        assert!(err("[planner]\nsamples = 0\n[grid]\n").contains("planner.samples"));
        assert!(err("[experiment]\ntrials = 2\n").contains("[grid]"));
    }

    #[test]
    fn values_listed_twice_are_refused_by_value_not_by_text() {
        // `[1, 1.0]` of a float once ran two identical points, while `[1, 1.0, 1e0]` was refused
        // for its two texts `1.0` at entry 3.
        let err = |axis: &str| {
            Grid::from_toml_str(&format!("[grid]\n{axis}\n"))
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            err("\"human.alpha_phi\" = [1, 1.0]"),
            "`grid.\"human.alpha_phi\"` lists 1.0 twice (entries 1 and 2)"
        );
        assert_eq!(
            err("\"world.dt\" = [1, 1.0, 1e0]"),
            "`grid.\"world.dt\"` lists 1.0 twice (entries 1 and 2)"
        );
        // On any axis of several, whatever the others take.
        assert_eq!(
            err(
                "\"human.eta\" = [4.0, 8.0]\n\"planner.samples\" = [10, 20]\n\"world.dt\" = [0.5, 0.1, 5e-1]"
            ),
            "`grid.\"world.dt\"` lists 0.5 twice (entries 1 and 3)"
        );
        assert_eq!(
            err("\"human.eta\" = [8, 4.0, 8.0]\n\"world.dt\" = [0.5, 0.1]"),
            "`grid.\"human.eta\"` lists 8.0 twice (entries 1 and 3)"
        );
        // Two such axes: the first in sorted order is named.
        assert_eq!(
            err("\"world.dt\" = [1, 1.0]\n\"human.eta\" = [8, 8.0]"),
            "`grid.\"human.eta\"` lists 8.0 twice (entries 1 and 2)"
        );
        assert!(Grid::from_toml_str("[grid]\n\"human.eta\" = [8, 4.0]\n\"world.dt\" = [1, 0.5]\n").is_ok());
    }

    #[test]
    fn a_bad_base_configuration_names_the_line_of_the_grid_file() {
        // The base was once re-serialised without `[grid]` and parsed again: its errors named
        // lines 4 and 2 of a document the user never wrote.
        let err = |text: &str| Grid::from_toml_str(text).unwrap_err().to_string();
        let text = "# a grid\n# comments\n\n[planner]\nsamples = 50\n\n\
                    [experiment]\n# trials\ntrials = 2\ntrialz = 3\n[grid]\n\"planner.samples\" = [50]\n";
        let e = err(text);
        assert!(
            e.starts_with(
                "base configuration: at `experiment.trialz`: TOML parse error at line 10, column 1"
            ),
            "{e}"
        );
        assert!(e.contains("10 | trialz = 3"), "{e}");
        let e = err("# c\n[experiment]\n# c\n# c\nsteps = -4\n[grid]\n\"planner.samples\" = [50]\n");
        assert!(
            e.contains("line 5, column 9") && e.contains("5 | steps = -4"),
            "{e}"
        );
        // `[grid]` above the base: the line is still the file's.
        let e = err("[grid]\n\"planner.samples\" = [50]\n[world]\ndt = \"x\"\n");
        assert!(
            e.contains("at `world.dt`") && e.contains("line 4, column 6"),
            "{e}"
        );
        // Exactly what `bait run --config` says about the same base.
        let base = "[experiment]\ntrialz = 3\n";
        let run = Config::from_toml_str(base).unwrap_err().to_string();
        assert_eq!(
            err(&format!("{base}[grid]\n\"planner.samples\" = [50]\n")),
            format!("base configuration: {run}")
        );
    }

    #[test]
    fn a_point_too_large_for_memory_is_refused_naming_the_grid_file_and_the_point() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.toml");
        let source = "[filter]\nn_z = 100000\n[grid]\n\"filter.n_phi\" = [2, 100000]\n";
        std::fs::write(&path, source).unwrap();
        let grid = Grid::load(&path).unwrap();
        let err = grid.check_memory(2, Some(1 << 30)).unwrap_err();
        assert!(err.is_input());
        // It once named the point but not the file. The file first, once, as the other grid
        // errors name it; then the point and the estimate against the memory available.
        let text = err.to_string();
        assert!(
            text.starts_with(&format!(
                "{}: grid point 1: invalid value for `filter.n_phi`: the run would need about ",
                path.display()
            )),
            "{text}"
        );
        assert!(text.contains(", but 1.0 GiB is available: "), "{text}");
        assert_eq!(text.matches(&path.display().to_string()).count(), 1, "{text}");
        // A grid not read from a file names the point alone; an unknown budget checks nothing.
        let parsed = Grid::from_toml_str(source).unwrap();
        let text = parsed.check_memory(2, Some(1 << 30)).unwrap_err().to_string();
        assert!(
            text.starts_with("grid point 1: invalid value for `filter.n_phi`: "),
            "{text}"
        );
        assert!(grid.check_memory(2, None).is_ok());
    }

    #[test]
    fn of_shards_that_claim_one_fresh_folder_at_once_exactly_one_writes_its_grid() {
        // Once each found no grid.toml and renamed its own over it: the last rename won, and
        // the other shards went on under a grid that was not theirs.
        let grid = |trials: u32| {
            Grid::from_toml_str(&GRID.replace("trials = 3", &format!("trials = {trials}"))).unwrap()
        };
        let claim = |grids: &[Grid], out: &Path| -> Vec<Result<(), SweepError>> {
            crate::at_once::run_at_once(grids, |g| claim_grid(g, out))
        };
        let different: Vec<Grid> = (1..=4).map(grid).collect();
        let alike: Vec<Grid> = (0..4).map(|_| grid(3)).collect();
        for round in 0..20 {
            let tmp = tempfile::tempdir().unwrap();
            let results = claim(&alike, &tmp.path().join("alike"));
            assert!(results.iter().all(Result::is_ok), "round {round}: {results:?}");
            let out = tmp.path().join("out");
            let results = claim(&different, &out);
            let won: Vec<usize> = (0..4).filter(|&i| results[i].is_ok()).collect();
            assert_eq!(won.len(), 1, "round {round}: {results:?}");
            for r in &results {
                assert!(matches!(r, Ok(()) | Err(SweepError::GridMismatch(_))), "{r:?}");
            }
            let held = std::fs::read_to_string(out.join(GRID_FILE)).unwrap();
            assert_eq!(held, different[won[0]].source, "round {round}");
        }
    }

    #[test]
    fn a_grid_file_that_cannot_be_read_is_not_written_over() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::create_dir(tmp.path().join(GRID_FILE)).unwrap();
        let g = Grid::from_toml_str(GRID).unwrap();
        let err = claim_grid(&g, tmp.path()).unwrap_err();
        assert!(
            matches!(err, SweepError::Read { .. }) && err.is_input(),
            "{err:?}"
        );
        assert!(tmp.path().join(GRID_FILE).is_dir());
    }

    #[test]
    fn shards_partition_the_units() {
        assert_eq!("1/4".parse::<Shard>().unwrap(), Shard { index: 1, count: 4 });
        for bad in ["4/4", "1/0", "x/2", "3", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let shards: Vec<Shard> = (0..4).map(|index| Shard { index, count: 4 }).collect();
        for unit in 0..37 {
            assert_eq!(shards.iter().filter(|s| s.contains(unit)).count(), 1);
        }
        assert!(shards[2].contains(6) && !shards[2].contains(7));
    }

    #[test]
    fn slurm_scripts_run_one_shard_per_array_task() {
        let s = slurm_scripts(
            Path::new("/g/grid.toml"),
            Path::new("/o/it's"),
            4,
            Path::new("/bin/bait"),
        );
        assert!(s.shard.contains("#SBATCH --array=0-3\n"));
        assert!(s.shard.contains("--shard \"${SLURM_ARRAY_TASK_ID}/4\""));
        assert!(s.shard.contains(r"--out '/o/it'\''s'"));
        assert!(s.merge.contains("sweep merge '/o/it'\\''s'"));
        assert!(s.submit.contains("--dependency=afterok:\"$array\""));
        // The log paths are quoted for sbatch (white space) and keep a literal %.
        let s = slurm_scripts(
            Path::new("/g/grid.toml"),
            Path::new("/o/sw eep/50%"),
            4,
            Path::new("/bin/bait"),
        );
        assert!(
            s.shard
                .contains("#SBATCH --output=\"/o/sw eep/50%%/slurm/logs/shard-%a.out\"\n"),
            "{}",
            s.shard
        );
        assert!(s
            .merge
            .contains("#SBATCH --output=\"/o/sw eep/50%%/slurm/logs/merge.out\"\n"));
        assert_eq!(unfit_for_sbatch("/o/sw eep/50%"), None);
        for bad in ["/o/a\"b", "/o/a#b", "/o/a\\b", "/o/a\nb"] {
            assert!(unfit_for_sbatch(bad).is_some(), "{bad:?}");
        }
    }
}
