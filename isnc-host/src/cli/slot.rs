//! `isnc slot dump|solve`: one slot's allocation problem as data.
//!
//! * `isnc slot dump [--seed S] [--index I] [--out FILE]` writes slot I of the check's slot
//!   source ([`crate::sim::slots::SlotSource`]; I below its `len`, which a refusal names: 744
//!   for `paper` at seed 1) as JSON (stdout without `--out`).
//! * `isnc slot solve FILE [--allocator sdp|core] [--full] [--all-schedules]` solves one and
//!   prints the result as JSON: served users, beams `w` and `w_e` as re/im arrays, objective,
//!   predicted MSE, the exact verifier's verdict, timing, and for the SDP the path that produced
//!   the answer (`source`) and every schedule's decision, solver runs and recovery paths tried.

use crate::error::{Error, Result};
use crate::precision::Precision;
use crate::reference::sdp::{self, Formulation, SdpSettings, SdpSolver, SolverRun};
use crate::reference::slot_file::{CVec, SlotFile};
use crate::reference::verify::{self, TOLERANCE};
use crate::scenario::Scenario;
pub(super) use crate::sim::closed_loop::Allocator;
use crate::sim::slots::SlotSource;
use isnc_core::allocation::{self, SlotProblem};
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `isnc slot`.
#[derive(Debug, clap::Args)]
pub(super) struct SlotArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: SlotCommand,
}

/// `isnc slot` subcommands.
#[derive(Debug, clap::Subcommand)]
pub(super) enum SlotCommand {
    /// Write a slot's allocation problem as JSON.
    Dump(DumpArgs),
    /// Solve a slot file and print the result as JSON.
    Solve(SolveArgs),
}

/// Arguments of `isnc slot dump`.
#[derive(Debug, clap::Args)]
pub(super) struct DumpArgs {
    /// Scenario: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Seed of the slot source (as `isnc check allocation --seed`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Which slot of the source (0-based, below the source's size, which a refusal names: 744 for
    /// `paper` at seed 1; a larger index is refused, never wrapped).
    #[arg(long, default_value_t = 0)]
    pub index: usize,
    /// Output file (default: stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Arguments of `isnc slot solve`.
#[derive(Debug, clap::Args)]
pub(super) struct SolveArgs {
    /// The slot file (from `isnc slot dump`).
    pub file: PathBuf,
    /// Which allocator.
    #[arg(long, value_enum, default_value_t = Allocator::Sdp)]
    pub allocator: Allocator,
    /// SDP: the full 16-antenna formulation instead of the reduced one.
    #[arg(long)]
    pub full: bool,
    #[command(flatten)]
    pub sdp: super::SdpArgs,
    /// Core: scalar type.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
}

/// The printed result of `isnc slot solve`.
#[derive(Debug, Serialize)]
struct SolveOutput {
    allocator: &'static str,
    served: usize,
    served_users: Vec<usize>,
    order: Vec<usize>,
    objective: f64,
    mse: f64,
    sensing_gain: f64,
    power: f64,
    verified: bool,
    violations: Vec<String>,
    rates: Vec<f64>,
    worst_leakage_rates: Vec<f64>,
    w: Vec<UserBeam>,
    w_e: CVec,
    solve_ms: f64,
    /// SDP: the path that produced the answer (`none`: no verified answer, all power as AN).
    #[serde(skip_serializing_if = "Option::is_none")]
    source: Option<&'static str>,
    /// SDP: schedules left undecided.
    #[serde(skip_serializing_if = "Option::is_none")]
    unknown_schedules: Option<usize>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    schedules: Vec<ScheduleOutput>,
}

impl SolveOutput {
    /// Refuses to print a non-finite result (JSON would show it as `null`): names the field.
    fn check_finite(&self) -> Result<()> {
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

#[derive(Debug, Serialize)]
struct UserBeam {
    user: usize,
    re: Vec<f64>,
    im: Vec<f64>,
}

#[derive(Debug, Serialize)]
struct RunOutput {
    status: String,
    /// The solver whose point it is: "normal-equations" or "clarabel".
    solver: SdpSolver,
    iterations: u32,
    seconds: f64,
    /// xi (main SDP) or the slack (phase one).
    objective: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    rank_one_ratio: Option<f64>,
    /// How far the point lies outside the cones (0 inside; see `SolverRun::infeasibility`).
    infeasibility: Option<f64>,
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

#[derive(Debug, Serialize)]
struct ScheduleOutput {
    k_tilde: usize,
    decision: &'static str,
    detail: String,
    phase_one: Option<RunOutput>,
    sdp: Option<RunOutput>,
    /// Recovery paths tried, `path:ok` / `path:failed`.
    tried: Vec<String>,
    source: Option<&'static str>,
    mse: Option<f64>,
}

/// Runs `isnc slot`.
pub(super) fn run(args: &SlotArgs) -> Result<ExitCode> {
    match &args.command {
        SlotCommand::Dump(a) => dump(a),
        SlotCommand::Solve(a) => solve(a),
    }
}

fn dump(args: &DumpArgs) -> Result<ExitCode> {
    let s = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let slot = SlotSource::new(&s, args.seed)?.get(args.index, "--index")?;
    let json = slot.file.to_json();
    match &args.out {
        Some(out) => {
            crate::output::write_atomic(out, (json + "\n").as_bytes())?;
            eprintln!("isnc slot dump: {} -> {}", slot.file.source, out.display());
        }
        None => println!("{json}"),
    }
    Ok(ExitCode::SUCCESS)
}

fn output(
    allocator: &'static str,
    problem: &SlotProblem<f64>,
    pre: &Precoders<f64>,
    order: &[usize; K_MAX],
    solve_ms: f64,
) -> SolveOutput {
    let v = verify::verify(problem, pre, TOLERANCE);
    let served_users: Vec<usize> = (0..K_MAX).filter(|&k| pre.served[k]).collect();
    SolveOutput {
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

fn solve(args: &SolveArgs) -> Result<ExitCode> {
    let file = SlotFile::load(&args.file)?;
    let problem = file.to_problem(&args.file)?;
    let out = match args.allocator {
        Allocator::Core => {
            let start = Instant::now();
            let (pre, _, order) = args.precision.allocate(&problem)?;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            output("core", &problem, &pre, &order, ms)
        }
        Allocator::Sdp => {
            let settings = SdpSettings {
                formulation: if args.full {
                    Formulation::Full
                } else {
                    Formulation::Reduced
                },
                ..args.sdp.settings()
            };
            let r = sdp::solve_slot(&problem, &settings)?;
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
            for s in &schedules {
                eprintln!(
                    "K~ = {:2}: {}{}{} {}",
                    s.k_tilde,
                    s.decision,
                    s.phase_one
                        .as_ref()
                        .map(|o| format!(
                            ", phase one {} slack {:.3e} in {} iterations, {:.3} s",
                            o.status, o.objective, o.iterations, o.seconds
                        ))
                        .unwrap_or_default(),
                    s.sdp
                        .as_ref()
                        .map(|o| format!(
                            ", SDP {} in {} iterations, {:.3} s, rank-one ratio {:.6}",
                            o.status,
                            o.iterations,
                            o.seconds,
                            o.rank_one_ratio.unwrap_or(f64::NAN)
                        ))
                        .unwrap_or_default(),
                    s.tried.join(" ")
                );
            }
            let pre = r
                .allocation()
                .map(|o| o.precoders)
                .unwrap_or_else(|| Precoders::jam_only(&isnc_core::array::Steering::zeros(), 0.0));
            let mut out = output("sdp", &problem, &pre, &r.order, r.seconds * 1e3);
            out.source = Some(r.allocation().map_or("none", |a| a.source.label()));
            out.unknown_schedules = Some(r.unknown());
            out.schedules = schedules;
            out
        }
    };
    out.check_finite()?;
    println!(
        "{}",
        serde_json::to_string_pretty(&out).map_err(|e| Error::Solver {
            solver: "json",
            message: e.to_string()
        })?
    );
    Ok(if out.verified {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
