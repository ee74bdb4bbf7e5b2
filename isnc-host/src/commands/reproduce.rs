//! `isnc reproduce`: every simulation figure of the paper, the series as CSV and `summary.md`.

use crate::closed_loop::{Allocator, Scheme};
use crate::output::{ensure_dir, write_atomic};
use crate::reproduce::{self, find};
use crate::scenario::Scenario;
use crate::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Output folder (figures, series/, runs.csv, summary.md; cache/ holds finished runs).
    #[arg(long, default_value = "out/reproduce")]
    pub out: PathBuf,
    /// Allocator of the precoders.
    #[arg(long, value_enum, default_value = "core")]
    pub allocator: Allocator,
    /// Seed of the world's noise (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Scenario presets (or `.toml` files) to run (default: paper and table-literal); the first
    /// one's claims make the summary line.
    #[arg(long, value_delimiter = ',', default_values_t = ["paper".to_string(), "table-literal".to_string()])]
    pub scenarios: Vec<String>,
}

/// Runs `isnc reproduce`.
pub fn run(args: &ReproduceArgs) -> Result<ExitCode> {
    let start = std::time::Instant::now();
    let scenarios: Vec<Scenario> = args
        .scenarios
        .iter()
        .map(|s| {
            if s.ends_with(".toml") {
                Scenario::load(s)
            } else {
                Scenario::preset(s)
            }
        })
        .collect::<Result<_>>()?;
    ensure_dir(&args.out)?;
    let mut configs = Vec::new();
    for sc in &scenarios {
        configs.extend(reproduce::plan(
            &sc.name,
            args.allocator,
            args.seed.unwrap_or(sc.seed),
        ));
    }
    eprintln!(
        "isnc reproduce: {} runs over {} scenario(s), allocator {:?}, into {}",
        configs.len(),
        scenarios.len(),
        args.allocator,
        args.out.display()
    );
    let results = reproduce::run_all(&scenarios, &configs, &args.out.join("cache"))?;
    let mut figures = Vec::new();
    for sc in &scenarios {
        figures.extend(reproduce::figures(&results, sc, &args.out)?);
    }
    reproduce::write_series(&results, &args.out)?;
    let wall_s = start.elapsed().as_secs_f64();
    let md = reproduce::summary_markdown(&results, &scenarios, &figures, wall_s);
    write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    eprintln!(
        "isnc reproduce: wrote {}/summary.md and {} figures",
        args.out.display(),
        figures.len()
    );
    let main = scenarios
        .first()
        .map(|s| s.name.clone())
        .unwrap_or_default();
    let claims = crate::claims::evaluate(&results, &main);
    let held = claims.iter().filter(|c| c.holds == Some(true)).count();
    let get = |s: Scheme| find(&results, &main, s, 0.5, 5, 0.0).map(|r| r.summary.clone());
    let (isnc, gs) = (get(Scheme::Isnc), get(Scheme::Genius));
    let leaks: usize = results
        .iter()
        .filter(|r| r.config.scenario == main)
        .map(|r| r.summary.leakage_violations)
        .sum();
    println!(
        "scenario={main} runs={} claims_hold={held} isnc_rate={:.4} gs_rate={:.4} isnc_nmse_lin={:.4} leakage_violations={leaks} wall_s={wall_s:.1}",
        results.len(),
        isnc.as_ref().map_or(f64::NAN, |s| s.avg_rate),
        gs.as_ref().map_or(f64::NAN, |s| s.avg_rate),
        isnc.as_ref().map_or(f64::NAN, |s| s.mean_nmse_lin),
    );
    Ok(ExitCode::SUCCESS)
}
