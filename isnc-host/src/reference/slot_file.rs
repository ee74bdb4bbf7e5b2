//! Slot allocation problems as data.
//!
//! A [`SlotFile`] is one slot's robust resource allocation problem as JSON, exactly the core's
//! [`SlotProblem`] the flight pipeline built for the slot (`isnc_core::onboard::Onboard::
//! problem_into`, the one place it is made): the parameters (Table I in its file form) and the
//! mission's omega, the user channels h_k\[n\] (one per user), the predicted wiretap channel
//! h^_be\[n|n-1\] and its error bound sigma_h^2, the steering vector a toward the predicted
//! E-UAV, and the posterior information as a function of the AN's gain g = |a^H w_e|^2:
//! C_e^{-1}\[n\](g) = C_e^{-1}\[n|n-1\] + g `per_gain` (eq. CovPosteriorMSEInverse), given as the
//! prediction covariance `prior_covariance` and `per_gain` = kappa G^T D G. Complex vectors are
//! `{"re": [...], "im": [...]}`, matrices rows of numbers. [`SlotFile::to_problem`] reads the
//! problem back, checked.
//!
//! **Where slots come from.** `isnc check allocation` and `isnc slot dump` take them from the
//! planned slots of closed-loop runs (`crate::sim::slots`).

use crate::error::{Error, Result};
use isnc_core::allocation::{EllipsoidSet, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::params::{Params, M_TX};
use isnc_core::tracking::PosteriorInformation;
use isnc_core::K_MAX;
use nalgebra::{Complex, Matrix6};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A complex vector as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CVec {
    /// Real parts.
    pub re: Vec<f64>,
    /// Imaginary parts.
    pub im: Vec<f64>,
}

impl CVec {
    /// From a transmit-space vector.
    pub fn from_steering(v: &Steering<f64>) -> Self {
        Self {
            re: v.iter().map(|c| c.re).collect(),
            im: v.iter().map(|c| c.im).collect(),
        }
    }

    /// To a transmit-space vector (16 entries), naming `what` in errors.
    pub fn to_steering(&self, what: &str) -> std::result::Result<Steering<f64>, String> {
        if self.re.len() != M_TX || self.im.len() != M_TX {
            return Err(format!(
                "{what}: expected {M_TX} re and im entries, got {} and {}",
                self.re.len(),
                self.im.len()
            ));
        }
        Ok(Steering::from_fn(|i, _| {
            Complex::new(self.re[i], self.im[i])
        }))
    }
}

/// Where the slot came from (provenance only; the allocation does not read it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// I-UAV position q_b\[n\] (m), as planned.
    pub q_b: [f64; 3],
    /// I-UAV velocity (m/s), as planned.
    pub v_b: [f64; 3],
    /// Predicted E-UAV state alpha_e\[n|n-1\].
    pub alpha_e_pred: [f64; 6],
    /// True E-UAV position q_e\[n\] (m).
    pub q_e_true: [f64; 3],
}

/// One slot's allocation problem as written to / read from JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotFile {
    /// Free text: how the slot was made.
    pub source: String,
    /// System parameters (Table I, file form).
    pub params: Params<f64>,
    /// omega >= 0 of eq. ProblemFormulation.
    pub omega: f64,
    /// User channels h_k\[n\], one per user (K entries).
    pub channels: Vec<CVec>,
    /// Predicted wiretap channel h^_be\[n|n-1\].
    pub h_be: CVec,
    /// Bound on the squared prediction error |dh|^2.
    pub sigma_h2: f64,
    /// Steering vector a toward the predicted E-UAV.
    pub a_e: CVec,
    /// Prediction covariance C_e\[n|n-1\] (6 x 6, rows).
    pub prior_covariance: Vec<Vec<f64>>,
    /// Information per unit of AN gain, kappa G^T D G (6 x 6, rows; symmetric positive
    /// semidefinite).
    pub per_gain: Vec<Vec<f64>>,
    /// Provenance.
    #[serde(default)]
    pub geometry: Option<Geometry>,
    /// The covariance's uncertainty set C3 is robust over (ISNC-E's slots); absent: the
    /// paper's ball of radius sigma_h.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set: Option<SetFile>,
}

/// The uncertainty set S = { M z + r : |z| <= 1, |r| <= rho } as JSON
/// (`isnc_core::allocation::EllipsoidSet`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetFile {
    /// The three columns of M = kappa J L (16 entries each).
    pub m: Vec<CVec>,
    /// The residual ball's radius rho.
    pub rho: f64,
}

impl SetFile {
    fn of(set: &EllipsoidSet<f64>) -> Self {
        Self {
            m: (0..3)
                .map(|j| CVec::from_steering(&set.m.column(j).into_owned()))
                .collect(),
            rho: set.rho,
        }
    }

    fn to_set(&self) -> std::result::Result<EllipsoidSet<f64>, String> {
        if self.m.len() != 3 {
            return Err(format!("set.m: expected 3 columns, got {}", self.m.len()));
        }
        let mut m = nalgebra::SMatrix::<Complex<f64>, M_TX, 3>::zeros();
        for (j, c) in self.m.iter().enumerate() {
            m.set_column(j, &c.to_steering(&format!("set.m[{j}]"))?);
        }
        Ok(EllipsoidSet { m, rho: self.rho })
    }
}

fn matrix<const R: usize, const C: usize>(
    rows: &[Vec<f64>],
    what: &str,
) -> std::result::Result<nalgebra::SMatrix<f64, R, C>, String> {
    if rows.len() != R || rows.iter().any(|r| r.len() != C) {
        return Err(format!("{what}: expected {R} rows of {C} numbers"));
    }
    Ok(nalgebra::SMatrix::from_fn(|i, j| rows[i][j]))
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

impl SlotFile {
    /// The file of `problem` (as a pipeline built it), with its provenance.
    pub fn of(problem: &SlotProblem<f64>, source: String, geometry: Option<Geometry>) -> Self {
        let users = problem.params.users;
        Self {
            source,
            params: problem.params,
            omega: problem.omega,
            channels: problem.h[..users].iter().map(CVec::from_steering).collect(),
            h_be: CVec::from_steering(&problem.h_be),
            sigma_h2: problem.sigma_h2,
            a_e: CVec::from_steering(&problem.a_e),
            prior_covariance: rows(&problem.info.prior_covariance),
            per_gain: rows(&problem.info.per_gain),
            geometry,
            set: problem.set.as_ref().map(SetFile::of),
        }
    }

    /// The uncertainty scaled by `scale` in its quadratic size: sigma_h^2 times `scale`, the
    /// set's M and rho times its square root ([`EllipsoidSet::scaled`]). A malformed set is left
    /// as it is ([`SlotFile::to_problem`] refuses it, naming the field).
    pub fn scale_uncertainty(&mut self, scale: f64) {
        self.sigma_h2 *= scale;
        if let Some(set) = &mut self.set {
            if let Ok(s) = set.to_set() {
                *set = SetFile::of(&s.scaled(scale.sqrt()));
            }
        }
    }

    /// Reads a slot file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Slot {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The core's problem; `path` names the file in errors. Both allocators read a slot file
    /// through here, so both refuse the same files (`SlotFile::check_values`): a malformed
    /// shape, a non-finite or negative value where none may be, a covariance that is not
    /// symmetric positive definite, an information that is not symmetric positive
    /// semidefinite, or a value the f32 core cannot represent, each with the field named.
    pub fn to_problem(&self, path: &Path) -> Result<SlotProblem<f64>> {
        let err = |message: String| Error::Slot {
            path: path.to_path_buf(),
            message,
        };
        let params = self.params;
        params.validate().map_err(|e| err(format!("params: {e}")))?;
        if self.channels.len() != params.users {
            return Err(err(format!(
                "channels: {} channels for params.users = {}",
                self.channels.len(),
                params.users
            )));
        }
        let mut h = [Steering::zeros(); K_MAX];
        for (i, c) in self.channels.iter().enumerate() {
            h[i] = c.to_steering(&format!("channels[{i}]")).map_err(err)?;
        }
        let prior: Matrix6<f64> =
            matrix(&self.prior_covariance, "prior_covariance").map_err(err)?;
        let per_gain: Matrix6<f64> = matrix(&self.per_gain, "per_gain").map_err(err)?;
        let h_be = self.h_be.to_steering("h_be").map_err(err)?;
        let a_e = self.a_e.to_steering("a_e").map_err(err)?;
        self.check_values(
            &h[..params.users],
            &h_be,
            &a_e,
            &[("prior_covariance", &prior), ("per_gain", &per_gain)],
        )
        .map_err(err)?;
        if prior.cholesky().is_none() {
            return Err(err("prior_covariance: not positive definite".into()));
        }
        let lowest = per_gain.symmetric_eigenvalues().min();
        if lowest < -1e-9 * per_gain.amax() {
            return Err(err(format!(
                "per_gain: not positive semidefinite (an eigenvalue of {lowest:e})"
            )));
        }
        let problem = SlotProblem {
            params,
            omega: self.omega,
            h,
            h_be,
            sigma_h2: self.sigma_h2,
            info: PosteriorInformation {
                prior_covariance: prior,
                per_gain,
            },
            a_e,
            set: self
                .set
                .as_ref()
                .map(SetFile::to_set)
                .transpose()
                .map_err(err)?,
        };
        problem.validate().map_err(|e| err(e.to_string()))?;
        // The flight computer's view: the same problem in f32 must pass the core's own checks
        // (a catch-all behind the per-field ones above, e.g. for an information matrix whose
        // product overflows f32).
        problem
            .cast::<f32>()
            .validate()
            .map_err(|e| err(format!("not representable in the f32 core: {e}")))?;
        Ok(problem)
    }

    /// The per-value checks of [`SlotFile::to_problem`], each naming its field: every number
    /// finite; `omega` and `sigma_h2` not negative; the matrices symmetric; and every value
    /// within what the f32 core represents: entries, and the vectors' squared norms, below
    /// `f32::MAX`, and each channel's SNR p_max |h|^2 / sigma^2 (what the core's SINRs are made
    /// of) too.
    fn check_values(
        &self,
        h: &[Steering<f64>],
        h_be: &Steering<f64>,
        a_e: &Steering<f64>,
        matrices: &[(&str, &Matrix6<f64>)],
    ) -> std::result::Result<(), String> {
        let limit = f64::from(f32::MAX);
        let number = |what: &str, x: f64| -> std::result::Result<(), String> {
            if !x.is_finite() {
                Err(format!("{what}: {x} is not a finite number"))
            } else if x.abs() > limit {
                Err(format!(
                    "{what}: {x:e} is beyond the f32 core's range (|x| <= {limit:.3e})"
                ))
            } else {
                Ok(())
            }
        };
        let not_negative = |what: &str, x: f64| -> std::result::Result<(), String> {
            number(what, x)?;
            if x < 0.0 {
                return Err(format!("{what}: {x} must not be negative"));
            }
            Ok(())
        };
        let p = &self.params;
        let vector = |what: &str, v: &Steering<f64>, noise: Option<f64>| {
            for (i, z) in v.iter().enumerate() {
                number(&format!("{what}[{i}].re"), z.re)?;
                number(&format!("{what}[{i}].im"), z.im)?;
            }
            let norm2: f64 = v.iter().map(|z| z.norm_sqr()).sum();
            number(&format!("{what}: |{what}|^2"), norm2)?;
            if let Some(noise) = noise {
                number(
                    &format!("{what}: the SNR p_max |{what}|^2 / noise"),
                    p.p_max * norm2 / noise,
                )?;
            }
            Ok::<(), String>(())
        };
        for (k, hk) in h.iter().enumerate() {
            vector(&format!("channels[{k}]"), hk, Some(p.noise_user))?;
        }
        vector("h_be", h_be, Some(p.noise_eve))?;
        vector("a_e", a_e, None)?;
        not_negative("sigma_h2", self.sigma_h2)?;
        not_negative("omega", self.omega)?;
        for (name, m) in matrices {
            let scale = m.amax();
            for i in 0..6 {
                for j in 0..6 {
                    number(&format!("{name}[{i}][{j}]"), m[(i, j)])?;
                    if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                        return Err(format!(
                            "{name}: not symmetric ([{i}][{j}] = {}, [{j}][{i}] = {})",
                            m[(i, j)],
                            m[(j, i)]
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}
