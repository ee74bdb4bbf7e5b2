//! `isnc check allocation [--slots N] [--seed S]`: slots from closed-loop runs of the paper
//! scenario at several lambda and sigma_h scales ([`crate::sim::slots::paper_slots`]); on each, the
//! core allocator (f32, as on board) and the reference SDP, both checked by the exact verifier.
//! Last stdout line:
//!
//! * `slots`: slots examined;
//! * `sdp_verified`: slots where the reference returned a verified answer;
//! * `sdp_failed`: Clarabel runs (main SDP, phase one and subset phase ones, over all slots and schedules) that
//!   ended without a usable status (their point may still have yielded a verified answer);
//! * `core_violations`: slots whose core allocation the verifier rejected (must be 0);
//! * `sdp_violations`: slots whose returned reference answer the verifier (run again here)
//!   rejects (must be 0; the reference returns only verified answers);
//! * `served_core`, `served_sdp`: mean served users;
//! * `mse_ratio`: mean of core MSE / SDP MSE over slots with a reference answer;
//! * `core_solve_us`: median core time per slot (min of 5 runs each);
//! * `sdp_solve_ms`: median wall time of a reference slot (every schedule decided, 2 cores);
//! * `sdp_below_core`: slots where the reference serves fewer users than the core, or as many
//!   with an MSE above the core's by more than [`crate::reference::comparison::MSE_MARGIN`] relative (must be 0);
//! * `sdp_unknown`: schedules the reference left undecided (a solver failure, or feasible by
//!   the phase one with no verified allocation);
//! * `sdp_recovered`: slots whose answer came from another path than the extracted beams;
//! * `sdp_solve_ms_max`: the slowest reference slot;
//! * `sdp_cpu_ms`, `sdp_cpu_ms_max`: median and largest CPU time of a reference slot (all
//!   threads, from /proc/self/stat; NaN elsewhere): the measure of its work when the machine is
//!   shared (the wall time then grows with the load; unloaded, 2 cores take between half of it
//!   and all of it);
//! * `sdp_paths`: how many answers each path produced (`path:count`, comma-separated);
//! * `sdp_runs`: mean solver runs per slot (main SDPs, phase ones and subset phase ones, retries included: the
//!   slot's work is these runs times their cost, `sdp_cpu_ms`);
//! * `sdp_retried`: solves retried after a run ended without a usable status (by Clarabel
//!   after the normal-equation interior point, or Clarabel at a larger regularisation).
//! * `sdp_by_clarabel`: solves whose answer is Clarabel's (with the default solver: the
//!   interior point's fallbacks).
//!
//! Exits with 1 if the core violates anything, the reference returns an unverified answer or
//! serves below the core.

use crate::error::Result;
use crate::precision::Precision;
use crate::reference::comparison::{compare, SlotComparison};
use crate::reference::sdp::Source;
use crate::scenario::Scenario;
use crate::sim::schemes::Scheme;
use crate::sim::slots::paper_slots;
use std::collections::BTreeMap;
use std::process::ExitCode;

/// Arguments of `isnc check allocation`.
#[derive(Debug, clap::Args)]
pub(super) struct AllocationArgs {
    /// Number of slots: 1 up to the slot source's size (744 for `paper` at seed 1; see
    /// [`crate::sim::slots::SlotSource`]).
    #[arg(long, default_value_t = 24)]
    pub slots: usize,
    /// Seed of the slot source.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    #[command(flatten)]
    pub sdp: super::SdpArgs,
    /// Scalar type of the core allocator.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub core_precision: Precision,
    /// The scheme whose closed-loop runs plan the slots (isnc; isnc-set: both allocators robust
    /// over its set).
    #[arg(long, default_value = "isnc")]
    pub scheme: String,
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
pub(super) fn run(args: &AllocationArgs) -> Result<ExitCode> {
    let scenario = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let scheme = Scheme::named(&args.scheme, "--scheme")?;
    let slots = paper_slots(&scenario, args.slots, args.seed, scheme)?;
    let settings = args.sdp.settings();
    eprintln!(
        "isnc check allocation: {} slots from closed-loop {} runs of scenario {} (seed {}), core in {:?}, reference {:?}",
        slots.len(),
        scheme.label,
        scenario.name,
        args.seed,
        args.core_precision,
        settings.schedules
    );
    let mut rows = Vec::with_capacity(slots.len());
    for (i, slot) in slots.iter().enumerate() {
        let c = compare(
            &slot.file,
            &format!("slot {i}"),
            &settings,
            args.core_precision,
        )?;
        if !c.core_ok {
            eprintln!("  slot {i}: CORE VIOLATION");
        }
        if !c.sdp_ok {
            eprintln!("  slot {i}: SDP VIOLATION");
        }
        eprintln!(
            "  slot {i:3} lambda {:5.2} scale {:4.2}: core K~ {:2} mse {:.4} | sdp K~ {:2} mse {:.4} ({:.0} ms, cpu {:.0} ms, {} runs, {}{}){}",
            slot.spec.chase,
            slot.spec.sigma_scale,
            c.core_k,
            c.core_mse,
            c.sdp_k,
            c.sdp_mse,
            c.sdp_ms,
            c.sdp_cpu_ms,
            c.solver_runs,
            c.source.map_or("none", |s| s.label()),
            if c.unknown > 0 {
                format!(", {} undecided", c.unknown)
            } else {
                String::new()
            },
            if c.below_core() { "  BELOW CORE" } else { "" }
        );
        rows.push(c);
    }
    let n = rows.len().max(1) as f64;
    let count = |f: &dyn Fn(&SlotComparison) -> bool| rows.iter().filter(|c| f(c)).count();
    let ratios: Vec<f64> = rows
        .iter()
        .filter(|c| c.source.is_some())
        .map(|c| c.core_mse / c.sdp_mse)
        .collect();
    let mut paths: BTreeMap<Source, usize> = BTreeMap::new();
    for s in rows.iter().filter_map(|c| c.source) {
        *paths.entry(s).or_default() += 1;
    }
    let sdp_paths: Vec<String> = paths
        .iter()
        .map(|(s, n)| format!("{}:{n}", s.label()))
        .collect();
    let mut core_us: Vec<f64> = rows.iter().map(|c| c.core_us).collect();
    let mut sdp_ms: Vec<f64> = rows.iter().map(|c| c.sdp_ms).collect();
    let sdp_ms_max = sdp_ms.iter().copied().fold(0.0, f64::max);
    let mut sdp_cpu: Vec<f64> = rows.iter().map(|c| c.sdp_cpu_ms).collect();
    let sdp_cpu_max = sdp_cpu.iter().copied().fold(0.0, f64::max);
    let below = count(&|c| c.below_core());
    let core_violations = count(&|c| !c.core_ok);
    let sdp_violations = count(&|c| !c.sdp_ok);
    eprintln!(
        "isnc check allocation: securely served with the true channel: core {:.2}, sdp {:.2} per slot",
        rows.iter().map(|c| c.secure.0).sum::<usize>() as f64 / n,
        rows.iter().map(|c| c.secure.1).sum::<usize>() as f64 / n
    );
    println!(
        "slots={} sdp_verified={} sdp_failed={} core_violations={} sdp_violations={} served_core={:.3} served_sdp={:.3} mse_ratio={:.5} core_solve_us={:.1} sdp_solve_ms={:.1} sdp_below_core={} sdp_unknown={} sdp_recovered={} sdp_solve_ms_max={:.1} sdp_cpu_ms={:.1} sdp_cpu_ms_max={:.1} sdp_paths={} sdp_runs={:.2} sdp_retried={} sdp_by_clarabel={}",
        rows.len(),
        count(&|c| c.source.is_some()),
        rows.iter().map(|c| c.solver_failures).sum::<usize>(),
        core_violations,
        sdp_violations,
        rows.iter().map(|c| c.core_k).sum::<usize>() as f64 / n,
        rows.iter().map(|c| c.sdp_k).sum::<usize>() as f64 / n,
        ratios.iter().sum::<f64>() / ratios.len().max(1) as f64,
        median(&mut core_us),
        median(&mut sdp_ms),
        below,
        rows.iter().map(|c| c.unknown).sum::<usize>(),
        count(&|c| c.source.is_some_and(|s| s != Source::Extracted)),
        sdp_ms_max,
        median(&mut sdp_cpu),
        sdp_cpu_max,
        sdp_paths.join(","),
        rows.iter().map(|c| c.solver_runs).sum::<usize>() as f64 / n,
        rows.iter().map(|c| c.solver_retries).sum::<usize>(),
        rows.iter().map(|c| c.by_clarabel).sum::<usize>()
    );
    Ok(if core_violations > 0 || sdp_violations > 0 || below > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
