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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::Posterior;
    use crate::sim::{JointState, World};

    /// The steering `c` chooses at `step` with the robot at lateral position `y` (heading 0,
    /// cruise speed) and its rear bumper `gap` metres ahead of the human's front bumper.
    fn steer(c: &mut dyn Controller, world: &WorldConfig, step: usize, y: f64, gap: f64) -> f64 {
        let mut state: JointState = World::new(world).reset();
        state.robot.y = y;
        state.robot.theta = 0.0;
        state.robot.v = 1.5;
        state.robot.x = state.human.x + world.car_length + gap;
        let posterior = Posterior {
            phi: 0.5,
            z: [0.6, 0.75, 1.0, 1.0, 0.1],
            b_y: 0.5,
            phi_var: 0.05,
        };
        let obs = Observation {
            episode: 0,
            step,
            state: &state,
            robot_prev: Control::new(0.0, 0.0),
            posterior: &posterior,
            interacting: false,
        };
        c.act(&obs).steer
    }

    #[test]
    fn keep_lane_steers_proportionally_back_to_its_lane() {
        let world = WorldConfig::default();
        let mut c = KeepLane::new(&KeepLaneConfig::default(), &world);
        let own = world.robot_lane_y;
        assert_eq!(steer(&mut c, &world, 30, own, 0.0), 0.0);
        // 0.05 rad/m × 2 m, inside the steering bound.
        assert!((steer(&mut c, &world, 30, own - 2.0, 0.0) - 0.1).abs() < 1e-12);
        // Far off its lane the steering is clipped.
        assert_eq!(steer(&mut c, &world, 30, own - 20.0, 0.0), world.robot.steer_max);
        assert_eq!(steer(&mut c, &world, 30, own + 20.0, 0.0), -world.robot.steer_max);
    }

    #[test]
    fn scripted_merge_waits_for_its_step_and_its_gap_then_stays_in_the_lane() {
        let world = WorldConfig::default();
        let cfg = ScriptedMergeConfig::default();
        let mut c = ScriptedMerge::new(&cfg, &world);
        let own = world.robot_lane_y;
        let gap = cfg.min_gap;
        // Toward the human's lane (y = 0, below the robot's): a negative steer.
        assert_eq!(
            steer(&mut c, &world, cfg.start_step - 1, own, 10.0),
            0.0,
            "before its step"
        );
        assert!(
            steer(&mut c, &world, cfg.start_step, own, gap) < 0.0,
            "at its step, the gap accepted"
        );
        assert_eq!(
            steer(&mut c, &world, cfg.start_step, own, gap - 0.01),
            0.0,
            "a gap too short"
        );
        // Not yet in the human's lane, a gap that closed sends it back to its own.
        let outside = world.human_lane_y + 0.5 * world.lane_width + 0.1;
        assert!(steer(&mut c, &world, 40, outside, 0.0) > 0.0, "back out");
        // Once its centre is in the human's lane it stays, whatever the gap.
        let inside = world.human_lane_y + 0.5 * world.lane_width - 0.1;
        assert!(steer(&mut c, &world, 40, inside, 0.0) < 0.0, "stays in");
    }
}
