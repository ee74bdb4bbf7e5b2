//! The closed loop of Section IV, slot by slot (DESIGN §2): the on-board pipeline of
//! `isnc-core` ([`isnc_core::slot::Onboard`]) against the simulated [`World`], for the proposed
//! scheme and the baselines of Section IV-C.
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

use crate::error::{Error, Result};
use crate::metrics::SlotMetrics;
use crate::scenario::Scenario;
use crate::world::{Faults, World};
use isnc_core::allocation::{self, Allocation, SlotProblem};
use isnc_core::array::{steering, Steering};
use isnc_core::channel::{self, Precoders};
use isnc_core::navigation::{self, NavConfig, NavMode, NavPlan, Navigator, Violations};
use isnc_core::params::{Params, M_TX};
use isnc_core::slot::{Onboard, WiretapPrediction};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::{Measurement, PosteriorInformation, Tracker};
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
    /// The paper's SDP (reduced exact formulation, Clarabel), verified.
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

/// Where the I-UAV ends up without navigation: at rest where it is.
fn hold(own: &OwnState<f64>) -> NavPlan<f64> {
    NavPlan {
        acceleration: Vector3::zeros(),
        position: own.q,
        velocity: Vector3::zeros(),
        feasible: true,
        mode: NavMode::Strict,
        objective: 0.0,
        violations: Violations {
            c1: 0.0,
            c2: 0.0,
            c3: 0.0,
            c4: 0.0,
        },
        c4: Default::default(),
        iterations: 0,
    }
}

fn allocate(problem: &SlotProblem<f64>, allocator: Allocator) -> Result<Allocation<f64>> {
    match allocator {
        Allocator::Core => Ok(allocation::allocate(problem)?),
        Allocator::Sdp => {
            let settings = crate::reference::sdp::SdpSettings::default();
            let slot = crate::reference::sdp::solve_slot(problem, &settings)?;
            match slot.allocation() {
                Some(o) => Ok(Allocation {
                    precoders: o.precoders,
                    served: o.precoders.served_count(),
                    objective: o.objective,
                    mse: o.xi,
                    sensing_gain: problem.a_e.dotc(&o.precoders.w_e).norm_sqr(),
                    order: slot.order,
                }),
                // No verified SDP answer: the always-valid K~ = 0 (all power as AN).
                None => allocation::allocate_schedule(problem, 0)?.ok_or(Error::Solver {
                    solver: "clarabel sdp",
                    message: "no verified allocation, not even K~ = 0".into(),
                }),
            }
        }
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
}

/// The observer that keeps nothing.
struct Ignore;

impl Observer for Ignore {}

/// Runs one configuration over the scenario's N slots; one [`SlotMetrics`] per slot.
pub fn run(sc: &Scenario, cfg: &RunConfig) -> Result<Vec<SlotMetrics>> {
    run_observed(sc, cfg, &mut Ignore)
}

/// [`run`], reporting the on-board inputs of every slot to `observer`.
pub fn run_observed(
    sc: &Scenario,
    cfg: &RunConfig,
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
    if cfg.scheme == Scheme::Separated {
        sensing.g_mf *= DELTA_SEN;
    }
    let rate_scale = if cfg.scheme == Scheme::Separated {
        DELTA_COM
    } else {
        1.0
    };
    let nav_cfg = NavConfig::paper().with_look_ahead(cfg.look_ahead);
    let mut world = World::new(sc, cfg.seed)?;
    world.set_params(sensing);
    world.set_faults(cfg.faults);
    let (x0, p0) = world.initial_estimate(&sc.initial_sd);
    let mut onboard = Onboard::new(params, sc.users, sc.tracker, nav_cfg, x0, p0)?;
    let navigator = Navigator::new(nav_cfg)?;
    let q_com = params.communication_point(&sc.users);
    // The true own state; the pipeline sees it through the INS ([`World::ins`]).
    let mut own = OwnState {
        q: (params.q_min + params.q_max) * 0.5,
        v: Vector3::zeros(),
    };
    observer.start(&params, &nav_cfg, &x0, &p0, &own);
    let dt = params.slot_s;
    let amplitude = (params.p_max / M_TX as f64).sqrt();
    let mut out = Vec::with_capacity(params.slots);
    for n in 1..=params.slots {
        let truth = world.eve(n);
        let ins = world.ins(&own);
        let mut error = None;
        let mut note = |e: Error| {
            if error.is_none() {
                error = Some(e.to_string());
            }
        };
        // Plan: navigation, prediction, bound, allocation.
        let (nav, problem) = match cfg.scheme {
            Scheme::Genius => {
                let eve: [Vector3<f64>; L_MAX] =
                    core::array::from_fn(|l| position(&world.eve(n + l)));
                let dest = navigation::destination(&params, &q_com, &position(&truth));
                let nav = navigator
                    .plan(&params, &ins, &dest, &eve)
                    .unwrap_or_else(|e| {
                        note(e.into());
                        isnc_core::pipeline::brake(&params, &ins)
                    });
                let q = nav.position;
                let problem = (|| -> Result<SlotProblem<f64>> {
                    let dq = position(&truth) - q;
                    Ok(SlotProblem {
                        params,
                        h: world.user_channels(&q)?,
                        h_be: world.wiretap_channel(n, &q)?,
                        sigma_h2: 0.0,
                        // Perfect knowledge: a covariance that no echo changes.
                        info: PosteriorInformation {
                            prior_covariance: Matrix6::identity() * 1e-12,
                            per_gain: Matrix6::zeros(),
                        },
                        a_e: steering(&dq)?,
                    })
                })();
                (nav, problem)
            }
            _ => {
                onboard.predict();
                let nav = if cfg.scheme == Scheme::WithoutNavigation {
                    hold(&ins)
                } else {
                    onboard.navigate(&ins).unwrap_or_else(|e| {
                        note(e.into());
                        isnc_core::pipeline::brake(&params, &ins)
                    })
                };
                let planned = OwnState {
                    q: nav.position,
                    v: nav.velocity,
                };
                let problem = (|| -> Result<SlotProblem<f64>> {
                    let wiretap: WiretapPrediction<f64> = onboard.predict_wiretap(&planned.q)?;
                    let sigma_h2 = onboard.error_bound(&planned.q)?;
                    Ok(onboard.allocation_problem(&planned, &wiretap, sigma_h2)?)
                })();
                if let Ok(p) = &problem {
                    observer.planned(n, onboard.tracker(), &planned, p.sigma_h2, &truth);
                }
                (nav, problem)
            }
        };
        // Fly the planned acceleration from the TRUE state (WNS holds its position).
        own = if cfg.scheme == Scheme::WithoutNavigation {
            OwnState {
                q: own.q,
                v: Vector3::zeros(),
            }
        } else {
            let a = nav.acceleration;
            OwnState {
                q: own.q + own.v * dt + a * (0.5 * dt * dt),
                v: own.v + a * dt,
            }
        };
        // What the INS reports after the flight: the planned state carries the INS error.
        let believed = OwnState {
            q: nav.position,
            v: nav.velocity,
        };
        let q_pred = match cfg.scheme {
            Scheme::Genius => position(&truth),
            _ => position(onboard.tracker().predicted()),
        };
        let toward_eve = steering(&(q_pred - believed.q)).unwrap_or_else(|_| Steering::zeros());
        let start = std::time::Instant::now();
        let (pre, sigma_h2) =
            match problem.and_then(|p| Ok((allocate(&p, cfg.allocator)?, p.sigma_h2))) {
                Ok((a, s)) => (a.precoders, Some(s)),
                Err(e) => {
                    note(e);
                    (Precoders::jam_only(&toward_eve, params.p_max), None)
                }
            };
        let alloc_us = start.elapsed().as_secs_f64() * 1e6;
        // Sense: the echo of the AN (SCSS: of the dedicated sensing beam).
        let (estimate, covariance): (TargetState<f64>, Matrix6<f64>) = match cfg.scheme {
            Scheme::Genius => (truth, Matrix6::zeros()),
            _ => {
                let w_sense = if cfg.scheme == Scheme::Separated {
                    toward_eve * Complex::new(amplitude, 0.0)
                } else {
                    pre.w_e
                };
                let echo = world.echo(n, &own, &w_sense)?;
                observer.slot(n, &believed, echo.as_ref(), &w_sense);
                if let Err(e) = onboard.feed_with(&sensing, &believed, echo.as_ref(), &w_sense) {
                    note(e.into());
                }
                (
                    *onboard.tracker().estimate(),
                    *onboard.tracker().covariance(),
                )
            }
        };
        // Judge with the true channels.
        let h = world.user_channels(&own.q)?;
        let h_be = world.wiretap_channel(n, &own.q)?;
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
                rate_sum += r * rate_scale;
            }
        }
        let v3 = |v: Vector3<f64>| [v.x, v.y, v.z];
        out.push(SlotMetrics {
            n,
            q_b: v3(own.q),
            q_e: v3(position(&truth)),
            q_e_hat: v3(position(&estimate)),
            nmse_lin: covariance.trace() / params.mse_max,
            est_err_lin: (truth - estimate).norm_squared() / params.mse_max,
            scheduled: pre.served_count(),
            served,
            rate_sum,
            leakage_violations: leaks,
            rate_shortfalls: short,
            nav_feasible: nav.feasible,
            sigma_h2,
            error,
            alloc_us,
        });
    }
    Ok(out)
}
