//! The core allocator against the reference on one slot: both allocations, each checked by
//! the exact verifier, and the reference's cost (`isnc check allocation`, tests/allocation.rs).

use super::sdp::{self, SdpSettings, SdpSolver, Source};
use super::slot_file::SlotFile;
use super::verify::{self, TOLERANCE};
use crate::error::Result;
use crate::precision::Precision;
use isnc_core::channel::{leakage_rate, los, Precoders};
use isnc_core::K_MAX;
use nalgebra::Vector3;
use std::path::Path;
use std::time::Instant;

/// Relative MSE margin of the invariant "at equal served counts MSE_sdp <= MSE_core (1 + margin)":
/// the reference tightens its constraints by [`sdp::SDP_MARGIN`], the core runs in f32.
pub const MSE_MARGIN: f64 = 1e-4;

/// The comparison of the core and the reference on one slot.
#[derive(Debug, Clone)]
pub struct SlotComparison {
    /// Served users, core.
    pub core_k: usize,
    /// The core's verified MSE.
    pub core_mse: f64,
    /// The core's allocation passes the verifier.
    pub core_ok: bool,
    /// Served users, reference (0 without an answer).
    pub sdp_k: usize,
    /// The reference's MSE (NaN without an answer).
    pub sdp_mse: f64,
    /// The reference's answer passes the verifier again (true without an answer).
    pub sdp_ok: bool,
    /// The path of the reference's answer.
    pub source: Option<Source>,
    /// Schedules the reference left undecided.
    pub unknown: usize,
    /// Solves without a usable status.
    pub solver_failures: usize,
    /// Solver runs (main SDPs and phase ones, retries and fallbacks included).
    pub solver_runs: usize,
    /// Solves retried (the first attempt ended without a usable status).
    pub solver_retries: usize,
    /// Solves whose answer is Clarabel's.
    pub by_clarabel: usize,
    /// Reference wall time (ms).
    pub sdp_ms: f64,
    /// Reference CPU time, all threads (ms; NaN where /proc/self/stat is not readable).
    pub sdp_cpu_ms: f64,
    /// Core time, min of 5 runs (us).
    pub core_us: f64,
    /// Users securely served with the true wiretap channel: core, reference.
    pub secure: (usize, usize),
}

impl SlotComparison {
    /// The reference is below the core: fewer served, or as many with an MSE above the core's
    /// by more than [`MSE_MARGIN`].
    pub fn below_core(&self) -> bool {
        use std::cmp::Ordering::{Equal, Less};
        let limit = self.core_mse * (1.0 + MSE_MARGIN);
        // A NaN MSE (no answer) compares as above the limit.
        let mse_ok = matches!(self.sdp_mse.partial_cmp(&limit), Some(Less | Equal));
        self.sdp_k < self.core_k || (self.sdp_k == self.core_k && !mse_ok)
    }
}

/// Compares the core (in `precision`) and the reference on one slot.
pub fn compare(
    slot: &SlotFile,
    name: &str,
    settings: &SdpSettings,
    precision: Precision,
) -> Result<SlotComparison> {
    let problem = slot.to_problem(Path::new(name))?;
    let mut core_us = f64::INFINITY;
    let mut core = None;
    for _ in 0..5 {
        let t = Instant::now();
        let r = precision.allocate(&problem)?;
        core_us = core_us.min(t.elapsed().as_secs_f64() * 1e6);
        core = Some(r);
    }
    let (core_pre, core_k, _) = core.ok_or(crate::Error::Argument {
        name: "core",
        message: "no run".into(),
    })?;
    let vc = verify::verify(&problem, &core_pre, TOLERANCE);
    let cpu = process_cpu_ms();
    let r = sdp::solve_slot(&problem, settings)?;
    let sdp_cpu_ms = process_cpu_ms() - cpu;
    let runs = || {
        r.schedules
            .iter()
            .flat_map(|s| s.subsets.iter().chain(&s.phase_one).chain(&s.sdp))
    };
    let solver_failures = runs().filter(|run| !sdp::usable(run.status)).count();
    let solver_runs = runs().map(|run| run.attempts as usize).sum();
    let solver_retries = runs().filter(|run| run.attempts > 1).count();
    let by_clarabel = runs()
        .filter(|run| run.solver == SdpSolver::Clarabel)
        .count();
    // Securely served with the TRUE wiretap channel (docs/design.md §3), for information.
    let true_leak_ok = |pre: &Precoders<f64>| -> usize {
        let Some(g) = &slot.geometry else {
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
    let answer = r.allocation();
    let (sdp_k, sdp_mse, sdp_ok, secure_sdp) = match answer {
        Some(o) => {
            let v = verify::verify(&problem, &o.precoders, TOLERANCE);
            (
                o.precoders.served_count(),
                v.mse,
                v.ok(),
                true_leak_ok(&o.precoders),
            )
        }
        None => (0, f64::NAN, true, 0),
    };
    Ok(SlotComparison {
        core_k,
        core_mse: vc.mse,
        core_ok: vc.ok(),
        sdp_k,
        sdp_mse,
        sdp_ok,
        source: answer.map(|o| o.source),
        unknown: r.unknown(),
        solver_failures,
        solver_runs,
        solver_retries,
        by_clarabel,
        sdp_ms: r.seconds * 1e3,
        sdp_cpu_ms,
        core_us,
        secure: (true_leak_ok(&core_pre), secure_sdp),
    })
}

/// CPU time of this process, user + system, all threads (ms), from /proc/self/stat (in clock
/// ticks of 1/100 s, Linux's USER_HZ); NaN if unreadable.
fn process_cpu_ms() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // The fields after the command name (which may contain spaces) in parentheses.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return f64::NAN;
    };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    match (fields.get(11), fields.get(12)) {
        (Some(u), Some(s)) => match (u.parse::<f64>(), s.parse::<f64>()) {
            (Ok(u), Ok(s)) => (u + s) * 10.0,
            _ => f64::NAN,
        },
        _ => f64::NAN,
    }
}
