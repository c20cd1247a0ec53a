//! The two-layer particle filter B^t = {φ^(i), w_φ^(i), {z^(i,j), w_z^(i,j)}_j}_i
//! (eq. pf_state) with its prediction, update and resampling steps (paper §IV-A, SPEC §4).
//!
//! One call of [`HierarchicalFilter::update`] per observed transition:
//!
//! 1. **validate** the transition and compute its A × 5 feature table once (the features do
//!    not depend on z, so every particle shares it); nothing is mutated if this fails;
//! 2. **predict**: φ by the mixture-Beta kernel, z by the OU step (eq. z_ou) toward
//!    z_tgt(φ^{t+1}) of its parent;
//! 3. **geometric proxy**: y^t from the lateral gap of the end state and its rate, b_y by
//!    eq. belief_proxy — only while I_int = 1 (see [`HierarchicalFilter::update`]);
//! 4. push the logit table (the split feature table times −η) and the observed action into
//!    the window of the last W steps;
//! 5. **z layer**: ℓ_z over the decayed window (eq. z_logll_history), soft inertia
//!    (eq. z_weight_update);
//! 6. **φ layer**: ℓ_φ = log Σ_j exp ℓ_z (eq. phi_logll_history), fused with the geometric
//!    likelihood N(b_y; φ, σ²) gated by I_int (eq. phi_weight_update);
//! 7. **resample** each layer when its ESS drops below `ess_fraction · N`: the φ layer by
//!    Liu–West kernel smoothing in logit space (a child copies its ancestor's z-ensemble),
//!    each z-ensemble systematically, then a fraction `z_injection` replaced by prior draws
//!    from p(z | φ^(i));
//! 8. a layer whose weights all vanish (all −∞ / NaN in log space) is re-initialised from
//!    its prior instead of ever carrying NaN.
//!
//! All buffers are allocated in [`HierarchicalFilter::new`]; `update` allocates nothing.

use super::likelihood::{produce_and_evaluate, window_log_likelihoods, LogitRow, Scratch, Window, BLOCK};
use super::resample::systematic;
use super::weights::{
    ess, fill_uniform, log_normal_pdf, normalise, normalise_log_weights, softmax_into, weights_from_log,
    LANES,
};
use super::{FilterConfig, Posterior};
use crate::human::features::{FeatureModel, Features, N_FEATURES};
use crate::human::latent::StrategyModel;
use crate::human::latent::{clamp_phi, ou_step, sigmoid, BetaKernel, YieldProxy};
use crate::human::policy::{full_z, SplitRow};
use crate::human::HumanModelConfig;
use crate::sim::Transition;
use rand::Rng;
use rand_distr::{Beta, Distribution, StandardNormal};

/// Why a transition was rejected. The filter is left exactly as it was before the call.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// A coordinate of the `from` or `to` state is NaN or infinite.
    #[error("non-finite `{which}` state in the transition")]
    NonFiniteState {
        /// `"from"` or `"to"`.
        which: &'static str,
    },
    /// The held robot action (the one the human saw) is NaN or infinite.
    #[error("non-finite held robot action in the transition")]
    NonFiniteControl,
    /// The observed human action is not an index of the action grid.
    #[error("human action index {index} is outside the action grid (A = {n_actions})")]
    ActionOutOfRange {
        /// The offending index.
        index: usize,
        /// Size A of the grid.
        n_actions: usize,
    },
    /// The state is finite but so extreme that the feature table, or the table scaled by the
    /// rationality η, overflows (e.g. a heading of 1e200 rad): the action likelihood cannot
    /// be evaluated.
    #[error("the feature table of the transition is not finite (state outside the human model's range)")]
    NonFiniteFeatures,
}

/// What the last [`HierarchicalFilter::update`] did (for logs and tests).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateDiagnostics {
    /// ESS of the φ layer after reweighting, before resampling.
    pub ess_phi: f64,
    /// Mean ESS of the z-ensembles after reweighting, before resampling.
    pub mean_ess_z: f64,
    /// The φ layer was resampled (Liu–West).
    pub resampled_phi: bool,
    /// Number of z-ensembles resampled.
    pub resampled_z: usize,
    /// The φ layer was re-initialised from its prior (all its weights vanished).
    pub reinit_phi: bool,
    /// Number of z-ensembles re-initialised from p(z | φ) (all their likelihoods vanished).
    pub reinit_z: usize,
    /// The instantaneous yield target y^t, when the geometric channel was active (I_int = 1).
    pub yield_target: Option<f64>,
}

/// The hierarchical particle filter over (φ, z) of paper §IV-A.
///
/// The particles, weights and b_y describe the human's latent state, which persists across
/// the episodes of a trial; only the action window is cleared by
/// [`begin_episode`](Self::begin_episode). Build one per trial.
#[derive(Debug, Clone)]
pub struct HierarchicalFilter {
    cfg: FilterConfig,
    features: FeatureModel,
    kernel: BetaKernel,
    phi_prior: Option<Beta<f64>>,
    proxy: YieldProxy,
    strategy: StrategyModel,
    eta: f64,
    n_phi: usize,
    n_z: usize,
    n_actions: usize,
    n_inject: usize,

    /// φ^(i).
    phi: Vec<f64>,
    /// w_φ^(i), normalised.
    w_phi: Vec<f64>,
    /// z^(i,j) on the two adapted dims; ensemble i is `z[i·N_z .. (i+1)·N_z]`.
    z: Vec<[f64; 2]>,
    /// w_z^(i,j), each ensemble normalised.
    w_z: Vec<f64>,
    /// Geometric yield belief b_y (eq. belief_proxy).
    b_y: f64,

    /// The action window of eq. z_logll_history.
    history: History,

    // Scratch, allocated once.
    table: Vec<Features>,
    likelihood: Scratch,
    pending: Vec<LogitRow>,
    ll_z: Vec<f64>,
    soft: Vec<f64>,
    log_w_phi: Vec<f64>,
    ancestors: Vec<usize>,
    phi_tmp: Vec<f64>,
    z_tmp: Vec<[f64; 2]>,
    w_z_tmp: Vec<f64>,

    diag: UpdateDiagnostics,
}

/// The action window of eq. z_logll_history: a ring buffer of the last W logit tables and
/// observed actions, with the decay weights ρ^age.
#[derive(Debug, Clone)]
struct History {
    /// Capacity W.
    capacity: usize,
    /// Grid size A.
    n_actions: usize,
    /// The logit tables, slot by slot (W × A rows).
    rows: Vec<LogitRow>,
    /// Observed action of each slot.
    observed: Vec<usize>,
    /// Filled slots (≤ W).
    len: usize,
    /// Next slot to write.
    head: usize,
    /// ρ^age for age 0 … W−1.
    decay: Vec<f64>,
    /// Slots from newest (age 0) to oldest, refreshed at each push.
    order: Vec<usize>,
}

impl History {
    /// An empty window of `capacity` steps of `n_actions` rows, decaying by `rho` per step.
    fn new(capacity: usize, n_actions: usize, rho: f64) -> Self {
        Self {
            capacity,
            n_actions,
            rows: vec![LogitRow::default(); capacity * n_actions],
            observed: vec![0; capacity],
            len: 0,
            head: 0,
            decay: (0..capacity).map(|age| rho.powi(age as i32)).collect(),
            order: vec![0; capacity],
        }
    }

    /// Empties the window (a new episode: states are not continuous across episodes).
    fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    /// Step 4: a logit table (`rows`, A of them) and the observed action enter the window.
    fn push(&mut self, rows: &[LogitRow], observed: usize) {
        let (a, slot) = (self.n_actions, self.head);
        self.rows[slot * a..(slot + 1) * a].copy_from_slice(rows);
        self.observed[slot] = observed;
        self.head = (slot + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        for age in 0..self.len {
            self.order[age] = (self.head + self.capacity - 1 - age) % self.capacity;
        }
    }

    /// The filled steps, newest first, as the likelihood reads them.
    fn window(&self) -> Window<'_> {
        Window {
            rows: &self.rows,
            n_actions: self.n_actions,
            slots: &self.order[..self.len],
            observed: &self.observed,
            decay: &self.decay,
        }
    }
}

/// Fewest particles in a run of the parallel prediction and likelihood: four whole blocks of
/// the likelihood's structure of arrays.
const PARALLEL_RUN: usize = 4 * BLOCK;

/// Most runs of the parallel prediction and likelihood (each is one level of `rayon::join`).
const MAX_RUNS: usize = 64;

#[inline]
fn normal2<R: Rng + ?Sized>(rng: &mut R) -> [f64; 2] {
    [rng.sample(StandardNormal), rng.sample(StandardNormal)]
}

#[inline]
fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// Steps 5b and 6a for every ensemble (eq. z_weight_update, eq. phi_logll_history into
/// `log_w_phi`), run under pulp's widest instruction set; gives the number of re-initialised
/// ensembles and the sum of their ESS after reweighting.
struct ZLayerPass<'a, R: ?Sized> {
    filter: &'a mut HierarchicalFilter,
    rng: &'a mut R,
}

impl<R: Rng + ?Sized> pulp::WithSimd for ZLayerPass<'_, R> {
    type Output = (usize, f64);

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> (usize, f64) {
        let Self { filter: f, rng } = self;
        let (mut reinit, mut ess_sum) = (0, 0.0);
        for i in 0..f.n_phi {
            let (ll_phi, fresh) = f.reweight_z(i, rng);
            f.log_w_phi[i] = ll_phi;
            reinit += usize::from(fresh);
            ess_sum += ess(&f.w_z[i * f.n_z..(i + 1) * f.n_z]);
        }
        (reinit, ess_sum)
    }
}

impl HierarchicalFilter {
    /// A filter at its prior: φ^(i) ~ Beta(c, c) with c = `filter.reset_shape` (the kernel's
    /// reset distribution; uniform for the paper's c = 1), z^(i,j) ~ p(z | φ^(i)) =
    /// N(z_tgt(φ^(i)), z_prior_std²·I) on the two adapted dims, uniform weights, b_y = `filter.initial_yield_belief`,
    /// an empty action window.
    ///
    /// `filter` should satisfy [`FilterConfig::validate`]; construction never panics (sizes
    /// of 0 are raised to 1). The likelihood uses the robot's model of the human: `human.eta`,
    /// the prototypes, the fixed weights, α_ou, σ_z and the yield-target gains.
    pub fn new<R: Rng + ?Sized>(
        filter: &FilterConfig,
        human: &HumanModelConfig,
        features: FeatureModel,
        rng: &mut R,
    ) -> Self {
        let n_phi = filter.n_phi.max(1);
        let n_z = filter.n_z.max(1);
        let window = filter.window.max(1);
        let n_actions = features.n_actions();
        let n_inject = ((filter.z_injection * n_z as f64).round().max(0.0) as usize).min(n_z);
        let mut f = Self {
            cfg: FilterConfig {
                n_phi,
                n_z,
                window,
                ..filter.clone()
            },
            features,
            kernel: filter.phi_kernel(),
            phi_prior: Beta::new(filter.reset_shape, filter.reset_shape).ok(),
            proxy: YieldProxy::from_config(human),
            strategy: StrategyModel::from_config(human),
            eta: human.eta,
            n_phi,
            n_z,
            n_actions,
            n_inject,
            phi: vec![0.5; n_phi],
            w_phi: vec![1.0 / n_phi as f64; n_phi],
            z: vec![[0.0; 2]; n_phi * n_z],
            w_z: vec![1.0 / n_z as f64; n_phi * n_z],
            b_y: filter.initial_yield_belief,
            history: History::new(window, n_actions, filter.rho),
            table: vec![[0.0; N_FEATURES]; n_actions],
            likelihood: Scratch::new(window),
            pending: vec![LogitRow::default(); n_actions],
            ll_z: vec![0.0; n_phi * n_z],
            soft: vec![0.0; n_z],
            log_w_phi: vec![0.0; n_phi],
            ancestors: vec![0; n_phi.max(n_z)],
            phi_tmp: vec![0.0; n_phi],
            z_tmp: vec![[0.0; 2]; n_phi * n_z],
            w_z_tmp: vec![0.0; n_phi * n_z],
            diag: UpdateDiagnostics::default(),
        };
        f.reinit_phi_layer(rng);
        f
    }

    /// Start of an episode: the physical state was reset, so the action window is cleared
    /// (states are not continuous across episodes). Particles, weights and b_y are kept:
    /// the human's latent state persists across the episodes of a trial.
    pub fn begin_episode(&mut self) {
        self.history.clear();
    }

    /// The configuration in force (sizes raised to at least 1).
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The feature model the likelihood is evaluated with.
    pub fn features(&self) -> &FeatureModel {
        &self.features
    }

    /// φ^(i), i = 1 … N_φ.
    pub fn phi_particles(&self) -> &[f64] {
        &self.phi
    }

    /// Normalised w_φ^(i).
    pub fn phi_weights(&self) -> &[f64] {
        &self.w_phi
    }

    /// The z-ensemble {z^(i,j)}_j of φ-particle `i` (adapted dims: progress, safety).
    /// Panics if `i ≥ N_φ`.
    pub fn z_particles(&self, i: usize) -> &[[f64; 2]] {
        &self.z[i * self.n_z..(i + 1) * self.n_z]
    }

    /// Normalised weights {w_z^(i,j)}_j of ensemble `i`. Panics if `i ≥ N_φ`.
    pub fn z_weights(&self, i: usize) -> &[f64] {
        &self.w_z[i * self.n_z..(i + 1) * self.n_z]
    }

    /// The geometric yield belief b_y (eq. belief_proxy).
    pub fn b_y(&self) -> f64 {
        self.b_y
    }

    /// Number of steps currently in the action window (≤ W).
    pub fn window_len(&self) -> usize {
        self.history.len
    }

    /// What the last update did.
    pub fn diagnostics(&self) -> UpdateDiagnostics {
        self.diag
    }

    /// The posterior summary: φ̂ = Σ_i w_φ^(i) φ^(i), ẑ = Σ_i w_φ^(i) Σ_j w_z^(i,j) z^(i,j)
    /// completed to the full 5-vector with the fixed weights, b_y, and the φ layer's variance
    /// Σ_i w_φ^(i) (φ^(i) − φ̂)².
    pub fn posterior(&self) -> Posterior {
        let mut phi = 0.0;
        let mut z = [0.0; 2];
        for i in 0..self.n_phi {
            let wi = self.w_phi[i];
            phi += wi * self.phi[i];
            // Σ_j w_z^(i,j) z^(i,j) in LANES fixed partial sums per dimension (as lane_sum).
            let range = i * self.n_z..(i + 1) * self.n_z;
            let (mut s0, mut s1) = ([0.0; LANES], [0.0; LANES]);
            let (zs, ws) = (&self.z[range.clone()], &self.w_z[range]);
            for (zc, wc) in zs.chunks(LANES).zip(ws.chunks(LANES)) {
                for (((a, b), zj), wj) in s0.iter_mut().zip(s1.iter_mut()).zip(zc).zip(wc) {
                    *a += wj * zj[0];
                    *b += wj * zj[1];
                }
            }
            z[0] += wi * s0.iter().sum::<f64>();
            z[1] += wi * s1.iter().sum::<f64>();
        }
        let phi_var = (0..self.n_phi)
            .map(|i| self.w_phi[i] * (self.phi[i] - phi) * (self.phi[i] - phi))
            .sum::<f64>()
            .clamp(0.0, 0.25);
        Posterior {
            phi,
            z: full_z(z, self.strategy.z_fixed),
            b_y: self.b_y,
            phi_var,
        }
    }

    /// Assimilates one observed transition (steps 1–8 of the module docs).
    ///
    /// `interacting` is I_int for the transition — the runner passes the indicator of the
    /// end state `tr.to`, the same one the simulated human uses for this step. It gates both
    /// the geometric channel of eq. phi_weight_update *and* the update of b_y itself: the
    /// simulated human moves φ^GT only inside the interaction zone, and b_y is the robot's
    /// mirror of that belief, so it must not drift on geometry the human ignores (e.g. far
    /// apart, or the robot behind after a failed merge). `tr.robot_action` is not used (its
    /// effect is already in `tr.to`).
    ///
    /// On `Err` nothing has changed and the filter can be used as before.
    ///
    /// # Examples
    ///
    /// ```
    /// use bait::sim::Transition;
    /// use bait::filter::HierarchicalFilter;
    /// use bait::human::FeatureModel;
    /// use bait::rng::{stream, Purpose};
    /// use bait::sim::{Control, World};
    /// use bait::Config;
    ///
    /// let cfg = Config::default();
    /// let world = World::new(&cfg.world);
    /// let features = FeatureModel::new(&world, &cfg.human);
    /// let mut rng = stream(0, 0, 1, Purpose::Filter);
    /// let mut filter = HierarchicalFilter::new(&cfg.filter, &cfg.human, features.clone(), &mut rng);
    ///
    /// // The human brakes hard while the robot holds its lane.
    /// let from = world.reset();
    /// let brake = features.nearest_action(Control::new(0.0, -0.5));
    /// let to = world.propagate(&from, Control::default(), features.actions()[brake]);
    /// let tr = Transition { from, robot_held: Control::default(), robot_action: Control::default(), human_action: brake, to };
    /// filter.update(&tr, world.interacting(&to), &mut rng).unwrap();
    /// let p = filter.posterior();
    /// assert!(p.phi > 0.0 && p.phi < 1.0 && p.z.iter().all(|z| z.is_finite()));
    /// ```
    // One frame of its own, so profiles attribute its time to the filter
    // (scripts/profile_table.py); one call per step.
    #[inline(never)]
    pub fn update<R: Rng + Send + ?Sized>(
        &mut self,
        tr: &Transition,
        interacting: bool,
        rng: &mut R,
    ) -> Result<(), FilterError> {
        self.validate_and_tabulate(tr)?;
        let mut diag = UpdateDiagnostics::default();

        if interacting {
            let y = self.yield_target(tr);
            // eq. belief_proxy: b_y ← (1 − α_φ)·b_y + α_φ·y^t.
            self.b_y = self.proxy.smooth(self.b_y, y);
            diag.yield_target = Some(y);
        }

        // The window takes the new step before the particles move (neither reads the other),
        // so that each run of predicted particles can go on to its likelihoods at once.
        self.history.push(&self.pending, tr.human_action);
        self.predict_and_weigh(rng);

        let (reinit_z, ess_z_sum) = pulp::Arch::new().dispatch(ZLayerPass { filter: self, rng });
        diag.reinit_z = reinit_z;
        diag.mean_ess_z = ess_z_sum / self.n_phi as f64;

        // eq. phi_weight_update: log w̃ = log w + ℓ_φ/T_φ + I_int/T_φ · log N(b_y; φ, σ²).
        for i in 0..self.n_phi {
            let mut lw = self.w_phi[i].ln() + self.log_w_phi[i] / self.cfg.t_phi;
            if interacting {
                lw += log_normal_pdf(self.b_y, self.phi[i], self.cfg.geo_sigma) / self.cfg.t_phi;
            }
            self.log_w_phi[i] = lw;
        }
        diag.reinit_phi = !self.set_phi_log_weights(rng);
        diag.ess_phi = ess(&self.w_phi);

        if !diag.reinit_phi && diag.ess_phi < self.cfg.ess_fraction * self.n_phi as f64 {
            self.liu_west(rng);
            diag.resampled_phi = true;
        }
        for i in 0..self.n_phi {
            let w = &self.w_z[i * self.n_z..(i + 1) * self.n_z];
            if ess(w) < self.cfg.ess_fraction * self.n_z as f64 {
                self.resample_z(i, rng);
                diag.resampled_z += 1;
            }
        }
        self.diag = diag;
        Ok(())
    }

    /// Step 1: checks the transition and fills `pending` with its logit table (the split
    /// feature table scaled by −η), computed once from (s^t, a_R held). Mutates scratch only.
    fn validate_and_tabulate(&mut self, tr: &Transition) -> Result<(), FilterError> {
        if !tr.from.is_finite() {
            return Err(FilterError::NonFiniteState { which: "from" });
        }
        if !tr.to.is_finite() {
            return Err(FilterError::NonFiniteState { which: "to" });
        }
        if !tr.robot_held.is_finite() {
            return Err(FilterError::NonFiniteControl);
        }
        if tr.human_action >= self.n_actions {
            return Err(FilterError::ActionOutOfRange {
                index: tr.human_action,
                n_actions: self.n_actions,
            });
        }
        self.features.table_into(&tr.from, tr.robot_held, &mut self.table);
        for (p, row) in self.pending.iter_mut().zip(&self.table) {
            *p = LogitRow::new(&SplitRow::new(row, self.strategy.z_fixed), self.eta);
            if !(p.progress.is_finite() && p.safety.is_finite() && p.offset.is_finite()) {
                return Err(FilterError::NonFiniteFeatures);
            }
        }
        Ok(())
    }

    /// Steps 2 and 5a. Prediction: φ^{t+1} ~ (1 − ε)·Beta(κφ, κ(1 − φ)) + ε·Beta(c, c), then
    /// eq. z_ou: z^{t+1} = z + α_ou·(z_tgt(φ^{t+1}) − z) + σ_z·ξ for every child, ensemble by
    /// ensemble from the filter's one random stream. Then eq. z_logll_history for every
    /// particle: ℓ_z^(i,j) = Σ_{τ=t−W+1}^{t} ρ^{t−τ} log π_H(a^τ | s^τ, z^(i,j)), evaluated
    /// with the particle's *current* z on every step of the window; NaN (only possible when
    /// logits overflow) is stored as −∞. From `filter.parallel_min_particles` on, the
    /// likelihoods of each run of whole ensembles go to the rayon pool as soon as the run is
    /// predicted, while this thread draws the next run ([`produce_and_evaluate`]: the same
    /// bits, and the same random numbers in the same order, as predicting every ensemble first).
    fn predict_and_weigh<R: Rng + Send + ?Sized>(&mut self, rng: &mut R) {
        let window = self.history.window();
        let (kernel, strategy, n_z, phi) = (&self.kernel, &self.strategy, self.n_z, &mut self.phi);
        // Runs of at least PARALLEL_RUN particles, and at most MAX_RUNS of them.
        let per_run = PARALLEL_RUN.div_ceil(n_z).max(self.n_phi.div_ceil(MAX_RUNS));
        let mut predict = |k: usize, run: &mut [[f64; 2]]| {
            for (e, children) in run.chunks_mut(n_z).enumerate() {
                let i = k * per_run + e;
                phi[i] = kernel.sample(phi[i], rng);
                let tgt = strategy.target(phi[i]);
                for z in children {
                    *z = ou_step(*z, tgt, strategy.alpha_ou, strategy.sigma_z, normal2(rng));
                }
            }
        };
        if self.cfg.parallel_likelihoods() {
            produce_and_evaluate(
                &mut self.z,
                per_run * n_z,
                &window,
                &mut self.likelihood,
                &mut self.ll_z,
                &mut predict,
            );
        } else {
            // One run of every ensemble (k = 0 numbers them from the first).
            predict(0, &mut self.z);
            window_log_likelihoods(&self.z, &window, &mut self.likelihood, &mut self.ll_z);
        }
    }

    /// Step 3: the noise-free yield target y^t = σ(k_g·(g − g₀) + k_c·ġ) with g the lateral
    /// gap of the end state and ġ = (g(to) − g(from))/Δt (as the simulated human perceives
    /// it, without its perception noise).
    fn yield_target(&self, tr: &Transition) -> f64 {
        let y = self.proxy.observe(&tr.from, &tr.to, self.features.world().dt);
        if y.is_finite() {
            y
        } else {
            0.5
        }
    }

    /// Step 5b and 6a for ensemble `i`: eq. z_weight_update,
    /// w_z ← (1 − α_z)·w_z + α_z·softmax(ℓ_z) (softmax by log-sum-exp), and returns
    /// ℓ_φ^(i) of eq. phi_logll_history with a flag telling whether the ensemble had to be
    /// re-initialised.
    ///
    /// ℓ_φ^(i) = log Σ_j exp ℓ_z^(i,j) is implemented as the paper writes it: unweighted and
    /// without −log N_z. Every ensemble has the same N_z, so the missing −log N_z is a shift
    /// common to all i and cancels when the φ weights are normalised. If every ℓ_z of the
    /// ensemble is −∞ the ensemble carries no usable particle: it is redrawn from
    /// p(z | φ^(i)) with uniform weights and ℓ_φ^(i) = −∞.
    #[inline(always)]
    fn reweight_z<R: Rng + ?Sized>(&mut self, i: usize, rng: &mut R) -> (f64, bool) {
        let range = i * self.n_z..(i + 1) * self.n_z;
        let ll = &self.ll_z[range.clone()];
        match softmax_into(ll, &mut self.soft) {
            Some(lse) => {
                let az = self.cfg.alpha_z;
                let w = &mut self.w_z[range];
                for (wj, sj) in w.iter_mut().zip(&self.soft) {
                    *wj = (1.0 - az) * *wj + az * sj;
                }
                if !normalise(w) {
                    fill_uniform(w);
                }
                (lse, false)
            }
            None => {
                self.reinit_z_ensemble(i, rng);
                (f64::NEG_INFINITY, true)
            }
        }
    }

    /// Normalises `log_w_phi` into `w_phi`; if every weight vanished, re-initialises the
    /// whole filter from its prior (step 8) and returns `false`.
    fn set_phi_log_weights<R: Rng + ?Sized>(&mut self, rng: &mut R) -> bool {
        let lse = normalise_log_weights(&mut self.log_w_phi);
        if lse == f64::NEG_INFINITY || !weights_from_log(&self.log_w_phi, &mut self.w_phi) {
            self.reinit_phi_layer(rng);
            false
        } else {
            true
        }
    }

    /// A draw from p(z | φ) = N(z_tgt(φ), z_prior_std²·I).
    fn sample_z_prior<R: Rng + ?Sized>(&self, phi: f64, rng: &mut R) -> [f64; 2] {
        let tgt = self.strategy.target(phi);
        let xi = normal2(rng);
        let s = self.cfg.z_prior_std;
        [tgt[0] + s * xi[0], tgt[1] + s * xi[1]]
    }

    /// Redraws ensemble `i` from p(z | φ^(i)) with uniform weights.
    fn reinit_z_ensemble<R: Rng + ?Sized>(&mut self, i: usize, rng: &mut R) {
        let phi = self.phi[i];
        for j in 0..self.n_z {
            self.z[i * self.n_z + j] = self.sample_z_prior(phi, rng);
        }
        fill_uniform(&mut self.w_z[i * self.n_z..(i + 1) * self.n_z]);
    }

    /// Redraws the whole hierarchy from its prior: φ^(i) ~ Beta(c, c), every ensemble from
    /// p(z | φ^(i)), uniform weights. b_y is geometric evidence, not a particle, and is kept.
    fn reinit_phi_layer<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        for i in 0..self.n_phi {
            let draw = match &self.phi_prior {
                Some(b) => b.sample(rng),
                None => rng.random::<f64>(),
            };
            self.phi[i] = clamp_phi(draw);
            self.reinit_z_ensemble(i, rng);
        }
        fill_uniform(&mut self.w_phi);
    }

    /// Step 7, φ layer: Liu–West kernel smoothing in logit space. With x = logit φ, the
    /// weighted mean x̄ and variance V, each child of ancestor k (systematic draw on w_φ)
    /// gets x' = a·x_k + (1 − a)·x̄ + √((1 − a²)·V)·ξ — the shrinkage keeps the mean and the
    /// variance of the cloud — and copies the ancestor's z-ensemble and z-weights. The φ
    /// weights become uniform.
    fn liu_west<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let a = self.cfg.liu_west_a;
        let (n_phi, n_z) = (self.n_phi, self.n_z);
        for (x, &p) in self.phi_tmp.iter_mut().zip(&self.phi) {
            *x = logit(clamp_phi(p));
        }
        let mean: f64 = self.phi_tmp.iter().zip(&self.w_phi).map(|(x, w)| w * x).sum();
        let var: f64 = self
            .phi_tmp
            .iter()
            .zip(&self.w_phi)
            .map(|(x, w)| w * (x - mean).powi(2))
            .sum();
        let sd = ((1.0 - a * a).max(0.0) * var.max(0.0)).sqrt();
        let anc = &mut self.ancestors[..n_phi];
        systematic(&self.w_phi, rng, anc);
        for c in 0..n_phi {
            let k = self.ancestors[c];
            let xi: f64 = rng.sample(StandardNormal);
            let x = a * self.phi_tmp[k] + (1.0 - a) * mean + sd * xi;
            self.phi[c] = clamp_phi(sigmoid(x));
            self.z_tmp[c * n_z..(c + 1) * n_z].copy_from_slice(&self.z[k * n_z..(k + 1) * n_z]);
            self.w_z_tmp[c * n_z..(c + 1) * n_z].copy_from_slice(&self.w_z[k * n_z..(k + 1) * n_z]);
        }
        std::mem::swap(&mut self.z, &mut self.z_tmp);
        std::mem::swap(&mut self.w_z, &mut self.w_z_tmp);
        fill_uniform(&mut self.w_phi);
    }

    /// Step 7, z layer for ensemble `i`: systematic resampling, uniform weights, then
    /// partial injection — `round(z_injection · N_z)` particles, at evenly spaced positions
    /// with a random offset (so every ancestor loses children in proportion), are replaced
    /// by draws from the prior p(z | φ^(i)).
    fn resample_z<R: Rng + ?Sized>(&mut self, i: usize, rng: &mut R) {
        let n_z = self.n_z;
        let range = i * n_z..(i + 1) * n_z;
        let anc = &mut self.ancestors[..n_z];
        systematic(&self.w_z[range.clone()], rng, anc);
        let tmp = &mut self.z_tmp[..n_z];
        for (t, &k) in tmp.iter_mut().zip(anc.iter()) {
            *t = self.z[i * n_z + k];
        }
        self.z[range.clone()].copy_from_slice(&self.z_tmp[..n_z]);
        fill_uniform(&mut self.w_z[range]);
        if self.n_inject > 0 {
            let phi = self.phi[i];
            let u: f64 = rng.random();
            let step = n_z as f64 / self.n_inject as f64;
            for k in 0..self.n_inject {
                let pos = (((k as f64 + u) * step) as usize).min(n_z - 1);
                self.z[i * n_z + pos] = self.sample_z_prior(phi, rng);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::weights::is_normalised;
    use crate::human::policy::log_prob_of;
    use crate::sim::WorldConfig;
    use crate::sim::{Control, World};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn small() -> (HierarchicalFilter, ChaCha8Rng) {
        small_with(|_| {})
    }

    /// A filter of 6 × 10 particles, its configuration then changed by `change`.
    fn small_with(change: impl FnOnce(&mut FilterConfig)) -> (HierarchicalFilter, ChaCha8Rng) {
        small_in(&WorldConfig::default(), change)
    }

    /// [`small_with`] in the world `world`.
    fn small_in(
        world: &WorldConfig,
        change: impl FnOnce(&mut FilterConfig),
    ) -> (HierarchicalFilter, ChaCha8Rng) {
        let mut cfg = FilterConfig {
            n_phi: 6,
            n_z: 10,
            ..Default::default()
        };
        change(&mut cfg);
        let human = HumanModelConfig::default();
        let features = FeatureModel::new(&World::new(world), &human);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        (HierarchicalFilter::new(&cfg, &human, features, &mut rng), rng)
    }

    /// Ensemble `i`'s z weights set to distinct, non-uniform values (normalised).
    fn distinct_z_weights(f: &mut HierarchicalFilter, i: usize) {
        let n_z = f.n_z;
        let raw: Vec<f64> = (0..n_z).map(|j| 1.0 + (i * n_z + j) as f64).collect();
        let total: f64 = raw.iter().sum();
        for (w, r) in f.w_z[i * n_z..(i + 1) * n_z].iter_mut().zip(&raw) {
            *w = r / total;
        }
    }

    fn log_sum_exp(xs: &[f64]) -> f64 {
        let m = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        m + xs.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
    }

    fn transition(f: &HierarchicalFilter, action: usize) -> Transition {
        let world = f.features().world();
        let from = world.reset();
        let robot = Control::new(-0.1, 0.0);
        let human = f.features().actions()[action];
        Transition {
            from,
            robot_held: Control::default(),
            robot_action: robot,
            human_action: action,
            to: world.propagate(&from, robot, human),
        }
    }

    fn assert_healthy(f: &HierarchicalFilter) {
        assert!(is_normalised(f.phi_weights(), 1e-9), "{:?}", f.phi_weights());
        for i in 0..f.config().n_phi {
            assert!(is_normalised(f.z_weights(i), 1e-9));
            assert!(f
                .z_particles(i)
                .iter()
                .all(|z| z[0].is_finite() && z[1].is_finite()));
        }
        assert!(f.phi_particles().iter().all(|&p| p > 0.0 && p < 1.0));
    }

    #[test]
    fn z_ensemble_whose_likelihoods_all_vanish_is_reinitialised_from_its_prior() {
        let (mut f, mut rng) = small_with(|c| c.n_z = 400);
        f.update(&transition(&f, 7), true, &mut rng).unwrap();
        let n_z = f.n_z;
        // An ensemble whose φ is far from 0.5, so that a redraw around another φ shows.
        f.phi[2] = 0.05;
        f.ll_z[2 * n_z..3 * n_z].fill(f64::NEG_INFINITY);
        f.ll_z[3 * n_z..4 * n_z].fill(f64::NAN);
        let before: Vec<[f64; 2]> = f.z_particles(0).to_vec();
        let (l2, r2) = f.reweight_z(2, &mut rng);
        let (l3, r3) = f.reweight_z(3, &mut rng);
        assert!(r2 && r3);
        assert_eq!((l2, l3), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        let uniform = 1.0 / n_z as f64;
        assert!(f.z_weights(2).iter().all(|&w| (w - uniform).abs() < 1e-15));
        // Redrawn around z_tgt(φ^(2)), not left where they were nor around another φ: the
        // mean of 400 draws lies within 4 standard errors of it, and z_tgt(0.5) farther.
        let tgt = f.strategy.target(f.phi[2]);
        let other = f.strategy.target(0.5);
        let tol = 4.0 * f.cfg.z_prior_std / (n_z as f64).sqrt();
        assert!((tgt[0] - other[0]).abs().max((tgt[1] - other[1]).abs()) > 2.0 * tol);
        let mean = f.z_particles(2).iter().fold([0.0; 2], |m, z| {
            [m[0] + z[0] / n_z as f64, m[1] + z[1] / n_z as f64]
        });
        assert!(
            (mean[0] - tgt[0]).abs() < tol && (mean[1] - tgt[1]).abs() < tol,
            "{mean:?} vs {tgt:?} (± {tol})"
        );
        assert_eq!(f.z_particles(0), &before[..], "other ensembles untouched");
        assert_healthy(&f);
    }

    #[test]
    fn phi_layer_whose_weights_all_vanish_is_reinitialised_from_its_prior() {
        let (mut f, mut rng) = small();
        for _ in 0..3 {
            f.update(&transition(&f, 7), true, &mut rng).unwrap();
        }
        let b_y = f.b_y();
        f.log_w_phi.fill(f64::NEG_INFINITY);
        f.log_w_phi[0] = f64::NAN;
        assert!(!f.set_phi_log_weights(&mut rng));
        assert_healthy(&f);
        assert!(f.phi_weights().iter().all(|&w| (w - 1.0 / 6.0).abs() < 1e-15));
        assert!(f.z_weights(0).iter().all(|&w| (w - 0.1).abs() < 1e-15));
        assert_eq!(f.b_y(), b_y, "b_y is evidence, not a particle");
        // The filter keeps working afterwards.
        f.update(&transition(&f, 3), true, &mut rng).unwrap();
        assert_healthy(&f);
    }

    #[test]
    fn liu_west_preserves_the_logit_mean_in_expectation() {
        let (mut f, mut rng) = small();
        let n = 4000;
        let mut acc = 0.0;
        let target_mean;
        {
            for (i, p) in f.phi.iter_mut().enumerate() {
                *p = 0.1 + 0.15 * i as f64;
            }
            let w = [0.05, 0.1, 0.4, 0.2, 0.15, 0.1];
            f.w_phi.copy_from_slice(&w);
            target_mean = f.phi.iter().zip(&w).map(|(p, w)| w * logit(*p)).sum::<f64>();
        }
        let (phi0, w0) = (f.phi.clone(), f.w_phi.clone());
        for _ in 0..n {
            f.phi.copy_from_slice(&phi0);
            f.w_phi.copy_from_slice(&w0);
            f.liu_west(&mut rng);
            acc += f.phi.iter().map(|&p| logit(p)).sum::<f64>() / 6.0;
        }
        assert!(
            (acc / n as f64 - target_mean).abs() < 0.02,
            "{} vs {target_mean}",
            acc / n as f64
        );
        assert!(is_normalised(&f.w_phi, 1e-12));
    }

    #[test]
    fn liu_west_keeps_the_logit_variance_and_children_take_their_ancestors_ensembles() {
        let (mut f, mut rng) = small();
        for (i, p) in f.phi.iter_mut().enumerate() {
            *p = 0.1 + 0.15 * i as f64;
        }
        let w = [0.05, 0.1, 0.4, 0.2, 0.15, 0.1];
        f.w_phi.copy_from_slice(&w);
        let mean: f64 = f.phi.iter().zip(&w).map(|(p, w)| w * logit(*p)).sum();
        let var: f64 = f
            .phi
            .iter()
            .zip(&w)
            .map(|(p, w)| w * (logit(*p) - mean).powi(2))
            .sum();
        for i in 0..f.n_phi {
            distinct_z_weights(&mut f, i);
        }
        let (phi0, w0, z0, wz0) = (f.phi.clone(), f.w_phi.clone(), f.z.clone(), f.w_z.clone());
        // E[(x_c − x̄)²] = a²·V + (1 − a²)·V = V: the shrinkage and the jitter keep the spread
        // of the cloud (a jitter of √V instead of √((1 − a²)V) would double it).
        let n = 4000;
        let mut spread = 0.0;
        for _ in 0..n {
            f.phi.copy_from_slice(&phi0);
            f.w_phi.copy_from_slice(&w0);
            f.z.copy_from_slice(&z0);
            f.w_z.copy_from_slice(&wz0);
            f.liu_west(&mut rng);
            spread += f.phi.iter().map(|&p| (logit(p) - mean).powi(2)).sum::<f64>() / 6.0;
            let n_z = f.n_z;
            for c in 0..f.n_phi {
                let k = f.ancestors[c];
                assert_eq!(
                    f.z_particles(c),
                    &z0[k * n_z..(k + 1) * n_z],
                    "child {c} of {k}: its z"
                );
                assert_eq!(
                    f.z_weights(c),
                    &wz0[k * n_z..(k + 1) * n_z],
                    "child {c} of {k}: its z weights"
                );
            }
        }
        let spread = spread / n as f64;
        assert!((spread / var - 1.0).abs() < 0.05, "{spread} vs V = {var}");
    }

    #[test]
    fn the_phi_weights_are_the_tempered_product_of_the_two_likelihoods() {
        // No resampling, so the weights after one update are eq. phi_weight_update's:
        // w ∝ w_prev · exp((ℓ_φ + I_int · log N(b_y; φ, σ²)) / T_φ).
        let (mut f, mut rng) = small_with(|c| c.ess_fraction = 0.0);
        assert_ne!(
            f.cfg.t_phi, 1.0,
            "the test needs a temperature to tell tempered from not"
        );
        f.update(&transition(&f, 7), true, &mut rng).unwrap();
        let w_prev = [0.3, 0.1, 0.25, 0.05, 0.2, 0.1];
        f.w_phi.copy_from_slice(&w_prev);
        for interacting in [true, false] {
            f.w_phi.copy_from_slice(&w_prev);
            f.update(&transition(&f, 3), interacting, &mut rng).unwrap();
            let (t, sigma, n_z) = (f.cfg.t_phi, f.cfg.geo_sigma, f.n_z);
            let log_w: Vec<f64> = (0..f.n_phi)
                .map(|i| {
                    let ll_phi = log_sum_exp(&f.ll_z[i * n_z..(i + 1) * n_z]);
                    let d = f.b_y - f.phi[i];
                    let geo = -0.5 * (2.0 * std::f64::consts::PI * sigma * sigma).ln()
                        - d * d / (2.0 * sigma * sigma);
                    w_prev[i].ln() + (ll_phi + if interacting { geo } else { 0.0 }) / t
                })
                .collect();
            let lse = log_sum_exp(&log_w);
            for (i, lw) in log_w.iter().enumerate() {
                let expected = (lw - lse).exp();
                assert!(
                    (f.w_phi[i] / expected - 1.0).abs() < 1e-9,
                    "interacting {interacting}, particle {i}: {} vs {expected}",
                    f.w_phi[i]
                );
            }
        }
    }

    #[test]
    fn the_z_weights_mix_the_previous_ones_with_the_softmax_of_the_window() {
        // eq. z_weight_update: w ← (1 − α_z)·w + α_z·softmax(ℓ_z), normalised.
        let (mut f, mut rng) = small();
        let az = f.cfg.alpha_z;
        assert!(az > 0.0 && az < 1.0, "the test needs both terms");
        let n_z = f.n_z;
        distinct_z_weights(&mut f, 1);
        let prev = f.z_weights(1).to_vec();
        let ll: Vec<f64> = (0..n_z)
            .map(|j| -3.0 + 0.7 * j as f64 - 0.1 * (j * j) as f64)
            .collect();
        f.ll_z[n_z..2 * n_z].copy_from_slice(&ll);
        let (ll_phi, fresh) = f.reweight_z(1, &mut rng);
        assert!(!fresh);
        let lse = log_sum_exp(&ll);
        assert!((ll_phi - lse).abs() < 1e-12, "ℓ_φ {ll_phi} vs {lse}");
        let mixed: Vec<f64> = prev
            .iter()
            .zip(&ll)
            .map(|(w, l)| (1.0 - az) * w + az * (l - lse).exp())
            .collect();
        let total: f64 = mixed.iter().sum();
        for (j, (got, m)) in f.z_weights(1).iter().zip(&mixed).enumerate() {
            assert!(
                (got / (m / total) - 1.0).abs() < 1e-12,
                "particle {j}: {got} vs {}",
                m / total
            );
        }
    }

    #[test]
    fn resampling_replaces_the_configured_share_of_an_ensemble_by_prior_draws() {
        for (injection, fresh) in [(0.0, 0), (0.1, 1), (0.3, 3), (1.0, 10)] {
            let (mut f, mut rng) = small_with(|c| c.z_injection = injection);
            let n_z = f.n_z;
            // One particle carries all the weight, so every resampled particle is its copy
            // unless it was injected.
            f.w_z[4 * n_z..5 * n_z].fill(0.0);
            f.w_z[4 * n_z + 6] = 1.0;
            let heavy = f.z[4 * n_z + 6];
            f.resample_z(4, &mut rng);
            let new = f.z_particles(4).iter().filter(|z| **z != heavy).count();
            assert_eq!(new, fresh, "z_injection {injection}");
            assert!(f.z_weights(4).iter().all(|&w| (w - 0.1).abs() < 1e-15));
        }
    }

    #[test]
    fn window_is_capped_and_cleared_per_episode() {
        let (mut f, mut rng) = small();
        for k in 0..8 {
            f.update(&transition(&f, k % 15), false, &mut rng).unwrap();
            assert_eq!(f.window_len(), (k + 1).min(5));
        }
        // Newest slot holds the last observed action.
        assert_eq!(f.history.observed[f.history.order[0]], 7);
        assert_eq!(f.history.observed[f.history.order[4]], 3);
        let post = f.posterior();
        f.begin_episode();
        assert_eq!(f.window_len(), 0);
        assert_eq!(f.posterior(), post, "latent state persists across episodes");
    }

    #[test]
    fn window_likelihood_matches_a_direct_sum() {
        let (mut f, mut rng) = small();
        let mut trs = Vec::new();
        for k in 0..7 {
            let tr = transition(&f, (3 * k) % 15);
            trs.push(tr);
            f.update(&tr, false, &mut rng).unwrap();
        }
        // ℓ_z again with the particles' current z (resampling may have moved them since).
        window_log_likelihoods(&f.z, &f.history.window(), &mut f.likelihood, &mut f.ll_z);
        let z = f.z[13];
        let mut direct = 0.0;
        for (age, tr) in trs.iter().rev().take(5).enumerate() {
            let table = f.features().table(&tr.from, tr.robot_held);
            let rows: Vec<SplitRow> = table
                .iter()
                .map(|r| SplitRow::new(r, f.strategy.z_fixed))
                .collect();
            direct += 0.7f64.powi(age as i32) * log_prob_of(&rows, tr.human_action, z, f.eta);
        }
        assert!((f.ll_z[13] - direct).abs() < 1e-12, "{} vs {direct}", f.ll_z[13]);
    }

    #[test]
    fn simd_log_prob_matches_the_policy_module() {
        let (f, _) = small();
        let tr = transition(&f, 4);
        let table = f.features().table(&tr.from, tr.robot_held);
        let rows: Vec<SplitRow> = table
            .iter()
            .map(|r| SplitRow::new(r, f.strategy.z_fixed))
            .collect();
        let logit_rows: Vec<LogitRow> = rows.iter().map(|r| LogitRow::new(r, 10.0)).collect();
        let mut buf = Scratch::new(1);
        let zs = [[0.2, 1.0], [1.0, 0.5], [-3.0, 7.0]];
        for a in [0, 14, 7] {
            let window = Window {
                rows: &logit_rows,
                n_actions: rows.len(),
                slots: &[0],
                observed: &[a],
                decay: &[1.0],
            };
            let mut out = [0.0; 3];
            window_log_likelihoods(&zs, &window, &mut buf, &mut out);
            for (z, x) in zs.iter().zip(out) {
                assert!((x - log_prob_of(&rows, a, *z, 10.0)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn b_y_moves_only_while_interacting() {
        // Steps of Δt = 0.5 s, so that a gap rate without its Δt shows.
        let world = WorldConfig {
            dt: 0.5,
            ..Default::default()
        };
        let (mut f, mut rng) = small_in(&world, |_| {});
        let tr = transition(&f, 7);
        f.update(&tr, false, &mut rng).unwrap();
        assert_eq!(f.b_y(), 0.5);
        assert_eq!(f.diagnostics().yield_target, None);
        f.update(&tr, true, &mut rng).unwrap();
        let g = tr.to.lateral_gap();
        let h = HumanModelConfig::default();
        let gdot = (g - tr.from.lateral_gap()) / 0.5;
        assert!(gdot != 0.0, "the transition must move the gap");
        let y = sigmoid(h.yield_k_gap * (g - h.yield_gap0) + h.yield_k_rate * gdot);
        assert!((f.b_y() - (0.75 * 0.5 + 0.25 * y)).abs() < 1e-12);
        assert_eq!(f.diagnostics().yield_target, Some(y));
    }
}
