//! The check engine of `isnc check navigation` (also used by tests and benches): the core's
//! navigator against the Clarabel reference ([`crate::reference::navigation`]) on random states.
//!
//! States cycle through four kinds ([`StateKind`]): anywhere inside the box, on one of its faces,
//! near the E-UAV (closer than 2 d_min), and at high speed toward a wall; the look-ahead L is
//! uniform in 1 ..= 8, the E-UAV moves at up to 10 m/s and the destination follows eq.
//! Navigation_Destination with a random lambda in (-0.95, 0.95). Sample i draws from ChaCha8
//! stream i of the seed, so a run is reproducible and independent of the thread count.
//!
//! Per sample: the core (in scalar `T`, inputs rounded to it) and the reference (f64) solve the
//! same problem: the strict problem under the core's C4 choice when the core's plan is strict
//! (then the reference must find it feasible and the accelerations are compared, Euclidean
//! distance), else the coasting choice the fallback penalizes (the reference must find it
//! infeasible too, and the penalized objectives of both accelerations are compared, evaluated by
//! the reference in f64, relative difference). For L = 1 the reference also solves all six
//! half-spaces' strict problems ([`NavProblem::solve_best_half_space`]): the core must be strict
//! exactly when one of them is feasible, with the best one's distance (`max_l1_obj_gap`). The last stdout line:
//! `samples feasibility_agreement max_accel_diff max_penalized_obj_gap max_l1_obj_gap
//! max_iterations max_fallback_evaluations`.
//! The check fails unless the agreement is 1 (including the L = 1 exactness), `max_accel_diff`
//! <= 1e-3 m/s^2 (f64) or 1e-2 (f32), `max_l1_obj_gap` <= 1e-6 (f64) or 1e-4 (f32) relative, no
//! reference solve failed, and every core plan keeps C1 and C2 (and C3, C4 when strict) up to
//! rounding: 1e-9 (f64) or 1e-5 (f32) relative to V_max, A_cc and the box size.

use crate::reference::navigation::NavProblem;
use crate::Result;
use isnc_core::navigation::{destination, HalfSpace, NavConfig, NavMode, Navigator};
use isnc_core::params::Params;
use isnc_core::state::OwnState;
use isnc_core::{Real, L_MAX};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Where a random state lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateKind {
    /// Uniform in the flight box, any velocity up to V_max.
    Inside,
    /// On a face of the box (one coordinate at q_min or q_max).
    Face,
    /// The E-UAV closer than 2 d_min.
    NearEve,
    /// Within 60 m of a wall, 0.6 to 1 V_max, heading at most 60 degrees off its normal.
    TowardWall,
}

/// The kinds in the order samples cycle through them.
pub const KINDS: [StateKind; 4] = [
    StateKind::Inside,
    StateKind::Face,
    StateKind::NearEve,
    StateKind::TowardWall,
];

fn in_box(rng: &mut ChaCha8Rng, p: &Params<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| rng.gen_range(p.q_min[i]..=p.q_max[i]))
}

fn in_ball(rng: &mut ChaCha8Rng, radius: f64) -> Vector3<f64> {
    loop {
        let v = Vector3::from_fn(|_, _| rng.gen_range(-1.0..=1.0));
        if v.norm_squared() <= 1.0 {
            return v * radius;
        }
    }
}

/// One random navigation problem of `kind` with look-ahead `l` (1 ..= L_MAX).
pub fn sample(rng: &mut ChaCha8Rng, p: &Params<f64>, kind: StateKind, l: usize) -> NavProblem {
    let mut q = in_box(rng, p);
    let mut v = in_ball(rng, p.v_max);
    let mut q_e = in_box(rng, p);
    let v_e = in_ball(rng, 10.0);
    let axis = rng.gen_range(0..3);
    let upper = rng.gen_bool(0.5);
    match kind {
        StateKind::Inside => {}
        StateKind::Face => q[axis] = if upper { p.q_max[axis] } else { p.q_min[axis] },
        StateKind::NearEve => {
            let dir = loop {
                let u = in_ball(rng, 1.0);
                if u.norm() > 1e-3 {
                    break u.normalize();
                }
            };
            q_e = q + dir * rng.gen_range(0.0..2.0 * p.d_min);
        }
        StateKind::TowardWall => {
            let extent = p.q_max[axis] - p.q_min[axis];
            let gap = rng.gen_range(0.0..60f64.min(extent));
            q[axis] = if upper {
                p.q_max[axis] - gap
            } else {
                p.q_min[axis] + gap
            };
            let mut normal = Vector3::zeros();
            normal[axis] = if upper { 1.0 } else { -1.0 };
            let mut tangent = in_ball(rng, 1.0);
            tangent[axis] = 0.0;
            let tangent = tangent.try_normalize(1e-9).unwrap_or_else(Vector3::zeros);
            let theta = rng.gen_range(0.0..60f64.to_radians());
            let speed = p.v_max * rng.gen_range(0.6..=1.0);
            v = (normal * theta.cos() + tangent * theta.sin()) * speed;
        }
    }
    let eve: Vec<_> = (0..l)
        .map(|k| q_e + v_e * ((k + 1) as f64 * p.slot_s))
        .collect();
    let q_com = Vector3::new(
        rng.gen_range(p.q_min.x..=p.q_max.x),
        rng.gen_range(p.q_min.y..=p.q_max.y),
        p.q_min.z,
    );
    let chase = rng.gen_range(-0.95..0.95);
    let config = NavConfig::<f64>::paper();
    NavProblem {
        destination: destination(chase, &q_com, &eve[0]),
        params: *p,
        own: OwnState { q, v },
        eve,
        omega_c3: config.omega_c3,
        omega_c4: config.omega_c4,
        c4: None,
    }
}

/// Sample `i` of a run from `seed`: ChaCha8 stream `i`, kind `KINDS[i % 4]`, L uniform in
/// 1 ..= L_MAX.
pub fn sample_at(params: &Params<f64>, seed: u64, i: usize) -> (NavProblem, StateKind) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(i as u64);
    let kind = KINDS[i % KINDS.len()];
    let l = rng.gen_range(1..=L_MAX);
    (sample(&mut rng, params, kind, l), kind)
}

/// The core's plan, computed in `T` from the problem rounded to `T`, returned in f64.
pub struct CorePlan {
    /// The acceleration (m/s^2).
    pub acceleration: Vector3<f64>,
    /// Its mode.
    pub mode: NavMode,
    /// Its distance ||q_Des - q_b\[n\]|| when strict (m).
    pub objective: f64,
    /// C4's half-space per step (length L).
    pub c4: Vec<HalfSpace>,
    /// Its evaluations.
    pub iterations: u32,
}

/// The core's plan of `pr` in scalar `T`.
pub fn core_plan<T: Real>(pr: &NavProblem) -> Result<CorePlan> {
    let c = |v: &Vector3<f64>| v.map(T::lit);
    let mut config = NavConfig::<T>::paper();
    config.omega_c3 = T::lit(pr.omega_c3);
    config.omega_c4 = T::lit(pr.omega_c4);
    let nav = Navigator::new(config, pr.look_ahead())?;
    let own = OwnState {
        q: c(&pr.own.q),
        v: c(&pr.own.v),
    };
    let eve: Vec<Vector3<T>> = pr.eve.iter().map(c).collect();
    let plan = nav.plan(&pr.params.cast::<T>(), &own, &c(&pr.destination), &eve)?;
    Ok(CorePlan {
        acceleration: plan.acceleration.map(Real::to_f64),
        mode: plan.mode,
        objective: plan.objective.to_f64(),
        c4: plan.c4[..pr.look_ahead()].to_vec(),
        iterations: plan.iterations,
    })
}

/// The comparison of one sample.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    /// What kind of state.
    pub kind: StateKind,
    /// Look-ahead L.
    pub look_ahead: usize,
    /// The core's mode.
    pub mode: NavMode,
    /// The reference found the strict problem feasible.
    pub reference_feasible: bool,
    /// ||a_core - a_ref|| when both are feasible (m/s^2).
    pub accel_diff: Option<f64>,
    /// |F(a_core) - F(a_ref)| / F(a_ref) of the penalized objective when both are infeasible.
    pub obj_gap: Option<f64>,
    /// L = 1: the core is strict exactly when one of the six half-spaces is (Clarabel).
    pub l1_agree: bool,
    /// L = 1, both strict: |d_core - d_best| / max(d_best, 1) against the best of the six.
    pub l1_obj_gap: Option<f64>,
    /// The core's separable evaluations.
    pub iterations: u32,
    /// Clarabel's interior-point iterations (last solve).
    pub reference_iterations: u32,
    /// Clarabel stopped at reduced accuracy.
    pub reference_reduced: bool,
    /// [`NavProblem::feasibility_margin`] (m/s^2, negative = infeasible).
    pub margin: f64,
    /// Largest relative violation of C1 (by V_max) and C2 (by A_cc) of the core's plan.
    pub hard_violation: f64,
    /// Largest violation of C3 and of the C4 restriction, relative to the box size, when the
    /// core's plan is strict (0 otherwise).
    pub strict_violation: f64,
}

/// Compares the core (in `T`) with the reference on one problem (module docs).
pub fn compare<T: Real>(pr: &NavProblem, kind: StateKind) -> Result<Outcome> {
    let core = core_plan::<T>(pr)?;
    let mut same = pr.clone();
    same.c4 = (core.mode == NavMode::Strict).then(|| core.c4.clone());
    let reference = same.solve_reference()?;
    let (l1_agree, l1_obj_gap) = if pr.look_ahead() == 1 {
        let best = pr.solve_best_half_space()?;
        let strict = core.mode == NavMode::Strict;
        let gap = match (&best, strict) {
            (Some((_, b)), true) => {
                Some((core.objective - b.objective).abs() / b.objective.max(1.0))
            }
            _ => None,
        };
        (best.is_some() == strict, gap)
    } else {
        (true, None)
    };
    let a = core.acceleration;
    let p = &pr.params;
    let speed = (pr.own.v + a * p.slot_s).norm();
    let c1 = (speed - p.v_max).max(0.0) / p.v_max;
    let c2 = (0..3)
        .map(|i| (a[i].abs() - p.a_max[i]).max(0.0) / p.a_max[i])
        .fold(0.0, f64::max);
    let size = (p.q_max - p.q_min).max();
    let strict_violation = if core.mode == NavMode::Strict {
        same.rows()
            .iter()
            .map(|r| (r.g.dot(&a) - r.h).max(0.0) / size)
            .fold(0.0, f64::max)
    } else {
        0.0
    };
    let feasible = core.mode == NavMode::Strict;
    let accel_diff = (feasible && reference.feasible).then(|| (a - reference.acceleration).norm());
    let obj_gap = (!feasible && !reference.feasible).then(|| {
        let f_ref = pr.penalized_objective(&reference.acceleration);
        (pr.penalized_objective(&a) - f_ref).abs() / f_ref.max(1e-12)
    });
    Ok(Outcome {
        kind,
        look_ahead: pr.look_ahead(),
        mode: core.mode,
        reference_feasible: reference.feasible,
        accel_diff,
        obj_gap,
        l1_agree,
        l1_obj_gap,
        iterations: core.iterations,
        reference_iterations: reference.iterations,
        reference_reduced: reference.reduced_accuracy,
        margin: pr.feasibility_margin(),
        hard_violation: c1.max(c2),
        strict_violation,
    })
}

/// Aggregate of a check run.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Samples compared.
    pub samples: usize,
    /// Samples where core and reference agree on the strict problem's feasibility.
    pub agree: usize,
    /// Samples both found feasible.
    pub both_feasible: usize,
    /// Samples both found infeasible.
    pub both_infeasible: usize,
    /// Core plans in [`NavMode::Braking`].
    pub braking: usize,
    /// Largest ||a_core - a_ref|| over the both-feasible samples (m/s^2).
    pub max_accel_diff: f64,
    /// Largest relative penalized-objective gap over the both-infeasible samples.
    pub max_penalized_obj_gap: f64,
    /// L = 1 samples where the core's feasibility differs from the best of six half-spaces.
    pub l1_disagreements: usize,
    /// L = 1 samples compared with the six half-spaces.
    pub l1_samples: usize,
    /// Largest relative distance gap to the best of the six half-spaces (L = 1, strict).
    pub max_l1_obj_gap: f64,
    /// Largest evaluation count of a fallback plan (strict search included).
    pub max_fallback_iterations: u32,
    /// Largest core iteration count.
    pub max_iterations: u32,
    /// Largest core iteration count among strict plans.
    pub max_strict_iterations: u32,
    /// Mean core iteration count among fallback plans.
    pub mean_fallback_iterations: f64,
    /// Largest Clarabel iteration count.
    pub max_reference_iterations: u32,
    /// Smallest |feasibility margin| (m/s^2): how close a sample came to the boundary.
    pub min_abs_margin: f64,
    /// Largest relative C1/C2 violation of a core plan.
    pub max_hard_violation: f64,
    /// Largest relative C3/C4 violation of a strict core plan.
    pub max_strict_violation: f64,
    /// Reference solves that failed.
    pub reference_failures: usize,
    /// Reference solves at Clarabel's reduced accuracy.
    pub reference_reduced: usize,
    /// (sample, margin, core mode, reference feasible) of the disagreements.
    pub disagreements: Vec<(usize, f64, NavMode, bool)>,
    /// The sample with the largest acceleration difference.
    pub worst_accel_sample: Option<usize>,
    /// Samples per kind, in the order of [`KINDS`].
    pub per_kind: [usize; 4],
}

impl Summary {
    /// Fraction of samples with the same feasibility verdict.
    pub fn feasibility_agreement(&self) -> f64 {
        if self.samples == 0 {
            return 0.0;
        }
        self.agree as f64 / self.samples as f64
    }

    /// The acceleration tolerance for a core in `T`: 1e-3 m/s^2 (f64), 1e-2 (f32).
    pub fn accel_tolerance<T: Real>() -> f64 {
        if single::<T>() {
            1e-2
        } else {
            1e-3
        }
    }

    /// The rounding tolerance on constraint violations (relative): 1e-9 (f64), 1e-5 (f32).
    pub fn rounding_tolerance<T: Real>() -> f64 {
        if single::<T>() {
            1e-5
        } else {
            1e-9
        }
    }

    /// The tolerance on the L = 1 distance against the best of six: 1e-6 (f64), 1e-4 (f32).
    pub fn l1_tolerance<T: Real>() -> f64 {
        if single::<T>() {
            1e-4
        } else {
            1e-6
        }
    }

    /// The pass criterion of the module docs, for a core in `T`.
    pub fn passes<T: Real>(&self) -> bool {
        let tol = Self::rounding_tolerance::<T>();
        self.samples > 0
            && self.agree == self.samples
            && self.l1_disagreements == 0
            && self.max_l1_obj_gap <= Self::l1_tolerance::<T>()
            && self.max_accel_diff <= Self::accel_tolerance::<T>()
            && self.reference_failures == 0
            && self.max_hard_violation <= tol
            && self.max_strict_violation <= tol
    }

    /// The `key=value` summary line.
    pub fn line(&self) -> String {
        format!(
            "samples={} feasibility_agreement={} max_accel_diff={:.3e} max_penalized_obj_gap={:.3e} max_l1_obj_gap={:.3e} max_iterations={} max_fallback_evaluations={}",
            self.samples,
            self.feasibility_agreement(),
            self.max_accel_diff,
            self.max_penalized_obj_gap,
            self.max_l1_obj_gap,
            self.max_iterations,
            self.max_fallback_iterations
        )
    }
}

/// The scalar is single precision (f32).
fn single<T: Real>() -> bool {
    T::default_epsilon().to_f64() > 1e-10
}

/// Runs `samples` comparisons from `seed` with Table I `params`, the core in `T`.
pub fn check<T: Real>(params: &Params<f64>, samples: usize, seed: u64) -> Result<Summary> {
    let results: Vec<(usize, Result<Outcome>)> = (0..samples)
        .into_par_iter()
        .map(|i| {
            let (pr, kind) = sample_at(params, seed, i);
            (i, compare::<T>(&pr, kind))
        })
        .collect();
    let mut s = Summary {
        min_abs_margin: f64::INFINITY,
        ..Summary::default()
    };
    let (mut fallback_iters, mut fallbacks) = (0u64, 0u64);
    for (i, r) in results {
        let o = match r {
            Ok(o) => o,
            Err(crate::Error::Solver { solver, message }) => {
                eprintln!("sample {i}: {solver}: {message}");
                s.reference_failures += 1;
                continue;
            }
            Err(e) => return Err(e),
        };
        s.samples += 1;
        if let Some(k) = KINDS.iter().position(|k| *k == o.kind) {
            s.per_kind[k] += 1;
        }
        let feasible = o.mode == NavMode::Strict;
        if feasible == o.reference_feasible {
            s.agree += 1;
        } else {
            s.disagreements
                .push((i, o.margin, o.mode, o.reference_feasible));
        }
        if o.mode == NavMode::Braking {
            s.braking += 1;
        }
        if let Some(d) = o.accel_diff {
            s.both_feasible += 1;
            if d > s.max_accel_diff || s.worst_accel_sample.is_none() {
                s.max_accel_diff = d;
                s.worst_accel_sample = Some(i);
            }
        }
        if let Some(g) = o.obj_gap {
            s.both_infeasible += 1;
            s.max_penalized_obj_gap = s.max_penalized_obj_gap.max(g);
        }
        if o.look_ahead == 1 {
            s.l1_samples += 1;
            s.l1_disagreements += usize::from(!o.l1_agree);
        }
        if let Some(g) = o.l1_obj_gap {
            s.max_l1_obj_gap = s.max_l1_obj_gap.max(g);
        }
        if o.mode == NavMode::Penalized {
            s.max_fallback_iterations = s.max_fallback_iterations.max(o.iterations);
        }
        s.max_iterations = s.max_iterations.max(o.iterations);
        if feasible {
            s.max_strict_iterations = s.max_strict_iterations.max(o.iterations);
        } else {
            fallback_iters += u64::from(o.iterations);
            fallbacks += 1;
        }
        s.max_reference_iterations = s.max_reference_iterations.max(o.reference_iterations);
        s.reference_reduced += usize::from(o.reference_reduced);
        s.min_abs_margin = s.min_abs_margin.min(o.margin.abs());
        s.max_hard_violation = s.max_hard_violation.max(o.hard_violation);
        s.max_strict_violation = s.max_strict_violation.max(o.strict_violation);
    }
    if fallbacks > 0 {
        s.mean_fallback_iterations = fallback_iters as f64 / fallbacks as f64;
    }
    Ok(s)
}
