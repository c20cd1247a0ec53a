//! The episode runner: drives one trial (a human meeting one controller for all episodes)
//! through the one closed loop, [`bait::session::Session`], and tells observers what
//! happened, as argmin's executor does.
//!
//! Step t: the human perceives s^{t−1} → s^t and chooses a_H^t (seeing the robot's previous
//! action); the session's controller has chosen a_R^t from s^t and the filter's posterior;
//! the world steps; the session's filter hears the transition and the controller plans
//! a_R^{t+1}. Records ([`RecordObserver`]), the displacement errors of 1-ADE / H-ADE / H-FDE
//! ([`PredictionObserver`]) and timing ([`TimingObserver`]) are observers of this loop; a
//! caller adds its own (a progress bar, a live plot) through [`run_trial_observed`].

use crate::records::{EpisodeRecord, StepRecord, StepTiming};
use bait::control::{Controller, ControllerKind};
use bait::human::{EpisodeEnd, GroundTruth, HumanAgent, HumanView, SimulatedAgent, SimulatedHuman};
use bait::rng::{stream, Purpose};
use bait::session::{EpisodeSummary, HumanInput, Session, SessionError, StepReport};
use bait::sim::World;
use bait::Config;
use serde::{Deserialize, Serialize};

/// Everything one trial produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Controller name.
    pub controller: String,
    /// Trial index.
    pub trial: usize,
    /// One record per episode.
    pub episodes: Vec<EpisodeRecord>,
    /// One record per step.
    pub steps: Vec<StepRecord>,
    /// Wall-clock timing per step (not deterministic; kept apart from the records).
    pub timing: Vec<StepTiming>,
}

/// Why a trial could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The human chose an action outside the grid.
    #[error(
        "trial {trial}, episode {episode}, step {step}: the human chose action {action}, outside the grid"
    )]
    Human {
        /// Trial index.
        trial: usize,
        /// Episode index.
        episode: usize,
        /// Step index.
        step: usize,
        /// The action index.
        action: usize,
    },
    /// The session refused the configuration.
    #[error("trial {trial}: {source}")]
    Start {
        /// Trial index.
        trial: usize,
        /// What the session said.
        source: SessionError,
    },
    /// The session (its filter) rejected an observation.
    #[error("trial {trial}, episode {episode}, step {step}: {source}")]
    Session {
        /// Trial index.
        trial: usize,
        /// Episode index.
        episode: usize,
        /// Step index.
        step: usize,
        /// What the session said.
        source: SessionError,
    },
}

/// The robot of a trial: any controller, with the name its records carry and the id of its
/// random streams (the filter's stream is derived from it; see [`bait::rng::stream`]).
pub struct Robot<'a> {
    /// The controller, built for this trial.
    pub controller: &'a mut dyn Controller,
    /// Name in the records.
    pub name: &'a str,
    /// Random-stream id ([`ControllerKind::stream_id`] for the built-in controllers).
    pub stream_id: u64,
}

/// What observers hear after every step.
#[derive(Debug, Clone, Copy)]
pub struct StepContext<'a> {
    /// Controller name.
    pub controller: &'a str,
    /// Trial index.
    pub trial: usize,
    /// The step as the session reported it.
    pub report: &'a StepReport<'a>,
    /// The human's latent state after it chose a_H^t (None when unknown).
    pub truth: Option<GroundTruth>,
}

/// What observers hear after every episode.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeContext<'a> {
    /// Controller name.
    pub controller: &'a str,
    /// Trial index.
    pub trial: usize,
    /// The closed episode.
    pub summary: &'a EpisodeSummary,
    /// The human's latent state at the end of the episode (None when unknown).
    pub truth: Option<GroundTruth>,
}

/// An observer of the loop (records, metrics, timing, progress).
pub trait TrialObserver {
    /// After every step.
    fn on_step(&mut self, ctx: &StepContext<'_>) {
        let _ = ctx;
    }
    /// After every episode.
    fn on_episode(&mut self, ctx: &EpisodeContext<'_>) {
        let _ = ctx;
    }
}

/// Keeps a [`StepRecord`] per step and an [`EpisodeRecord`] per episode.
#[derive(Debug, Clone, Default)]
pub struct RecordObserver {
    /// Step rows, in order.
    pub steps: Vec<StepRecord>,
    /// Episode rows, in order.
    pub episodes: Vec<EpisodeRecord>,
}

impl TrialObserver for RecordObserver {
    fn on_step(&mut self, ctx: &StepContext<'_>) {
        self.steps.push(StepRecord::from_report(
            ctx.controller,
            ctx.trial,
            ctx.report,
            ctx.truth,
        ));
    }
    fn on_episode(&mut self, ctx: &EpisodeContext<'_>) {
        self.episodes.push(EpisodeRecord::from_summary(
            ctx.controller,
            ctx.trial,
            ctx.summary,
            ctx.truth,
        ));
    }
}

/// The displacement errors of one step's prediction (None where the episode ends too soon).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PredictionErrors {
    /// 1-step error (m).
    pub ade_1: Option<f64>,
    /// H-step average error (m).
    pub ade_h: Option<f64>,
    /// H-step final error (m).
    pub fde_h: Option<f64>,
}

/// Scores each step's predicted human trajectory against what the human then did (SPEC §7):
/// `errors[i]` belongs to the i-th step observed, resolved when its episode closes.
#[derive(Debug, Clone, Default)]
pub struct PredictionObserver {
    /// Errors per step, in order.
    pub errors: Vec<PredictionErrors>,
    horizon: usize,
    /// Positions predicted in the open episode: step t's H predictions at `t·H ..`.
    predicted: Vec<(f64, f64)>,
    /// Human positions of the open episode: s^0 … s^T.
    actual: Vec<(f64, f64)>,
}

impl PredictionObserver {
    /// An observer for predictions over `horizon` steps.
    pub fn new(horizon: usize) -> Self {
        Self {
            horizon,
            ..Self::default()
        }
    }

    /// Step t's errors: prediction k of step t is of the position after step t + k; rows whose
    /// horizon runs past the episode's end get no H-step errors.
    fn resolve(&mut self) {
        let h = self.horizon;
        let steps = self.actual.len().saturating_sub(1);
        for t in 0..steps {
            let err = |k: usize| {
                let (px, py) = self.predicted[t * h + k];
                let (ax, ay) = self.actual[t + 1 + k];
                (px - ax).hypot(py - ay)
            };
            let available = self.actual.len().saturating_sub(t + 1).min(h);
            let mut e = PredictionErrors::default();
            if available >= 1 && h >= 1 {
                e.ade_1 = Some(err(0));
            }
            if available >= h && h >= 1 {
                e.ade_h = Some((0..h).map(err).sum::<f64>() / h as f64);
                e.fde_h = Some(err(h - 1));
            }
            self.errors.push(e);
        }
        self.predicted.clear();
        self.actual.clear();
    }
}

impl TrialObserver for PredictionObserver {
    fn on_step(&mut self, ctx: &StepContext<'_>) {
        let r = ctx.report;
        if self.actual.is_empty() {
            self.actual.push((r.from.human.x, r.from.human.y));
        }
        let h = self.horizon;
        self.predicted.extend((0..h).map(|k| {
            r.predicted
                .get(k)
                .map_or((f64::NAN, f64::NAN), |p| (p.human.x, p.human.y))
        }));
        self.actual.push((r.to.human.x, r.to.human.y));
    }
    fn on_episode(&mut self, _ctx: &EpisodeContext<'_>) {
        self.resolve();
    }
}

/// Keeps the wall-clock time of every step's filter update and plan.
#[derive(Debug, Clone, Default)]
pub struct TimingObserver {
    /// One entry per step.
    pub timing: Vec<StepTiming>,
}

impl TrialObserver for TimingObserver {
    fn on_step(&mut self, ctx: &StepContext<'_>) {
        self.timing.push(StepTiming {
            filter_ms: ctx.report.filter_ms,
            plan_ms: ctx.report.plan_ms,
        });
    }
}

/// The stream id of a subject's shared noise (`experiment.shared_human_noise`): no built-in
/// controller's ([`ControllerKind::stream_id`] starts at 1).
const SHARED_NOISE_STREAM_ID: u64 = 0;

/// The simulated human of `trial` under `kind`: the subject (its initial belief) depends on
/// the trial only, its noise stream on the trial alone as well (`experiment.shared_human_noise`,
/// the default) or on the trial and the controller.
pub fn simulated_subject(cfg: &Config, kind: ControllerKind, trial: usize) -> SimulatedAgent {
    simulated_subject_on(cfg, kind.stream_id(), trial)
}

/// The simulated human of `trial` facing a robot whose random streams have the id
/// `stream_id` (a built-in controller's [`ControllerKind::stream_id`], or any other id for a
/// robot of one's own): the subject depends on the trial only; so does its noise with
/// `experiment.shared_human_noise` (common random numbers: every robot meets the same noise),
/// which otherwise depends on both.
pub fn simulated_subject_on(cfg: &Config, stream_id: u64, trial: usize) -> SimulatedAgent {
    let seed = cfg.experiment.seed;
    let noise_id = if cfg.experiment.shared_human_noise {
        SHARED_NOISE_STREAM_ID
    } else {
        stream_id
    };
    let human = SimulatedHuman::new(
        &cfg.human,
        &cfg.simulated_human,
        &mut stream(seed, trial as u64, 0, Purpose::HumanInit),
    );
    SimulatedAgent::new(
        human,
        stream(seed, trial as u64, noise_id, Purpose::Human),
        cfg.human.n_actions(),
    )
}

/// Runs one trial of `kind` against the simulated human and returns its records.
/// Deterministic in (config, kind, trial).
pub fn run_trial(cfg: &Config, kind: ControllerKind, trial: usize) -> Result<TrialResult, RunError> {
    let mut controller = build_controller(cfg, kind, trial);
    run_trial_against_subject(
        cfg,
        Robot {
            controller: &mut *controller,
            name: kind.name(),
            stream_id: kind.stream_id(),
        },
        trial,
    )
}

/// Runs one trial of any robot against the simulated subject of `trial`
/// ([`simulated_subject_on`] its stream id) and returns its records.
pub fn run_trial_against_subject(
    cfg: &Config,
    robot: Robot<'_>,
    trial: usize,
) -> Result<TrialResult, RunError> {
    let mut human = simulated_subject_on(cfg, robot.stream_id, trial);
    run_trial_with(cfg, robot, trial, &mut human)
}

/// A built-in controller for `trial`, on its own random stream.
pub fn build_controller(cfg: &Config, kind: ControllerKind, trial: usize) -> Box<dyn Controller + Sync> {
    kind.build(cfg, controller_stream(cfg, kind.stream_id(), trial))
}

/// The random stream of the controller of `trial` whose streams have the id `stream_id`.
pub fn controller_stream(cfg: &Config, stream_id: u64, trial: usize) -> bait::rng::StreamRng {
    stream(cfg.experiment.seed, trial as u64, stream_id, Purpose::Controller)
}

/// Runs one trial of any robot against any human (a simulated, replayed or live driver) and
/// returns its records.
pub fn run_trial_with(
    cfg: &Config,
    robot: Robot<'_>,
    trial: usize,
    human: &mut dyn HumanAgent,
) -> Result<TrialResult, RunError> {
    let mut records = RecordObserver::default();
    let mut predictions = PredictionObserver::new(cfg.planner.horizon);
    let mut timing = TimingObserver::default();
    let name = robot.name.to_string();
    run_trial_observed(
        cfg,
        robot,
        trial,
        human,
        &mut [&mut records, &mut predictions, &mut timing],
    )?;
    let mut steps = records.steps;
    for (row, e) in steps.iter_mut().zip(&predictions.errors) {
        row.ade_1 = e.ade_1;
        row.ade_h = e.ade_h;
        row.fde_h = e.fde_h;
    }
    Ok(TrialResult {
        controller: name,
        trial,
        episodes: records.episodes,
        steps,
        timing: timing.timing,
    })
}

/// Drives one trial through a [`Session`] and tells `observers` about every step and
/// episode; the episodes and steps per episode are those of `cfg.experiment`.
pub fn run_trial_observed(
    cfg: &Config,
    robot: Robot<'_>,
    trial: usize,
    human: &mut dyn HumanAgent,
    observers: &mut [&mut dyn TrialObserver],
) -> Result<(), RunError> {
    let seed = cfg.experiment.seed;
    let world = World::new(&cfg.world);
    let filter_rng = stream(seed, trial as u64, robot.stream_id, Purpose::Filter);
    let name = robot.name;
    let mut session = Session::new(cfg, robot.controller, filter_rng)
        .map_err(|source| RunError::Start { trial, source })?;
    for episode in 0..cfg.experiment.episodes {
        let start = world.reset();
        human.begin_episode();
        let session_err = |step: usize| {
            move |source: SessionError| RunError::Session {
                trial,
                episode,
                step,
                source,
            }
        };
        let mut decision = session.begin_episode(start).map_err(session_err(0))?;
        let mut prev = start;
        let mut state = start;
        let mut step = 0;
        loop {
            let a_h = human.act(&HumanView {
                features: session.features(),
                prev: &prev,
                state: &state,
                robot_held: session.robot_held(),
                interacting: session.interacting(),
            });
            let Some(&human_control) = session.features().actions().get(a_h) else {
                return Err(RunError::Human {
                    trial,
                    episode,
                    step,
                    action: a_h,
                });
            };
            let next_state = world.propagate(&state, decision.control, human_control);
            let report = session
                .step(next_state, HumanInput::Grid(a_h))
                .map_err(session_err(step))?;
            let ctx = StepContext {
                controller: name,
                trial,
                report: &report,
                truth: human.ground_truth(),
            };
            for o in observers.iter_mut() {
                o.on_step(&ctx);
            }
            prev = state;
            state = next_state;
            let Some(next) = report.next else { break };
            decision = next;
            step += 1;
        }
        let summary = session.end_episode().map_err(session_err(step))?;
        human.end_episode(&EpisodeEnd::new(state, &summary.outcome));
        let ctx = EpisodeContext {
            controller: name,
            trial,
            summary: &summary,
            truth: human.ground_truth(),
        };
        for o in observers.iter_mut() {
            o.on_episode(&ctx);
        }
    }
    Ok(())
}
