//! Friedman's rank test for `k ≥ 3` conditions within subjects.
//!
//! Matches `scipy.stats.friedmanchisquare`: values are ranked within each subject (average
//! ranks for ties), `R_c` is the rank sum of condition `c`, and
//!
//! `χ² = (12 / (n k (k+1)) Σ R_c² − 3 n (k+1)) / C`, `C = 1 − Σ_ties (t³ − t) / (n k (k² − 1))`,
//!
//! with `p = P(χ²_{k−1} > χ²)`.

use super::common::{average_ranks, chi2_sf};
use super::render::{fmt_df, fmt_p};
use super::{LongTable, StatsError};
use serde::Serialize;
use std::fmt;

/// Result of [`friedman`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Friedman {
    /// Number of subjects `n`.
    pub n_subjects: usize,
    /// Number of conditions `k`.
    pub n_conditions: usize,
    /// Tie-corrected Friedman statistic.
    pub chi2: f64,
    /// Degrees of freedom, `k − 1`.
    pub df: f64,
    /// p-value from the χ² approximation.
    pub p: f64,
    /// Mean within-subject rank of each condition, in table order.
    pub mean_ranks: Vec<f64>,
}

/// Friedman test of `table`.
///
/// # Errors
/// The [`LongTable::validate`] errors, [`StatsError::TooFewSubjects`] below 2,
/// [`StatsError::FriedmanTooFewConditions`] below 3 (as SciPy; use
/// [`wilcoxon`](super::wilcoxon()) for two conditions), and [`StatsError::ZeroVariance`] when
/// every subject has the same value under all conditions (the tie correction is zero).
pub fn friedman(table: &LongTable) -> Result<Friedman, StatsError> {
    table.require(2, 1)?;
    if table.n_conditions() < 3 {
        return Err(StatsError::FriedmanTooFewConditions {
            found: table.n_conditions(),
        });
    }
    let (n, k) = (table.n_subjects(), table.n_conditions());
    let mut rank_sums = vec![0.0; k];
    let mut ties: u128 = 0;
    for row in &table.values {
        let r = average_ranks(row);
        for (sum, rank) in rank_sums.iter_mut().zip(&r.ranks) {
            *sum += rank;
        }
        ties += r.tie_term();
    }
    let (nf, kf) = (n as f64, k as f64);
    // n·k·(k² − 1) in u128, like the tie term it is compared with.
    let (nu, ku) = (n as u128, k as u128);
    let all_tied = nu * ku * (ku * ku - 1);
    if ties == all_tied {
        return Err(StatsError::ZeroVariance {
            test: "friedman",
            reason: "every subject has the same value under all conditions",
        });
    }
    let c = 1.0 - ties as f64 / all_tied as f64;
    let ssbn: f64 = rank_sums.iter().map(|r| r * r).sum();
    let chi2 = (12.0 / (kf * nf * (kf + 1.0)) * ssbn - 3.0 * nf * (kf + 1.0)) / c;
    let df = kf - 1.0;
    Ok(Friedman {
        n_subjects: n,
        n_conditions: k,
        chi2,
        df,
        p: chi2_sf(chi2, df)?,
        mean_ranks: rank_sums.iter().map(|r| r / nf).collect(),
    })
}

impl fmt::Display for Friedman {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ranks: Vec<String> = self.mean_ranks.iter().map(|r| format!("{r:.3}")).collect();
        write!(
            f,
            "Friedman test ({} subjects x {} conditions): chi^2({}) = {:.4}, p = {}\n  mean ranks: {}",
            self.n_subjects,
            self.n_conditions,
            fmt_df(self.df),
            self.chi2,
            fmt_p(self.p),
            ranks.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::test_util::table;

    #[test]
    fn hand_computed_example() {
        // two subjects ranking the conditions identically: R = (2, 4, 6),
        // χ² = 12/(3·2·4)·56 − 3·2·4 = 4, and χ²(2) survival is exp(−x/2)
        let r = friedman(&table(&[&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]])).unwrap();
        assert!((r.chi2 - 4.0).abs() < 1e-12);
        assert_eq!(r.df, 2.0);
        assert!((r.p - (-2.0f64).exp()).abs() < 1e-14);
        assert_eq!(r.mean_ranks, [1.0, 2.0, 3.0]);
        assert!(r.to_string().contains("chi^2(2) = 4.0000"));
    }

    #[test]
    fn tie_correction() {
        // ranks (1.5, 1.5, 3) and (1, 2, 3): R = (2.5, 3.5, 6), ΣR² = 54.5,
        // raw = 0.5·54.5 − 24 = 3.25, C = 1 − 6/(2·3·8) = 7/8
        let r = friedman(&table(&[&[1.0, 1.0, 3.0], &[1.0, 2.0, 3.0]])).unwrap();
        assert!((r.chi2 - 3.25 / 0.875).abs() < 1e-12);
    }

    #[test]
    fn degenerate_inputs() {
        let all_tied = table(&[&[1.0, 1.0, 1.0], &[2.0, 2.0, 2.0]]);
        assert!(matches!(
            friedman(&all_tied),
            Err(StatsError::ZeroVariance { .. })
        ));
        let two = table(&[&[1.0, 2.0], &[2.0, 1.0]]);
        let e = friedman(&two).unwrap_err();
        assert!(matches!(e, StatsError::FriedmanTooFewConditions { found: 2 }));
        let text = e.to_string();
        assert!(
            text.contains("at least 3 conditions") && text.contains("got 2") && text.contains("`wilcoxon`"),
            "{text}"
        );
    }
}
