//! The two-lane merge scene: road, joint physics step, interaction indicator I_int and the
//! per-episode outcomes (lane progress, merge success, collision, minimum distance).
//!
//! Physical state resets every episode ([`World::reset`]); the human's latent state lives in
//! the human module and persists across episodes.

use super::collision::OrientedRect;
use super::vehicle::{Control, PreparedControl, VehicleParams, VehicleState};
use super::{CarConfig, WorldConfig};
use serde::{Deserialize, Serialize};

/// Both cars' physical state s = [s_R, s_H].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// The robot car.
    pub robot: VehicleState,
    /// The human car.
    pub human: VehicleState,
}

impl JointState {
    /// Centre-to-centre distance ‖p_R − p_H‖ (m).
    #[inline]
    pub fn distance(&self) -> f64 {
        (self.robot.x - self.human.x).hypot(self.robot.y - self.human.y)
    }

    /// Lateral gap g = |y_R − y_H| (m).
    #[inline]
    pub fn lateral_gap(&self) -> f64 {
        (self.robot.y - self.human.y).abs()
    }

    /// Whether all coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.robot.is_finite() && self.human.is_finite()
    }

    /// Whether all coordinates are finite and within [`JointState::MAX_POSITION`],
    /// [`JointState::MAX_HEADING`] and [`JointState::MAX_SPEED`] in magnitude: the states the
    /// outcomes can difference and sum without overflowing.
    pub fn is_in_range(&self) -> bool {
        [self.robot, self.human].iter().all(|s| {
            s.x.abs() <= Self::MAX_POSITION
                && s.y.abs() <= Self::MAX_POSITION
                && s.theta.abs() <= Self::MAX_HEADING
                && s.v.abs() <= Self::MAX_SPEED
        })
    }

    /// The largest position coordinate a session accepts (m).
    pub const MAX_POSITION: f64 = 1e9;
    /// The largest heading a session accepts (rad).
    pub const MAX_HEADING: f64 = 1e6;
    /// The largest speed a session accepts (m/s).
    pub const MAX_SPEED: f64 = 1e6;
}

/// The straight two-lane road and the scene geometry that the features and outcomes use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Road {
    /// Lower road edge (m).
    pub y_min: f64,
    /// Upper road edge (m).
    pub y_max: f64,
    /// Lane width (m).
    pub lane_width: f64,
    /// Centre of the human's lane (m).
    pub human_lane_y: f64,
    /// Centre of the robot's start lane (m).
    pub robot_lane_y: f64,
}

impl Road {
    /// Whether a car centre lies on the road.
    #[inline]
    pub fn on_road(&self, y: f64) -> bool {
        y >= self.y_min && y <= self.y_max
    }
}

/// Everything the scene needs to step: both cars' parameters, the road and Δt.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Robot car parameters.
    pub robot: VehicleParams,
    /// Human car parameters.
    pub human: VehicleParams,
    /// The road.
    pub road: Road,
    /// Decision step Δt (s).
    pub dt: f64,
    /// Physics sub-steps per decision step.
    pub substeps: usize,
    /// Interaction radius d_interact (m).
    pub d_interact: f64,
    start: JointState,
    offroad_penalty: f64,
    collision_penalty: f64,
    merge_lateral_tol: f64,
    merge_heading_tol: f64,
}

fn params_of(car: &CarConfig, cfg: &WorldConfig) -> VehicleParams {
    VehicleParams {
        length: cfg.car_length,
        width: cfg.car_width,
        v_min: car.v_min,
        v_max: car.v_max,
        steer_max: car.steer_max,
        accel_max: car.accel_max,
        friction: cfg.friction,
    }
}

fn start_of(car: &CarConfig) -> VehicleState {
    VehicleState {
        x: car.x0,
        y: car.y0,
        theta: car.theta0,
        v: car.v0,
    }
}

/// One observed step of the interaction, as the robot sees it afterwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// State before the step.
    pub from: JointState,
    /// The robot action the human saw when choosing (the robot's previous action, held).
    pub robot_held: Control,
    /// The robot action applied during the step.
    pub robot_action: Control,
    /// The observed human action as a grid index.
    pub human_action: usize,
    /// State after the step.
    pub to: JointState,
}

/// What one joint step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvent {
    /// The state after the step.
    pub state: JointState,
    /// Human lane progress earned by the step (Δx_H, or the off-road / collision penalty).
    pub lane_progress: f64,
    /// The footprints overlap after the step.
    pub collision: bool,
    /// The human car is off the road after the step.
    pub human_offroad: bool,
}

impl World {
    /// The scene of a configuration.
    pub fn new(cfg: &WorldConfig) -> Self {
        Self {
            robot: params_of(&cfg.robot, cfg),
            human: params_of(&cfg.human, cfg),
            road: Road {
                y_min: cfg.road_y_min,
                y_max: cfg.road_y_max,
                lane_width: cfg.lane_width,
                human_lane_y: cfg.human_lane_y,
                robot_lane_y: cfg.robot_lane_y,
            },
            dt: cfg.dt,
            // At least one (validation refuses 0; a configuration changed after it gets 1).
            substeps: cfg.sim_substeps.max(1),
            d_interact: cfg.d_interact,
            start: JointState {
                robot: start_of(&cfg.robot),
                human: start_of(&cfg.human),
            },
            offroad_penalty: cfg.offroad_penalty,
            collision_penalty: cfg.collision_penalty,
            merge_lateral_tol: cfg.merge_lateral_tol,
            merge_heading_tol: cfg.merge_heading_tol,
        }
    }

    /// The physical state at the start of every episode.
    pub fn reset(&self) -> JointState {
        self.start
    }

    /// Advances both cars by one decision step: f_p of eq. momdp, s^{t+1} = f_p(s^t, a^t) with
    /// the joint action a^t = [a_R^t, a_H^t] (physics only, no outcome bookkeeping; the latent
    /// transitions f_s and f_l are eq. z_ou and the filter's φ kernel).
    #[inline]
    pub fn propagate(&self, s: &JointState, a_robot: Control, a_human: Control) -> JointState {
        self.propagate_prepared(s, &self.robot.prepare(a_robot), &self.human.prepare(a_human))
    }

    /// [`World::propagate`] with both controls prepared by [`VehicleParams::prepare`] of
    /// their car (identical result; a rollout prepares each robot action once).
    #[inline(always)]
    pub fn propagate_prepared(
        &self,
        s: &JointState,
        robot: &PreparedControl,
        human: &PreparedControl,
    ) -> JointState {
        self.propagate_prepared_lanes(&[*s], &[*robot], &[*human])[0]
    }

    /// [`World::propagate_prepared`] of L joint states side by side (state i under `robot[i]`
    /// and `human[i]`), bit for bit the result state by state
    /// ([`VehicleParams::advance_prepared_lanes`]).
    #[inline(always)]
    pub fn propagate_prepared_lanes<const L: usize>(
        &self,
        s: &[JointState; L],
        robot: &[PreparedControl; L],
        human: &[PreparedControl; L],
    ) -> [JointState; L] {
        let robots = self.robot.advance_prepared_lanes(
            &crate::lanes::map(s, |s| s.robot),
            robot,
            self.dt,
            self.substeps,
        );
        let humans = self.human.advance_prepared_lanes(
            &crate::lanes::map(s, |s| s.human),
            human,
            self.dt,
            self.substeps,
        );
        crate::lanes::from_fn(|i| JointState {
            robot: robots[i],
            human: humans[i],
        })
    }

    /// Whether the two footprints overlap.
    #[inline]
    pub fn collides(&self, s: &JointState) -> bool {
        OrientedRect::of_car(&s.robot, self.robot.length, self.robot.width).overlaps(&OrientedRect::of_car(
            &s.human,
            self.human.length,
            self.human.width,
        ))
    }

    /// Interaction indicator I_int: within d_interact and the robot longitudinally ahead (the
    /// squared distance against d_interact², without the square root).
    #[inline]
    pub fn interacting(&self, s: &JointState) -> bool {
        let (dx, dy) = (s.robot.x - s.human.x, s.robot.y - s.human.y);
        dx * dx + dy * dy < self.d_interact * self.d_interact && s.robot.x > s.human.x
    }

    /// One joint step with the outcome it earns.
    pub fn step(&self, s: &JointState, a_robot: Control, a_human: Control) -> StepEvent {
        self.event(s, &self.propagate(s, a_robot, a_human))
    }

    /// The outcome earned by the step `s → next`, however `next` was reached (this model's
    /// physics, a live driver's, a real car's).
    pub fn event(&self, s: &JointState, next: &JointState) -> StepEvent {
        let next = *next;
        let collision = self.collides(&next);
        let human_offroad = !self.road.on_road(next.human.y);
        let lane_progress = if collision {
            -self.collision_penalty
        } else if human_offroad {
            -self.offroad_penalty
        } else {
            next.human.x - s.human.x
        };
        StepEvent {
            state: next,
            lane_progress,
            collision,
            human_offroad,
        }
    }

    /// The action of `actions` whose one-step prediction of the human car from `from` lands
    /// nearest `to`'s human car (position in metres, heading scaled by the car length, speed
    /// by Δt): the grid action that best explains an observed motion whose control is
    /// unknown. The first of equally near actions wins; never panics (non-finite distances
    /// lose to finite ones, and an empty grid gives 0).
    pub fn closest_human_action(&self, from: &JointState, to: &JointState, actions: &[Control]) -> usize {
        let target = to.human;
        let scale = self.human.length;
        let mut best = (0, f64::INFINITY);
        for (i, &a) in actions.iter().enumerate() {
            let p = self.human.advance(from.human, a, self.dt, self.substeps);
            let d = (p.x - target.x).powi(2)
                + (p.y - target.y).powi(2)
                + ((p.theta - target.theta) * scale).powi(2)
                + ((p.v - target.v) * self.dt).powi(2);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    /// Merge success of a final state: the robot in the human's lane, aligned, at least one car
    /// length ahead (the caller adds "no collision").
    pub fn merged(&self, s: &JointState) -> bool {
        (s.robot.y - self.road.human_lane_y).abs() <= self.merge_lateral_tol
            && s.robot.theta.abs() <= self.merge_heading_tol
            && s.robot.x - s.human.x >= self.robot.length
    }
}

/// Running outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Human lane progress summed over the episode.
    pub lane_progress: f64,
    /// The robot ended merged ahead of the human, without collision.
    pub merged: bool,
    /// The episode ended in a collision.
    pub collision: bool,
    /// Smallest centre distance seen (m).
    pub min_distance: f64,
    /// Steps the human spent off the road.
    pub offroad_steps: usize,
    /// Steps actually played (fewer than configured after a collision).
    pub steps: usize,
}

impl EpisodeOutcome {
    /// The outcome before the first step.
    pub fn start(s: &JointState) -> Self {
        Self {
            lane_progress: 0.0,
            merged: false,
            collision: false,
            min_distance: s.distance(),
            offroad_steps: 0,
            steps: 0,
        }
    }

    /// Accounts for one step.
    pub fn record(&mut self, ev: &StepEvent) {
        self.lane_progress += ev.lane_progress;
        self.collision |= ev.collision;
        self.offroad_steps += usize::from(ev.human_offroad);
        self.min_distance = self.min_distance.min(ev.state.distance());
        self.steps += 1;
    }

    /// Closes the episode on its final state.
    pub fn finish(&mut self, world: &World, last: &JointState) {
        self.merged = !self.collision && world.merged(last);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interaction_indicator_needs_proximity_and_robot_ahead() {
        let w = World::new(&WorldConfig::default());
        let s = w.reset();
        assert!(w.interacting(&s), "start: 13 m ahead, 10 m lateral");
        let mut behind = s;
        behind.robot.x = -5.0;
        assert!(!w.interacting(&behind));
        let mut far = s;
        far.robot.x = 40.0;
        assert!(!w.interacting(&far));
    }

    #[test]
    fn collision_ends_with_the_penalty() {
        let w = World::new(&WorldConfig::default());
        let mut s = w.reset();
        s.robot.y = 0.0;
        s.robot.x = 8.2;
        let ev = w.step(&s, Control::new(0.0, -0.5), Control::new(0.0, 0.5));
        assert!(ev.collision);
        assert_eq!(ev.lane_progress, -100.0);
    }

    #[test]
    fn offroad_step_is_penalised() {
        let w = World::new(&WorldConfig::default());
        let mut s = w.reset();
        s.human.y = -4.9;
        s.human.theta = -0.3;
        let ev = w.step(&s, Control::default(), Control::new(-0.5, 0.0));
        assert!(ev.human_offroad);
        assert_eq!(ev.lane_progress, -10.0);
    }

    #[test]
    fn merge_success_requires_lane_heading_and_lead() {
        let w = World::new(&WorldConfig::default());
        let mut s = w.reset();
        s.robot.y = 1.0;
        s.robot.x = 20.0;
        s.human.x = 10.0;
        assert!(w.merged(&s));
        s.human.x = 13.0;
        assert!(!w.merged(&s), "less than a car length ahead");
        s.human.x = 10.0;
        s.robot.theta = 0.3;
        assert!(!w.merged(&s));
    }
}
