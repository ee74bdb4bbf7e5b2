//! UAV states: alpha_b = [q_b; v_b] of the I-UAV (from its INS) and alpha_e = [q_e; v_e] of the
//! E-UAV (tracked). Positions in m, velocities in m/s.

use crate::{finite, Error, Real};
use nalgebra::{Vector3, Vector6};

/// Largest |state component| (m, m/s) the tracker and the sensing model accept: beyond it the
/// track is meaningless and the covariance would overflow `f32` within a few predictions.
pub const MAX_STATE: f64 = 1e9;

/// `x` if it is a state component the core accepts: finite ([`Error::NonFinite`]) and within
/// +-[`MAX_STATE`] ([`Error::OutOfRange`]), the error naming `what`.
pub(crate) fn bounded<T: Real>(x: T, what: &'static str) -> Result<T, Error> {
    if finite(x, what)?.abs() > T::lit(MAX_STATE) {
        return Err(Error::OutOfRange { what });
    }
    Ok(x)
}

/// State of the E-UAV alpha_e = [x, y, z, vx, vy, vz] (eq. StateEvolution).
pub type TargetState<T> = Vector6<T>;

/// Own state of the I-UAV, alpha_b: position and velocity from the INS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OwnState<T> {
    /// Position q_b (m).
    pub q: Vector3<T>,
    /// Velocity (m/s).
    pub v: Vector3<T>,
}

impl<T: crate::Real> OwnState<T> {
    /// The state in another scalar type ([`crate::cast`]).
    pub fn cast<U: crate::Real>(&self) -> OwnState<U> {
        OwnState {
            q: self.q.map(crate::cast),
            v: self.v.map(crate::cast),
        }
    }
}

/// Position part q of a target state.
#[inline]
pub fn position<T: crate::Real>(alpha: &TargetState<T>) -> Vector3<T> {
    alpha.fixed_rows::<3>(0).into_owned()
}

/// Velocity part of a target state.
#[inline]
pub fn velocity<T: crate::Real>(alpha: &TargetState<T>) -> Vector3<T> {
    alpha.fixed_rows::<3>(3).into_owned()
}
