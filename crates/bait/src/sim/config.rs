//! Settings of the world: the two-lane merge scene and both cars (SPEC §1).

use crate::sim::{JointState, World};
use crate::validate::{Checker, ConfigError, ShownNumber};
use serde::{Deserialize, Serialize};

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

/// A car's table as a file gives it: any subset of [`CarConfig`]'s keys, the rest from that
/// car's default (the robot's and the human's differ, so the type has no default of its own).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CarPatch {
    x0: Option<f64>,
    y0: Option<f64>,
    theta0: Option<f64>,
    v0: Option<f64>,
    v_min: Option<f64>,
    v_max: Option<f64>,
    steer_max: Option<f64>,
    accel_max: Option<f64>,
}

impl CarConfig {
    /// `self` with the keys `patch` gives.
    fn patched(self, patch: CarPatch) -> Self {
        Self {
            x0: patch.x0.unwrap_or(self.x0),
            y0: patch.y0.unwrap_or(self.y0),
            theta0: patch.theta0.unwrap_or(self.theta0),
            v0: patch.v0.unwrap_or(self.v0),
            v_min: patch.v_min.unwrap_or(self.v_min),
            v_max: patch.v_max.unwrap_or(self.v_max),
            steer_max: patch.steer_max.unwrap_or(self.steer_max),
            accel_max: patch.accel_max.unwrap_or(self.accel_max),
        }
    }

    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        // The start must be a state a session takes (`JointState::is_in_range`).
        let (far, fast) = (JointState::MAX_POSITION, JointState::MAX_SPEED);
        c.in_range("x0", self.x0, -far, far)?;
        c.in_range("y0", self.y0, -far, far)?;
        c.in_range("theta0", self.theta0, -std::f64::consts::PI, std::f64::consts::PI)?;
        c.non_negative("v_min", self.v_min)?;
        c.in_range("v_max", self.v_max, MIN_SPEED_MAX, fast)?;
        c.ordered("v_min", self.v_min, "v_max", self.v_max)?;
        c.in_fields_range("v0", self.v0, ("v_min", self.v_min), ("v_max", self.v_max))?;
        c.in_range("steer_max", self.steer_max, MIN_STEER_MAX, MAX_STEER)?;
        c.positive("accel_max", self.accel_max)
    }

    /// The start position plus the farthest the car can drive in an episode of `steps` steps
    /// of `dt` at `v_max` must stay within the positions a session takes
    /// ([`JointState::MAX_POSITION`]): beyond, a run stops mid-episode on a state out of range.
    fn validate_reach(&self, prefix: &str, dt: f64, steps: usize, l_r: f64) -> Result<(), ConfigError> {
        let c = Checker::new(prefix);
        let far = JointState::MAX_POSITION;
        let travel = self.v_max * dt * steps as f64;
        // The heading turns by at most v/l_r per unit time (sin β ≤ 1), so by travel/l_r in an
        // episode: beyond the headings a session takes, a run stopped mid-episode.
        let turn = self.theta0.abs() + travel / l_r;
        Checker::new("experiment").require(
            "steps",
            turn <= JointState::MAX_HEADING,
            &format!(
                "{steps} steps of up to {} m each ({prefix}.v_max · world.dt) can turn the car by {} rad \
                 (the distance over half world.car_length), beyond the ±{} rad a session takes",
                ShownNumber(self.v_max * dt),
                ShownNumber(turn),
                ShownNumber(JointState::MAX_HEADING)
            ),
        )?;
        // An episode too long for any start is the episode's fault, not the start's.
        Checker::new("experiment").require(
            "steps",
            travel <= far,
            &format!(
                "{steps} steps of up to {} m each ({prefix}.v_max · world.dt) drive {} m, beyond the ±{} m \
                 a session takes",
                ShownNumber(self.v_max * dt),
                ShownNumber(travel),
                ShownNumber(far)
            ),
        )?;
        for (name, start) in [("x0", self.x0), ("y0", self.y0)] {
            c.require(
                name,
                start.abs() + travel <= far,
                &format!(
                    "{} m plus the up to {} m the car drives in an episode \
                     (v_max · world.dt · experiment.steps) leaves the ±{} m a session takes",
                    ShownNumber(start),
                    ShownNumber(travel),
                    ShownNumber(far)
                ),
            )?;
        }
        Ok(())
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
    /// The robot car (a file may give any subset of its keys).
    #[serde(deserialize_with = "robot_car")]
    pub robot: CarConfig,
    /// The human car (a file may give any subset of its keys).
    #[serde(deserialize_with = "human_car")]
    pub human: CarConfig,
}

crate::over_field_default!(CarPatch => CarConfig {
    robot_car = WorldConfig.robot,
    human_car = WorldConfig.human,
});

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

/// The most physics substeps per step that `world.sim_substeps` accepts.
pub const MAX_SUBSTEPS: usize = 1000;

/// The largest steering angle (rad) a car's `steer_max` and the human model's `steer_grid`
/// accept.
pub const MAX_STEER: f64 = 1.5;

/// The smallest steering bound `steer_max` (rad): the steering feature (δ/δ_max)² and the
/// planner's steering effort divide by it (below, a feature table overflows).
pub const MIN_STEER_MAX: f64 = 1e-3;

/// The smallest top speed `v_max` (m/s) of either car: the human model's progress feature
/// divides by v_max·Δt (near 1e-308 m per step the feature table was infinite and the filter
/// refused the first step).
pub const MIN_SPEED_MAX: f64 = 1e-3;

/// The car footprint's length and width (m) that `world.car_length` and `world.car_width`
/// accept: a sanity bound (the paper: 8 × 4 m). The bicycle model turns by v/(L/2), so a
/// shorter car spins its heading out of range; a wider one collides with everything.
pub const CAR_SIZE_RANGE: (f64, f64) = (0.1, 100.0);

/// The shortest decision step `world.dt` (s): a sanity bound far below any control period
/// (the paper: 1 s); the progress feature divides by v_max·Δt.
pub const MIN_DT: f64 = 1e-3;

/// The largest `world.offroad_penalty` and `world.collision_penalty` (m of lane progress):
/// at most the farthest a session tracks a car ([`JointState::MAX_POSITION`]), so that the
/// sums of lane progress over episodes and trials and their statistics stay finite.
pub const MAX_PENALTY: f64 = JointState::MAX_POSITION;

impl WorldConfig {
    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = Checker::new("world");
        // Sanity bounds: a step of a millisecond to a minute, a lane of 0.1 to 100 m (the
        // features divide by them; beyond, a feature table times η overflows: a subnormal
        // step made every feature table infinite).
        c.in_range("dt", self.dt, MIN_DT, 60.0)?;
        // A sanity bound (the paper's physics: 1 substep); each substep is a bicycle step of
        // every car the filter, the planner and the features advance.
        c.count_in("sim_substeps", self.sim_substeps, 1, MAX_SUBSTEPS)?;
        c.in_range("lane_width", self.lane_width, 0.1, 100.0)?;
        // Lateral positions a session takes (`JointState::is_in_range`); the lane feature
        // squares the distance to the human's lane.
        let far = JointState::MAX_POSITION;
        c.in_range("human_lane_y", self.human_lane_y, -far, far)?;
        c.in_range("robot_lane_y", self.robot_lane_y, -far, far)?;
        c.in_range("road_y_min", self.road_y_min, -far, far)?;
        c.in_range("road_y_max", self.road_y_max, -far, far)?;
        c.ordered("road_y_min", self.road_y_min, "road_y_max", self.road_y_max)?;
        let (small, large) = CAR_SIZE_RANGE;
        c.in_range("car_length", self.car_length, small, large)?;
        c.in_range("car_width", self.car_width, small, large)?;
        c.non_negative("friction", self.friction)?;
        c.positive("d_interact", self.d_interact)?;
        c.in_range("offroad_penalty", self.offroad_penalty, 0.0, MAX_PENALTY)?;
        c.in_range("collision_penalty", self.collision_penalty, 0.0, MAX_PENALTY)?;
        c.positive("merge_lateral_tol", self.merge_lateral_tol)?;
        c.positive("merge_heading_tol", self.merge_heading_tol)?;
        self.robot.validate("world.robot")?;
        self.human.validate("world.human")?;
        self.validate_scene()
    }

    /// Checks the fields against each other (after each on its own): each lane lies on the
    /// road, each car starts on it, and the cars do not overlap at the start. A scene that
    /// fails one of these ran before, and its records meant nothing: a robot "merged" into a
    /// lane off the road, a robot started off it, or every episode was a collision at step 0.
    fn validate_scene(&self) -> Result<(), ConfigError> {
        let c = Checker::new("world");
        let road = format!(
            "the road [road_y_min, road_y_max] = [{}, {}] m",
            ShownNumber(self.road_y_min),
            ShownNumber(self.road_y_max)
        );
        let half = 0.5 * self.lane_width;
        for (name, centre) in [
            ("human_lane_y", self.human_lane_y),
            ("robot_lane_y", self.robot_lane_y),
        ] {
            c.require(
                name,
                centre - half >= self.road_y_min && centre + half <= self.road_y_max,
                &format!(
                    "the lane centred at {} m, {} m wide (lane_width), must lie on {road}",
                    ShownNumber(centre),
                    ShownNumber(self.lane_width)
                ),
            )?;
        }
        for (car, cfg) in [("world.robot", &self.robot), ("world.human", &self.human)] {
            Checker::new(car).require(
                "y0",
                (self.road_y_min..=self.road_y_max).contains(&cfg.y0),
                &format!("the car must start on {road}, got y0 = {} m", ShownNumber(cfg.y0)),
            )?;
        }
        let world = World::new(self);
        Checker::new("world.robot").require(
            "x0",
            !world.collides(&world.reset()),
            &format!(
                "the cars overlap at the start (robot at ({}, {}) m, human at ({}, {}) m, each {} × {} m): \
                 every episode would begin in a collision",
                ShownNumber(self.robot.x0),
                ShownNumber(self.robot.y0),
                ShownNumber(self.human.x0),
                ShownNumber(self.human.y0),
                ShownNumber(self.car_length),
                ShownNumber(self.car_width)
            ),
        )
    }

    /// Checks that neither car can leave the positions a session takes within an episode of
    /// `steps` steps (after [`WorldConfig::validate`]); the error names the start coordinate.
    pub fn validate_reach(&self, steps: usize) -> Result<(), ConfigError> {
        // The bicycle's rear axle is half the car's length from its centre (`VehicleParams`).
        let l_r = 0.5 * self.car_length;
        self.robot.validate_reach("world.robot", self.dt, steps, l_r)?;
        self.human.validate_reach("world.human", self.dt, steps, l_r)
    }
}
