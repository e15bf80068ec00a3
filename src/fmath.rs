//! The transcendental functions every result depends on (`sin_cos`, `tan`, `atan2`, `acos`,
//! `exp`, `ln`, `tanh`), in plain `+ − × ÷`, `sqrt` (IEEE-exact) and bit operations only: no libm
//! call (glibc picks FMA variants of sin/cos/exp/atan at run time on some CPUs), no `mul_add`
//! (tanh reads its polynomial's coefficients from a constant table: loads are exact). A neutral module: `sim` (the plant, scalar and every lane of a batch) and
//! `control` (kinematics, gravity terms, filter design) call the same code, so a result is
//! bit-identical on any x86-64 and at any lane width, and LLVM vectorises it across lanes.
//!
//! Accuracy against libm (tested below): `sin_cos` within 1 ulp for |x| ≤ 7 rad and 2 ulp for
//! |x| ≤ 1e5 rad (where the reduction by π/2 rounds once more); `tanh` within 3 ulp (a table of
//! degree-7 polynomials, ≤ 1.26 ulp from the exact value; glibc's own error is up to 2.1 ulp);
//! `atan2` (fdlibm's reduction and kernel) within 1 ulp, `ln` within 1 ulp, `acos` and `exp`
//! within 2 ulp, `tan` within 3 ulp.

use std::f64::consts::{FRAC_2_PI, LOG2_E};

/// π/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_3): the first two have 33 significant
/// bits, so k·part is exact for |k| < 2^20.
const PIO2_1: f64 = 1.570_796_326_734_125_6;
const PIO2_2: f64 = 6.077_100_506_303_966e-11;
const PIO2_3: f64 = 2.022_266_248_711_166_5e-21;
/// 1.5·2^52: adding it rounds a float of magnitude < 2^51 to an integer, which then sits in
/// the low bits of the sum's representation.
const ROUND: f64 = 6_755_399_441_055_744.0;

// fdlibm's minimax kernels of sin and cos on [−π/4, π/4].
const S1: f64 = -1.666_666_666_666_663_2e-1;
const S2: f64 = 8.333_333_333_322_49e-3;
const S3: f64 = -1.984_126_982_985_795e-4;
const S4: f64 = 2.755_731_370_707_007e-6;
const S5: f64 = -2.505_076_025_340_686_3e-8;
const S6: f64 = 1.589_690_995_211_55e-10;
const C1: f64 = 4.166_666_666_666_66e-2;
const C2: f64 = -1.388_888_888_887_411e-3;
const C3: f64 = 2.480_158_728_947_673e-5;
const C4: f64 = -2.755_731_435_139_066_3e-7;
const C5: f64 = 2.087_572_321_298_175e-9;
const C6: f64 = -1.135_964_755_778_819_5e-11;

/// (sin x, cos x). Non-finite x gives NaN.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let t = x * FRAC_2_PI + ROUND;
    let k = t - ROUND;
    let n = t.to_bits();
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let z = r * r;
    let w = z * z;
    let ps = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let sin_r = r + z * r * (S1 + z * ps);
    let pc = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_m = 1.0 - hz;
    let cos_r = one_m + (((1.0 - one_m) - hz) + z * pc);
    // Quadrant n mod 4: odd quadrants swap sin and cos; the sign bits follow n.
    let swap = n & 1 != 0;
    let (a, b) = if swap { (cos_r, sin_r) } else { (sin_r, cos_r) };
    let sin_sign = (n & 2) << 62;
    let cos_sign = (n.wrapping_add(1) & 2) << 62;
    (
        f64::from_bits(a.to_bits() ^ sin_sign),
        f64::from_bits(b.to_bits() ^ cos_sign),
    )
}

/// ln 2 in two parts (fdlibm's ln2_hi, with 32 significant bits, and ln2_lo).
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;

/// Taylor coefficients 1/n! for n = 2…20 (the remainder past u^20 is below 2^−60 of e^u − 1
/// for 0 ≤ u ≤ 1.1, and smaller still for |r| ≤ ln2/2).
const INV_FACT: [f64; 19] = {
    let mut c = [0.0; 19];
    let mut f = 2.0;
    let mut i = 0;
    while i < 19 {
        c[i] = 1.0 / f;
        f *= (i + 3) as f64;
        i += 1;
    }
    c
};

/// tanh x from a table of polynomials, no division and no exponential: |x| (clamped to 20)
/// = k/32 + u with |u| ≤ 1/64 ([`tanh_reduce`]), then c0 + u·P(u) with row k's degree-7
/// polynomial ([`tanh_poly`]); row 0 is u·P(u), so tiny |x| keep their relative accuracy and
/// tanh(±0) = ±0. ≤ 1.26 ulp from the exact tanh on [0, 20] (`tanh_table.py` measures it; the
/// tests against libm), ±1 exactly above |x| = 19.0625 (tanh rounds to ±1 there), NaN gives
/// NaN. One form for every |x| (the Coulomb terms' whole range), about 25 operations: the
/// batches need no per-lane choice between forms.
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let (u, k) = tanh_reduce(x);
    let row = &TANH_TABLE.0[k];
    tanh_poly(x, u, |j| row[j])
}

mod tanh_table;
use tanh_table::TANH_TABLE;

/// Rows of the tanh table.
pub const TANH_ROWS: usize = 641;

/// The coefficient rows of [`tanh`], eight per row and the table aligned to 64 bytes, so that a
/// row is one 64-byte line (two 32-byte vector loads; the AVX2 lane batches load rows so).
#[repr(align(64))]
pub struct TanhTable(pub [[f64; 8]; TANH_ROWS]);

/// 1.5·2^47: adding it rounds a float of magnitude < 2^46 to a multiple of 1/32, which then
/// sits in the low bits of the sum's representation.
const ROUND_ROW: f64 = 211_106_232_532_992.0;

/// The first half of [`tanh`]: (u, k) with |x| (clamped to 20) = k/32 + u, |u| ≤ 1/64, and k
/// the row of [`tanh_rows`] to evaluate at u. NaN gives a NaN u (and the last row).
#[inline(always)]
pub fn tanh_reduce(x: f64) -> (f64, usize) {
    let a = x.abs();
    // NaN fails the comparison and stays NaN.
    let a = if a > 20.0 { 20.0 } else { a };
    let t = a + ROUND_ROW;
    let kr = t - ROUND_ROW;
    let k = (t.to_bits().wrapping_sub(ROUND_ROW.to_bits()) as usize).min(TANH_ROWS - 1);
    // Exact: kr is within a factor of two of a (Sterbenz), or zero.
    (a - kr, k)
}

/// The table of [`tanh`]'s polynomials (row k for |x| near k/32).
pub fn tanh_rows() -> &'static [[f64; 8]; TANH_ROWS] {
    &TANH_TABLE.0
}

/// The second half of [`tanh`]: row `c` evaluated at `u`, with the sign of `x`.
/// P(u) = c1 + c2 u + … + c7 u^6 by Estrin's scheme; c0 added last keeps the roundings at the
/// result's magnitude to two.
#[inline(always)]
pub fn tanh_poly(x: f64, u: f64, c: impl Fn(usize) -> f64) -> f64 {
    let u2 = u * u;
    let u4 = u2 * u2;
    let p0 = c(1) + c(2) * u;
    let p1 = c(3) + c(4) * u;
    let p2 = c(5) + c(6) * u;
    let p = (p0 + p1 * u2) + (p2 + c(7) * u2) * u4;
    (c(0) + u * p).copysign(x)
}

/// tan x = sin x / cos x (one more rounding than libm's kernel; used at design time only).
pub fn tan(x: f64) -> f64 {
    let (s, c) = sin_cos(x);
    s / c
}

/// e^x. Overflows to +∞ above 709.78, underflows to 0 below −745.2, NaN gives NaN.
pub fn exp(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    if x > 709.782_712_893_384 {
        return f64::INFINITY;
    }
    if x < -745.2 {
        return 0.0;
    }
    // x = k ln2 + r, |r| ≤ ln2/2; k·LN2_HI is exact for |k| < 2^21.
    let t = x * LOG2_E + ROUND;
    let k = t - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut q = INV_FACT[18];
    for c in INV_FACT[..18].iter().rev() {
        q = *c + r * q;
    }
    let er = 1.0 + (r + r * r * q);
    // 2^k in two factors so that k down to −1075 (subnormal results) stays representable.
    let k = k as i64;
    let k1 = k / 2;
    let k2 = k - k1;
    let pow2 = |j: i64| f64::from_bits(((j + 1023) as u64) << 52);
    er * pow2(k1) * pow2(k2)
}

/// fdlibm's log kernel coefficients Lg1…Lg7 (log(1+f) = f − f²/2 + s(f²/2 + R(s²))).
const LG: [f64; 7] = [
    6.666_666_666_666_735e-1,
    3.999_999_999_940_942e-1,
    2.857_142_874_366_239e-1,
    2.222_219_843_214_978_4e-1,
    1.818_357_216_161_805e-1,
    1.531_383_769_920_937_3e-1,
    1.479_819_860_511_658_6e-1,
];

/// ln x (fdlibm's reduction x = 2^k (1 + f), √2/2 < 1 + f < √2): −∞ at 0, NaN below 0 or for
/// NaN, +∞ at +∞; subnormal x is scaled by 2^54 first.
pub fn ln(x: f64) -> f64 {
    if x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return f64::NEG_INFINITY;
    }
    if x.is_infinite() {
        return x;
    }
    let (x, k0) = if x < f64::MIN_POSITIVE {
        (x * 18_014_398_509_481_984.0, -54) // 2^54
    } else {
        (x, 0)
    };
    // Shift the high word so that the mantissa lands in [√2/2, √2).
    let bits = x.to_bits();
    let hx = (bits >> 32) as i64 + (0x3ff0_0000 - 0x3fe6_a09e);
    let k = k0 + (hx >> 20) - 0x3ff;
    let hx = (hx & 0x000f_ffff) + 0x3fe6_a09e;
    let m = f64::from_bits(((hx as u64) << 32) | (bits & 0xffff_ffff));
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG[1] + w * (LG[3] + w * LG[5]));
    let t2 = z * (LG[0] + w * (LG[2] + w * (LG[4] + w * LG[6])));
    let r = t2 + t1;
    let dk = k as f64;
    s * (hfsq + r) + dk * LN2_LO - hfsq + f + dk * LN2_HI
}

/// fdlibm's atan breakpoints: atan(0.5), atan(1), atan(1.5), atan(∞), high and low parts.
const ATAN_HI: [f64; 4] = [
    4.636_476_090_008_061e-1,
    std::f64::consts::FRAC_PI_4,
    9.827_937_232_473_29e-1,
    std::f64::consts::FRAC_PI_2,
];
const ATAN_LO: [f64; 4] = [
    2.269_877_745_296_168_7e-17,
    3.061_616_997_868_383e-17,
    1.390_331_103_123_099_8e-17,
    6.123_233_995_736_766e-17,
];
/// fdlibm's atan kernel: atan(x) ≈ x − x·(z·(T0 + …)), z = x², on |x| ≤ 7/16.
const AT: [f64; 11] = [
    3.333_333_333_333_293e-1,
    -1.999_999_999_987_648_3e-1,
    1.428_571_427_250_346_6e-1,
    -1.111_111_040_546_235_6e-1,
    9.090_887_133_436_507e-2,
    -7.691_876_205_044_83e-2,
    6.661_073_137_387_531e-2,
    -5.833_570_133_790_573_5e-2,
    4.976_877_994_615_932_4e-2,
    -3.653_157_274_421_691_6e-2,
    1.628_582_011_536_578_2e-2,
];

/// atan x for finite or infinite x (fdlibm's reduction to |x| ≤ 7/16 about 0.5, 1, 1.5, ∞).
fn atan(x: f64) -> f64 {
    let a = x.abs();
    if a.is_nan() {
        return x;
    }
    if a >= 7.378_697_629_483_821e19 {
        // |x| ≥ 2^66: atan x rounds to ±π/2.
        return (ATAN_HI[3] + ATAN_LO[3]).copysign(x);
    }
    let (id, u) = if a < 0.4375 {
        if a < 7.450_580_596_923_828e-9 {
            return x; // |x| < 2^−27: atan x rounds to x.
        }
        (None, x)
    } else if a < 0.6875 {
        (Some(0), (2.0 * a - 1.0) / (2.0 + a))
    } else if a < 1.1875 {
        (Some(1), (a - 1.0) / (a + 1.0))
    } else if a < 2.4375 {
        (Some(2), (a - 1.5) / (1.0 + 1.5 * a))
    } else {
        (Some(3), -1.0 / a)
    };
    let z = u * u;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    match id {
        None => u - u * (s1 + s2),
        Some(i) => (ATAN_HI[i] - ((u * (s1 + s2) - ATAN_LO[i]) - u)).copysign(x),
    }
}

/// π, and the low part of π (π − PI_HI) that atan2's quadrant shifts add back.
const PI_HI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.224_646_799_147_353_2e-16;

/// atan2(y, x) in (−π, π], with fdlibm's (and IEEE 754's) signed zeros and infinities.
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    if x.is_nan() || y.is_nan() {
        return x + y;
    }
    if x == 1.0 {
        return atan(y);
    }
    let y_neg = y.is_sign_negative();
    let x_neg = x.is_sign_negative();
    if y == 0.0 {
        return match x_neg {
            false => y,
            true => PI_HI.copysign(y),
        };
    }
    if x == 0.0 {
        return FRAC_PI_2.copysign(y);
    }
    if x.is_infinite() {
        let z = match (y.is_infinite(), x_neg) {
            (true, false) => FRAC_PI_4,
            (true, true) => 3.0 * FRAC_PI_4,
            (false, false) => 0.0,
            (false, true) => PI_HI,
        };
        return z.copysign(y);
    }
    if y.is_infinite() {
        return FRAC_PI_2.copysign(y);
    }
    let exp_of = |v: f64| ((v.to_bits() >> 52) & 0x7ff) as i64;
    let k = exp_of(y) - exp_of(x);
    let z = if k > 60 {
        FRAC_PI_2 + 0.5 * PI_LO
    } else if x_neg && k < -60 {
        0.0
    } else {
        atan((y / x).abs())
    };
    match (y_neg, x_neg) {
        (false, false) => z,
        (true, false) => -z,
        (false, true) => PI_HI - (z - PI_LO),
        (true, true) => (z - PI_LO) - PI_HI,
    }
}

/// acos x for −1 ≤ x ≤ 1 (NaN outside): atan2(√((1 − x)(1 + x)), x).
pub fn acos(x: f64) -> f64 {
    atan2(((1.0 - x) * (1.0 + x)).sqrt(), x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in ulps between two finite floats of the same sign region.
    fn ulps(a: f64, b: f64) -> u64 {
        let key = |x: f64| {
            let i = x.to_bits() as i64;
            if i < 0 { i64::MIN - i } else { i }
        };
        key(a).abs_diff(key(b))
    }

    /// A deterministic spread of arguments: a fine grid plus pseudo-random points.
    fn args(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        (0..n).map(move |i| {
            if i % 2 == 0 {
                lo + (hi - lo) * i as f64 / n as f64
            } else {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                lo + (hi - lo) * (s >> 11) as f64 / (1u64 << 53) as f64
            }
        })
    }

    #[test]
    fn sin_cos_is_within_one_ulp_of_libm_on_the_workspace() {
        for (lo, hi, n, bound) in [
            (-7.0, 7.0, 400_000, 1),
            (-1e-3, 1e-3, 20_000, 1),
            (-1e5, 1e5, 200_000, 2),
        ] {
            let mut worst = (0, 0);
            for x in args(lo, hi, n) {
                let (s, c) = sin_cos(x);
                let (ls, lc) = x.sin_cos();
                // Near a zero of sin or cos, compare against the absolute scale instead.
                let us = if ls.abs() < 1e-8 { 0 } else { ulps(s, ls) };
                let uc = if lc.abs() < 1e-8 { 0 } else { ulps(c, lc) };
                assert!(
                    (s - ls).abs() <= 1e-15 && (c - lc).abs() <= 1e-15,
                    "x = {x}: ({s}, {c}) vs libm ({ls}, {lc})"
                );
                worst = (worst.0.max(us), worst.1.max(uc));
            }
            assert!(
                worst.0 <= bound && worst.1 <= bound,
                "[{lo}, {hi}]: worst ulps (sin, cos) {worst:?}"
            );
        }
        let (s, c) = sin_cos(0.0);
        assert_eq!((s.to_bits(), c), (0, 1.0));
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
    }

    /// Against libm within 3 ulp: ours is ≤ 1.26 ulp from the exact tanh (`tanh_table.py`
    /// measures it against mpmath), but glibc's tanh is itself up to 2 ulp off (2.12 ulp at
    /// x = 0.233905, 1.79 at 0.548109, where ours is 0.88 and 1.21), so the two differ by 3.
    #[test]
    fn tanh_is_within_three_ulp_of_libm() {
        let mut worst = 0;
        for (lo, hi, n) in [
            (-25.0, 25.0, 400_000),
            (-1.0, 1.0, 200_000),
            (-1e-6, 1e-6, 20_000),
            (-1e-300, 1e-300, 2_000),
        ] {
            for x in args(lo, hi, n) {
                let u = ulps(tanh(x), x.tanh());
                worst = worst.max(u);
                assert!(u <= 3, "tanh({x}) = {} vs libm {}", tanh(x), x.tanh());
            }
        }
        // The edges between the table's rows (|x| = (2k + 1)/64) and their neighbours.
        for k in 0..TANH_ROWS {
            let x = (2 * k + 1) as f64 / 64.0;
            for x in [x.next_down(), x, x.next_up()] {
                for x in [x, -x] {
                    let u = ulps(tanh(x), x.tanh());
                    worst = worst.max(u);
                    assert!(u <= 3, "tanh({x}) = {} vs libm {}", tanh(x), x.tanh());
                }
            }
        }
        // Where tanh rounds to ±1 the table gives exactly ±1.
        for x in [
            19.0625f64.next_up(),
            19.5,
            20.0,
            20.0f64.next_up(),
            700.0,
            f64::INFINITY,
        ] {
            assert_eq!((tanh(x), tanh(-x)), (1.0, -1.0), "tanh(±{x})");
        }
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!((tanh(30.0), tanh(-1e300)), (1.0, -1.0));
        assert!(tanh(f64::NAN).is_nan());
        println!("tanh worst {worst} ulp");
    }

    /// The worst ulp distance of `f` from libm's `g` over `xs`, asserting `bound`.
    fn worst_ulps(
        name: &str,
        xs: impl Iterator<Item = f64>,
        f: impl Fn(f64) -> f64,
        g: impl Fn(f64) -> f64,
        bound: u64,
    ) -> u64 {
        let mut worst = 0;
        for x in xs {
            let (a, b) = (f(x), g(x));
            let u = if a == b { 0 } else { ulps(a, b) };
            assert!(u <= bound, "{name}({x}) = {a:e} vs libm {b:e}: {u} ulp");
            worst = worst.max(u);
        }
        println!("{name} worst {worst} ulp");
        worst
    }

    #[test]
    fn atan2_is_within_one_ulp_of_libm() {
        // Every quadrant, ratios from 1e−20 to 1e20, and the kinematics' working range.
        let mut s: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..400_000 {
            let (a, b) = (next(), next());
            let y = (a - 0.5) * 10f64.powf(40.0 * next() - 20.0);
            let x = (b - 0.5) * 10f64.powf(4.0 * next() - 2.0);
            let (z, l) = (atan2(y, x), y.atan2(x));
            assert!(ulps(z, l) <= 1, "atan2({y}, {x}) = {z} vs libm {l}");
        }
        for (lo, hi) in [(-3.0, 3.0), (-1e-3, 1e-3)] {
            worst_ulps(
                "atan",
                args(lo, hi, 100_000),
                |x| atan2(x, 1.0),
                |x| x.atan(),
                1,
            );
            worst_ulps(
                "atan2(1,x)",
                args(lo, hi, 100_000),
                |x| atan2(1.0, x),
                |x| 1f64.atan2(x),
                1,
            );
        }
        let inf = f64::INFINITY;
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (1.0, 0.0),
            (-1.0, -0.0),
            (inf, inf),
            (-inf, inf),
            (inf, -inf),
            (-inf, -inf),
            (1.0, inf),
            (-1.0, inf),
            (1.0, -inf),
            (-1.0, -inf),
            (inf, 1.0),
            (-inf, -1.0),
            (1e300, 1e-300),
            (1e-300, -1e300),
            (-1e-300, -1e300),
        ] {
            assert_eq!(
                atan2(y, x).to_bits(),
                y.atan2(x).to_bits(),
                "atan2({y}, {x})"
            );
        }
        assert!(atan2(f64::NAN, 1.0).is_nan() && atan2(1.0, f64::NAN).is_nan());
    }

    #[test]
    fn acos_exp_tan_are_within_a_few_ulp_of_libm() {
        worst_ulps("acos", args(-1.0, 1.0, 400_000), acos, |x| x.acos(), 2);
        worst_ulps("acos", args(0.999_999, 1.0, 100_000), acos, |x| x.acos(), 2);
        assert_eq!((acos(1.0), acos(-1.0)), (0.0, std::f64::consts::PI));
        assert!(acos(1.5).is_nan());
        worst_ulps("exp", args(-40.0, 40.0, 400_000), exp, |x| x.exp(), 2);
        worst_ulps("exp", args(-745.0, 709.7, 200_000), exp, |x| x.exp(), 2);
        assert_eq!(
            (exp(0.0), exp(1000.0), exp(-1000.0)),
            (1.0, f64::INFINITY, 0.0)
        );
        assert!(exp(f64::NAN).is_nan());
        worst_ulps("tan", args(-1.5, 1.5, 400_000), tan, |x| x.tan(), 3);
        worst_ulps("tanh", args(-0.25, 0.25, 400_000), tanh, |x| x.tanh(), 3);
        worst_ulps("ln", args(1e-6, 10.0, 400_000), ln, |x| x.ln(), 1);
        worst_ulps("ln", args(0.9, 1.1, 200_000), ln, |x| x.ln(), 1);
        worst_ulps("ln", args(1.0, 1e300, 200_000), ln, |x| x.ln(), 1);
        worst_ulps("ln", args(1e-310, 1e-300, 10_000), ln, |x| x.ln(), 1);
        assert_eq!(
            (ln(1.0), ln(0.0), ln(f64::INFINITY)),
            (0.0, f64::NEG_INFINITY, f64::INFINITY)
        );
        assert!(ln(-1.0).is_nan() && ln(f64::NAN).is_nan());
    }
}
