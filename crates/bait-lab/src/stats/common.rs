//! Helpers shared by the tests: ranking with ties, Bonferroni adjustment, pairwise
//! iteration over conditions, paired differences and the `statrs` tail probabilities.

use super::{LongTable, StatsError};
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

/// Average ranks (1-based, ties share the mean of their positions) and tie-group sizes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Ranks {
    /// Rank of each input value, in input order; always a multiple of ½.
    pub ranks: Vec<f64>,
    /// Sizes of the groups of tied values that have more than one member.
    pub ties: Vec<usize>,
}

impl Ranks {
    /// Σ (t³ − t) over tie groups: the tie term of the Friedman and Wilcoxon corrections.
    /// Exact in `u128`: t³ of a group of a few million tied values (a large Wilcoxon sample)
    /// is beyond `u64`.
    pub fn tie_term(&self) -> u128 {
        self.ties.iter().map(|&t| (t as u128).pow(3) - t as u128).sum()
    }
}

/// Ranks `values` like `scipy.stats.rankdata(method="average")`, with exact-equality ties.
/// `values` must be finite.
pub(crate) fn average_ranks(values: &[f64]) -> Ranks {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut ranks = vec![0.0; values.len()];
    let mut ties = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        // positions start+1 ..= end (1-based) share their mean
        let rank = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = rank;
        }
        if end - start > 1 {
            ties.push(end - start);
        }
        start = end;
    }
    Ranks { ranks, ties }
}

/// Bonferroni-adjusted p-value for a family of `m` tests: `min(1, p·m)`.
pub fn bonferroni(p: f64, m: usize) -> f64 {
    (p * m as f64).min(1.0)
}

/// Runs `test` on every pair of conditions `(a, b)`, `a` before `b` in table order, and
/// returns `(a, b, result)` per pair. A failing pair is reported as [`StatsError::Pair`].
pub(crate) fn for_each_pair<T>(
    table: &LongTable,
    test: impl Fn(&[f64], &[f64]) -> Result<T, StatsError>,
) -> Result<Vec<(String, String, T)>, StatsError> {
    let k = table.n_conditions();
    let columns: Vec<Vec<f64>> = (0..k).map(|c| table.column(c)).collect();
    let mut out = Vec::new();
    for i in 0..k {
        for j in i + 1..k {
            let (a, b) = (&table.conditions[i], &table.conditions[j]);
            let result = test(&columns[i], &columns[j]).map_err(|e| StatsError::Pair {
                a: a.clone(),
                b: b.clone(),
                source: Box::new(e),
            })?;
            out.push((a.clone(), b.clone(), result));
        }
    }
    Ok(out)
}

/// Per pair of conditions `(a, b)`: the test's result, or its error ([`for_each_pair_defined`]).
pub(crate) type PairResults<T> = Vec<(String, String, Result<T, StatsError>)>;

/// [`for_each_pair`] that goes on past a pair whose test is undefined for its data
/// ([`StatsError::is_undefined`]): that pair's result is its error, as [`StatsError::Pair`].
/// Any other error (invalid input) fails the whole.
pub(crate) fn for_each_pair_defined<T>(
    table: &LongTable,
    test: impl Fn(&[f64], &[f64]) -> Result<T, StatsError>,
) -> Result<PairResults<T>, StatsError> {
    let results = for_each_pair(table, |x, y| match test(x, y) {
        Err(e) if e.is_undefined() => Ok(Err(e)),
        other => other.map(Ok),
    })?;
    Ok(results
        .into_iter()
        .map(|(a, b, r)| {
            let r = r.map_err(|e| StatsError::Pair {
                a: a.clone(),
                b: b.clone(),
                source: Box::new(e),
            });
            (a, b, r)
        })
        .collect())
}

/// `x[i] − y[i]`, after checking equal lengths and [usable](usable) values.
pub(crate) fn paired_differences(x: &[f64], y: &[f64]) -> Result<Vec<f64>, StatsError> {
    if x.len() != y.len() {
        return Err(StatsError::LengthMismatch {
            x: x.len(),
            y: y.len(),
        });
    }
    for (name, sample) in [("x", x), ("y", y)] {
        if let Some((i, &value)) = sample.iter().enumerate().find(|(_, v)| !usable(**v)) {
            return Err(StatsError::NonFinite {
                at: format!("{name}[{i}]"),
                value,
            });
        }
    }
    Ok(x.iter().zip(y).map(|(a, b)| a - b).collect())
}

/// The rounding noise of a sum of squared residuals over `cells` values whose largest
/// distance from their grand mean is `scale`: a sum at or below it is zero variance, equal
/// values but for rounding (the tolerance of [`super::rm_anova`], and of
/// [`super::paired_t`] on the same two columns, so that F = t²).
pub(crate) fn rounding_noise(cells: usize, scale: f64) -> f64 {
    cells as f64 * (64.0 * f64::EPSILON * scale).powi(2)
}

/// The largest distance of `values` from `grand`.
pub(crate) fn spread(values: impl IntoIterator<Item = f64>, grand: f64) -> f64 {
    values.into_iter().fold(0.0f64, |m, v| m.max((v - grand).abs()))
}

/// Arithmetic mean (callers guarantee a non-empty slice).
pub(crate) fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// The largest magnitude a value may have: its square, summed over a million observations,
/// stays finite (beyond it the sums of squares overflow and a statistic turns NaN).
pub const MAX_ABS_VALUE: f64 = 1e150;

/// The most conditions a table may hold: their k(k − 1)/2 pairwise tests stay within half a
/// million (a study compares a handful).
pub const MAX_CONDITIONS: usize = 1000;

/// A value the tests accept: finite and within ±[`MAX_ABS_VALUE`].
pub(crate) fn usable(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_ABS_VALUE
}

/// A NaN statistic (which `statrs` would panic on) as an error.
fn defined(test: &'static str, stat: f64) -> Result<f64, StatsError> {
    if stat.is_nan() {
        Err(StatsError::Distribution(format!("{test}: the statistic is NaN")))
    } else {
        Ok(stat)
    }
}

fn dist_err(e: impl std::fmt::Display) -> StatsError {
    StatsError::Distribution(e.to_string())
}

/// Upper tail `P(F > f)` of the F distribution with `(d1, d2)` degrees of freedom.
pub(crate) fn f_sf(f: f64, d1: f64, d2: f64) -> Result<f64, StatsError> {
    Ok(FisherSnedecor::new(d1, d2)
        .map_err(dist_err)?
        .sf(defined("F", f)?))
}

/// Two-sided `P(|T| > |t|)` of Student's t with `df` degrees of freedom.
pub(crate) fn t_two_sided(t: f64, df: f64) -> Result<f64, StatsError> {
    // 2·sf(|t|) is the regularised incomplete beta I_{df/(df+t²)}(df/2, ½): no cancellation
    Ok((2.0
        * StudentsT::new(0.0, 1.0, df)
            .map_err(dist_err)?
            .sf(defined("t", t)?.abs()))
    .min(1.0))
}

/// Upper tail `P(X > x)` of χ² with `df` degrees of freedom.
pub(crate) fn chi2_sf(x: f64, df: f64) -> Result<f64, StatsError> {
    Ok(ChiSquared::new(df)
        .map_err(dist_err)?
        .sf(defined("chi-squared", x)?))
}

/// Two-sided `P(|Z| > |z|)` of the standard normal.
pub(crate) fn normal_two_sided(z: f64) -> Result<f64, StatsError> {
    Ok((2.0
        * Normal::new(0.0, 1.0)
            .map_err(dist_err)?
            .sf(defined("z", z)?.abs()))
    .min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_ranks_with_ties() {
        let r = average_ranks(&[3.0, 1.0, 2.0, 2.0, 2.0, 5.0, 1.0]);
        assert_eq!(r.ranks, [6.0, 1.5, 4.0, 4.0, 4.0, 7.0, 1.5]);
        assert_eq!(r.ties, [2, 3]);
        assert_eq!(r.tie_term(), 6 + 24);
        // A tie group of three million (a large Wilcoxon sample of equal magnitudes): t³
        // overflows u64.
        let big = Ranks {
            ranks: Vec::new(),
            ties: vec![3_000_000, 2],
        };
        assert_eq!(big.tie_term(), 27_000_000_000_000_000_000 - 3_000_000 + 6);
        let r = average_ranks(&[0.5, -1.0]);
        assert_eq!(r.ranks, [2.0, 1.0]);
        assert!(r.ties.is_empty());
        assert!(average_ranks(&[]).ranks.is_empty());
    }

    #[test]
    fn bonferroni_caps_at_one() {
        assert_eq!(bonferroni(0.01, 10), 0.1);
        assert_eq!(bonferroni(0.2, 10), 1.0);
        assert_eq!(bonferroni(0.2, 1), 0.2);
    }

    #[test]
    fn paired_differences_checks_input() {
        assert_eq!(paired_differences(&[3.0, 1.0], &[1.0, 1.0]).unwrap(), [2.0, 0.0]);
        assert!(matches!(
            paired_differences(&[1.0], &[1.0, 2.0]),
            Err(StatsError::LengthMismatch { x: 1, y: 2 })
        ));
        let e = paired_differences(&[1.0, 2.0], &[1.0, f64::INFINITY]).unwrap_err();
        assert!(matches!(&e, StatsError::NonFinite { at, .. } if at == "y[1]"));
    }

    #[test]
    fn tail_probabilities() {
        // statrs 0.18's erfc carries ~1e-10 relative error (truncated interval constants)
        assert!((normal_two_sided(1.959963984540054).unwrap() - 0.05).abs() < 1e-11);
        assert!((t_two_sided(0.0, 5.0).unwrap() - 1.0).abs() < 1e-15);
        // χ²(2) survival is exp(−x/2)
        assert!((chi2_sf(4.0, 2.0).unwrap() - (-2.0f64).exp()).abs() < 1e-15);
        // F(1, d2) = t(d2)²
        let p_f = f_sf(2.5f64.powi(2), 1.0, 7.0).unwrap();
        assert!((p_f - t_two_sided(2.5, 7.0).unwrap()).abs() < 1e-14);
        assert!(matches!(f_sf(1.0, 0.0, 1.0), Err(StatsError::Distribution(_))));
        // A NaN statistic is an error, not a panic inside statrs.
        for p in [
            f_sf(f64::NAN, 4.0, 8.0),
            t_two_sided(f64::NAN, 3.0),
            chi2_sf(f64::NAN, 2.0),
            normal_two_sided(f64::NAN),
        ] {
            assert!(matches!(p, Err(StatsError::Distribution(_))), "{p:?}");
        }
    }
}
