//! Property tests: invariants that must hold for any data (no reference implementation).

use super::common::average_ranks;
use super::test_util::table;
use super::*;
use proptest::prelude::*;

/// Matrices of `n × k` values on a coarse grid (so ties and zero differences occur).
fn matrix(n: std::ops::Range<usize>, k: std::ops::Range<usize>) -> impl Strategy<Value = Vec<Vec<f64>>> {
    (n, k).prop_flat_map(|(n, k)| {
        prop::collection::vec(
            prop::collection::vec((-20i32..20).prop_map(|v| v as f64 / 4.0), k),
            n,
        )
    })
}

fn rows(m: &[Vec<f64>]) -> Vec<&[f64]> {
    m.iter().map(Vec::as_slice).collect()
}

proptest! {
    #[test]
    fn ranks_sum_to_triangular_number(v in prop::collection::vec(-5i32..5, 0..40)) {
        let v: Vec<f64> = v.into_iter().map(f64::from).collect();
        let r = average_ranks(&v);
        let n = v.len() as f64;
        prop_assert_eq!(r.ranks.iter().sum::<f64>(), n * (n + 1.0) / 2.0);
        prop_assert_eq!(r.ties.iter().sum::<usize>() <= v.len(), true);
    }

    #[test]
    fn anova_invariants(m in matrix(2..12, 2..6)) {
        let t = table(&rows(&m));
        if let Ok(r) = rm_anova(&t) {
            let k = t.n_conditions() as f64;
            prop_assert!(r.f >= 0.0 && (0.0..=1.0).contains(&r.p) && (0.0..=1.0).contains(&r.p_gg));
            prop_assert!(r.epsilon_gg <= 1.0 && r.epsilon_gg >= 1.0 / (k - 1.0) - 1e-12);
            prop_assert!((0.0..=1.0).contains(&r.partial_eta_sq));
            if t.n_conditions() == 2 {
                let pt = paired_t(&t.column(0), &t.column(1)).unwrap();
                prop_assert!((r.f - pt.t * pt.t).abs() <= 1e-9 * r.f.max(1.0));
            }
        }
    }

    #[test]
    fn tests_ignore_subject_order(m in matrix(2..10, 3..5)) {
        let t = table(&rows(&m));
        let mut rev = t.clone();
        rev.subjects.reverse();
        rev.values.reverse();
        if let (Ok(a), Ok(b)) = (friedman(&t), friedman(&rev)) {
            prop_assert!((a.chi2 - b.chi2).abs() <= 1e-9 * a.chi2.abs().max(1.0));
            prop_assert!((0.0..=1.0).contains(&a.p));
        }
        if let (Ok(a), Ok(b)) = (pairwise_wilcoxon(&t), pairwise_wilcoxon(&rev)) {
            for (x, y) in a.iter().zip(&b) {
                prop_assert_eq!((x.statistic, x.method), (y.statistic, y.method));
                prop_assert!((x.p - y.p).abs() <= 1e-12);
            }
        }
    }

    #[test]
    fn wilcoxon_invariants(
        x in prop::collection::vec((-8i32..8).prop_map(f64::from), 1..70),
        shift in -2i32..3,
    ) {
        let y: Vec<f64> = x.iter().enumerate().map(|(i, v)| v * 0.5 + f64::from(shift) + (i % 3) as f64).collect();
        if let Ok(w) = wilcoxon(&x, &y) {
            let m = w.n_nonzero as f64;
            prop_assert_eq!(w.w_plus + w.w_minus, m * (m + 1.0) / 2.0);
            prop_assert!((0.0..=1.0).contains(&w.p));
            let s = wilcoxon(&y, &x).unwrap();
            prop_assert_eq!(s.w_plus, w.w_minus);
            prop_assert!((s.p - w.p).abs() <= 1e-12);
        }
    }
}
