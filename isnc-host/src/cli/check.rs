//! `isnc check <what>`: the core's fixed-size solvers and models against the host's references.
//! One subcommand per check; each prints its `key=value` summary as the last stdout line and
//! exits non-zero when the check fails.

use std::process::ExitCode;

/// Arguments of `isnc check`.
#[derive(Debug, clap::Args)]
pub(super) struct CheckArgs {
    /// Which check to run.
    #[command(subcommand)]
    pub command: CheckCommand,
}

/// The checks.
#[derive(Debug, clap::Subcommand)]
pub(super) enum CheckCommand {
    /// Core allocator vs the reference SDP, both verified exactly.
    Allocation(super::check_allocation::AllocationArgs),
    /// Core navigation vs the Clarabel SOCP reference on random states.
    Navigation(super::check_navigation::NavigationArgs),
    /// The channel-prediction error bound, float and int8, on held-out data.
    Bound(super::check_bound::BoundArgs),
}

/// Runs `isnc check`.
pub(super) fn run(args: &CheckArgs) -> crate::Result<ExitCode> {
    match &args.command {
        CheckCommand::Allocation(a) => super::check_allocation::run(a),
        CheckCommand::Navigation(a) => super::check_navigation::run(a),
        CheckCommand::Bound(a) => super::check_bound::run(a),
    }
}
