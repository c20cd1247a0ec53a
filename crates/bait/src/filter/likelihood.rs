//! The window log-likelihood of eq. z_logll_history for every z-particle, laid out for SIMD.
//!
//! ℓ_z^(i,j) = Σ_age ρ^age · log π_H(a^τ | s^τ, z^(i,j)) with the Boltzmann policy of
//! eq. boltzmann_policy, log π_H(a_obs) = −ln Σ_a exp(l_a − l_obs), l_a the logits: the
//! log-sum-exp shifted by the observed action's logit, so one pass over the actions evaluates
//! it (a maximum would need a pass of its own). Where that sum overflows (an observed action
//! more than e⁷⁰⁹ times less likely than another) the lane is evaluated again shifted by the
//! maximum, l_obs − m − ln Σ_a exp(l_a − m). The feature rows do not depend on z: each
//! window step holds one table of [`LogitRow`]s (the logit of each action as an affine function
//! of the two adapted weights, −η already multiplied in) shared by every particle.
//!
//! Particles are processed in blocks of [`BLOCK`] as a structure of arrays (one SIMD lane
//! per particle, every sum running over the actions inside its lane), with the branch-free,
//! fused [`exp_fused`] and [`ln_fused`], so the loops vectorise; the whole pass runs under the
//! widest instruction set the CPU offers (`pulp` dispatch). Lanes never mix and every
//! multiply-add is fused (rounded once on every machine), so the result is the same for every
//! instruction set and every chunking; it differs from the textbook formula with the library
//! `exp`/`ln` by rounding only (docs/model.md, Performance).

use crate::human::policy::{exp_fused, ln_fused, ExpKernel, SplitRow};

/// Particles per block (the lanes of the block's loops).
pub const BLOCK: usize = 64;

/// Actions whose exponentials one pass over a block interleaves.
const GROUP: usize = 5;

/// The logit of one action as an affine function of the adapted weights z = (z_p, z_s):
/// l(z) = z_p·progress + z_s·safety + offset, evaluated as two fused multiply-adds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LogitRow {
    /// −η times the progress feature.
    pub progress: f64,
    /// −η times the safety feature.
    pub safety: f64,
    /// −η times the fixed-weight part Σ_{k≥2} z_k·r̄_k.
    pub offset: f64,
}

impl LogitRow {
    /// The row of eq. boltzmann_policy's logit −η·zᵀr̄ for rationality `eta`.
    #[inline]
    pub fn new(row: &SplitRow, eta: f64) -> Self {
        Self {
            progress: -eta * row.progress,
            safety: -eta * row.safety,
            offset: -eta * row.fixed,
        }
    }

    /// l(z) for adapted weights `z`.
    #[inline(always)]
    pub fn logit(&self, z0: f64, z1: f64) -> f64 {
        z0.mul_add(self.progress, z1.mul_add(self.safety, self.offset))
    }
}

/// The action window as the filter stores it: a ring of logit tables.
#[derive(Debug, Clone, Copy)]
pub struct Window<'a> {
    /// Logit tables, slot by slot (`n_actions` rows each).
    pub rows: &'a [LogitRow],
    /// Grid size A.
    pub n_actions: usize,
    /// The filled slots from newest (age 0) to oldest.
    pub slots: &'a [usize],
    /// The observed action index of each slot (< A).
    pub observed: &'a [usize],
    /// ρ^age for age 0, 1, … (at least as long as `slots`).
    pub decay: &'a [f64],
}

impl Window<'_> {
    /// (logit table, observed action, ρ^age) of each filled step, newest first.
    #[inline(always)]
    fn steps(&self) -> impl Iterator<Item = (&[LogitRow], usize, f64)> + '_ {
        let a = self.n_actions;
        self.slots
            .iter()
            .zip(self.decay)
            .map(move |(&slot, &d)| (&self.rows[slot * a..(slot + 1) * a], self.observed[slot], d))
    }
}

/// Scratch of [`window_log_likelihoods`], allocated once: the logit spreads of every window
/// step.
#[derive(Debug, Clone)]
pub struct Scratch {
    /// The [`LogitSpread`] of each window step, newest first.
    spreads: Vec<LogitSpread>,
}

impl Scratch {
    /// Scratch for a window of up to `window` steps.
    pub fn new(window: usize) -> Self {
        Self {
            spreads: Vec::with_capacity(window),
        }
    }

    /// The spreads of every step of `window`, newest first: they depend on the window step
    /// alone, so they are computed once for every block.
    fn spreads_of(&mut self, window: &Window<'_>) -> &[LogitSpread] {
        self.spreads.clear();
        self.spreads.extend(
            window
                .steps()
                .map(|(rows, observed, _)| LogitSpread::of(rows, &rows[observed])),
        );
        &self.spreads
    }
}

/// One block of particles as a structure of arrays, on the stack of the pass that owns it.
struct BlockLanes {
    z0: [f64; BLOCK],
    z1: [f64; BLOCK],
    /// The observed action's logit of each particle.
    shift: [f64; BLOCK],
    sum: [f64; BLOCK],
}

impl BlockLanes {
    fn new() -> Self {
        Self {
            z0: [0.0; BLOCK],
            z1: [0.0; BLOCK],
            shift: [0.0; BLOCK],
            sum: [0.0; BLOCK],
        }
    }
}

/// ℓ_z of every particle `z` into `out` (same length) over `window`. NaN (only possible when
/// logits overflow) is stored as −∞. Allocates nothing for a window of at most the steps
/// `scratch` was made for.
pub fn window_log_likelihoods(z: &[[f64; 2]], window: &Window<'_>, scratch: &mut Scratch, out: &mut [f64]) {
    debug_assert_eq!(z.len(), out.len());
    let spreads = scratch.spreads_of(window);
    evaluate(z, window, spreads, out);
}

/// The likelihoods of `z` into `out` with the window's spreads already computed, under
/// pulp's widest instruction set.
fn evaluate(z: &[[f64; 2]], window: &Window<'_>, spreads: &[LogitSpread], out: &mut [f64]) {
    pulp::Arch::new().dispatch(WindowPass {
        z,
        window,
        spreads,
        out,
    });
}

/// [`window_log_likelihoods`] on the rayon pool of particles that `produce` makes run by run:
/// `produce(k, run)` fills run k of `z` (`run_len` particles each, the last possibly fewer) on
/// the calling thread, the runs in order, and each filled run's likelihoods are handed to the
/// pool at once, so that they are evaluated while the next runs are made. The bits are those of
/// producing every run first and calling [`window_log_likelihoods`] (lanes never mix, so the
/// chunking does not matter). Nothing is allocated (`rayon::join`, one level per run: keep the
/// runs few).
pub fn produce_and_evaluate<P>(
    z: &mut [[f64; 2]],
    run_len: usize,
    window: &Window<'_>,
    scratch: &mut Scratch,
    out: &mut [f64],
    produce: &mut P,
) where
    P: FnMut(usize, &mut [[f64; 2]]) + Send,
{
    debug_assert_eq!(z.len(), out.len());
    let spreads = scratch.spreads_of(window);
    produce_runs(0, z, out, run_len.max(1), window, spreads, produce);
}

/// Run `k` and those after it of [`produce_and_evaluate`]: the run is made here, then its
/// likelihoods are offered to the pool while this thread goes on to the next run.
fn produce_runs<P>(
    k: usize,
    z: &mut [[f64; 2]],
    out: &mut [f64],
    run_len: usize,
    window: &Window<'_>,
    spreads: &[LogitSpread],
    produce: &mut P,
) where
    P: FnMut(usize, &mut [[f64; 2]]) + Send,
{
    if z.is_empty() || out.is_empty() {
        return;
    }
    let n = run_len.min(z.len()).min(out.len());
    let (run, rest) = z.split_at_mut(n);
    let (run_out, rest_out) = out.split_at_mut(n);
    produce(k, run);
    let run = &*run;
    rayon::join(
        || produce_runs(k + 1, rest, rest_out, run_len, window, spreads, produce),
        || evaluate(run, window, spreads, run_out),
    );
}

/// The arguments of [`window_log_likelihoods`] for a run of particles, run under pulp's
/// widest instruction set.
struct WindowPass<'a, 'w> {
    z: &'a [[f64; 2]],
    window: &'a Window<'w>,
    spreads: &'a [LogitSpread],
    out: &'a mut [f64],
}

impl pulp::WithSimd for WindowPass<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            z,
            window,
            spreads,
            out,
        } = self;
        let mut lanes = BlockLanes::new();
        for (zs, os) in z.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
            block(zs, window, spreads, &mut lanes, os);
        }
    }
}

/// ℓ_z of one block of at most [`BLOCK`] particles into `out`. Every loop runs over the
/// particles of the block (one SIMD lane per particle); the sums over actions and over the
/// window stay in order inside each lane.
#[inline(always)]
fn block(
    z: &[[f64; 2]],
    window: &Window<'_>,
    spreads: &[LogitSpread],
    lanes: &mut BlockLanes,
    out: &mut [f64],
) {
    let n = z.len();
    let z0 = &mut lanes.z0[..n];
    let z1 = &mut lanes.z1[..n];
    for ((p, q), zj) in z0.iter_mut().zip(z1.iter_mut()).zip(z) {
        *p = zj[0];
        *q = zj[1];
    }
    let shift = &mut lanes.shift[..n];
    let sum = &mut lanes.sum[..n];
    let kernel = ExpKernel::opaque();
    out.fill(0.0);
    for ((rows, observed, decay), spread) in window.steps().zip(spreads) {
        // log π_H(a_obs) = −ln Σ_a exp(l_a − l_obs): the observed logit is the shift.
        let obs = &rows[observed];
        for ((m, &x0), &x1) in shift.iter_mut().zip(&*z0).zip(&*z1) {
            *m = obs.logit(x0, x1);
        }
        sum.fill(0.0);
        if spread.in_range(z0, z1) {
            add_exponentials_in_range(rows, observed, sum, shift, z0, z1, &kernel);
        } else {
            add_exponentials_checked(rows, sum, shift, z0, z1, &kernel);
        }
        // log π_H(a_obs) of each lane; an overflowed sum (or NaN) again, shifted by the maximum.
        for s in sum.iter_mut() {
            *s = -ln_fused(*s);
        }
        for (j, lp) in sum.iter_mut().enumerate() {
            if *lp > f64::NEG_INFINITY {
                continue;
            }
            *lp = log_prob_by_max(rows, observed, z0[j], z1[j]);
        }
        for (o, &lp) in out.iter_mut().zip(&*sum) {
            *o = decay.mul_add(lp, *o);
        }
    }
    for o in out.iter_mut() {
        if o.is_nan() {
            *o = f64::NEG_INFINITY;
        }
    }
}

/// Adds Σ_a exp(l_a − shift) of every lane to `sum`, GROUP actions per pass over the block
/// (each lane's operands are loaded and its sum stored once per group; the sum still runs in
/// the actions' order), with the exponential's range tests: for a block that may hold a
/// shifted logit outside [−708, 709], or a non-finite one.
#[inline(always)]
fn add_exponentials_checked(
    rows: &[LogitRow],
    sum: &mut [f64],
    shift: &[f64],
    z0: &[f64],
    z1: &[f64],
    kernel: &ExpKernel,
) {
    let mut groups = rows.chunks_exact(GROUP);
    for g in &mut groups {
        add_group(g, sum, shift, z0, z1, |x: [f64; GROUP]| kernel.lanes(x));
    }
    for r in groups.remainder() {
        add_group(std::slice::from_ref(r), sum, shift, z0, z1, |x: [f64; 1]| {
            kernel.lanes(x)
        });
    }
}

/// [`add_exponentials_checked`] for a block whose every shifted logit lies in [−708, 709]
/// ([`LogitSpread::in_range`]): the range tests are left out, and the observed action's term
/// exp(l_obs − l_obs) is added as 1 in its place in the sum instead of evaluated (the shift is
/// the very value the observed row's logit gives and every logit is finite, so the argument is
/// exactly 0, whose exponential is exactly 1): one exponential of the A saved, the same bits.
#[inline(always)]
fn add_exponentials_in_range(
    rows: &[LogitRow],
    observed: usize,
    sum: &mut [f64],
    shift: &[f64],
    z0: &[f64],
    z1: &[f64],
    kernel: &ExpKernel,
) {
    let mut groups = rows.chunks_exact(GROUP);
    for (k, g) in (&mut groups).enumerate() {
        match observed.checked_sub(k * GROUP) {
            Some(0) => add_group_with_one::<0>(g, sum, shift, z0, z1, kernel),
            Some(1) => add_group_with_one::<1>(g, sum, shift, z0, z1, kernel),
            Some(2) => add_group_with_one::<2>(g, sum, shift, z0, z1, kernel),
            Some(3) => add_group_with_one::<3>(g, sum, shift, z0, z1, kernel),
            Some(4) => add_group_with_one::<4>(g, sum, shift, z0, z1, kernel),
            _ => add_group(g, sum, shift, z0, z1, |x: [f64; GROUP]| kernel.lanes_in_range(x)),
        }
    }
    let first = rows.len() - groups.remainder().len();
    for (a, r) in groups.remainder().iter().enumerate() {
        if first + a == observed {
            for acc in sum.iter_mut() {
                *acc += 1.0;
            }
        } else {
            add_group(std::slice::from_ref(r), sum, shift, z0, z1, |x: [f64; 1]| {
                kernel.lanes_in_range(x)
            });
        }
    }
}

/// Adds Σ exp(l_a − shift) over the N rows `g` to every lane's sum, in the rows' order, with
/// `exp` the exponential of N lanes.
#[inline(always)]
fn add_group<const N: usize>(
    g: &[LogitRow],
    sum: &mut [f64],
    shift: &[f64],
    z0: &[f64],
    z1: &[f64],
    exp: impl Fn([f64; N]) -> [f64; N],
) {
    for (((acc, &m), &x0), &x1) in sum.iter_mut().zip(shift).zip(z0).zip(z1) {
        let e = exp(crate::lanes::from_fn(|i| g[i].logit(x0, x1) - m));
        *acc = e.iter().fold(*acc, |s, &e| s + e);
    }
}

/// [`add_group`] of a whole group in range whose row `K` is the observed action: its term is
/// 1, the other GROUP − 1 are evaluated.
#[inline(always)]
fn add_group_with_one<const K: usize>(
    g: &[LogitRow],
    sum: &mut [f64],
    shift: &[f64],
    z0: &[f64],
    z1: &[f64],
    kernel: &ExpKernel,
) {
    for (((acc, &m), &x0), &x1) in sum.iter_mut().zip(shift).zip(z0).zip(z1) {
        let others: [f64; GROUP - 1] = kernel.lanes_in_range(crate::lanes::from_fn(|i| {
            g[i + usize::from(i >= K)].logit(x0, x1) - m
        }));
        let e: [f64; GROUP] = crate::lanes::from_fn(|i| match i.cmp(&K) {
            std::cmp::Ordering::Less => others[i],
            std::cmp::Ordering::Equal => 1.0,
            std::cmp::Ordering::Greater => others[i - 1],
        });
        *acc = e.iter().fold(*acc, |s, &e| s + e);
    }
}

/// What a window step's logit table says about the range of its shifted logits l_a − l_obs,
/// for the test [`LogitSpread::in_range`]: the largest differences of the rows' progress,
/// safety and offset terms from the observed row's, and the largest magnitudes of the terms.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LogitSpread {
    /// max_a |p_a − p_obs|, max_a |s_a − s_obs|, max_a |o_a − o_obs|.
    spread: [f64; 3],
    /// max_a |p_a|, max_a |s_a|, max_a |o_a|.
    size: [f64; 3],
}

impl LogitSpread {
    /// The spread of the logit table `rows` with observed row `obs`.
    fn of(rows: &[LogitRow], obs: &LogitRow) -> Self {
        let terms = |r: &LogitRow| [r.progress, r.safety, r.offset];
        let (o, mut spread, mut size) = (terms(obs), [0.0f64; 3], [0.0f64; 3]);
        for r in rows {
            for (k, x) in terms(r).into_iter().enumerate() {
                spread[k] = spread[k].max((x - o[k]).abs());
                size[k] = size[k].max(x.abs());
            }
        }
        Self { spread, size }
    }

    /// Whether every lane's shifted logits, as computed, lie in [−708, 709]. A bound on their
    /// exact values, |z_p|·max_a |p_a − p_obs| + |z_s|·max_a |s_a − s_obs| + max_a |o_a − o_obs|,
    /// must stay below 700, and one on the logits themselves below 10¹², so that the rounding
    /// of the two fused multiply-adds and the subtraction (at most a few ulp of the logits,
    /// < 10⁻³) cannot carry a value past the range. NaN or infinite inputs fail the test.
    #[inline(always)]
    fn in_range(&self, z0: &[f64], z1: &[f64]) -> bool {
        let ([dp, ds, doff], [mp, ms, moff]) = (self.spread, self.size);
        z0.iter().zip(z1).all(|(&x0, &x1)| {
            let (a0, a1) = (x0.abs(), x1.abs());
            let spread = a0 * dp + a1 * ds + doff;
            let size = a0 * mp + a1 * ms + moff;
            spread <= 700.0 && size <= 1e12
        })
    }
}

/// log π_H(a_obs) = l_obs − m − ln Σ_a exp(l_a − m) with m the maximum logit, for one
/// particle: the rare lanes whose shift by the observed logit overflows.
fn log_prob_by_max(rows: &[LogitRow], observed: usize, z0: f64, z1: f64) -> f64 {
    let m = rows.iter().fold(f64::NEG_INFINITY, |m, r| m.max(r.logit(z0, z1)));
    let sum: f64 = rows.iter().map(|r| exp_fused(r.logit(z0, z1) - m)).sum();
    rows[observed].logit(z0, z1) - m - ln_fused(sum)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The textbook formula: log π(a_obs) = −η zᵀr̄_obs − ln Σ_a exp(−η zᵀr̄_a), summed over the
    /// window with weights ρ^age, one particle at a time, with the library exp and ln.
    fn reference(
        z: [f64; 2],
        table: &[Vec<[f64; 5]>],
        obs: &[usize],
        fixed: [f64; 3],
        eta: f64,
        rho: f64,
    ) -> f64 {
        let zfull = [z[0], z[1], fixed[0], fixed[1], fixed[2]];
        let cost = |r: &[f64; 5]| r.iter().zip(&zfull).map(|(f, w)| f * w).sum::<f64>();
        table
            .iter()
            .zip(obs)
            .enumerate()
            .map(|(age, (rows, &o))| {
                let norm: f64 = rows.iter().map(|r| (-eta * cost(r)).exp()).sum();
                rho.powi(age as i32) * (-eta * cost(&rows[o]) - norm.ln())
            })
            .sum()
    }

    proptest! {
        #[test]
        fn optimised_likelihood_matches_the_textbook_formula(
            n_particles in 1usize..40,
            n_actions in 1usize..20,
            n_steps in 1usize..6,
            seed in any::<u64>(),
            eta in 0.1f64..20.0,
            rho in 0.1f64..1.0,
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let fixed = [rng.random_range(0.0..2.0), rng.random_range(0.0..2.0), rng.random_range(0.0..0.5)];
            let table: Vec<Vec<[f64; 5]>> = (0..n_steps)
                .map(|_| (0..n_actions).map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.5))).collect())
                .collect();
            let obs: Vec<usize> = (0..n_steps).map(|_| rng.random_range(0..n_actions)).collect();
            let z: Vec<[f64; 2]> = (0..n_particles)
                .map(|_| [rng.random_range(-0.5..2.5), rng.random_range(-0.5..2.5)])
                .collect();
            // Stored as a ring whose newest step sits in the middle, as the filter's does.
            let head = seed as usize % n_steps;
            let slots: Vec<usize> = (0..n_steps).map(|age| (head + age) % n_steps).collect();
            let mut rows = vec![LogitRow::default(); n_steps * n_actions];
            let mut observed = vec![0; n_steps];
            for (age, &slot) in slots.iter().enumerate() {
                for (a, r) in table[age].iter().enumerate() {
                    rows[slot * n_actions + a] = LogitRow::new(&SplitRow::new(r, fixed), eta);
                }
                observed[slot] = obs[age];
            }
            let decay: Vec<f64> = (0..n_steps).map(|age| rho.powi(age as i32)).collect();
            let window = Window { rows: &rows, n_actions, slots: &slots, observed: &observed, decay: &decay };
            let mut scratch = Scratch::new(1);
            let mut out = vec![0.0; n_particles];
            window_log_likelihoods(&z, &window, &mut scratch, &mut out);
            for (zj, got) in z.iter().zip(&out) {
                let want = reference(*zj, &table, &obs, fixed, eta, rho);
                prop_assert!((got - want).abs() <= 1e-12 * want.abs().max(1.0), "{got} vs {want}");
            }
        }
    }

    /// `n` logit rows of η = 10 with random progress (in [−1, 0)), safety ([0, 6)) and fixed
    /// ([0, 2)) parts.
    fn random_logit_rows(rng: &mut impl rand::Rng, n: usize) -> Vec<LogitRow> {
        (0..n)
            .map(|_| {
                let split = SplitRow {
                    progress: rng.random_range(-1.0..0.0),
                    safety: rng.random_range(0.0..6.0),
                    fixed: rng.random_range(0.0..2.0),
                };
                LogitRow::new(&split, 10.0)
            })
            .collect()
    }

    /// `n` adapted weights z with both components in [−0.5, 2.5).
    fn random_z(rng: &mut impl rand::Rng, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|_| [rng.random_range(-0.5..2.5), rng.random_range(-0.5..2.5)])
            .collect()
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n_actions = 15;
        let rows = random_logit_rows(&mut rng, 3 * n_actions);
        let window = Window {
            rows: &rows,
            n_actions,
            slots: &[1, 0, 2],
            observed: &[3, 14, 7],
            decay: &[1.0, 0.7, 0.49],
        };
        let z = random_z(&mut rng, 203);
        let mut scratch = Scratch::new(3);
        let spreads = scratch.spreads_of(&window);
        let run = |arch: pulp::Arch| {
            let mut out = vec![0.0; z.len()];
            arch.dispatch(WindowPass {
                z: &z,
                window: &window,
                spreads,
                out: &mut out,
            });
            out.iter().map(|x| x.to_bits()).collect::<Vec<u64>>()
        };
        let scalar = run(pulp::Arch::Scalar);
        assert_eq!(run(pulp::Arch::new()), scalar);
        #[cfg(target_arch = "x86_64")]
        if let Some(v3) = pulp::x86::V3::try_new() {
            assert_eq!(run(pulp::Arch::V3(v3)), scalar);
        }
    }

    #[test]
    fn the_parallel_pass_gives_the_bits_of_the_sequential_one() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n_actions = 15;
        let rows = random_logit_rows(&mut rng, 2 * n_actions);
        let window = Window {
            rows: &rows,
            n_actions,
            slots: &[1, 0],
            observed: &[9, 2],
            decay: &[1.0, 0.7],
        };
        // Runs of 100 particles, across the blocks' boundaries; the last run is partial.
        let want = random_z(&mut rng, 3 * 256 + BLOCK + 5);
        let mut sequential = vec![0.0; want.len()];
        window_log_likelihoods(&want, &window, &mut Scratch::new(2), &mut sequential);
        assert!(sequential.iter().all(|x| x.is_finite()));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (mut z, mut out) = (vec![[0.0; 2]; want.len()], vec![0.0; want.len()]);
            let mut made = Vec::new();
            let mut produce = |k: usize, run: &mut [[f64; 2]]| {
                made.push((k, run.len()));
                run.copy_from_slice(&want[100 * k..100 * k + run.len()]);
            };
            pool.install(|| {
                produce_and_evaluate(&mut z, 100, &window, &mut Scratch::new(2), &mut out, &mut produce)
            });
            assert_eq!(bits(&out), bits(&sequential), "{threads} threads");
            let runs: Vec<(usize, usize)> = (0..9).map(|k| (k, if k < 8 { 100 } else { 37 })).collect();
            assert_eq!(made, runs, "the runs are made in order, each once");
        }
    }

    /// Two actions: the first with logit `progress`·z_p, the second with logit 0.
    fn two_actions(progress: f64) -> [LogitRow; 2] {
        [
            LogitRow {
                progress,
                safety: 0.0,
                offset: 0.0,
            },
            LogitRow::default(),
        ]
    }

    /// A window of one step over `rows` (two actions) in which the second action was observed.
    fn one_step_observing_the_second<'a>(rows: &'a [LogitRow; 2], decay: &'a [f64]) -> Window<'a> {
        Window {
            rows,
            n_actions: 2,
            slots: &[0],
            observed: &[1],
            decay,
        }
    }

    #[test]
    fn an_observed_action_beyond_the_shifts_range_keeps_its_finite_log_probability() {
        // l = (1000, 0) for z_p = −1, the observed action the second: e^(l − l_obs) overflows,
        // and the lane is evaluated again shifted by the maximum, log π = −1000 − ln(1 + e⁻¹⁰⁰⁰).
        let rows = two_actions(-1000.0);
        let window = one_step_observing_the_second(&rows, &[0.5]);
        let mut out = [0.0; 2];
        window_log_likelihoods(
            &[[-1.0, 0.0], [1.0, 0.0]],
            &window,
            &mut Scratch::new(1),
            &mut out,
        );
        assert_eq!(out[0], -500.0);
        assert!(
            (out[1] - 0.5 * -(1.0 + (-1000.0f64).exp()).ln()).abs() < 1e-15,
            "{}",
            out[1]
        );
    }

    #[test]
    fn overflowing_logits_give_minus_infinity_not_nan() {
        // l = −10³⁰⁸·z_p overflows to +∞ for z_p = −10: +∞ − max is NaN.
        let rows = two_actions(-1e308);
        let window = one_step_observing_the_second(&rows, &[1.0]);
        let mut scratch = Scratch::new(1);
        let mut out = [0.0; 3];
        window_log_likelihoods(
            &[[-10.0, 0.0], [1.0, 1.0], [0.0, 0.0]],
            &window,
            &mut scratch,
            &mut out,
        );
        assert_eq!(out[0], f64::NEG_INFINITY);
        assert!(out[1].is_finite() && (out[2] + 2f64.ln()).abs() < 1e-15);
    }

    #[test]
    fn the_range_test_passes_only_blocks_whose_shifted_logits_stay_in_range() {
        let rows = two_actions(-1.0);
        let obs = rows[1];
        assert!(LogitSpread::of(&rows, &obs).in_range(&[1.0, -650.0], &[0.0, 3.0]));
        // |z_p|·|Δp| = 701 in one lane fails the whole block, whatever the other lanes.
        assert!(!LogitSpread::of(&rows, &obs).in_range(&[1.0, -701.0], &[0.0, 0.0]));
        // A small spread on huge logits fails too (rounding could carry it out of range).
        let huge = [
            LogitRow {
                progress: 2e12,
                safety: 0.0,
                offset: 0.0,
            },
            LogitRow {
                progress: 2e12 - 1.0,
                safety: 0.0,
                offset: 0.0,
            },
        ];
        assert!(!LogitSpread::of(&huge, &huge[1]).in_range(&[1.0], &[0.0]));
        assert!(!LogitSpread::of(&rows, &obs).in_range(&[f64::NAN], &[0.0]));
        assert!(!LogitSpread::of(&rows, &obs).in_range(&[f64::INFINITY], &[0.0]));
    }

    #[test]
    fn the_observed_term_added_as_one_gives_the_bits_of_its_exponential() {
        // Every observed slot of whole groups and of a remainder: the in-range pass, which adds
        // the observed action's term as 1, against the checked pass, which evaluates it.
        use rand::SeedableRng;
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for n_actions in [1, 3, GROUP, 7, 15] {
            let rows = random_logit_rows(&mut rng, n_actions);
            let z = random_z(&mut rng, 37);
            let (z0, z1): (Vec<f64>, Vec<f64>) = z.iter().map(|z| (z[0], z[1])).unzip();
            for observed in 0..n_actions {
                assert!(LogitSpread::of(&rows, &rows[observed]).in_range(&z0, &z1));
                let shift: Vec<f64> = z.iter().map(|z| rows[observed].logit(z[0], z[1])).collect();
                let kernel = ExpKernel::FUSED;
                let mut evaluated = vec![0.25; z.len()];
                add_exponentials_checked(&rows, &mut evaluated, &shift, &z0, &z1, &kernel);
                let mut added = vec![0.25; z.len()];
                add_exponentials_in_range(&rows, observed, &mut added, &shift, &z0, &z1, &kernel);
                for (j, (a, e)) in added.iter().zip(&evaluated).enumerate() {
                    assert_eq!(
                        a.to_bits(),
                        e.to_bits(),
                        "A = {n_actions}, observed {observed}, lane {j}"
                    );
                }
            }
        }
    }

    #[test]
    fn blocks_with_and_without_the_range_tests_give_the_same_bits() {
        // Lane 0 alone puts its block out of range: the second block's lanes (in range) must
        // give the bits they give in a block of their own.
        let rows = two_actions(-1000.0);
        let window = one_step_observing_the_second(&rows, &[0.5]);
        let z: Vec<[f64; 2]> = (0..BLOCK + 3).map(|j| [-0.5 + 0.01 * j as f64, 0.0]).collect();
        let mut wide = vec![0.0; z.len()];
        let mut mixed = z.clone();
        mixed[0] = [-1.0, 0.0];
        window_log_likelihoods(&z, &window, &mut Scratch::new(1), &mut wide);
        let mut out = vec![0.0; z.len()];
        window_log_likelihoods(&mixed, &window, &mut Scratch::new(1), &mut out);
        assert!(LogitSpread::of(&rows, &rows[1]).in_range(&[z[1][0]], &[0.0]));
        assert!(!LogitSpread::of(&rows, &rows[1]).in_range(&[mixed[0][0]], &[0.0]));
        for j in 1..z.len() {
            assert_eq!(out[j].to_bits(), wide[j].to_bits(), "particle {j}");
        }
    }
}
