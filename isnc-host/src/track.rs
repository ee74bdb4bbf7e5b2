//! The tracking experiment: the EKF of `isnc-core` against the simulated [`World`].
//!
//! Per slot n (docs/design.md §2): predict; plan the flight toward the destination point
//! q_Des = (1 - lambda) q_Com + lambda q_e\[n|n-1\] (eq. Navigation_Destination) with the core's
//! multi-step navigation (eq. NavProblemFormulationII, fallback III) and fly it; transmit all
//! power as AN aimed at the predicted E-UAV (no users: the tracking experiment); draw the echo
//! from the world; update. `isnc reproduce` runs the full pipeline with the allocation.
//!
//! The tracker runs in any [`Real`] scalar (the world stays `f64`), so the same run can be made in
//! `f32` (the firmware's arithmetic) and `f64`.

use crate::consistency::{self, Consistency};
use crate::error::{Error, Result};
use crate::scenario::Scenario;
use crate::world::World;
use isnc_core::allocation::{Allocation, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::navigation::{NavConfig, NavPlan};
use isnc_core::onboard::{Onboard, WiretapPrediction};
use isnc_core::params::{Params, M_TX};
use isnc_core::pipeline::{Link, Pipeline, Reception, Stages, Transmission, Unmetered};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::{Measurement, PosteriorInformation, UpdateKind};
use isnc_core::{cast, Error as CoreError, Real};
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
    /// Position NEES of the slot's prediction against the truth ([`crate::consistency`]).
    pub nees_pos: Option<f64>,
    /// Slots since the E-UAV's latest turn ([`crate::consistency::since_turn`]).
    pub since_turn: Option<usize>,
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
    /// Prediction NEES on the straight legs and after the turns.
    pub consistency: Consistency,
}

/// The tracking experiment's client of the [`Pipeline`]: navigation, wiretap prediction and
/// update on board; no users, so no bound and no allocation: all power as AN toward the
/// prediction, w_e = sqrt(p_max / M) a(q^_e\[n|n-1\] - q_b\[n\]). The link flies the plan exactly
/// and draws the echo from the world ([`Replayed`] feeds recorded inputs instead).
struct Experiment<'a> {
    world: &'a mut World,
    n: usize,
    /// What the slot transmitted (filled by the link).
    sent: Option<Sent>,
}

/// What the link saw of one slot: where the I-UAV flew, the AN beam, the echo, and whether the
/// strict navigation problem was feasible.
struct Sent {
    own: OwnState<f64>,
    w_e: Steering<f64>,
    z: Option<Measurement<f64>>,
    nav_feasible: bool,
    nees_pos: Option<f64>,
}

/// The stages both clients share: no bound, no information, no users.
fn jam_toward_prediction<T: Real>(problem: &SlotProblem<T>, out: &mut Allocation<T>) {
    let amplitude = (problem.params.p_max / T::lit(M_TX as f64)).sqrt();
    out.precoders.served = [false; isnc_core::K_MAX];
    out.precoders.w_e = problem.a_e * Complex::new(amplitude, T::zero());
}

fn no_information<T: Real>() -> PosteriorInformation<T> {
    PosteriorInformation {
        prior_covariance: Matrix6::identity(),
        per_gain: Matrix6::zeros(),
    }
}

/// The stage overrides both clients share (no users): no bound, no information, and all power as
/// AN toward the prediction ([`jam_toward_prediction`]).
macro_rules! no_user_stages {
    () => {
        fn bound(&mut self, _: &Onboard<T>, _: &Vector3<T>) -> std::result::Result<T, CoreError> {
            Ok(T::zero())
        }

        fn information(
            &mut self,
            _: &Onboard<T>,
            _: &OwnState<T>,
        ) -> std::result::Result<PosteriorInformation<T>, CoreError> {
            Ok(no_information())
        }

        fn allocate(
            &mut self,
            problem: &SlotProblem<T>,
            _: Option<usize>,
            out: &mut Allocation<T>,
        ) -> std::result::Result<(), CoreError> {
            jam_toward_prediction(problem, out);
            Ok(())
        }
    };
}

impl<T: Real> Stages<T> for Experiment<'_> {
    no_user_stages!();
}

impl<T: Real> Link<T> for Experiment<'_> {
    type Error = Error;

    fn transmit(&mut self, tx: &Transmission<'_, T>) -> Result<Reception<T>> {
        let own = tx.plan.own().cast::<f64>();
        let w_e = tx
            .sensing_beam
            .map(|c| Complex::new(c.re.to_f64(), c.im.to_f64()));
        let z = self.world.echo(self.n, &own, &w_e)?;
        self.sent = Some(Sent {
            own,
            w_e,
            z,
            nav_feasible: tx.plan.feasible,
            nees_pos: consistency::position_nees(tx.onboard.tracker(), &self.world.eve(self.n)),
        });
        Ok(Reception {
            own: own.cast(),
            echo: z.map(|m| m.map(cast)),
        })
    }
}

/// A recorded slot fed back through the [`Pipeline`]: the plan holds at the recorded own state,
/// the recorded beam is the sensing beam and the link returns the recorded echo.
struct Replayed<'a>(&'a SlotRecord);

impl<T: Real> Stages<T> for Replayed<'_> {
    fn navigate(
        &mut self,
        _: &Onboard<T>,
        _: &OwnState<T>,
    ) -> std::result::Result<NavPlan<T>, CoreError> {
        Ok(NavPlan::hold(&self.0.own.cast()))
    }

    no_user_stages!();

    fn sensing_beam(
        &mut self,
        _: &Onboard<T>,
        _: Option<&WiretapPrediction<T>>,
        _: &Steering<T>,
    ) -> Steering<T> {
        self.0.w_e.map(|c| Complex::new(cast(c.re), cast(c.im)))
    }
}

impl<T: Real> Link<T> for Replayed<'_> {
    type Error = Error;

    fn transmit(&mut self, _: &Transmission<'_, T>) -> Result<Reception<T>> {
        Ok(Reception {
            own: self.0.own.cast(),
            echo: self.0.z.map(|m| m.map(cast)),
        })
    }
}

impl TrackRun {
    /// Runs the experiment with the pipeline in scalar `T`.
    pub fn run<T: Real>(scenario: &Scenario, opts: TrackOptions) -> Result<Self> {
        let mut params = scenario.params;
        params.chase = opts.chase;
        params.validate()?;
        let mut world = World::new(scenario, opts.seed)?;
        let (x0, p0) = world.initial_estimate(&scenario.initial_sd);
        let mut pipeline = Self::pipeline::<T>(scenario, &params, opts.look_ahead, &x0, &p0)?;
        let mut own = OwnState {
            q: (params.q_min + params.q_max) * 0.5,
            v: Vector3::zeros(),
        };
        let mut slots = Vec::with_capacity(params.slots);
        let mut client = Experiment {
            world: &mut world,
            n: 0,
            sent: None,
        };
        for n in 1..=params.slots {
            client.n = n;
            let d = pipeline.run_slot(n as u32, &own.cast(), &mut client, &mut Unmetered)?;
            let sent = client.sent.take().ok_or(Error::Argument {
                name: "link",
                message: "the slot transmitted nothing".into(),
            })?;
            own = sent.own;
            let tracker = pipeline.onboard().tracker();
            let (outcome, nis, snr) = match d.update {
                Ok(r) => (Ok(r.kind), r.nis.to_f64(), r.snr.to_f64()),
                Err(e) => (Err(e), 0.0, 0.0),
            };
            slots.push(SlotRecord {
                n,
                own,
                w_e: sent.w_e,
                z: sent.z,
                truth: client.world.eve(n),
                estimate: tracker.estimate().map(cast),
                covariance: tracker.covariance().map(cast),
                nav_feasible: sent.nav_feasible,
                outcome,
                nis,
                snr,
                nees_pos: sent.nees_pos,
                since_turn: consistency::since_turn(client.world.route(), params.slot_s, n),
            });
        }
        Ok(Self {
            x0,
            p0,
            slots,
            mse_max: params.mse_max,
        })
    }

    /// The pipeline of the experiment in `T`: the scenario's tracker from x0, p0 and the
    /// navigator with look-ahead `look_ahead`.
    fn pipeline<T: Real>(
        scenario: &Scenario,
        params: &Params<f64>,
        look_ahead: usize,
        x0: &TargetState<f64>,
        p0: &Matrix6<f64>,
    ) -> Result<Pipeline<T>> {
        let onboard = Onboard::new(
            params.cast(),
            scenario.users.map(|u| u.map(cast)),
            scenario.tracker.cast(),
            NavConfig::<T>::paper().with_look_ahead(look_ahead),
            x0.map(cast),
            p0.map(cast),
        )?;
        Ok(Pipeline::new(onboard))
    }

    /// Feeds this run's recorded inputs (own states, beams, measurements) through a fresh
    /// pipeline in scalar `T`: the same filter arithmetic on identical inputs. Returns the
    /// estimates.
    pub fn replay<T: Real>(&self, scenario: &Scenario) -> Result<Vec<Vector6<T>>> {
        let mut pipeline = Self::pipeline::<T>(scenario, &scenario.params, 1, &self.x0, &self.p0)?;
        let mut out = Vec::with_capacity(self.slots.len());
        for s in &self.slots {
            // Errors make predict-only slots, as in the run.
            pipeline.run_slot(s.n as u32, &s.own.cast(), &mut Replayed(s), &mut Unmetered)?;
            out.push(*pipeline.onboard().tracker().estimate());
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
            consistency: Consistency::of(self.slots.iter().map(|s| (s.nees_pos, s.since_turn))),
        }
    }
}
