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

use super::consistency::{self, Consistency};
use crate::error::Result;
use crate::scenario::Scenario;
use crate::sim::world::World;
use isnc_core::allocation::{Allocation, SlotProblem};
use isnc_core::array::{cast_steering, Steering};
use isnc_core::mission::Mission;
use isnc_core::navigation::NavPlan;
use isnc_core::onboard::{Onboard, WiretapPrediction};
use isnc_core::params::M_TX;
use isnc_core::pipeline::{Pipeline, Reception, SlotScratch, Stages, Unmetered};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::{Measurement, PosteriorInformation, UpdateKind};
use isnc_core::{cast, Error as CoreError, Real};
use nalgebra::{Complex, Matrix6, Vector3, Vector6};

/// Options of one tracking run.
#[derive(Debug, Clone, Copy)]
pub struct TrackOptions {
    /// The mission flown (lambda and L; omega and the margin do not matter without users).
    pub mission: Mission<f64>,
    /// Seed of the world's noise and the initial estimate.
    pub seed: u64,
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
    /// Position NEES of the slot's prediction against the truth ([`crate::sim::consistency`]).
    pub nees_pos: Option<f64>,
    /// Slots since the E-UAV's latest turn ([`crate::sim::consistency::since_turn`]).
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

/// The tracking experiment's stages: navigation, wiretap prediction and update on board; no
/// users, so no bound and no allocation: all power as AN toward the prediction,
/// w_e = sqrt(p_max / M) a(q^_e\[n|n-1\] - q_b\[n\]).
#[derive(Debug, Clone, Copy, Default)]
struct NoUsers;

impl<T: Real> Stages<T> for NoUsers {
    type Error = CoreError;

    fn bound(&mut self, _: &Onboard<T>, _: &Vector3<T>) -> std::result::Result<T, CoreError> {
        Ok(T::zero())
    }

    fn information(
        &mut self,
        _: &Onboard<T>,
        _: &OwnState<T>,
    ) -> std::result::Result<PosteriorInformation<T>, CoreError> {
        Ok(PosteriorInformation {
            prior_covariance: Matrix6::identity(),
            per_gain: Matrix6::zeros(),
        })
    }

    fn allocate(
        &mut self,
        problem: &SlotProblem<T>,
        _: Option<usize>,
        out: &mut Allocation<T>,
    ) -> std::result::Result<(), CoreError> {
        let amplitude = (problem.params.p_max / T::lit(M_TX as f64)).sqrt();
        out.precoders.served = [false; isnc_core::K_MAX];
        out.precoders.w_e = problem.a_e * Complex::new(amplitude, T::zero());
        Ok(())
    }
}

/// A recorded slot fed back through the [`Pipeline`]: the [`NoUsers`] stages, except that the
/// plan holds at the recorded own state and the recorded beam is the sensing beam.
struct Replayed<'a>(&'a SlotRecord);

impl<T: Real> Stages<T> for Replayed<'_> {
    type Error = CoreError;

    fn navigate(
        &mut self,
        _: &Onboard<T>,
        _: &OwnState<T>,
    ) -> std::result::Result<NavPlan<T>, CoreError> {
        Ok(NavPlan::hold(&self.0.own.cast()))
    }

    fn bound(
        &mut self,
        onboard: &Onboard<T>,
        q_b: &Vector3<T>,
    ) -> std::result::Result<T, CoreError> {
        NoUsers.bound(onboard, q_b)
    }

    fn information(
        &mut self,
        onboard: &Onboard<T>,
        own: &OwnState<T>,
    ) -> std::result::Result<PosteriorInformation<T>, CoreError> {
        NoUsers.information(onboard, own)
    }

    fn allocate(
        &mut self,
        problem: &SlotProblem<T>,
        hint: Option<usize>,
        out: &mut Allocation<T>,
    ) -> std::result::Result<(), CoreError> {
        NoUsers.allocate(problem, hint, out)
    }

    fn sensing_beam(
        &mut self,
        _: &Onboard<T>,
        _: Option<&WiretapPrediction<T>>,
        _: &Steering<T>,
    ) -> Steering<T> {
        cast_steering(&self.0.w_e)
    }
}

impl TrackRun {
    /// Runs the experiment with the pipeline in scalar `T`.
    pub fn run<T: Real>(scenario: &Scenario, opts: TrackOptions) -> Result<Self> {
        let params = *scenario.params();
        let mut world = World::new(scenario, opts.seed)?;
        let (x0, p0) = world.initial_estimate(&scenario.initial_sd);
        let start = OwnState {
            q: (params.q_min + params.q_max) * 0.5,
            v: Vector3::zeros(),
        };
        let mut pipeline = Self::pipeline::<T>(scenario, opts.mission, &x0, &p0, &start)?;
        let mut scratch = SlotScratch::new(*pipeline.onboard().params());
        let mut slots = Vec::with_capacity(params.slots);
        for n in 1..=params.slots {
            let plan = pipeline.plan(&mut scratch, n as u32, &mut NoUsers, &mut Unmetered);
            let truth = world.eve(n);
            let nees_pos = consistency::position_nees(pipeline.onboard().tracker(), &truth);
            // The I-UAV flies the plan exactly and the world draws the echo of the AN.
            let own = plan.flight.own().cast::<f64>();
            let w_e = cast_steering(plan.sensing_beam);
            let z = world.echo(n, &own, &w_e)?;
            let nav_feasible = plan.flight.feasible;
            let rx = Reception {
                own: own.cast(),
                echo: z.map(|m| m.map(cast)),
            };
            let d = pipeline.finish(plan, &rx, &mut NoUsers, &mut Unmetered);
            let tracker = pipeline.onboard().tracker();
            let (outcome, nis, snr) = match d.update {
                Ok(r) => (Ok(r.kind), r.nis.to_f64(), r.snr.to_f64()),
                Err(e) => (Err(e), 0.0, 0.0),
            };
            slots.push(SlotRecord {
                n,
                own,
                w_e,
                z,
                truth,
                estimate: tracker.estimate().map(cast),
                covariance: tracker.covariance().map(cast),
                nav_feasible,
                outcome,
                nis,
                snr,
                nees_pos,
                since_turn: consistency::since_turn(world.route(), params.slot_s, n),
            });
        }
        Ok(Self {
            x0,
            p0,
            slots,
            mse_max: params.mse_max,
        })
    }

    /// The pipeline of the experiment in `T`: the scenario with `mission`, the tracker from
    /// x0, p0, the I-UAV at `start`.
    fn pipeline<T: Real>(
        scenario: &Scenario,
        mission: Mission<f64>,
        x0: &TargetState<f64>,
        p0: &Matrix6<f64>,
        start: &OwnState<f64>,
    ) -> Result<Pipeline<T>> {
        let config = scenario.config.with_mission(mission)?.cast()?;
        let onboard = Onboard::new(config, x0.map(cast), p0.map(cast))?;
        Ok(Pipeline::new(onboard, start.cast())?)
    }

    /// Feeds this run's recorded inputs (own states, beams, measurements) through a fresh
    /// pipeline in scalar `T`: the same filter arithmetic on identical inputs. Returns the
    /// estimates.
    pub fn replay<T: Real>(&self, scenario: &Scenario) -> Result<Vec<Vector6<T>>> {
        let mission = Mission {
            look_ahead: 1,
            ..*scenario.mission()
        };
        let start = self.slots.first().map_or(
            OwnState {
                q: Vector3::zeros(),
                v: Vector3::zeros(),
            },
            |s| s.own,
        );
        let mut pipeline = Self::pipeline::<T>(scenario, mission, &self.x0, &self.p0, &start)?;
        let mut scratch = SlotScratch::new(*pipeline.onboard().params());
        let mut out = Vec::with_capacity(self.slots.len());
        for s in &self.slots {
            // Errors make predict-only slots, as in the run.
            let mut stages = Replayed(s);
            let plan = pipeline.plan(&mut scratch, s.n as u32, &mut stages, &mut Unmetered);
            let rx = Reception {
                own: s.own.cast(),
                echo: s.z.map(|m| m.map(cast)),
            };
            pipeline.finish(plan, &rx, &mut stages, &mut Unmetered);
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
