//! Wilcoxon signed-rank test (paired, two-sided), singly and for all pairs of conditions.
//!
//! Matches `scipy.stats.wilcoxon(x, y)` with its defaults as of SciPy 1.15–1.17
//! (`zero_method="wilcox"`, `correction=False`, `method="auto"`):
//!
//! * differences `d = x − y`; zero differences are dropped, the remaining `|d|` get average
//!   ranks (ties by exact equality); `W⁺`/`W⁻` are the rank sums of positive/negative `d`;
//!   the reported statistic is `min(W⁺, W⁻)`;
//! * the p-value method depends on `n` = the number of pairs **including** zero differences:
//!   - `n > 50` → [`WilcoxonMethod::Normal`];
//!   - `n ≤ 50`, no ties and no zeros → [`WilcoxonMethod::Exact`] (the exact null
//!     distribution of `W⁺`);
//!   - `n ≤ 13` with ties or zeros → [`WilcoxonMethod::Permutation`]: SciPy's exhaustive
//!     sign-flip permutation test, i.e. the exact null distribution of `W⁺` given the tied
//!     ranks (computed here by enumeration over rank sums, not by resampling);
//!   - otherwise (ties or zeros, `14 ≤ n ≤ 50`) → [`WilcoxonMethod::Normal`];
//! * exact/permutation p: `min(1, 2·min(P(W⁺ ≤ w), P(W⁺ ≥ w)))`;
//! * normal p: `z = (W⁺ − m(m+1)/4) / σ`, `σ² = (m(m+1)(2m+1) − Σ(t³ − t)/2) / 24` over the
//!   `m` non-zero differences, `p = 2·P(Z > |z|)`, without continuity correction.
//!
//! Older SciPy (< 1.15) used the exact distribution only for `n ≤ 25` and ignored ties in
//! that choice; pingouin's `pairwise_tests(parametric=False)` passes `correction=True`.

use super::common::{average_ranks, bonferroni, for_each_pair_defined, normal_two_sided, paired_differences};
use super::render::{fmt_p, text_table};
use super::{LongTable, StatsError};
use serde::Serialize;
use std::fmt;

/// Largest number of pairs (zeros included) for which SciPy's `auto` uses an exact method.
pub const EXACT_MAX_N: usize = 50;
/// Largest number of pairs for which tied or zero differences still get an exact
/// (permutation) p-value rather than the normal approximation.
pub const PERMUTATION_MAX_N: usize = 13;

/// How the p-value of a [`Wilcoxon`] test was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WilcoxonMethod {
    /// Exact null distribution of `W⁺` (no ties, no zero differences, `n ≤ 50`).
    Exact,
    /// Exact sign-flip permutation distribution given the tied ranks (`n ≤ 13`).
    Permutation,
    /// Normal approximation with tie correction, no continuity correction.
    Normal,
}

impl fmt::Display for WilcoxonMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            WilcoxonMethod::Exact => "exact",
            WilcoxonMethod::Permutation => "permutation",
            WilcoxonMethod::Normal => "normal",
        })
    }
}

/// Result of [`wilcoxon`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Wilcoxon {
    /// Number of pairs, zero differences included.
    pub n: usize,
    /// Number of non-zero differences (the ranked ones).
    pub n_nonzero: usize,
    /// SciPy's two-sided statistic, `min(W⁺, W⁻)`.
    pub statistic: f64,
    /// Rank sum of the positive differences `x − y`.
    pub w_plus: f64,
    /// Rank sum of the negative differences.
    pub w_minus: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// How `p` was computed.
    pub method: WilcoxonMethod,
    /// Signed normal score `(W⁺ − mean)/σ` for [`WilcoxonMethod::Normal`], else `None`
    /// (SciPy reports `−|z|`).
    pub z: Option<f64>,
}

/// One comparison of [`pairwise_wilcoxon`]: condition `a` against condition `b`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairwiseWilcoxon {
    /// First condition (earlier in table order).
    pub a: String,
    /// Second condition.
    pub b: String,
    /// Number of non-zero differences `a − b`.
    pub n_nonzero: usize,
    /// `min(W⁺, W⁻)`.
    pub statistic: f64,
    /// Rank sum of the subjects with `a > b`.
    pub w_plus: f64,
    /// Two-sided, unadjusted p-value.
    pub p: f64,
    /// Bonferroni-adjusted p-value, `min(1, p · number_of_pairs)`.
    pub p_bonferroni: f64,
    /// How `p` was computed.
    pub method: WilcoxonMethod,
}

/// Two-sided Wilcoxon signed-rank test of `x` against `y` (see the module docs for the rule
/// choosing the method).
///
/// # Errors
/// [`StatsError::LengthMismatch`], [`StatsError::NonFinite`], [`StatsError::TooFewSubjects`]
/// for empty input, and [`StatsError::ZeroVariance`] when every difference is zero (SciPy
/// returns NaN or, for `n ≤ 13`, p = 1).
pub fn wilcoxon(x: &[f64], y: &[f64]) -> Result<Wilcoxon, StatsError> {
    let d = paired_differences(x, y)?;
    let n = d.len();
    if n == 0 {
        return Err(StatsError::TooFewSubjects { needed: 1, found: 0 });
    }
    let nonzero: Vec<f64> = d.into_iter().filter(|&v| v != 0.0).collect();
    let m = nonzero.len();
    if m == 0 {
        return Err(StatsError::ZeroVariance {
            test: "wilcoxon",
            reason: "all paired differences are zero",
        });
    }
    let ranked = average_ranks(&nonzero.iter().map(|v| v.abs()).collect::<Vec<_>>());
    // fold from +0.0: `Sum` of an empty f64 iterator is −0.0, which would print as "-0"
    let sum_where = |positive: bool| -> f64 {
        nonzero
            .iter()
            .zip(&ranked.ranks)
            .filter(|(v, _)| (**v > 0.0) == positive)
            .fold(0.0, |acc, (_, r)| acc + r)
    };
    let (w_plus, w_minus) = (sum_where(true), sum_where(false));

    let exact_ok = ranked.ties.is_empty() && m == n;
    let method = if n > EXACT_MAX_N {
        WilcoxonMethod::Normal
    } else if exact_ok {
        WilcoxonMethod::Exact
    } else if n <= PERMUTATION_MAX_N {
        WilcoxonMethod::Permutation
    } else {
        WilcoxonMethod::Normal
    };

    let (p, z) = match method {
        WilcoxonMethod::Exact | WilcoxonMethod::Permutation => (sign_flip_p(&ranked.ranks, w_plus), None),
        WilcoxonMethod::Normal => {
            let mf = m as f64;
            let mean = mf * (mf + 1.0) / 4.0;
            let var = (mf * (mf + 1.0) * (2.0 * mf + 1.0) - ranked.tie_term() as f64 / 2.0) / 24.0;
            let z = (w_plus - mean) / var.sqrt();
            (normal_two_sided(z)?, Some(z))
        }
    };
    Ok(Wilcoxon {
        n,
        n_nonzero: m,
        statistic: w_plus.min(w_minus),
        w_plus,
        w_minus,
        p,
        method,
        z,
    })
}

/// Two-sided p-value of `W⁺ = w_plus` under the sign-flip null: each rank is positive or
/// negative with probability ½, independently.
///
/// Ranks are multiples of ½, so the distribution is enumerated exactly over integer
/// half-rank sums; counts fit a `u64` for up to 63 ranks (callers pass at most
/// [`EXACT_MAX_N`]), and `count / 2^m` is exact in `f64`.
fn sign_flip_p(ranks: &[f64], w_plus: f64) -> f64 {
    let weights: Vec<usize> = ranks.iter().map(|r| (2.0 * r).round() as usize).collect();
    let total: usize = weights.iter().sum();
    let mut counts = vec![0u64; total + 1];
    counts[0] = 1;
    let mut reach = 0;
    for &w in &weights {
        for s in (0..=reach).rev() {
            counts[s + w] += counts[s];
        }
        reach += w;
    }
    let obs = ((2.0 * w_plus).round() as usize).min(total);
    let below: u64 = counts[..=obs].iter().sum();
    let above: u64 = counts[obs..].iter().sum();
    let patterns = (ranks.len() as f64).exp2();
    (2.0 * below.min(above) as f64 / patterns).min(1.0)
}

/// Wilcoxon signed-rank tests for every pair of conditions (`a` before `b` in table order),
/// with Bonferroni adjustment over the `k(k−1)/2` pairs.
///
/// # Errors
/// The [`LongTable::validate`] errors, [`StatsError::TooFewConditions`] below 2, and
/// [`StatsError::Pair`] wrapping the [`wilcoxon`] error of the first pair whose
/// differences are all zero.
pub fn pairwise_wilcoxon(table: &LongTable) -> Result<Vec<PairwiseWilcoxon>, StatsError> {
    pairwise_wilcoxon_each(table)?.into_iter().collect()
}

/// [`pairwise_wilcoxon`] that goes on past a pair whose test is undefined for its data (all
/// differences zero, [`StatsError::is_undefined`]): that pair is returned as its error
/// ([`StatsError::Pair`]). The Bonferroni family is still every pair, so the defined pairs'
/// adjusted p-values are those of [`pairwise_wilcoxon`] on a table where every pair is
/// defined. Any other error (invalid input) fails the whole.
pub fn pairwise_wilcoxon_each(
    table: &LongTable,
) -> Result<Vec<Result<PairwiseWilcoxon, StatsError>>, StatsError> {
    table.require(1, 2)?;
    let results = for_each_pair_defined(table, wilcoxon)?;
    let m = results.len();
    Ok(results
        .into_iter()
        .map(|(a, b, r)| {
            r.map(|r| PairwiseWilcoxon {
                a,
                b,
                n_nonzero: r.n_nonzero,
                statistic: r.statistic,
                w_plus: r.w_plus,
                p: r.p,
                p_bonferroni: bonferroni(r.p, m),
                method: r.method,
            })
        })
        .collect())
}

/// Renders pairwise Wilcoxon tests as a text table (one row per pair).
pub fn render_pairwise_wilcoxon(results: &[PairwiseWilcoxon]) -> String {
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                r.a.clone(),
                r.b.clone(),
                r.n_nonzero.to_string(),
                format!("{}", r.statistic),
                format!("{}", r.w_plus),
                fmt_p(r.p),
                fmt_p(r.p_bonferroni),
                r.method.to_string(),
            ]
        })
        .collect();
    format!(
        "Wilcoxon signed-rank tests (two-sided, Bonferroni over {} pairs)\n{}",
        results.len(),
        text_table(&["a", "b", "n", "W", "W+", "p", "p_bonf", "method"], &rows, 2)
    )
}

impl fmt::Display for Wilcoxon {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Wilcoxon signed-rank: W = {}, p = {} ({}, {} non-zero of {} pairs)",
            self.statistic,
            fmt_p(self.p),
            self.method,
            self.n_nonzero,
            self.n
        )?;
        if let Some(z) = self.z {
            write!(f, ", z = {z:.4}")?;
        }
        Ok(())
    }
}

impl fmt::Display for PairwiseWilcoxon {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} vs {}: W = {}, p = {}, p_bonf = {} ({}, n = {})",
            self.a,
            self.b,
            self.statistic,
            fmt_p(self.p),
            fmt_p(self.p_bonferroni),
            self.method,
            self.n_nonzero
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::test_util::table;

    #[test]
    fn exact_hand_computed() {
        // three positive differences: W⁺ = 6 is the single most extreme of 2³ patterns
        let r = wilcoxon(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0]).unwrap();
        assert_eq!((r.w_plus, r.w_minus, r.statistic), (6.0, 0.0, 0.0));
        assert!(r.statistic.is_sign_positive(), "no negative zero");
        assert_eq!((r.p, r.method, r.z), (0.25, WilcoxonMethod::Exact, None));
        // d = (1, −2, 3, 4): W⁻ = 2; W⁺ ≥ 8 for the subsets {1,3,4}, {2,3,4}, {1,2,3,4}
        let r = wilcoxon(&[1.0, -2.0, 3.0, 4.0], &[0.0; 4]).unwrap();
        assert_eq!((r.w_plus, r.statistic), (8.0, 2.0));
        assert_eq!(r.p, 2.0 * 3.0 / 16.0);
        assert_eq!(
            r.to_string(),
            "Wilcoxon signed-rank: W = 2, p = 0.3750 (exact, 4 non-zero of 4 pairs)"
        );
    }

    #[test]
    fn zeros_and_ties_switch_to_permutation() {
        // d = (0, 1, 1, 2): zero dropped, ranks (1.5, 1.5, 3), all positive: 1 of 8 patterns
        let r = wilcoxon(&[0.0, 1.0, 1.0, 2.0], &[0.0; 4]).unwrap();
        assert_eq!((r.n, r.n_nonzero, r.w_plus), (4, 3, 6.0));
        assert_eq!((r.method, r.p), (WilcoxonMethod::Permutation, 0.25));
    }

    #[test]
    fn method_thresholds() {
        let distinct = |n: usize| {
            (1..=n)
                .map(|i| i as f64 * if i % 3 == 0 { -1.0 } else { 1.0 })
                .collect::<Vec<_>>()
        };
        let zeros = |n: usize| vec![0.0; n];
        assert_eq!(
            wilcoxon(&distinct(50), &zeros(50)).unwrap().method,
            WilcoxonMethod::Exact
        );
        assert_eq!(
            wilcoxon(&distinct(51), &zeros(51)).unwrap().method,
            WilcoxonMethod::Normal
        );
        let mut tied = distinct(13);
        tied[0] = tied[1];
        assert_eq!(
            wilcoxon(&tied, &zeros(13)).unwrap().method,
            WilcoxonMethod::Permutation
        );
        let mut tied = distinct(14);
        tied[0] = 0.0;
        assert_eq!(
            wilcoxon(&tied, &zeros(14)).unwrap().method,
            WilcoxonMethod::Normal
        );
    }

    #[test]
    fn normal_approximation_by_hand() {
        // 60 differences ±(1..=60) with the first 20 negative: no ties, m = 60
        let d: Vec<f64> = (1..=60)
            .map(|i| if i <= 20 { -(i as f64) } else { i as f64 })
            .collect();
        let r = wilcoxon(&d, &[0.0; 60]).unwrap();
        let w_minus = (1..=20).sum::<usize>() as f64;
        assert_eq!(r.statistic, w_minus);
        let sigma = (60.0 * 61.0 * 121.0 / 24.0f64).sqrt();
        let z = (r.w_plus - 60.0 * 61.0 / 4.0) / sigma;
        assert!((r.z.unwrap() - z).abs() < 1e-14);
        assert!((r.p - normal_two_sided(z).unwrap()).abs() < 1e-16);
    }

    #[test]
    fn degenerate_inputs() {
        assert!(matches!(
            wilcoxon(&[1.0, 2.0], &[1.0, 2.0]),
            Err(StatsError::ZeroVariance { .. })
        ));
        assert!(matches!(
            wilcoxon(&[], &[]),
            Err(StatsError::TooFewSubjects { .. })
        ));
        assert!(matches!(
            wilcoxon(&[1.0], &[]),
            Err(StatsError::LengthMismatch { .. })
        ));
        assert!(matches!(
            wilcoxon(&[f64::NAN], &[1.0]),
            Err(StatsError::NonFinite { .. })
        ));
    }

    #[test]
    fn pairwise_and_rendering() {
        let t = table(&[
            &[1.0, 2.0, 4.0],
            &[2.0, 2.5, 7.0],
            &[3.0, 5.0, 6.0],
            &[1.5, 1.0, 5.0],
        ]);
        let r = pairwise_wilcoxon(&t).unwrap();
        assert_eq!(r.len(), 3);
        for p in &r {
            assert_eq!(p.p_bonferroni, (3.0 * p.p).min(1.0));
        }
        assert_eq!((r[1].a.as_str(), r[1].b.as_str(), r[1].w_plus), ("c0", "c2", 0.0));
        assert_eq!(render_pairwise_wilcoxon(&r).lines().count(), 5);
        let same = table(&[&[1.0, 1.0], &[2.0, 2.0]]);
        assert!(matches!(pairwise_wilcoxon(&same), Err(StatsError::Pair { .. })));
    }

    #[test]
    fn an_all_tied_pair_leaves_the_other_pairs_computed_bonferroni_over_three() {
        // c1 and c2 equal for every subject: that pair is undefined, the other two are not
        // (scipy.stats.wilcoxon(c0, c1) = W 0, p 0.0625 exact; (c0, c2) the same).
        let t = table(&[
            &[1.0, 2.0, 2.0],
            &[2.0, 4.0, 4.0],
            &[3.0, 6.0, 6.0],
            &[4.0, 8.0, 8.0],
            &[5.0, 10.0, 10.0],
        ]);
        let r = pairwise_wilcoxon_each(&t).unwrap();
        assert_eq!(r.len(), 3);
        for p in &r[..2] {
            let p = p.as_ref().unwrap();
            assert_eq!(p.statistic, 0.0);
            assert!((p.p - 0.0625).abs() < 1e-15, "{p:?}");
            assert!((p.p_bonferroni - 3.0 * 0.0625).abs() < 1e-15, "{p:?}");
        }
        let e = r[2].as_ref().unwrap_err();
        assert!(
            matches!(e, StatsError::Pair { a, b, .. } if a == "c1" && b == "c2") && e.is_undefined(),
            "{e}"
        );
        // the whole-family version still fails on it
        assert!(pairwise_wilcoxon(&t).is_err());
    }
}
