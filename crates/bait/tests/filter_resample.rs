//! Resampling schemes: unbiased offspring counts, and the count guarantees of systematic
//! (always ⌊M·w_i⌋ or ⌈M·w_i⌉) and stratified (within one of those) resampling; the ESS.

use bait::filter::resample::{offspring_counts, resample, systematic, Scheme};
use bait::filter::weights::ess;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SCHEMES: [Scheme; 3] = [Scheme::Systematic, Scheme::Stratified, Scheme::Multinomial];

fn normalised(raw: &[f64]) -> Vec<f64> {
    let t: f64 = raw.iter().sum();
    raw.iter().map(|w| w / t).collect()
}

/// Mean offspring over many draws ≈ M·w_i, within 5 standard errors of the multinomial
/// (the largest of the three schemes' variances).
#[test]
fn mean_offspring_counts_are_unbiased() {
    let cases: [(&[f64], usize); 4] = [
        (&[0.1, 0.2, 0.3, 0.4], 4),
        (&[0.05, 0.0, 0.5, 0.01, 0.14, 0.3], 6),
        (&[1e-6, 0.3, 0.3, 0.4 - 1e-6], 10),
        (&[0.7, 0.1, 0.1, 0.1], 3),
    ];
    let draws = 20_000;
    for (raw, m) in cases {
        let w = normalised(raw);
        for scheme in SCHEMES {
            let mut rng = ChaCha8Rng::seed_from_u64(42);
            let mut out = vec![0usize; m];
            let mut counts = vec![0usize; w.len()];
            let mut total = vec![0.0; w.len()];
            for _ in 0..draws {
                resample(scheme, &w, &mut rng, &mut out);
                offspring_counts(&out, &mut counts);
                for (t, &c) in total.iter_mut().zip(&counts) {
                    *t += c as f64;
                }
            }
            for (i, (&t, &wi)) in total.iter().zip(&w).enumerate() {
                let mean = t / draws as f64;
                let expect = m as f64 * wi;
                let se = (m as f64 * wi * (1.0 - wi) / draws as f64).sqrt();
                assert!(
                    (mean - expect).abs() <= 5.0 * se + 1e-12,
                    "{scheme:?} w = {w:?}, M = {m}: particle {i} mean {mean} vs {expect} (se {se})"
                );
            }
        }
    }
}

proptest! {
    /// Systematic: every particle gets ⌊M·w_i⌋ or ⌈M·w_i⌉ offspring, in every draw;
    /// stratified: within one of that range. Both always return exactly M ancestors in range.
    #[test]
    fn systematic_counts_are_floor_or_ceil(
        raw in prop::collection::vec(prop_oneof![3 => 0.0f64..1.0, 1 => Just(0.0)], 1..25),
        m in 1usize..60,
        seed in any::<u64>(),
    ) {
        prop_assume!(raw.iter().sum::<f64>() > 1e-9);
        let w = normalised(&raw);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = vec![usize::MAX; m];
        let mut counts = vec![0usize; w.len()];
        for _ in 0..20 {
            systematic(&w, &mut rng, &mut out);
            prop_assert!(out.iter().all(|&a| a < w.len()));
            offspring_counts(&out, &mut counts);
            prop_assert_eq!(counts.iter().sum::<usize>(), m);
            for (i, (&c, &wi)) in counts.iter().zip(&w).enumerate() {
                let x = m as f64 * wi;
                // Tolerate rounding at an exact integer boundary.
                let (lo, hi) = ((x - 1e-9).floor(), (x + 1e-9).ceil());
                prop_assert!(c as f64 >= lo && c as f64 <= hi, "particle {i}: {c} offspring for M·w = {x}");
                if wi == 0.0 {
                    prop_assert_eq!(c, 0);
                }
            }
            resample(Scheme::Stratified, &w, &mut rng, &mut out);
            offspring_counts(&out, &mut counts);
            for (&c, &wi) in counts.iter().zip(&w) {
                let x = m as f64 * wi;
                prop_assert!(c as f64 >= (x - 1e-9).floor() - 1.0 && c as f64 <= (x + 1e-9).ceil() + 1.0);
            }
        }
    }
}

#[test]
fn ess_of_typical_weights() {
    assert!((ess(&[0.25; 4]) - 4.0).abs() < 1e-12);
    assert!((ess(&[0.5, 0.5, 0.0, 0.0]) - 2.0).abs() < 1e-12);
    let w = normalised(&[1.0, 2.0, 3.0]);
    assert!((ess(&w) - 36.0 / 14.0).abs() < 1e-12);
}
