//! The objective of eq. pseudo_label over one participant × condition sequence, with its
//! analytic gradient.
//!
//! For steps t = 1…T (all episodes of the sequence in play order)
//!
//! J = Σ_t [ −log π_H(a_H^t | s^t, ẑ^t) + λ_z ‖ẑ^t − z_tgt(φ̂^t)‖² + λ_φ (φ̂^t − b_y^t)² ]
//!     + μ_φ Σ_{t>1} (φ̂^t − φ̂^{t−1})² + μ_z Σ_{t>1, same episode} ‖ẑ^t − ẑ^{t−1}‖²,
//!
//! where the last two lines are C_smooth: φ carries over episode boundaries, z does not (the
//! physical state restarts). φ̂ is optimised in logit space, φ̂ = σ(u), so every iterate is a
//! valid belief. The policy is eq. boltzmann_policy over the recorded feature tables, so
//! ∂(−log π(a | z))/∂z = η (r̄_a − E_π[r̄]) on the two adapted weights.
//!
//! The parameter vector interleaves (u^t, ẑ_progress^t, ẑ_safety^t) per step.

use super::config::LabelConfig;
use bait::human::latent::{sigmoid, StrategyModel};
use bait::human::policy::SplitRow;

/// The data of one sequence the objective needs: per step the split feature rows of every
/// grid action, the observed action, the anchor b_y and whether the step starts an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceData {
    /// `rows[t * n_actions + a]`: the feature row of action a at step t (robot action held).
    pub rows: Vec<SplitRow>,
    /// Number of grid actions A.
    pub n_actions: usize,
    /// Observed grid action a_H^t.
    pub observed: Vec<usize>,
    /// Anchor b_y^t: the yield belief the human had when acting at t (see `docs/model.md`).
    pub anchor: Vec<f64>,
    /// True where step t is the first of an episode (no z smoothness to t − 1).
    pub episode_start: Vec<bool>,
}

impl SequenceData {
    /// Number of steps T.
    pub fn len(&self) -> usize {
        self.observed.len()
    }

    /// True for a sequence without steps.
    pub fn is_empty(&self) -> bool {
        self.observed.is_empty()
    }
}

/// The terms of J at one point, summed over the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Terms {
    /// Action negative log-likelihood Σ −log π.
    pub nll: f64,
    /// Coupling λ_z Σ ‖ẑ − z_tgt(φ̂)‖².
    pub coupling: f64,
    /// Anchor λ_φ Σ (φ̂ − b_y)².
    pub anchor: f64,
    /// φ smoothness.
    pub smooth_phi: f64,
    /// z smoothness.
    pub smooth_z: f64,
}

impl Terms {
    /// The objective J.
    pub fn total(&self) -> f64 {
        self.nll + self.coupling + self.anchor + self.smooth_phi + self.smooth_z
    }
}

/// Eq. pseudo_label for one sequence.
#[derive(Debug, Clone, Copy)]
pub struct Objective<'a> {
    /// The sequence.
    pub data: &'a SequenceData,
    /// Weights.
    pub cfg: &'a LabelConfig,
    /// Prototypes of z_tgt(φ).
    pub strategy: StrategyModel,
    /// Rationality η of the human model.
    pub eta: f64,
}

/// Variables per step: u = logit φ̂, ẑ_progress, ẑ_safety.
pub const VARS_PER_STEP: usize = 3;

impl Objective<'_> {
    /// Number of optimisation variables (3 T).
    pub fn dim(&self) -> usize {
        VARS_PER_STEP * self.data.len()
    }

    /// −log π(a_obs | z) at step t and its gradient with respect to (z_progress, z_safety),
    /// by one pass of an online log-sum-exp (no allocation).
    fn nll_step(&self, t: usize, z: [f64; 2]) -> (f64, [f64; 2]) {
        let a = self.data.n_actions;
        let rows = &self.data.rows[t * a..(t + 1) * a];
        let eta = self.eta;
        let (mut m, mut sum, mut ep, mut es) = (f64::NEG_INFINITY, 0.0, 0.0, 0.0);
        for r in rows {
            let l = r.logit(z, eta);
            if l > m {
                let scale = (m - l).exp();
                sum *= scale;
                ep *= scale;
                es *= scale;
                m = l;
            }
            let w = (l - m).exp();
            sum += w;
            ep += w * r.progress;
            es += w * r.safety;
        }
        let obs = &rows[self.data.observed[t]];
        let nll = m + sum.ln() - obs.logit(z, eta);
        let (ep, es) = (ep / sum, es / sum);
        (nll, [eta * (obs.progress - ep), eta * (obs.safety - es)])
    }

    /// The terms of J at `x`; with `grad`, also ∇J into it (same length as `x`).
    pub fn evaluate(&self, x: &[f64], mut grad: Option<&mut [f64]>) -> Terms {
        debug_assert_eq!(x.len(), self.dim());
        if let Some(g) = grad.as_deref_mut() {
            g.fill(0.0);
        }
        let cfg = self.cfg;
        let delta = [
            self.strategy.z_aggr[0] - self.strategy.z_cons[0],
            self.strategy.z_aggr[1] - self.strategy.z_cons[1],
        ];
        let mut terms = Terms::default();
        let mut prev: Option<(f64, [f64; 2])> = None;
        for t in 0..self.data.len() {
            let i = VARS_PER_STEP * t;
            let phi = sigmoid(x[i]);
            let z = [x[i + 1], x[i + 2]];
            let (nll, g_nll) = self.nll_step(t, z);
            terms.nll += nll;
            let target = self.strategy.target(phi);
            let r = [z[0] - target[0], z[1] - target[1]];
            terms.coupling += cfg.lambda_z * (r[0] * r[0] + r[1] * r[1]);
            let d_anchor = phi - self.data.anchor[t];
            terms.anchor += cfg.lambda_phi * d_anchor * d_anchor;
            // ∂J/∂φ̂^t and ∂J/∂ẑ^t of the per-step terms
            let mut g_phi =
                2.0 * cfg.lambda_phi * d_anchor - 2.0 * cfg.lambda_z * (r[0] * delta[0] + r[1] * delta[1]);
            let mut g_z = [
                g_nll[0] + 2.0 * cfg.lambda_z * r[0],
                g_nll[1] + 2.0 * cfg.lambda_z * r[1],
            ];
            let mut g_prev_phi = 0.0;
            let mut g_prev_z = [0.0; 2];
            if let Some((phi_p, z_p)) = prev {
                let dp = phi - phi_p;
                terms.smooth_phi += cfg.smooth_phi * dp * dp;
                g_phi += 2.0 * cfg.smooth_phi * dp;
                g_prev_phi = -2.0 * cfg.smooth_phi * dp;
                if !self.data.episode_start[t] {
                    let dz = [z[0] - z_p[0], z[1] - z_p[1]];
                    terms.smooth_z += cfg.smooth_z * (dz[0] * dz[0] + dz[1] * dz[1]);
                    g_z[0] += 2.0 * cfg.smooth_z * dz[0];
                    g_z[1] += 2.0 * cfg.smooth_z * dz[1];
                    g_prev_z = [-2.0 * cfg.smooth_z * dz[0], -2.0 * cfg.smooth_z * dz[1]];
                }
            }
            if let Some(g) = grad.as_deref_mut() {
                // chain rule through φ̂ = σ(u): dφ̂/du = φ̂(1 − φ̂)
                g[i] += g_phi * phi * (1.0 - phi);
                g[i + 1] += g_z[0];
                g[i + 2] += g_z[1];
                if t > 0 {
                    let j = i - VARS_PER_STEP;
                    let phi_p = prev.map_or(0.5, |p| p.0);
                    g[j] += g_prev_phi * phi_p * (1.0 - phi_p);
                    g[j + 1] += g_prev_z[0];
                    g[j + 2] += g_prev_z[1];
                }
            }
            prev = Some((phi, z));
        }
        terms
    }
}

/// A point, the cost there and the gradient there.
type Evaluated = (Vec<f64>, f64, Vec<f64>);

/// [`Objective`] as an `argmin` problem. The line search asks for the cost and then the
/// gradient at the same point, so one pass computes both and the gradient is kept for the
/// next call. It evaluates at most `budget` points: argmin's line search runs without a bound
/// of its own, and once L-BFGS stands where no step lowers the cost (tolerances of 0, or a
/// flat objective at the last bits) it can ask for points without end; past the budget each
/// call is an error, which ends the line search and, with it, the solve (`SolverExit`, the
/// best point kept).
#[derive(Debug)]
pub struct CachedObjective<'a> {
    /// The objective.
    pub objective: Objective<'a>,
    /// The last point evaluated, its cost and its gradient.
    last: std::cell::RefCell<Evaluated>,
    /// Points evaluated so far.
    evaluations: std::cell::Cell<u64>,
    /// The most points it evaluates.
    budget: u64,
}

impl<'a> CachedObjective<'a> {
    /// Wraps an objective that evaluates at most `budget` points.
    pub fn new(objective: Objective<'a>, budget: u64) -> Self {
        Self {
            objective,
            last: std::cell::RefCell::new((Vec::new(), 0.0, Vec::new())),
            evaluations: std::cell::Cell::new(0),
            budget,
        }
    }

    /// The cache holding the cost and gradient at `x` (evaluated unless `x` was the last
    /// point); an error once `budget` points have been evaluated.
    fn at(&self, x: &[f64]) -> Result<std::cell::RefMut<'_, Evaluated>, argmin::core::Error> {
        let mut last = self.last.borrow_mut();
        if last.0.as_slice() != x {
            if self.evaluations.get() >= self.budget {
                return Err(argmin::core::Error::msg(format!(
                    "the objective was evaluated {} times, the most a solve may take",
                    self.budget
                )));
            }
            self.evaluations.set(self.evaluations.get() + 1);
            let (ref mut point, ref mut cost, ref mut grad) = *last;
            point.clear();
            point.extend_from_slice(x);
            grad.resize(x.len(), 0.0);
            *cost = self.objective.evaluate(x, Some(grad)).total();
        }
        Ok(last)
    }
}

impl argmin::core::CostFunction for CachedObjective<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.at(x)?.1)
    }
}

impl argmin::core::Gradient for CachedObjective<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, x: &Self::Param) -> Result<Vec<f64>, argmin::core::Error> {
        Ok(self.at(x)?.2.clone())
    }
}
