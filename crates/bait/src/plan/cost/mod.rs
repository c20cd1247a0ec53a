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

mod belief;
mod gate;
mod scores;
mod task;

pub use belief::{cost_infl, cost_transparent_assertive, cost_trust, BeliefShape, BeliefSource, BeliefTerm};
pub use gate::{CvarGate, Risk};
pub use scores::Scores;
pub use task::{box_clearance, Footprints, TaskTerm};

use super::rollout::Rollouts;
use super::PlannerConfig;
use crate::human::latent::entropy_bits;
use crate::sim::collision::{OrientedBox, OrientedRect};
use crate::sim::{Control, JointState, VehicleParams, VehicleState, World};
use std::sync::Arc;

/// What a cost term sees of one rollout step t: s^t, s^{t+1}, a_R^t, the action before it
/// and the surrogate's latent estimates after the step.
#[derive(Debug, Clone, Copy)]
pub struct StepView<'a> {
    /// The step's index t within the rollout (0: the step from the plan's start state).
    pub step: usize,
    /// s^t.
    pub before: &'a JointState,
    /// s^{t+1}.
    pub after: &'a JointState,
    /// a_R^t (clipped).
    pub action: Control,
    /// a_R^{t−1}: the action before this one (for t = 0 the robot's action held at the plan's
    /// start, the last one it applied), so a term can charge the change of action (a jerk or
    /// rate cost).
    pub prev_action: Control,
    /// φ̂^{t+1}.
    pub phi: f64,
    /// b_y^{t+1}.
    pub b_y: f64,
    /// I_int(s^{t+1}).
    pub interacting: bool,
    /// t is the last horizon step (s^{t+1} is the rollout's end state).
    pub terminal: bool,
    /// The worst-case pursuer at t + 1: the human of the rollout's start state driven straight
    /// (zero steering) at its full acceleration for t + 1 steps, as [`Objective::score`] sets it
    /// for [`TaskTerm::Pursuit`]; `None` outside a planner's rollout.
    pub pursuer: Option<&'a VehicleState>,
}

impl<'a> StepView<'a> {
    /// Step `t` of rollout `k` of `ro`, with the worst-case pursuer at t + 1.
    #[inline(always)]
    pub fn of_rollout(ro: &'a Rollouts, k: usize, t: usize, pursuer: &'a VehicleState) -> Self {
        let i = ro.idx(k, t);
        StepView {
            step: t,
            before: ro.before(k, t),
            after: &ro.states[i],
            action: ro.actions[i],
            prev_action: if t == 0 { ro.start.held } else { ro.actions[i - 1] },
            phi: ro.phi[i],
            b_y: ro.b_y[i],
            interacting: ro.interacting[i],
            terminal: t + 1 == ro.horizon(),
            pursuer: Some(pursuer),
        }
    }
}

/// One separately weighted term of the objective, scored per rollout step: the extension
/// point for a user's own cost (a jerk or comfort term, say: [`StepView::prev_action`] gives
/// the action before the step's), registered on the objective with
/// [`Objective::register`] (or [`crate::plan::Planner::register_term`]) from any crate. Its
/// value appears by name in the per-step breakdown (the `costs` column of `steps.csv`).
///
/// # Examples
///
/// ```
/// use bait::plan::{CostTerm, StepView};
///
/// /// Squared lateral acceleration v²·sin β / l_r of the robot, an in-cabin comfort cost.
/// #[derive(Debug)]
/// struct Comfort { weight: f64, half_length: f64 }
///
/// impl CostTerm for Comfort {
///     fn name(&self) -> &'static str { "comfort.lateral" }
///     fn cost(&self, step: &StepView<'_>) -> f64 {
///         let beta = (0.5 * step.action.steer.tan()).atan();
///         let a_lat = step.after.robot.v.powi(2) * beta.sin() / self.half_length;
///         self.weight * a_lat * a_lat
///     }
/// }
/// assert!(!Comfort { weight: 1.0, half_length: 4.0 }.in_gate());
/// ```
pub trait CostTerm: Send + Sync + std::fmt::Debug {
    /// The term's name in breakdowns and logs (`task.lane`, `belief.influence`, …).
    fn name(&self) -> &'static str;
    /// The (weighted) cost of one rollout step.
    fn cost(&self, step: &StepView<'_>) -> f64;
    /// Whether the term is part of c_task, inside the CVaR gate of eq. task_constraint (its
    /// values enter μ and σ); otherwise it is a soft cost added to J_k only.
    fn in_gate(&self) -> bool {
        false
    }
}

/// Why [`Objective::register`] refused a cost term.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RegisterError {
    /// Another term of the objective has the name.
    #[error("cost term name {0:?} is already used by a term of the objective")]
    Duplicate(&'static str),
    /// The name is empty or holds a character of the breakdown's format.
    #[error("cost term name {0:?} is empty or holds ';', '=', ',', a quote or whitespace (the `costs` column's format)")]
    BadName(&'static str),
}

/// The planner's objective: task sub-terms wrapped by the CVaR gate, the terms a user
/// registered (inside the gate or soft, as each says), plus belief terms.
///
/// # Examples
///
/// ```
/// use bait::plan::{BeliefTerm, CostTerm, Objective, StepView};
/// use bait::sim::World;
/// use bait::Config;
///
/// #[derive(Debug)]
/// struct Speeding;
/// impl CostTerm for Speeding {
///     fn name(&self) -> &'static str { "user.speeding" }
///     fn cost(&self, step: &StepView<'_>) -> f64 { (step.after.robot.v - 1.2).max(0.0) }
/// }
///
/// let cfg = Config::default();
/// let world = World::new(&cfg.world);
/// let mut objective = Objective::new(&cfg.planner, &world, BeliefTerm::arbitrated(&cfg.planner, 0.0));
/// objective.register(std::sync::Arc::new(Speeding)).unwrap();
/// assert!(objective.term_names().contains(&"user.speeding"));
/// // A name is registered once.
/// assert!(objective.register(std::sync::Arc::new(Speeding)).is_err());
/// ```
#[derive(Debug, Clone)]
pub struct Objective {
    /// The task sub-terms; with the registered terms in the gate, their sum is c_task.
    pub task: Vec<TaskTerm>,
    /// Terms registered by the user, in registration order.
    pub custom: Vec<Arc<dyn CostTerm>>,
    /// The gate wrapping c_task.
    pub gate: CvarGate,
    /// The belief terms; their sum is C_belief.
    pub belief: Vec<BeliefTerm>,
    /// The human car, Δt and sub-steps, to drive the worst-case pursuer of [`StepView::pursuer`].
    pursuer_car: (VehicleParams, f64, usize),
    /// The robot's and the human's footprint (length, width), for [`Footprints`].
    footprint_dims: ((f64, f64), (f64, f64)),
}

impl PartialEq for Objective {
    /// Equal built-in terms and the same registered terms (the same instances).
    fn eq(&self, other: &Self) -> bool {
        self.task == other.task
            && self.pursuer_car == other.pursuer_car
            && self.footprint_dims == other.footprint_dims
            && self.gate == other.gate
            && self.belief == other.belief
            && self.custom.len() == other.custom.len()
            && self
                .custom
                .iter()
                .zip(&other.custom)
                .all(|(a, b)| Arc::ptr_eq(a, b))
    }
}

impl Objective {
    /// The configured task cost and gate with the given belief terms.
    pub fn new(cfg: &PlannerConfig, world: &World, belief: Vec<BeliefTerm>) -> Self {
        Self {
            task: TaskTerm::all(&cfg.task, world),
            custom: Vec::new(),
            gate: CvarGate::new(&cfg.cvar),
            belief,
            pursuer_car: (world.human, world.dt, world.substeps),
            footprint_dims: (
                (world.robot.length, world.robot.width),
                (world.human.length, world.human.width),
            ),
        }
    }

    /// Adds a user's term after the built-in task terms. Its name must be new to the
    /// objective and fit the breakdown's `name=value;…` format (not empty; no `;`, `=`, `,`,
    /// quote or whitespace). Buffers sized for the objective (see [`Objective::scores`]) no
    /// longer fit: the planner's MPPI makes its own again before its next plan.
    pub fn register(&mut self, term: Arc<dyn CostTerm>) -> Result<(), RegisterError> {
        let name = term.name();
        if name.is_empty() || name.chars().any(|c| c.is_whitespace() || ";=,\"'".contains(c)) {
            return Err(RegisterError::BadName(name));
        }
        if self.term_names_iter().any(|n| n == name) {
            return Err(RegisterError::Duplicate(name));
        }
        self.custom.push(term);
        Ok(())
    }

    /// Every term before the belief terms (task, then registered), in breakdown order.
    fn leading_terms(&self) -> impl Iterator<Item = &dyn CostTerm> {
        self.task
            .iter()
            .map(|t| t as &dyn CostTerm)
            .chain(self.custom.iter().map(|t| &**t))
    }

    /// Number of terms (task, registered, then belief).
    pub fn n_terms(&self) -> usize {
        self.task.len() + self.custom.len() + self.belief.len()
    }

    /// The term names in breakdown order.
    pub fn term_names(&self) -> Vec<&'static str> {
        self.term_names_iter().collect()
    }

    /// [`Objective::term_names`] without collecting them.
    pub(crate) fn term_names_iter(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.leading_terms()
            .map(CostTerm::name)
            .chain(self.belief.iter().map(CostTerm::name))
    }

    /// Whether `scores` has one slot per term of this objective (task and registered terms,
    /// then belief terms).
    pub(crate) fn fits(&self, scores: &Scores) -> bool {
        scores.n_task == self.task.len() + self.custom.len() && scores.n_belief == self.belief.len()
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
        Scores::new(self.task.len() + self.custom.len(), self.belief.len(), k, h)
    }

    /// Scores every rollout step and every rollout (no allocation).
    pub fn score(&self, ro: &Rollouts, out: &mut Scores) {
        self.score_with(ro, out, false);
    }

    /// [`Objective::score`] with the rollouts shared out over the rayon pool (the same result:
    /// each rollout's scores depend on that rollout alone).
    pub fn score_parallel(&self, ro: &Rollouts, out: &mut Scores) {
        self.score_with(ro, out, true);
    }

    fn score_with(&self, ro: &Rollouts, out: &mut Scores, parallel: bool) {
        let (k_n, h) = (ro.samples(), ro.horizon());
        let n_task = self.task.len() + self.custom.len();
        assert!(
            out.k == k_n && out.h == h && out.n_task == n_task && out.n_belief == self.belief.len(),
            "score buffers do not match the rollouts and the objective"
        );
        // The worst-case pursuer is the same for every rollout: it depends on s^0 only.
        let (car, dt, substeps) = self.pursuer_car;
        let full = Control::new(0.0, car.accel_max);
        let mut p = ro.before(0, 0).human;
        for slot in out.pursuer.iter_mut() {
            p = car.advance(p, full, dt, substeps);
            *slot = (p, OrientedBox::of_car(&p, car.length, car.width));
        }
        let n_terms = out.n_terms();
        let pursuer = &out.pursuer;
        let score = |(b, (terms, task, task_soft, belief, risk, total))| {
            pulp::Arch::new().dispatch(ScoreBlock::<SCORE_LANES> {
                objective: self,
                ro,
                k0: b * SCORE_LANES,
                pursuer,
                out: BlockScores {
                    terms,
                    task,
                    task_soft,
                    belief,
                    risk,
                    total,
                },
            });
        };
        let (per_term, per_step) = (n_terms * h * SCORE_LANES, h * SCORE_LANES);
        if parallel {
            use rayon::prelude::*;
            (
                out.terms.par_chunks_mut(per_term),
                out.task.par_chunks_mut(per_step),
                out.task_soft.par_chunks_mut(per_step),
                out.belief.par_chunks_mut(per_step),
                out.risk.par_chunks_mut(SCORE_LANES),
                out.total.par_chunks_mut(SCORE_LANES),
            )
                .into_par_iter()
                .enumerate()
                .for_each(score);
        } else {
            out.terms
                .chunks_mut(per_term)
                .zip(out.task.chunks_mut(per_step))
                .zip(out.task_soft.chunks_mut(per_step))
                .zip(out.belief.chunks_mut(per_step))
                .zip(out.risk.chunks_mut(SCORE_LANES))
                .zip(out.total.chunks_mut(SCORE_LANES))
                .map(|(((((a, b), c), d), e), f)| (a, b, c, d, e, f))
                .enumerate()
                .for_each(score);
        }
    }

    /// Scores the n ≤ L rollouts k0 … k0 + n − 1 into their share of the buffers, step by
    /// step side by side; `pursuer` is the worst-case pursuer and its footprint at every
    /// horizon step. The footprints and the built-in task terms run in loops over the
    /// rollouts ([`OrientedBox::new_lanes`], [`TaskTerm::cost_lanes`]), the registered and the
    /// belief terms rollout by rollout; every sum runs in the same order as for one rollout.
    #[inline(always)]
    fn score_block<const L: usize>(
        &self,
        ro: &Rollouts,
        k0: usize,
        pursuer: &[(VehicleState, OrientedBox)],
        out: BlockScores<'_>,
    ) {
        let n = out.total.len().min(L);
        if n == 0 {
            return;
        }
        let h = ro.horizon();
        let n_task = self.task.len() + self.custom.len();
        let n_terms = n_task + self.belief.len();
        let (robot_dims, human_dims) = self.footprint_dims;
        for (t, (pursuer_state, pursuer_box)) in pursuer.iter().enumerate().take(h) {
            // Lanes n.. repeat rollout n − 1 and are not stored.
            let views: [StepView<'_>; L] =
                crate::lanes::from_fn(|i| StepView::of_rollout(ro, k0 + i.min(n - 1), t, pursuer_state));
            // The footprints' axes once for every task term that tests them.
            let robots = OrientedBox::new_lanes(&crate::lanes::map(&views, |v| {
                OrientedRect::of_car(&v.after.robot, robot_dims.0, robot_dims.1)
            }));
            let humans = OrientedBox::new_lanes(&crate::lanes::map(&views, |v| {
                OrientedRect::of_car(&v.after.human, human_dims.0, human_dims.1)
            }));
            let footprints: [Footprints; L] = crate::lanes::from_fn(|i| {
                Footprints::from_boxes(robot_dims, human_dims, [robots[i], humans[i]], Some(*pursuer_box))
            });
            let (mut task, mut soft) = ([0.0; L], [0.0; L]);
            let mut add = |j: usize, in_gate: bool, v: &[f64; L]| {
                for i in 0..n {
                    out.terms[(i * n_terms + j) * h + t] = v[i];
                    if in_gate {
                        task[i] += v[i];
                    } else {
                        soft[i] += v[i];
                    }
                }
            };
            for (j, term) in self.task.iter().enumerate() {
                add(j, term.in_gate(), &term.cost_lanes(&views, Some(&footprints)));
            }
            for (j, term) in self.custom.iter().enumerate() {
                // Called for the n rollouts only (a user's term may count its calls or be
                // costly; the padding lanes are not stored). Its NaN or ±∞ makes the rollout
                // unusable: it counts as +∞ (gated when the term is in the gate, J_k = +∞
                // either way), never NaN.
                let mut values = [0.0; L];
                for (v, view) in values.iter_mut().zip(&views).take(n) {
                    *v = finite_or_infinite(term.cost(view));
                }
                add(self.task.len() + j, term.in_gate(), &values);
            }
            for (i, view) in views.iter().enumerate().take(n) {
                // H(φ̂) and H(b_y) once per step for every belief term reading them.
                let mut entropy = [None; 2];
                let mut belief = 0.0;
                for (j, term) in self.belief.iter().enumerate() {
                    let cached = &mut entropy[term.source as usize];
                    let v = term.cost_given_entropy(view, |x| *cached.get_or_insert_with(|| entropy_bits(x)));
                    out.terms[(i * n_terms + n_task + j) * h + t] = v;
                    belief += v;
                }
                out.task[i * h + t] = task[i];
                out.task_soft[i * h + t] = soft[i];
                out.belief[i * h + t] = belief;
            }
        }
        for i in 0..n {
            let steps = i * h..(i + 1) * h;
            let risk = self.gate.risk(&out.task[steps.clone()]);
            let soft: f64 = out.task[steps.clone()].iter().sum::<f64>()
                + out.task_soft[steps.clone()].iter().sum::<f64>()
                + out.belief[steps].iter().sum::<f64>();
            let total = soft + self.gate.penalty_of(&risk);
            out.risk[i] = risk;
            out.total[i] = if total.is_finite() { total } else { f64::INFINITY };
        }
    }
}

/// `v` if finite, else +∞ (a registered term's NaN or −∞ included).
#[inline(always)]
fn finite_or_infinite(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}

/// Rollouts [`Objective::score`] scores side by side (as many as the rollouts advance
/// together, [`super::rollout::BLOCK`]).
const SCORE_LANES: usize = super::rollout::BLOCK;

/// [`Objective::score_block`] under `pulp`'s dispatch, so the scoring's loops (inlined into
/// it) are compiled for the widest instruction set the CPU offers.
struct ScoreBlock<'a, const L: usize> {
    objective: &'a Objective,
    ro: &'a Rollouts,
    k0: usize,
    pursuer: &'a [(VehicleState, OrientedBox)],
    out: BlockScores<'a>,
}

impl<const L: usize> pulp::WithSimd for ScoreBlock<'_, L> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            objective,
            ro,
            k0,
            pursuer,
            out,
        } = self;
        objective.score_block::<L>(ro, k0, pursuer, out);
    }
}

/// Consecutive rollouts' share of the [`Scores`] buffers (rollout-major, as in [`Scores`]).
struct BlockScores<'a> {
    /// The rollouts' term values, `[k][term][t]`.
    terms: &'a mut [f64],
    task: &'a mut [f64],
    task_soft: &'a mut [f64],
    belief: &'a mut [f64],
    risk: &'a mut [Risk],
    total: &'a mut [f64],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::Posterior;
    use crate::plan::{HumanPredictor, Surrogate};
    use crate::Config;
    use rand::{Rng, SeedableRng};

    #[test]
    fn a_rollout_steps_view_gives_its_index_and_the_action_before_it() {
        // A jerk or rate term needs a_R^{t−1}: the held action at t = 0, the rollout's own after.
        let mut ro = Rollouts::new(2, 3);
        ro.start.held = Control::new(0.1, 0.2);
        for (i, a) in ro.actions.iter_mut().enumerate() {
            *a = Control::new(i as f64, -(i as f64));
        }
        let pursuer = VehicleState::default();
        for k in 0..2 {
            for t in 0..3 {
                let v = StepView::of_rollout(&ro, k, t, &pursuer);
                assert_eq!(v.step, t);
                assert_eq!(v.action, ro.actions[ro.idx(k, t)]);
                let before = if t == 0 {
                    ro.start.held
                } else {
                    ro.actions[ro.idx(k, t - 1)]
                };
                assert_eq!(v.prev_action, before, "rollout {k}, step {t}");
            }
        }
    }

    /// Squared steering, registered as a user's soft term.
    #[derive(Debug)]
    struct Steering;
    impl CostTerm for Steering {
        fn name(&self) -> &'static str {
            "user.steering"
        }
        fn cost(&self, step: &StepView<'_>) -> f64 {
            step.action.steer * step.action.steer
        }
    }

    /// eq. BAIT-adapt's β weighs the influence and trust terms only: the Belief-Entropy
    /// Stackelberg reward has eq. cost_infl's shape but is not arbitrated.
    #[test]
    fn beta_leaves_the_entropy_reward_alone() {
        let cfg = Config::default();
        let mut belief = BeliefTerm::arbitrated(&cfg.planner, 0.0);
        belief.push(BeliefTerm {
            shape: BeliefShape::EntropyReward(cfg.planner.belief_entropy),
            source: BeliefSource::YieldBelief,
            weight: 1.0,
        });
        let mut objective = Objective::new(&cfg.planner, &World::new(&cfg.world), belief);
        objective.set_beta(0.75);
        let weights: Vec<f64> = objective.belief.iter().map(|t| t.weight).collect();
        assert_eq!(weights, [0.75, 0.25, 1.0]);
        assert_eq!(
            objective.term_names()[objective.n_terms() - 3..],
            ["belief.influence", "belief.trust", "belief.entropy"]
        );
    }

    /// The scored breakdown (footprints built once per step, entropies cached per step, no
    /// dynamic dispatch for the built-in terms; in parallel or not) is bit for bit what each
    /// term's own [`CostTerm::cost`] gives on the step's view.
    #[test]
    fn scores_equal_each_terms_own_cost_in_parallel_or_not() {
        let cfg = Config::default();
        let sur = Surrogate::new(
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            &cfg.planner,
            HumanPredictor::ExpectedBoltzmann { eta: cfg.human.eta },
        );
        let mut belief = BeliefTerm::arbitrated(&cfg.planner, 0.3);
        belief.push(BeliefTerm {
            shape: BeliefShape::EntropyReward(cfg.planner.belief_entropy),
            source: BeliefSource::YieldBelief,
            weight: 1.0,
        });
        let mut objective = Objective::new(&cfg.planner, sur.world(), belief);
        objective.register(Arc::new(Steering)).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut state = sur.world().reset();
        // Close enough that some rollouts collide, overlap the pursuer or leave the road.
        state.robot.x = 7.0;
        state.robot.y = 4.0;
        let posterior = Posterior {
            phi: 0.4,
            z: [0.6, 0.75, 1.0, 1.0, 0.1],
            b_y: 0.6,
            phi_var: 0.0,
        };
        let start = sur.start(&state, Control::default(), &posterior);
        // Not a multiple of the 8 rollouts scored side by side: the last block is partial.
        let (k, h) = (45, 5);
        let mut ro = Rollouts::new(k, h);
        for a in ro.actions.iter_mut() {
            *a = Control::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
        }
        let mut table = crate::human::features::FeatureTable::new(sur.features().n_actions());
        ro.run(&start, &sur, &mut table);
        let mut seq = objective.scores(k, h);
        let mut par = objective.scores(k, h);
        objective.score(&ro, &mut seq);
        objective.score_parallel(&ro, &mut par);
        assert_eq!(seq, par);
        let (car, dt, substeps) = objective.pursuer_car;
        let names = objective.term_names();
        let terms: Vec<&dyn CostTerm> = objective
            .leading_terms()
            .chain(objective.belief.iter().map(|t| t as &dyn CostTerm))
            .collect();
        let mut nonzero = vec![false; terms.len()];
        for kk in 0..k {
            let mut pursuer = start.state.human;
            for t in 0..h {
                pursuer = car.advance(pursuer, Control::new(0.0, car.accel_max), dt, substeps);
                let view = StepView::of_rollout(&ro, kk, t, &pursuer);
                for (j, term) in terms.iter().enumerate() {
                    let want = term.cost(&view);
                    assert_eq!(
                        seq.term(j, kk)[t].to_bits(),
                        want.to_bits(),
                        "{} k {kk} t {t}",
                        names[j]
                    );
                    nonzero[j] |= want != 0.0;
                }
            }
            // The step sums and the rollout's total, in the order of the terms.
            let n_task = objective.task.len() + objective.custom.len();
            let gated: Vec<bool> = objective.leading_terms().map(|t| t.in_gate()).collect();
            let mut sums = [0.0; 3];
            for t in 0..h {
                let (mut task, mut soft, mut belief) = (0.0, 0.0, 0.0);
                for j in 0..terms.len() {
                    let v = seq.term(j, kk)[t];
                    match gated.get(j) {
                        Some(true) => task += v,
                        Some(false) => soft += v,
                        None => belief += v,
                    }
                }
                assert_eq!(
                    [seq.task_of(kk)[t], seq.task_soft_of(kk)[t], seq.belief_of(kk)[t]],
                    [task, soft, belief]
                );
                assert_eq!(n_task, gated.len());
                sums = [sums[0] + task, sums[1] + soft, sums[2] + belief];
            }
            let risk = objective.gate.risk(seq.task_of(kk));
            let total = sums[0] + sums[1] + sums[2] + objective.gate.penalty_of(&risk);
            assert_eq!(
                seq.total[kk],
                if total.is_finite() { total } else { f64::INFINITY }
            );
            assert_eq!(seq.risk[kk], risk);
        }
        // Every term but the off-road one was exercised.
        for (j, name) in names.iter().enumerate() {
            assert!(nonzero[j] || *name == "task.offroad", "{name} is 0 on every step");
        }
    }
}
