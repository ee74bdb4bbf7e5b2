//! E-UAV tracking by an extended Kalman filter on the constant-velocity model.
//!
//! * State evolution (eq. StateEvolution): alpha_e\[n\] = F alpha_e\[n-1\] + v, F = [[I, delta I], [0, I]],
//!   v ~ N(0, Q_alpha).
//! * Prediction (eq. StatePrediction, CovarianceMatrixPrediction): alpha\[n|n-1\] = F alpha\[n-1\],
//!   C\[n|n-1\] = F C\[n-1\] F^T + Q_alpha; L-step look-ahead alpha\[n+l|n-1\] = F^{l+1} alpha\[n-1\]
//!   (eq. StatePredictionMulti-Step).
//! * Update (eq. StateTracking, KalmanGain, CovPosteriorMSE), in Joseph form
//!   C = (I - K G) C\[n|n-1\] (I - K G)^T + K Q_beta K^T, symmetrised; optionally iterated
//!   (Gauss-Newton on g_n), which helps when a lagging prediction sits far from the truth.
//! * Information form (eq. CovPosteriorMSEInverse): C^{-1}\[n\] = C^{-1}\[n|n-1\] + G^T Q^{-1} G with
//!   Q^{-1} = kappa(d) |a^H w_e|^2 D, affine in the AN beam gain ([`PosteriorInformation`]).
//!
//! **Measurement noise** is evaluated at the *predicted* geometry and the *planned* AN beam
//! (DESIGN §3: the paper's "estimated from the new measurement" let garbage measurements claim
//! tiny variances). [`NoiseGeometry::MeasuredClamped`] keeps the paper's reading as an option,
//! with the measured range clamped to within 50 % of the prediction.
//!
//! **Outliers and track loss.** An optional chi-square gate on the normalised innovation squared
//! (NIS, 4 degrees of freedom) rejects gross outliers. A rejection must never become a permanent
//! track loss (a prototype's hard gate rejected every measurement after the E-UAV's first turn):
//! on a rejection the predicted covariance is inflated by [`TrackerConfig::inflation`] and kept, so
//! the next gate is wider; after [`TrackerConfig::max_rejections`] consecutive rejections the
//! measurement is accepted anyway (with the inflated covariance). A missed echo or an echo without
//! signal (SNR = 0, e.g. zero AN power) is a predict-only slot, never an error. A track whose
//! predicted position variance exceeds [`TrackerConfig::lost_position_trace`] counts as lost and is
//! re-initialised from the next confident measurement (`Tracker::reinitialize` documents the
//! policy).

use crate::array::Steering;
use crate::params::Params;
use crate::sensing::{self, AzimuthModel, Linearization};
use crate::state::{position, OwnState, TargetState};
use crate::{finite, Error, Real};
use nalgebra::{Matrix4, Matrix4x6, Matrix6, Matrix6x4, Vector4, Vector6};

/// Where the filter evaluates the measurement noise covariance Q_beta.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoiseGeometry {
    /// At the predicted E-UAV position with the planned AN beam (default, DESIGN §3).
    #[default]
    Predicted,
    /// The paper's reading: at the measured range and angles, clamped to the prediction
    /// (range within +-50 %, sines within [-1, 1]).
    MeasuredClamped,
}

/// Configuration of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig<T> {
    /// Slot duration delta (s).
    pub slot_s: T,
    /// Diagonal of the process noise Q_alpha (m^2, m^2/s^2).
    pub process_noise: Vector6<T>,
    /// Azimuth row of the measurement model.
    pub azimuth: AzimuthModel,
    /// Where Q_beta is evaluated.
    pub noise_geometry: NoiseGeometry,
    /// NIS gate threshold (chi-square quantile with 4 d.o.f.), `None` = no gate.
    pub gate: Option<T>,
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

impl<T: Real> TrackerConfig<T> {
    /// DESIGN §3 defaults: Q_alpha = diag(0.1, 0.1, 0.1, 1, 1, 1), full azimuth, noise at the
    /// predicted geometry, gate at the 1 - 1e-6 quantile (NIS 33.4) with inflation 4 and
    /// re-admission after 3 rejections, and an iterated update with 3 Gauss-Newton steps: at the
    /// paper's SNR the range is precise to ~1e-4 m, below the curvature error of linearising it at
    /// the prediction, and the plain EKF is then overconfident (NEES 10-270 in the consistency
    /// test; 3 iterations make it consistent).
    pub fn paper(slot_s: T) -> Self {
        Self {
            slot_s,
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
            inflation: T::lit(4.0),
            max_rejections: 3,
            iterations: 3,
            lost_position_trace: Some(T::lit(1e4)),
            reinit_snr: T::lit(10.0),
        }
    }

    /// The same configuration in another scalar type.
    pub fn cast<U: Real>(&self) -> TrackerConfig<U> {
        TrackerConfig {
            slot_s: U::lit(self.slot_s.to_f64()),
            process_noise: self.process_noise.map(|q| U::lit(q.to_f64())),
            azimuth: self.azimuth,
            noise_geometry: self.noise_geometry,
            gate: self.gate.map(|g| U::lit(g.to_f64())),
            inflation: U::lit(self.inflation.to_f64()),
            max_rejections: self.max_rejections,
            iterations: self.iterations,
            lost_position_trace: self.lost_position_trace.map(|t| U::lit(t.to_f64())),
            reinit_snr: U::lit(self.reinit_snr.to_f64()),
        }
    }

    fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        if !(self.slot_s.is_finite() && self.slot_s > T::zero()) {
            return bad("slot_s", "must be positive and finite");
        }
        if self
            .process_noise
            .iter()
            .any(|q| !q.is_finite() || *q < T::zero())
        {
            return bad("process_noise", "must be finite and non-negative");
        }
        if let Some(g) = self.gate {
            if !(g.is_finite() && g > T::zero()) {
                return bad("gate", "must be positive and finite");
            }
        }
        if !(self.inflation.is_finite() && self.inflation >= T::one()) {
            return bad("inflation", "must be at least 1");
        }
        if self.iterations == 0 {
            return bad("iterations", "must be at least 1");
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

/// Upper 1e-6 tail of the chi-square distribution with 4 degrees of freedom.
pub const CHI2_4DOF_1E6: f64 = 33.3768;

/// A measurement beta_e\[n\] in internal units (see [`crate::sensing`]): [r, r_dot, azimuth, sin(phi)].
pub type Measurement<T> = Vector4<T>;

/// What the update did with the slot's echo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateKind {
    /// No echo was detected: predict-only slot.
    Missed,
    /// The echo had no signal (planned SNR not positive): predict-only slot.
    NoSignal,
    /// The measurement was used.
    Accepted,
    /// Used after the gate had rejected it [`TrackerConfig::max_rejections`] times in a row.
    Readmitted,
    /// Rejected by the gate: predict-only slot with the covariance inflated.
    Rejected,
    /// The track was lost (predicted position variance above
    /// [`TrackerConfig::lost_position_trace`]) and this confident measurement re-initialised it.
    Reinitialized,
}

/// Report of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateReport<T> {
    /// What happened.
    pub kind: UpdateKind,
    /// Normalised innovation squared nu^T S^{-1} nu (0 without a measurement).
    pub nis: T,
    /// The SNR the filter assumed for Q_beta (0 without a measurement).
    pub snr: T,
}

/// The posterior information as a function of the AN beam gain g = |a^H w_e|^2 (eq.
/// CovPosteriorMSEInverse): C^{-1}\[n\](g) = C^{-1}\[n|n-1\] + g `per_gain`. What the allocation
/// needs. The prior is kept as the covariance C\[n|n-1\] itself: its inverse is ~1e8 times
/// smaller than `per_gain` at the paper's SNR, and inverting it twice loses `f32` precision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosteriorInformation<T> {
    /// C\[n|n-1\], the predicted covariance.
    pub prior_covariance: Matrix6<T>,
    /// kappa(d) G^T D G: information per unit of beam gain (W).
    pub per_gain: Matrix6<T>,
}

impl<T: Real> PosteriorInformation<T> {
    /// The prior information C^{-1}\[n|n-1\].
    pub fn prior_information(&self) -> Result<Matrix6<T>, Error> {
        self.prior_covariance
            .cholesky()
            .map(|c| c.inverse())
            .ok_or(Error::NotPositiveDefinite {
                what: "predicted covariance",
            })
    }

    /// Posterior covariance C\[n\] = (C0^{-1} + g J1)^{-1} = (I + g C0 J1)^{-1} C0 for beam gain
    /// `gain` (W), C0 = C\[n|n-1\], J1 = `per_gain` (no inverse of C0 needed).
    pub fn covariance(&self, gain: T) -> Result<Matrix6<T>, Error> {
        let c0 = self.prior_covariance;
        let m = Matrix6::identity() + c0 * self.per_gain * gain;
        let c = m.lu().solve(&c0).ok_or(Error::NotPositiveDefinite {
            what: "posterior information",
        })?;
        Ok((c + c.transpose()) * T::lit(0.5))
    }

    /// Tracking MSE Tr C\[n\] for beam gain `gain`.
    pub fn mse(&self, gain: T) -> Result<T, Error> {
        Ok(self.covariance(gain)?.trace())
    }
}

/// The EKF tracker of the E-UAV. Per slot: [`Tracker::predict`], plan, then [`Tracker::update`].
#[derive(Debug, Clone, Copy)]
pub struct Tracker<T: Real> {
    config: TrackerConfig<T>,
    f: Matrix6<T>,
    x: Vector6<T>,
    p: Matrix6<T>,
    x_pred: Vector6<T>,
    p_pred: Matrix6<T>,
    rejections: u32,
}

/// Velocity variance (m^2/s^2) of a re-initialised track: sd 10 m/s per axis, the scale of a
/// small UAV's cruise speed (the echo measures only the line-of-sight component).
pub const REINIT_VELOCITY_VAR: f64 = 100.0;

/// Largest |state component| (m, m/s) the tracker accepts: beyond it the track is meaningless and
/// the covariance would overflow `f32` within a few predictions.
pub const MAX_STATE: f64 = 1e9;
/// Largest covariance entry the tracker accepts.
pub const MAX_COVARIANCE: f64 = 1e18;

fn check_state<T: Real>(x: &Vector6<T>, what: &'static str) -> Result<(), Error> {
    for v in x.iter() {
        finite(*v, what)?;
        if v.abs() > T::lit(MAX_STATE) {
            return Err(Error::OutOfRange { what });
        }
    }
    Ok(())
}

fn check_covariance<T: Real>(p: &Matrix6<T>, what: &'static str) -> Result<(), Error> {
    // Over the column-major slices: nalgebra's matrix iterators (`iter`, `max`) cost ~200
    // instructions per element on the Cortex-M4F, a slice ~9 (`isnc firmware-report`).
    let elems = p.as_slice();
    if elems.iter().any(|x| !x.is_finite()) {
        return Err(Error::NonFinite { what });
    }
    if elems.iter().any(|x| x.abs() > T::lit(MAX_COVARIANCE)) {
        return Err(Error::OutOfRange { what });
    }
    let pt = p.transpose();
    let mut asym = T::zero();
    let mut scale = T::zero();
    for (a, b) in elems.iter().zip(pt.as_slice()) {
        asym = asym.max((*a - *b).abs());
        scale = scale.max(a.abs());
    }
    if asym > T::lit(1e-6) * scale {
        return Err(Error::NotPositiveDefinite { what });
    }
    p.cholesky()
        .map(|_| ())
        .ok_or(Error::NotPositiveDefinite { what })
}

impl<T: Real> Tracker<T> {
    /// A tracker with initial estimate `x0` and covariance `p0` (symmetric positive definite).
    pub fn new(
        config: TrackerConfig<T>,
        x0: TargetState<T>,
        p0: Matrix6<T>,
    ) -> Result<Self, Error> {
        config.validate()?;
        check_state(&x0, "initial state")?;
        check_covariance(&p0, "initial covariance")?;
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = config.slot_s;
        }
        Ok(Self {
            config,
            f,
            x: x0,
            p: p0,
            x_pred: x0,
            p_pred: p0,
            rejections: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig<T> {
        &self.config
    }

    /// Posterior estimate alpha_e\[n\] (after the last update).
    pub fn estimate(&self) -> &TargetState<T> {
        &self.x
    }

    /// Posterior covariance C_e\[n\].
    pub fn covariance(&self) -> &Matrix6<T> {
        &self.p
    }

    /// Prediction alpha_e\[n|n-1\] of the current slot (valid after [`Tracker::predict`]).
    pub fn predicted(&self) -> &TargetState<T> {
        &self.x_pred
    }

    /// Prediction covariance C_e\[n|n-1\].
    pub fn predicted_covariance(&self) -> &Matrix6<T> {
        &self.p_pred
    }

    /// Consecutive gate rejections so far.
    pub fn rejections(&self) -> u32 {
        self.rejections
    }

    /// Starts slot n: eq. StatePrediction and CovarianceMatrixPrediction from the posterior of n-1.
    pub fn predict(&mut self) {
        self.x_pred = self.f * self.x;
        self.p_pred = self.f * self.p * self.f.transpose()
            + Matrix6::from_diagonal(&self.config.process_noise);
        self.p_pred = (self.p_pred + self.p_pred.transpose()) * T::lit(0.5);
    }

    /// alpha_e\[n+l|n-1\] = F^{l+1} alpha_e\[n-1\] (eq. StatePredictionMulti-Step): the
    /// constant-velocity extrapolation l slots past the current prediction.
    pub fn predict_ahead(&self, l: usize) -> TargetState<T> {
        let steps = T::lit((l + 1) as f64) * self.config.slot_s;
        let mut x = self.x;
        for i in 0..3 {
            x[i] += steps * self.x[i + 3];
        }
        x
    }

    /// The posterior information of slot n as a function of the AN beam gain, linearised at the
    /// prediction, for own state `own` (eq. CovPosteriorMSEInverse).
    pub fn information(
        &self,
        params: &Params<T>,
        own: &OwnState<T>,
    ) -> Result<PosteriorInformation<T>, Error> {
        let lin = sensing::linearize(self.config.azimuth, &self.x_pred, own)?;
        let mut d = sensing::information_weights(params, self.config.azimuth, &self.x_pred, own)?;
        if !lin.azimuth_observable {
            d[2] = T::zero();
        }
        let kappa = sensing::snr_coefficient(params, (position(&self.x_pred) - own.q).norm());
        let gt_d = lin.jacobian.transpose() * Matrix4::from_diagonal(&d);
        let per_gain = gt_d * lin.jacobian * kappa;
        Ok(PosteriorInformation {
            prior_covariance: self.p_pred,
            per_gain,
        })
    }

    /// Ends slot n: the EKF update with the echo `z` (None = missed), taken from own state `own`
    /// with the AN beam `w_e` actually planned. Without a usable echo the posterior is the
    /// prediction. On error the tracker is left at the prediction (a predict-only slot).
    pub fn update(
        &mut self,
        params: &Params<T>,
        z: Option<&Measurement<T>>,
        own: &OwnState<T>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        self.x = self.x_pred;
        self.p = self.p_pred;
        let Some(z) = z else {
            return Ok(UpdateReport {
                kind: UpdateKind::Missed,
                nis: T::zero(),
                snr: T::zero(),
            });
        };
        for i in 0..4 {
            finite(z[i], "measurement")?;
        }
        if let Some(limit) = self.config.lost_position_trace {
            let trace = self.p_pred[(0, 0)] + self.p_pred[(1, 1)] + self.p_pred[(2, 2)];
            if trace > limit {
                if let Some(report) = self.reinitialize(params, z, own, w_e)? {
                    return Ok(report);
                }
            }
        }
        let q_pred = position(&self.x_pred);
        let q_noise = match self.config.noise_geometry {
            NoiseGeometry::Predicted => q_pred,
            NoiseGeometry::MeasuredClamped => {
                measured_position(z, &self.x_pred, own, self.config.azimuth)
            }
        };
        let snr = sensing::mf_snr(params, &own.q, &q_noise, w_e)?;
        if !snr.is_finite() || snr <= T::zero() {
            return Ok(UpdateReport {
                kind: UpdateKind::NoSignal,
                nis: T::zero(),
                snr: T::zero(),
            });
        }
        let mut noise_state = self.x_pred;
        noise_state.fixed_rows_mut::<3>(0).copy_from(&q_noise);
        // Q_beta: c_i / SNR (floored in `innovation` at the arithmetic's precision).
        let mut r =
            sensing::unit_snr_variances(params, self.config.azimuth, &noise_state, own)? / snr;

        let mut p_pred = self.p_pred;
        let mut kind = UpdateKind::Accepted;
        let mut inn = self.innovation(z, &self.x_pred, &p_pred, own, &mut r)?;
        let mut nis = nis_of(&inn.s, &inn.nu)?;
        if let Some(gate) = self.config.gate {
            if nis > gate {
                // Inflate, but not past the track-loss level: a lost track gains nothing from a
                // wider gate, and repeated cycles would grow the covariance geometrically.
                let trace = p_pred[(0, 0)] + p_pred[(1, 1)] + p_pred[(2, 2)];
                let cap = self
                    .config
                    .lost_position_trace
                    .unwrap_or(T::lit(MAX_COVARIANCE));
                let factor = self.config.inflation.min((cap / trace).max(T::one()));
                p_pred *= factor;
                inn = self.innovation(z, &self.x_pred, &p_pred, own, &mut r)?;
                nis = nis_of(&inn.s, &inn.nu)?;
                if nis > gate {
                    self.rejections += 1;
                    if self.rejections <= self.config.max_rejections {
                        self.p_pred = p_pred;
                        self.p = p_pred;
                        return Ok(UpdateReport {
                            kind: UpdateKind::Rejected,
                            nis,
                            snr,
                        });
                    }
                    kind = UpdateKind::Readmitted;
                }
            }
        }
        self.rejections = 0;

        // Iterated (Gauss-Newton) update; one iteration is the plain EKF of eq. StateTracking.
        let mut x = self.x_pred;
        let mut k = Matrix6x4::zeros();
        for it in 0..self.config.iterations {
            if it > 0 {
                inn = self.innovation(z, &x, &p_pred, own, &mut r)?;
                // Gauss-Newton: nu_i = z - g(x_i) - G_i (x_pred - x_i)
                inn.nu -= inn.lin.jacobian * (self.x_pred - x);
            }
            k = gain(&p_pred, &inn.lin.jacobian, &inn.s)?;
            x = self.x_pred + k * inn.nu;
        }
        let i_kg = Matrix6::identity() - k * inn.lin.jacobian;
        let p = i_kg * p_pred * i_kg.transpose() + k * Matrix4::from_diagonal(&r) * k.transpose();
        let p = (p + p.transpose()) * T::lit(0.5);
        check_state(&x, "posterior state")?;
        check_covariance(&p, "posterior covariance")?;
        self.x = x;
        self.p = p;
        Ok(UpdateReport { kind, nis, snr })
    }

    /// Track re-initialisation (documented policy): when the track is lost, a measurement whose
    /// SNR at its own geometry (measured range and angles, the transmitted beam) reaches
    /// [`TrackerConfig::reinit_snr`] restarts the filter at the measured position, with the
    /// velocity v_b + r_dot u along the line of sight (u the measured direction), position
    /// variance sigma_r^2 + r^2 (c_theta + c_phi) / SNR per axis and velocity variance
    /// [`REINIT_VELOCITY_VAR`]. Under the printed sin(theta) model the front/back sign is taken
    /// from the prediction. Returns `None` (no re-initialisation) for a weak measurement.
    fn reinitialize(
        &mut self,
        params: &Params<T>,
        z: &Measurement<T>,
        own: &OwnState<T>,
        w_e: &Steering<T>,
    ) -> Result<Option<UpdateReport<T>>, Error> {
        let r = z[0];
        if r <= T::lit(crate::array::MIN_DISTANCE_M) {
            return Ok(None);
        }
        let sin_phi = z[3].max(-T::one()).min(T::one());
        let cos_phi = (T::one() - sin_phi * sin_phi).max(T::zero()).sqrt();
        let theta = match self.config.azimuth {
            AzimuthModel::Full => z[2],
            AzimuthModel::PrintedSine => {
                let s = z[2].max(-T::one()).min(T::one());
                let c = (T::one() - s * s).max(T::zero()).sqrt();
                let front = (position(&self.x_pred) - own.q).y >= T::zero();
                s.atan2(if front { c } else { -c })
            }
        };
        let (st, ct) = theta.sin_cos();
        let u = nalgebra::Vector3::new(cos_phi * st, cos_phi * ct, sin_phi);
        let q = own.q + u * r;
        let snr = sensing::mf_snr(params, &own.q, &q, w_e)?;
        if !snr.is_finite() || snr < self.config.reinit_snr {
            return Ok(None);
        }
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&q);
        x.fixed_rows_mut::<3>(3).copy_from(&(own.v + u * z[1]));
        let mut state = x;
        state.fixed_rows_mut::<3>(3).copy_from(&own.v);
        let v = sensing::unit_snr_variances(params, self.config.azimuth, &state, own)? / snr;
        let pos_var = v[0] + r * r * (params.c_theta + params.c_phi) / snr;
        let vel_var = T::lit(REINIT_VELOCITY_VAR);
        let p = Matrix6::from_diagonal(&Vector6::new(
            pos_var, pos_var, pos_var, vel_var, vel_var, vel_var,
        ));
        check_state(&x, "re-initialised state")?;
        check_covariance(&p, "re-initialised covariance")?;
        self.x = x;
        self.p = p;
        self.rejections = 0;
        Ok(Some(UpdateReport {
            kind: UpdateKind::Reinitialized,
            nis: T::zero(),
            snr,
        }))
    }

    /// Linearisation at `x`, innovation (angle-wrapped) and its covariance S = G P G^T + R.
    /// An unobservable azimuth gets zero innovation and unit variance (no information).
    fn innovation(
        &self,
        z: &Measurement<T>,
        x: &TargetState<T>,
        p: &Matrix6<T>,
        own: &OwnState<T>,
        r: &mut Vector4<T>,
    ) -> Result<Innovation<T>, Error> {
        let lin = sensing::linearize(self.config.azimuth, x, own)?;
        let mut nu = z - lin.g;
        if self.config.azimuth == AzimuthModel::Full {
            nu[2] = sensing::wrap_angle(nu[2]);
        }
        if !lin.azimuth_observable {
            nu[2] = T::zero();
            r[2] = T::one();
        }
        let gpg = lin.jacobian * p * lin.jacobian.transpose();
        let limit = T::default_epsilon() * T::lit(GAIN_LIMIT_EPS);
        for i in 0..4 {
            r[i] = r[i].max(limit * gpg[(i, i)]);
        }
        let s = gpg + Matrix4::from_diagonal(r);
        Ok(Innovation { lin, nu, s })
    }
}

/// Linearisation, innovation nu and its covariance S at one linearisation point.
struct Innovation<T> {
    lin: Linearization<T>,
    nu: Vector4<T>,
    s: Matrix4<T>,
}

/// Limit of the variance reduction per update and measurement row, in units of the scalar's
/// epsilon: each measurement variance is floored at `GAIN_LIMIT_EPS * epsilon * (G C G^T)_ii`.
///
/// At 72 dB SNR the range-rate variance is 1e-8 m^2/s^2 against a prior of ~1: the posterior
/// covariance's condition number then exceeds what `f32` holds (1 / epsilon = 8e6) and rounding
/// makes it indefinite. The floor keeps every update within the arithmetic: in `f32` the
/// posterior variance along a measured direction is at least 1.2e-4 of its prior (sd 3.5 mm for
/// a 0.1 m^2 prior), in `f64` 2.2e-13 of it (negligible).
pub const GAIN_LIMIT_EPS: f64 = 1000.0;

fn nis_of<T: Real>(s: &Matrix4<T>, nu: &Vector4<T>) -> Result<T, Error> {
    let c = s.cholesky().ok_or(Error::NotPositiveDefinite {
        what: "innovation covariance",
    })?;
    Ok(nu.dot(&c.solve(nu)))
}

/// K = P G^T S^{-1} (eq. KalmanGain).
fn gain<T: Real>(p: &Matrix6<T>, g: &Matrix4x6<T>, s: &Matrix4<T>) -> Result<Matrix6x4<T>, Error> {
    let c = s.cholesky().ok_or(Error::NotPositiveDefinite {
        what: "innovation covariance",
    })?;
    // K^T = S^{-1} G P
    Ok(c.solve(&(g * p)).transpose())
}

/// The E-UAV position the measurement `z` implies, clamped to the prediction (range within
/// +-50 %, sines within [-1, 1]); the azimuth is the predicted one under the printed model.
fn measured_position<T: Real>(
    z: &Measurement<T>,
    x_pred: &TargetState<T>,
    own: &OwnState<T>,
    model: AzimuthModel,
) -> nalgebra::Vector3<T> {
    let dq = position(x_pred) - own.q;
    let r_pred = dq.norm();
    let half = T::lit(0.5);
    let r = z[0].max(r_pred * half).min(r_pred * T::lit(1.5));
    let sin_phi = z[3].max(-T::one()).min(T::one());
    let cos_phi = (T::one() - sin_phi * sin_phi).max(T::zero()).sqrt();
    let theta = match model {
        AzimuthModel::Full => z[2],
        AzimuthModel::PrintedSine => dq.x.atan2(dq.y),
    };
    let (s, c) = theta.sin_cos();
    own.q + nalgebra::Vector3::new(r * cos_phi * s, r * cos_phi * c, r * sin_phi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::array::steering;
    use nalgebra::{Complex, Vector3};

    fn setup() -> (Params<f64>, Tracker<f64>, OwnState<f64>) {
        let params = Params::<f64>::table_i();
        let x0 = Vector6::new(100.0, 120.0, 50.0, 5.0, 0.0, 0.0);
        let p0 = Matrix6::from_diagonal(&Vector6::new(25.0, 25.0, 25.0, 1.0, 1.0, 1.0));
        let t = Tracker::new(TrackerConfig::paper(1.0), x0, p0).unwrap();
        let own = OwnState {
            q: Vector3::new(150.0, 150.0, 75.0),
            v: Vector3::zeros(),
        };
        (params, t, own)
    }

    fn beam_at(t: &Tracker<f64>, own: &OwnState<f64>) -> Steering<f64> {
        steering(&(position(t.predicted()) - own.q)).unwrap() * Complex::new(0.25, 0.0)
    }

    #[test]
    fn predict_follows_the_constant_velocity_model() {
        let (_, mut t, _) = setup();
        t.predict();
        assert!((t.predicted()[0] - 105.0).abs() < 1e-12);
        // C[n|n-1] = F C F^T + Q: var_x = 25 + 1 + 0.1, cov(x, vx) = 1
        assert!((t.predicted_covariance()[(0, 0)] - 26.1).abs() < 1e-12);
        assert!((t.predicted_covariance()[(0, 3)] - 1.0).abs() < 1e-12);
        assert!((t.predict_ahead(2)[0] - 115.0).abs() < 1e-12);
    }

    #[test]
    fn missed_and_silent_echoes_are_predict_only() {
        let (params, mut t, own) = setup();
        t.predict();
        let r = t.update(&params, None, &own, &beam_at(&t, &own)).unwrap();
        assert_eq!(r.kind, UpdateKind::Missed);
        assert_eq!(t.estimate(), t.predicted());
        t.predict();
        let z = crate::sensing::measure(AzimuthModel::Full, t.predicted(), &own).unwrap();
        let r = t
            .update(&params, Some(&z), &own, &Steering::zeros())
            .unwrap();
        assert_eq!(r.kind, UpdateKind::NoSignal);
        assert_eq!(t.covariance(), t.predicted_covariance());
    }

    #[test]
    fn a_good_echo_shrinks_the_covariance() {
        let (params, t, own) = setup();
        // The plain EKF: the information form linearises at the prediction, as it does.
        let mut cfg = *t.config();
        cfg.iterations = 1;
        let mut t = Tracker::new(cfg, *t.estimate(), *t.covariance()).unwrap();
        t.predict();
        let truth = t.predicted() + Vector6::new(1.0, -1.0, 0.5, 0.0, 0.0, 0.0);
        let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
        let r = t
            .update(&params, Some(&z), &own, &beam_at(&t, &own))
            .unwrap();
        assert_eq!(r.kind, UpdateKind::Accepted);
        assert!(t.covariance().trace() < 0.5 * t.predicted_covariance().trace());
        assert!((position(t.estimate()) - position(&truth)).norm() < 0.1);
        // The information form gives the same posterior covariance (eq. CovPosteriorMSEInverse).
        let info = t.information(&params, &own).unwrap();
        let gain = crate::array::beam_gain(&(position(t.predicted()) - own.q), &beam_at(&t, &own))
            .unwrap();
        let c = info.covariance(gain).unwrap();
        let rel = (c - t.covariance()).abs().max() / t.covariance().abs().max();
        assert!(rel < 1e-6, "information form differs by {rel}");
    }

    #[test]
    fn gate_rejects_an_outlier_and_readmits_a_manoeuvre() {
        let (params, mut t, own) = setup();
        // Converge first.
        let mut truth = *t.estimate();
        for _ in 0..5 {
            t.predict();
            truth = t.predicted() + Vector6::new(0.3, 0.0, 0.0, 0.0, 0.0, 0.0);
            let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
            t.update(&params, Some(&z), &own, &beam_at(&t, &own))
                .unwrap();
        }
        // The target jumps 40 m: rejected, then re-admitted within max_rejections + 1 slots.
        let mut kinds = [UpdateKind::Missed; 5];
        for k in kinds.iter_mut() {
            t.predict();
            let jumped = truth + Vector6::new(40.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            let z = crate::sensing::measure(AzimuthModel::Full, &jumped, &own).unwrap();
            *k = t
                .update(&params, Some(&z), &own, &beam_at(&t, &own))
                .unwrap()
                .kind;
            truth[0] += truth[3];
        }
        assert_eq!(kinds[0], UpdateKind::Rejected);
        assert!(
            kinds
                .iter()
                .any(|k| matches!(k, UpdateKind::Accepted | UpdateKind::Readmitted)),
            "{kinds:?}"
        );
        assert!((t.estimate()[0] - (truth[0] - truth[3] + 40.0)).abs() < 5.0);
    }

    #[test]
    fn a_lost_track_restarts_from_a_confident_echo() {
        let (params, _, own) = setup();
        let truth = Vector6::new(100.0, 120.0, 50.0, 5.0, 0.0, 0.0);
        // An estimate 200 m off with a huge covariance: lost.
        let p0 = Matrix6::from_diagonal(&Vector6::new(1e4, 1e4, 1e4, 10.0, 10.0, 10.0));
        let mut t = Tracker::new(
            TrackerConfig::paper(1.0),
            truth + Vector6::new(200.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            p0,
        )
        .unwrap();
        t.predict();
        let moved = Vector6::new(105.0, 120.0, 50.0, 5.0, 0.0, 0.0); // the truth one slot on
        let z = crate::sensing::measure(AzimuthModel::Full, &moved, &own).unwrap();
        // The beam points at the truth (e.g. a search pattern found it): confident echo.
        let w = steering(&(position(&moved) - own.q)).unwrap() * Complex::new(0.25, 0.0);
        let r = t.update(&params, Some(&z), &own, &w).unwrap();
        assert_eq!(r.kind, UpdateKind::Reinitialized);
        assert!((position(t.estimate()) - position(&moved)).norm() < 1e-6);
        // Angular precision sets the position variance: r^2 (c_theta + c_phi) / SNR ~ 5 m^2 here.
        assert!(t.covariance()[(0, 0)] < 10.0 && t.covariance()[(3, 3)] == REINIT_VELOCITY_VAR);
        // A weak echo (beam pointing away) does not restart a lost track.
        let mut t2 = Tracker::new(TrackerConfig::paper(1.0), truth, p0 * 10.0).unwrap();
        t2.predict();
        let away = steering(&Vector3::new(-1.0, -1.0, 0.0)).unwrap() * Complex::new(1e-6, 0.0);
        let r = t2.update(&params, Some(&z), &own, &away).unwrap();
        assert_ne!(r.kind, UpdateKind::Reinitialized);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let (params, mut t, own) = setup();
        let mut bad = Matrix6::identity();
        bad[(0, 0)] = -1.0;
        assert!(matches!(
            Tracker::new(TrackerConfig::paper(1.0), Vector6::zeros(), bad),
            Err(Error::NotPositiveDefinite { .. })
        ));
        assert!(matches!(
            Tracker::new(
                TrackerConfig::paper(1.0),
                Vector6::repeat(f64::NAN),
                Matrix6::identity()
            ),
            Err(Error::NonFinite { .. })
        ));
        let mut cfg = TrackerConfig::paper(1.0);
        cfg.inflation = 0.5;
        assert!(matches!(
            Tracker::new(cfg, Vector6::zeros(), Matrix6::identity()),
            Err(Error::InvalidParameter {
                field: "inflation",
                ..
            })
        ));
        t.predict();
        let z = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
        assert!(matches!(
            t.update(&params, Some(&z), &own, &beam_at(&t, &own)),
            Err(Error::NonFinite { .. })
        ));
        // After an error the tracker holds the prediction.
        assert_eq!(t.estimate(), t.predicted());
    }

    #[test]
    fn e_uav_straight_below_is_tracked_without_azimuth() {
        let (params, _, _) = setup();
        let x0 = Vector6::new(150.0, 150.0, 50.0, 0.0, 0.0, 0.0);
        let p0 = Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, 1.0, 0.1, 0.1, 0.1));
        let mut t = Tracker::new(TrackerConfig::paper(1.0), x0, p0).unwrap();
        let own = OwnState {
            q: Vector3::new(150.0, 150.0, 90.0),
            v: Vector3::zeros(),
        };
        t.predict();
        let z = crate::sensing::measure(AzimuthModel::Full, &x0, &own).unwrap();
        let r = t
            .update(&params, Some(&z), &own, &beam_at(&t, &own))
            .unwrap();
        assert_eq!(r.kind, UpdateKind::Accepted);
        assert!(t.covariance().iter().all(|x| x.is_finite()));
        assert!(t.covariance()[(2, 2)] < 0.01, "range pins z");
    }

    #[test]
    fn f32_tracker_runs_the_same_update() {
        let (params, mut t, own) = setup();
        let mut t32 = Tracker::new(
            TrackerConfig::<f64>::paper(1.0).cast::<f32>(),
            t.estimate().map(|x| x as f32),
            t.covariance().map(|x| x as f32),
        )
        .unwrap();
        let p32 = params.cast::<f32>();
        let own32 = OwnState {
            q: own.q.map(|x| x as f32),
            v: own.v.map(|x| x as f32),
        };
        for k in 0..20 {
            t.predict();
            t32.predict();
            let truth =
                t.predicted() + Vector6::new(0.2 * (k as f64).sin(), 0.1, 0.0, 0.0, 0.0, 0.0);
            let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
            let w = beam_at(&t, &own);
            t.update(&params, Some(&z), &own, &w).unwrap();
            let w32 = w.map(|c| Complex::new(c.re as f32, c.im as f32));
            t32.update(&p32, Some(&z.map(|x| x as f32)), &own32, &w32)
                .unwrap();
        }
        let diff = (t.estimate() - t32.estimate().map(|x| x as f64)).norm() / t.estimate().norm();
        assert!(diff < 1e-5, "f32 vs f64 relative difference {diff}");
    }
}
