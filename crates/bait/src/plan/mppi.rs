//! The MPPI optimiser (paper §IV-B, SPEC §5) as explicit step functions over its own state.
//!
//! One call of [`Mppi::optimize`]:
//!
//! 1. [`Mppi::shift`] — warm start: the previous nominal moves one step earlier and its last
//!    step is repeated (skipped on the first call after [`Mppi::reset`]);
//! 2. [`Mppi::sample`] — K sequences of length H: nominal + Gaussian noise (std
//!    `noise_steer`, `noise_accel`), clipped to the robot's control bounds. The noise is drawn
//!    sequentially from the caller's generator, so a seed fixes the result. With
//!    `keep_nominal_sample` sample 0 is the nominal itself *\[ours\]*;
//! 3. [`Mppi::evaluate`] — every sequence rolled out through the [`Surrogate`] and scored by
//!    the [`Objective`];
//! 4. [`Mppi::update`] — weights w_k ∝ exp(−(J_k − min J)/λ), the new nominal is the weighted
//!    mean of the sampled sequences and its first action is applied. A rollout gated by the
//!    CVaR gate carries M = 10⁹ in J_k, so its weight underflows to exactly 0. **If every
//!    rollout is gated** the weights would again be spread over unsafe rollouts; instead the
//!    nominal becomes the least-violating rollout (smallest μ + η_r·σ) and the fallback is
//!    recorded *\[ours, SPEC §5\]*;
//! 5. [`Mppi::diagnose`] — the new nominal is rolled out once more and scored, giving the
//!    per-step, per-term breakdown of the plan actually chosen ([`PlanDiagnostics`]);
//! 6. [`Mppi::repair`] — the weighted mean of safe sequences is not itself one of them and
//!    can be gated. With `safe_nominal` (default) a gated nominal is replaced by the
//!    lowest-cost ungated sample, so the plan carried out is always one the gate accepts
//!    whenever any sample is *\[ours\]*; the replacement is recorded.
//!
//! Everything is allocated in [`Mppi::new`]; the loop itself does not allocate. The library
//! reads no clocks: plan time is measured by the caller.

use super::cost::{Objective, Risk, Scores};
use super::rollout::{Rollouts, WorkerTables};
use super::surrogate::{Surrogate, SurrogateState};
use super::PlannerConfig;
use crate::human::features::FeatureTable;
use crate::sim::{Control, JointState, VehicleParams};
use rand::Rng;
use rand_distr::StandardNormal;

/// Per-step diagnostics of the chosen plan and of the MPPI update that produced it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanDiagnostics {
    names: Vec<&'static str>,
    rollout: Rollouts,
    scores: Scores,
    /// Fraction of the K sampled rollouts excluded by the CVaR gate.
    pub gated_fraction: f64,
    /// Every rollout was gated, or none had a finite objective, and the least-violating one
    /// was taken (or the call did not plan: [`Mppi::mark_not_planned`]).
    pub fallback: bool,
    /// Index of the rollout taken by the fallback (when it fired).
    pub fallback_index: Option<usize>,
    /// The weighted-mean nominal was gated and was replaced by this ungated sample.
    pub replaced_by: Option<usize>,
    /// Smallest objective min_k J_k among the samples.
    pub min_cost: f64,
    /// Effective sample size 1 / Σ w_k² of the MPPI weights.
    pub ess: f64,
}

impl PlanDiagnostics {
    fn new(objective: &Objective, h: usize) -> Self {
        Self {
            names: objective.term_names(),
            rollout: Rollouts::new(1, h),
            scores: objective.scores(1, h),
            gated_fraction: 0.0,
            fallback: false,
            fallback_index: None,
            replaced_by: None,
            min_cost: 0.0,
            ess: 0.0,
        }
    }

    /// The term names, task sub-terms first.
    pub fn term_names(&self) -> &[&'static str] {
        &self.names
    }

    /// Number of task sub-terms (the first names).
    pub fn n_task_terms(&self) -> usize {
        self.scores.n_task_terms()
    }

    /// Per-step values (length H) of the term at position `j` for the chosen plan.
    pub fn term(&self, j: usize) -> &[f64] {
        self.scores.term(j, 0)
    }

    /// Per-step values of the named term for the chosen plan.
    pub fn term_by_name(&self, name: &str) -> Option<&[f64]> {
        self.names.iter().position(|n| *n == name).map(|j| self.term(j))
    }

    /// (name, per-step values) of every term for the chosen plan.
    pub fn terms(&self) -> impl Iterator<Item = (&'static str, &[f64])> + '_ {
        self.names.iter().enumerate().map(|(j, n)| (*n, self.term(j)))
    }

    /// c_task per step of the chosen plan.
    pub fn task(&self) -> &[f64] {
        self.scores.task_of(0)
    }

    /// Task terms outside the gate (the terminal lane cost) per step of the chosen plan.
    pub fn task_soft(&self) -> &[f64] {
        self.scores.task_soft_of(0)
    }

    /// C_belief per step of the chosen plan.
    pub fn belief(&self) -> &[f64] {
        self.scores.belief_of(0)
    }

    /// The CVaR gate's reading (μ, σ, μ + η_r·σ, gated) of the chosen plan.
    pub fn risk(&self) -> Risk {
        self.scores.risk[0]
    }

    /// The objective J of the chosen plan (including the gate penalty if it is gated).
    pub fn plan_cost(&self) -> f64 {
        self.scores.total[0]
    }

    /// The chosen plan's actions (clipped), its predicted states s^{t+1} and surrogate
    /// latents, one entry per horizon step.
    pub fn predicted(&self) -> &Rollouts {
        &self.rollout
    }

    /// Predicted physical states s^{t+1} of the chosen plan.
    pub fn predicted_states(&self) -> &[JointState] {
        &self.rollout.states
    }
}

/// The MPPI optimiser and all its buffers.
#[derive(Debug, Clone)]
pub struct Mppi {
    noise_steer: f64,
    noise_accel: f64,
    temperature: f64,
    keep_nominal: bool,
    safe_nominal: bool,
    /// Roll out and score on the rayon pool ([`PlannerConfig::parallel_rollouts`]).
    parallel: bool,
    bounds: VehicleParams,
    nominal: Vec<Control>,
    warm: bool,
    rollouts: Rollouts,
    scores: Scores,
    weights: Vec<f64>,
    table: FeatureTable,
    /// The rayon threads' tables, for the parallel rollouts.
    worker_tables: WorkerTables,
    diag: PlanDiagnostics,
}

/// MPPI weights w_k = exp(−(J_k − min J)/λ) / Σ, into `out`; non-finite J_k get weight 0.
/// Returns min J (+∞ if no J is finite, in which case all weights are 0). A temperature λ
/// that is not positive (0, negative or NaN: a configuration changed after validation) is
/// read as its limit λ → 0⁺: the minimisers share the weight equally.
pub fn mppi_weights(total: &[f64], temperature: f64, out: &mut [f64]) -> f64 {
    let min = total
        .iter()
        .copied()
        .filter(|j| j.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !min.is_finite() {
        out.iter_mut().for_each(|w| *w = 0.0);
        return min;
    }
    let mut sum = 0.0;
    for (w, &j) in out.iter_mut().zip(total) {
        *w = if !j.is_finite() {
            0.0
        } else if temperature > 0.0 {
            (-(j - min) / temperature).exp()
        } else {
            f64::from(u8::from(j == min))
        };
        sum += *w;
    }
    // The minimiser contributes exp(0) = 1, so sum ≥ 1.
    out.iter_mut().for_each(|w| *w /= sum);
    min
}

impl Mppi {
    /// An optimiser for `objective` over the scene of `surrogate`, with the nominal at rest
    /// (zero steering and acceleration). It has at least one sample and one horizon step (the configuration's validation refuses 0;
    /// a configuration changed after it gets 1).
    pub fn new(cfg: &PlannerConfig, surrogate: &Surrogate, objective: &Objective) -> Self {
        let (k, h) = (cfg.samples.max(1), cfg.horizon.max(1));
        Self {
            noise_steer: cfg.noise_steer,
            noise_accel: cfg.noise_accel,
            temperature: cfg.temperature,
            keep_nominal: cfg.keep_nominal_sample,
            safe_nominal: cfg.safe_nominal,
            parallel: cfg.parallel_rollouts(),
            bounds: surrogate.world().robot,
            nominal: vec![Control::default(); h],
            warm: false,
            rollouts: Rollouts::new(k, h),
            scores: objective.scores(k, h),
            weights: vec![0.0; k],
            table: FeatureTable::new(surrogate.features().n_actions()),
            worker_tables: WorkerTables::new(surrogate.features().n_actions()),
            diag: PlanDiagnostics::new(objective, h),
        }
    }

    /// Resizes the score buffers and the diagnostics for `objective` (after a term was
    /// registered on it).
    pub fn fit_objective(&mut self, objective: &Objective) {
        let (k, h) = (self.rollouts.samples(), self.rollouts.horizon());
        self.scores = objective.scores(k, h);
        self.diag = PlanDiagnostics::new(objective, h);
    }

    /// [`Mppi::fit_objective`] if `objective`'s terms are no longer those the buffers were
    /// made for (a term registered, or the objective's term lists changed by hand, since).
    /// Allocates only then.
    fn fit_if_changed(&mut self, objective: &Objective) {
        let names = self.diag.names.iter().copied();
        if !objective.fits(&self.scores) || !objective.term_names_iter().eq(names) {
            self.fit_objective(objective);
        }
    }

    /// Marks the diagnostics of a call that did not plan ([`Planner::plan`] on a non-finite
    /// input): every rollout counted as gated, the fallback flagged, no cost (0 per term) and an
    /// infinite task risk.
    ///
    /// [`Planner::plan`]: super::Planner::plan
    pub fn mark_not_planned(&mut self) {
        let d = &mut self.diag;
        d.scores.clear_as_gated();
        d.gated_fraction = 1.0;
        d.fallback = true;
        d.fallback_index = None;
        d.replaced_by = None;
        d.min_cost = f64::INFINITY;
        d.ess = 0.0;
    }

    /// Forgets the warm start: the nominal returns to rest and the next call does not shift.
    pub fn reset(&mut self) {
        self.nominal.iter_mut().for_each(|c| *c = Control::default());
        self.warm = false;
    }

    /// The current nominal sequence (after an update: first = the action just applied).
    pub fn nominal(&self) -> &[Control] {
        &self.nominal
    }

    /// The sampled rollouts of the last evaluation.
    pub fn rollouts(&self) -> &Rollouts {
        &self.rollouts
    }

    /// The sampled rollouts, to write sequences by hand before [`Mppi::evaluate`].
    pub fn rollouts_mut(&mut self) -> &mut Rollouts {
        &mut self.rollouts
    }

    /// The scores of the last evaluation.
    pub fn scores(&self) -> &Scores {
        &self.scores
    }

    /// The MPPI weights of the last update.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Diagnostics of the last call.
    pub fn diagnostics(&self) -> &PlanDiagnostics {
        &self.diag
    }

    /// Step 1: shift the nominal one step earlier, repeating its last step.
    pub fn shift(&mut self) {
        if self.nominal.len() > 1 {
            self.nominal.rotate_left(1);
            let n = self.nominal.len();
            self.nominal[n - 1] = self.nominal[n - 2];
        }
    }

    /// Step 2: K perturbed, clipped copies of the nominal into the rollouts.
    pub fn sample<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let h = self.nominal.len();
        for k in 0..self.rollouts.samples() {
            let keep = self.keep_nominal && k == 0;
            for t in 0..h {
                let base = self.nominal[t];
                let c = if keep {
                    base
                } else {
                    let es: f64 = rng.sample(StandardNormal);
                    let ea: f64 = rng.sample(StandardNormal);
                    Control::new(
                        base.steer + self.noise_steer * es,
                        base.accel + self.noise_accel * ea,
                    )
                };
                let i = self.rollouts.idx(k, t);
                self.rollouts.actions[i] = self.bounds.clip(c);
            }
        }
    }

    /// Step 3: roll every sequence out from `start` and score it.
    pub fn evaluate(&mut self, start: &SurrogateState, surrogate: &Surrogate, objective: &Objective) {
        if self.parallel {
            self.rollouts
                .run_parallel(start, surrogate, &mut self.worker_tables);
            objective.score_parallel(&self.rollouts, &mut self.scores);
        } else {
            self.rollouts.run(start, surrogate, &mut self.table);
            objective.score(&self.rollouts, &mut self.scores);
        }
    }

    /// Step 4: MPPI weights and the new nominal (weighted mean, or, if every rollout is
    /// gated or none has a finite objective, the least-violating one: smallest mean task cost
    /// μ, ties broken by μ + η_r σ).
    /// Returns the first action.
    pub fn update(&mut self) -> Control {
        let k_n = self.rollouts.samples();
        let h = self.rollouts.horizon();
        let gated = self.scores.risk.iter().filter(|r| r.gated).count();
        self.diag.gated_fraction = gated as f64 / k_n as f64;
        self.diag.min_cost = mppi_weights(&self.scores.total, self.temperature, &mut self.weights);
        // Every rollout gated, or none with a finite objective (a registered term's NaN or ±∞
        // makes its rollout's J_k +∞): the least-violating rollout.
        if gated == k_n || !self.diag.min_cost.is_finite() {
            let best = self
                .scores
                .risk
                .iter()
                .enumerate()
                // Least-violating: the smallest mean task cost, which grows with every step
                // that violates (μ + η_r σ does not: five overlapping steps score below four).
                .min_by(|a, b| {
                    a.1.mean
                        .total_cmp(&b.1.mean)
                        .then(a.1.value.total_cmp(&b.1.value))
                })
                .map_or(0, |(i, _)| i);
            self.weights.iter_mut().for_each(|w| *w = 0.0);
            self.weights[best] = 1.0;
            self.diag.fallback = true;
            self.diag.fallback_index = Some(best);
        } else {
            self.diag.fallback = false;
            self.diag.fallback_index = None;
        }
        self.diag.ess = 1.0 / self.weights.iter().map(|w| w * w).sum::<f64>();
        for t in 0..h {
            let (mut steer, mut accel) = (0.0, 0.0);
            for k in 0..k_n {
                let w = self.weights[k];
                if w > 0.0 {
                    let c = self.rollouts.actions[self.rollouts.idx(k, t)];
                    steer += w * c.steer;
                    accel += w * c.accel;
                }
            }
            // A convex combination of clipped controls; clip again against rounding.
            self.nominal[t] = self.bounds.clip(Control::new(steer, accel));
        }
        self.warm = true;
        self.nominal[0]
    }

    /// Step 5: roll out and score the new nominal for the per-term breakdown.
    pub fn diagnose(&mut self, start: &SurrogateState, surrogate: &Surrogate, objective: &Objective) {
        self.diag.rollout.sequence_mut(0).copy_from_slice(&self.nominal);
        self.diag.rollout.run(start, surrogate, &mut self.table);
        objective.score(&self.diag.rollout, &mut self.diag.scores);
    }

    /// Step 6: if the chosen plan is gated but some sample is not, the plan becomes the
    /// ungated sample of lowest J (rolled out and scored again). Returns whether it did.
    pub fn repair(&mut self, start: &SurrogateState, surrogate: &Surrogate, objective: &Objective) -> bool {
        self.diag.replaced_by = None;
        if !self.safe_nominal || !self.diag.scores.risk[0].gated {
            return false;
        }
        let best = (0..self.rollouts.samples())
            .filter(|&k| !self.scores.risk[k].gated)
            .min_by(|&a, &b| self.scores.total[a].total_cmp(&self.scores.total[b]));
        let Some(best) = best else {
            return false;
        };
        let h = self.nominal.len();
        self.nominal
            .copy_from_slice(&self.rollouts.actions[best * h..(best + 1) * h]);
        self.diag.replaced_by = Some(best);
        self.diagnose(start, surrogate, objective);
        true
    }

    /// One full MPPI iteration (steps 1–6); returns the action to apply.
    pub fn optimize<R: Rng + ?Sized>(
        &mut self,
        start: &SurrogateState,
        surrogate: &Surrogate,
        objective: &Objective,
        rng: &mut R,
    ) -> Control {
        self.fit_if_changed(objective);
        if self.warm {
            self.shift();
        }
        self.sample(rng);
        self.evaluate(start, surrogate, objective);
        self.update();
        self.diagnose(start, surrogate, objective);
        self.repair(start, surrogate, objective);
        self.nominal[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_normalised_and_exclude_the_penalty() {
        let mut w = [0.0; 4];
        let min = mppi_weights(&[1.0, 1.0 + 1e9, 2.0, f64::INFINITY], 0.5, &mut w);
        assert_eq!(min, 1.0);
        assert_eq!(w[1], 0.0);
        assert_eq!(w[3], 0.0);
        let e = (-2.0f64).exp();
        assert!((w[0] - 1.0 / (1.0 + e)).abs() < 1e-15);
        assert!((w[2] - e / (1.0 + e)).abs() < 1e-15);
    }

    fn mppi(cfg: &crate::config::Config) -> Mppi {
        let sur = Surrogate::new(
            &cfg.world,
            &cfg.human,
            &cfg.filter,
            &cfg.planner,
            super::super::HumanPredictor::ExpectedBoltzmann { eta: 10.0 },
        );
        let obj = Objective::new(&cfg.planner, sur.world(), vec![]);
        Mppi::new(&cfg.planner, &sur, &obj)
    }

    #[test]
    fn sample_zero_is_the_nominal_itself_only_when_kept() {
        use rand::SeedableRng;
        for keep in [true, false] {
            let mut cfg = crate::config::Config::default();
            cfg.planner.keep_nominal_sample = keep;
            let mut m = mppi(&cfg);
            for (t, c) in m.nominal.iter_mut().enumerate() {
                *c = Control::new(0.05 * t as f64, -0.1 * t as f64);
            }
            m.sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
            let nominal = m.nominal().to_vec();
            assert_eq!(
                m.rollouts().sequence(0) == &nominal[..],
                keep,
                "keep_nominal_sample = {keep}"
            );
            // Every other sample is perturbed.
            for k in 1..m.rollouts().samples() {
                assert_ne!(m.rollouts().sequence(k), &nominal[..], "sample {k}");
            }
        }
    }

    #[test]
    fn shift_repeats_the_last_step() {
        let mut m = mppi(&crate::config::Config::default());
        for (t, c) in m.nominal.iter_mut().enumerate() {
            *c = Control::new(0.0, t as f64);
        }
        m.shift();
        let accel: Vec<f64> = m.nominal().iter().map(|c| c.accel).collect();
        assert_eq!(accel, vec![1.0, 2.0, 3.0, 4.0, 4.0]);
    }
}
