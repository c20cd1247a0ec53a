//! The belief-aware MPPI planner (paper §IV-B, SPEC §5).
//!
//! The planner is split the way Nav2's MPPI controller is, with the algorithm separate from
//! the data it works on:
//!
//! - [`surrogate`]: the deterministic surrogate that rolls the posterior (φ̂, ẑ, b_y) forward
//!   with the physics — expected Boltzmann human action (or a best responder), joint step,
//!   eq. belief_proxy for b_y and φ̂, noise-free eq. z_ou for ẑ;
//! - [`rollout`]: the K × H rollouts as plain structure-of-arrays data;
//! - [`cost`]: separately weighted, named cost terms (task sub-terms, belief terms), the CVaR
//!   gate of eq. task_constraint that *wraps* the task term, and the objective that sums them;
//! - [`mppi`]: the optimiser — sampling around a warm-started nominal, rollouts, weights
//!   exp(−(J − min J)/λ), weighted-mean update — and its per-step [`PlanDiagnostics`];
//! - [`Planner`]: the three bundled, as a controller uses them.
//!
//! Every number is a field of [`PlannerConfig`]; the paper's values are marked *\[paper\]*.

pub mod cost;
pub mod mppi;
pub mod rollout;
pub mod surrogate;

pub use cost::{
    BeliefShape, BeliefSource, BeliefTerm, CostTerm, CvarGate, Objective, RegisterError, Risk, Scores,
    StepView, TaskTerm,
};
pub use mppi::{Mppi, PlanDiagnostics};
pub use rollout::{Rollouts, WorkerTables};
pub use surrogate::{HumanPredictor, Latent, RobotAction, Surrogate, SurrogateBelief, SurrogateState};

use crate::filter::{FilterConfig, Posterior};
use crate::human::HumanModelConfig;
use crate::human::MIN_FEATURE_SCALE;
use crate::sim::WorldConfig;
use crate::sim::{Control, JointState};
use crate::validate::{Checker, ConfigError, ShownNumber};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The most rollout steps K·H that `planner.samples` and `planner.horizon` accept (2⁴⁰, a
/// sanity bound far above any machine's memory: the rollout arrays' lengths must not overflow;
/// the memory check refuses far fewer).
pub const MAX_ROLLOUT_STEPS: usize = 1 << 40;

/// The longest `planner.horizon` (10 000 decision steps, the bound of the filter's window): a
/// sanity bound far beyond any receding horizon, so that a typo is refused by name before the
/// buffers sized by the horizon alone are allocated.
pub const MAX_HORIZON: usize = 10_000;

/// The largest weight of a task sub-term (`planner.task.*`): a sanity bound far above the
/// defaults (at most 100). The CVaR gate squares the per-step task cost (its spread σ), so a
/// weight beyond about 1e150 reads as an infinite risk in every rollout.
pub const MAX_TASK_WEIGHT: f64 = 1e15;

/// The largest ratio of the cars' footprint size (`world.car_length + world.car_width`) to
/// `planner.task.proximity_length`: the proximity barrier is exp(−clearance / length) and two
/// overlapping footprints' clearance is as low as −(length + width), so the barrier stays at
/// most e³⁰⁰ ≈ 2·10¹³⁰, whose square the CVaR gate still reads (the defaults: 12; the default
/// `proximity_length` of 1 m takes the largest cars).
pub const MAX_PROXIMITY_EXPONENT: f64 = 300.0;

/// The two weights (w_e, w_d) of a belief cost: entropy weight and directional weight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeliefWeights {
    /// Entropy weight w_e.
    pub w_e: f64,
    /// Directional weight w_d.
    pub w_d: f64,
}

/// A belief cost's weights as a file gives them: either key or both, the other from that
/// cost's default (each belief cost has its own, so the type has none).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WeightsPatch {
    w_e: Option<f64>,
    w_d: Option<f64>,
}

/// The largest belief-cost weight (`w_e`, `w_d` of every belief term): a sanity bound far
/// above the paper's (at most 0.9). Each term's entropy and direction factors are at most 1
/// per step, so a rollout's belief cost stays finite; near 1e308 a term overflowed to +∞ in
/// every rollout, and `steps.csv` logged the infinite cost.
pub const MAX_BELIEF_WEIGHT: f64 = 1e6;

impl BeliefWeights {
    /// `self` with the keys `patch` gives.
    fn patched(self, patch: WeightsPatch) -> Self {
        Self {
            w_e: patch.w_e.unwrap_or(self.w_e),
            w_d: patch.w_d.unwrap_or(self.w_d),
        }
    }

    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        c.in_range("w_e", self.w_e, 0.0, MAX_BELIEF_WEIGHT)?;
        c.in_range("w_d", self.w_d, 0.0, MAX_BELIEF_WEIGHT)
    }
}

/// The largest risk aversion `planner.cvar.eta_r`: a sanity bound far above the paper's 1.
/// Near 1e300, μ + η_r σ of finite task costs overflowed, and every rollout was gated.
pub const MAX_ETA_R: f64 = 1e6;

/// The CVaR gate of eq. task_constraint: M·𝟙[μ + η_r·σ > τ].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CvarConfig {
    /// Risk aversion η_r *\[paper: 1.0\]*.
    pub eta_r: f64,
    /// Acceptable per-step task cost τ *\[paper: 2.5\]*.
    pub tau: f64,
    /// Penalty M of a gated rollout *\[paper: 1e9\]*.
    pub penalty: f64,
}

impl Default for CvarConfig {
    fn default() -> Self {
        Self {
            eta_r: 1.0,
            tau: 2.5,
            penalty: 1e9,
        }
    }
}

impl CvarConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("planner.cvar");
        // μ + η_r σ of a finite task cost stays finite (task weights are at most 1e15).
        c.in_range("eta_r", self.eta_r, 0.0, MAX_ETA_R)?;
        c.positive("tau", self.tau)?;
        c.positive("penalty", self.penalty)
    }
}

/// Weights and scales of the task cost c_task *\[ours\]* (SPEC §5).
///
/// Each sub-term is evaluated on the state s^{k+1} reached by a rollout step and the robot
/// action a_R^k. The scale is set against τ = 2.5 of the CVaR gate: a step with overlapping
/// footprints costs ≥ `collision` (100), a step touching the other car ≈ `proximity` (5), so
/// a rollout with either is gated; a normal merging step (lane, heading, effort, speed) costs
/// well below 1 (at most ≈ 0.6 in the robot's own lane). Against the belief cost (O(1) per
/// step inside the interaction zone) the lane term is deliberately moderate — 0.5 per step
/// at the robot's start lane — so that inside the zone the belief term decides how and when
/// the robot approaches, and outside it the task term alone completes the merge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskCostConfig {
    /// Cost of a step whose footprints overlap (oriented-rectangle test).
    pub collision: f64,
    /// Cost of a step whose robot footprint overlaps the worst-case pursuer's: the human
    /// driven straight at full acceleration from the plan's start (0 turns the check off).
    /// The default is the collision cost: a plan that a human who does not slow down would
    /// run into is as unsafe as one that collides with the predicted human (docs/model.md §6).
    pub pursuit: f64,
    /// Weight of the proximity barrier `proximity · exp(−clearance / proximity_length)`.
    pub proximity: f64,
    /// Length scale of the proximity barrier (m).
    pub proximity_length: f64,
    /// Weight of the lane term `lane · ((y_R − y_lane,H) / lane_width)²`.
    pub lane: f64,
    /// Weight of the same lane term on the rollout's end state: a cost-to-go for the lane
    /// deviation left beyond the horizon, outside the CVaR gate. The default 7 is the lane
    /// weight 0.5 times the ≈ 14 steps a full-lane merge takes at the robot's top speed and
    /// the heading scale; without it the 5-step horizon never sees a merge pay off and
    /// `bait-trust` stays in its lane (docs/model.md §7).
    pub lane_terminal: f64,
    /// Weight of the heading term `heading · (θ_R / heading_scale)²`.
    pub heading: f64,
    /// Heading scale (rad).
    pub heading_scale: f64,
    /// Weight of the steering effort `steer_effort · (δ / δ_max)²`.
    pub steer_effort: f64,
    /// Weight of the acceleration effort `accel_effort · (u / u_max)²`.
    pub accel_effort: f64,
    /// Weight of the speed term `speed · ((v_max − v_R) / (v_max − v_min))²`.
    pub speed: f64,
    /// Cost of a step with the robot's centre off the road.
    pub offroad: f64,
}

impl Default for TaskCostConfig {
    fn default() -> Self {
        Self {
            collision: 100.0,
            pursuit: 100.0,
            proximity: 5.0,
            proximity_length: 1.0,
            lane: 0.5,
            lane_terminal: 7.0,
            heading: 0.1,
            heading_scale: 0.5,
            steer_effort: 0.05,
            accel_effort: 0.05,
            speed: 0.2,
            offroad: 20.0,
        }
    }
}

impl TaskCostConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("planner.task");
        let weight = |name: &str, v: f64| c.in_range(name, v, 0.0, MAX_TASK_WEIGHT);
        weight("collision", self.collision)?;
        weight("pursuit", self.pursuit)?;
        weight("proximity", self.proximity)?;
        c.not_below("proximity_length", self.proximity_length, MIN_FEATURE_SCALE)?;
        weight("lane", self.lane)?;
        weight("lane_terminal", self.lane_terminal)?;
        weight("heading", self.heading)?;
        // The heading term is (θ_R / heading_scale)², as the human model's heading feature.
        c.not_below("heading_scale", self.heading_scale, MIN_FEATURE_SCALE)?;
        weight("steer_effort", self.steer_effort)?;
        weight("accel_effort", self.accel_effort)?;
        weight("speed", self.speed)?;
        weight("offroad", self.offroad)
    }

    /// Checks `proximity_length` against the cars' footprint (after both validates): the
    /// barrier of two overlapping footprints must stay finite ([`MAX_PROXIMITY_EXPONENT`]).
    pub fn validate_against(&self, world: &WorldConfig) -> Result<(), ConfigError> {
        let size = world.car_length + world.car_width;
        let min = size / MAX_PROXIMITY_EXPONENT;
        Checker::new("planner.task").require(
            "proximity_length",
            self.proximity_length >= min,
            &format!(
                "must be at least (world.car_length + world.car_width) / {MAX_PROXIMITY_EXPONENT} \
                 = {} m (the barrier exp(−clearance / proximity_length) of overlapping cars \
                 would overflow), got {}",
                ShownNumber(min),
                ShownNumber(self.proximity_length)
            ),
        )
    }
}

/// Parameters of the MPPI planner and its cost terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Sampled sequences K *\[paper: 100\]*.
    pub samples: usize,
    /// Horizon H (steps) *\[paper: 5\]*.
    pub horizon: usize,
    /// Std of the Gaussian perturbation of the steering (rad) *\[ours\]*.
    pub noise_steer: f64,
    /// Std of the Gaussian perturbation of the acceleration (m/s²) *\[ours\]*.
    pub noise_accel: f64,
    /// MPPI temperature λ of the weights exp(−(J − min J)/λ) *\[ours\]*.
    pub temperature: f64,
    /// Sample 0 is the unperturbed warm-started nominal *\[ours\]* (a common MPPI choice: the
    /// previous plan always competes).
    pub keep_nominal_sample: bool,
    /// If the weighted-mean plan is gated while some sample is not, carry out the ungated
    /// sample of lowest cost instead *\[ours\]*.
    pub safe_nominal: bool,
    /// The surrogate moves b_y and φ̂ (eq. belief_proxy) only on steps whose state satisfies
    /// I_int, as the simulated human and the filter's geometric channel do *\[ours\]*.
    pub gate_latent_by_interaction: bool,
    /// How the surrogate moves φ̂ over the horizon: `moments` (the filter's φ kernel and
    /// geometric channel on the posterior's mean and variance) or `moving-average` (eq.
    /// belief_proxy toward y, as b_y) *\[ours; docs/model.md §7.1.3\]*.
    pub surrogate_belief: SurrogateBelief,
    /// Roll the K sequences out in parallel on the rayon pool when K is at least this
    /// (0: always sequentially). Results are identical either way.
    pub parallel_min_samples: usize,
    /// Influence cost weights of eq. cost_infl *\[paper: w_e 0.8, w_d 0.2\]*.
    #[serde(deserialize_with = "influence_weights")]
    pub influence: BeliefWeights,
    /// Trust cost weights of eq. cost_tran *\[paper: w_e 0.9, w_d 0.1\]*.
    #[serde(deserialize_with = "trust_weights")]
    pub trust: BeliefWeights,
    /// Weights of the transparent-assertive ablation w_e·H(φ̂)² + w_d·φ̂² *[ours: the trust
    /// weights, since the ablation only flips the directional regulariser]*.
    #[serde(deserialize_with = "transparent_assertive_weights")]
    pub transparent_assertive: BeliefWeights,
    /// Weights of the Belief-Entropy Stackelberg baseline's belief-entropy reward, eq.
    /// cost_infl's shape read on b_y: w_e(1 − H(b_y))² + w_d·b_y² *\[ours: the influence
    /// weights, the paper's "similar to our influence cost"; w_d = 0 leaves the entropy reward
    /// alone; docs/model.md §7.1.4\]*.
    #[serde(deserialize_with = "belief_entropy_weights")]
    pub belief_entropy: BeliefWeights,
    /// The CVaR gate.
    pub cvar: CvarConfig,
    /// The task cost.
    pub task: TaskCostConfig,
}

crate::over_field_default!(WeightsPatch => BeliefWeights {
    influence_weights = PlannerConfig.influence,
    trust_weights = PlannerConfig.trust,
    transparent_assertive_weights = PlannerConfig.transparent_assertive,
    belief_entropy_weights = PlannerConfig.belief_entropy,
});

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            samples: 100,
            horizon: 5,
            noise_steer: 0.15,
            noise_accel: 0.15,
            temperature: 0.1,
            keep_nominal_sample: true,
            safe_nominal: true,
            gate_latent_by_interaction: true,
            surrogate_belief: SurrogateBelief::Moments,
            parallel_min_samples: 1000,
            influence: BeliefWeights { w_e: 0.8, w_d: 0.2 },
            trust: BeliefWeights { w_e: 0.9, w_d: 0.1 },
            transparent_assertive: BeliefWeights { w_e: 0.9, w_d: 0.1 },
            belief_entropy: BeliefWeights { w_e: 0.8, w_d: 0.2 },
            cvar: CvarConfig::default(),
            task: TaskCostConfig::default(),
        }
    }
}

impl PlannerConfig {
    /// Whether the K rollouts and their scores run on the rayon pool (`parallel_min_samples`).
    pub fn parallel_rollouts(&self) -> bool {
        crate::runs_in_parallel(self.parallel_min_samples, self.samples)
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("planner");
        c.at_least("samples", self.samples, 1)?;
        c.require(
            "samples",
            !self.keep_nominal_sample || self.samples >= 2,
            "must be at least 2 with keep_nominal_sample = true (the one sample would be the \
             nominal itself, so the plan would never move)",
        )?;
        c.count_in("horizon", self.horizon, 1, MAX_HORIZON)?;
        c.product_at_most(
            "horizon",
            "samples × horizon",
            self.samples,
            self.horizon,
            MAX_ROLLOUT_STEPS,
        )?;
        c.non_negative("noise_steer", self.noise_steer)?;
        c.non_negative("noise_accel", self.noise_accel)?;
        c.positive("temperature", self.temperature)?;
        self.influence.validate("planner.influence")?;
        self.trust.validate("planner.trust")?;
        self.transparent_assertive
            .validate("planner.transparent_assertive")?;
        self.belief_entropy.validate("planner.belief_entropy")?;
        self.cvar.validate()?;
        self.task.validate()
    }
}

/// The optimiser, its objective and its surrogate, bundled as a controller uses them.
#[derive(Debug, Clone)]
pub struct Planner {
    /// The MPPI optimiser (owns the rollouts and all scratch space).
    pub mppi: Mppi,
    /// The cost terms.
    pub objective: Objective,
    /// The deterministic surrogate the rollouts follow.
    pub surrogate: Surrogate,
}

impl Planner {
    /// Registers a user's cost term on the objective (see [`CostTerm`]): it is scored on every
    /// rollout step, inside the CVaR gate or not as the term says, and appears by name in the
    /// plan's breakdown. A value that is not finite (NaN, ±∞) counts as +∞: the rollout is
    /// unusable (gated, if the term is in the gate). The name must be new and fit the
    /// breakdown's format ([`Objective::register`]).
    pub fn register_term(&mut self, term: std::sync::Arc<dyn CostTerm>) -> Result<(), RegisterError> {
        self.objective.register(term)?;
        self.mppi.fit_objective(&self.objective);
        Ok(())
    }

    /// A planner for the configured scene with the given human predictor and belief terms.
    pub fn new(
        planner: &PlannerConfig,
        world: &WorldConfig,
        human: &HumanModelConfig,
        filter: &FilterConfig,
        predictor: HumanPredictor,
        belief: Vec<BeliefTerm>,
    ) -> Self {
        let surrogate = Surrogate::new(world, human, filter, planner, predictor);
        let objective = Objective::new(planner, surrogate.world(), belief);
        let mppi = Mppi::new(planner, &surrogate, &objective);
        Self {
            mppi,
            objective,
            surrogate,
        }
    }

    /// Forgets the warm start (call when the physical state resets).
    pub fn reset(&mut self) {
        self.mppi.reset();
    }

    /// One MPPI iteration from the current state, the robot's previous action and the
    /// posterior; returns the first action of the new nominal.
    ///
    /// # Examples
    ///
    /// ```
    /// use bait::filter::Posterior;
    /// use bait::plan::{BeliefTerm, HumanPredictor, Planner};
    /// use bait::rng::{stream, Purpose};
    /// use bait::sim::{Control, World};
    /// use bait::Config;
    ///
    /// let cfg = Config::default();
    /// let mut planner = Planner::new(
    ///     &cfg.planner,
    ///     &cfg.world,
    ///     &cfg.human,
    ///     &cfg.filter,
    ///     HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
    ///     BeliefTerm::arbitrated(&cfg.planner, 1.0), // β = 1: pure influence
    /// );
    /// let posterior = Posterior { phi: 0.8, z: [0.84, 0.6, 1.0, 1.0, 0.1], b_y: 0.8, phi_var: 0.01 };
    /// let state = World::new(&cfg.world).reset();
    /// let mut rng = stream(0, 0, 1, Purpose::Controller);
    /// let a = planner.plan(&state, Control::default(), &posterior, &mut rng);
    /// assert!(a.steer.abs() <= cfg.world.robot.steer_max && a.accel.abs() <= cfg.world.robot.accel_max);
    /// ```
    ///
    /// A state, previous action or posterior that is not finite is not planned from: the call
    /// returns the stop (no steering, the robot's hardest braking), keeps the warm start, draws
    /// nothing from `rng`, and its diagnostics say so ([`Mppi::mark_not_planned`]: every rollout
    /// gated, the fallback flagged, task risk +∞).
    pub fn plan<R: Rng + ?Sized>(
        &mut self,
        state: &JointState,
        robot_prev: Control,
        posterior: &Posterior,
        rng: &mut R,
    ) -> Control {
        let posterior_finite = [posterior.phi, posterior.b_y, posterior.phi_var]
            .iter()
            .chain(&posterior.z)
            .all(|x| x.is_finite());
        if !state.is_finite() || !robot_prev.is_finite() || !posterior_finite {
            self.mppi.mark_not_planned();
            return self.surrogate.world().robot.stop();
        }
        let start = self.surrogate.start(state, robot_prev, posterior);
        self.mppi.optimize(&start, &self.surrogate, &self.objective, rng)
    }
}

/// The named cost breakdown and gate statistics of the plan that produced a step's robot
/// action (per term, the sum over the horizon of the chosen rollout).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CostSummary {
    /// (term name, Σ_k cost) for every term of the objective, in objective order.
    pub terms: Vec<(&'static str, f64)>,
    /// μ + η_r·σ of the task cost of the chosen rollout (eq. task_constraint).
    pub task_risk: f64,
    /// The chosen rollout was gated.
    pub gated: bool,
    /// Fraction of the K sampled rollouts excluded by the CVaR gate.
    pub gated_fraction: f64,
    /// Every rollout was gated, or none had a finite objective, and the least-violating one
    /// was taken (or the call did not plan: [`Planner::plan`]).
    pub fallback: bool,
}

impl CostSummary {
    /// Refills `self` from a plan's diagnostics, reusing its buffer.
    pub fn fill_from(&mut self, diag: &PlanDiagnostics) {
        self.terms.clear();
        self.terms.extend(
            diag.terms()
                .map(|(name, values)| (name, values.iter().sum::<f64>())),
        );
        let risk = diag.risk();
        self.task_risk = risk.value;
        self.gated = risk.gated;
        self.gated_fraction = diag.gated_fraction;
        self.fallback = diag.fallback;
    }
}

impl fmt::Display for CostSummary {
    /// `name=value;…;task_risk=…;gated=0|1;gated_fraction=…;fallback=0|1`, the format of the
    /// `costs` column of `steps.csv`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (name, value) in &self.terms {
            write!(f, "{name}={value:.6};")?;
        }
        write!(
            f,
            "task_risk={:.6};gated={};gated_fraction={:.4};fallback={}",
            self.task_risk,
            u8::from(self.gated),
            self.gated_fraction,
            u8::from(self.fallback)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_values_and_valid() {
        let c = PlannerConfig::default();
        c.validate().unwrap();
        assert_eq!((c.samples, c.horizon), (100, 5));
        assert_eq!((c.influence.w_e, c.influence.w_d), (0.8, 0.2));
        assert_eq!((c.trust.w_e, c.trust.w_d), (0.9, 0.1));
        assert_eq!((c.cvar.eta_r, c.cvar.tau, c.cvar.penalty), (1.0, 2.5, 1e9));
    }

    #[test]
    fn validate_names_the_field() {
        let c = PlannerConfig {
            temperature: 0.0,
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.temperature");
        let c = PlannerConfig {
            task: TaskCostConfig {
                proximity_length: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.task.proximity_length");
        let c = PlannerConfig {
            task: TaskCostConfig {
                pursuit: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.task.pursuit");
        let c = PlannerConfig {
            cvar: CvarConfig {
                tau: f64::NAN,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.cvar.tau");
        let c = PlannerConfig {
            task: TaskCostConfig {
                lane: 1e300,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.task.lane");
        let c = PlannerConfig {
            task: TaskCostConfig {
                heading_scale: 1e-200,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.task.heading_scale");
        let short = TaskCostConfig {
            proximity_length: 0.01,
            ..Default::default()
        };
        short.validate().unwrap();
        let err = short.validate_against(&WorldConfig::default()).unwrap_err();
        assert_eq!(err.field, "planner.task.proximity_length");
        TaskCostConfig::default()
            .validate_against(&WorldConfig::default())
            .unwrap();
        let c = PlannerConfig {
            trust: BeliefWeights { w_e: 0.9, w_d: -0.1 },
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "planner.trust.w_d");
    }
}
