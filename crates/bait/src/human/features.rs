//! The instantaneous cost features r̄(s, a_R, a_H) ∈ R⁵ and the human action grid (SPEC §2).
//!
//! Each feature is a cost (lower is better) evaluated on the state after the joint action,
//! normalised to roughly [0, 1]: progress, safety, lane-centre deviation, heading, steering.
//! Safety is a barrier exp(−gap/ℓ) on the bumper-to-bumper gap while the footprints overlap
//! laterally plus a linear collision barrier below a minimum gap, a small far-field term
//! otherwise, and the barrier's full height when the next footprints overlap (see
//! docs/model.md).
//! The robot action is the robot's previous action, held: the human cannot see the robot's
//! simultaneous choice.

use super::policy::exp_branchless;
use super::HumanModelConfig;
use crate::sim::collision::{OrientedBox, OrientedRect};
use crate::sim::vehicle::{CarLanes, PreparedControl, PreparedGrid, LANES};
use crate::sim::{Control, JointState, World};

/// Number of features d_z *\[paper: 5\]*.
pub const N_FEATURES: usize = 5;
/// Index of the progress feature.
pub const PROGRESS: usize = 0;
/// Index of the safety feature.
pub const SAFETY: usize = 1;

/// A feature vector r̄.
pub type Features = [f64; N_FEATURES];

/// Actions per block of [`FeatureModel::table_into`] (the human cars advanced side by side).
const TABLE_CHUNK: usize = LANES;

/// The feature map and the human action grid.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureModel {
    world: World,
    actions: Vec<Control>,
    /// The grid actions prepared for the human car's step (clipped, slip angle evaluated),
    /// as arrays for [`VehicleParams::advance_lanes`](crate::sim::VehicleParams::advance_lanes).
    prepared: PreparedGrid,
    /// The steering feature (δ / δ_max)² of every grid action (it depends on the action alone).
    steering: Vec<f64>,
    safety_length: f64,
    safety_lateral_margin: f64,
    safety_far_weight: f64,
    safety_far_length: f64,
    safety_collision: f64,
    safety_min_gap: f64,
    heading_scale: f64,
}

impl FeatureModel {
    /// The feature map of a scene and human model.
    pub fn new(world: &World, cfg: &HumanModelConfig) -> Self {
        let actions: Vec<Control> = cfg
            .accel_grid
            .iter()
            .flat_map(|&u| cfg.steer_grid.iter().map(move |&d| Control::new(d, u)))
            .collect();
        let prepared: Vec<PreparedControl> = actions.iter().map(|&a| world.human.prepare(a)).collect();
        let prepared = PreparedGrid::new(&prepared);
        let steering = actions
            .iter()
            .map(|a| (a.steer / world.human.steer_max).powi(2))
            .collect();
        Self {
            world: world.clone(),
            actions,
            prepared,
            steering,
            safety_length: cfg.safety_length,
            safety_lateral_margin: cfg.safety_lateral_margin,
            safety_far_weight: cfg.safety_far_weight,
            safety_far_length: cfg.safety_far_length,
            safety_collision: cfg.safety_collision,
            safety_min_gap: cfg.safety_min_gap,
            heading_scale: cfg.heading_scale,
        }
    }

    /// The scene the features are evaluated in.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The action grid (accelerations × steerings, steering varying fastest).
    pub fn actions(&self) -> &[Control] {
        &self.actions
    }

    /// Number of grid actions A.
    pub fn n_actions(&self) -> usize {
        self.actions.len()
    }

    /// The grid action nearest to a continuous control (for a live or replayed driver),
    /// distances normalised by the control bounds.
    pub fn nearest_action(&self, c: Control) -> usize {
        let p = &self.world.human;
        let d = |a: &Control| {
            ((a.steer - c.steer) / p.steer_max).powi(2) + ((a.accel - c.accel) / p.accel_max).powi(2)
        };
        let mut best = 0;
        for (i, a) in self.actions.iter().enumerate() {
            if d(a) < d(&self.actions[best]) {
                best = i;
            }
        }
        best
    }

    /// r̄ on the state `next` reached from `s` by the human action `a_h`.
    #[inline]
    pub fn features_of(&self, s: &JointState, next: &JointState, a_h: Control) -> Features {
        let w = &self.world;
        let robot_box = OrientedBox::of_car(&next.robot, w.robot.length, w.robot.width);
        let mut human = CarLanes::default();
        human.set(0, next.human);
        let steering = [(a_h.steer / w.human.steer_max).powi(2)];
        let mut row = [[0.0; N_FEATURES]];
        self.rows_into(s, &next.robot, &robot_box, &human, &steering, &mut row);
        row[0]
    }

    /// The feature rows of n ≤ [`LANES`] human cars (`humans`, lane i < n reached from `s` by the
    /// action whose steering feature is `steering[i]`) against one robot car on the next
    /// state (`robot_next`, its footprint `robot_box`), into `rows` (length n). The lanes go
    /// through as a structure of arrays: the barrier's gaps, exponents and exponentials in
    /// loops of their own that vectorise, the footprint overlap test (with its early exit) in
    /// the loop that writes the rows.
    #[inline(always)]
    fn rows_into(
        &self,
        s: &JointState,
        robot_next: &crate::sim::VehicleState,
        robot_box: &OrientedBox,
        humans: &CarLanes,
        steering: &[f64],
        rows: &mut [Features],
    ) {
        let n = rows.len().min(LANES);
        let (rows, steering) = (&mut rows[..n], &steering[..n]);
        let w = &self.world;
        let hp = &w.human;
        let progress_scale = hp.v_max * w.dt;
        let half_lengths = 0.5 * (w.robot.length + hp.length);
        let lateral_limit = 0.5 * (w.robot.width + hp.width) + self.safety_lateral_margin;
        let half_lane = 0.5 * w.road.lane_width;
        // The safety barrier before its exponential: bumper-to-bumper gap (m, ≥ 0), whether
        // the footprints overlap laterally, and −gap/ℓ (overlapping) or −gap/ℓ_far.
        // Over all LANES lanes (lanes n.. are ignored): a constant trip count vectorises
        // without a scalar remainder.
        let mut gap = [0.0; LANES];
        let mut overlapping = [false; LANES];
        let mut e = [0.0; LANES];
        // The footprint overlap test's early exit: centres farther apart than the
        // circumradii (`OrientedBox::overlaps_car`, one lane at a time).
        let human_radius = OrientedRect::of_car(&humans.get(0), hp.length, hp.width).radius();
        let mut reach = [false; LANES];
        for i in 0..LANES {
            reach[i] = robot_box.within_reach(humans.x[i], humans.y[i], human_radius);
            let lateral = (robot_next.y - humans.y[i]).abs();
            gap[i] = ((robot_next.x - humans.x[i]).abs() - half_lengths).max(0.0);
            overlapping[i] = lateral < lateral_limit;
            e[i] = -gap[i]
                / if overlapping[i] {
                    self.safety_length
                } else {
                    self.safety_far_length
                };
        }
        for x in e.iter_mut() {
            *x = exp_branchless(*x);
        }
        for (i, row) in rows.iter_mut().enumerate() {
            let collides = reach[i] && robot_box.reached_car_overlaps(&humans.get(i), hp.length, hp.width);
            *row = [
                -(humans.x[i] - s.human.x) / progress_scale,
                self.safety(collides, overlapping[i], gap[i], e[i]),
                ((humans.y[i] - w.road.human_lane_y) / half_lane).powi(2),
                (humans.theta[i] / self.heading_scale).powi(2),
                steering[i],
            ];
        }
    }

    /// The safety feature from the overlap test, the barrier (lateral overlap, gap) and `e` =
    /// its exponential: the barrier's full height on a collision, exp(−gap/ℓ) plus the linear
    /// collision barrier while the footprints overlap laterally, the far-field term
    /// w_far·exp(−gap/ℓ_far) otherwise.
    #[inline(always)]
    fn safety(&self, collides: bool, overlapping: bool, gap: f64, e: f64) -> f64 {
        if collides {
            1.0 + self.safety_collision
        } else if overlapping {
            e + self.safety_collision * (1.0 - gap / self.safety_min_gap).max(0.0)
        } else {
            self.safety_far_weight * e
        }
    }

    /// r̄(s, a_R, a_H) for one human action.
    #[inline]
    pub fn features(&self, s: &JointState, a_r: Control, a_h: Control) -> Features {
        let next = self.world.propagate(s, a_r, a_h);
        self.features_of(s, &next, a_h)
    }

    /// The A × 5 feature table of state `s` with the robot's held action `a_r`, into `out`
    /// (its length must be A). It does not depend on z, so one table serves every particle.
    #[inline(always)]
    pub fn table_into(&self, s: &JointState, a_r: Control, out: &mut [Features]) {
        self.table_into_prepared(s, &self.world.robot.prepare(a_r), out);
    }

    /// [`FeatureModel::table_into`] with the robot's held action prepared by
    /// [`VehicleParams::prepare`](crate::sim::VehicleParams::prepare) of the robot car
    /// (identical result; a rollout prepares each robot action once, for its own step and as
    /// the action the human sees at the next).
    #[inline(always)]
    pub fn table_into_prepared(&self, s: &JointState, a_r: &PreparedControl, out: &mut [Features]) {
        debug_assert_eq!(out.len(), self.actions.len());
        let w = &self.world;
        let robot_next = w.robot.advance_prepared(s.robot, a_r, w.dt, w.substeps);
        let robot_box = OrientedBox::of_car(&robot_next, w.robot.length, w.robot.width);
        let mut humans = CarLanes::default();
        let p = &self.prepared;
        for ((((rows, accel), beta), sin_beta), steering) in out
            .chunks_mut(TABLE_CHUNK)
            .zip(p.accel.chunks(TABLE_CHUNK))
            .zip(p.beta.chunks(TABLE_CHUNK))
            .zip(p.sin_beta.chunks(TABLE_CHUNK))
            .zip(self.steering.chunks(TABLE_CHUNK))
        {
            w.human
                .advance_lanes(s.human, accel, beta, sin_beta, w.dt, w.substeps, &mut humans);
            self.rows_into(s, &robot_next, &robot_box, &humans, steering, rows);
        }
    }

    /// A freshly allocated feature table (convenience for tests and tools).
    pub fn table(&self, s: &JointState, a_r: Control) -> Vec<Features> {
        let mut out = vec![[0.0; N_FEATURES]; self.actions.len()];
        self.table_into(s, a_r, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::human::HumanModelConfig;
    use crate::sim::WorldConfig;

    fn model() -> FeatureModel {
        FeatureModel::new(&World::new(&WorldConfig::default()), &HumanModelConfig::default())
    }

    #[test]
    fn grid_has_fifteen_actions_and_nearest_maps_back() {
        let m = model();
        assert_eq!(m.n_actions(), 15);
        for (i, a) in m.actions().iter().enumerate() {
            assert_eq!(m.nearest_action(*a), i);
        }
        assert_eq!(
            m.actions()[m.nearest_action(Control::new(0.04, 0.3))],
            Control::new(0.0, 0.25)
        );
    }

    #[test]
    fn progress_rewards_acceleration_and_safety_penalises_closing() {
        let m = model();
        let mut s = m.world().reset();
        s.robot.y = 1.0; // robot merged just ahead
        s.robot.x = 10.0;
        let slow = m.features(&s, Control::default(), Control::new(0.0, -0.5));
        let fast = m.features(&s, Control::default(), Control::new(0.0, 0.5));
        assert!(fast[PROGRESS] < slow[PROGRESS]);
        assert!(fast[SAFETY] > slow[SAFETY]);
        assert!(slow[PROGRESS] >= -1.0 && fast[PROGRESS] >= -1.0);
    }

    #[test]
    fn table_matches_per_action_features() {
        let m = model();
        let s = m.world().reset();
        let a_r = Control::new(-0.2, 0.1);
        let t = m.table(&s, a_r);
        for (row, a) in t.iter().zip(m.actions()) {
            assert_eq!(*row, m.features(&s, a_r, *a));
        }
    }
}
