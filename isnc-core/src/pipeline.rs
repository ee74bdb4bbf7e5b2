//! The per-slot pipeline of DESIGN §2 as a sequence of separately metered stages, run on a
//! [`recording`](crate::recording): the metered driver of [`Onboard`]'s stages. The same code
//! runs on the flight computer (the firmware meters each stage in instructions) and on the host
//! (unmetered, to compare the decisions). No algorithm lives here: every stage is one
//! [`Onboard`] method (plus [`allocation::allocate`]).
//!
//! Per slot n, from the recorded own state alpha_b\[n-1\] of the previous slot (slot 1: the
//! header's start state), the recorded alpha_b\[n\] and the echo beta_e\[n\]:
//!
//! 1. [`Stage::Predict`]: alpha_e\[n|n-1\] = F alpha_e\[n-1\], C_e\[n|n-1\] = F C_e\[n-1\] F^T + Q_alpha
//!    (eq. StatePrediction, CovarianceMatrixPrediction) ([`Onboard::predict`]).
//! 2. [`Stage::Navigate`]: the acceleration a\[n\] and the planned q_b\[n\], v_b\[n\] from alpha_b\[n-1\]
//!    toward q_Des\[n\] (eq. Navigation_Destination, NavProblemFormulationII, fallback
//!    NavProblemFormulationIII) ([`Onboard::navigate`]).
//! 3. [`Stage::Wiretap`]: the predicted wiretap channel h^_be\[n|n-1\] = beta0 / d^_e
//!    a(q^_e\[n|n-1\] - q_b\[n\]) and its steering vector (eq. PredictedChannel)
//!    ([`Onboard::predict_wiretap`]), from the planned q_b\[n\].
//! 4. [`Stage::Bound`]: sigma_h^2 = DNN(var, q_e\[n|n-1\], q_b\[n\]) (Fig. ChannelPredictModel, the
//!    int8 network of [`crate::bound`]) ([`Onboard::error_bound`]).
//! 5. [`Stage::Allocate`]: the slot's problem (user channels from q_b\[n\], the posterior
//!    information) ([`Onboard::allocation_problem`]) and the schedule + robust precoders
//!    (eq. ProblemFormulation) ([`allocation::allocate`]).
//! 6. [`Stage::Update`]: the EKF update with the echo at the recorded alpha_b\[n\] and the AN beam
//!    w_e the allocation chose (eq. StateTracking, KalmanGain, CovPosteriorMSE)
//!    ([`Onboard::feed`]); a missed echo is a predict-only slot.
//!
//! **Fallbacks** (the slot always goes on, the first failing stage is reported in
//! [`Decision::fallback`]):
//! * navigation error: [`brake`], the strongest braking within C2, a = clip(-v_b\[n-1\] / delta,
//!   -a_max, a_max);
//! * wiretap, bound or allocation error: nobody served and all of p_max as AN toward the
//!   prediction, w_e = sqrt(p_max) a_e / ||a_e|| ([`Precoders::jam_only`]); the zero beam when
//!   the wiretap stage failed (no direction);
//! * update error: the tracker stays at the prediction (a predict-only slot), reported in
//!   [`Decision::update`].
//!
//! **Adding a stage**: add a variant to [`Stage`] (and to [`Stage::ALL`]), call it inside
//! [`Pipeline::run_slot`] through `meter.measure(Stage::X, || ...)`, and put its outputs in
//! [`Decision`]. The firmware prints one instruction count per entry of [`Stage::ALL`] and the
//! host runner compares whatever [`Decision`]'s `Display` prints, so nothing else needs to
//! change.

use crate::allocation;
use crate::array::Steering;
use crate::channel::Precoders;
use crate::navigation::{NavMode, NavPlan, Violations};
use crate::params::Params;
use crate::recording::{Header, SlotInput};
use crate::slot::{Onboard, WiretapPrediction};
use crate::state::{OwnState, TargetState};
use crate::tracking::{UpdateKind, UpdateReport};
use crate::{Error, Real, K_MAX};
use core::fmt;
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

/// The navigation fallback: the strongest braking within C2 from own state `own`,
/// a = clip(-v / delta, -a_max, a_max) per axis, q = q + v delta + a delta^2 / 2, v = v + a delta
/// (mode [`NavMode::Braking`], infeasible, objective NaN, violations not evaluated: zero).
pub fn brake<T: Real>(params: &Params<T>, own: &OwnState<T>) -> NavPlan<T> {
    let dt = params.slot_s;
    let a = (-own.v / dt).zip_map(&params.a_max, |x, m| x.clamp(-m, m));
    NavPlan {
        acceleration: a,
        position: own.q + own.v * dt + a * (T::lit(0.5) * dt * dt),
        velocity: own.v + a * dt,
        feasible: false,
        mode: NavMode::Braking,
        objective: T::lit(f64::NAN),
        violations: Violations {
            c1: T::zero(),
            c2: T::zero(),
            c3: T::zero(),
            c4: T::zero(),
        },
        c4: [crate::navigation::HalfSpace::default(); crate::L_MAX],
        iterations: 0,
    }
}

/// The beam gain |a^H w|^2 of `w` along `a` (over the slices: no matrix iterators).
fn beam_gain<T: Real>(a: &Steering<T>, w: &Steering<T>) -> T {
    let mut re = T::zero();
    let mut im = T::zero();
    for (x, y) in a.as_slice().iter().zip(w.as_slice()) {
        // conj(x) y
        re += x.re * y.re + x.im * y.im;
        im += x.re * y.im - x.im * y.re;
    }
    re * re + im * im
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

fn kind_name(kind: UpdateKind) -> &'static str {
    match kind {
        UpdateKind::Missed => "missed",
        UpdateKind::NoSignal => "no-signal",
        UpdateKind::Accepted => "accepted",
        UpdateKind::Readmitted => "readmitted",
        UpdateKind::Rejected => "rejected",
        UpdateKind::Reinitialized => "reinitialized",
    }
}

fn mode_name(mode: NavMode) -> &'static str {
    match mode {
        NavMode::Strict => "strict",
        NavMode::Penalized => "penalized",
        NavMode::Braking => "braking",
    }
}

fn list<T: fmt::Display>(f: &mut fmt::Formatter<'_>, xs: impl Iterator<Item = T>) -> fmt::Result {
    let mut first = true;
    for x in xs {
        if !first {
            f.write_str(",")?;
        }
        first = false;
        write!(f, "{x}")?;
    }
    if first {
        f.write_str("-")?;
    }
    Ok(())
}

/// A real printed by its bits: `nan`, or the IEEE-754 bits in hex (`0x` and 8 digits when the
/// value is an `f32`, 16 digits of the `f64` otherwise). Exact, and needs no float formatting.
#[derive(Debug, Clone, Copy)]
struct Bits<T>(T);

impl<T: Real> fmt::Display for Bits<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let d = self.0.to_f64();
        if d.is_nan() {
            return f.write_str("nan");
        }
        let s = d as f32;
        if f64::from(s) == d {
            write!(f, "0x{:08x}", s.to_bits())
        } else {
            write!(f, "0x{:016x}", d.to_bits())
        }
    }
}

/// Parses a real of [`Decision::exact`]'s format (`nan`, `0x` + 8 hex digits of `f32` bits or 16
/// of `f64` bits); `None` for anything else.
pub fn parse_exact_real(text: &str) -> Option<f64> {
    if text == "nan" {
        return Some(f64::NAN);
    }
    let hex = text.strip_prefix("0x")?;
    match hex.len() {
        8 => u32::from_str_radix(hex, 16)
            .ok()
            .map(|b| f64::from(f32::from_bits(b))),
        16 => u64::from_str_radix(hex, 16).ok().map(f64::from_bits),
        _ => None,
    }
}

fn opt<T: fmt::Display>(f: &mut fmt::Formatter<'_>, x: &Option<T>) -> fmt::Result {
    match x {
        Some(x) => write!(f, "{x}"),
        None => f.write_str("-"),
    }
}

/// One line of space-separated `key=value` tokens, reals in `{}` format (for `f32` the shortest
/// representation that parses back to the same bits, so equal text means equal bits):
/// `n=.. nav=.. update=.. nis=.. snr=.. gain=.. sigma2=.. mse=.. tr=.. est=x,y,z,vx,vy,vz
/// accel=.. served=..`, unset outputs as `-`; after a core error `update=error` and/or, last,
/// `error=<stage>:<message>` (the fallback first, then the update's).
impl<T: Real + fmt::Display> fmt::Display for Decision<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write(f, |x| x)
    }
}

/// [`Decision::exact`]: the decision line with every real as its bits.
#[derive(Debug, Clone, Copy)]
pub struct Exact<'a, T: Real>(&'a Decision<T>);

impl<T: Real> fmt::Display for Exact<'_, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.write(f, Bits)
    }
}

impl<T: Real> Decision<T> {
    /// The decision line of `Display` with every real as its bits ([`parse_exact_real`] reads
    /// them back): what the firmware prints, since equal text is then equal bits by
    /// construction, and it links no float formatting (~18 KiB of flash on the Cortex-M4F).
    pub fn exact(&self) -> Exact<'_, T> {
        Exact(self)
    }

    fn write<R: fmt::Display>(
        &self,
        f: &mut fmt::Formatter<'_>,
        real: impl Fn(T) -> R,
    ) -> fmt::Result {
        write!(f, "n={} nav={} update=", self.n, mode_name(self.nav_mode))?;
        let (nis, snr) = match &self.update {
            Ok(r) => {
                f.write_str(kind_name(r.kind))?;
                (r.nis, r.snr)
            }
            Err(_) => {
                f.write_str("error")?;
                (T::zero(), T::zero())
            }
        };
        write!(
            f,
            " nis={} snr={} gain={} sigma2=",
            real(nis),
            real(snr),
            real(self.gain)
        )?;
        opt(f, &self.sigma_h2.map(&real))?;
        f.write_str(" mse=")?;
        opt(f, &self.mse.map(&real))?;
        write!(f, " tr={} est=", real(self.covariance_trace))?;
        list(f, self.estimate.iter().map(|x| real(*x)))?;
        f.write_str(" accel=")?;
        list(f, self.acceleration.iter().map(|x| real(*x)))?;
        f.write_str(" served=")?;
        list(f, self.served.iter())?;
        if let Some((stage, e)) = &self.fallback {
            write!(f, " error={}:{e}", stage.name())?;
        }
        if let Err(e) = &self.update {
            write!(f, " error=update:{e}")?;
        }
        Ok(())
    }
}

/// The pipeline's state across slots: the on-board state ([`Onboard`]: parameters, GUs, tracker,
/// navigator) and the own state of the previous slot (where navigation plans from).
#[derive(Debug, Clone, Copy)]
pub struct Pipeline<T: Real> {
    onboard: Onboard<T>,
    own_prev: OwnState<T>,
}

fn cast3<T: Real>(v: &Vector3<f32>) -> Vector3<T> {
    v.map(|x| T::lit(f64::from(x)))
}

fn cast_own<T: Real>(own: &OwnState<f32>) -> OwnState<T> {
    OwnState {
        q: cast3(&own.q),
        v: cast3(&own.v),
    }
}

impl<T: Real> Pipeline<T> {
    /// The pipeline at slot 0 of a recording (parameters and configurations validated, tracker
    /// at x0, p0, the own state at the header's start state).
    pub fn new(header: &Header) -> Result<Self, Error> {
        let mut users = [Vector3::zeros(); K_MAX];
        for (u, h) in users.iter_mut().zip(header.users.iter()) {
            *u = cast3(h);
        }
        let onboard = Onboard::new(
            header.params.cast(),
            users,
            header.tracker.cast(),
            header.navigation.cast(),
            header.x0.map(|x| T::lit(f64::from(x))),
            header.p0.map(|x| T::lit(f64::from(x))),
        )?;
        Ok(Self {
            onboard,
            own_prev: cast_own(&header.start),
        })
    }

    /// The on-board state (parameters, tracker, navigator).
    pub fn onboard(&self) -> &Onboard<T> {
        &self.onboard
    }

    /// The parameters (in `T`).
    pub fn params(&self) -> &Params<T> {
        self.onboard.params()
    }

    /// The own state navigation plans the next slot from (the last recorded one).
    pub fn own_prev(&self) -> &OwnState<T> {
        &self.own_prev
    }

    /// Runs every stage of slot `input.n`, each inside `meter`, and returns the decision. Never
    /// fails: a stage error takes the fallback of the module docs and is reported in
    /// [`Decision::fallback`] (or [`Decision::update`]).
    ///
    /// Stack: each stage is one out-of-line call (`#[inline(never)]`), so its scratch (the
    /// allocation problem, the allocator's work space, the filter's matrices) is live only while
    /// it runs; what crosses stages is small (the plan, the wiretap prediction, and of the
    /// allocation only the `Transmit` summary: served set, AN beam, gain, MSE).
    pub fn run_slot<M: Meter>(&mut self, input: &SlotInput, meter: &mut M) -> Decision<T> {
        let own = cast_own::<T>(&input.own);
        let onboard = &mut self.onboard;
        meter.measure(Stage::Predict, || stage_predict(onboard));
        let onboard = &self.onboard;
        let own_prev = &self.own_prev;
        let mut fallback = None;
        let mut note = |stage: Stage, e: Error| {
            if fallback.is_none() {
                fallback = Some((stage, e));
            }
        };
        let nav = meter
            .measure(Stage::Navigate, || stage_navigate(onboard, own_prev))
            .unwrap_or_else(|e| {
                note(Stage::Navigate, e);
                brake(onboard.params(), own_prev)
            });
        let planned = OwnState {
            q: nav.position,
            v: nav.velocity,
        };
        let wiretap = meter
            .measure(Stage::Wiretap, || stage_wiretap(onboard, &planned.q))
            .map_err(|e| note(Stage::Wiretap, e))
            .ok();
        let sigma_h2 = meter
            .measure(Stage::Bound, || stage_bound(onboard, &planned.q))
            .map_err(|e| note(Stage::Bound, e))
            .ok();
        let transmit = match (&wiretap, sigma_h2) {
            (Some(w), Some(s)) => meter
                .measure(Stage::Allocate, || stage_allocate(onboard, &planned, w, s))
                .map_err(|e| note(Stage::Allocate, e))
                .ok(),
            _ => None,
        };
        let transmit = transmit.unwrap_or_else(|| Transmit::jam_only(onboard.params(), &wiretap));
        let onboard = &mut self.onboard;
        let echo = input.echo.map(|z| z.map(|x| T::lit(f64::from(x))));
        let update = meter.measure(Stage::Update, || {
            stage_update(onboard, &own, echo.as_ref(), &transmit.w_e)
        });
        self.own_prev = own;
        let mut served = heapless::Vec::new();
        let users = self.onboard.params().users;
        for (k, s) in transmit.served.iter().enumerate().take(users) {
            if *s {
                let _ = served.push(k as u8);
            }
        }
        let tracker = self.onboard.tracker();
        Decision {
            n: input.n,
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
        }
    }
}

/// What the slot transmits, as far as the rest of the slot needs it: the served set and the AN
/// beam of the allocation (or of the fallback), its gain toward the prediction and the
/// allocation's predicted MSE (`None` after a fallback). The users' beams stay in the allocation
/// stage.
#[derive(Debug, Clone, Copy)]
struct Transmit<T: Real> {
    served: [bool; K_MAX],
    w_e: Steering<T>,
    gain: T,
    mse: Option<T>,
}

impl<T: Real> Transmit<T> {
    /// The fallback: nobody served, all of p_max as AN toward the prediction (the zero beam
    /// without a wiretap prediction).
    fn jam_only(params: &Params<T>, wiretap: &Option<WiretapPrediction<T>>) -> Self {
        let zero = Steering::zeros();
        let a_e = wiretap.as_ref().map_or(&zero, |w| &w.a_e);
        let w_e = Precoders::jam_beam(a_e, params.p_max);
        Self {
            served: [false; K_MAX],
            gain: beam_gain(a_e, &w_e),
            w_e,
            mse: None,
        }
    }
}

// The stages, each out of line so that its scratch is only on the stack while it runs (see
// `Pipeline::run_slot`).

#[inline(never)]
fn stage_predict<T: Real>(onboard: &mut Onboard<T>) {
    onboard.predict();
}

#[inline(never)]
fn stage_navigate<T: Real>(
    onboard: &Onboard<T>,
    own_prev: &OwnState<T>,
) -> Result<NavPlan<T>, Error> {
    onboard.navigate(own_prev)
}

#[inline(never)]
fn stage_wiretap<T: Real>(
    onboard: &Onboard<T>,
    q_b: &Vector3<T>,
) -> Result<WiretapPrediction<T>, Error> {
    onboard.predict_wiretap(q_b)
}

#[inline(never)]
fn stage_bound<T: Real>(onboard: &Onboard<T>, q_b: &Vector3<T>) -> Result<T, Error> {
    onboard.error_bound(q_b)
}

#[inline(never)]
fn stage_allocate<T: Real>(
    onboard: &Onboard<T>,
    planned: &OwnState<T>,
    wiretap: &WiretapPrediction<T>,
    sigma_h2: T,
) -> Result<Transmit<T>, Error> {
    let problem = onboard.allocation_problem(planned, wiretap, sigma_h2)?;
    let mut a = allocation::Allocation::empty();
    allocator(&problem, &mut a)?;
    Ok(Transmit {
        served: a.precoders.served,
        w_e: a.precoders.w_e,
        gain: a.sensing_gain,
        mse: Some(a.mse),
    })
}

/// The allocator on its own frame (so the firmware's stack figures separate it from the
/// problem's).
#[inline(never)]
fn allocator<T: Real>(
    problem: &allocation::SlotProblem<T>,
    out: &mut allocation::Allocation<T>,
) -> Result<(), Error> {
    allocation::allocate_into(problem, out)
}

#[inline(never)]
fn stage_update<T: Real>(
    onboard: &mut Onboard<T>,
    own: &OwnState<T>,
    echo: Option<&crate::tracking::Measurement<T>>,
    w_e: &Steering<T>,
) -> Result<UpdateReport<T>, Error> {
    onboard.feed(own, echo, w_e)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::navigation::NavConfig;
    use crate::sensing::{measure, AzimuthModel};
    use crate::state::position;
    use crate::tracking::TrackerConfig;
    use nalgebra::{Matrix6, Vector6};
    use std::string::ToString;

    fn header() -> Header {
        let params = Params::<f32>::table_i();
        let mut users = [Vector3::zeros(); K_MAX];
        for (k, u) in users.iter_mut().enumerate().take(params.users) {
            *u = Vector3::new(40.0 * k as f32, 300.0 - 20.0 * k as f32, 0.0);
        }
        Header {
            slots: 5,
            params,
            users,
            tracker: TrackerConfig::paper(),
            navigation: NavConfig::paper(),
            start: OwnState {
                q: Vector3::new(250.0, 250.0, 75.0),
                v: Vector3::zeros(),
            },
            x0: Vector6::new(100.0, 120.0, 50.0, 5.0, 0.0, 0.0),
            p0: Matrix6::from_diagonal(&Vector6::new(25.0, 25.0, 25.0, 1.0, 1.0, 1.0)),
        }
    }

    struct Counting([u32; Stage::COUNT], heapless::Vec<Stage, 8>);
    impl Meter for Counting {
        fn measure<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R {
            self.0[stage.index()] += 1;
            let _ = self.1.push(stage);
            f()
        }
    }

    #[test]
    fn every_stage_runs_once_in_order_and_matches_onboard_by_hand() {
        let h = header();
        let mut p = Pipeline::<f64>::new(&h).unwrap();
        let truth = Vector6::new(106.0f32, 119.0, 50.5, 5.0, 0.0, 0.0);
        // The recorded own state of slot 1: where the I-UAV flew (here: the start, held).
        let own = h.start;
        let z = measure(AzimuthModel::Full, &truth, &own).unwrap();
        let mut meter = Counting([0; Stage::COUNT], heapless::Vec::new());
        let input = SlotInput {
            n: 1,
            own,
            echo: Some(z),
        };
        let d = p.run_slot(&input, &mut meter);
        assert_eq!(meter.0, [1; Stage::COUNT]);
        assert_eq!(meter.1.as_slice(), &Stage::ALL);
        assert!(d.fallback.is_none(), "{:?}", d.fallback);
        assert_eq!(d.update.unwrap().kind, UpdateKind::Accepted);
        // The same as driving Onboard by hand: plan from the start state, feed at the recorded
        // state with the allocation's AN beam.
        let mut users = [Vector3::zeros(); K_MAX];
        for (u, x) in users.iter_mut().zip(h.users.iter()) {
            *u = x.map(f64::from);
        }
        let mut ob = Onboard::<f64>::new(
            h.params.cast(),
            users,
            h.tracker.cast(),
            h.navigation.cast(),
            h.x0.map(f64::from),
            h.p0.map(f64::from),
        )
        .unwrap();
        let own64 = cast_own::<f64>(&own);
        let plan = ob.plan(&own64).unwrap();
        assert_eq!(d.acceleration, plan.nav.acceleration);
        assert_eq!(d.nav_mode, plan.nav.mode);
        assert_eq!(d.sigma_h2, Some(plan.sigma_h2));
        assert_eq!(d.mse, Some(plan.allocation.mse));
        assert_eq!(d.gain, plan.allocation.sensing_gain);
        assert_eq!(d.served.len(), plan.allocation.precoders.served_count());
        ob.feed(
            &own64,
            Some(&z.map(f64::from)),
            &plan.allocation.precoders.w_e,
        )
        .unwrap();
        assert_eq!(d.estimate, *ob.tracker().estimate());
        // The beam gain is the allocation's |a_e^H w_e|^2, at most M p_max = 16 W.
        let g = beam_gain(&plan.wiretap.a_e, &plan.allocation.precoders.w_e);
        assert!((g - d.gain).abs() <= 1e-9 * g.max(1.0), "{g} vs {}", d.gain);
        assert!(d.gain > 0.0 && d.gain <= 16.0 * (1.0 + 1e-9));
        // The echo pulls the estimate toward the truth (prior error 1.5 m).
        let err = (position(&d.estimate) - position(&truth.map(f64::from))).norm();
        assert!(err < 0.75, "position error {err}");
        // The next slot navigates from this slot's recorded own state.
        assert_eq!(*p.own_prev(), own64);
        let d2 = p.run_slot(
            &SlotInput {
                n: 2,
                own,
                echo: None,
            },
            &mut Unmetered,
        );
        assert_eq!(d2.update.unwrap().kind, UpdateKind::Missed);
        assert_eq!(d2.estimate, *p.onboard().tracker().predicted());
    }

    #[test]
    fn the_line_format_round_trips_f32_bits_and_names_errors() {
        let h = header();
        let mut p = Pipeline::<f32>::new(&h).unwrap();
        let d = p.run_slot(
            &SlotInput {
                n: 3,
                own: h.start,
                echo: None,
            },
            &mut Unmetered,
        );
        let line = d.to_string();
        assert!(
            line.starts_with("n=3 nav=strict update=missed nis=0 snr=0 gain="),
            "{line}"
        );
        assert!(!line.contains("error="), "{line}");
        let est = line
            .split(' ')
            .find_map(|t| t.strip_prefix("est="))
            .unwrap();
        let parsed: std::vec::Vec<f32> = est.split(',').map(|x| x.parse().unwrap()).collect();
        for (a, b) in parsed.iter().zip(d.estimate.iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        // A NaN echo is a core error: reported, the slot stays predict-only.
        let d = p.run_slot(
            &SlotInput {
                n: 4,
                own: h.start,
                echo: Some(nalgebra::Vector4::new(f32::NAN, 0.0, 0.0, 0.0)),
            },
            &mut Unmetered,
        );
        let line = d.to_string();
        assert!(line.contains("update=error"), "{line}");
        assert!(
            line.ends_with("error=update:measurement is not finite"),
            "{line}"
        );
        assert!(d.has_error());
        assert_eq!(d.estimate, *p.onboard().tracker().predicted());
    }

    #[test]
    fn a_navigation_error_brakes_within_c2_and_the_slot_goes_on() {
        let mut h = header();
        // A start state so far out that the navigation's arithmetic overflows in f32.
        h.start.q = Vector3::new(3e38, 3e38, 75.0);
        h.start.v = Vector3::new(30.0, -1.0, 0.0);
        let mut p = Pipeline::<f32>::new(&h).unwrap();
        let d = p.run_slot(
            &SlotInput {
                n: 1,
                own: header().start,
                echo: None,
            },
            &mut Unmetered,
        );
        assert!(
            matches!(d.fallback, Some((Stage::Navigate, _))),
            "{:?}",
            d.fallback
        );
        assert_eq!(d.nav_mode, NavMode::Braking);
        // Braking: -v / delta clipped to a_max per axis.
        let a_max = h.params.a_max;
        assert_eq!(d.acceleration.x, -a_max.x.min(30.0));
        assert_eq!(d.acceleration.y, a_max.y.min(1.0));
        assert_eq!(d.acceleration.z, 0.0);
        assert!(d.to_string().contains(" error=navigate:"), "{d}");
        // Slot 2 plans from the recorded (sane) state again.
        let d2 = p.run_slot(
            &SlotInput {
                n: 2,
                own: header().start,
                echo: None,
            },
            &mut Unmetered,
        );
        assert!(d2.fallback.is_none(), "{:?}", d2.fallback);
    }

    #[test]
    fn the_allocation_fallback_jams_with_all_power_toward_the_prediction() {
        let params = Params::<f64>::table_i();
        let mut a = Steering::<f64>::zeros();
        for (i, x) in a.as_mut_slice().iter_mut().enumerate() {
            *x = nalgebra::Complex::from_polar(1.0, 0.3 * i as f64);
        }
        let p = Precoders::jam_only(&a, params.p_max);
        // |a^H w|^2 = p_max ||a||^2 = 16 p_max for a unit-modulus steering vector.
        assert!((beam_gain(&a, &p.w_e) - 16.0 * params.p_max).abs() < 1e-12);
        // Without a direction (the wiretap stage failed): the zero beam, gain 0.
        let z = Precoders::jam_only(&Steering::zeros(), params.p_max);
        assert_eq!(z.w_e, Steering::zeros());
        assert_eq!(beam_gain(&Steering::zeros(), &z.w_e), 0.0);
        assert!(p.served.iter().all(|s| !s));
    }
}
