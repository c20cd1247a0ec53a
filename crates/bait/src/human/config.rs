//! Settings of the human model the robot believes (SPEC §2) and of the simulated human
//! (SPEC §3).

use crate::sim::MAX_STEER;
use crate::validate::{Checker, ConfigError, ShownNumber};
use serde::{Deserialize, Serialize};

/// The smallest length or angle scale a feature divides by (m or rad): below it a feature
/// table times η can overflow.
pub const MIN_FEATURE_SCALE: f64 = 1e-3;

/// The most grid actions A (`accel_grid` × `steer_grid`) a human model accepts: a sanity bound
/// (the paper: 15), since every step evaluates A feature rows for each particle and window step.
pub const MAX_ACTIONS: usize = 10_000;

/// The largest magnitude of a strategy weight (`z_aggr`, `z_cons`) and of the noise on the
/// strategy (`human.sigma_z`, `filter.z_prior_std`): a sanity bound far above the paper's
/// O(1) weights. Table I squares the z error twice (z MSE and its spread), so weights
/// beyond about 1e75 overflow its statistics.
pub const MAX_Z_WEIGHT: f64 = 1e6;

/// The largest weight inside a feature (`safety_far_weight`, `safety_collision`): a sanity
/// bound far above the paper's (0.05, 5). Near 1e307 the safety feature times η overflowed,
/// so every feature table was infinite and every run stopped at its first step.
pub const MAX_FEATURE_WEIGHT: f64 = 1e6;

/// The largest rationality η (`human.eta`, `simulated_human.eta`): a sanity bound far above
/// the paper's 10. With it, η times a weight times a feature stays finite for every weight
/// the bounds above allow; near 1e303 the logits overflowed and every run stopped at its first
/// step.
pub const MAX_ETA: f64 = 1e6;

/// The largest magnitude of a yield-target gain (`yield_k_gap`, `yield_k_rate`,
/// `yield_k_lead`, per m or s/m) — the paper's are O(1) — and of its midpoints (`yield_gap0`,
/// `yield_lead0`), which are positions ([`crate::sim::JointState::MAX_POSITION`]). Within them
/// the target's logit is finite; two opposite infinities in it made the target NaN.
pub const MAX_YIELD_GAIN: f64 = 1e6;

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
    #[serde(deserialize_with = "crate::config::exact_array")]
    pub z_aggr: [f64; 2],
    /// Conservative prototype (z_progress, z_safety).
    #[serde(deserialize_with = "crate::config::exact_array")]
    pub z_cons: [f64; 2],
    /// Fixed weights of the lane, heading and steering features.
    #[serde(deserialize_with = "crate::config::exact_array")]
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
    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("human");
        c.in_range("eta", self.eta, 0.0, MAX_ETA)?;
        c.finite_list("accel_grid", &self.accel_grid)?;
        c.finite_list("steer_grid", &self.steer_grid)?;
        // The steering feature is (δ/δ_max)² of the grid's own δ (unclipped).
        c.in_range_each("steer_grid", &self.steer_grid, -MAX_STEER, MAX_STEER)?;
        c.require(
            "steer_grid",
            self.n_actions() <= MAX_ACTIONS,
            &format!(
                "the action grid (accel_grid × steer_grid) has {} × {} actions; at most {MAX_ACTIONS}",
                self.accel_grid.len(),
                self.steer_grid.len()
            ),
        )?;
        c.in_range_each("z_aggr", &self.z_aggr, -MAX_Z_WEIGHT, MAX_Z_WEIGHT)?;
        c.in_range_each("z_cons", &self.z_cons, -MAX_Z_WEIGHT, MAX_Z_WEIGHT)?;
        for (i, v) in self.z_fixed.iter().enumerate() {
            c.in_range(&format!("z_fixed[{i}]"), *v, 0.0, MAX_Z_WEIGHT)?;
        }
        c.not_below("safety_length", self.safety_length, MIN_FEATURE_SCALE)?;
        c.non_negative("safety_lateral_margin", self.safety_lateral_margin)?;
        c.in_range(
            "safety_far_weight",
            self.safety_far_weight,
            0.0,
            MAX_FEATURE_WEIGHT,
        )?;
        c.not_below("safety_far_length", self.safety_far_length, MIN_FEATURE_SCALE)?;
        c.in_range("safety_collision", self.safety_collision, 0.0, MAX_FEATURE_WEIGHT)?;
        c.not_below("safety_min_gap", self.safety_min_gap, MIN_FEATURE_SCALE)?;
        c.not_below("heading_scale", self.heading_scale, MIN_FEATURE_SCALE)?;
        let far = crate::sim::JointState::MAX_POSITION;
        c.in_range("yield_gap0", self.yield_gap0, -far, far)?;
        c.in_range("yield_k_gap", self.yield_k_gap, -MAX_YIELD_GAIN, MAX_YIELD_GAIN)?;
        c.in_range("yield_k_rate", self.yield_k_rate, -MAX_YIELD_GAIN, MAX_YIELD_GAIN)?;
        c.in_range("yield_k_lead", self.yield_k_lead, -MAX_YIELD_GAIN, MAX_YIELD_GAIN)?;
        c.in_range("yield_lead0", self.yield_lead0, -far, far)?;
        c.in_open_closed("alpha_phi", self.alpha_phi, 0.0, 1.0)?;
        c.in_open_closed("alpha_ou", self.alpha_ou, 0.0, 1.0)?;
        c.in_range("sigma_z", self.sigma_z, 0.0, MAX_Z_WEIGHT)
    }

    /// Checks the action grid against the human car's bounds (`world.human`, a check across
    /// sections): the dynamics clamp a control beyond them, so such a grid value would be the
    /// same motion as the bound (two actions one, the records the value asked for).
    pub fn validate_against(&self, car: &crate::sim::CarConfig) -> Result<(), ConfigError> {
        let c = Checker::new("human");
        for (grid, values, bound, bound_name) in [
            ("accel_grid", &self.accel_grid, car.accel_max, "accel_max"),
            ("steer_grid", &self.steer_grid, car.steer_max, "steer_max"),
        ] {
            for (i, v) in values.iter().enumerate() {
                c.require(
                    &format!("{grid}[{i}]"),
                    v.abs() <= bound,
                    &format!(
                        "must lie within ±`world.human.{bound_name}` = {}, the human car's bound \
                         (the dynamics would clamp it)",
                        ShownNumber(bound)
                    ),
                )?;
            }
        }
        Ok(())
    }

    /// Number of actions A of the grid.
    pub fn n_actions(&self) -> usize {
        self.accel_grid.len().saturating_mul(self.steer_grid.len())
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
    #[serde(deserialize_with = "crate::config::exact_array")]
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
    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("simulated_human");
        c.in_range("eta", self.eta, 0.0, MAX_ETA)?;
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
