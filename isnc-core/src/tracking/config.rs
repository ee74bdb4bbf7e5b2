//! The tracker's configuration: the motion model ([`TrackerModel`]), the measurement noise
//! geometry, the gate and the track-loss policy.

use crate::sensing::AzimuthModel;
use crate::{Error, Real};
use nalgebra::{Vector3, Vector6};

/// Where the filter evaluates the measurement noise covariance Q_beta. File form:
/// `"predicted"`, `"measured-clamped"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum NoiseGeometry {
    /// At the predicted E-UAV position with the planned AN beam (default, docs/design.md §3).
    #[default]
    Predicted,
    /// The paper's reading: at the measured range and angles, clamped to the prediction
    /// (range within +-50 %, sines within [-1, 1]).
    MeasuredClamped,
}

/// The E-UAV motion model of the filter. File form: `model = "cv"`, or a two-mode model with
/// its parameters as a table, `[tracker.model.imm]` (or `.gpb1`) with the keys of
/// [`ImmConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: Real + serde::Serialize",
        deserialize = "T: Real + serde::Deserialize<'de>"
    ))
)]
pub enum TrackerModel<T> {
    /// eq. StateEvolution as printed: alpha\[n\] = F alpha\[n-1\] + v, v ~ N(0, Q_alpha) with
    /// Q_alpha = diag([`TrackerConfig::process_noise`]). One filter.
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "cv"))]
    ConstantVelocity,
    /// An interacting multiple model ([`ImmConfig`]): a quiet constant-velocity mode and a
    /// velocity-jump (manoeuvre) mode, mixed by a Markov chain. Two filters.
    #[cfg_attr(feature = "serde", serde(rename = "imm"))]
    Imm(ImmConfig<T>),
    /// The same two-mode model estimated with one filter: the first-order generalised
    /// pseudo-Bayesian estimator (GPB1; Bar-Shalom, Li, Kirubarajan, Estimation with Applications
    /// to Tracking and Navigation, 11.6), whose mode-conditioned predictions share the mean
    /// F alpha\[n-1\] and differ only in Q_j, merged before the update with the modes' posterior
    /// probabilities (`model`). One update: the cost of the constant-velocity model plus two
    /// 4 x 4 likelihoods.
    #[cfg_attr(feature = "serde", serde(rename = "gpb1"))]
    Gpb1(ImmConfig<T>),
}

impl<T> TrackerModel<T> {
    /// The two-mode model's configuration (the IMM and GPB1; None for constant velocity).
    pub fn modes(&self) -> Option<&ImmConfig<T>> {
        match self {
            TrackerModel::ConstantVelocity => None,
            TrackerModel::Imm(c) | TrackerModel::Gpb1(c) => Some(c),
        }
    }
}

/// The two-mode IMM matched to an E-UAV that flies constant velocity between waypoints and
/// changes its velocity abruptly at them.
///
/// * Mode 0 (quiet): eq. StateEvolution with Q_0 = diag(`quiet_noise`).
/// * Mode 1 (jump): the velocity jumps by dv ~ N(0, diag(`jump_variance`)) at a time tau
///   uniform in the slot, so the state error is (dv (delta - tau), dv) and
///   Q_1 = Q_0 + [[delta^2/3 J, delta/2 J], [delta/2 J, J]], J = diag(`jump_variance`).
/// * Mode transitions per slot: P(0 -> 1) = `switch_prob`, P(1 -> 1) = `stay_prob`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        deny_unknown_fields,
        bound(
            serialize = "T: Real + serde::Serialize",
            deserialize = "T: Real + serde::Deserialize<'de>"
        )
    )
)]
pub struct ImmConfig<T> {
    /// Diagonal of the quiet mode's process noise Q_0 (m^2, m^2/s^2).
    pub quiet_noise: Vector6<T>,
    /// Per-axis variance of a velocity jump, diag J (m^2/s^2).
    pub jump_variance: Vector3<T>,
    /// Probability per slot that a quiet slot is followed by a jump, in (0, 1).
    pub switch_prob: T,
    /// Probability that a jump slot is followed by another, in [0, 1).
    pub stay_prob: T,
}

impl<T: Real> ImmConfig<T> {
    /// Matched to the E-UAV of the paper scenario: Q_0 = 0.01 I (the truth has none between
    /// waypoints; the floor keeps the quiet mode responsive to linearisation error and to a
    /// jump the mode probabilities missed at low SNR), jumps of sd 4 m/s horizontally and
    /// 1 m/s vertically (3-8 m/s velocity changes: E|dv|^2 ~ 32 (m/s)^2 over two axes), one
    /// jump every ~14 slots (K = 10 waypoints over 187 slots is one per ~19; the margin keeps
    /// C\[n|n-1\] wide enough at the turns) and a jump slot followed by another with
    /// probability 0.3 (the lateral velocity is learnt over a few slots).
    ///
    /// Measured in `isnc reproduce` over seeds 1-10 (lambda = 0.5, L = 5, served users /
    /// leakage violations over all 22 runs of a seed, summed over the seeds): this setting
    /// 7.13 / 0; P(0 -> 1) = 0.05 with Q_0 = 0.01 I: 7.38 / 11 (6 seeds); P(0 -> 1) = 0.1:
    /// 6.88 / 0; the constant-velocity model 6.57 / 10.
    pub fn matched() -> Self {
        Self {
            quiet_noise: Vector6::repeat(T::lit(0.01)),
            jump_variance: Vector3::new(T::lit(16.0), T::lit(16.0), T::one()),
            switch_prob: T::lit(0.07),
            stay_prob: T::lit(0.3),
        }
    }

    /// Stationary probability of the jump mode, p01 / (p01 + p10).
    pub fn stationary_jump(&self) -> T {
        self.switch_prob / (self.switch_prob + T::one() - self.stay_prob)
    }

    fn cast<U: Real>(&self) -> ImmConfig<U> {
        ImmConfig {
            quiet_noise: self.quiet_noise.map(|q| U::lit(q.to_f64())),
            jump_variance: self.jump_variance.map(|q| U::lit(q.to_f64())),
            switch_prob: U::lit(self.switch_prob.to_f64()),
            stay_prob: U::lit(self.stay_prob.to_f64()),
        }
    }

    fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        if self
            .quiet_noise
            .iter()
            .chain(self.jump_variance.iter())
            .any(|q| !q.is_finite() || *q < T::zero())
        {
            return bad(
                "quiet_noise",
                "noise variances must be finite and non-negative",
            );
        }
        if !(self.switch_prob > T::zero() && self.switch_prob < T::one()) {
            return bad("switch_prob", "must lie in (0, 1)");
        }
        if !(self.stay_prob >= T::zero() && self.stay_prob < T::one()) {
            return bad("stay_prob", "must lie in [0, 1)");
        }
        Ok(())
    }
}

/// Configuration of the tracker. The slot duration delta is not part of it: it is
/// [`crate::params::Params::slot_s`], given to [`super::Tracker::new`].
///
/// File form (the `serde` feature): these field names, `gate` as `gate_nis`; `model` (default
/// `"cv"`), `gate_nis` and `lost_position_trace` may be absent (`None`: no gate, no loss).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        deny_unknown_fields,
        bound(
            serialize = "T: Real + serde::Serialize",
            deserialize = "T: Real + serde::Deserialize<'de>"
        )
    )
)]
pub struct TrackerConfig<T> {
    /// The motion model.
    #[cfg_attr(feature = "serde", serde(default))]
    pub model: TrackerModel<T>,
    /// Diagonal of the process noise Q_alpha (m^2, m^2/s^2) of the constant-velocity model
    /// (unused by the IMM, which has its own in [`ImmConfig`]).
    pub process_noise: Vector6<T>,
    /// Azimuth row of the measurement model.
    pub azimuth: AzimuthModel,
    /// Where Q_beta is evaluated.
    pub noise_geometry: NoiseGeometry,
    /// NIS gate threshold (chi-square quantile with 4 d.o.f.), `None` = no gate.
    #[cfg_attr(feature = "serde", serde(rename = "gate_nis"))]
    pub gate: Option<T>,
    /// Threshold of the innovation test ratio NIS / threshold (a chi-square quantile with 4
    /// d.o.f.) above which an admitted echo widens the predicted covariance by the ratio (at
    /// most `inflation`) before the update; `None` = no widening.
    pub nis_widening: Option<T>,
    /// Factor (> 1) applied to the predicted covariance on a rejection.
    pub inflation: T,
    /// Consecutive rejections after which a measurement is accepted regardless.
    pub max_rejections: u32,
    /// Gauss-Newton iterations of the update (1 = the plain EKF).
    pub iterations: u32,
    /// Track-loss threshold on the predicted position variance Tr C_pos\[n|n-1\] (m^2); `None`
    /// disables re-initialisation.
    pub lost_position_trace: Option<T>,
    /// SNR a measurement must have, evaluated at its own (measured) geometry with the beam
    /// transmitted, to re-initialise a lost track.
    pub reinit_snr: T,
}

/// Largest [`TrackerConfig::iterations`] accepted (Gauss-Newton iterations of the update per
/// slot; the shipped scenarios use 3, and the on-board budget is measured at that).
pub const MAX_ITERATIONS: u32 = 20;

/// Largest [`TrackerConfig::max_rejections`] accepted (consecutive gate rejections before a
/// measurement is re-admitted): beyond 10 000 slots the value cannot matter.
pub const MAX_REJECTIONS: u32 = 10_000;

/// Upper 1e-6 tail of the chi-square distribution with 4 degrees of freedom.
pub const CHI2_4DOF_1E6: f64 = 33.3768;
/// Upper 5 % tail of the chi-square distribution with 4 degrees of freedom: the presets'
/// threshold of the innovation test ratio ([`TrackerConfig::nis_widening`]).
pub const CHI2_4DOF_095: f64 = 9.4877;

impl<T: Real> TrackerConfig<T> {
    /// docs/design.md §3 defaults: the constant-velocity model with Q_alpha = diag(0.1, 0.1, 0.1,
    /// 1, 1, 1), full azimuth, noise at the predicted geometry, gate at the 1 - 1e-6 quantile (NIS
    /// 33.4) with inflation 4 and re-admission after 3 rejections, and an iterated update with 3
    /// Gauss-Newton steps: at the paper's SNR the range is precise to ~1e-4 m, below the
    /// curvature error of linearising it at the prediction, and the plain EKF is then
    /// overconfident (NEES 10-270 in the consistency test; 3 iterations make it consistent).
    pub fn paper() -> Self {
        Self {
            model: TrackerModel::ConstantVelocity,
            process_noise: Vector6::new(
                T::lit(0.1),
                T::lit(0.1),
                T::lit(0.1),
                T::one(),
                T::one(),
                T::one(),
            ),
            azimuth: AzimuthModel::Full,
            noise_geometry: NoiseGeometry::Predicted,
            gate: Some(T::lit(CHI2_4DOF_1E6)),
            nis_widening: None,
            inflation: T::lit(4.0),
            max_rejections: 3,
            iterations: 3,
            lost_position_trace: Some(T::lit(1e4)),
            reinit_snr: T::lit(10.0),
        }
    }

    /// [`TrackerConfig::paper`] with the matched IMM ([`ImmConfig::matched`]).
    pub fn paper_imm() -> Self {
        Self {
            model: TrackerModel::Imm(ImmConfig::matched()),
            ..Self::paper()
        }
    }

    /// The same configuration in another scalar type.
    pub fn cast<U: Real>(&self) -> TrackerConfig<U> {
        TrackerConfig {
            model: match &self.model {
                TrackerModel::ConstantVelocity => TrackerModel::ConstantVelocity,
                TrackerModel::Imm(c) => TrackerModel::Imm(c.cast()),
                TrackerModel::Gpb1(c) => TrackerModel::Gpb1(c.cast()),
            },
            process_noise: self.process_noise.map(|q| U::lit(q.to_f64())),
            azimuth: self.azimuth,
            noise_geometry: self.noise_geometry,
            gate: self.gate.map(|g| U::lit(g.to_f64())),
            nis_widening: self.nis_widening.map(|g| U::lit(g.to_f64())),
            inflation: U::lit(self.inflation.to_f64()),
            max_rejections: self.max_rejections,
            iterations: self.iterations,
            lost_position_trace: self.lost_position_trace.map(|t| U::lit(t.to_f64())),
            reinit_snr: U::lit(self.reinit_snr.to_f64()),
        }
    }

    /// Checks every field (the IMM's too); the error names the field.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        if self
            .process_noise
            .iter()
            .any(|q| !q.is_finite() || *q < T::zero())
        {
            return bad("process_noise", "must be finite and non-negative");
        }
        if let Some(c) = self.model.modes() {
            c.validate()?;
        }
        if let Some(g) = self.gate {
            if !(g.is_finite() && g > T::zero()) {
                return bad("gate", "must be positive and finite");
            }
        }
        if let Some(g) = self.nis_widening {
            if !(g.is_finite() && g > T::zero()) {
                return bad("nis_widening", "must be positive and finite");
            }
        }
        if !(self.inflation.is_finite() && self.inflation >= T::one()) {
            return bad("inflation", "must be at least 1");
        }
        if self.iterations == 0 {
            return bad("iterations", "must be at least 1");
        }
        if self.iterations > MAX_ITERATIONS {
            return bad("iterations", "the maximum is 20");
        }
        if self.max_rejections > MAX_REJECTIONS {
            return bad("max_rejections", "the maximum is 10000");
        }
        if let Some(t) = self.lost_position_trace {
            if !(t.is_finite() && t > T::zero()) {
                return bad("lost_position_trace", "must be positive and finite");
            }
        }
        if !(self.reinit_snr.is_finite() && self.reinit_snr > T::zero()) {
            return bad("reinit_snr", "must be positive and finite");
        }
        Ok(())
    }
}
