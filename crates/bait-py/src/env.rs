//! The repeated merge as a reinforcement-learning environment: an agent drives the robot
//! car against the simulated human, through the one closed loop ([`bait::session::Session`]).
//!
//! The session's controller is [`AgentRobot`], which only holds the previous control; each
//! [`MergeEnv::step`] puts the agent's action in force with
//! [`Session::override_control`], so the filter, the episode bookkeeping and the
//! diagnostics run exactly as in `bait run`. The human is the simulated subject of
//! `bait run` ([`bait_lab::runner::simulated_subject_on`]); with the random streams of a
//! built-in controller (`streams`), the same seed and the same actions give the same
//! trajectory and posterior as `bait run --controller NAME`.
//!
//! Repeated interaction is kept: [`MergeEnv::reset`] starts the next episode with the same
//! human, whose latent state (and the robot's filter) persists; a new subject is the next
//! trial (`bait run`'s trial numbering), and a new seed starts again from trial 0.
//!
//! The reward of a step is the negative task cost c_task of the robot's action and the
//! state it led to, the named sub-terms of [`TaskTerm::all`] (the planner's own task cost,
//! scored on the real step; the terminal lane term on the episode's last step). The
//! worst-case pursuer of `task.pursuit` is a planning-time check of a plan against a human
//! who keeps accelerating; on the real step the human's actual move is known, so that term
//! is always 0 here and `task.collision` charges a real overlap.

use bait::control::{Controller, Observation};
use bait::filter::Posterior;
use bait::human::{EpisodeEnd, HumanAgent, HumanView, SimulatedAgent};
use bait::plan::cost::{CostTerm, StepView, TaskTerm};
use bait::rng::{stream, Purpose};
use bait::session::{Session, SessionError};
use bait::sim::{Control, JointState, World};
use bait::Config;
use bait_lab::runner::simulated_subject_on;

/// The random-stream id of an agent that shares no streams with a built-in controller.
pub const AGENT_STREAM_ID: u64 = 100;

/// The session's controller when an agent drives: it holds the previous control until the
/// agent's action overrides it.
#[derive(Debug, Clone, Copy, Default)]
pub struct AgentRobot;

impl Controller for AgentRobot {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        obs.robot_prev
    }
}

/// What one environment step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvStep {
    /// s^{t+1}.
    pub state: JointState,
    /// The posterior after the filter heard the step.
    pub posterior: Posterior,
    /// The robot control applied (the action, clipped to the bounds).
    pub action: Control,
    /// The human's grid action.
    pub human_action: usize,
    /// −c_task of the step.
    pub reward: f64,
    /// (term name, cost) of every task sub-term.
    pub costs: Vec<(&'static str, f64)>,
    /// Human lane progress earned by the step.
    pub lane_progress: f64,
    /// The robot has merged in s^{t+1}.
    pub merged: bool,
    /// The cars collided (the episode ends: terminated).
    pub collision: bool,
    /// The human car is off the road.
    pub human_offroad: bool,
    /// The episode reached its step limit (truncated).
    pub truncated: bool,
    /// Step index within the episode.
    pub step: usize,
}

/// Why the environment refused a call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// `step` before `reset`, or after the episode ended.
    #[error("the episode is over or was never started: call reset()")]
    NeedsReset,
    /// The session refused the step.
    #[error(transparent)]
    Session(#[from] SessionError),
}

/// The environment. See the [module docs](self).
pub struct MergeEnv {
    cfg: Config,
    world: World,
    stream_id: u64,
    trial: usize,
    episode: usize,
    subject: Option<(SimulatedAgent, Session<AgentRobot>)>,
    terms: Vec<TaskTerm>,
    prev: JointState,
    state: JointState,
    open: bool,
}

impl MergeEnv {
    /// An environment for a validated configuration. `stream_id` is the id of the robot's
    /// random streams ([`bait::control::ControllerKind::stream_id`] to share a built-in
    /// controller's, else [`AGENT_STREAM_ID`]). Episodes last `cfg.experiment.steps`.
    pub fn new(cfg: &Config, stream_id: u64) -> Self {
        let world = World::new(&cfg.world);
        let start = world.reset();
        Self {
            terms: TaskTerm::all(&cfg.planner.task, &world),
            cfg: cfg.clone(),
            world,
            stream_id,
            trial: 0,
            episode: 0,
            subject: None,
            prev: start,
            state: start,
            open: false,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The scene.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The current subject (`bait run`'s trial index).
    pub fn subject(&self) -> usize {
        self.trial
    }

    /// Index of the current episode with this subject.
    pub fn episode(&self) -> usize {
        self.episode
    }

    /// The current joint state.
    pub fn state(&self) -> JointState {
        self.state
    }

    /// The names of the reward's cost terms, in order.
    pub fn cost_names(&self) -> Vec<&'static str> {
        self.terms.iter().map(|t| t.name()).collect()
    }

    /// The posterior after the last step (the filter's prior before the first).
    pub fn posterior(&self) -> Option<Posterior> {
        self.subject.as_ref().map(|(_, s)| s.posterior())
    }

    /// Starts an episode and returns s^0. `seed` (re)seeds the environment and meets
    /// trial 0's subject; otherwise `new_subject` meets the next trial's subject, and
    /// neither continues with the same human (its latent state persists). An episode still
    /// open is closed first (aborted).
    pub fn reset(&mut self, seed: Option<u64>, new_subject: bool) -> JointState {
        self.close_episode();
        if let Some(seed) = seed {
            self.cfg.experiment.seed = seed;
            self.trial = 0;
            self.subject = None;
        } else if new_subject && self.subject.is_some() {
            self.trial += 1;
            self.subject = None;
        }
        let (cfg, trial, stream_id) = (&self.cfg, self.trial, self.stream_id);
        let (human, session) = self.subject.get_or_insert_with(|| {
            let filter_rng = stream(cfg.experiment.seed, trial as u64, stream_id, Purpose::Filter);
            (
                simulated_subject_on(cfg, stream_id, trial),
                // The environment validated its configuration when it was made, and reset
                // changes only the seed, which has no range.
                Session::new(cfg, AgentRobot, filter_rng).expect("a validated configuration"),
            )
        });
        let start = self.world.reset();
        human.begin_episode();
        session
            .begin_episode(start)
            .expect("no episode is open and the start state is finite");
        self.episode = session.episode();
        self.prev = start;
        self.state = start;
        self.open = true;
        start
    }

    fn close_episode(&mut self) {
        if let (true, Some((human, session))) = (self.open, self.subject.as_mut()) {
            if let Ok(summary) = session.end_episode() {
                human.end_episode(&EpisodeEnd::new(self.state, &summary.outcome));
            }
        }
        self.open = false;
    }

    /// One step with the robot control `action` (clipped to the bounds): the human acts,
    /// the world moves, the session hears the step. After a collision or at the step limit
    /// the episode is closed and the next call must be [`MergeEnv::reset`].
    pub fn step(&mut self, action: Control) -> Result<EnvStep, EnvError> {
        let Some((human, session)) = self.subject.as_mut().filter(|_| self.open) else {
            return Err(EnvError::NeedsReset);
        };
        let action = session.override_control(action)?;
        let a_h = human.act(&HumanView {
            features: session.features(),
            prev: &self.prev,
            state: &self.state,
            robot_held: session.robot_held(),
            interacting: session.interacting(),
        });
        let n_actions = session.features().n_actions();
        let human_control =
            session
                .features()
                .actions()
                .get(a_h)
                .copied()
                .ok_or(SessionError::ActionOutOfRange {
                    index: a_h,
                    n_actions,
                })?;
        let next = self.world.propagate(&self.state, action, human_control);
        let prev_action = session.robot_held();
        let report = session.step(next, bait::session::HumanInput::Grid(a_h))?;
        let over = report.next.is_none();
        // The reward scores the step as a plan's first step from the current state.
        let view = StepView {
            step: 0,
            before: &report.from,
            after: &report.to,
            action,
            prev_action,
            phi: report.posterior.phi,
            b_y: report.posterior.b_y,
            interacting: self.world.interacting(&report.to),
            terminal: over,
            pursuer: None,
        };
        let costs: Vec<(&'static str, f64)> = self.terms.iter().map(|t| (t.name(), t.cost(&view))).collect();
        let out = EnvStep {
            state: next,
            posterior: report.posterior,
            action,
            human_action: report.human_action,
            reward: -costs.iter().map(|(_, c)| c).sum::<f64>(),
            costs,
            lane_progress: report.lane_progress,
            merged: self.world.merged(&next),
            collision: report.collision,
            human_offroad: report.human_offroad,
            truncated: over && !report.collision,
            step: report.step,
        };
        self.prev = self.state;
        self.state = next;
        if over {
            self.close_episode();
        }
        Ok(out)
    }
}
