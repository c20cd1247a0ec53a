//! Resampling schemes as pure functions: from weights and a random stream to ancestor
//! indices written into a caller-provided buffer (no allocation).
//!
//! `out.len()` offspring are drawn from `weights.len()` particles; particle `i` is expected
//! to receive `out.len() · w_i / Σw` offspring under every scheme (unbiasedness). The schemes
//! differ in variance: multinomial (i.i.d. draws) > stratified (one uniform per stratum) >
//! systematic (one shared uniform; particle `i` gets exactly ⌊M·w_i⌋ or ⌈M·w_i⌉ offspring).
//! The filter uses systematic resampling; the others are kept for comparison and tests.
//!
//! Robustness: weights need not be normalised (they are divided by their sum); negative and
//! NaN entries count as zero and a zero-weight particle is never selected. If the weights
//! have no positive finite mass the ancestors are spread evenly (`out[k] = ⌊k·N/M⌋`), the
//! natural choice for a layer with no information. With empty `weights`, `out` is left
//! untouched. Ancestors are written in non-decreasing order.

use rand::Rng;

/// The resampling scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// One uniform offset shared by all strata: u_k = (k + U)/M.
    Systematic,
    /// One uniform per stratum: u_k = (k + U_k)/M.
    Stratified,
    /// M i.i.d. draws from the categorical distribution.
    Multinomial,
}

/// Draws ancestors with `scheme` (see the module docs).
pub fn resample<R: Rng + ?Sized>(scheme: Scheme, weights: &[f64], rng: &mut R, out: &mut [usize]) {
    match scheme {
        Scheme::Systematic => systematic(weights, rng, out),
        Scheme::Stratified => stratified(weights, rng, out),
        Scheme::Multinomial => multinomial(weights, rng, out),
    }
}

/// A weight read robustly: NaN, negative and infinite entries are treated as zero mass
/// (an infinite weight cannot be compared with finite ones; the filter never produces one).
#[inline]
fn mass(w: f64) -> f64 {
    if w.is_finite() && w > 0.0 {
        w
    } else {
        0.0
    }
}

/// Total mass and the last index with positive mass, or `None` if there is no mass.
fn prepare(weights: &[f64]) -> Option<(f64, usize)> {
    let mut total = 0.0;
    let mut last = None;
    for (i, &w) in weights.iter().enumerate() {
        let m = mass(w);
        if m > 0.0 {
            total += m;
            last = Some(i);
        }
    }
    match last {
        Some(l) if total.is_finite() && total > 0.0 => Some((total, l)),
        _ => None,
    }
}

/// Even spread of ancestors when the weights carry no information.
fn spread(n: usize, out: &mut [usize]) {
    let m = out.len();
    for (k, o) in out.iter_mut().enumerate() {
        *o = k * n / m;
    }
}

/// Walks the cumulative distribution with non-decreasing positions `pos(k)` ∈ [0, 1)
/// (fractions of the total mass) and writes the particle covering each.
fn walk(weights: &[f64], total: f64, last: usize, out: &mut [usize], mut pos: impl FnMut(usize) -> f64) {
    let mut i = 0;
    let mut cum = mass(weights[0]);
    for (k, o) in out.iter_mut().enumerate() {
        let u = pos(k) * total;
        // Particle i covers [cum_{i-1}, cum_i); empty intervals (zero weight) are skipped,
        // and rounding can never push the walk past the last particle with mass.
        while (u >= cum || mass(weights[i]) == 0.0) && i < last {
            i += 1;
            cum += mass(weights[i]);
        }
        *o = i;
    }
}

/// Systematic resampling: one uniform U, positions (k + U)/M.
pub fn systematic<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    if weights.is_empty() || out.is_empty() {
        return;
    }
    let Some((total, last)) = prepare(weights) else {
        return spread(weights.len(), out);
    };
    let m = out.len() as f64;
    let u: f64 = rng.random();
    walk(weights, total, last, out, |k| (k as f64 + u) / m);
}

/// Stratified resampling: one uniform per stratum, positions (k + U_k)/M.
pub fn stratified<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    if weights.is_empty() || out.is_empty() {
        return;
    }
    let Some((total, last)) = prepare(weights) else {
        return spread(weights.len(), out);
    };
    let m = out.len() as f64;
    walk(weights, total, last, out, |k| {
        (k as f64 + rng.random::<f64>()) / m
    });
}

/// Multinomial resampling: M i.i.d. categorical draws, generated as sorted uniforms in one
/// pass (the minimum of the r remaining uniforms on (v, 1) is v + (1 − v)(1 − U^{1/r})), so
/// the cumulative distribution is walked once, O(N + M), without sorting or allocation.
pub fn multinomial<R: Rng + ?Sized>(weights: &[f64], rng: &mut R, out: &mut [usize]) {
    if weights.is_empty() || out.is_empty() {
        return;
    }
    let Some((total, last)) = prepare(weights) else {
        return spread(weights.len(), out);
    };
    let m = out.len();
    let mut rem = 1.0_f64; // 1 − (current order statistic)
    walk(weights, total, last, out, |k| {
        rem *= rng.random::<f64>().powf(1.0 / (m - k) as f64);
        // `rem` may reach 0 (U = 0): position 1 maps to the last particle with mass.
        (1.0 - rem).min(1.0)
    });
}

/// Offspring counts of each particle from ancestor indices: `counts[i]` = #{k : a_k = i}.
/// Indices outside `counts` are ignored.
pub fn offspring_counts(ancestors: &[usize], counts: &mut [usize]) {
    counts.fill(0);
    for &a in ancestors {
        if let Some(c) = counts.get_mut(a) {
            *c += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const ALL: [Scheme; 3] = [Scheme::Systematic, Scheme::Stratified, Scheme::Multinomial];

    #[test]
    fn zero_weight_particles_are_never_selected() {
        let w = [0.0, 0.5, 0.0, 0.0, 0.5, 0.0];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut out = [0usize; 7];
        for s in ALL {
            for _ in 0..200 {
                resample(s, &w, &mut rng, &mut out);
                assert!(out.iter().all(|&a| a == 1 || a == 4), "{s:?}: {out:?}");
                assert!(out.windows(2).all(|p| p[0] <= p[1]));
            }
        }
    }

    #[test]
    fn degenerate_weights_spread_evenly() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut out = [99usize; 4];
        for s in ALL {
            resample(s, &[0.0, f64::NAN, -1.0, 0.0], &mut rng, &mut out);
            assert_eq!(out, [0, 1, 2, 3]);
            resample(s, &[f64::INFINITY, 0.0], &mut rng, &mut out);
            assert_eq!(out, [0, 0, 1, 1]);
        }
        let mut untouched = [5usize; 2];
        systematic(&[], &mut rng, &mut untouched);
        assert_eq!(untouched, [5, 5]);
    }

    #[test]
    fn unnormalised_weights_are_accepted() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut out = [0usize; 10];
        systematic(&[3.0, 7.0], &mut rng, &mut out);
        let mut c = [0usize; 2];
        offspring_counts(&out, &mut c);
        assert_eq!(c, [3, 7]);
    }
}
