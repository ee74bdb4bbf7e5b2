//! The mission of a run: the parameters Table I gives as ranges and Section IV sweeps (lambda,
//! omega), the navigation look-ahead L and the coverage setting of the error bound. A scenario
//! file gives a default mission; a run may set its own (`isnc reproduce` sweeps lambda, omega,
//! L and the margin).

use crate::bound::BoundInput;
use crate::{Error, Real, L_MAX};

/// What the I-UAV is asked to trade in a run (docs/design.md §2).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Mission<T> {
    /// lambda in (-1, 1) of eq. Navigation_Destination: the destination point moves from the
    /// GUs' centroid (0) toward the predicted E-UAV (-> 1), or away from it (< 0).
    pub chase: T,
    /// omega >= 0 of eq. ProblemFormulation: the weight of the tracking MSE against the
    /// securely served users.
    pub omega: T,
    /// The navigation look-ahead L, 1 ..= [`L_MAX`] (eq. NavProblemFormulationII).
    pub look_ahead: usize,
    /// Factor > 0 on the DNN's sigma_h^2 (1 = the network as trained): a coverage setting of
    /// the bound, traded against securely served users.
    pub bound_margin: T,
    /// What the bound's network is fed: the whole predicted position covariance with the
    /// calibrated margin (the default), or the paper's diagonal without it.
    pub bound_input: BoundInput,
    /// What the leakage constraint C3 is robust over: the paper's ball of radius sigma_h (the
    /// default), or the set shaped by the tracker's covariance (ISNC-E, beyond the paper).
    #[cfg_attr(feature = "serde", serde(default))]
    pub uncertainty: Uncertainty,
}

/// The uncertainty set of the wiretap prediction error that the allocation is robust over
/// ([`Mission::uncertainty`]; docs/design.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum Uncertainty {
    /// The paper's ball |dh|^2 <= sigma_h^2, sigma_h^2 from the bound's network (eq. C3).
    #[default]
    Ball,
    /// ISNC-E: the position error's ellipsoid through the channel's Jacobian plus a residual
    /// ball, built on board from the prediction ([`crate::allocation::EllipsoidSet::around`]) and
    /// allocated over by [`crate::allocation::allocate_over_set`].
    Ellipsoid,
}

impl<T: Real> Mission<T> {
    /// Section IV's default: lambda = 0.5, omega = 0, L = 5, the bound as trained (fed the
    /// whole covariance).
    pub fn paper() -> Self {
        Self {
            chase: T::lit(0.5),
            omega: T::zero(),
            look_ahead: 5,
            bound_margin: T::one(),
            bound_input: BoundInput::Covariance,
            uncertainty: Uncertainty::Ball,
        }
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        if !self.chase.is_finite() || self.chase.abs() >= T::one() {
            return bad("chase", "lambda must lie in (-1, 1)");
        }
        if !self.omega.is_finite() || self.omega < T::zero() {
            return bad("omega", "must be finite and not negative");
        }
        if self.look_ahead == 0 || self.look_ahead > L_MAX {
            return bad("look_ahead", "must be between 1 and L_MAX = 8");
        }
        if !(self.bound_margin.is_finite() && self.bound_margin > T::zero()) {
            return bad("bound_margin", "must be positive and finite");
        }
        Ok(())
    }

    /// The same mission in another scalar type.
    pub fn cast<U: Real>(&self) -> Mission<U> {
        Mission {
            chase: U::lit(self.chase.to_f64()),
            omega: U::lit(self.omega.to_f64()),
            look_ahead: self.look_ahead,
            bound_margin: U::lit(self.bound_margin.to_f64()),
            bound_input: self.bound_input,
            uncertainty: self.uncertainty,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_field() {
        Mission::<f64>::paper().validate().unwrap();
        let field = |m: Mission<f32>| match m.validate() {
            Err(Error::InvalidParameter { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        let p = Mission::<f32>::paper();
        assert_eq!(field(Mission { chase: 1.0, ..p }), "chase");
        assert_eq!(field(Mission { omega: -0.5, ..p }), "omega");
        assert_eq!(field(Mission { look_ahead: 9, ..p }), "look_ahead");
        assert_eq!(field(Mission { look_ahead: 0, ..p }), "look_ahead");
        assert_eq!(
            field(Mission {
                bound_margin: 0.0,
                ..p
            }),
            "bound_margin"
        );
        assert_eq!(
            field(Mission {
                bound_margin: f32::NAN,
                ..p
            }),
            "bound_margin"
        );
    }
}
