//! A primal-dual interior point for the reference's SDPs, in normal-equation form: the
//! problem of [`super::model::Builder`] (Clarabel's min q^T x, `A x + s = b`, s in the cones)
//! with every cone as a real PSD block c: min c^T x s.t. S_c = H_c - sum_j x_j G_j^c >= 0, dual
//! Z_c >= 0 with sum_c <G_j^c, Z_c> = -c_j. Mehrotra's predictor-corrector with the
//! Nesterov-Todd scaling (Vandenberghe, "The CVXOPT linear and quadratic cone program
//! solvers", 2010, §§ 3-4; infeasible start, separate primal and dual steps, no homogeneous
//! embedding: the caller's problems are feasible, a run that fails goes to Clarabel).
//!
//! **Scaling.** Per block, with S = L1 L1^T, Z = L2 L2^T and the SVD L2^T L1 = U Lambda V^T,
//! R = L1 V Lambda^{-1/2} gives R^{-1} S R^{-T} = R^T Z R = Lambda (diagonal). With
//! W = R R^T and Q = W^{-1}, the Newton system of G dx + dS = -r_s, G^T dZ = -r_x and
//! Lambda o (R^{-1} dS R^{-T} + R^T dZ R) = r_c (o the Jordan product (AB + BA) / 2) reduces
//! to the normal equations
//!
//!   M dx = -r_x - G^T Q (r_s + R T R^T) Q,   M_ij = sum_c <G_i^c, Q_c G_j^c Q_c>,
//!
//! T = Lambda^{-1} <> r_c (T_ab = 2 (r_c)_ab / (lambda_a + lambda_b)), then dS = -r_s - G dx and
//! dZ = Q (G dx + r_s + R T R^T) Q. Each entry of M costs O(1) from the sparse G_j^c. Problem
//! and solution are Ruiz-equilibrated (variables and whole blocks, which keeps them PSD).
//!
//! **Accuracy near the optimum.** There Q has eigenvalues far apart and Q (G dx + ...) Q adds
//! large terms that cancel in G^T dZ: solved to rounding, M dx = rhs still left
//! |r_x + G^T dZ| ~ 1e-8 (measured on `slot-seed1-index2`, K~ = 1), the dual residual grew
//! each iteration and the gap stalled above 1e-8. So the Newton direction is refined
//! against the dual equation itself: rho = -r_x - G^T dZ, M delta = rho, dx += delta,
//! dS -= G delta, dZ += Q (G delta) Q, whose small terms carry no such cancellation
//! ([`REFINEMENTS`] times; the residual then ~1e-18 and K~ = 1, 4 end `Solved`).
//!
//! **Why** (README, the reference's cost): at K~ = 10 Clarabel's KKT system keeps each of the
//! 21 PSD cones' 253 x 253 scaling block and factors ~4.4 M nonzeros per iteration, ~0.3 s.
//! Here the cones are eliminated first; M (n ~ 1350 variables at K~ = 10) is block-arrow shaped
//! (a user's matrix meets only the AN's and its own multipliers) but for the C2 rows, which
//! touch every user's matrix and enter as a low-rank term ([`System`]): ~20 ms per iteration.
//!
//! **Cones as PSD blocks.** Nonnegative rows are 1 x 1 blocks; a 3-dimensional second-order
//! cone s_0 >= |(s_1, s_2)| is the 2 x 2 block [[s_0 + s_1, s_2], [s_2, s_0 - s_1]] >= 0; a
//! PSD triangle is its matrix (off-diagonal svec entries / sqrt 2). The feasible set in x is
//! the same; only the dual's coordinates differ, and nothing here returns the dual.
//!
//! **Answers.** The status is Clarabel's vocabulary: `Solved` at the caller's tolerance (gap
//! absolute or relative, residuals relative, as Clarabel's), `AlmostSolved` at Clarabel's
//! reduced one (the best such point, once [`STALL_ITERATIONS`] iterations found no better),
//! otherwise `NumericalError` or `MaxIterations` (the caller then runs Clarabel). A cone it
//! does not take (a second-order cone of another dimension, an equality) is refused before
//! any work.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use normal::System;

mod normal;

/// Clarabel's reduced tolerances (its `reduced_tol_*` defaults): the accuracy of
/// `AlmostSolved`.
const REDUCED_TOL_GAP: f64 = 5e-5;
const REDUCED_TOL_FEAS: f64 = 1e-4;

/// Passes of [`Blocks::equilibrate`].
const EQUILIBRATION_PASSES: usize = 10;

/// Iterations without a better `AlmostSolved` point after which a run that has one stops.
const STALL_ITERATIONS: u32 = 4;

/// Iterative refinement steps of each normal-equation solve and of each Newton direction
/// (measured on `check allocation --slots 60 --seed 11`: 2 left one solve to Clarabel, 1 three,
/// 0 two; the same answers and no slower within the machine's noise).
const REFINEMENTS: usize = 2;

/// Fraction of the distance to the cone's boundary a step may go.
const STEP_FRACTION: f64 = 0.99;

/// The entries (p <= q, value) of one variable's matrix in one block: the matrix has `v` at
/// (p, q) and at (q, p).
#[derive(Debug, Clone, Default)]
struct Column {
    var: usize,
    entries: Vec<(usize, usize, f64)>,
}

/// One PSD block: S_c = H_c - sum_j x_j G_j^c >= 0.
#[derive(Debug, Clone)]
struct Block {
    dim: usize,
    h: DMatrix<f64>,
    columns: Vec<Column>,
}

/// The problem as PSD blocks.
#[derive(Debug, Clone)]
pub(super) struct Blocks {
    n: usize,
    c: Vec<f64>,
    blocks: Vec<Block>,
}

/// What a solve returns.
#[derive(Debug, Clone)]
pub(super) struct Answer {
    /// Clarabel's vocabulary (see the module doc).
    pub(super) status: SolverStatus,
    /// The primal point (Clarabel's variables).
    pub(super) x: Vec<f64>,
    /// Iterations.
    pub(super) iterations: u32,
}

/// Where one Clarabel row goes: (block, p, q, coefficient) terms of S_pq (p <= q).
type RowMap = Vec<(usize, usize, usize, f64)>;

impl Blocks {
    /// The blocks of Clarabel's problem; `None` for a cone this solver does not take.
    pub(super) fn new(
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
        cones: &[SupportedConeT<f64>],
    ) -> Option<Self> {
        let inv_sqrt2 = std::f64::consts::FRAC_1_SQRT_2;
        let mut rows: Vec<RowMap> = Vec::with_capacity(b.len());
        let mut dims = Vec::new();
        for cone in cones {
            match *cone {
                SupportedConeT::NonnegativeConeT(m) => {
                    for _ in 0..m {
                        rows.push(vec![(dims.len(), 0, 0, 1.0)]);
                        dims.push(1);
                    }
                }
                SupportedConeT::SecondOrderConeT(3) => {
                    let k = dims.len();
                    rows.push(vec![(k, 0, 0, 1.0), (k, 1, 1, 1.0)]);
                    rows.push(vec![(k, 0, 0, 1.0), (k, 1, 1, -1.0)]);
                    rows.push(vec![(k, 0, 1, 1.0)]);
                    dims.push(2);
                }
                SupportedConeT::PSDTriangleConeT(d) => {
                    let k = dims.len();
                    for qq in 0..d {
                        for p in 0..=qq {
                            let s = if p == qq { 1.0 } else { inv_sqrt2 };
                            rows.push(vec![(k, p, qq, s)]);
                        }
                    }
                    dims.push(d);
                }
                _ => return None,
            }
        }
        if rows.len() != b.len() || a.m != b.len() || a.n != q.len() {
            return None;
        }
        let mut blocks: Vec<Block> = dims
            .iter()
            .map(|&d| Block {
                dim: d,
                h: DMatrix::zeros(d, d),
                columns: Vec::new(),
            })
            .collect();
        for (row, map) in rows.iter().enumerate() {
            for &(k, p, qq, s) in map {
                blocks[k].h[(p, qq)] += s * b[row];
                if p != qq {
                    blocks[k].h[(qq, p)] += s * b[row];
                }
            }
        }
        for j in 0..a.n {
            for idx in a.colptr[j]..a.colptr[j + 1] {
                let (row, v) = (a.rowval[idx], a.nzval[idx]);
                for &(k, p, qq, s) in &rows[row] {
                    let cols = &mut blocks[k].columns;
                    if cols.last().is_none_or(|c| c.var != j) {
                        cols.push(Column {
                            var: j,
                            entries: Vec::new(),
                        });
                    }
                    let col = cols.last_mut().expect("pushed above");
                    match col.entries.iter_mut().find(|e| e.0 == p && e.1 == qq) {
                        Some(e) => e.2 += s * v,
                        None => col.entries.push((p, qq, s * v)),
                    }
                }
            }
        }
        Some(Self {
            n: a.n,
            c: q.to_vec(),
            blocks,
        })
    }

    /// Ruiz equilibration (as Clarabel's, adapted to the cones): variable j scaled by e_j and
    /// block c by d_c > 0 (which keeps it PSD), [`EQUILIBRATION_PASSES`] passes each taking the
    /// square root of the largest entry of every column and block toward 1. Returns e: the
    /// scaled problem's x'_j = x_j / e_j.
    fn equilibrate(&mut self) -> Vec<f64> {
        let mut e = vec![1.0; self.n];
        for _ in 0..EQUILIBRATION_PASSES {
            let mut col = vec![0.0_f64; self.n];
            for b in &self.blocks {
                for c in &b.columns {
                    for &(_, _, v) in &c.entries {
                        col[c.var] = col[c.var].max(v.abs());
                    }
                }
            }
            let fe: Vec<f64> = col
                .iter()
                .map(|&m| if m > 0.0 { 1.0 / m.sqrt() } else { 1.0 })
                .collect();
            for b in &mut self.blocks {
                let mut m = 0.0_f64;
                for c in &mut b.columns {
                    for en in &mut c.entries {
                        en.2 *= fe[c.var];
                        m = m.max(en.2.abs());
                    }
                }
                let fd = if m > 0.0 { 1.0 / m.sqrt() } else { 1.0 };
                b.h *= fd;
                for c in &mut b.columns {
                    for en in &mut c.entries {
                        en.2 *= fd;
                    }
                }
            }
            for j in 0..self.n {
                e[j] *= fe[j];
                self.c[j] *= fe[j];
            }
        }
        e
    }

    /// How far `x` lies outside the cones: max(0, -min eigenvalue of S = H - G(x)) over the
    /// blocks (in the problem's own units: SOC(3) rows as their 2 x 2 blocks, PSD triangles as
    /// their matrices; before equilibration).
    pub(super) fn infeasibility(&self, x: &[f64]) -> f64 {
        self.blocks
            .iter()
            .zip(self.apply(x))
            .map(|(b, g)| -(&b.h - g).symmetric_eigenvalues().min())
            .fold(0.0, f64::max)
    }

    /// sum_j x_j G_j per block.
    fn apply(&self, x: &[f64]) -> Vec<DMatrix<f64>> {
        self.blocks
            .iter()
            .map(|b| {
                let mut m = DMatrix::zeros(b.dim, b.dim);
                for col in &b.columns {
                    let xj = x[col.var];
                    for &(p, q, v) in &col.entries {
                        m[(p, q)] += v * xj;
                        if p != q {
                            m[(q, p)] += v * xj;
                        }
                    }
                }
                m
            })
            .collect()
    }

    /// (G^T Y)_j = sum_c <G_j^c, Y_c>.
    fn adjoint(&self, y: &[DMatrix<f64>]) -> Vec<f64> {
        let mut out = vec![0.0; self.n];
        for (b, yc) in self.blocks.iter().zip(y) {
            for col in &b.columns {
                out[col.var] += inner_entries(&col.entries, yc);
            }
        }
        out
    }
}

/// <G, Y> for G given by its entries (p <= q, v at (p, q) and (q, p)), Y symmetric.
fn inner_entries(entries: &[(usize, usize, f64)], y: &DMatrix<f64>) -> f64 {
    entries
        .iter()
        .map(|&(p, q, v)| {
            if p == q {
                v * y[(p, p)]
            } else {
                2.0 * v * y[(p, q)]
            }
        })
        .sum()
}

/// The Nesterov-Todd scaling of one block: R^{-1} S R^{-T} = R^T Z R = diag(lambda).
struct Scaling {
    r: DMatrix<f64>,
    r_inv: DMatrix<f64>,
    lambda: Vec<f64>,
}

impl Scaling {
    /// S = L1 L1^T, Z = L2 L2^T, L2^T L1 = U diag(lambda) V^T: R = L1 V diag(lambda)^{-1/2},
    /// R^{-1} = diag(lambda)^{-1/2} U^T L2^T. `None` where S or Z is not positive definite.
    fn new(s: &DMatrix<f64>, z: &DMatrix<f64>) -> Option<Self> {
        let l1 = s.clone().cholesky()?.l();
        let l2 = z.clone().cholesky()?.l();
        let svd = (l2.transpose() * &l1).svd(true, true);
        let u = svd.u?;
        let vt = svd.v_t?;
        let lambda: Vec<f64> = svd.singular_values.iter().copied().collect();
        if lambda.iter().any(|l| !(*l > 0.0 && l.is_finite())) {
            return None;
        }
        let d = lambda.len();
        let isq = DMatrix::from_fn(
            d,
            d,
            |i, j| {
                if i == j {
                    1.0 / lambda[i].sqrt()
                } else {
                    0.0
                }
            },
        );
        let r = &l1 * vt.transpose() * &isq;
        let r_inv = &isq * u.transpose() * l2.transpose();
        Some(Self { r, r_inv, lambda })
    }

    /// Q = W^{-1} = R^{-T} R^{-1}.
    fn q(&self) -> DMatrix<f64> {
        self.r_inv.transpose() * &self.r_inv
    }
}

/// The largest alpha with diag(lambda) + alpha D >= 0 (infinity where no alpha > 0 reaches
/// the boundary): -1 / lambda_min(diag(lambda)^{-1/2} D diag(lambda)^{-1/2}).
fn max_step(lambda: &[f64], d: &DMatrix<f64>) -> f64 {
    let n = lambda.len();
    let m = DMatrix::from_fn(n, n, |i, j| {
        d[(i, j)] / (lambda[i].sqrt() * lambda[j].sqrt())
    });
    let min = m.symmetric_eigenvalues().min();
    if min < 0.0 {
        -1.0 / min
    } else {
        f64::INFINITY
    }
}

fn dot_blocks(a: &[DMatrix<f64>], b: &[DMatrix<f64>]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

/// A Newton direction and its largest steps to the boundary (primal, dual).
struct Direction {
    dx: Vec<f64>,
    ds: Vec<DMatrix<f64>>,
    dz: Vec<DMatrix<f64>>,
    sds: Vec<DMatrix<f64>>,
    sdz: Vec<DMatrix<f64>>,
    alpha_p: f64,
    alpha_d: f64,
}

/// Solves min c^T x s.t. S = H - G(x) >= 0 to `tol` (Clarabel's meaning: gap absolute or
/// relative, feasibility relative), at most `max_iter` iterations.
pub(super) fn solve(problem: &Blocks, tol: f64, max_iter: u32) -> Answer {
    let mut scaled = problem.clone();
    let e = scaled.equilibrate();
    let system = System::new(&scaled);
    let mut ans = solve_scaled(&scaled, &system, tol, max_iter);
    for (x, e) in ans.x.iter_mut().zip(&e) {
        *x *= e;
    }
    ans
}

/// [`solve`] of the equilibrated problem, its normal equations solved by `system`.
fn solve_scaled(problem: &Blocks, system: &System, tol: f64, max_iter: u32) -> Answer {
    let n = problem.n;
    let nb = problem.blocks.len();
    let h: Vec<DMatrix<f64>> = problem.blocks.iter().map(|b| b.h.clone()).collect();
    let degree: f64 = problem.blocks.iter().map(|b| b.dim as f64).sum();
    let h_norm = dot_blocks(&h, &h).sqrt();
    let c_norm = problem.c.iter().map(|v| v * v).sum::<f64>().sqrt();
    let fail = |x: Vec<f64>, status, iterations| Answer {
        status,
        x,
        iterations,
    };

    // Start (CVXOPT's conelp): x = argmin |G x - H|, Z = argmin |Z| with G^T Z = -c, both
    // shifted into the interior by a multiple of the identity.
    let ident: Vec<DMatrix<f64>> = problem
        .blocks
        .iter()
        .map(|b| DMatrix::identity(b.dim, b.dim))
        .collect();
    let Some(m0) = system.factor(problem, &ident) else {
        return fail(vec![0.0; n], SolverStatus::NumericalError, 0);
    };
    let mut x = m0.solve(&problem.adjoint(&h));
    let gx = problem.apply(&x);
    let mut s: Vec<DMatrix<f64>> = h.iter().zip(&gx).map(|(h, g)| h - g).collect();
    let y = m0.solve(&problem.c);
    let mut z: Vec<DMatrix<f64>> = problem.apply(&y).into_iter().map(|m| -m).collect();
    for v in [&mut s, &mut z] {
        let min = v
            .iter()
            .map(|m| m.symmetric_eigenvalues().min())
            .fold(f64::INFINITY, f64::min);
        if min <= 0.0 {
            for m in v.iter_mut() {
                for i in 0..m.nrows() {
                    m[(i, i)] += 1.0 - min;
                }
            }
        }
    }

    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut since_best = 0;
    for it in 0..=max_iter {
        // Residuals and stopping.
        let gx = problem.apply(&x);
        let r_s: Vec<DMatrix<f64>> = (0..nb).map(|c| &gx[c] + &s[c] - &h[c]).collect();
        let gz = problem.adjoint(&z);
        let r_x: Vec<f64> = gz.iter().zip(&problem.c).map(|(a, b)| a + b).collect();
        let pcost: f64 = problem.c.iter().zip(&x).map(|(a, b)| a * b).sum();
        let dcost = -dot_blocks(&h, &z);
        let gap = dot_blocks(&s, &z);
        let norm = |v: &[DMatrix<f64>]| dot_blocks(v, v).sqrt();
        let pres = norm(&r_s) / (h_norm + norm(&s) + norm(&gx)).max(1.0);
        let dres = r_x.iter().map(|v| v * v).sum::<f64>().sqrt() / (c_norm + norm(&z)).max(1.0);
        let gap_abs = (pcost - dcost).abs().max(gap.abs());
        let gap_rel = gap_abs / pcost.abs().min(dcost.abs()).max(1.0);
        let ok = |t_gap: f64, t_feas: f64| {
            pres <= t_feas && dres <= t_feas && (gap_abs <= t_gap || gap_rel <= t_gap)
        };
        if ok(tol, tol) {
            return Answer {
                status: SolverStatus::Solved,
                x,
                iterations: it,
            };
        }
        if ok(REDUCED_TOL_GAP, REDUCED_TOL_FEAS) {
            let merit = pres.max(dres).max(gap_rel);
            if best.as_ref().is_none_or(|b| merit < b.0) {
                best = Some((merit, x.clone()));
                since_best = 0;
            }
        }
        if best.is_some() {
            since_best += 1;
        }
        let give_up = |iterations| match best.clone() {
            Some((_, x)) => Answer {
                status: SolverStatus::AlmostSolved,
                x,
                iterations,
            },
            None => fail(x.clone(), SolverStatus::NumericalError, iterations),
        };
        if since_best > STALL_ITERATIONS {
            return give_up(it);
        }
        if it == max_iter {
            return match best.clone() {
                Some(_) => give_up(it),
                None => fail(x, SolverStatus::MaxIterations, it),
            };
        }

        // Scaling and the normal matrix.
        let mut scalings = Vec::with_capacity(nb);
        for c in 0..nb {
            match Scaling::new(&s[c], &z[c]) {
                Some(w) => scalings.push(w),
                None => return give_up(it),
            }
        }
        let qs: Vec<DMatrix<f64>> = scalings.iter().map(Scaling::q).collect();
        let Some(normal) = system.factor(problem, &qs) else {
            return give_up(it);
        };
        let mu = gap / degree;

        // One Newton solve for the complementarity right-hand side r_c (scaled space):
        // t = Lambda^{-1} <> r_c, dx from M dx = -r_x - G^T Q (r_s + R t R^T) Q,
        // dS = -r_s - G dx, dZ = Q (G dx + r_s + R t R^T) Q.
        let newton = |rc: &[DMatrix<f64>]| {
            let rtr: Vec<DMatrix<f64>> = (0..nb)
                .map(|c| {
                    let l = &scalings[c].lambda;
                    let t = DMatrix::from_fn(l.len(), l.len(), |i, j| {
                        2.0 * rc[c][(i, j)] / (l[i] + l[j])
                    });
                    &scalings[c].r * t * scalings[c].r.transpose()
                })
                .collect();
            let e: Vec<DMatrix<f64>> = (0..nb).map(|c| &r_s[c] + &rtr[c]).collect();
            let qeq: Vec<DMatrix<f64>> = (0..nb).map(|c| &qs[c] * &e[c] * &qs[c]).collect();
            let gq = problem.adjoint(&qeq);
            let rhs: Vec<f64> = (0..n).map(|i| -r_x[i] - gq[i]).collect();
            let mut dx = normal.solve(&rhs);
            let gdx = problem.apply(&dx);
            let mut ds: Vec<DMatrix<f64>> = (0..nb).map(|c| -&r_s[c] - &gdx[c]).collect();
            let mut dz: Vec<DMatrix<f64>> = (0..nb)
                .map(|c| &qs[c] * (&gdx[c] + &e[c]) * &qs[c])
                .collect();
            for _ in 0..REFINEMENTS {
                let gtdz = problem.adjoint(&dz);
                let rho: Vec<f64> = (0..n).map(|i| -r_x[i] - gtdz[i]).collect();
                let delta = normal.solve(&rho);
                let gd = problem.apply(&delta);
                for i in 0..n {
                    dx[i] += delta[i];
                }
                for c in 0..nb {
                    ds[c] -= &gd[c];
                    dz[c] += &qs[c] * &gd[c] * &qs[c];
                }
            }
            // Scaled directions.
            let sds: Vec<DMatrix<f64>> = (0..nb)
                .map(|c| &scalings[c].r_inv * &ds[c] * scalings[c].r_inv.transpose())
                .collect();
            let sdz: Vec<DMatrix<f64>> = (0..nb)
                .map(|c| scalings[c].r.transpose() * &dz[c] * &scalings[c].r)
                .collect();
            let (mut alpha_p, mut alpha_d) = (f64::INFINITY, f64::INFINITY);
            for c in 0..nb {
                alpha_p = alpha_p.min(max_step(&scalings[c].lambda, &sds[c]));
                alpha_d = alpha_d.min(max_step(&scalings[c].lambda, &sdz[c]));
            }
            Direction {
                dx,
                ds,
                dz,
                sds,
                sdz,
                alpha_p,
                alpha_d,
            }
        };

        // Predictor: r_c = -Lambda^2.
        let lam2: Vec<DMatrix<f64>> = scalings
            .iter()
            .map(|w| {
                DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                    w.lambda.len(),
                    w.lambda.iter().map(|l| -l * l),
                ))
            })
            .collect();
        let aff = newton(&lam2);
        let (ap, ad) = (aff.alpha_p.min(1.0), aff.alpha_d.min(1.0));
        let gap_aff: f64 = (0..nb)
            .map(|c| (&s[c] + &aff.ds[c] * ap).dot(&(&z[c] + &aff.dz[c] * ad)))
            .sum();
        let sigma = (gap_aff / gap).clamp(0.0, 1.0).powi(3);
        // Corrector: r_c = sigma mu I - Lambda^2 - dS_a o dZ_a (scaled, Jordan product).
        let rc: Vec<DMatrix<f64>> = (0..nb)
            .map(|c| {
                let prod = &aff.sds[c] * &aff.sdz[c];
                let jordan = (&prod + prod.transpose()) * 0.5;
                let mut m = &lam2[c] - jordan;
                for i in 0..m.nrows() {
                    m[(i, i)] += sigma * mu;
                }
                m
            })
            .collect();
        let dir = newton(&rc);
        let fraction = STEP_FRACTION.min(0.9 + 0.09 * dir.alpha_p.min(dir.alpha_d).min(1.0));
        let step_p = (fraction * dir.alpha_p).min(1.0);
        let step_d = (fraction * dir.alpha_d).min(1.0);
        let step = step_p.min(step_d);
        if step.is_nan() || step <= 1e-10 || dir.dx.iter().any(|v| !v.is_finite()) {
            return give_up(it);
        }
        let Direction { dx, ds, dz, .. } = dir;
        for i in 0..n {
            x[i] += step_p * dx[i];
        }
        for c in 0..nb {
            s[c] += &ds[c] * step_p;
            z[c] += &dz[c] * step_d;
            // Keep both symmetric to rounding.
            let sym = |m: &mut DMatrix<f64>| {
                let t = (&*m + m.transpose()) * 0.5;
                *m = t;
            };
            sym(&mut s[c]);
            sym(&mut z[c]);
        }
    }
    unreachable!("the loop returns at it == max_iter")
}

#[cfg(test)]
mod tests;
