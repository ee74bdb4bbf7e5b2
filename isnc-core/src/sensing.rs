//! Sensing: the matched-filter SNR of the AN echo and the E-UAV measurement model.
//!
//! **MF SNR** (eq. MFsnr): SNR = vartheta_e beta0^2 G_MF M_b^r |a^H(theta_e, phi_e) w_e|^2 /
//! (16 pi sigma_b^2 d_e^4) = kappa(d_e) |a^H w_e|^2.
//!
//! **Measurements** (eq. MeasurementModel_I), in the well-scaled internal units of
//! docs/design.md §3, with dq = q_e - q_b, dv = v_e - v_b, r = |dq|, rho = |(dx, dy)|:
//!
//! | row | quantity | g_n | noise variance (x SNR) |
//! |-----|----------|-----|------------------------|
//! | 0 | range r = c tau / 2 (m) | r | (c/2 * 1e-6)^2 c_tau (c_tau in us^2) |
//! | 1 | range rate = lambda_c nu / 2 (m/s) | dv . dq / r | (lambda_c / 2)^2 c_nu |
//! | 2 | azimuth | theta = atan2(dx, dy), or sin(theta) = dx / rho as printed | c_theta, or cos^2(theta) c_theta |
//! | 3 | sin(phi) | dz / r | cos^2(phi) c_phi |
//!
//! The printed sin(theta) is the same for dy and -dy: it cannot tell front from back, and a
//! prototype EKF jumped to the mirror image at the E-UAV's first turn. [`AzimuthModel::Full`] (the
//! default) uses the full azimuth in (-pi, pi]; the printed form is kept for comparison.
//!
//! Every variance is c_i / SNR, so the measurement information is Q^{-1} = SNR D with a fixed
//! diagonal D ([`information_weights`]): eq. CovPosteriorMSEInverse is affine in |a^H w_e|^2.
//! The cos^2 factors are floored at [`COS2_FLOOR`] so that no row claims infinite precision at the
//! degenerate angles (theta = +-pi/2 as printed, phi = +-pi/2: the E-UAV straight above or below).
//!
//! **Curvature** ([`second_order_variances`]): the variance (1/2) tr(H_i C H_i C) that the
//! Hessian H_i of row i adds to the innovation of a state N(alpha, C) (the Gaussian second-order
//! filter's term). The tracker adds it to Q_beta: at low SNR the range (precise to ~0.15 m) is
//! otherwise taken as a plane where it is a sphere, and the filter claims the E-UAV's position to
//! a precision its transverse spread does not have (docs/design.md §3, "The leakage violations").

use crate::array::Steering;
use crate::params::{Params, M_RX};
use crate::state::{bounded, position, velocity, OwnState, TargetState};
use crate::{finite, Error, Real};
use nalgebra::{Matrix2, Matrix3, Matrix4x6, Matrix6, Vector3, Vector4};

/// How the azimuth enters the measurement vector (row 2). File form: `"full"`,
/// `"printed-sine"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum AzimuthModel {
    /// theta = atan2(dx, dy) in (-pi, pi]: resolves front from back (docs/design.md §3). Default.
    #[default]
    Full,
    /// sin(theta) = dx / rho, as printed in eq. MeasurementModel_I (front-back ambiguous).
    PrintedSine,
}

/// Floor of the cos^2 factors of the sine-measurement variances (cos >= 0.1).
pub const COS2_FLOOR: f64 = 1e-2;

/// Horizontal distances below this fraction of the range make the azimuth unobservable: the
/// azimuth row is dropped from the linearisation (its derivative ~ 1 / rho blows up).
pub const MIN_RHO_FRACTION: f64 = 1e-4;

/// kappa(d) with SNR = kappa(d) |a^H w_e|^2 (eq. MFsnr).
pub fn snr_coefficient<T: Real>(params: &Params<T>, distance: T) -> T {
    let d2 = distance * distance;
    params.rcs * params.beta0 * params.beta0 * params.g_mf * T::lit(M_RX as f64)
        / (T::lit(16.0) * T::pi() * params.noise_echo * d2 * d2)
}

/// MF output SNR (eq. MFsnr) of the echo of the AN beam `w_e` off an E-UAV at `q_e` seen from `q_b`.
pub fn mf_snr<T: Real>(
    params: &Params<T>,
    q_b: &Vector3<T>,
    q_e: &Vector3<T>,
    w_e: &Steering<T>,
) -> Result<T, Error> {
    let dq = q_e - q_b;
    let gain = crate::array::beam_gain(&dq, w_e)?;
    Ok(snr_coefficient(params, dq.norm_squared().root()) * gain)
}

/// Relative geometry of one measurement.
#[derive(Debug, Clone, Copy)]
struct Geometry<T> {
    dq: Vector3<T>,
    dv: Vector3<T>,
    r: T,
    rho: T,
}

fn geometry<T: Real>(alpha_e: &TargetState<T>, own: &OwnState<T>) -> Result<Geometry<T>, Error> {
    // Finite and within the tracker's range (|x| <= MAX_STATE): beyond it the products of the
    // Jacobian overflow, and an Ok answer would carry inf or NaN.
    for i in 0..6 {
        bounded(alpha_e[i], "E-UAV state")?;
    }
    for i in 0..3 {
        bounded(own.q[i], "own position")?;
        bounded(own.v[i], "own velocity")?;
    }
    let dq = position(alpha_e) - own.q;
    let dv = velocity(alpha_e) - own.v;
    let r = dq.norm_squared().root();
    if r < T::lit(crate::array::MIN_DISTANCE_M) {
        return Err(Error::DegenerateGeometry);
    }
    let rho = (dq.x * dq.x + dq.y * dq.y).root();
    Ok(Geometry { dq, dv, r, rho })
}

/// g_n(alpha_e) (eq. MeasurementModel_I) in internal units: [r, r_dot, azimuth, sin(phi)].
pub fn measure<T: Real>(
    model: AzimuthModel,
    alpha_e: &TargetState<T>,
    own: &OwnState<T>,
) -> Result<Vector4<T>, Error> {
    let g = geometry(alpha_e, own)?;
    Ok(measure_at(model, &g))
}

fn measure_at<T: Real>(model: AzimuthModel, g: &Geometry<T>) -> Vector4<T> {
    let az = match model {
        AzimuthModel::Full => g.dq.x.atan2(g.dq.y),
        AzimuthModel::PrintedSine if g.rho > T::zero() => g.dq.x / g.rho,
        AzimuthModel::PrintedSine => T::zero(),
    };
    Vector4::new(g.r, g.dv.dot(&g.dq) / g.r, az, g.dq.z / g.r)
}

/// The measurement model linearised at one state: g_n, G_n (eq. SensingMatrix) and whether the
/// azimuth is observable there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearization<T> {
    /// g_n(alpha) in internal units.
    pub g: Vector4<T>,
    /// G_n = d g_n / d alpha (4 x 6), analytic.
    pub jacobian: Matrix4x6<T>,
    /// False when rho < [`MIN_RHO_FRACTION`] r (E-UAV straight above or below): the azimuth row of
    /// `jacobian` is then zero and the row must carry no information.
    pub azimuth_observable: bool,
}

/// g_n and its analytic Jacobian G_n at `alpha_e` (eq. MeasurementModel_I, SensingMatrix).
pub fn linearize<T: Real>(
    model: AzimuthModel,
    alpha_e: &TargetState<T>,
    own: &OwnState<T>,
) -> Result<Linearization<T>, Error> {
    let mut out = Linearization {
        g: Vector4::zeros(),
        jacobian: Matrix4x6::zeros(),
        azimuth_observable: false,
    };
    linearize_into(model, alpha_e, own, &mut out)?;
    Ok(out)
}

/// [`linearize`] written into `out` (left as it was on an error): the tracker's innovations
/// fill theirs in place, with no copy of the Jacobian through a `Result`.
pub fn linearize_into<T: Real>(
    model: AzimuthModel,
    alpha_e: &TargetState<T>,
    own: &OwnState<T>,
    out: &mut Linearization<T>,
) -> Result<(), Error> {
    let g = geometry(alpha_e, own)?;
    let Geometry { dq, dv, r, rho } = g;
    let r3 = r * r * r;
    let jac = &mut out.jacobian;
    jac.fill(T::zero());
    // range: dr/dq = dq / r
    let rr = dv.dot(&dq);
    for i in 0..3 {
        jac[(0, i)] = dq[i] / r;
        // range rate: d/dq (dv.dq / r) = dv / r - (dv.dq) dq / r^3; d/dv = dq / r
        jac[(1, i)] = dv[i] / r - rr * dq[i] / r3;
        jac[(1, 3 + i)] = dq[i] / r;
        // sin(phi) = dz / r: e_z / r - dz dq / r^3
        jac[(3, i)] = -dq.z * dq[i] / r3;
    }
    jac[(3, 2)] += T::one() / r;
    let observable = rho >= T::lit(MIN_RHO_FRACTION) * r;
    if observable {
        let rho2 = rho * rho;
        match model {
            AzimuthModel::Full => {
                jac[(2, 0)] = dq.y / rho2;
                jac[(2, 1)] = -dq.x / rho2;
            }
            AzimuthModel::PrintedSine => {
                let rho3 = rho2 * rho;
                jac[(2, 0)] = dq.y * dq.y / rho3;
                jac[(2, 1)] = -dq.x * dq.y / rho3;
            }
        }
    }
    out.g = measure_at(model, &g);
    out.azimuth_observable = observable;
    Ok(())
}

/// tr(A B) without forming the product.
fn trace_of_product<T: Real, const N: usize>(
    a: &nalgebra::SMatrix<T, N, N>,
    b: &nalgebra::SMatrix<T, N, N>,
) -> T {
    a.component_mul(&b.transpose()).sum()
}

/// The second-order terms of the measurement model at `alpha_e` for the state covariance `p`:
/// per row i, (1/2) tr(H_i P H_i P) with H_i = d^2 g_i / d alpha^2, the variance the curvature of
/// g_i adds to the innovation of a state N(alpha_e, P) (the Gaussian second-order filter; exact
/// for the quadratic part of g_i). Analytic, with dq, dv, r as in [`linearize`], u = dq / r and
/// Pi = I - u u^T:
///
/// * range: H = Pi / r;
/// * range rate: d^2/dq^2 = -(dv u^T + u dv^T + r_dot (I - 3 u u^T)) / r^2, d^2/dq dv = Pi / r,
///   d^2/dv^2 = 0;
/// * azimuth (full): d^2/dx^2 = -2 dx dy / rho^4 = -d^2/dy^2, d^2/dx dy = (dx^2 - dy^2) / rho^4;
///   (printed sine dx / rho): d^2/dx^2 = -3 dx dy^2 / rho^5, d^2/dx dy = dy (2 dx^2 - dy^2) /
///   rho^5, d^2/dy^2 = dx (2 dy^2 - dx^2) / rho^5; zero where the azimuth is unobservable;
/// * sin(phi) = dz / r: H = -(e_z u^T + u e_z^T + sin(phi) (I - 3 u u^T)) / r^2.
///
/// Cost: ~270 multiply-adds (seven 3 x 3 products and the traces).
pub fn second_order_variances<T: Real>(
    model: AzimuthModel,
    alpha_e: &TargetState<T>,
    own: &OwnState<T>,
    p: &Matrix6<T>,
) -> Result<Vector4<T>, Error> {
    let Geometry { dq, dv, r, rho } = geometry(alpha_e, own)?;
    let inv_r = T::one() / r;
    let u = dq * inv_r;
    let uu = u * u.transpose();
    let eye = Matrix3::identity();
    let pqq: Matrix3<T> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let pqv: Matrix3<T> = p.fixed_view::<3, 3>(0, 3).into_owned();
    let pvv: Matrix3<T> = p.fixed_view::<3, 3>(3, 3).into_owned();
    // The range's Hessian Pi / r, also the range rate's d^2/dq dv.
    let pi_r = (eye - uu) * inv_r;
    let a = pi_r * pqq;
    let range = trace_of_product(&a, &a);
    // The Hessian in dq of w . u (constant w, with s = w . u): the range rate's d^2/dq^2 (w = dv)
    // and sin(phi)'s (w = e_z).
    // Range rate: H P = [[M11, M12], [a, M22]] blockwise, tr((H P)^2) = tr(M11^2) + 2 tr(M12 a)
    // + tr(M22^2).
    let three_uu = uu * T::lit(3.0);
    let dot_u_hessian = |w: &Vector3<T>, s: T| {
        -(w * u.transpose() + u * w.transpose() + (eye - three_uu) * s) * (inv_r * inv_r)
    };
    let hqq = dot_u_hessian(&dv, dv.dot(&u));
    let m11 = hqq * pqq + pi_r * pqv.transpose();
    let m12 = hqq * pqv + pi_r * pvv;
    let m22 = pi_r * pqv;
    let rate = trace_of_product(&m11, &m11)
        + trace_of_product(&m12, &a) * T::lit(2.0)
        + trace_of_product(&m22, &m22);
    // Azimuth: a function of (dx, dy) only.
    let mut h2 = Matrix2::zeros();
    if rho >= T::lit(MIN_RHO_FRACTION) * r {
        let (x, y) = (dq.x, dq.y);
        let rho2 = rho * rho;
        match model {
            AzimuthModel::Full => {
                let rho4 = rho2 * rho2;
                h2[(0, 0)] = -T::lit(2.0) * x * y / rho4;
                h2[(1, 1)] = -h2[(0, 0)];
                h2[(0, 1)] = (x * x - y * y) / rho4;
            }
            AzimuthModel::PrintedSine => {
                let rho5 = rho2 * rho2 * rho;
                h2[(0, 0)] = -T::lit(3.0) * x * y * y / rho5;
                h2[(1, 1)] = x * (T::lit(2.0) * y * y - x * x) / rho5;
                h2[(0, 1)] = y * (T::lit(2.0) * x * x - y * y) / rho5;
            }
        }
        h2[(1, 0)] = h2[(0, 1)];
    }
    let b = h2 * p.fixed_view::<2, 2>(0, 0);
    let azimuth = trace_of_product(&b, &b);
    let c = dot_u_hessian(&Vector3::z(), u.z) * pqq;
    let elevation = trace_of_product(&c, &c);
    let half = T::lit(0.5);
    let v = Vector4::new(range, rate, azimuth, elevation) * half;
    for x in v.iter() {
        finite(*x, "second-order measurement variance")?;
    }
    Ok(v)
}

/// D = diag(1 / v_i) with v_i the measurement variances at SNR = 1, so Q^{-1} = SNR D.
/// `alpha_e` is the geometry at which the variances are evaluated (docs/design.md §3: the predicted
/// one in the filter, the true one in the simulated world).
pub fn information_weights<T: Real>(
    params: &Params<T>,
    model: AzimuthModel,
    alpha_e: &TargetState<T>,
    own: &OwnState<T>,
) -> Result<Vector4<T>, Error> {
    let v = unit_snr_variances(params, model, alpha_e, own)?;
    Ok(v.map(|x| T::one() / x))
}

/// Measurement variances at SNR = 1 (divide by the SNR for the actual ones), internal units.
pub fn unit_snr_variances<T: Real>(
    params: &Params<T>,
    model: AzimuthModel,
    alpha_e: &TargetState<T>,
    own: &OwnState<T>,
) -> Result<Vector4<T>, Error> {
    let g = geometry(alpha_e, own)?;
    let floor = T::lit(COS2_FLOOR);
    let half_c_us = params.light_speed * T::lit(0.5e-6);
    let half_lambda = params.wavelength() * T::lit(0.5);
    let az = match model {
        AzimuthModel::Full => params.c_theta,
        AzimuthModel::PrintedSine => {
            let cos2 = if g.rho > T::zero() {
                g.dq.y * g.dq.y / (g.rho * g.rho)
            } else {
                T::one()
            };
            cos2.at_least(floor) * params.c_theta
        }
    };
    let cos2_phi = (g.rho * g.rho / (g.r * g.r)).at_least(floor);
    Ok(Vector4::new(
        half_c_us * half_c_us * params.c_tau_us2,
        half_lambda * half_lambda * params.c_nu_hz2,
        az,
        cos2_phi * params.c_phi,
    ))
}

/// Wraps an angle difference into (-pi, pi].
pub fn wrap_angle<T: Real>(x: T) -> T {
    let two_pi = T::two_pi();
    let mut y = x - two_pi * (x / two_pi).round();
    if y <= -T::pi() {
        y += two_pi;
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;
    use rand::{Rng, SeedableRng};

    fn numeric_jacobian(
        model: AzimuthModel,
        a: &Vector6<f64>,
        own: &OwnState<f64>,
    ) -> Matrix4x6<f64> {
        let mut j = Matrix4x6::zeros();
        // Step on the scale of the geometry: the azimuth varies on the scale rho.
        let dq = position(a) - own.q;
        let scale = (dq.x * dq.x + dq.y * dq.y).sqrt().min(dq.norm());
        for c in 0..6 {
            let h = if c < 3 {
                1e-5 * scale
            } else {
                1e-6 * a[c].abs().max(1.0)
            };
            let (mut ap, mut am) = (*a, *a);
            ap[c] += h;
            am[c] -= h;
            let gp = measure(model, &ap, own).unwrap();
            let gm = measure(model, &am, own).unwrap();
            for r in 0..4 {
                let mut d = gp[r] - gm[r];
                if r == 2 && model == AzimuthModel::Full {
                    d = wrap_angle(d);
                }
                j[(r, c)] = d / (2.0 * h);
            }
        }
        j
    }

    /// A random I-UAV (position in the flight box, velocity up to 30 m/s) and the E-UAV at
    /// offset `dq` from it with a velocity up to 20 m/s.
    fn random_own_and_target(
        rng: &mut rand_chacha::ChaCha8Rng,
        dq: &Vector3<f64>,
    ) -> (OwnState<f64>, Vector6<f64>) {
        let qb = Vector3::new(
            rng.gen_range(0.0..500.0),
            rng.gen_range(0.0..500.0),
            rng.gen_range(50.0..100.0),
        );
        let own = OwnState {
            q: qb,
            v: Vector3::new(
                rng.gen_range(-30.0..30.0),
                rng.gen_range(-30.0..30.0),
                rng.gen_range(-5.0..5.0),
            ),
        };
        let qe = qb + dq;
        let a = Vector6::new(
            qe.x,
            qe.y,
            qe.z,
            rng.gen_range(-20.0..20.0),
            rng.gen_range(-20.0..20.0),
            rng.gen_range(-3.0..3.0),
        );
        (own, a)
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut worst: f64 = 0.0;
        for model in [AzimuthModel::Full, AzimuthModel::PrintedSine] {
            for i in 0..10_000 {
                // A third close-range, a third near-vertical, a third anywhere.
                let dq: Vector3<f64> = match i % 3 {
                    0 => Vector3::new(
                        rng.gen_range(-2.0..2.0),
                        rng.gen_range(-2.0..2.0),
                        rng.gen_range(-2.0..2.0),
                    ),
                    1 => Vector3::new(
                        rng.gen_range(-0.05..0.05),
                        rng.gen_range(-0.05..0.05),
                        rng.gen_range(-50.0..-10.0),
                    ),
                    _ => Vector3::new(
                        rng.gen_range(-500.0..500.0),
                        rng.gen_range(-500.0..500.0),
                        rng.gen_range(-50.0..50.0),
                    ),
                };
                if dq.norm() < 0.05 || (dq.x * dq.x + dq.y * dq.y).sqrt() < 1e-3 * dq.norm() {
                    continue;
                }
                let (own, a) = random_own_and_target(&mut rng, &dq);
                let lin = linearize(model, &a, &own).unwrap();
                let num = numeric_jacobian(model, &a, &own);
                let scale = lin.jacobian.abs().max().max(1e-12);
                let rel = (lin.jacobian - num).abs().max() / scale;
                worst = worst.max(rel);
            }
        }
        assert!(worst <= 1e-6, "worst relative Jacobian error {worst}");
    }

    /// Hessian of row `row` by central differences of the analytic Jacobian (6 x 6).
    fn numeric_hessian(
        model: AzimuthModel,
        a: &Vector6<f64>,
        own: &OwnState<f64>,
        row: usize,
    ) -> nalgebra::Matrix6<f64> {
        let dq = position(a) - own.q;
        let scale = (dq.x * dq.x + dq.y * dq.y).sqrt().min(dq.norm());
        let mut h = nalgebra::Matrix6::zeros();
        for c in 0..6 {
            let step = if c < 3 { 1e-5 * scale } else { 1e-5 };
            let (mut ap, mut am) = (*a, *a);
            ap[c] += step;
            am[c] -= step;
            let jp = linearize(model, &ap, own).unwrap().jacobian;
            let jm = linearize(model, &am, own).unwrap().jacobian;
            for k in 0..6 {
                h[(k, c)] = (jp[(row, k)] - jm[(row, k)]) / (2.0 * step);
            }
        }
        (h + h.transpose()) * 0.5
    }

    #[test]
    fn second_order_terms_match_numeric_hessians() {
        // (1/2) tr(H P H P) with the analytic Hessians against central differences of the
        // Jacobian, at close range, far away and off-axis, for random covariances P.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let mut worst: f64 = 0.0;
        for model in [AzimuthModel::Full, AzimuthModel::PrintedSine] {
            for i in 0..600 {
                let reach: f64 = if i % 2 == 0 { 20.0 } else { 400.0 };
                let dq: Vector3<f64> = Vector3::new(
                    rng.gen_range(-reach..reach),
                    rng.gen_range(-reach..reach),
                    rng.gen_range(-50.0..10.0),
                );
                if (dq.x * dq.x + dq.y * dq.y).sqrt() < 0.1 * dq.norm() || dq.norm() < 1.0 {
                    continue;
                }
                let (own, a) = random_own_and_target(&mut rng, &dq);
                let m = nalgebra::Matrix6::<f64>::from_fn(|_, _| rng.gen_range(-1.0..1.0));
                let p = m * m.transpose() * rng.gen_range(0.01..100.0);
                let got = second_order_variances(model, &a, &own, &p).unwrap();
                for row in 0..4 {
                    let h = numeric_hessian(model, &a, &own, row);
                    let hp = h * p;
                    let want = 0.5 * (hp * hp).trace();
                    let rel = (got[row] - want).abs() / want.abs().max(1e-300);
                    worst = worst.max(rel);
                }
            }
        }
        assert!(
            worst <= 1e-5,
            "worst relative error of the second-order terms {worst}"
        );
    }

    #[test]
    fn second_order_terms_vanish_with_the_spread_and_grow_as_its_square() {
        let own = OwnState {
            q: Vector3::new(0.0f64, 0.0, 80.0),
            v: Vector3::new(10.0, 0.0, 0.0),
        };
        let a = Vector6::new(150.0, 200.0, 50.0, -5.0, 3.0, 0.0);
        let p = nalgebra::Matrix6::<f64>::identity();
        let one = second_order_variances(AzimuthModel::Full, &a, &own, &p).unwrap();
        let four = second_order_variances(AzimuthModel::Full, &a, &own, &(p * 2.0)).unwrap();
        let zero =
            second_order_variances(AzimuthModel::Full, &a, &own, &nalgebra::Matrix6::zeros())
                .unwrap();
        for i in 0..4 {
            assert!(one[i] > 0.0, "row {i}: {one}");
            assert!((four[i] / one[i] - 4.0).abs() < 1e-12, "row {i}");
            assert_eq!(zero[i], 0.0);
        }
        // The range at 250 m with unit transverse variances: (1/2) tr(Pi Pi) / r^2 = 1 / r^2.
        let r2 = (position(&a) - own.q).norm_squared();
        assert!((one[0] * r2 - 1.0).abs() < 1e-12, "{}", one[0] * r2);
    }

    #[test]
    fn full_azimuth_resolves_front_and_back() {
        let own = OwnState {
            q: Vector3::new(0.0f64, 0.0, 0.0),
            v: Vector3::zeros(),
        };
        let front = Vector6::new(10.0, 20.0, 0.0, 0.0, 0.0, 0.0);
        let back = Vector6::new(10.0, -20.0, 0.0, 0.0, 0.0, 0.0);
        let f = measure(AzimuthModel::Full, &front, &own).unwrap();
        let b = measure(AzimuthModel::Full, &back, &own).unwrap();
        assert!((f[2] - b[2]).abs() > 1.0);
        let f = measure(AzimuthModel::PrintedSine, &front, &own).unwrap();
        let b = measure(AzimuthModel::PrintedSine, &back, &own).unwrap();
        assert!(
            (f[2] - b[2]).abs() < 1e-12,
            "the printed model is ambiguous"
        );
    }

    #[test]
    fn straight_above_drops_the_azimuth_and_coincidence_is_an_error() {
        let own = OwnState {
            q: Vector3::new(100.0f64, 100.0, 100.0),
            v: Vector3::zeros(),
        };
        let below = Vector6::new(100.0, 100.0, 50.0, 1.0, 0.0, 0.0);
        let lin = linearize(AzimuthModel::Full, &below, &own).unwrap();
        assert!(!lin.azimuth_observable);
        assert!(lin.jacobian.row(2).iter().all(|x| *x == 0.0));
        assert!(lin.jacobian.iter().all(|x| x.is_finite()));
        let v = unit_snr_variances(&Params::table_i(), AzimuthModel::Full, &below, &own).unwrap();
        assert!(v.iter().all(|x| *x > 0.0 && x.is_finite()));
        let same = Vector6::new(100.0, 100.0, 100.0, 0.0, 0.0, 0.0);
        assert_eq!(
            linearize(AzimuthModel::Full, &same, &own),
            Err(Error::DegenerateGeometry)
        );
        let nan = Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(matches!(
            measure(AzimuthModel::Full, &nan, &own),
            Err(Error::NonFinite { .. })
        ));
    }

    #[test]
    fn mf_snr_matches_design_numbers() {
        // docs/design.md §3: with sigma_b^2 = -50 dBm and all 1 W as AN on the beam, SNR = 5.1e6 /
        // d^4.
        let mut p = Params::<f64>::table_i();
        p.noise_echo = 1e-8;
        let qb = Vector3::new(0.0, 0.0, 100.0);
        let qe = Vector3::new(30.0, 40.0, 100.0);
        let a = crate::array::steering(&(qe - qb)).unwrap();
        let w = a / nalgebra::Complex::new(a.norm(), 0.0);
        let snr = mf_snr(&p, &qb, &qe, &w).unwrap();
        let coefficient = snr * 50f64.powi(4);
        assert!((coefficient / 5.09e6 - 1.0).abs() < 0.01, "{coefficient}");
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        use core::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.1 - 2.0 * PI) - 0.1).abs() < 1e-12);
    }
}
