//! Controllers: the [`Controller`] interface the episode runner drives, the simple robots
//! `keep-lane` and `scripted-merge`, the BAIT controllers (`bait-trust`, `bait-infl`,
//! `bait-adapt`, `transparent-assertive`; [`bait`]), the Stackelberg baselines
//! (`stackelberg`, `belief-entropy-stackelberg`; [`stackelberg`]) and the registry
//! [`ControllerKind`] of every controller selectable by name (SPEC §6).

pub mod bait;
mod simple;
pub mod stackelberg;

pub use bait::{AdaptArbiter, Bait, BaitMode};
pub use simple::{KeepLane, ScriptedMerge};
pub use stackelberg::{Stackelberg, YieldBelief};

use crate::filter::Posterior;
use crate::plan::PlanDiagnostics;
use crate::sim::{Control, EpisodeOutcome, JointState};
use crate::validate::{Checker, ConfigError};
use serde::{Deserialize, Serialize};

/// What a controller sees when it must act.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Episode index within the trial (0-based).
    pub episode: usize,
    /// Step index within the episode (0-based).
    pub step: usize,
    /// Current physical state s^t.
    pub state: &'a JointState,
    /// The robot's previous action a_R^{t−1} (zero at the start of an episode).
    pub robot_prev: Control,
    /// The hierarchical filter's posterior after the last observed transition.
    pub posterior: &'a Posterior,
    /// Whether I_int holds in the current state.
    pub interacting: bool,
}

/// A robot policy driven step by step by the episode runner.
pub trait Controller: Send {
    /// Chooses the robot action a_R^t.
    fn act(&mut self, obs: &Observation<'_>) -> Control;

    /// The robot's planned actions from the current step on (first = the action just taken),
    /// used to predict the human; empty for a controller without a plan (the runner then
    /// holds the last action).
    fn plan(&self) -> &[Control] {
        &[]
    }

    /// Hears the outcome of the episode that just ended.
    fn end_episode(&mut self, outcome: &EpisodeOutcome, posterior: &Posterior) {
        let _ = (outcome, posterior);
    }

    /// The influence/trust arbitration β in force (None for controllers without one).
    fn beta(&self) -> Option<f64> {
        None
    }

    /// Called before the first step of every episode (the physical state has reset). The
    /// planning controllers forget their warm start here; they also do so on their own when
    /// they see `Observation::step == 0`, so calling it is optional.
    fn begin_episode(&mut self) {}

    /// Called when the loop re-anchors the open episode at an observed state after losing
    /// it for a while ([`crate::session::Session::resync`]), before `act` is asked again for
    /// the same step: the next observation is not one Δt after the last one, so a controller
    /// that learns from successive states (belief-entropy-stackelberg's b_y, eq.
    /// belief_proxy) forgets the last one, as the filter hears nothing of the gap. The warm
    /// starts are kept.
    fn resync(&mut self) {}

    /// Per-step diagnostics of the last plan (named cost breakdown, gate statistics); None
    /// for controllers without a planner.
    fn diagnostics(&self) -> Option<&PlanDiagnostics> {
        None
    }
}

/// Generates the forwarding impl of [`Controller`] for a pointer type to a controller.
macro_rules! forward_controller {
    ($ty:ty) => {
        impl<C: Controller + ?Sized> Controller for $ty {
            fn act(&mut self, obs: &Observation<'_>) -> Control {
                (**self).act(obs)
            }
            fn plan(&self) -> &[Control] {
                (**self).plan()
            }
            fn end_episode(&mut self, outcome: &EpisodeOutcome, posterior: &Posterior) {
                (**self).end_episode(outcome, posterior)
            }
            fn beta(&self) -> Option<f64> {
                (**self).beta()
            }
            fn begin_episode(&mut self) {
                (**self).begin_episode()
            }
            fn resync(&mut self) {
                (**self).resync()
            }
            fn diagnostics(&self) -> Option<&PlanDiagnostics> {
                (**self).diagnostics()
            }
        }
    };
}

// A boxed controller (what `ControllerKind::build` returns) and a borrowed one (a driver
// that keeps ownership) are controllers too, so `Session` takes either.
forward_controller!(Box<C>);
forward_controller!(&mut C);

/// Every controller selectable by `--controller NAME`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Stays in its lane, never merges.
    KeepLane,
    /// A fixed, predictable merge manoeuvre (the "static" policy of hypothesis H1).
    ScriptedMerge,
    /// BAIT with β = 0 (pure trust, eq. cost_tran).
    BaitTrust,
    /// BAIT with β = 1 (pure influence, eq. cost_infl).
    BaitInfl,
    /// BAIT with β switched between episodes by the success / belief arbiter.
    BaitAdapt,
    /// Ablation: BAIT with the belief cost w_e·H(φ̂)² + w_d·φ̂².
    TransparentAssertive,
    /// MPPI against a stationary best-responding human, task cost only.
    Stackelberg,
    /// `stackelberg` plus the belief-entropy reward on the geometric yield belief.
    BeliefEntropyStackelberg,
}

impl ControllerKind {
    /// Every controller, in report order.
    pub const ALL: &'static [ControllerKind] = &[
        ControllerKind::KeepLane,
        ControllerKind::ScriptedMerge,
        ControllerKind::BaitTrust,
        ControllerKind::BaitInfl,
        ControllerKind::BaitAdapt,
        ControllerKind::TransparentAssertive,
        ControllerKind::Stackelberg,
        ControllerKind::BeliefEntropyStackelberg,
    ];

    /// The command-line name.
    pub const fn name(self) -> &'static str {
        match self {
            ControllerKind::KeepLane => "keep-lane",
            ControllerKind::ScriptedMerge => "scripted-merge",
            ControllerKind::BaitTrust => "bait-trust",
            ControllerKind::BaitInfl => "bait-infl",
            ControllerKind::BaitAdapt => "bait-adapt",
            ControllerKind::TransparentAssertive => "transparent-assertive",
            ControllerKind::Stackelberg => "stackelberg",
            ControllerKind::BeliefEntropyStackelberg => "belief-entropy-stackelberg",
        }
    }

    /// Parses a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.name() == name)
    }

    /// A stable small integer for seeding this controller's random streams.
    pub fn stream_id(self) -> u64 {
        Self::ALL.iter().position(|&k| k == self).unwrap_or(0) as u64 + 1
    }

    /// Builds the controller for one trial; `rng` is its own random stream
    /// (see [`crate::rng::stream`] with [`crate::rng::Purpose::Controller`]).
    pub fn build(
        self,
        cfg: &crate::config::Config,
        rng: crate::rng::StreamRng,
    ) -> Box<dyn Controller + Sync> {
        match self {
            ControllerKind::KeepLane => Box::new(KeepLane::new(&cfg.controllers.keep_lane, &cfg.world)),
            ControllerKind::ScriptedMerge => {
                Box::new(ScriptedMerge::new(&cfg.controllers.scripted_merge, &cfg.world))
            }
            ControllerKind::BaitTrust => Box::new(Bait::new(BaitMode::Trust, cfg, rng)),
            ControllerKind::BaitInfl => Box::new(Bait::new(BaitMode::Influence, cfg, rng)),
            ControllerKind::BaitAdapt => Box::new(Bait::new(BaitMode::Adapt, cfg, rng)),
            ControllerKind::TransparentAssertive => {
                Box::new(Bait::new(BaitMode::TransparentAssertive, cfg, rng))
            }
            ControllerKind::Stackelberg => Box::new(Stackelberg::new(cfg, false, rng)),
            ControllerKind::BeliefEntropyStackelberg => Box::new(Stackelberg::new(cfg, true, rng)),
        }
    }
}

/// Settings of `keep-lane`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KeepLaneConfig {
    /// Cruise speed (m/s).
    pub speed: f64,
    /// Proportional gain on the lateral error (rad/m).
    pub k_lateral: f64,
    /// Proportional gain on the heading (rad/rad).
    pub k_heading: f64,
    /// Proportional gain on the speed error (1/s).
    pub k_speed: f64,
}

impl Default for KeepLaneConfig {
    fn default() -> Self {
        Self {
            speed: 1.5,
            k_lateral: 0.05,
            k_heading: 1.0,
            k_speed: 1.0,
        }
    }
}

impl KeepLaneConfig {
    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        c.non_negative("speed", self.speed)?;
        c.non_negative("k_lateral", self.k_lateral)?;
        c.non_negative("k_heading", self.k_heading)?;
        c.non_negative("k_speed", self.k_speed)
    }
}

/// Settings of `scripted-merge`: lane keeping toward the human's lane from a fixed step on,
/// with a fixed gap-acceptance rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScriptedMergeConfig {
    /// Step at which the merge starts.
    pub start_step: usize,
    /// Gap acceptance: until its centre is inside the human's lane, the robot heads for that
    /// lane only while its rear bumper is at least this far (m) ahead of the human's front
    /// bumper, and back to its own lane otherwise.
    pub min_gap: f64,
    /// Tracking gains and cruise speed used before and during the merge.
    pub tracking: KeepLaneConfig,
}

impl Default for ScriptedMergeConfig {
    fn default() -> Self {
        Self {
            start_step: 10,
            min_gap: 3.0,
            tracking: KeepLaneConfig::default(),
        }
    }
}

/// The longest `controllers.bait_adapt.window` (episodes): a sanity bound (the paper: 5);
/// the arbiter keeps a buffer of that many episodes.
pub const MAX_ADAPT_WINDOW: usize = 10_000;

/// Settings of the `bait-adapt` arbiter (paper §V-B, Baselines).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaitAdaptConfig {
    /// Sliding window of episodes for the merge success rate *\[paper: 5\]*.
    pub window: usize,
    /// Switch to influence when the success rate is below this *\[paper: 0.6\]*.
    pub min_success_rate: f64,
    /// Switch to influence when φ̂ at the end of an episode exceeds this *\[paper: 0.7\]*.
    pub phi_threshold: f64,
    /// β at the start of a trial *\[paper: 0, trust\]*.
    pub initial_beta: f64,
}

impl Default for BaitAdaptConfig {
    fn default() -> Self {
        Self {
            window: 5,
            min_success_rate: 0.6,
            phi_threshold: 0.7,
            initial_beta: 0.0,
        }
    }
}

impl BaitAdaptConfig {
    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        c.count_in("window", self.window, 1, MAX_ADAPT_WINDOW)?;
        c.in_range("min_success_rate", self.min_success_rate, 0.0, 1.0)?;
        c.in_range("phi_threshold", self.phi_threshold, 0.0, 1.0)?;
        c.in_range("initial_beta", self.initial_beta, 0.0, 1.0)
    }
}

/// Settings of the Stackelberg baselines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StackelbergConfig {
    /// The best responder's fixed weights are z_tgt(phi) *[SPEC §6: 0.5]*.
    pub phi: f64,
    /// b_y at the start of a trial (belief-entropy variant) *[SPEC §4: 0.5]*.
    pub initial_yield_belief: f64,
}

impl Default for StackelbergConfig {
    fn default() -> Self {
        Self {
            phi: 0.5,
            initial_yield_belief: 0.5,
        }
    }
}

impl StackelbergConfig {
    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        c.in_range("phi", self.phi, 0.0, 1.0)?;
        c.in_range("initial_yield_belief", self.initial_yield_belief, 0.0, 1.0)
    }
}

/// Controller-specific settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ControllersConfig {
    /// `keep-lane`.
    pub keep_lane: KeepLaneConfig,
    /// `scripted-merge`.
    pub scripted_merge: ScriptedMergeConfig,
    /// `bait-adapt`.
    pub bait_adapt: BaitAdaptConfig,
    /// `stackelberg` and `belief-entropy-stackelberg`.
    pub stackelberg: StackelbergConfig,
}

impl ControllersConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.keep_lane.validate("controllers.keep_lane")?;
        Checker::new("controllers.scripted_merge").finite("min_gap", self.scripted_merge.min_gap)?;
        self.scripted_merge
            .tracking
            .validate("controllers.scripted_merge.tracking")?;
        self.bait_adapt.validate("controllers.bait_adapt")?;
        self.stackelberg.validate("controllers.stackelberg")
    }
}
