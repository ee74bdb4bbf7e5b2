//! Reference navigation: the strict problem (eq. NavProblemFormulationII) and the penalized
//! fallback (eq. NavProblemFormulationIII) as second-order cone programs solved by Clarabel, f64.
//!
//! Written from the paper's formulas, independently of the core's interval form: the horizon
//! positions q_b\[n+l\] = q_b\[n-1\] + v_b\[n-1\] (l+1) delta + a (l+1)^2 delta^2 / 2
//! (eq. StatePredictionMulti-Step) enter C3 and C4 as linear rows G a <= h in metres, and
//!
//! * strict: minimize ||q_Des - q_b\[n\]||^2 / 2 (the same minimizer as the norm, but strongly
//!   convex: with the norm's epigraph, Clarabel's default 1e-8 gap left up to 7e-3 m/s^2 in a on
//!   random states, because the norm of a far destination is flat to first order around its
//!   minimizer) s.t. ||v_b\[n-1\] + a delta|| <= V_max (SOC, C1), |a_i| <= A_cc^i (C2), the C3
//!   rows and the C4 rows;
//! * penalized: minimize t + omega_C3 sum s_C3 + omega_C4 sum s_C4 with the same cones, C2, and
//!   for every C3/C4 row G_j a - h_j <= s_j, s_j >= 0 (L1 penalty on the violation in metres).
//!
//! Clarabel runs with gap and feasibility tolerances of 1e-11 ([`TIGHT`], default 1e-8), and
//! again at 1e-9 when it stops at reduced accuracy (`AlmostSolved`) there. Measured on 20 000
//! random states: the default left 7e-4 m/s^2 between its strict solutions and the core's exact
//! projection, 1e-11 leaves 2.5e-5; at 1e-12 Clarabel stalled at reduced accuracy on one state
//! (7e-3 m/s^2 off, with a worse objective than the core's).
//!
//! C4 (printed: max_k |q_b,k - q_e,k| >= d_min, non-convex) is imposed as one half-space per
//! step, s (q_b\[n+l\] - q_e\[n+l|n-1\])_k >= d_min: either given ([`NavProblem::c4`], e.g. the
//! core's choice, to solve the same problem) or docs/design.md §3's coasting rule: the axis of the
//! largest coasting separation |q_b - q_e\[n+l|n-1\]| (zero acceleration, first axis on ties)
//! with its sign (+ for a zero separation). For L = 1, where C4 is the union of its six
//! half-spaces, [`NavProblem::solve_best_half_space`] solves all six strict problems and keeps
//! the best: the exact strict problem.

use crate::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use isnc_core::navigation::HalfSpace;
use isnc_core::params::Params;
use isnc_core::state::OwnState;
use nalgebra::Vector3;

/// Clarabel's gap and feasibility tolerance for the reference (its default is 1e-8).
pub const TIGHT: f64 = 1e-11;

/// The tolerance of the second attempt when Clarabel stops at reduced accuracy at [`TIGHT`].
pub const FALLBACK_TOLERANCE: f64 = 1e-9;

/// One slot's navigation problem in the paper's terms.
#[derive(Debug, Clone)]
pub struct NavProblem {
    /// Table I (slot, V_max, A_cc, box, d_min).
    pub params: Params<f64>,
    /// q_b\[n-1\], v_b\[n-1\].
    pub own: OwnState<f64>,
    /// q_Des\[n\] (eq. Navigation_Destination).
    pub destination: Vector3<f64>,
    /// q_e\[n+l|n-1\] for l = 0 .. L-1 (its length is the look-ahead L).
    pub eve: Vec<Vector3<f64>>,
    /// Penalty weight on C3 violations (per metre).
    pub omega_c3: f64,
    /// Penalty weight on C4 violations (per metre).
    pub omega_c4: f64,
    /// C4's half-space per step (length L); `None`: the coasting rule (module docs).
    pub c4: Option<Vec<HalfSpace>>,
}

/// Which constraint a linear row belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// Position box at one step.
    C3,
    /// Collision restriction at one step.
    C4,
}

/// A linear constraint g . a <= h on the acceleration, in metres.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Coefficients.
    pub g: Vector3<f64>,
    /// Right-hand side.
    pub h: f64,
    /// C3 or C4.
    pub kind: RowKind,
}

/// A reference solution.
#[derive(Debug, Clone, Copy)]
pub struct ReferencePlan {
    /// The acceleration (m/s^2).
    pub acceleration: Vector3<f64>,
    /// The strict problem was feasible.
    pub feasible: bool,
    /// The objective: ||q_Des - q_b\[n\]|| at the solution if feasible, else Clarabel's value of
    /// the penalized objective (m).
    pub objective: f64,
    /// Interior-point iterations of the last solve.
    pub iterations: u32,
    /// Clarabel reached only its reduced accuracy (`AlmostSolved`).
    pub reduced_accuracy: bool,
}

impl NavProblem {
    /// The look-ahead L.
    pub fn look_ahead(&self) -> usize {
        self.eve.len()
    }

    /// q_b\[n+l\] for acceleration `a`.
    pub fn position(&self, l: usize, a: &Vector3<f64>) -> Vector3<f64> {
        let t = (l + 1) as f64 * self.params.slot_s;
        self.own.q + self.own.v * t + a * (0.5 * t * t)
    }

    /// The C3 and C4 rows over the horizon.
    pub fn rows(&self) -> Vec<Row> {
        let p = &self.params;
        let mut rows = Vec::with_capacity(7 * self.eve.len());
        for (l, q_e) in self.eve.iter().enumerate() {
            let coast = self.position(l, &Vector3::zeros());
            let t = (l + 1) as f64 * p.slot_s;
            let cl = 0.5 * t * t;
            for i in 0..3 {
                let mut g = Vector3::zeros();
                g[i] = cl;
                // coast_i + cl a_i <= q_max,i  and  q_min,i <= coast_i + cl a_i
                rows.push(Row {
                    g,
                    h: p.q_max[i] - coast[i],
                    kind: RowKind::C3,
                });
                rows.push(Row {
                    g: -g,
                    h: coast[i] - p.q_min[i],
                    kind: RowKind::C3,
                });
            }
            let sep = coast - q_e;
            let (k, sign) = match self.c4.as_ref().and_then(|c| c.get(l)) {
                Some(h) => (h.axis, if h.positive { 1.0 } else { -1.0 }),
                None => {
                    let mut k = 0;
                    for i in 1..3 {
                        if sep[i].abs() > sep[k].abs() {
                            k = i;
                        }
                    }
                    (k, if sep[k] >= 0.0 { 1.0 } else { -1.0 })
                }
            };
            // sign (coast_k + cl a_k - q_e,k) >= d_min  <=>  -sign cl a_k <= sign sep_k - d_min
            let mut g = Vector3::zeros();
            g[k] = -sign * cl;
            rows.push(Row {
                g,
                h: sign * sep[k] - p.d_min,
                kind: RowKind::C4,
            });
        }
        rows
    }

    /// ||q_Des - q_b\[n\]|| at `a` (m): the strict objective.
    pub fn distance(&self, a: &Vector3<f64>) -> f64 {
        (self.destination - self.position(0, a)).norm()
    }

    /// The penalized objective of eq. NavProblemFormulationIII at `a` (m).
    pub fn penalized_objective(&self, a: &Vector3<f64>) -> f64 {
        self.distance(a)
            + self
                .rows()
                .iter()
                .map(|r| {
                    let w = match r.kind {
                        RowKind::C3 => self.omega_c3,
                        RowKind::C4 => self.omega_c4,
                    };
                    w * (r.g.dot(a) - r.h).max(0.0)
                })
                .sum::<f64>()
    }

    /// Signed distance of the strict problem from the feasibility boundary, in m/s^2 (a
    /// diagnostic, computed exactly from the rows: every row acts on one component): the
    /// smallest interval width min_i (hi_i - lo_i) of C2 ∩ C3 ∩ C4 if any interval is empty,
    /// otherwise min(smallest width, r - dist(c, box)) with the C1 ball centre c = -v/delta and
    /// radius r = V_max / delta. Negative = infeasible.
    pub fn feasibility_margin(&self) -> f64 {
        let p = &self.params;
        let mut lo = -p.a_max;
        let mut hi = p.a_max;
        for r in self.rows() {
            for i in 0..3 {
                if r.g[i] > 0.0 {
                    hi[i] = hi[i].min(r.h / r.g[i]);
                } else if r.g[i] < 0.0 {
                    lo[i] = lo[i].max(r.h / r.g[i]);
                }
            }
        }
        let width = (hi - lo).min();
        if width < 0.0 {
            return width;
        }
        let c = -self.own.v / p.slot_s;
        let nearest = Vector3::from_fn(|i, _| c[i].clamp(lo[i], hi[i]));
        width.min(p.v_max / p.slot_s - (nearest - c).norm())
    }

    /// Solves the strict problem; `None` if Clarabel certifies it infeasible.
    pub fn solve_strict(&self) -> Result<Option<ReferencePlan>> {
        self.solve_accurately(false)
    }

    /// Solves the penalized fallback (C1 and C2 hard).
    pub fn solve_penalized(&self) -> Result<ReferencePlan> {
        self.solve_accurately(true)?.ok_or(Error::Solver {
            solver: "clarabel (penalized navigation)",
            message: "C1 and C2 do not intersect (speed above V_max)".into(),
        })
    }

    /// The strict problem under each of the six C4 half-spaces (every step the same one; for
    /// L = 1 this is the exact strict problem, C4 being their union): the feasible solution with
    /// the smallest distance and its half-space, `None` if all six are infeasible.
    pub fn solve_best_half_space(&self) -> Result<Option<(HalfSpace, ReferencePlan)>> {
        let mut best: Option<(HalfSpace, ReferencePlan)> = None;
        for h in HalfSpace::ALL {
            let mut pr = self.clone();
            pr.c4 = Some(vec![h; self.eve.len()]);
            if let Some(plan) = pr.solve_strict()? {
                if best
                    .as_ref()
                    .is_none_or(|(_, b)| plan.objective < b.objective)
                {
                    best = Some((h, plan));
                }
            }
        }
        Ok(best)
    }

    /// The paper's rule: the strict problem if feasible, else the fallback.
    pub fn solve_reference(&self) -> Result<ReferencePlan> {
        match self.solve_strict()? {
            Some(plan) => Ok(plan),
            None => self.solve_penalized(),
        }
    }

    /// Solves at gap/feasibility tolerance [`TIGHT`]; if Clarabel reaches only its reduced
    /// accuracy there, again at [`FALLBACK_TOLERANCE`] (keeping that answer if it is `Solved`).
    fn solve_accurately(&self, penalized: bool) -> Result<Option<ReferencePlan>> {
        let rows = self.rows();
        let first = self.solve(&rows, penalized, TIGHT)?;
        match first {
            Some(plan) if plan.reduced_accuracy => {
                let second = self.solve(&rows, penalized, FALLBACK_TOLERANCE)?;
                Ok(match second {
                    Some(s) if !s.reduced_accuracy => Some(s),
                    _ => first,
                })
            }
            other => Ok(other),
        }
    }

    /// Strict: variables x = a, objective (1/2) ||free - alpha a||^2 with free = q_Des - q - v
    /// delta. Penalized: x = [a (3), t, s (one per row)], objective t + sum w_j s_j with
    /// (t, q_Des - q_b\[n\]) in SOC(4). Constraints A x + s = b with cones [nonnegative (C2, rows,
    /// slacks), (objective SOC(4)), SOC(4) C1].
    fn solve(&self, rows: &[Row], penalized: bool, tol: f64) -> Result<Option<ReferencePlan>> {
        let p = &self.params;
        let dt = p.slot_s;
        let alpha = 0.5 * dt * dt;
        let free = self.destination - self.own.q - self.own.v * dt;
        let slacks = if penalized { rows.len() } else { 0 };
        let n = if penalized { 4 + slacks } else { 3 };
        let (mut ri, mut cj, mut val, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut m = 0;
        let mut put = |row: usize, col: usize, v: f64| {
            if v != 0.0 {
                ri.push(row);
                cj.push(col);
                val.push(v);
            }
        };
        // C2: a_i <= A, -a_i <= A.
        for i in 0..3 {
            for s in [1.0, -1.0] {
                put(m, i, s);
                b.push(p.a_max[i]);
                m += 1;
            }
        }
        // C3 / C4 rows: g a (- s_j) <= h.
        for (j, r) in rows.iter().enumerate() {
            for i in 0..3 {
                put(m, i, r.g[i]);
            }
            if penalized {
                put(m, 4 + j, -1.0);
            }
            b.push(r.h);
            m += 1;
        }
        // s_j >= 0.
        for j in 0..slacks {
            put(m, 4 + j, -1.0);
            b.push(0.0);
            m += 1;
        }
        let nonneg = m;
        if penalized {
            // (t, q_Des - q_b[n]) in SOC: q_Des - q_b[n] = free - alpha a.
            put(m, 3, -1.0);
            b.push(0.0);
            m += 1;
            for i in 0..3 {
                put(m, i, alpha);
                b.push(free[i]);
                m += 1;
            }
        }
        // (V_max, v + dt a) in SOC.
        b.push(p.v_max);
        m += 1;
        for i in 0..3 {
            put(m, i, -dt);
            b.push(self.own.v[i]);
            m += 1;
        }
        let a_mat = CscMatrix::new_from_triplets(m, n, ri, cj, val);
        let mut q = vec![0.0; n];
        let (p_mat, cones) = if penalized {
            q[3] = 1.0;
            for (j, r) in rows.iter().enumerate() {
                q[4 + j] = match r.kind {
                    RowKind::C3 => self.omega_c3,
                    RowKind::C4 => self.omega_c4,
                };
            }
            (
                CscMatrix::zeros((n, n)),
                vec![
                    SupportedConeT::NonnegativeConeT(nonneg),
                    SupportedConeT::SecondOrderConeT(4),
                    SupportedConeT::SecondOrderConeT(4),
                ],
            )
        } else {
            for i in 0..3 {
                q[i] = -alpha * free[i];
            }
            let d = alpha * alpha;
            (
                CscMatrix::new_from_triplets(3, 3, vec![0, 1, 2], vec![0, 1, 2], vec![d, d, d]),
                vec![
                    SupportedConeT::NonnegativeConeT(nonneg),
                    SupportedConeT::SecondOrderConeT(4),
                ],
            )
        };
        let name = if penalized {
            "clarabel (penalized navigation)"
        } else {
            "clarabel (strict navigation)"
        };
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .build()
            .map_err(|e| Error::Solver {
                solver: name,
                message: format!("{e:?}"),
            })?;
        let mut solver =
            DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings).map_err(|e| {
                Error::Solver {
                    solver: name,
                    message: format!("{e:?}"),
                }
            })?;
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let a = Vector3::new(sol.x[0], sol.x[1], sol.x[2]);
                Ok(Some(ReferencePlan {
                    acceleration: a,
                    feasible: !penalized,
                    objective: if penalized {
                        sol.obj_val
                    } else {
                        self.distance(&a)
                    },
                    iterations: sol.iterations,
                    reduced_accuracy: sol.status == SolverStatus::AlmostSolved,
                }))
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Ok(None),
            s => Err(Error::Solver {
                solver: name,
                message: format!("status {s:?}"),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem(q: [f64; 3], v: [f64; 3], dest: [f64; 3], eve: [f64; 3], l: usize) -> NavProblem {
        NavProblem {
            params: Params::table_i(),
            own: OwnState {
                q: q.into(),
                v: v.into(),
            },
            destination: dest.into(),
            eve: vec![eve.into(); l],
            omega_c3: 10.0,
            omega_c4: 100.0,
            c4: None,
        }
    }

    #[test]
    fn wall_at_full_speed_matches_the_hand_solution() {
        // Same case as the core's test: a = (-4, 0, 0), objective 268 + 10 * 18 = 448.
        let pr = problem(
            [490.0, 250.0, 75.0],
            [30.0, 0.0, 0.0],
            [250.0, 250.0, 75.0],
            [-1e4, -1e4, 75.0],
            1,
        );
        assert!(pr.solve_strict().unwrap().is_none());
        assert!(pr.feasibility_margin() < 0.0);
        let s = pr.solve_penalized().unwrap();
        assert!((s.acceleration - Vector3::new(-4.0, 0.0, 0.0)).amax() < 1e-6);
        assert!((s.objective - 448.0).abs() < 1e-5);
        assert!((pr.penalized_objective(&s.acceleration) - 448.0).abs() < 1e-5);
    }

    #[test]
    fn full_speed_toward_a_far_destination_keeps_the_speed() {
        let pr = problem(
            [100.0, 250.0, 75.0],
            [30.0, 0.0, 0.0],
            [450.0, 250.0, 75.0],
            [-1e4, -1e4, 75.0],
            1,
        );
        let s = pr.solve_strict().unwrap().unwrap();
        assert!(s.acceleration.amax() < 1e-6, "{:?}", s.acceleration);
        assert!((s.objective - 320.0).abs() < 1e-5);
        assert!(pr.feasibility_margin() > 0.0);
    }

    /// The core's C4 choice for L = 1 is the best of the six convex problems, each solved by
    /// Clarabel, here better than the coasting choice.
    #[test]
    fn l1_choice_is_the_best_of_six_clarabel_problems() {
        use isnc_core::navigation::{NavConfig, Navigator};
        // I-UAV at rest at (250, 250, 75), E-UAV at (261, 241, 75), destination (270, 250, 75):
        // a* = (40, 0, 0). Coasting choice -x (largest separation 11): x[n] <= 251, a_x <= 2,
        // distance 19. Choice +y: y[n] >= 251, a_y >= 2, a_x = A_x = 4: distance sqrt(18^2 + 1).
        let pr = problem(
            [250.0, 250.0, 75.0],
            [0.0, 0.0, 0.0],
            [270.0, 250.0, 75.0],
            [261.0, 241.0, 75.0],
            1,
        );
        let coasting = pr.solve_strict().unwrap().unwrap();
        assert!((coasting.objective - 19.0).abs() < 1e-5);
        let (h, best) = pr.solve_best_half_space().unwrap().unwrap();
        assert_eq!(
            h,
            HalfSpace {
                axis: 1,
                positive: true
            }
        );
        assert!((best.objective - 325f64.sqrt()).abs() < 1e-5);
        let nav = Navigator::new(NavConfig::<f64>::paper(), 1).unwrap();
        let plan = nav
            .plan(
                &pr.params,
                &pr.own,
                &pr.destination,
                &[pr.eve[0]; isnc_core::L_MAX],
            )
            .unwrap();
        assert!(plan.feasible);
        assert_eq!(plan.c4[0], h);
        assert!(
            (plan.objective - best.objective).abs() < 1e-6,
            "{plan:?} {best:?}"
        );
        assert!((plan.acceleration - best.acceleration).amax() < 1e-4);
    }
}
