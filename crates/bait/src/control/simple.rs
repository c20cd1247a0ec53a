//! Two robots without a planner: `keep-lane` and `scripted-merge`.

use super::{Controller, KeepLaneConfig, Observation, ScriptedMergeConfig};
use crate::sim::WorldConfig;
use crate::sim::{Control, VehicleState};

/// Proportional lane and speed tracking toward `lane_y` at the configured speed.
fn track_lane(
    s: &VehicleState,
    lane_y: f64,
    gains: &KeepLaneConfig,
    steer_max: f64,
    accel_max: f64,
) -> Control {
    let steer = gains.k_lateral * (lane_y - s.y) - gains.k_heading * s.theta;
    let accel = gains.k_speed * (gains.speed - s.v);
    Control::new(
        steer.clamp(-steer_max, steer_max),
        accel.clamp(-accel_max, accel_max),
    )
}

/// Holds its own lane at cruise speed; never merges.
#[derive(Debug, Clone)]
pub struct KeepLane {
    gains: KeepLaneConfig,
    lane_y: f64,
    steer_max: f64,
    accel_max: f64,
}

impl KeepLane {
    /// The controller for a scene.
    pub fn new(cfg: &KeepLaneConfig, world: &WorldConfig) -> Self {
        Self {
            gains: cfg.clone(),
            lane_y: world.robot_lane_y,
            steer_max: world.robot.steer_max,
            accel_max: world.robot.accel_max,
        }
    }
}

impl Controller for KeepLane {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        track_lane(
            &obs.state.robot,
            self.lane_y,
            &self.gains,
            self.steer_max,
            self.accel_max,
        )
    }
}

/// Merges into the human's lane the same way every episode by a fixed gap-acceptance rule.
#[derive(Debug, Clone)]
pub struct ScriptedMerge {
    cfg: ScriptedMergeConfig,
    own_lane: f64,
    target_lane: f64,
    car_length: f64,
    lane_width: f64,
    steer_max: f64,
    accel_max: f64,
}

impl ScriptedMerge {
    /// The controller for a scene.
    pub fn new(cfg: &ScriptedMergeConfig, world: &WorldConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            own_lane: world.robot_lane_y,
            target_lane: world.human_lane_y,
            car_length: world.car_length,
            lane_width: world.lane_width,
            steer_max: world.robot.steer_max,
            accel_max: world.robot.accel_max,
        }
    }
}

impl Controller for ScriptedMerge {
    fn act(&mut self, obs: &Observation<'_>) -> Control {
        let s = obs.state;
        let bumper_gap = s.robot.x - s.human.x - self.car_length;
        // Once its centre is inside the human's lane the robot stays there: swinging back out
        // in front of a tailgating human would cause the collision the rule is meant to avoid.
        let in_target_lane = (s.robot.y - self.target_lane).abs() < 0.5 * self.lane_width;
        let merging = obs.step >= self.cfg.start_step && (in_target_lane || bumper_gap >= self.cfg.min_gap);
        let lane = if merging { self.target_lane } else { self.own_lane };
        track_lane(
            &obs.state.robot,
            lane,
            &self.cfg.tracking,
            self.steer_max,
            self.accel_max,
        )
    }
}
