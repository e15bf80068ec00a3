//! The equations of motion of `dynamics.rs`, evaluated for `L` independent plants stepped in
//! lockstep (struct of arrays: one `[f64; L]` per quantity, so LLVM vectorises the arithmetic).
//! The scalar [`Plant`](super::Plant) is the one-lane case of this code, so a lane of a batch and
//! a scalar run of the same plant give bit-identical states. Pure: no allocation, no threads.
//!
//! Why not SIMD intrinsics (`wide::f64x4`) or libm: their sin/cos/exp round differently from
//! each other (and glibc picks an FMA variant on some CPUs), and the encoders' quantiser turns
//! an ulp into a count now and then, so a batched run, or a run on another node, would no longer
//! equal the scalar run. Here sin_cos and tanh are `crate::fmath`'s plain arithmetic, the same for
//! one lane or eight, vectorised with the rest; an AVX2 copy of the lane loop (for batches an
//! AVX-512F one, for a single lane an AVX-512F+VL one) is chosen at run time where the CPU has it
//! ([`LaneLoop`]).
//!
//! Cost per RK4 substep and lane: two `sin_cos` per controller sample (at its first substep's
//! start; every later substep and stage shifts them by the angle-sum identities and a short
//! series of the shift), eight tanh (the Coulomb
//! terms: ±1 when every lane's joints move faster than 20 v_s, otherwise a degree-7 polynomial
//! read from a table by |q̇/v_s|; see `fmath::tanh`),
//! four cofactor solves. A batch-wide
//! branch picks the cheapest form every lane allows, and each form gives each lane the bits the
//! per-lane rule gives it, so a lane's result never depends on its neighbours.

// Lane loops index several arrays by the same lane on purpose: that is what LLVM vectorises.
#![allow(clippy::needless_range_loop)]

use super::params::{Derived, PlantParams};
use crate::fmath::{sin_cos, tanh_poly, tanh_reduce, tanh_rows};

/// RK4 substeps per controller sample (spec §4: 10, i.e. h = 0.2 ms at 500 Hz).
pub const SUBSTEPS: usize = 10;

/// Lanes per batch used by the sweeps: eight f64, one AVX-512 register or two AVX2 ones (on
/// AVX2 eight lanes ran as fast as four; with AVX-512 a sweep is ≈ 28 % faster than eight AVX2
/// lanes, docs/performance.md).
pub const LANES: usize = 8;

/// Batches of at least this many lanes take the AVX-512 copy where the CPU has it.
const AVX512_MIN_LANES: usize = 4;

/// Generalised positions and velocities of `L` plants: `x[i][l]` is coordinate i (y, q1, q2)
/// of lane l [m, rad, rad]; `v[i][l]` its rate [m/s, rad/s, rad/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBatch<const L: usize> {
    /// Positions (y [m], q1 [rad], q2 [rad]) per lane.
    pub x: [[f64; L]; 3],
    /// Velocities (ẏ [m/s], q̇1 [rad/s], q̇2 [rad/s]) per lane.
    pub v: [[f64; L]; 3],
}

impl<const L: usize> Default for StateBatch<L> {
    fn default() -> Self {
        Self {
            x: [[0.0; L]; 3],
            v: [[0.0; L]; 3],
        }
    }
}

/// The derived constants of `L` plants, one array per constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantBatch<const L: usize> {
    m_yy: [f64; L],
    a1: [f64; L],
    a2: [f64; L],
    beta: [f64; L],
    a11: [f64; L],
    a12: [f64; L],
    a22: [f64; L],
    k_b: [f64; L],
    c_b: [f64; L],
    b_v: [[f64; L]; 2],
    tau_c: [[f64; L]; 2],
    /// 1 / v_s (the Coulomb smoothing rate), multiplied instead of divided each stage.
    inv_v_s: [f64; L],
}

type Lanes<const L: usize> = [f64; L];

/// Shifts up to this size [rad] use the series; larger ones (only far outside the divergence
/// limits) call `sin_cos` afresh. At 0.05 the series' remainder is below 1e-21.
const SMALL_SHIFT: f64 = 0.05;

/// Shifts up to this size [rad] (every shift of a run whose joints turn slower than 5 rad/s)
/// take the short series of [`tiny_sin_cosm1`].
const TINY_SHIFT: f64 = 1e-3;

/// (sin d, cos d − 1) by their Taylor series (|d| ≤ [`SMALL_SHIFT`]), multiplications only
/// (a constant divisor is a division: 16 of them per stage shift cost more than the rest).
#[inline(always)]
fn small_sin_cosm1(d: f64) -> (f64, f64) {
    const S: [f64; 4] = [-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5_040.0, 1.0 / 362_880.0];
    const C: [f64; 4] = [1.0 / 24.0, -1.0 / 720.0, 1.0 / 40_320.0, -1.0 / 3_628_800.0];
    let z = d * d;
    let z2 = z * z;
    let sin = d + d * (z * ((S[0] + S[1] * z) + (S[2] + S[3] * z) * z2));
    let cosm1 = -0.5 * z + z2 * ((C[0] + C[1] * z) + (C[2] + C[3] * z) * z2);
    (sin, cosm1)
}

/// The same for |d| ≤ [`TINY_SHIFT`], to d⁵ and d⁶: the next terms are below 2^−70 of the
/// values.
#[inline(always)]
fn tiny_sin_cosm1(d: f64) -> (f64, f64) {
    let z = d * d;
    let sin = d + d * (z * (-1.0 / 6.0 + z * (1.0 / 120.0)));
    let cosm1 = -0.5 * z + (z * z) * (1.0 / 24.0 + z * (-1.0 / 720.0));
    (sin, cosm1)
}

/// (sin d, cos d − 1) of one shift: the short series up to [`TINY_SHIFT`], else the long one.
/// Both are evaluated and one selected, so a loop over lanes of it vectorises.
#[inline(always)]
fn shift_sin_cosm1(d: f64) -> (f64, f64) {
    let short = tiny_sin_cosm1(d);
    let long = small_sin_cosm1(d);
    if d.abs() <= TINY_SHIFT { short } else { long }
}

/// The sines and cosines of q1 and q2 of every lane (q1 + q2 follows from the angle-sum
/// identities where it is used).
#[derive(Debug, Clone, Copy)]
struct Trig<const L: usize> {
    s1: Lanes<L>,
    c1: Lanes<L>,
    s2: Lanes<L>,
    c2: Lanes<L>,
}

impl<const L: usize> Trig<L> {
    /// From `sin_cos` at the positions `x`.
    #[inline(always)]
    fn new(x: &[Lanes<L>; 3]) -> Self {
        let mut t = Self {
            s1: [0.0; L],
            c1: [0.0; L],
            s2: [0.0; L],
            c2: [0.0; L],
        };
        for l in 0..L {
            (t.s1[l], t.c1[l]) = sin_cos(x[1][l]);
            (t.s2[l], t.c2[l]) = sin_cos(x[2][l]);
        }
        t
    }

    /// At the stage positions `x_stage` = x + f·dx, from these values at x: sin(q + d) =
    /// sin q + (sin q (cos d − 1) + cos q sin d), and likewise for cos, with d = f·dx.
    #[inline(always)]
    fn shifted(&self, x_stage: &[Lanes<L>; 3], dx: &[Lanes<L>; 3], f: f64) -> Self {
        let mut d = [[0.0; L]; 2];
        for l in 0..L {
            (d[0][l], d[1][l]) = (dx[1][l] * f, dx[2][l] * f);
        }
        self.shifted_by(x_stage, &d)
    }

    /// At `x_to`, from these values at `x_from` (the same plant some substeps earlier): the
    /// shifts are x_to − x_from, exact where the two angles are within a factor of two.
    #[inline(always)]
    fn moved(&self, x_from: &[Lanes<L>; 3], x_to: &[Lanes<L>; 3]) -> Self {
        let mut d = [[0.0; L]; 2];
        for l in 0..L {
            (d[0][l], d[1][l]) = (x_to[1][l] - x_from[1][l], x_to[2][l] - x_from[2][l]);
        }
        self.shifted_by(x_to, &d)
    }

    /// At `x_stage`, whose joint angles differ from these values' by the shifts `d`.
    #[inline(always)]
    fn shifted_by(&self, x_stage: &[Lanes<L>; 3], d: &[Lanes<L>; 2]) -> Self {
        let mut t = *self;
        let mut far = false;
        let mut tiny = true;
        for l in 0..L {
            far |= !(d[0][l].abs() <= SMALL_SHIFT && d[1][l].abs() <= SMALL_SHIFT);
            tiny &= d[0][l].abs() <= TINY_SHIFT && d[1][l].abs() <= TINY_SHIFT;
        }
        // Each lane gets `shift_sin_cosm1`'s bits; when every shift is tiny (the usual case)
        // only the short series runs.
        let (mut sd, mut cm) = ([[0.0; L]; 2], [[0.0; L]; 2]);
        for j in 0..2 {
            if tiny {
                for l in 0..L {
                    (sd[j][l], cm[j][l]) = tiny_sin_cosm1(d[j][l]);
                }
            } else {
                for l in 0..L {
                    (sd[j][l], cm[j][l]) = shift_sin_cosm1(d[j][l]);
                }
            }
        }
        for l in 0..L {
            let (sd1, cm1, sd2, cm2) = (sd[0][l], cm[0][l], sd[1][l], cm[1][l]);
            t.s1[l] = self.s1[l] + (self.s1[l] * cm1 + self.c1[l] * sd1);
            t.c1[l] = self.c1[l] + (self.c1[l] * cm1 - self.s1[l] * sd1);
            t.s2[l] = self.s2[l] + (self.s2[l] * cm2 + self.c2[l] * sd2);
            t.c2[l] = self.c2[l] + (self.c2[l] * cm2 - self.s2[l] * sd2);
        }
        if far {
            // Rare (a run far past its divergence limits, or non-finite): `sin_cos` afresh for those lanes.
            for l in 0..L {
                if !(d[0][l].abs() <= SMALL_SHIFT && d[1][l].abs() <= SMALL_SHIFT) {
                    (t.s1[l], t.c1[l]) = sin_cos(x_stage[1][l]);
                    (t.s2[l], t.c2[l]) = sin_cos(x_stage[2][l]);
                }
            }
        }
        t
    }
}

/// x + f·dx per lane (one RK4 stage shift).
#[inline(always)]
fn axpy<const L: usize>(x: &[Lanes<L>; 3], dx: &[Lanes<L>; 3], f: f64) -> [Lanes<L>; 3] {
    std::array::from_fn(|i| std::array::from_fn(|l| x[i][l] + dx[i][l] * f))
}

/// `fmath::tanh` of every value of `f` (both joints of every lane): the reduction and the
/// polynomial per lane as `tanh` does them, the coefficient rows fetched by [`rows`].
#[inline(always)]
fn tanh_lanes<const AVX2: bool, const L: usize>(f: &[Lanes<L>; 2]) -> [Lanes<L>; 2] {
    let mut out = [[0.0; L]; 2];
    for j in 0..2 {
        let mut u = [0.0; L];
        let mut k = [0usize; L];
        for l in 0..L {
            (u[l], k[l]) = tanh_reduce(f[j][l]);
        }
        let c = rows::<AVX2, L>(&k);
        for l in 0..L {
            out[j][l] = tanh_poly(f[j][l], u[l], |i| c[i][l]);
        }
    }
    out
}

/// Coefficient i of row k[l] at `[i][l]`. The AVX2 copy of a batch of 4·n lanes loads each row
/// (one 64-byte line) as two 32-byte vectors and transposes them four lanes at a time (fewer
/// instructions than loading the 32 values one by one); the same values either way.
#[inline(always)]
fn rows<const AVX2: bool, const L: usize>(k: &[usize; L]) -> [Lanes<L>; 8] {
    #[cfg(target_arch = "x86_64")]
    if AVX2 && L.is_multiple_of(4) {
        let mut c = [[0.0; L]; 8];
        for q in 0..L / 4 {
            // SAFETY: `AVX2` is true only below the `substeps_avx*` copies, which run where the
            // CPU has AVX2 (or AVX-512F, which implies it); the rows are 32-byte aligned and
            // `tanh_reduce` keeps k < TANH_ROWS.
            let cols = unsafe { rows4_avx2([k[4 * q], k[4 * q + 1], k[4 * q + 2], k[4 * q + 3]]) };
            for i in 0..8 {
                c[i][4 * q..4 * q + 4].copy_from_slice(&cols[i]);
            }
        }
        return c;
    }
    let t = tanh_rows();
    std::array::from_fn(|i| std::array::from_fn(|l| t[k[l]][i]))
}

/// Rows k[0..4] of the tanh table as 8 columns of four lanes (a 4 × 4 transpose per half).
///
/// # Safety
/// The CPU must have AVX; every k must index the table (< `fmath::TANH_ROWS`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn rows4_avx2(k: [usize; 4]) -> [[f64; 4]; 8] {
    use std::arch::x86_64::{
        _mm256_load_pd, _mm256_permute2f128_pd, _mm256_storeu_pd, _mm256_unpackhi_pd,
        _mm256_unpacklo_pd,
    };
    let t = tanh_rows();
    let mut out = [[0.0; 4]; 8];
    for g in 0..2 {
        // SAFETY: (the caller's) AVX, rows 64-byte aligned with 8 = 2 × 4 values each.
        unsafe {
            let ld = |l: usize| _mm256_load_pd(t[k[l]].as_ptr().add(4 * g));
            let (a, b, c, d) = (ld(0), ld(1), ld(2), ld(3));
            let t0 = _mm256_unpacklo_pd(a, b); // a0 b0 a2 b2
            let t1 = _mm256_unpackhi_pd(a, b); // a1 b1 a3 b3
            let t2 = _mm256_unpacklo_pd(c, d);
            let t3 = _mm256_unpackhi_pd(c, d);
            let cols = [
                _mm256_permute2f128_pd::<0x20>(t0, t2), // a0 b0 c0 d0
                _mm256_permute2f128_pd::<0x20>(t1, t3), // a1 b1 c1 d1
                _mm256_permute2f128_pd::<0x31>(t0, t2), // a2 b2 c2 d2
                _mm256_permute2f128_pd::<0x31>(t1, t3), // a3 b3 c3 d3
            ];
            for (i, col) in cols.into_iter().enumerate() {
                _mm256_storeu_pd(out[4 * g + i].as_mut_ptr(), col);
            }
        }
    }
    out
}

impl<const L: usize> PlantBatch<L> {
    /// The batch of the given plants; the caller validates each first.
    pub fn new(params: &[PlantParams; L]) -> Self {
        let d: [Derived; L] = std::array::from_fn(|l| Derived::of(&params[l]));
        let per = |f: fn(&Derived) -> f64| -> Lanes<L> { std::array::from_fn(|l| f(&d[l])) };
        let p = |f: fn(&PlantParams) -> f64| -> Lanes<L> { std::array::from_fn(|l| f(&params[l])) };
        Self {
            m_yy: per(|d| d.m_yy),
            a1: per(|d| d.a1),
            a2: per(|d| d.a2),
            beta: per(|d| d.beta),
            a11: per(|d| d.a11),
            a12: per(|d| d.a12),
            a22: per(|d| d.a22),
            k_b: p(|p| p.base_stiffness),
            c_b: p(|p| p.base_damping),
            b_v: [p(|p| p.viscous_friction[0]), p(|p| p.viscous_friction[1])],
            tau_c: [p(|p| p.coulomb_friction[0]), p(|p| p.coulomb_friction[1])],
            inv_v_s: p(|p| 1.0 / p.coulomb_smoothing),
        }
    }

    /// Generalised accelerations Ẍ = M⁻¹([0, τ] − h) of every lane (the equations at the top
    /// of `dynamics.rs`), with sines and cosines from `sin_cos`.
    #[inline(always)]
    pub fn acceleration(
        &self,
        x: &[Lanes<L>; 3],
        v: &[Lanes<L>; 3],
        tau: &[Lanes<L>; 2],
    ) -> [Lanes<L>; 3] {
        self.acceleration_at(&Trig::new(x), &self.coulomb::<false>(v), x, v, tau)
    }

    /// The Coulomb terms tanh(q̇_j / v_s) of both joints of every lane.
    #[inline(always)]
    fn coulomb<const AVX2: bool>(&self, v: &[Lanes<L>; 3]) -> [Lanes<L>; 2] {
        // The Coulomb tanh pair. Past |x| = 20 tanh is ±1 exactly, so when every lane is there
        // (a moving arm) no polynomial runs; otherwise every value takes tanh's one form (its
        // table row's polynomial, which also gives ±1 past 20). Either way each lane gets
        // `tanh`'s bits. Both joints in one loop: two independent chains to overlap.
        let mut f1 = [0.0; L];
        let mut f2 = [0.0; L];
        let mut saturated = true;
        for l in 0..L {
            f1[l] = v[1][l] * self.inv_v_s[l];
            f2[l] = v[2][l] * self.inv_v_s[l];
            saturated &= f1[l].abs() > 20.0 && f2[l].abs() > 20.0;
        }
        if saturated {
            for l in 0..L {
                f1[l] = 1.0f64.copysign(f1[l]);
                f2[l] = 1.0f64.copysign(f2[l]);
            }
        } else {
            [f1, f2] = tanh_lanes::<AVX2, L>(&[f1, f2]);
        }
        [f1, f2]
    }

    /// Ẍ with the sines and cosines `t` of q1, q2 given. Per lane: one tanh pair and a
    /// closed-form symmetric 3×3 solve (one division).
    #[inline(always)]
    fn acceleration_at(
        &self,
        t: &Trig<L>,
        f: &[Lanes<L>; 2],
        x: &[Lanes<L>; 3],
        v: &[Lanes<L>; 3],
        tau: &[Lanes<L>; 2],
    ) -> [Lanes<L>; 3] {
        let (s1, c1, s2, c2) = (&t.s1, &t.c1, &t.s2, &t.c2);
        let (f1, f2) = (&f[0], &f[1]);
        let mut out = [[0.0; L]; 3];
        for l in 0..L {
            let (yd, q1d, q2d) = (v[0][l], v[1][l], v[2][l]);
            let s12 = s1[l] * c2[l] + c1[l] * s2[l];
            let c12 = c1[l] * c2[l] - s1[l] * s2[l];
            let (a1, a2, beta) = (self.a1[l], self.a2[l], self.beta[l]);
            // M(q): m00 = M_yy and m22 = A22 are constant.
            let m00 = self.m_yy[l];
            let m01 = a1 * c1[l] + a2 * c12;
            let m02 = a2 * c12;
            let m11 = self.a11[l] + 2.0 * beta * c2[l];
            let m12 = self.a12[l] + beta * c2[l];
            let m22 = self.a22[l];
            // rhs = [0, τ] − h.
            let w12 = q1d + q2d;
            let hy = -a1 * s1[l] * q1d * q1d - a2 * s12 * w12 * w12
                + self.k_b[l] * x[0][l]
                + self.c_b[l] * yd;
            let h1 = -beta * s2[l] * (2.0 * q1d * q2d + q2d * q2d)
                + self.b_v[0][l] * q1d
                + self.tau_c[0][l] * f1[l];
            let h2 = beta * s2[l] * q1d * q1d + self.b_v[1][l] * q2d + self.tau_c[1][l] * f2[l];
            let (r0, r1, r2) = (-hy, tau[0][l] - h1, tau[1][l] - h2);
            // Symmetric 3×3 by cofactors (Cramer): M is SPD with κ < 100 on the workspace. A
            // singular M (only for non-finite q) gives non-finite accelerations, which the
            // closed loop reports as divergence.
            let c00 = m11 * m22 - m12 * m12;
            let c01 = m02 * m12 - m01 * m22;
            let c02 = m01 * m12 - m02 * m11;
            let c11 = m00 * m22 - m02 * m02;
            let c12 = m01 * m02 - m00 * m12;
            let c22 = m00 * m11 - m01 * m01;
            let inv_det = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02);
            out[0][l] = (c00 * r0 + c01 * r1 + c02 * r2) * inv_det;
            out[1][l] = (c01 * r0 + c11 * r1 + c12 * r2) * inv_det;
            out[2][l] = (c02 * r0 + c12 * r1 + c22 * r2) * inv_det;
        }
        out
    }

    /// One classical RK4 step of length `h` [s] of every lane, torques `tau[j][l]` [N m] held.
    /// The sines and cosines are [`sin_cos`]'s at the step's start; the three later stages, whose
    /// angles differ from it by at most h·|q̇| (≤ 0.02 rad inside the divergence limits), get
    /// theirs from the angle-sum identities and a Taylor series of the small shift. ([`step`]
    /// calls `sin_cos` once per sample: its later substeps start from the first one's values,
    /// moved by the same identities.)
    ///
    /// [`step`]: Self::step
    ///
    /// The copy of the lane loop [`LaneLoop::chosen`] names runs it (AVX-512F, AVX2 or SSE2);
    /// without FMA contraction, which Rust never does, their `+ − × ÷` round alike, so the
    /// result is the same bits.
    pub fn rk4(&self, s: &mut StateBatch<L>, tau: &[Lanes<L>; 2], h: f64) {
        self.substeps(s, tau, h, 1);
    }

    #[inline(always)]
    fn rk4_lanes<const AVX2: bool>(
        &self,
        s: &mut StateBatch<L>,
        t0: &Trig<L>,
        tau: &[Lanes<L>; 2],
        h: f64,
    ) {
        let (x, v) = (s.x, s.v);
        let k1v = self.acceleration_at(t0, &self.coulomb::<AVX2>(&v), &x, &v, tau);
        let k1x = v;
        let (x2, v2) = (axpy(&x, &k1x, 0.5 * h), axpy(&v, &k1v, 0.5 * h));
        let k2v = self.acceleration_at(
            &t0.shifted(&x2, &k1x, 0.5 * h),
            &self.coulomb::<AVX2>(&v2),
            &x2,
            &v2,
            tau,
        );
        let k2x = v2;
        let (x3, v3) = (axpy(&x, &k2x, 0.5 * h), axpy(&v, &k2v, 0.5 * h));
        let k3v = self.acceleration_at(
            &t0.shifted(&x3, &k2x, 0.5 * h),
            &self.coulomb::<AVX2>(&v3),
            &x3,
            &v3,
            tau,
        );
        let k3x = v3;
        let (x4, v4) = (axpy(&x, &k3x, h), axpy(&v, &k3v, h));
        let k4v = self.acceleration_at(
            &t0.shifted(&x4, &k3x, h),
            &self.coulomb::<AVX2>(&v4),
            &x4,
            &v4,
            tau,
        );
        let k4x = v4;
        let w = h / 6.0;
        for i in 0..3 {
            for l in 0..L {
                s.x[i][l] =
                    x[i][l] + (k1x[i][l] + 2.0 * k2x[i][l] + 2.0 * k3x[i][l] + k4x[i][l]) * w;
                s.v[i][l] =
                    v[i][l] + (k1v[i][l] + 2.0 * k2v[i][l] + 2.0 * k3v[i][l] + k4v[i][l]) * w;
            }
        }
    }

    /// Advances every lane one controller sample of `dt` [s] with zero-order-hold torques, in
    /// [`SUBSTEPS`] RK4 substeps.
    pub fn step(&self, s: &mut StateBatch<L>, tau: &[Lanes<L>; 2], dt: f64) {
        self.substeps(s, tau, dt / SUBSTEPS as f64, SUBSTEPS);
    }

    /// `n` RK4 steps of `h` [s] in the copy of the lane loop [`LaneLoop::chosen`] names: the same
    /// code compiled for each, the same `+ − × ÷` without contraction, so the same bits (the
    /// test below compares them). `sin_cos` runs once, at the first step's start; each later
    /// step's values are those moved by x − x₀ (exact where the angles are within a factor of
    /// two; within 1.2e-16 of `sin_cos`, `moved_trig_stays_within_two_ulp_of_sin_cos`) instead
    /// of a fresh pair.
    fn substeps(&self, s: &mut StateBatch<L>, tau: &[Lanes<L>; 2], h: f64, n: usize) {
        match LaneLoop::chosen(L) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `chosen` names this copy only where the CPU has AVX-512F.
            LaneLoop::Avx512 => unsafe { self.substeps_avx512(s, tau, h, n) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `chosen` names this copy only where the CPU has AVX-512F and VL.
            LaneLoop::Avx512Vl => unsafe { self.substeps_avx512vl(s, tau, h, n) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `chosen` names this copy only where the CPU has AVX2.
            LaneLoop::Avx2 => unsafe { self.substeps_avx2(s, tau, h, n) },
            _ => self.substeps_lanes::<false>(s, tau, h, n),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn substeps_avx512(&self, s: &mut StateBatch<L>, tau: &[Lanes<L>; 2], h: f64, n: usize) {
        self.substeps_lanes::<true>(s, tau, h, n);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl")]
    fn substeps_avx512vl(&self, s: &mut StateBatch<L>, tau: &[Lanes<L>; 2], h: f64, n: usize) {
        self.substeps_lanes::<true>(s, tau, h, n);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn substeps_avx2(&self, s: &mut StateBatch<L>, tau: &[Lanes<L>; 2], h: f64, n: usize) {
        self.substeps_lanes::<true>(s, tau, h, n);
    }

    /// The baseline x86-64 (SSE2) copy, whatever the CPU (`AVX2` false), and the body of the
    /// others (`AVX2` true: the tanh rows loaded as 32-byte vectors).
    #[inline(always)]
    fn substeps_lanes<const AVX2: bool>(
        &self,
        s: &mut StateBatch<L>,
        tau: &[Lanes<L>; 2],
        h: f64,
        n: usize,
    ) {
        let x0 = s.x;
        let t0 = Trig::new(&x0);
        for i in 0..n {
            let t = if i == 0 { t0 } else { t0.moved(&x0, &s.x) };
            self.rk4_lanes::<AVX2>(s, &t, tau, h);
        }
    }
}

/// Which compiled copy of the lane loop a batch of a given width runs on this CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaneLoop {
    /// AVX-512F: a batch of [`AVX512_MIN_LANES`] lanes or more, one 512-bit register per eight.
    Avx512,
    /// AVX-512F and VL for a narrower batch (a scalar run): scalar and 128-bit operations as in
    /// the AVX2 copy, but 32 vector registers instead of 16, so fewer of the RK4 stages' values
    /// are spilled to the stack (a single run 4–10 % faster, docs/performance.md).
    Avx512Vl,
    /// AVX2: four f64 per instruction instead of two; a single lane gains the three-operand
    /// VEX forms, which need no register copies.
    Avx2,
    /// The baseline x86-64 (SSE2) copy, or the portable one off x86-64.
    Baseline,
}

impl LaneLoop {
    /// The copy a batch of `lanes` lanes runs here (detected at run time; cached by std).
    pub fn chosen(lanes: usize) -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") {
                if lanes >= AVX512_MIN_LANES {
                    return Self::Avx512;
                }
                if has!("avx512vl") {
                    return Self::Avx512Vl;
                }
            }
            if has!("avx2") {
                return Self::Avx2;
            }
        }
        let _ = lanes;
        Self::Baseline
    }

    /// Its name, for the benchmarks' output.
    pub fn name(self) -> &'static str {
        match self {
            Self::Avx512 => "AVX-512F",
            Self::Avx512Vl => "AVX-512F+VL (scalar, 32 registers)",
            Self::Avx2 => "AVX2",
            Self::Baseline => "baseline (SSE2; portable off x86-64)",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A substep's sines and cosines, carried from the tick's start by the shift identities
    /// (`Trig::moved`), stay within 2 ulp of `sin_cos` at the new angles, over every shift a
    /// tick's substeps take (tiny, small and, past `SMALL_SHIFT`, afresh).
    #[test]
    fn moved_trig_stays_within_two_ulp_of_sin_cos() {
        let mut worst: f64 = 0.0;
        for i in 0..=600 {
            let q = -3.0 + 0.01 * i as f64 + 1e-3;
            for d in [
                1e-9, 1e-6, 3e-4, 9.9e-4, 1.1e-3, 0.004, 0.02, 0.049, 0.051, 0.3,
            ] {
                for d in [d, -d] {
                    let x0 = [[0.0], [q], [-0.7 * q]];
                    let x1 = [[0.0], [q + d], [-0.7 * q - 0.5 * d]];
                    let t = Trig::<1>::new(&x0).moved(&x0, &x1);
                    let e = Trig::<1>::new(&x1);
                    for (a, b) in [(t.s1, e.s1), (t.c1, e.c1), (t.s2, e.s2), (t.c2, e.c2)] {
                        worst = worst.max((a[0] - b[0]).abs());
                    }
                }
            }
        }
        assert!(worst <= 2.0 * f64::EPSILON, "worst {worst:e}");
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_and_avx512_lanes_give_the_baseline_bits() {
        const H: f64 = 0.002 / SUBSTEPS as f64;
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("SKIP: this CPU has no AVX2");
            return;
        }
        let params: [PlantParams; 8] = std::array::from_fn(|l| PlantParams {
            base_stiffness: 30.0 + 2.0 * l as f64,
            ..PlantParams::default().with_friction_scale(0.3 + 0.2 * l as f64)
        });
        let batch = PlantBatch::new(&params);
        let mut a = StateBatch::<8>::default();
        for l in 0..8 {
            let f = l as f64;
            a.x[1][l] = -2.0 + 0.6 * f;
            a.x[2][l] = 1.5 - 0.4 * f;
            a.v[1][l] = [0.0, 0.001, -0.3, 2.0, -9.0, 0.01, 30.0, -0.005][l];
            a.v[2][l] = [0.0, -0.002, 0.5, -1.0, 7.0, 0.0, -40.0, 0.2][l];
        }
        let mut b = a;
        let tau = [
            std::array::from_fn(|l| 0.3 - 0.1 * l as f64),
            std::array::from_fn(|l| -0.2 + 0.07 * l as f64),
        ];
        let avx512 = std::arch::is_x86_feature_detected!("avx512f");
        let mut c = a;
        for _ in 0..200 {
            batch.substeps_lanes::<false>(&mut a, &tau, H, SUBSTEPS);
            // SAFETY: AVX2 was detected at the top of the test.
            unsafe { batch.substeps_avx2(&mut b, &tau, H, SUBSTEPS) };
            if avx512 {
                // SAFETY: AVX-512F was detected just above.
                unsafe { batch.substeps_avx512(&mut c, &tau, H, SUBSTEPS) };
            }
        }
        for i in 0..3 {
            for l in 0..8 {
                assert_eq!(a.x[i][l].to_bits(), b.x[i][l].to_bits(), "x{i} lane {l}");
                assert_eq!(a.v[i][l].to_bits(), b.v[i][l].to_bits(), "v{i} lane {l}");
                if avx512 {
                    assert_eq!(
                        a.x[i][l].to_bits(),
                        c.x[i][l].to_bits(),
                        "AVX-512 x{i} lane {l}"
                    );
                    assert_eq!(
                        a.v[i][l].to_bits(),
                        c.v[i][l].to_bits(),
                        "AVX-512 v{i} lane {l}"
                    );
                }
            }
        }
        if !avx512 {
            eprintln!("this CPU has no AVX-512F: its copies were not compared");
        }
        // A scalar run (one lane) takes the AVX2 copy, or the AVX-512VL one: the same bits as
        // its SSE2 copy.
        let vl = avx512 && std::arch::is_x86_feature_detected!("avx512vl");
        for l in 0..8 {
            let one = PlantBatch::new(&[params[l]]);
            let start = |s: &StateBatch<8>| StateBatch::<1> {
                x: std::array::from_fn(|i| [s.x[i][l]]),
                v: std::array::from_fn(|i| [s.v[i][l]]),
            };
            let (mut p, mut q, mut r) = (start(&a), start(&a), start(&a));
            let tau1 = [[tau[0][l]], [tau[1][l]]];
            for _ in 0..200 {
                one.substeps_lanes::<false>(&mut p, &tau1, H, SUBSTEPS);
                // SAFETY: AVX2 was detected at the top of the test.
                unsafe { one.substeps_avx2(&mut q, &tau1, H, SUBSTEPS) };
                if vl {
                    // SAFETY: AVX-512F and VL were detected above.
                    unsafe { one.substeps_avx512vl(&mut r, &tau1, H, SUBSTEPS) };
                }
            }
            let bits = |s: &StateBatch<1>| {
                s.x.iter()
                    .chain(&s.v)
                    .map(|c| c[0].to_bits())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&p), bits(&q), "one lane, lane {l}'s plant");
            if vl {
                assert_eq!(bits(&p), bits(&r), "one lane AVX-512VL, lane {l}'s plant");
            }
        }
    }
}
