//! The calibration map: the paper's claims over a grid of the two values the paper does not
//! give usably — the echo noise floor sigma_b^2 (`system.noise_echo_dbm`) and the tracker
//! (Q scale on `tracker.process_noise`, and the tracker model `tracker.model` when the scenario
//! format has it) — each cell judged over Monte Carlo seeds exactly as `isnc reproduce` judges
//! a scenario ([`crate::paper::claims`]).
//!
//! Each cell is a variant of the base scenario made by editing its TOML ([`Source::with_edits`]),
//! so the scenario hash keys its cache entries: a cell equal to a preset shares that preset's
//! runs with `isnc reproduce` (given the same `--cache`).

use crate::error::{Error, Result};
use crate::figure::{save_heatmaps, Heatmap};
use crate::paper::claims::Claim;
use crate::paper::reproduce::{leakage, plan, seeds};
use crate::paper::runs::{Job, RunResult, RunSet, Setting, Source};
use crate::paper::stats::{Interval, Proportion, Verdict};
use crate::sim::closed_loop::Allocator;
use crate::sim::schemes::{GS, ISNC};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Default sigma_b^2 grid (dBm): the users' thermal floor -99, then -95 ... -50 in 5 dB steps
/// (-50 is Table I's value).
pub const DEFAULT_ECHO_DBM: [f64; 11] = [
    -99.0, -95.0, -90.0, -85.0, -80.0, -75.0, -70.0, -65.0, -60.0, -55.0, -50.0,
];
/// Default factors on the scenario's `tracker.process_noise`.
pub const DEFAULT_Q_SCALES: [f64; 4] = [1.0, 0.3, 0.1, 0.03];
/// Default number of seeds per cell (the default map runs in minutes on 2 cores).
pub const DEFAULT_SEEDS: usize = 10;
/// The tracker model of today's scenarios (constant velocity).
pub const CV: &str = "cv";
/// The matched tracker, once the scenario's `[tracker]` table has a `model` key.
pub const IMM: &str = "imm";

/// One cell of the map.
#[derive(Debug, Clone)]
pub struct Cell {
    /// sigma_b^2 (dBm).
    pub echo_dbm: f64,
    /// Factor on `tracker.process_noise`.
    pub q_scale: f64,
    /// `tracker.model`.
    pub model: String,
    /// Index of its source.
    pub source: usize,
}

impl Cell {
    /// A short name, e.g. `-80dBm/q1/cv` (no spaces: the summary line carries it).
    pub fn name(&self) -> String {
        format!("{}dBm/q{}/{}", self.echo_dbm, self.q_scale, self.model)
    }

    /// The row label of its tracker setting.
    pub fn tracker(&self) -> String {
        format!("Q x{} {}", self.q_scale, self.model)
    }
}

/// Whether `base` can run tracker `model`: its own model (`cv` when it has no `tracker.model`
/// key), or one the scenario format accepts as `tracker.model`.
pub fn supports_model(base: &Source, model: &str) -> bool {
    let own = base
        .get("tracker.model")
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| CV.to_string());
    own == model
        || base
            .with_edits(
                &[("tracker.model", toml::Value::String(model.into()))],
                "probe",
            )
            .is_ok()
}

/// The tracker models of the default map: `cv`, and `imm` when the scenario format has it.
pub fn default_models(base: &Source) -> Vec<String> {
    let mut m = vec![CV.to_string()];
    if supports_model(base, IMM) {
        m.push(IMM.to_string());
    }
    m
}

/// The grid's sources and cells: `base` is source 0; each cell a variant (or `base` itself when
/// the cell's values are the base's).
pub fn grid(
    base: Source,
    echo_dbm: &[f64],
    q_scales: &[f64],
    models: &[String],
) -> Result<(Vec<Source>, Vec<Cell>)> {
    let base_echo = base
        .get("system.noise_echo_dbm")
        .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
    let base_q: Vec<f64> = base
        .get("tracker.process_noise")
        .and_then(|v| {
            v.as_array().map(|a| {
                a.iter()
                    .filter_map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
                    .collect()
            })
        })
        .unwrap_or_default();
    let base_model = base
        .get("tracker.model")
        .and_then(|v| v.as_str().map(str::to_string));
    let mut sources = vec![base];
    let mut cells = Vec::new();
    for model in models {
        for &q in q_scales {
            if !(q.is_finite() && q > 0.0) {
                return Err(Error::Argument {
                    name: "q-scale",
                    message: format!("{q}: must be positive and finite"),
                });
            }
            for &echo in echo_dbm {
                if !echo.is_finite() {
                    return Err(Error::Argument {
                        name: "echo-dbm",
                        message: format!("{echo}: must be finite"),
                    });
                }
                let mut edits: Vec<(&str, toml::Value)> = Vec::new();
                if base_echo != Some(echo) {
                    edits.push(("system.noise_echo_dbm", toml::Value::Float(echo)));
                }
                if q != 1.0 {
                    edits.push((
                        "tracker.process_noise",
                        toml::Value::Array(
                            base_q.iter().map(|x| toml::Value::Float(x * q)).collect(),
                        ),
                    ));
                }
                let same_model = base_model.as_deref().unwrap_or(CV) == model;
                if !same_model {
                    edits.push(("tracker.model", toml::Value::String(model.clone())));
                }
                let cell = Cell {
                    echo_dbm: echo,
                    q_scale: q,
                    model: model.clone(),
                    source: 0,
                };
                let source = if edits.is_empty() {
                    0
                } else {
                    let v = sources[0]
                        .with_edits(
                            &edits,
                            format!("{} {}", sources[0].scenario.name, cell.name()),
                        )
                        .map_err(|e| Error::Argument {
                            name: if same_model {
                                "echo-dbm / q-scale"
                            } else {
                                "tracker-model"
                            },
                            message: format!("cell {}: {e}", cell.name()),
                        })?;
                    sources.push(v);
                    sources.len() - 1
                };
                cells.push(Cell { source, ..cell });
            }
        }
    }
    Ok((sources, cells))
}

/// Largest number of cells accepted.
pub const MAX_CELLS: usize = 10_000;

/// Largest cells x seeds accepted (each cell-seed is a few runs, each a cache entry and a job
/// held in memory).
pub const MAX_RUNS: usize = 1_000_000;

/// What a map is asked for: the axes (`None`: the defaults, [`DEFAULT_ECHO_DBM`],
/// [`DEFAULT_Q_SCALES`], [`default_models`]), the seeds and the allocator. `isnc calibrate`'s
/// flags and `isnc.calibrate`'s arguments.
#[derive(Debug, Clone)]
pub struct Request {
    /// sigma_b^2 values (dBm).
    pub echo_dbm: Option<Vec<f64>>,
    /// Factors on `tracker.process_noise`.
    pub q_scales: Option<Vec<f64>>,
    /// Tracker models (`tracker.model`).
    pub models: Option<Vec<String>>,
    /// World-noise seeds per run (1..=[`crate::paper::reproduce::MAX_SEEDS`]).
    pub seeds: usize,
    /// First seed (default: the base scenario's).
    pub seed: Option<u64>,
    /// Allocator of the precoders.
    pub allocator: Allocator,
}

/// A checked map: its sources (the base first), cells and jobs.
#[derive(Debug, Clone)]
pub struct Map {
    /// The base scenario and its variants.
    pub sources: Vec<Source>,
    /// The cells, model-major, then Q scale, then sigma_b^2.
    pub cells: Vec<Cell>,
    /// Every cell's runs over the seeds (a cell equal to another's source shares its jobs).
    pub jobs: Vec<Job>,
    /// The axes' lengths: sigma_b^2 values, Q scales, models.
    pub axes: (usize, usize, usize),
    /// Seeds per run.
    pub seeds: usize,
}

/// The map `request` asks for over `base`, with every input check of `isnc calibrate` (the CLI
/// and the Python package refuse the same requests with the same text): each model one the
/// scenario accepts, every axis non-empty, at most [`MAX_CELLS`] cells and [`MAX_RUNS`]
/// cell-seeds, the seeds within 1..=[`crate::paper::reproduce::MAX_SEEDS`], and each cell a
/// valid scenario ([`grid`]).
pub fn map(base: Source, request: &Request) -> Result<Map> {
    let echo = request
        .echo_dbm
        .clone()
        .unwrap_or_else(|| DEFAULT_ECHO_DBM.to_vec());
    let qs = request
        .q_scales
        .clone()
        .unwrap_or_else(|| DEFAULT_Q_SCALES.to_vec());
    let models = request
        .models
        .clone()
        .unwrap_or_else(|| default_models(&base));
    let max_seeds = crate::paper::reproduce::MAX_SEEDS;
    if !(1..=max_seeds).contains(&request.seeds) {
        return Err(Error::Argument {
            name: "--seeds",
            message: format!("{}: between 1 and {max_seeds}", request.seeds),
        });
    }
    for m in &models {
        if !supports_model(&base, m) {
            return Err(Error::Argument {
                name: "tracker-model",
                message: format!(
                    "{m:?}: the scenario {} does not accept tracker.model = {m:?}",
                    base.scenario.file.display()
                ),
            });
        }
    }
    if echo.is_empty() || qs.is_empty() || models.is_empty() {
        return Err(Error::Argument {
            name: "echo-dbm / q-scale / tracker-model",
            message: "every axis needs at least one value".into(),
        });
    }
    let cells_n = echo.len() * qs.len() * models.len();
    if cells_n > MAX_CELLS {
        return Err(Error::Argument {
            name: "echo-dbm / q-scale / tracker-model",
            message: format!("more than {MAX_CELLS} cells"),
        });
    }
    if cells_n * request.seeds > MAX_RUNS {
        return Err(Error::Argument {
            name: "--seeds",
            message: format!(
                "{cells_n} cells x {} seeds: more than {MAX_RUNS} cell-seeds",
                request.seeds
            ),
        });
    }
    let base_seed = request.seed.unwrap_or(base.scenario.seed);
    let (sources, cells) = grid(base, &echo, &qs, &models)?;
    let jobs = jobs(
        &sources,
        &cells,
        request.allocator,
        base_seed,
        request.seeds,
    );
    Ok(Map {
        sources,
        cells,
        jobs,
        axes: (echo.len(), qs.len(), models.len()),
        seeds: request.seeds,
    })
}

/// The jobs of the map: every cell's [`plan`] over the seeds `base_seed ..`.
pub fn jobs(
    sources: &[Source],
    cells: &[Cell],
    allocator: Allocator,
    base_seed: u64,
    n: usize,
) -> Vec<Job> {
    let mut out = Vec::new();
    let mut done = std::collections::HashSet::new();
    for c in cells {
        if !done.insert(c.source) {
            continue;
        }
        for seed in seeds(base_seed, n) {
            for config in plan(&sources[c.source].scenario.name, allocator, seed) {
                out.push(Job {
                    source: c.source,
                    config,
                });
            }
        }
    }
    out
}

/// A cell, judged.
#[derive(Debug, Clone)]
pub struct Judged {
    /// The cell.
    pub cell: Cell,
    /// Its claims.
    pub claims: Vec<Claim>,
    /// Claims holding with confidence (of 9), and of claims 1-8.
    pub held: (usize, usize),
    /// ISNC / GS rate (per-user average over K), lambda = 0.5, omega = 0, L = 5, per seed.
    pub ratio: Interval,
    /// Leakage over all the cell's runs.
    pub leakage: Proportion,
    /// Violations where the bound covered (None: not recorded).
    pub covered: Option<u64>,
}

/// Judges every cell.
pub fn judge(results: &[RunResult], sources: &[Source], cells: &[Cell]) -> Vec<Judged> {
    cells
        .iter()
        .map(|c| {
            let set = RunSet::of(results, &sources[c.source].hash);
            let claims = crate::paper::claims::evaluate(&set);
            let held = crate::paper::reproduce::held(&claims);
            let ratio = set
                .paired(
                    &[Setting::baseline(&ISNC, 0.0), Setting::baseline(&GS, 0.0)],
                    |s| s[0].avg_rate / s[1].avg_rate,
                )
                .map(|v| Interval::of(&v))
                .unwrap_or(Interval::of(&[]));
            let (leakage, covered) = leakage(set.runs.iter().copied());
            Judged {
                cell: c.clone(),
                claims,
                held,
                ratio,
                leakage,
                covered,
            }
        })
        .collect()
}

/// The best cell: most claims holding with confidence, then the lowest leakage rate, then the
/// highest ISNC/GS ratio.
pub fn best(judged: &[Judged]) -> Option<&Judged> {
    judged.iter().max_by(|a, b| {
        a.held
            .0
            .cmp(&b.held.0)
            .then(
                b.leakage
                    .rate
                    .partial_cmp(&a.leakage.rate)
                    .unwrap_or(std::cmp::Ordering::Equal),
            )
            .then(
                a.ratio
                    .mean
                    .partial_cmp(&b.ratio.mean)
                    .unwrap_or(std::cmp::Ordering::Equal),
            )
    })
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6}")
    } else {
        String::new()
    }
}

/// One row of the map: a cell and claim, with the cell's claim counts, ISNC/GS ratio and
/// leakage (the columns of `map.csv`, docs/outputs.md; what `isnc.calibrate` returns).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MapRow {
    /// sigma_b^2 of the cell (dBm), its `system.noise_echo_dbm`.
    pub echo_dbm: f64,
    /// The cell's factor on `tracker.process_noise`.
    pub q_scale: f64,
    /// The cell's `tracker.model`.
    pub tracker_model: String,
    /// The cell's label ([`Cell::name`]).
    pub cell: String,
    /// The claim (1..=9).
    pub claim: usize,
    /// The claim's verdict ([`Verdict::label`]).
    pub verdict: &'static str,
    /// The deciding inequality (empty: none).
    pub deciding_test: String,
    /// Its mean over the seeds (`None`: not measured).
    pub mean: Option<f64>,
    /// The lower end of its two-sided 95 % Student-t interval.
    pub lo: Option<f64>,
    /// The upper end.
    pub hi: Option<f64>,
    /// Claims holding with confidence in the cell (of 9).
    pub claims_held: usize,
    /// Of claims 1-8.
    pub claims_held_1_8: usize,
    /// avg_rate ISNC / GS (lambda 0.5, L 5, omega 0): mean over the seeds.
    pub isnc_gs_ratio_mean: f64,
    /// Its 95 % interval's lower end.
    pub isnc_gs_ratio_lo: f64,
    /// Its upper end.
    pub isnc_gs_ratio_hi: f64,
    /// Leakage violations pooled over the cell's runs and seeds.
    pub leakage_violations: u64,
    /// Scheduled user-slots pooled likewise.
    pub scheduled_user_slots: u64,
    /// Violations per scheduled user-slot.
    pub leakage_rate: f64,
    /// Its Wilson 95 % interval's lower end.
    pub leakage_rate_lo: f64,
    /// Its upper end.
    pub leakage_rate_hi: f64,
    /// Violations where the bound covered the true error (`None`: not recorded).
    pub leakage_violations_covered: Option<u64>,
    /// Seeds in the ratio's interval.
    pub seeds: usize,
    /// The cell's scenario hash (its cache key).
    pub scenario_hash: String,
}

/// The map's rows: one per cell and claim, in the cells' order.
pub fn map_rows(judged: &[Judged], sources: &[Source]) -> Vec<MapRow> {
    let mut rows = Vec::new();
    for j in judged {
        let c = &j.cell;
        for cl in &j.claims {
            let d = cl.deciding();
            let iv = d.and_then(|p| p.interval);
            rows.push(MapRow {
                echo_dbm: c.echo_dbm,
                q_scale: c.q_scale,
                tracker_model: c.model.clone(),
                cell: c.name(),
                claim: cl.id,
                verdict: cl.verdict.label(),
                deciding_test: d.map_or(String::new(), |p| {
                    format!("{} {}", p.label, p.relation).replace('"', "'")
                }),
                mean: iv.map(|i| i.mean),
                lo: iv.map(|i| i.lo),
                hi: iv.map(|i| i.hi),
                claims_held: j.held.0,
                claims_held_1_8: j.held.1,
                isnc_gs_ratio_mean: j.ratio.mean,
                isnc_gs_ratio_lo: j.ratio.lo,
                isnc_gs_ratio_hi: j.ratio.hi,
                leakage_violations: j.leakage.events,
                scheduled_user_slots: j.leakage.trials,
                leakage_rate: j.leakage.rate,
                leakage_rate_lo: j.leakage.lo,
                leakage_rate_hi: j.leakage.hi,
                leakage_violations_covered: j.covered,
                seeds: j.ratio.n,
                scenario_hash: sources[c.source].hash.clone(),
            });
        }
    }
    rows
}

/// `map.csv`: the [`map_rows`] under the schema's `#` lines (reals to 6 decimals, empty when
/// infinite or not measured).
pub fn map_csv(judged: &[Judged], sources: &[Source]) -> String {
    let mut csv = String::from(
        "# isnc calibrate: map.csv, one row per cell and claim (docs/outputs.md). A cell is a variant of the\n\
         # scenario: system.noise_echo_dbm = echo_dbm (dBm), tracker.process_noise x q_scale, tracker.model.\n\
         # verdict and deciding_test: the claim's deciding inequality; mean, lo, hi: its mean and two-sided\n\
         # 95 % Student-t interval over the cell's `seeds` seeds (empty: infinite or not measured).\n\
         # claims_held (of 9), claims_held_1_8; isnc_gs_ratio_*: avg_rate ISNC / GS (lambda 0.5, L 5, omega 0),\n\
         # mean and 95 % interval over the seeds; leakage_*: violations / scheduled user-slots pooled over the\n\
         # cell's runs and seeds, with the Wilson 95 % interval. scenario_hash: the cell's cache key.\n\
         echo_dbm,q_scale,tracker_model,cell,claim,verdict,deciding_test,mean,lo,hi,claims_held,claims_held_1_8,isnc_gs_ratio_mean,isnc_gs_ratio_lo,isnc_gs_ratio_hi,leakage_violations,scheduled_user_slots,leakage_rate,leakage_rate_lo,leakage_rate_hi,leakage_violations_covered,seeds,scenario_hash\n",
    );
    let opt = |x: Option<f64>| x.map_or(String::new(), num);
    for r in map_rows(judged, sources) {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},\"{}\",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.echo_dbm,
            r.q_scale,
            r.tracker_model,
            r.cell,
            r.claim,
            r.verdict,
            r.deciding_test,
            opt(r.mean),
            opt(r.lo),
            opt(r.hi),
            r.claims_held,
            r.claims_held_1_8,
            num(r.isnc_gs_ratio_mean),
            num(r.isnc_gs_ratio_lo),
            num(r.isnc_gs_ratio_hi),
            r.leakage_violations,
            r.scheduled_user_slots,
            num(r.leakage_rate),
            num(r.leakage_rate_lo),
            num(r.leakage_rate_hi),
            r.leakage_violations_covered
                .map_or(String::new(), |v| v.to_string()),
            r.seeds,
            r.scenario_hash
        );
    }
    csv
}

/// The map figure: claims held per cell, leakage rate, ISNC/GS, then one small panel per claim
/// (dark: holds, mid: not significant, pale: does not hold).
pub fn map_figure(judged: &[Judged], stem: &Path) -> Result<[PathBuf; 2]> {
    let mut columns: Vec<f64> = judged.iter().map(|j| j.cell.echo_dbm).collect();
    columns.sort_by(f64::total_cmp);
    columns.dedup();
    let mut rows: Vec<String> = Vec::new();
    for j in judged {
        let t = j.cell.tracker();
        if !rows.contains(&t) {
            rows.push(t);
        }
    }
    let grid = |f: &dyn Fn(&Judged) -> (f64, String)| -> (Vec<Vec<f64>>, Vec<Vec<String>>) {
        let mut v = vec![vec![f64::NAN; columns.len()]; rows.len()];
        let mut t = vec![vec![String::new(); columns.len()]; rows.len()];
        for j in judged {
            let r = rows
                .iter()
                .position(|x| *x == j.cell.tracker())
                .unwrap_or(0);
            let c = columns
                .iter()
                .position(|x| *x == j.cell.echo_dbm)
                .unwrap_or(0);
            let (a, b) = f(j);
            v[r][c] = a;
            t[r][c] = b;
        }
        (v, t)
    };
    let col_labels: Vec<String> = columns.iter().map(|c| format!("{c}")).collect();
    let panel = |title: String, f: &dyn Fn(&Judged) -> (f64, String), range: (f64, f64)| {
        let (values, text) = grid(f);
        Heatmap {
            title,
            columns: col_labels.clone(),
            rows: rows.clone(),
            values,
            text,
            range,
            x_label: "sigma_b^2 (dBm)".into(),
            y_label: "tracker".into(),
        }
    };
    let mut panels = vec![
        panel(
            "claims holding with 95 % confidence (of 9)".into(),
            &|j| (j.held.0 as f64, format!("{}", j.held.0)),
            (0.0, 9.0),
        ),
        panel(
            "leakage violations per 10^4 scheduled user-slots".into(),
            &|j| {
                let r = j.leakage.rate * 1e4;
                (r.max(1e-3).log10(), format!("{r:.1}"))
            },
            (-1.0, 1.5),
        ),
        panel(
            "ISNC / GS rate (lambda 0.5, omega 0)".into(),
            &|j| (j.ratio.mean, format!("{:.2}", j.ratio.mean)),
            (0.5, 1.0),
        ),
    ];
    let n_claims = judged.first().map_or(0, |j| j.claims.len());
    for k in 0..n_claims {
        let name = judged.first().map_or("", |j| j.claims[k].claim).to_string();
        panels.push(panel(
            format!("claim {}: {}", k + 1, shorten(&name, 48)),
            &|j| {
                let v = j.claims[k].verdict;
                let x = match v {
                    Verdict::Holds => 1.0,
                    Verdict::NotSignificant => 0.5,
                    Verdict::DoesNotHold => 0.1,
                    Verdict::NotMeasured => f64::NAN,
                };
                let t = match v {
                    Verdict::Holds => "yes",
                    Verdict::NotSignificant => "ns",
                    Verdict::DoesNotHold => "no",
                    Verdict::NotMeasured => "-",
                };
                (x, t.to_string())
            },
            (0.0, 1.0),
        ));
    }
    save_heatmaps(&panels, 3, (620, 90 + 34 * rows.len() as u32 + 60), stem)
}

fn shorten(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}...", s.chars().take(n).collect::<String>())
    }
}

/// `map.md`: the map as tables (claims held, leakage, ratio per cell) and the best cell's claims.
pub fn map_markdown(judged: &[Judged], n_seeds: usize) -> String {
    let mut md = format!(
        "# isnc calibrate: the claims over sigma_b^2 x tracker ({n_seeds} seeds per cell)\n\n\
         Each cell is judged like a scenario of `isnc reproduce` (mean ± 95 % Student-t interval over the seeds, paired \
         differences; leakage as violations per scheduled user-slot with the Wilson 95 % interval).\n\n\
         | cell | claims held (of 9) | held of 1-8 | which | ISNC/GS | leakage rate | covered violations |\n|---|---|---|---|---|---|---|\n"
    );
    for j in judged {
        let which: Vec<String> = j
            .claims
            .iter()
            .filter(|c| c.holds())
            .map(|c| c.id.to_string())
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            j.cell.name(),
            j.held.0,
            j.held.1,
            which.join(", "),
            j.ratio.show(3),
            j.leakage.show(),
            j.covered.map_or("-".into(), |c| c.to_string())
        );
    }
    md
}
