//! The closed loop of Section IV, slot by slot (docs/design.md §2): the flight pipeline of
//! `isnc-core` ([`Pipeline`]) against the simulated [`World`], with the stages of a scheme
//! ([`crate::sim::schemes`]), the faults of the run around them ([`Faulty`]) and, with
//! [`Allocator::Sdp`], the reference allocator instead of the on-board one ([`Reference`]).
//!
//! Per slot n: the scheme reads the world ([`SchemeStages::begin`]); the pipeline plans the
//! slot ([`Pipeline::plan`]); the world flies the plan from the TRUE own state, draws the echo
//! of the sensing beam and judges the slot with the true channels (securely served = scheduled,
//! R_k >= R_min and R_e^k <= R_Leakage, [`crate::sim::metrics`]); the INS reports the own state after
//! the flight, and the pipeline finishes the slot with it and the echo ([`Pipeline::finish`]).
//!
//! The on-board side runs in any [`Real`] scalar ([`fly`]): `f64` for the reproduction, `f32`
//! (the firmware's arithmetic) for the flights recorded for the firmware.

use super::consistency;
use crate::error::{Error, Result};
use crate::scenario::{safe_name, Scenario};
use crate::sim::metrics::SlotMetrics;
use crate::sim::schemes::{without_users, Scheme, SchemeStages, TimeSplit};
use crate::sim::world::{Faults, SlotFaults, World};
use isnc_core::allocation::{self, Allocation, SlotProblem};
use isnc_core::array::{cast_steering, Steering};
use isnc_core::channel;
use isnc_core::config::Config;
use isnc_core::mission::Mission;
use isnc_core::navigation::NavPlan;
use isnc_core::onboard::{Onboard, WiretapPrediction};
use isnc_core::pipeline::{
    Decision, Meter, Pipeline, Reception, SlotPlan, SlotScratch, Stage, Stages, Unmetered,
};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::{Measurement, PosteriorInformation, UpdateReport};
use isnc_core::{cast, Real};
use nalgebra::{Matrix6, Vector3};
use serde::{Deserialize, Serialize};

/// Which allocator designs the precoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Allocator {
    /// The on-board fixed-size allocator of isnc-core.
    Core,
    /// The paper's SDP (reduced exact formulation, the reference's interior point), verified.
    Sdp,
}

/// One run of the closed loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Scenario preset name.
    pub scenario: String,
    /// Scheme (by its id in a file).
    #[serde(with = "scheme_id")]
    pub scheme: &'static Scheme,
    /// lambda of eq. Navigation_Destination.
    pub chase: f64,
    /// Navigation look-ahead L.
    pub look_ahead: usize,
    /// omega of eq. ProblemFormulation.
    pub omega: f64,
    /// Allocator.
    pub allocator: Allocator,
    /// Seed of the world.
    pub seed: u64,
    /// Faults the world injects (none for the paper's figures).
    #[serde(default)]
    pub faults: Faults,
}

/// A scheme in a file: its id.
mod scheme_id {
    use crate::sim::schemes::Scheme;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(s: &&'static Scheme, out: S) -> Result<S::Ok, S::Error> {
        out.serialize_str(s.id)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<&'static Scheme, D::Error> {
        let id = String::deserialize(d)?;
        Scheme::by_id(&id).ok_or_else(|| serde::de::Error::custom(format!("no scheme {id:?}")))
    }
}

/// One run as a user names it (`isnc run`, `isnc.run` in Python): every setting optional,
/// defaulting to the scenario's (its mission's lambda and omega, L = 5, its seed).
#[derive(Debug, Clone, Default)]
pub struct RunRequest<'a> {
    /// Scheme id: `isnc`, `gs`, `wns` or `scss` (default `isnc`).
    pub scheme: Option<&'a str>,
    /// lambda of eq. Navigation_Destination, in (-1, 1).
    pub chase: Option<f64>,
    /// omega of eq. ProblemFormulation, >= 0.
    pub omega: Option<f64>,
    /// Navigation look-ahead L, 1 ..= 8.
    pub look_ahead: Option<usize>,
    /// Allocator name: `core` or `sdp` (default `core`).
    pub allocator: Option<&'a str>,
    /// World seed.
    pub seed: Option<u64>,
}

impl Allocator {
    /// The allocator named `name` (`core`, `sdp`).
    pub fn by_name(name: &str) -> Result<Self> {
        match name {
            "core" => Ok(Allocator::Core),
            "sdp" => Ok(Allocator::Sdp),
            _ => Err(Error::Argument {
                name: "allocator",
                message: format!("{name:?}: expected core or sdp"),
            }),
        }
    }
}

impl RunConfig {
    /// The run `request` names on scenario `sc`, validated (an unknown scheme or allocator, or a
    /// mission the core rejects, is an error naming the argument).
    pub fn request(sc: &Scenario, request: &RunRequest<'_>) -> Result<Self> {
        let id = request.scheme.unwrap_or("isnc");
        let scheme = super::schemes::Scheme::named(id, "scheme")?;
        let cfg = Self {
            scenario: sc.name.clone(),
            scheme,
            chase: request.chase.unwrap_or(sc.mission().chase),
            look_ahead: request.look_ahead.unwrap_or(sc.mission().look_ahead),
            omega: request.omega.unwrap_or(sc.mission().omega),
            allocator: Allocator::by_name(request.allocator.unwrap_or("core"))?,
            seed: request.seed.unwrap_or(sc.seed),
            faults: Faults::default(),
        };
        cfg.mission(sc)?;
        Ok(cfg)
    }

    /// A canonical text of the configuration (cache keys, sorting).
    pub fn key(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The run's name, the one spelling of every output (runs.csv's `run`, summary.md,
    /// `series/<run>.csv`, the cache's file names), and a safe file-name stem: e.g.
    /// `paper-isnc-L5-lambda0.5-omega0-core` (the scenario's name as [`safe_name`] makes it;
    /// lambda and omega as Rust prints them, shortest, e.g. `lambda-0.95`).
    pub fn slug(&self) -> String {
        format!(
            "{}-{}-L{}-lambda{}-omega{}-{}",
            safe_name(&self.scenario),
            self.scheme.id,
            self.look_ahead,
            self.chase,
            self.omega,
            match self.allocator {
                Allocator::Core => "core",
                Allocator::Sdp => "sdp",
            }
        )
    }

    /// The run's mission on scenario `sc`: lambda, omega and L of this run, the bound margin
    /// of the scenario, validated.
    pub fn mission(&self, sc: &Scenario) -> Result<Mission<f64>> {
        let m = Mission {
            chase: self.chase,
            omega: self.omega,
            look_ahead: self.look_ahead,
            ..*sc.mission()
        };
        m.validate()?;
        Ok(m)
    }
}

/// What the on-board side saw in a run, in the scalar `T` it ran in: the hooks [`fly`] calls.
pub trait Observer<T: Real> {
    /// Before slot 1: the on-board configuration (the run's mission), the initial estimate
    /// alpha_e\[0\], C_e\[0\] and the start own state alpha_b\[0\].
    fn start(
        &mut self,
        _config: &Config<T>,
        _x0: &TargetState<T>,
        _p0: &Matrix6<T>,
        _start: &OwnState<T>,
    ) {
    }

    /// Slot n, planned and not yet transmitted: the on-board state (the tracker holds the
    /// prediction), the plan (flight, problem, precoders, sensing beam) and the true E-UAV
    /// state.
    fn planned(
        &mut self,
        _n: usize,
        _onboard: &Onboard<T>,
        _plan: &SlotPlan<'_, T, Error>,
        _truth: &TargetState<f64>,
    ) {
    }

    /// Slot n is over (flown, sensed, judged and updated): what the I-UAV received, what the
    /// pipeline decided and the slot's metrics.
    fn finished(
        &mut self,
        _n: usize,
        _rx: &Reception<T>,
        _decision: &Decision<T, Error>,
        _metrics: &SlotMetrics,
    ) {
    }
}

/// The observer that keeps nothing.
pub struct Ignore;

impl<T: Real> Observer<T> for Ignore {}

/// Runs one configuration over the scenario's N slots; one [`SlotMetrics`] per slot.
pub fn run(sc: &Scenario, cfg: &RunConfig) -> Result<Vec<SlotMetrics>> {
    run_observed(sc, cfg, &mut Ignore)
}

/// [`run`], reporting every slot to `observer`.
pub fn run_observed(
    sc: &Scenario,
    cfg: &RunConfig,
    observer: &mut dyn Observer<f64>,
) -> Result<Vec<SlotMetrics>> {
    run_until(sc, cfg, sc.params().slots, observer)
}

/// [`run_observed`] for slots 1..=`last` only (at most the scenario's N; the world, route and
/// timing are those of the full run): the scheme's stages in `f64`, the reference allocator
/// around them with [`Allocator::Sdp`].
pub fn run_until(
    sc: &Scenario,
    cfg: &RunConfig,
    last: usize,
    observer: &mut dyn Observer<f64>,
) -> Result<Vec<SlotMetrics>> {
    let mut stages = cfg.scheme.stages();
    if cfg.allocator == Allocator::Sdp {
        stages = Box::new(Reference { inner: stages });
    }
    fly(sc, cfg, &mut *stages, last, observer)
}

/// The closed loop of `cfg` on `sc` for slots 1..=`last`, with the on-board side in `T` and the
/// stages `scheme` (the run's faults around them).
pub fn fly<T: Real>(
    sc: &Scenario,
    cfg: &RunConfig,
    scheme: &mut dyn SchemeStages<T>,
    last: usize,
    observer: &mut dyn Observer<T>,
) -> Result<Vec<SlotMetrics>> {
    let config = sc.config.with_mission(scheme.mission(cfg.mission(sc)?))?;
    let params = *config.params();
    let split = scheme.time_split();
    let knows_truth = scheme.knows_truth();
    let mut world = World::new(sc, cfg.seed)?;
    let mut sensing = params;
    sensing.g_mf *= split.sensing;
    world.set_params(sensing);
    world.set_faults(cfg.faults);
    let (x0, p0) = world.initial_estimate(&sc.initial_sd);
    let onboard = Onboard::new(config.cast()?, x0.map(cast), p0.map(cast))?;
    // The TRUE own state; the pipeline sees it through the INS (World::ins).
    let mut own = OwnState {
        q: (params.q_min + params.q_max) * 0.5,
        v: Vector3::zeros(),
    };
    let mut pipeline = Pipeline::new(onboard, own.cast())?;
    observer.start(
        pipeline.onboard().config(),
        &x0.map(cast),
        &p0.map(cast),
        pipeline.own(),
    );
    let mut stages = Faulty {
        inner: scheme,
        faults: SlotFaults::default(),
    };
    let mut scratch = SlotScratch::new(*pipeline.onboard().params());
    let last = last.min(params.slots);
    let mut out = Vec::with_capacity(last);
    for n in 1..=last {
        let truth = world.eve(n);
        stages.faults = world.slot_faults(n);
        stages.inner.begin(n, &world);
        let mut timer = AllocationTimer::default();
        let plan = pipeline.plan(&mut scratch, n as u32, &mut stages, &mut timer);
        observer.planned(n, pipeline.onboard(), &plan, &truth);
        let nees = (!knows_truth)
            .then(|| consistency::position_nees(pipeline.onboard().tracker(), &truth))
            .flatten();
        let flown = Flown::new(&mut world, n, &mut own, &plan, knows_truth)?;
        let mut slot = flown.judge(&world, n, &params, &plan, split, knows_truth)?;
        slot.alloc_us = timer.us;
        slot.nees_pos = nees;
        slot.since_turn = consistency::since_turn(world.route(), params.slot_s, n);
        let rx = Reception {
            own: flown.reported.cast(),
            echo: flown.echo.map(|z| z.map(cast)),
        };
        let d = pipeline.finish(plan, &rx, &mut stages, &mut Unmetered);
        let (estimate, covariance_trace) = if knows_truth {
            (truth, 0.0)
        } else {
            (d.estimate.map(cast), cast(d.covariance_trace))
        };
        slot.q_e_hat = [estimate[0], estimate[1], estimate[2]];
        slot.nmse_lin = covariance_trace / params.mse_max;
        slot.est_err_lin = (truth - estimate).norm_squared() / params.mse_max;
        slot.error = match (&d.fallback, &d.update) {
            (Some((_, e)), _) | (None, Err(e)) => Some(e.to_string()),
            (None, Ok(_)) => None,
        };
        observer.finished(n, &rx, &d, &slot);
        out.push(slot);
    }
    Ok(out)
}

/// What the world did with a slot's plan: the own state after the flight (true and as the INS
/// reports it) and the echo of the sensing beam (None: missed, or a scheme that does not
/// sense).
struct Flown {
    truth: OwnState<f64>,
    reported: OwnState<f64>,
    echo: Option<Measurement<f64>>,
}

impl Flown {
    /// Flies the planned acceleration for the slot's true duration from the TRUE own state
    /// `own` (updated), draws the echo and the INS's report.
    fn new<T: Real>(
        world: &mut World,
        n: usize,
        own: &mut OwnState<f64>,
        plan: &SlotPlan<'_, T, Error>,
        knows_truth: bool,
    ) -> Result<Self> {
        let dt = world.slot_duration(n);
        let a = plan.flight.acceleration.map(cast::<T, f64>);
        *own = OwnState {
            q: own.q + own.v * dt + a * (0.5 * dt * dt),
            v: own.v + a * dt,
        };
        let echo = if knows_truth {
            None
        } else {
            world.echo(n, own, &cast_steering(plan.sensing_beam))?
        };
        Ok(Self {
            truth: *own,
            reported: world.ins(n, own),
            echo,
        })
    }

    /// The slot's metrics as far as the transmission decides them, judged with the true
    /// channels (rates scaled by the communication share of `split`; the prediction error's
    /// coverage by the problem's uncertainty: its set, or the ball of radius sigma_h; none for
    /// a scheme that `knows_truth`).
    fn judge<T: Real>(
        &self,
        world: &World,
        n: usize,
        params: &isnc_core::params::Params<f64>,
        plan: &SlotPlan<'_, T, Error>,
        split: TimeSplit,
        knows_truth: bool,
    ) -> Result<SlotMetrics> {
        let q_b = self.truth.q;
        let pre = plan.precoders.cast::<f64>();
        let h = world.user_channels(n, &q_b)?;
        let h_be = world.wiretap_channel(n, &q_b)?;
        let (mut served, mut rate_sum, mut leaks, mut short) = (0, 0.0, 0, 0);
        for (k, h_k) in h.iter().enumerate().take(params.users) {
            if !pre.served[k] {
                continue;
            }
            let r = channel::user_rate(h_k, k, &pre, params.noise_user);
            let leak = channel::leakage_rate(&h_be, k, &pre, params.noise_eve);
            let ok_rate = r >= params.r_min * (1.0 - 1e-9);
            let ok_leak = leak <= params.r_leak * (1.0 + 1e-9);
            short += usize::from(!ok_rate);
            leaks += usize::from(!ok_leak);
            if ok_rate && ok_leak {
                served += 1;
                rate_sum += r * split.communication;
            }
        }
        let problem = plan.problem.filter(|_| plan.allocated);
        // The true prediction error, its square and whether the scheme's set held it.
        let judged = problem.filter(|_| !knows_truth).map(|p| {
            let e = h_be - cast_steering::<T, f64>(&p.h_be);
            let covered = match &p.set {
                Some(set) => crate::reference::ellipsoid::contains(&set.cast(), &e),
                None => e.norm_squared() <= cast::<T, f64>(p.sigma_h2),
            };
            (e.norm_squared(), covered)
        });
        let v3 = |v: Vector3<f64>| [v.x, v.y, v.z];
        Ok(SlotMetrics {
            n,
            q_b: v3(q_b),
            q_e: v3(position(&world.eve(n))),
            q_e_hat: [0.0; 3],
            nmse_lin: 0.0,
            est_err_lin: 0.0,
            scheduled: pre.served_count(),
            served,
            rate_sum,
            leakage_violations: leaks,
            rate_shortfalls: short,
            nav_feasible: plan.flight.feasible,
            sigma_h2: problem.map(|p| cast(p.sigma_h2)),
            error: None,
            alloc_us: 0.0,
            bound_covered: judged.map(|(_, c)| c),
            wiretap_error2: judged.map(|(e, _)| e),
            nees_pos: None,
            since_turn: None,
        })
    }
}

/// The meter of the closed loop: the allocation stage's wall time (us).
#[derive(Debug, Default)]
struct AllocationTimer {
    us: f64,
}

impl Meter for AllocationTimer {
    fn measure<R>(&mut self, stage: Stage, f: impl FnOnce() -> R) -> R {
        if stage != Stage::Allocate {
            return f();
        }
        let start = std::time::Instant::now();
        let r = f();
        self.us = start.elapsed().as_secs_f64() * 1e6;
        r
    }
}

/// A scheme's stages under the run's on-board faults ([`World::slot_faults`], set per slot):
/// an allocation stage that fails or misses its deadline, GUs without a channel on board, a
/// bound fed shifted inputs. Without faults every stage is the scheme's.
pub struct Faulty<'s, T: Real> {
    inner: &'s mut dyn SchemeStages<T>,
    faults: SlotFaults,
}

impl<T: Real> Stages<T> for Faulty<'_, T> {
    type Error = Error;

    fn predict(&mut self, onboard: &mut Onboard<T>) {
        self.inner.predict(onboard);
    }

    fn navigate(&mut self, onboard: &Onboard<T>, own: &OwnState<T>) -> Result<NavPlan<T>> {
        self.inner.navigate(onboard, own)
    }

    fn wiretap(&mut self, onboard: &Onboard<T>, q_b: &Vector3<T>) -> Result<WiretapPrediction<T>> {
        self.inner.wiretap(onboard, q_b)
    }

    fn bound(&mut self, onboard: &Onboard<T>, q_b: &Vector3<T>) -> Result<T> {
        match self.faults.bound_input {
            // The DNN is fed a shifted input (positions moved, covariance scaled).
            Some((shift, scale)) if !self.inner.knows_truth() => {
                let shift = shift.map(cast);
                let c = onboard.tracker().bound_covariance() * T::lit(scale);
                let q_e = position(onboard.tracker().predicted()) + shift;
                Ok(onboard.bound_of(&q_e, &c, &(q_b + shift))?)
            }
            _ => self.inner.bound(onboard, q_b),
        }
    }

    fn information(
        &mut self,
        onboard: &Onboard<T>,
        own: &OwnState<T>,
    ) -> Result<PosteriorInformation<T>> {
        self.inner.information(onboard, own)
    }

    fn allocate(
        &mut self,
        problem: &SlotProblem<T>,
        hint: Option<usize>,
        out: &mut Allocation<T>,
    ) -> Result<()> {
        if self.faults.allocator_fails {
            return Err(Error::Injected {
                what: "the allocator failed",
            });
        }
        if self.faults.missing.iter().any(|m| *m) {
            let reduced = without_users(problem, &self.faults.missing);
            self.inner.allocate(&reduced, hint, out)?;
        } else {
            self.inner.allocate(problem, hint, out)?;
        }
        if self.faults.deadline_missed {
            // The answer came after the slot's deadline; the slot falls back.
            return Err(Error::Injected {
                what: "the allocator missed the deadline",
            });
        }
        Ok(())
    }

    fn sensing_beam(
        &mut self,
        onboard: &Onboard<T>,
        wiretap: Option<&WiretapPrediction<T>>,
        w_e: &Steering<T>,
    ) -> Steering<T> {
        self.inner.sensing_beam(onboard, wiretap, w_e)
    }

    fn update(
        &mut self,
        onboard: &mut Onboard<T>,
        own: &OwnState<T>,
        echo: Option<&Measurement<T>>,
        w_e: &Steering<T>,
    ) -> Result<UpdateReport<T>> {
        // A slot past its deadline processes its echo too late (predict-only).
        let echo = echo.filter(|_| !self.faults.deadline_missed);
        self.inner.update(onboard, own, echo, w_e)
    }
}

/// A scheme's stages with the reference allocator (the paper's SDP, over the problem's ball or
/// set, verified) in place of the on-board one.
pub struct Reference {
    inner: Box<dyn SchemeStages<f64>>,
}

impl Stages<f64> for Reference {
    type Error = Error;

    fn predict(&mut self, onboard: &mut Onboard<f64>) {
        self.inner.predict(onboard);
    }

    fn navigate(&mut self, onboard: &Onboard<f64>, own: &OwnState<f64>) -> Result<NavPlan<f64>> {
        self.inner.navigate(onboard, own)
    }

    fn wiretap(
        &mut self,
        onboard: &Onboard<f64>,
        q_b: &Vector3<f64>,
    ) -> Result<WiretapPrediction<f64>> {
        self.inner.wiretap(onboard, q_b)
    }

    fn bound(&mut self, onboard: &Onboard<f64>, q_b: &Vector3<f64>) -> Result<f64> {
        self.inner.bound(onboard, q_b)
    }

    fn information(
        &mut self,
        onboard: &Onboard<f64>,
        own: &OwnState<f64>,
    ) -> Result<PosteriorInformation<f64>> {
        self.inner.information(onboard, own)
    }

    fn allocate(
        &mut self,
        problem: &SlotProblem<f64>,
        _hint: Option<usize>,
        out: &mut Allocation<f64>,
    ) -> Result<()> {
        reference_allocation(problem, out)
    }

    fn sensing_beam(
        &mut self,
        onboard: &Onboard<f64>,
        wiretap: Option<&WiretapPrediction<f64>>,
        w_e: &Steering<f64>,
    ) -> Steering<f64> {
        self.inner.sensing_beam(onboard, wiretap, w_e)
    }

    fn update(
        &mut self,
        onboard: &mut Onboard<f64>,
        own: &OwnState<f64>,
        echo: Option<&Measurement<f64>>,
        w_e: &Steering<f64>,
    ) -> Result<UpdateReport<f64>> {
        self.inner.update(onboard, own, echo, w_e)
    }
}

impl SchemeStages<f64> for Reference {
    fn begin(&mut self, n: usize, world: &World) {
        self.inner.begin(n, world);
    }

    fn knows_truth(&self) -> bool {
        self.inner.knows_truth()
    }

    fn time_split(&self) -> TimeSplit {
        self.inner.time_split()
    }

    fn mission(&self, mission: Mission<f64>) -> Mission<f64> {
        self.inner.mission(mission)
    }
}

/// The reference allocation (the paper's SDP, verified) written into `out`; without a verified
/// SDP answer, the always-valid K~ = 0 (all power as AN).
fn reference_allocation(problem: &SlotProblem<f64>, out: &mut Allocation<f64>) -> Result<()> {
    // A campaign's runs fill every core: no speculative main SDP (the same answer, less CPU).
    let settings = crate::reference::sdp::SdpSettings {
        speculative_main: false,
        ..Default::default()
    };
    let slot = crate::reference::sdp::solve_slot(problem, &settings)?;
    *out = match slot.allocation() {
        Some(o) => Allocation {
            precoders: o.precoders,
            served: o.precoders.served_count(),
            objective: o.objective,
            mse: o.xi,
            sensing_gain: problem.a_e.dotc(&o.precoders.w_e).norm_sqr(),
            order: slot.order,
        },
        None => allocation::allocate_schedule(problem, 0)?.ok_or(Error::Solver {
            solver: "clarabel sdp",
            message: "no verified allocation, not even K~ = 0".into(),
        })?,
    };
    Ok(())
}
