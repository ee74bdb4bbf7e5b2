//! `isnc check allocation [--slots N] [--seed S]`: slots from closed-loop runs of the paper scenario at several
//! lambda and sigma_h scales ([`crate::slot_file::paper_slots`]); on each, the core allocator (f32,
//! as on board) and the reference SDP, both checked by the exact verifier. Last stdout line:
//!
//! * `slots`: slots examined;
//! * `sdp_verified`: slots where the reference returned a verified answer;
//! * `sdp_failed`: SDP solves (over all slots and schedules, phase-one included) that ended
//!   without a usable solution;
//! * `core_violations`: slots whose core allocation the verifier rejected (must be 0);
//! * `sdp_violations`: SDP answers with a usable status that the verifier rejected after
//!   extraction and power repair (such answers are discarded, never used);
//! * `served_core`, `served_sdp`: mean served users;
//! * `mse_ratio`: mean of core MSE / SDP MSE over slots with a reference answer;
//! * `core_solve_us`: median core time per slot (min of 5 runs each);
//! * `sdp_solve_ms`: median wall time of a reference slot (all schedules, 2 cores).
//!
//! Exits with 1 if the core violates anything.

use crate::commands::slot::{run_core, Precision};
use crate::error::Result;
use crate::reference::sdp::{self, Feasibility, Schedules, SdpSettings};
use crate::scenario::{self, Scenario};
use crate::slot_file::paper_slots;
use crate::verify::{self, TOLERANCE};
use isnc_core::channel::{leakage_rate, los};
use isnc_core::K_MAX;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `isnc check allocation`.
#[derive(Debug, clap::Args)]
pub struct AllocationArgs {
    /// Number of slots.
    #[arg(long, default_value_t = 24)]
    pub slots: usize,
    /// Seed of the slot source.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario file (default: scenarios/paper.toml).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Reference: solve only the schedules that can still win (the same argmax).
    #[arg(long)]
    pub pruned: bool,
    /// Scalar type of the core allocator.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub core_precision: Precision,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs `isnc check allocation`.
pub fn run(args: &AllocationArgs) -> Result<ExitCode> {
    let path = args.scenario.clone().unwrap_or_else(scenario::default_path);
    let scenario = Scenario::load(&path)?;
    let slots = paper_slots(&scenario, args.slots, args.seed)?;
    let settings = SdpSettings {
        schedules: if args.pruned {
            Schedules::Pruned
        } else {
            Schedules::All
        },
        ..SdpSettings::default()
    };
    eprintln!(
        "isnc check allocation: {} slots from closed-loop ISNC runs of scenario {} (seed {}), core in {:?}, reference {:?}",
        slots.len(),
        scenario.name,
        args.seed,
        args.core_precision,
        settings.schedules
    );
    let (mut sdp_verified, mut sdp_failed, mut core_violations, mut sdp_violations) = (0, 0, 0, 0);
    let (mut served_core, mut served_sdp) = (0usize, 0usize);
    let (mut secure_core, mut secure_sdp) = (0usize, 0usize);
    let mut ratios = Vec::new();
    let mut core_us = Vec::new();
    let mut sdp_ms = Vec::new();
    let mut gap_slots = Vec::new();
    let mut phase_one = 0usize;
    for (i, slot) in slots.iter().enumerate() {
        let problem = slot.file.to_problem(Path::new(&format!("slot {i}")))?;
        // Core: min of 5 runs for the time.
        let mut best = f64::INFINITY;
        let mut core = None;
        for _ in 0..5 {
            let t = Instant::now();
            let r = run_core(&problem, args.core_precision)?;
            best = best.min(t.elapsed().as_secs_f64() * 1e6);
            core = Some(r);
        }
        core_us.push(best);
        let Some((core_pre, core_k, _)) = core else {
            continue;
        };
        let vc = verify::verify(&problem, &core_pre, TOLERANCE);
        if !vc.ok() {
            core_violations += 1;
            eprintln!("  slot {i}: CORE VIOLATION {:?}", vc.violations());
        }
        served_core += core_k;

        let r = sdp::solve_slot(&problem, &settings)?;
        sdp_ms.push(r.seconds * 1e3);
        for s in &r.schedules {
            match &s.feasibility {
                Feasibility::PhaseOneFailed { .. } => sdp_failed += 1,
                Feasibility::PhaseOne { .. } | Feasibility::PhaseOneInfeasible { .. } => {
                    phase_one += 1
                }
                _ => {}
            }
            if let Some(o) = &s.sdp {
                if !sdp::usable(o.status) {
                    sdp_failed += 1;
                } else if !o.verification.ok() {
                    sdp_violations += 1;
                    eprintln!(
                        "  slot {i} K~ = {}: SDP answer rejected: {:?}",
                        s.k_tilde,
                        o.verification.violations()
                    );
                }
            }
        }
        // Securely served with the TRUE wiretap channel (DESIGN §3), for information.
        let true_leak_ok = |pre: &isnc_core::channel::Precoders<f64>| -> usize {
            let Some(g) = &slot.file.geometry else {
                return 0;
            };
            let h_true = los(
                problem.params.beta0,
                &Vector3::from(g.q_b),
                &Vector3::from(g.q_e_true),
            );
            let Ok(h_true) = h_true else { return 0 };
            (0..K_MAX)
                .filter(|&k| {
                    pre.served[k]
                        && leakage_rate(&h_true, k, pre, problem.params.noise_eve)
                            <= problem.params.r_leak
                })
                .count()
        };
        secure_core += true_leak_ok(&core_pre);
        let (k_sdp, mse_sdp) = match r.allocation() {
            Some(o) => {
                sdp_verified += 1;
                served_sdp += r.best.unwrap_or(0);
                secure_sdp += true_leak_ok(&o.precoders);
                ratios.push(vc.mse / o.verification.mse);
                (r.best.unwrap_or(0), o.verification.mse)
            }
            None => (0, f64::NAN),
        };
        if core_k < k_sdp {
            gap_slots.push((i, slot.spec, core_k, k_sdp));
        }
        eprintln!(
            "  slot {i:3} lambda {:5.2} scale {:4.2}: core K~ {core_k:2} mse {:.4} | sdp K~ {k_sdp:2} mse {:.4} ({:.0} ms)",
            slot.spec.chase,
            slot.spec.sigma_scale,
            vc.mse,
            mse_sdp,
            r.seconds * 1e3
        );
    }
    let n = slots.len().max(1) as f64;
    let nr = ratios.len().max(1) as f64;
    eprintln!(
        "isnc check allocation: {} slots with core < SDP served ({:?}); {} phase-one solves; \
         securely served with the true channel: core {:.2}, sdp {:.2} per slot",
        gap_slots.len(),
        gap_slots,
        phase_one,
        secure_core as f64 / n,
        secure_sdp as f64 / n
    );
    println!(
        "slots={} sdp_verified={} sdp_failed={} core_violations={} sdp_violations={} served_core={:.3} served_sdp={:.3} mse_ratio={:.5} core_solve_us={:.1} sdp_solve_ms={:.1}",
        slots.len(),
        sdp_verified,
        sdp_failed,
        core_violations,
        sdp_violations,
        served_core as f64 / n,
        served_sdp as f64 / n,
        ratios.iter().sum::<f64>() / nr,
        median(&mut core_us),
        median(&mut sdp_ms)
    );
    Ok(if core_violations > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
