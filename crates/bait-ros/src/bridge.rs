//! The vehicle bridge's logic, free of DDS: it drives one [`bait::session::Session`] at the
//! control period from the latest odometry and decides, every tick, the command to send.
//!
//! Each tick ([`Bridge::tick`]):
//!
//! 1. both inputs are judged by their watchdogs ([`OdomInput`]); a latched emergency stop
//!    (or, when a heartbeat is required, an e-stop topic that has not spoken yet; one that
//!    falls silent latches the stop), a missing, stale or invalid
//!    input (a rejection since the last tick counts, even if a valid message followed) means
//!    a **stop** (full brake, zero steering). A stop for stale or invalid data is a
//!    *watchdog stop*: counted and logged when it begins, and logged again when fresh data
//!    resumes driving;
//! 2. otherwise, between episodes, a pending start request (at most `start_timeout_periods`
//!    old; an e-stop clears it) opens the next episode at the observed state
//!    ([`Session::begin_episode`]); in an episode, the observed state ends the step in flight
//!    ([`Session::step`] with [`HumanInput::Unknown`]: the human's grid action is inferred
//!    from its motion) and the report's next control is sent. A step needs a message of each
//!    car newer than the last step's, motion since then within `watchdog.max_speed`, and each
//!    car's speed within `watchdog.speed_margin` of its model's range; otherwise it is a
//!    watchdog stop. After a stop inside an episode, or a tick more than
//!    `watchdog.max_tick_gap` periods after the last step, the loop is re-anchored at the
//!    observed state ([`Session::resync`]) instead;
//! 3. the episode ends on its step count (or a collision) inside the session, or when the
//!    robot has merged (`end_on_merge`); its records go to `steps.csv`/`episodes.csv`, the
//!    same rows as `bait run` writes, without ground truth;
//! 4. if the step (filter + plan) overran `plan_budget · period`, the last safe plan's next
//!    action is sent instead ([`Session::override_control`], so the filter hears what the car
//!    did) and the overrun is logged; after `watchdog.max_overruns` in a row, or once that
//!    plan is used up, the car is stopped ([`StopReason::Overrun`]) and the session
//!    re-anchored; a step within budget ends the streak, and so does a re-plan after a stop
//!    (not one after a late tick: a re-plan skips the filter); a
//!    re-plan after a stop, or an episode's first plan, that overruns keeps it stopped; a
//!    step or re-plan after which an odometry is stale is a watchdog stop;
//! 5. a fresh plan that is the planner's fallback (no rollout within the task constraint) is
//!    counted and logged (`no_safe_plan`) and, with `watchdog.stop_without_safe_plan`, a stop
//!    ([`StopReason::NoSafePlan`]);
//! 6. a decision whose control was not finite (a user's own controller returned NaN or ±∞;
//!    the session puts the model's stop in its place) is logged (`invalid_control`) and a stop
//!    ([`StopReason::InvalidControl`]).
//!
//! With an output folder ([`Records`]) every record is written once, as it happens, and
//! synced to disk: each safety event is appended to `safety.csv` (time, episode, step, event,
//! detail), each step's row to `steps_open.csv`; when an episode closes, its rows (now with
//! their prediction errors) are appended to `steps.csv`, its row to `episodes.csv`, and
//! `steps_open.csv` is removed. So a killed node loses at most the step in flight (a file
//! `steps_open.csv` left behind holds the rows of the episode it was in), and a long drive
//! pays each row once. A write that fails (a full disk) is logged, and the rows it did not
//! write go out with the next write of the same file that succeeds: `steps_open.csv` then
//! stays and holds every step row not yet in `steps.csv`; one that cannot be removed at a close
//! is emptied to its header line (its rows are in `steps.csv` by then) and takes the next
//! episode's rows. Each CSV file has its header line from the start, also while it has
//! no rows (a node that has seen no traffic yet). A folder that already holds any of these
//! files is refused, so a second drive never overwrites or mixes with the first.
//!
//! The bridge's memory is bounded however long it drives: it holds the open episode's step
//! rows, the last closed episode's rows and the last [`Bridge::EVENTS_KEPT`] safety events
//! ([`Bridge::steps`], [`Bridge::episodes`], [`Bridge::events`], each a [`Rows`]), and drops
//! earlier rows, with an output folder only once their file holds them: rows a failed write
//! left out stay until a write takes them. The step latencies are counted in a fixed
//! histogram ([`LatencyHistogram`]).

use crate::config::RosConfig;
use crate::input::{Health, OdomInput, Rejection};
use crate::msg::{DiagnosticStatus, KeyValue, Odometry};
use bait::control::{Controller, ControllerKind};
use bait::rng::{stream, Purpose};
use bait::session::{Decision, HumanInput, Session, SessionError};
use bait::sim::{Control, JointState, World};
use bait::Config;
use bait_lab::records::{write_atomic, write_json, CsvLog, EpisodeRecord, StepRecord, WriteError};
use bait_lab::runner::{build_controller, EpisodeContext, PredictionObserver, StepContext, TrialObserver};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Why the node sends a stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// No episode is open.
    Idle,
    /// An input has not delivered its first valid message (startup).
    Startup,
    /// An input is stale or invalid, a car's speed is outside its model's range, or a step
    /// outlasted its inputs' freshness.
    Watchdog,
    /// The emergency stop is latched.
    EStop,
    /// The node is shutting down (Ctrl-C or SIGTERM): it holds the car at a stop until it
    /// exits.
    Shutdown,
    /// Planning overran `watchdog.max_overruns` times in a row, or the last safe plan is used
    /// up, or the re-plan after a stop overran.
    Overrun,
    /// The plan found no rollout within the hard task constraint (eq. task_constraint), or
    /// none with a finite cost, or could not plan from its input; the planner's least-violating
    /// rollout is not driven (`watchdog.stop_without_safe_plan`).
    NoSafePlan,
    /// The controller's control was not finite (a user's own controller that returned NaN or
    /// ±∞): nothing it said is driven.
    InvalidControl,
}

impl StopReason {
    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Idle => "idle",
            StopReason::Startup => "startup",
            StopReason::Watchdog => "watchdog",
            StopReason::EStop => "estop",
            StopReason::Shutdown => "shutdown",
            StopReason::Overrun => "overrun",
            StopReason::NoSafePlan => "no_safe_plan",
            StopReason::InvalidControl => "invalid_control",
        }
    }
}

/// The command of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Drive with the robot's control; `speed` is the speed the model expects after Δt.
    Drive {
        /// Steering and acceleration.
        control: Control,
        /// Target speed (road frame, m/s).
        speed: f64,
    },
    /// Full brake, zero steering.
    Stop(StopReason),
}

impl Command {
    /// Whether this is a stop.
    pub fn is_stop(&self) -> bool {
        matches!(self, Command::Stop(_))
    }
}

/// One line of `safety.csv` (its field names also give the header of a log without events).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SafetyEvent {
    /// Seconds since the node started.
    pub t: f64,
    /// Episode index (the next one between episodes).
    pub episode: usize,
    /// Step index in the episode (empty between episodes).
    pub step: Option<usize>,
    /// `watchdog_stop`, `resume`, `estop_latched`, `estop_reset`, `overrun`, `overrun_stop`,
    /// `tick_gap`, `session_error`, `episode_start`, `episode_start_expired`, `episode_end`, ….
    pub event: String,
    /// Details (which input and why, the plan time, …).
    pub detail: String,
}

/// Why a bridge could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The model's configuration does not validate.
    #[error("{0}")]
    Model(#[from] SessionError),
    /// The records folder already holds a run's records.
    #[error(
        "{dir} already holds records ({file}); give the node a folder of its own, so that no \
         earlier run's records are overwritten or mixed with this one's"
    )]
    RecordsExist {
        /// The folder.
        dir: String,
        /// The first record file found in it.
        file: &'static str,
    },
    /// A record file could not be written.
    #[error("{0}")]
    Write(#[from] WriteError),
}

/// The rows of one of the bridge's growing lists (step rows, episode rows, safety events)
/// that it still holds: the list's rows from row [`Rows::first`] on, in order. The rows
/// before it have been dropped from memory: with a records folder only once their file holds
/// them (appended and synced), so no row is lost; [`Bridge::steps`], [`Bridge::episodes`] and
/// [`Bridge::events`] say which rows each list keeps. It reads as a slice of the rows held.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows<T> {
    /// The index in the run's list of `rows[0]` (the rows dropped before it).
    first: usize,
    rows: Vec<T>,
}

impl<T> Default for Rows<T> {
    fn default() -> Self {
        Self {
            first: 0,
            rows: Vec::new(),
        }
    }
}

impl<T> Rows<T> {
    /// The index in the run's list of the first row held: how many rows were dropped.
    pub fn first(&self) -> usize {
        self.first
    }

    /// The rows of the run so far, held or dropped.
    pub fn total(&self) -> usize {
        self.first + self.rows.len()
    }

    /// The rows held.
    pub fn as_slice(&self) -> &[T] {
        &self.rows
    }

    fn push(&mut self, row: T) {
        self.rows.push(row);
    }

    /// The rows held from the run's row `index` on (none when `index` is past the last).
    fn since(&self, index: usize) -> &[T] {
        debug_assert!(
            index >= self.first,
            "row {index} was dropped (first held {})",
            self.first
        );
        self.rows
            .get(index.saturating_sub(self.first)..)
            .unwrap_or_default()
    }

    /// [`Rows::since`], to amend them.
    fn since_mut(&mut self, index: usize) -> &mut [T] {
        let from = index.saturating_sub(self.first).min(self.rows.len());
        &mut self.rows[from..]
    }

    /// Drops the rows before the run's row `index` (those held before it).
    fn drop_before(&mut self, index: usize) {
        let n = index.saturating_sub(self.first).min(self.rows.len());
        if n > 0 {
            self.rows.drain(..n);
            self.first += n;
        }
    }
}

impl<T> std::ops::Deref for Rows<T> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        &self.rows
    }
}

impl<'a, T> IntoIterator for &'a Rows<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;

    fn into_iter(self) -> Self::IntoIter {
        self.rows.iter()
    }
}

/// A CSV file that follows one of the bridge's growing lists of rows: each write appends the
/// rows it has not written yet, so the rows of a write that failed (a full disk) go out with
/// the next one that succeeds.
#[derive(Debug)]
struct Follower<T> {
    log: CsvLog<T>,
    /// The index in the run's list (not in the rows held, [`Rows::first`]) of the first row
    /// not in the file yet: the bridge may drop the rows before it.
    written: usize,
}

impl<T: Serialize + serde::de::DeserializeOwned> Follower<T> {
    /// A new file at `path` (with its header line) that holds the list from row `written` on.
    fn create(path: &Path, written: usize) -> Result<Self, WriteError> {
        Ok(Self {
            log: CsvLog::create(path)?,
            written,
        })
    }

    /// Appends the rows of `rows` not written yet (all held: the bridge drops none before
    /// [`Follower::written`]).
    fn catch_up(&mut self, rows: &Rows<T>) -> Result<(), WriteError> {
        let new = rows.since(self.written);
        if !new.is_empty() {
            self.log.append(new)?;
            self.written = rows.total();
        }
        Ok(())
    }
}

/// The record files of a bridge's output folder (see the module documentation).
#[derive(Debug)]
pub struct Records {
    dir: PathBuf,
    steps: Follower<StepRecord>,
    /// The step rows not in `steps.csv` yet (`steps_open.csv`): the open episode's, and any
    /// of a closed episode whose rows could not be appended to `steps.csv`.
    open: Option<Follower<StepRecord>>,
    episodes: Follower<EpisodeRecord>,
    safety: Follower<SafetyEvent>,
}

impl Records {
    /// The files a records folder holds; a folder holding any of them is refused.
    pub const FILES: [&'static str; 7] = [
        "config.toml",
        "ros.toml",
        "steps.csv",
        "steps_open.csv",
        "episodes.csv",
        "safety.csv",
        "ros_summary.json",
    ];

    /// Refuses a folder that holds any of [`Records::FILES`] ([`BridgeError::RecordsExist`]).
    pub fn check_unused(dir: &Path) -> Result<(), BridgeError> {
        match Self::FILES
            .into_iter()
            .find(|f| std::fs::symlink_metadata(dir.join(f)).is_ok())
        {
            Some(file) => Err(BridgeError::RecordsExist {
                dir: dir.display().to_string(),
                file,
            }),
            None => Ok(()),
        }
    }

    /// Makes the folder `dir` (when missing) and its files: the model's and the node's
    /// configurations (`configs`), and the CSV files with their header lines; refuses a
    /// folder that holds any of [`Records::FILES`]. `ros_summary.json` is written by the
    /// bridge, last.
    fn create(dir: &Path, configs: [&str; 2]) -> Result<Self, BridgeError> {
        Self::check_unused(dir)?;
        // `write_atomic` makes the folder when it is missing.
        write_atomic(&dir.join("config.toml"), configs[0].as_bytes())?;
        write_atomic(&dir.join("ros.toml"), configs[1].as_bytes())?;
        Ok(Self {
            dir: dir.to_path_buf(),
            steps: Follower::create(&dir.join("steps.csv"), 0)?,
            open: None,
            episodes: Follower::create(&dir.join("episodes.csv"), 0)?,
            safety: Follower::create(&dir.join("safety.csv"), 0)?,
        })
    }

    /// Appends the bridge's new step rows (`steps`, all it holds) to the open episode's file,
    /// made at the first step after `steps.csv` took every earlier row.
    fn step(&mut self, steps: &Rows<StepRecord>) -> Result<(), WriteError> {
        let open = match &mut self.open {
            Some(open) => open,
            None => self.open.insert(Follower::create(
                &self.dir.join("steps_open.csv"),
                self.steps.written,
            )?),
        };
        open.catch_up(steps)
    }

    /// Appends the bridge's new safety events (`events`, all it holds) to `safety.csv`.
    fn events(&mut self, events: &Rows<SafetyEvent>) -> Result<(), WriteError> {
        self.safety.catch_up(events)
    }

    /// Appends the step rows and episode rows not written yet (an episode just closed, and
    /// any whose close failed to write), then removes the open episode's file; on a failure
    /// the file stays, holds the next episode's rows too, and the next close tries again.
    ///
    /// A file that cannot be removed (its rows are all in `steps.csv` by then) is emptied to
    /// its header line instead and kept for the next episode's rows, so that the steps still
    /// reach the disk one by one; where it cannot be emptied either, it keeps the closed
    /// episode's rows, which are also in `steps.csv`, before the next one's (each row has its
    /// episode and step). The next close tries the removal again.
    fn close_episode(
        &mut self,
        steps: &Rows<StepRecord>,
        episodes: &Rows<EpisodeRecord>,
    ) -> Result<(), WriteError> {
        self.steps.catch_up(steps)?;
        self.episodes.catch_up(episodes)?;
        if let Some(mut open) = self.open.take() {
            // A file someone removed already is gone as this close wants it: the next step
            // makes a new one.
            let removed = std::fs::remove_file(open.log.path()).or_else(|e| {
                if e.kind() == std::io::ErrorKind::NotFound {
                    Ok(())
                } else {
                    Err(e)
                }
            });
            if let Err(source) = removed {
                let error = WriteError::Io {
                    path: open.log.path().display().to_string(),
                    source,
                };
                // Best effort: the error that counts is the removal's.
                let _ = open.log.clear();
                open.written = self.steps.written;
                self.open = Some(open);
                return Err(error);
            }
        }
        Ok(())
    }
}

/// Counters and timings of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BridgeStats {
    /// Steps the session took.
    pub steps: usize,
    /// Episodes closed.
    pub episodes: usize,
    /// Commands sent (stops included).
    pub commands: usize,
    /// Stop commands sent.
    pub stop_commands: usize,
    /// Watchdog stops begun.
    pub watchdog_stops: usize,
    /// Emergency stops latched.
    pub estops: usize,
    /// Planning overruns.
    pub overruns: usize,
    /// Stops begun for a plan without a safe rollout ([`StopReason::NoSafePlan`]).
    pub no_safe_plans: usize,
    /// Decisions whose control was not finite ([`StopReason::InvalidControl`]).
    pub invalid_controls: usize,
    /// Episodes that ended merged.
    pub merged: usize,
    /// Episodes that ended in a collision.
    pub collisions: usize,
    /// Wall time of the session steps (filter + plan, ms): a histogram of fixed size, not
    /// every latency, so a run of any length keeps its quantiles in bounded memory.
    pub step_ms: LatencyHistogram,
}

/// Latencies (ms) counted in a fixed logarithmic histogram: memory bounded however long the
/// run (at most [`LatencyHistogram::BUCKETS`] counters), and [`LatencyHistogram::latency`]
/// costs the same at any count (a run once kept every latency and sorted them all at each
/// episode's end).
///
/// Bucket 0 counts the latencies below [`LatencyHistogram::LOW_MS`]; bucket `i ≥ 1` those
/// in `[LOW_MS · GROWTH^(i−1), LOW_MS · GROWTH^i)`, the last also every longer one (about
/// 20 minutes on). A quantile is the geometric middle of the bucket holding its nearest-rank
/// value, clamped to the smallest and largest latency counted: within ½ % (√GROWTH − 1) of
/// the exact nearest-rank value from 1 µs to 20 minutes, and within 1 µs below that. The
/// count, the minimum and the maximum (the 0- and 1-quantiles) are exact.
#[derive(Clone, PartialEq)]
pub struct LatencyHistogram {
    /// Counts per bucket, grown to the highest bucket used.
    counts: Vec<u64>,
    count: u64,
    min: f64,
    max: f64,
}

impl LatencyHistogram {
    /// The lower bound of bucket 1 (ms): 1 µs.
    pub const LOW_MS: f64 = 1e-3;
    /// The ratio of a bucket's upper bound to its lower bound.
    pub const GROWTH: f64 = 1.01;
    /// The number of buckets.
    pub const BUCKETS: usize = 2100;

    /// Counts a latency of `ms`.
    pub fn record(&mut self, ms: f64) {
        let bucket = if ms >= Self::LOW_MS {
            let i = 1.0 + ((ms / Self::LOW_MS).ln() / Self::GROWTH.ln()).floor();
            (i as usize).min(Self::BUCKETS - 1)
        } else {
            0
        };
        if self.counts.len() <= bucket {
            self.counts.resize(bucket + 1, 0);
        }
        self.counts[bucket] += 1;
        self.count += 1;
        self.min = self.min.min(ms);
        self.max = self.max.max(ms);
    }

    /// The latencies counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The nearest-rank `p`-quantile (0 ≤ p ≤ 1), within the histogram's resolution (see the
    /// type's documentation); 0 without latencies.
    pub fn quantile(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((self.count - 1) as f64 * p.clamp(0.0, 1.0)).round() as u64;
        if rank == 0 {
            return self.min;
        }
        if rank == self.count - 1 {
            return self.max;
        }
        let mut below = 0;
        let bucket = self
            .counts
            .iter()
            .position(|&n| {
                below += n;
                below > rank
            })
            .unwrap_or(self.counts.len() - 1);
        let middle = if bucket == 0 {
            Self::LOW_MS / 2.0
        } else {
            Self::LOW_MS * Self::GROWTH.powf(bucket as f64 - 0.5)
        };
        middle.clamp(self.min, self.max)
    }

    /// The median, 99th percentile and (exact) maximum; zeros without latencies.
    pub fn latency(&self) -> Latency {
        Latency {
            median: self.quantile(0.5),
            p99: self.quantile(0.99),
            max: if self.count == 0 { 0.0 } else { self.max },
        }
    }
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: Vec::new(),
            count: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl std::fmt::Debug for LatencyHistogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatencyHistogram")
            .field("count", &self.count)
            .field("latency", &self.latency())
            .finish_non_exhaustive()
    }
}

/// Serialized as its count and [`Latency`], not its buckets.
impl Serialize for LatencyHistogram {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Counted {
            count: u64,
            #[serde(flatten)]
            latency: Latency,
        }
        Counted {
            count: self.count,
            latency: self.latency(),
        }
        .serialize(serializer)
    }
}

/// The bridge: session, watchdogs, e-stop latch, records.
pub struct Bridge {
    cfg: RosConfig,
    controller: String,
    world: World,
    session: Session,
    ego: OdomInput,
    human: OdomInput,
    /// The inputs' health as the last tick judged it (ego, human), for its diagnostics: the
    /// tick marks held rejections seen, after which the inputs may read fresh again.
    judged: [Health; 2],
    estop_input: bool,
    estop_latched: bool,
    /// When the last e-stop message arrived (for `watchdog.estop_heartbeat_periods`).
    estop_heard: Option<Instant>,
    /// The e-stop heartbeat is missing (logged when it begins).
    estop_silent: bool,
    /// The reset topic reads true: its last sample, held from the start until a false
    /// arrives; a reset there is a press, a change to true ([`Bridge::estop_reset_input`]).
    reset_held: bool,
    /// [`Bridge::shut_down`] was called: every tick is a stop.
    shutting_down: bool,
    /// When the pending start request was made.
    start_requested: Option<Instant>,
    /// An episode is open and the last tick did not step it (a stop): re-anchor first.
    paused: bool,
    /// Accepted messages of (ego, human) when the session last took a state (episode start,
    /// step or resync): a step needs a newer message of each car.
    used: [u64; 2],
    /// The stamps of the messages behind the session's state (ego, human).
    used_stamps: [f64; 2],
    /// The tick at which the session last took a state.
    used_at: Option<Instant>,
    /// Planning overruns in a row.
    overrun_streak: u32,
    /// The last fresh plan was the planner's fallback ([`Bridge::no_safe_plan`]).
    without_safe_plan: bool,
    /// The stop in force at the last tick (None while driving).
    stopped: Option<StopReason>,
    /// The plan behind the last command sent: the fallback when planning overruns.
    last_plan: Vec<Control>,
    /// What the car was last told to do, in model units: the control of the last drive
    /// command, or the stop (what a re-anchor tells the session the car did meanwhile).
    last_sent: Control,
    last_step_ms: f64,
    last_overrun: bool,
    max_episodes: Option<usize>,
    /// The output folder's files, when the bridge has one.
    records: Option<Records>,
    predictions: PredictionObserver,
    /// Step rows held (see [`Bridge::steps`]).
    steps: Rows<StepRecord>,
    /// Episode rows held (see [`Bridge::episodes`]).
    episodes: Rows<EpisodeRecord>,
    /// Safety events held (see [`Bridge::events`]).
    events: Rows<SafetyEvent>,
    /// The written safety events [`Bridge::events`] keeps at most.
    events_kept: usize,
    /// Counters.
    pub stats: BridgeStats,
    started: Instant,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge")
            .field("stats", &self.stats)
            .field("session", &self.session)
            .finish_non_exhaustive()
    }
}

impl Bridge {
    /// A bridge for the node configuration `cfg` (validated) and the model `model` (an
    /// error naming the field when it does not validate), writing its records into `out` when
    /// given: a folder that holds no records yet ([`BridgeError::RecordsExist`]), made when
    /// missing; its files exist, with their header lines, once this returns. The controller
    /// and the filter use the random streams of `bait run`'s trial `cfg.trial`.
    pub fn new(cfg: &RosConfig, model: &Config, out: Option<&Path>) -> Result<Self, BridgeError> {
        let kind = ControllerKind::from_name(&cfg.controller).unwrap_or(ControllerKind::BaitAdapt);
        let controller = build_controller(model, kind, cfg.trial);
        Self::with_controller(cfg, model, out, controller, kind.name(), kind.stream_id())
    }

    /// [`Bridge::new`] driving a controller of the caller's own (`cfg.controller` is not read):
    /// `name` is the controller's name in the records, `stream_id` the id of its random streams
    /// (the filter's stream of trial `cfg.trial` is derived from it, as in `bait run`). A
    /// decision whose control is not finite stops the car ([`StopReason::InvalidControl`]).
    pub fn with_controller(
        cfg: &RosConfig,
        model: &Config,
        out: Option<&Path>,
        controller: Box<dyn Controller + Sync>,
        name: &str,
        stream_id: u64,
    ) -> Result<Self, BridgeError> {
        let filter_rng = stream(
            model.experiment.seed,
            cfg.trial as u64,
            stream_id,
            Purpose::Filter,
        );
        let session = Session::new(model, controller, filter_rng)?;
        let records = match out {
            Some(dir) => Some(Records::create(
                dir,
                [&model.to_toml_string(), &cfg.to_toml_string()],
            )?),
            None => None,
        };
        let mut ego = OdomInput::new(cfg);
        let mut human = OdomInput::new(cfg);
        ego.set_jump_check(false);
        human.set_jump_check(false);
        let bridge = Self {
            cfg: cfg.clone(),
            controller: name.to_string(),
            world: World::new(&model.world),
            session,
            ego,
            human,
            judged: [Health::Missing; 2],
            estop_input: false,
            estop_latched: false,
            estop_heard: None,
            estop_silent: false,
            reset_held: true,
            shutting_down: false,
            start_requested: None,
            paused: false,
            used: [0; 2],
            used_stamps: [f64::NAN; 2],
            used_at: None,
            overrun_streak: 0,
            without_safe_plan: false,
            stopped: None,
            last_plan: Vec::new(),
            last_sent: Control::default(),
            last_step_ms: 0.0,
            last_overrun: false,
            max_episodes: None,
            records,
            predictions: PredictionObserver::new(model.planner.horizon),
            steps: Rows::default(),
            episodes: Rows::default(),
            events: Rows::default(),
            events_kept: Self::EVENTS_KEPT,
            stats: BridgeStats::default(),
            started: Instant::now(),
        };
        bridge.write_summary()?;
        Ok(bridge)
    }

    /// The node configuration the bridge runs under.
    pub fn config(&self) -> &RosConfig {
        &self.cfg
    }

    /// The most safety events [`Bridge::events`] holds once they are written (or, without a
    /// records folder, at all).
    pub const EVENTS_KEPT: usize = 1000;

    /// The step rows held in memory, in order (the run's rows from [`Rows::first`] on): the
    /// open episode's, the last closed episode's (with their prediction errors), and, with a
    /// records folder, any earlier ones `steps.csv` does not hold yet (its append failed; they
    /// go out with the next episode's close that succeeds). The rows before them are dropped,
    /// with a records folder once `steps.csv` holds them, so a long drive holds at most two
    /// episodes' rows (the open episode's stay until its close adds their prediction errors).
    /// Without a folder the rows of older episodes are dropped all the same: the records
    /// folder keeps a whole run, the memory a bounded view of its end.
    pub fn steps(&self) -> &Rows<StepRecord> {
        &self.steps
    }

    /// The episode rows held in memory: the last closed episode's and, with a records folder,
    /// any earlier ones `episodes.csv` does not hold yet; the earlier ones are dropped (once
    /// written), as with [`Bridge::steps`].
    pub fn episodes(&self) -> &Rows<EpisodeRecord> {
        &self.episodes
    }

    /// The safety events held in memory: the last [`Bridge::EVENTS_KEPT`] and, with a records
    /// folder, any earlier ones `safety.csv` does not hold yet (its append failed, as the
    /// `write_error` events that say so); the earlier ones are dropped (once written).
    pub fn events(&self) -> &Rows<SafetyEvent> {
        &self.events
    }

    /// Refuses start requests after `n` episodes.
    pub fn set_max_episodes(&mut self, n: usize) {
        self.max_episodes = Some(n);
    }

    /// All the episodes asked for are done (never without a limit).
    pub fn finished(&self) -> bool {
        self.max_episodes
            .is_some_and(|n| self.stats.episodes >= n && self.session.state().is_none())
    }

    /// The session (posterior, episode, step).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Sets the node's clock, against which the odometry stamps are judged: the wall-clock
    /// time `wall` (s since the epoch) at `at` ([`OdomInput::set_clock`]).
    pub fn set_clock(&mut self, at: Instant, wall: f64) {
        self.ego.set_clock(at, wall);
        self.human.set_clock(at, wall);
    }

    /// An ego odometry arrived at `now`.
    pub fn ego_odom(&mut self, msg: &Odometry, now: Instant) -> Option<Rejection> {
        self.ego.receive(msg, now)
    }

    /// A human-car odometry arrived at `now`.
    pub fn human_odom(&mut self, msg: &Odometry, now: Instant) -> Option<Rejection> {
        self.human.receive(msg, now)
    }

    /// The emergency-stop input arrived at `now`: true latches the stop (and clears a pending
    /// start request); either value is a heartbeat.
    pub fn estop(&mut self, asserted: bool, now: Instant) {
        self.estop_input = asserted;
        self.estop_heard = Some(now);
        self.estop_silent = false;
        if asserted {
            self.latch_estop(String::new());
        }
    }

    /// An e-stop sample could not be read (undecodable): the stop latches, as if pressed, since
    /// the node cannot tell what it said.
    pub fn estop_unreadable(&mut self) {
        self.latch_estop("an e-stop message could not be decoded".into());
    }

    fn latch_estop(&mut self, detail: String) {
        if self.start_requested.take().is_some() {
            self.log("episode_start_cleared", "the e-stop latched".into());
        }
        if !self.estop_latched {
            self.estop_latched = true;
            self.stats.estops += 1;
            self.log("estop_latched", detail);
        }
    }

    /// An explicit reset of the emergency stop; refused (and logged), saying why, while the
    /// e-stop input still reads true, or while a required heartbeat is missing (no e-stop
    /// message since the last tick found it silent). Ok when the latch is released (or was
    /// not latched).
    pub fn estop_reset(&mut self) -> Result<(), &'static str> {
        if !self.estop_latched {
            return Ok(());
        }
        let refused = if self.estop_input {
            Some("the e-stop input is still asserted")
        } else if self.estop_silent {
            Some("the e-stop heartbeat is missing")
        } else {
            None
        };
        if let Some(why) = refused {
            self.log_refusal("estop_reset_refused", why);
            return Err(why);
        }
        self.estop_latched = false;
        self.log("estop_reset", String::new());
        Ok(())
    }

    /// A sample of the reset topic (`std_msgs/Bool`) arrived. A press, a true after a false, is
    /// a reset ([`Bridge::estop_reset`]: Some with its outcome); every other sample is None.
    /// The topic counts as held until its first false, so a publisher that keeps sending true
    /// (a timer, a stuck button, `ros2 topic pub -r 10`, one that joins late) never releases a
    /// latch by itself: the stop stays until the topic reads false and then true, or the
    /// reset service (`/bait/reset_estop`, the way to reset with one message) is called. A
    /// held true while the stop is latched is logged (`estop_reset_refused`, once per run of
    /// them). A refused press is spent, so the reset that counts is one made once the cause
    /// has cleared.
    pub fn estop_reset_input(&mut self, pressed: bool) -> Option<Result<(), &'static str>> {
        let press = pressed && !self.reset_held;
        let held = pressed && self.reset_held;
        self.reset_held = pressed;
        if held && self.estop_latched {
            self.log_refusal(
                "estop_reset_refused",
                "the reset topic was already true: a reset there is a change to true (publish false, then \
                 true), or call the reset service",
            );
        }
        press.then(|| self.estop_reset())
    }

    /// Whether the emergency stop is latched.
    pub fn estop_latched(&self) -> bool {
        self.estop_latched
    }

    /// The node is shutting down: the open episode (if any) is closed with the steps it has,
    /// so the records keep it, and every later tick is a stop ([`StopReason::Shutdown`]).
    pub fn shut_down(&mut self) {
        if self.shutting_down {
            return;
        }
        self.shutting_down = true;
        self.log("shutdown", String::new());
        if self.session.state().is_some() {
            self.close_episode();
        }
    }

    /// Asks for the next episode to start at the next tick with fresh inputs; refused (with
    /// the reason) while an episode is open or when all are done. The request expires after
    /// `start_timeout_periods` periods, and an emergency stop clears it.
    pub fn request_start(&mut self) -> Result<(), &'static str> {
        if self.max_episodes.is_some_and(|n| self.stats.episodes >= n) {
            self.log_refusal("episode_start_refused", "all episodes are done");
            return Err("all episodes are done");
        }
        if self.session.state().is_some() {
            return Err("an episode is open");
        }
        if self.estop_latched {
            self.log_refusal("episode_start_refused", "the e-stop is latched");
            return Err("the e-stop is latched");
        }
        self.start_requested = Some(Instant::now());
        Ok(())
    }

    /// Records a safety event and appends it to `safety.csv` at once (a safety event must not
    /// wait for the next step to reach the disk).
    fn log(&mut self, event: &str, detail: String) {
        self.record(SafetyEvent {
            t: self.started.elapsed().as_secs_f64(),
            episode: self.session.episode(),
            step: self.session.step_index(),
            event: event.to_string(),
            detail,
        });
    }

    /// Keeps a safety event and appends it to `safety.csv`.
    fn record(&mut self, entry: SafetyEvent) {
        self.events.push(entry);
        let written = self.records.as_mut().map_or(Ok(()), |r| r.events(&self.events));
        self.note_write_error(written);
        self.forget_events();
    }

    /// Drops the safety events before the last [`Bridge::EVENTS_KEPT`] (`events_kept`), with
    /// a records folder only those in `safety.csv`.
    fn forget_events(&mut self) {
        let keep = self.events.total().saturating_sub(self.events_kept);
        let keep = self.records.as_ref().map_or(keep, |r| keep.min(r.safety.written));
        self.events.drop_before(keep);
    }

    /// Drops the step and episode rows before the last closed episode's (`first_step`: the
    /// run's index of its first step row), with a records folder only those in `steps.csv`
    /// and `episodes.csv`.
    fn forget_closed(&mut self, first_step: usize) {
        let last_episode = self.episodes.total().saturating_sub(1);
        let (steps, episodes) = match &self.records {
            Some(r) => (
                first_step.min(r.steps.written),
                last_episode.min(r.episodes.written),
            ),
            None => (first_step, last_episode),
        };
        self.steps.drop_before(steps);
        self.episodes.drop_before(episodes);
    }

    /// Keeps a failed write in the in-memory log, without writing it: logged to the disk that
    /// failed, a failing disk would log for ever. The next event's write takes it along.
    fn note_write_error(&mut self, written: Result<(), WriteError>) {
        if let Err(e) = written {
            self.events.push(SafetyEvent {
                t: self.started.elapsed().as_secs_f64(),
                episode: self.session.episode(),
                step: self.session.step_index(),
                event: "write_error".into(),
                detail: e.to_string(),
            });
        }
    }

    /// Logs a refused request, unless the events since the last one that was no refusal
    /// already hold the same refusal: requests republished at a rate (`ros2 topic pub -r 10`)
    /// during a latched e-stop would otherwise grow the log, and rewrite it, at that rate.
    fn log_refusal(&mut self, event: &str, detail: &str) {
        let repeated = self
            .events
            .iter()
            .rev()
            .take_while(|e| e.event.ends_with("_refused"))
            .any(|e| e.event == event && e.detail == detail);
        if !repeated {
            self.log(event, detail.into());
        }
    }

    /// The control period's work at `now`: the command to send.
    pub fn tick(&mut self, now: Instant) -> Command {
        let command = self.decide(now);
        self.judged = [self.ego.health(now), self.human.health(now)];
        // Every rejection since the last tick has now been seen (and answered with a stop).
        self.ego.mark_seen();
        self.human.mark_seen();
        self.stats.commands += 1;
        self.last_sent = match command {
            Command::Drive { control, .. } => control,
            // The stop command in model units (the session clips it to the robot's bounds).
            Command::Stop(_) => Control::new(0.0, -self.cfg.watchdog.stop_decel * self.cfg.road.scale),
        };
        if let Command::Stop(reason) = command {
            self.stats.stop_commands += 1;
            if self.session.state().is_some() {
                self.paused = true;
            }
            self.stopped = Some(reason);
        } else {
            if self.stopped == Some(StopReason::Watchdog) {
                self.log("resume", "both odometries fresh and within the model".into());
            }
            self.stopped = None;
        }
        command
    }

    /// A watchdog stop: counted and logged when it begins.
    fn watchdog_stop(&mut self, detail: String) -> Command {
        if self.stopped != Some(StopReason::Watchdog) {
            self.stats.watchdog_stops += 1;
            self.log("watchdog_stop", detail);
        }
        Command::Stop(StopReason::Watchdog)
    }

    fn decide(&mut self, now: Instant) -> Command {
        if self.shutting_down {
            return Command::Stop(StopReason::Shutdown);
        }
        let timeout = self.cfg.start_timeout();
        if self
            .start_requested
            .is_some_and(|at| now.saturating_duration_since(at).as_secs_f64() > timeout)
        {
            self.start_requested = None;
            self.log(
                "episode_start_expired",
                format!("no episode could start within {timeout} s of the request"),
            );
        }
        let heartbeat = self.cfg.watchdog.estop_heartbeat_periods * self.cfg.period;
        if heartbeat > 0.0 {
            let silent = self
                .estop_heard
                .is_none_or(|at| now.saturating_duration_since(at).as_secs_f64() > heartbeat);
            if silent && !self.estop_silent {
                self.log(
                    "estop_heartbeat_missing",
                    format!("no e-stop message for {heartbeat} s"),
                );
                // A heartbeat that was there and stopped latches the stop: the publisher may
                // have died with the button pressed, so its return alone must not drive the
                // car again. Before the first message the car only waits.
                if self.estop_heard.is_some() {
                    self.latch_estop(format!(
                        "the e-stop heartbeat stopped for more than {heartbeat} s"
                    ));
                }
            }
            self.estop_silent = silent;
        }
        if self.estop_latched || self.estop_silent {
            return Command::Stop(StopReason::EStop);
        }
        let (ego, human) = (self.ego.health(now), self.human.health(now));
        let (Some(robot), Some(human_state)) = (ego.fresh(), human.fresh()) else {
            let missing = matches!(ego, Health::Missing) || matches!(human, Health::Missing);
            if missing && self.stopped != Some(StopReason::Watchdog) {
                return Command::Stop(StopReason::Startup);
            }
            return self.watchdog_stop(format!("ego {ego}; human {human}"));
        };
        let state = JointState {
            robot,
            human: human_state,
        };
        if let Some(detail) = self.outside_the_model(&state) {
            return self.watchdog_stop(detail);
        }
        if self.session.state().is_none() {
            if self.start_requested.take().is_none() {
                return Command::Stop(StopReason::Idle);
            }
            let t = Instant::now();
            return match self.session.begin_episode(state) {
                Ok(d) => {
                    let elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
                    self.log("episode_start", String::new());
                    self.ego.set_jump_check(true);
                    self.human.set_jump_check(true);
                    self.overrun_streak = 0;
                    self.drive_fresh_plan("the episode's first plan", d, elapsed_ms, &state, now)
                }
                Err(e) => {
                    self.log("session_error", e.to_string());
                    Command::Stop(StopReason::Idle)
                }
            };
        }
        // Each step needs a new message of each car: a state the session has already taken
        // would be heard as a car that did not move for a period.
        let stale = [
            ("ego", self.ego.accepted <= self.used[0]),
            ("human", self.human.accepted <= self.used[1]),
        ];
        if let Some((car, _)) = stale.iter().find(|(_, old)| *old) {
            return self.watchdog_stop(format!("{car}: no new odometry since the last step"));
        }
        // A tick long after the last one (a stall, skipped ticks) is not one Δt: re-anchor.
        let gap = self
            .used_at
            .map_or(0.0, |at| now.saturating_duration_since(at).as_secs_f64());
        if !self.paused && gap > self.cfg.watchdog.max_tick_gap * self.cfg.period {
            self.log(
                "tick_gap",
                format!(
                    "{gap:.3} s since the last step > {} periods: re-anchored",
                    self.cfg.watchdog.max_tick_gap
                ),
            );
            self.paused = true;
        }
        // Also while paused: the resync after a motion stop must not take the implausible
        // pose (a drift of a few metres per message would otherwise drive every other tick).
        // The allowance grows with the time between the stamps, so a car that really moved
        // during a stop is let through once its motion fits.
        if let Some(detail) = self.implausible_motion(&state) {
            return self.watchdog_stop(detail);
        }
        if self.paused {
            return self.resync(state, now);
        }
        self.step(state, now)
    }

    /// The session takes the current messages' state at the tick `now`.
    fn took_state(&mut self, now: Instant) {
        self.used = [self.ego.accepted, self.human.accepted];
        self.used_stamps = [
            self.ego.last_stamp().unwrap_or(f64::NAN),
            self.human.last_stamp().unwrap_or(f64::NAN),
        ];
        self.used_at = Some(now);
    }

    /// Why `state` is outside what the model can plan with: a car whose speed lies more than
    /// `watchdog.speed_margin` outside [min(0, v_min), v_max] of its model (the dynamics would
    /// clamp it at once, so the plan would be made for another car).
    fn outside_the_model(&self, state: &JointState) -> Option<String> {
        let margin = self.cfg.watchdog.speed_margin;
        let cars = [
            ("ego", state.robot.v, &self.world.robot, "world.robot"),
            ("human", state.human.v, &self.world.human, "world.human"),
        ];
        cars.into_iter().find_map(|(car, v, p, name)| {
            let (lo, hi) = (p.v_min.min(0.0), p.v_max);
            (v < lo - margin || v > hi + margin).then(|| {
                format!(
                    "{car}: speed {v:.2} m/s outside {name}'s [{lo:.2}, {hi:.2}] m/s by more than \
                     watchdog.speed_margin ({margin} m/s)"
                )
            })
        })
    }

    /// Whether a car moved farther since the session's state than `watchdog.max_speed`
    /// allows over the time between the stamps, in model time (× Δt / period), plus
    /// `watchdog.max_jump`: a jump that arrived as many small ones, each within `max_jump`.
    fn implausible_motion(&self, state: &JointState) -> Option<String> {
        let before = self.session.state()?;
        let w = &self.cfg.watchdog;
        let cars = [
            ("ego", state.robot, before.robot, self.ego.last_stamp()),
            ("human", state.human, before.human, self.human.last_stamp()),
        ];
        // The stamps' interval in the model's time: one control period is one decision step
        // Δt (a scene may run faster than real time, as the demo's and the tests' do).
        let model_seconds_per_second = self.world.dt / self.cfg.period;
        for (i, (car, now, then, stamp)) in cars.into_iter().enumerate() {
            let dt = (stamp.unwrap_or(f64::NAN) - self.used_stamps[i]) * model_seconds_per_second;
            let moved = (now.x - then.x).hypot(now.y - then.y);
            let limit = w.max_speed * dt.max(0.0) + w.max_jump;
            // NaN (no stamp) compares false: no verdict without both stamps.
            if moved > limit {
                return Some(format!(
                    "{car}: moved {moved:.2} m in {dt:.3} s of model time since the last step (at most {limit:.2} m \
                     at watchdog.max_speed)"
                ));
            }
        }
        None
    }

    /// The session took `state` at the tick `now` and made a plan with no earlier plan to
    /// fall back on (`what`: an episode's first, or a re-plan after a stop): drive it, unless
    /// it took longer than the budget, in which case the car stays stopped and the next tick
    /// re-plans (a resync).
    fn drive_fresh_plan(
        &mut self,
        what: &str,
        d: Decision,
        elapsed_ms: f64,
        state: &JointState,
        now: Instant,
    ) -> Command {
        self.paused = false;
        self.took_state(now);
        self.last_step_ms = elapsed_ms;
        // A re-plan skips the filter, so one within budget says nothing about the next step: after
        // a late tick it leaves a streak of overrunning steps as it is. After a stop the car
        // starts again from this plan, and a streak from it.
        let after_stop = self.stopped.is_some();
        if let Some(budget_ms) = self.overran(elapsed_ms, after_stop) {
            self.log(
                "overrun",
                format!("{what} took {elapsed_ms:.1} ms > {budget_ms:.1} ms; the car stays stopped"),
            );
            return Command::Stop(StopReason::Overrun);
        }
        if let Some(detail) = self.stale_by_now(now, elapsed_ms) {
            return self.watchdog_stop(format!("{what} took {elapsed_ms:.1} ms: {detail}"));
        }
        if let Some(stop) = self.invalid_control(what, &d) {
            return stop;
        }
        if let Some(stop) = self.no_safe_plan(what) {
            return stop;
        }
        self.remember_plan(d.control);
        self.drive(d.control, state)
    }

    /// Re-anchors the open episode at `state` after a stop or a gap; the re-plan is timed like
    /// a step, and one that overruns is answered with a stop (there is no plan for now).
    fn resync(&mut self, state: JointState, now: Instant) -> Command {
        // What the car did meanwhile: what it was last told, the stop after a stop, the last
        // drive command after a gap between ticks.
        let t = Instant::now();
        match self.session.resync(state, self.last_sent) {
            Ok(d) => {
                let elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
                self.drive_fresh_plan("the re-plan after a stop or a gap", d, elapsed_ms, &state, now)
            }
            Err(e) => {
                self.log("session_error", e.to_string());
                self.close_episode();
                Command::Stop(StopReason::Idle)
            }
        }
    }

    /// Counts a step or re-plan that took `elapsed_ms`: Some(the budget) when it overran
    /// `plan_budget · period` (the streak of overruns grows), None when it did not (the streak
    /// ends if `ends_streak`: a step, not a re-plan).
    fn overran(&mut self, elapsed_ms: f64, ends_streak: bool) -> Option<f64> {
        let budget_ms = self.cfg.watchdog.plan_budget * self.cfg.period * 1e3;
        self.last_overrun = elapsed_ms > budget_ms;
        if self.last_overrun {
            self.overrun_streak = self.overrun_streak.saturating_add(1);
            self.stats.overruns += 1;
            Some(budget_ms)
        } else {
            if ends_streak {
                self.overrun_streak = 0;
            }
            None
        }
    }

    /// Why the command of a plan that took `elapsed_ms` from the tick `now` must not drive:
    /// Some when either car's odometry is no longer fresh once the plan is done (a slow step
    /// planned from a state older than the watchdog allows by the time the command goes out).
    fn stale_by_now(&self, now: Instant, elapsed_ms: f64) -> Option<String> {
        let done = Duration::try_from_secs_f64(elapsed_ms.max(0.0) / 1e3)
            .ok()
            .and_then(|d| now.checked_add(d));
        let Some(done) = done else {
            return Some("the plan's duration is out of range".into());
        };
        let (ego, human) = (self.ego.health(done), self.human.health(done));
        if ego.fresh().is_some() && human.fresh().is_some() {
            return None;
        }
        Some(format!("by then ego {ego}; human {human}"))
    }

    /// Ends the step in flight at the observed `state` (the tick `now`).
    fn step(&mut self, state: JointState, now: Instant) -> Command {
        let t = Instant::now();
        let outcome = match self.session.step(state, HumanInput::Unknown) {
            Ok(report) => {
                let elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
                let row = StepRecord::from_report(&self.controller, self.cfg.trial, &report, None);
                // A killed node loses at most the step in flight.
                self.steps.push(row);
                let written = self.records.as_mut().map_or(Ok(()), |r| r.step(&self.steps));
                self.predictions.on_step(&StepContext {
                    controller: &self.controller,
                    trial: self.cfg.trial,
                    report: &report,
                    truth: None,
                });
                let merged = self.cfg.end_on_merge && !report.collision && self.world.merged(&report.to);
                Ok((report.next, merged, elapsed_ms, written))
            }
            Err(e) => Err(e),
        };
        let (next, merged, elapsed_ms) = match outcome {
            Ok((next, merged, elapsed_ms, written)) => {
                self.note_write_error(written);
                (next, merged, elapsed_ms)
            }
            Err(e) => {
                self.log("session_error", e.to_string());
                self.close_episode();
                return Command::Stop(StopReason::Idle);
            }
        };
        self.took_state(now);
        self.stats.steps += 1;
        self.stats.step_ms.record(elapsed_ms);
        self.last_step_ms = elapsed_ms;
        let next = match next {
            Some(d) if !merged => d,
            _ => {
                self.close_episode();
                return Command::Stop(StopReason::Idle);
            }
        };
        let overrun = self.overran(elapsed_ms, true);
        if let Some(detail) = self.stale_by_now(now, elapsed_ms) {
            return self.watchdog_stop(format!("the step took {elapsed_ms:.1} ms: {detail}"));
        }
        let control = if let Some(budget_ms) = overrun {
            // The last safe plan was made one step ago: its second action is the one it meant
            // for now. Once it is used up, or after `max_overruns` overruns in a row (the plan
            // grows older with each), the car is stopped; the session re-anchors after it.
            let fallback = self.last_plan.get(1).copied();
            let max = self.cfg.watchdog.max_overruns;
            let Some(fallback) = fallback.filter(|_| self.overrun_streak <= max) else {
                self.log(
                    "overrun_stop",
                    format!(
                        "step took {elapsed_ms:.1} ms > {budget_ms:.1} ms, {} overruns in a row (at most {max}), {} fallback actions left; stopped",
                        self.overrun_streak,
                        self.last_plan.len().saturating_sub(1)
                    ),
                );
                return Command::Stop(StopReason::Overrun);
            };
            self.log(
                "overrun",
                format!(
                    "step took {elapsed_ms:.1} ms > {budget_ms:.1} ms; sent the last safe plan's next action (steer {:.4}, accel {:.4})",
                    fallback.steer, fallback.accel
                ),
            );
            if self.session.override_control(fallback).is_err() {
                return Command::Stop(StopReason::Idle);
            }
            // The fallback plan moves on by one action.
            self.last_plan.remove(0);
            fallback
        } else {
            if let Some(stop) = self.invalid_control("the step's plan", &next) {
                return stop;
            }
            if let Some(stop) = self.no_safe_plan("the step's plan") {
                return stop;
            }
            self.remember_plan(next.control);
            next.control
        };
        self.drive(control, &state)
    }

    /// The stop for a decision (`what`) whose control was not finite: the session put the
    /// model's stop in its place, and the car is stopped instead of driven toward it. Counted
    /// and logged each time.
    fn invalid_control(&mut self, what: &str, d: &Decision) -> Option<Command> {
        if !d.not_finite {
            return None;
        }
        self.stats.invalid_controls += 1;
        self.log(
            "invalid_control",
            format!("{what}: the controller's control is not finite; stopped"),
        );
        Some(Command::Stop(StopReason::InvalidControl))
    }

    /// The stop for a fresh plan (`what`) that is the planner's fallback: no rollout within the
    /// hard task constraint, none with a finite cost, or no plan at all (a non-finite input),
    /// when `watchdog.stop_without_safe_plan` is on. None when the plan is safe, the controller
    /// has no planner, or the setting is off (the fallback is driven). Counted and logged when
    /// a run of such plans begins, either way.
    fn no_safe_plan(&mut self, what: &str) -> Option<Command> {
        let fallback = self
            .session
            .controller()
            .diagnostics()
            .is_some_and(|d| d.fallback);
        let stop = self.cfg.watchdog.stop_without_safe_plan;
        if fallback && !self.without_safe_plan {
            self.stats.no_safe_plans += 1;
            let done = if stop {
                "stopped"
            } else {
                "its least-violating rollout is driven (watchdog.stop_without_safe_plan = false)"
            };
            self.log(
                "no_safe_plan",
                format!(
                    "{what} has no rollout within the task constraint (or none with a finite cost); {done}"
                ),
            );
        }
        self.without_safe_plan = fallback;
        (fallback && stop).then_some(Command::Stop(StopReason::NoSafePlan))
    }

    fn remember_plan(&mut self, control: Control) {
        self.last_plan.clear();
        self.last_plan.extend_from_slice(self.session.controller().plan());
        if self.last_plan.is_empty() {
            self.last_plan.push(control);
        }
    }

    fn drive(&self, control: Control, state: &JointState) -> Command {
        let c = self.world.robot.clip(control);
        let p = &self.world.robot;
        let speed = (state.robot.v + (c.accel - p.friction) * self.world.dt).clamp(p.v_min, p.v_max);
        Command::Drive { control: c, speed }
    }

    /// Closes the open episode, appends its records and writes the files.
    fn close_episode(&mut self) {
        let Ok(summary) = self.session.end_episode() else {
            return;
        };
        self.predictions.on_episode(&EpisodeContext {
            controller: &self.controller,
            trial: self.cfg.trial,
            summary: &summary,
            truth: None,
        });
        // The episode's rows, all held while it was open (the run's rows from `first` on).
        let first = self.steps.total() - summary.outcome.steps.min(self.steps.len());
        for (row, e) in self
            .steps
            .since_mut(first)
            .iter_mut()
            .zip(&self.predictions.errors)
        {
            row.ade_1 = e.ade_1;
            row.ade_h = e.ade_h;
            row.fde_h = e.fde_h;
        }
        self.predictions.errors.clear();
        let row = EpisodeRecord::from_summary(&self.controller, self.cfg.trial, &summary, None);
        self.stats.episodes += 1;
        self.stats.merged += usize::from(summary.outcome.merged);
        self.stats.collisions += usize::from(summary.outcome.collision);
        self.ego.set_jump_check(false);
        self.human.set_jump_check(false);
        self.paused = false;
        self.episodes.push(row);
        let written = match &mut self.records {
            Some(r) => r.close_episode(&self.steps, &self.episodes),
            None => Ok(()),
        };
        self.note_write_error(written);
        self.forget_closed(first);
        self.record(SafetyEvent {
            t: self.started.elapsed().as_secs_f64(),
            episode: summary.episode,
            step: Some(summary.outcome.steps),
            event: "episode_end".into(),
            detail: format!(
                "steps {}, merged {}, collision {}",
                summary.outcome.steps, summary.outcome.merged, summary.outcome.collision
            ),
        });
        let written = self.write_summary();
        self.note_write_error(written);
    }

    /// Writes `ros_summary.json` (what [`Bridge::summary`] gives) into the output folder,
    /// atomically; nothing without a folder. The bridge writes it as it is made and at each
    /// episode's end; the node writes it again as it stops.
    pub fn write_summary(&self) -> Result<(), WriteError> {
        match &self.records {
            Some(r) => write_json(&r.dir.join("ros_summary.json"), &self.summary()),
            None => Ok(()),
        }
    }

    /// The run's summary (what `bait ros` prints).
    pub fn summary(&self) -> RunSummary {
        let rejected = |input: &OdomInput| {
            Rejection::ALL
                .iter()
                .zip(input.rejections)
                .map(|(r, n)| (r.name().to_string(), n))
                .collect()
        };
        RunSummary {
            steps: self.stats.steps,
            episodes: self.stats.episodes,
            commands_published: self.stats.commands,
            stop_commands: self.stats.stop_commands,
            merged: self.stats.merged,
            collisions: self.stats.collisions,
            watchdog_stops: self.stats.watchdog_stops,
            estops: self.stats.estops,
            overruns: self.stats.overruns,
            no_safe_plans: self.stats.no_safe_plans,
            invalid_controls: self.stats.invalid_controls,
            period_s: self.cfg.period,
            step_latency_ms: self.stats.step_ms.latency(),
            rejected_ego: rejected(&self.ego),
            rejected_human: rejected(&self.human),
        }
    }

    /// The diagnostics of the last tick: φ̂, ẑ, b_y, β, cost terms, gate, plan time, safety
    /// (the inputs' health as that tick judged it).
    pub fn diagnostics(&self, command: &Command) -> DiagnosticStatus {
        let p = self.session.posterior();
        let mut values = Vec::with_capacity(24);
        let mut kv = |k: &str, v: String| {
            values.push(KeyValue {
                key: k.into(),
                value: v,
            })
        };
        let phase = if self.session.state().is_some() {
            "episode"
        } else {
            "idle"
        };
        kv("phase", phase.into());
        kv("episode", self.session.episode().to_string());
        kv("episodes_done", self.stats.episodes.to_string());
        kv(
            "step",
            self.session.step_index().map_or(String::new(), |s| s.to_string()),
        );
        kv("phi_hat", format!("{:.6}", p.phi));
        kv(
            "z_hat",
            p.z.iter()
                .map(|z| format!("{z:.6}"))
                .collect::<Vec<_>>()
                .join(","),
        );
        kv("b_y", format!("{:.6}", p.b_y));
        kv(
            "beta",
            self.session
                .controller()
                .beta()
                .map_or(String::new(), |b| format!("{b:.6}")),
        );
        let (costs, gated, gated_fraction) = match self.session.controller().diagnostics() {
            Some(d) => {
                let terms: Vec<String> = d
                    .terms()
                    .map(|(name, v)| format!("{name}={:.6}", v.iter().sum::<f64>()))
                    .collect();
                (
                    terms.join(";"),
                    u8::from(d.risk().gated).to_string(),
                    format!("{:.4}", d.gated_fraction),
                )
            }
            None => (String::new(), String::new(), String::new()),
        };
        kv("costs", costs);
        kv("gated", gated);
        kv("gated_fraction", gated_fraction);
        kv("step_ms", format!("{:.3}", self.last_step_ms));
        kv("overrun", u8::from(self.last_overrun).to_string());
        kv("overruns", self.stats.overruns.to_string());
        kv("overrun_streak", self.overrun_streak.to_string());
        kv(
            "start_pending",
            u8::from(self.start_requested.is_some()).to_string(),
        );
        let stop = match command {
            Command::Stop(r) => r.name(),
            Command::Drive { .. } => "",
        };
        kv("stop", stop.into());
        kv("ego_odom", self.judged[0].to_string());
        kv("human_odom", self.judged[1].to_string());
        kv("estop_latched", u8::from(self.estop_latched).to_string());
        // 1 while a required e-stop heartbeat is missing (a reset is refused until it is back).
        kv("estop_heartbeat_missing", u8::from(self.estop_silent).to_string());
        kv("watchdog_stops", self.stats.watchdog_stops.to_string());
        kv("commands_published", self.stats.commands.to_string());
        let level = match command {
            Command::Drive { .. } => DiagnosticStatus::OK,
            Command::Stop(StopReason::Idle | StopReason::Startup | StopReason::Shutdown) => {
                DiagnosticStatus::WARN
            }
            Command::Stop(_) => DiagnosticStatus::ERROR,
        };
        DiagnosticStatus {
            level,
            name: format!("{}: bait", self.cfg.node_name),
            message: if stop.is_empty() {
                "driving".into()
            } else {
                format!("stop ({stop})")
            },
            hardware_id: self.controller.clone(),
            values,
        }
    }
}

/// Step latency statistics (ms) of a whole run, from a [`LatencyHistogram`]: the median and
/// the 99th percentile within ½ % of their exact values, the maximum exact.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Median (nearest rank, within ½ %).
    pub median: f64,
    /// 99th percentile (nearest rank, within ½ %).
    pub p99: f64,
    /// Maximum (exact).
    pub max: f64,
}

/// What a run of the node did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunSummary {
    /// Session steps.
    pub steps: usize,
    /// Episodes closed.
    pub episodes: usize,
    /// Commands published (stops included).
    pub commands_published: usize,
    /// Stop commands published.
    pub stop_commands: usize,
    /// Episodes ending merged.
    pub merged: usize,
    /// Episodes ending in a collision.
    pub collisions: usize,
    /// Watchdog stops begun.
    pub watchdog_stops: usize,
    /// Emergency stops latched.
    pub estops: usize,
    /// Planning overruns.
    pub overruns: usize,
    /// Stops begun for a plan without a safe rollout.
    pub no_safe_plans: usize,
    /// Stops for a controller's control that was not finite.
    pub invalid_controls: usize,
    /// Control period (s).
    pub period_s: f64,
    /// Wall time of a session step (filter + plan) over the whole run: median and p99 within
    /// ½ % of the exact nearest-rank values (a fixed histogram, [`LatencyHistogram`], keeps
    /// them in bounded memory), maximum exact.
    pub step_latency_ms: Latency,
    /// Rejected ego odometry messages per kind.
    pub rejected_ego: std::collections::BTreeMap<String, u64>,
    /// Rejected human-car odometry messages per kind.
    pub rejected_human: std::collections::BTreeMap<String, u64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::RoadFrame;
    use crate::msg::Time;
    use crate::sim::odometry;
    use std::time::Duration;

    /// Odometry of `s` stamped and arriving at `at` (a simulated time, maybe ahead of now).
    fn feed(b: &mut Bridge, cfg: &RosConfig, s: &JointState, at: Instant) {
        let frame = RoadFrame::new(cfg.road);
        let stamp = Time::from_secs_f64(
            Time::now().as_secs_f64() + at.saturating_duration_since(Instant::now()).as_secs_f64(),
        );
        let mut ego = odometry(&frame, cfg, &s.robot, "base_link");
        let mut human = odometry(&frame, cfg, &s.human, "h");
        ego.header.stamp = stamp;
        human.header.stamp = stamp;
        assert_eq!(b.ego_odom(&ego, at), None);
        assert_eq!(b.human_odom(&human, at), None);
    }

    fn bridge(budget: f64) -> (Bridge, RosConfig, Config) {
        bridge_into(budget, None)
    }

    /// [`bridge`] writing its records into `out`.
    fn bridge_into(budget: f64, out: Option<&Path>) -> (Bridge, RosConfig, Config) {
        let mut cfg = RosConfig::default();
        cfg.watchdog.plan_budget = budget;
        let mut model = Config::default();
        model.experiment.steps = 4;
        (Bridge::new(&cfg, &model, out).unwrap(), cfg, model)
    }

    #[test]
    fn a_drive_command_is_within_the_robots_bounds_whatever_it_is_given() {
        // The controllers never ask for more than the bounds, so the property test cannot
        // tell whether the bridge clips; this asks for far more, at a speed beyond the range.
        let (b, _, model) = bridge(1.0);
        let world = World::new(&model.world);
        let p = world.robot;
        let mut s = world.reset();
        for (ask, v, speed) in [
            (Control::new(10.0, 10.0), 8.0, p.v_max),
            (Control::new(-10.0, -10.0), -5.0, p.v_min),
        ] {
            s.robot.v = v;
            let Command::Drive { control, speed: got } = b.drive(ask, &s) else {
                panic!("a drive")
            };
            assert_eq!(control, p.clip(ask));
            assert_eq!(control.steer.abs(), p.steer_max);
            assert_eq!(got, speed);
        }
        // Within the range, the speed the model expects after Δt.
        s.robot.v = 1.0;
        let Command::Drive { speed, .. } = b.drive(Control::new(0.0, 0.25), &s) else {
            panic!("a drive")
        };
        assert_eq!(speed, 1.0 + (0.25 - p.friction) * world.dt);
    }

    #[test]
    fn startup_stops_until_both_odometries_and_a_start_request() {
        let (mut b, cfg, model) = bridge(1.0);
        let s = World::new(&model.world).reset();
        let t = Instant::now();
        b.request_start().unwrap();
        assert_eq!(b.tick(t), Command::Stop(StopReason::Startup));
        let frame = RoadFrame::new(cfg.road);
        b.ego_odom(&odometry(&frame, &cfg, &s.robot, "base_link"), t);
        assert_eq!(b.tick(t), Command::Stop(StopReason::Startup));
        b.human_odom(&odometry(&frame, &cfg, &s.human, "h"), t);
        assert!(!b.tick(t).is_stop());
        assert_eq!(b.stats.watchdog_stops, 0);
    }

    #[test]
    fn an_overrun_sends_the_last_safe_plans_next_action_and_is_recorded() {
        let (mut b, cfg, model) = bridge(1.0);
        let world = World::new(&model.world);
        let mut s = world.reset();
        let mut t = Instant::now();
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        let Command::Drive { control: first, .. } = b.tick(t) else {
            panic!("the episode should start")
        };
        // From now on the budget is a nanosecond of the period, so every step overruns.
        b.cfg.watchdog.plan_budget = 1e-9;
        let plan = b.session().controller().plan().to_vec();
        assert!(plan.len() >= 2);
        assert_eq!(first, plan[0]);
        s = world.propagate(&s, first, Control::default());
        t += Duration::from_secs(1);
        feed(&mut b, &cfg, &s, t);
        let Command::Drive { control, .. } = b.tick(t) else {
            panic!("still driving")
        };
        assert_eq!(control, world.robot.clip(plan[1]));
        assert_eq!(b.stats.overruns, 1);
        assert!(b.events().iter().any(|e| e.event == "overrun"));
        // The filter hears the action the car was sent: the next step's record carries it.
        s = world.propagate(&s, control, Control::default());
        t += Duration::from_secs(1);
        feed(&mut b, &cfg, &s, t);
        b.tick(t);
        assert_eq!(b.steps()[1].robot_steer, plan[1].steer);
        assert_eq!(b.steps()[1].robot_accel, plan[1].accel);
    }

    /// Plays one episode to its end with the robot's own commands and a still human car:
    /// (the command after it, ticks).
    fn play_episode(b: &mut Bridge, cfg: &RosConfig, model: &Config) -> (Command, usize) {
        let (command, ticks, _) = play_episode_at(b, cfg, model, Instant::now(), |_| {});
        (command, ticks)
    }

    /// [`play_episode`] from the time `t` on, calling `after` after each tick: (the command
    /// after it, ticks, the time of the last tick). The next episode may start a period
    /// after that time, its odometry stamped after the last one.
    fn play_episode_at(
        b: &mut Bridge,
        cfg: &RosConfig,
        model: &Config,
        mut t: Instant,
        mut after: impl FnMut(&Bridge),
    ) -> (Command, usize, Instant) {
        let world = World::new(&model.world);
        let mut s = world.reset();
        feed(b, cfg, &s, t);
        b.request_start().unwrap();
        let mut command = b.tick(t);
        after(b);
        let mut ticks = 1;
        while let Command::Drive { control, .. } = command {
            s = world.propagate(&s, control, Control::default());
            t += Duration::from_secs(1);
            feed(b, cfg, &s, t);
            command = b.tick(t);
            after(b);
            ticks += 1;
        }
        (command, ticks, t)
    }

    /// Plays `episodes` four-step episodes on a bridge writing into `out` (when given) and
    /// holding at most `events_kept` written safety events, checking after every tick that
    /// the bridge holds no more than the open and the last closed episode's step rows, the
    /// last closed episode's row and `events_kept` events.
    fn play_long_drive(episodes: usize, events_kept: usize, out: Option<&Path>) -> Bridge {
        let cfg = RosConfig {
            // The ticks run ahead of the wall clock, at which the start requests are made.
            start_timeout_periods: 3600.0,
            ..RosConfig::default()
        };
        let mut model = Config::default();
        model.experiment.steps = 4;
        let mut b = Bridge::new(&cfg, &model, out).unwrap();
        b.events_kept = events_kept;
        let mut t = Instant::now();
        let mut most = 0;
        for _ in 0..episodes {
            let before = b.stats.steps;
            let (command, _, last) = play_episode_at(&mut b, &cfg, &model, t, |b| {
                most = most.max(b.steps().len());
                assert!(
                    b.steps().len() <= 2 * model.experiment.steps,
                    "{}",
                    b.steps().len()
                );
                assert!(b.episodes().len() <= 1 && b.events().len() <= events_kept);
            });
            assert_eq!(command, Command::Stop(StopReason::Idle));
            assert_eq!(b.stats.steps - before, model.experiment.steps);
            // Between episodes: the last closed episode's rows, with their prediction errors.
            assert_eq!(b.steps().len(), model.experiment.steps);
            assert_eq!(b.steps().first() + b.steps().len(), b.stats.steps);
            assert!(b.steps().iter().all(|r| r.ade_1.is_some()));
            assert_eq!(b.episodes().first() + b.episodes().len(), b.stats.episodes);
            t = last + Duration::from_secs(1);
        }
        assert_eq!(b.stats.episodes, episodes);
        assert_eq!(
            most,
            2 * model.experiment.steps - 1,
            "the open episode and the last closed"
        );
        assert_eq!(b.stats.step_ms.count(), b.stats.steps as u64);
        b
    }

    #[test]
    fn a_long_drive_holds_a_bounded_view_and_its_files_hold_every_row() {
        // Hours at 10 Hz once kept every row, event and latency in memory: here 30 episodes
        // (120 steps) leave the bridge holding the last episode's rows and 8 events, and the
        // files every row, each once.
        let tmp = records_dir();
        let b = play_long_drive(30, 8, Some(tmp.path()));
        assert_eq!((b.stats.steps, b.stats.episodes), (120, 30));
        let steps: Vec<StepRecord> = bait_lab::records::read_csv(&tmp.path().join("steps.csv")).unwrap();
        assert_eq!(steps.len(), b.stats.steps);
        assert_eq!(steps[b.steps().first()..], b.steps()[..]);
        // Every episode's steps, in order.
        for (k, episode) in steps.chunks(4).enumerate() {
            let index: Vec<(usize, usize)> = episode.iter().map(|r| (r.episode, r.step)).collect();
            assert_eq!(index, (0..4).map(|i| (k, i)).collect::<Vec<_>>());
        }
        let episodes: Vec<EpisodeRecord> =
            bait_lab::records::read_csv(&tmp.path().join("episodes.csv")).unwrap();
        assert_eq!(episodes.len(), 30);
        assert_eq!(episodes[b.episodes().first()..], b.episodes()[..]);
        let events: Vec<SafetyEvent> = bait_lab::records::read_csv(&tmp.path().join("safety.csv")).unwrap();
        assert_eq!(events.len(), b.events().total());
        assert!(
            events.len() >= 60,
            "an episode_start and an episode_end per episode"
        );
        assert_eq!(b.events().len(), 8);
        assert_eq!(events[b.events().first()..], b.events()[..]);
        assert!(!tmp.path().join("steps_open.csv").exists());
    }

    #[test]
    fn a_long_drive_without_records_holds_the_same_bounded_view() {
        // Without a folder there is nowhere else to keep the rows, and the memory holds the
        // same bounded view of the run's end: the last closed episode, the last events.
        let b = play_long_drive(30, 8, None);
        assert_eq!((b.steps().first(), b.steps().len()), (116, 4));
        assert_eq!(b.steps()[0].episode, 29);
        assert_eq!((b.episodes().first(), b.episodes().len()), (29, 1));
        assert_eq!(b.events().len(), 8);
        assert_eq!(b.events().last().map(|e| e.event.as_str()), Some("episode_end"));
    }

    #[test]
    fn latency_quantiles_are_within_half_a_percent_in_bounded_memory() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.latency(), Latency::default());
        h.record(12.5);
        assert_eq!(
            h.latency(),
            Latency {
                median: 12.5,
                p99: 12.5,
                max: 12.5
            }
        );
        // Latencies spread over five decades (10 µs to 1 s), in a scrambled order.
        let mut h = LatencyHistogram::default();
        let mut exact = Vec::new();
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        for _ in 0..100_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let ms = 1e-2 * 10f64.powf(5.0 * (x >> 11) as f64 / (1u64 << 53) as f64);
            h.record(ms);
            exact.push(ms);
        }
        h.record(0.0);
        exact.push(0.0);
        exact.sort_by(f64::total_cmp);
        let rank = |p: f64| exact[((exact.len() - 1) as f64 * p).round() as usize];
        for p in [0.0, 0.01, 0.25, 0.5, 0.9, 0.99, 0.999, 1.0] {
            let (q, e) = (h.quantile(p), rank(p));
            assert!((q - e).abs() <= 0.005 * e, "p {p}: {q} vs exact {e}");
        }
        let l = h.latency();
        assert_eq!(l.max, *exact.last().unwrap());
        assert_eq!((l.median, l.p99), (h.quantile(0.5), h.quantile(0.99)));
        assert_eq!(h.count(), exact.len() as u64);
        assert!(h.counts.len() <= LatencyHistogram::BUCKETS);
        // A latency beyond the last bucket's bound is counted in it, the maximum exact.
        h.record(1e9);
        assert_eq!(h.counts.len(), LatencyHistogram::BUCKETS);
        assert_eq!(h.latency().max, 1e9);
        let json = serde_json::to_value(&h).unwrap();
        assert_eq!(json["count"], 100_002);
        assert_eq!(json["max"], 1e9);
    }

    fn records_dir() -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix("bait-ros-bridge-")
            .tempdir()
            .unwrap()
    }

    /// Starts an episode from the world's reset and drives `ticks` ticks of it (the start
    /// and `ticks − 1` steps), calling `after` with each tick's index once it has driven;
    /// returns the state and the time the last odometry was fed at.
    fn drive_ticks(
        b: &mut Bridge,
        cfg: &RosConfig,
        model: &Config,
        ticks: usize,
        mut after: impl FnMut(&Bridge, usize),
    ) -> (JointState, Instant) {
        let world = World::new(&model.world);
        let mut s = world.reset();
        let mut t = Instant::now();
        feed(b, cfg, &s, t);
        b.request_start().unwrap();
        for k in 0..ticks {
            let Command::Drive { control, .. } = b.tick(t) else {
                panic!("the episode drives");
            };
            after(b, k);
            s = world.propagate(&s, control, Control::default());
            t += Duration::from_secs(1);
            feed(b, cfg, &s, t);
        }
        (s, t)
    }

    #[test]
    fn a_shutdown_mid_episode_keeps_the_episode_and_stops_the_car_from_then_on() {
        let tmp = records_dir();
        let (mut b, cfg, model) = bridge_into(1.0, Some(tmp.path()));
        // The start and two steps of the four-step episode.
        let (s, t) = drive_ticks(&mut b, &cfg, &model, 3, |_, _| {});
        b.shut_down();
        // The open episode is closed with the steps it has, and written.
        assert_eq!((b.stats.episodes, b.episodes().len()), (1, 1));
        assert_eq!((b.episodes()[0].steps, b.stats.steps), (2, 2));
        assert!(std::fs::read_to_string(tmp.path().join("episodes.csv"))
            .unwrap()
            .lines()
            .nth(1)
            .is_some());
        let last: Vec<&str> = b
            .events()
            .iter()
            .rev()
            .take(2)
            .map(|e| e.event.as_str())
            .collect();
        assert_eq!(last, ["episode_end", "shutdown"]);
        // Fresh odometry, an e-stop reset, a start request: the car stays stopped.
        let t = t + Duration::from_millis(100);
        feed(&mut b, &cfg, &s, t);
        assert!(b.request_start().is_ok());
        for _ in 0..3 {
            assert_eq!(b.tick(t), Command::Stop(StopReason::Shutdown));
        }
        assert_eq!(b.stats.episodes, 1);
        // Shutting down twice logs it once.
        b.shut_down();
        assert_eq!(b.events().iter().filter(|e| e.event == "shutdown").count(), 1);
    }

    #[test]
    fn an_episode_ends_on_its_step_count_and_writes_the_records() {
        let tmp = records_dir();
        // A folder that does not exist yet: the bridge makes it.
        let dir = tmp.path().join("records");
        let (mut b, cfg, model) = bridge_into(1.0, Some(&dir));
        let (command, ticks) = play_episode(&mut b, &cfg, &model);
        assert_eq!(command, Command::Stop(StopReason::Idle));
        assert_eq!((ticks, b.stats.steps, b.stats.episodes), (5, 4, 1));
        let steps = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
        assert_eq!(steps.lines().count(), 5);
        assert!(steps.starts_with("controller,trial,episode,step,robot_x"));
        let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
        assert_eq!(episodes.lines().count(), 2);
        // The files hold what the bridge holds, each row once, prediction errors included.
        let read: Vec<StepRecord> = bait_lab::records::read_csv(&dir.join("steps.csv")).unwrap();
        assert_eq!(read, b.steps().as_slice());
        assert!(read[0].ade_1.is_some(), "{:?}", read[0]);
        let read: Vec<EpisodeRecord> = bait_lab::records::read_csv(&dir.join("episodes.csv")).unwrap();
        assert_eq!(read, b.episodes().as_slice());
        let read: Vec<SafetyEvent> = bait_lab::records::read_csv(&dir.join("safety.csv")).unwrap();
        assert_eq!(read, b.events().as_slice());
        assert!(
            !dir.join("steps_open.csv").exists(),
            "the closed episode's rows moved"
        );
    }

    /// A tmpfs of 1 MiB mounted at a folder of its own for a test, unmounted when dropped.
    struct SmallDisk {
        dir: PathBuf,
    }

    impl SmallDisk {
        /// None where this process may not mount (not root, or no mount capability).
        fn mount(at: &Path) -> Option<Self> {
            let dir = at.join("disk");
            std::fs::create_dir(&dir).unwrap();
            let mounted = std::process::Command::new("mount")
                .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
                .arg(&dir)
                .status()
                .is_ok_and(|s| s.success());
            mounted.then_some(Self { dir })
        }

        /// Fills the disk: a new page of any file fails with ENOSPC from now on.
        fn fill(&self) {
            use std::io::Write;
            let mut filler = std::fs::File::create(self.dir.join("filler")).unwrap();
            while filler.write_all(&[0; 4096]).is_ok() {}
        }

        fn free(&self) {
            std::fs::remove_file(self.dir.join("filler")).unwrap();
        }
    }

    impl Drop for SmallDisk {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount")
                .arg("-l")
                .arg(&self.dir)
                .status();
        }
    }

    /// A bridge writing into `out` whose episodes take `steps` steps, for a test that drives
    /// several ([`drive_episodes`]).
    fn bridge_for_episodes(steps: usize, out: &Path) -> (Bridge, RosConfig, Config) {
        // The later episodes' starts are requested at the wall-clock time and ticked at the
        // test's, which runs ahead by the earlier episodes' steps.
        let cfg = RosConfig {
            start_timeout_periods: 100.0,
            ..RosConfig::default()
        };
        let mut model = Config::default();
        model.experiment.steps = steps;
        (Bridge::new(&cfg, &model, Some(out)).unwrap(), cfg, model)
    }

    /// A moment of [`drive_episodes`]: a tick that drove (how many of the episode's have, its
    /// start the first), or the episode's close.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Moment {
        Drove(usize),
        Closed,
    }

    /// Drives `episodes` whole episodes one after another, each from the world's reset, the
    /// odometry fed a second apart, calling `at` with the episode's index at each [`Moment`].
    fn drive_episodes(
        b: &mut Bridge,
        cfg: &RosConfig,
        model: &Config,
        episodes: usize,
        mut at: impl FnMut(&Bridge, usize, Moment),
    ) {
        let world = World::new(&model.world);
        let mut t = Instant::now();
        for episode in 0..episodes {
            let mut s = world.reset();
            feed(b, cfg, &s, t);
            b.request_start().unwrap();
            let mut command = b.tick(t);
            let mut ticks = 0;
            while let Command::Drive { control, .. } = command {
                ticks += 1;
                at(b, episode, Moment::Drove(ticks));
                s = world.propagate(&s, control, Control::default());
                t += Duration::from_secs(1);
                feed(b, cfg, &s, t);
                command = b.tick(t);
            }
            assert_eq!(b.stats.episodes, episode + 1);
            at(b, episode, Moment::Closed);
            t += Duration::from_secs(1);
        }
    }

    #[test]
    fn rows_a_full_disk_refused_are_written_once_it_has_room_again() {
        let tmp = records_dir();
        let Some(disk) = SmallDisk::mount(tmp.path()) else {
            crate::netns::cannot_run_here(
                "rows_a_full_disk_refused_are_written_once_it_has_room_again",
                "cannot mount a tmpfs here (needs root)",
            );
            return;
        };
        let dir = disk.dir.join("records");
        // Enough rows that closing an episode needs new pages of `steps.csv`.
        let (mut b, cfg, model) = bridge_for_episodes(20, &dir);
        // Few events held, so that the written ones are dropped while the disk is full.
        b.events_kept = 4;
        let mut refused = (Vec::new(), Vec::new());
        // The disk is full from the first episode's last step to the second's close: both
        // closes fail, the third writes all three episodes.
        drive_episodes(&mut b, &cfg, &model, 3, |b, episode, moment| match moment {
            Moment::Drove(ticks) => {
                // The rows the failed closes left out are held until a write takes them.
                assert_eq!(b.steps().first(), 0);
                assert_eq!(b.steps().len(), episode * model.experiment.steps + ticks - 1);
                if episode == 0 && ticks == model.experiment.steps {
                    // The disk fills before the episode's last step, so its close fails.
                    disk.fill();
                }
            }
            Moment::Closed => {
                if episode < 2 {
                    assert!(
                        b.events().iter().any(|e| e.event == "write_error"),
                        "{:?}",
                        b.events()
                    );
                    let closed: Vec<StepRecord> =
                        bait_lab::records::read_csv(&dir.join("steps.csv")).unwrap();
                    assert!(closed.is_empty(), "the close could not append");
                    assert!(dir.join("steps_open.csv").exists(), "the rows stay on disk");
                    // And in memory, prediction errors included: not the last closed
                    // episode's alone, but every row not written.
                    assert_eq!((b.steps().first(), b.steps().len()), (0, 20 * (episode + 1)));
                    assert_eq!((b.episodes().first(), b.episodes().len()), (0, episode + 1));
                    assert!(b.steps().iter().all(|r| r.ade_1.is_some()));
                }
                if episode == 1 {
                    refused = (b.steps().to_vec(), b.episodes().to_vec());
                    disk.free();
                }
            }
        });
        // All three episodes' rows, each once and whole, prediction errors included; the
        // events, the failed writes' among them. The bridge holds the last episode's rows
        // only, now that the files hold the first two's.
        let read: Vec<StepRecord> = bait_lab::records::read_csv(&dir.join("steps.csv")).unwrap();
        assert_eq!(read.len(), 60);
        assert_eq!((b.steps().first(), b.steps().len()), (40, 20));
        assert_eq!(read, [refused.0.as_slice(), b.steps()].concat());
        let read: Vec<EpisodeRecord> = bait_lab::records::read_csv(&dir.join("episodes.csv")).unwrap();
        assert_eq!(b.episodes().first(), 2);
        assert_eq!(read, [refused.1.as_slice(), b.episodes()].concat());
        let read: Vec<SafetyEvent> = bait_lab::records::read_csv(&dir.join("safety.csv")).unwrap();
        assert_eq!(read.len(), b.events().total());
        assert!(read.iter().filter(|e| e.event == "write_error").count() >= 2);
        assert_eq!(
            (b.events().len(), &read[b.events().first()..]),
            (4, b.events().as_slice())
        );
        assert!(!dir.join("steps_open.csv").exists());
    }

    /// A file bind-mounted on itself for a test, so that it cannot be removed (EBUSY) while it
    /// can still be written; unmounted when dropped.
    struct PinnedFile {
        path: PathBuf,
    }

    impl PinnedFile {
        /// None where this process may not mount (not root, or no mount capability).
        fn pin(path: &Path) -> Option<Self> {
            let mounted = std::process::Command::new("mount")
                .arg("--bind")
                .args([path, path])
                .status()
                .is_ok_and(|s| s.success());
            mounted.then(|| Self {
                path: path.to_path_buf(),
            })
        }
    }

    impl Drop for PinnedFile {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(&self.path).status();
        }
    }

    #[test]
    fn a_steps_open_file_that_cannot_be_removed_takes_the_next_episodes_rows() {
        let tmp = records_dir();
        let probe = tmp.path().join("probe");
        std::fs::write(&probe, "").unwrap();
        if PinnedFile::pin(&probe).is_none() {
            crate::netns::cannot_run_here(
                "a_steps_open_file_that_cannot_be_removed_takes_the_next_episodes_rows",
                "cannot bind-mount a file here (needs root)",
            );
            return;
        }
        let dir = tmp.path().join("records");
        let (mut b, cfg, model) = bridge_for_episodes(4, &dir);
        let open_file = dir.join("steps_open.csv");
        let mut pinned = None;
        // The file cannot be removed from the first episode's second step to the second
        // episode's close: both closes fail to remove it, the third's removes it.
        drive_episodes(&mut b, &cfg, &model, 3, |b, episode, moment| {
            match (episode, moment) {
                (0, Moment::Drove(2)) => pinned = Some(PinnedFile::pin(&open_file).expect("pinned")),
                (1, Moment::Drove(ticks)) => {
                    // The step rows still reach the disk one by one, this episode's alone.
                    let open: Vec<StepRecord> = bait_lab::records::read_csv(&open_file).unwrap();
                    assert_eq!(open.len(), ticks - 1);
                    assert_eq!(open, b.steps().as_slice()[b.steps().len() - (ticks - 1)..]);
                }
                (0 | 1, Moment::Closed) => {
                    // One failed removal per close so far.
                    let failed = b
                        .events()
                        .iter()
                        .filter(|e| e.event == "write_error" && e.detail.contains("steps_open.csv"))
                        .count();
                    assert_eq!(failed, episode + 1, "{:?}", b.events());
                    let open: Vec<StepRecord> = bait_lab::records::read_csv(&open_file).unwrap();
                    assert!(open.is_empty(), "emptied: its rows are in steps.csv");
                    if episode == 1 {
                        pinned = None;
                    }
                }
                _ => {}
            }
        });
        assert!(!open_file.exists());
        let read: Vec<StepRecord> = bait_lab::records::read_csv(&dir.join("steps.csv")).unwrap();
        assert_eq!(read.len(), 3 * model.experiment.steps, "each row once");
        let read: Vec<EpisodeRecord> = bait_lab::records::read_csv(&dir.join("episodes.csv")).unwrap();
        assert_eq!(read.len(), 3);
    }

    #[test]
    fn a_steps_open_file_removed_by_someone_else_is_made_again_at_the_next_step() {
        let tmp = records_dir();
        let dir = tmp.path().join("records");
        let (mut b, cfg, model) = bridge_for_episodes(4, &dir);
        let open_file = dir.join("steps_open.csv");
        drive_episodes(&mut b, &cfg, &model, 2, |b, episode, moment| {
            match (episode, moment) {
                (0, Moment::Drove(2)) => std::fs::remove_file(&open_file).unwrap(),
                (0, Moment::Closed) => {
                    assert!(
                        !b.events().iter().any(|e| e.event == "write_error"),
                        "{:?}",
                        b.events()
                    );
                }
                (1, Moment::Drove(ticks)) if ticks > 1 => {
                    let open: Vec<StepRecord> = bait_lab::records::read_csv(&open_file).unwrap();
                    assert_eq!(open.len(), ticks - 1, "the episode in flight is on disk again");
                }
                _ => {}
            }
        });
        let read: Vec<StepRecord> = bait_lab::records::read_csv(&dir.join("steps.csv")).unwrap();
        assert_eq!(read.len(), 2 * model.experiment.steps);
    }

    #[test]
    fn the_episode_in_flight_is_on_disk_step_by_step() {
        let tmp = records_dir();
        let (mut b, cfg, model) = bridge_into(1.0, Some(tmp.path()));
        drive_ticks(&mut b, &cfg, &model, 3, |b, steps| {
            // A node killed now has every step so far on disk: the episode's in
            // `steps_open.csv` (made at its first step), none yet in `steps.csv`.
            let open_file = tmp.path().join("steps_open.csv");
            assert_eq!(open_file.exists(), steps > 0);
            if steps > 0 {
                let open: Vec<StepRecord> = bait_lab::records::read_csv(&open_file).unwrap();
                assert_eq!(open.len(), steps);
                assert_eq!(open, b.steps().as_slice());
            }
            let closed: Vec<StepRecord> = bait_lab::records::read_csv(&tmp.path().join("steps.csv")).unwrap();
            assert!(closed.is_empty());
        });
    }

    #[test]
    fn a_folder_holding_records_is_refused_and_left_as_it_was() {
        let tmp = records_dir();
        let (mut b, cfg, model) = bridge_into(1.0, Some(tmp.path()));
        play_episode(&mut b, &cfg, &model);
        let before: Vec<(String, Vec<u8>)> = Records::FILES
            .iter()
            .filter_map(|f| std::fs::read(tmp.path().join(f)).ok().map(|b| (f.to_string(), b)))
            .collect();
        assert_eq!(
            before.len(),
            Records::FILES.len() - 1,
            "every file but steps_open.csv"
        );
        let Err(e) = Bridge::new(&cfg, &model, Some(tmp.path())) else {
            panic!("a second run into the same folder is refused");
        };
        assert!(
            matches!(
                e,
                BridgeError::RecordsExist {
                    file: "config.toml",
                    ..
                }
            ),
            "{e}"
        );
        for (f, bytes) in &before {
            assert_eq!(
                &std::fs::read(tmp.path().join(f)).unwrap(),
                bytes,
                "{f} untouched"
            );
        }
        // Any one of the files is enough: a folder left by a killed node holds
        // `steps_open.csv`, perhaps alone.
        let other = records_dir();
        std::fs::write(other.path().join("steps_open.csv"), "").unwrap();
        let Err(e) = Bridge::new(&cfg, &model, Some(other.path())) else {
            panic!("refused");
        };
        assert!(e.to_string().contains("steps_open.csv"), "{e}");
    }

    #[test]
    fn records_without_rows_are_their_header_lines() {
        // Written as `bait ros run` starts: no odometry yet, so no step, episode or event.
        let tmp = records_dir();
        let empty = tmp.path().join("empty");
        let (_b, cfg, model) = bridge_into(1.0, Some(&empty));
        assert!(empty.join("ros_summary.json").exists());
        // The header lines are those written with rows.
        let full = tmp.path().join("played");
        let (mut played, _, _) = bridge_into(1.0, Some(&full));
        play_episode(&mut played, &cfg, &model);
        assert!(!played.events().is_empty());
        for file in ["steps.csv", "episodes.csv", "safety.csv"] {
            let header = std::fs::read_to_string(empty.join(file)).unwrap();
            let rows = std::fs::read_to_string(full.join(file)).unwrap();
            assert!(rows.lines().count() > 1, "{file}: {rows}");
            assert_eq!(header, format!("{}\n", rows.lines().next().unwrap()), "{file}");
        }
        assert_eq!(
            std::fs::read_to_string(empty.join("safety.csv")).unwrap(),
            "t,episode,step,event,detail\n"
        );
        let events: Vec<SafetyEvent> = bait_lab::records::read_csv(&full.join("safety.csv")).unwrap();
        assert_eq!(events, played.events().as_slice(), "the safety log reads back");
    }

    /// Starts a 40-step episode at `t` and returns the bridge, the world state and the time.
    /// A bridge whose episode has started (within the whole period) and whose steps from
    /// now on have `budget` of the period.
    fn started(budget: f64) -> (Bridge, RosConfig, Config, JointState, Instant) {
        started_with(RosConfig::default(), budget)
    }

    /// [`started`] with the node's configuration `cfg`.
    fn started_with(mut cfg: RosConfig, budget: f64) -> (Bridge, RosConfig, Config, JointState, Instant) {
        let mut model = Config::default();
        model.experiment.steps = 40;
        let mut b = Bridge::new(&cfg, &model, None).unwrap();
        let s = World::new(&model.world).reset();
        let t = Instant::now();
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        assert!(!b.tick(t).is_stop(), "the episode starts");
        cfg.watchdog.plan_budget = budget;
        b.cfg.watchdog.plan_budget = budget;
        (b, cfg, model, s, t)
    }

    #[test]
    fn an_episode_whose_first_plan_overruns_starts_stopped_and_re_plans() {
        // The first plan has no earlier one to fall back on: a late one is not sent.
        let (mut b, cfg, model) = bridge(1e-9);
        let world = World::new(&model.world);
        let s = world.reset();
        let t = Instant::now();
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        assert_eq!(b.tick(t), Command::Stop(StopReason::Overrun));
        assert_eq!((b.stats.overruns, b.stats.steps), (1, 0));
        let event = b.events().last().unwrap();
        assert_eq!(event.event, "overrun");
        assert!(event.detail.contains("first plan"), "{}", event.detail);
        assert!(b.session().state().is_some(), "the episode is open");
        // In budget again, the next tick re-plans from the observed state and drives.
        b.cfg.watchdog.plan_budget = 1.0;
        let t = t + Duration::from_millis(100);
        feed(&mut b, &cfg, &s, t);
        assert!(!b.tick(t).is_stop());
        assert_eq!(b.stats.overruns, 1);
    }

    #[test]
    fn a_sender_that_repeats_one_message_forever_does_not_keep_the_car_driving() {
        // A frozen localisation (or a bag looping one sample) republishes the same message:
        // same stamp, same pose. A repeated stamp is dropped (freshness was by arrival time and
        // an equal stamp was "in order"), and a step needs a new message, so the session does
        // not keep stepping on a car that "never moves".
        let (mut b, cfg, _model, s, mut t) = started(1.0);
        let frame = RoadFrame::new(cfg.road);
        let ego = odometry(&frame, &cfg, &s.robot, "base_link");
        let human = odometry(&frame, &cfg, &s.human, "h");
        let mut drives = 0;
        for _ in 0..20 {
            t += Duration::from_millis(500);
            b.ego_odom(&ego, t);
            b.human_odom(&human, t);
            t += Duration::from_millis(500);
            b.ego_odom(&ego, t);
            b.human_odom(&human, t);
            drives += usize::from(!b.tick(t).is_stop());
        }
        // The first copy steps the session once; every later one is refused, as a repeat
        // (or, once its stamp is far behind the clock, as late).
        assert!(
            drives <= 1,
            "{drives} of 20 ticks drove on one message repeated for 20 s"
        );
        let count = |r: Rejection| b.ego.rejections[Rejection::ALL.iter().position(|&k| k == r).unwrap()];
        assert!(count(Rejection::OutOfOrder) >= 1, "{:?}", b.ego.rejections);
        assert_eq!(b.ego.rejections.iter().sum::<u64>(), 39, "{:?}", b.ego.rejections);
    }

    #[test]
    fn a_tick_with_no_new_odometry_since_the_last_step_does_not_step_the_session() {
        // The odometry stops right after the episode starts. The data is not stale yet (the
        // default stale_periods is 2), but the next two ticks must not step the session on the
        // state it began with: the filter would hear "nobody moved for 2 s" and the planner
        // plan from a 2 s old pose.
        let (mut b, _cfg, _model, _s, t) = started(1.0);
        let c1 = b.tick(t + Duration::from_secs(1));
        let c2 = b.tick(t + Duration::from_secs(2));
        assert!(
            c1.is_stop() && c2.is_stop(),
            "ticks without a new message drove: {c1:?} / {c2:?}; session steps {}",
            b.stats.steps
        );
    }

    #[test]
    fn a_jump_followed_by_one_consistent_message_stops_the_car() {
        // Localisation jumps 50 m (e.g. an RTK fix lost, a relocalisation): the jumped message
        // is rejected, the next one (consistent with the jump) is accepted, both between two
        // ticks. The rejection is held until a tick has seen it: a stop, then a resync, rather
        // than a 50 m step heard as one period of motion.
        let (mut b, cfg, model, s, t) = started(1.0);
        let frame = RoadFrame::new(cfg.road);
        let t1 = t + Duration::from_millis(900);
        let mut jumped = s.robot;
        jumped.x += 50.0;
        assert_eq!(
            b.ego_odom(&odometry(&frame, &cfg, &jumped, "base_link"), t1),
            Some(Rejection::Jump)
        );
        jumped.x += 0.1;
        let t2 = t + Duration::from_millis(950);
        assert_eq!(
            b.ego_odom(&odometry(&frame, &cfg, &jumped, "base_link"), t2),
            None
        );
        b.human_odom(&odometry(&frame, &cfg, &s.human, "h"), t2);
        let steps = b.stats.steps;
        let c = b.tick(t + Duration::from_secs(1));
        let _ = model;
        assert!(
            c.is_stop(),
            "drove after a 50 m jump ({c:?}); the session stepped {} -> {} and now has robot x {:?}",
            steps,
            b.stats.steps,
            b.session().state().map(|s| s.robot.x)
        );
        // The held rejection stopped it (not the motion check between steps, which would
        // catch a 50 m jump within 1 s too).
        let stop = b
            .events
            .iter()
            .rev()
            .find(|e| e.event == "watchdog_stop")
            .unwrap();
        assert!(stop.detail.contains("jump"), "{}", stop.detail);
        // The tick's diagnostics say why: the input was invalid at that tick, although its
        // latest message is valid and the tick has marked the rejection seen.
        let diagnostics = b.diagnostics(&c);
        assert_eq!(diagnostics.value("ego_odom"), Some("invalid (jump)"));
        assert_eq!(diagnostics.value("human_odom"), Some("fresh"));
    }

    #[test]
    fn a_localisation_that_drifts_in_small_jumps_keeps_the_car_stopped() {
        // 4 m per message at 10 Hz: each message within max_jump (5 m), the car's pose 40 m
        // further every period. The motion check between steps stopped it, and the resync of
        // the next tick took the drifted pose and drove: every other tick drove.
        let (mut b, cfg, _model, mut s, t) = started(1.0);
        let mut drives = 0;
        for tick in 1..=6u64 {
            for j in 1..=10u64 {
                s.robot.x += 4.0;
                let at = t + Duration::from_millis(1000 * (tick - 1) + 100 * j);
                feed(&mut b, &cfg, &s, at);
            }
            drives += usize::from(!b.tick(t + Duration::from_secs(tick)).is_stop());
        }
        assert_eq!(drives, 0, "drove on a pose drifting 40 m per period");
    }

    #[test]
    fn a_scene_faster_than_real_time_resumes_after_a_stop() {
        // A 0.1 s period for the model's 1 s step: the cars cover 10x their model speed per
        // wall-clock second. After a 2 s stop (stale data) the motion since the last step was
        // measured in wall seconds against watchdog.max_speed, and read as a jump for ever.
        let mut cfg = RosConfig {
            period: 0.1,
            ..RosConfig::default()
        };
        cfg.watchdog.plan_budget = 1.0;
        let mut model = Config::default();
        model.experiment.steps = 100;
        let mut b = Bridge::new(&cfg, &model, None).unwrap();
        let world = World::new(&model.world);
        let mut s = world.reset();
        let t = Instant::now();
        let at = |ticks: u64| t + Duration::from_millis(100 * ticks);
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        assert!(!b.tick(t).is_stop());
        // The cars drive on at their model speed, one model step per period; the odometry
        // stops arriving for 2 s (20 periods) in the middle.
        let mut last = None;
        for k in 1..=40u64 {
            s.robot.x += s.robot.v;
            s.human.x += s.human.v;
            if !(10..30).contains(&k) {
                feed(&mut b, &cfg, &s, at(k));
            }
            last = Some(b.tick(at(k)));
        }
        assert!(!last.unwrap().is_stop(), "{:?}", b.events());
        assert!(
            b.events().iter().all(|e| !e.detail.contains("moved")),
            "{:?}",
            b.events()
        );
    }

    #[test]
    fn a_request_repeated_at_a_rate_is_logged_once_while_refused() {
        let (mut b, _cfg, _model) = bridge(1.0);
        b.estop(true, Instant::now());
        for _ in 0..100 {
            assert_eq!(b.request_start(), Err("the e-stop is latched"));
            assert!(b.estop_reset().is_err());
        }
        let count = |event: &str| b.events().iter().filter(|e| e.event == event).count();
        assert_eq!(
            (count("episode_start_refused"), count("estop_reset_refused")),
            (1, 1)
        );
    }

    #[test]
    fn a_gap_between_ticks_re_anchors_the_loop_instead_of_stepping_across_it() {
        // `BaitNode::run` skips ticks after an overrun ("keep the phase"): the next tick comes
        // 2+ periods after the last step, which must not be stepped as one Δt (the filter
        // would hear a multi-second gap as one step). Here: ticks at t, t+1 s, then t+4 s
        // (fresh data each time); the last one re-anchors the session.
        let (mut b, cfg, model, mut s, t) = started(1.0);
        let world = World::new(&model.world);
        s = world.propagate(&s, world.robot.stop(), Control::default());
        feed(&mut b, &cfg, &s, t + Duration::from_secs(1));
        let driven = match b.tick(t + Duration::from_secs(1)) {
            Command::Drive { control, .. } => control,
            c => panic!("the step drives: {c:?}"),
        };
        let before = b.stats.steps;
        for _ in 0..3 {
            s = world.propagate(&s, world.robot.stop(), Control::default());
        }
        feed(&mut b, &cfg, &s, t + Duration::from_secs(4));
        let c = b.tick(t + Duration::from_secs(4));
        assert_eq!(
            b.stats.steps, before,
            "a 3 s gap between ticks was stepped as one Δt (no resync)"
        );
        // No stop was sent: the car held the last command through the gap, and the session
        // is told so.
        assert_eq!(b.session.robot_held(), driven);
        // Re-anchored and driving on (the data is fresh), not merely stopped.
        assert!(!c.is_stop(), "{c:?}");
        assert_eq!(b.events().last().map(|e| e.event.as_str()), Some("tick_gap"));
    }

    #[test]
    fn planning_that_always_overruns_ends_in_a_stop() {
        // Every step overruns (a slow or starved CPU): the fallback walks the last good plan for
        // at most `max_overruns` steps, then the car is stopped, and it stays stopped while the
        // re-plans overrun too. (It once sent the model's "stop" control as a *Drive* command
        // whose target speed was clamped to robot.v_min > 0, for ever.)
        let (mut b, cfg, model, mut s, mut t) = started(1e-12);
        let world = World::new(&model.world);
        let mut last = None;
        for _ in 0..20 {
            let control = match last {
                Some(Command::Drive { control, .. }) => control,
                _ => world.robot.stop(),
            };
            s = world.propagate(&s, control, Control::default());
            t += Duration::from_secs(1);
            feed(&mut b, &cfg, &s, t);
            last = Some(b.tick(t));
        }
        assert!(b.stats.overruns >= 15);
        assert!(
            last.is_some_and(|c| c.is_stop()),
            "after {} overruns in a row the command is still {last:?}",
            b.stats.overruns
        );
    }

    #[test]
    fn overrunning_steps_between_fast_re_plans_still_end_in_a_stop() {
        // A slow step (the filter and the plan) makes the next tick late: it re-plans from a
        // re-anchor, without the filter, within budget. That re-plan once ended the streak of
        // overruns, so a car whose every step overran drove on the fallback for ever.
        let (mut b, cfg, model, mut s, mut t) = started(1.0);
        let world = World::new(&model.world);
        let mut last = Command::Stop(StopReason::Idle);
        let mut stopped_at = None;
        for round in 0..10 {
            for (budget, wait) in [(1e-12, 1.0), (1.0, 2.0)] {
                let control = match last {
                    Command::Drive { control, .. } => control,
                    Command::Stop(_) => world.robot.stop(),
                };
                s = world.propagate(&s, control, Control::default());
                t += Duration::from_secs_f64(wait);
                b.cfg.watchdog.plan_budget = budget;
                feed(&mut b, &cfg, &s, t);
                last = b.tick(t);
            }
            if b.events().iter().any(|e| e.event == "overrun_stop") {
                stopped_at = Some(round);
                break;
            }
        }
        let max = cfg.watchdog.max_overruns as usize;
        assert_eq!(
            stopped_at,
            Some(max),
            "the step of round {max} is overrun {} in a row: {:?}",
            max + 1,
            b.events().iter().map(|e| &e.event).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_re_plan_after_an_overrun_stop_starts_a_new_streak() {
        // The car stopped after max_overruns overruns; the re-plan after the stop is the plan
        // it drives again from, so the next overrunning step falls back on that plan instead
        // of stopping at once.
        let (mut b, cfg, model, mut s, mut t) = started(1.0);
        let world = World::new(&model.world);
        let mut tick = |b: &mut Bridge, budget: f64, last: &Command| {
            let control = match last {
                Command::Drive { control, .. } => *control,
                Command::Stop(_) => world.robot.stop(),
            };
            s = world.propagate(&s, control, Control::default());
            t += Duration::from_secs(1);
            b.cfg.watchdog.plan_budget = budget;
            feed(b, &cfg, &s, t);
            b.tick(t)
        };
        let mut last = Command::Stop(StopReason::Idle);
        for _ in 0..=cfg.watchdog.max_overruns {
            last = tick(&mut b, 1e-12, &last);
        }
        assert_eq!(last, Command::Stop(StopReason::Overrun));
        last = tick(&mut b, 1.0, &last);
        assert!(!last.is_stop(), "the re-plan after the stop drives: {last:?}");
        last = tick(&mut b, 1e-12, &last);
        assert!(!last.is_stop(), "an overrun falls back on the re-plan: {last:?}");
        assert_eq!(b.events().last().unwrap().event, "overrun");
    }

    #[test]
    fn a_step_that_outlasts_its_inputs_freshness_stops_the_car() {
        // The odometry is almost stale when the tick begins; the step takes longer than what
        // is left, so the command would drive on a state older than the watchdog allows.
        let mut cfg = RosConfig::default();
        cfg.watchdog.stale_periods = 1.0;
        let (mut b, cfg, _model, s, t) = started_with(cfg, 1.0);
        let heard = t + Duration::from_millis(1);
        feed(&mut b, &cfg, &s, heard);
        // 1 µs of freshness left, within max_tick_gap of the last tick: a step, not a re-anchor.
        let tick = heard + Duration::from_secs_f64(cfg.period * cfg.watchdog.stale_periods)
            - Duration::from_micros(1);
        let steps = b.stats.steps;
        assert_eq!(b.tick(tick), Command::Stop(StopReason::Watchdog));
        assert_eq!(b.stats.steps, steps + 1, "the step was taken");
        let why = &b.events().last().unwrap().detail;
        assert!(why.contains("the step took") && why.contains("stale"), "{why}");
    }

    #[test]
    fn a_car_faster_than_its_model_allows_stops_the_car() {
        // 9 m/s is plausible odometry (watchdog.max_speed 10), but the human model's v_max is
        // 1.75: the planner would predict a car its dynamics clamp to 1.75 at once.
        let (mut b, cfg, model, s, mut t) = started(1.0);
        let world = World::new(&model.world);
        let margin = cfg.watchdog.speed_margin;
        for (car, v, fine) in [
            ("human", world.human.v_max + 0.9 * margin, true),
            ("human", 9.0, false),
            ("ego", 0.0, true),
            ("ego", -9.0, false),
            ("human", -0.9 * margin, true),
            ("ego", world.robot.v_max + 2.0 * margin, false),
        ] {
            let mut at = s;
            match car {
                "human" => at.human.v = v,
                _ => at.robot.v = v,
            }
            t += Duration::from_secs(1);
            feed(&mut b, &cfg, &at, t);
            let c = b.tick(t);
            assert_eq!(!c.is_stop(), fine, "{car} at {v} m/s: {c:?}");
            if !fine {
                let why = &b.events().last().unwrap().detail;
                assert!(
                    why.starts_with(&format!("{car}: speed {v:.2} m/s outside")),
                    "{why}"
                );
            }
        }
    }

    #[test]
    fn a_plan_without_a_safe_rollout_is_logged_and_stops_the_car_only_when_told() {
        // The human car on top of the robot: every rollout breaks the task constraint. By
        // default the least-violating rollout is driven, as in simulation (braking with a human
        // close behind is the hazard the worst-case pursuer guards against), and the run of
        // such plans is counted and logged; with `stop_without_safe_plan` the car stops.
        assert!(!RosConfig::default().watchdog.stop_without_safe_plan);
        for stop in [false, true] {
            let (mut b, mut cfg, model) = bridge(1.0);
            cfg.watchdog.stop_without_safe_plan = stop;
            b.cfg.watchdog.stop_without_safe_plan = stop;
            let mut s = World::new(&model.world).reset();
            s.human.x = s.robot.x;
            s.human.y = s.robot.y - 1.0;
            let t = Instant::now();
            feed(&mut b, &cfg, &s, t);
            b.request_start().unwrap();
            let c = b.tick(t);
            let fallback = b.session.controller().diagnostics().map(|d| d.fallback);
            assert_eq!(fallback, Some(true), "every rollout breaks the constraint");
            assert_eq!(c.is_stop(), stop, "{c:?}");
            if stop {
                assert_eq!(c, Command::Stop(StopReason::NoSafePlan));
            }
            assert_eq!(b.stats.no_safe_plans, 1);
            let e = b.events().last().unwrap();
            assert_eq!(e.event, "no_safe_plan", "{e:?}");
            if stop {
                // Still none at the re-plan of the next tick: the same run, logged once. (A
                // car that drove on would step into the collision and end the episode.)
                let t = t + Duration::from_secs(1);
                feed(&mut b, &cfg, &s, t);
                assert_eq!(b.tick(t), Command::Stop(StopReason::NoSafePlan));
                assert_eq!(b.stats.no_safe_plans, 1);
            }
        }
    }

    /// A controller of a user's own that keeps lane for its first `finite` decisions, then
    /// answers NaN.
    struct FailsAfter {
        finite: usize,
    }

    impl bait::control::Controller for FailsAfter {
        fn act(&mut self, _: &bait::control::Observation<'_>) -> Control {
            match self.finite.checked_sub(1) {
                Some(left) => {
                    self.finite = left;
                    Control::default()
                }
                None => Control::new(0.0, f64::NAN),
            }
        }
    }

    #[test]
    fn a_control_that_is_not_finite_stops_the_car_and_says_why() {
        // The session puts the model's stop in place of a NaN control (what a simulation
        // applies); on a car that would be a drive command toward it, unexplained. The bridge
        // stops instead, logs it, and keeps stopping at each re-plan while the controller fails.
        for (finite, first_drives) in [(0, false), (1, true)] {
            let cfg = RosConfig::default();
            let mut model = Config::default();
            model.experiment.steps = 40;
            let own = Box::new(FailsAfter { finite });
            let mut b = Bridge::with_controller(&cfg, &model, None, own, "fails-after", 99).unwrap();
            assert_eq!(b.controller, "fails-after");
            let world = World::new(&model.world);
            let mut s = world.reset();
            let mut t = Instant::now();
            feed(&mut b, &cfg, &s, t);
            b.request_start().unwrap();
            let c = b.tick(t);
            if first_drives {
                assert!(!c.is_stop(), "{c:?}");
            } else {
                assert_eq!(c, Command::Stop(StopReason::InvalidControl));
            }
            for n in 1..=2 {
                s = world.propagate(&s, Control::default(), Control::default());
                t += Duration::from_secs_f64(cfg.period);
                feed(&mut b, &cfg, &s, t);
                assert_eq!(b.tick(t), Command::Stop(StopReason::InvalidControl), "tick {n}");
                let e = b.events().last().unwrap();
                assert_eq!(e.event, "invalid_control", "{e:?}");
            }
            assert_eq!(b.stats.invalid_controls, if first_drives { 2 } else { 3 });
            assert_eq!(b.summary().invalid_controls, b.stats.invalid_controls);
        }
    }

    #[test]
    fn a_start_request_does_not_wait_an_hour_for_odometry() {
        // The operator asks for an episode while the odometry is down (the Trigger service
        // answers success: "the episode starts at the next tick with fresh odometry"). The
        // request expires after `start_timeout_periods`: an hour later, when the localisation
        // comes back, the car does not drive off without anyone asking again.
        let (mut b, cfg, model) = bridge(1.0);
        let t = Instant::now();
        b.request_start().unwrap();
        assert_eq!(b.tick(t), Command::Stop(StopReason::Startup));
        let later = t + Duration::from_secs(3600);
        feed(&mut b, &cfg, &World::new(&model.world).reset(), later);
        let c = b.tick(later);
        assert!(c.is_stop(), "an hour-old start request started the car: {c:?}");
        assert!(b.events().iter().any(|e| e.event == "episode_start_expired"));
    }

    #[test]
    fn a_car_that_moves_away_in_small_jumps_stops_the_car() {
        // Each message moves 4 m (within max_jump = 5 m), ten of them within one period: 40 m
        // in a second, more than max_speed (10 m/s) allows between two steps.
        let (mut b, cfg, _model, s, t) = started(1.0);
        let frame = RoadFrame::new(cfg.road);
        let mut robot = s.robot;
        let wall = Time::now().as_secs_f64();
        for i in 1..=10 {
            robot.x += 4.0;
            let at = t + Duration::from_millis(90 * i);
            let mut m = odometry(&frame, &cfg, &robot, "base_link");
            m.header.stamp = Time::from_secs_f64(wall + 0.09 * i as f64);
            assert_eq!(b.ego_odom(&m, at), None);
        }
        let mut h = odometry(&frame, &cfg, &s.human, "h");
        h.header.stamp = Time::from_secs_f64(wall + 0.95);
        b.human_odom(&h, t + Duration::from_millis(950));
        let steps = b.stats.steps;
        assert_eq!(
            b.tick(t + Duration::from_secs(1)),
            Command::Stop(StopReason::Watchdog)
        );
        assert_eq!(b.stats.steps, steps);
        let why = &b.events().last().unwrap().detail;
        assert!(why.contains("ego: moved 40.00 m"), "{why}");
    }

    #[test]
    fn an_estop_clears_a_pending_start_and_an_unreadable_one_latches() {
        let (mut b, cfg, model) = bridge(1.0);
        let t = Instant::now();
        b.request_start().unwrap();
        b.estop(true, t);
        b.estop(false, t);
        assert!(b.estop_reset().is_ok());
        feed(&mut b, &cfg, &World::new(&model.world).reset(), t);
        assert_eq!(
            b.tick(t),
            Command::Stop(StopReason::Idle),
            "the request was cleared"
        );
        b.estop_unreadable();
        assert!(b.estop_latched());
        assert_eq!(b.request_start(), Err("the e-stop is latched"));
    }

    #[test]
    fn a_silent_estop_heartbeat_latches_the_stop_until_it_returns_and_a_reset() {
        let mut cfg = RosConfig::default();
        cfg.watchdog.estop_heartbeat_periods = 2.0;
        let mut model = Config::default();
        model.experiment.steps = 40;
        let mut b = Bridge::new(&cfg, &model, None).unwrap();
        let world = World::new(&model.world);
        let s = world.reset();
        let t = Instant::now();
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        // No e-stop message yet: no episode starts.
        assert_eq!(b.tick(t), Command::Stop(StopReason::EStop));
        assert!(!b.estop_latched(), "before the first message the car only waits");
        b.estop(false, t);
        assert!(!b.tick(t).is_stop());
        // 3 s of silence (2 allowed): a stop.
        let later = t + Duration::from_secs(3);
        feed(&mut b, &cfg, &s, later);
        assert_eq!(b.tick(later), Command::Stop(StopReason::EStop));
        assert!(b.events().iter().any(|e| e.event == "estop_heartbeat_missing"));
        assert!(b.estop_latched());
        assert_eq!(b.stats.estops, 1);
        let stopped = Command::Stop(StopReason::EStop);
        assert_eq!(
            b.diagnostics(&stopped).value("estop_heartbeat_missing"),
            Some("1")
        );
        // A reset while the heartbeat is still missing is refused, saying so.
        assert_eq!(b.estop_reset(), Err("the e-stop heartbeat is missing"));
        assert_eq!(
            b.events().last().map(|e| e.detail.as_str()),
            Some("the e-stop heartbeat is missing")
        );
        // The heartbeat returns: the car stays stopped until a reset.
        b.estop(false, later);
        let next = later + Duration::from_secs(1);
        feed(&mut b, &cfg, &s, next);
        assert_eq!(b.tick(next), Command::Stop(StopReason::EStop));
        assert_eq!(
            b.diagnostics(&stopped).value("estop_heartbeat_missing"),
            Some("0")
        );
        assert!(b.estop_reset().is_ok());
        b.estop(false, next);
        let next = next + Duration::from_secs(1);
        feed(&mut b, &cfg, &s, next);
        assert!(!b.tick(next).is_stop(), "driving resumes after the reset");
    }

    #[test]
    fn a_reset_topic_that_keeps_reading_true_releases_no_latch() {
        let (mut b, _cfg, _model) = bridge_into(1.0, None);
        let t = Instant::now();
        b.estop(true, t);
        assert!(b.estop_latched());
        // A timer that publishes true (joining before or after the press): while the e-stop
        // is held nothing of the stream counts, and after its release the stream still resets
        // nothing, saying why once: the latch waits for a press.
        assert_eq!(b.estop_reset_input(true), None);
        b.estop(false, t);
        for _ in 0..5 {
            assert_eq!(b.estop_reset_input(true), None);
        }
        assert!(b.estop_latched(), "a held reset released the latch");
        let held = b
            .events()
            .iter()
            .filter(|e| e.event == "estop_reset_refused" && e.detail.contains("already true"))
            .count();
        assert_eq!(held, 1, "{:?}", b.events());
        // The topic reads false, then true: a press.
        assert_eq!(b.estop_reset_input(false), None);
        assert_eq!(b.estop_reset_input(true), Some(Ok(())));
        assert!(!b.estop_latched());
        // A press while the e-stop is still asserted is refused and spent.
        b.estop(true, t);
        assert_eq!(b.estop_reset_input(false), None);
        assert_eq!(
            b.estop_reset_input(true),
            Some(Err("the e-stop input is still asserted"))
        );
        b.estop(false, t);
        assert_eq!(b.estop_reset_input(true), None);
        assert!(b.estop_latched());
        // The service-style reset (a deliberate call) still works at any time.
        assert_eq!(b.estop_reset(), Ok(()));
    }

    #[test]
    fn safety_events_reach_the_disk_when_they_happen() {
        let tmp = records_dir();
        let (mut b, _cfg, _model) = bridge_into(1.0, Some(tmp.path()));
        b.estop(true, Instant::now());
        let safety = std::fs::read_to_string(tmp.path().join("safety.csv")).unwrap();
        assert!(safety.contains(",estop_latched,"), "{safety}");
    }

    /// What is wrong with a fuzzed odometry message, if anything.
    #[derive(Debug, Clone)]
    enum Defect {
        None,
        NonFinite(usize),
        Quaternion(f64),
        Frame,
        Child,
        Jump(f64),
        Speed(f64),
        /// Stamped this many seconds off its arrival (either way).
        Stamp(f64),
        /// The message before again (a frozen publisher).
        Repeat,
    }

    /// One input or tick of a fuzzed drive.
    #[derive(Debug, Clone)]
    enum Event {
        Odom {
            human: bool,
            defect: Defect,
        },
        /// A message of each car, the ego's first.
        Odoms {
            ego: Defect,
            human: Defect,
        },
        /// A tick this many periods after the last event.
        Tick(f64),
        EStop(bool),
        Reset,
        Start,
    }

    /// A message's defect: none, or (with probability `rate`) one of every kind.
    fn defect(rate: f64) -> impl proptest::strategy::Strategy<Value = Defect> {
        use proptest::prelude::*;
        proptest::bool::weighted(rate).prop_flat_map(|faulty| {
            if faulty {
                faulty_defect().boxed()
            } else {
                Just(Defect::None).boxed()
            }
        })
    }

    fn faulty_defect() -> impl proptest::strategy::Strategy<Value = Defect> {
        use proptest::prelude::*;
        prop_oneof![
            (0usize..5).prop_map(Defect::NonFinite),
            prop_oneof![Just(0.0), Just(0.5), Just(2.0), Just(1e300)].prop_map(Defect::Quaternion),
            Just(Defect::Frame),
            Just(Defect::Child),
            prop_oneof![0.0..20.0, Just(1e12)].prop_map(Defect::Jump),
            prop_oneof![-200.0..200.0, Just(f64::MAX)].prop_map(Defect::Speed),
            prop_oneof![-10.0..10.0, Just(-1e9), Just(1e9)].prop_map(Defect::Stamp),
            Just(Defect::Repeat),
        ]
    }

    /// An input or a tick; a message is faulty with probability `rate`.
    fn event(rate: f64) -> impl proptest::strategy::Strategy<Value = Event> {
        use proptest::prelude::*;
        prop_oneof![
            10 => (defect(rate), defect(rate)).prop_map(|(ego, human)| Event::Odoms { ego, human }),
            3 => (any::<bool>(), defect(rate)).prop_map(|(human, defect)| Event::Odom { human, defect }),
            8 => prop_oneof![4 => 0.8..1.2, 1 => 0.0..0.8, 1 => 1.2..4.0].prop_map(Event::Tick),
            1 => proptest::bool::weighted(0.2).prop_map(Event::EStop),
            1 => Just(Event::Reset),
            2 => Just(Event::Start),
        ]
    }

    /// An odometry message of `s` stamped `stamp` (s since the epoch), with `defect`.
    fn fuzzed_odometry(
        cfg: &RosConfig,
        s: &bait::sim::VehicleState,
        child: &str,
        stamp: f64,
        defect: &Defect,
    ) -> Odometry {
        let frame = RoadFrame::new(cfg.road);
        let mut moved = *s;
        match defect {
            Defect::Jump(d) => moved.x += d,
            Defect::Speed(v) => moved.v = *v,
            _ => {}
        }
        let mut m = odometry(&frame, cfg, &moved, child);
        m.header.stamp = Time::from_secs_f64(match defect {
            Defect::Stamp(off) => stamp + off,
            _ => stamp,
        });
        match defect {
            Defect::NonFinite(i) => {
                let v = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][i % 3];
                match i {
                    0 => m.pose.pose.position.x = v,
                    1 => m.pose.pose.position.y = v,
                    2 => m.pose.pose.orientation.w = v,
                    3 => m.twist.twist.linear.x = v,
                    _ => m.pose.pose.position.z = v,
                }
            }
            Defect::Quaternion(scale) => {
                let q = &mut m.pose.pose.orientation;
                (q.x, q.y, q.z, q.w) = (q.x * scale, q.y * scale, q.z * scale, q.w * scale);
            }
            Defect::Frame => m.header.frame_id = "odom_elsewhere".into(),
            Defect::Child => m.child_frame_id.clear(),
            _ => {}
        }
        m
    }

    /// What the watchdog must make of a message with a defect, by the test's reading of the
    /// defect and the configuration alone.
    enum Expect {
        Rejected,
        /// Accepted, or dropped as not newer than the last (two messages of a car between
        /// ticks carry one stamp).
        Accepted,
        /// Depends on what came before (a jump needs a reference) or on a bound's edge.
        Either,
    }

    fn expected_verdict(cfg: &RosConfig, defect: &Defect) -> Expect {
        let w = &cfg.watchdog;
        let rejected = match defect {
            Defect::None => return Expect::Accepted,
            // x, y, the orientation, the speed; z (index 4) is not read.
            Defect::NonFinite(i) => *i < 4,
            Defect::Frame | Defect::Child => true,
            // The norm is the scale (the message's quaternion is a unit one); 0.1 off the edge.
            Defect::Quaternion(scale) => (scale - 1.0).abs() > w.quaternion_tolerance + 0.1,
            // Beyond the largest position; smaller jumps need a reference.
            Defect::Jump(d) => *d > JointState::MAX_POSITION,
            // A road-frame speed, which the input compares with max_speed as it is.
            Defect::Speed(v) => v.abs() > w.max_speed,
            Defect::Stamp(off) => *off > w.max_clock_skew || *off < -(cfg.stale_after() + w.max_clock_skew),
            Defect::Repeat => false,
        };
        if rejected {
            Expect::Rejected
        } else {
            Expect::Either
        }
    }

    /// What the test saw of one input: when it last accepted a message, and whether a
    /// rejection (other than a repeat) holds it invalid (until a valid message) or was not yet
    /// seen by a tick.
    #[derive(Default)]
    struct Heard {
        accepted_at: Option<Instant>,
        invalid: bool,
        unseen: bool,
    }

    impl Heard {
        fn verdict(&mut self, r: Option<Rejection>, at: Instant) {
            match r {
                None => (self.accepted_at, self.invalid) = (Some(at), false),
                Some(Rejection::OutOfOrder) => {}
                Some(_) => (self.invalid, self.unseen) = (true, true),
            }
        }

        fn fresh(&self, now: Instant, stale_after: f64) -> bool {
            !self.invalid
                && !self.unseen
                && self
                    .accepted_at
                    .is_some_and(|a| now.saturating_duration_since(a).as_secs_f64() <= stale_after)
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]

        /// Any sequence of odometry (valid, non-finite, badly framed, jumping, too fast,
        /// mis-stamped, repeated), e-stop, reset and start inputs, ticked at any pace: the
        /// bridge never panics; it drives only while both inputs are fresh and valid and the
        /// e-stop is released; every drive command is finite and within the robot's bounds;
        /// every recorded step is finite.
        #[test]
        fn the_bridge_drives_only_on_fresh_valid_inputs_whatever_arrives(
            // A drive whose streams are clean, mostly clean, or often broken: the drive path
            // and the watchdog's each get exercised.
            events in proptest::strategy::Strategy::prop_flat_map(
                proptest::sample::select(vec![0.0, 0.03, 0.3]),
                |rate| proptest::collection::vec(event(rate), 1..80),
            )
        ) {
            let cfg = RosConfig {
                controller: "scripted-merge".into(),
                ..RosConfig::default()
            };
            let mut model = Config::default();
            model.experiment.steps = 6;
            let mut b = Bridge::new(&cfg, &model, None).unwrap();
            let world = World::new(&model.world);
            let mut s = world.reset();
            let t0 = Instant::now();
            let wall0 = 1.7e9;
            b.set_clock(t0, wall0);
            let mut now = t0;
            let (mut ego, mut human) = (Heard::default(), Heard::default());
            let mut last: [Option<Odometry>; 2] = [None, None];
            let mut latched = false;
            let mut estop_reads = false;
            let mut last_clean = [true; 2];
            let expanded = events.iter().flat_map(|e| match e {
                Event::Odoms { ego, human } => vec![
                    Event::Odom { human: false, defect: ego.clone() },
                    Event::Odom { human: true, defect: human.clone() },
                ],
                other => vec![other.clone()],
            });
            for e in expanded {
                match &e {
                    Event::Odoms { .. } => unreachable!("expanded above"),
                    Event::Odom { human: is_human, defect } => {
                        let car = usize::from(*is_human);
                        let stamp = wall0 + now.saturating_duration_since(t0).as_secs_f64();
                        let state = if *is_human { &s.human } else { &s.robot };
                        let msg = match (defect, &last[car]) {
                            (Defect::Repeat, Some(before)) => before.clone(),
                            _ => fuzzed_odometry(&cfg, state, ["base_link", "h"][car], stamp, defect),
                        };
                        let verdict = if *is_human {
                            b.human_odom(&msg, now)
                        } else {
                            b.ego_odom(&msg, now)
                        };
                        // The test's own reading of the defect, not the bridge's. A clean message
                        // right after a faulty one (that was not dropped as a repeat) may be a
                        // jump back from it.
                        let expected = match expected_verdict(&cfg, defect) {
                            Expect::Accepted if !last_clean[car] => Expect::Either,
                            e => e,
                        };
                        // A message dropped as not newer leaves the watchdog's reference as it
                        // was.
                        if verdict != Some(Rejection::OutOfOrder) {
                            last_clean[car] = matches!(defect, Defect::None);
                        }
                        match expected {
                            Expect::Rejected => proptest::prop_assert!(
                                verdict.is_some(),
                                "accepted an odometry with {defect:?}: {events:?}"
                            ),
                            Expect::Accepted => proptest::prop_assert!(
                                matches!(verdict, None | Some(Rejection::OutOfOrder)),
                                "refused a clean odometry ({verdict:?}): {events:?}"
                            ),
                            Expect::Either => {}
                        }
                        if *is_human {
                            human.verdict(verdict, now);
                        } else {
                            ego.verdict(verdict, now);
                        }
                        last[car] = Some(msg);
                    }
                    Event::Tick(periods) => {
                        now += Duration::from_secs_f64(periods * cfg.period);
                        let command = b.tick(now);
                        if let Command::Drive { control, speed } = command {
                            let stale = cfg.stale_after();
                            proptest::prop_assert!(ego.fresh(now, stale), "drove on a stale or invalid ego odometry: {events:?}");
                            proptest::prop_assert!(human.fresh(now, stale), "drove on a stale or invalid human odometry: {events:?}");
                            proptest::prop_assert!(!latched, "drove with the e-stop latched: {events:?}");
                            let p = &world.robot;
                            proptest::prop_assert!(speed >= p.v_min && speed <= p.v_max, "{speed}");
                            proptest::prop_assert_eq!(control, world.robot.clip(control));
                            proptest::prop_assert!(control.steer.is_finite() && control.accel.is_finite());
                            s = world.propagate(&s, control, Control::default());
                        }
                        ego.unseen = false;
                        human.unseen = false;
                    }
                    Event::EStop(asserted) => {
                        b.estop(*asserted, now);
                        latched |= asserted;
                        estop_reads = *asserted;
                    }
                    Event::Reset => {
                        // A reset releases the latch only while the e-stop reads false.
                        let released = b.estop_reset().is_ok();
                        proptest::prop_assert_eq!(released, !(latched && estop_reads), "{:?}", events);
                        if released {
                            latched = false;
                        }
                    }
                    Event::Start => {
                        let _ = b.request_start();
                    }
                }
            }
            for r in b.steps().iter() {
                proptest::prop_assert!(r.numbers().all(f64::is_finite), "{r:?}");
            }
        }
    }
}
