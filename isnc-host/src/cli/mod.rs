//! The `isnc` command line, a thin layer over the library: one module per subcommand, each
//! printing its `key=value` summary as its last stdout line (progress and diagnostics go to
//! stderr). [`main`] is the binary's whole body.

mod calibrate;
mod check;
mod check_allocation;
mod check_bound;
mod check_navigation;
mod firmware_report;
mod fit_tracker;
mod reproduce;
mod results;
mod run;
mod slot;
mod stress;
mod track;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "isnc",
    version,
    about = "Integrated sensing, navigation and communication for secure UAV networks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--set KEY=VALUE` (repeatable), flattened into every command that takes a scenario.
#[derive(Debug, Clone, Default, clap::Args)]
pub(crate) struct SetArgs {
    /// Override a scenario field, e.g. `--set system.noise_echo_dbm=-75` or `--set
    /// tracker.gate_nis=12` (repeatable; the key is the field's dotted path in the scenario
    /// file, the value TOML, a bare word a string); validated as the file is.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<crate::scenario::Override>,
}

/// The reference SDP's solver flags, flattened into `isnc check allocation` and `isnc slot solve`.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub(crate) struct SdpArgs {
    /// SDP: the main SDP on every feasible schedule (the paper's K + 1 problems), not only on
    /// those that can still win (the same argmax).
    #[arg(long)]
    pub(crate) all_schedules: bool,
    /// SDP: Clarabel alone (its sparse LDL of the whole KKT system) instead of the
    /// normal-equation interior point with Clarabel as its fallback (a cross-check; slower).
    #[arg(long)]
    pub(crate) clarabel: bool,
}

impl SdpArgs {
    /// The default settings with the schedules and the solver these flags choose.
    pub(crate) fn settings(&self) -> crate::reference::sdp::SdpSettings {
        use crate::reference::sdp::{Schedules, SdpSettings, SdpSolver};
        SdpSettings {
            schedules: if self.all_schedules {
                Schedules::All
            } else {
                Schedules::Search
            },
            solver: if self.clarabel {
                SdpSolver::Clarabel
            } else {
                SdpSolver::NormalEquations
            },
            ..SdpSettings::default()
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// One closed-loop run (a scheme, lambda, omega, L, seed): per-slot CSV and/or JSON, summary.
    Run(run::RunArgs),
    /// Track the E-UAV with the EKF against the simulated world; CSV, plots, summary.
    Track(track::TrackArgs),
    /// One slot's allocation problem as data: dump it as JSON, solve a file.
    Slot(slot::SlotArgs),
    /// Train the channel-prediction error-bound DNN, quantize it to int8 and export it to the core.
    Train(train::TrainArgs),
    /// The paper end to end: every simulation figure, the series as CSV and summary.md.
    Reproduce(reproduce::ReproduceArgs),
    /// The claims over a grid of sigma_b^2 x tracker settings x seeds: map.csv and a map figure.
    Calibrate(calibrate::CalibrateArgs),
    /// The closed loop under injected faults: track losses, leakage, errors, panics.
    Stress(stress::StressArgs),
    /// Check the core's solvers and models against the host's references.
    Check(check::CheckArgs),
    /// Fit the tracker's motion model by maximum likelihood on flights disjoint from the evaluation.
    FitTracker(fit_tracker::FitTrackerArgs),
    /// docs/results.md from a reproduction's summary.md and runs.csv.
    Results(results::ResultsArgs),
    /// Run the core as Cortex-M4F firmware under QEMU on a recorded track; flash, RAM, stack and
    /// instructions per stage as a Markdown report.
    FirmwareReport(firmware_report::FirmwareReportArgs),
}

/// Parses the command line, runs the command and maps its outcome to the exit code (2 for an
/// error, printed on stderr).
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // SIGINT stops cleanly and says where (isnc_host::interrupt).
    crate::interrupt::install();
    let result = match cli.command {
        Command::Run(args) => run::run(&args),
        Command::Track(args) => track::run(&args),
        Command::Slot(args) => slot::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Stress(args) => stress::run(&args),
        Command::Check(args) => check::run(&args),
        Command::FirmwareReport(args) => firmware_report::run(&args),
        Command::FitTracker(args) => fit_tracker::run(&args),
        Command::Results(args) => results::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("isnc: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
