//! The closed loop of Section IV, slot by slot (docs/design.md §2): the flight pipeline of
//! `isnc-core` ([`isnc_core::pipeline::Pipeline`]) against the simulated [`World`], for the
//! proposed scheme and the baselines of Section IV-C, each of which replaces one or more stages.
//!
//! * **ISNC**: the paper's design (navigation, channel prediction, DNN bound, robust allocation,
//!   EKF on the AN echoes).
//! * **GS** (genius): the I-UAV knows the E-UAV state; the wiretap channel prediction is perfect,
//!   sigma_h = 0; the NMSE is 0.
//! * **WNS** (without navigation): the I-UAV stays at its start; sensing and allocation as ISNC.
//! * **SCSS** (separated): delta_Com = 0.7 of the slot for communication (rates scaled by 0.7,
//!   omega = 0), delta_Sen = 0.3 for sensing with the dedicated beam
//!   w_Sen = sqrt(p_max / M) a(predicted angles) and G_MF scaled by 0.3 (eq. MFsnrII,
//!   SensingVectorSCSS).
//!
//! Every slot is judged with the TRUE channels: securely served = scheduled, R_k >= R_min and
//! R_e^k <= R_Leakage ([`crate::metrics`]).

use crate::consistency;
use crate::error::{Error, Result};
use crate::metrics::SlotMetrics;
use crate::scenario::Scenario;
use crate::world::{Faults, SlotFaults, World};
use isnc_core::allocation::{self, Allocation, SlotProblem};
use isnc_core::array::{steering, Steering};
use isnc_core::channel;
use isnc_core::navigation::{self, NavConfig, NavPlan};
use isnc_core::onboard::{Onboard, WiretapPrediction};
use isnc_core::params::{Params, M_TX};
use isnc_core::pipeline::{
    Link, Pipeline, Reception, Stage as PipelineStage, Stages, Transmission, Unmetered,
};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::{Measurement, PosteriorInformation, Tracker, UpdateKind, UpdateReport};
use isnc_core::Error as CoreError;
use isnc_core::L_MAX;
use nalgebra::{Complex, Matrix6, Vector3};
use serde::{Deserialize, Serialize};

/// SCSS time split: the sensing fraction delta_Sen / delta (Table I).
pub const DELTA_SEN: f64 = 0.3;
/// SCSS time split: the communication fraction delta_Com / delta (Table I).
pub const DELTA_COM: f64 = 0.7;

/// The scheme of a run (Section IV-C).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// The proposed ISNC design.
    Isnc,
    /// Genius scheme: perfect E-UAV knowledge.
    Genius,
    /// Without navigation: the I-UAV stays at its start.
    WithoutNavigation,
    /// Separated communication and sensing (time sharing).
    Separated,
}

impl Scheme {
    /// The paper's label.
    pub fn label(self) -> &'static str {
        match self {
            Scheme::Isnc => "ISNC",
            Scheme::Genius => "GS",
            Scheme::WithoutNavigation => "WNS",
            Scheme::Separated => "SCSS",
        }
    }
}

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
    /// Scheme.
    pub scheme: Scheme,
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

impl RunConfig {
    /// A canonical text of the configuration (cache keys, sorting).
    pub fn key(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// A file-name-safe name, e.g. `paper-isnc-L5-lambda0.5-omega0-core`.
    pub fn slug(&self) -> String {
        format!(
            "{}-{}-L{}-lambda{}-omega{}-{}",
            self.scenario,
            self.scheme.label().to_lowercase(),
            self.look_ahead,
            self.chase,
            self.omega,
            match self.allocator {
                Allocator::Core => "core",
                Allocator::Sdp => "sdp",
            }
        )
    }
}

/// What the on-board side saw in a run: the hook [`run_observed`] calls (the inputs a flight
/// recording needs, [`crate::recording::Recording::record`]).
pub trait Observer {
    /// Before slot 1: the on-board parameters (lambda and omega applied), the navigation
    /// configuration, the initial estimate alpha_e\[0\], C_e\[0\] and the start own state alpha_b\[0\]
    /// (the true one: the INS error fault, if any, is not applied to it).
    fn start(
        &mut self,
        _params: &Params<f64>,
        _navigation: &NavConfig<f64>,
        _x0: &TargetState<f64>,
        _p0: &Matrix6<f64>,
        _own: &OwnState<f64>,
    ) {
    }
    /// Slot n: the own state fed to the update (the INS after the flight), the echo (None when
    /// missed) and the AN beam transmitted (the allocation's w_e; SCSS: the sensing beam).
    fn slot(
        &mut self,
        _n: usize,
        _own: &OwnState<f64>,
        _echo: Option<&Measurement<f64>>,
        _w_e: &Steering<f64>,
    ) {
    }
    /// Slot n, once planned (schemes with a tracker): the tracker holding the prediction, the
    /// planned own state, the bound sigma_h^2 the allocation uses, and the true E-UAV state.
    fn planned(
        &mut self,
        _n: usize,
        _tracker: &Tracker<f64>,
        _own: &OwnState<f64>,
        _sigma_h2: f64,
        _truth: &TargetState<f64>,
    ) {
    }
    /// Slot n is over (flown, sensed and judged), in every scheme: a progress tick.
    fn judged(&mut self, _n: usize) {}
}

/// The observer that keeps nothing.
struct Ignore;

impl Observer for Ignore {}

/// Runs one configuration over the scenario's N slots; one [`SlotMetrics`] per slot.
pub fn run(sc: &Scenario, cfg: &RunConfig) -> Result<Vec<SlotMetrics>> {
    run_observed(sc, cfg, &mut Ignore)
}

/// The closed loop's client of the [`Pipeline`]: the scheme's stages ([`Stages`]) and the world
/// behind the [`Link`]: it flies the I-UAV, draws the echo of the beam sensed with, and judges
/// the slot with the true channels.
struct Client<'a, O: Observer> {
    cfg: &'a RunConfig,
    world: World,
    /// The parameters the echo is sensed with (SCSS: G_MF scaled by delta_Sen).
    sensing: Params<f64>,
    /// Factor on the users' rates (SCSS: delta_Com).
    rate_scale: f64,
    /// The TRUE own state; the pipeline sees it through the INS ([`World::ins`]).
    own: OwnState<f64>,
    observer: &'a mut O,
    /// Slot n and the true E-UAV state alpha_e\[n\].
    n: usize,
    truth: TargetState<f64>,
    /// The slot's metrics as far as the transmission decides them.
    slot: Option<SlotMetrics>,
    /// The host error of a failed reference allocation (the core sees [`CoreError::NoSolution`]).
    allocator_error: Option<Error>,
    alloc_us: f64,
    /// The on-board faults of the slot ([`World::slot_faults`]; none without faults).
    faults: SlotFaults,
}

impl<O: Observer> Client<'_, O> {
    fn genius(&self) -> bool {
        self.cfg.scheme == Scheme::Genius
    }
}

impl<O: Observer> Stages<f64> for Client<'_, O> {
    fn predict(&mut self, onboard: &mut Onboard<f64>) {
        if !self.genius() {
            onboard.predict();
        }
    }

    fn navigate(
        &mut self,
        onboard: &Onboard<f64>,
        own: &OwnState<f64>,
    ) -> std::result::Result<NavPlan<f64>, CoreError> {
        match self.cfg.scheme {
            Scheme::Genius => {
                let n = self.n;
                let eve: [Vector3<f64>; L_MAX] =
                    core::array::from_fn(|l| position(&self.world.eve(n + l)));
                let params = onboard.params();
                let dest = navigation::destination(
                    params,
                    onboard.communication_point(),
                    &position(&self.truth),
                );
                onboard.navigator().plan(params, own, &dest, &eve)
            }
            Scheme::WithoutNavigation => Ok(NavPlan::hold(own)),
            _ => onboard.navigate(own),
        }
    }

    fn wiretap(
        &mut self,
        onboard: &Onboard<f64>,
        q_b: &Vector3<f64>,
    ) -> std::result::Result<WiretapPrediction<f64>, CoreError> {
        if self.genius() {
            // Perfect knowledge: the true channel and direction.
            let q_e = position(&self.truth);
            Ok(WiretapPrediction {
                h_be: channel::los(onboard.params().beta0, q_b, &q_e)?,
                a_e: steering(&(q_e - q_b))?,
            })
        } else {
            onboard.predict_wiretap(q_b)
        }
    }

    fn bound(
        &mut self,
        onboard: &Onboard<f64>,
        q_b: &Vector3<f64>,
    ) -> std::result::Result<f64, CoreError> {
        if self.genius() {
            Ok(0.0)
        } else if let Some((shift, scale)) = self.faults.bound_input {
            // Fault: the DNN is fed a shifted input (positions moved, variances scaled).
            let var = onboard.tracker().bound_variances() * scale;
            let q_e = position(onboard.tracker().predicted()) + shift;
            let s = isnc_core::bound::error_bound(onboard.params(), &q_e, &var, &(q_b + shift))?;
            Ok(s * onboard.bound_margin())
        } else {
            onboard.error_bound(q_b)
        }
    }

    fn information(
        &mut self,
        onboard: &Onboard<f64>,
        own: &OwnState<f64>,
    ) -> std::result::Result<PosteriorInformation<f64>, CoreError> {
        if self.genius() {
            // Perfect knowledge: a covariance that no echo changes.
            Ok(PosteriorInformation {
                prior_covariance: Matrix6::identity() * 1e-12,
                per_gain: Matrix6::zeros(),
            })
        } else {
            onboard.tracker().information(onboard.params(), own)
        }
    }

    fn allocate(
        &mut self,
        problem: &SlotProblem<f64>,
        hint: Option<usize>,
        out: &mut Allocation<f64>,
    ) -> std::result::Result<(), CoreError> {
        if self.faults.allocator_fails {
            return Err(CoreError::NoSolution {
                what: "the allocator (injected failure)",
            });
        }
        // Fault: GUs without channel knowledge on board (h_k = 0 in the problem).
        let mut reduced;
        let problem = if self.faults.missing.iter().any(|m| *m) {
            reduced = *problem;
            for (h, missing) in reduced.h.iter_mut().zip(self.faults.missing.iter()) {
                if *missing {
                    *h = Steering::zeros();
                }
            }
            &reduced
        } else {
            problem
        };
        let start = std::time::Instant::now();
        let result = match self.cfg.allocator {
            Allocator::Core => allocation::allocate_near(problem, hint, out),
            Allocator::Sdp => reference_allocation(problem, out).map_err(|e| {
                self.allocator_error = Some(e);
                CoreError::NoSolution {
                    what: "the reference allocator",
                }
            }),
        };
        self.alloc_us = start.elapsed().as_secs_f64() * 1e6;
        if self.faults.deadline_missed && result.is_ok() {
            // Fault: the answer came after the slot's deadline; the slot falls back.
            return Err(CoreError::NoSolution {
                what: "the allocator (deadline missed)",
            });
        }
        result
    }

    fn sensing_beam(
        &mut self,
        onboard: &Onboard<f64>,
        wiretap: Option<&WiretapPrediction<f64>>,
        w_e: &Steering<f64>,
    ) -> Steering<f64> {
        if self.cfg.scheme == Scheme::Separated {
            // eq. SensingVectorSCSS: w_Sen = sqrt(p_max / M) a(predicted angles).
            let amplitude = (onboard.params().p_max / M_TX as f64).sqrt();
            wiretap.map_or_else(Steering::zeros, |w| w.a_e * Complex::new(amplitude, 0.0))
        } else {
            *w_e
        }
    }

    fn update(
        &mut self,
        onboard: &mut Onboard<f64>,
        own: &OwnState<f64>,
        echo: Option<&Measurement<f64>>,
        w_e: &Steering<f64>,
    ) -> std::result::Result<UpdateReport<f64>, CoreError> {
        if self.genius() {
            return Ok(UpdateReport {
                kind: UpdateKind::Missed,
                nis: 0.0,
                snr: 0.0,
            });
        }
        let sensing = self.sensing;
        // Fault: a slot past its deadline processes its echo too late (predict-only).
        let echo = echo.filter(|_| !self.faults.deadline_missed);
        onboard.feed_with(&sensing, own, echo, w_e)
    }
}

impl<O: Observer> Link<f64> for Client<'_, O> {
    type Error = Error;

    fn transmit(&mut self, tx: &Transmission<'_, f64>) -> Result<Reception<f64>> {
        let n = self.n;
        let believed = tx.plan.own();
        if !self.genius() {
            if let Some(p) = tx.problem {
                let tracker = tx.onboard.tracker();
                self.observer
                    .planned(n, tracker, &believed, p.sigma_h2, &self.truth);
            }
        }
        // Fly the planned acceleration from the TRUE state (WNS holds its position).
        let dt = self.world.slot_duration(n);
        let own = self.own;
        self.own = if self.cfg.scheme == Scheme::WithoutNavigation {
            OwnState {
                q: own.q,
                v: Vector3::zeros(),
            }
        } else {
            let a = tx.plan.acceleration;
            OwnState {
                q: own.q + own.v * dt + a * (0.5 * dt * dt),
                v: own.v + a * dt,
            }
        };
        let own = self.own;
        // Sense: the echo of the AN (SCSS: of the dedicated sensing beam); the INS reports the
        // planned state, which carries the INS error.
        let echo = if self.genius() {
            None
        } else {
            let echo = self.world.echo(n, &own, tx.sensing_beam)?;
            self.observer
                .slot(n, &believed, echo.as_ref(), tx.sensing_beam);
            echo
        };
        // Judge with the true channels.
        let params = tx.onboard.params();
        let pre = tx.precoders;
        let h = self.world.user_channels(n, &own.q)?;
        let h_be = self.world.wiretap_channel(n, &own.q)?;
        let (mut served, mut rate_sum, mut leaks, mut short) = (0, 0.0, 0, 0);
        for (k, h_k) in h.iter().enumerate().take(params.users) {
            if !pre.served[k] {
                continue;
            }
            let r = channel::user_rate(h_k, k, pre, params.noise_user);
            let leak = channel::leakage_rate(&h_be, k, pre, params.noise_eve);
            let ok_rate = r >= params.r_min * (1.0 - 1e-9);
            let ok_leak = leak <= params.r_leak * (1.0 + 1e-9);
            short += usize::from(!ok_rate);
            leaks += usize::from(!ok_leak);
            if ok_rate && ok_leak {
                served += 1;
                rate_sum += r * self.rate_scale;
            }
        }
        let problem = tx.problem.filter(|_| tx.allocated);
        let v3 = |v: Vector3<f64>| [v.x, v.y, v.z];
        self.slot = Some(SlotMetrics {
            n,
            q_b: v3(own.q),
            q_e: v3(position(&self.truth)),
            q_e_hat: [0.0; 3],
            nmse_lin: 0.0,
            est_err_lin: 0.0,
            scheduled: pre.served_count(),
            served,
            rate_sum,
            leakage_violations: leaks,
            rate_shortfalls: short,
            nav_feasible: tx.plan.feasible,
            sigma_h2: problem.map(|p| p.sigma_h2),
            error: None,
            alloc_us: self.alloc_us,
            bound_covered: problem
                .filter(|_| !self.genius())
                .map(|p| (h_be - p.h_be).norm_squared() <= p.sigma_h2),
            nees_pos: (!self.genius())
                .then(|| consistency::position_nees(tx.onboard.tracker(), &self.truth))
                .flatten(),
            since_turn: consistency::since_turn(self.world.route(), params.slot_s, n),
        });
        self.observer.judged(n);
        Ok(Reception {
            own: believed,
            echo,
        })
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

/// [`run`], reporting the on-board inputs of every slot to `observer`.
pub fn run_observed(
    sc: &Scenario,
    cfg: &RunConfig,
    observer: &mut impl Observer,
) -> Result<Vec<SlotMetrics>> {
    run_until(sc, cfg, sc.params.slots, observer)
}

/// [`run_observed`] for slots 1..=`last` only (at most the scenario's N; the world, route and
/// timing are those of the full run).
pub fn run_until(
    sc: &Scenario,
    cfg: &RunConfig,
    last: usize,
    observer: &mut impl Observer,
) -> Result<Vec<SlotMetrics>> {
    let mut params = sc.params;
    params.chase = cfg.chase;
    params.omega = if cfg.scheme == Scheme::Separated {
        0.0
    } else {
        cfg.omega
    };
    params.validate()?;
    let mut sensing = params;
    let mut rate_scale = 1.0;
    if cfg.scheme == Scheme::Separated {
        sensing.g_mf *= DELTA_SEN;
        rate_scale = DELTA_COM;
    }
    let nav_cfg = NavConfig::paper().with_look_ahead(cfg.look_ahead);
    let mut world = World::new(sc, cfg.seed)?;
    world.set_params(sensing);
    world.set_faults(cfg.faults);
    let (x0, p0) = world.initial_estimate(&sc.initial_sd);
    let onboard = Onboard::new(params, sc.users, sc.tracker, nav_cfg, x0, p0)?
        .with_bound_margin(sc.bound_margin)?;
    let mut pipeline = Pipeline::new(onboard);
    let own = OwnState {
        q: (params.q_min + params.q_max) * 0.5,
        v: Vector3::zeros(),
    };
    observer.start(&params, &nav_cfg, &x0, &p0, &own);
    let mut client = Client {
        cfg,
        world,
        sensing,
        rate_scale,
        own,
        observer,
        n: 0,
        truth: x0,
        slot: None,
        allocator_error: None,
        alloc_us: 0.0,
        faults: SlotFaults::default(),
    };
    let last = last.min(params.slots);
    let mut out = Vec::with_capacity(last);
    for n in 1..=last {
        client.n = n;
        client.truth = client.world.eve(n);
        client.alloc_us = 0.0;
        client.faults = client.world.slot_faults(n);
        let own = client.world.ins(n, &client.own);
        let d = pipeline.run_slot(n as u32, &own, &mut client, &mut Unmetered)?;
        let mut slot = client.slot.take().ok_or(Error::Argument {
            name: "link",
            message: "the slot transmitted nothing".into(),
        })?;
        let allocator_error = client.allocator_error.take();
        let error = d.fallback.map(|(stage, e)| match (stage, e) {
            (PipelineStage::Allocate, CoreError::NoSolution { .. }) => {
                allocator_error.map_or_else(|| Error::from(e).to_string(), |a| a.to_string())
            }
            _ => Error::from(e).to_string(),
        });
        let truth = client.truth;
        let (estimate, covariance_trace) = if client.genius() {
            (truth, 0.0)
        } else {
            (d.estimate, d.covariance_trace)
        };
        slot.q_e_hat = [estimate[0], estimate[1], estimate[2]];
        slot.nmse_lin = covariance_trace / params.mse_max;
        slot.est_err_lin = (truth - estimate).norm_squared() / params.mse_max;
        slot.error = error.or_else(|| d.update.err().map(|e| Error::from(e).to_string()));
        out.push(slot);
    }
    Ok(out)
}
