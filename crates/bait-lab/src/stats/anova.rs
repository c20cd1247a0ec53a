//! One-way repeated-measures ANOVA with the Greenhouse–Geisser sphericity correction.
//!
//! Matches `pingouin.rm_anova(..., correction=True, detailed=True, effsize="np2")` (and the
//! F test of `statsmodels`' `AnovaRM`). With `n` subjects and `k` conditions:
//!
//! * `SS_cond = n Σ_c (x̄_c − x̄)²`, `SS_error = Σ_sc (x_sc − x̄_s − x̄_c + x̄)²`;
//! * `F = (SS_cond / (k−1)) / (SS_error / ((k−1)(n−1)))`, `p = P(F_{k−1,(k−1)(n−1)} > F)`;
//! * partial η² `= SS_cond / (SS_cond + SS_error)`;
//! * Greenhouse–Geisser `ε = tr(S)² / ((k−1) Σ_ij S_ij²)` where `S` is the double-centred
//!   covariance matrix of the conditions (equal to pingouin's `tr(M)²/(d·tr(M²))` on the
//!   orthonormal-contrast covariance `M`), capped at 1, and exactly 1 for `k = 2`;
//! * corrected degrees of freedom `max(ε·df, 1)` (pingouin's floor) and `p_gg` from them.

use super::common::{f_sf, mean, rounding_noise, spread};
use super::render::{fmt_df, fmt_p};
use super::{LongTable, StatsError};
use serde::Serialize;
use std::fmt;

/// Result of [`rm_anova`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RmAnova {
    /// Number of subjects `n`.
    pub n_subjects: usize,
    /// Number of conditions `k`.
    pub n_conditions: usize,
    /// Sum of squares between conditions.
    pub ss_condition: f64,
    /// Residual (subject × condition) sum of squares.
    pub ss_error: f64,
    /// F statistic.
    pub f: f64,
    /// Numerator degrees of freedom, `k − 1`.
    pub df1: f64,
    /// Denominator degrees of freedom, `(k − 1)(n − 1)`.
    pub df2: f64,
    /// Uncorrected p-value.
    pub p: f64,
    /// Partial η², `SS_cond / (SS_cond + SS_error)`.
    pub partial_eta_sq: f64,
    /// Greenhouse–Geisser ε, in `[1/(k−1), 1]`.
    pub epsilon_gg: f64,
    /// Greenhouse–Geisser corrected p-value.
    pub p_gg: f64,
    /// Corrected numerator degrees of freedom, `max(ε·df1, 1)`.
    pub df1_gg: f64,
    /// Corrected denominator degrees of freedom, `max(ε·df2, 1)`.
    pub df2_gg: f64,
}

/// One-way repeated-measures ANOVA of `table` (conditions within subjects).
///
/// # Errors
/// [`StatsError::TooFewSubjects`] / [`StatsError::TooFewConditions`] below 2 of either,
/// the [`LongTable::validate`] errors, and [`StatsError::ZeroVariance`] when the residual
/// sum of squares is zero — up to rounding, i.e. below `n·k·(64 ε_mach · max|x − x̄|)²` —
/// so that F would be infinite or NaN (every subject's profile is the same up to a shift).
pub fn rm_anova(table: &LongTable) -> Result<RmAnova, StatsError> {
    table.require(2, 2)?;
    let (n, k) = (table.n_subjects(), table.n_conditions());
    let x = &table.values;

    let grand = mean(&x.iter().flatten().copied().collect::<Vec<_>>());
    let subject_means: Vec<f64> = x.iter().map(|row| mean(row)).collect();
    let condition_means: Vec<f64> = (0..k).map(|c| mean(&table.column(c))).collect();

    // residuals of the additive model: the double-centred data
    let resid: Vec<Vec<f64>> = x
        .iter()
        .zip(&subject_means)
        .map(|(row, sm)| {
            row.iter()
                .zip(&condition_means)
                .map(|(v, cm)| v - sm - cm + grand)
                .collect()
        })
        .collect();

    let ss_condition = n as f64 * condition_means.iter().map(|m| (m - grand).powi(2)).sum::<f64>();
    let ss_error: f64 = resid.iter().flatten().map(|r| r * r).sum();

    let scale = spread(x.iter().flatten().copied(), grand);
    if ss_error <= rounding_noise(n * k, scale) {
        return Err(StatsError::ZeroVariance {
            test: "rm_anova",
            reason: "the residual (subject × condition) variance is zero",
        });
    }

    let df1 = (k - 1) as f64;
    let df2 = ((k - 1) * (n - 1)) as f64;
    let f = (ss_condition / df1) / (ss_error / df2);
    let p = f_sf(f, df1, df2)?;

    let epsilon_gg = if k == 2 { 1.0 } else { gg_epsilon(&resid) };
    let df1_gg = (df1 * epsilon_gg).max(1.0);
    let df2_gg = (df2 * epsilon_gg).max(1.0);
    let p_gg = f_sf(f, df1_gg, df2_gg)?;

    Ok(RmAnova {
        n_subjects: n,
        n_conditions: k,
        ss_condition,
        ss_error,
        f,
        df1,
        df2,
        p,
        partial_eta_sq: ss_condition / (ss_condition + ss_error),
        epsilon_gg,
        p_gg,
        df1_gg,
        df2_gg,
    })
}

/// Greenhouse–Geisser ε from the double-centred residuals `r[s][c]`.
///
/// The double-centred covariance is `S = Rᵀ R / (n − 1)`; the `1/(n − 1)` cancels in
/// `tr(S)² / ((k − 1) ΣS²)`. Requires `Σ r² > 0`.
fn gg_epsilon(resid: &[Vec<f64>]) -> f64 {
    let k = resid.first().map_or(0, Vec::len);
    let mut trace = 0.0;
    let mut sum_sq = 0.0;
    for i in 0..k {
        for j in 0..k {
            let s: f64 = resid.iter().map(|r| r[i] * r[j]).sum();
            if i == j {
                trace += s;
            }
            sum_sq += s * s;
        }
    }
    (trace * trace / ((k - 1) as f64 * sum_sq)).min(1.0)
}

impl fmt::Display for RmAnova {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Repeated-measures ANOVA ({} subjects x {} conditions)",
            self.n_subjects, self.n_conditions
        )?;
        writeln!(
            f,
            "  F({}, {}) = {:.4}, p = {}, partial eta^2 = {:.4}",
            fmt_df(self.df1),
            fmt_df(self.df2),
            self.f,
            fmt_p(self.p),
            self.partial_eta_sq
        )?;
        write!(
            f,
            "  Greenhouse-Geisser: epsilon = {:.4}, F({}, {}), p = {}",
            self.epsilon_gg,
            fmt_df(self.df1_gg),
            fmt_df(self.df2_gg),
            fmt_p(self.p_gg)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::test_util::table;

    #[test]
    fn hand_computed_example() {
        // grand mean 4, condition means (2, 3, 7), subject means (3, 4, 5);
        // residuals [0 0 0; 0 1 -1; 0 -1 1] -> SS_error = 4, SS_cond = 3·(4 + 1 + 9) = 42
        let r = rm_anova(&table(&[&[1.0, 2.0, 6.0], &[2.0, 4.0, 6.0], &[3.0, 3.0, 9.0]])).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * b.abs().max(1.0);
        assert!(close(r.ss_condition, 42.0) && close(r.ss_error, 4.0));
        assert_eq!((r.df1, r.df2), (2.0, 4.0));
        assert!(close(r.f, 21.0));
        // F(2, d2) survival: (1 + 2F/d2)^(-d2/2)
        assert!(close(r.p, 11.5f64.powi(-2)));
        assert!(close(r.partial_eta_sq, 42.0 / 46.0));
        // RᵀR = [0 0 0; 0 2 -2; 0 -2 2]: ε = 4² / (2·16) = ½, the lower bound
        assert!(close(r.epsilon_gg, 0.5));
        assert!(close(r.df1_gg, 1.0) && close(r.df2_gg, 2.0));
        // F(1, 2) = t(2)²; P(|T₂| > t) = 1 − t/√(t² + 2)
        assert!(close(r.p_gg, 1.0 - (21.0f64 / 23.0).sqrt()));
        let text = r.to_string();
        assert!(
            text.contains("F(2, 4) = 21.0000") && text.contains("epsilon = 0.5000"),
            "{text}"
        );
    }

    #[test]
    fn two_conditions_is_the_squared_paired_t() {
        let t = table(&[&[1.0, 2.5], &[2.0, 2.0], &[3.0, 4.5], &[0.5, 2.0]]);
        let r = rm_anova(&t).unwrap();
        let pt = crate::stats::paired_t(&t.column(0), &t.column(1)).unwrap();
        assert!((r.f - pt.t * pt.t).abs() < 1e-10 * r.f);
        assert!((r.p - pt.p).abs() < 1e-12);
        assert_eq!(r.epsilon_gg, 1.0);
        assert_eq!(r.p_gg, r.p);
    }

    #[test]
    fn additive_data_has_no_error_variance() {
        let t = table(&[&[1.0, 2.0, 3.3], &[11.0, 12.0, 13.3], &[0.1, 1.1, 2.4]]);
        assert!(matches!(
            rm_anova(&t),
            Err(StatsError::ZeroVariance { test: "rm_anova", .. })
        ));
    }

    #[test]
    fn needs_two_subjects_and_conditions() {
        assert!(matches!(
            rm_anova(&table(&[&[1.0, 2.0]])),
            Err(StatsError::TooFewSubjects { .. })
        ));
        assert!(matches!(
            rm_anova(&table(&[&[1.0], &[2.0]])),
            Err(StatsError::TooFewConditions { .. })
        ));
    }

    #[test]
    fn inconsistent_hand_built_table_is_an_error() {
        let mut t = table(&[&[1.0, 2.0], &[2.0, 5.0]]);
        t.values[1].pop();
        assert!(matches!(rm_anova(&t), Err(StatsError::Shape(_))));
    }
}
