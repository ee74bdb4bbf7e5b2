//! One slot's allocation problem solved and judged: the core allocator (in `f32` or `f64`) or
//! the reference SDP, then the exact verifier ([`crate::reference::verify`]) on the result. What
//! `isnc slot solve` prints as JSON and `isnc.solve_slot` returns as numpy arrays: one code path,
//! so both give the same numbers for the same problem.

use crate::error::{Error, Result};
use crate::precision::Precision;
use crate::reference::sdp::{self, SdpSettings, SdpSolver, SolverRun};
use crate::reference::slot_file::CVec;
use crate::reference::verify::{self, TOLERANCE};
use crate::sim::closed_loop::Allocator;
use isnc_core::allocation::{self, SlotProblem};
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;
use serde::Serialize;
use std::time::Instant;

/// How to solve: the allocator, the core's scalar and the SDP's settings (the latter two
/// apply only to their allocator).
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// The core allocator or the reference SDP.
    pub allocator: Allocator,
    /// Core: the scalar it runs in.
    pub precision: Precision,
    /// SDP: its formulation, solver and schedules.
    pub sdp: SdpSettings,
}

/// One user's beam w_k.
#[derive(Debug, Clone, Serialize)]
pub struct UserBeam {
    /// The user (0-based).
    pub user: usize,
    /// Real parts (16).
    pub re: Vec<f64>,
    /// Imaginary parts (16).
    pub im: Vec<f64>,
}

/// One SDP solver run.
#[derive(Debug, Clone, Serialize)]
pub struct RunOutput {
    /// Its status.
    pub status: String,
    /// The solver whose point it is: "normal-equations" or "clarabel".
    pub solver: SdpSolver,
    /// Iterations.
    pub iterations: u32,
    /// Wall time (s).
    pub seconds: f64,
    /// xi (main SDP) or the slack (phase one).
    pub objective: f64,
    /// The rank-one ratio of the point (main SDP).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rank_one_ratio: Option<f64>,
    /// How far the point lies outside the cones (0 inside; see `SolverRun::infeasibility`).
    pub infeasibility: Option<f64>,
}

impl From<&SolverRun> for RunOutput {
    fn from(r: &SolverRun) -> Self {
        Self {
            status: format!("{:?}", r.status),
            solver: r.solver,
            iterations: r.iterations,
            seconds: r.seconds,
            objective: r.objective,
            rank_one_ratio: r.rank_one_ratio.is_finite().then_some(r.rank_one_ratio),
            infeasibility: r.infeasibility.is_finite().then_some(r.infeasibility),
        }
    }
}

/// One schedule K~ of the SDP.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduleOutput {
    /// The number of users scheduled.
    pub k_tilde: usize,
    /// What was decided.
    pub decision: &'static str,
    /// The decision in full.
    pub detail: String,
    /// The phase-one (feasibility) run.
    pub phase_one: Option<RunOutput>,
    /// The main SDP's run.
    pub sdp: Option<RunOutput>,
    /// Recovery paths tried, `path:ok` / `path:failed`.
    pub tried: Vec<String>,
    /// The path of the schedule's answer.
    pub source: Option<&'static str>,
    /// The answer's MSE.
    pub mse: Option<f64>,
}

/// A solved slot, judged by the exact verifier (`isnc slot solve`'s JSON).
#[derive(Debug, Clone, Serialize)]
pub struct Solution {
    /// `core` or `sdp`.
    pub allocator: &'static str,
    /// Number of users served.
    pub served: usize,
    /// The served users (0-based).
    pub served_users: Vec<usize>,
    /// The correlation order of the users.
    pub order: Vec<usize>,
    /// The objective of eq. ProblemFormulation at the verified result.
    pub objective: f64,
    /// The tracking MSE Tr C_e\[n\] at the AN beam's gain.
    pub mse: f64,
    /// The AN beam's sensing gain |a^H w_e|^2.
    pub sensing_gain: f64,
    /// The total transmit power (W).
    pub power: f64,
    /// Whether the exact verifier accepts it (C1, C2, robust C3).
    pub verified: bool,
    /// The verifier's violations, if any.
    pub violations: Vec<String>,
    /// Each served user's rate (bit/s/Hz).
    pub rates: Vec<f64>,
    /// Each served user's worst-case leakage rate over the uncertainty ball (bit/s/Hz).
    pub worst_leakage_rates: Vec<f64>,
    /// The served users' beams.
    pub w: Vec<UserBeam>,
    /// The AN beam w_e.
    pub w_e: CVec,
    /// Solve time (ms).
    pub solve_ms: f64,
    /// SDP: the path that produced the answer (`none`: no verified answer, all power as AN).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<&'static str>,
    /// SDP: schedules left undecided.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_schedules: Option<usize>,
    /// SDP: every schedule's decision, runs and recovery paths.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub schedules: Vec<ScheduleOutput>,
}

impl Solution {
    /// Refuses a non-finite result (JSON would show it as `null`): names the field.
    pub fn check_finite(&self) -> Result<()> {
        let scalars = [
            ("objective", self.objective),
            ("mse", self.mse),
            ("sensing_gain", self.sensing_gain),
            ("power", self.power),
            ("solve_ms", self.solve_ms),
        ];
        let vectors = [
            ("rates", &self.rates),
            ("worst_leakage_rates", &self.worst_leakage_rates),
            ("w_e.re", &self.w_e.re),
            ("w_e.im", &self.w_e.im),
        ];
        let beams = self
            .w
            .iter()
            .flat_map(|b| [("w.re", &b.re), ("w.im", &b.im)]);
        let bad = scalars
            .into_iter()
            .find(|(_, x)| !x.is_finite())
            .map(|(name, _)| name)
            .or_else(|| {
                vectors
                    .into_iter()
                    .chain(beams)
                    .find(|(_, v)| v.iter().any(|x| !x.is_finite()))
                    .map(|(name, _)| name)
            });
        match bad {
            None => Ok(()),
            Some(name) => Err(Error::Solver {
                solver: self.allocator,
                message: format!("the result's {name} is not finite; nothing printed"),
            }),
        }
    }
}

fn judged(
    allocator: &'static str,
    problem: &SlotProblem<f64>,
    pre: &Precoders<f64>,
    order: &[usize; K_MAX],
    solve_ms: f64,
) -> Solution {
    let v = verify::verify(problem, pre, TOLERANCE);
    let served_users: Vec<usize> = (0..K_MAX).filter(|&k| pre.served[k]).collect();
    Solution {
        allocator,
        served: served_users.len(),
        w: served_users
            .iter()
            .map(|&k| {
                let c = CVec::from_steering(&pre.w[k]);
                UserBeam {
                    user: k,
                    re: c.re,
                    im: c.im,
                }
            })
            .collect(),
        served_users,
        order: order.iter().take(problem.params.users).copied().collect(),
        objective: allocation::objective(&problem.params, problem.omega, v.users.len(), v.mse),
        mse: v.mse,
        sensing_gain: v.sensing_gain,
        power: v.power,
        verified: v.ok(),
        violations: v.violations(),
        rates: v.users.iter().map(|u| u.rate).collect(),
        worst_leakage_rates: v.users.iter().map(|u| u.worst_leakage_rate).collect(),
        w_e: CVec::from_steering(&pre.w_e),
        solve_ms,
        source: None,
        unknown_schedules: None,
        schedules: Vec::new(),
    }
}

/// Solves `problem` (checked: [`crate::reference::slot_file::SlotFile::to_problem`]) as
/// `options` say and verifies the result exactly.
pub fn solve(problem: &SlotProblem<f64>, options: &SolveOptions) -> Result<Solution> {
    Ok(match options.allocator {
        Allocator::Core => {
            let start = Instant::now();
            let (pre, _, order) = options.precision.allocate(problem)?;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            judged("core", problem, &pre, &order, ms)
        }
        Allocator::Sdp => {
            let r = sdp::solve_slot(problem, &options.sdp)?;
            let schedules: Vec<ScheduleOutput> = r
                .schedules
                .iter()
                .map(|s| ScheduleOutput {
                    k_tilde: s.k_tilde,
                    decision: s.decision.label(),
                    detail: format!("{:?}", s.decision),
                    phase_one: s.phase_one.as_ref().map(RunOutput::from),
                    sdp: s.sdp.as_ref().map(RunOutput::from),
                    tried: s
                        .tried
                        .iter()
                        .map(|(p, ok)| {
                            format!("{}:{}", p.label(), if *ok { "ok" } else { "failed" })
                        })
                        .collect(),
                    source: s.answer.as_ref().map(|a| a.source.label()),
                    mse: s.answer.as_ref().map(|a| a.xi),
                })
                .collect();
            let pre = r
                .allocation()
                .map(|o| o.precoders)
                .unwrap_or_else(|| Precoders::jam_only(&isnc_core::array::Steering::zeros(), 0.0));
            let mut out = judged("sdp", problem, &pre, &r.order, r.seconds * 1e3);
            out.source = Some(r.allocation().map_or("none", |a| a.source.label()));
            out.unknown_schedules = Some(r.unknown());
            out.schedules = schedules;
            out
        }
    })
}
