//! `isnc stress`: the closed loop (ISNC, paper scenario, lambda = 0.5, L = 5) under a grid of
//! injected faults ([`crate::world::Faults`]), measured: track losses and recovery, leakage with
//! the true channel, invalid navigation slots, errors returned by the core, panics.
//!
//! A track loss is a position error above [`LOSS_M`] for more than [`LOSS_SLOTS`] consecutive
//! slots; its recovery time is the number of slots from the loss's first slot until the error is
//! below [`LOSS_M`] again (runs that never recover count to the end).

use crate::closed_loop::{self, Allocator, RunConfig, Scheme};
use crate::figure::{Figure, Series, Style};
use crate::metrics::SlotMetrics;
use crate::output::{ensure_dir, write_atomic};
use crate::scenario::Scenario;
use crate::world::Faults;
use crate::Result;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Position error (m) above which a slot counts toward a track loss.
pub const LOSS_M: f64 = 10.0;
/// Consecutive slots above [`LOSS_M`] that make a track loss.
pub const LOSS_SLOTS: usize = 10;

/// Arguments of `isnc stress`.
#[derive(Debug, clap::Args)]
pub struct StressArgs {
    /// Output folder (stress.md, stress.csv, figures).
    #[arg(long, default_value = "out/stress")]
    pub out: PathBuf,
    /// Seed of the world (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
}

/// The fault grid: (name, faults).
pub fn grid() -> Vec<(String, Faults)> {
    let none = Faults::default();
    let mut g = vec![("none".to_string(), none)];
    for p in [0.1, 0.3, 0.5] {
        g.push((
            format!("missed echoes p={p}"),
            Faults {
                missed_echo_prob: p,
                ..none
            },
        ));
    }
    for p in [0.05, 0.2] {
        g.push((
            format!("outliers p={p} x10 (t2)"),
            Faults {
                outlier_prob: p,
                outlier_scale: 10.0,
                ..none
            },
        ));
    }
    for (q, v) in [(0.5, 0.1), (2.0, 0.5)] {
        g.push((
            format!("INS error {q} m / {v} m/s"),
            Faults {
                ins_position_sd: q,
                ins_velocity_sd: v,
                ..none
            },
        ));
    }
    for len in [5, 15, 30] {
        g.push((
            format!("burst of {len} lost slots at n=60"),
            Faults {
                burst_start: 60,
                burst_len: len,
                ..none
            },
        ));
    }
    g.push((
        "sharp detour 30 m over 8 slots at n=80".to_string(),
        Faults {
            manoeuvre_slot: 80,
            detour_m: 30.0,
            manoeuvre_len: 8,
            ..none
        },
    ));
    g.push((
        "speed x2 from n=80".to_string(),
        Faults {
            manoeuvre_slot: 80,
            speed_factor: 2.0,
            ..none
        },
    ));
    g
}

/// Track losses of a run and their recovery times (slots).
pub fn track_losses(slots: &[SlotMetrics]) -> Vec<usize> {
    let err = |s: &SlotMetrics| {
        (0..3)
            .map(|i| (s.q_e[i] - s.q_e_hat[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < slots.len() {
        if err(&slots[i]) > LOSS_M {
            let start = i;
            while i < slots.len() && err(&slots[i]) > LOSS_M {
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

struct Outcome {
    name: String,
    slots: Option<Vec<SlotMetrics>>,
    error: Option<String>,
    panicked: bool,
}

/// Runs `isnc stress`.
pub fn run(args: &StressArgs) -> Result<ExitCode> {
    let sc = Scenario::preset("paper")?;
    ensure_dir(&args.out)?;
    let seed = args.seed.unwrap_or(sc.seed);
    let grid = grid();
    eprintln!(
        "isnc stress: {} fault settings on the paper scenario",
        grid.len()
    );
    let bar = indicatif::ProgressBar::new(grid.len() as u64);
    let outcomes: Vec<Outcome> = grid
        .par_iter()
        .map(|(name, faults)| {
            let cfg = RunConfig {
                scenario: sc.name.clone(),
                scheme: Scheme::Isnc,
                chase: 0.5,
                look_ahead: 5,
                omega: 0.0,
                allocator: Allocator::Core,
                seed,
                faults: *faults,
            };
            let r = std::panic::catch_unwind(|| closed_loop::run(&sc, &cfg));
            bar.inc(1);
            match r {
                Ok(Ok(slots)) => Outcome {
                    name: name.clone(),
                    slots: Some(slots),
                    error: None,
                    panicked: false,
                },
                Ok(Err(e)) => Outcome {
                    name: name.clone(),
                    slots: None,
                    error: Some(e.to_string()),
                    panicked: false,
                },
                Err(_) => Outcome {
                    name: name.clone(),
                    slots: None,
                    error: Some("panic".into()),
                    panicked: true,
                },
            }
        })
        .collect();
    bar.finish_and_clear();
    report(&outcomes, &args.out)
}

fn report(outcomes: &[Outcome], out: &Path) -> Result<ExitCode> {
    let mut md = String::from(
        "# isnc stress: the closed loop under faults (paper scenario, ISNC, lambda = 0.5, L = 5)\n\n\
         Track loss: position error > 10 m for > 10 consecutive slots.\n\n\
         | fault | track losses | recovery (slots) | mean pos. error (m) | leakage violations | invalid nav slots | core errors | served (mean) | panics |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut csv = String::from("fault,track_losses,recovery_slots,mean_pos_err_m,leakage_violations,invalid_nav,core_errors,mean_served,panicked,run_error\n");
    let (mut panics, mut losses, mut leaks) = (0, 0, 0);
    let mut fig = Figure::new(
        "Position error under faults (paper, ISNC, lambda = 0.5, L = 5)",
        "slot n",
        "log10 error (m)",
    );
    for o in outcomes {
        panics += usize::from(o.panicked);
        let Some(slots) = &o.slots else {
            let _ = writeln!(
                md,
                "| {} | - | - | - | - | - | run failed: {} | - | {} |",
                o.name,
                o.error.clone().unwrap_or_default(),
                usize::from(o.panicked)
            );
            let _ = writeln!(
                csv,
                "{},,,,,,,,{},{}",
                o.name,
                o.panicked,
                o.error.clone().unwrap_or_default().replace(',', ";")
            );
            continue;
        };
        let s = crate::metrics::summarize(slots, 10);
        let tl = track_losses(slots);
        losses += tl.len();
        leaks += s.leakage_violations;
        let rec = if tl.is_empty() {
            "-".to_string()
        } else {
            format!("{:?}", tl)
        };
        let errors = slots.iter().filter(|m| m.error.is_some()).count();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.3} | {} | {} | {} | {:.2} | 0 |",
            o.name,
            tl.len(),
            rec,
            s.mean_pos_err_m,
            s.leakage_violations,
            s.invalid_nav_slots.len(),
            errors,
            s.mean_served
        );
        let _ = writeln!(
            csv,
            "{},{},{},{:.4},{},{},{},{:.3},false,",
            o.name,
            tl.len(),
            tl.iter().sum::<usize>(),
            s.mean_pos_err_m,
            s.leakage_violations,
            s.invalid_nav_slots.len(),
            errors,
            s.mean_served
        );
        let pts = slots
            .iter()
            .map(|m| {
                (
                    m.n as f64,
                    (0..3)
                        .map(|i| (m.q_e[i] - m.q_e_hat[i]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                        .max(1e-4)
                        .log10(),
                )
            })
            .collect();
        fig = fig.with(Series::new(o.name.clone(), pts, Style::Line));
    }
    write_atomic(&out.join("stress.md"), md.as_bytes())?;
    write_atomic(&out.join("stress.csv"), csv.as_bytes())?;
    fig.save(&out.join("stress-error"))?;
    print!("{md}");
    println!(
        "panics={panics} track_losses={losses} leakage_violations={leaks} runs={}",
        outcomes.len()
    );
    Ok(if panics == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
