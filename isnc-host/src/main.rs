//! The `isnc` command line. Every command prints its summary as the last stdout line in
//! `key=value` form; progress and diagnostics go to stderr.

use clap::{Parser, Subcommand};
use isnc_host::commands;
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

#[derive(Subcommand)]
enum Command {
    /// Track the E-UAV with the EKF against the simulated world; CSV, plots, summary.
    Track(commands::track::TrackArgs),
    /// One slot's allocation problem as data: dump it as JSON, solve a file.
    Slot(commands::slot::SlotArgs),
    /// Train the channel-prediction error-bound DNN, quantize it to int8 and export it to the core.
    Train(commands::train::TrainArgs),
    /// The paper end to end: every simulation figure, the series as CSV and summary.md.
    Reproduce(commands::reproduce::ReproduceArgs),
    /// The claims over a grid of sigma_b^2 x tracker settings x seeds: map.csv and a map figure.
    Calibrate(commands::calibrate::CalibrateArgs),
    /// The closed loop under injected faults: track losses, leakage, errors, panics.
    Stress(commands::stress::StressArgs),
    /// Check the core's solvers and models against the host's references.
    Check(commands::check::CheckArgs),
    /// Fit the tracker's motion model by maximum likelihood on flights disjoint from the evaluation.
    FitTracker(commands::fit_tracker::FitTrackerArgs),
    /// Run the core as Cortex-M4F firmware under QEMU on a recorded track; flash, RAM, stack and
    /// instructions per stage as a Markdown report.
    FirmwareReport(commands::firmware_report::FirmwareReportArgs),
}

// OpenBLAS's own control (Debian's libopenblas-dev, linked by isnc-host/build.rs).
extern "C" {
    fn openblas_set_num_threads(num_threads: std::ffi::c_int);
}

/// Single-threaded BLAS and LAPACK. Clarabel's PSD cones (the reference SDP) call them on
/// 2-24 x 2-24 matrices, where OpenBLAS's worker threads only spin: `isnc check allocation
/// --slots 60 --seed 11` took 161 s user + 38 s system CPU with them and 128 s + 0.8 s without
/// (README, "Campaigns on a cluster"), while the commands already run their independent problems
/// in parallel (rayon). Set at start-up, not by `OPENBLAS_NUM_THREADS`, which OpenBLAS reads
/// when it is loaded, before `main`.
fn single_threaded_blas() {
    // SAFETY: an OpenBLAS entry point without preconditions (it only sets the thread count
    // used by later calls), called before any thread uses BLAS.
    #[allow(unsafe_code)]
    unsafe {
        openblas_set_num_threads(1);
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    single_threaded_blas();
    // SIGINT stops cleanly and says where (isnc_host::interrupt).
    isnc_host::interrupt::install();
    let result = match cli.command {
        Command::Track(args) => commands::track::run(&args),
        Command::Slot(args) => commands::slot::run(&args),
        Command::Train(args) => commands::train::run(&args),
        Command::Reproduce(args) => commands::reproduce::run(&args),
        Command::Calibrate(args) => commands::calibrate::run(&args),
        Command::Stress(args) => commands::stress::run(&args),
        Command::Check(args) => commands::check::run(&args),
        Command::FirmwareReport(args) => commands::firmware_report::run(&args),
        Command::FitTracker(args) => commands::fit_tracker::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("isnc: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
