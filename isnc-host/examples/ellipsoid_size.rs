//! The covariance-shaped uncertainty set against the paper's ball, and the levels of ISNC-E's set
//! (docs/design.md §4, "ISNC-E: an uncertainty set shaped by the covariance"). Per planned slot of the
//! ISNC runs (lambda = 0.5, L = 5, omega = 0), with q^ the predicted E-UAV position, C the
//! predicted position covariance the bound is fed (`Tracker::bound_covariance`, C = L L^T) and
//! J = dh/dq at q^ (`isnc_core::channel::los_jacobian`), the set of `EllipsoidSet::around`
//!
//! ```text
//! S = { J e : e^T C^{-1} e <= kappa^2 }  (+)  { r : |r|^2 <= c u },  u = residual_unit(J L, h^)
//! ```
//!
//! covers the true error when the true position's NEES (q_e - q^)^T C^{-1} (q_e - q^) is at most
//! kappa^2 and the true linearisation residual |h(q_e) - h(q^) - J (q_e - q^)|^2 at most c u.
//!
//! **Calibration** (seeds CAL_BASE.. of every scenario of the comma-separated SCENARIOS): kappa^2
//! and c are the 0.9995 quantiles of the true NEES over the calibration slots and of the true
//! residual / u over those whose NEES is at most kappa^2 (the others the set misses anyway); by
//! the union bound the set holds at least 0.999 of the calibration slots (ISNC-E's `SET_LEVEL`
//! and `SET_RESIDUAL` are these numbers for the scenarios of docs/design.md §4).
//!
//! **Evaluation** (seeds EVAL_BASE.. of the first scenario), at the calibrated (kappa^2, c) and
//! at the chi-square(3) quantile 17.7 of a consistent covariance with the calibrated c: per distance band, the set's
//! coverage of the true error, and its size in a unit direction w, its worst case of |w^H dh|^2,
//! (kappa |(J L)^H w| + rho)^2, against the ball's sigma_h^2 (w along the predicted wiretap
//! channel, and along each user's channel, geometric mean over the users). Then the users served
//! per slot by `isnc_core::allocation::allocate_over_set` (ISNC-E's allocator) over each set,
//! over the ball (the same family: it serves what the core serves) and at the true channel (the
//! genie), each allocation over a set checked by the reference's bound
//! (`isnc_host::reference::ellipsoid::worst_case_over_set`) and at the true channel.
//!
//! `cargo run --release -p isnc-host --example ellipsoid_size -- SCENARIOS CAL_BASE CAL_SEEDS
//! EVAL_BASE EVAL_SEEDS`.

use isnc_core::allocation::{
    allocate, allocate_over_set, residual_unit, Allocation, EllipsoidSet, SlotProblem,
};
use isnc_core::array::Steering;
use isnc_core::bound::Margin;
use isnc_core::channel::{los, los_jacobian};
use isnc_core::onboard::Onboard;
use isnc_core::pipeline::SlotPlan;
use isnc_core::state::{position, velocity, TargetState};
use isnc_host::bound::covariance::factor;
use isnc_host::paper::bound_size::band_names;
use isnc_host::reference::ellipsoid::leaking_users;
use isnc_host::scenario::Scenario;
use isnc_host::sim::closed_loop::{self, Allocator, Observer, RunConfig};
use isnc_host::ISNC;
use nalgebra::{Complex, SMatrix, Vector3};
use rayon::prelude::*;

/// The quantile of each of the set's two levels (together, by the union bound, 0.999).
const LEVEL_QUANTILE: f64 = 0.9995;
/// The chi-square(3) quantile of the same probability.
const CHI2_3: f64 = 17.73;
/// Allocations per slot: the core (ball), over the ball, over the set at each level, genie.
const COUNTS: usize = 5;

/// One slot, reduced to what the tables read.
struct Slot {
    band: usize,
    sigma_h2: f64,
    /// The true position's NEES.
    nees: f64,
    /// The E-UAV's true velocity changed since the previous planned slot: a turn the
    /// prediction, made from echoes before it, cannot know (the turn's own slot).
    turn: bool,
    /// The true residual over u.
    residual: f64,
    /// u, the residual's unit.
    unit: f64,
    /// |(J L)^H w| for w along the predicted wiretap channel.
    gain_wiretap: f64,
    /// The same for each user's direction.
    gain_users: Vec<f64>,
    /// Served users (`COUNTS`), when evaluated.
    served: Option<[usize; COUNTS]>,
    /// Per level: served users of the set's allocation that leak at the true channel, and
    /// those the reference's bound over the set rejects.
    defects: [(usize, usize); 2],
}

/// (kappa^2, c) of a set.
type Level = (f64, f64);

struct Slots {
    beta0: f64,
    users: Vec<Vector3<f64>>,
    /// The levels to evaluate the allocations at (none: calibration only).
    levels: Option<[Level; 2]>,
    out: Vec<Slot>,
    /// The true velocity at the previous planned slot.
    last_velocity: Option<Vector3<f64>>,
}

impl Observer<f64> for Slots {
    fn planned(
        &mut self,
        _n: usize,
        onboard: &Onboard<f64>,
        plan: &SlotPlan<'_, f64, isnc_host::Error>,
        truth: &TargetState<f64>,
    ) {
        let Some(problem) = plan.problem else {
            return;
        };
        let v_true = velocity(truth);
        let turn = self
            .last_velocity
            .replace(v_true)
            .is_some_and(|v| (v - v_true).norm() > 1e-9 * v.norm().max(1.0));
        let tracker = onboard.tracker();
        let q_b = plan.flight.own().q;
        let q = position(tracker.predicted());
        let c = tracker.bound_covariance();
        let q_true = position(truth);
        let (Ok(h), Ok(h_true), Ok(jac), Some(c_inv)) = (
            los(self.beta0, &q_b, &q),
            los(self.beta0, &q_b, &q_true),
            los_jacobian(self.beta0, &q_b, &q),
            c.try_inverse(),
        ) else {
            return;
        };
        let e = q_true - q;
        let jl = jac * factor(&c).map(|x| Complex::new(x, 0.0));
        let unit = residual_unit(&jl, &h);
        let residual = (h_true - h - jac * e.map(|x| Complex::new(x, 0.0))).norm_squared();
        let gain = |w: &Steering<f64>| (jl.adjoint() * w).norm() / w.norm();
        let point = EllipsoidSet {
            m: SMatrix::zeros(),
            rho: 0.0,
        };
        let (mut served, mut defects) = (None, [(0, 0); 2]);
        if let Some(levels) = self.levels {
            let mut count = [0; COUNTS];
            let over = |set: &EllipsoidSet<f64>, p: &SlotProblem<f64>| {
                let mut a = Allocation::empty();
                allocate_over_set(p, set, None, &mut a).map(|_| a).ok()
            };
            count[0] = allocate(problem).map_or(0, |a| a.served);
            let ball = EllipsoidSet {
                m: SMatrix::zeros(),
                rho: problem.sigma_h2.sqrt(),
            };
            count[1] = over(&ball, problem).map_or(0, |a| a.served);
            for (i, (kappa2, c)) in levels.into_iter().enumerate() {
                let set = EllipsoidSet {
                    m: jl * Complex::new(kappa2.sqrt(), 0.0),
                    rho: (c * unit).sqrt(),
                };
                if let Some(a) = over(&set, problem) {
                    count[2 + i] = a.served;
                    defects[i] = (
                        leaking_users(problem, &a.precoders, &h_true, &point).len(),
                        leaking_users(problem, &a.precoders, &h, &set).len(),
                    );
                }
            }
            let mut genie = *problem;
            genie.h_be = h_true;
            count[4] = over(&point, &genie).map_or(0, |a| a.served);
            served = Some(count);
        }
        self.out.push(Slot {
            band: Margin::band((q - q_b).norm()),
            sigma_h2: problem.sigma_h2,
            nees: (e.transpose() * c_inv * e)[(0, 0)],
            turn,
            residual: residual / unit,
            unit,
            gain_wiretap: gain(&h),
            gain_users: self
                .users
                .iter()
                .filter_map(|u| los(self.beta0, &q_b, u).ok())
                .map(|hk| gain(&hk))
                .collect(),
            served,
            defects,
        });
    }
}

/// The planned slots of the ISNC runs with world seeds `base..base + seeds`.
fn slots(sc: &Scenario, base: u64, seeds: u64, levels: Option<[Level; 2]>) -> Vec<Slot> {
    let users: Vec<Vector3<f64>> = sc.users()[..sc.params().users].to_vec();
    (0..seeds)
        .into_par_iter()
        .flat_map(|i| {
            let cfg = RunConfig {
                scenario: sc.name.clone(),
                scheme: &ISNC,
                chase: 0.5,
                look_ahead: 5,
                omega: 0.0,
                allocator: Allocator::Core,
                seed: base + i,
                faults: Default::default(),
            };
            let mut o = Slots {
                beta0: sc.params().beta0,
                users: users.clone(),
                levels,
                out: Vec::new(),
                last_velocity: None,
            };
            closed_loop::run_observed(sc, &cfg, &mut o).expect("closed-loop run");
            o.out
        })
        .collect()
}

fn quantile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((p * v.len() as f64) as usize).min(v.len() - 1)]
}

fn geometric_mean(x: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v.ln(), n + 1));
    (s / n.max(1) as f64).exp()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 5 {
        eprintln!("usage: ellipsoid_size SCENARIOS CAL_BASE CAL_SEEDS EVAL_BASE EVAL_SEEDS");
        std::process::exit(2);
    }
    let scenarios: Vec<Scenario> = args[0]
        .split(',')
        .map(|s| Scenario::resolve(s).expect("scenario"))
        .collect();
    let n = |i: usize| -> u64 { args[i].parse().expect("a seed or a count") };
    let cal: Vec<Slot> = scenarios
        .iter()
        .flat_map(|sc| slots(sc, n(1), n(2), None))
        .collect();
    let sc = &scenarios[0];
    let nees: Vec<f64> = cal.iter().map(|s| s.nees).collect();
    let kappa2 = quantile(nees.clone(), LEVEL_QUANTILE);
    // The residual where the ellipsoid holds the position error: beyond it the set has missed.
    let residual: Vec<f64> = cal
        .iter()
        .filter(|s| s.nees <= kappa2)
        .map(|s| s.residual)
        .collect();
    let level = (kappa2, quantile(residual.clone(), LEVEL_QUANTILE));
    println!(
        "calibration: {} slots; true NEES median {:.2}, 0.99 {:.1}, {LEVEL_QUANTILE} {:.1}; true \
         residual / unit where the NEES is within it: median {:.2e}, 0.99 {:.2}, {LEVEL_QUANTILE} \
         {:.2}",
        cal.len(),
        quantile(nees.clone(), 0.5),
        quantile(nees, 0.99),
        level.0,
        quantile(residual.clone(), 0.5),
        quantile(residual, 0.99),
        level.1,
    );
    // The NEES of the turn's own slots and of the others apart: what the level covers.
    for (turn, name) in [(true, "the turn's own slots"), (false, "the other slots")] {
        let part: Vec<f64> = cal
            .iter()
            .filter(|s| s.turn == turn)
            .map(|s| s.nees)
            .collect();
        if part.is_empty() {
            continue;
        }
        println!(
            "  {name}: {} ({:.1} %), true NEES median {:.2}, 0.99 {:.1}, {LEVEL_QUANTILE} {:.1}; \
             share within kappa^2 = {:.1}: {:.4}, within {CHI2_3}: {:.4}",
            part.len(),
            100.0 * part.len() as f64 / cal.len() as f64,
            quantile(part.clone(), 0.5),
            quantile(part.clone(), 0.99),
            quantile(part.clone(), LEVEL_QUANTILE),
            level.0,
            part.iter().filter(|x| **x <= level.0).count() as f64 / part.len() as f64,
            part.iter().filter(|x| **x <= CHI2_3).count() as f64 / part.len() as f64,
        );
    }
    println!();
    let levels = [(CHI2_3, level.1), level];
    let eval = slots(sc, n(3), n(4), Some(levels));
    println!(
        "| slots | rho^2 / sigma_h^2 | kappa^2 | covers the truth | size / ball along h^ | \
         along the users | users' size < ball |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    for (band, name) in std::iter::once((None, "all".to_string())).chain(
        band_names()
            .into_iter()
            .enumerate()
            .map(|(i, b)| (Some(i), b)),
    ) {
        let sel: Vec<&Slot> = eval
            .iter()
            .filter(|s| band.is_none_or(|b| b == s.band))
            .collect();
        if sel.is_empty() {
            continue;
        }
        for (i, (kappa2, c)) in levels.into_iter().enumerate() {
            let rho = |s: &Slot| (c * s.unit).sqrt();
            let size = |g: f64, s: &Slot| (kappa2.sqrt() * g + rho(s)).powi(2) / s.sigma_h2;
            let users = |s: &Slot| geometric_mean(s.gain_users.iter().map(|g| size(*g, s)));
            let covered = sel
                .iter()
                .filter(|s| s.nees <= kappa2 && s.residual <= c)
                .count();
            let (label, rho2) = if i == 0 {
                (
                    format!("{name} ({})", sel.len()),
                    format!(
                        "{:.3}",
                        geometric_mean(sel.iter().map(|s| rho(s).powi(2) / s.sigma_h2))
                    ),
                )
            } else {
                (String::new(), String::new())
            };
            println!(
                "| {label} | {rho2} | {kappa2:.1} | {:.4} | {:.2} | {:.2} | {:.3} |",
                covered as f64 / sel.len() as f64,
                geometric_mean(sel.iter().map(|s| size(s.gain_wiretap, s))),
                geometric_mean(sel.iter().map(|s| users(s))),
                sel.iter().filter(|s| users(s) < 1.0).count() as f64 / sel.len() as f64,
            );
        }
    }
    let evaluated: Vec<[usize; COUNTS]> = eval.iter().filter_map(|s| s.served).collect();
    let mean = |i: usize| {
        evaluated.iter().map(|c| c[i] as f64).sum::<f64>() / evaluated.len().max(1) as f64
    };
    println!(
        "\nserved users per slot ({} slots): the core (ball) {:.3}, allocate_over_set over the \
         ball {:.3}, at the true channel {:.3}",
        evaluated.len(),
        mean(0),
        mean(1),
        mean(4),
    );
    for (i, (kappa2, c)) in levels.into_iter().enumerate() {
        let scheduled: usize = evaluated.iter().map(|c| c[2 + i]).sum();
        let (leaks, rejected) = eval
            .iter()
            .fold((0, 0), |(a, b), s| (a + s.defects[i].0, b + s.defects[i].1));
        println!(
            "  over the set at kappa^2 = {kappa2:.1}, c = {c:.2}: {:.3}; of {scheduled} scheduled \
             user-slots, {leaks} leak at the true channel, {rejected} fail the reference's bound",
            mean(2 + i),
        );
    }
}
