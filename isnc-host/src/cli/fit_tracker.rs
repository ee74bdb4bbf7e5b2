//! `isnc fit-tracker`: the E-UAV motion model fitted by maximum likelihood on flights disjoint
//! from every evaluation ([`crate::paper::fit`]); writes `tracker-fit.toml` and `tracker-fit.md`.

use crate::output::{ensure_dir, write_atomic};
use crate::paper::fit::{self, flights, report::FitRecord};
use crate::scenario::Scenario;
use crate::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc fit-tracker`.
#[derive(Debug, clap::Args)]
pub(super) struct FitTrackerArgs {
    /// Base scenario (physics, route rule, the tracker apart from its motion model, and the
    /// model the flights are recorded with): a `.toml` file or a preset.
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Number of flights (each over its own generated GU layout and world seed).
    #[arg(long, default_value_t = fit::DEFAULT_FLIGHTS)]
    pub flights: usize,
    /// Output folder of tracker-fit.toml and tracker-fit.md.
    #[arg(long, default_value = "models")]
    pub out: PathBuf,
}

/// Runs `isnc fit-tracker`.
pub(super) fn run(args: &FitTrackerArgs) -> Result<ExitCode> {
    let start = std::time::Instant::now();
    let sc = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    ensure_dir(&args.out)?;
    eprintln!(
        "isnc fit-tracker: {} flights on scenario {} ({}), recorded with {}",
        args.flights,
        sc.name,
        sc.file.display(),
        fit::report::describe(sc.config.tracker())
    );
    let flights = flights::fly_all(&sc, args.flights)?;
    let (fits, chosen) = fit::fit_all(&sc, &flights, &mut |family, evals, ll| {
        eprintln!(
            "isnc fit-tracker: {}: {evals} evaluations, best ln L {ll:.2}",
            family.name()
        );
    })?;
    let command = format!(
        "isnc fit-tracker --scenario {} --flights {}",
        args.scenario, args.flights
    );
    let record = FitRecord::new(
        command,
        &sc.name,
        sc.config.tracker(),
        &flights,
        &fits,
        chosen,
    )?;
    let toml_path = args.out.join("tracker-fit.toml");
    let md_path = args.out.join("tracker-fit.md");
    write_atomic(&toml_path, record.toml().as_bytes())?;
    write_atomic(&md_path, record.markdown().as_bytes())?;
    eprintln!(
        "isnc fit-tracker: wrote {} and {}",
        toml_path.display(),
        md_path.display()
    );
    let mut line = format!(
        "flights={} echoes={} chosen={}",
        record.flights, record.echoes, record.chosen
    );
    for c in &record.candidates {
        line.push_str(&format!(
            " {0}_loglik={1:.1} {0}_bic={2:.1} {0}_leaks={3}",
            c.name, c.log_likelihood, c.bic, c.leakage_violations
        ));
    }
    println!("{line} wall_s={:.1}", start.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}
