//! `isnc stress`: the closed loop (ISNC or another scheme, `--scheme`; paper scenario, lambda =
//! 0.5, L = 5) under the fault
//! grid of [`crate::sim::fault`]: every [`FaultKind`] at its three severities, each over `--seeds`
//! world seeds, plus the fault-free runs of the same seeds; run in parallel.
//!
//! Per run it measures the tracking (position error in and after the fault, track losses,
//! [`fault::recovered`]), the service (securely served users in the fault window), the leakage
//! against the TRUE effective wiretap channel, split by whether the slot's bound covered the true
//! prediction error |h_be - h^_be|^2 <= sigma_h^2 (a violation in a covered slot is a defect of
//! the robust allocation; an uncovered one is the bound's outage, e.g. under a fault the I-UAV
//! cannot see), the slots with a core error, and panics.
//!
//! A track loss is a position error above [`LOSS_M`] for more than [`LOSS_SLOTS`] consecutive
//! slots; its length is the number of slots until the error is below [`LOSS_M`] again.

use crate::error::Error;
use crate::figure::{Figure, Series, Style};
use crate::output::{ensure_dir, write_atomic};
use crate::scenario::Scenario;
use crate::sim::closed_loop::{self, Allocator, RunConfig};
use crate::sim::fault::{self, FaultKind};
use crate::sim::metrics::SlotMetrics;
use crate::sim::schemes::Scheme;
use crate::sim::world::Faults;
use crate::Result;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Position error (m) above which a slot counts toward a track loss.
pub(super) const LOSS_M: f64 = 10.0;
/// Consecutive slots above [`LOSS_M`] that make a track loss.
pub(super) const LOSS_SLOTS: usize = 10;
/// Largest `--seeds`.
pub(super) const MAX_SEEDS: usize = 1000;

/// Arguments of `isnc stress`.
#[derive(Debug, Clone, clap::Args)]
pub(super) struct StressArgs {
    /// Output folder (stress.md, stress.csv, figures).
    #[arg(long, default_value = "out/stress")]
    pub out: PathBuf,
    /// First world seed (default: the scenario's); the runs use seed, seed + 1, ...
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of world seeds per setting (1..=1000).
    #[arg(long, default_value_t = 5)]
    pub seeds: usize,
    /// Fault kinds to run, comma-separated ids (default: all; see README).
    #[arg(long, value_delimiter = ',')]
    pub kinds: Vec<String>,
    /// Run only slots 1..=SLOTS of each run (default: the scenario's N; at least 12).
    #[arg(long)]
    pub slots: Option<usize>,
    /// The scheme flown (an id of the one list: isnc, gs, wns, scss, isnc-set).
    #[arg(long, default_value = "isnc")]
    pub scheme: String,
}

/// One run of the grid: a fault kind and level (`None`: the fault-free run) and a seed.
#[derive(Debug, Clone, Copy)]
struct Job {
    kind: Option<FaultKind>,
    level: usize,
    seed: u64,
}

/// What one run measured.
#[derive(Debug, Clone, Default)]
pub(super) struct RunStats {
    /// The run panicked.
    pub panicked: bool,
    /// The run stopped with an error (outside the core's fallbacks).
    pub error: Option<String>,
    /// Whether the track recovered after the fault ([`fault::recovered`]).
    pub recovered: bool,
    /// Mean position error (m) in the fault's slots.
    pub err_fault_m: f64,
    /// Mean position error (m) after the fault.
    pub err_after_m: f64,
    /// Track losses (lengths in slots).
    pub track_losses: Vec<usize>,
    /// Mean securely served users in the fault's slots.
    pub served_fault: f64,
    /// Mean securely served users over the run.
    pub served_run: f64,
    /// Leakage violations in slots whose bound covered the true prediction error.
    pub leaks_covered: usize,
    /// Leakage violations in slots whose bound did not cover it.
    pub leaks_uncovered: usize,
    /// Leakage violations in slots without a recorded coverage (no allocation problem).
    pub leaks_unjudged: usize,
    /// Slots whose coverage was recorded, and how many were covered.
    pub coverage: (usize, usize),
    /// Slots with a core error (a fallback or a rejected update).
    pub error_slots: usize,
    /// Per-slot position error (m).
    pub errors_m: Vec<f64>,
}

impl RunStats {
    /// The measurements of a run's slots for a fault whose slots are `first..=last`.
    pub(super) fn of(slots: &[SlotMetrics], first: usize, last: usize) -> Self {
        let errors_m: Vec<f64> = slots.iter().map(position_error).collect();
        let summary = crate::sim::metrics::summarize(slots, 1);
        let mean = |xs: Vec<f64>| {
            if xs.is_empty() {
                0.0
            } else {
                xs.iter().sum::<f64>() / xs.len() as f64
            }
        };
        let in_fault = |s: &&SlotMetrics| s.n >= first && s.n <= last;
        let count = |c: Option<bool>| -> usize {
            slots
                .iter()
                .filter(|s| s.bound_covered == c)
                .map(|s| s.leakage_violations)
                .sum()
        };
        Self {
            panicked: false,
            error: None,
            recovered: fault::recovered(&errors_m, last),
            err_fault_m: mean(slots.iter().filter(in_fault).map(position_error).collect()),
            err_after_m: mean(
                slots
                    .iter()
                    .filter(|s| s.n > last)
                    .map(position_error)
                    .collect(),
            ),
            track_losses: track_losses(slots),
            served_fault: mean(
                slots
                    .iter()
                    .filter(in_fault)
                    .map(|s| s.served as f64)
                    .collect(),
            ),
            served_run: mean(slots.iter().map(|s| s.served as f64).collect()),
            leaks_covered: count(Some(true)),
            leaks_uncovered: count(Some(false)),
            leaks_unjudged: count(None),
            coverage: summary.coverage_slots,
            error_slots: summary.errors,
            errors_m,
        }
    }

    fn failed(panicked: bool, error: String) -> Self {
        Self {
            panicked,
            error: Some(error),
            ..Self::default()
        }
    }
}

/// |q_e - q^_e| of a slot (m).
fn position_error(s: &SlotMetrics) -> f64 {
    (0..3)
        .map(|i| (s.q_e[i] - s.q_e_hat[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Track losses of a run and their lengths (slots).
pub(super) fn track_losses(slots: &[SlotMetrics]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < slots.len() {
        if position_error(&slots[i]) > LOSS_M {
            let start = i;
            while i < slots.len() && position_error(&slots[i]) > LOSS_M {
                i += 1;
            }
            if i - start > LOSS_SLOTS {
                out.push(i - start);
            }
        } else {
            i += 1;
        }
    }
    out
}

/// The totals of a stress run (the last line).
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Totals {
    /// Fault kinds run.
    pub kinds: usize,
    /// Runs (fault-free runs included).
    pub runs: usize,
    /// Runs that panicked.
    pub panics: usize,
    /// Runs that stopped with an error.
    pub run_errors: usize,
    /// Runs that recovered ([`fault::recovered`]).
    pub recovered: usize,
    /// Track losses over all runs.
    pub track_losses: usize,
    /// Leakage violations, all.
    pub leakage_violations: usize,
    /// Leakage violations in covered slots (must be 0).
    pub leakage_violations_covered: usize,
    /// Leakage violations in uncovered slots.
    pub leakage_violations_uncovered: usize,
    /// Leakage violations in slots without a recorded coverage.
    pub leakage_violations_unjudged: usize,
}

impl Totals {
    /// The `key=value` last line.
    pub(super) fn line(&self, seconds: f64) -> String {
        format!(
            "panics={} kinds={} runs={} recovered={} leakage_violations_covered={} \
             leakage_violations_uncovered={} leakage_violations_unjudged={} leakage_violations={} \
             track_losses={} run_errors={} seconds={seconds:.1}",
            self.panics,
            self.kinds,
            self.runs,
            self.recovered,
            self.leakage_violations_covered,
            self.leakage_violations_uncovered,
            self.leakage_violations_unjudged,
            self.leakage_violations,
            self.track_losses,
            self.run_errors,
        )
    }
}

/// The kinds named in `ids` (all when empty); an unknown id is an error naming `--kinds`.
pub(super) fn parse_kinds(ids: &[String]) -> Result<Vec<FaultKind>> {
    if ids.is_empty() {
        return Ok(FaultKind::ALL.to_vec());
    }
    let mut out = Vec::new();
    for id in ids {
        let k = FaultKind::from_id(id.trim()).ok_or_else(|| Error::Argument {
            name: "--kinds",
            message: format!(
                "unknown fault kind `{id}`; known: {}",
                FaultKind::ALL.map(FaultKind::id).join(", ")
            ),
        })?;
        if !out.contains(&k) {
            out.push(k);
        }
    }
    Ok(out)
}

/// The grid's results: per job, its stats; and the totals.
pub(super) struct Grid {
    /// The scheme flown.
    scheme: &'static Scheme,
    jobs: Vec<Job>,
    stats: Vec<RunStats>,
    slots: usize,
    /// Totals over the grid.
    pub totals: Totals,
}

/// Runs the grid of `args` on the paper scenario (no files written).
pub(super) fn run_grid(args: &StressArgs) -> Result<Grid> {
    let sc = Scenario::preset("paper")?;
    if args.seeds == 0 || args.seeds > MAX_SEEDS {
        return Err(Error::Argument {
            name: "--seeds",
            message: format!("must be in 1..={MAX_SEEDS}, got {}", args.seeds),
        });
    }
    let n = sc.params().slots;
    let slots = args.slots.unwrap_or(n);
    if !(12..=n).contains(&slots) {
        return Err(Error::Argument {
            name: "--slots",
            message: format!("must be in 12..={n} (the scenario's N), got {slots}"),
        });
    }
    let kinds = parse_kinds(&args.kinds)?;
    let scheme = Scheme::named(&args.scheme, "--scheme")?;
    let seed0 = args.seed.unwrap_or(sc.seed);
    let mut jobs = Vec::new();
    for s in 0..args.seeds as u64 {
        let seed = seed0.wrapping_add(s);
        jobs.push(Job {
            kind: None,
            level: 0,
            seed,
        });
        for &k in &kinds {
            for level in 0..FaultKind::SEVERITIES {
                jobs.push(Job {
                    kind: Some(k),
                    level,
                    seed,
                });
            }
        }
    }
    eprintln!(
        "isnc stress: {} fault kinds x {} severities x {} seeds (+ fault-free), {} runs of {slots} slots",
        kinds.len(),
        FaultKind::SEVERITIES,
        args.seeds,
        jobs.len()
    );
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(crate::progress::style(
        "stress [{bar:30}] {pos}/{len} runs, {elapsed} ({eta} left)",
    ));
    let stats: Vec<RunStats> = jobs
        .par_iter()
        .map(|job| {
            let s = run_job(&sc, scheme, job, slots);
            bar.inc(1);
            s
        })
        .collect();
    bar.finish_and_clear();
    let mut t = Totals {
        kinds: kinds.len(),
        runs: jobs.len(),
        ..Totals::default()
    };
    for s in &stats {
        t.panics += usize::from(s.panicked);
        t.run_errors += usize::from(s.error.is_some() && !s.panicked);
        t.recovered += usize::from(s.recovered);
        t.track_losses += s.track_losses.len();
        t.leakage_violations_covered += s.leaks_covered;
        t.leakage_violations_uncovered += s.leaks_uncovered;
        t.leakage_violations_unjudged += s.leaks_unjudged;
    }
    t.leakage_violations = t.leakage_violations_covered
        + t.leakage_violations_uncovered
        + t.leakage_violations_unjudged;
    Ok(Grid {
        scheme,
        jobs,
        stats,
        slots,
        totals: t,
    })
}

/// The fault slots first..=last of `job` in a run of `slots` slots (the fault-free run: the
/// fault window).
fn fault_slots(job: &Job, slots: usize) -> (usize, usize) {
    let (start, len) = fault::window(slots);
    match job.kind {
        Some(k) => (start, k.last_slot(job.level, slots)),
        None => (start, start + len - 1),
    }
}

fn run_job(sc: &Scenario, scheme: &'static Scheme, job: &Job, slots: usize) -> RunStats {
    let faults = job
        .kind
        .map_or_else(Faults::default, |k| k.faults(job.level, slots));
    let cfg = RunConfig {
        scenario: sc.name.clone(),
        scheme,
        chase: 0.5,
        look_ahead: 5,
        omega: 0.0,
        allocator: Allocator::Core,
        seed: job.seed,
        faults,
    };
    let r = std::panic::catch_unwind(|| {
        closed_loop::run_until(sc, &cfg, slots, &mut closed_loop::Ignore)
    });
    let (first, last) = fault_slots(job, slots);
    match r {
        Ok(Ok(m)) => RunStats::of(&m, first, last),
        Ok(Err(e)) => RunStats::failed(false, e.to_string()),
        Err(_) => RunStats::failed(true, "panic".into()),
    }
}

/// Runs `isnc stress`.
pub(super) fn run(args: &StressArgs) -> Result<ExitCode> {
    ensure_dir(&args.out)?;
    let start = std::time::Instant::now();
    let grid = run_grid(args)?;
    let seconds = start.elapsed().as_secs_f64();
    report(&grid, args, seconds)?;
    let t = &grid.totals;
    println!("{}", t.line(seconds));
    Ok(if t.panics == 0 && t.leakage_violations_covered == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Per (kind, level): the indices of its runs.
fn settings(grid: &Grid) -> Vec<(Option<FaultKind>, usize, Vec<usize>)> {
    let mut out: Vec<(Option<FaultKind>, usize, Vec<usize>)> = Vec::new();
    for (i, j) in grid.jobs.iter().enumerate() {
        match out
            .iter_mut()
            .find(|(k, l, _)| *k == j.kind && *l == j.level)
        {
            Some((_, _, v)) => v.push(i),
            None => out.push((j.kind, j.level, vec![i])),
        }
    }
    out
}

fn report(grid: &Grid, args: &StressArgs, seconds: f64) -> Result<()> {
    let mut md = format!(
        "# isnc stress: the closed loop under faults (paper scenario, {}, lambda = 0.5, L = 5)\n\n\
         {} runs of {} slots, {seconds:.1} s. Fault window: slots {}..={} (bursts and manoeuvres \
         start there). Recovered: position error < {} m for {} consecutive slots within {} slots \
         after the fault's last slot. Leakage against the true effective wiretap channel, split \
         by whether the slot's bound covered the true prediction error. Means over the seeds.\n\n\
         | fault | severity | recovered | pos. err. in fault (m) | after (m) | served in fault | \
         served (run) | leak. covered | leak. uncovered | bound coverage | core-error slots | \
         run errors | panics |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        grid.scheme.label,
        grid.totals.runs,
        grid.slots,
        fault::window(grid.slots).0,
        fault::window(grid.slots).0 + fault::window(grid.slots).1 - 1,
        fault::TRACK_OK_M,
        fault::SETTLE_SLOTS,
        fault::RECOVERY_SLOTS,
    );
    let mut csv = format!(
        "# isnc stress: stress.csv, one row per run: a fault kind at one severity and one seed \
         (docs/outputs.md). fault: the kind's id\n\
         # (none: the fault-free runs); severity: its parameter in the kind's unit (stress.md); \
         recovered: position error < {} m for\n\
         # {} consecutive slots within {} slots after the fault's last slot (fault window from slot {}); \
         err_fault_m, err_after_m: mean position\n\
         # error (m) in and after the fault's slots; track_losses: how many; served_fault, served_run: \
         mean securely served users in\n\
         # the fault's slots and over the run; leaks_*: leakage violations (true wiretap channel) in \
         slots whose bound covered the\n\
         # true prediction error, did not, or had no coverage recorded; coverage_slots, covered_slots: \
         slots with a recorded coverage,\n\
         # and covered; error_slots: slots with a core error; panicked (true/false); run_error: the \
         run's error (commas as ;).\n\
         fault,severity,seed,recovered,err_fault_m,err_after_m,track_losses,served_fault,served_run,\
         leaks_covered,leaks_uncovered,leaks_unjudged,coverage_slots,covered_slots,error_slots,panicked,run_error\n",
        fault::TRACK_OK_M,
        fault::SETTLE_SLOTS,
        fault::RECOVERY_SLOTS,
        fault::window(grid.slots).0,
    );
    for (j, s) in grid.jobs.iter().zip(&grid.stats) {
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.4},{:.4},{},{:.3},{:.3},{},{},{},{},{},{},{},{}",
            j.kind.map_or("none", FaultKind::id),
            j.kind.map_or(0.0, |k| k.severity(j.level)),
            j.seed,
            s.recovered,
            s.err_fault_m,
            s.err_after_m,
            s.track_losses.len(),
            s.served_fault,
            s.served_run,
            s.leaks_covered,
            s.leaks_uncovered,
            s.leaks_unjudged,
            s.coverage.0,
            s.coverage.1,
            s.error_slots,
            s.panicked,
            s.error.clone().unwrap_or_default().replace(',', ";")
        );
    }
    let mut fig = Figure::new(
        "Position error under the strongest setting of each fault (first seed)",
        "slot n",
        "log10 error (m)",
    );
    for (kind, level, idx) in settings(grid) {
        let runs: Vec<&RunStats> = idx.iter().map(|&i| &grid.stats[i]).collect();
        let ok: Vec<&&RunStats> = runs.iter().filter(|s| s.error.is_none()).collect();
        let mean = |f: &dyn Fn(&RunStats) -> f64| {
            if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|s| f(s)).sum::<f64>() / ok.len() as f64
            }
        };
        let sum = |f: &dyn Fn(&RunStats) -> usize| runs.iter().map(|s| f(s)).sum::<usize>();
        let (rec, cov) = (sum(&|s| s.coverage.0), sum(&|s| s.coverage.1));
        let severity = kind.map_or("-".to_string(), |k| {
            format!("{} {}", k.severity(level), k.unit())
        });
        let cell = |x: f64| {
            if x.is_finite() {
                format!("{x:.2}")
            } else {
                "-".into()
            }
        };
        let _ = writeln!(
            md,
            "| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            kind.map_or("none", FaultKind::id),
            severity,
            sum(&|s| usize::from(s.recovered)),
            runs.len(),
            cell(mean(&|s| s.err_fault_m)),
            cell(mean(&|s| s.err_after_m)),
            cell(mean(&|s| s.served_fault)),
            cell(mean(&|s| s.served_run)),
            sum(&|s| s.leaks_covered),
            sum(&|s| s.leaks_uncovered) + sum(&|s| s.leaks_unjudged),
            if rec == 0 {
                "-".to_string()
            } else {
                format!("{:.1} %", 100.0 * cov as f64 / rec as f64)
            },
            sum(&|s| s.error_slots),
            sum(&|s| usize::from(s.error.is_some() && !s.panicked)),
            sum(&|s| usize::from(s.panicked)),
        );
        if level + 1 == FaultKind::SEVERITIES || kind.is_none() {
            if let Some(first) = runs.first().filter(|s| s.error.is_none()) {
                let pts = first
                    .errors_m
                    .iter()
                    .enumerate()
                    .map(|(i, e)| ((i + 1) as f64, e.max(1e-4).log10()))
                    .collect();
                let name = kind.map_or("none", FaultKind::id);
                fig = fig.with(Series::new(name, pts, Style::Line));
            }
        }
    }
    let failures: Vec<String> = grid
        .jobs
        .iter()
        .zip(&grid.stats)
        .filter_map(|(j, s)| {
            s.error.as_ref().map(|e| {
                format!(
                    "* {} level {} seed {}: {e}",
                    j.kind.map_or("none", FaultKind::id),
                    j.level + 1,
                    j.seed
                )
            })
        })
        .collect();
    if !failures.is_empty() {
        let _ = writeln!(md, "\nRuns that stopped:\n\n{}", failures.join("\n"));
    }
    let _ = writeln!(md, "\n`{}`", grid.totals.line(seconds));
    write_atomic(&args.out.join("stress.md"), md.as_bytes())?;
    write_atomic(&args.out.join("stress.csv"), csv.as_bytes())?;
    fig.save(&args.out.join("stress-error"))?;
    print!("{md}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_grid_has_no_panics_and_no_covered_leakage() {
        let args = StressArgs {
            out: PathBuf::from("unused"),
            seed: Some(3),
            seeds: 1,
            kinds: [
                "echo-nan",
                "ins-nonfinite",
                "failed-elements",
                "deadline-miss",
            ]
            .map(String::from)
            .to_vec(),
            slots: Some(60),
            scheme: "isnc".into(),
        };
        let g = run_grid(&args).unwrap();
        let t = &g.totals;
        assert_eq!((t.kinds, t.runs), (4, 13));
        assert_eq!(t.panics, 0, "{t:?}");
        assert_eq!(t.run_errors, 0, "{t:?}");
        assert_eq!(t.leakage_violations_covered, 0, "{t:?}");
        // The non-finite inputs reach the core and are rejected there (core-error slots).
        let nan_errors: usize = g
            .jobs
            .iter()
            .zip(&g.stats)
            .filter(|(j, _)| j.kind == Some(FaultKind::EchoNan) && j.level == 2)
            .map(|(_, s)| s.error_slots)
            .sum();
        assert!(
            nan_errors > 0,
            "every echo NaN in the window: errors expected"
        );
        let line = t.line(0.0);
        for key in [
            "panics=0 ",
            "kinds=4 ",
            "runs=13 ",
            "recovered=",
            "leakage_violations_covered=0 ",
        ] {
            assert!(line.contains(key), "{line}");
        }
        // ISNC-E under the same faults: no panics, no leakage where its set held the error.
        let e = run_grid(&StressArgs {
            scheme: "isnc-set".into(),
            ..args
        })
        .unwrap();
        assert_eq!(e.scheme.id, "isnc-set");
        assert_eq!(
            (e.totals.panics, e.totals.run_errors),
            (0, 0),
            "{:?}",
            e.totals
        );
        assert_eq!(e.totals.leakage_violations_covered, 0, "{:?}", e.totals);
    }

    #[test]
    fn bad_arguments_name_their_flag() {
        let mut args = StressArgs {
            out: PathBuf::from("unused"),
            seed: None,
            seeds: 0,
            kinds: vec![],
            slots: None,
            scheme: "isnc".into(),
        };
        let e = run_grid(&args).err().unwrap().to_string();
        assert!(e.contains("--seeds"), "{e}");
        args.seeds = 1;
        args.scheme = "genius".into();
        let e = run_grid(&args).err().unwrap().to_string();
        assert!(e.contains("--scheme") && e.contains("isnc-set"), "{e}");
        args.scheme = "isnc".into();
        args.seeds = 1;
        args.slots = Some(5);
        let e = run_grid(&args).err().unwrap().to_string();
        assert!(e.contains("--slots"), "{e}");
        args.slots = None;
        args.kinds = vec!["nope".into()];
        let e = run_grid(&args).err().unwrap().to_string();
        assert!(e.contains("--kinds") && e.contains("echo-nan"), "{e}");
    }
}
