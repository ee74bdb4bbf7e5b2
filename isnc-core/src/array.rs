//! Uniform planar array (UPA) steering vectors, eq. UPASteeringVector:
//!
//! a(theta, phi) = [e^{-j pi i u}]_{i < M_x}  (x)  [e^{-j pi j v}]_{j < M_y},
//! u = cos(phi) sin(theta), v = cos(phi) cos(theta),
//!
//! for half-wavelength spacing d = lambda_c / 2 (so 2 pi d / lambda_c = pi). The direction cosines
//! are read off the direction vector dq = q_to - q_from: u = dx / |dq|, v = dy / |dq| (DESIGN §3):
//! no arcsin, so no left-right ambiguity enters the model. Element (i, j) is stored at i M_y + j.
//!
//! Cost: one sincos per axis, then a phase recursion (complex multiplications), never per-element
//! trigonometry. With the `fast-math` feature the two sincos use micromath after range reduction to
//! [-pi, pi]; the tests bound the resulting error.

use crate::params::{M_TX, TX_COLS, TX_ROWS};
use crate::{Error, Real};
use nalgebra::{SVector, Vector3};
use num_complex::Complex;

/// A transmit steering vector or any vector in the I-UAV's transmit space C^{M_b^t}.
pub type Steering<T> = SVector<Complex<T>, M_TX>;

/// Distances below this (m) have no direction: [`Error::DegenerateGeometry`].
pub const MIN_DISTANCE_M: f64 = 1e-6;

/// Direction cosines (u, v) = (dx, dy) / |dq| of the direction `dq`, and |dq|.
pub fn direction_cosines<T: Real>(dq: &Vector3<T>) -> Result<(T, T, T), Error> {
    let d = dq.norm();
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

#[cfg(not(feature = "fast-math"))]
#[inline]
fn sincos<T: Real>(x: T) -> (T, T) {
    x.sin_cos()
}

#[cfg(feature = "fast-math")]
#[inline]
fn sincos<T: Real>(x: T) -> (T, T) {
    use micromath::F32Ext;
    // Range reduction to [-pi, pi] (the argument is already there for |c| <= 1; keep it exact).
    let two_pi = T::two_pi();
    let r = x - two_pi * (x / two_pi).round();
    let r = r.to_f64() as f32;
    (T::lit(F32Ext::sin(r) as f64), T::lit(F32Ext::cos(r) as f64))
}

/// Steering vector from direction cosines (u, v) (eq. UPASteeringVector), by phase recursion.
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

/// Beam gain |a^H w|^2 of the precoder `w` toward the direction `dq`.
pub fn beam_gain<T: Real>(dq: &Vector3<T>, w: &Steering<T>) -> Result<T, Error> {
    let a = steering(dq)?;
    Ok(a.dotc(w).norm_sqr())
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
        #[cfg(not(feature = "fast-math"))]
        assert!(worst <= 1e-5, "worst per-element error {worst}");
        // micromath's sin/cos err up to ~1e-3 after range reduction; the recursion multiplies it
        // by at most 6 (3 steps per axis): bound the channel error here.
        #[cfg(feature = "fast-math")]
        assert!(worst <= 2e-2, "worst per-element error {worst}");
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
