//! The paper's Section IV end to end: the runs behind every simulation figure, cached, in
//! parallel, then the figures, the series as CSV and `summary.md` with the claims table.
//!
//! Runs (per scenario preset): ISNC at L = 1 and L = 5 for lambda in {0.95, 0.5, 0.1, -0.95}
//! (omega = 0); the baselines GS, WNS and SCSS at L = 5, lambda = 0.5; the trade-off sweeps
//! omega in {0, 0.5, 1, 2, 5} at lambda = 0.5 and lambda in {-0.95, -0.5, 0.1, 0.5, 0.95} at
//! omega = 1 (L = 5). Each run is cached under the hash of its configuration and of the scenario
//! file's text, so a second `isnc reproduce` reuses finished runs; results are written atomically.

use crate::closed_loop::{self, Allocator, RunConfig, Scheme};
use crate::error::{Error, Result};
use crate::figure::{Figure, Series, Style};
use crate::metrics::{RunSummary, SlotMetrics};
use crate::output::{ensure_dir, write_atomic};
use crate::scenario::Scenario;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Bump when a change of the code changes results: invalidates every cached run.
pub const RESULTS_VERSION: u32 = 3;

/// The lambdas of the paper's figures.
pub const LAMBDAS: [f64; 4] = [0.95, 0.5, 0.1, -0.95];
/// omega of the trade-off sweep at lambda = 0.5.
pub const OMEGAS: [f64; 5] = [0.0, 0.5, 1.0, 2.0, 5.0];
/// lambda of the trade-off sweep at omega = 1.
pub const TRADEOFF_LAMBDAS: [f64; 5] = [-0.95, -0.5, 0.1, 0.5, 0.95];

/// A finished run: its configuration, slots and averages (what the cache holds).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    /// What was run.
    pub config: RunConfig,
    /// Per slot.
    pub slots: Vec<SlotMetrics>,
    /// Averages.
    pub summary: RunSummary,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

/// Every run of the reproduction for one scenario.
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

/// FNV-1a, 64 bit: a stable hash for cache keys.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Cache file of `config` for scenario text `scenario_text`.
pub fn cache_path(cache: &Path, config: &RunConfig, scenario_text: &str) -> PathBuf {
    let key = format!("v{RESULTS_VERSION}|{}|{scenario_text}", config.key());
    cache.join(format!(
        "{}-{:016x}.json",
        config.slug(),
        fnv1a(key.as_bytes())
    ))
}

/// Runs (or loads from `cache`) every configuration, in parallel, reporting progress on stderr.
pub fn run_all(
    scenarios: &[Scenario],
    configs: &[RunConfig],
    cache: &Path,
) -> Result<Vec<RunResult>> {
    ensure_dir(cache)?;
    let texts: Vec<(String, String)> = scenarios
        .iter()
        .map(|s| {
            Ok((
                s.name.clone(),
                std::fs::read_to_string(&s.file).map_err(|e| Error::io(&s.file, e))?,
            ))
        })
        .collect::<Result<_>>()?;
    let bar = indicatif::ProgressBar::new(configs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} runs, {elapsed} ({eta} left) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix("isnc reproduce");
    let results: Vec<Result<RunResult>> = configs
        .par_iter()
        .map(|c| {
            let idx = scenarios
                .iter()
                .position(|s| s.name == c.scenario)
                .ok_or_else(|| Error::Argument {
                    name: "scenario",
                    message: format!("no scenario named {}", c.scenario),
                })?;
            let path = cache_path(cache, c, &texts[idx].1);
            if let Ok(bytes) = std::fs::read(&path) {
                match serde_json::from_slice::<RunResult>(&bytes) {
                    Ok(r) => {
                        bar.inc(1);
                        return Ok(r);
                    }
                    Err(e) => bar.println(format!(
                        "isnc reproduce: cache entry {} unreadable ({e}); running again",
                        path.display()
                    )),
                }
            }
            let start = std::time::Instant::now();
            let slots = closed_loop::run(&scenarios[idx], c)?;
            let summary = crate::metrics::summarize(&slots, scenarios[idx].params.users);
            let r = RunResult {
                config: c.clone(),
                slots,
                summary,
                wall_s: start.elapsed().as_secs_f64(),
            };
            let json = serde_json::to_vec(&r).map_err(|e| Error::Argument {
                name: "cache",
                message: e.to_string(),
            })?;
            write_atomic(&path, &json)?;
            bar.set_message(c.slug());
            bar.inc(1);
            Ok(r)
        })
        .collect();
    bar.finish_and_clear();
    results.into_iter().collect()
}

/// Looks up the run of `scenario` with these settings.
pub fn find<'a>(
    results: &'a [RunResult],
    scenario: &str,
    scheme: Scheme,
    chase: f64,
    look_ahead: usize,
    omega: f64,
) -> Option<&'a RunResult> {
    results.iter().find(|r| {
        let c = &r.config;
        c.scenario == scenario
            && c.scheme == scheme
            && (c.chase - chase).abs() < 1e-12
            && c.look_ahead == look_ahead
            && (c.omega - omega).abs() < 1e-12
    })
}

fn xy(slots: &[SlotMetrics], f: impl Fn(&SlotMetrics) -> (f64, f64)) -> Vec<(f64, f64)> {
    slots.iter().map(f).collect()
}

fn lambda_label(l: f64) -> String {
    format!("lambda = {l}")
}

/// Writes every figure of Section IV for `scenario` into `dir` (PNG and SVG); returns the stems.
pub fn figures(results: &[RunResult], sc: &Scenario, dir: &Path) -> Result<Vec<String>> {
    let name = sc.name.as_str();
    let users: Vec<(f64, f64)> = sc.users[..sc.params.users]
        .iter()
        .map(|u| (u.x, u.y))
        .collect();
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
    // Trajectories for L = 1 and 5 at lambda = 0.95 (invalid slots marked).
    for l in [1, 5] {
        if let Some(r) = find(results, name, Scheme::Isnc, 0.95, l, 0.0) {
            let invalid: Vec<(f64, f64)> = r
                .slots
                .iter()
                .filter(|s| !s.nav_feasible)
                .map(|s| (s.q_b[0], s.q_b[1]))
                .collect();
            let f = Figure::new(
                format!("Trajectories, L = {l}, lambda = 0.95 ({name})"),
                "x (m)",
                "y (m)",
            )
            .with(Series::new(
                "I-UAV",
                xy(&r.slots, |s| (s.q_b[0], s.q_b[1])),
                Style::Line,
            ))
            .with(Series::new(
                "E-UAV truth",
                xy(&r.slots, |s| (s.q_e[0], s.q_e[1])),
                Style::Line,
            ))
            .with(Series::new(
                "E-UAV estimate",
                xy(&r.slots, |s| (s.q_e_hat[0], s.q_e_hat[1])),
                Style::Dashed,
            ))
            .with(Series::new("GUs", users.clone(), Style::Points))
            .with(Series::new(
                format!("invalid slots ({})", invalid.len()),
                invalid,
                Style::Points,
            ));
            save(boxed(f), &format!("{name}-trajectory-L{l}"))?;
        }
    }
    // Trajectories and estimates for the lambdas (L = 5).
    let mut traj = Figure::new(
        format!("I-UAV trajectory for different lambda, L = 5 ({name})"),
        "x (m)",
        "y (m)",
    );
    let mut est = Figure::new(
        format!("E-UAV estimate for different lambda, L = 5 ({name})"),
        "x (m)",
        "y (m)",
    );
    if let Some(r) = find(results, name, Scheme::Isnc, 0.5, 5, 0.0) {
        est = est.with(Series::new(
            "E-UAV truth",
            xy(&r.slots, |s| (s.q_e[0], s.q_e[1])),
            Style::Line,
        ));
    }
    for l in LAMBDAS {
        if let Some(r) = find(results, name, Scheme::Isnc, l, 5, 0.0) {
            traj = traj.with(Series::new(
                lambda_label(l),
                xy(&r.slots, |s| (s.q_b[0], s.q_b[1])),
                Style::Line,
            ));
            est = est.with(Series::new(
                lambda_label(l),
                xy(&r.slots, |s| (s.q_e_hat[0], s.q_e_hat[1])),
                Style::Dashed,
            ));
        }
    }
    save(
        boxed(traj.with(Series::new("GUs", users.clone(), Style::Points))),
        &format!("{name}-trajectory-lambda"),
    )?;
    save(boxed(est), &format!("{name}-estimate-lambda"))?;
    // NMSE, error, CCDF and rate for L and lambda.
    let per_slot = |title: &str, f: &dyn Fn(&SlotMetrics) -> f64, runs: &[(String, &RunResult)]| {
        let mut fig = Figure::new(title.to_string(), "slot n", "log10");
        for (label, r) in runs {
            fig = fig.with(Series::new(
                label.clone(),
                xy(&r.slots, |s| (s.n as f64, f(s).log10())),
                Style::Line,
            ));
        }
        fig
    };
    let ccdf = |title: &str, runs: &[(String, &RunResult)]| {
        let mut fig = Figure::new(title.to_string(), "m (users)", "F(m) = P(served > m)");
        for (label, r) in runs {
            let pts = r
                .summary
                .ccdf
                .iter()
                .enumerate()
                .map(|(m, f)| (m as f64, *f))
                .collect();
            fig = fig.with(Series::new(label.clone(), pts, Style::Line));
        }
        fig.y_range = Some((0.0, 1.05));
        fig
    };
    let lam_runs: Vec<(String, &RunResult)> = [1, 5]
        .iter()
        .flat_map(|&l| LAMBDAS.iter().map(move |&lam| (l, lam)))
        .filter_map(|(l, lam)| {
            find(results, name, Scheme::Isnc, lam, l, 0.0)
                .map(|r| (format!("L = {l}, lambda = {lam}"), r))
        })
        .collect();
    save(
        per_slot(
            &format!("Tracking NMSE log10(Tr C_e / MSE_max) ({name})"),
            &|s| s.nmse_lin,
            &lam_runs,
        ),
        &format!("{name}-nmse-lambda"),
    )?;
    save(
        per_slot(
            &format!("Estimation error log10(|alpha - alpha_hat|^2 / MSE_max) ({name})"),
            &|s| s.est_err_lin,
            &lam_runs,
        ),
        &format!("{name}-error-lambda"),
    )?;
    save(
        ccdf(
            &format!("CCDF of securely served users ({name})"),
            &lam_runs,
        ),
        &format!("{name}-ccdf-lambda"),
    )?;
    let mut rate = Figure::new(
        format!("Average data rate per user ({name})"),
        "lambda",
        "bit/s/Hz",
    );
    for l in [1, 5] {
        let pts: Vec<(f64, f64)> = LAMBDAS
            .iter()
            .filter_map(|&lam| {
                find(results, name, Scheme::Isnc, lam, l, 0.0).map(|r| (lam, r.summary.avg_rate))
            })
            .collect();
        rate = rate.with(Series::new(format!("L = {l}"), pts, Style::Line));
    }
    save(rate, &format!("{name}-rate-lambda"))?;
    // Baselines (L = 5, lambda = 0.5).
    let schemes = [
        Scheme::Isnc,
        Scheme::Genius,
        Scheme::WithoutNavigation,
        Scheme::Separated,
    ];
    let base_runs: Vec<(String, &RunResult)> = schemes
        .iter()
        .filter_map(|&s| find(results, name, s, 0.5, 5, 0.0).map(|r| (s.label().to_string(), r)))
        .collect();
    let mut traj = Figure::new(
        format!("Trajectories of the schemes, L = 5, lambda = 0.5 ({name})"),
        "x (m)",
        "y (m)",
    );
    for (label, r) in &base_runs {
        traj = traj.with(Series::new(
            format!("I-UAV {label}"),
            xy(&r.slots, |s| (s.q_b[0], s.q_b[1])),
            Style::Line,
        ));
    }
    if let Some((_, r)) = base_runs.first() {
        traj = traj.with(Series::new(
            "E-UAV truth",
            xy(&r.slots, |s| (s.q_e[0], s.q_e[1])),
            Style::Dashed,
        ));
    }
    save(boxed(traj), &format!("{name}-trajectory-schemes"))?;
    let sensing: Vec<(String, &RunResult)> = base_runs
        .iter()
        .filter(|(l, _)| l != "GS")
        .cloned()
        .collect();
    save(
        per_slot(
            &format!("Tracking NMSE of the schemes ({name}; GS is 0)"),
            &|s| s.nmse_lin,
            &sensing,
        ),
        &format!("{name}-nmse-schemes"),
    )?;
    save(
        per_slot(
            &format!("Estimation error of the schemes ({name}; GS is 0)"),
            &|s| s.est_err_lin,
            &sensing,
        ),
        &format!("{name}-error-schemes"),
    )?;
    save(
        ccdf(
            &format!("CCDF of securely served users, schemes ({name})"),
            &base_runs,
        ),
        &format!("{name}-ccdf-schemes"),
    )?;
    let mut rate = Figure::new(
        format!("Average data rate per user of the schemes ({name})"),
        "scheme",
        "bit/s/Hz",
    );
    for (i, (label, r)) in base_runs.iter().enumerate() {
        rate = rate.with(Series::new(
            label.clone(),
            vec![(i as f64, r.summary.avg_rate)],
            Style::Points,
        ));
    }
    rate.x_range = Some((-0.5, base_runs.len() as f64 - 0.5));
    save(rate, &format!("{name}-rate-schemes"))?;
    // Trade-off: average NMSE vs average rate.
    let point = |r: &RunResult| (r.summary.mean_nmse_lin, r.summary.avg_rate);
    let mut trade = Figure::new(
        format!("Sensing-communication trade-off ({name})"),
        "average tracking NMSE (linear)",
        "average rate (bit/s/Hz)",
    );
    let om: Vec<(f64, f64)> = OMEGAS
        .iter()
        .filter_map(|&o| find(results, name, Scheme::Isnc, 0.5, 5, o).map(point))
        .collect();
    let la: Vec<(f64, f64)> = TRADEOFF_LAMBDAS
        .iter()
        .filter_map(|&l| find(results, name, Scheme::Isnc, l, 5, 1.0).map(point))
        .collect();
    trade = trade
        .with(Series::new(
            "ISNC, lambda = 0.5, omega = 0 .. 5",
            om,
            Style::Line,
        ))
        .with(Series::new(
            "ISNC, omega = 1, lambda = -0.95 .. 0.95",
            la,
            Style::Dashed,
        ));
    for s in [Scheme::Genius, Scheme::WithoutNavigation, Scheme::Separated] {
        let pts: Vec<(f64, f64)> = [0.0, 1.0]
            .iter()
            .filter_map(|&o| find(results, name, s, 0.5, 5, o).map(point))
            .collect();
        trade = trade.with(Series::new(
            format!("{} (omega = 0, 1)", s.label()),
            pts,
            Style::Points,
        ));
    }
    save(trade, &format!("{name}-tradeoff"))?;
    Ok(written)
}

/// The per-slot series of every run as CSV (`series/<run>.csv`) and one row per run (`runs.csv`).
pub fn write_series(results: &[RunResult], dir: &Path) -> Result<()> {
    let series = dir.join("series");
    ensure_dir(&series)?;
    let mut runs = String::from(
        "run,scenario,scheme,lambda,L,omega,allocator,mean_nmse_lin,mean_est_err_lin,mean_pos_err_m,avg_rate,mean_served,leakage_violations,invalid_nav_slots,errors,alloc_us_median,wall_s\n",
    );
    for r in results {
        let c = &r.config;
        let s = &r.summary;
        let _ = writeln!(
            runs,
            "{},{},{},{},{},{},{:?},{:.6},{:.6},{:.6},{:.6},{:.4},{},{},{},{:.1},{:.2}",
            c.slug(),
            c.scenario,
            c.scheme.label(),
            c.chase,
            c.look_ahead,
            c.omega,
            c.allocator,
            s.mean_nmse_lin,
            s.mean_est_err_lin,
            s.mean_pos_err_m,
            s.avg_rate,
            s.mean_served,
            s.leakage_violations,
            s.invalid_nav_slots.len(),
            s.errors,
            s.alloc_us_median,
            r.wall_s
        );
        let mut csv = String::from(
            "n,qb_x,qb_y,qb_z,qe_x,qe_y,qe_z,qe_hat_x,qe_hat_y,qe_hat_z,nmse_lin,est_err_lin,scheduled,served,rate_sum,leakage_violations,nav_feasible,sigma_h2\n",
        );
        for m in &r.slots {
            let _ = write!(csv, "{}", m.n);
            for v in m.q_b.iter().chain(&m.q_e).chain(&m.q_e_hat) {
                let _ = write!(csv, ",{v:.4}");
            }
            let _ = writeln!(
                csv,
                ",{:.6e},{:.6e},{},{},{:.4},{},{},{}",
                m.nmse_lin,
                m.est_err_lin,
                m.scheduled,
                m.served,
                m.rate_sum,
                m.leakage_violations,
                m.nav_feasible,
                m.sigma_h2.map(|x| format!("{x:.4e}")).unwrap_or_default()
            );
        }
        write_atomic(&series.join(format!("{}.csv", c.slug())), csv.as_bytes())?;
    }
    write_atomic(&dir.join("runs.csv"), runs.as_bytes())
}

/// `summary.md`: the claims table per scenario, then the runs.
pub fn summary_markdown(
    results: &[RunResult],
    scenarios: &[Scenario],
    figures: &[String],
    wall_s: f64,
) -> String {
    let mut md = String::from("# isnc reproduce: the paper's Section IV, measured\n\n");
    let _ = writeln!(
        md,
        "Generated by `isnc reproduce` ({} runs, {:.0} s wall). Every claim is judged by the stated test on the measured runs; \
         none is tuned. Scenario presets: `paper` (Table I with sigma_b^2 = -99 dBm, DESIGN §3) and `table-literal` (every Table I value as printed).\n",
        results.len(),
        wall_s
    );
    for sc in scenarios {
        let claims = crate::claims::evaluate(results, &sc.name);
        let held = claims.iter().filter(|c| c.holds == Some(true)).count();
        let _ = writeln!(
            md,
            "## Scenario `{}`: {held} of {} claims hold\n",
            sc.name,
            claims.len()
        );
        md.push_str("| # | claim | test | measured | verdict |\n|---|---|---|---|---|\n");
        for c in &claims {
            let verdict = match c.holds {
                Some(true) => "holds",
                Some(false) => "does not hold",
                None => "not measured",
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {verdict} |",
                c.id, c.claim, c.test, c.measured
            );
        }
        md.push('\n');
    }
    md.push_str("## Runs\n\n| run | NMSE (lin) | est. error (lin) | pos. error (m) | rate (bit/s/Hz) | served | leakage violations | invalid nav | errors |\n|---|---|---|---|---|---|---|---|---|\n");
    for r in results {
        let s = &r.summary;
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.4} | {:.3} | {:.3} | {:.2} | {} | {} | {} |",
            r.config.slug(),
            s.mean_nmse_lin,
            s.mean_est_err_lin,
            s.mean_pos_err_m,
            s.avg_rate,
            s.mean_served,
            s.leakage_violations,
            s.invalid_nav_slots.len(),
            s.errors
        );
    }
    md.push_str("\n## Figures\n\n");
    for f in figures {
        let _ = writeln!(md, "- `{f}.png` / `{f}.svg`");
    }
    md
}
