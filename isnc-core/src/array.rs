//! Uniform planar array (UPA) steering vectors, eq. UPASteeringVector:
//!
//! a(theta, phi) = [e^{-j pi i u}]_{i < M_x}  (x)  [e^{-j pi j v}]_{j < M_y},
//! u = cos(phi) sin(theta), v = cos(phi) cos(theta),
//!
//! for half-wavelength spacing d = lambda_c / 2 (so 2 pi d / lambda_c = pi). The direction cosines
//! are read off the direction vector dq = q_to - q_from: u = dx / |dq|, v = dy / |dq|
//! (docs/design.md §3): no arcsin, so no left-right ambiguity enters the model. Element (i, j) is
//! stored at i M_y + j.
//!
//! Cost: one sincos per axis, then a phase recursion (complex multiplications), never per-element
//! trigonometry; in `f32` the sincos is a short polynomial (`phase_sincos`), not libm's.

use crate::params::{M_TX, TX_COLS, TX_ROWS};
use crate::{Error, Real, K_MAX};
use nalgebra::{SVector, Vector3};
use num_complex::Complex;

/// A transmit steering vector or any vector in the I-UAV's transmit space C^{M_b^t}.
pub type Steering<T> = SVector<Complex<T>, M_TX>;

/// Distances below this (m) have no direction: [`Error::DegenerateGeometry`].
pub const MIN_DISTANCE_M: f64 = 1e-6;

/// Direction cosines (u, v) = (dx, dy) / |dq| of the direction `dq`, and |dq|.
pub fn direction_cosines<T: Real>(dq: &Vector3<T>) -> Result<(T, T, T), Error> {
    let d = dq.norm_squared().root();
    crate::finite(d, "direction vector")?;
    if d < T::lit(MIN_DISTANCE_M) {
        return Err(Error::DegenerateGeometry);
    }
    Ok((dq.x / d, dq.y / d, d))
}

/// e^{-j pi c} for a direction cosine c in [-1, 1].
#[inline]
fn phasor<T: Real>(c: T) -> Complex<T> {
    let (s, co) = sincos(-T::pi() * c);
    Complex::new(co, s)
}

#[inline]
fn sincos<T: Real>(x: T) -> (T, T) {
    x.phase_sin_cos()
}

/// sin and cos of a steering phase x in single precision (the firmware's arithmetic), without
/// libm's `sinf`/`cosf` (they compute in `f64`, software on the Cortex-M4F: ~2 300 instructions a
/// pair against ~60 here). For |x| <= 2.5 pi (the phases are in [-pi, pi]) the quadrant
/// k = round(2 x / pi) in [-5, 5] is found by comparisons and r = x - k pi/2 with pi/2 in two
/// parts (k C1 is exact for |k| <= 8, C1 having 24 significant bits; C2 = pi/2 - C1), so
/// |r| <= pi/4 (1 + eps); then the Taylor series sin r = r - r^3/3! + ... - r^11/11! and
/// cos r = 1 - r^2/2! + ... + r^12/12!, whose truncation error at |r| = pi/4 (< 1e-11 and 2e-12) is far
/// below the f32 rounding (6e-8), and the quadrant's symmetry. Larger |x| use `sin_cos`.
/// The error is a few f32 ulp (the tests bound it against `f64`).
pub(crate) fn phase_sincos<T: Real>(x: T) -> (T, T) {
    const HALF_PI: f64 = core::f64::consts::FRAC_PI_2;
    if !x.is_finite() || x.abs() > T::lit(5.0 * HALF_PI) {
        return x.sin_cos();
    }
    let c1 = T::lit(HALF_PI);
    let c2 = T::lit(HALF_PI - c1.to_f64());
    // k = round(x / (pi/2)) by comparisons (|k| <= 5).
    let q = x * T::lit(1.0 / HALF_PI);
    let mut k = 0i32;
    let mut kf = T::zero();
    while k < 5 && q >= kf + T::lit(0.5) {
        k += 1;
        kf += T::one();
    }
    while k > -5 && q < kf - T::lit(0.5) {
        k -= 1;
        kf -= T::one();
    }
    let r = (x - kf * c1) - kf * c2;
    let r2 = r * r;
    // Horner: sin r = r (1 - r^2/6 (1 - r^2/20 (1 - r^2/42 (1 - r^2/72 (1 - r^2/110)))))
    let mut sp = T::one() - r2 * T::lit(1.0 / 110.0);
    sp = T::one() - r2 * T::lit(1.0 / 72.0) * sp;
    sp = T::one() - r2 * T::lit(1.0 / 42.0) * sp;
    sp = T::one() - r2 * T::lit(1.0 / 20.0) * sp;
    sp = T::one() - r2 * T::lit(1.0 / 6.0) * sp;
    let sin_r = r * sp;
    // cos r = 1 - r^2/2 (1 - r^2/12 (1 - r^2/30 (1 - r^2/56 (1 - r^2/90 (1 - r^2/132)))))
    let mut cp = T::one() - r2 * T::lit(1.0 / 132.0);
    cp = T::one() - r2 * T::lit(1.0 / 90.0) * cp;
    cp = T::one() - r2 * T::lit(1.0 / 56.0) * cp;
    cp = T::one() - r2 * T::lit(1.0 / 30.0) * cp;
    cp = T::one() - r2 * T::lit(1.0 / 12.0) * cp;
    let cos_r = T::one() - r2 * T::lit(0.5) * cp;
    match k.rem_euclid(4) {
        0 => (sin_r, cos_r),
        1 => (cos_r, -sin_r),
        2 => (-sin_r, -cos_r),
        _ => (-cos_r, sin_r),
    }
}

/// Steering vector from direction cosines (u, v) (eq. UPASteeringVector), by phase recursion.
#[inline(always)]
pub fn steering_from_cosines<T: Real>(u: T, v: T) -> Steering<T> {
    let ex = phasor(u);
    let ey = phasor(v);
    let mut ay = [Complex::new(T::one(), T::zero()); TX_COLS];
    for j in 1..TX_COLS {
        ay[j] = ay[j - 1] * ey;
    }
    let mut a = Steering::<T>::zeros();
    let mut row = Complex::new(T::one(), T::zero());
    for i in 0..TX_ROWS {
        for (j, y) in ay.iter().enumerate() {
            a[i * TX_COLS + j] = row * y;
        }
        row *= ex;
    }
    a
}

/// Steering vector toward the direction `dq` (any length > [`MIN_DISTANCE_M`]).
pub fn steering<T: Real>(dq: &Vector3<T>) -> Result<Steering<T>, Error> {
    let (u, v, _) = direction_cosines(dq)?;
    Ok(steering_from_cosines(u, v))
}

/// acc + conj(a) b with one multiply-accumulate per real product (VMLA/VMLS on the
/// Cortex-M4F, unfused: the host's roundings), not a complex product then a sum.
#[inline(always)]
pub(crate) fn add_conj_mul<T: Real>(acc: Complex<T>, a: Complex<T>, b: Complex<T>) -> Complex<T> {
    let (mut re, mut im) = (acc.re, acc.im);
    re += a.re * b.re;
    re += a.im * b.im;
    im += a.re * b.im;
    im -= a.im * b.re;
    Complex::new(re, im)
}

/// acc + a b, as [`add_conj_mul`].
#[inline(always)]
pub(crate) fn add_mul<T: Real>(acc: Complex<T>, a: Complex<T>, b: Complex<T>) -> Complex<T> {
    let (mut re, mut im) = (acc.re, acc.im);
    re += a.re * b.re;
    re -= a.im * b.im;
    im += a.re * b.im;
    im += a.im * b.re;
    Complex::new(re, im)
}

/// acc - a b, as [`add_conj_mul`].
#[inline(always)]
pub(crate) fn sub_mul<T: Real>(acc: Complex<T>, a: Complex<T>, b: Complex<T>) -> Complex<T> {
    let (mut re, mut im) = (acc.re, acc.im);
    re -= a.re * b.re;
    re += a.im * b.im;
    im -= a.re * b.im;
    im -= a.im * b.re;
    Complex::new(re, im)
}

/// `v` in another scalar type (each part rounded once; exact from `f32` to `f64`).
pub fn cast_steering<S: Real, T: Real>(v: &Steering<S>) -> Steering<T> {
    v.map(|z| Complex::new(crate::cast(z.re), crate::cast(z.im)))
}

/// The conjugated dot product x^H y over the slices, in real arithmetic (on the Cortex-M4F
/// nalgebra's iterators cost ~20x more per element): the blocked kernel `dotc_n` for one vector.
#[inline]
pub fn dotc<T: Real>(x: &Steering<T>, y: &Steering<T>) -> Complex<T> {
    let [p] = dotc_n(x, [y]);
    p
}

/// [x^H y_j for the N vectors y_j] in one pass over x, each x_i loaded once for all N: the one
/// complex inner-product kernel ([`dotc_mat`] of one vector). Per product the sums are those of N
/// calls of [`dotc`], in the same order, so the results are the same to the bit; each real product
/// is accumulated on its own ([`add_conj_mul`]: 4 multiply-accumulates per complex entry, not 4
/// multiplies and 4 additions).
#[inline]
pub(crate) fn dotc_n<T: Real, const N: usize>(
    x: &Steering<T>,
    ys: [&Steering<T>; N],
) -> [Complex<T>; N] {
    let [row] = dotc_mat([x], ys);
    row
}

/// [[x_a^H y_b for the N vectors y_b] for the A vectors x_a] in one pass over the entries, each
/// entry of every vector loaded once for all A N products; per product the sums of [`dotc`], in
/// its order (the same bits).
#[inline]
pub(crate) fn dotc_mat<T: Real, const A: usize, const N: usize>(
    xs: [&Steering<T>; A],
    ys: [&Steering<T>; N],
) -> [[Complex<T>; N]; A] {
    let mut acc = [[Complex::new(T::zero(), T::zero()); N]; A];
    let (xs, ys) = (xs.map(entries), ys.map(entries));
    for i in 0..M_TX {
        for a in 0..A {
            for j in 0..N {
                acc[a][j] = add_conj_mul(acc[a][j], xs[a][i], ys[j][i]);
            }
        }
    }
    acc
}

/// The entries of a steering vector as an array (fixed-size indexing: no bounds checks).
#[inline]
pub(crate) fn entries<T: Real>(x: &Steering<T>) -> &[Complex<T>; M_TX] {
    let [column] = &x.data.0;
    column
}

/// [`entries`], mutable.
#[inline]
pub(crate) fn entries_mut<T: Real>(x: &mut Steering<T>) -> &mut [Complex<T>; M_TX] {
    let [column] = &mut x.data.0;
    column
}

/// [`dotc_n`] over any number of vectors: `out[j]` = x^H `ys[j]` (six per pass over x, the
/// last 1-5 in one more pass); `out` must be at least as long as `ys` (extra entries are left
/// alone).
pub(crate) fn dotc_many<T: Real>(x: &Steering<T>, ys: &[&Steering<T>], out: &mut [Complex<T>]) {
    let mut out6 = out.chunks_exact_mut(6);
    let mut ys6 = ys.chunks_exact(6);
    for (o, y) in (&mut out6).zip(&mut ys6) {
        if let ([o0, o1, o2, o3, o4, o5], [y0, y1, y2, y3, y4, y5]) = (o, y) {
            [*o0, *o1, *o2, *o3, *o4, *o5] = dotc_n(x, [y0, y1, y2, y3, y4, y5]);
        }
    }
    // The last 1-5 in one pass too.
    let done = ys.len() - ys6.remainder().len();
    match (out.get_mut(done..), ys6.remainder()) {
        (Some([o0, ..]), [y0]) => [*o0] = dotc_n(x, [y0]),
        (Some([o0, o1, ..]), [y0, y1]) => [*o0, *o1] = dotc_n(x, [y0, y1]),
        (Some([o0, o1, o2, ..]), [y0, y1, y2]) => [*o0, *o1, *o2] = dotc_n(x, [y0, y1, y2]),
        (Some([o0, o1, o2, o3, ..]), [y0, y1, y2, y3]) => {
            [*o0, *o1, *o2, *o3] = dotc_n(x, [y0, y1, y2, y3])
        }
        (Some([o0, o1, o2, o3, o4, ..]), [y0, y1, y2, y3, y4]) => {
            [*o0, *o1, *o2, *o3, *o4] = dotc_n(x, [y0, y1, y2, y3, y4])
        }
        _ => {}
    }
}

/// [`dotc_many`] for two vectors x_0, x_1 at once: `out[a][j]` = x_a^H `ys[j]` (four y per pass,
/// each of their entries loaded once for both x; the last 1-3 in one more pass), the same bits as
/// [`dotc`]; both rows of `out` must be at least as long as `ys`.
pub(crate) fn dotc_many2<T: Real>(
    xs: [&Steering<T>; 2],
    ys: &[&Steering<T>],
    out: &mut [[Complex<T>; K_MAX + 1]; 2],
) {
    /// The [x][y] block of the ys from `at` on into `out`.
    fn put<T: Real, const N: usize>(
        out: &mut [[Complex<T>; K_MAX + 1]; 2],
        at: usize,
        p: [[Complex<T>; N]; 2],
    ) {
        for (row, block) in out.iter_mut().zip(p) {
            for (o, v) in row.iter_mut().skip(at).zip(block) {
                *o = v;
            }
        }
    }
    let mut ys4 = ys.chunks_exact(4);
    for (b, y) in (&mut ys4).enumerate() {
        if let [y0, y1, y2, y3] = y {
            put(out, 4 * b, dotc_mat(xs, [y0, y1, y2, y3]));
        }
    }
    let done = ys.len() - ys4.remainder().len();
    match ys4.remainder() {
        [y0] => put(out, done, dotc_mat(xs, [y0])),
        [y0, y1] => put(out, done, dotc_mat(xs, [y0, y1])),
        [y0, y1, y2] => put(out, done, dotc_mat(xs, [y0, y1, y2])),
        _ => {}
    }
}

/// Beam gain |a^H w|^2 of the precoder `w` toward the direction `dq`.
///
/// Errors: those of [`steering`]; [`Error::NonFinite`] if the gain is not finite (a NaN or
/// infinite entry of `w`, or an overflow).
pub fn beam_gain<T: Real>(dq: &Vector3<T>, w: &Steering<T>) -> Result<T, Error> {
    let a = steering(dq)?;
    crate::finite(a.dotc(w).norm_sqr(), "beam gain")
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Kronecker product with one exp per element, in f64: the reference.
    fn kron_reference(dq: &Vector3<f64>) -> [Complex<f64>; M_TX] {
        let d = dq.norm();
        let (u, v) = (dq.x / d, dq.y / d);
        let mut out = [Complex::new(0.0, 0.0); M_TX];
        for i in 0..TX_ROWS {
            for j in 0..TX_COLS {
                let ph = -core::f64::consts::PI * (i as f64 * u + j as f64 * v);
                out[i * TX_COLS + j] = Complex::new(ph.cos(), ph.sin());
            }
        }
        out
    }

    #[test]
    fn f32_steering_matches_kronecker_formula() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst = 0.0f64;
        for _ in 0..20_000 {
            let dq = Vector3::new(
                rng.gen_range(-500.0..500.0),
                rng.gen_range(-500.0..500.0),
                rng.gen_range(-60.0..60.0),
            );
            let reference = kron_reference(&dq);
            let a = steering(&dq.map(|x| x as f32)).unwrap();
            for (r, x) in reference.iter().zip(a.iter()) {
                let e = ((x.re as f64 - r.re).powi(2) + (x.im as f64 - r.im).powi(2)).sqrt();
                worst = worst.max(e);
            }
        }
        assert!(worst <= 1e-5, "worst per-element error {worst}");
    }

    #[test]
    fn f32_phase_sincos_is_within_a_few_ulp_of_f64() {
        let mut worst = 0.0f64;
        let n = 200_000;
        let span = 5.0 * core::f64::consts::FRAC_PI_2 + 0.1;
        for i in 0..=n {
            let x = (-span + 2.0 * span * i as f64 / n as f64) as f32;
            let (s, c) = sincos(x);
            let (s64, c64) = f64::from(x).sin_cos();
            worst = worst.max((f64::from(s) - s64).abs().max((f64::from(c) - c64).abs()));
        }
        // f32 ulp at 1 is 1.2e-7: within ~2 ulp.
        assert!(worst <= 2.5e-7, "worst sincos error {worst}");
        // The quadrant boundaries and the ends of the phase range.
        use core::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};
        for x in [0.0f32, FRAC_PI_4, FRAC_PI_2, PI, -PI, 2.5 * PI] {
            let (s, c) = sincos(x);
            let (s64, c64) = f64::from(x).sin_cos();
            assert!((f64::from(s) - s64).abs() <= 2.5e-7, "sin {x}");
            assert!((f64::from(c) - c64).abs() <= 2.5e-7, "cos {x}");
        }
        // Outside |x| <= 2.5 pi and for NaN: libm.
        assert_eq!(sincos(100.0f32), 100.0f32.sin_cos());
        assert!(sincos(f32::NAN).0.is_nan());
        // f64 keeps libm's sin_cos exactly.
        assert_eq!(sincos(1.234f64), 1.234f64.sin_cos());
    }

    #[test]
    fn broadside_is_all_ones_and_norm_is_sqrt_m() {
        let a = steering(&Vector3::new(0.0f64, 0.0, -1.0)).unwrap();
        for x in a.iter() {
            assert!((x.re - 1.0).abs() < 1e-15 && x.im.abs() < 1e-15);
        }
        let a = steering(&Vector3::new(3.0f64, -4.0, 1.0)).unwrap();
        assert!((a.norm() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn front_and_back_differ() {
        // sin(theta) is the same for dy and -dy; the direction cosines are not.
        let a = steering(&Vector3::new(10.0f64, 20.0, -5.0)).unwrap();
        let b = steering(&Vector3::new(10.0f64, -20.0, -5.0)).unwrap();
        assert!((a - b).norm() > 1.0);
    }

    #[test]
    fn degenerate_and_nan_directions_are_errors() {
        assert_eq!(
            steering(&Vector3::new(0.0f32, 0.0, 0.0)),
            Err(Error::DegenerateGeometry)
        );
        assert!(matches!(
            steering(&Vector3::new(f64::NAN, 0.0, 1.0)),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            steering(&Vector3::new(f64::INFINITY, 0.0, 1.0)),
            Err(Error::NonFinite { .. })
        ));
    }
}
