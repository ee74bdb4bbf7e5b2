//! The paper's Section IV end to end over Monte Carlo seeds: the runs behind every simulation
//! figure, cached one entry per run ([`crate::paper::runs`]), then the figures (means with 95 %
//! intervals), the series as CSV and `summary.md` with the claims table.
//!
//! Runs per scenario and seed: ISNC at L = 1 and L = 5 for lambda in {0.95, 0.5, 0.1, -0.95}
//! (omega = 0); the baselines GS, WNS and SCSS at L = 5, lambda = 0.5; the trade-off sweeps
//! omega in {0, 0.5, 1, 2, 5} at lambda = 0.5 and lambda in {-0.95, -0.5, 0.1, 0.5, 0.95} at
//! omega = 1 (L = 5), with the baselines at omega = 1; the bound-margin sweep ([`MARGINS`] x
//! ISNC lambda in {0.5, 0.95}, L = 5, omega = 0), each margin a variant of the scenario
//! (`[bound] margin`); and the paper's bound as written at the same lambdas (the variant
//! `[bound] input = "paper"`). Every scheme runs on the same seeds (paired comparisons).

use crate::error::Result;
use crate::output::{ensure_dir, write_atomic};
use crate::paper::claims::Claim;
use crate::paper::runs::{self, Job, RunResult, RunSet, Setting, Source};
use crate::paper::stats::{Interval, Proportion, Verdict};
use crate::scenario::Scenario;
use crate::sim::closed_loop::{Allocator, RunConfig};
use crate::sim::consistency::Consistency;
use crate::sim::metrics::SlotMetrics;
use crate::sim::schemes::{Scheme, ISNC};
use isnc_core::bound::BoundInput;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

mod figures;
mod summary;

pub use figures::figures;
pub use summary::{claims_of, held, summary_markdown, write_series};

/// The lambdas of the paper's figures.
pub const LAMBDAS: [f64; 4] = [0.95, 0.5, 0.1, -0.95];
/// omega of the trade-off sweep at lambda = 0.5.
pub const OMEGAS: [f64; 5] = [0.0, 0.5, 1.0, 2.0, 5.0];
/// lambda of the trade-off sweep at omega = 1.
pub const TRADEOFF_LAMBDAS: [f64; 5] = [-0.95, -0.5, 0.1, 0.5, 0.95];
/// The bound margins (`[bound] margin`, factors on the DNN's sigma_h^2) of the coverage
/// trade-off figure.
pub const MARGINS: [f64; 4] = [0.5, 1.0, 2.0, 4.0];
/// The ISNC lambdas (L = 5, omega = 0) run at every margin.
pub const MARGIN_LAMBDAS: [f64; 2] = [0.5, 0.95];
/// Largest number of world-noise seeds of a campaign (`isnc reproduce --seeds`).
pub const MAX_SEEDS: usize = 10_000;
/// Default number of world-noise seeds.
pub const DEFAULT_SEEDS: usize = 20;

/// Every run of the reproduction for one scenario and one seed (the claims' and figures' runs).
pub fn plan(scenario: &str, allocator: Allocator, seed: u64) -> Vec<RunConfig> {
    let cfg = |scheme, chase, look_ahead, omega| RunConfig {
        scenario: scenario.to_string(),
        scheme,
        chase,
        look_ahead,
        omega,
        allocator,
        seed,
        faults: Default::default(),
    };
    let mut runs = Vec::new();
    for l in [1, 5] {
        for lambda in LAMBDAS {
            runs.push(cfg(&ISNC, lambda, l, 0.0));
        }
    }
    for s in Scheme::baselines() {
        runs.push(cfg(s, 0.5, 5, 0.0));
    }
    for omega in OMEGAS {
        runs.push(cfg(&ISNC, 0.5, 5, omega));
    }
    for lambda in TRADEOFF_LAMBDAS {
        runs.push(cfg(&ISNC, lambda, 5, 1.0));
    }
    for s in Scheme::baselines() {
        runs.push(cfg(s, 0.5, 5, 1.0));
    }
    runs.sort_by_key(RunConfig::key);
    runs.dedup_by(|a, b| a.key() == b.key());
    runs
}

/// The seeds of a campaign: `base`, `base + 1`, ..., `n` of them.
pub fn seeds(base: u64, n: usize) -> Vec<u64> {
    (0..n as u64).map(|i| base.wrapping_add(i)).collect()
}

/// The content hash of scenario text (canonical TOML when it parses, else the raw text).
pub fn scenario_hash(text: &str) -> String {
    match toml::from_str::<toml::Value>(text)
        .ok()
        .and_then(|v| toml::to_string(&v).ok())
    {
        Some(c) => runs::content_hash(c.as_bytes()),
        None => runs::content_hash(text.as_bytes()),
    }
}

/// The cache file of `config` for scenario text `scenario_text`.
pub fn cache_path(cache: &Path, config: &RunConfig, scenario_text: &str) -> PathBuf {
    cache.join(format!(
        "{}-s{}-{}.json",
        config.slug(),
        config.seed,
        runs::cache_key(&scenario_hash(scenario_text), config)
    ))
}

/// Runs (or loads from `cache`) every configuration of `scenarios` (matched by name), keeping
/// the slots; the results in the configurations' order.
pub fn run_all(
    scenarios: &[Scenario],
    configs: &[RunConfig],
    cache: &Path,
) -> Result<Vec<RunResult>> {
    let sources: Vec<Source> = scenarios.iter().map(Source::of).collect::<Result<_>>()?;
    runs::check_unique_names(&sources)?;
    let jobs: Vec<Job> = configs
        .iter()
        .map(|c| {
            let source = sources
                .iter()
                .position(|s| s.scenario.name == c.scenario)
                .ok_or_else(|| crate::Error::Argument {
                    name: "scenario",
                    message: format!("no scenario named {}", c.scenario),
                })?;
            Ok(Job {
                source,
                config: c.clone(),
            })
        })
        .collect::<Result<_>>()?;
    let out = runs::run_jobs(
        &sources,
        &jobs,
        cache,
        &runs::RunOptions {
            shard: None,
            keep_slots: true,
            label: "isnc reproduce".into(),
        },
    )?;
    Ok(out.results.into_iter().flatten().collect())
}

/// A campaign: the scenario sources (the requested ones first, then their margin variants) and
/// the jobs.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// Sources: `0..scenarios` are the requested scenarios.
    pub sources: Vec<Source>,
    /// Number of requested scenarios.
    pub scenarios: usize,
    /// Per requested scenario: (margin, source index) of the margin sweep.
    pub margins: Vec<Vec<(f64, usize)>>,
    /// Per requested scenario: the source index of its variant `[bound] input = "paper"`.
    pub paper_input: Vec<usize>,
    /// The runs.
    pub jobs: Vec<Job>,
    /// The seeds (union over the scenarios).
    pub seeds: Vec<u64>,
    /// Seeds per scenario.
    pub n_seeds: usize,
}

/// The campaign of `isnc reproduce`: [`plan`] for every scenario and seed, plus the margin sweep.
/// `base_seed` None: each scenario's own seed.
pub fn campaign(
    scenarios: Vec<Source>,
    allocator: Allocator,
    base_seed: Option<u64>,
    n_seeds: usize,
) -> Result<Campaign> {
    runs::check_unique_names(&scenarios)?;
    let n = scenarios.len();
    let mut sources = scenarios;
    let mut margins = Vec::new();
    let mut paper_input = Vec::new();
    let mut jobs = Vec::new();
    let mut all_seeds = Vec::new();
    for i in 0..n {
        let sd = seeds(base_seed.unwrap_or(sources[i].scenario.seed), n_seeds);
        all_seeds.extend(sd.iter().copied());
        let name = sources[i].scenario.name.clone();
        for &seed in &sd {
            for c in plan(&name, allocator, seed) {
                jobs.push(Job {
                    source: i,
                    config: c,
                });
            }
        }
        let mut ms = Vec::new();
        for m in MARGINS {
            let idx = if (m - sources[i].scenario.mission().bound_margin).abs() < 1e-12 {
                i
            } else {
                let v = sources[i].with_edits(
                    &[("bound.margin", toml::Value::Float(m))],
                    format!("{name} margin={m}"),
                )?;
                sources.push(v);
                sources.len() - 1
            };
            ms.push((m, idx));
            variant_jobs(&mut jobs, i, idx, &name, &sd, allocator);
        }
        margins.push(ms);
        let idx = if sources[i].scenario.mission().bound_input == BoundInput::Paper {
            i
        } else {
            let v = sources[i].with_edits(
                &[("bound.input", toml::Value::String("paper".into()))],
                format!("{name} input=paper"),
            )?;
            sources.push(v);
            sources.len() - 1
        };
        paper_input.push(idx);
        variant_jobs(&mut jobs, i, idx, &name, &sd, allocator);
    }
    all_seeds.sort_unstable();
    all_seeds.dedup();
    Ok(Campaign {
        sources,
        scenarios: n,
        margins,
        paper_input,
        jobs,
        seeds: all_seeds,
        n_seeds,
    })
}

/// The jobs of variant source `idx` of scenario `i` (named `name`): ISNC at [`MARGIN_LAMBDAS`],
/// L = 5, omega = 0 for every seed, but those the scenario itself already runs (`idx == i`).
fn variant_jobs(
    jobs: &mut Vec<Job>,
    i: usize,
    idx: usize,
    name: &str,
    seeds: &[u64],
    allocator: Allocator,
) {
    for &seed in seeds {
        for lambda in MARGIN_LAMBDAS {
            let config = RunConfig {
                scenario: name.to_string(),
                scheme: &ISNC,
                chase: lambda,
                look_ahead: 5,
                omega: 0.0,
                allocator,
                seed,
                faults: Default::default(),
            };
            let dup = idx == i && jobs.iter().any(|j| j.source == i && j.config == config);
            if !dup {
                jobs.push(Job {
                    source: idx,
                    config,
                });
            }
        }
    }
}

/// The tracker's consistency in `set`: the prediction's position NEES over the runs of ISNC at
/// lambda = 0.5, L = 5, omega = 0 (every seed), on the straight legs and after the turns.
pub fn consistency(set: &RunSet<'_>) -> Consistency {
    let runs = set.seeds(Setting::isnc(0.5, 5, 0.0));
    Consistency::of_slots(runs.values().flat_map(|r| &r.slots))
}

/// Leakage of a set of runs: violations per scheduled user-slot (Wilson 95 %) and the violations
/// in slots where the bound covered the true prediction error (None: coverage not recorded).
pub fn leakage<'a>(runs: impl IntoIterator<Item = &'a RunResult>) -> (Proportion, Option<u64>) {
    let (mut v, mut n, mut covered, mut any) = (0u64, 0u64, 0u64, false);
    for r in runs {
        v += r.summary.leakage_violations as u64;
        n += r.summary.scheduled_user_slots as u64;
        if let Some(c) = r.summary.leakage_violations_covered {
            covered += c as u64;
            any = true;
        }
    }
    (Proportion::wilson(v, n), any.then_some(covered))
}

fn interval_of(runs: &BTreeMap<u64, &RunResult>, f: impl Fn(&RunResult) -> f64) -> Interval {
    Interval::of(&runs.values().map(|r| f(r)).collect::<Vec<_>>())
}
