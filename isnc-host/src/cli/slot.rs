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
use crate::reference::sdp::{Formulation, SdpSettings};
use crate::reference::slot_file::SlotFile;
use crate::reference::slot_solve::{self, SolveOptions};
use crate::scenario::Scenario;
pub(super) use crate::sim::closed_loop::Allocator;
use crate::sim::schemes::Scheme;
use crate::sim::slots::SlotSource;
use std::path::PathBuf;
use std::process::ExitCode;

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
    /// The scheme whose closed-loop runs plan the slots (isnc; isnc-set: problems that carry
    /// its set).
    #[arg(long, default_value = "isnc")]
    pub scheme: String,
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

/// Runs `isnc slot`.
pub(super) fn run(args: &SlotArgs) -> Result<ExitCode> {
    match &args.command {
        SlotCommand::Dump(a) => dump(a),
        SlotCommand::Solve(a) => solve(a),
    }
}

fn dump(args: &DumpArgs) -> Result<ExitCode> {
    let s = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let scheme = Scheme::named(&args.scheme, "--scheme")?;
    let slot = SlotSource::new(&s, args.seed, scheme)?.get(args.index, "--index")?;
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

fn solve(args: &SolveArgs) -> Result<ExitCode> {
    let file = SlotFile::load(&args.file)?;
    let problem = file.to_problem(&args.file)?;
    let options = SolveOptions {
        allocator: args.allocator,
        precision: args.precision,
        sdp: SdpSettings {
            formulation: if args.full {
                Formulation::Full
            } else {
                Formulation::Reduced
            },
            ..args.sdp.settings()
        },
    };
    let out = slot_solve::solve(&problem, &options)?;
    for s in &out.schedules {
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
