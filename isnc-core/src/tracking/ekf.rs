//! The measurement update of one Gaussian (eq. StateTracking, KalmanGain, CovPosteriorMSE):
//! innovation with the wrapped azimuth, the gain, the iterated (Gauss-Newton) update in Joseph
//! form, and the helpers of the gate and the re-initialisation.

use super::config::TrackerConfig;
use super::model::Gaussian;
use super::Measurement;
use crate::sensing::{self, AzimuthModel, Linearization};
use crate::state::{position, OwnState, TargetState};
use crate::{Error, Real};
use nalgebra::{Matrix4, Matrix4x6, Matrix6, Matrix6x4, Vector3, Vector4};

/// Limit of the variance reduction per update and measurement row, in units of the scalar's
/// epsilon: each measurement variance is floored at `GAIN_LIMIT_EPS * epsilon * (G C G^T)_ii`.
///
/// At 72 dB SNR the range-rate variance is 1e-8 m^2/s^2 against a prior of ~1: the posterior
/// covariance's condition number then exceeds what `f32` holds (1 / epsilon = 8e6) and rounding
/// makes it indefinite. The floor keeps every update within the arithmetic: in `f32` the
/// posterior variance along a measured direction is at least 1.2e-4 of its prior (sd 3.5 mm for
/// a 0.1 m^2 prior), in `f64` 2.2e-13 of it (negligible).
pub const GAIN_LIMIT_EPS: f64 = 1000.0;

/// Linearisation, innovation nu and its covariance S at one linearisation point.
pub(super) struct Innovation<T> {
    pub lin: Linearization<T>,
    pub nu: Vector4<T>,
    pub s: Matrix4<T>,
}

/// Linearisation at `x`, innovation nu = z - g(x) (azimuth wrapped) and S = G P G^T + R. An
/// unobservable azimuth gets zero innovation and unit variance (no information). `r` (Q_beta's
/// diagonal) is floored in place at [`GAIN_LIMIT_EPS`] epsilon (G P G^T)_ii.
pub(super) fn innovation<T: Real>(
    azimuth: AzimuthModel,
    z: &Measurement<T>,
    x: &TargetState<T>,
    p: &Matrix6<T>,
    own: &OwnState<T>,
    r: &mut Vector4<T>,
) -> Result<Innovation<T>, Error> {
    let mut out = Innovation::zeroed();
    innovation_into(azimuth, z, x, p, own, r, &mut out)?;
    Ok(out)
}

/// [`innovation`] written into `out` (partly, on an error): the Gauss-Newton steps and the gate
/// replace their innovation in place, with no copy of it through a `Result` (~190 instructions
/// a copy on the Cortex-M4F). Out of line: its call sites (gate, Gauss-Newton steps, IMM
/// modes) share one copy.
#[inline(never)]
pub(super) fn innovation_into<T: Real>(
    azimuth: AzimuthModel,
    z: &Measurement<T>,
    x: &TargetState<T>,
    p: &Matrix6<T>,
    own: &OwnState<T>,
    r: &mut Vector4<T>,
    out: &mut Innovation<T>,
) -> Result<(), Error> {
    sensing::linearize_into(azimuth, x, own, &mut out.lin)?;
    let lin = &out.lin;
    let mut nu = z - lin.g;
    if azimuth == AzimuthModel::Full {
        nu[2] = sensing::wrap_angle(nu[2]);
    }
    if !lin.azimuth_observable {
        nu[2] = T::zero();
        r[2] = T::one();
    }
    let gpg = lin.jacobian * p * lin.jacobian.transpose();
    let limit = T::default_epsilon() * T::lit(GAIN_LIMIT_EPS);
    for i in 0..4 {
        r[i] = r[i].at_least(limit * gpg[(i, i)]);
    }
    out.nu = nu;
    out.s = gpg + Matrix4::from_diagonal(r);
    Ok(())
}

impl<T: Real> Innovation<T> {
    /// All zeros, to be written by [`innovation_into`].
    pub(super) fn zeroed() -> Self {
        Self {
            lin: Linearization {
                g: Vector4::zeros(),
                jacobian: Matrix4x6::zeros(),
                azimuth_observable: false,
            },
            nu: Vector4::zeros(),
            s: Matrix4::zeros(),
        }
    }
}

/// NIS nu^T S^{-1} nu.
pub(super) fn nis_of<T: Real>(s: &Matrix4<T>, nu: &Vector4<T>) -> Result<T, Error> {
    let c = crate::linalg::cholesky(s).ok_or(Error::NotPositiveDefinite {
        what: "innovation covariance",
    })?;
    Ok(nu.dot(&c.solve(nu)))
}

/// The log-density of innovation `nu` with covariance `s` up to a constant,
/// -(nu^T S^{-1} nu + ln det S) / 2, with ln det S = 2 sum_i ln L_ii from the Cholesky factor
/// S = L L^T.
pub(super) fn log_density<T: Real>(s: &Matrix4<T>, nu: &Vector4<T>) -> Result<T, Error> {
    let c = crate::linalg::cholesky(s).ok_or(Error::NotPositiveDefinite {
        what: "innovation covariance",
    })?;
    let l = c.l_dirty();
    let mut ln_det = T::zero();
    for i in 0..4 {
        ln_det += l[(i, i)].ln();
    }
    ln_det *= T::lit(2.0);
    Ok(-(nu.dot(&c.solve(nu)) + ln_det) * T::lit(0.5))
}

/// [`log_density`] of an innovation.
pub(super) fn log_likelihood<T: Real>(inn: &Innovation<T>) -> Result<T, Error> {
    log_density(&inn.s, &inn.nu)
}

/// K = P G^T S^{-1} (eq. KalmanGain).
#[inline(never)]
fn gain<T: Real>(p: &Matrix6<T>, g: &Matrix4x6<T>, s: &Matrix4<T>) -> Result<Matrix6x4<T>, Error> {
    let c = crate::linalg::cholesky(s).ok_or(Error::NotPositiveDefinite {
        what: "innovation covariance",
    })?;
    // K^T = S^{-1} G P
    Ok(c.solve(&(g * p)).transpose())
}

/// The iterated EKF update of `prior` = (x\[n|n-1\], C\[n|n-1\]) (by reference: no copy of
/// it on the frames) with measurement `z` (eq. StateTracking, KalmanGain, CovPosteriorMSE),
/// `iterations` Gauss-Newton steps on g_n (1 = the plain EKF):
/// x_{i+1} = x\[n|n-1\] + K_i (z - g(x_i) - G_i (x\[n|n-1\] - x_i)), K_i at G_i = dg/dx(x_i); the
/// covariance in Joseph form C = (I - K G) C\[n|n-1\] (I - K G)^T + K Q_beta K^T, symmetrised.
/// `inn` is the innovation at the prior (computed by the caller, which gates on it), replaced by
/// each iteration's (in place: no copy of it on this frame); `r` the noise diagonal, floored by
/// [`innovation`].
pub(super) fn iterated_update<T: Real>(
    config: &TrackerConfig<T>,
    prior: (&TargetState<T>, &Matrix6<T>),
    z: &Measurement<T>,
    own: &OwnState<T>,
    inn: &mut Innovation<T>,
    r: &mut Vector4<T>,
) -> Result<Gaussian<T>, Error> {
    let mut g = Gaussian {
        x: *prior.0,
        p: *prior.1,
    };
    iterated_update_into(config, prior, z, own, inn, r, (&mut g.x, &mut g.p))?;
    Ok(g)
}

/// [`iterated_update`] written into `post` = (x, C) (left as they were on an error: they are
/// written only once every step has succeeded), e.g. the tracker's own posterior.
pub(super) fn iterated_update_into<T: Real>(
    config: &TrackerConfig<T>,
    prior: (&TargetState<T>, &Matrix6<T>),
    z: &Measurement<T>,
    own: &OwnState<T>,
    inn: &mut Innovation<T>,
    r: &mut Vector4<T>,
    post: (&mut TargetState<T>, &mut Matrix6<T>),
) -> Result<(), Error> {
    let (x_prior, p_prior) = prior;
    let mut x = *x_prior;
    let mut k = Matrix6x4::zeros();
    for it in 0..config.iterations {
        if it > 0 {
            innovation_into(config.azimuth, z, &x, p_prior, own, r, inn)?;
            // Gauss-Newton: nu_i = z - g(x_i) - G_i (x_pred - x_i)
            inn.nu -= inn.lin.jacobian * (x_prior - x);
        }
        k = gain(p_prior, &inn.lin.jacobian, &inn.s)?;
        x = x_prior + k * inn.nu;
    }
    let i_kg = Matrix6::identity() - k * inn.lin.jacobian;
    let p = i_kg * p_prior * i_kg.transpose() + k * Matrix4::from_diagonal(r) * k.transpose();
    *post.0 = x;
    *post.1 = (p + p.transpose()) * T::lit(0.5);
    Ok(())
}

/// The E-UAV position the measurement `z` implies, clamped to the prediction (range within
/// +-50 %, sines within [-1, 1]); the azimuth is the predicted one under the printed model.
pub(super) fn measured_position<T: Real>(
    z: &Measurement<T>,
    x_pred: &TargetState<T>,
    own: &OwnState<T>,
    model: AzimuthModel,
) -> Vector3<T> {
    let dq = position(x_pred) - own.q;
    let r_pred = dq.norm_squared().root();
    let half = T::lit(0.5);
    let r = z[0].at_least(r_pred * half).at_most(r_pred * T::lit(1.5));
    let sin_phi = z[3].at_least(-T::one()).at_most(T::one());
    let cos_phi = (T::one() - sin_phi * sin_phi).at_least(T::zero()).root();
    let theta = match model {
        AzimuthModel::Full => z[2],
        AzimuthModel::PrintedSine => dq.x.atan2(dq.y),
    };
    let (s, c) = theta.sin_cos();
    own.q + Vector3::new(r * cos_phi * s, r * cos_phi * c, r * sin_phi)
}
