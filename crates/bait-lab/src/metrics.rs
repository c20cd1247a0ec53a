//! Estimation and prediction metrics of Table I, evaluated step-wise: φ BCE, φ MSE, z MSE and
//! z cosine similarity (on the two adapted dimensions), 1-ADE, H-ADE and H-FDE.

use crate::records::StepRecord;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The metric names of Table I, in column order.
pub const TABLE1_METRICS: [&str; 7] = ["phi_bce", "phi_mse", "z_mse", "z_cos", "ade_1", "ade_h", "fde_h"];

/// Mean and standard deviation of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1; 0 for a single value).
    pub std: f64,
    /// Number of values.
    pub n: usize,
}

impl MeanStd {
    /// Mean and std of `values` (NaN-free input expected; an empty sample gives zeros).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len();
        if n == 0 {
            return Self {
                mean: 0.0,
                std: 0.0,
                n,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Self {
            mean,
            std: var.sqrt(),
            n,
        }
    }

    /// Standard error of the mean.
    pub fn se(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.std / (self.n as f64).sqrt()
        }
    }
}

/// Binary cross-entropy −[p log q + (1 − p) log(1 − q)], q clamped away from 0 and 1.
pub fn bce(p: f64, q: f64) -> f64 {
    let q = q.clamp(1e-12, 1.0 - 1e-12);
    -(p * q.ln() + (1.0 - p) * (1.0 - q).ln())
}

/// Cosine similarity of two 2-vectors (0 when either is zero).
pub fn cosine(a: [f64; 2], b: [f64; 2]) -> f64 {
    let na = a[0].hypot(a[1]);
    let nb = b[0].hypot(b[1]);
    if na == 0.0 || nb == 0.0 {
        0.0
    } else {
        (a[0] * b[0] + a[1] * b[1]) / (na * nb)
    }
}

/// The per-step values of every Table I metric for one step row (None where undefined).
pub fn step_metrics(r: &StepRecord) -> [Option<f64>; 7] {
    let zh = [r.z_hat_progress, r.z_hat_safety];
    let zg = r.z_gt_progress.zip(r.z_gt_safety).map(|(p, s)| [p, s]);
    [
        r.phi_gt.map(|p| bce(p, r.phi_hat)),
        r.phi_gt.map(|p| (p - r.phi_hat).powi(2)),
        zg.map(|zg| ((zg[0] - zh[0]).powi(2) + (zg[1] - zh[1]).powi(2)) / 2.0),
        zg.map(|zg| cosine(zg, zh)),
        r.ade_1,
        r.ade_h,
        r.fde_h,
    ]
}

/// Table I over a set of step rows: metric name → mean (std), every metric, one that no row
/// defines with n = 0 (and zeros, which are no value: see [`table1_defined`]).
pub fn table1<'a>(rows: impl IntoIterator<Item = &'a StepRecord>) -> BTreeMap<String, MeanStd> {
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); TABLE1_METRICS.len()];
    for r in rows {
        for (v, m) in values.iter_mut().zip(step_metrics(r)) {
            if let Some(x) = m.filter(|x| x.is_finite()) {
                v.push(x);
            }
        }
    }
    TABLE1_METRICS
        .iter()
        .zip(values)
        .map(|(name, v)| (name.to_string(), MeanStd::of(&v)))
        .collect()
}

/// Table I over a set of step rows with only the metrics some row defines: one that no row
/// defines (n = 0: H-ADE and H-FDE when every episode is shorter than the planner horizon,
/// the φ and z errors without a ground truth) has no value and is left out, never read as 0.
pub fn table1_defined<'a>(rows: impl IntoIterator<Item = &'a StepRecord>) -> BTreeMap<String, MeanStd> {
    let mut t = table1(rows);
    t.retain(|_, m| m.n > 0);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bce_and_cosine_reference_values() {
        assert!((bce(0.5, 0.5) - 2f64.ln()).abs() < 1e-12);
        assert!(bce(1.0, 1.0) < 1e-10);
        assert!((cosine([1.0, 0.0], [0.0, 2.0])).abs() < 1e-12);
        assert!((cosine([1.0, 1.0], [2.0, 2.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_step_metrics_are_the_formulas_of_table_i() {
        let mut r = StepRecord::example();
        (r.phi_gt, r.phi_hat) = (Some(0.8), 0.6);
        (r.z_gt_progress, r.z_gt_safety) = (Some(0.3), Some(0.9));
        (r.z_hat_progress, r.z_hat_safety) = (0.5, 0.4);
        (r.ade_1, r.ade_h, r.fde_h) = (Some(0.11), Some(0.42), Some(0.97));
        let [bce, mse, z_mse, z_cos, ade_1, ade_h, fde_h] = step_metrics(&r).map(Option::unwrap);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(bce, -(0.8 * 0.6f64.ln() + 0.2 * 0.4f64.ln())), "{bce}");
        assert!(close(mse, 0.04), "{mse}");
        // Mean over the two adapted weights: ((0.3 − 0.5)² + (0.9 − 0.4)²)/2.
        assert!(close(z_mse, (0.04 + 0.25) / 2.0), "{z_mse}");
        let cos = (0.3 * 0.5 + 0.9 * 0.4) / ((0.3f64.powi(2) + 0.81).sqrt() * (0.25f64 + 0.16).sqrt());
        assert!(close(z_cos, cos), "{z_cos}");
        assert_eq!((ade_1, ade_h, fde_h), (0.11, 0.42, 0.97));
        // No ground truth: no φ or z error; no prediction: no displacement error.
        (r.phi_gt, r.z_gt_progress, r.ade_h) = (None, None, None);
        let m = step_metrics(&r);
        assert_eq!((m[0], m[1], m[2], m[3], m[5]), (None, None, None, None, None));
    }

    #[test]
    fn mean_std_matches_hand_values() {
        let m = MeanStd::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m.mean, 2.5);
        assert!((m.std - 1.290_994_448_735_805_6).abs() < 1e-12);
        assert!((m.se() - 0.645_497_224_367_902_8).abs() < 1e-12);
    }
}
