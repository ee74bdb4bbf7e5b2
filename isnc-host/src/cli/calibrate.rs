//! `isnc calibrate`: the paper's claims over a grid of sigma_b^2 x tracker settings x seeds;
//! `map.csv`, `map.md` and the map figure.

use crate::output::{ensure_dir, remove_stale_temps, shown, write_atomic};
use crate::paper::calibrate;
use crate::paper::runs::{self, Shard, Source};
use crate::sim::closed_loop::Allocator;
use crate::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc calibrate`.
#[derive(Debug, clap::Args)]
pub(super) struct CalibrateArgs {
    /// Base scenario (preset name or `.toml` file); every cell is a variant of it.
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// World-noise seeds per run (S, S+1, ...; the same for every scheme and cell).
    #[arg(long, default_value_t = calibrate::DEFAULT_SEEDS, value_parser = super::reproduce::seeds_in_range)]
    pub seeds: usize,
    /// First seed (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// sigma_b^2 values (dBm), `system.noise_echo_dbm` (default: -99, -95, -90, ..., -50).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub echo_dbm: Option<Vec<f64>>,
    /// Factors on `tracker.process_noise` (default: 1, 0.3, 0.1, 0.03).
    #[arg(long, value_delimiter = ',')]
    pub q_scale: Option<Vec<f64>>,
    /// Tracker models, `tracker.model` (default: cv, and imm when the scenario format has the
    /// key).
    #[arg(long, value_delimiter = ',')]
    pub tracker_model: Option<Vec<String>>,
    /// Allocator of the precoders.
    #[arg(long, value_enum, default_value = "core")]
    pub allocator: Allocator,
    /// Output folder (map.csv, map.md, map.png/svg).
    #[arg(long, default_value = "out/calibrate")]
    pub out: PathBuf,
    /// Cache folder of finished runs, shared by default with `isnc reproduce` (a cell equal to a
    /// preset reuses its runs).
    #[arg(long, default_value = "out/reproduce/cache")]
    pub cache: PathBuf,
    /// Run only share I of N of the runs into the cache (see `isnc reproduce --shard`).
    #[arg(long)]
    pub shard: Option<Shard>,
}

/// Runs `isnc calibrate`.
pub(super) fn run(args: &CalibrateArgs) -> Result<ExitCode> {
    let start = std::time::Instant::now();
    let base = Source::load_with(&args.scenario, &args.set.set)?;
    let calibrate::Map {
        sources,
        cells,
        jobs,
        axes: (n_echo, n_q, n_models),
        seeds,
    } = calibrate::map(
        base,
        &calibrate::Request {
            echo_dbm: args.echo_dbm.clone(),
            q_scales: args.q_scale.clone(),
            models: args.tracker_model.clone(),
            seeds: args.seeds,
            seed: args.seed,
            allocator: args.allocator,
        },
    )?;
    ensure_dir(&args.out)?;
    remove_stale_temps(&args.out);
    crate::interrupt::watch_dir(&args.out);
    let cache = args.cache.clone();
    eprintln!(
        "isnc calibrate: {} cells ({} sigma_b^2 x {} Q scales x {} models) x {} seeds = {} runs, into {}",
        cells.len(),
        n_echo,
        n_q,
        n_models,
        seeds,
        jobs.len(),
        args.out.display()
    );
    let outcome = runs::run_jobs(
        &sources,
        &jobs,
        &cache,
        &runs::RunOptions {
            shard: args.shard,
            keep_slots: false,
            label: "isnc calibrate".into(),
        },
    )?;
    if let Some(sh) = args.shard {
        println!(
            "shard={}/{} jobs={} ran={} loaded={} rejected={} wall_s={:.1}",
            sh.index,
            sh.count,
            outcome.ran + outcome.loaded,
            outcome.ran,
            outcome.loaded,
            outcome.rejected,
            start.elapsed().as_secs_f64()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let results: Vec<runs::RunResult> = outcome.results.into_iter().flatten().collect();
    let judged = calibrate::judge(&results, &sources, &cells);
    write_atomic(
        &args.out.join("map.csv"),
        calibrate::map_csv(&judged, &sources).as_bytes(),
    )?;
    write_atomic(
        &args.out.join("map.md"),
        calibrate::map_markdown(&judged, args.seeds).as_bytes(),
    )?;
    calibrate::map_figure(&judged, &args.out.join("map"))?;
    eprintln!(
        "isnc calibrate: wrote {0}/map.csv, {0}/map.md, {0}/map.png ({1} runs run, {2} from the cache)",
        args.out.display(),
        outcome.ran,
        outcome.loaded
    );
    let best = calibrate::best(&judged);
    println!(
        "cells={} seeds={} runs={} best_cell={} best_claims={} best_claims_1_8={} best_isnc_gs={} best_leakage_rate={} wall_s={:.1}",
        cells.len(),
        args.seeds,
        results.len(),
        best.map_or("none".into(), |b| b.cell.name()),
        best.map_or(0, |b| b.held.0),
        best.map_or(0, |b| b.held.1),
        shown(best.map(|b| b.ratio.mean), |x| format!("{x:.3}")),
        shown(best.map(|b| b.leakage.rate), |x| format!("{x:.3e}")),
        start.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
