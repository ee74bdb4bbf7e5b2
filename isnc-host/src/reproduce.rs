//! The paper's Section IV end to end over Monte Carlo seeds: the runs behind every simulation
//! figure, cached one entry per run ([`crate::runs`]), then the figures (means with 95 %
//! intervals), the series as CSV and `summary.md` with the claims table.
//!
//! Runs per scenario and seed: ISNC at L = 1 and L = 5 for lambda in {0.95, 0.5, 0.1, -0.95}
//! (omega = 0); the baselines GS, WNS and SCSS at L = 5, lambda = 0.5; the trade-off sweeps
//! omega in {0, 0.5, 1, 2, 5} at lambda = 0.5 and lambda in {-0.95, -0.5, 0.1, 0.5, 0.95} at
//! omega = 1 (L = 5), with the baselines at omega = 1; and the bound-margin sweep
//! ([`MARGINS`] x ISNC lambda in {0.5, 0.95}, L = 5, omega = 0), each margin a variant of the
//! scenario (`[bound] margin`). Every scheme runs on the same seeds (paired comparisons).

use crate::claims::Claim;
use crate::closed_loop::{Allocator, RunConfig, Scheme};
use crate::error::Result;
use crate::figure::{Figure, Legend, Marker, Points, Series, Style, PALETTE};
use crate::metrics::SlotMetrics;
use crate::output::{ensure_dir, write_atomic};
use crate::runs::{self, Job, RunResult, RunSet, Setting, Source};
use crate::scenario::Scenario;
use crate::stats::{Interval, Proportion, Verdict};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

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
            runs.push(cfg(Scheme::Isnc, lambda, l, 0.0));
        }
    }
    for s in [Scheme::Genius, Scheme::WithoutNavigation, Scheme::Separated] {
        runs.push(cfg(s, 0.5, 5, 0.0));
    }
    for omega in OMEGAS {
        runs.push(cfg(Scheme::Isnc, 0.5, 5, omega));
    }
    for lambda in TRADEOFF_LAMBDAS {
        runs.push(cfg(Scheme::Isnc, lambda, 5, 1.0));
    }
    for s in [Scheme::Genius, Scheme::WithoutNavigation, Scheme::Separated] {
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
        runs::safe_name(&config.slug()),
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
    let sources: Vec<Source> = scenarios
        .iter()
        .map(|s| {
            let text =
                std::fs::read_to_string(&s.file).map_err(|e| crate::Error::io(&s.file, e))?;
            Source::from_text(&text, &s.file)
        })
        .collect::<Result<_>>()?;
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
            let idx = if (m - sources[i].scenario.bound_margin).abs() < 1e-12 {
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
            for &seed in &sd {
                for lambda in MARGIN_LAMBDAS {
                    let config = RunConfig {
                        scenario: name.clone(),
                        scheme: Scheme::Isnc,
                        chase: lambda,
                        look_ahead: 5,
                        omega: 0.0,
                        allocator,
                        seed,
                        faults: Default::default(),
                    };
                    let dup = idx == i
                        && jobs
                            .iter()
                            .any(|j: &Job| j.source == i && j.config == config);
                    if !dup {
                        jobs.push(Job {
                            source: idx,
                            config,
                        });
                    }
                }
            }
        }
        margins.push(ms);
    }
    all_seeds.sort_unstable();
    all_seeds.dedup();
    Ok(Campaign {
        sources,
        scenarios: n,
        margins,
        jobs,
        seeds: all_seeds,
        n_seeds,
    })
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

fn xy(slots: &[SlotMetrics], f: impl Fn(&SlotMetrics) -> (f64, f64)) -> Vec<(f64, f64)> {
    slots.iter().map(f).collect()
}

/// Per-slot mean and 95 % interval over seeds of `f` (slots where every seed is finite).
fn per_slot_band(
    runs: &BTreeMap<u64, &RunResult>,
    f: impl Fn(&SlotMetrics) -> f64,
) -> (Points, Points) {
    let n = runs.values().map(|r| r.slots.len()).min().unwrap_or(0);
    let (mut pts, mut bars) = (Vec::new(), Vec::new());
    for i in 0..n {
        let v: Vec<f64> = runs.values().map(|r| f(&r.slots[i])).collect();
        if v.iter().all(|x| x.is_finite()) {
            let iv = Interval::of(&v);
            let slot = runs.values().next().map_or(i + 1, |r| r.slots[i].n);
            pts.push((slot as f64, iv.mean));
            bars.push(if iv.n > 1 {
                (iv.lo, iv.hi)
            } else {
                (iv.mean, iv.mean)
            });
        }
    }
    (pts, bars)
}

fn interval_of(runs: &BTreeMap<u64, &RunResult>, f: impl Fn(&RunResult) -> f64) -> Interval {
    Interval::of(&runs.values().map(|r| f(r)).collect::<Vec<_>>())
}

fn bar(iv: &Interval) -> (f64, f64) {
    if iv.n > 1 {
        (iv.lo, iv.hi)
    } else {
        (iv.mean, iv.mean)
    }
}

/// Adds the trajectory decorations: start (square) and end (cross) markers of a path.
fn ends(fig: Figure, label: &str, path: &[(f64, f64)], color: plotters::style::RGBColor) -> Figure {
    match (path.first(), path.last()) {
        (Some(a), Some(b)) => fig
            .with(
                Series::new(format!("{label} start"), vec![*a], Style::Points)
                    .marker(Marker::Square)
                    .color(color),
            )
            .with(
                Series::new(format!("{label} end"), vec![*b], Style::Points)
                    .marker(Marker::Cross)
                    .color(color),
            ),
        _ => fig,
    }
}

const TRUTH: plotters::style::RGBColor = plotters::style::RGBColor(0, 0, 0);
const GU: plotters::style::RGBColor = plotters::style::RGBColor(90, 90, 90);

/// Writes every figure of Section IV for scenario `index` of the campaign into `dir` (PNG and
/// SVG); returns the stems.
pub fn figures(
    results: &[RunResult],
    campaign: &Campaign,
    index: usize,
    dir: &Path,
) -> Result<Vec<String>> {
    let src = &campaign.sources[index];
    let sc = &src.scenario;
    let set = RunSet::of(results, &src.hash);
    let name = runs::safe_name(&sc.name);
    let title_name = &sc.name;
    let n_seeds = set.seed_list().len();
    let first_seed = set.seed_list().first().copied().unwrap_or(0);
    let users: Vec<(f64, f64)> = sc.users[..sc.params.users]
        .iter()
        .map(|u| (u.x, u.y))
        .collect();
    let gus = || {
        Series::new("GUs", users.clone(), Style::Points)
            .marker(Marker::Triangle)
            .color(GU)
    };
    let boxed = |mut f: Figure| {
        f.x_range = Some((sc.params.q_min.x, sc.params.q_max.x));
        f.y_range = Some((sc.params.q_min.y, sc.params.q_max.y));
        f
    };
    let mut written = Vec::new();
    let mut save = |f: Figure, stem: &str| -> Result<()> {
        f.save(&dir.join(stem))?;
        written.push(stem.to_string());
        Ok(())
    };
    let isnc = Setting::isnc;
    // Trajectories for L = 1 and 5 at lambda = 0.95 (first seed; invalid slots marked).
    for l in [1, 5] {
        if let Some(r) = set.first(isnc(0.95, l, 0.0)) {
            let invalid: Vec<(f64, f64)> = r
                .slots
                .iter()
                .filter(|s| !s.nav_feasible)
                .map(|s| (s.q_b[0], s.q_b[1]))
                .collect();
            let iuav = xy(&r.slots, |s| (s.q_b[0], s.q_b[1]));
            let truth = xy(&r.slots, |s| (s.q_e[0], s.q_e[1]));
            let f = Figure::new(
                format!("Trajectories, L = {l}, lambda = 0.95 ({title_name}, seed {first_seed})"),
                "x (m)",
                "y (m)",
            )
            .with(Series::new("I-UAV", iuav.clone(), Style::Line).color(PALETTE[0]))
            .with(
                Series::new(
                    "E-UAV estimate",
                    xy(&r.slots, |s| (s.q_e_hat[0], s.q_e_hat[1])),
                    Style::Dashed,
                )
                .width(3)
                .color(PALETTE[3]),
            )
            .with(
                Series::new("E-UAV truth", truth.clone(), Style::Line)
                    .width(1)
                    .color(TRUTH),
            )
            .with(gus())
            .with(
                Series::new(
                    format!("invalid slots ({})", invalid.len()),
                    invalid,
                    Style::Points,
                )
                .color(PALETTE[1]),
            );
            let f = ends(f, "I-UAV", &iuav, PALETTE[0]);
            let f = ends(f, "E-UAV", &truth, TRUTH);
            save(boxed(f), &format!("{name}-trajectory-L{l}"))?;
        }
    }
    // Trajectories and estimates for the lambdas (L = 5, first seed).
    let mut traj = Figure::new(
        format!("I-UAV trajectory for different lambda, L = 5 ({title_name}, seed {first_seed})"),
        "x (m)",
        "y (m)",
    );
    let mut est = Figure::new(
        format!("E-UAV estimate for different lambda, L = 5 ({title_name}, seed {first_seed})"),
        "x (m)",
        "y (m)",
    );
    for (i, l) in LAMBDAS.iter().enumerate() {
        if let Some(r) = set.first(isnc(*l, 5, 0.0)) {
            let path = xy(&r.slots, |s| (s.q_b[0], s.q_b[1]));
            traj = traj.with(
                Series::new(format!("lambda = {l}"), path.clone(), Style::Line).color(PALETTE[i]),
            );
            if i == 0 {
                traj = ends(traj, "I-UAV", &path[..1], TRUTH);
            }
            est = est.with(
                Series::new(
                    format!("estimate, lambda = {l}"),
                    xy(&r.slots, |s| (s.q_e_hat[0], s.q_e_hat[1])),
                    Style::Dashed,
                )
                .color(PALETTE[i]),
            );
        }
    }
    if let Some(r) = set.first(isnc(0.5, 5, 0.0)) {
        let truth = xy(&r.slots, |s| (s.q_e[0], s.q_e[1]));
        est = est.with(
            Series::new("E-UAV truth", truth.clone(), Style::Line)
                .width(1)
                .color(TRUTH),
        );
        est = ends(est, "E-UAV", &truth, TRUTH);
    }
    save(
        boxed(traj.with(gus())),
        &format!("{name}-trajectory-lambda"),
    )?;
    save(boxed(est.with(gus())), &format!("{name}-estimate-lambda"))?;
    // NMSE, error, CCDF and rate for L and lambda: means over the seeds with 95 % bands.
    let seeds_note = format!("mean of {n_seeds} seeds, 95 % band");
    let per_slot = |title: &str,
                    y: &str,
                    f: &dyn Fn(&SlotMetrics) -> f64,
                    runs: &[(String, Setting, usize, Style)]| {
        let mut fig = Figure::new(format!("{title} ({title_name}; {seeds_note})"), "slot n", y);
        for (label, s, color, style) in runs {
            let (pts, bars) = per_slot_band(&set.seeds(*s), |m| f(m).log10());
            fig = fig.with(
                Series::new(label.clone(), pts, *style)
                    .color(PALETTE[*color])
                    .y_bars(bars),
            );
        }
        fig
    };
    let ccdf = |title: &str, runs: &[(String, Setting, usize, Style)]| {
        let mut fig = Figure::new(
            format!("{title} ({title_name}; {seeds_note})"),
            "m (users)",
            "F(m) = P(securely served > m)",
        );
        for (label, s, color, style) in runs {
            let by_seed = set.seeds(*s);
            let k = by_seed
                .values()
                .map(|r| r.summary.ccdf.len())
                .min()
                .unwrap_or(0);
            let (mut pts, mut bars) = (Vec::new(), Vec::new());
            for m in 0..k {
                let iv = interval_of(&by_seed, |r| r.summary.ccdf[m]);
                pts.push((m as f64, iv.mean));
                bars.push(bar(&iv));
            }
            fig = fig.with(
                Series::new(label.clone(), pts, *style)
                    .color(PALETTE[*color])
                    .y_bars(bars),
            );
        }
        fig.y_range = Some((0.0, 1.05));
        fig
    };
    let lam_runs: Vec<(String, Setting, usize, Style)> = [5, 1]
        .iter()
        .flat_map(|&l| LAMBDAS.iter().enumerate().map(move |(i, &lam)| (l, i, lam)))
        .map(|(l, i, lam)| {
            (
                format!("L = {l}, lambda = {lam}"),
                isnc(lam, l, 0.0),
                if l == 5 { i } else { i + 4 },
                if l == 5 { Style::Line } else { Style::Dashed },
            )
        })
        .filter(|(_, s, _, _)| !set.seeds(*s).is_empty())
        .collect();
    save(
        per_slot(
            "Tracking NMSE",
            "log10 NMSE = log10(Tr C_e / MSE_max)",
            &|s| s.nmse_lin,
            &lam_runs,
        ),
        &format!("{name}-nmse-lambda"),
    )?;
    save(
        per_slot(
            "Estimation error",
            "log10 |alpha_e - alpha_hat|^2 / MSE_max",
            &|s| s.est_err_lin,
            &lam_runs,
        ),
        &format!("{name}-error-lambda"),
    )?;
    save(
        ccdf("CCDF of securely served users", &lam_runs),
        &format!("{name}-ccdf-lambda"),
    )?;
    let mut rate = Figure::new(
        format!("Average data rate per user ({title_name}; {seeds_note})"),
        "lambda",
        "average rate per user (bit/s/Hz)",
    );
    for (i, l) in [1, 5].iter().enumerate() {
        let (mut pts, mut bars) = (Vec::new(), Vec::new());
        for lam in LAMBDAS {
            let by_seed = set.seeds(isnc(lam, *l, 0.0));
            if !by_seed.is_empty() {
                let iv = interval_of(&by_seed, |r| r.summary.avg_rate);
                pts.push((lam, iv.mean));
                bars.push(bar(&iv));
            }
        }
        pts.reverse();
        bars.reverse();
        rate = rate.with(
            Series::new(format!("L = {l}"), pts, Style::LinePoints)
                .color(PALETTE[i])
                .y_bars(bars),
        );
    }
    rate.legend = Legend::LowerMiddle;
    save(rate, &format!("{name}-rate-lambda"))?;
    // Baselines (L = 5, lambda = 0.5).
    let schemes = [
        Scheme::Isnc,
        Scheme::Genius,
        Scheme::WithoutNavigation,
        Scheme::Separated,
    ];
    let base: Vec<(String, Setting, usize, Style)> = schemes
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            (
                s.label().to_string(),
                Setting::baseline(s, 0.0),
                i,
                Style::Line,
            )
        })
        .filter(|(_, s, _, _)| !set.seeds(*s).is_empty())
        .collect();
    let mut traj = Figure::new(
        format!(
            "Trajectories of the schemes, L = 5, lambda = 0.5 ({title_name}, seed {first_seed})"
        ),
        "x (m)",
        "y (m)",
    );
    let mut truth = Vec::new();
    for (label, s, color, _) in &base {
        if let Some(r) = set.first(*s) {
            traj = traj.with(
                Series::new(
                    format!("I-UAV {label}"),
                    xy(&r.slots, |s| (s.q_b[0], s.q_b[1])),
                    Style::Line,
                )
                .color(PALETTE[*color]),
            );
            if truth.is_empty() {
                truth = xy(&r.slots, |s| (s.q_e[0], s.q_e[1]));
            }
        }
    }
    traj = traj.with(
        Series::new("E-UAV truth", truth.clone(), Style::Dashed)
            .width(1)
            .color(TRUTH),
    );
    traj = ends(traj, "E-UAV", &truth, TRUTH);
    save(
        boxed(traj.with(gus())),
        &format!("{name}-trajectory-schemes"),
    )?;
    let sensing: Vec<(String, Setting, usize, Style)> = base
        .iter()
        .filter(|(l, _, _, _)| l != "GS")
        .cloned()
        .collect();
    save(
        per_slot(
            "Tracking NMSE of the schemes (GS is 0)",
            "log10 NMSE = log10(Tr C_e / MSE_max)",
            &|s| s.nmse_lin,
            &sensing,
        ),
        &format!("{name}-nmse-schemes"),
    )?;
    save(
        per_slot(
            "Estimation error of the schemes (GS is 0)",
            "log10 |alpha_e - alpha_hat|^2 / MSE_max",
            &|s| s.est_err_lin,
            &sensing,
        ),
        &format!("{name}-error-schemes"),
    )?;
    save(
        ccdf("CCDF of securely served users, schemes", &base),
        &format!("{name}-ccdf-schemes"),
    )?;
    let mut rate = Figure::new(
        format!("Average data rate per user, schemes ({title_name}; {seeds_note})"),
        "scheme (0 ISNC, 1 GS, 2 WNS, 3 SCSS)",
        "average rate per user (bit/s/Hz)",
    );
    for (i, (label, s, color, _)) in base.iter().enumerate() {
        let iv = interval_of(&set.seeds(*s), |r| r.summary.avg_rate);
        rate = rate.with(
            Series::new(label.clone(), vec![(i as f64, iv.mean)], Style::Points)
                .color(PALETTE[*color])
                .y_bars(vec![bar(&iv)])
                .labels(vec![format!("{label} {}", iv.show(2))]),
        );
    }
    rate.x_range = Some((-0.5, base.len() as f64 - 0.5));
    save(rate, &format!("{name}-rate-schemes"))?;
    // Trade-off: average NMSE vs average rate, with both intervals, swept points labelled.
    let point = |s: Setting| {
        let by_seed = set.seeds(s);
        (!by_seed.is_empty()).then(|| {
            (
                interval_of(&by_seed, |r| r.summary.mean_nmse_lin),
                interval_of(&by_seed, |r| r.summary.avg_rate),
            )
        })
    };
    let sweep = |name: String, settings: Vec<(String, Setting)>, color: usize, style: Style| {
        let (mut pts, mut xb, mut yb, mut labels) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (label, s) in settings {
            if let Some((x, y)) = point(s) {
                pts.push((x.mean, y.mean));
                xb.push(bar(&x));
                yb.push(bar(&y));
                labels.push(label);
            }
        }
        Series::new(name, pts, style)
            .color(PALETTE[color])
            .x_bars(xb)
            .y_bars(yb)
            .labels(labels)
    };
    let mut trade = Figure::new(
        format!("Sensing-communication trade-off ({title_name}; {seeds_note} as bars)"),
        "average tracking NMSE (linear)",
        "average rate per user (bit/s/Hz)",
    )
    .with(sweep(
        "ISNC, lambda = 0.5, omega = 0 .. 5".into(),
        OMEGAS
            .iter()
            .map(|&o| (format!("w={o}"), isnc(0.5, 5, o)))
            .collect(),
        0,
        Style::LinePoints,
    ))
    .with(sweep(
        "ISNC, omega = 1, lambda = -0.95 .. 0.95".into(),
        TRADEOFF_LAMBDAS
            .iter()
            .map(|&l| (format!("l={l}"), isnc(l, 5, 1.0)))
            .collect(),
        1,
        Style::LinePoints,
    ));
    for (i, s) in [Scheme::Genius, Scheme::WithoutNavigation, Scheme::Separated]
        .iter()
        .enumerate()
    {
        trade = trade.with(
            sweep(
                if *s == Scheme::Separated {
                    "SCSS (omega is 0 by design)".to_string()
                } else {
                    format!("{} (omega = 0, 1)", s.label())
                },
                [0.0, 1.0]
                    .iter()
                    .map(|&o| (format!("{} w={o}", s.label()), Setting::baseline(*s, o)))
                    .filter(|(_, st)| !(st.scheme == Scheme::Separated && st.omega != 0.0))
                    .collect(),
                i + 2,
                Style::Points,
            )
            .marker([Marker::Square, Marker::Triangle, Marker::Circle][i]),
        );
    }
    trade.legend = Legend::LowerRight;
    save(trade, &format!("{name}-tradeoff"))?;
    // Coverage trade-off: leakage rate vs securely served users over the bound margins.
    let mut cov = Figure::new(
        format!("Bound margin: leakage vs service, ISNC L = 5, omega = 0 ({title_name}; {n_seeds} seeds)"),
        "securely served users per slot (mean, 95 % interval)",
        "leakage violations per scheduled user-slot (Wilson 95 %)",
    );
    for (i, lam) in MARGIN_LAMBDAS.iter().enumerate() {
        let (mut pts, mut xb, mut yb, mut labels) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (m, idx) in campaign.margins.get(index).into_iter().flatten() {
            let mset = RunSet::of(results, &campaign.sources[*idx].hash);
            let by_seed = mset.seeds(isnc(*lam, 5, 0.0));
            if by_seed.is_empty() {
                continue;
            }
            let served = interval_of(&by_seed, |r| r.summary.mean_served);
            let (p, _) = leakage(by_seed.values().copied());
            pts.push((served.mean, p.rate));
            xb.push(bar(&served));
            yb.push((p.lo, p.hi));
            labels.push(format!("margin {m}"));
        }
        cov = cov.with(
            Series::new(format!("lambda = {lam}"), pts, Style::LinePoints)
                .color(PALETTE[i])
                .x_bars(xb)
                .y_bars(yb)
                .labels(labels),
        );
    }
    cov.legend = Legend::UpperLeft;
    save(cov, &format!("{name}-margin"))?;
    Ok(written)
}

/// The per-slot series (`series/<scenario>-<run>.csv`: means over the seeds, and the first
/// seed's positions) and one row per run and seed (`runs.csv`).
pub fn write_series(results: &[RunResult], campaign: &Campaign, dir: &Path) -> Result<()> {
    let series = dir.join("series");
    ensure_dir(&series)?;
    let mut rows = String::from(
        "scenario,variant,run,seed,scheme,lambda,L,omega,allocator,mean_nmse_lin,mean_est_err_lin,mean_pos_err_m,avg_rate,rate_per_served,mean_served,scheduled_user_slots,leakage_violations,leakage_violations_covered,invalid_nav_slots,errors,alloc_us_median,wall_s\n",
    );
    for src in &campaign.sources {
        let set = RunSet::of(results, &src.hash);
        let mut by_setting: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
        for r in &set.runs {
            by_setting.entry(r.config.slug()).or_default().push(r);
        }
        for (slug, mut rs) in by_setting {
            rs.sort_by_key(|r| r.config.seed);
            for r in &rs {
                let (c, s) = (&r.config, &r.summary);
                let _ = writeln!(
                    rows,
                    "{},{},{},{},{},{},{},{},{:?},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{},{},{},{},{},{:.1},{:.3}",
                    c.scenario,
                    src.label.replace(',', ";"),
                    slug,
                    c.seed,
                    c.scheme.label(),
                    c.chase,
                    c.look_ahead,
                    c.omega,
                    c.allocator,
                    s.mean_nmse_lin,
                    s.mean_est_err_lin,
                    s.mean_pos_err_m,
                    s.avg_rate,
                    s.rate_per_served(),
                    s.mean_served,
                    s.scheduled_user_slots,
                    s.leakage_violations,
                    s.leakage_violations_covered.map_or(String::new(), |v| v.to_string()),
                    s.invalid_nav_slots.len(),
                    s.errors,
                    s.alloc_us_median,
                    r.wall_s
                );
            }
            // Per-slot means over seeds; positions of the first seed.
            let first = rs[0];
            let n = rs.iter().map(|r| r.slots.len()).min().unwrap_or(0);
            let mut csv = format!(
                "# {} seeds ({}..{}); positions of seed {}\nn,qb_x,qb_y,qb_z,qe_x,qe_y,qe_z,qe_hat_x,qe_hat_y,qe_hat_z,nmse_lin_mean,est_err_lin_mean,scheduled_mean,served_mean,rate_sum_mean,leakage_violations_total,nav_infeasible_seeds\n",
                rs.len(),
                rs[0].config.seed,
                rs[rs.len() - 1].config.seed,
                first.config.seed
            );
            for i in 0..n {
                let m = &first.slots[i];
                let _ = write!(csv, "{}", m.n);
                for v in m.q_b.iter().chain(&m.q_e).chain(&m.q_e_hat) {
                    let _ = write!(csv, ",{v:.4}");
                }
                let k = rs.len() as f64;
                let mean = |f: &dyn Fn(&SlotMetrics) -> f64| {
                    rs.iter().map(|r| f(&r.slots[i])).sum::<f64>() / k
                };
                let _ = writeln!(
                    csv,
                    ",{:.6e},{:.6e},{:.4},{:.4},{:.4},{},{}",
                    mean(&|s| s.nmse_lin),
                    mean(&|s| s.est_err_lin),
                    mean(&|s| s.scheduled as f64),
                    mean(&|s| s.served as f64),
                    mean(&|s| s.rate_sum),
                    rs.iter()
                        .map(|r| r.slots[i].leakage_violations)
                        .sum::<usize>(),
                    rs.iter().filter(|r| !r.slots[i].nav_feasible).count()
                );
            }
            let variant = if src.label == src.scenario.name {
                String::new()
            } else {
                format!("-{}", runs::safe_name(&src.label.replace(' ', "-")))
            };
            write_atomic(
                &series.join(format!("{}{variant}.csv", runs::safe_name(&slug))),
                csv.as_bytes(),
            )?;
        }
    }
    write_atomic(&dir.join("runs.csv"), rows.as_bytes())
}

/// The claims of scenario `index` of the campaign.
pub fn claims_of(results: &[RunResult], campaign: &Campaign, index: usize) -> Vec<Claim> {
    crate::claims::evaluate(&RunSet::of(results, &campaign.sources[index].hash))
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

/// `summary.md`: per scenario the claims table (the paper's sentence, the test, mean +/- 95 %
/// interval, verdict), the claims' parts, claim 9's two readings, leakage as a rate; then the
/// runs. Deterministic: a function of the results only (no times), so a sharded campaign and an
/// unsharded one write the same file.
pub fn summary_markdown(results: &[RunResult], campaign: &Campaign, figures: &[String]) -> String {
    let mut md = String::from("# isnc reproduce: the paper's Section IV, measured over seeds\n\n");
    let _ = writeln!(
        md,
        "{} runs, {} world-noise seeds per run ({}), the same seeds for every scheme (paired). \
         Numbers are mean ± half width of the two-sided 95 % Student-t interval over the seeds; a comparison of runs \
         is judged on the per-seed paired differences. Verdict: **holds** when the claim's inequality holds with 95 % \
         confidence (the whole interval on the claim's side), **not significant** when only the mean agrees, \
         **does not hold** otherwise; a claim of several inequalities takes its worst part's verdict. \
         Leakage is a rate: violations per scheduled user-slot with the Wilson 95 % interval (pooled over the seeds and runs \
         named; violations cluster in time, at the E-UAV's turns, so the pooled interval is optimistic). None of the claims' \
         thresholds is tuned.\n",
        results.len(),
        campaign.n_seeds,
        match (campaign.seeds.first(), campaign.seeds.last()) {
            (Some(a), Some(b)) => format!("{a}..={b}"),
            _ => "none".into(),
        }
    );
    for i in 0..campaign.scenarios {
        let src = &campaign.sources[i];
        let set = RunSet::of(results, &src.hash);
        let claims = crate::claims::evaluate(&set);
        let held = claims.iter().filter(|c| c.holds()).count();
        let held8 = claims.iter().filter(|c| c.holds() && c.id <= 8).count();
        let _ = writeln!(
            md,
            "## Scenario `{}`: {held} of {} claims hold with 95 % confidence ({held8} of claims 1-8)\n",
            src.scenario.name,
            claims.len()
        );
        let _ = writeln!(
            md,
            "Scenario hash `{}`; sigma_b^2 = {:.1} dBm; Q = diag({}); bound margin {}; {} seeds.\n",
            src.hash,
            10.0 * (src.scenario.params.noise_echo * 1e3).log10(),
            src.scenario
                .tracker
                .process_noise
                .iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(", "),
            src.scenario.bound_margin,
            set.seed_list().len()
        );
        md.push_str(
            "| # | the paper (Section) | test | measured | verdict |\n|---|---|---|---|---|\n",
        );
        for c in &claims {
            let _ = writeln!(
                md,
                "| {} | {} ({}) | {} | {} | **{}** |",
                c.id,
                md_escape(c.quote),
                c.section,
                md_escape(c.test),
                md_escape(&c.measured),
                c.verdict.label()
            );
        }
        md.push_str("\n<details><summary>Every inequality</summary>\n\n| # | inequality | mean ± 95 % | asserted | verdict |\n|---|---|---|---|---|\n");
        for c in &claims {
            for p in &c.parts {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} |",
                    c.id,
                    md_escape(&p.label),
                    p.shown,
                    p.relation,
                    p.verdict.label()
                );
            }
        }
        md.push_str("\n</details>\n\n");
        // Claim 9's two readings.
        let i0 = Setting::baseline(Scheme::Isnc, 0.0);
        let g0 = Setting::baseline(Scheme::Genius, 0.0);
        let show = |s: Setting, f: fn(&crate::metrics::RunSummary) -> f64| {
            set.paired(&[s], |x| f(x[0]))
                .map(|v| Interval::of(&v).show(3))
                .unwrap_or_else(|| "-".into())
        };
        let _ = writeln!(
            md,
            "**Claim 9, two readings of \"average data rate\"** (lambda = 0.5, omega = 0, L = 5): \
             (a) per-user average over the K = {} users (the rate figures): ISNC {}, GS {} bit/s/Hz; \
             (b) average rate per served user-slot: ISNC {}, GS {} bit/s/Hz. \
             The claim is judged on (a): the sentence reads its numbers off the trade-off figure, whose rate axis is (a), and (a) \
             is the quantity of claims 4-8. The paper's 4.95 contradicts its own F(9) = 0 under (a) (at most 9 users at R_min: \
             at most 4.5), and under (b) a value below R_min = 5 is impossible by the definition of securely served, \
             so only the ratio to GS and the NMSE are tested.\n",
            src.scenario.params.users,
            show(i0, |s| s.avg_rate),
            show(g0, |s| s.avg_rate),
            show(i0, |s| s.rate_per_served()),
            show(g0, |s| s.rate_per_served()),
        );
        // Leakage as a rate.
        md.push_str("### Leakage against the true wiretap channel\n\n");
        let base_runs: Vec<&RunResult> = set.runs.clone();
        let (all, covered) = leakage(base_runs.iter().copied());
        let _ = writeln!(
            md,
            "All runs of the scenario: {} violations per scheduled user-slot; in slots where the bound covered the true \
             prediction error (allocator defects, must be 0): {}.\n",
            all.show(),
            covered.map_or("not recorded (the closed loop does not fill `bound_covered` yet)".into(), |c| c.to_string())
        );
        md.push_str("| scheme | violations / scheduled user-slots (Wilson 95 %) | where the bound covered |\n|---|---|---|\n");
        for s in [
            Scheme::Isnc,
            Scheme::Genius,
            Scheme::WithoutNavigation,
            Scheme::Separated,
        ] {
            let (p, c) = leakage(base_runs.iter().copied().filter(|r| r.config.scheme == s));
            let _ = writeln!(
                md,
                "| {} | {} | {} |",
                s.label(),
                p.show(),
                c.map_or("-".into(), |c| c.to_string())
            );
        }
        md.push_str("\n**Bound margin** (ISNC, L = 5, omega = 0; `[bound] margin` on the DNN's sigma_h^2):\n\n| margin | lambda | served users | rate | leakage rate (Wilson 95 %) | where covered |\n|---|---|---|---|---|---|\n");
        for (m, idx) in campaign.margins.get(i).into_iter().flatten() {
            let mset = RunSet::of(results, &campaign.sources[*idx].hash);
            for lam in MARGIN_LAMBDAS {
                let by_seed = mset.seeds(Setting::isnc(lam, 5, 0.0));
                if by_seed.is_empty() {
                    continue;
                }
                let (p, c) = leakage(by_seed.values().copied());
                let _ = writeln!(
                    md,
                    "| {m} | {lam} | {} | {} | {} | {} |",
                    interval_of(&by_seed, |r| r.summary.mean_served).show(2),
                    interval_of(&by_seed, |r| r.summary.avg_rate).show(3),
                    p.show(),
                    c.map_or("-".into(), |c| c.to_string())
                );
            }
        }
        md.push('\n');
        // Runs of the scenario.
        md.push_str("### Runs (mean ± 95 % over the seeds)\n\n| run | NMSE (lin) | est. error (lin) | pos. error (m) | rate (bit/s/Hz) | served | leakage rate (Wilson 95 %) | invalid nav (per run) | errors |\n|---|---|---|---|---|---|---|---|---|\n");
        let mut settings: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
        for r in &set.runs {
            settings.entry(r.config.slug()).or_default().push(r);
        }
        for (slug, rs) in &settings {
            let by_seed: BTreeMap<u64, &RunResult> =
                rs.iter().map(|r| (r.config.seed, *r)).collect();
            let (p, _) = leakage(rs.iter().copied());
            let _ = writeln!(
                md,
                "| {slug} | {} | {} | {} | {} | {} | {} | {} | {} |",
                interval_of(&by_seed, |r| r.summary.mean_nmse_lin).show(4),
                interval_of(&by_seed, |r| r.summary.mean_est_err_lin).show(4),
                interval_of(&by_seed, |r| r.summary.mean_pos_err_m).show(3),
                interval_of(&by_seed, |r| r.summary.avg_rate).show(3),
                interval_of(&by_seed, |r| r.summary.mean_served).show(2),
                p.show(),
                interval_of(&by_seed, |r| r.summary.invalid_nav_slots.len() as f64).show(1),
                rs.iter().map(|r| r.summary.errors).sum::<usize>()
            );
        }
        md.push('\n');
    }
    md.push_str("## Figures\n\n");
    for f in figures {
        let _ = writeln!(md, "- `{f}.png` / `{f}.svg`");
    }
    md
}

/// Counts of a claims table: (holds with confidence, of claims 1-8 holding).
pub fn held(claims: &[Claim]) -> (usize, usize) {
    (
        claims
            .iter()
            .filter(|c| c.verdict == Verdict::Holds)
            .count(),
        claims
            .iter()
            .filter(|c| c.verdict == Verdict::Holds && c.id <= 8)
            .count(),
    )
}
