//! `isnc results --from DIR`: `docs/results.md` from the reproduction in DIR
//! ([`crate::paper::results`]).

use crate::output::write_atomic;
use crate::paper::results::Reproduction;
use crate::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc results`.
#[derive(Debug, clap::Args)]
pub(super) struct ResultsArgs {
    /// The output folder of `isnc reproduce` (its summary.md and runs.csv), as the document
    /// should name it.
    #[arg(long, default_value = "out/reproduce")]
    pub from: PathBuf,
    /// Write the document to this file and print a `key=value` line; without it the document
    /// goes to stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `isnc results`.
pub(super) fn run(args: &ResultsArgs) -> Result<ExitCode> {
    let reproduction = Reproduction::load(&args.from)?;
    let md = reproduction.markdown(&args.from.display().to_string());
    match &args.out {
        None => print!("{md}"),
        Some(path) => {
            write_atomic(path, md.as_bytes())?;
            println!(
                "wrote={} scenarios={} runs={} lines={}",
                path.display(),
                reproduction.scenarios.len(),
                reproduction.runs.len(),
                md.lines().count()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
