//! The slot (docs/design.md §2): the one composition of the six on-board stages, each separately
//! metered. The firmware, the host's replay of a recording, the closed loop of Section IV and the
//! tracking experiment all run a slot through [`Pipeline::run_slot`]; what differs between them
//! is a [`Stages`] implementation (which stage a scheme replaces) and a [`Link`] (where the
//! transmission goes and the echo comes from).
//!
//! Per slot n, from the own state alpha_b\[n-1\] the INS reports at the slot's start:
//!
//! 1. [`Stage::Predict`]: alpha_e\[n|n-1\] = F alpha_e\[n-1\], C_e\[n|n-1\] = F C_e\[n-1\] F^T + Q_alpha
//!    (eq. StatePrediction, CovarianceMatrixPrediction) ([`Onboard::predict`]).
//! 2. [`Stage::Navigate`]: the acceleration a\[n\] and the planned q_b\[n\], v_b\[n\] from alpha_b\[n-1\]
//!    toward q_Des\[n\] (eq. Navigation_Destination, NavProblemFormulationII, fallback
//!    NavProblemFormulationIII) ([`Onboard::navigate`]).
//! 3. [`Stage::Wiretap`]: the predicted wiretap channel h^_be\[n|n-1\] = beta0 / d^_e
//!    a(q^_e\[n|n-1\] - q_b\[n\]) and its steering vector (eq. PredictedChannel)
//!    ([`Onboard::predict_wiretap`]), from the planned q_b\[n\].
//! 4. [`Stage::Bound`]: sigma_h^2 = margin DNN(C_pos, q_e\[n|n-1\], q_b\[n\]) (Fig.
//!    ChannelPredictModel, the int8 network of [`crate::bound`]) ([`Onboard::error_bound`]).
//! 5. [`Stage::Allocate`]: the slot's problem (user channels from q_b\[n\], the posterior
//!    information) ([`Onboard::allocation_problem`]) and the schedule + robust precoders
//!    (eq. ProblemFormulation) ([`allocation::allocate_near`]). Then the [`Link`] transmits the
//!    precoders while the I-UAV flies the plan, and returns the own state the INS reports after
//!    the flight, alpha_b\[n\], and the echo beta_e\[n\] (not metered: it is the world, or the
//!    recording).
//! 6. [`Stage::Update`]: the EKF update with the echo at alpha_b\[n\] and the AN beam w_e that was
//!    transmitted (eq. StateTracking, KalmanGain, CovPosteriorMSE) ([`Onboard::feed`]); a
//!    missed echo is a predict-only slot.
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
//! on-board default to [`Stages`], call it inside [`Pipeline::run_slot`] through
//! `meter.measure(Stage::X, || ...)`, and put its outputs in [`Decision`]. The firmware prints one
//! instruction count per entry of [`Stage::ALL`] and the host compares the decision lines, so
//! nothing else needs to change.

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

    /// Short name (used in the firmware's output and the reports).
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

/// The stages of a slot as [`Pipeline::run_slot`] calls them. Every method defaults to the
/// on-board stage; a scheme that differs overrides one (Section IV-C: the genius scheme knows
/// the E-UAV's state, WNS holds its position, SCSS senses with its own beam and a reduced MF
/// gain; the host's reference allocator replaces [`Stages::allocate`]).
pub trait Stages<T: Real> {
    /// Stage 1: the EKF prediction.
    fn predict(&mut self, onboard: &mut Onboard<T>) {
        onboard.predict();
    }

    /// Stage 2: navigation from the INS's own state `own` (alpha_b\[n-1\]).
    fn navigate(&mut self, onboard: &Onboard<T>, own: &OwnState<T>) -> Result<NavPlan<T>, Error> {
        onboard.navigate(own)
    }

    /// Stage 3: the predicted wiretap channel from the planned position `q_b`.
    fn wiretap(
        &mut self,
        onboard: &Onboard<T>,
        q_b: &Vector3<T>,
    ) -> Result<WiretapPrediction<T>, Error> {
        onboard.predict_wiretap(q_b)
    }

    /// Stage 4: the bound sigma_h^2 on the wiretap prediction error at the planned `q_b`.
    fn bound(&mut self, onboard: &Onboard<T>, q_b: &Vector3<T>) -> Result<T, Error> {
        onboard.error_bound(q_b)
    }

    /// Stage 5, the problem's posterior information at the planned own state (eq.
    /// CovPosteriorMSEInverse).
    fn information(
        &mut self,
        onboard: &Onboard<T>,
        own: &OwnState<T>,
    ) -> Result<PosteriorInformation<T>, Error> {
        onboard.tracker().information(onboard.params(), own)
    }

    /// Stage 5, the schedule and the robust precoders of `problem`, written into `out`;
    /// `hint` is the previous slot's K~ (`None` in the first slot), where the on-board
    /// schedule search starts ([`allocation::allocate_near`]).
    fn allocate(
        &mut self,
        problem: &SlotProblem<T>,
        hint: Option<usize>,
        out: &mut Allocation<T>,
    ) -> Result<(), Error> {
        allocator(problem, hint, out)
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

    /// Stage 6: the EKF update with the echo (None: missed) at own state `own`, sensed with
    /// `w_e`.
    fn update(
        &mut self,
        onboard: &mut Onboard<T>,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>, Error> {
        onboard.feed(own, echo, w_e)
    }
}

/// What the slot transmits, as its [`Link`] sees it (between the allocation and the update).
#[derive(Debug, Clone, Copy)]
pub struct Transmission<'a, T: Real> {
    /// Slot index n.
    pub n: u32,
    /// The on-board state (the tracker holds the prediction alpha_e\[n|n-1\]).
    pub onboard: &'a Onboard<T>,
    /// The navigation plan the I-UAV flies.
    pub plan: &'a NavPlan<T>,
    /// sigma_h^2 (`None` if the bound stage failed).
    pub sigma_h2: Option<T>,
    /// The allocation problem (`None` if it could not be built).
    pub problem: Option<&'a SlotProblem<T>>,
    /// The precoders transmitted: the allocation's, or the jam-only fallback's.
    pub precoders: &'a Precoders<T>,
    /// Whether `precoders` are the allocation's (false: the fallback's).
    pub allocated: bool,
    /// The beam whose echo the update uses ([`Stages::sensing_beam`]).
    pub sensing_beam: &'a Steering<T>,
}

/// What the I-UAV receives for the update of slot n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reception<T: Real> {
    /// Its own state alpha_b\[n\] as the INS reports it after the flight.
    pub own: OwnState<T>,
    /// The echo beta_e\[n\] (None: missed).
    pub echo: Option<Measurement<T>>,
}

/// Where the slot's transmission goes: the simulated world, or a recording of it.
pub trait Link<T: Real> {
    /// What can go wrong outside the core ([`core::convert::Infallible`] for a recording).
    type Error;

    /// Transmits `tx` while the I-UAV flies its plan; returns what the I-UAV receives.
    fn transmit(&mut self, tx: &Transmission<'_, T>) -> Result<Reception<T>, Self::Error>;
}

/// What the pipeline decided in one slot (the firmware prints it; the host compares it).
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<T: Real> {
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
    /// The update's report, or the core error that made the slot predict-only.
    pub update: Result<UpdateReport<T>, Error>,
    /// The first stage before the update that failed and fell back, with its error.
    pub fallback: Option<(Stage, Error)>,
}

impl<T: Real> Decision<T> {
    /// Whether any stage failed (a fallback or an update error).
    pub fn has_error(&self) -> bool {
        self.fallback.is_some() || self.update.is_err()
    }
}

/// The pipeline's state across slots: the on-board state ([`Onboard`]: parameters, GUs, tracker,
/// navigator) and the number of users the last slot served (where the next slot's schedule
/// search starts).
#[derive(Debug, Clone, Copy)]
pub struct Pipeline<T: Real> {
    onboard: Onboard<T>,
    served_last: Option<usize>,
}

/// The allocation stage's work space: the slot's problem and its allocation (~3.4 KiB in
/// `f32`). [`Pipeline::run_slot`] keeps it on the stack; a caller with a small stack passes
/// its own (e.g. in static memory, as the firmware does) to [`Pipeline::run_slot_in`].
/// Nothing in it outlives the slot.
#[derive(Debug, Clone, Copy)]
pub struct SlotScratch<T: Real> {
    problem: SlotProblem<T>,
    allocation: Allocation<T>,
}

impl<T: Real> SlotScratch<T> {
    /// An empty work space.
    pub fn new(params: Params<T>) -> Self {
        Self {
            problem: SlotProblem::zeroed(params),
            allocation: Allocation::empty(),
        }
    }
}

impl<T: Real> Pipeline<T> {
    /// The pipeline of the on-board state `onboard`.
    pub fn new(onboard: Onboard<T>) -> Self {
        Self {
            onboard,
            served_last: None,
        }
    }

    /// The on-board state (parameters, tracker, navigator).
    pub fn onboard(&self) -> &Onboard<T> {
        &self.onboard
    }

    /// Runs every stage of slot `n` from the INS's own state `own` (alpha_b\[n-1\]), each inside
    /// `meter`, with the stages of `client` and its link, and returns the decision. Fails only
    /// when the link does: a stage error takes the fallback of the module docs and is reported
    /// in [`Decision::fallback`] (or [`Decision::update`]).
    ///
    /// Stack: each stage is one out-of-line call (`#[inline(never)]`), so its scratch (the
    /// allocation problem, the allocator's work space, the filter's matrices) is live only while
    /// it runs; what crosses stages is small (the plan, the wiretap prediction, and of the
    /// allocation only the `Transmit` summary: served set, sensing beam, gain, MSE).
    pub fn run_slot<C, M>(
        &mut self,
        n: u32,
        own: &OwnState<T>,
        client: &mut C,
        meter: &mut M,
    ) -> Result<Decision<T>, C::Error>
    where
        C: Stages<T> + Link<T>,
        M: Meter,
    {
        let mut scratch = SlotScratch::new(*self.onboard.params());
        self.run_slot_in(&mut scratch, n, own, client, meter)
    }

    /// [`Pipeline::run_slot`] with the allocation stage's work space `scratch` (overwritten).
    pub fn run_slot_in<C, M>(
        &mut self,
        scratch: &mut SlotScratch<T>,
        n: u32,
        own: &OwnState<T>,
        client: &mut C,
        meter: &mut M,
    ) -> Result<Decision<T>, C::Error>
    where
        C: Stages<T> + Link<T>,
        M: Meter,
    {
        let onboard = &mut self.onboard;
        meter.measure(Stage::Predict, || stage_predict(client, onboard));
        let onboard = &self.onboard;
        let mut fallback = None;
        let mut note = |stage: Stage, e: Error| {
            if fallback.is_none() {
                fallback = Some((stage, e));
            }
        };
        let nav = meter
            .measure(Stage::Navigate, || stage_navigate(client, onboard, own))
            .unwrap_or_else(|e| {
                note(Stage::Navigate, e);
                NavPlan::braking(onboard.params(), own)
            });
        let q_b = nav.position;
        let mut wiretap = None;
        meter
            .measure(Stage::Wiretap, || {
                stage_wiretap(client, onboard, &q_b, &mut wiretap)
            })
            .unwrap_or_else(|e| note(Stage::Wiretap, e));
        let sigma_h2 = meter
            .measure(Stage::Bound, || stage_bound(client, onboard, &q_b))
            .map_err(|e| note(Stage::Bound, e))
            .ok();
        let mut transmit = Transmit {
            served: [false; K_MAX],
            w_sense: Steering::zeros(),
            gain: T::zero(),
            mse: None,
        };
        let (allocated, rx) = stage_allocate(
            n,
            client,
            onboard,
            &nav,
            (wiretap.as_ref(), sigma_h2, self.served_last),
            meter,
            (scratch, &mut transmit),
        );
        if let Err(e) = allocated {
            note(Stage::Allocate, e);
        }
        let rx = rx?;
        let onboard = &mut self.onboard;
        let update = meter.measure(Stage::Update, || {
            stage_update(
                client,
                onboard,
                &rx.own,
                rx.echo.as_ref(),
                &transmit.w_sense,
            )
        });
        let mut served = heapless::Vec::new();
        let users = self.onboard.params().users;
        for (k, s) in transmit.served.iter().enumerate().take(users) {
            if *s {
                let _ = served.push(k as u8);
            }
        }
        self.served_last = Some(served.len());
        let tracker = self.onboard.tracker();
        Ok(Decision {
            n,
            nav_mode: nav.mode,
            acceleration: nav.acceleration,
            served,
            gain: transmit.gain,
            sigma_h2,
            mse: transmit.mse,
            estimate: *tracker.estimate(),
            covariance_trace: tracker.covariance().trace(),
            update,
            fallback,
        })
    }
}

/// What the slot transmitted, as far as the update and the decision need it: the served set,
/// the sensing beam, the AN's gain toward the prediction and the allocation's predicted MSE
/// (`None` after a fallback). The users' beams stay in the allocation stage.
#[derive(Debug, Clone, Copy)]
struct Transmit<T: Real> {
    served: [bool; K_MAX],
    w_sense: Steering<T>,
    gain: T,
    mse: Option<T>,
}

// The stages, each out of line so that its scratch is only on the stack while it runs (see
// `Pipeline::run_slot`).

#[inline(never)]
fn stage_predict<T: Real, C: Stages<T>>(client: &mut C, onboard: &mut Onboard<T>) {
    client.predict(onboard);
}

#[inline(never)]
fn stage_navigate<T: Real, C: Stages<T>>(
    client: &mut C,
    onboard: &Onboard<T>,
    own: &OwnState<T>,
) -> Result<NavPlan<T>, Error> {
    client.navigate(onboard, own)
}

/// Writes the prediction into `out` (left `None` on an error): the stage's `Result` stays in
/// this frame, and the slot's frame holds one copy of the two steering vectors.
#[inline(never)]
fn stage_wiretap<T: Real, C: Stages<T>>(
    client: &mut C,
    onboard: &Onboard<T>,
    q_b: &Vector3<T>,
    out: &mut Option<WiretapPrediction<T>>,
) -> Result<(), Error> {
    *out = Some(client.wiretap(onboard, q_b)?);
    Ok(())
}

#[inline(never)]
fn stage_bound<T: Real, C: Stages<T>>(
    client: &mut C,
    onboard: &Onboard<T>,
    q_b: &Vector3<T>,
) -> Result<T, Error> {
    client.bound(onboard, q_b)
}

/// Stage 5 and the transmission: the problem and the allocation live in this frame while the
/// link transmits, and only the [`Transmit`] summary leaves it (written into `out`). `inputs` are
/// the wiretap prediction and sigma_h^2 (`None` where their stage failed) and the schedule
/// search's hint (the last slot's K~). Returns the
/// allocation's error (if it ran and failed) and the link's answer.
#[inline(never)]
fn stage_allocate<T: Real, C: Stages<T> + Link<T>, M: Meter>(
    n: u32,
    client: &mut C,
    onboard: &Onboard<T>,
    nav: &NavPlan<T>,
    inputs: (Option<&WiretapPrediction<T>>, Option<T>, Option<usize>),
    meter: &mut M,
    (scratch, out): (&mut SlotScratch<T>, &mut Transmit<T>),
) -> (Result<(), Error>, Result<Reception<T>, C::Error>) {
    let (wiretap, sigma_h2, hint) = inputs;
    let planned = nav.own();
    let SlotScratch {
        problem,
        allocation: a,
    } = scratch;
    let mut built = false;
    let result = match inputs {
        (Some(w), Some(s), _) => meter.measure(Stage::Allocate, || {
            let info = client.information(onboard, &planned)?;
            onboard.allocation_problem_into(&planned, w, s, info, problem)?;
            built = true;
            client.allocate(problem, hint, a)
        }),
        // An earlier stage failed (and is the slot's fallback): nothing to allocate.
        _ => Ok(()),
    };
    let allocated = result.is_ok() && wiretap.is_some() && sigma_h2.is_some();
    if allocated {
        out.gain = a.sensing_gain;
        out.mse = Some(a.mse);
    } else {
        let zero = Steering::zeros();
        let a_e = wiretap.map_or(&zero, |w| &w.a_e);
        allocation::jam_only_into(&mut a.precoders, a_e, onboard.params().p_max);
        out.gain = array::dotc(a_e, &a.precoders.w_e).norm_sqr();
        out.mse = None;
    }
    out.served = a.precoders.served;
    out.w_sense = client.sensing_beam(onboard, wiretap, &a.precoders.w_e);
    let tx = Transmission {
        n,
        onboard,
        plan: nav,
        sigma_h2,
        problem: built.then_some(&*problem),
        precoders: &a.precoders,
        allocated,
        sensing_beam: &out.w_sense,
    };
    (result, client.transmit(&tx))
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
fn stage_update<T: Real, C: Stages<T>>(
    client: &mut C,
    onboard: &mut Onboard<T>,
    own: &OwnState<T>,
    echo: Option<&Measurement<T>>,
    w_e: &Steering<T>,
) -> Result<UpdateReport<T>, Error> {
    client.update(onboard, own, echo, w_e)
}
