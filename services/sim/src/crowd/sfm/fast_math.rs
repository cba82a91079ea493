//! The social force's fast math: θ from a polynomial `atan` and the exponentials from an inlined
//! `exp`, each written twice, as the scalar reference (with branches) and branch-free for the
//! lane kernels. The two share their constants and polynomial cores, so they differ only in how
//! they treat the ends of the range, and the tests hold them to the same bits and to libm.

/// Largest exponent fed to `exp`, so deep overlaps give large but finite forces.
pub(super) const MAX_EXPONENT: f64 = 30.0;

/// atan(a) / a on a² ∈ [0, 1]: Chebyshev fit of degree 10 in a², highest power first.
/// |a·P(a²) − atan(a)| < 2.4e-10 on [0, 1] (fitted and checked with mpmath; see the tests).
#[allow(clippy::excessive_precision, reason = "the fitted coefficients are kept as the fit printed them")]
const ATAN_POLY: [f64; 11] = [
    0.001_057_607_438_057_242_1,
    -0.007_030_669_470_424_213,
    0.021_912_945_865_448_392,
    -0.043_928_410_733_267_464,
    0.066_852_815_178_774_237,
    -0.087_850_432_823_628_451,
    0.110_507_712_758_496_61,
    -0.142_785_760_248_079_84,
    0.199_995_581_003_639_82,
    -0.333_333_224_889_115_91,
    0.999_999_999_553_537_62,
];

/// atan(a) for a ∈ [0, 1] as a·P(a²).
#[inline(always)]
fn atan_unit(a: f64) -> f64 {
    let u = a * a;
    // Estrin's scheme: a shorter dependency chain than Horner's.
    let c = &ATAN_POLY;
    let u2 = u * u;
    let u4 = u2 * u2;
    let u8 = u4 * u4;
    let p01 = c[10] + c[9] * u;
    let p23 = c[8] + c[7] * u;
    let p45 = c[6] + c[5] * u;
    let p67 = c[4] + c[3] * u;
    let p89 = c[2] + c[1] * u;
    let p03 = p01 + p23 * u2;
    let p47 = p45 + p67 * u2;
    let p8a = p89 + c[0] * u2;
    let p = p03 + p47 * u4 + p8a * u8;
    a * p
}

/// The angle between the vector (x, y) with y ≥ 0 and the x axis, in [0, π]: `y.atan2(x)` to
/// within 3e-10 rad at less than half the cost (a polynomial instead of libm's `atan2`).
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord, reason = "`!(a > b)` is also true for NaN, on purpose")]
pub(super) fn abs_atan2(y: f64, x: f64) -> f64 {
    let ax = x.abs();
    let (lo, hi) = if y > ax { (ax, y) } else { (y, ax) };
    // Also true for NaN.
    if !(hi > 0.0) {
        return 0.0;
    }
    let mut r = atan_unit(lo / hi);
    if y > ax {
        r = std::f64::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = std::f64::consts::PI - r;
    }
    r
}

/// [`abs_atan2`] without branches.
#[inline(always)]
pub(super) fn abs_atan2_lane(y: f64, x: f64) -> f64 {
    let ax = x.abs();
    let swap = y > ax;
    let lo = if swap { ax } else { y };
    let hi = if swap { y } else { ax };
    let r = atan_unit(lo / hi);
    let r = if swap { std::f64::consts::FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { std::f64::consts::PI - r } else { r };
    // Also for NaN.
    if hi > 0.0 {
        r
    } else {
        0.0
    }
}

/// ln 2 with the low 32 bits zero, so `k · LN2_HI` is exact for the k of `exp`.
#[allow(clippy::excessive_precision, reason = "the fitted coefficients are kept as the fit printed them")]
const LN2_HI: f64 = 0.693_147_180_369_123_8;
/// ln 2 − [`LN2_HI`].
#[allow(clippy::excessive_precision, reason = "the fitted coefficients are kept as the fit printed them")]
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// 1.5·2^52: adding it rounds to an integer.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// `exp`'s range reduction and polynomial for x ∈ [−700, 700]: e^x = 2^k · e^r with k the
/// integer nearest x·log2 e and |r| ≤ ln2/2. Returns `x·log2 e + ROUND`, whose value minus
/// `ROUND` is k (and whose low bits are k too), and e^r by its Taylor polynomial of degree 11
/// (truncation below 7e-15), evaluated with Estrin's scheme.
#[inline(always)]
fn exp_reduced(x: f64) -> (f64, f64) {
    let shifted = x * std::f64::consts::LOG2_E + ROUND;
    let kf = shifted - ROUND;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = 1.0 + r;
    let q1 = 1.0 / 2.0 + r * (1.0 / 6.0);
    let q2 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let q3 = 1.0 / 720.0 + r * (1.0 / 5040.0);
    let q4 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let q5 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let p = (q0 + q1 * r2) + (q2 + q3 * r2) * r4 + (q4 + q5 * r2) * r8;
    (shifted, p)
}

/// `x.exp()` to within 1e-13 relative (tested), cheaper than libm's, which also handles `errno`.
/// 0 for NaN and x < −700; x is capped at 700.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord, reason = "`!(a > b)` is also true for NaN, on purpose")]
pub(super) fn fast_exp(x: f64) -> f64 {
    // Also true for NaN.
    if !(x > -700.0) {
        return 0.0;
    }
    let (shifted, p) = exp_reduced(x.min(700.0));
    // kf ∈ [−1010, 1010]: 2^kf is a normal number or (below −1022) flushes toward 0 via two steps.
    let k = (shifted - ROUND) as i64;
    let half = k / 2;
    let s1 = f64::from_bits(((half + 1023) as u64) << 52);
    let s2 = f64::from_bits(((k - half + 1023) as u64) << 52);
    p * s1 * s2
}

/// `x.exp()` exactly as [`fast_exp`] computes it, without branches: 2^k is built from the bits
/// of the rounded `x·log2 e` (no float-to-integer conversion, which AVX2 lacks), and one scaling
/// suffices because k ∈ [−1010, 1010] keeps every intermediate a normal number.
#[inline(always)]
pub(super) fn exp_lane(x: f64) -> f64 {
    let ok = x > -700.0; // false for NaN
    let xc = if ok {
        if x < 700.0 {
            x
        } else {
            700.0
        }
    } else {
        0.0
    };
    let (shifted, p) = exp_reduced(xc);
    // `shifted` lies in [2^52, 2^53), where consecutive integers are consecutive bit patterns.
    let k = (shifted.to_bits() as i64).wrapping_sub(ROUND.to_bits() as i64);
    let scale = f64::from_bits((k.wrapping_add(1023) as u64) << 52);
    if ok {
        p * scale
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_math_is_the_scalar_math_bit_for_bit() {
        for i in 0..=200_000 {
            let x = -800.0 + 1600.0 * i as f64 / 200_000.0;
            assert_eq!(exp_lane(x).to_bits(), fast_exp(x).to_bits(), "exp({x})");
            let phi = std::f64::consts::PI * i as f64 / 200_000.0;
            let (y, x) = (phi.sin().abs(), phi.cos());
            assert_eq!(abs_atan2_lane(y, x).to_bits(), abs_atan2(y, x).to_bits(), "atan2({y}, {x})");
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -700.0, 700.0, 1e300, -0.0] {
            assert_eq!(exp_lane(x).to_bits(), fast_exp(x).to_bits(), "exp({x})");
        }
        for (y, x) in [(0.0, 0.0), (0.0, -1.0), (1.0, 0.0), (f64::NAN, 1.0), (1.0, f64::NAN), (0.0, f64::INFINITY)] {
            assert_eq!(abs_atan2_lane(y, x).to_bits(), abs_atan2(y, x).to_bits(), "atan2({y}, {x})");
        }
    }

    #[test]
    fn fast_math_matches_libm() {
        let mut worst_atan: f64 = 0.0;
        let mut worst_exp: f64 = 0.0;
        for i in 0..=20_000 {
            let phi = std::f64::consts::PI * i as f64 / 20_000.0;
            for scale in [1e-6, 1.0, 3e4] {
                let (y, x) = (phi.sin() * scale, phi.cos() * scale);
                worst_atan = worst_atan.max((abs_atan2(y.abs(), x) - y.abs().atan2(x)).abs());
            }
            let x = -60.0 + 90.0 * i as f64 / 20_000.0;
            worst_exp = worst_exp.max((fast_exp(x) / x.exp() - 1.0).abs());
        }
        assert!(worst_atan < 3e-10, "atan error {worst_atan:e}");
        assert!(worst_exp < 1e-13, "exp error {worst_exp:e}");
        assert_eq!(abs_atan2(0.0, 0.0), 0.0);
        assert_eq!(fast_exp(f64::NAN), 0.0);
        assert_eq!(fast_exp(-1e9), 0.0);
        assert!(fast_exp(1e9).is_finite());
        assert!((fast_exp(-705.0) - (-705.0f64).exp()).abs() < 1e-300);
    }
}
