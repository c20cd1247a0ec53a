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
use crate::sim::{Control, JointState, VehicleState, World};

/// Number of features d_z *\[paper: 5\]*.
pub const N_FEATURES: usize = 5;
/// Index of the progress feature.
pub const PROGRESS: usize = 0;
/// Index of the safety feature.
pub const SAFETY: usize = 1;

/// A feature vector r̄.
pub type Features = [f64; N_FEATURES];

/// The features of up to [`LANES`] grid actions as a structure of arrays: `lanes[k][i]` is
/// feature k of the block's action i.
pub type FeatureLanes = [[f64; LANES]; N_FEATURES];

/// The A × 5 feature table of one state in blocks of [`LANES`] actions, as structures of
/// arrays ([`FeatureLanes`]), so that a policy over it runs in loops over the actions that
/// vectorise. Lanes past the last action of the last block hold values to be ignored (and
/// tables compare equal when their rows do).
#[derive(Debug, Clone)]
pub struct FeatureTable {
    blocks: Vec<FeatureLanes>,
    /// The human cars after the step under each block's actions (what the robot-dependent
    /// safety lanes are evaluated against), kept so that a table of another robot car for
    /// the same human state needs only its safety lanes
    /// ([`FeatureModel::lane_table_safety_after`]).
    cars: Vec<CarLanes>,
    n_actions: usize,
}

impl PartialEq for FeatureTable {
    fn eq(&self, other: &Self) -> bool {
        self.n_actions == other.n_actions && (0..self.n_actions).all(|a| self.row(a) == other.row(a))
    }
}

impl FeatureTable {
    /// Zeroed storage for `n_actions` grid actions.
    pub fn new(n_actions: usize) -> Self {
        Self {
            blocks: vec![[[0.0; LANES]; N_FEATURES]; n_actions.div_ceil(LANES)],
            cars: vec![CarLanes::default(); n_actions.div_ceil(LANES)],
            n_actions,
        }
    }

    /// The table of the feature rows `rows` (row a: grid action a).
    pub fn from_rows(rows: &[Features]) -> Self {
        let mut table = Self::new(rows.len());
        for (a, row) in rows.iter().enumerate() {
            for (k, f) in row.iter().enumerate() {
                table.blocks[a / LANES][k][a % LANES] = *f;
            }
        }
        table
    }

    /// Number of grid actions A.
    #[inline]
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// The blocks with the number of actions each holds (`LANES`, the last one possibly fewer).
    #[inline(always)]
    pub fn blocks(&self) -> impl Iterator<Item = (&FeatureLanes, usize)> + '_ {
        let a = self.n_actions;
        self.blocks
            .iter()
            .enumerate()
            .map(move |(b, lanes)| (lanes, (a - b * LANES).min(LANES)))
    }

    /// The feature row r̄ of grid action `a` (< A).
    #[inline]
    pub fn row(&self, a: usize) -> Features {
        let lanes = &self.blocks[a / LANES];
        crate::lanes::from_fn(|k| lanes[k][a % LANES])
    }
}

/// The feature map and the human action grid.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureModel {
    world: World,
    actions: Vec<Control>,
    /// The action grid in blocks of [`LANES`] actions, prepared for the human car's step.
    grid: Vec<GridBlock>,
    safety_lateral_margin: f64,
    safety_far_weight: f64,
    safety_collision: f64,
    /// The reciprocals the feature lanes multiply by (a division per lane would queue on the
    /// divider): 1/(v_max·Δt), 1/(½·lane width), 1/heading scale, 1/ℓ, 1/ℓ_far, 1/min gap.
    inv: Reciprocals,
}

/// One block of the human action grid, prepared for the human car's step and padded to
/// [`LANES`] lanes (lanes `n`.. hold zero controls and features to be ignored), so that the
/// loops over it have a constant trip count.
#[derive(Debug, Clone, PartialEq)]
struct GridBlock {
    /// Net accelerations u − friction.
    accel: [f64; LANES],
    /// Slip angles β.
    beta: [f64; LANES],
    /// sin β.
    sin_beta: [f64; LANES],
    /// The steering feature (δ / δ_max)² (it depends on the action alone).
    steering: [f64; LANES],
    /// Actions in the block.
    n: usize,
}

/// See [`FeatureModel`]'s `inv`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reciprocals {
    progress_scale: f64,
    half_lane: f64,
    heading_scale: f64,
    safety_length: f64,
    safety_far_length: f64,
    safety_min_gap: f64,
}

impl FeatureModel {
    /// The feature map of a scene and human model.
    pub fn new(world: &World, cfg: &HumanModelConfig) -> Self {
        let actions: Vec<Control> = cfg
            .accel_grid
            .iter()
            .flat_map(|&u| cfg.steer_grid.iter().map(move |&d| Control::new(d, u)))
            .collect();
        let grid = actions
            .chunks(LANES)
            .map(|block| {
                let n = block.len();
                let prepared =
                    PreparedGrid::new(&block.iter().map(|&a| world.human.prepare(a)).collect::<Vec<_>>());
                let pad = |src: &[f64]| {
                    let mut lanes = [0.0; LANES];
                    lanes[..n].copy_from_slice(src);
                    lanes
                };
                let steering: Vec<f64> = block
                    .iter()
                    .map(|a| (a.steer / world.human.steer_max).powi(2))
                    .collect();
                GridBlock {
                    accel: pad(&prepared.accel),
                    beta: pad(&prepared.beta),
                    sin_beta: pad(&prepared.sin_beta),
                    steering: pad(&steering),
                    n,
                }
            })
            .collect();
        Self {
            world: world.clone(),
            actions,
            grid,
            safety_lateral_margin: cfg.safety_lateral_margin,
            safety_far_weight: cfg.safety_far_weight,
            safety_collision: cfg.safety_collision,
            inv: Reciprocals {
                progress_scale: 1.0 / (world.human.v_max * world.dt),
                half_lane: 1.0 / (0.5 * world.road.lane_width),
                heading_scale: 1.0 / cfg.heading_scale,
                safety_length: 1.0 / cfg.safety_length,
                safety_far_length: 1.0 / cfg.safety_far_length,
                safety_min_gap: 1.0 / cfg.safety_min_gap,
            },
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
    /// distances normalised by the control bounds. The control is first clipped to the human
    /// car's bounds (what the car applies), so that a huge one cannot overflow the distances.
    pub fn nearest_action(&self, c: Control) -> usize {
        let p = &self.world.human;
        let c = p.clip(c);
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
        let mut steering = [0.0; LANES];
        steering[0] = (a_h.steer / w.human.steer_max).powi(2);
        let mut lanes = [[0.0; LANES]; N_FEATURES];
        self.lanes_into(s, (&next.robot, &robot_box), &human, (&steering, 1), &mut lanes);
        crate::lanes::from_fn(|k| lanes[k][0])
    }

    /// The features of the first n ≤ [`LANES`] human cars of `humans` (lane i < n reached from
    /// `s` by the action whose steering feature is `steering.0[i]`, n = `steering.1`; lanes n..
    /// of `steering.0` are 0) against one robot car on the next state (`robot`: the car and its
    /// footprint), into the lanes of `out`. Every loop
    /// but the footprint overlap test (reached only by the lanes within reach) runs over all
    /// [`LANES`] lanes, so it vectorises; lanes n.. hold values to be ignored.
    #[inline(always)]
    fn lanes_into(
        &self,
        s: &JointState,
        robot: (&VehicleState, &OrientedBox),
        humans: &CarLanes,
        (steering, n): (&[f64; LANES], usize),
        out: &mut FeatureLanes,
    ) {
        self.safety_lanes_into(robot, humans, n, &mut out[SAFETY]);
        self.robot_free_lanes_into(s, humans, steering, out);
    }

    /// The features that do not depend on the robot car (progress, lane, heading, steering)
    /// of the human cars `humans` reached from `s` by the actions whose steering features are
    /// `steering`, into `out` (its safety lanes untouched).
    #[inline(always)]
    fn robot_free_lanes_into(
        &self,
        s: &JointState,
        humans: &CarLanes,
        steering: &[f64; LANES],
        out: &mut FeatureLanes,
    ) {
        let w = &self.world;
        let inv = &self.inv;
        let [progress, _, lane, heading, steer] = out;
        for (p, x) in progress.iter_mut().zip(&humans.x) {
            *p = -(x - s.human.x) * inv.progress_scale;
        }
        for (l, y) in lane.iter_mut().zip(&humans.y) {
            *l = ((y - w.road.human_lane_y) * inv.half_lane).powi(2);
        }
        for (h, theta) in heading.iter_mut().zip(&humans.theta) {
            *h = (theta * inv.heading_scale).powi(2);
        }
        *steer = *steering;
    }

    /// The safety feature of the first n ≤ [`LANES`] human cars of `humans` against the robot
    /// car on the next state (`robot_next` with footprint `robot_box`), into `safety` (lanes
    /// n.. hold values to be ignored).
    #[inline(always)]
    fn safety_lanes_into(
        &self,
        (robot_next, robot_box): (&VehicleState, &OrientedBox),
        humans: &CarLanes,
        n: usize,
        safety: &mut [f64; LANES],
    ) {
        let n = n.min(LANES);
        let w = &self.world;
        let hp = &w.human;
        let inv = &self.inv;
        let half_lengths = 0.5 * (w.robot.length + hp.length);
        let lateral_limit = 0.5 * (w.robot.width + hp.width) + self.safety_lateral_margin;
        // The safety barrier before its exponential: bumper-to-bumper gap (m, ≥ 0), whether
        // the footprints overlap laterally, and −gap/ℓ (overlapping) or −gap/ℓ_far.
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
                * if overlapping[i] {
                    inv.safety_length
                } else {
                    inv.safety_far_length
                };
        }
        for x in e.iter_mut() {
            *x = exp_branchless(*x);
        }
        for i in 0..LANES {
            safety[i] = self.barrier(overlapping[i], gap[i], e[i]);
        }
        // A collision takes the barrier's full height; the separating-axis test runs only for
        // the lanes within reach.
        for i in 0..n {
            if reach[i] && robot_box.reached_car_overlaps(&humans.get(i), hp.length, hp.width) {
                safety[i] = 1.0 + self.safety_collision;
            }
        }
    }

    /// The safety feature of a step without a collision, from the barrier (lateral overlap,
    /// gap) and `e` = its exponential: exp(−gap/ℓ) plus the linear collision barrier while
    /// the footprints overlap laterally, the far-field term w_far·exp(−gap/ℓ_far) otherwise
    /// (a collision takes the barrier's full height, 1 + the collision barrier's). Both cases
    /// are evaluated and one selected, so a loop over lanes vectorises.
    #[inline(always)]
    fn barrier(&self, overlapping: bool, gap: f64, e: f64) -> f64 {
        let near = e + self.safety_collision * (1.0 - gap * self.inv.safety_min_gap).max(0.0);
        let far = self.safety_far_weight * e;
        if overlapping {
            near
        } else {
            far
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
    /// (identical result).
    #[inline(always)]
    pub fn table_into_prepared(&self, s: &JointState, a_r: &PreparedControl, out: &mut [Features]) {
        debug_assert_eq!(out.len(), self.actions.len());
        let (robot_next, robot_box) = self.robot_after(s, a_r);
        let mut lanes = [[0.0; LANES]; N_FEATURES];
        let mut humans = CarLanes::default();
        for (b, rows) in out.chunks_mut(LANES).enumerate() {
            self.block_into(s, (&robot_next, &robot_box), b, &mut lanes, &mut humans);
            for (i, row) in rows.iter_mut().enumerate() {
                *row = crate::lanes::from_fn(|k| lanes[k][i]);
            }
        }
    }

    /// The feature table of state `s` with the robot's held action prepared as in
    /// [`FeatureModel::table_into_prepared`], in blocks of lanes (`out` made for A actions):
    /// the layout the planner's policies read. A rollout prepares each robot action once, for
    /// its own step and as the action the human sees at the next.
    #[inline(always)]
    pub fn lane_table_into(&self, s: &JointState, a_r: &PreparedControl, out: &mut FeatureTable) {
        let w = &self.world;
        self.lane_table_after(s, &w.robot.advance_prepared(s.robot, a_r, w.dt, w.substeps), out);
    }

    /// [`FeatureModel::lane_table_into`] with the robot car after the step under its held
    /// action already advanced (`robot_next`; rollouts advance theirs side by side).
    #[inline(always)]
    pub fn lane_table_after(&self, s: &JointState, robot_next: &VehicleState, out: &mut FeatureTable) {
        debug_assert_eq!(out.n_actions, self.actions.len());
        let w = &self.world;
        let robot_box = OrientedBox::of_car(robot_next, w.robot.length, w.robot.width);
        for (b, (lanes, humans)) in out.blocks.iter_mut().zip(&mut out.cars).enumerate() {
            self.block_into(s, (robot_next, &robot_box), b, lanes, humans);
        }
    }

    /// [`FeatureModel::lane_table_after`] for another robot car when `out` already holds the
    /// table of the same state: the human cars and every feature but safety do not depend on
    /// the robot, so only the safety lanes are evaluated again, against `robot_next` (the
    /// same bits as the whole table). Rollouts whose human cars start a step from one shared
    /// state (the first step of the Stackelberg follower, the second of the Boltzmann human)
    /// evaluate the rest once.
    #[inline(always)]
    pub fn lane_table_safety_after(&self, robot_next: &VehicleState, out: &mut FeatureTable) {
        debug_assert_eq!(out.n_actions, self.actions.len());
        let w = &self.world;
        let robot_box = OrientedBox::of_car(robot_next, w.robot.length, w.robot.width);
        for ((lanes, humans), g) in out.blocks.iter_mut().zip(&out.cars).zip(&self.grid) {
            self.safety_lanes_into((robot_next, &robot_box), humans, g.n, &mut lanes[SAFETY]);
        }
    }

    /// The robot car after the step from `s` under its held action `a_r`, and its footprint.
    #[inline(always)]
    fn robot_after(&self, s: &JointState, a_r: &PreparedControl) -> (VehicleState, OrientedBox) {
        let w = &self.world;
        let robot_next = w.robot.advance_prepared(s.robot, a_r, w.dt, w.substeps);
        (
            robot_next,
            OrientedBox::of_car(&robot_next, w.robot.length, w.robot.width),
        )
    }

    /// Block `b` of the feature table (grid actions b·[`LANES`] …) of state `s` into `lanes`,
    /// the robot car after the step being `robot_next` with footprint `robot_box`; the block's
    /// human cars after the step into `humans`.
    #[inline(always)]
    fn block_into(
        &self,
        s: &JointState,
        robot: (&VehicleState, &OrientedBox),
        b: usize,
        lanes: &mut FeatureLanes,
        humans: &mut CarLanes,
    ) {
        let w = &self.world;
        let g = &self.grid[b];
        w.human.advance_lanes_padded(
            s.human,
            &g.accel,
            &g.beta,
            &g.sin_beta,
            g.n,
            w.dt,
            w.substeps,
            humans,
        );
        self.lanes_into(s, robot, humans, (&g.steering, g.n), lanes);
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
    fn lane_table_holds_the_rows_of_the_table_over_two_blocks() {
        let cfg = HumanModelConfig {
            steer_grid: vec![-0.5, -0.25, 0.0, 0.25, 0.5],
            ..HumanModelConfig::default()
        };
        let m = FeatureModel::new(&World::new(&WorldConfig::default()), &cfg);
        assert!(m.n_actions() > LANES && !m.n_actions().is_multiple_of(LANES));
        let held = Control::new(0.2, -0.1);
        // Far apart, then the robot cutting in just ahead (barrier, overlaps).
        for (x, y) in [(30.0, 10.0), (9.0, 2.5), (5.0, 0.5)] {
            let mut s = m.world().reset();
            s.robot.x = x;
            s.robot.y = y;
            let mut lanes = FeatureTable::new(m.n_actions());
            m.lane_table_into(&s, &m.world().robot.prepare(held), &mut lanes);
            for (a, row) in m.table(&s, held).iter().enumerate() {
                assert_eq!(lanes.row(a), *row, "{x} {y} {a}");
                assert_eq!(*row, m.features(&s, held, m.actions()[a]), "{x} {y} {a}");
            }
            assert_eq!(FeatureTable::from_rows(&m.table(&s, held)), lanes);
        }
    }

    #[test]
    fn a_table_of_another_robot_car_needs_only_its_safety_lanes() {
        let m = model();
        let w = m.world();
        let mut s = w.reset();
        s.robot.x = 9.0;
        s.robot.y = 2.0;
        let robot_of = |x: f64, y: f64| VehicleState { x, y, ..s.robot };
        let mut reused = FeatureTable::new(m.n_actions());
        m.lane_table_after(&s, &robot_of(30.0, 3.5), &mut reused);
        // Far, cutting in just ahead (barrier), overlapping (collision height).
        for (x, y) in [(40.0, 3.5), (14.0, 0.5), (2.0, 0.2)] {
            let robot = robot_of(x, y);
            let mut whole = FeatureTable::new(m.n_actions());
            m.lane_table_after(&s, &robot, &mut whole);
            let before = reused.row(0)[SAFETY];
            m.lane_table_safety_after(&robot, &mut reused);
            assert_eq!(reused, whole, "robot at ({x}, {y})");
            assert_ne!(
                before,
                whole.row(0)[SAFETY],
                "the cases differ in safety ({x}, {y})"
            );
        }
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
