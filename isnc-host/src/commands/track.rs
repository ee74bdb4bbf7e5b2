//! `isnc track`: the EKF against the simulated world.
use std::process::ExitCode;

/// Arguments of `isnc track`.
#[derive(Debug, clap::Args)]
pub struct TrackArgs {}

/// Runs `isnc track`.
pub fn run(_args: &TrackArgs) -> crate::Result<ExitCode> {
    Ok(ExitCode::SUCCESS)
}
