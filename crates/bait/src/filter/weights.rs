//! Weight arithmetic of the filter, in one place: robust log-sum-exp, log-weight
//! normalisation, softmax, linear renormalisation, the effective sample size and the
//! Gaussian log-density of the geometric channel.
//!
//! Conventions used throughout the filter:
//! - a NaN log-weight is read as −∞ (no support), never propagated;
//! - a slice whose entries are all −∞ (or empty) is *degenerate*: the helpers report it
//!   (a −∞ normaliser, `None` or `false`) and leave the decision — re-initialisation from
//!   the prior — to the caller;
//! - linear weights handed out by the filter are finite, non-negative and sum to one.
//!
//! Sums over particles run in [`LANES`] fixed partial sums (element k goes to partial sum
//! k mod [`LANES`], the partial sums are added in order at the end), so that they vectorise
//! while giving the same bits for every SIMD width; maxima are exact in any order. The
//! softmax exponentiates once per particle with the branch-free [`exp_fused`]; the filter
//! calls it under `pulp` dispatch (without FMA, `mul_add` is the library's software `fma`).

use crate::human::policy::exp_fused;

/// Partial sums of [`lane_sum`] and [`ess`].
pub const LANES: usize = 8;

/// Folds `xs` into [`LANES`] accumulators, element k into accumulator k mod [`LANES`] in
/// order: the skeleton of [`lane_sum`], [`ess`] and the softmax's maximum, which vectorises
/// and gives the same bits for any SIMD width.
#[inline(always)]
fn lane_fold<A: Copy>(xs: &[f64], init: A, f: impl Fn(A, f64) -> A) -> [A; LANES] {
    let mut acc = [init; LANES];
    let mut chunks = xs.chunks_exact(LANES);
    for c in &mut chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            *a = f(*a, x);
        }
    }
    for (a, &x) in acc.iter_mut().zip(chunks.remainder()) {
        *a = f(*a, x);
    }
    acc
}

/// Σ xs in [`LANES`] partial sums (element k into partial sum k mod [`LANES`]), added in
/// order at the end: the same bits for any SIMD width.
#[inline(always)]
pub fn lane_sum(xs: &[f64]) -> f64 {
    lane_fold(xs, 0.0, |a, x| a + x).iter().sum()
}

/// max over `xs` with NaN read as −∞ (exact in any order); −∞ for an empty slice.
#[inline(always)]
fn sane_max(xs: &[f64]) -> f64 {
    let larger = |m: f64, x: f64| if x > m { x } else { m };
    lane_fold(xs, f64::NEG_INFINITY, larger)
        .iter()
        .fold(f64::NEG_INFINITY, |m, &x| larger(m, x))
}

/// A log-weight read robustly: NaN becomes −∞.
#[inline]
fn sane(x: f64) -> f64 {
    if x.is_nan() {
        f64::NEG_INFINITY
    } else {
        x
    }
}

/// log Σ exp(x_i), stable for any input: NaN entries count as −∞; −∞ for an empty or all
/// −∞ slice; +∞ if any entry is +∞.
#[inline]
pub fn log_sum_exp(xs: &[f64]) -> f64 {
    let m = xs.iter().map(|&x| sane(x)).fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    let s: f64 = xs.iter().map(|&x| (sane(x) - m).exp()).sum();
    m + s.ln()
}

/// Normalises log-weights in place so that Σ exp(log_w) = 1 and returns the log normaliser
/// log Σ exp(log_w) of the input.
///
/// Robust to any input: NaN entries are treated as −∞; if some entries are +∞ they share
/// the mass equally (each becomes −ln k, the rest −∞) and +∞ is returned; if every entry is
/// −∞ (or the slice is empty) the slice is left all −∞ and −∞ is returned — the caller must
/// treat the layer as degenerate.
pub fn normalise_log_weights(log_w: &mut [f64]) -> f64 {
    for x in log_w.iter_mut() {
        *x = sane(*x);
    }
    let n_pos_inf = log_w.iter().filter(|&&x| x == f64::INFINITY).count();
    if n_pos_inf > 0 {
        let share = -(n_pos_inf as f64).ln();
        for x in log_w.iter_mut() {
            *x = if *x == f64::INFINITY {
                share
            } else {
                f64::NEG_INFINITY
            };
        }
        return f64::INFINITY;
    }
    let lse = log_sum_exp(log_w);
    if lse == f64::NEG_INFINITY {
        return lse;
    }
    for x in log_w.iter_mut() {
        *x -= lse;
    }
    lse
}

/// Softmax of `logits` into `out` (same length) via log-sum-exp, returning the log
/// normaliser, or `None` (and `out` untouched) when every logit is −∞ / NaN.
/// A +∞ logit takes its share of the whole mass (see [`normalise_log_weights`]).
///
/// With m the largest logit, e_j = exp(l_j − m) ([`exp_fused`], once per logit), S = Σ_j e_j
/// ([`lane_sum`]): out_j = e_j · (1/S) and log normaliser m + ln S.
#[inline(always)]
pub fn softmax_into(logits: &[f64], out: &mut [f64]) -> Option<f64> {
    debug_assert_eq!(logits.len(), out.len());
    let m = sane_max(logits);
    if m == f64::NEG_INFINITY {
        return None;
    }
    if m == f64::INFINITY {
        let n_pos_inf = logits.iter().filter(|&&x| x == f64::INFINITY).count();
        let share = 1.0 / n_pos_inf as f64;
        for (o, &x) in out.iter_mut().zip(logits) {
            *o = if x == f64::INFINITY { share } else { 0.0 };
        }
        return Some(f64::INFINITY);
    }
    for (o, &x) in out.iter_mut().zip(logits) {
        // NaN stays NaN through exp_fused and is then read as no mass.
        let e = exp_fused(x - m);
        *o = if e.is_nan() { 0.0 } else { e };
    }
    // S ≥ 1: the largest logit contributes exp(0) = 1.
    let s = lane_sum(out);
    let inv = 1.0 / s;
    for o in out.iter_mut() {
        *o *= inv;
    }
    Some(m + s.ln())
}

/// Linear weights from normalised log-weights: `w[i] = exp(log_w[i])`, then renormalised
/// against rounding. Returns `false` (and sets `w` uniform) if the input is degenerate.
pub fn weights_from_log(log_w: &[f64], w: &mut [f64]) -> bool {
    debug_assert_eq!(log_w.len(), w.len());
    for (o, &x) in w.iter_mut().zip(log_w) {
        *o = sane(x).exp();
    }
    if normalise(w) {
        true
    } else {
        fill_uniform(w);
        false
    }
}

/// Renormalises linear weights in place so that they sum to one ([`lane_sum`]). Negative or
/// NaN entries count as zero. Returns `false` (weights untouched apart from that clean-up)
/// when the sum is not a positive finite number.
#[inline(always)]
pub fn normalise(w: &mut [f64]) -> bool {
    for x in w.iter_mut() {
        // Written so that NaN (every comparison false) also becomes 0.
        *x = if *x >= 0.0 { *x } else { 0.0 };
    }
    let total = lane_sum(w);
    if !(total.is_finite() && total > 0.0) {
        return false;
    }
    // One division: the weights are scaled by 1/total (within an ulp of w / total). A total
    // below 1/f64::MAX would make the reciprocal overflow; divide then.
    if total >= 1.0 / f64::MAX {
        let inv = 1.0 / total;
        for x in w.iter_mut() {
            *x *= inv;
        }
    } else {
        for x in w.iter_mut() {
            *x /= total;
        }
    }
    true
}

/// Sets every weight to 1/N.
#[inline]
pub fn fill_uniform(w: &mut [f64]) {
    let u = 1.0 / w.len().max(1) as f64;
    w.fill(u);
}

/// Effective sample size (Σ w)² / Σ w² (= 1 / Σ w² for normalised weights), in [1, N] for
/// any non-degenerate weights; 0 when the weights are all zero or not finite. Both sums run in
/// [`LANES`] partial sums like [`lane_sum`].
#[inline(always)]
pub fn ess(w: &[f64]) -> f64 {
    let acc = lane_fold(w, (0.0, 0.0), |(s, s2), x| (s + x, s2 + x * x));
    let s: f64 = acc.iter().map(|a| a.0).sum();
    let s2: f64 = acc.iter().map(|a| a.1).sum();
    if s2 > 0.0 && s.is_finite() && s2.is_finite() {
        s * s / s2
    } else {
        0.0
    }
}

/// Whether `w` is a probability vector: finite, non-negative entries summing to 1 ± `tol`.
pub fn is_normalised(w: &[f64], tol: f64) -> bool {
    w.iter().all(|x| x.is_finite() && *x >= 0.0) && (w.iter().sum::<f64>() - 1.0).abs() <= tol
}

/// log N(x; mean, σ²) = −(x − mean)²/(2σ²) − ln(σ·√(2π)); never NaN: −∞ when the density
/// underflows (e.g. σ² underflows to 0 away from the mean) or an argument is NaN.
#[inline]
pub fn log_normal_pdf(x: f64, mean: f64, sigma: f64) -> f64 {
    let d = x - mean;
    // At the mean the quadratic term is exactly 0, even if σ² underflows (0/0 otherwise).
    let quad = if d == 0.0 {
        0.0
    } else {
        0.5 * (d * d) / (sigma * sigma)
    };
    let v = -quad - (sigma * (2.0 * std::f64::consts::PI).sqrt()).ln();
    if v.is_nan() {
        f64::NEG_INFINITY
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn log_sum_exp_is_stable_and_ignores_nan() {
        assert!((log_sum_exp(&[1000.0, 1000.0]) - (1000.0 + 2f64.ln())).abs() < 1e-12);
        assert!((log_sum_exp(&[-1000.0, -1000.0]) - (-1000.0 + 2f64.ln())).abs() < 1e-12);
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY, f64::NAN]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[0.0, f64::NAN]), 0.0);
        assert_eq!(log_sum_exp(&[0.0, f64::INFINITY]), f64::INFINITY);
    }

    #[test]
    fn normalise_log_weights_handles_infinities() {
        let mut w = [f64::NEG_INFINITY, f64::NAN, f64::NEG_INFINITY];
        assert_eq!(normalise_log_weights(&mut w), f64::NEG_INFINITY);
        assert!(w.iter().all(|&x| x == f64::NEG_INFINITY));

        let mut w = [f64::INFINITY, 3.0, f64::INFINITY, f64::NAN];
        assert_eq!(normalise_log_weights(&mut w), f64::INFINITY);
        let lin: Vec<f64> = w.iter().map(|x| x.exp()).collect();
        assert_eq!(lin, vec![0.5, 0.0, 0.5, 0.0]);

        let mut w = [1e300, -1e300, 1e300];
        let lse = normalise_log_weights(&mut w);
        assert!((lse - (1e300 + 2f64.ln())).abs() <= 1e285);
        let mut lin = [0.0; 3];
        assert!(weights_from_log(&w, &mut lin));
        assert!(is_normalised(&lin, 1e-12));
    }

    #[test]
    fn softmax_degenerate_and_infinite() {
        let mut out = [7.0; 2];
        assert_eq!(softmax_into(&[f64::NEG_INFINITY, f64::NAN], &mut out), None);
        assert_eq!(out, [7.0; 2]);
        assert_eq!(softmax_into(&[f64::INFINITY, 0.0], &mut out), Some(f64::INFINITY));
        assert_eq!(out, [1.0, 0.0]);
    }

    /// Softmax, inertia mix, renormalisation and ESS of one ensemble, as the filter's z layer
    /// runs them, under the instruction set it is dispatched with.
    struct ZLayerOps<'a> {
        logits: &'a [f64],
        prior: &'a [f64],
    }

    impl pulp::WithSimd for ZLayerOps<'_> {
        type Output = Vec<u64>;

        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> Vec<u64> {
            let mut soft = vec![0.0; self.logits.len()];
            let lse = softmax_into(self.logits, &mut soft).unwrap();
            let mut w: Vec<f64> = self
                .prior
                .iter()
                .zip(&soft)
                .map(|(p, s)| 0.2 * p + 0.8 * s)
                .collect();
            assert!(normalise(&mut w));
            let mut bits: Vec<u64> = w.iter().chain(&soft).map(|x| x.to_bits()).collect();
            bits.extend([lse.to_bits(), ess(&w).to_bits(), lane_sum(self.logits).to_bits()]);
            bits
        }
    }

    #[test]
    fn every_instruction_set_gives_the_same_weight_bits() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for n in [1, 7, 8, 9, 50, 203] {
            let logits: Vec<f64> = (0..n).map(|_| rng.random_range(-60.0..5.0)).collect();
            let prior: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
            let ops = || ZLayerOps {
                logits: &logits,
                prior: &prior,
            };
            let scalar = pulp::Arch::Scalar.dispatch(ops());
            assert_eq!(pulp::Arch::new().dispatch(ops()), scalar, "n = {n}");
            #[cfg(target_arch = "x86_64")]
            if let Some(v3) = pulp::x86::V3::try_new() {
                assert_eq!(pulp::Arch::V3(v3).dispatch(ops()), scalar, "n = {n}");
            }
        }
    }

    #[test]
    fn ess_bounds() {
        assert_eq!(ess(&[0.25; 4]), 4.0);
        assert_eq!(ess(&[1.0, 0.0, 0.0]), 1.0);
        assert_eq!(ess(&[0.0, 0.0]), 0.0);
        assert_eq!(ess(&[f64::NAN, 1.0]), 0.0);
    }

    #[test]
    fn log_normal_pdf_never_nan() {
        assert!((log_normal_pdf(0.0, 0.0, 1.0) + 0.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
        assert_eq!(log_normal_pdf(0.5, 0.4, 0.0), f64::NEG_INFINITY);
        assert_eq!(log_normal_pdf(f64::NAN, 0.4, 0.1), f64::NEG_INFINITY);
        // σ² underflows to 0: away from the mean the density vanishes; at the mean it is the
        // finite peak 1/(σ√(2π)), not 0/0.
        assert_eq!(log_normal_pdf(0.5, 0.4, 1e-300), f64::NEG_INFINITY);
        let peak = log_normal_pdf(0.4, 0.4, 1e-300);
        assert!(peak.is_finite() && peak > 600.0, "{peak}");
    }

    proptest! {
        #[test]
        fn normalised_log_weights_exponentiate_to_one(
            xs in prop::collection::vec(
                prop_oneof![
                    -1e300f64..1e300,
                    -50.0f64..50.0,
                    Just(f64::NEG_INFINITY),
                    Just(f64::NAN),
                    Just(f64::INFINITY)
                ],
                1..30,
            )
        ) {
            let mut lw = xs.clone();
            let lse = normalise_log_weights(&mut lw);
            prop_assert!(!lse.is_nan());
            let mut w = vec![0.0; lw.len()];
            let ok = weights_from_log(&lw, &mut w);
            prop_assert!(is_normalised(&w, 1e-9));
            prop_assert_eq!(ok, lse != f64::NEG_INFINITY);
            prop_assert!(lw.iter().all(|x| !x.is_nan()));
        }
    }
}
