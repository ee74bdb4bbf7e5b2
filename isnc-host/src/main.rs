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
    /// Cross-checks of the core against the host references.
    Check(commands::check::CheckArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Track(args) => commands::track::run(&args),
        Command::Slot(args) => commands::slot::run(&args),
        Command::Check(args) => commands::check::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("isnc: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
