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

/// tan x = sin x / cos x from [`sin_cos_branchless`], for |x| < [`SIN_COS_LIMIT`] (within 3 ulp
/// of the library's; meaningless beyond the limit, see [`tan`]).
#[inline(always)]
pub fn tan_branchless(x: f64) -> f64 {
    let (s, c) = sin_cos_branchless(x);
    s / c
}

/// tan x: [`tan_branchless`] for |x| < [`SIN_COS_LIMIT`], the library beyond (and for
/// non-finite x).
#[inline(always)]
pub fn tan(x: f64) -> f64 {
    if x.abs() < SIN_COS_LIMIT {
        tan_branchless(x)
    } else {
        x.tan()
    }
}

/// fdlibm's `atan` coefficients aT[0] … aT[10].
const AT: [f64; 11] = [
    f64::from_bits(0x3fd5_5555_5555_550d),
    f64::from_bits(0xbfc9_9999_9998_ebc4),
    f64::from_bits(0x3fc2_4924_9200_83ff),
    f64::from_bits(0xbfbc_71c6_fe23_1671),
    f64::from_bits(0x3fb7_45cd_c54c_206e),
    f64::from_bits(0xbfb3_b0f2_af74_9a6d),
    f64::from_bits(0x3fb1_0d66_a0d0_3d51),
    f64::from_bits(0xbfad_de2d_52de_fd9a),
    f64::from_bits(0x3fa9_7b4b_2476_0deb),
    f64::from_bits(0xbfa2_b444_2c6a_6c2f),
    f64::from_bits(0x3f90_ad3a_e322_da11),
];
/// atan(0.5), atan(1), atan(1.5), π/2 as head and tail (fdlibm's atanhi, atanlo).
const ATAN_HI: [f64; 4] = [
    f64::from_bits(0x3fdd_ac67_0561_bb4f),
    f64::from_bits(0x3fe9_21fb_5444_2d18),
    f64::from_bits(0x3fef_730b_d281_f69b),
    f64::from_bits(0x3ff9_21fb_5444_2d18),
];
const ATAN_LO: [f64; 4] = [
    f64::from_bits(0x3c7a_2b7f_222f_65e2),
    f64::from_bits(0x3c81_a626_3314_5c07),
    f64::from_bits(0x3c70_0788_7af0_cbbd),
    f64::from_bits(0x3c91_a626_3314_5c07),
];

/// atan x without branches or library calls: fdlibm's `atan` with its five argument ranges
/// chosen by selects instead of branches (|x| < 7/16 unreduced; below 11/16, 19/16, 39/16
/// reduced around 0.5, 1, 1.5; beyond, π/2 − atan(1/|x|)) and the same polynomial, so
/// within 1 ulp of the correctly rounded value; atan(±0) = ±0; NaN for NaN; ±π/2 for ±∞.
#[inline(always)]
pub fn atan_branchless(x: f64) -> f64 {
    let a = x.abs();
    let (r0, r1, r2) = (a < 0.4375, a < 0.6875, a < 1.1875);
    let r3 = a < 2.4375;
    // Reduced argument t = (a − c) / (1 + c·a) for c ∈ {0.5, 1, 1.5}, −1/a beyond; the
    // numerators and denominators of fdlibm (2a − 1)/(2 + a), (a − 1)/(a + 1), (a − 1.5)/(1 + 1.5a).
    let (num, den) = if r1 {
        (2.0 * a - 1.0, 2.0 + a)
    } else if r2 {
        (a - 1.0, a + 1.0)
    } else if r3 {
        (a - 1.5, 1.0 + 1.5 * a)
    } else {
        (-1.0, a)
    };
    let t = if r0 { a } else { num / den };
    let (hi, lo) = if r0 {
        (0.0, 0.0)
    } else if r1 {
        (ATAN_HI[0], ATAN_LO[0])
    } else if r2 {
        (ATAN_HI[1], ATAN_LO[1])
    } else if r3 {
        (ATAN_HI[2], ATAN_LO[2])
    } else {
        (ATAN_HI[3], ATAN_LO[3])
    };
    let z = t * t;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    // hi = lo = 0 gives fdlibm's unreduced t − t·(s1 + s2) exactly.
    let y = hi - ((t * (s1 + s2) - lo) - t);
    y.copysign(x)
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

    /// The larger of |got − want| in ulps of `want` (see `ulp_error`).
    fn atan_tan_errors(x: f64) -> (f64, f64) {
        (
            ulp_error(atan_branchless(x), x.atan()),
            ulp_error(tan(x), x.tan()),
        )
    }

    proptest::proptest! {
        #[test]
        fn atan_within_one_ulp_of_the_library(
            x in -1.0e3f64..1.0e3,
            bits in 0u64..f64::INFINITY.to_bits(),
            negative: bool,
        ) {
            let y = if negative { -f64::from_bits(bits) } else { f64::from_bits(bits) };
            proptest::prop_assert!(atan_tan_errors(x).0 <= 1.0, "{x}");
            proptest::prop_assert!(atan_tan_errors(y).0 <= 1.0, "{y}");
        }

        #[test]
        fn tan_within_three_ulp_of_the_library(x in -10.0f64..10.0) {
            proptest::prop_assert!(atan_tan_errors(x).1 <= 3.0, "{x}");
        }
    }

    #[test]
    fn atan_at_range_edges_zeros_and_infinities() {
        // Both sides of every range boundary, and a sweep of the physics' slip angles.
        for edge in [0.4375f64, 0.6875, 1.1875, 2.4375] {
            for k in -4i64..=4 {
                let x = f64::from_bits(edge.to_bits().wrapping_add_signed(k));
                assert!(atan_tan_errors(x).0 <= 1.0, "{x}");
                assert!(atan_tan_errors(-x).0 <= 1.0, "{x}");
            }
        }
        let mut x = -3.0;
        while x < 3.0 {
            assert!(atan_tan_errors(x).0 <= 1.0, "{x}");
            x += 1.0e-5;
        }
        assert_eq!(atan_branchless(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(atan_branchless(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(atan_branchless(f64::INFINITY), std::f64::consts::FRAC_PI_2);
        assert_eq!(atan_branchless(f64::NEG_INFINITY), -std::f64::consts::FRAC_PI_2);
        assert!(atan_branchless(f64::NAN).is_nan());
        assert_eq!(tan(3.0e6), 3.0e6f64.tan());
        assert!(tan(f64::NAN).is_nan());
    }
}
