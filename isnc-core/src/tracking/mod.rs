//! E-UAV tracking by an extended Kalman filter, on the constant-velocity model or an
//! interacting multiple model matched to the E-UAV's waypoint flight ([`TrackerModel`]).
//!
//! * State evolution (eq. StateEvolution): alpha_e\[n\] = F alpha_e\[n-1\] + v, F = [[I, delta I], [0, I]],
//!   v ~ N(0, Q_alpha); delta = [`Params::slot_s`], given to [`Tracker::new`].
//! * Prediction (eq. StatePrediction, CovarianceMatrixPrediction): alpha\[n|n-1\] = F alpha\[n-1\],
//!   C\[n|n-1\] = F C\[n-1\] F^T + Q_alpha; L-step look-ahead alpha\[n+l|n-1\] = F^{l+1} alpha\[n-1\]
//!   (eq. StatePredictionMulti-Step).
//! * Update (eq. StateTracking, KalmanGain, CovPosteriorMSE), in Joseph form
//!   C = (I - K G) C\[n|n-1\] (I - K G)^T + K Q_beta K^T, symmetrised; optionally iterated
//!   (Gauss-Newton on g_n), which helps when a lagging prediction sits far from the truth
//!   (`ekf`).
//! * **Second-order term** (the Gaussian second-order filter): the innovation covariance is
//!   S = G C\[n|n-1\] G^T + Q_beta + diag((1/2) tr(H_i C\[n|n-1\] H_i C\[n|n-1\])), H_i the Hessian of
//!   row i of g_n at the prediction ([`sensing::second_order_variances`]); the same noise enters
//!   the gain and the Joseph form. Without it the filter takes the range sphere (precise to
//!   ~0.15 m / sqrt(SNR)) for its tangent plane: at low SNR far away (lambda = -0.95, 200-300 m,
//!   SNR 1-5) the posterior NEES was 55 (median; 3 expected) and the transverse prediction
//!   NEES 8.0 on average (2 expected), the bound then failed to cover the true channel error and
//!   33 of 33 leakage violations of `isnc reproduce` followed (docs/design.md §3). Evaluated
//!   once per update, at the prediction (a factor f on C, the gate's inflation, scales it by f^2);
//!   ~270 multiply-adds.
//! * Information form (eq. CovPosteriorMSEInverse): C^{-1}\[n\] = C^{-1}\[n|n-1\] + G^T Q^{-1} G with
//!   Q^{-1} = kappa(d) |a^H w_e|^2 D, affine in the AN beam gain ([`PosteriorInformation`]).
//! * **IMM** ([`TrackerModel::Imm`], `model`): two such filters (quiet, velocity jump) mixed per
//!   slot; [`Tracker::predicted`], [`Tracker::predicted_covariance`], [`Tracker::estimate`],
//!   [`Tracker::covariance`] and [`Tracker::information`] are the moment-matched combination, so
//!   every client (navigation, bound, allocation) sees one Gaussian whose covariance includes
//!   the jump mode's share. Both modes take the second-order term of the combined prediction
//!   (the prior the filter holds; a mode's own narrower one let the quiet mode take the range
//!   rate's coupling for exact far away after a turn, docs/design.md §3). **GPB1**
//!   ([`TrackerModel::Gpb1`]): the same two-mode model in one filter (one update).
//! * **Innovation test ratio** ([`TrackerConfig::nis_widening`]): NIS / threshold, PX4 ekf2's
//!   test ratio with a chi-square threshold; above 1 the echo is admitted with its usual weight
//!   and the posterior is widened by the ratio (at most [`TrackerConfig::inflation`]), so a turn
//!   or a manoeuvre the motion model did not predict widens what follows instead of being
//!   hidden, and an outlier pulls no harder than any echo.
//! * **Predictive likelihood** ([`Tracker::log_likelihood`]): ln p(z\[n\] | z\[1..n-1\]) of an
//!   echo under the motion model, what `isnc fit-tracker` maximises (eq. StateEvolution's Q_alpha
//!   "acquired ... based on long-term measurements").
//!
//! **Measurement noise** is evaluated at the *predicted* geometry and the *planned* AN beam
//! (docs/design.md §3: the paper's "estimated from the new measurement" let garbage measurements
//! claim tiny variances). [`NoiseGeometry::MeasuredClamped`] keeps the paper's reading as an
//! option, with the measured range clamped to within 50 % of the prediction.
//!
//! **Outliers and track loss.** An optional chi-square gate on the normalised innovation squared
//! (NIS, 4 degrees of freedom, at the combined prediction) rejects gross outliers. Under the
//! IMM too the gate is on the combined prediction: a jump it rejects inflates every mode's
//! covariance and is re-admitted later. Measured: gating on the best mode's own prediction
//! instead served 7.18 users but had 6 leakage violations over seeds 1-10, against 7.13 and 0. A rejection
//! must never become a permanent track loss (a prototype's hard gate rejected every measurement
//! after the E-UAV's first turn): on a rejection the predicted covariance (of every mode) is
//! inflated by [`TrackerConfig::inflation`] and kept, so the next gate is wider; after
//! [`TrackerConfig::max_rejections`] consecutive rejections the measurement is accepted anyway
//! (with the inflated covariance). A missed echo or an echo without signal (SNR = 0, e.g. zero
//! AN power) is a predict-only slot, never an error. A track whose predicted position variance
//! exceeds [`TrackerConfig::lost_position_trace`] counts as lost and is re-initialised from the
//! next confident measurement (`Tracker::reinitialize` documents the policy).
//!
//! The allocation's MSE model ([`PosteriorInformation`]) keeps the first-order information: the
//! second-order term does not scale with the beam gain, and the allocation uses the MSE only in
//! its objective (omega), never in the leakage constraint.
//!
//! Cost per slot: the IMM runs the update twice (one per mode, the same Gauss-Newton
//! iterations) plus the gate's innovation and the mixing, GPB1 once plus two 4 x 4
//! likelihoods; `isnc firmware-report` measures it.

mod config;
mod ekf;
mod model;
mod report;
#[cfg(test)]
mod tests;

pub use config::{
    ImmConfig, NoiseGeometry, TrackerConfig, TrackerModel, CHI2_4DOF_095, CHI2_4DOF_1E6,
    MAX_ITERATIONS, MAX_REJECTIONS,
};
pub use ekf::GAIN_LIMIT_EPS;
pub use report::{UpdateKind, UpdateReport};

use crate::array::Steering;
use crate::params::Params;
use crate::sensing::{self, AzimuthModel};
use crate::state::{position, OwnState, TargetState};
use crate::{finite, Error, Real};
use model::Gaussian;
use nalgebra::{Matrix3, Matrix4, Matrix6, Vector4, Vector6};

/// A measurement beta_e\[n\] in internal units (see [`crate::sensing`]): [r, r_dot, azimuth, sin(phi)].
pub type Measurement<T> = Vector4<T>;

/// The posterior information as a function of the AN beam gain g = |a^H w_e|^2 (eq.
/// CovPosteriorMSEInverse): C^{-1}\[n\](g) = C^{-1}\[n|n-1\] + g `per_gain`. What the allocation
/// needs. The prior is kept as the covariance C\[n|n-1\] itself: its inverse is ~1e8 times
/// smaller than `per_gain` at the paper's SNR, and inverting it twice loses `f32` precision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosteriorInformation<T> {
    /// C\[n|n-1\], the predicted covariance (under the IMM the combined one).
    pub prior_covariance: Matrix6<T>,
    /// kappa(d) G^T D G: information per unit of beam gain (W).
    pub per_gain: Matrix6<T>,
}

impl<T: Real> PosteriorInformation<T> {
    /// The same information in another scalar type (each entry rounded once).
    pub fn cast<U: Real>(&self) -> PosteriorInformation<U> {
        PosteriorInformation {
            prior_covariance: self.prior_covariance.map(crate::cast),
            per_gain: self.per_gain.map(crate::cast),
        }
    }

    /// The prior information C^{-1}\[n|n-1\].
    pub fn prior_information(&self) -> Result<Matrix6<T>, Error> {
        crate::linalg::cholesky(&self.prior_covariance)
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

/// The IMM's per-mode state (unused under the constant-velocity model).
#[derive(Debug, Clone, Copy)]
struct Modes<T: Real> {
    /// Mode posteriors of slot n (after the update).
    post: [Gaussian<T>; 2],
    /// Mode predictions of slot n.
    pred: [Gaussian<T>; 2],
    /// Posterior mode probabilities mu_j\[n\].
    mu: [T; 2],
    /// Predicted mode probabilities c_j.
    mu_pred: [T; 2],
    /// The jump mode's process noise Q_1.
    q_jump: Matrix6<T>,
    /// Q_1 - Q_0 (GPB1).
    dq: Matrix6<T>,
}

/// The EKF tracker of the E-UAV. Per slot: [`Tracker::predict`], plan, then [`Tracker::update`].
#[derive(Debug, Clone, Copy)]
pub struct Tracker<T: Real> {
    config: TrackerConfig<T>,
    slot_s: T,
    f: Matrix6<T>,
    x: Vector6<T>,
    p: Matrix6<T>,
    x_pred: Vector6<T>,
    p_pred: Matrix6<T>,
    rejections: u32,
    modes: Modes<T>,
}

/// ln(2 pi), the normal density's constant.
const LN_TWO_PI: f64 = 1.837_877_066_409_345_5;

/// Velocity variance (m^2/s^2) of a re-initialised track: sd 10 m/s per axis, the scale of a
/// small UAV's cruise speed (the echo measures only the line-of-sight component).
pub const REINIT_VELOCITY_VAR: f64 = 100.0;

pub use crate::state::MAX_STATE;
/// Largest covariance entry the tracker accepts.
pub const MAX_COVARIANCE: f64 = 1e18;

fn check_state<T: Real>(x: &Vector6<T>, what: &'static str) -> Result<(), Error> {
    for v in x.iter() {
        crate::state::bounded(*v, what)?;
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
        asym = asym.at_least((*a - *b).abs());
        scale = scale.at_least(a.abs());
    }
    if asym > T::lit(1e-6) * scale {
        return Err(Error::NotPositiveDefinite { what });
    }
    crate::linalg::cholesky(p)
        .map(|_| ())
        .ok_or(Error::NotPositiveDefinite { what })
}

impl<T: Real> Tracker<T> {
    /// A tracker with slot duration `slot_s` = delta ([`Params::slot_s`], s), initial estimate
    /// `x0` and covariance `p0` (symmetric positive definite). Under the IMM both modes start
    /// at (x0, p0) with the chain's stationary probabilities ([`ImmConfig::stationary_jump`]).
    pub fn new(
        config: TrackerConfig<T>,
        slot_s: T,
        x0: TargetState<T>,
        p0: Matrix6<T>,
    ) -> Result<Self, Error> {
        config.validate()?;
        if !(slot_s.is_finite() && slot_s > T::zero()) {
            return Err(Error::InvalidParameter {
                field: "slot_s",
                reason: "must be positive and finite",
            });
        }
        check_state(&x0, "initial state")?;
        check_covariance(&p0, "initial covariance")?;
        let g = Gaussian { x: x0, p: p0 };
        let (mu, q_jump, dq) = match config.model.modes() {
            None => ([T::one(), T::zero()], Matrix6::zeros(), Matrix6::zeros()),
            Some(c) => {
                let m1 = c.stationary_jump();
                (
                    [T::one() - m1, m1],
                    model::jump_noise(c, slot_s),
                    model::jump_increment(c, slot_s),
                )
            }
        };
        Ok(Self {
            config,
            slot_s,
            f: model::transition(slot_s),
            x: x0,
            p: p0,
            x_pred: x0,
            p_pred: p0,
            rejections: 0,
            modes: Modes {
                post: [g; 2],
                pred: [g; 2],
                mu,
                mu_pred: mu,
                q_jump,
                dq,
            },
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TrackerConfig<T> {
        &self.config
    }

    /// The slot duration delta (s).
    pub fn slot_s(&self) -> T {
        self.slot_s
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

    /// The covariance the error bound is fed for the prediction: the position block of
    /// C\[n|n-1\], all of it (`crate::bound::features`).
    pub fn bound_covariance(&self) -> Matrix3<T> {
        self.p_pred.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Posterior mode probabilities [quiet, jump] (the constant-velocity model: [1, 0]).
    pub fn mode_probabilities(&self) -> [T; 2] {
        self.modes.mu
    }

    /// Consecutive gate rejections so far.
    pub fn rejections(&self) -> u32 {
        self.rejections
    }

    /// Starts slot n: eq. StatePrediction and CovarianceMatrixPrediction from the posterior of
    /// n-1 (under the IMM: mixing, per-mode prediction and combination, `model`).
    pub fn predict(&mut self) {
        match &self.config.model {
            TrackerModel::ConstantVelocity => {
                self.x_pred = self.f * self.x;
                // F C F^T + Q_alpha, symmetrised; the products written in place (`mul_to`:
                // the same gemm as `*`, without the copy of each 6 x 6 result).
                let mut fp = Matrix6::zeros();
                self.f.mul_to(&self.p, &mut fp);
                fp.mul_to(&self.f.transpose(), &mut self.p_pred);
                // Every entry, as `+` added the diagonal matrix (a -0 off the diagonal becomes
                // +0 as before).
                self.p_pred += Matrix6::from_diagonal(&self.config.process_noise);
                self.p_pred = (self.p_pred + self.p_pred.transpose()) * T::lit(0.5);
            }
            TrackerModel::Imm(_) => self.predict_modes(),
            TrackerModel::Gpb1(_) => self.predict_gpb1(),
        }
    }

    /// GPB1's prediction (`model`): the mixture of the mode-conditioned predictions. Out of
    /// line, as the IMM's.
    #[inline(never)]
    fn predict_gpb1(&mut self) {
        let TrackerModel::Gpb1(c) = &self.config.model else {
            return;
        };
        let fpf = self.f * self.p * self.f.transpose();
        let (mu_pred, p) = model::gpb1_predict(c, &fpf, &self.modes.dq, &self.modes.mu);
        self.modes.mu_pred = mu_pred;
        self.x_pred = self.f * self.x;
        self.p_pred = p;
    }

    /// The IMM's prediction: mixing, per-mode prediction and combination (`model`). Out of
    /// line: its two modes' Gaussians are not in the constant-velocity prediction's frame.
    #[inline(never)]
    fn predict_modes(&mut self) {
        let TrackerModel::Imm(c) = &self.config.model else {
            return;
        };
        let m = &mut self.modes;
        let (mu_pred, pred) = model::imm_predict(c, &self.f, &m.q_jump, &m.mu, &m.post);
        m.mu_pred = mu_pred;
        m.pred = pred;
        let g = model::combine(&mu_pred, &pred);
        self.x_pred = g.x;
        self.p_pred = g.p;
    }

    /// alpha_e\[n+l|n-1\] = F^{l+1} alpha_e\[n-1\] (eq. StatePredictionMulti-Step): the
    /// constant-velocity extrapolation l slots past the current prediction (under the IMM of
    /// the combined posterior: both modes extrapolate with the same F).
    pub fn predict_ahead(&self, l: usize) -> TargetState<T> {
        let steps = T::lit((l + 1) as f64) * self.slot_s;
        let mut x = self.x;
        for i in 0..3 {
            x[i] += steps * self.x[i + 3];
        }
        x
    }

    /// The posterior information of slot n as a function of the AN beam gain, linearised at the
    /// prediction, for own state `own` (eq. CovPosteriorMSEInverse); the prior is the
    /// (combined) C\[n|n-1\].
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
        let kappa = sensing::snr_coefficient(
            params,
            (position(&self.x_pred) - own.q).norm_squared().root(),
        );
        let gt_d = lin.jacobian.transpose() * Matrix4::from_diagonal(&d);
        let per_gain = gt_d * lin.jacobian * kappa;
        Ok(PosteriorInformation {
            prior_covariance: self.p_pred,
            per_gain,
        })
    }

    /// Sets the posterior to the prediction (a predict-only slot).
    fn hold_prediction(&mut self) {
        self.x = self.x_pred;
        self.p = self.p_pred;
        self.modes.mu = self.modes.mu_pred;
        if self.is_imm() {
            self.modes.post = self.modes.pred;
        }
    }

    fn is_imm(&self) -> bool {
        matches!(self.config.model, TrackerModel::Imm(_))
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
        self.hold_prediction();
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
        let Some((snr, r0)) = self.measurement_noise(params, z, own, w_e)? else {
            return Ok(UpdateReport {
                kind: UpdateKind::NoSignal,
                nis: T::zero(),
                snr: T::zero(),
            });
        };
        // Q_beta: c_i / SNR (floored in `innovation` at the arithmetic's precision), plus the
        // variance the curvature of g_n adds over the prediction's spread (the second-order
        // filter's term, quadratic in the covariance: a factor f on C scales it by f^2).
        let curvature =
            sensing::second_order_variances(self.config.azimuth, &self.x_pred, own, &self.p_pred)?;
        let mut r = r0 + curvature;

        let az = self.config.azimuth;
        // The prior is C[n|n-1] itself, by reference; a copy only when the gate inflates it.
        let mut inflated = None;
        let mut factor = T::one();
        let mut kind = UpdateKind::Accepted;
        let mut inn = ekf::Innovation::zeroed();
        ekf::innovation_into(az, z, &self.x_pred, &self.p_pred, own, &mut r, &mut inn)?;
        let mut nis = ekf::nis_of(&inn.s, &inn.nu)?;
        if let Some(gate) = self.config.gate {
            if nis > gate {
                // Inflate, but not past the track-loss level: a lost track gains nothing from a
                // wider gate, and repeated cycles would grow the covariance geometrically.
                let trace = self.p_pred[(0, 0)] + self.p_pred[(1, 1)] + self.p_pred[(2, 2)];
                let cap = self
                    .config
                    .lost_position_trace
                    .unwrap_or(T::lit(MAX_COVARIANCE));
                factor = self
                    .config
                    .inflation
                    .at_most((cap / trace).at_least(T::one()));
                let p_pred = inflated.insert(self.p_pred * factor);
                r = r0 + curvature * (factor * factor);
                ekf::innovation_into(az, z, &self.x_pred, p_pred, own, &mut r, &mut inn)?;
                nis = ekf::nis_of(&inn.s, &inn.nu)?;
                if nis > gate {
                    self.rejections += 1;
                    if self.rejections <= self.config.max_rejections {
                        self.p_pred = *p_pred;
                        self.p = *p_pred;
                        if self.is_imm() {
                            let m = &mut self.modes;
                            for (post, pred) in m.post.iter_mut().zip(&mut m.pred) {
                                pred.p *= factor;
                                post.p = pred.p;
                            }
                        }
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
        // The innovation test ratio NIS / threshold (PX4 ekf2's test ratio, with a chi-square
        // threshold): above 1 the prediction disagreed with the echo. The echo is admitted with
        // its usual weight (an outlier pulls no harder), and the posterior is widened by the
        // ratio (at most the gate's inflation): what follows is predicted from the admitted
        // disagreement.
        let widen = match self.config.nis_widening {
            Some(threshold) if kind == UpdateKind::Accepted => (nis / threshold)
                .at_least(T::one())
                .at_most(self.config.inflation),
            _ => T::one(),
        };
        let p_pred = inflated.as_ref().unwrap_or(&self.p_pred);
        // The posterior is written into the tracker's own state (no copy of it through a
        // `Result`), and set back to the prediction if it fails the checks.
        match &self.config.model {
            TrackerModel::ConstantVelocity => {
                let prior = (&self.x_pred, p_pred);
                let post = (&mut self.x, &mut self.p);
                ekf::iterated_update_into(&self.config, prior, z, own, &mut inn, &mut r, post)?;
                self.p *= widen;
            }
            TrackerModel::Imm(_) => {
                let g = self.update_modes(z, own, factor, &r, widen)?;
                self.x = g.x;
                self.p = g.p;
            }
            TrackerModel::Gpb1(_) => {
                let p_pred = *p_pred;
                let mut g = self.update_gpb1(z, own, &p_pred, factor, &inn, &mut r)?;
                g.p *= widen;
                self.x = g.x;
                self.p = g.p;
            }
        }
        let checked = check_state(&self.x, "posterior state")
            .and_then(|()| check_covariance(&self.p, "posterior covariance"));
        if let Err(e) = checked {
            self.x = self.x_pred;
            self.p = self.p_pred;
            return Err(e);
        }
        Ok(UpdateReport { kind, nis, snr })
    }

    /// The SNR the filter assumes for the echo `z` and Q_beta's noise part c_i / SNR, at the
    /// [`NoiseGeometry`] of the configuration with the beam `w_e`; `None` when the echo has no
    /// signal (the planned SNR not positive).
    fn measurement_noise(
        &self,
        params: &Params<T>,
        z: &Measurement<T>,
        own: &OwnState<T>,
        w_e: &Steering<T>,
    ) -> Result<Option<(T, Vector4<T>)>, Error> {
        let q_noise = match self.config.noise_geometry {
            NoiseGeometry::Predicted => position(&self.x_pred),
            NoiseGeometry::MeasuredClamped => {
                ekf::measured_position(z, &self.x_pred, own, self.config.azimuth)
            }
        };
        let snr = sensing::mf_snr(params, &own.q, &q_noise, w_e)?;
        if !snr.is_finite() || snr <= T::zero() {
            return Ok(None);
        }
        let mut noise_state = self.x_pred;
        noise_state.fixed_rows_mut::<3>(0).copy_from(&q_noise);
        let r0 = sensing::unit_snr_variances(params, self.config.azimuth, &noise_state, own)? / snr;
        Ok(Some((snr, r0)))
    }

    /// The predictive log-density ln p(z\[n\] | z\[1..n-1\]) of the echo `z` of the current slot
    /// (after [`Tracker::predict`], before [`Tracker::update`]) under the filter's motion model,
    /// with own state `own` and the beam `w_e` transmitted: the constant-velocity model's
    /// ln N(nu; 0, S) at the prediction, the IMM's ln sum_j c_j N(nu_j; 0, S_j) over its modes'
    /// predictions (`model`), S with the same Q_beta and second-order term as the update and no
    /// gate inflation. `None` when the echo has no signal (a predict-only slot). What
    /// `isnc fit-tracker` maximises over the motion model's parameters (eq. StateEvolution: Q_alpha
    /// "acquired ... based on long-term measurements"); the flight never calls it. Leaves the
    /// tracker unchanged.
    pub fn log_likelihood(
        &self,
        params: &Params<T>,
        z: &Measurement<T>,
        own: &OwnState<T>,
        w_e: &Steering<T>,
    ) -> Result<Option<T>, Error> {
        for i in 0..4 {
            finite(z[i], "measurement")?;
        }
        let Some((_, r0)) = self.measurement_noise(params, z, own, w_e)? else {
            return Ok(None);
        };
        // ln (2 pi)^(-4/2) = -2 ln(2 pi): the density's constant for the 4 measurement rows.
        let constant = T::lit(-2.0 * LN_TWO_PI);
        let az = self.config.azimuth;
        let (x, p) = (&self.x_pred, &self.p_pred);
        let noise = r0 + sensing::second_order_variances(az, x, own, p)?;
        let mode = |x: &TargetState<T>, p: &Matrix6<T>| {
            let mut r = noise;
            ekf::innovation(az, z, x, p, own, &mut r)
        };
        let ell = match &self.config.model {
            TrackerModel::ConstantVelocity => ekf::log_likelihood(&mode(x, p)?)?,
            TrackerModel::Imm(_) => {
                let m = &self.modes;
                let ell = [
                    ekf::log_likelihood(&mode(&m.pred[0].x, &m.pred[0].p)?)?,
                    ekf::log_likelihood(&mode(&m.pred[1].x, &m.pred[1].p)?)?,
                ];
                model::log_mixture(&m.mu_pred, &ell)
            }
            TrackerModel::Gpb1(_) => {
                let inn = mode(x, p)?;
                let s = self.gpb1_innovation_covariances(&inn, T::one());
                let ell = [
                    ekf::log_density(&s[0], &inn.nu)?,
                    ekf::log_density(&s[1], &inn.nu)?,
                ];
                model::log_mixture(&self.modes.mu_pred, &ell)
            }
        };
        Ok(Some(finite(ell + constant, "log-likelihood")?))
    }

    /// The IMM's update: each mode's iterated EKF from its own prediction (covariance scaled by
    /// the gate's `factor`; each mode's posterior widened by the test ratio's `widen`), the mode
    /// probabilities from each mode's innovation likelihood at its prediction, and the
    /// moment-matched combination. `noise` is
    /// Q_beta plus the second-order term of the *combined* prediction, the same in both modes:
    /// the curvature's spread is over the prior the filter holds, the mixture, not over a
    /// mode's conditional prediction (which omits the other mode's mass; measured, docs/design.md
    /// §3). Leaves the tracker's modes untouched on error.
    fn update_modes(
        &mut self,
        z: &Measurement<T>,
        own: &OwnState<T>,
        factor: T,
        noise: &Vector4<T>,
        widen: T,
    ) -> Result<Gaussian<T>, Error> {
        let az = self.config.azimuth;
        let mut post = self.modes.pred;
        let mut ell = [T::zero(); 2];
        for j in 0..2 {
            let mut prior = self.modes.pred[j];
            prior.p *= factor;
            let mut r = *noise;
            let mut inn = ekf::innovation(az, z, &prior.x, &prior.p, own, &mut r)?;
            ell[j] = finite(ekf::log_likelihood(&inn)?, "mode likelihood")?;
            post[j] =
                ekf::iterated_update(&self.config, (&prior.x, &prior.p), z, own, &mut inn, &mut r)?;
            post[j].p *= widen;
        }
        let mu = model::mode_probabilities(&self.modes.mu_pred, &ell);
        let combined = model::combine(&mu, &post);
        self.modes.post = post;
        self.modes.mu = mu;
        Ok(combined)
    }

    /// GPB1's per-mode innovation covariances S_j = G (C\[n|n-1\] +- (Q_1 - Q_0) share) G^T + R
    /// from the innovation `inn` at the combined prediction (whose covariance is `factor` times
    /// F C F^T + Q_0 + c_1 (Q_1 - Q_0)): S_0 = S - f c_1 G dQ G^T, S_1 = S + f c_0 G dQ G^T.
    fn gpb1_innovation_covariances(&self, inn: &ekf::Innovation<T>, factor: T) -> [Matrix4<T>; 2] {
        let g = &inn.lin.jacobian;
        let gdg = g * self.modes.dq * g.transpose() * factor;
        let c = self.modes.mu_pred;
        [inn.s - gdg * c[1], inn.s + gdg * c[0]]
    }

    /// GPB1's update (`model`): the modes' likelihoods at the one innovation `inn` (at the
    /// combined prediction with covariance `p_pred`, the gate's `factor` applied), their
    /// posterior probabilities, and one iterated update from the prior they select,
    /// `p_pred` + f (mu_1 - c_1) (Q_1 - Q_0). Leaves the mode probabilities untouched on error.
    fn update_gpb1(
        &mut self,
        z: &Measurement<T>,
        own: &OwnState<T>,
        p_pred: &Matrix6<T>,
        factor: T,
        inn: &ekf::Innovation<T>,
        r: &mut Vector4<T>,
    ) -> Result<Gaussian<T>, Error> {
        let s = self.gpb1_innovation_covariances(inn, factor);
        let ell = [
            finite(ekf::log_density(&s[0], &inn.nu)?, "mode likelihood")?,
            finite(ekf::log_density(&s[1], &inn.nu)?, "mode likelihood")?,
        ];
        let mu = model::mode_probabilities(&self.modes.mu_pred, &ell);
        let prior = p_pred + self.modes.dq * ((mu[1] - self.modes.mu_pred[1]) * factor);
        let az = self.config.azimuth;
        let mut inn = ekf::innovation(az, z, &self.x_pred, &prior, own, r)?;
        let post = ekf::iterated_update(&self.config, (&self.x_pred, &prior), z, own, &mut inn, r)?;
        self.modes.mu = mu;
        Ok(post)
    }

    /// Track re-initialisation (documented policy): when the track is lost, a measurement whose
    /// SNR at its own geometry (measured range and angles, the transmitted beam) reaches
    /// [`TrackerConfig::reinit_snr`] restarts the filter at the measured position, with the
    /// velocity v_b + r_dot u along the line of sight (u the measured direction), position
    /// variance sigma_r^2 + r^2 (c_theta + c_phi) / SNR per axis and velocity variance
    /// [`REINIT_VELOCITY_VAR`]; under the IMM both modes restart there with the stationary
    /// mode probabilities. Under the printed sin(theta) model the front/back sign is taken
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
        let sin_phi = z[3].at_least(-T::one()).at_most(T::one());
        let cos_phi = (T::one() - sin_phi * sin_phi).at_least(T::zero()).root();
        let theta = match self.config.azimuth {
            AzimuthModel::Full => z[2],
            AzimuthModel::PrintedSine => {
                let s = z[2].at_least(-T::one()).at_most(T::one());
                let c = (T::one() - s * s).at_least(T::zero()).root();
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
        self.modes.post = [Gaussian { x, p }; 2];
        if let Some(c) = self.config.model.modes() {
            let m1 = c.stationary_jump();
            self.modes.mu = [T::one() - m1, m1];
        }
        self.rejections = 0;
        Ok(Some(UpdateReport {
            kind: UpdateKind::Reinitialized,
            nis: T::zero(),
            snr,
        }))
    }
}
