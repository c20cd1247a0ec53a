//! The one closed loop: a [`Session`] is BAIT (or any [`Controller`]) facing one human for
//! the episodes of one trial, driven one observed step at a time.
//!
//! It owns everything between "a transition was observed" and "here is the robot's next
//! control": the hierarchical filter running as an observer (paper §IV-A), the controller
//! (paper §IV-B), the episode bookkeeping (I_int, lane progress, collision, merge, the step
//! count that ends an episode, the arbiter's history inside the controller) and the per-step
//! diagnostics (φ̂, ẑ, b_y, β, the named cost breakdown, the gate, timing, the predicted human
//! trajectory). The batch runner (a simulated human), the live study (a person in a browser)
//! and the vehicle bridge (a car) are thin drivers of this one API; none of them copies the
//! loop.
//!
//! One episode, as a driver sees it:
//!
//! 1. [`Session::begin_episode`] with the initial joint state s^0 returns the robot's first
//!    control a_R^0;
//! 2. the driver applies a_R^t (and lets the human act) for one decision step Δt and calls
//!    [`Session::step`] with the observed state s^{t+1} and the human's action a_H^t — a grid
//!    index, a continuous control mapped to the grid, or nothing
//!    ([`HumanInput::Unknown`]: the grid action whose one-step prediction lands nearest the
//!    observed human state);
//! 3. the returned [`StepReport`] describes step t (after the filter heard it) and carries
//!    a_R^{t+1}, or `None` once the episode is over (its step count, or a collision);
//! 4. [`Session::end_episode`] closes the episode (merge success on the final state) and lets
//!    the controller hear its outcome.
//!
//! A driver that loses the loop for a while (a vehicle's safety stop) re-anchors the open
//! episode at the state it observes next with [`Session::resync`] instead of stepping over the
//! gap; one that applies another control than planned (a fallback when planning overran) says
//! so with [`Session::override_control`] before the step ends.
//! So does a driver whose robot is driven from outside (a learning agent, a teleoperator) puts that
//! control in force with [`Session::override_control`] before feeding the step; the filter
//! hears it and the bookkeeping runs as usual.
//!
//! The human's latent state persists across the episodes of a trial, so one `Session` serves
//! all of them: the filter's particles, b_y and the controller's arbiter carry over, only the
//! physical state resets. The same inputs give the same outputs: a log replayed through a
//! session built with the same random streams reproduces the posterior of the run that wrote
//! it.
//!
//! # Examples
//!
//! ```
//! use bait::control::ControllerKind;
//! use bait::rng::{stream, Purpose};
//! use bait::session::{HumanInput, Session};
//! use bait::sim::World;
//! use bait::Config;
//!
//! let mut cfg = Config::default();
//! cfg.experiment.steps = 3;
//! let kind = ControllerKind::KeepLane;
//! let controller = kind.build(&cfg, stream(0, 0, kind.stream_id(), Purpose::Controller));
//! let filter_rng = stream(0, 0, kind.stream_id(), Purpose::Filter);
//! let mut session = Session::new(&cfg, controller, filter_rng).expect("a valid configuration");
//!
//! let world = World::new(&cfg.world);
//! let mut state = world.reset();
//! let mut control = session.begin_episode(state).unwrap().control;
//! loop {
//!     // The driver's physics: here the model's own, with the human holding its lane.
//!     let human = bait::sim::Control::new(0.0, 0.0);
//!     state = world.propagate(&state, control, human);
//!     let report = session.step(state, HumanInput::Continuous(human)).unwrap();
//!     assert!(report.posterior.phi > 0.0 && report.posterior.phi < 1.0);
//!     match report.next {
//!         Some(next) => control = next.control,
//!         None => break,
//!     }
//! }
//! let episode = session.end_episode().unwrap();
//! assert_eq!(episode.outcome.steps, 3);
//! ```

use crate::config::{Config, ConfigError};
use crate::control::{Controller, Observation};
use crate::filter::{FilterError, HierarchicalFilter, Posterior, TrajectoryPredictor};
use crate::human::FeatureModel;
pub use crate::plan::CostSummary;
use crate::rng::StreamRng;
use crate::sim::Transition;
use crate::sim::{Control, EpisodeOutcome, JointState, VehicleParams, World};
use std::fmt;
use std::time::Instant;

/// The human's action in an observed step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HumanInput {
    /// An index into the human model's action grid.
    Grid(usize),
    /// A continuous control (steering, acceleration), mapped to the nearest grid action
    /// ([`FeatureModel::nearest_action`]).
    Continuous(Control),
    /// Not observed: the grid action whose one-step prediction from the previous human state
    /// lands nearest the observed one is taken ([`World::closest_human_action`]).
    Unknown,
}

/// How the grid action of a step was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionSource {
    /// Given as a grid index.
    Grid,
    /// Mapped from a continuous control.
    Mapped,
    /// Inferred from the observed motion.
    Inferred,
}

/// The robot's control for the coming step, with what it cost to plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// a_R^t.
    pub control: Control,
    /// Wall-clock time of the controller's `act` (ms).
    pub plan_ms: f64,
    /// The controller's control was not finite: `control` is the model's stop in its place
    /// (what the simulation applies; a vehicle bridge stops the car and says why).
    pub not_finite: bool,
}

/// What a plan left for the step it produced: kept while the next plan is made.
#[derive(Debug, Clone)]
struct PlanSlot {
    decision: Decision,
    costs: Option<CostSummary>,
    beta: Option<f64>,
    predicted: Vec<JointState>,
}

/// One finished step t, as the filter heard it, and the robot's next control.
#[derive(Debug, Clone)]
pub struct StepReport<'s> {
    /// Episode index within the trial (0-based).
    pub episode: usize,
    /// Step index within the episode (0-based).
    pub step: usize,
    /// s^t.
    pub from: JointState,
    /// s^{t+1}.
    pub to: JointState,
    /// a_R^t.
    pub robot_action: Control,
    /// a_H^t as a grid index.
    pub human_action: usize,
    /// The grid control of `human_action`.
    pub human_control: Control,
    /// How `human_action` was obtained.
    pub human_source: ActionSource,
    /// I_int in s^t.
    pub interacting: bool,
    /// The posterior after the filter heard the step.
    pub posterior: Posterior,
    /// β of the controller when it chose a_R^t (None without an arbitration).
    pub beta: Option<f64>,
    /// The plan behind a_R^t (None for controllers without a planner).
    pub costs: Option<&'s CostSummary>,
    /// The human positions predicted at step t for steps t + 1 … t + H (the deterministic
    /// surrogate of [`TrajectoryPredictor`] with the posterior before the step and the
    /// robot's plan).
    pub predicted: &'s [JointState],
    /// Wall-clock time of the controller's `act` for a_R^t (ms).
    pub plan_ms: f64,
    /// Wall-clock time of the filter update (ms).
    pub filter_ms: f64,
    /// Human lane progress earned by the step.
    pub lane_progress: f64,
    /// The footprints overlap in s^{t+1} (the episode ends).
    pub collision: bool,
    /// The human car is off the road in s^{t+1}.
    pub human_offroad: bool,
    /// a_R^{t+1}, or None when the episode is over.
    pub next: Option<Decision>,
}

/// A closed episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSummary {
    /// Episode index within the trial.
    pub episode: usize,
    /// Lane progress, merge, collision, distances, steps.
    pub outcome: EpisodeOutcome,
    /// The posterior at the end of the episode (what the controller's arbiter hears).
    pub posterior: Posterior,
    /// β in force during the episode (None without an arbitration).
    pub beta: Option<f64>,
    /// The final joint state.
    pub last: JointState,
}

/// Why a session refused a call. Nothing changes on `Err`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    /// `step` or `end_episode` without an open episode.
    #[error("no episode is open: call begin_episode first")]
    NoEpisode,
    /// `begin_episode` while an episode is open.
    #[error("episode {0} is still open: call end_episode first")]
    EpisodeOpen(usize),
    /// `step` after the episode's last step.
    #[error("episode {0} is over (step limit or collision): call end_episode")]
    EpisodeOver(usize),
    /// A state with a NaN or infinite component, or one out of range
    /// ([`JointState::is_in_range`]).
    #[error(
        "the {which} state is not finite or out of range (a position beyond 1e9 m, a heading \
         beyond 1e6 rad or a speed beyond 1e6 m/s)"
    )]
    NonFiniteState {
        /// Which state.
        which: &'static str,
    },
    /// A human control with a NaN or infinite component.
    #[error("the human's control is not finite")]
    NonFiniteControl,
    /// A robot control given to [`Session::override_control`] or [`Session::resync`] with a
    /// NaN or infinite component.
    #[error("the robot's control is not finite")]
    NonFiniteRobotControl,
    /// A grid index outside the human model's grid.
    #[error("human action {index} is outside the grid of {n_actions} actions")]
    ActionOutOfRange {
        /// The index.
        index: usize,
        /// The grid size.
        n_actions: usize,
    },
    /// The filter rejected the transition.
    #[error("filter: {0}")]
    Filter(#[from] FilterError),
    /// [`Session::new`] was given a configuration that does not validate (a field changed
    /// after loading, or built in code).
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// An open episode's running state.
#[derive(Debug, Clone, Copy)]
struct OpenEpisode {
    step: usize,
    state: JointState,
    robot_held: Control,
    outcome: EpisodeOutcome,
    over: bool,
}

/// The closed loop of one trial: filter, controller and episode bookkeeping, fed one
/// observed transition at a time. See the [module docs](self).
pub struct Session<C: Controller = Box<dyn Controller + Sync>> {
    world: World,
    features: FeatureModel,
    human: crate::human::HumanModelConfig,
    filter: HierarchicalFilter,
    filter_rng: StreamRng,
    controller: C,
    predictor: TrajectoryPredictor,
    robot_future: Vec<Control>,
    horizon: usize,
    steps_per_episode: usize,
    posterior: Posterior,
    episode: usize,
    open: Option<OpenEpisode>,
    /// `slots[current]` belongs to the plan of the step in flight; the other to the step
    /// being reported.
    slots: [PlanSlot; 2],
    current: usize,
}

impl<C: Controller> fmt::Debug for Session<C> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Session")
            .field("episode", &self.episode)
            .field("open", &self.open)
            .field("posterior", &self.posterior)
            .finish_non_exhaustive()
    }
}

impl<C: Controller> Session<C> {
    /// A session for one trial of `cfg`: the filter is drawn from its prior with
    /// `filter_rng`, which then drives its updates; `controller` is the robot. Episodes last
    /// `cfg.experiment.steps` steps unless a collision ends them. `cfg` is validated first
    /// ([`Config::validate`]): a value out of range is an error naming its field, whether
    /// it came from a file or was set in code.
    pub fn new(cfg: &Config, controller: C, mut filter_rng: StreamRng) -> Result<Self, SessionError> {
        cfg.validate()?;
        let world = World::new(&cfg.world);
        let features = FeatureModel::new(&world, &cfg.human);
        let filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features.clone(), &mut filter_rng);
        let posterior = filter.posterior();
        let horizon = cfg.planner.horizon;
        let slot = PlanSlot {
            decision: Decision {
                control: Control::default(),
                plan_ms: 0.0,
                not_finite: false,
            },
            costs: None,
            beta: None,
            predicted: Vec::with_capacity(horizon),
        };
        Ok(Self {
            predictor: TrajectoryPredictor::new(features.n_actions(), horizon),
            robot_future: Vec::with_capacity(horizon),
            world,
            features,
            human: cfg.human.clone(),
            filter,
            filter_rng,
            controller,
            horizon,
            steps_per_episode: cfg.experiment.steps,
            posterior,
            episode: 0,
            open: None,
            slots: [slot.clone(), slot],
            current: 0,
        })
    }

    /// The scene.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The human model's feature map and action grid.
    pub fn features(&self) -> &FeatureModel {
        &self.features
    }

    /// The filter (for inspection: particles, weights, diagnostics).
    pub fn filter(&self) -> &HierarchicalFilter {
        &self.filter
    }

    /// The controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// The posterior after the last observed step.
    pub fn posterior(&self) -> Posterior {
        self.posterior
    }

    /// Index of the open episode, or of the next one when none is open.
    pub fn episode(&self) -> usize {
        self.episode
    }

    /// Index of the step in flight of the open episode (None between episodes).
    pub fn step_index(&self) -> Option<usize> {
        self.open.map(|o| o.step)
    }

    /// The current joint state s^t of the open episode.
    pub fn state(&self) -> Option<JointState> {
        self.open.map(|o| o.state)
    }

    /// The robot's previous action a_R^{t−1}, which the human sees when choosing a_H^t (zero
    /// at the start of an episode).
    pub fn robot_held(&self) -> Control {
        self.open.map_or(Control::default(), |o| o.robot_held)
    }

    /// I_int in the current state (false between episodes).
    pub fn interacting(&self) -> bool {
        self.open.is_some_and(|o| self.world.interacting(&o.state))
    }

    /// The open episode is over (step limit or collision) and waits for `end_episode`.
    pub fn episode_over(&self) -> bool {
        self.open.is_some_and(|o| o.over)
    }

    /// Opens the next episode at the joint state `initial` (normally [`World::reset`]) and
    /// returns the robot's first control.
    pub fn begin_episode(&mut self, initial: JointState) -> Result<Decision, SessionError> {
        if self.open.is_some() {
            return Err(SessionError::EpisodeOpen(self.episode));
        }
        if !initial.is_in_range() {
            return Err(SessionError::NonFiniteState { which: "initial" });
        }
        self.filter.begin_episode();
        self.controller.begin_episode();
        self.open = Some(OpenEpisode {
            step: 0,
            state: initial,
            robot_held: Control::default(),
            outcome: EpisodeOutcome::start(&initial),
            over: self.steps_per_episode == 0,
        });
        Ok(self.decide())
    }

    /// Replaces a_R^t, the robot's control for the step in flight, by `control` (clipped to
    /// the robot's bounds) and returns the control now in force. For a driver in which
    /// someone other than the session's controller drives the robot (a learning agent, a
    /// teleoperator), or that applies another control than planned (the last safe plan's next
    /// action when planning overran its deadline), while the filter, the episode bookkeeping
    /// and the diagnostics run as usual: the filter hears the overridden control in the step's
    /// transition. The plan
    /// diagnostics of the step stay those of the controller's own decision. On `Err`
    /// nothing has changed.
    pub fn override_control(&mut self, control: Control) -> Result<Control, SessionError> {
        let open = self.open.ok_or(SessionError::NoEpisode)?;
        if open.over {
            return Err(SessionError::EpisodeOver(self.episode));
        }
        if !control.is_finite() {
            return Err(SessionError::NonFiniteRobotControl);
        }
        let clipped = self.world.robot.clip(control);
        self.slots[self.current].decision.control = clipped;
        Ok(clipped)
    }

    /// Feeds the observed end of step t: the joint state s^{t+1} and the human's action a_H^t.
    /// Updates the filter and the episode's outcome, then plans a_R^{t+1} unless the episode
    /// is over. On `Err` nothing has changed.
    pub fn step(&mut self, observed: JointState, human: HumanInput) -> Result<StepReport<'_>, SessionError> {
        let open = self.open.ok_or(SessionError::NoEpisode)?;
        if open.over {
            return Err(SessionError::EpisodeOver(self.episode));
        }
        if !observed.is_in_range() {
            return Err(SessionError::NonFiniteState { which: "observed" });
        }
        let n_actions = self.features.n_actions();
        let (human_action, human_source) = match human {
            HumanInput::Grid(index) if index < n_actions => (index, ActionSource::Grid),
            HumanInput::Grid(index) => return Err(SessionError::ActionOutOfRange { index, n_actions }),
            HumanInput::Continuous(c) if c.is_finite() => {
                (self.features.nearest_action(c), ActionSource::Mapped)
            }
            HumanInput::Continuous(_) => return Err(SessionError::NonFiniteControl),
            HumanInput::Unknown => (
                self.world
                    .closest_human_action(&open.state, &observed, self.features.actions()),
                ActionSource::Inferred,
            ),
        };
        let slot = &self.slots[self.current];
        let robot_action = slot.decision.control;
        let tr = Transition {
            from: open.state,
            robot_held: open.robot_held,
            robot_action,
            human_action,
            to: observed,
        };
        let t_filter = Instant::now();
        self.filter
            .update(&tr, self.world.interacting(&observed), &mut self.filter_rng)?;
        let filter_ms = t_filter.elapsed().as_secs_f64() * 1e3;
        self.posterior = self.filter.posterior();

        let event = self.world.event(&open.state, &observed);
        let mut next_open = open;
        next_open.outcome.record(&event);
        next_open.step += 1;
        next_open.state = observed;
        next_open.robot_held = robot_action;
        next_open.over = event.collision || next_open.step >= self.steps_per_episode;
        self.open = Some(next_open);

        let reported = self.current;
        let next = if next_open.over {
            None
        } else {
            self.current = 1 - self.current;
            Some(self.decide())
        };
        let slot = &self.slots[reported];
        Ok(StepReport {
            episode: self.episode,
            step: open.step,
            from: open.state,
            to: observed,
            robot_action,
            human_action,
            human_control: self.features.actions()[human_action],
            human_source,
            interacting: self.world.interacting(&open.state),
            posterior: self.posterior,
            beta: slot.beta,
            costs: slot.costs.as_ref(),
            predicted: &slot.predicted,
            plan_ms: slot.decision.plan_ms,
            filter_ms,
            lane_progress: event.lane_progress,
            collision: event.collision,
            human_offroad: event.human_offroad,
            next,
        })
    }

    /// Re-anchors the open episode at an observed state after the driver lost the loop for a
    /// while (a vehicle's safety stop: stale or invalid inputs, an emergency stop): s^t
    /// becomes `observed`, the control the robot held becomes `applied` (clipped to the robot's bounds: what the car did
    /// meanwhile, e.g. the stop command), and a_R^t is re-planned from there. The filter hears
    /// nothing of the gap and the step index does not advance, so every step the filter
    /// learns from is one decision step Δt long; the controller hears of it
    /// ([`Controller::resync`]) so that it learns nothing from the gap either. On `Err`
    /// nothing has changed.
    pub fn resync(&mut self, observed: JointState, applied: Control) -> Result<Decision, SessionError> {
        let open = self.open.as_mut().ok_or(SessionError::NoEpisode)?;
        if open.over {
            return Err(SessionError::EpisodeOver(self.episode));
        }
        if !observed.is_in_range() {
            return Err(SessionError::NonFiniteState { which: "observed" });
        }
        if !applied.is_finite() {
            return Err(SessionError::NonFiniteRobotControl);
        }
        open.state = observed;
        open.robot_held = self.world.robot.clip(applied);
        self.controller.resync();
        Ok(self.decide())
    }

    /// Closes the open episode: merge success is judged on its final state, and the
    /// controller hears the outcome and the posterior (the `bait-adapt` arbiter sets β for
    /// the next episode). It may be called before the step limit (an aborted episode).
    pub fn end_episode(&mut self) -> Result<EpisodeSummary, SessionError> {
        let open = self.open.take().ok_or(SessionError::NoEpisode)?;
        let mut outcome = open.outcome;
        outcome.finish(&self.world, &open.state);
        let beta = self.controller.beta();
        self.controller.end_episode(&outcome, &self.posterior);
        let summary = EpisodeSummary {
            episode: self.episode,
            outcome,
            posterior: self.posterior,
            beta,
            last: open.state,
        };
        self.episode += 1;
        Ok(summary)
    }

    /// Plans a_R^t for the open episode's current state into `slots[current]`, with the
    /// prediction of the human over the horizon from the current posterior and the plan.
    fn decide(&mut self) -> Decision {
        let Some(open) = self.open else {
            return self.slots[self.current].decision;
        };
        let interacting = self.world.interacting(&open.state);
        let t_plan = Instant::now();
        let control = self.controller.act(&Observation {
            episode: self.episode,
            step: open.step,
            state: &open.state,
            robot_prev: open.robot_held,
            posterior: &self.posterior,
            interacting,
        });
        let plan_ms = t_plan.elapsed().as_secs_f64() * 1e3;
        let robot = &self.world.robot;
        let not_finite = !control.is_finite();
        let control = applicable(robot, control);

        self.robot_future.clear();
        let bounded = self.controller.plan().iter().map(|&c| applicable(robot, c));
        self.robot_future.extend(bounded.take(self.horizon));
        if self.robot_future.is_empty() {
            self.robot_future.push(control);
        }
        let predicted = self.predictor.predict(
            &self.features,
            &self.human,
            &self.posterior,
            &open.state,
            open.robot_held,
            &self.robot_future,
        );
        let slot = &mut self.slots[self.current];
        slot.predicted.clear();
        slot.predicted.extend_from_slice(predicted);
        slot.decision = Decision {
            control,
            plan_ms,
            not_finite,
        };
        slot.beta = self.controller.beta();
        match (self.controller.diagnostics(), &mut slot.costs) {
            (Some(diag), Some(costs)) => costs.fill_from(diag),
            (Some(diag), none) => {
                let mut costs = CostSummary::default();
                costs.fill_from(diag);
                *none = Some(costs);
            }
            (None, costs) => *costs = None,
        }
        slot.decision
    }
}

/// A controller's control as the session applies and records it: clipped to the bounds of
/// `robot` (what the car can do), and the stop (no steering, the hardest braking) in place of
/// one that is not finite, which no car can apply.
fn applicable(robot: &VehicleParams, control: Control) -> Control {
    if control.is_finite() {
        robot.clip(control)
    } else {
        robot.stop()
    }
}
