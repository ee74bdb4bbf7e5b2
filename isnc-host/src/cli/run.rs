//! `isnc run`: one closed-loop run (a scheme at lambda, omega, L, a seed) on a scenario; its
//! per-slot CSV (`--csv`, the schema of reproduce's `series/<run>.seeds.csv`), the whole run as
//! JSON on stdout (`--json`), else a `key=value` summary line.

use crate::output::write_atomic;
use crate::paper::runs::Source;
use crate::scenario::Scenario;
use crate::sim::closed_loop::{RunConfig, RunRequest};
use crate::sim::metrics::{slot_rows, summarize, SLOT_COLUMNS};
use crate::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc run`.
#[derive(Debug, clap::Args)]
pub(super) struct RunArgs {
    /// Scenario: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Scheme: isnc, gs, wns, scss or isnc-set (ISNC-E, beyond the paper).
    #[arg(long, default_value = "isnc")]
    pub scheme: String,
    /// lambda of eq. Navigation_Destination, in (-1, 1) (default: the scenario's `chase`).
    #[arg(long, allow_hyphen_values = true)]
    pub chase: Option<f64>,
    /// omega of eq. ProblemFormulation (default: the scenario's).
    #[arg(long)]
    pub omega: Option<f64>,
    /// Navigation look-ahead L (1 ..= 8, default 5).
    #[arg(long)]
    pub look_ahead: Option<usize>,
    /// Seed of the world's noise (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Allocator of the precoders: core or sdp.
    #[arg(long, default_value = "core")]
    pub allocator: String,
    /// Print the run as one JSON document on stdout (its name, configuration, scenario,
    /// summary and every slot; docs/outputs.md) instead of the summary line.
    #[arg(long)]
    pub json: bool,
    /// Write the per-slot CSV here (the columns of reproduce's `series/<run>.seeds.csv`).
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

/// Runs `isnc run`.
pub(super) fn run(args: &RunArgs) -> Result<ExitCode> {
    let start = std::time::Instant::now();
    let sc = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let cfg = RunConfig::request(
        &sc,
        &RunRequest {
            scheme: Some(&args.scheme),
            chase: args.chase,
            omega: args.omega,
            look_ahead: args.look_ahead,
            allocator: Some(&args.allocator),
            seed: args.seed,
        },
    )?;
    let hash = Source::of(&sc)?.hash;
    eprintln!(
        "isnc run: {} (scenario {}, {}, hash {hash}), seed {}",
        cfg.slug(),
        sc.name,
        sc.file.display(),
        cfg.seed
    );
    let slots = crate::run(&sc, &cfg)?;
    let summary = summarize(&slots, sc.params().users);
    if let Some(path) = &args.csv {
        let mut csv = format!(
            "# isnc run: run {} (seed {}) of scenario `{}`, hash {hash} (docs/outputs.md).\n\
             # One row per slot, every real in full (it reads back to the run's f64).\n\
             {SLOT_COLUMNS}\n",
            cfg.slug(),
            cfg.seed,
            sc.name
        );
        slot_rows(&mut csv, cfg.seed, &slots);
        write_atomic(path, csv.as_bytes())?;
        eprintln!("isnc run: wrote {}", path.display());
    }
    if args.json {
        let doc = serde_json::json!({
            "run": cfg.slug(),
            "scenario": { "name": sc.name, "file": sc.file.display().to_string(), "hash": hash },
            "config": cfg,
            "summary": summary,
            "slots": slots,
        });
        println!("{doc}");
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "run={} seed={} slots={} avg_rate={:.6} mean_served={:.4} mean_nmse_lin={:.6} \
         mean_pos_err_m={:.4} leakage_violations={} errors={} wall_s={:.1}",
        cfg.slug(),
        cfg.seed,
        slots.len(),
        summary.avg_rate,
        summary.mean_served,
        summary.mean_nmse_lin,
        summary.mean_pos_err_m,
        summary.leakage_violations,
        summary.errors,
        start.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
