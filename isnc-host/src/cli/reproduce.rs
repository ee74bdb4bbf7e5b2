//! `isnc reproduce`: every simulation figure of the paper over Monte Carlo seeds, the series as
//! CSV and `summary.md`; `--shard I/N` runs one share of the campaign into the cache only.

use crate::output::{ensure_dir, remove_stale_temps, shown, write_atomic};
use crate::paper::reproduce::{self, leakage};
use crate::paper::runs::{self, RunSet, Setting, Shard, Source};
use crate::paper::stats::Interval;
use crate::sim::closed_loop::Allocator;
use crate::sim::schemes::{Scheme, GS, ISNC, ISNC_SET};
use crate::Result;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc reproduce`.
#[derive(Debug, clap::Args)]
pub(super) struct ReproduceArgs {
    /// Output folder (figures, series/, runs.csv, summary.md).
    #[arg(long, default_value = "out/reproduce")]
    pub out: PathBuf,
    /// Cache folder of finished runs, one file per run (default: <out>/cache). Share it between
    /// shards, or with `isnc calibrate`.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Allocator of the precoders.
    #[arg(long, value_enum, default_value = "core")]
    pub allocator: Allocator,
    /// First world-noise seed (default: each scenario's seed); the seeds are S, S+1, ...
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of world-noise seeds per run (the same for every scheme: paired comparisons).
    #[arg(long, default_value_t = reproduce::DEFAULT_SEEDS, value_parser = seeds_in_range)]
    pub seeds: usize,
    /// Run only share I of N of the runs (0 <= I < N) into the cache, and write nothing else; a
    /// later run without --shard uses every finished run and runs the rest.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// Scenario presets (or `.toml` files) to run; the first one's claims make the summary line.
    #[arg(long, value_delimiter = ',', default_values_t = ["paper".to_string(), "table-literal".to_string(), "ideal-sic".to_string()])]
    pub scenarios: Vec<String>,
    #[command(flatten)]
    pub set: super::SetArgs,
}

use crate::paper::reproduce::MAX_SEEDS;

/// Parses a seed count in 1..=[`MAX_SEEDS`].
pub(super) fn seeds_in_range(s: &str) -> std::result::Result<usize, String> {
    let n: usize = s.parse().map_err(|_| format!("{s:?} is not a count"))?;
    if (1..=MAX_SEEDS).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{n}: between 1 and {MAX_SEEDS}"))
    }
}

/// Runs `isnc reproduce`.
pub(super) fn run(args: &ReproduceArgs) -> Result<ExitCode> {
    let start = std::time::Instant::now();
    let sources: Vec<Source> = args
        .scenarios
        .iter()
        .map(|s| Source::load_with(s, &args.set.set))
        .collect::<Result<_>>()?;
    let campaign = reproduce::campaign(sources, args.allocator, args.seed, args.seeds)?;
    let cache = args.cache.clone().unwrap_or_else(|| args.out.join("cache"));
    ensure_dir(&args.out)?;
    remove_stale_temps(&args.out);
    remove_stale_temps(&args.out.join("series"));
    crate::interrupt::watch_dir(&args.out);
    crate::interrupt::watch_dir(args.out.join("series"));
    eprintln!(
        "isnc reproduce: {} runs ({} scenario(s) x {} seeds, with the margin sweep), allocator {:?}, into {}{}",
        campaign.jobs.len(),
        campaign.scenarios,
        args.seeds,
        args.allocator,
        args.out.display(),
        args.shard
            .map(|s| format!(", shard {}/{}", s.index, s.count))
            .unwrap_or_default()
    );
    let outcome = runs::run_jobs(
        &campaign.sources,
        &campaign.jobs,
        &cache,
        &runs::RunOptions {
            shard: args.shard,
            keep_slots: true,
            label: "isnc reproduce".into(),
        },
    )?;
    let wall_s = start.elapsed().as_secs_f64();
    if let Some(sh) = args.shard {
        eprintln!(
            "isnc reproduce: shard {}/{} done into {}; run without --shard to merge",
            sh.index,
            sh.count,
            cache.display()
        );
        println!(
            "shard={}/{} jobs={} ran={} loaded={} rejected={} wall_s={wall_s:.1}",
            sh.index,
            sh.count,
            outcome.ran + outcome.loaded,
            outcome.ran,
            outcome.loaded,
            outcome.rejected
        );
        return Ok(ExitCode::SUCCESS);
    }
    let results: Vec<runs::RunResult> = outcome.results.into_iter().flatten().collect();
    let out = args.out.display().to_string();
    let _status = crate::interrupt::Status::set(move || {
        format!(
            "while writing the figures, series and summary into {out}; every run is in the \
             cache: run the same command again to write them"
        )
    });
    let mut figures = Vec::new();
    for i in 0..campaign.scenarios {
        figures.extend(reproduce::figures(&results, &campaign, i, &args.out)?);
    }
    reproduce::write_series(&results, &campaign, &args.out)?;
    let md = reproduce::summary_markdown(&results, &campaign, &figures);
    write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    eprintln!(
        "isnc reproduce: wrote {}/summary.md and {} figures ({} runs run, {} from the cache)",
        args.out.display(),
        figures.len(),
        outcome.ran,
        outcome.loaded
    );
    let main = &campaign.sources[0];
    let set = RunSet::of(&results, &main.hash);
    let claims = crate::paper::claims::evaluate(&set);
    let (held, _) = reproduce::held(&claims);
    let mean = |s: &'static Scheme, f: fn(&crate::sim::metrics::RunSummary) -> f64| {
        set.paired(&[Setting::baseline(s, 0.0)], |x| f(x[0]))
            .map(|v| Interval::of(&v).mean)
    };
    let (p, covered) = leakage(set.runs.iter().copied());
    let size = crate::paper::bound_size::BoundSize::of(
        set.seeds(Setting::isnc(0.5, 5, 0.0)).into_values(),
    );
    let nees = reproduce::consistency(&set);
    // ISNC-E (beyond the paper): its leakage per scheduled user-slot and its set's coverage of
    // the true prediction error, over its runs.
    let set_runs = || {
        set.runs
            .iter()
            .copied()
            .filter(|r| r.config.scheme == &ISNC_SET)
    };
    let (set_leak, _) = leakage(set_runs());
    let (judged, held_by_set) = set_runs().fold((0, 0), |(a, b), r| {
        (
            a + r.summary.coverage_slots.0,
            b + r.summary.coverage_slots.1,
        )
    });
    let real = |x: Option<f64>, digits: usize| shown(x, |x| format!("{x:.digits$}"));
    let line: Vec<(&str, String)> = vec![
        ("scenario", main.scenario.name.clone()),
        ("runs", results.len().to_string()),
        ("seeds", campaign.n_seeds.to_string()),
        ("claims_hold", held.to_string()),
        ("isnc_rate", real(mean(&ISNC, |s| s.avg_rate), 4)),
        ("gs_rate", real(mean(&GS, |s| s.avg_rate), 4)),
        ("ellipsoid_rate", real(mean(&ISNC_SET, |s| s.avg_rate), 4)),
        (
            "ellipsoid_leakage_rate",
            shown((set_leak.trials > 0).then_some(set_leak.rate), |x| {
                format!("{x:.3e}")
            }),
        ),
        (
            "ellipsoid_coverage",
            real((judged > 0).then(|| held_by_set as f64 / judged as f64), 5),
        ),
        ("isnc_nmse_lin", real(mean(&ISNC, |s| s.mean_nmse_lin), 4)),
        ("leakage_violations", p.events.to_string()),
        ("leakage_rate", shown(Some(p.rate), |x| format!("{x:.3e}"))),
        (
            "leakage_violations_covered",
            covered.map_or("na".into(), |c| c.to_string()),
        ),
        ("bound_over_error", real(Some(size.all.0), 1)),
        ("nees_straight", real(nees.straight.mean(), 3)),
        ("nees_turn", real(nees.turn.mean(), 3)),
        ("nees_turn_own", real(nees.turn_own.mean(), 3)),
        ("wall_s", format!("{:.1}", start.elapsed().as_secs_f64())),
    ];
    let line: Vec<String> = line.iter().map(|(k, v)| format!("{k}={v}")).collect();
    println!("{}", line.join(" "));
    Ok(ExitCode::SUCCESS)
}
