//! Separately weighted, named cost terms and the CVaR gate (paper §IV-B, SPEC §5).
//!
//! Like Nav2's MPPI critics, every term scores each rollout step on its own and the
//! [`Objective`] keeps every term's value per step ([`Scores`]), so the chosen plan carries a
//! named breakdown. Unlike Nav2 there is no shared mutable "critic data": the [`CvarGate`]
//! *wraps* the task term — it consumes the per-step task cost c_task of a rollout directly.
//!
//! The objective of rollout k (eq. general_objective with the documented deviation below) is
//!
//! J_k = Σ_t c_task(k, t) + c_end(k) + Σ_t C_belief(k, t) + M·𝟙[μ_k + η_r·σ_k > τ],
//!
//! where c_task is the sum of the per-step [`TaskTerm`]s, C_belief the sum of the
//! [`BeliefTerm`]s (eq. BAIT-adapt and its variants), μ_k, σ_k the mean and (population)
//! standard deviation of c_task over the rollout's H steps (eq. task_constraint), and c_end
//! the terminal lane cost ([`TaskTerm::LaneTerminal`], weight 7 by default: a cost-to-go for
//! the lane deviation left beyond the horizon, docs/model.md §7), which is a soft cost outside
//! the gate.
//!
//! **Deviation (SPEC §5):** the paper's eq. task_constraint replaces the task cost by the gate
//! alone. Outside the interaction zone C_belief is 0, so with the gate alone every feasible
//! rollout would cost 0 and the planner would have no direction; we therefore keep the task
//! cost both as a soft cost (Σ_t c_task) and as the hard gate.

use super::rollout::Rollouts;
use super::{BeliefWeights, CvarConfig, PlannerConfig};
use crate::human::latent::entropy_bits;
use crate::sim::{Control, JointState, OrientedRect, World};

/// What a cost term sees of one rollout step t: s^t, s^{t+1}, a_R^t and the surrogate's
/// latent estimates after the step.
#[derive(Debug, Clone, Copy)]
pub struct StepView<'a> {
    /// s^t.
    pub before: &'a JointState,
    /// s^{t+1}.
    pub after: &'a JointState,
    /// a_R^t (clipped).
    pub action: Control,
    /// φ̂^{t+1}.
    pub phi: f64,
    /// b_y^{t+1}.
    pub b_y: f64,
    /// I_int(s^{t+1}).
    pub interacting: bool,
    /// t is the last horizon step (s^{t+1} is the rollout's end state).
    pub terminal: bool,
}

/// One separately weighted term of the objective, scored per rollout step.
pub trait CostTerm {
    /// The term's name in breakdowns and logs (`task.lane`, `belief.influence`, …).
    fn name(&self) -> &'static str;
    /// The (weighted) cost of one rollout step.
    fn cost(&self, step: &StepView<'_>) -> f64;
}

/// The sub-terms of the task cost c_task *\[ours\]*; see [`super::TaskCostConfig`] for the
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

/// Half extents (along x, along y) of a car's footprint at heading θ.
#[inline]
fn half_extents(theta: f64, (length, width): (f64, f64)) -> (f64, f64) {
    let (s, c) = theta.sin_cos();
    (
        0.5 * (length * c.abs() + width * s.abs()),
        0.5 * (length * s.abs() + width * c.abs()),
    )
}

/// Clearance between the axis-aligned bounding boxes of the two footprints (m): the larger
/// of the longitudinal and lateral box gaps, negative when the boxes overlap.
#[inline]
pub fn box_clearance(s: &JointState, robot: (f64, f64), human: (f64, f64)) -> f64 {
    let (rx, ry) = half_extents(s.robot.theta, robot);
    let (hx, hy) = half_extents(s.human.theta, human);
    let dx = (s.robot.x - s.human.x).abs() - rx - hx;
    let dy = (s.robot.y - s.human.y).abs() - ry - hy;
    dx.max(dy)
}

impl TaskTerm {
    /// Whether the term is part of the per-step c_task that the CVaR gate reads (every term
    /// but the terminal lane cost).
    pub fn in_gate(&self) -> bool {
        !matches!(self, TaskTerm::LaneTerminal { .. })
    }

    /// Every task sub-term of a configuration, in breakdown order.
    pub fn all(cfg: &super::TaskCostConfig, world: &World) -> Vec<TaskTerm> {
        let robot = (world.robot.length, world.robot.width);
        let human = (world.human.length, world.human.width);
        vec![
            TaskTerm::Collision {
                weight: cfg.collision,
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
    fn name(&self) -> &'static str {
        match self {
            TaskTerm::Collision { .. } => "task.collision",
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
        let s = st.after;
        match *self {
            TaskTerm::Collision { weight, robot, human } => {
                let r = OrientedRect::of_car(&s.robot, robot.0, robot.1);
                let h = OrientedRect::of_car(&s.human, human.0, human.1);
                if r.overlaps(&h) {
                    weight
                } else {
                    0.0
                }
            }
            TaskTerm::Proximity {
                weight,
                length,
                robot,
                human,
            } => weight * (-box_clearance(s, robot, human) / length).exp(),
            TaskTerm::Lane {
                weight,
                lane_y,
                lane_width,
            } => weight * ((s.robot.y - lane_y) / lane_width).powi(2),
            TaskTerm::LaneTerminal {
                weight,
                lane_y,
                lane_width,
            } => {
                if st.terminal {
                    weight * ((s.robot.y - lane_y) / lane_width).powi(2)
                } else {
                    0.0
                }
            }
            TaskTerm::Heading { weight, scale } => weight * (s.robot.theta / scale).powi(2),
            TaskTerm::SteerEffort { weight, steer_max } => weight * (st.action.steer / steer_max).powi(2),
            TaskTerm::AccelEffort { weight, accel_max } => weight * (st.action.accel / accel_max).powi(2),
            TaskTerm::Speed { weight, v_min, v_max } => {
                weight * ((v_max - s.robot.v) / (v_max - v_min)).powi(2)
            }
            TaskTerm::Offroad { weight, y_min, y_max } => {
                if (y_min..=y_max).contains(&s.robot.y) {
                    0.0
                } else {
                    weight
                }
            }
        }
    }
}

/// eq. cost_infl: C_infl = w_e(1 − H(φ))² + w_d·φ².
#[inline]
pub fn cost_infl(phi: f64, w: BeliefWeights) -> f64 {
    let h = entropy_bits(phi);
    w.w_e * (1.0 - h).powi(2) + w.w_d * phi * phi
}

/// eq. cost_tran: C_trust = w_e·H(φ)² + w_d(1 − φ)².
#[inline]
pub fn cost_trust(phi: f64, w: BeliefWeights) -> f64 {
    let h = entropy_bits(phi);
    w.w_e * h * h + w.w_d * (1.0 - phi).powi(2)
}

/// The transparent-assertive ablation (paper §V-C): w_e·H(φ)² + w_d·φ².
#[inline]
pub fn cost_transparent_assertive(phi: f64, w: BeliefWeights) -> f64 {
    let h = entropy_bits(phi);
    w.w_e * h * h + w.w_d * phi * phi
}

/// The belief-entropy reward of the Belief-Entropy Stackelberg baseline, as a cost:
/// w_e·(1 − H(φ))².
#[inline]
pub fn cost_entropy(phi: f64, w_e: f64) -> f64 {
    w_e * (1.0 - entropy_bits(phi)).powi(2)
}

/// The shape of a belief term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BeliefShape {
    /// eq. cost_infl.
    Influence(BeliefWeights),
    /// eq. cost_tran.
    Trust(BeliefWeights),
    /// The transparent-assertive ablation w_e·H² + w_d·φ².
    TransparentAssertive(BeliefWeights),
    /// The belief-entropy reward w_e·(1 − H)².
    Entropy {
        /// Entropy weight w_e.
        w_e: f64,
    },
}

impl BeliefShape {
    /// The unweighted value at belief `phi`.
    #[inline]
    pub fn value(&self, phi: f64) -> f64 {
        match *self {
            BeliefShape::Influence(w) => cost_infl(phi, w),
            BeliefShape::Trust(w) => cost_trust(phi, w),
            BeliefShape::TransparentAssertive(w) => cost_transparent_assertive(phi, w),
            BeliefShape::Entropy { w_e } => cost_entropy(phi, w_e),
        }
    }
}

/// Which surrogate belief a belief term reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeliefSource {
    /// φ̂^{t+1}, propagated from the filter's posterior mean (BAIT).
    Phi,
    /// b_y^{t+1}, the geometric moving average alone (Belief-Entropy Stackelberg).
    YieldBelief,
}

/// A belief term `weight · shape(φ^{t+1}) · I_int(s^{t+1})`. With an influence term of weight
/// β and a trust term of weight 1 − β their sum is C_belief of eq. BAIT-adapt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeliefTerm {
    /// The shape.
    pub shape: BeliefShape,
    /// The belief it reads.
    pub source: BeliefSource,
    /// The weight (β or 1 − β for the arbitrated terms, 1 otherwise).
    pub weight: f64,
}

impl BeliefTerm {
    /// The two terms of eq. BAIT-adapt for arbitration `beta`: β·C_infl and (1 − β)·C_trust.
    pub fn arbitrated(cfg: &PlannerConfig, beta: f64) -> Vec<BeliefTerm> {
        vec![
            BeliefTerm {
                shape: BeliefShape::Influence(cfg.influence),
                source: BeliefSource::Phi,
                weight: beta,
            },
            BeliefTerm {
                shape: BeliefShape::Trust(cfg.trust),
                source: BeliefSource::Phi,
                weight: 1.0 - beta,
            },
        ]
    }
}

impl CostTerm for BeliefTerm {
    fn name(&self) -> &'static str {
        match self.shape {
            BeliefShape::Influence(_) => "belief.influence",
            BeliefShape::Trust(_) => "belief.trust",
            BeliefShape::TransparentAssertive(_) => "belief.transparent_assertive",
            BeliefShape::Entropy { .. } => "belief.entropy",
        }
    }

    #[inline]
    fn cost(&self, st: &StepView<'_>) -> f64 {
        if !st.interacting {
            return 0.0;
        }
        let phi = match self.source {
            BeliefSource::Phi => st.phi,
            BeliefSource::YieldBelief => st.b_y,
        };
        self.weight * self.shape.value(phi)
    }
}

/// The CVaR gate of eq. task_constraint: M·𝟙[μ + η_r·σ > τ] on a rollout's task costs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CvarGate {
    /// Risk aversion η_r.
    pub eta_r: f64,
    /// Threshold τ.
    pub tau: f64,
    /// Penalty M.
    pub penalty: f64,
}

/// The gate's reading of one rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Risk {
    /// μ: mean task cost per step.
    pub mean: f64,
    /// σ: population standard deviation of the per-step task cost.
    pub std: f64,
    /// μ + η_r·σ (+∞ if not finite).
    pub value: f64,
    /// Whether the rollout is gated (value > τ).
    pub gated: bool,
}

impl CvarGate {
    /// The gate of a configuration.
    pub fn new(cfg: &CvarConfig) -> Self {
        Self {
            eta_r: cfg.eta_r,
            tau: cfg.tau,
            penalty: cfg.penalty,
        }
    }

    /// Reads the per-step task costs of one rollout.
    pub fn risk(&self, task: &[f64]) -> Risk {
        let n = task.len() as f64;
        let mean = task.iter().sum::<f64>() / n;
        let var = task.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / n;
        let std = var.sqrt();
        let mut value = mean + self.eta_r * std;
        if !value.is_finite() {
            value = f64::INFINITY;
        }
        Risk {
            mean,
            std,
            value,
            gated: value > self.tau,
        }
    }

    /// The penalty the gate adds to a rollout's objective.
    #[inline]
    pub fn penalty_of(&self, risk: &Risk) -> f64 {
        if risk.gated {
            self.penalty
        } else {
            0.0
        }
    }
}

/// Every term's value for every rollout step, plus the per-rollout gate and totals.
/// Allocated once (see [`Scores::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    k: usize,
    h: usize,
    n_task: usize,
    n_belief: usize,
    /// Term values, laid out `[term][k * H + t]` (task terms first, then belief terms).
    pub terms: Vec<f64>,
    /// c_task per step (the gated task terms), K × H.
    pub task: Vec<f64>,
    /// Task terms outside the gate (the terminal lane cost) per step, K × H.
    pub task_soft: Vec<f64>,
    /// C_belief per step, K × H.
    pub belief: Vec<f64>,
    /// The gate's reading per rollout.
    pub risk: Vec<Risk>,
    /// J_k per rollout (+∞ if not finite).
    pub total: Vec<f64>,
}

impl Scores {
    /// Storage for an objective with `n_task` and `n_belief` terms over K × H steps.
    pub fn new(n_task: usize, n_belief: usize, k: usize, h: usize) -> Self {
        let n = k * h;
        let zero = Risk {
            mean: 0.0,
            std: 0.0,
            value: 0.0,
            gated: false,
        };
        Self {
            k,
            h,
            n_task,
            n_belief,
            terms: vec![0.0; (n_task + n_belief) * n],
            task: vec![0.0; n],
            task_soft: vec![0.0; n],
            belief: vec![0.0; n],
            risk: vec![zero; k],
            total: vec![0.0; k],
        }
    }

    /// Number of terms.
    pub fn n_terms(&self) -> usize {
        self.n_task + self.n_belief
    }

    /// Number of task sub-terms (the first terms).
    pub fn n_task_terms(&self) -> usize {
        self.n_task
    }

    /// Per-step values of term `j` for rollout `k` (length H).
    pub fn term(&self, j: usize, k: usize) -> &[f64] {
        let base = j * self.k * self.h + k * self.h;
        &self.terms[base..base + self.h]
    }

    /// Per-step c_task of rollout `k`.
    pub fn task_of(&self, k: usize) -> &[f64] {
        &self.task[k * self.h..(k + 1) * self.h]
    }

    /// Per-step task cost outside the gate of rollout `k`.
    pub fn task_soft_of(&self, k: usize) -> &[f64] {
        &self.task_soft[k * self.h..(k + 1) * self.h]
    }

    /// Per-step C_belief of rollout `k`.
    pub fn belief_of(&self, k: usize) -> &[f64] {
        &self.belief[k * self.h..(k + 1) * self.h]
    }
}

/// The planner's objective: task sub-terms wrapped by the CVaR gate, plus belief terms.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    /// The task sub-terms; their sum is c_task.
    pub task: Vec<TaskTerm>,
    /// The gate wrapping c_task.
    pub gate: CvarGate,
    /// The belief terms; their sum is C_belief.
    pub belief: Vec<BeliefTerm>,
}

impl Objective {
    /// The configured task cost and gate with the given belief terms.
    pub fn new(cfg: &PlannerConfig, world: &World, belief: Vec<BeliefTerm>) -> Self {
        Self {
            task: TaskTerm::all(&cfg.task, world),
            gate: CvarGate::new(&cfg.cvar),
            belief,
        }
    }

    /// Number of terms (task, then belief).
    pub fn n_terms(&self) -> usize {
        self.task.len() + self.belief.len()
    }

    /// The term names in breakdown order.
    pub fn term_names(&self) -> Vec<&'static str> {
        self.task
            .iter()
            .map(CostTerm::name)
            .chain(self.belief.iter().map(CostTerm::name))
            .collect()
    }

    /// Sets the arbitration β of eq. BAIT-adapt: influence terms get weight β, trust terms
    /// 1 − β; other terms are left alone.
    pub fn set_beta(&mut self, beta: f64) {
        for t in &mut self.belief {
            match t.shape {
                BeliefShape::Influence(_) => t.weight = beta,
                BeliefShape::Trust(_) => t.weight = 1.0 - beta,
                _ => {}
            }
        }
    }

    /// Storage matching this objective for K × H steps.
    pub fn scores(&self, k: usize, h: usize) -> Scores {
        Scores::new(self.task.len(), self.belief.len(), k, h)
    }

    /// Scores every rollout step and every rollout (no allocation).
    pub fn score(&self, ro: &Rollouts, out: &mut Scores) {
        let (k_n, h) = (ro.samples(), ro.horizon());
        assert!(
            out.k == k_n && out.h == h && out.n_task == self.task.len() && out.n_belief == self.belief.len(),
            "score buffers do not match the rollouts and the objective"
        );
        let kh = k_n * h;
        let n_task = self.task.len();
        for k in 0..k_n {
            for t in 0..h {
                let i = ro.idx(k, t);
                let view = StepView {
                    before: ro.before(k, t),
                    after: &ro.states[i],
                    action: ro.actions[i],
                    phi: ro.phi[i],
                    b_y: ro.b_y[i],
                    interacting: ro.interacting[i],
                    terminal: t + 1 == h,
                };
                let (mut task, mut soft) = (0.0, 0.0);
                for (j, term) in self.task.iter().enumerate() {
                    let v = term.cost(&view);
                    out.terms[j * kh + i] = v;
                    if term.in_gate() {
                        task += v;
                    } else {
                        soft += v;
                    }
                }
                let mut belief = 0.0;
                for (j, term) in self.belief.iter().enumerate() {
                    let v = term.cost(&view);
                    out.terms[(n_task + j) * kh + i] = v;
                    belief += v;
                }
                out.task[i] = task;
                out.task_soft[i] = soft;
                out.belief[i] = belief;
            }
            let risk = self.gate.risk(out.task_of(k));
            let soft: f64 = out.task_of(k).iter().sum::<f64>()
                + out.task_soft_of(k).iter().sum::<f64>()
                + out.belief_of(k).iter().sum::<f64>();
            let total = soft + self.gate.penalty_of(&risk);
            out.risk[k] = risk;
            out.total[k] = if total.is_finite() { total } else { f64::INFINITY };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WorldConfig;

    fn w(w_e: f64, w_d: f64) -> BeliefWeights {
        BeliefWeights { w_e, w_d }
    }

    #[test]
    fn belief_costs_match_hand_computation() {
        // H(0.5) = 1 bit.
        assert!((cost_infl(0.5, w(0.8, 0.2)) - 0.2 * 0.25).abs() < 1e-15);
        assert!((cost_trust(0.5, w(0.9, 0.1)) - (0.9 + 0.1 * 0.25)).abs() < 1e-15);
        assert!((cost_transparent_assertive(0.5, w(0.9, 0.1)) - (0.9 + 0.025)).abs() < 1e-15);
        assert!(cost_entropy(0.5, 0.8).abs() < 1e-15);
        // φ = 0.11: H ≈ 0.499 915 bits.
        let h = entropy_bits(0.11);
        assert!((h - 0.499_915).abs() < 1e-6);
        assert!((cost_infl(0.11, w(0.8, 0.2)) - (0.8 * (1.0 - h).powi(2) + 0.2 * 0.0121)).abs() < 1e-15);
        assert!((cost_trust(0.11, w(0.9, 0.1)) - (0.9 * h * h + 0.1 * 0.89 * 0.89)).abs() < 1e-15);
        // The ends: H → 0.
        assert!((cost_infl(1.0, w(0.8, 0.2)) - 1.0).abs() < 1e-12);
        assert!(cost_trust(1.0, w(0.9, 0.1)).abs() < 1e-12);
        assert!((cost_trust(0.0, w(0.9, 0.1)) - 0.1).abs() < 1e-12);
        assert!((cost_transparent_assertive(1.0, w(0.9, 0.1)) - 0.1).abs() < 1e-12);
        assert!((cost_entropy(0.0, 0.8) - 0.8).abs() < 1e-12);
    }

    #[test]
    fn belief_terms_are_gated_by_the_interaction_indicator() {
        let cfg = PlannerConfig::default();
        let terms = BeliefTerm::arbitrated(&cfg, 0.25);
        let s = JointState::default();
        let mut view = StepView {
            before: &s,
            after: &s,
            action: Control::default(),
            phi: 0.3,
            b_y: 0.9,
            interacting: true,
            terminal: false,
        };
        let total: f64 = terms.iter().map(|t| t.cost(&view)).sum();
        let expect = 0.25 * cost_infl(0.3, cfg.influence) + 0.75 * cost_trust(0.3, cfg.trust);
        assert!((total - expect).abs() < 1e-15, "eq. BAIT-adapt");
        view.interacting = false;
        assert_eq!(terms.iter().map(|t| t.cost(&view)).sum::<f64>(), 0.0);
        // The yield-belief source reads b_y.
        view.interacting = true;
        let e = BeliefTerm {
            shape: BeliefShape::Entropy { w_e: 0.8 },
            source: BeliefSource::YieldBelief,
            weight: 1.0,
        };
        assert!((e.cost(&view) - cost_entropy(0.9, 0.8)).abs() < 1e-15);
    }

    #[test]
    fn cvar_gate_matches_hand_computation() {
        let g = CvarGate {
            eta_r: 1.0,
            tau: 2.5,
            penalty: 1e9,
        };
        // [1, 1, 1, 1, 1]: μ = 1, σ = 0.
        let r = g.risk(&[1.0; 5]);
        assert_eq!((r.mean, r.std, r.gated), (1.0, 0.0, false));
        // [0, 0, 0, 0, 5]: μ = 1, σ = 2 → 3 > 2.5.
        let r = g.risk(&[0.0, 0.0, 0.0, 0.0, 5.0]);
        assert!((r.mean - 1.0).abs() < 1e-15 && (r.std - 2.0).abs() < 1e-15);
        assert!(r.gated);
        assert_eq!(g.penalty_of(&r), 1e9);
        let r = g.risk(&[2.5; 5]);
        assert!(!r.gated, "exactly τ is not above τ");
        assert!(g.risk(&[f64::NAN; 5]).gated);
    }

    #[test]
    fn task_terms_scale_against_tau() {
        let world = World::new(&WorldConfig::default());
        let cfg = PlannerConfig::default();
        let terms = TaskTerm::all(&cfg.task, &world);
        let task = |s: &JointState, a: Control| {
            let v = StepView {
                before: s,
                after: s,
                action: a,
                phi: 0.5,
                b_y: 0.5,
                interacting: true,
                terminal: false,
            };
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
        let v = StepView {
            before: &s,
            after: &s,
            action: Control::default(),
            phi: 0.5,
            b_y: 0.5,
            interacting: true,
            terminal: false,
        };
        assert!((lane.cost(&v) - 0.5).abs() < 1e-15);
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
