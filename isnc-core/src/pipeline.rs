//! The slot (docs/design.md §2): the one composition of the on-board stages, each separately
//! metered. The firmware, the host's replay of a recording, the closed loop of Section IV and the
//! tracking experiment all run a slot through this [`Pipeline`]; what differs between them is a
//! [`Stages`] implementation (which stage a scheme replaces) and where the transmission goes.
//!
//! A slot has two phases, with the transmission between them:
//!
//! 1. [`Pipeline::plan`], from the own state alpha_b\[n-1\] the pipeline keeps (the INS's last
//!    report):
//!    * [`Stage::Predict`]: alpha_e\[n|n-1\] = F alpha_e\[n-1\], C_e\[n|n-1\] = F C_e\[n-1\] F^T +
//!      Q_alpha (eq. StatePrediction, CovarianceMatrixPrediction) ([`Onboard::predict`]);
//!    * [`Stage::Navigate`]: the acceleration a\[n\] and the planned q_b\[n\], v_b\[n\] toward
//!      q_Des\[n\] (eq. Navigation_Destination, NavProblemFormulationII, fallback
//!      NavProblemFormulationIII) ([`Onboard::navigate`]);
//!    * [`Stage::Wiretap`]: the predicted wiretap channel h^_be\[n|n-1\] = beta0 / d^_e
//!      a(q^_e\[n|n-1\] - q_b\[n\]) and its steering vector (eq. PredictedChannel)
//!      ([`Onboard::wiretap`]);
//!    * [`Stage::Bound`]: sigma_h^2 = margin DNN(C_pos, q_e\[n|n-1\], q_b\[n\]) (Fig.
//!      ChannelPredictModel, the int8 network of [`crate::bound`]) ([`Onboard::bound`]);
//!    * [`Stage::Allocate`]: the slot's problem (user channels from q_b\[n\], the posterior
//!      information; [`Onboard::problem_into`], the one place it is built) and the schedule +
//!      robust precoders (eq. ProblemFormulation) ([`allocation::allocate_near`]).
//!
//!    The result, a [`SlotPlan`], is what the I-UAV does in the slot: the flight (its
//!    [`NavPlan`]), the precoders (users' beams and AN) and the beam whose echo it senses.
//! 2. **Transmit** (not metered: the radio, the world or a recording): the I-UAV flies the plan
//!    and transmits the precoders; it receives the own state its INS reports after the flight,
//!    alpha_b\[n\], and the echo beta_e\[n\] (a [`Reception`]).
//! 3. [`Pipeline::finish`] with the reception: [`Stage::Update`], the EKF update with the echo at
//!    alpha_b\[n\] and the AN beam that was transmitted (eq. StateTracking, KalmanGain,
//!    CovPosteriorMSE) ([`Onboard::update`]); a missed echo is a predict-only slot. The
//!    pipeline keeps alpha_b\[n\]: the next slot navigates from it.
//!
//! [`Pipeline::run_slot`] is the three in one call, with a [`Link`] for the transmission.
//!
//! **Fallbacks** (the slot always goes on, the first failing stage is reported in
//! [`Decision::fallback`]); each is its stage's own:
//! * navigation error: [`NavPlan::braking`], the strongest braking within C2;
//! * wiretap, bound or allocation error: nobody served and all of p_max as AN toward the
//!   prediction ([`Precoders::jam_only`]); the zero beam when the wiretap stage failed (no
//!   direction);
//! * update error: the tracker stays at the prediction (a predict-only slot), reported in
//!   [`Decision::update`].
//!
//! **Adding a stage**: add a variant to [`Stage`] (and to [`Stage::ALL`]), a method with the
//! on-board default to [`Stages`], call it inside [`Pipeline::plan`] or [`Pipeline::finish`]
//! through `meter.measure(Stage::X, || ...)`, and put its outputs in [`SlotPlan`] or
//! [`Decision`]. The firmware prints one instruction count per entry of [`Stage::ALL`] and the
//! host compares the decision lines, so nothing else needs to change.

use crate::allocation::{self, Allocation, SlotProblem};
use crate::array::{self, Steering};
use crate::channel::Precoders;
use crate::navigation::{NavMode, NavPlan};
use crate::onboard::{Onboard, WiretapPrediction};
use crate::params::Params;
use crate::state::{OwnState, TargetState};
use crate::tracking::{Measurement, PosteriorInformation, UpdateReport};
use crate::{Error, Real, K_MAX};
use nalgebra::Vector3;

/// One separately metered stage of the slot, in execution order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// EKF prediction (eq. StatePrediction, CovarianceMatrixPrediction).
    Predict,
    /// Navigation (eq. NavProblemFormulationII / III).
    Navigate,
    /// Wiretap channel prediction and its steering vector (eq. PredictedChannel).
    Wiretap,
    /// The DNN error bound sigma_h^2 (Fig. ChannelPredictModel).
    Bound,
    /// The allocation problem and the schedule + robust precoders (eq. ProblemFormulation).
    Allocate,
    /// EKF update with the slot's echo (eq. StateTracking).
    Update,
}

impl Stage {
    /// Every stage, in execution order.
    pub const ALL: [Stage; 6] = [
        Stage::Predict,
        Stage::Navigate,
        Stage::Wiretap,
        Stage::Bound,
        Stage::Allocate,
        Stage::Update,
    ];
    /// Number of stages.
    pub const COUNT: usize = Stage::ALL.len();

    /// Short name (used in the firmware's output and the reports): the stage's verb, as the
    /// [`Stages`] method and the [`Onboard`] method are named.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Predict => "predict",
            Stage::Navigate => "navigate",
            Stage::Wiretap => "wiretap",
            Stage::Bound => "bound",
            Stage::Allocate => "allocate",
            Stage::Update => "update",
        }
    }

    /// Position in [`Stage::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Measures the cost of each stage: the firmware counts instructions, the host does nothing.
pub trait Meter {
    /// Runs `f` (the whole of stage `stage`) and returns its result.
    fn measure<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R;
}

/// The meter that measures nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Unmetered;

impl Meter for Unmetered {
    #[inline(always)]
    fn measure<R>(&mut self, _stage: Stage, f: impl FnOnce() -> R) -> R {
        f()
    }
}

/// The stages of a slot as the [`Pipeline`] calls them. Every method defaults to the on-board
/// stage ([`Onboard`]'s method of the same name); a scheme that differs overrides some
/// (Section IV-C: the genius scheme knows the E-UAV's state, WNS holds its position, SCSS senses
/// with its own beam and a reduced MF gain; the host's reference allocator replaces
/// [`Stages::allocate`]). [`OnBoard`] is the on-board stages themselves.
pub trait Stages<T: Real> {
    /// What a stage's failure is (the core's [`Error`] on board; a host's stages may fail in
    /// their own ways, e.g. a reference solver).
    type Error: From<Error>;

    /// The EKF prediction.
    fn predict(&mut self, onboard: &mut Onboard<T>) {
        onboard.predict();
    }

    /// Navigation from the own state `own` (alpha_b\[n-1\]).
    fn navigate(
        &mut self,
        onboard: &Onboard<T>,
        own: &OwnState<T>,
    ) -> Result<NavPlan<T>, Self::Error> {
        Ok(onboard.navigate(own)?)
    }

    /// The predicted wiretap channel from the planned position `q_b`.
    fn wiretap(
        &mut self,
        onboard: &Onboard<T>,
        q_b: &Vector3<T>,
    ) -> Result<WiretapPrediction<T>, Self::Error> {
        Ok(onboard.wiretap(q_b)?)
    }

    /// The bound sigma_h^2 on the wiretap prediction error at the planned `q_b`.
    fn bound(&mut self, onboard: &Onboard<T>, q_b: &Vector3<T>) -> Result<T, Self::Error> {
        Ok(onboard.bound(q_b)?)
    }

    /// The allocation problem's posterior information at the planned own state (eq.
    /// CovPosteriorMSEInverse).
    fn information(
        &mut self,
        onboard: &Onboard<T>,
        own: &OwnState<T>,
    ) -> Result<PosteriorInformation<T>, Self::Error> {
        Ok(onboard.information(own)?)
    }

    /// The schedule and the robust precoders of `problem`, written into `out`; `hint` is the
    /// previous slot's K~ (`None` in the first slot), where the on-board schedule search
    /// starts ([`allocation::allocate_near`]).
    fn allocate(
        &mut self,
        problem: &SlotProblem<T>,
        hint: Option<usize>,
        out: &mut Allocation<T>,
    ) -> Result<(), Self::Error> {
        Ok(allocator(problem, hint, out)?)
    }

    /// The beam whose echo the update uses: the AN beam `w_e` the allocation chose (or the
    /// fallback's); `wiretap` is the slot's prediction (`None` if that stage failed).
    fn sensing_beam(
        &mut self,
        _onboard: &Onboard<T>,
        _wiretap: Option<&WiretapPrediction<T>>,
        w_e: &Steering<T>,
    ) -> Steering<T> {
        *w_e
    }

    /// The EKF update with the echo (None: missed) at own state `own`, sensed with `w_e`.
    fn update(
        &mut self,
        onboard: &mut Onboard<T>,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Self::Error> {
        Ok(onboard.update(own, echo, w_e)?)
    }
}

/// The on-board stages, every [`Stages`] method at its default (what flies).
#[derive(Debug, Clone, Copy, Default)]
pub struct OnBoard;

impl<T: Real> Stages<T> for OnBoard {
    type Error = Error;
}

/// What the I-UAV does in slot n, from [`Pipeline::plan`]: the flight, the precoders to
/// transmit and the beam it senses with, with the intermediate results that produced them. It
/// borrows the slot's work space ([`SlotScratch`]), which holds the problem and the precoders.
#[derive(Debug)]
pub struct SlotPlan<'s, T: Real, E = Error> {
    /// Slot index n.
    pub n: u32,
    /// The flight: the navigation plan the I-UAV flies.
    pub flight: NavPlan<T>,
    /// The wiretap prediction (`None` if that stage failed).
    pub wiretap: Option<&'s WiretapPrediction<T>>,
    /// sigma_h^2 (`None` if the bound stage failed).
    pub sigma_h2: Option<T>,
    /// The allocation problem (`None` if an earlier stage failed or it could not be built).
    pub problem: Option<&'s SlotProblem<T>>,
    /// The precoders to transmit: the allocation's, or the jam-only fallback's.
    pub precoders: &'s Precoders<T>,
    /// Whether `precoders` are the allocation's (false: the fallback's).
    pub allocated: bool,
    /// The beam whose echo the update uses ([`Stages::sensing_beam`]).
    pub sensing_beam: &'s Steering<T>,
    /// The AN's gain toward the prediction, |a_e^H w_e|^2 (W).
    pub gain: T,
    /// The allocation's predicted tracking MSE (`None` after a fallback).
    pub mse: Option<T>,
    /// The first stage that failed and fell back, with its error.
    pub fallback: Option<(Stage, E)>,
}

/// What the I-UAV receives for the update of slot n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reception<T: Real> {
    /// Its own state alpha_b\[n\] as the INS reports it after the flight.
    pub own: OwnState<T>,
    /// The echo beta_e\[n\] (None: missed).
    pub echo: Option<Measurement<T>>,
}

/// Where the slot's transmission goes in [`Pipeline::run_slot`]: the simulated world, or a
/// recording of it.
pub trait Link<T: Real> {
    /// What can go wrong outside the core ([`core::convert::Infallible`] for a recording).
    type Error;

    /// Flies `plan.flight` and transmits `plan.precoders` on board `onboard`; returns what the
    /// I-UAV receives.
    fn transmit<E>(
        &mut self,
        onboard: &Onboard<T>,
        plan: &SlotPlan<'_, T, E>,
    ) -> Result<Reception<T>, Self::Error>;
}

/// What the pipeline decided in one slot (the firmware prints it; the host compares it).
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<T: Real, E = Error> {
    /// Slot index n.
    pub n: u32,
    /// Which navigation problem produced the plan ([`NavMode::Braking`] after a fallback).
    pub nav_mode: NavMode,
    /// Commanded acceleration a\[n\].
    pub acceleration: Vector3<T>,
    /// Indices of the served users (empty after an allocation fallback).
    pub served: heapless::Vec<u8, K_MAX>,
    /// Beam gain of the transmitted AN toward the predicted E-UAV, |a_e^H w_e|^2 (W).
    pub gain: T,
    /// sigma_h^2, the bound on the wiretap prediction error (`None` if the stage failed).
    pub sigma_h2: Option<T>,
    /// The allocation's predicted tracking MSE Tr C_e\[n\](g) (`None` after a fallback).
    pub mse: Option<T>,
    /// Posterior estimate alpha_e\[n\].
    pub estimate: TargetState<T>,
    /// Tr C_e\[n\].
    pub covariance_trace: T,
    /// The update's report, or the error that made the slot predict-only.
    pub update: Result<UpdateReport<T>, E>,
    /// The first stage before the update that failed and fell back, with its error.
    pub fallback: Option<(Stage, E)>,
}

impl<T: Real, E> Decision<T, E> {
    /// Whether any stage failed (a fallback or an update error).
    pub fn has_error(&self) -> bool {
        self.fallback.is_some() || self.update.is_err()
    }
}

/// The pipeline's state across slots: the on-board state ([`Onboard`]: configuration,
/// tracker, navigator), the own state the INS last reported (where the next slot navigates
/// from) and the number of users the last slot served (where its schedule search starts).
#[derive(Debug, Clone, Copy)]
pub struct Pipeline<T: Real> {
    onboard: Onboard<T>,
    own: OwnState<T>,
    served_last: Option<usize>,
}

/// The slot's work space: the wiretap prediction, the slot's problem, its allocation and the
/// sensing beam (~3.8 KiB in `f32`), what a [`SlotPlan`] refers to. [`Pipeline::run_slot`]
/// keeps it on the stack; a caller with a small stack passes its own (e.g. in static memory,
/// as the firmware does) to [`Pipeline::run_slot_in`] or [`Pipeline::plan`]. Nothing in it
/// outlives the slot.
#[derive(Debug, Clone, Copy)]
pub struct SlotScratch<T: Real> {
    wiretap: Option<WiretapPrediction<T>>,
    problem: SlotProblem<T>,
    allocation: Allocation<T>,
    sensing_beam: Steering<T>,
}

impl<T: Real> SlotScratch<T> {
    /// An empty work space.
    pub fn new(params: Params<T>) -> Self {
        Self {
            wiretap: None,
            problem: SlotProblem::zeroed(params),
            allocation: Allocation::empty(),
            sensing_beam: Steering::zeros(),
        }
    }
}

impl<T: Real> Pipeline<T> {
    /// The pipeline of the on-board state `onboard`, the I-UAV at `start` (alpha_b\[0\], where
    /// slot 1 navigates from). A `start` with a non-finite entry is [`Error::NonFinite`], one
    /// beyond [`crate::state::MAX_STATE`] [`Error::OutOfRange`] (the limits of the tracker's
    /// states): slot 1 would navigate from it.
    pub fn new(onboard: Onboard<T>, start: OwnState<T>) -> Result<Self, Error> {
        for x in start.q.iter().chain(start.v.iter()) {
            crate::state::bounded(*x, "start own state")?;
        }
        Ok(Self {
            onboard,
            own: start,
            served_last: None,
        })
    }

    /// The on-board state (configuration, tracker, navigator).
    pub fn onboard(&self) -> &Onboard<T> {
        &self.onboard
    }

    /// The own state the next slot navigates from (the INS's last report).
    pub fn own(&self) -> &OwnState<T> {
        &self.own
    }

    /// Phase 1 of slot `n`: predict, navigate, wiretap, bound and allocate, each inside
    /// `meter`, with the stages of `stages`, in the work space `scratch` (overwritten). A stage
    /// error takes the fallback of the module docs and is reported in [`SlotPlan::fallback`].
    ///
    /// Stack: each stage is one out-of-line call (`#[inline(never)]`), so its scratch (the
    /// allocator's work space, the filter's matrices) is live only while it runs; what crosses
    /// stages is small (the plan, the wiretap prediction), and the problem and the precoders
    /// stay in `scratch`.
    pub fn plan<'s, S, M>(
        &mut self,
        scratch: &'s mut SlotScratch<T>,
        n: u32,
        stages: &mut S,
        meter: &mut M,
    ) -> SlotPlan<'s, T, S::Error>
    where
        S: Stages<T> + ?Sized,
        M: Meter,
    {
        let onboard = &mut self.onboard;
        meter.measure(Stage::Predict, || stage_predict(stages, onboard));
        let onboard = &self.onboard;
        let own = self.own;
        let mut fallback = None;
        let mut note = |stage: Stage, e: S::Error| {
            if fallback.is_none() {
                fallback = Some((stage, e));
            }
        };
        let flight = meter
            .measure(Stage::Navigate, || stage_navigate(stages, onboard, &own))
            .unwrap_or_else(|e| {
                note(Stage::Navigate, e);
                NavPlan::braking(onboard.params(), &own)
            });
        let q_b = flight.position;
        scratch.wiretap = None;
        meter
            .measure(Stage::Wiretap, || {
                stage_wiretap(stages, onboard, &q_b, &mut scratch.wiretap)
            })
            .unwrap_or_else(|e| note(Stage::Wiretap, e));
        let sigma_h2 = meter
            .measure(Stage::Bound, || stage_bound(stages, onboard, &q_b))
            .map_err(|e| note(Stage::Bound, e))
            .ok();
        let SlotScratch {
            wiretap,
            problem,
            allocation: a,
            sensing_beam,
        } = scratch;
        let mut built = false;
        let allocated = match (wiretap.as_ref(), sigma_h2) {
            (Some(w), Some(s)) => meter.measure(Stage::Allocate, || {
                stage_allocate(
                    stages,
                    onboard,
                    &flight.own(),
                    (w, s, self.served_last),
                    (problem, &mut *a),
                    &mut built,
                )
            }),
            // An earlier stage failed (and is the slot's fallback): nothing to allocate.
            _ => Ok(false),
        };
        let allocated = allocated.unwrap_or_else(|e| {
            note(Stage::Allocate, e);
            false
        });
        let (gain, mse) = if allocated {
            (a.sensing_gain, Some(a.mse))
        } else {
            let zero = Steering::zeros();
            let a_e = wiretap.as_ref().map_or(&zero, |w| &w.a_e);
            allocation::jam_only_into(&mut a.precoders, a_e, onboard.params().p_max);
            (array::dotc(a_e, &a.precoders.w_e).norm_sqr(), None)
        };
        *sensing_beam = stages.sensing_beam(onboard, wiretap.as_ref(), &a.precoders.w_e);
        SlotPlan {
            n,
            flight,
            wiretap: wiretap.as_ref(),
            sigma_h2,
            problem: built.then_some(&*problem),
            precoders: &a.precoders,
            allocated,
            sensing_beam,
            gain,
            mse,
            fallback,
        }
    }

    /// Phase 3 of the slot of `plan`: the update with the reception `rx` (inside `meter`), and
    /// the decision. The pipeline keeps `rx.own` for the next slot's navigation.
    pub fn finish<S, M>(
        &mut self,
        plan: SlotPlan<'_, T, S::Error>,
        rx: &Reception<T>,
        stages: &mut S,
        meter: &mut M,
    ) -> Decision<T, S::Error>
    where
        S: Stages<T> + ?Sized,
        M: Meter,
    {
        let onboard = &mut self.onboard;
        let update = meter.measure(Stage::Update, || {
            stage_update(
                stages,
                onboard,
                &rx.own,
                rx.echo.as_ref(),
                plan.sensing_beam,
            )
        });
        self.own = rx.own;
        let mut served = heapless::Vec::new();
        let users = self.onboard.params().users;
        for (k, s) in plan.precoders.served.iter().enumerate().take(users) {
            if *s {
                let _ = served.push(k as u8);
            }
        }
        self.served_last = Some(served.len());
        let tracker = self.onboard.tracker();
        Decision {
            n: plan.n,
            nav_mode: plan.flight.mode,
            acceleration: plan.flight.acceleration,
            served,
            gain: plan.gain,
            sigma_h2: plan.sigma_h2,
            mse: plan.mse,
            estimate: *tracker.estimate(),
            covariance_trace: tracker.covariance().trace(),
            update,
            fallback: plan.fallback,
        }
    }

    /// The whole slot `n` in one call, with the stages of `stages`, the transmission through
    /// `link` and every stage inside `meter`: [`Pipeline::plan`], [`Link::transmit`],
    /// [`Pipeline::finish`]. Fails only when the link does.
    pub fn run_slot<S, L, M>(
        &mut self,
        n: u32,
        stages: &mut S,
        link: &mut L,
        meter: &mut M,
    ) -> Result<Decision<T, S::Error>, L::Error>
    where
        S: Stages<T> + ?Sized,
        L: Link<T>,
        M: Meter,
    {
        let mut scratch = SlotScratch::new(*self.onboard.params());
        self.run_slot_in(&mut scratch, n, stages, link, meter)
    }

    /// [`Pipeline::run_slot`] with the allocation stage's work space `scratch` (overwritten).
    pub fn run_slot_in<S, L, M>(
        &mut self,
        scratch: &mut SlotScratch<T>,
        n: u32,
        stages: &mut S,
        link: &mut L,
        meter: &mut M,
    ) -> Result<Decision<T, S::Error>, L::Error>
    where
        S: Stages<T> + ?Sized,
        L: Link<T>,
        M: Meter,
    {
        let plan = self.plan(scratch, n, stages, meter);
        let rx = link.transmit(&self.onboard, &plan)?;
        Ok(self.finish(plan, &rx, stages, meter))
    }
}

// The stages, each out of line so that its scratch is only on the stack while it runs (see
// `Pipeline::plan`).

#[inline(never)]
fn stage_predict<T: Real, S: Stages<T> + ?Sized>(stages: &mut S, onboard: &mut Onboard<T>) {
    stages.predict(onboard);
}

#[inline(never)]
fn stage_navigate<T: Real, S: Stages<T> + ?Sized>(
    stages: &mut S,
    onboard: &Onboard<T>,
    own: &OwnState<T>,
) -> Result<NavPlan<T>, S::Error> {
    stages.navigate(onboard, own)
}

/// Writes the prediction into `out` (left `None` on an error): the stage's `Result` stays in
/// this frame, and the slot's frame holds one copy of the two steering vectors.
#[inline(never)]
fn stage_wiretap<T: Real, S: Stages<T> + ?Sized>(
    stages: &mut S,
    onboard: &Onboard<T>,
    q_b: &Vector3<T>,
    out: &mut Option<WiretapPrediction<T>>,
) -> Result<(), S::Error> {
    *out = Some(stages.wiretap(onboard, q_b)?);
    Ok(())
}

#[inline(never)]
fn stage_bound<T: Real, S: Stages<T> + ?Sized>(
    stages: &mut S,
    onboard: &Onboard<T>,
    q_b: &Vector3<T>,
) -> Result<T, S::Error> {
    stages.bound(onboard, q_b)
}

/// The allocation stage: the problem built in `problem` (`built` set once it is) and the
/// allocation written into `allocation`. `inputs` are the wiretap prediction, sigma_h^2 and
/// the schedule search's hint (the last slot's K~). Ok(true) when the allocation stands.
#[inline(never)]
fn stage_allocate<T: Real, S: Stages<T> + ?Sized>(
    stages: &mut S,
    onboard: &Onboard<T>,
    planned: &OwnState<T>,
    (wiretap, sigma_h2, hint): (&WiretapPrediction<T>, T, Option<usize>),
    (problem, allocation): (&mut SlotProblem<T>, &mut Allocation<T>),
    built: &mut bool,
) -> Result<bool, S::Error> {
    let info = stages.information(onboard, planned)?;
    onboard.problem_into(planned, wiretap, sigma_h2, info, problem)?;
    *built = true;
    stages.allocate(problem, hint, allocation)?;
    Ok(true)
}

/// The allocator on its own frame (so the firmware's stack figures separate it from the
/// problem's).
#[inline(never)]
fn allocator<T: Real>(
    problem: &allocation::SlotProblem<T>,
    hint: Option<usize>,
    out: &mut allocation::Allocation<T>,
) -> Result<(), Error> {
    allocation::allocate_near(problem, hint, out)
}

#[inline(never)]
fn stage_update<T: Real, S: Stages<T> + ?Sized>(
    stages: &mut S,
    onboard: &mut Onboard<T>,
    own: &OwnState<T>,
    echo: Option<&Measurement<T>>,
    w_e: &Steering<T>,
) -> Result<UpdateReport<T>, S::Error> {
    stages.update(onboard, own, echo, w_e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, Mission, NavConfig, TrackerConfig};
    use nalgebra::{Matrix6, Vector6};

    /// The start own state is checked as the INS reports are: non-finite or beyond the state
    /// limit is a typed error, a start inside the box is accepted.
    #[test]
    fn the_start_own_state_is_validated() {
        let mut params = Params::<f64>::table_i();
        params.users = 2;
        let users = [
            Vector3::new(100.0, 100.0, 0.0),
            Vector3::new(400.0, 300.0, 0.0),
        ];
        let config = Config::new(
            params,
            &users,
            Mission::paper(),
            TrackerConfig::paper(),
            NavConfig::paper(),
        )
        .unwrap();
        let x0 = Vector6::new(300.0, 300.0, 60.0, 1.0, 0.0, 0.0);
        let onboard = Onboard::new(config, x0, Matrix6::identity()).unwrap();
        let at = |q: Vector3<f64>| {
            Pipeline::new(
                onboard,
                OwnState {
                    q,
                    v: Vector3::zeros(),
                },
            )
        };
        assert!(at(Vector3::new(250.0, 250.0, 75.0)).is_ok());
        assert!(matches!(
            at(Vector3::new(f64::NAN, 250.0, 75.0)),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            at(Vector3::new(250.0, 2e9, 75.0)),
            Err(Error::OutOfRange { .. })
        ));
    }
}
