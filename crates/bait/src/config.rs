//! Typed configuration for every component, with the paper's defaults.
//!
//! One struct per component; [`Config`] gathers them and is what a TOML file holds
//! (`bait config` prints the defaults). Every struct rejects unknown keys, and
//! [`Config::validate`] names the offending field (`planner.samples`, …) for any value that is
//! out of range or not finite. Numbers marked *\[paper\]* are the paper's §V values; the rest are
//! the choices documented in `docs/model.md`.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A configuration value that is out of range; `field` is its dotted TOML path.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// Dotted path of the offending field, e.g. `filter.n_phi`.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid value for `{}`: {}", self.field, self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Collects range checks for one struct under a dotted prefix.
pub(crate) struct Checker<'a> {
    prefix: &'a str,
}

impl<'a> Checker<'a> {
    pub(crate) fn new(prefix: &'a str) -> Self {
        Self { prefix }
    }

    fn err(&self, name: &str, message: impl Into<String>) -> ConfigError {
        ConfigError {
            field: format!("{}.{}", self.prefix, name),
            message: message.into(),
        }
    }

    /// A finite number.
    pub(crate) fn finite(&self, name: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.err(name, format!("must be a finite number, got {v}")))
        }
    }

    /// A finite number strictly greater than zero.
    pub(crate) fn positive(&self, name: &str, v: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.err(name, format!("must be > 0, got {v}")))
        }
    }

    /// A finite number greater than or equal to zero.
    pub(crate) fn non_negative(&self, name: &str, v: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(name, format!("must be >= 0, got {v}")))
        }
    }

    /// A finite number in the closed interval `[lo, hi]`.
    pub(crate) fn in_range(&self, name: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.err(name, format!("must lie in [{lo}, {hi}], got {v}")))
        }
    }

    /// A finite number in the half-open interval `(lo, hi]`.
    pub(crate) fn in_open_closed(&self, name: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        self.finite(name, v)?;
        if v > lo && v <= hi {
            Ok(())
        } else {
            Err(self.err(name, format!("must lie in ({lo}, {hi}], got {v}")))
        }
    }

    /// A count of at least `min`.
    pub(crate) fn at_least(&self, name: &str, v: usize, min: usize) -> Result<(), ConfigError> {
        if v >= min {
            Ok(())
        } else {
            Err(self.err(name, format!("must be at least {min}, got {v}")))
        }
    }

    /// `lo < hi` for a pair of fields.
    pub(crate) fn ordered(&self, lo_name: &str, lo: f64, hi_name: &str, hi: f64) -> Result<(), ConfigError> {
        if lo < hi {
            Ok(())
        } else {
            Err(self.err(
                hi_name,
                format!("must be greater than `{lo_name}` ({lo}), got {hi}"),
            ))
        }
    }

    /// A non-empty list of finite numbers.
    pub(crate) fn finite_list(&self, name: &str, v: &[f64]) -> Result<(), ConfigError> {
        if v.is_empty() {
            return Err(self.err(name, "must not be empty"));
        }
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(self.err(&format!("{name}[{i}]"), format!("must be finite, got {x}")));
            }
        }
        Ok(())
    }

    /// An arbitrary condition.
    pub(crate) fn require(&self, name: &str, ok: bool, message: &str) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(self.err(name, message))
        }
    }
}

/// Trials, episodes, steps and the master seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Independent trials (simulated subjects) *\[paper: 30\]*.
    pub trials: usize,
    /// Consecutive episodes per trial *\[paper: 20\]*.
    pub episodes: usize,
    /// Decision steps per episode *\[paper: 75\]*.
    pub steps: usize,
    /// Master seed; every random stream is derived from it.
    pub seed: u64,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Self {
            trials: 30,
            episodes: 20,
            steps: 75,
            seed: 0,
        }
    }
}

impl ExperimentConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("experiment");
        c.at_least("trials", self.trials, 1)?;
        c.at_least("episodes", self.episodes, 1)?;
        c.at_least("steps", self.steps, 1)
    }
}

/// One car: start pose, speed limits and control bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarConfig {
    /// Start x (m).
    pub x0: f64,
    /// Start y (m).
    pub y0: f64,
    /// Start heading (rad).
    pub theta0: f64,
    /// Start speed (m/s).
    pub v0: f64,
    /// Minimum speed (m/s).
    pub v_min: f64,
    /// Maximum speed (m/s).
    pub v_max: f64,
    /// Steering bound |δ| ≤ steer_max (rad).
    pub steer_max: f64,
    /// Acceleration bound |u| ≤ accel_max (m/s²).
    pub accel_max: f64,
}

impl CarConfig {
    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        c.finite("x0", self.x0)?;
        c.finite("y0", self.y0)?;
        c.in_range("theta0", self.theta0, -std::f64::consts::PI, std::f64::consts::PI)?;
        c.non_negative("v_min", self.v_min)?;
        c.finite("v_max", self.v_max)?;
        c.ordered("v_min", self.v_min, "v_max", self.v_max)?;
        c.in_range("v0", self.v0, self.v_min, self.v_max)?;
        c.in_open_closed("steer_max", self.steer_max, 0.0, 1.5)?;
        c.positive("accel_max", self.accel_max)
    }
}

/// The two-lane merge scene (SPEC §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    /// Decision step Δt (s) *\[paper: 1\]*.
    pub dt: f64,
    /// Physics sub-steps per decision step (1 = integrate at Δt).
    pub sim_substeps: usize,
    /// Lane width (m).
    pub lane_width: f64,
    /// Centre of the human's lane (m).
    pub human_lane_y: f64,
    /// Centre of the robot's start lane (m).
    pub robot_lane_y: f64,
    /// Lower road edge (m).
    pub road_y_min: f64,
    /// Upper road edge (m).
    pub road_y_max: f64,
    /// Car footprint length (m), both cars.
    pub car_length: f64,
    /// Car footprint width (m), both cars.
    pub car_width: f64,
    /// Constant friction deceleration (m/s²) of CARLO.
    pub friction: f64,
    /// Interaction-zone radius d_interact (m) *\[paper: 25\]*.
    pub d_interact: f64,
    /// Lane progress charged for a step off the road.
    pub offroad_penalty: f64,
    /// Lane progress charged for a collision.
    pub collision_penalty: f64,
    /// Merge success: |y_R − human lane| at most this (m).
    pub merge_lateral_tol: f64,
    /// Merge success: |θ_R| at most this (rad).
    pub merge_heading_tol: f64,
    /// The robot car.
    pub robot: CarConfig,
    /// The human car.
    pub human: CarConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            dt: 1.0,
            sim_substeps: 1,
            lane_width: 10.0,
            human_lane_y: 0.0,
            robot_lane_y: 10.0,
            road_y_min: -5.0,
            road_y_max: 15.0,
            car_length: 8.0,
            car_width: 4.0,
            friction: 0.06,
            d_interact: 25.0,
            offroad_penalty: 10.0,
            collision_penalty: 100.0,
            merge_lateral_tol: 2.5,
            merge_heading_tol: 0.15,
            robot: CarConfig {
                x0: 13.0,
                y0: 10.0,
                theta0: 0.0,
                v0: 1.5,
                v_min: 0.75,
                v_max: 1.5,
                steer_max: 0.5,
                accel_max: 0.5,
            },
            human: CarConfig {
                x0: 0.0,
                y0: 0.0,
                theta0: 0.0,
                v0: 1.5,
                v_min: 0.0,
                v_max: 1.75,
                steer_max: 0.5,
                accel_max: 0.5,
            },
        }
    }
}

impl WorldConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("world");
        c.positive("dt", self.dt)?;
        c.at_least("sim_substeps", self.sim_substeps, 1)?;
        c.positive("lane_width", self.lane_width)?;
        c.finite("human_lane_y", self.human_lane_y)?;
        c.finite("robot_lane_y", self.robot_lane_y)?;
        c.finite("road_y_min", self.road_y_min)?;
        c.finite("road_y_max", self.road_y_max)?;
        c.ordered("road_y_min", self.road_y_min, "road_y_max", self.road_y_max)?;
        c.positive("car_length", self.car_length)?;
        c.positive("car_width", self.car_width)?;
        c.non_negative("friction", self.friction)?;
        c.positive("d_interact", self.d_interact)?;
        c.non_negative("offroad_penalty", self.offroad_penalty)?;
        c.non_negative("collision_penalty", self.collision_penalty)?;
        c.positive("merge_lateral_tol", self.merge_lateral_tol)?;
        c.positive("merge_heading_tol", self.merge_heading_tol)?;
        self.robot.validate("world.robot")?;
        self.human.validate("world.human")
    }
}

/// The human model the robot believes (SPEC §2), shared by the filter, the planner's
/// surrogate and — for its structural parts — the simulated human.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HumanModelConfig {
    /// Rationality η of eq. boltzmann_policy as the robot models it.
    pub eta: f64,
    /// Acceleration values of the action grid (m/s²).
    pub accel_grid: Vec<f64>,
    /// Steering values of the action grid (rad).
    pub steer_grid: Vec<f64>,
    /// Aggressive prototype (z_progress, z_safety).
    pub z_aggr: [f64; 2],
    /// Conservative prototype (z_progress, z_safety).
    pub z_cons: [f64; 2],
    /// Fixed weights of the lane, heading and steering features.
    pub z_fixed: [f64; 3],
    /// Length scale ℓ of the safety barrier exp(−gap/ℓ) (m).
    pub safety_length: f64,
    /// Extra lateral clearance beyond the car width under which footprints "overlap" (m).
    pub safety_lateral_margin: f64,
    /// Weight of the far-field safety term when the footprints do not overlap laterally.
    pub safety_far_weight: f64,
    /// Length scale of the far-field safety term (m).
    pub safety_far_length: f64,
    /// Height of the collision barrier: added to the safety feature in proportion to how far
    /// the gap is below `safety_min_gap` (full height when the next footprints overlap).
    pub safety_collision: f64,
    /// Bumper-to-bumper gap (m) below which the collision barrier rises (must be > 0).
    pub safety_min_gap: f64,
    /// Heading scale of the heading feature (rad).
    pub heading_scale: f64,
    /// Lateral-gap midpoint g₀ of the yield target (m).
    pub yield_gap0: f64,
    /// Gap gain k_g of the yield target (1/m).
    pub yield_k_gap: f64,
    /// Gap-rate gain k_c of the yield target (s/m).
    pub yield_k_rate: f64,
    /// Lead gain k_r of the yield target (1/m; 0 leaves the robot's longitudinal lead out).
    pub yield_k_lead: f64,
    /// Lead midpoint r₀ of the yield target (m, robot centre ahead of the human's).
    pub yield_lead0: f64,
    /// Smoothing rate α_φ of eq. belief_proxy *\[paper: 0.25\]*.
    pub alpha_phi: f64,
    /// Mean-reversion rate α_ou of eq. z_ou *\[paper: 0.5\]*.
    pub alpha_ou: f64,
    /// OU noise σ_z of eq. z_ou *\[paper: 0.1\]*.
    pub sigma_z: f64,
}

impl Default for HumanModelConfig {
    fn default() -> Self {
        Self {
            eta: 10.0,
            accel_grid: vec![-0.5, -0.25, 0.0, 0.25, 0.5],
            steer_grid: vec![-0.1, 0.0, 0.1],
            z_aggr: [1.0, 0.5],
            z_cons: [0.2, 1.0],
            z_fixed: [1.0, 1.0, 0.1],
            safety_length: 2.0,
            safety_lateral_margin: 1.0,
            safety_far_weight: 0.05,
            safety_far_length: 10.0,
            safety_collision: 5.0,
            safety_min_gap: 1.0,
            heading_scale: 0.1,
            yield_gap0: -5.0,
            yield_k_gap: 0.2,
            yield_k_rate: 3.0,
            yield_k_lead: 0.0,
            yield_lead0: 13.0,
            alpha_phi: 0.25,
            alpha_ou: 0.5,
            sigma_z: 0.1,
        }
    }
}

impl HumanModelConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("human");
        c.non_negative("eta", self.eta)?;
        c.finite_list("accel_grid", &self.accel_grid)?;
        c.finite_list("steer_grid", &self.steer_grid)?;
        for (i, v) in self.z_aggr.iter().enumerate() {
            c.finite(&format!("z_aggr[{i}]"), *v)?;
        }
        for (i, v) in self.z_cons.iter().enumerate() {
            c.finite(&format!("z_cons[{i}]"), *v)?;
        }
        for (i, v) in self.z_fixed.iter().enumerate() {
            c.non_negative(&format!("z_fixed[{i}]"), *v)?;
        }
        c.positive("safety_length", self.safety_length)?;
        c.non_negative("safety_lateral_margin", self.safety_lateral_margin)?;
        c.non_negative("safety_far_weight", self.safety_far_weight)?;
        c.positive("safety_far_length", self.safety_far_length)?;
        c.non_negative("safety_collision", self.safety_collision)?;
        c.positive("safety_min_gap", self.safety_min_gap)?;
        c.positive("heading_scale", self.heading_scale)?;
        c.finite("yield_gap0", self.yield_gap0)?;
        c.finite("yield_k_gap", self.yield_k_gap)?;
        c.finite("yield_k_rate", self.yield_k_rate)?;
        c.finite("yield_k_lead", self.yield_k_lead)?;
        c.finite("yield_lead0", self.yield_lead0)?;
        c.in_open_closed("alpha_phi", self.alpha_phi, 0.0, 1.0)?;
        c.in_open_closed("alpha_ou", self.alpha_ou, 0.0, 1.0)?;
        c.non_negative("sigma_z", self.sigma_z)
    }

    /// Number of actions A of the grid.
    pub fn n_actions(&self) -> usize {
        self.accel_grid.len() * self.steer_grid.len()
    }
}

/// The simulated ("ground-truth") human's own parameters (SPEC §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulatedHumanConfig {
    /// The simulated human's own rationality η.
    pub eta: f64,
    /// Std of the perception noise added to the yield target.
    pub perception_noise: f64,
    /// Beta(a, b) of the initial φ^GT of a trial.
    pub phi0_beta: [f64; 2],
    /// Cautious bias starts above this belief entropy (bits) *\[paper: 0.75\]*.
    pub cautious_entropy: f64,
    /// Aggressive spike: belief entropy below this (bits) *\[paper: 0.70\]* …
    pub spike_entropy: f64,
    /// … on each of this many consecutive steps *\[paper: 6\]*.
    pub spike_window: usize,
    /// Rate at which the slow cross-episode belief moves, once per episode, toward the
    /// episode's mean perceived yield (see docs/model.md).
    pub slow_belief_rate: f64,
    /// Weight of the slow belief in φ^GT = (1 − w)·φ_fast + w·φ_slow (0 disables the memory).
    pub slow_belief_weight: f64,
    /// The simulated human's own smoothing rate α_φ of its fast belief (eq. belief_proxy);
    /// unset, it is the modelled human's `human.alpha_phi`. Set it to test a human whose
    /// belief moves at another rate than the robot's filter assumes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha_phi: Option<f64>,
}

impl Default for SimulatedHumanConfig {
    fn default() -> Self {
        Self {
            eta: 10.0,
            perception_noise: 0.05,
            phi0_beta: [2.0, 2.0],
            cautious_entropy: 0.75,
            spike_entropy: 0.70,
            spike_window: 6,
            slow_belief_rate: 0.3,
            slow_belief_weight: 0.5,
            alpha_phi: None,
        }
    }
}

impl SimulatedHumanConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("simulated_human");
        c.non_negative("eta", self.eta)?;
        c.non_negative("perception_noise", self.perception_noise)?;
        c.positive("phi0_beta[0]", self.phi0_beta[0])?;
        c.positive("phi0_beta[1]", self.phi0_beta[1])?;
        c.in_range("cautious_entropy", self.cautious_entropy, 0.0, 1.0)?;
        c.require(
            "cautious_entropy",
            self.cautious_entropy < 1.0,
            "must be below 1 bit (the smoothstep spans [cautious_entropy, 1])",
        )?;
        c.in_range("spike_entropy", self.spike_entropy, 0.0, 1.0)?;
        c.at_least("spike_window", self.spike_window, 1)?;
        c.in_range("slow_belief_rate", self.slow_belief_rate, 0.0, 1.0)?;
        c.in_range("slow_belief_weight", self.slow_belief_weight, 0.0, 1.0)?;
        match self.alpha_phi {
            Some(a) => c.in_open_closed("alpha_phi", a, 0.0, 1.0),
            None => Ok(()),
        }
    }
}

/// Every parameter of an experiment; what a `--config` TOML file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Trials, episodes, steps, seed.
    pub experiment: ExperimentConfig,
    /// Scene and physics.
    pub world: WorldConfig,
    /// The human model the robot believes.
    pub human: HumanModelConfig,
    /// The simulated human.
    pub simulated_human: SimulatedHumanConfig,
    /// The hierarchical particle filter.
    pub filter: crate::filter::FilterConfig,
    /// The MPPI planner and its cost terms.
    pub planner: crate::plan::PlannerConfig,
    /// Controller-specific settings.
    pub controllers: crate::control::ControllersConfig,
}

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The TOML did not parse or named an unknown key.
    #[error("{0}")]
    Parse(String),
    /// A value is out of range.
    #[error("{0}")]
    Invalid(#[from] ConfigError),
}

impl Config {
    /// Parses a TOML document (missing keys take their defaults) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, LoadError> {
        let de = toml::de::Deserializer::parse(text).map_err(|e| LoadError::Parse(e.to_string()))?;
        let config: Config = serde_path_to_error::deserialize(de)
            .map_err(|e| LoadError::Parse(format!("at `{}`: {}", e.path(), e.inner())))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as a TOML document.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a Config always serialises to TOML")
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.experiment.validate()?;
        self.world.validate()?;
        self.human.validate()?;
        self.simulated_human.validate()?;
        self.filter.validate()?;
        self.planner.validate()?;
        self.controllers.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = Config::default();
        c.validate().unwrap();
        let back = Config::from_toml_str(&c.to_toml_string()).unwrap();
        assert_eq!(c, back);
    }

    #[test]
    fn unknown_key_is_rejected_by_name() {
        let err = Config::from_toml_str("[filter]\nn_phii = 3\n").unwrap_err();
        assert!(err.to_string().contains("`filter.n_phii`"), "{err}");
    }

    #[test]
    fn out_of_range_value_names_its_field() {
        let err = Config::from_toml_str("[human]\nalpha_phi = 1.5\n").unwrap_err();
        assert!(err.to_string().contains("human.alpha_phi"), "{err}");
        let err = Config::from_toml_str("[world]\ndt = nan\n").unwrap_err();
        assert!(err.to_string().contains("world.dt"), "{err}");
        let err = Config::from_toml_str("[experiment]\ntrials = -3\n").unwrap_err();
        assert!(err.to_string().contains("trials"), "{err}");
    }
}
