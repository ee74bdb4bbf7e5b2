//! `docs/results.md` from a reproduction: the measured tables a reader of the paper wants, made
//! from what `isnc reproduce` wrote (`summary.md` and `runs.csv` in its output folder), so the
//! numbers in the repository's docs are those of a reproduction and cannot drift from it.
//!
//! The document holds, with the commands that made it:
//!
//! * the key numbers per scenario (claims holding, ISNC's and GS's rates, ISNC / GS, NMSE, the
//!   leakage rate, the tracker's NEES, the bound's size against the true error);
//! * the rates per scheme (ISNC, GS, WNS, SCSS and ISNC-E at lambda = 0.5, L = 5, omega = 0), recomputed
//!   from `runs.csv` with the Student-t and Wilson intervals of [`crate::paper::stats`];
//! * per scenario the sections of `summary.md` as written (the claims with their intervals and
//!   verdicts, every inequality, claim 9's readings, the NEES, the leakage per scheme, the
//!   bound's settings, every run).
//!
//! The output is a function of the two files only (no clock, no machine), so the same
//! reproduction always gives the same document (`isnc results`; tested on a committed fixture).

use crate::error::{Error, Result};
use crate::paper::stats::{Interval, Proportion};
use crate::scenario::Scenario;
use crate::sim::schemes::SCHEMES;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// `isnc reproduce`'s defaults, omitted from the command shown (so the default reproduction
/// reads `isnc reproduce`).
const DEFAULT_SCENARIOS: [&str; 3] = ["paper", "table-literal", "ideal-sic"];

/// One row of `runs.csv`: one run (scenario variant, setting, seed).
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The scenario's name.
    pub scenario: String,
    /// The scenario variant (the scenario's name for the scenario itself, e.g.
    /// `paper margin=2` for a margin variant).
    pub variant: String,
    /// World-noise seed.
    pub seed: u64,
    /// Scheme label (ISNC, GS, WNS, SCSS, ISNC-E).
    pub scheme: String,
    /// lambda.
    pub lambda: f64,
    /// Look-ahead L.
    pub look_ahead: usize,
    /// omega.
    pub omega: f64,
    /// Allocator as written (`Core`, `Sdp`).
    pub allocator: String,
    /// Mean tracking NMSE (linear).
    pub nmse: f64,
    /// Mean position error of the estimate (m).
    pub pos_err_m: f64,
    /// Per-user average rate over the K users (bit/s/Hz).
    pub rate: f64,
    /// Average rate per served user-slot (bit/s/Hz).
    pub rate_per_served: f64,
    /// Mean securely served users per slot.
    pub served: f64,
    /// Scheduled user-slots (the leakage's trials).
    pub scheduled: u64,
    /// Leakage violations against the true wiretap channel.
    pub leakage: u64,
    /// Violations where the bound covered the true error (None: not recorded).
    pub leakage_covered: Option<u64>,
}

impl RunRow {
    fn is_default_setting(&self) -> bool {
        (self.lambda - 0.5).abs() < 1e-12 && self.look_ahead == 5 && self.omega == 0.0
    }
}

/// One scenario's section of `summary.md` and the figures read off it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSection {
    /// The scenario's name.
    pub name: String,
    /// Claims holding with 95 % confidence, of how many, and of claims 1-8.
    pub claims: (usize, usize, usize),
    /// The tracker's prediction NEES on the straight legs and after the turns (as printed).
    pub nees: (String, String),
    /// Bound / error over the slots of ISNC at lambda = 0.5, L = 5, omega = 0 (as printed).
    pub bound_over_error: String,
    /// The section's text after its heading.
    pub body: String,
}

/// What `isnc reproduce` wrote into one output folder, as `isnc results` reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reproduction {
    /// The summary's opening paragraph after its title (how the numbers are made and judged).
    pub method: String,
    /// The scenarios in the summary's order.
    pub scenarios: Vec<ScenarioSection>,
    /// Every run of `runs.csv`.
    pub runs: Vec<RunRow>,
}

fn malformed(file: &str, message: impl std::fmt::Display) -> Error {
    Error::Argument {
        name: "--from",
        message: format!("{file}: {message} (not what `isnc reproduce` writes?)"),
    }
}

impl Reproduction {
    /// Reads `summary.md` and `runs.csv` of the reproduction written into `dir`.
    pub fn load(dir: &Path) -> Result<Self> {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))
        };
        Self::parse(&read("summary.md")?, &read("runs.csv")?)
    }

    /// Parses the texts of `summary.md` and `runs.csv`.
    pub fn parse(summary: &str, runs_csv: &str) -> Result<Self> {
        let mut parts = summary.split("\n## ");
        let head = parts.next().unwrap_or_default();
        let method = head
            .split("\n\n")
            .nth(1)
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .ok_or_else(|| malformed("summary.md", "no paragraph after the title"))?
            .to_string();
        let mut scenarios = Vec::new();
        for part in parts {
            let Some(rest) = part.strip_prefix("Scenario `") else {
                continue;
            };
            let (heading, body) = rest.split_once('\n').unwrap_or((rest, ""));
            scenarios.push(section(heading, body)?);
        }
        if scenarios.is_empty() {
            return Err(malformed("summary.md", "no scenario section"));
        }
        Ok(Self {
            method,
            scenarios,
            runs: parse_runs(runs_csv)?,
        })
    }

    /// The runs of scenario `name` itself (not its variants).
    fn base_runs<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a RunRow> + 'a {
        self.runs
            .iter()
            .filter(move |r| r.scenario == name && r.variant == name)
    }

    /// The `isnc reproduce` command that makes this reproduction (flags at their defaults left
    /// out), writing into `out`.
    pub fn command(&self, out: &str) -> String {
        let mut cmd = String::from("isnc reproduce");
        let names: Vec<&str> = self.scenarios.iter().map(|s| s.name.as_str()).collect();
        if names != DEFAULT_SCENARIOS {
            let _ = write!(cmd, " --scenarios {}", names.join(","));
        }
        let seeds: BTreeMap<&str, Vec<u64>> = names
            .iter()
            .map(|n| {
                let mut s: Vec<u64> = self.base_runs(n).map(|r| r.seed).collect();
                s.sort_unstable();
                s.dedup();
                (*n, s)
            })
            .collect();
        let count = seeds.values().map(Vec::len).max().unwrap_or(0);
        if count != super::reproduce::DEFAULT_SEEDS {
            let _ = write!(cmd, " --seeds {count}");
        }
        // --seed S when every scenario starts at S and S is not each one's own seed.
        let firsts: Vec<Option<u64>> = seeds.values().map(|s| s.first().copied()).collect();
        let own = names.iter().all(|n| {
            Scenario::preset(n).ok().map(|s| s.seed)
                == seeds.get(n).and_then(|s| s.first().copied())
        });
        if let Some(Some(first)) = firsts.first() {
            if !own && firsts.iter().all(|f| *f == Some(*first)) {
                let _ = write!(cmd, " --seed {first}");
            }
        }
        if self.runs.iter().any(|r| r.allocator == "Sdp") {
            cmd.push_str(" --allocator sdp");
        }
        if out != "out/reproduce" {
            let _ = write!(cmd, " --out {out}");
        }
        cmd
    }

    /// `docs/results.md`: the command lines, the key numbers, the rates per scheme and every
    /// scenario's section of the summary; `from` is the reproduction's folder as the reader
    /// should type it (e.g. `out/reproduce`).
    pub fn markdown(&self, from: &str) -> String {
        let mut md = String::from("# Results\n\n");
        let _ = writeln!(
            md,
            "<!-- Generated by `isnc results`; do not edit by hand: regenerate instead. -->\n\n\
             Measured by\n\n```\n{}\nisnc results --from {from} > docs/results.md\n```\n\n\
             (the first writes `summary.md`, `runs.csv`, `series/` and the figures into `{from}`; \
             the second makes this file from `summary.md` and `runs.csv`). Run both again after a \
             change that can move a number. {}\n",
            self.command(from),
            self.method
        );
        md.push_str("## Key numbers\n\n");
        md.push_str(
            "ISNC and GS at lambda = 0.5, L = 5, omega = 0 (the per-user average rate over the K \
             users, bit/s/Hz), mean ± 95 % Student-t over the seeds, ISNC / GS from the per-seed \
             ratio; the leakage over every run of the scenario (violations per scheduled \
             user-slot, Wilson 95 %) and the violations where the bound covered the true \
             prediction error (allocator defects); the prediction's position NEES of ISNC (3 \
             expected); the bound's size sigma_h^2 over the true error |h_be - h^_be|^2 \
             (geometric mean over ISNC's slots).\n\n\
             | scenario | claims holding | ISNC rate | GS rate | ISNC / GS | ISNC NMSE | leakage rate | covered violations | NEES straight / turn | bound / error |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for s in &self.scenarios {
            let by = |scheme: &str| -> BTreeMap<u64, &RunRow> {
                self.base_runs(&s.name)
                    .filter(|r| r.scheme == scheme && r.is_default_setting())
                    .map(|r| (r.seed, r))
                    .collect()
            };
            let (isnc, gs) = (by("ISNC"), by("GS"));
            let iv = |m: &BTreeMap<u64, &RunRow>, f: fn(&RunRow) -> f64| {
                Interval::of(&m.values().map(|r| f(r)).collect::<Vec<_>>())
            };
            let ratio: Vec<f64> = isnc
                .iter()
                .filter_map(|(seed, i)| gs.get(seed).map(|g| i.rate / g.rate))
                .collect();
            let (leak, covered) = leakage(self.base_runs(&s.name));
            let _ = writeln!(
                md,
                "| `{}` | {} of {} ({} of 1-8) | {} | {} | {} | {} | {} | {} | {} / {} | {} |",
                s.name,
                s.claims.0,
                s.claims.1,
                s.claims.2,
                shown(&iv(&isnc, |r| r.rate), 3),
                shown(&iv(&gs, |r| r.rate), 3),
                shown(&Interval::of(&ratio), 3),
                shown(&iv(&isnc, |r| r.nmse), 4),
                leak.show(),
                covered,
                s.nees.0,
                s.nees.1,
                s.bound_over_error
            );
        }
        md.push_str(
            "\n## Rates per scheme\n\nlambda = 0.5, L = 5, omega = 0; mean ± 95 % over the \
             seeds; the leakage pooled over the seeds (Wilson 95 %).\n\n",
        );
        for s in &self.scenarios {
            let _ = writeln!(
                md,
                "`{}`:\n\n| scheme | rate (bit/s/Hz, per user) | rate per served user-slot | served users per slot | NMSE (lin) | position error (m) | leakage rate |\n|---|---|---|---|---|---|---|",
                s.name
            );
            for scheme in SCHEMES.iter().map(|s| s.label) {
                let rs: Vec<&RunRow> = self
                    .base_runs(&s.name)
                    .filter(|r| r.scheme == scheme && r.is_default_setting())
                    .collect();
                if rs.is_empty() {
                    continue;
                }
                let iv = |f: fn(&RunRow) -> f64| {
                    Interval::of(&rs.iter().map(|r| f(r)).collect::<Vec<_>>())
                };
                let (leak, _) = leakage(rs.iter().copied());
                let _ = writeln!(
                    md,
                    "| {scheme} | {} | {} | {} | {} | {} | {} |",
                    shown(&iv(|r| r.rate), 3),
                    shown(&iv(|r| r.rate_per_served), 3),
                    shown(&iv(|r| r.served), 2),
                    shown(&iv(|r| r.nmse), 4),
                    shown(&iv(|r| r.pos_err_m), 3),
                    leak.show()
                );
            }
            md.push('\n');
        }
        for s in &self.scenarios {
            let _ = writeln!(
                md,
                "## Scenario `{}`: {} of {} claims hold with 95 % confidence ({} of claims 1-8)\n",
                s.name, s.claims.0, s.claims.1, s.claims.2
            );
            md.push_str(s.body.trim());
            md.push_str("\n\n");
        }
        md.push_str(
            "## Measured by other commands\n\nThe firmware's instruction counts, flash and stack \
             (`isnc firmware-report`), the allocators against each other (`isnc check \
             allocation`), the faults (`isnc stress`), the calibration map (`isnc calibrate`), \
             the bound (`isnc check bound`) and the host benches (`cargo bench`) are not made \
             from a reproduction; [measurements.md](measurements.md) keeps their tables, each \
             with the command and the commit it was measured at.\n",
        );
        md
    }
}

/// "mean ± half" with `digits` decimals, `-` for no values.
fn shown(iv: &Interval, digits: usize) -> String {
    if iv.n == 0 || !iv.mean.is_finite() {
        "-".into()
    } else {
        iv.show(digits)
    }
}

/// The leakage of `runs` (Wilson 95 %) and the covered violations (`-` where not recorded).
fn leakage<'a>(runs: impl Iterator<Item = &'a RunRow>) -> (Proportion, String) {
    let (mut v, mut n, mut covered, mut any) = (0, 0, 0, false);
    for r in runs {
        v += r.leakage;
        n += r.scheduled;
        if let Some(c) = r.leakage_covered {
            covered += c;
            any = true;
        }
    }
    let covered = if any { covered.to_string() } else { "-".into() };
    (Proportion::wilson(v, n), covered)
}

/// A scenario's section: `heading` is the rest of "## Scenario `NAME`: H of M claims hold ...
/// (E of claims 1-8)".
fn section(heading: &str, body: &str) -> Result<ScenarioSection> {
    let bad = |what: &str| malformed("summary.md", format!("{what} in `## Scenario {heading}`"));
    let (name, rest) = heading.split_once('`').ok_or_else(|| bad("no name"))?;
    let numbers: Vec<usize> = rest
        .split(|c: char| !c.is_ascii_digit())
        .filter(|t| !t.is_empty())
        .filter_map(|t| t.parse().ok())
        .collect();
    // H, M, 95, E, 1, 8.
    let [held, of, _, held8, ..] = numbers[..] else {
        return Err(bad("no claim counts"));
    };
    let after = |marker: &str| -> Result<String> {
        body.split_once(marker)
            .and_then(|(_, t)| t.split_whitespace().next())
            .map(|t| t.trim_end_matches([',', '.', ';']).to_string())
            .ok_or_else(|| bad(&format!("no {marker:?}")))
    };
    let consistency = body
        .split_once("**Tracker consistency**")
        .map(|(_, t)| t)
        .ok_or_else(|| bad("no tracker consistency"))?;
    let after_in = |text: &str, marker: &str| -> Result<String> {
        text.split_once(marker)
            .and_then(|(_, t)| t.split_whitespace().next())
            .map(|t| t.trim_end_matches([',', '.', ';']).to_string())
            .ok_or_else(|| bad(&format!("no {marker:?}")))
    };
    Ok(ScenarioSection {
        name: name.to_string(),
        claims: (held, of, held8),
        nees: (
            after_in(consistency, "straight legs ")?,
            after_in(consistency, "after each turn ")?,
        ),
        bound_over_error: after("the default input): ")?,
        body: body.to_string(),
    })
}

fn parse_runs(text: &str) -> Result<Vec<RunRow>> {
    // The schema lines at the top start with '#' (docs/outputs.md).
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| malformed("runs.csv", "empty"))?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| malformed("runs.csv", format!("no column {name}")))
    };
    let c = [
        "scenario",
        "variant",
        "seed",
        "scheme",
        "lambda",
        "L",
        "omega",
        "allocator",
        "mean_nmse_lin",
        "mean_pos_err_m",
        "avg_rate",
        "rate_per_served",
        "mean_served",
        "scheduled_user_slots",
        "leakage_violations",
        "leakage_violations_covered",
    ]
    .map(col);
    let c: Vec<usize> = c.into_iter().collect::<Result<_>>()?;
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = |what: &str| malformed("runs.csv", format!("line {}: {what}", i + 2));
        let get = |k: usize| f.get(c[k]).copied().ok_or_else(|| bad("too few fields"));
        fn num<T: std::str::FromStr>(s: &str, bad: impl Fn(&str) -> Error) -> Result<T> {
            s.parse()
                .map_err(|_| bad(&format!("{s:?} is not a number")))
        }
        rows.push(RunRow {
            scenario: get(0)?.to_string(),
            variant: get(1)?.to_string(),
            seed: num(get(2)?, bad)?,
            scheme: get(3)?.to_string(),
            lambda: num(get(4)?, bad)?,
            look_ahead: num(get(5)?, bad)?,
            omega: num(get(6)?, bad)?,
            allocator: get(7)?.to_string(),
            nmse: num(get(8)?, bad)?,
            pos_err_m: num(get(9)?, bad)?,
            rate: num(get(10)?, bad)?,
            rate_per_served: num(get(11)?, bad)?,
            served: num(get(12)?, bad)?,
            scheduled: num(get(13)?, bad)?,
            leakage: num(get(14)?, bad)?,
            leakage_covered: match get(15)? {
                "" => None,
                s => Some(num(s, bad)?),
            },
        });
    }
    Ok(rows)
}
