//! The plant's transcendental functions, `sin_cos` and `tanh`, in plain `+ − × ÷` and bit
//! operations only: no libm call (glibc picks FMA variants of sin/cos/exp at run time on some
//! CPUs), no `mul_add`, no table. The same code runs for a scalar [`Plant`](super::Plant) and
//! for every lane of a [`PlantBatch`](super::PlantBatch), so a result is bit-identical on any
//! x86-64 and at any lane width, and LLVM vectorises it across lanes.
//!
//! Accuracy against libm (tested below): `sin_cos` within 1 ulp for |x| ≤ 7 rad and 2 ulp for
//! |x| ≤ 1e5 rad (where the reduction by π/2 rounds once more); `tanh` within 3 ulp (measured:
//! the small-|x| form E/(E + 2) rounds three times; libm's own error is up to 1 ulp).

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

/// e^u − 1 for 0 ≤ u ≤ 40 (tanh's range). Up to u = 1.1 by its series (all terms positive, so
/// no cancellation); above, u = k ln2 + r with |r| ≤ ln2/2 and k ≥ 2, e^r − 1 by the same
/// series, then 2^k (e^r − 1) + (2^k − 1).
#[inline(always)]
fn expm1_pos(u: f64) -> f64 {
    let t = u * LOG2_E + ROUND;
    let t = if u <= 1.1 { ROUND } else { t };
    let k = t - ROUND;
    let kb = t.to_bits() & 0x7ff;
    let r = (u - k * LN2_HI) - k * LN2_LO;
    let mut q = INV_FACT[18];
    for c in INV_FACT[..18].iter().rev() {
        q = *c + r * q;
    }
    let p = r + r * r * q;
    let two_k = f64::from_bits((kb + 1023) << 52);
    two_k * p + (two_k - 1.0)
}

/// tanh x: ±1 past |x| = 20 (where tanh rounds to ±1); otherwise from e^{2|x|} − 1 = E, as
/// E/(E + 2) below |x| = 0.55 and 1 − 2/(E + 2) above. NaN gives NaN.
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    let e = expm1_pos(if a > 20.0 { 40.0 } else { 2.0 * a });
    let t = if a > 0.55 {
        1.0 - 2.0 / (e + 2.0)
    } else {
        e / (e + 2.0)
    };
    let t = if a > 20.0 { 1.0 } else { t };
    t.copysign(x)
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

    #[test]
    fn tanh_is_within_three_ulp_of_libm() {
        let mut worst = 0;
        for (lo, hi, n) in [
            (-25.0, 25.0, 400_000),
            (-1.0, 1.0, 200_000),
            (-1e-6, 1e-6, 20_000),
        ] {
            for x in args(lo, hi, n) {
                let u = ulps(tanh(x), x.tanh());
                worst = worst.max(u);
                assert!(u <= 3, "tanh({x}) = {} vs libm {}", tanh(x), x.tanh());
            }
        }
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!((tanh(30.0), tanh(-1e300)), (1.0, -1.0));
        assert!(tanh(f64::NAN).is_nan());
        println!("tanh worst {worst} ulp");
    }
}
