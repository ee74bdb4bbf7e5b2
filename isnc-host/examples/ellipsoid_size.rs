//! The covariance-shaped uncertainty set against the paper's ball (docs/design.md §4, "An
//! uncertainty set shaped by the covariance: measured"). Per planned slot of the ISNC runs
//! (lambda = 0.5, L = 5, omega = 0), with q^ the predicted E-UAV position, C the predicted position
//! covariance the bound is fed (`Tracker::bound_covariance`) and J = dh/dq at q^
//! (`isnc_core::channel::los_jacobian`), the set
//!
//! ```text
//! E(kappa^2) = { J e : e^T C^{-1} e <= kappa^2 }  (+)  { r : |r| <= rho }
//! ```
//!
//! with rho^2 the 0.999 quantile of the linearisation residual |h(q^ + e) - h(q^) - J e|^2 over
//! 2000 draws e ~ N(0, C). It covers the true error when the true position's NEES
//! (q_e - q^)^T C^{-1} (q_e - q^) is at most kappa^2 and its residual at most rho. Three levels
//! kappa^2: the chi-square(3) quantile of the paper's coverage 0.999 (16.27: the set is right if C
//! is); the 0.999 quantile of the true NEES measured on calibration seeds, overall; and the same
//! per distance band of the predicted distance (the bound's margin bands; the overall quantile
//! for a band with fewer than 500 calibration slots). Each is evaluated on other seeds.
//! Its size in a unit direction w is its worst case of |w^H dh|^2, (kappa |(J L)^H w| + rho)^2
//! (C = L L^T), against the ball's sigma_h^2; w along the predicted wiretap channel and along each
//! user's channel (geometric mean over the users).
//!
//! **What it serves** (the evaluation seeds, at each level). The core allocator's served
//! users under the ball, against the largest schedule (K~ from K down) that one design of the
//! core's family (`allocate_schedule` at sigma_h^2 scaled by 0, 1/64, 1/16, 1/4, 1: zero forcing,
//! AN along the users' null space, masks sized for that ball) passes for every served user under
//! the ball, under the set (`isnc_host::reference::ellipsoid::worst_case_over_set`, centred on
//! the predicted channel) and at the true channel (the genie); and the set's schedules' leakage
//! at the true channel.
//!
//! `cargo run --release -p isnc-host --example ellipsoid_size -- SCENARIO CAL_BASE CAL_SEEDS
//! EVAL_BASE EVAL_SEEDS`.

use isnc_core::allocation::{allocate, allocate_schedule, leakage_target, Allocation, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::bound::Margin;
use isnc_core::channel::{los, los_jacobian};
use isnc_core::onboard::Onboard;
use isnc_core::params::M_E;
use isnc_core::pipeline::SlotPlan;
use isnc_core::state::{position, TargetState};
use isnc_host::bound::covariance::factor;
use isnc_host::paper::bound_size::band_names;
use isnc_host::reference::ellipsoid::{worst_case_over_set, EllipsoidSet};
use isnc_host::reference::verify::outer;
use isnc_host::scenario::Scenario;
use isnc_host::sim::closed_loop::{self, Allocator, Observer, RunConfig};
use isnc_host::ISNC;
use nalgebra::{Complex, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// The draws of the residual's quantile.
const DRAWS: usize = 2000;
/// The paper's coverage.
const COVERAGE: f64 = 0.999;

/// One slot's set, reduced to what the table reads.
struct Slot {
    band: usize,
    sigma_h2: f64,
    /// The true position's NEES.
    nees: f64,
    /// Whether the true error's residual is within rho.
    residual_within: bool,
    rho: f64,
    /// |(J L)^H w| for w along the predicted wiretap channel.
    gain_wiretap: f64,
    /// The same for each user's direction.
    gain_users: Vec<f64>,
    /// Served users: the core under the ball, and its family under the ball, the set at each
    /// level and the truth (with `Slots::kappa2` set).
    served: Option<[usize; LEVELS + 3]>,
    /// Served users of the set's schedules (per level) whose leakage at the true channel exceeds
    /// the target.
    leaks: [usize; LEVELS],
}

/// The distance bands of the bound's margin.
const BANDS: usize = isnc_core::bound::MARGIN_EDGES_M.len() + 1;
/// A level kappa^2 per distance band.
type Levels = [f64; BANDS];
/// The levels compared: the chi-square quantile, the measured one overall and per band.
const LEVELS: usize = 3;

/// The design scales of sigma_h^2 of the family.
const FAMILY: [f64; 5] = [0.0, 1.0 / 64.0, 1.0 / 16.0, 0.25, 1.0];

/// Whether served user `k` of `alloc` passes the leakage target over `set` around `h`.
fn passes_user(
    problem: &SlotProblem<f64>,
    alloc: &Allocation<f64>,
    k: usize,
    h: &Steering<f64>,
    set: &EllipsoidSet,
) -> bool {
    let gamma = leakage_target(&problem.params) * (1.0 + 1e-6);
    let pre = &alloc.precoders;
    let form = outer(&pre.w[k]) - outer(&pre.w_e) * Complex::new(gamma, 0.0);
    worst_case_over_set(&form, h, set) <= gamma * problem.params.noise_eve / M_E as f64
}

/// The largest schedule a design of the family passes over `set` around `h` (and the design).
fn largest(
    problem: &SlotProblem<f64>,
    h: &Steering<f64>,
    set: &EllipsoidSet,
) -> (usize, Option<Allocation<f64>>) {
    for k in (1..=problem.params.users).rev() {
        for s in FAMILY {
            let mut p = *problem;
            p.sigma_h2 = problem.sigma_h2 * s;
            if let Ok(Some(alloc)) = allocate_schedule(&p, k) {
                if (0..problem.params.users)
                    .filter(|&u| alloc.precoders.served[u])
                    .all(|u| passes_user(problem, &alloc, u, h, set))
                {
                    return (k, Some(alloc));
                }
            }
        }
    }
    (0, None)
}

struct Slots {
    beta0: f64,
    users: Vec<Vector3<f64>>,
    rng: ChaCha8Rng,
    /// The set's levels for the allocation comparison (none: sizes only).
    kappa2: Option<[Levels; LEVELS]>,
    out: Vec<Slot>,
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
        let sigma_h2 = problem.sigma_h2;
        let tracker = onboard.tracker();
        let q_b = plan.flight.own().q;
        let q = position(tracker.predicted());
        let c = tracker.bound_covariance();
        let (Ok(h), Ok(jac), Some(c_inv)) = (
            los(self.beta0, &q_b, &q),
            los_jacobian(self.beta0, &q_b, &q),
            c.try_inverse(),
        ) else {
            return;
        };
        let l = factor(&c);
        let residual2 = |e: &Vector3<f64>| {
            let exact = los(self.beta0, &q_b, &(q + e)).ok()? - h;
            Some((exact - jac * e.map(|x| Complex::new(x, 0.0))).norm_squared())
        };
        let mut drawn: Vec<f64> = (0..DRAWS)
            .filter_map(|_| {
                let z = Vector3::from_fn(|_, _| StandardNormal.sample(&mut self.rng));
                residual2(&(l * z))
            })
            .collect();
        drawn.sort_by(f64::total_cmp);
        let Some(&rho2) = drawn.get((COVERAGE * drawn.len() as f64) as usize) else {
            return;
        };
        let e_true = position(truth) - q;
        let Some(residual_true) = residual2(&e_true) else {
            return;
        };
        let jl = jac * l.map(|x| Complex::new(x, 0.0));
        let gain = |w: &isnc_core::array::Steering<f64>| (jl.adjoint() * w).norm() / w.norm();
        let gain_users = self
            .users
            .iter()
            .filter_map(|u| los(self.beta0, &q_b, u).ok())
            .map(|hk| gain(&hk))
            .collect();
        let band = Margin::band((q - q_b).norm());
        let (mut served, mut leaks) = (None, [0; LEVELS]);
        if let (Some(levels), Ok(h_true)) = (self.kappa2, los(self.beta0, &q_b, &position(truth))) {
            let ball = EllipsoidSet {
                m: nalgebra::SMatrix::zeros(),
                rho: sigma_h2.sqrt(),
            };
            let point = EllipsoidSet {
                m: nalgebra::SMatrix::zeros(),
                rho: 0.0,
            };
            let mut count = [0; LEVELS + 3];
            count[0] = allocate(problem).map_or(0, |a| a.served);
            count[1] = largest(problem, &h, &ball).0;
            for (i, level) in levels.into_iter().enumerate() {
                let set = EllipsoidSet::new(&jac, &l, level[band], rho2.sqrt());
                let (k, design) = largest(problem, &h, &set);
                count[2 + i] = k;
                if let Some(alloc) = design {
                    leaks[i] = (0..problem.params.users)
                        .filter(|&u| alloc.precoders.served[u])
                        .filter(|&u| !passes_user(problem, &alloc, u, &h_true, &point))
                        .count();
                }
            }
            count[LEVELS + 2] = largest(problem, &h_true, &point).0;
            served = Some(count);
        }
        self.out.push(Slot {
            band,
            sigma_h2,
            nees: (e_true.transpose() * c_inv * e_true)[(0, 0)],
            residual_within: residual_true <= rho2,
            rho: rho2.sqrt(),
            gain_wiretap: gain(&h),
            gain_users,
            served,
            leaks,
        });
    }
}

/// The planned slots of the ISNC runs with world seeds `base..base + seeds`.
fn slots(sc: &Scenario, base: u64, seeds: u64, kappa2: Option<[Levels; LEVELS]>) -> Vec<Slot> {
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
                rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xe11),
                kappa2,
                out: Vec::new(),
            };
            closed_loop::run_observed(sc, &cfg, &mut o).expect("closed-loop run");
            o.out
        })
        .collect()
}

/// The chi-square(3) CDF, erf(sqrt(x / 2)) - sqrt(2 x / pi) e^{-x / 2}.
fn chi2_3_cdf(x: f64) -> f64 {
    libm::erf((x / 2.0).sqrt()) - (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp()
}

/// The chi-square(3) quantile of `p`, by bisection.
fn chi2_3_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 100.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if chi2_3_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn geometric_mean(x: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v.ln(), n + 1));
    (s / n.max(1) as f64).exp()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 5 {
        eprintln!("usage: ellipsoid_size SCENARIO CAL_BASE CAL_SEEDS EVAL_BASE EVAL_SEEDS");
        std::process::exit(2);
    }
    let sc = Scenario::resolve(&args[0]).expect("scenario");
    let n = |i: usize| -> u64 { args[i].parse().expect("a seed or a count") };
    let calibration = slots(&sc, n(1), n(2), None);
    let quantile = |band: Option<usize>| {
        let mut nees: Vec<f64> = calibration
            .iter()
            .filter(|s| band.is_none_or(|b| b == s.band))
            .map(|s| s.nees)
            .collect();
        nees.sort_by(f64::total_cmp);
        let at = |p: f64| nees[((p * nees.len() as f64) as usize).min(nees.len() - 1)];
        (nees.len(), at(0.5), at(0.99), at(COVERAGE))
    };
    let overall = quantile(None);
    let model = [chi2_3_quantile(COVERAGE); BANDS];
    let measured: Levels = std::array::from_fn(|b| match quantile(Some(b)) {
        (n, _, _, q) if n >= 500 => q,
        _ => overall.3,
    });
    println!(
        "calibration: {} slots, true NEES median {:.2}, 0.99 {:.1}, {COVERAGE} {:.1}; per band \
         {measured:.1?}; chi-square(3) {COVERAGE}: {:.2}\n",
        overall.0, overall.1, overall.2, overall.3, model[0],
    );
    let levels = [model, [overall.3; BANDS], measured];
    let eval = slots(&sc, n(3), n(4), Some(levels));
    println!(
        "| slots | rho^2 / sigma_h^2 | kappa^2 | covers the truth | size / ball along h^ | \
         along the users | users' size < ball |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    let bands = band_names();
    for (band, name) in std::iter::once((None, "all".to_string()))
        .chain(bands.into_iter().enumerate().map(|(i, b)| (Some(i), b)))
    {
        let sel: Vec<&Slot> = eval
            .iter()
            .filter(|s| band.is_none_or(|b| b == s.band))
            .collect();
        if sel.is_empty() {
            continue;
        }
        let rho = geometric_mean(sel.iter().map(|s| s.rho * s.rho / s.sigma_h2));
        for (i, level) in levels.into_iter().enumerate() {
            let size = |g: f64, s: &Slot| (level[s.band].sqrt() * g + s.rho).powi(2) / s.sigma_h2;
            let users = |s: &Slot| geometric_mean(s.gain_users.iter().map(|g| size(*g, s)));
            let covered = sel
                .iter()
                .filter(|s| s.nees <= level[s.band] && s.residual_within)
                .count();
            let smaller = sel.iter().filter(|s| users(s) < 1.0).count();
            let label = if i == 0 {
                format!("{name} ({})", sel.len())
            } else {
                String::new()
            };
            let rho = if i == 0 {
                format!("{rho:.3}")
            } else {
                String::new()
            };
            let kappa2 = match band {
                Some(b) => format!("{:.1}", level[b]),
                None if i + 1 < LEVELS => format!("{:.1}", level[0]),
                None => "per band".into(),
            };
            println!(
                "| {label} | {rho} | {kappa2} | {:.4} | {:.2} | {:.2} | {:.3} |",
                covered as f64 / sel.len() as f64,
                geometric_mean(sel.iter().map(|s| size(s.gain_wiretap, s))),
                geometric_mean(sel.iter().map(|s| users(s))),
                smaller as f64 / sel.len() as f64,
            );
        }
    }
    let n = eval.len().max(1) as f64;
    let mean = |i: usize| {
        eval.iter()
            .filter_map(|s| s.served)
            .map(|c| c[i] as f64)
            .sum::<f64>()
            / n
    };
    let scheduled = |i: usize| {
        eval.iter()
            .filter_map(|s| s.served)
            .map(|c| c[i])
            .sum::<usize>()
    };
    let leaks = |i: usize| eval.iter().map(|s| s.leaks[i]).sum::<usize>();
    println!(
        "\nserved users per slot ({} slots): core under the ball {:.3}, its family under the \
         ball {:.3}, at the true channel {:.3}",
        eval.len(),
        mean(0),
        mean(1),
        mean(LEVELS + 2),
    );
    for (i, name) in ["chi-square", "measured", "measured per band"]
        .iter()
        .enumerate()
    {
        println!(
            "  under the set at the {name} level: {:.3} (leaking at the true channel: {} of {} \
             user-slots)",
            mean(2 + i),
            leaks(i),
            scheduled(2 + i),
        );
    }
}
