//! The vehicle bridge's logic, free of DDS: it drives one [`bait::session::Session`] at the
//! control period from the latest odometry and decides, every tick, the command to send.
//!
//! Each tick ([`Bridge::tick`]):
//!
//! 1. both inputs are judged by their watchdogs ([`OdomInput`]); a latched emergency stop,
//!    a missing, stale or invalid input means a **stop** (full brake, zero steering). A stop
//!    for stale or invalid data is a *watchdog stop*: counted and logged when it begins, and
//!    logged again when fresh data resumes driving;
//! 2. otherwise, between episodes, a pending start request opens the next episode at the
//!    observed state ([`Session::begin_episode`]); in an episode, the observed state ends the
//!    step in flight ([`Session::step`] with [`HumanInput::Unknown`]: the human's grid action
//!    is inferred from its motion) and the report's next control is sent. After a stop inside
//!    an episode the loop is re-anchored at the observed state ([`Session::resync`]) instead;
//! 3. the episode ends on its step count (or a collision) inside the session, or when the
//!    robot has merged (`end_on_merge`); its records go to `steps.csv`/`episodes.csv`, the
//!    same rows as `bait run` writes, without ground truth;
//! 4. if the step (filter + plan) overran `plan_budget · period`, the last safe plan's next
//!    action is sent instead ([`Session::override_control`], so the filter hears what the car
//!    did) and the overrun is logged.
//!
//! Every safety event goes to `safety.csv` (time, episode, step, event, detail). With an output
//! folder the files are rewritten (atomically) after every step, so a killed node loses at
//! most the step in flight; each CSV file has its header line from the start, also while it
//! has no rows (a node that has seen no traffic yet).

use crate::config::RosConfig;
use crate::input::{Health, OdomInput, Rejection};
use crate::msg::{DiagnosticStatus, KeyValue, Odometry};
use bait::control::ControllerKind;
use bait::rng::{stream, Purpose};
use bait::session::{HumanInput, Session};
use bait::sim::{Control, JointState, World};
use bait::Config;
use bait_lab::records::{write_atomic, write_csv, EpisodeRecord, StepRecord, WriteError};
use bait_lab::runner::{build_controller, EpisodeContext, PredictionObserver, StepContext, TrialObserver};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why the node sends a stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    /// No episode is open.
    Idle,
    /// An input has not delivered its first valid message (startup).
    Startup,
    /// An input is stale or invalid.
    Watchdog,
    /// The emergency stop is latched.
    EStop,
    /// The node is shutting down (Ctrl-C or SIGTERM): it holds the car at a stop until it
    /// exits.
    Shutdown,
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
    /// `watchdog_stop`, `resume`, `estop_latched`, `estop_reset`, `overrun`, `session_error`,
    /// `episode_start`, `episode_end`.
    pub event: String,
    /// Details (which input and why, the plan time, …).
    pub detail: String,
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
    /// Episodes that ended merged.
    pub merged: usize,
    /// Episodes that ended in a collision.
    pub collisions: usize,
    /// Wall time of each session step (filter + plan, ms).
    pub step_ms: Vec<f64>,
}

/// The bridge: session, watchdogs, e-stop latch, records.
pub struct Bridge {
    cfg: RosConfig,
    controller: String,
    world: World,
    session: Session,
    ego: OdomInput,
    human: OdomInput,
    estop_input: bool,
    estop_latched: bool,
    /// [`Bridge::shut_down`] was called: every tick is a stop.
    shutting_down: bool,
    start_requested: bool,
    /// An episode is open and the last tick did not step it (a stop): re-anchor first.
    paused: bool,
    /// The stop in force at the last tick (None while driving).
    stopped: Option<StopReason>,
    /// The plan behind the last command sent: the fallback when planning overruns.
    last_plan: Vec<Control>,
    last_step_ms: f64,
    last_overrun: bool,
    max_episodes: Option<usize>,
    out: Option<PathBuf>,
    /// The resolved model and node configurations, written next to the records.
    configs: [String; 2],
    predictions: PredictionObserver,
    /// Step rows (with prediction errors once their episode closed).
    pub steps: Vec<StepRecord>,
    /// Episode rows.
    pub episodes: Vec<EpisodeRecord>,
    /// Safety log.
    pub events: Vec<SafetyEvent>,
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
    /// A bridge for the node configuration `cfg` (validated) and the model `model`
    /// (validated), writing its records into `out` when given. The controller and the filter
    /// use the random streams of `bait run`'s trial `cfg.trial`.
    pub fn new(cfg: &RosConfig, model: &Config, out: Option<&Path>) -> Self {
        let kind = ControllerKind::from_name(&cfg.controller).unwrap_or(ControllerKind::BaitAdapt);
        let controller = build_controller(model, kind, cfg.trial);
        let filter_rng = stream(
            model.experiment.seed,
            cfg.trial as u64,
            kind.stream_id(),
            Purpose::Filter,
        );
        let session = Session::new(model, controller, filter_rng);
        let mut ego = OdomInput::new(cfg);
        let mut human = OdomInput::new(cfg);
        ego.set_jump_check(false);
        human.set_jump_check(false);
        Self {
            cfg: cfg.clone(),
            controller: kind.name().to_string(),
            world: World::new(&model.world),
            session,
            ego,
            human,
            estop_input: false,
            estop_latched: false,
            shutting_down: false,
            start_requested: false,
            paused: false,
            stopped: None,
            last_plan: Vec::new(),
            last_step_ms: 0.0,
            last_overrun: false,
            max_episodes: None,
            out: out.map(Path::to_path_buf),
            configs: [model.to_toml_string(), cfg.to_toml_string()],
            predictions: PredictionObserver::new(model.planner.horizon),
            steps: Vec::new(),
            episodes: Vec::new(),
            events: Vec::new(),
            stats: BridgeStats::default(),
            started: Instant::now(),
        }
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

    /// An ego odometry arrived at `now`.
    pub fn ego_odom(&mut self, msg: &Odometry, now: Instant) -> Option<Rejection> {
        self.ego.receive(msg, now)
    }

    /// A human-car odometry arrived at `now`.
    pub fn human_odom(&mut self, msg: &Odometry, now: Instant) -> Option<Rejection> {
        self.human.receive(msg, now)
    }

    /// The emergency-stop input: true latches the stop.
    pub fn estop(&mut self, asserted: bool) {
        self.estop_input = asserted;
        if asserted && !self.estop_latched {
            self.estop_latched = true;
            self.stats.estops += 1;
            self.log("estop_latched", String::new());
        }
    }

    /// An explicit reset of the emergency stop; refused (and logged) while the e-stop input
    /// still reads true. Returns whether the latch is released.
    pub fn estop_reset(&mut self) -> bool {
        if !self.estop_latched {
            return true;
        }
        if self.estop_input {
            self.log("estop_reset_refused", "the e-stop input is still asserted".into());
            return false;
        }
        self.estop_latched = false;
        self.log("estop_reset", String::new());
        true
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
    /// the reason) while an episode is open or when all are done.
    pub fn request_start(&mut self) -> Result<(), &'static str> {
        if self.max_episodes.is_some_and(|n| self.stats.episodes >= n) {
            self.log("episode_start_refused", "all episodes are done".into());
            return Err("all episodes are done");
        }
        if self.session.state().is_some() {
            return Err("an episode is open");
        }
        self.start_requested = true;
        Ok(())
    }

    fn log(&mut self, event: &str, detail: String) {
        self.events.push(SafetyEvent {
            t: self.started.elapsed().as_secs_f64(),
            episode: self.session.episode(),
            step: self.session.step_index(),
            event: event.to_string(),
            detail,
        });
    }

    /// The control period's work at `now`: the command to send.
    pub fn tick(&mut self, now: Instant) -> Command {
        let command = self.decide(now);
        self.stats.commands += 1;
        if let Command::Stop(reason) = command {
            self.stats.stop_commands += 1;
            if self.session.state().is_some() {
                self.paused = true;
            }
            self.stopped = Some(reason);
        } else {
            self.stopped = None;
        }
        command
    }

    fn decide(&mut self, now: Instant) -> Command {
        if self.shutting_down {
            return Command::Stop(StopReason::Shutdown);
        }
        if self.estop_latched {
            return Command::Stop(StopReason::EStop);
        }
        let (ego, human) = (self.ego.health(now), self.human.health(now));
        let (Some(robot), Some(human_state)) = (ego.fresh(), human.fresh()) else {
            let missing = matches!(ego, Health::Missing) || matches!(human, Health::Missing);
            let reason = if missing && self.stopped != Some(StopReason::Watchdog) {
                StopReason::Startup
            } else {
                StopReason::Watchdog
            };
            if reason == StopReason::Watchdog && self.stopped != Some(StopReason::Watchdog) {
                self.stats.watchdog_stops += 1;
                self.log("watchdog_stop", format!("ego {ego}; human {human}"));
            }
            return Command::Stop(reason);
        };
        if self.stopped == Some(StopReason::Watchdog) {
            self.log("resume", "both odometries fresh".into());
        }
        let state = JointState {
            robot,
            human: human_state,
        };
        if self.session.state().is_none() {
            if !self.start_requested {
                return Command::Stop(StopReason::Idle);
            }
            self.start_requested = false;
            return match self.session.begin_episode(state) {
                Ok(d) => {
                    self.log("episode_start", String::new());
                    self.ego.set_jump_check(true);
                    self.human.set_jump_check(true);
                    self.paused = false;
                    self.remember_plan(d.control);
                    self.drive(d.control, &state)
                }
                Err(e) => {
                    self.log("session_error", e.to_string());
                    Command::Stop(StopReason::Idle)
                }
            };
        }
        if self.paused {
            self.paused = false;
            return match self.session.resync(state, self.world.robot.stop()) {
                Ok(d) => {
                    self.remember_plan(d.control);
                    self.drive(d.control, &state)
                }
                Err(e) => {
                    self.log("session_error", e.to_string());
                    self.close_episode();
                    Command::Stop(StopReason::Idle)
                }
            };
        }
        self.step(state)
    }

    /// Ends the step in flight at the observed `state`.
    fn step(&mut self, state: JointState) -> Command {
        let t = Instant::now();
        let outcome = match self.session.step(state, HumanInput::Unknown) {
            Ok(report) => {
                let elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
                self.steps.push(StepRecord::from_report(
                    &self.controller,
                    self.cfg.trial,
                    &report,
                    None,
                ));
                self.predictions.on_step(&StepContext {
                    controller: &self.controller,
                    trial: self.cfg.trial,
                    report: &report,
                    truth: None,
                });
                let merged = self.cfg.end_on_merge && !report.collision && self.world.merged(&report.to);
                Ok((report.next, merged, elapsed_ms))
            }
            Err(e) => Err(e),
        };
        let (next, merged, elapsed_ms) = match outcome {
            Ok(o) => o,
            Err(e) => {
                self.log("session_error", e.to_string());
                self.close_episode();
                return Command::Stop(StopReason::Idle);
            }
        };
        self.stats.steps += 1;
        self.stats.step_ms.push(elapsed_ms);
        // A killed node loses at most the step in flight.
        if let Err(e) = self.write_records() {
            self.log("write_error", e.to_string());
        }
        self.last_step_ms = elapsed_ms;
        let next = match next {
            Some(d) if !merged => d,
            _ => {
                self.close_episode();
                return Command::Stop(StopReason::Idle);
            }
        };
        let budget_ms = self.cfg.watchdog.plan_budget * self.cfg.period * 1e3;
        self.last_overrun = elapsed_ms > budget_ms;
        let control = if self.last_overrun {
            // The last safe plan was made one step ago: its second action is the one it meant
            // for now; a one-action plan holds its action.
            let fallback = self
                .last_plan
                .get(1)
                .or(self.last_plan.first())
                .copied()
                .unwrap_or_else(|| self.world.robot.stop());
            self.stats.overruns += 1;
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
            if !self.last_plan.is_empty() {
                self.last_plan.remove(0);
            }
            fallback
        } else {
            self.remember_plan(next.control);
            next.control
        };
        self.drive(control, &state)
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
        let first = self.steps.len() - summary.outcome.steps.min(self.steps.len());
        for (row, e) in self.steps[first..].iter_mut().zip(&self.predictions.errors) {
            row.ade_1 = e.ade_1;
            row.ade_h = e.ade_h;
            row.fde_h = e.fde_h;
        }
        self.predictions.errors.clear();
        self.episodes.push(EpisodeRecord::from_summary(
            &self.controller,
            self.cfg.trial,
            &summary,
            None,
        ));
        self.stats.episodes += 1;
        self.stats.merged += usize::from(summary.outcome.merged);
        self.stats.collisions += usize::from(summary.outcome.collision);
        self.ego.set_jump_check(false);
        self.human.set_jump_check(false);
        self.paused = false;
        self.events.push(SafetyEvent {
            t: self.started.elapsed().as_secs_f64(),
            episode: summary.episode,
            step: Some(summary.outcome.steps),
            event: "episode_end".into(),
            detail: format!(
                "steps {}, merged {}, collision {}",
                summary.outcome.steps, summary.outcome.merged, summary.outcome.collision
            ),
        });
        if let Err(e) = self.write_records() {
            self.log("write_error", e.to_string());
        }
    }

    /// Writes `config.toml` (the model), `ros.toml` (the node), `steps.csv`, `episodes.csv`,
    /// `safety.csv` and `ros_summary.json` into the output folder (atomically; nothing without
    /// a folder).
    pub fn write_records(&self) -> Result<(), WriteError> {
        let Some(out) = &self.out else {
            return Ok(());
        };
        std::fs::create_dir_all(out).map_err(|source| WriteError::Io {
            path: out.display().to_string(),
            source,
        })?;
        write_atomic(&out.join("config.toml"), self.configs[0].as_bytes())?;
        write_atomic(&out.join("ros.toml"), self.configs[1].as_bytes())?;
        write_csv(&out.join("steps.csv"), &self.steps)?;
        write_csv(&out.join("episodes.csv"), &self.episodes)?;
        write_csv(&out.join("safety.csv"), &self.events)?;
        let stats = serde_json::to_vec_pretty(&self.summary()).unwrap_or_default();
        write_atomic(&out.join("ros_summary.json"), &stats)
    }

    /// The run's summary (what `bait ros` prints).
    pub fn summary(&self) -> RunSummary {
        let mut ms = self.stats.step_ms.clone();
        ms.sort_by(f64::total_cmp);
        let q = |p: f64| {
            if ms.is_empty() {
                0.0
            } else {
                ms[((ms.len() - 1) as f64 * p).round() as usize]
            }
        };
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
            period_s: self.cfg.period,
            step_latency_ms: Latency {
                median: q(0.5),
                p99: q(0.99),
                max: ms.last().copied().unwrap_or(0.0),
            },
            rejected_ego: rejected(&self.ego),
            rejected_human: rejected(&self.human),
        }
    }

    /// The diagnostics of the last tick: φ̂, ẑ, b_y, β, cost terms, gate, plan time, safety.
    pub fn diagnostics(&self, command: &Command, now: Instant) -> DiagnosticStatus {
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
        let stop = match command {
            Command::Stop(r) => r.name(),
            Command::Drive { .. } => "",
        };
        kv("stop", stop.into());
        kv("ego_odom", self.ego.health(now).to_string());
        kv("human_odom", self.human.health(now).to_string());
        kv("estop_latched", u8::from(self.estop_latched).to_string());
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

/// Step latency statistics (ms).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Median.
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Maximum.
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
    /// Control period (s).
    pub period_s: f64,
    /// Wall time of a session step (filter + plan).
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
    use crate::sim::odometry;
    use std::time::Duration;

    fn feed(b: &mut Bridge, cfg: &RosConfig, s: &JointState, at: Instant) {
        let frame = RoadFrame::new(cfg.road);
        assert_eq!(
            b.ego_odom(&odometry(&frame, cfg, &s.robot, "base_link"), at),
            None
        );
        assert_eq!(b.human_odom(&odometry(&frame, cfg, &s.human, "h"), at), None);
    }

    fn bridge(budget: f64) -> (Bridge, RosConfig, Config) {
        let mut cfg = RosConfig::default();
        cfg.watchdog.plan_budget = budget;
        let mut model = Config::default();
        model.experiment.steps = 4;
        (Bridge::new(&cfg, &model, None), cfg, model)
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
        // Budget: a nanosecond of the period, so every step overruns.
        let (mut b, cfg, model) = bridge(1e-9);
        let world = World::new(&model.world);
        let mut s = world.reset();
        let mut t = Instant::now();
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        let Command::Drive { control: first, .. } = b.tick(t) else {
            panic!("the episode should start")
        };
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
        assert!(b.events.iter().any(|e| e.event == "overrun"));
        // The filter hears the action the car was sent: the next step's record carries it.
        s = world.propagate(&s, control, Control::default());
        t += Duration::from_secs(1);
        feed(&mut b, &cfg, &s, t);
        b.tick(t);
        assert_eq!(b.steps[1].robot_steer, plan[1].steer);
        assert_eq!(b.steps[1].robot_accel, plan[1].accel);
    }

    /// Plays one episode to its end with the robot's own commands and a still human car:
    /// (the command after it, ticks).
    fn play_episode(b: &mut Bridge, cfg: &RosConfig, model: &Config) -> (Command, usize) {
        let world = World::new(&model.world);
        let mut s = world.reset();
        let mut t = Instant::now();
        feed(b, cfg, &s, t);
        b.request_start().unwrap();
        let mut command = b.tick(t);
        let mut ticks = 1;
        while let Command::Drive { control, .. } = command {
            s = world.propagate(&s, control, Control::default());
            t += Duration::from_secs(1);
            feed(b, cfg, &s, t);
            command = b.tick(t);
            ticks += 1;
        }
        (command, ticks)
    }

    fn records_dir() -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix("bait-ros-bridge-")
            .tempdir()
            .unwrap()
    }

    #[test]
    fn a_shutdown_mid_episode_keeps_the_episode_and_stops_the_car_from_then_on() {
        let (mut b, cfg, model) = bridge(1.0);
        let tmp = records_dir();
        b.out = Some(tmp.path().to_path_buf());
        let world = World::new(&model.world);
        let mut s = world.reset();
        let mut t = Instant::now();
        feed(&mut b, &cfg, &s, t);
        b.request_start().unwrap();
        // The start and two steps of the four-step episode.
        for _ in 0..3 {
            let Command::Drive { control, .. } = b.tick(t) else {
                panic!("the episode drives");
            };
            s = world.propagate(&s, control, Control::default());
            t += Duration::from_secs(1);
            feed(&mut b, &cfg, &s, t);
        }
        b.shut_down();
        // The open episode is closed with the steps it has, and written.
        assert_eq!((b.stats.episodes, b.episodes.len()), (1, 1));
        assert_eq!((b.episodes[0].steps, b.stats.steps), (2, 2));
        assert!(std::fs::read_to_string(tmp.path().join("episodes.csv"))
            .unwrap()
            .lines()
            .nth(1)
            .is_some());
        let last: Vec<&str> = b.events.iter().rev().take(2).map(|e| e.event.as_str()).collect();
        assert_eq!(last, ["episode_end", "shutdown"]);
        // Fresh odometry, an e-stop reset, a start request: the car stays stopped.
        feed(&mut b, &cfg, &s, t);
        assert!(b.request_start().is_ok());
        for _ in 0..3 {
            assert_eq!(b.tick(t), Command::Stop(StopReason::Shutdown));
        }
        assert_eq!(b.stats.episodes, 1);
        // Shutting down twice logs it once.
        b.shut_down();
        assert_eq!(b.events.iter().filter(|e| e.event == "shutdown").count(), 1);
    }

    #[test]
    fn an_episode_ends_on_its_step_count_and_writes_the_records() {
        let (mut b, cfg, model) = bridge(1.0);
        let tmp = records_dir();
        // A folder that does not exist yet: the bridge makes it.
        let dir = tmp.path().join("records");
        b.out = Some(dir.clone());
        let (command, ticks) = play_episode(&mut b, &cfg, &model);
        assert_eq!(command, Command::Stop(StopReason::Idle));
        assert_eq!((ticks, b.stats.steps, b.stats.episodes), (5, 4, 1));
        let steps = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
        assert_eq!(steps.lines().count(), 5);
        assert!(steps.starts_with("controller,trial,episode,step,robot_x"));
        let episodes = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
        assert_eq!(episodes.lines().count(), 2);
    }

    #[test]
    fn records_without_rows_are_their_header_lines() {
        // Written as `bait ros run` starts: no odometry yet, so no step, episode or event.
        let (mut b, cfg, model) = bridge(1.0);
        let tmp = records_dir();
        let empty = tmp.path().join("empty");
        b.out = Some(empty.clone());
        b.write_records().unwrap();
        // The header lines are those written with rows.
        let (mut played, _, _) = bridge(1.0);
        let full = tmp.path().join("played");
        played.out = Some(full.clone());
        play_episode(&mut played, &cfg, &model);
        assert!(!played.events.is_empty());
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
        assert_eq!(events, played.events, "the safety log reads back");
    }
}
