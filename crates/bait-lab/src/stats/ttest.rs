//! Paired (dependent-samples) t-tests, singly and for all pairs of conditions with Bonferroni.
//!
//! Matches `scipy.stats.ttest_rel(x, y)` (two-sided): with `d = x − y`,
//! `t = mean(d) / (sd(d) / √n)` (`sd` with `n − 1`), `df = n − 1`. The pairwise version
//! matches `pingouin.pairwise_tests(..., padjust="bonf")`.

use super::common::{
    bonferroni, for_each_pair_defined, mean, paired_differences, rounding_noise, spread, t_two_sided,
};
use super::render::{fmt_df, fmt_p, text_table};
use super::{LongTable, StatsError};
use serde::Serialize;
use std::fmt;

/// Result of [`paired_t`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedT {
    /// Number of pairs.
    pub n: usize,
    /// Mean of the differences `x − y`.
    pub mean_diff: f64,
    /// t statistic (positive when `x` tends to exceed `y`).
    pub t: f64,
    /// Degrees of freedom, `n − 1`.
    pub df: f64,
    /// Two-sided p-value.
    pub p: f64,
}

/// One comparison of [`pairwise_paired_t`]: condition `a` minus condition `b`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairwiseT {
    /// First condition (earlier in table order).
    pub a: String,
    /// Second condition.
    pub b: String,
    /// Mean of `a − b` over subjects.
    pub mean_diff: f64,
    /// t statistic of `a − b`.
    pub t: f64,
    /// Degrees of freedom, `n − 1`.
    pub df: f64,
    /// Two-sided, unadjusted p-value.
    pub p: f64,
    /// Bonferroni-adjusted p-value, `min(1, p · number_of_pairs)`.
    pub p_bonferroni: f64,
}

/// Two-sided paired t-test of `x` against `y`.
///
/// # Errors
/// [`StatsError::LengthMismatch`], [`StatsError::NonFinite`], [`StatsError::TooFewSubjects`]
/// for fewer than 2 pairs, and [`StatsError::ZeroVariance`] when all differences are
/// exactly equal (t would be ±∞ or NaN; SciPy returns those, we refuse).
pub fn paired_t(x: &[f64], y: &[f64]) -> Result<PairedT, StatsError> {
    let d = paired_differences(x, y)?;
    let n = d.len();
    if n < 2 {
        return Err(StatsError::TooFewSubjects { needed: 2, found: n });
    }
    let m = mean(&d);
    let ss = d.iter().map(|v| (v - m).powi(2)).sum::<f64>();
    // Differences equal but for rounding are equal: rm_anova's tolerance on the same two
    // columns (2n cells; its SS_error is ss / 2), so that F = t² holds and the two tests call
    // the same data undefined.
    let grand = (x.iter().sum::<f64>() + y.iter().sum::<f64>()) / (2 * n) as f64;
    let scale = spread(x.iter().chain(y).copied(), grand);
    if ss / 2.0 <= rounding_noise(2 * n, scale) {
        return Err(StatsError::ZeroVariance {
            test: "paired t-test",
            reason: "all paired differences are equal (to rounding)",
        });
    }
    let var = ss / (n - 1) as f64;
    let t = m / (var / n as f64).sqrt();
    let df = (n - 1) as f64;
    Ok(PairedT {
        n,
        mean_diff: m,
        t,
        df,
        p: t_two_sided(t, df)?,
    })
}

/// Paired t-tests for every pair of conditions (`a` before `b` in table order), with
/// Bonferroni adjustment over the `k(k−1)/2` pairs.
///
/// # Errors
/// The [`LongTable::validate`] errors, [`StatsError::TooFewSubjects`] /
/// [`StatsError::TooFewConditions`] below 2, and [`StatsError::Pair`] wrapping the
/// [`paired_t`] error of the first degenerate pair.
pub fn pairwise_paired_t(table: &LongTable) -> Result<Vec<PairwiseT>, StatsError> {
    pairwise_paired_t_each(table)?.into_iter().collect()
}

/// [`pairwise_paired_t`] that goes on past a pair whose test is undefined for its data (all
/// differences equal, [`StatsError::is_undefined`]): that pair is returned as its error. The
/// Bonferroni family is still every pair, so the defined pairs' adjusted p-values are those
/// of [`pairwise_paired_t`] on the same table. Any other error (invalid input) fails the whole.
pub fn pairwise_paired_t_each(table: &LongTable) -> Result<Vec<Result<PairwiseT, StatsError>>, StatsError> {
    table.require(2, 2)?;
    let results = for_each_pair_defined(table, paired_t)?;
    let m = results.len();
    Ok(results
        .into_iter()
        .map(|(a, b, r)| {
            r.map(|r| PairwiseT {
                a,
                b,
                mean_diff: r.mean_diff,
                t: r.t,
                df: r.df,
                p: r.p,
                p_bonferroni: bonferroni(r.p, m),
            })
        })
        .collect())
}

/// Renders pairwise t-tests as a text table (one row per pair).
pub fn render_pairwise_t(results: &[PairwiseT]) -> String {
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                r.a.clone(),
                r.b.clone(),
                format!("{:.4}", r.mean_diff),
                format!("{:.4}", r.t),
                fmt_df(r.df),
                fmt_p(r.p),
                fmt_p(r.p_bonferroni),
            ]
        })
        .collect();
    format!(
        "Paired t-tests (two-sided, Bonferroni over {} pairs)\n{}",
        results.len(),
        text_table(&["a", "b", "mean(a-b)", "t", "df", "p", "p_bonf"], &rows, 2)
    )
}

impl fmt::Display for PairedT {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Paired t-test: t({}) = {:.4}, p = {}, mean difference = {:.4} (n = {})",
            fmt_df(self.df),
            self.t,
            fmt_p(self.p),
            self.mean_diff,
            self.n
        )
    }
}

impl fmt::Display for PairwiseT {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} vs {}: t({}) = {:.4}, p = {}, p_bonf = {}",
            self.a,
            self.b,
            fmt_df(self.df),
            self.t,
            fmt_p(self.p),
            fmt_p(self.p_bonferroni)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::test_util::table;

    #[test]
    fn hand_computed_example() {
        // d = (1, 2, 3): mean 2, sd 1, t = 2√3, df 2; P(|T₂| > t) = 1 − t/√(t² + 2)
        let r = paired_t(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
        let t = 2.0 * 3f64.sqrt();
        assert!((r.t - t).abs() < 1e-14);
        assert_eq!((r.df, r.n, r.mean_diff), (2.0, 3, 2.0));
        assert!((r.p - (1.0 - t / (t * t + 2.0).sqrt())).abs() < 1e-14);
        assert!(paired_t(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap().t < 0.0);
    }

    #[test]
    fn differences_equal_but_for_rounding_are_undefined_as_in_the_anova() {
        // d = 0.1 each, but for rounding: t was 1.2·10¹⁶ (p ≈ 10⁻⁴⁸) while rm_anova on the
        // same columns called them zero variance.
        let (x, y) = ([0.1, 0.2, 0.3, 0.7], [0.0, 0.1, 0.2, 0.6]);
        let e = paired_t(&x, &y).unwrap_err();
        assert!(matches!(e, StatsError::ZeroVariance { .. }), "{e:?}");
        let t = table(&[&[x[0], y[0]], &[x[1], y[1]], &[x[2], y[2]], &[x[3], y[3]]]);
        assert!(matches!(
            crate::stats::rm_anova(&t),
            Err(StatsError::ZeroVariance { .. })
        ));
        // A real spread, however small against the values, is a test.
        assert!(paired_t(&[0.1, 0.2, 0.3, 0.7], &[0.0, 0.1, 0.2, 0.6 + 1e-9]).is_ok());
    }

    #[test]
    fn degenerate_inputs() {
        let e = paired_t(&[1.0, 2.0], &[0.5, 1.5]).unwrap_err();
        assert!(matches!(e, StatsError::ZeroVariance { .. }));
        assert!(matches!(
            paired_t(&[1.0], &[0.0]),
            Err(StatsError::TooFewSubjects { .. })
        ));
        assert!(matches!(
            paired_t(&[1.0], &[0.0, 1.0]),
            Err(StatsError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn pairwise_order_and_bonferroni() {
        let t = table(&[
            &[1.0, 2.0, 4.0],
            &[2.0, 2.5, 7.0],
            &[3.0, 5.0, 6.0],
            &[1.5, 1.0, 5.0],
        ]);
        let r = pairwise_paired_t(&t).unwrap();
        let names: Vec<(&str, &str)> = r.iter().map(|p| (p.a.as_str(), p.b.as_str())).collect();
        assert_eq!(names, [("c0", "c1"), ("c0", "c2"), ("c1", "c2")]);
        for p in &r {
            assert_eq!(p.p_bonferroni, (3.0 * p.p).min(1.0));
        }
        let text = render_pairwise_t(&r);
        assert_eq!(text.lines().count(), 5, "{text}");
        assert!(r[0].to_string().starts_with("c0 vs c1: t(3) = "));
    }

    #[test]
    fn pairwise_names_the_degenerate_pair() {
        let t = table(&[&[1.0, 2.0, 4.0], &[2.0, 3.0, 7.0], &[3.0, 4.0, 6.0]]);
        let e = pairwise_paired_t(&t).unwrap_err();
        assert!(
            matches!(&e, StatsError::Pair { a, b, .. } if a == "c0" && b == "c1"),
            "{e}"
        );
    }
}
