//! The task cost c_task (SPEC §5, *[ours]*): the per-step [`TaskTerm`]s that the CVaR gate
//! wraps (collision, worst-case pursuer, proximity, lane, heading, control effort) and the terminal lane cost
//! outside it, with the box clearance they use.

use super::{CostTerm, StepView};
use crate::human::policy::exp_branchless;
use crate::plan::TaskCostConfig;
use crate::sim::collision::{OrientedBox, OrientedRect};
use crate::sim::{JointState, World};

/// The sub-terms of the task cost c_task *\[ours\]*; see [`TaskCostConfig`] for the
/// scales. Each variant carries its weight and the geometry it needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskTerm {
    /// `weight` when the footprints on s^{t+1} overlap (oriented-rectangle test).
    Collision {
        /// Cost of an overlapping step.
        weight: f64,
        /// Robot footprint (length, width).
        robot: (f64, f64),
        /// Human footprint (length, width).
        human: (f64, f64),
    },
    /// `weight` when the robot's footprint on s^{t+1} overlaps the footprint of the *worst-case
    /// pursuer*: the human of the rollout's start state driven straight at full acceleration
    /// for t + 1 steps ([`super::StepView::pursuer`]). The collision term checks the predicted
    /// human only; this one keeps every plan clear of a human that does not slow down, whatever
    /// the prediction says (docs/model.md §6).
    Pursuit {
        /// Cost of a step whose robot footprint overlaps the pursuer's.
        weight: f64,
        /// Robot footprint (length, width).
        robot: (f64, f64),
        /// Human footprint (length, width).
        human: (f64, f64),
    },
    /// Barrier `weight · exp(−c / length)` on the clearance c between the footprints'
    /// axis-aligned bounding boxes (negative when they interpenetrate): the bumper gap when
    /// the cars overlap laterally, the side gap when they overlap longitudinally. The boxes
    /// of rotated footprints include the heading, so the clearance never exceeds the true one.
    Proximity {
        /// Barrier weight.
        weight: f64,
        /// Barrier length scale (m).
        length: f64,
        /// Robot footprint (length, width).
        robot: (f64, f64),
        /// Human footprint (length, width).
        human: (f64, f64),
    },
    /// `weight · ((y_R − lane_y) / lane_width)²`: distance to the human's lane centre.
    Lane {
        /// Weight.
        weight: f64,
        /// Centre of the human's lane (m).
        lane_y: f64,
        /// Lane width (m).
        lane_width: f64,
    },
    /// `weight · ((y_R − lane_y) / lane_width)²` on the rollout's end state only: a
    /// cost-to-go for the lane deviation left at the end of the horizon. It is a soft cost
    /// outside the CVaR gate (it is not a per-step cost and would otherwise gate every
    /// rollout that starts far from the lane).
    LaneTerminal {
        /// Weight.
        weight: f64,
        /// Centre of the human's lane (m).
        lane_y: f64,
        /// Lane width (m).
        lane_width: f64,
    },
    /// `weight · (θ_R / scale)²`.
    Heading {
        /// Weight.
        weight: f64,
        /// Heading scale (rad).
        scale: f64,
    },
    /// `weight · (δ / δ_max)²`.
    SteerEffort {
        /// Weight.
        weight: f64,
        /// Steering bound (rad).
        steer_max: f64,
    },
    /// `weight · (u / u_max)²`.
    AccelEffort {
        /// Weight.
        weight: f64,
        /// Acceleration bound (m/s²).
        accel_max: f64,
    },
    /// `weight · ((v_max − v_R) / (v_max − v_min))²`.
    Speed {
        /// Weight.
        weight: f64,
        /// Robot speed bounds (m/s).
        v_min: f64,
        /// Robot speed bounds (m/s).
        v_max: f64,
    },
    /// `weight` when the robot's centre is off the road.
    Offroad {
        /// Cost of an off-road step.
        weight: f64,
        /// Road edges (m).
        y_min: f64,
        /// Road edges (m).
        y_max: f64,
    },
}

/// A step's footprints with their axes evaluated once for every task term that tests them:
/// the robot's and the human's on s^{t+1} and the worst-case pursuer's, for one pair of
/// car dimensions (robot (length, width), human (length, width)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprints {
    dims: ((f64, f64), (f64, f64)),
    robot: OrientedBox,
    human: OrientedBox,
    pursuer: Option<OrientedBox>,
}

impl Footprints {
    /// The footprints of `st.after` and `st.pursuer` for the given car dimensions.
    #[inline]
    pub fn of(st: &StepView<'_>, robot: (f64, f64), human: (f64, f64)) -> Self {
        let pursuer = st.pursuer.map(|p| OrientedBox::of_car(p, human.0, human.1));
        Self::with_pursuer(st.after, robot, human, pursuer)
    }

    /// The footprints of `s` with the pursuer's box already built (with the human's
    /// dimensions): the planner builds each pursuer box once for every rollout.
    #[inline]
    pub fn with_pursuer(
        s: &JointState,
        robot: (f64, f64),
        human: (f64, f64),
        pursuer: Option<OrientedBox>,
    ) -> Self {
        let cars = OrientedBox::new_lanes(&[
            OrientedRect::of_car(&s.robot, robot.0, robot.1),
            OrientedRect::of_car(&s.human, human.0, human.1),
        ]);
        Self::from_boxes(robot, human, cars, pursuer)
    }

    /// The footprints from the robot's and the human's boxes (`cars`, built with the
    /// dimensions `robot` and `human`) and the pursuer's: the planner builds the boxes of
    /// many rollouts' steps side by side ([`OrientedBox::new_lanes`]).
    #[inline(always)]
    pub fn from_boxes(
        robot: (f64, f64),
        human: (f64, f64),
        cars: [OrientedBox; 2],
        pursuer: Option<OrientedBox>,
    ) -> Self {
        Self {
            dims: (robot, human),
            robot: cars[0],
            human: cars[1],
            pursuer,
        }
    }

    /// `given` if it was built for these dimensions, else the footprints built afresh into
    /// `fresh`.
    #[inline]
    fn for_dims<'a>(
        given: Option<&'a Self>,
        fresh: &'a mut Option<Self>,
        st: &StepView<'_>,
        robot: (f64, f64),
        human: (f64, f64),
    ) -> &'a Self {
        match given {
            Some(fp) if fp.dims == (robot, human) => fp,
            _ => fresh.insert(Self::of(st, robot, human)),
        }
    }
}

/// Clearance between the axis-aligned bounding boxes of the two footprints (m): the larger
/// of the longitudinal and lateral box gaps, negative when the boxes overlap.
#[inline]
pub fn box_clearance(s: &JointState, robot: (f64, f64), human: (f64, f64)) -> f64 {
    let r = OrientedBox::of_car(&s.robot, robot.0, robot.1);
    r.aabb_clearance(&OrientedBox::of_car(&s.human, human.0, human.1))
}

impl TaskTerm {
    /// Every task sub-term of a configuration, in breakdown order.
    pub fn all(cfg: &TaskCostConfig, world: &World) -> Vec<TaskTerm> {
        let robot = (world.robot.length, world.robot.width);
        let human = (world.human.length, world.human.width);
        vec![
            TaskTerm::Collision {
                weight: cfg.collision,
                robot,
                human,
            },
            TaskTerm::Pursuit {
                weight: cfg.pursuit,
                robot,
                human,
            },
            TaskTerm::Proximity {
                weight: cfg.proximity,
                length: cfg.proximity_length,
                robot,
                human,
            },
            TaskTerm::Lane {
                weight: cfg.lane,
                lane_y: world.road.human_lane_y,
                lane_width: world.road.lane_width,
            },
            TaskTerm::LaneTerminal {
                weight: cfg.lane_terminal,
                lane_y: world.road.human_lane_y,
                lane_width: world.road.lane_width,
            },
            TaskTerm::Heading {
                weight: cfg.heading,
                scale: cfg.heading_scale,
            },
            TaskTerm::SteerEffort {
                weight: cfg.steer_effort,
                steer_max: world.robot.steer_max,
            },
            TaskTerm::AccelEffort {
                weight: cfg.accel_effort,
                accel_max: world.robot.accel_max,
            },
            TaskTerm::Speed {
                weight: cfg.speed,
                v_min: world.robot.v_min,
                v_max: world.robot.v_max,
            },
            TaskTerm::Offroad {
                weight: cfg.offroad,
                y_min: world.road.y_min,
                y_max: world.road.y_max,
            },
        ]
    }
}

impl CostTerm for TaskTerm {
    /// Every task term is part of the per-step c_task that the CVaR gate reads, but the
    /// terminal lane cost.
    fn in_gate(&self) -> bool {
        !matches!(self, TaskTerm::LaneTerminal { .. })
    }

    fn name(&self) -> &'static str {
        match self {
            TaskTerm::Collision { .. } => "task.collision",
            TaskTerm::Pursuit { .. } => "task.pursuit",
            TaskTerm::Proximity { .. } => "task.proximity",
            TaskTerm::Lane { .. } => "task.lane",
            TaskTerm::LaneTerminal { .. } => "task.lane_terminal",
            TaskTerm::Heading { .. } => "task.heading",
            TaskTerm::SteerEffort { .. } => "task.steer_effort",
            TaskTerm::AccelEffort { .. } => "task.accel_effort",
            TaskTerm::Speed { .. } => "task.speed",
            TaskTerm::Offroad { .. } => "task.offroad",
        }
    }

    #[inline]
    fn cost(&self, st: &StepView<'_>) -> f64 {
        self.cost_in(st, None)
    }
}

impl TaskTerm {
    /// [`CostTerm::cost`] with the step's footprints already built (the planner builds them
    /// once per step for the collision, pursuit and proximity terms); `footprints` built for
    /// other car dimensions than the term's are ignored.
    #[inline]
    pub fn cost_in(&self, st: &StepView<'_>, footprints: Option<&Footprints>) -> f64 {
        self.cost_lanes(&[*st], footprints.map(std::array::from_ref))[0]
    }

    /// [`TaskTerm::cost_in`] of L steps side by side (`footprints[i]` built for `st[i]`), bit
    /// for bit the result step by step: the variant is matched once, and the arithmetic of
    /// every term but the overlap tests runs in loops over the lanes, so it vectorises.
    #[inline(always)]
    pub fn cost_lanes<const L: usize>(
        &self,
        st: &[StepView<'_>; L],
        footprints: Option<&[Footprints; L]>,
    ) -> [f64; L] {
        let mut out = [0.0; L];
        match *self {
            TaskTerm::Collision { weight, robot, human } => {
                for (i, o) in out.iter_mut().enumerate() {
                    let mut fresh = None;
                    let fp =
                        Footprints::for_dims(footprints.map(|f| &f[i]), &mut fresh, &st[i], robot, human);
                    *o = if fp.robot.overlaps(&fp.human) { weight } else { 0.0 };
                }
            }
            TaskTerm::Pursuit { weight, robot, human } => {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = match st[i].pursuer {
                        Some(_) if weight > 0.0 => {
                            let mut fresh = None;
                            let fp = Footprints::for_dims(
                                footprints.map(|f| &f[i]),
                                &mut fresh,
                                &st[i],
                                robot,
                                human,
                            );
                            if fp.pursuer.is_some_and(|p| fp.robot.overlaps(&p)) {
                                weight
                            } else {
                                0.0
                            }
                        }
                        _ => 0.0,
                    };
                }
            }
            TaskTerm::Proximity {
                weight,
                length,
                robot,
                human,
            } => {
                let mut x = [0.0; L];
                for (i, x) in x.iter_mut().enumerate() {
                    let mut fresh = None;
                    let fp =
                        Footprints::for_dims(footprints.map(|f| &f[i]), &mut fresh, &st[i], robot, human);
                    *x = -fp.robot.aabb_clearance(&fp.human) / length;
                }
                for (o, x) in out.iter_mut().zip(x) {
                    *o = weight * exp_branchless(x);
                }
            }
            TaskTerm::Lane {
                weight,
                lane_y,
                lane_width,
            } => {
                for (o, st) in out.iter_mut().zip(st) {
                    *o = weight * ((st.after.robot.y - lane_y) / lane_width).powi(2);
                }
            }
            TaskTerm::LaneTerminal {
                weight,
                lane_y,
                lane_width,
            } => {
                for (o, st) in out.iter_mut().zip(st) {
                    let v = weight * ((st.after.robot.y - lane_y) / lane_width).powi(2);
                    *o = if st.terminal { v } else { 0.0 };
                }
            }
            TaskTerm::Heading { weight, scale } => {
                for (o, st) in out.iter_mut().zip(st) {
                    *o = weight * (st.after.robot.theta / scale).powi(2);
                }
            }
            TaskTerm::SteerEffort { weight, steer_max } => {
                for (o, st) in out.iter_mut().zip(st) {
                    *o = weight * (st.action.steer / steer_max).powi(2);
                }
            }
            TaskTerm::AccelEffort { weight, accel_max } => {
                for (o, st) in out.iter_mut().zip(st) {
                    *o = weight * (st.action.accel / accel_max).powi(2);
                }
            }
            TaskTerm::Speed { weight, v_min, v_max } => {
                for (o, st) in out.iter_mut().zip(st) {
                    *o = weight * ((v_max - st.after.robot.v) / (v_max - v_min)).powi(2);
                }
            }
            TaskTerm::Offroad { weight, y_min, y_max } => {
                for (o, st) in out.iter_mut().zip(st) {
                    *o = if (y_min..=y_max).contains(&st.after.robot.y) {
                        0.0
                    } else {
                        weight
                    };
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::PlannerConfig;
    use crate::sim::Control;
    use crate::sim::WorldConfig;

    /// A step that stays at `s` under `action`, at φ = b_y = 0.5, interacting.
    fn view<'a>(
        s: &'a JointState,
        action: Control,
        pursuer: Option<&'a crate::sim::VehicleState>,
    ) -> StepView<'a> {
        StepView {
            step: 0,
            before: s,
            after: s,
            action,
            prev_action: action,
            phi: 0.5,
            b_y: 0.5,
            interacting: true,
            terminal: false,
            pursuer,
        }
    }

    #[test]
    fn task_terms_scale_against_tau() {
        let world = World::new(&WorldConfig::default());
        let cfg = PlannerConfig::default();
        let terms = TaskTerm::all(&cfg.task, &world);
        let task = |s: &JointState, a: Control| {
            let v = view(s, a, None);
            terms.iter().map(|t| t.cost(&v)).sum::<f64>()
        };
        // Overlapping footprints: far above τ.
        let mut s = world.reset();
        s.robot.y = 0.0;
        s.robot.x = 6.0;
        assert!(task(&s, Control::default()) > 40.0 * cfg.cvar.tau);
        // Merged 13 m ahead, aligned, at speed: well below τ.
        s.robot.x = 13.0;
        assert!(task(&s, Control::default()) < 0.2 * cfg.cvar.tau);
        // In its own lane at the start with a hard steer: still well below τ.
        let s = world.reset();
        assert!(task(&s, Control::new(-0.5, 0.5)) < 0.4 * cfg.cvar.tau);
        // Lane cost by hand: 0.5·(10/10)² at the start.
        let lane = terms.iter().find(|t| t.name() == "task.lane").unwrap();
        assert!((lane.cost(&view(&s, Control::default(), None)) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn every_smooth_task_term_and_the_offroad_charge_by_hand() {
        // The defaults of §6 (lane 0.5, terminal lane 7, heading 0.1 at a 0.5 rad scale,
        // efforts 0.05 each, speed 0.2 over the robot's 0.75–1.5 m/s, off-road 20 outside
        // the road's y ∈ [−5, 15] m), at a robot 4 m from the human lane's centre, heading
        // 0.25 rad, at 1.125 m/s, steering 0.25 rad and braking 0.25 m/s².
        let world = World::new(&WorldConfig::default());
        let terms = TaskTerm::all(&PlannerConfig::default().task, &world);
        let mut s = world.reset();
        s.robot.x = 40.0;
        s.robot.y = 4.0;
        s.robot.theta = 0.25;
        s.robot.v = 1.125;
        let action = Control::new(0.25, -0.25);
        // Every term reads the state after the step and the step's own action.
        let before = world.reset();
        let cost = |name: &str, s: &JointState, terminal: bool| {
            let term = terms.iter().find(|t| t.name() == name).unwrap();
            term.cost(&StepView {
                terminal,
                before: &before,
                prev_action: Control::default(),
                ..view(s, action, None)
            })
        };
        let by_hand = [
            ("task.lane", 0.5 * 0.4 * 0.4),
            ("task.heading", 0.1 * 0.5 * 0.5),
            ("task.steer_effort", 0.05 * 0.5 * 0.5),
            ("task.accel_effort", 0.05 * 0.5 * 0.5),
            ("task.speed", 0.2 * 0.5 * 0.5),
            ("task.offroad", 0.0),
        ];
        for (name, want) in by_hand {
            let got = cost(name, &s, false);
            assert!((got - want).abs() < 1e-15, "{name}: {got} against {want}");
        }
        assert_eq!(cost("task.lane_terminal", &s, false), 0.0);
        assert!((cost("task.lane_terminal", &s, true) - 7.0 * 0.4 * 0.4).abs() < 1e-14);
        // The road's edges are on it; a centimetre beyond either is not.
        for (y, want) in [(15.0, 0.0), (15.01, 20.0), (-5.0, 0.0), (-5.01, 20.0)] {
            s.robot.y = y;
            assert_eq!(cost("task.offroad", &s, false), want, "y = {y}");
        }
    }

    #[test]
    fn the_pursuit_term_charges_an_overlap_with_the_pursuer_only() {
        let world = World::new(&WorldConfig::default());
        let cfg = PlannerConfig::default();
        let terms = TaskTerm::all(&cfg.task, &world);
        let pursuit = terms.iter().find(|t| t.name() == "task.pursuit").unwrap();
        // Merged 10 m ahead (2 m bumper gap) of the predicted human.
        let mut s = world.reset();
        s.robot.y = 0.0;
        s.robot.x = 10.0;
        let mut pursuer = s.human;
        let cost = |term: &TaskTerm, p: Option<&crate::sim::VehicleState>| {
            term.cost(&view(&s, Control::default(), p))
        };
        assert_eq!(cost(pursuit, None), 0.0, "no pursuer outside a rollout");
        assert_eq!(cost(pursuit, Some(&pursuer)), 0.0, "2 m clear");
        pursuer.x = 2.5;
        assert_eq!(cost(pursuit, Some(&pursuer)), cfg.task.pursuit);
        assert!(pursuit.in_gate());
        let off = TaskTerm::Pursuit {
            weight: 0.0,
            robot: (8.0, 4.0),
            human: (8.0, 4.0),
        };
        assert_eq!(cost(&off, Some(&pursuer)), 0.0);
    }

    #[test]
    fn box_clearance_is_the_bumper_gap_when_aligned() {
        let mut s = JointState::default();
        s.robot.x = 12.0;
        assert!((box_clearance(&s, (8.0, 4.0), (8.0, 4.0)) - 4.0).abs() < 1e-12);
        s.robot.x = 3.0;
        s.robot.y = 5.0;
        assert!((box_clearance(&s, (8.0, 4.0), (8.0, 4.0)) - 1.0).abs() < 1e-12);
        s.robot.theta = 0.5;
        assert!(
            box_clearance(&s, (8.0, 4.0), (8.0, 4.0)) < 1.0,
            "a rotated car is wider"
        );
    }
}
