//! The tracking experiment: the EKF of `isnc-core` against the simulated [`World`].
//!
//! Per slot n (DESIGN §2): predict; plan the flight toward the destination point
//! q_Des = (1 - lambda) q_Com + lambda q_e\[n|n-1\] (eq. Navigation_Destination) with the core's
//! multi-step navigation (eq. NavProblemFormulationII, fallback III) and fly it; transmit all
//! power as AN aimed at the predicted E-UAV (no users: the tracking experiment); draw the echo
//! from the world; update. `isnc reproduce` runs the full pipeline with the allocation.
//!
//! The tracker runs in any [`Real`] scalar (the world stays `f64`), so the same run can be made in
//! `f32` (the firmware's arithmetic) and `f64`.

use crate::error::Result;
use crate::scenario::Scenario;
use crate::world::World;
use isnc_core::array::{steering, Steering};
use isnc_core::navigation::{self, NavConfig, Navigator};
use isnc_core::params::{Params, M_TX};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::{Measurement, Tracker, UpdateKind};
use isnc_core::Real;
use nalgebra::{Complex, Matrix6, Vector3, Vector6};

/// Options of one tracking run.
#[derive(Debug, Clone, Copy)]
pub struct TrackOptions {
    /// lambda of eq. Navigation_Destination.
    pub chase: f64,
    /// Seed of the world's noise and the initial estimate.
    pub seed: u64,
    /// Navigation look-ahead L (1 ..= 8).
    pub look_ahead: usize,
}

/// What happened in one slot.
#[derive(Debug, Clone)]
pub struct SlotRecord {
    /// Slot index n (1-based).
    pub n: usize,
    /// I-UAV state q_b\[n\], v_b\[n\].
    pub own: OwnState<f64>,
    /// AN beam w_e\[n\].
    pub w_e: Steering<f64>,
    /// The echo measurement (None: no detection).
    pub z: Option<Measurement<f64>>,
    /// True E-UAV state.
    pub truth: TargetState<f64>,
    /// Posterior estimate alpha_e\[n\].
    pub estimate: TargetState<f64>,
    /// Posterior covariance C_e\[n\].
    pub covariance: Matrix6<f64>,
    /// The strict navigation problem was feasible (else the penalized fallback flew).
    pub nav_feasible: bool,
    /// Update outcome, or the core error that made it a predict-only slot.
    pub outcome: std::result::Result<UpdateKind, isnc_core::Error>,
    /// NIS of the update (0 without one).
    pub nis: f64,
    /// SNR assumed by the filter.
    pub snr: f64,
}

impl SlotRecord {
    /// Position error |q_e - q_e_hat| (m).
    pub fn position_error(&self) -> f64 {
        (position(&self.truth) - position(&self.estimate)).norm()
    }
}

/// A finished run: the initial estimate and one record per slot.
#[derive(Debug, Clone)]
pub struct TrackRun {
    /// Initial estimate alpha_e\[0\].
    pub x0: TargetState<f64>,
    /// Initial covariance C_e\[0\].
    pub p0: Matrix6<f64>,
    /// Slots 1..=N.
    pub slots: Vec<SlotRecord>,
    /// MSE_max of the scenario (for NMSE).
    pub mse_max: f64,
}

/// Averages of a run (the `isnc track` summary).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSummary {
    /// Mean position error over slots 20..=N (m).
    pub mean_pos_err_m: f64,
    /// Mean of Tr C_e\[n\] / MSE_max over all slots (linear tracking NMSE).
    pub mean_nmse_lin: f64,
    /// Mean of log10(Tr C_e\[n\] / MSE_max).
    pub mean_nmse_log10: f64,
    /// Mean of |alpha_e - alpha_hat|^2 / MSE_max (linear estimation error).
    pub mean_est_err_lin: f64,
    /// Position error in the last slot (m).
    pub final_pos_err_m: f64,
    /// Slots whose echo the gate rejected.
    pub rejected: usize,
    /// Slots without a detected echo.
    pub missed: usize,
    /// Slots where the core returned an error (predict-only).
    pub errors: usize,
    /// Slots whose strict navigation problem was infeasible.
    pub invalid_slots: Vec<usize>,
}

fn cast3<T: Real>(v: &Vector3<f64>) -> Vector3<T> {
    v.map(T::lit)
}

fn own_cast<T: Real>(o: &OwnState<f64>) -> OwnState<T> {
    OwnState {
        q: cast3(&o.q),
        v: cast3(&o.v),
    }
}

fn steering_cast<T: Real>(w: &Steering<f64>) -> Steering<T> {
    w.map(|c| Complex::new(T::lit(c.re), T::lit(c.im)))
}

impl TrackRun {
    /// Runs the experiment with the tracker in scalar `T`.
    pub fn run<T: Real>(scenario: &Scenario, opts: TrackOptions) -> Result<Self> {
        let mut params = scenario.params;
        params.chase = opts.chase;
        params.validate()?;
        let pt: Params<T> = params.cast();
        let mut world = World::new(scenario, opts.seed)?;
        let (x0, p0) = world.initial_estimate(&scenario.initial_sd);
        let mut tracker = Tracker::new(
            scenario.tracker.cast::<T>(),
            pt.slot_s,
            x0.map(T::lit),
            p0.map(T::lit),
        )?;
        let q_com: Vector3<T> = cast3(&params.communication_point(&scenario.users));
        let navigator = Navigator::new(NavConfig::<T>::paper().with_look_ahead(opts.look_ahead))?;
        let mut own = OwnState {
            q: (params.q_min + params.q_max) * 0.5,
            v: Vector3::zeros(),
        };
        let amplitude = (params.p_max / M_TX as f64).sqrt();
        let mut slots = Vec::with_capacity(params.slots);
        for n in 1..=params.slots {
            tracker.predict();
            let pred: TargetState<f64> = tracker.predicted().map(|x| x.to_f64());
            let q_e_hat = position(&pred);
            let dest = navigation::destination(&pt, &q_com, &position(tracker.predicted()));
            let plan = navigator.plan(
                &pt,
                &own_cast(&own),
                &dest,
                &navigation::eve_horizon(&tracker),
            )?;
            own = OwnState {
                q: plan.position.map(|x| x.to_f64()),
                v: plan.velocity.map(|x| x.to_f64()),
            };
            let w_e = match steering(&(q_e_hat - own.q)) {
                Ok(s) => s * Complex::new(amplitude, 0.0),
                Err(_) => Steering::zeros(),
            };
            let z = world.echo(n, &own, &w_e)?;
            let outcome = tracker.update(
                &pt,
                z.map(|m| m.map(T::lit)).as_ref(),
                &own_cast(&own),
                &steering_cast(&w_e),
            );
            let (kind, nis, snr) = match outcome {
                Ok(r) => (Ok(r.kind), r.nis.to_f64(), r.snr.to_f64()),
                Err(e) => (Err(e), 0.0, 0.0),
            };
            slots.push(SlotRecord {
                n,
                own,
                w_e,
                z,
                truth: world.eve(n),
                estimate: tracker.estimate().map(|x| x.to_f64()),
                covariance: tracker.covariance().map(|x| x.to_f64()),
                nav_feasible: plan.feasible,
                outcome: kind,
                nis,
                snr,
            });
        }
        Ok(Self {
            x0,
            p0,
            slots,
            mse_max: params.mse_max,
        })
    }

    /// Feeds this run's recorded inputs (own states, beams, measurements) to a fresh tracker in
    /// scalar `T`: the same filter arithmetic on identical inputs. Returns the estimates.
    pub fn replay<T: Real>(&self, scenario: &Scenario) -> Result<Vec<Vector6<T>>> {
        let pt: Params<T> = scenario.params.cast();
        let mut tracker = Tracker::new(
            scenario.tracker.cast::<T>(),
            pt.slot_s,
            self.x0.map(T::lit),
            self.p0.map(T::lit),
        )?;
        let mut out = Vec::with_capacity(self.slots.len());
        for s in &self.slots {
            tracker.predict();
            // Errors make predict-only slots, as in the run.
            let _ = tracker.update(
                &pt,
                s.z.map(|m| m.map(T::lit)).as_ref(),
                &own_cast(&s.own),
                &steering_cast(&s.w_e),
            );
            out.push(*tracker.estimate());
        }
        Ok(out)
    }

    /// The run's averages.
    pub fn summary(&self) -> TrackSummary {
        let n = self.slots.len().max(1) as f64;
        let late: Vec<f64> = self
            .slots
            .iter()
            .filter(|s| s.n >= 20)
            .map(SlotRecord::position_error)
            .collect();
        let nmse: Vec<f64> = self
            .slots
            .iter()
            .map(|s| s.covariance.trace() / self.mse_max)
            .collect();
        let count = |k: UpdateKind| self.slots.iter().filter(|s| s.outcome == Ok(k)).count();
        TrackSummary {
            mean_pos_err_m: late.iter().sum::<f64>() / late.len().max(1) as f64,
            mean_nmse_lin: nmse.iter().sum::<f64>() / n,
            mean_nmse_log10: nmse.iter().map(|x| x.log10()).sum::<f64>() / n,
            mean_est_err_lin: self
                .slots
                .iter()
                .map(|s| (s.truth - s.estimate).norm_squared() / self.mse_max)
                .sum::<f64>()
                / n,
            final_pos_err_m: self
                .slots
                .last()
                .map(SlotRecord::position_error)
                .unwrap_or(f64::NAN),
            rejected: count(UpdateKind::Rejected),
            missed: count(UpdateKind::Missed) + count(UpdateKind::NoSignal),
            errors: self.slots.iter().filter(|s| s.outcome.is_err()).count(),
            invalid_slots: self
                .slots
                .iter()
                .filter(|s| !s.nav_feasible)
                .map(|s| s.n)
                .collect(),
        }
    }
}
