//! The Boltzmann human policy π_H(a | s, z) ∝ exp(−η·zᵀ r̄(s, a_R, a)) (eq. boltzmann_policy):
//! log-probabilities by log-sum-exp, the expected action, and sampling.

use super::features::{FeatureLanes, FeatureTable, Features, N_FEATURES, PROGRESS, SAFETY};
use crate::sim::vehicle::LANES;
use crate::sim::Control;
use rand::Rng;

/// log Σ exp(x_i), stable for any finite input; −∞ for an empty or all −∞ slice.
#[inline]
pub fn log_sum_exp(xs: &[f64]) -> f64 {
    let m = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + xs.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// 1.5·2⁵²: adding it to a double of magnitude < 2⁵¹ rounds it to the nearest integer, which
/// then sits in the low bits of the sum (the exponent trick of branch-free exp).
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// ln 2 split in a high part with 21 trailing zero bits (so n·LN2_HI is exact for |n| < 2¹¹)
/// and the rest (fdlibm's constants).
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);

/// eˣ without branches or library calls, so that a loop over independent lanes vectorises.
///
/// Cody–Waite reduction x = n·ln 2 + r with |r| ≤ ln 2 / 2, degree-11 near-minimax polynomial
/// of eʳ (approximation error < 1.2·10⁻¹⁷ with its coefficients as doubles, about 0.05 ulp),
/// scaling by 2ⁿ through the exponent bits. Within 2 ulp of the correctly rounded eˣ; 0 below
/// −708, +∞ above 709, NaN for NaN. Only IEEE add, multiply and integer bit operations are
/// used, so every SIMD width gives the same bits.
#[inline(always)]
pub fn exp_branchless(x: f64) -> f64 {
    // NaN stays NaN.
    let xc = x.clamp(-708.0, 709.0);
    let t = xc * std::f64::consts::LOG2_E + ROUND_MAGIC;
    let n = t - ROUND_MAGIC;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // Degree-11 near-minimax (Chebyshev) fit of eʳ on [−ln 2 / 2, ln 2 / 2]: eʳ ≈ 1 + r + r²·q(r)
    // with q's coefficients C[k] of rᵏ (those of 1 and r round to 1); approximation error of
    // the polynomial with these double coefficients, evaluated exactly: below 1.2·10⁻¹⁷
    // (largest near r = −0.335). q is evaluated by Estrin's scheme, whose short dependency
    // chains let the lanes of a loop overlap in the pipeline.
    const C: [f64; 10] = EXP_Q;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let b0 = (C[0] + C[1] * r) + (C[2] + C[3] * r) * r2;
    let b1 = (C[4] + C[5] * r) + (C[6] + C[7] * r) * r2;
    let q = (b0 + b1 * r4) + (C[8] + C[9] * r) * r8;
    let p = 1.0 + (r + r2 * q);
    let scale = f64::from_bits(t.to_bits().wrapping_sub(ROUND_MAGIC.to_bits()).wrapping_add(1023) << 52);
    let y = p * scale;
    if x < -708.0 {
        0.0
    } else if x > 709.0 {
        f64::INFINITY
    } else {
        y
    }
}

/// The argument reduction of [`ln_branchless`] and [`ln_fused`]: x = 2ᵉ·m with m ∈ [√½, √2)
/// (subnormals scaled by 2⁵⁴ first), as (e, u = (m − 1)/(m + 1)). Branch-free.
#[inline(always)]
fn ln_reduce(x: f64) -> (f64, f64) {
    const TWO_54: f64 = 18_014_398_509_481_984.0;
    let sub = x < f64::MIN_POSITIVE;
    let xs = if sub { x * TWO_54 } else { x };
    let bits = xs.to_bits();
    // The biased exponent as a double, by the same exponent trick: 2⁵² + e_biased − 2⁵².
    let e_biased = f64::from_bits(0x4330_0000_0000_0000 | ((bits >> 52) & 0x7ff)) - 4_503_599_627_370_496.0;
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let big = m > std::f64::consts::SQRT_2;
    let m = if big { 0.5 * m } else { m };
    let e = e_biased - 1023.0 + if big { 1.0 } else { 0.0 } - if sub { 54.0 } else { 0.0 };
    (e, (m - 1.0) / (m + 1.0))
}

/// `y` (ln x of a positive finite x) with ln's special values: ln 0 = −∞, ln +∞ = +∞, NaN for
/// negative x and NaN.
#[inline(always)]
fn ln_special_values(x: f64, y: f64) -> f64 {
    if x == 0.0 {
        f64::NEG_INFINITY
    } else if x == f64::INFINITY {
        f64::INFINITY
    } else if x > 0.0 {
        y
    } else {
        f64::NAN
    }
}

/// ln x without branches or library calls, so that a loop over independent lanes vectorises.
///
/// x = 2ᵉ·m with m ∈ [√½, √2), ln m = 2·atanh u with u = (m − 1)/(m + 1), |u| ≤ 0.172, by its
/// series to u²³ (truncation < 10⁻¹⁷). Within 2 ulp of the correctly rounded ln x for every
/// positive x (subnormals included); ln 0 = −∞, ln +∞ = +∞, NaN for negative x and NaN.
#[inline(always)]
pub fn ln_branchless(x: f64) -> f64 {
    let (e, u) = ln_reduce(x);
    let u2 = u * u;
    const C: [f64; 11] = LN_SERIES;
    let mut p = C[0];
    for c in &C[1..] {
        p = p * u2 + c;
    }
    let ln_m = 2.0 * u + 2.0 * u * (u2 * p);
    let y = e * LN2_HI + (ln_m + e * LN2_LO);
    ln_special_values(x, y)
}

/// The coefficients `C[k]` of rᵏ in q(r) of [`exp_branchless`]'s eʳ ≈ 1 + r + r²·q(r).
const EXP_Q: [f64; 10] = [
    5.000_000_000_000_019e-1,
    1.666_666_666_666_668e-1,
    4.166_666_666_648_81e-2,
    8.333_333_333_319_601e-3,
    1.388_888_895_231_477_5e-3,
    1.984_126_989_004_711_3e-4,
    2.480_148_548_232_849_4e-5,
    2.755_724_091_857_897e-6,
    2.763_263_963_904_103e-7,
    2.511_003_760_596_377_7e-8,
];

/// eˣ for the shifted arguments x = l − l_ref of a log-sum-exp (the filter's likelihood and
/// softmax evaluate one per particle, action and window step): [`exp_branchless`]'s reduction
/// and polynomial coefficients with every multiply-add fused (`f64::mul_add`), q(r) in two
/// halves by Horner's scheme, 19 floating-point operations instead of 34.
///
/// Within 2 ulp of the correctly rounded eˣ for −708 ≤ x ≤ 709; 0 below −708 (−∞ included),
/// +∞ above 709, NaN for NaN. A fused multiply-add is rounded once on every machine, so every
/// SIMD width gives the same bits. Fast only where the code is compiled with FMA (pulp's V3
/// and V4 dispatch); without it `mul_add` is the library's software `fma`.
#[inline(always)]
pub fn exp_fused(x: f64) -> f64 {
    ExpKernel::FUSED.lanes([x])[0]
}

/// The constants of [`exp_fused`] as values, and its evaluation over N independent arguments,
/// each step written for all N before the next (a loop body that needs N exponentials holds
/// N independent dependency chains and loads its operands once). Each lane gives
/// [`exp_fused`]'s bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpKernel {
    /// log₂ e.
    log2_e: f64,
    /// [`ROUND_MAGIC`].
    round: f64,
    ln2_hi: f64,
    ln2_lo: f64,
    /// The coefficients of q(r), [`EXP_Q`].
    q: [f64; 10],
}

impl ExpKernel {
    /// The constants as compile-time constants (what [`exp_fused`] uses).
    pub const FUSED: Self = Self {
        log2_e: std::f64::consts::LOG2_E,
        round: ROUND_MAGIC,
        ln2_hi: LN2_HI,
        ln2_lo: LN2_LO,
        q: EXP_Q,
    };

    /// The same constants, hidden from the optimiser (`black_box`): a SIMD loop that takes
    /// them from a kernel made outside it holds them as loop-invariant vectors (in registers,
    /// or spilled and read as memory operands of the multiply-adds) instead of broadcasting
    /// each from the constant pool in every iteration, a dozen instructions per exponential.
    /// The bits are those of [`ExpKernel::FUSED`].
    #[inline(always)]
    pub fn opaque() -> Self {
        std::hint::black_box(Self::FUSED)
    }

    /// [`exp_fused`] of every lane: 0 below −708 (−∞ included), +∞ above 709, NaN for NaN.
    #[inline(always)]
    pub fn lanes<const N: usize>(&self, x: [f64; N]) -> [f64; N] {
        let y = self.lanes_in_range(x);
        crate::lanes::from_fn(|i| {
            if x[i] < -708.0 {
                0.0
            } else if x[i] > 709.0 {
                f64::INFINITY
            } else {
                y[i]
            }
        })
    }

    /// [`ExpKernel::lanes`] for arguments the caller knows to lie in [−708, 709], where the
    /// two are the same bits: the range tests and their selects are left out. Outside that
    /// range the exponent bits are wrong (NaN stays NaN).
    #[inline(always)]
    pub fn lanes_in_range<const N: usize>(&self, x: [f64; N]) -> [f64; N] {
        let t = crate::lanes::map(&x, |x| x.mul_add(self.log2_e, self.round));
        let mut r = [0.0; N];
        for i in 0..N {
            let n = t[i] - self.round;
            r[i] = (-n).mul_add(self.ln2_lo, (-n).mul_add(self.ln2_hi, x[i]));
        }
        // eʳ ≈ 1 + r·(1 + r·q(r)), q(r) = lo(r) + r⁵·hi(r) with lo and hi of degree 4 each by
        // Horner's scheme (every step multiplies a running value, so no constant register has
        // to be copied): two chains of four multiply-adds instead of one of nine, so the
        // pipeline overlaps more of a block's exponentials.
        let mut lo = [self.q[4]; N];
        let mut hi = [self.q[9]; N];
        for k in (0..4).rev() {
            for i in 0..N {
                lo[i] = lo[i].mul_add(r[i], self.q[k]);
                hi[i] = hi[i].mul_add(r[i], self.q[k + 5]);
            }
        }
        let q: [f64; N] = crate::lanes::from_fn(|i| {
            let r2 = r[i] * r[i];
            hi[i].mul_add((r2 * r2) * r[i], lo[i])
        });
        crate::lanes::from_fn(|i| {
            let p = q[i].mul_add(r[i], 1.0).mul_add(r[i], 1.0);
            let scale = f64::from_bits(
                t[i].to_bits()
                    .wrapping_sub(ROUND_MAGIC.to_bits())
                    .wrapping_add(1023)
                    << 52,
            );
            p * scale
        })
    }
}

/// 1/(2k + 1) for k = 11 … 1: the series of atanh in [`ln_branchless`] and [`ln_fused`].
const LN_SERIES: [f64; 11] = [
    1.0 / 23.0,
    1.0 / 21.0,
    1.0 / 19.0,
    1.0 / 17.0,
    1.0 / 15.0,
    1.0 / 13.0,
    1.0 / 11.0,
    1.0 / 9.0,
    1.0 / 7.0,
    1.0 / 5.0,
    1.0 / 3.0,
];

/// ln x as [`ln_branchless`] (same reduction, series and special values) with every
/// multiply-add fused (`f64::mul_add`), the companion of [`exp_fused`]. Every SIMD width gives
/// the same bits; within 2 ulp of the correctly rounded ln x for every positive x; ln 0 = −∞,
/// ln +∞ = +∞, NaN for negative x and NaN.
#[inline(always)]
pub fn ln_fused(x: f64) -> f64 {
    let (e, u) = ln_reduce(x);
    let u2 = u * u;
    let mut p = LN_SERIES[0];
    for c in &LN_SERIES[1..] {
        p = p.mul_add(u2, *c);
    }
    let two_u = 2.0 * u;
    let ln_m = two_u.mul_add(u2 * p, two_u);
    // e·LN2_HI is exact (|e| < 2¹¹), so fusing it changes nothing but one rounding.
    let y = e.mul_add(LN2_HI, e.mul_add(LN2_LO, ln_m));
    ln_special_values(x, y)
}

/// The full 5-vector z from the two adapted weights and the three fixed ones.
#[inline]
pub fn full_z(adapted: [f64; 2], fixed: [f64; 3]) -> [f64; N_FEATURES] {
    [adapted[0], adapted[1], fixed[0], fixed[1], fixed[2]]
}

/// −η·zᵀ r̄ for one row.
#[inline]
pub fn logit(row: &Features, z: &[f64; N_FEATURES], eta: f64) -> f64 {
    -eta * row.iter().zip(z).map(|(f, w)| f * w).sum::<f64>()
}

/// Log-probabilities of every grid action, into `out` (same length as `table`).
#[inline]
pub fn log_probs_into(table: &[Features], z: &[f64; N_FEATURES], eta: f64, out: &mut [f64]) {
    for (o, row) in out.iter_mut().zip(table) {
        *o = logit(row, z, eta);
    }
    let lse = log_sum_exp(out);
    for o in out.iter_mut() {
        *o -= lse;
    }
}

/// The per-action parts of the logits that do not depend on the adapted weights, so a filter
/// can evaluate many z quickly: logit(a) = −η·(z_p·progress + z_s·safety + fixed(a)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SplitRow {
    /// Progress feature.
    pub progress: f64,
    /// Safety feature.
    pub safety: f64,
    /// Fixed-weight part Σ_{k≥2} z_k·r̄_k.
    pub fixed: f64,
}

impl SplitRow {
    /// Splits a feature row for fixed weights `z_fixed`.
    #[inline]
    pub fn new(row: &Features, z_fixed: [f64; 3]) -> Self {
        Self {
            progress: row[PROGRESS],
            safety: row[SAFETY],
            fixed: row[2] * z_fixed[0] + row[3] * z_fixed[1] + row[4] * z_fixed[2],
        }
    }

    /// −η·zᵀ r̄ for adapted weights `z`.
    #[inline]
    pub fn logit(&self, z: [f64; 2], eta: f64) -> f64 {
        -eta * (z[0] * self.progress + z[1] * self.safety + self.fixed)
    }
}

/// log π_H(a_obs | ·) for adapted weights `z` over split rows (no allocation).
#[inline]
pub fn log_prob_of(rows: &[SplitRow], observed: usize, z: [f64; 2], eta: f64) -> f64 {
    let mut m = f64::NEG_INFINITY;
    for r in rows {
        m = m.max(r.logit(z, eta));
    }
    let s: f64 = rows.iter().map(|r| (r.logit(z, eta) - m).exp()).sum();
    rows[observed].logit(z, eta) - m - s.ln()
}

/// The costs zᵀ r̄ of the [`LANES`] actions of one block, each summed over the features in
/// order (the sum of [`logit`]).
#[inline(always)]
fn block_costs(lanes: &FeatureLanes, z: &[f64; N_FEATURES]) -> [f64; LANES] {
    let mut c = [-0.0; LANES];
    for (f, w) in lanes.iter().zip(z) {
        for (ci, fi) in c.iter_mut().zip(f) {
            *ci += fi * w;
        }
    }
    c
}

/// The expected action Σ_a π(a)·a (a deterministic surrogate of the human). NaN logits get
/// no weight; if no action has a usable weight (every logit −∞ or NaN) the uniform policy's
/// mean action is returned, so the result is always finite for a finite grid.
///
/// The logits, their maximum and the weights exp(l_a − max l) ([`exp_branchless`]) are
/// evaluated a block of [`LANES`] actions at a time, always over the whole block (loops of
/// constant trip count that vectorise; lanes past the last action are ignored); the sums
/// run over the actions in order. The logits of the first block (every logit, for A ≤
/// [`LANES`]) are computed once, in the pass that finds their maximum.
#[inline(always)]
pub fn expected_action(
    table: &FeatureTable,
    actions: &[Control],
    z: &[f64; N_FEATURES],
    eta: f64,
) -> Control {
    let logits = |lanes: &FeatureLanes| block_costs(lanes, z).map(|c| -eta * c);
    let mut first = [f64::NEG_INFINITY; LANES];
    let mut m = f64::NEG_INFINITY;
    for (b, (lanes, n)) in table.blocks().enumerate() {
        let mut l = logits(lanes);
        for li in &mut l[n..] {
            *li = f64::NEG_INFINITY;
        }
        // `f64::max` ignores a NaN operand, so NaN logits never become the maximum; the
        // maximum of the block by halving (the order does not change it).
        let mut half = l;
        let mut width = LANES;
        while width > 1 {
            width /= 2;
            for i in 0..width {
                half[i] = half[i].max(half[i + width]);
            }
        }
        m = m.max(half[0]);
        if b == 0 {
            first = l;
        }
    }
    let (mut total, mut steer, mut accel) = (0.0, 0.0, 0.0);
    for (b, ((lanes, _), acts)) in table.blocks().zip(actions.chunks(LANES)).enumerate() {
        let mut w = if b == 0 { first } else { logits(lanes) };
        for wi in w.iter_mut() {
            *wi = exp_branchless(*wi - m);
        }
        (total, steer, accel) = weighted_sums(&w, acts, (total, steer, accel));
    }
    if total > 0.0 && total.is_finite() {
        Control::new(steer / total, accel / total)
    } else {
        let n = actions.len().max(1) as f64;
        let (s_sum, a_sum) = actions
            .iter()
            .fold((0.0, 0.0), |(x, y), a| (x + a.steer, y + a.accel));
        Control::new(s_sum / n, a_sum / n)
    }
}

/// Adds Σ w_a, Σ w_a·steer_a and Σ w_a·accel_a over the actions `acts` of one block (weights
/// `w`, NaN weights skipped) to `sums`, in the actions' order. Not inlined: as a function of
/// its own its three running sums stay in registers (inlined into the expected action's
/// SIMD code they were kept on the stack, a store and a reload per action on the chain).
#[inline(never)]
fn weighted_sums(w: &[f64; LANES], acts: &[Control], sums: (f64, f64, f64)) -> (f64, f64, f64) {
    let (mut total, mut steer, mut accel) = sums;
    for (&wi, a) in w.iter().zip(acts) {
        if wi.is_nan() {
            continue;
        }
        total += wi;
        steer += wi * a.steer;
        accel += wi * a.accel;
    }
    (total, steer, accel)
}

/// The grid action minimising zᵀ r̄ (a best responder; ties go to the first, NaN costs
/// never win).
#[inline(always)]
pub fn best_response(table: &FeatureTable, z: &[f64; N_FEATURES]) -> usize {
    let mut best = 0;
    let mut best_cost = f64::INFINITY;
    for (b, (lanes, n)) in table.blocks().enumerate() {
        for (i, &c) in block_costs(lanes, z).iter().enumerate().take(n) {
            if c < best_cost {
                best = b * LANES + i;
                best_cost = c;
            }
        }
    }
    best
}

/// Samples a grid action index from π_H by inverse CDF on one uniform draw.
pub fn sample_action<R: Rng + ?Sized>(
    table: &[Features],
    z: &[f64; N_FEATURES],
    eta: f64,
    rng: &mut R,
) -> usize {
    let m = table
        .iter()
        .map(|r| logit(r, z, eta))
        .fold(f64::NEG_INFINITY, f64::max);
    let total: f64 = table.iter().map(|r| (logit(r, z, eta) - m).exp()).sum();
    let mut u = rng.random::<f64>() * total;
    for (i, row) in table.iter().enumerate() {
        u -= (logit(row, z, eta) - m).exp();
        if u < 0.0 {
            return i;
        }
    }
    table.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn table_strategy() -> impl Strategy<Value = Vec<Features>> {
        prop::collection::vec(prop::array::uniform5(-2.0f64..2.0), 1..20)
    }

    proptest! {
        #[test]
        fn probabilities_sum_to_one_and_match_brute_force_softmax(
            table in table_strategy(),
            z in prop::array::uniform5(0.0f64..2.0),
            eta in 0.0f64..50.0,
        ) {
            let mut lp = vec![0.0; table.len()];
            log_probs_into(&table, &z, eta, &mut lp);
            let total: f64 = lp.iter().map(|l| l.exp()).sum();
            prop_assert!((total - 1.0).abs() < 1e-9);
            // Brute force: exp(logit) / Σ exp(logit) without any shift.
            let raw: Vec<f64> = table.iter().map(|r| {
                let c: f64 = r.iter().zip(&z).map(|(f, w)| f * w).sum();
                (-eta * c).exp()
            }).collect();
            let norm: f64 = raw.iter().sum();
            for (l, r) in lp.iter().zip(&raw) {
                prop_assert!((l.exp() - r / norm).abs() < 1e-9);
            }
            // The split evaluation agrees.
            let rows: Vec<SplitRow> = table.iter().map(|r| SplitRow::new(r, [z[2], z[3], z[4]])).collect();
            for (i, l) in lp.iter().enumerate() {
                prop_assert!((log_prob_of(&rows, i, [z[0], z[1]], eta) - l).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn branchless_exp_and_ln_match_the_library_to_two_ulp() {
        exp_and_ln_match_the_library_to_two_ulp(exp_branchless, ln_branchless);
        assert_eq!(exp_branchless(800.0), f64::INFINITY);
    }

    #[test]
    fn fused_exp_and_ln_match_the_library_to_two_ulp() {
        exp_and_ln_match_the_library_to_two_ulp(exp_fused, ln_fused);
        // The largest term of a shifted log-sum-exp is exactly 1.
        assert_eq!(exp_fused(0.0), 1.0);
    }

    #[test]
    fn every_lane_of_the_lockstep_exp_is_the_one_lane_exp() {
        let x = [-3.25, 0.0, f64::NEG_INFINITY, 709.5, -707.9, f64::NAN, 0.3466];
        let lanes = ExpKernel::opaque().lanes(x);
        for (&x, e) in x.iter().zip(lanes) {
            let one = exp_fused(x);
            assert!(
                e.to_bits() == one.to_bits() || (e.is_nan() && one.is_nan()),
                "exp({x})"
            );
        }
        assert!((lanes[0] - (-3.25f64).exp()).abs() < 1e-16);
        // Inside [−708, 709] the evaluation without range tests gives the same bits.
        let kernel = ExpKernel::opaque();
        let mut x: f64 = -708.0;
        while x <= 709.0 {
            let v = [x, -x.min(708.0), 0.5 * x];
            assert_eq!(
                kernel.lanes_in_range(v).map(f64::to_bits),
                kernel.lanes(v).map(f64::to_bits),
                "{x}"
            );
            x += 0.173;
        }
        for x in [-708.0, 709.0, 0.0, -0.0] {
            assert_eq!(kernel.lanes_in_range([x])[0].to_bits(), exp_fused(x).to_bits());
        }
    }

    fn exp_and_ln_match_the_library_to_two_ulp(exp: fn(f64) -> f64, ln: fn(f64) -> f64) {
        let ulps = |a: f64, b: f64| ((a - b) / b).abs() / f64::EPSILON;
        let mut x: f64 = -707.9;
        while x < 708.9 {
            assert!(ulps(exp(x), x.exp()) <= 2.0, "exp({x})");
            x += 0.0137;
        }
        for x in [0.0, -1e-300, 1e-18, -0.3465, 0.3466, -708.0 + 1e-9] {
            assert!(ulps(exp(x), x.exp()) <= 2.0, "exp({x})");
        }
        assert_eq!(exp(-800.0), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        for x in [709.5, 800.0, 1e5, f64::INFINITY] {
            assert_eq!(exp(x), f64::INFINITY, "exp({x})");
        }
        assert!(exp(f64::NAN).is_nan());
        let mut x: f64 = 1e-310;
        while x < 1e300 {
            let want = x.ln();
            if want == 0.0 {
                assert!(ln(x).abs() <= f64::EPSILON);
            } else {
                assert!(ulps(ln(x), want) <= 2.0, "ln({x})");
            }
            x *= 1.0173;
        }
        for x in [
            1.0,
            2.0,
            15.0,
            std::f64::consts::SQRT_2,
            1.0 + 1e-15,
            0.999_999_999,
        ] {
            assert!(
                (ln(x) - x.ln()).abs() <= 2.0 * f64::EPSILON * x.ln().abs().max(1e-300),
                "ln({x})"
            );
        }
        assert_eq!(ln(0.0), f64::NEG_INFINITY);
        assert_eq!(ln(f64::INFINITY), f64::INFINITY);
        assert!(ln(-1.0).is_nan() && ln(f64::NAN).is_nan());
    }

    #[test]
    fn log_sum_exp_does_not_overflow() {
        assert!((log_sum_exp(&[1000.0, 1000.0]) - (1000.0 + 2f64.ln())).abs() < 1e-12);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
        assert!((log_sum_exp(&[-1e6, 0.0]) - 0.0).abs() < 1e-12);
    }

    #[test]
    fn sampling_follows_the_probabilities() {
        let table = vec![[0.0; 5], [0.1, 0.0, 0.0, 0.0, 0.0], [0.3, 0.0, 0.0, 0.0, 0.0]];
        let z = [1.0, 1.0, 1.0, 1.0, 0.1];
        let mut lp = vec![0.0; 3];
        log_probs_into(&table, &z, 10.0, &mut lp);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 60_000;
        let mut counts = [0usize; 3];
        for _ in 0..n {
            counts[sample_action(&table, &z, 10.0, &mut rng)] += 1;
        }
        for (c, l) in counts.iter().zip(&lp) {
            let p = l.exp();
            let se = (p * (1.0 - p) / n as f64).sqrt();
            assert!(((*c as f64 / n as f64) - p).abs() < 5.0 * se, "{c} vs {p}");
        }
        assert_eq!(best_response(&FeatureTable::from_rows(&table), &z), 0);
    }

    #[test]
    fn expected_action_falls_back_to_the_uniform_mean_without_usable_logits() {
        let table = vec![[0.0; 5], [1.0, 0.0, 0.0, 0.0, 0.0]];
        let actions = [Control::new(0.0, -0.5), Control::new(0.1, 0.5)];
        for z in [[f64::NAN; 5], [f64::INFINITY, 0.0, 0.0, 0.0, 0.0]] {
            let e = expected_action(&FeatureTable::from_rows(&table), &actions, &z, 1.0);
            assert!(e.steer.is_finite() && e.accel.is_finite(), "{e:?}");
        }
        let nan = expected_action(&FeatureTable::from_rows(&table), &actions, &[f64::NAN; 5], 1.0);
        assert_eq!(nan, Control::new(0.05, 0.0));
    }

    #[test]
    fn policies_over_two_blocks_match_the_textbook_formulas() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for n in [1, 15, 16, 17, 40] {
            let rows: Vec<Features> = (0..n)
                .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.5)))
                .collect();
            let actions: Vec<Control> = (0..n)
                .map(|_| Control::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)))
                .collect();
            let z = [1.3, 0.7, 1.0, 1.0, 0.1];
            let table = FeatureTable::from_rows(&rows);
            let cost = |r: &Features| r.iter().zip(&z).map(|(f, w)| f * w).sum::<f64>();
            let w: Vec<f64> = rows.iter().map(|r| (-2.0 * cost(r)).exp()).collect();
            let total: f64 = w.iter().sum();
            let want_steer = w.iter().zip(&actions).map(|(w, a)| w * a.steer).sum::<f64>() / total;
            let want_accel = w.iter().zip(&actions).map(|(w, a)| w * a.accel).sum::<f64>() / total;
            let got = expected_action(&table, &actions, &z, 2.0);
            assert!(
                (got.steer - want_steer).abs() < 1e-12 && (got.accel - want_accel).abs() < 1e-12,
                "{n}"
            );
            let argmin = (0..n).fold(0, |b, i| if cost(&rows[i]) < cost(&rows[b]) { i } else { b });
            assert_eq!(best_response(&table, &z), argmin, "{n}");
        }
    }

    #[test]
    fn expected_action_is_the_probability_weighted_mean() {
        let table = vec![[0.0; 5], [1.0, 0.0, 0.0, 0.0, 0.0]];
        let actions = [Control::new(0.0, 0.0), Control::new(0.0, 1.0)];
        let z = [1.0, 0.0, 0.0, 0.0, 0.0];
        let e = expected_action(&FeatureTable::from_rows(&table), &actions, &z, 1.0);
        let p1 = (-1.0f64).exp() / (1.0 + (-1.0f64).exp());
        assert!((e.accel - p1).abs() < 1e-12);
    }
}
