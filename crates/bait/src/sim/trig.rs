//! Sine and cosine without library calls, so that loops over many cars (the human action
//! grid of a feature table) vectorise.
//!
//! [`sin_cos_branchless`] reduces x = n·π/2 + r with |r| ≤ π/4 by a three-part Cody–Waite
//! split of π/2 (fdlibm's constants: each part has 33 significant bits, so n·part is exact for
//! |n| < 2²⁰) and evaluates fdlibm's minimax kernels `__kernel_sin` / `__kernel_cos` on r
//! (error < 1 ulp each), then picks and signs the pair by the quadrant n mod 4. Only IEEE
//! add, multiply and integer bit operations are used, so every SIMD width gives the same
//! bits. The reduced argument is one rounded double (fdlibm carries its tail into the
//! kernels), so the results are within 1 ulp of the library's for |x| < 10 (the physics'
//! angles) and within 2 ulp up to [`SIN_COS_LIMIT`]; [`sin_cos`] falls back to the library
//! beyond it, and a vectorised caller repairs such lanes afterwards the same way.

/// Arguments below this magnitude are reduced exactly enough by [`sin_cos_branchless`]
/// (|n| < 2²⁰ quadrants).
pub const SIN_COS_LIMIT: f64 = 1.0e6;

/// 1.5·2⁵²: adding it to a double of magnitude < 2⁵¹ rounds it to the nearest integer, which
/// then sits in the low bits of the sum.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// 2/π.
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// π/2 in three parts of 33 significant bits (fdlibm's pio2_1, pio2_2, pio2_3).
const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
const PIO2_2: f64 = f64::from_bits(0x3dd0_b461_1a60_0000);
const PIO2_3: f64 = f64::from_bits(0x3ba3_198a_2e00_0000);
/// The tail π/2 − (PIO2_1 + PIO2_2 + PIO2_3) (fdlibm's pio2_3t).
const PIO2_3T: f64 = f64::from_bits(0x397b_839a_2520_49c1);

/// fdlibm's `__kernel_sin` coefficients S1 … S6.
const S: [f64; 6] = [
    -0.16666666666666632,
    0.00833333333332249,
    -0.0001984126982985795,
    2.755_731_370_707_006_8e-6,
    -2.505_076_025_340_686_3e-8,
    1.589_690_995_211_55e-10,
];
/// fdlibm's `__kernel_cos` coefficients C1 … C6.
const C: [f64; 6] = [
    0.0416666666666666,
    -0.001388888888887411,
    2.480_158_728_947_673e-5,
    -2.755_731_435_139_066_3e-7,
    2.087_572_321_298_175e-9,
    -1.135_964_755_778_819_5e-11,
];

/// (sin x, cos x) without branches or library calls, for |x| < [`SIN_COS_LIMIT`] (within
/// 1 ulp of the library's for |x| < 10 and 2 ulp up to the limit; sin(±0) = ±0; NaN for NaN
/// and ±∞; meaningless beyond the limit, see [`sin_cos`]).
#[inline(always)]
pub fn sin_cos_branchless(x: f64) -> (f64, f64) {
    let t = x * INV_PIO2 + ROUND_MAGIC;
    let n = t - ROUND_MAGIC;
    let q = t.to_bits();
    let r = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_3 - n * PIO2_3T;
    let z = r * r;
    let z2 = z * z;
    // __kernel_sin(r, 0, 0) and __kernel_cos(r, 0), their inner polynomials by Estrin's
    // scheme (short dependency chains, so the lanes of a loop overlap in the pipeline).
    let ps = (S[1] + z * S[2]) + z2 * ((S[3] + z * S[4]) + z2 * S[5]);
    // sin r has the sign of r; the copy keeps sin(−0) = −0 (r + z·r·(…) gives +0 there).
    let sin_r = (r + z * r * (S[0] + z * ps)).copysign(r);
    let pc = z * ((C[0] + z * C[1]) + z2 * ((C[2] + z * C[3]) + z2 * (C[4] + z * C[5])));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cos_r = w + (((1.0 - w) - hz) + z * pc);
    // Quadrant n mod 4: (s, c), (c, −s), (−s, −c), (−c, s).
    let swap = q & 1 == 1;
    let (s, c) = if swap { (cos_r, sin_r) } else { (sin_r, cos_r) };
    let sin_sign = (q & 2) << 62;
    let cos_sign = (q.wrapping_add(1) & 2) << 62;
    (
        f64::from_bits(s.to_bits() ^ sin_sign),
        f64::from_bits(c.to_bits() ^ cos_sign),
    )
}

/// (sin x, cos x): [`sin_cos_branchless`] for |x| < [`SIN_COS_LIMIT`], the library beyond
/// (and for non-finite x).
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < SIN_COS_LIMIT {
        sin_cos_branchless(x)
    } else {
        x.sin_cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            0.0
        } else {
            (a - b).abs() / (b.abs().max(f64::MIN_POSITIVE) * f64::EPSILON)
        }
    }

    #[test]
    fn matches_the_library_to_one_ulp_and_a_half() {
        let mut x = -1.0e3;
        while x < 1.0e3 {
            let (s, c) = sin_cos(x);
            let (ws, wc) = x.sin_cos();
            // Relative to the larger of the pair: near a zero of one, the error is absolute.
            let scale = ws.abs().max(wc.abs());
            assert!(
                ulps(s, ws).min((s - ws).abs() / (scale * f64::EPSILON)) <= 1.5,
                "sin({x})"
            );
            assert!(
                ulps(c, wc).min((c - wc).abs() / (scale * f64::EPSILON)) <= 1.5,
                "cos({x})"
            );
            x += 0.001_37;
        }
        // The rollouts' range: every ulp counts.
        let mut x = -1.0;
        while x < 1.0 {
            let (s, c) = sin_cos(x);
            assert!(ulps(s, x.sin()) <= 1.0 && ulps(c, x.cos()) <= 1.0, "{x}");
            x += 1.0e-5;
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::FRAC_PI_2,
            3.0e5,
        ] {
            let (s, c) = sin_cos(x);
            assert!(
                (s - x.sin()).abs() <= 2.0 * f64::EPSILON && (c - x.cos()).abs() <= 2.0 * f64::EPSILON,
                "{x}"
            );
        }
    }

    /// |got − want| in units in the last place of `want` (the smallest subnormal at 0).
    fn ulp_error(got: f64, want: f64) -> f64 {
        if got == want {
            return 0.0;
        }
        let a = want.abs();
        let ulp = if a < f64::MIN_POSITIVE {
            f64::from_bits(1)
        } else {
            f64::from_bits(a.to_bits() + 1) - a
        };
        (got - want).abs() / ulp
    }

    /// The larger of the sine's and the cosine's error against the library at `x`.
    fn worst_ulp_error(x: f64) -> f64 {
        let (s, c) = sin_cos(x);
        let (ws, wc) = x.sin_cos();
        ulp_error(s, ws).max(ulp_error(c, wc))
    }

    proptest::proptest! {
        #[test]
        fn within_one_ulp_of_the_library_in_the_physics_range(x in -10.0f64..10.0) {
            proptest::prop_assert!(worst_ulp_error(x) <= 1.0, "{x}");
        }

        #[test]
        fn within_two_ulp_of_the_library_below_the_limit(
            x in -SIN_COS_LIMIT..SIN_COS_LIMIT,
            // Every magnitude below the limit, subnormals included.
            bits in 0u64..SIN_COS_LIMIT.to_bits(),
            negative: bool,
        ) {
            let y = if negative { -f64::from_bits(bits) } else { f64::from_bits(bits) };
            proptest::prop_assert!(worst_ulp_error(x) <= 2.0, "{x}");
            proptest::prop_assert!(worst_ulp_error(y) <= 2.0, "{y}");
        }

        #[test]
        fn near_multiples_of_a_quarter_turn_the_reduction_keeps_its_accuracy(
            k in 1u32..636_000,
            offset in -3i64..=3,
            negative: bool,
        ) {
            // Within 3 ulp of ±k·π/2, where x − n·π/2 cancels the most.
            let x0 = f64::from(k) * std::f64::consts::FRAC_PI_2;
            let x = f64::from_bits(x0.to_bits().wrapping_add_signed(offset));
            let x = if negative { -x } else { x };
            proptest::prop_assert!(worst_ulp_error(x) <= 2.0, "{x}");
        }
    }

    #[test]
    fn zeros_keep_their_sign() {
        for x in [0.0f64, -0.0] {
            let (s, c) = sin_cos(x);
            assert_eq!(s.to_bits(), x.to_bits(), "sin({x})");
            assert_eq!(c, 1.0);
        }
    }

    #[test]
    fn large_and_non_finite_arguments_fall_back_to_the_library() {
        for x in [1.0e6, -3.0e17, 1.0e300] {
            assert_eq!(sin_cos(x), x.sin_cos());
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan());
            let (s, c) = sin_cos_branchless(x);
            assert!(s.is_nan() && c.is_nan());
        }
    }
}
