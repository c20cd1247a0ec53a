//! Spearman's rank correlation of two paired samples.
//!
//! Matches `scipy.stats.spearmanr` (two-sided): ρ is Pearson's correlation of the average
//! ranks, and `p = P(|T| > |t|)` for `t = ρ √((n − 2) / (1 − ρ²))` on `n − 2` degrees of
//! freedom (p = 0 when |ρ| = 1).

use super::common::{average_ranks, paired_differences, t_two_sided};
use super::StatsError;
use serde::Serialize;

/// Result of [`spearman`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spearman {
    /// Number of pairs.
    pub n: usize,
    /// Rank correlation ρ.
    pub rho: f64,
    /// Two-sided p-value.
    pub p: f64,
}

/// Spearman's ρ of `x` and `y`.
///
/// # Errors
/// [`StatsError::LengthMismatch`] / [`StatsError::NonFinite`] for bad input,
/// [`StatsError::TooFewSubjects`] below 3 pairs and [`StatsError::ZeroVariance`] when either
/// sample is constant (ρ undefined).
pub fn spearman(x: &[f64], y: &[f64]) -> Result<Spearman, StatsError> {
    paired_differences(x, y)?;
    let n = x.len();
    if n < 3 {
        return Err(StatsError::TooFewSubjects { needed: 3, found: n });
    }
    let (rx, ry) = (average_ranks(x).ranks, average_ranks(y).ranks);
    let mean = (n as f64 + 1.0) / 2.0;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        let (da, db) = (a - mean, b - mean);
        sxy += da * db;
        sxx += da * da;
        syy += db * db;
    }
    if sxx == 0.0 || syy == 0.0 {
        return Err(StatsError::ZeroVariance {
            test: "spearman",
            reason: "a sample is constant",
        });
    }
    let rho = (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0);
    let df = n as f64 - 2.0;
    let p = if rho.abs() >= 1.0 {
        0.0
    } else {
        t_two_sided(rho * (df / ((1.0 - rho) * (1.0 + rho))).sqrt(), df)?
    };
    Ok(Spearman { n, rho, p })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_reversed_orderings() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let up = spearman(&x, &[2.0, 4.0, 8.0, 16.0, 32.0]).unwrap();
        assert_eq!((up.rho, up.p), (1.0, 0.0));
        let down = spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]).unwrap();
        assert_eq!(down.rho, -1.0);
        assert!(matches!(
            spearman(&x, &[1.0; 5]),
            Err(StatsError::ZeroVariance { .. })
        ));
        assert!(spearman(&x[..2], &x[..2]).is_err());
    }
}
