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
use crate::sim::collision::OrientedBox;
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

/// The safety barrier of one action before its exponential (and before the footprint
/// overlap test, which a table runs in a loop of its own so the rest vectorises).
#[derive(Debug, Clone, Copy, Default)]
struct Barrier {
    /// The footprints overlap laterally.
    overlapping: bool,
    /// Bumper-to-bumper gap (m, ≥ 0).
    gap: f64,
    /// −gap/ℓ while overlapping laterally, −gap/ℓ_far otherwise.
    exponent: f64,
}

/// The feature map and the human action grid.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureModel {
    world: World,
    actions: Vec<Control>,
    /// The grid actions prepared for the human car's step (clipped, slip angle evaluated),
    /// as arrays for [`VehicleParams::advance_lanes`](crate::sim::VehicleParams::advance_lanes).
    prepared: PreparedGrid,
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
        Self {
            world: world.clone(),
            actions,
            prepared,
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
        let (mut row, barrier) = self.features_before_barrier(s, next, a_h);
        let collides = self.collides(&robot_box, &next.human);
        row[SAFETY] = self.safety(collides, &barrier, exp_branchless(barrier.exponent));
        row
    }

    /// Whether the human car's footprint overlaps the robot's (`robot_box`: one robot
    /// footprint serves a whole table).
    #[inline(always)]
    fn collides(&self, robot_box: &OrientedBox, human: &crate::sim::VehicleState) -> bool {
        let hp = &self.world.human;
        robot_box.overlaps_car(human, hp.length, hp.width)
    }

    /// r̄ with the safety entry left at 0, and what the safety barrier needs besides the
    /// footprint overlap test ([`FeatureModel::collides`]); the barrier's exponential is left
    /// to the caller so a table evaluates its A exponentials in one vectorised loop.
    #[inline(always)]
    fn features_before_barrier(
        &self,
        s: &JointState,
        next: &JointState,
        a_h: Control,
    ) -> (Features, Barrier) {
        let w = &self.world;
        let hp = &w.human;
        let progress = -(next.human.x - s.human.x) / (hp.v_max * w.dt);
        let lateral = (next.robot.y - next.human.y).abs();
        let gap = ((next.robot.x - next.human.x).abs() - 0.5 * (w.robot.length + hp.length)).max(0.0);
        let overlapping = lateral < 0.5 * (w.robot.width + hp.width) + self.safety_lateral_margin;
        let barrier = Barrier {
            overlapping,
            gap,
            exponent: -gap
                / if overlapping {
                    self.safety_length
                } else {
                    self.safety_far_length
                },
        };
        let lane = ((next.human.y - w.road.human_lane_y) / (0.5 * w.road.lane_width)).powi(2);
        let heading = (next.human.theta / self.heading_scale).powi(2);
        let steering = (a_h.steer / hp.steer_max).powi(2);
        ([progress, 0.0, lane, heading, steering], barrier)
    }

    /// The safety feature from the overlap test, its barrier and `e` = exp(`barrier.exponent`):
    /// the barrier's full height on a collision, exp(−gap/ℓ) plus the linear collision barrier
    /// while the footprints overlap laterally, the far-field term w_far·exp(−gap/ℓ_far)
    /// otherwise.
    #[inline(always)]
    fn safety(&self, collides: bool, barrier: &Barrier, e: f64) -> f64 {
        if collides {
            1.0 + self.safety_collision
        } else if barrier.overlapping {
            e + self.safety_collision * (1.0 - barrier.gap / self.safety_min_gap).max(0.0)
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
        debug_assert_eq!(out.len(), self.actions.len());
        let w = &self.world;
        let robot_next = w.robot.advance(s.robot, a_r, w.dt, w.substeps);
        let robot_box = OrientedBox::of_car(&robot_next, w.robot.length, w.robot.width);
        let mut barriers = [Barrier::default(); TABLE_CHUNK];
        let mut e = [0.0; TABLE_CHUNK];
        let mut humans = CarLanes::default();
        let p = &self.prepared;
        for ((((rows, acts), accel), beta), sin_beta) in out
            .chunks_mut(TABLE_CHUNK)
            .zip(self.actions.chunks(TABLE_CHUNK))
            .zip(p.accel.chunks(TABLE_CHUNK))
            .zip(p.beta.chunks(TABLE_CHUNK))
            .zip(p.sin_beta.chunks(TABLE_CHUNK))
        {
            let n = rows.len();
            w.human
                .advance_lanes(s.human, accel, beta, sin_beta, w.dt, w.substeps, &mut humans);
            for (i, ((row, &a_h), (b, x))) in rows
                .iter_mut()
                .zip(acts)
                .zip(barriers.iter_mut().zip(&mut e))
                .enumerate()
            {
                let next = JointState {
                    robot: robot_next,
                    human: humans.get(i),
                };
                (*row, *b) = self.features_before_barrier(s, &next, a_h);
                *x = b.exponent;
            }
            for x in e[..n].iter_mut() {
                *x = exp_branchless(*x);
            }
            for (i, ((row, b), &x)) in rows.iter_mut().zip(&barriers).zip(&e).enumerate() {
                row[SAFETY] = self.safety(self.collides(&robot_box, &humans.get(i)), b, x);
            }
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
