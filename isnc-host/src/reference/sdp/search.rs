//! The schedules of a slot and what decides each (the paper's channel correlation-based user
//! scheduling: K~ = 0..K of the users sorted by ascending correlation, argmax Obj(K~)).
//!
//! Feasibility is monotone in K~ (dropping a user from a feasible allocation keeps C1, the
//! other users' C2 and every C3), so the schedules split at one K~*: a verified allocation at
//! K~ certifies every smaller schedule, a certified infeasible one every larger. The search:
//!
//! 1. **Lower bound**: the core's allocation (f64) and the caller's certificate, each passed by
//!    the verifier, certify K~ = K_lo.
//! 2. **Upper bound**: before each probe of step 3, the SINR-only power bound
//!    ([`sinr_power_bound`]) of its schedule; above p_max it certifies it and every larger
//!    one infeasible (cheap) and ends the scan. Only the probed schedules are bounded: the
//!    bound rarely decides (the leakage, not the SINR, limits most schedules), and bounding
//!    every K~ up to the first above p_max cost ~0.1-0.2 s per slot, more than the SDPs of a
//!    slot that serves 0-2 users.
//! 3. **Scan** upward with the phase-one SDP ([`phase_one`], min s with every constraint
//!    relaxed by s; always strictly feasible): slack < [`PHASE_ONE_FEASIBLE`] claims K~
//!    feasible, a solved slack above it certifies K~ infeasible (to the solver's accuracy) and
//!    ends the scan. Before a schedule's own phase one, the **subset certificates**: the
//!    phase ones of 1..=[`SUBSET_CERTIFICATES`] of its users ([`subset_users`]: the newest
//!    user and those most correlated with it), smallest first, until one is infeasible, which
//!    certifies the schedule ([`Infeasible::Subset`]; a relaxation, see there) and ends the
//!    scan; a feasible or failed subset says nothing. A phase one's cost roughly doubles per
//!    user, so the subsets of a 9-user schedule cost ~0.2 s where its own phase one costs
//!    ~3-4 s, and most infeasible probes are certified by 1-3 users (29 of 33 in the
//!    measurement of [`SUBSET_CERTIFICATES`]). The first probe (K_lo + 1) runs alongside the
//!    main SDP of K_lo (2 cores): the core reaches the reference's K~ on most slots (54 of
//!    the 60 of `isnc check allocation --seed 11`), so the usual slot costs one round
//!    ([`SdpSettings::speculative_main`]; off, the main SDP of K_lo waits for step 4 like any
//!    other, which a campaign's CPU prefers). Later probes run alone: a
//!    main SDP alongside a probe that then claims its schedule is wasted, and a campaign
//!    (`isnc reproduce`, its runs in parallel) pays CPU, not wall time; a slot where the core
//!    is below K~* waits for one more main SDP instead. A scan, not a bisection: a solve's cost roughly doubles per user
//!    (measured 0.01-0.3 s CPU for 1-6 users, 3 s for 9), so probing upward from K_lo costs
//!    about two probes of the largest schedule reached, while a bisection's first probe of
//!    the middle of [K_lo, hi) is usually an infeasible schedule above K~* that is more
//!    expensive than the whole scan. A phase one that fails (after its retry,
//!    [`SdpSettings::retry_regularisation`]) is [`Unknown::PhaseOneFailed`] and implies
//!    nothing: the scan goes on above it.
//! 4. **Answer**: the main SDP and recovery ([`super::recovery`]) at the largest schedule the
//!    phase one claimed, stepping down while none of its paths verifies (each such schedule is
//!    [`Unknown::Unverified`]), to K_lo at worst.
//! 5. **Smaller schedules**: with [`Schedules::Search`], only those whose objective bound
//!    (MSE at full AN power toward the E-UAV) beats the answer (none with omega = 0) are
//!    solved, the others are [`Decision::Dominated`]; with [`Schedules::All`] all of them are.
//!    Their recovery may also use the answer restricted to their users.

use super::formulation::{Schedule, Solved};
use super::recovery::{schedule_users, serves, solve_schedule_with, ScheduleSolve, Source};
use super::{
    usable, Decision, Infeasible, ScheduleResult, Schedules, SdpSettings, SlotResult, SolverRun,
    Unknown, PHASE_ONE_FEASIBLE,
};
use crate::reference::verify::{self, Covariance, TOLERANCE};
use isnc_core::allocation::{self, sinr_target, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::channel::Precoders;
use isnc_core::K_MAX;
use nalgebra::Complex;
use rayon::prelude::*;
use std::time::Instant;

/// Iteration limit of [`sinr_power_bound`].
pub(crate) const SINR_BOUND_ITERATIONS: usize = 400;

/// Largest user subset whose phase one is tried before a schedule's own (the default of
/// [`SdpSettings::subset_certificates`]). Measured on the infeasible probes of K~ >= 5 of `isnc
/// check allocation --slots 60 --seed 11` (33 probes, 54.6 s of phase ones): subsets of 1..=5
/// users certified 29 of them; those probes and the full phase ones of the other 4 cost 6.7 s.
pub(crate) const SUBSET_CERTIFICATES: usize = 5;

/// SINR-only minimum user power for the schedule (no AN, no leakage): the uplink-downlink
/// duality fixed point lambda_k = 1 / ((1 + 1/Gamma) h_k^H (I + sum_j lambda_j h_j h_j^H)^{-1}
/// h_k) with h normalised by the noise, iterated from 0 (monotone increasing, so every iterate
/// is a lower bound on the minimum power sum lambda). Stops once the bound exceeds `cap`, after
/// `SINR_BOUND_ITERATIONS` iterations or when an iteration adds less than 1e-9 relative (each
/// iterate being a lower bound, an early stop only weakens it).
pub fn sinr_power_bound(problem: &SlotProblem<f64>, users: &[usize], cap: f64) -> f64 {
    let p = &problem.params;
    let g = sinr_target(p);
    let hs: Vec<Steering<f64>> = users
        .iter()
        .map(|&k| problem.h[k] / Complex::new(p.noise_user.sqrt(), 0.0))
        .collect();
    let mut lambda = vec![0.0; hs.len()];
    let mut total = 0.0;
    for _ in 0..SINR_BOUND_ITERATIONS {
        let mut m = Covariance::identity();
        for (l, h) in lambda.iter().zip(&hs) {
            m += h * h.adjoint() * Complex::new(*l, 0.0);
        }
        let Some(chol) = m.cholesky() else {
            return f64::INFINITY;
        };
        let next: Vec<f64> = hs
            .iter()
            .map(|h| 1.0 / ((1.0 + 1.0 / g) * h.dotc(&chol.solve(h)).re))
            .collect();
        let new_total: f64 = next.iter().sum();
        lambda = next;
        let done = (new_total - total).abs() <= 1e-9 * new_total;
        total = new_total;
        if total > cap || done {
            break;
        }
    }
    total
}

/// The phase-one SDP of schedule K~ = `k_tilde`: min s such that C1 + s >= 0, C2 + s >= 0 and
/// LMI_k + s I >= 0 (normalised units), s >= -1. Always strictly feasible; the schedule is
/// feasible iff s* < 0. Returns the run: its status and s* ([`SolverRun::objective`]).
pub fn phase_one(
    problem: &SlotProblem<f64>,
    k_tilde: usize,
    settings: &SdpSettings,
) -> crate::Result<SolverRun> {
    Ok(probe(problem, k_tilde, settings)?.run)
}

/// The subset of `size` users of schedule `users` (in correlation order) whose phase one may
/// certify the schedule infeasible: its newest user u (the last of `users`) and the `size - 1`
/// others whose channels are most correlated with u's, |h_j^H h_u|^2 / (|h_j|^2 |h_u|^2)
/// descending (ties in correlation order). The schedule without u is the previous one, which
/// the scan reached as feasible, so infeasibility comes with u; in the measurements a user's
/// conflict is with the users sharing its direction. Any subset would be sound.
pub fn subset_users(problem: &SlotProblem<f64>, users: &[usize], size: usize) -> Vec<usize> {
    let Some((&u, rest)) = users.split_last() else {
        return Vec::new();
    };
    let hu = &problem.h[u];
    let rho = |j: usize| {
        let h = &problem.h[j];
        let n = h.norm_squared() * hu.norm_squared();
        if n > 0.0 {
            h.dotc(hu).norm_sqr() / n
        } else {
            0.0
        }
    };
    let mut others: Vec<(f64, usize)> = rest.iter().map(|&j| (rho(j), j)).collect();
    others.sort_by(|a, b| b.0.total_cmp(&a.0));
    std::iter::once(u)
        .chain(others.iter().map(|o| o.1))
        .take(size)
        .collect()
}

/// What a phase-one probe says about its schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Feasible,
    Infeasible,
    Failed,
}

/// One phase-one probe.
struct Probe {
    k: usize,
    run: SolverRun,
    point: Solved,
    verdict: Verdict,
}

/// The phase-one SDP of an arbitrary set of users (indices of the original users), as
/// [`phase_one`]: the run, its optimal slack s* the objective.
pub fn phase_one_of(
    problem: &SlotProblem<f64>,
    users: &[usize],
    settings: &SdpSettings,
) -> crate::Result<SolverRun> {
    Ok(probe_users(problem, users.len(), users, settings)?.run)
}

fn probe(problem: &SlotProblem<f64>, k: usize, settings: &SdpSettings) -> crate::Result<Probe> {
    probe_users(problem, k, &schedule_users(problem, k), settings)
}

fn probe_users(
    problem: &SlotProblem<f64>,
    k: usize,
    users: &[usize],
    settings: &SdpSettings,
) -> crate::Result<Probe> {
    let point = Schedule::new(problem, users, settings.formulation).solve(settings, true)?;
    let verdict = if !usable(point.status) {
        Verdict::Failed
    } else if point.objective < PHASE_ONE_FEASIBLE {
        Verdict::Feasible
    } else {
        Verdict::Infeasible
    };
    Ok(Probe {
        k,
        run: point.run(f64::NAN, false),
        point,
        verdict,
    })
}

/// What the scan learned of one schedule: its subset certificate, or its own phase one.
enum Examined {
    /// A subset's phase one certified it infeasible.
    Subset {
        /// Every subset phase one run (the last one certified).
        runs: Vec<SolverRun>,
        /// Users of the certifying subset.
        size: usize,
        /// Its slack.
        slack: f64,
    },
    /// No subset certified it (or none was tried): the schedule's own phase one.
    Own {
        /// The subset phase ones run before it.
        runs: Vec<SolverRun>,
        /// The schedule's phase one.
        probe: Probe,
    },
}

/// Schedule K~ = `k`: the subset phase ones of 1..=[`SdpSettings::subset_certificates`] users
/// (fewer than K~), smallest first, until one is infeasible; else the schedule's own phase one.
/// A subset that is feasible or whose run failed says nothing of the schedule.
fn examine(
    problem: &SlotProblem<f64>,
    k: usize,
    settings: &SdpSettings,
) -> crate::Result<Examined> {
    let users = schedule_users(problem, k);
    let mut runs = Vec::new();
    for size in 1..=settings.subset_certificates.min(k.saturating_sub(1)) {
        let subset = subset_users(problem, &users, size);
        let p = probe_users(problem, k, &subset, settings)?;
        runs.push(p.run);
        if p.verdict == Verdict::Infeasible {
            return Ok(Examined::Subset {
                slack: p.point.objective,
                runs,
                size,
            });
        }
    }
    Ok(Examined::Own {
        runs,
        probe: probe_users(problem, k, &users, settings)?,
    })
}

/// Schedule `k` is certified infeasible by `why`: so is every larger one.
fn infeasible_from(rows: &mut [ScheduleResult], k: usize, why: Infeasible) {
    rows[k].decision = Decision::Infeasible(why);
    for r in &mut rows[k + 1..] {
        if !matches!(r.decision, Decision::Infeasible(_)) {
            r.decision = Decision::Infeasible(Infeasible::Implied { by: k });
        }
    }
}

/// `pre` without the users beyond the first `k` of `order` (still valid: dropping users keeps
/// C1, the others' C2 and every C3).
fn restrict(pre: &Precoders<f64>, users: &[usize]) -> Precoders<f64> {
    let mut out = *pre;
    for k in 0..K_MAX {
        if !users.contains(&k) {
            out.served[k] = false;
            out.w[k] = Steering::zeros();
        }
    }
    out
}

/// Records a schedule's solve in its row.
fn record(rows: &mut [ScheduleResult], k: usize, s: ScheduleSolve) {
    rows[k].sdp = Some(s.sdp);
    rows[k].tried = s.tried;
    rows[k].decision = if s.answer.is_some() {
        Decision::Verified
    } else {
        Decision::Unknown(Unknown::Unverified)
    };
    rows[k].answer = s.answer;
}

/// The reference allocation of one slot ([`solve_slot_from`] without a caller certificate).
pub fn solve_slot(problem: &SlotProblem<f64>, settings: &SdpSettings) -> crate::Result<SlotResult> {
    solve_slot_from(problem, settings, None)
}

/// The reference allocation of one slot (the search of the module doc), starting from the
/// caller's `certificate` (e.g. the on-board allocation) if it passes the verifier and serves
/// a prefix of the correlation order.
pub fn solve_slot_from(
    problem: &SlotProblem<f64>,
    settings: &SdpSettings,
    certificate: Option<&Precoders<f64>>,
) -> crate::Result<SlotResult> {
    problem.validate()?;
    let start = Instant::now();
    let order = problem.correlation_order();
    let k_max = problem.params.users.min(K_MAX);
    let mut rows: Vec<ScheduleResult> = (0..=k_max)
        .map(|k| ScheduleResult {
            k_tilde: k,
            decision: Decision::Unknown(Unknown::NotExamined),
            subsets: Vec::new(),
            phase_one: None,
            sdp: None,
            tried: Vec::new(),
            answer: None,
        })
        .collect();

    // 1. Lower bound.
    let prefix = |pre: &Precoders<f64>| {
        let n = pre.served_count();
        (serves(pre, &order[..n]) && verify::holds(problem, pre, TOLERANCE)).then_some(n)
    };
    let core = allocation::allocate(problem)?;
    let given: Vec<(Source, Precoders<f64>)> = certificate
        .filter(|c| prefix(c).is_some())
        .map(|c| (Source::Given, *c))
        .into_iter()
        .collect();
    let lower = prefix(&core.precoders)
        .into_iter()
        .chain(given.iter().filter_map(|(_, c)| prefix(c)))
        .max()
        .unwrap_or(0);

    // 3. Scan upward from K_lo, the main SDP of K_lo alongside the first probe (2 cores).
    let solve = |k: usize, point: Option<&Solved>, extra: &[(Source, Precoders<f64>)]| {
        solve_schedule_with(problem, k, settings, point, extra)
    };
    let mut probes: Vec<Probe> = Vec::new();
    let mut solves: Vec<Option<ScheduleSolve>> = (0..=k_max).map(|_| None).collect();
    let (mut top, mut k) = (lower, lower + 1);
    let mut hi = k_max + 1;
    while k < hi {
        // 2. Upper bound, before each probe: the SINR-only bound certifies K~ and every larger
        // schedule infeasible without an SDP.
        let power = sinr_power_bound(problem, &order[..k], problem.params.p_max);
        if power > problem.params.p_max {
            infeasible_from(&mut rows, k, Infeasible::SinrBound { power });
            break;
        }
        // Only the first round runs a main SDP alongside: afterwards the largest claimed
        // schedule is solved once the scan has ended (step 4).
        let main_top = settings.speculative_main && top == lower && solves[top].is_none();
        let certs: &[(Source, Precoders<f64>)] = &given;
        let (e, m) = if main_top && settings.parallel {
            let (a, b) = rayon::join(|| examine(problem, k, settings), || solve(top, None, certs));
            (a?, Some(b?))
        } else if main_top {
            (
                examine(problem, k, settings)?,
                Some(solve(top, None, certs)?),
            )
        } else {
            (examine(problem, k, settings)?, None)
        };
        if let Some(m) = m {
            solves[top] = Some(m);
        }
        let p = match e {
            Examined::Subset { runs, size, slack } => {
                rows[k].subsets = runs;
                // Certified: the scan ends here.
                infeasible_from(&mut rows, k, Infeasible::Subset { size, slack });
                break;
            }
            Examined::Own { runs, probe } => {
                rows[k].subsets = runs;
                probe
            }
        };
        rows[k].phase_one = Some(p.run.clone());
        match p.verdict {
            Verdict::Feasible => top = k,
            Verdict::Infeasible => {
                let slack = p.run.objective;
                infeasible_from(&mut rows, k, Infeasible::PhaseOne { slack });
                hi = k;
            }
            // Nothing follows from a failure: the scan goes on.
            Verdict::Failed => {
                rows[k].decision = Decision::Unknown(Unknown::PhaseOneFailed {
                    status: p.run.status,
                })
            }
        }
        probes.push(p);
        k += 1;
    }

    // 4. Answer: the largest claimed schedule whose recovery verifies, else below it.
    let mut answer_k = None;
    for k in (0..=top).rev() {
        if solves[k].is_none() {
            let point = probes.iter().find(|p| p.k == k).map(|p| &p.point);
            solves[k] = Some(solve(k, point, &given)?);
        }
        if solves[k].as_ref().is_some_and(|s| s.answer.is_some()) {
            answer_k = Some(k);
            break;
        }
    }
    for (k, s) in solves.into_iter().enumerate() {
        if let Some(s) = s {
            record(&mut rows, k, s);
        }
    }
    let top = answer_k;

    // 5. Smaller schedules.
    if let Some(t) = top {
        let answer = rows[t].answer.clone().map(|a| a.precoders);
        let best_obj = rows[t]
            .answer
            .as_ref()
            .map_or(f64::NEG_INFINITY, |a| a.objective);
        let g_ref = problem.params.p_max * problem.a_e.norm_squared();
        let mse_lb = problem.info.mse(g_ref)?;
        let todo: Vec<usize> = (0..t)
            .filter(|&k| rows[k].sdp.is_none())
            .filter(|&k| {
                settings.schedules == Schedules::All
                    || allocation::objective(&problem.params, problem.omega, k, mse_lb) > best_obj
            })
            .collect();
        let certs = |k: usize| -> Vec<(Source, Precoders<f64>)> {
            let users = &order[..k];
            answer
                .iter()
                .map(|a| (Source::Restricted, restrict(a, users)))
                .chain(given.iter().copied())
                .collect()
        };
        let solved: Vec<(usize, crate::Result<ScheduleSolve>)> = if settings.parallel {
            todo.par_iter()
                .rev()
                .map(|&k| (k, solve(k, None, &certs(k))))
                .collect()
        } else {
            todo.iter()
                .rev()
                .map(|&k| (k, solve(k, None, &certs(k))))
                .collect()
        };
        for (k, s) in solved {
            record(&mut rows, k, s?);
        }
        for r in &mut rows[..t] {
            if r.sdp.is_none() {
                r.decision = Decision::Dominated;
            }
        }
    }

    let best = rows
        .iter()
        .filter_map(|s| s.answer.as_ref().map(|o| (s.k_tilde, o.objective)))
        .fold(None, |acc: Option<(usize, f64)>, (k, o)| match acc {
            Some((_, bo)) if bo >= o => acc,
            _ => Some((k, o)),
        })
        .map(|(k, _)| k);
    Ok(SlotResult {
        order,
        schedules: rows,
        best,
        seconds: start.elapsed().as_secs_f64(),
    })
}
