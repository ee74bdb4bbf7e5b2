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
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, Par};
use nalgebra::DMatrix;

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

    /// The terms of M = sum_c G_c^T Q_c (.) Q_c G_c, block by block: `sink(c, ii, jj, v)` adds
    /// v to M at (columns ii and jj of block c), ii <= jj; blocks with `skip[c]` are left out.
    fn normal_terms(
        &self,
        q: &[DMatrix<f64>],
        skip: &[bool],
        mut sink: impl FnMut(usize, usize, usize, f64),
    ) {
        for (c, (b, qc)) in self.blocks.iter().zip(q).enumerate() {
            if skip[c] {
                continue;
            }
            if b.dim == 1 {
                let w = qc[(0, 0)] * qc[(0, 0)];
                for (jj, cj) in b.columns.iter().enumerate() {
                    let wj = w * cj.entries[0].2;
                    for (ii, ci) in b.columns[..=jj].iter().enumerate() {
                        sink(c, ii, jj, wj * ci.entries[0].2);
                    }
                }
                continue;
            }
            let d = b.dim;
            let qs = qc.as_slice();
            let mut pj = vec![0.0; d * d];
            for (jj, cj) in b.columns.iter().enumerate() {
                pj.fill(0.0);
                for &(p, qq, v) in &cj.entries {
                    // Q (v (E_pq + E_qp)) Q = v (Q_:p Q_q: + Q_:q Q_p:), column by column.
                    let (qp, qq_col) = (&qs[d * p..d * (p + 1)], &qs[d * qq..d * (qq + 1)]);
                    for (bb, col) in pj.chunks_exact_mut(d).enumerate() {
                        let (u, w) = if p == qq {
                            (v * qq_col[bb], 0.0)
                        } else {
                            (v * qq_col[bb], v * qp[bb])
                        };
                        for ((o, &a1), &a2) in col.iter_mut().zip(qp).zip(qq_col) {
                            *o += u * a1 + w * a2;
                        }
                    }
                }
                for (ii, ci) in b.columns[..=jj].iter().enumerate() {
                    let v: f64 = ci
                        .entries
                        .iter()
                        .map(|&(p, q, v)| {
                            if p == q {
                                v * pj[p + d * p]
                            } else {
                                2.0 * v * pj[p + d * q]
                            }
                        })
                        .sum();
                    sink(c, ii, jj, v);
                }
            }
        }
    }

    /// M = sum_c G_c^T Q_c (.) Q_c G_c, dense (both triangles).
    fn normal_matrix(&self, q: &[DMatrix<f64>]) -> Mat<f64> {
        let mut m = Mat::<f64>::zeros(self.n, self.n);
        let skip = vec![false; self.blocks.len()];
        self.normal_terms(q, &skip, |c, ii, jj, v| {
            let cols = &self.blocks[c].columns;
            let (a, b) = (cols[ii].var, cols[jj].var);
            m[(a.min(b), a.max(b))] += v;
        });
        for j in 0..self.n {
            for i in 0..j {
                m[(j, i)] = m[(i, j)];
            }
        }
        m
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

/// Cholesky of M (with a small diagonal shift where it is needed) and the solve.
struct Normal {
    m: Mat<f64>,
    l: Mat<f64>,
}

impl Normal {
    fn new(m: Mat<f64>) -> Option<Self> {
        let n = m.nrows();
        let scale = (0..n)
            .map(|i| m[(i, i)])
            .fold(0.0_f64, f64::max)
            .max(1e-300);
        let mut shift = 0.0;
        let mut mem = faer::dyn_stack::MemBuffer::new(cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ));
        for _ in 0..4 {
            let mut l = m.clone();
            for i in 0..n {
                l[(i, i)] += shift * scale;
            }
            let stack = faer::dyn_stack::MemStack::new(&mut mem);
            if cholesky_in_place(
                l.as_mut(),
                Default::default(),
                Par::Seq,
                stack,
                Default::default(),
            )
            .is_ok()
            {
                return Some(Self { m, l });
            }
            shift = if shift == 0.0 { 1e-14 } else { shift * 100.0 };
        }
        None
    }

    fn solve_once(&self, rhs: &Mat<f64>) -> Mat<f64> {
        let mut x = rhs.clone();
        solve_lower_triangular_in_place(self.l.as_ref(), x.as_mut(), Par::Seq);
        solve_upper_triangular_in_place(self.l.as_ref().transpose(), x.as_mut(), Par::Seq);
        x
    }

    /// Solves M x = rhs with [`REFINEMENTS`] steps of iterative refinement against M.
    fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        let n = rhs.len();
        let b = Mat::<f64>::from_fn(n, 1, |i, _| rhs[i]);
        let mut x = self.solve_once(&b);
        for _ in 0..REFINEMENTS {
            let r = &b - &self.m * &x;
            x += self.solve_once(&r);
        }
        (0..n).map(|i| x[(i, 0)]).collect()
    }
}

/// How the normal equations are solved: dense below [`SPARSE_MIN`] variables; above, the
/// 1 x 1 blocks that touch more than 1/[`DENSE_ROW_FRACTION`] of the variables (the C2 rows:
/// every user's matrix) enter as a low-rank term U diag(w) U^T and the rest, block-arrow
/// shaped (a user's matrix meets only the AN's and its own multipliers), is factored by faer's
/// sparse supernodal Cholesky on a pattern fixed for the whole solve; the low-rank term by
/// Sherman-Morrison-Woodbury, every solve refined against the whole M.
enum System {
    Dense,
    Sparse(Box<Sparsity>),
}

/// Variables below which the normal matrix is factored dense.
const SPARSE_MIN: usize = 300;

/// A 1 x 1 block is a low-rank row where it touches more than n / DENSE_ROW_FRACTION variables.
const DENSE_ROW_FRACTION: usize = 8;

/// The fixed structure of the sparse path.
struct Sparsity {
    n: usize,
    /// The low-rank rows (blocks of dimension 1): block index, and the row as a dense vector.
    rows: Vec<(usize, Vec<f64>)>,
    skip: Vec<bool>,
    /// Upper triangle of M_s, compressed by columns (rows sorted).
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Per block, the value index of its pair (ii, jj), at jj (jj + 1) / 2 + ii.
    pos: Vec<Vec<usize>>,
    symbolic: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
}

impl System {
    fn new(problem: &Blocks) -> Self {
        let n = problem.n;
        if n < SPARSE_MIN {
            return System::Dense;
        }
        let skip: Vec<bool> = problem
            .blocks
            .iter()
            .map(|b| b.dim == 1 && b.columns.len() * DENSE_ROW_FRACTION > n)
            .collect();
        let rows: Vec<(usize, Vec<f64>)> = problem
            .blocks
            .iter()
            .enumerate()
            .filter(|(c, _)| skip[*c])
            .map(|(c, b)| {
                let mut u = vec![0.0; n];
                for col in &b.columns {
                    u[col.var] = col.entries[0].2;
                }
                (c, u)
            })
            .collect();
        // The pattern: every pair of variables that meet in a kept block, and the diagonal.
        let mut cols: Vec<Vec<usize>> = (0..n).map(|j| vec![j]).collect();
        for (c, b) in problem.blocks.iter().enumerate() {
            if skip[c] {
                continue;
            }
            for (jj, cj) in b.columns.iter().enumerate() {
                for ci in &b.columns[..=jj] {
                    let (i, j) = (ci.var.min(cj.var), ci.var.max(cj.var));
                    cols[j].push(i);
                }
            }
        }
        let mut col_ptr = vec![0];
        let mut row_idx = Vec::new();
        for c in &mut cols {
            c.sort_unstable();
            c.dedup();
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        let find = |i: usize, j: usize| {
            let (i, j) = (i.min(j), i.max(j));
            let r = &row_idx[col_ptr[j]..col_ptr[j + 1]];
            col_ptr[j] + r.binary_search(&i).expect("in the pattern")
        };
        let pos: Vec<Vec<usize>> = problem
            .blocks
            .iter()
            .enumerate()
            .map(|(c, b)| {
                if skip[c] {
                    return Vec::new();
                }
                let mut p = Vec::with_capacity(b.columns.len() * (b.columns.len() + 1) / 2);
                for (jj, cj) in b.columns.iter().enumerate() {
                    for ci in &b.columns[..=jj] {
                        p.push(find(ci.var, cj.var));
                    }
                }
                p
            })
            .collect();
        let pattern =
            faer::sparse::SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let Ok(symbolic) = faer::sparse::linalg::cholesky::factorize_symbolic_cholesky(
            pattern,
            faer::Side::Upper,
            Default::default(),
            Default::default(),
        ) else {
            return System::Dense;
        };
        System::Sparse(Box::new(Sparsity {
            n,
            rows,
            skip,
            col_ptr,
            row_idx,
            pos,
            symbolic,
        }))
    }

    /// The factored normal matrix of the scalings `q`; `None` where it is not positive definite.
    fn factor<'a>(&'a self, problem: &Blocks, q: &[DMatrix<f64>]) -> Option<Factor<'a>> {
        match self {
            System::Dense => Normal::new(problem.normal_matrix(q)).map(Factor::Dense),
            System::Sparse(sp) => sp.factor(problem, q).map(Factor::Sparse),
        }
    }
}

impl Sparsity {
    fn factor(&self, problem: &Blocks, q: &[DMatrix<f64>]) -> Option<SparseFactor<'_>> {
        use faer::linalg::cholesky::llt::factor::LltRegularization;
        let mut values = vec![0.0; self.row_idx.len()];
        problem.normal_terms(q, &self.skip, |c, ii, jj, v| {
            values[self.pos[c][jj * (jj + 1) / 2 + ii]] += v;
        });
        let w: Vec<f64> = self
            .rows
            .iter()
            .map(|(c, _)| q[*c][(0, 0)] * q[*c][(0, 0)])
            .collect();
        let pattern = faer::sparse::SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let mut l = vec![0.0; self.symbolic.len_val()];
        let mut mem = faer::dyn_stack::MemBuffer::new(
            self.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        );
        let ok = self
            .symbolic
            .factorize_numeric_llt(
                &mut l,
                faer::sparse::SparseColMatRef::new(pattern, &values),
                faer::Side::Upper,
                LltRegularization::default(),
                Par::Seq,
                faer::dyn_stack::MemStack::new(&mut mem),
                Default::default(),
            )
            .is_ok();
        if !ok {
            return None;
        }
        let mut f = SparseFactor {
            sp: self,
            values,
            l,
            w,
            v: Vec::new(),
            cap: None,
        };
        // Woodbury: V = M_s^{-1} U, C = diag(w)^{-1} + U^T V.
        let v: Vec<Vec<f64>> = self.rows.iter().map(|(_, u)| f.solve_s(u)).collect();
        let k = self.rows.len();
        let cap = DMatrix::from_fn(k, k, |a, b| {
            let d: f64 = self.rows[a].1.iter().zip(&v[b]).map(|(x, y)| x * y).sum();
            d + if a == b { 1.0 / f.w[a] } else { 0.0 }
        });
        let cap = ((&cap + cap.transpose()) * 0.5).cholesky()?;
        f.v = v;
        f.cap = Some(cap);
        Some(f)
    }
}

/// The sparse path's factors of one iteration.
struct SparseFactor<'a> {
    sp: &'a Sparsity,
    values: Vec<f64>,
    l: Vec<f64>,
    w: Vec<f64>,
    v: Vec<Vec<f64>>,
    cap: Option<nalgebra::Cholesky<f64, nalgebra::Dyn>>,
}

impl SparseFactor<'_> {
    /// M_s^{-1} b.
    fn solve_s(&self, b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut x = Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
        let llt = faer::sparse::linalg::cholesky::LltRef::new(&self.sp.symbolic, &self.l);
        let mut mem = faer::dyn_stack::MemBuffer::new(
            self.sp.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        );
        llt.solve_in_place_with_conj(
            faer::Conj::No,
            x.as_mut(),
            Par::Seq,
            faer::dyn_stack::MemStack::new(&mut mem),
        );
        (0..n).map(|i| x[(i, 0)]).collect()
    }

    /// One solve of the augmented system [M_s U; U^T -diag(w)^{-1}] (x, l) = (b1, b2), whose
    /// solution at b2 = 0 is x = M^{-1} b1 (Woodbury), l = diag(w) U^T x: with V = M_s^{-1} U,
    /// l = C^{-1} (U^T M_s^{-1} b1 - b2) and x = M_s^{-1} b1 - V l.
    fn solve_augmented(&self, b1: &[f64], b2: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut x = self.solve_s(b1);
        let Some(cap) = &self.cap else {
            return (x, Vec::new());
        };
        let t = nalgebra::DVector::from_iterator(
            b2.len(),
            self.sp
                .rows
                .iter()
                .zip(b2)
                .map(|((_, u), b2)| u.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() - b2),
        );
        let l = cap.solve(&t);
        for (vk, lk) in self.v.iter().zip(l.iter()) {
            for (xi, vi) in x.iter_mut().zip(vk) {
                *xi -= lk * vi;
            }
        }
        (x, l.iter().copied().collect())
    }

    /// M_s x.
    fn apply_s(&self, x: &[f64]) -> Vec<f64> {
        let sp = self.sp;
        let mut y = vec![0.0; x.len()];
        for j in 0..sp.n {
            for idx in sp.col_ptr[j]..sp.col_ptr[j + 1] {
                let (i, v) = (sp.row_idx[idx], self.values[idx]);
                y[i] += v * x[j];
                if i != j {
                    y[j] += v * x[i];
                }
            }
        }
        y
    }

    /// Solves M x = rhs, refining [`REFINEMENTS`] times on the augmented system: its
    /// residuals (rhs - M_s x - U l, U^T x - diag(w)^{-1} l) never multiply x by the large
    /// weights of nearly active rows, whose products with M x would cancel catastrophically.
    fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        let k = self.sp.rows.len();
        let (mut x, mut l) = self.solve_augmented(rhs, &vec![0.0; k]);
        for _ in 0..REFINEMENTS {
            let mut r1: Vec<f64> = rhs
                .iter()
                .zip(self.apply_s(&x))
                .map(|(b, a)| b - a)
                .collect();
            let mut r2 = vec![0.0; k];
            for (a, (((_, u), w), lk)) in self.sp.rows.iter().zip(&self.w).zip(&l).enumerate() {
                for (ri, ui) in r1.iter_mut().zip(u) {
                    *ri -= lk * ui;
                }
                r2[a] = lk / w - u.iter().zip(&x).map(|(p, q)| p * q).sum::<f64>();
            }
            let (dx, dl) = self.solve_augmented(&r1, &r2);
            for (xi, di) in x.iter_mut().zip(dx) {
                *xi += di;
            }
            for (li, di) in l.iter_mut().zip(dl) {
                *li += di;
            }
        }
        x
    }
}

/// The factored normal matrix of one iteration.
enum Factor<'a> {
    Dense(Normal),
    Sparse(SparseFactor<'a>),
}

impl Factor<'_> {
    /// Solves M x = rhs, iteratively refined.
    fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        match self {
            Factor::Dense(d) => d.solve(rhs),
            Factor::Sparse(f) => f.solve(rhs),
        }
    }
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
mod tests {
    use super::*;

    /// min -x0 - x1 s.t. x1 <= 2 (nonnegative), 3 >= |(x0, x1)| (second-order cone) and
    /// [[1, x0], [x0, 1]] >= 0 (PSD triangle, |x0| <= 1): x = (1, 2) (|x| = sqrt 5 < 3).
    #[test]
    fn a_small_problem_with_every_cone_matches_its_known_optimum() {
        let sqrt2 = std::f64::consts::SQRT_2;
        // Rows: nonneg: 2 - x1 >= 0; SOC (3, x0, x1); PSD triangle of [[1, x0], [x0, 1]].
        let ti = vec![0, 2, 3, 5];
        let tj = vec![1, 0, 1, 0];
        let tv = vec![1.0, -1.0, -1.0, -sqrt2];
        let a = CscMatrix::new_from_triplets(7, 2, ti, tj, tv);
        let b = vec![2.0, 3.0, 0.0, 0.0, 1.0, 0.0, 1.0];
        let cones = vec![
            SupportedConeT::NonnegativeConeT(1),
            SupportedConeT::SecondOrderConeT(3),
            SupportedConeT::PSDTriangleConeT(2),
        ];
        let q = vec![-1.0, -1.0];
        let p = Blocks::new(&q, &a, &b, &cones).expect("cones it takes");
        let ans = solve(&p, 1e-8, 100);
        assert_eq!(ans.status, SolverStatus::Solved);
        assert!((ans.x[0] - 1.0).abs() < 1e-6, "{:?}", ans.x);
        assert!((ans.x[1] - 2.0).abs() < 1e-6, "{:?}", ans.x);
    }

    /// A problem shaped like the reference's at large K~ (groups of variables in shared PSD
    /// blocks, every variable boxed, a budget row over all of them): the sparse normal
    /// equations with the row as a low-rank term give the dense path's answer.
    #[test]
    fn sparse_normal_equations_with_a_low_rank_row_match_the_dense_ones() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 360;
        let mut blocks = Vec::new();
        // |x_j| <= 1: [[1, x_j], [x_j, 1]] >= 0.
        for j in 0..n {
            blocks.push(Block {
                dim: 2,
                h: DMatrix::identity(2, 2),
                columns: vec![Column {
                    var: j,
                    entries: vec![(0, 1, -1.0)],
                }],
            });
        }
        // Groups of 12 variables in a 3 x 3 block I - sum x_j A_j >= 0.
        for g in 0..n / 12 {
            let columns = (0..12)
                .map(|i| Column {
                    var: 12 * g + i,
                    entries: vec![
                        (0, 0, rng.gen_range(-0.3..0.3)),
                        (0, 2, rng.gen_range(-0.3..0.3)),
                        (1, 1, rng.gen_range(-0.3..0.3)),
                    ],
                })
                .collect();
            blocks.push(Block {
                dim: 3,
                h: DMatrix::identity(3, 3),
                columns,
            });
        }
        // The budget row: sum_j a_j x_j <= n / 10.
        blocks.push(Block {
            dim: 1,
            h: DMatrix::from_element(1, 1, n as f64 / 10.0),
            columns: (0..n)
                .map(|j| Column {
                    var: j,
                    entries: vec![(0, 0, rng.gen_range(0.5..1.5))],
                })
                .collect(),
        });
        let c: Vec<f64> = (0..n).map(|_| -rng.gen_range(0.1..1.0)).collect();
        let p = Blocks { n, c, blocks };
        let sparse = System::new(&p);
        assert!(matches!(&sparse, System::Sparse(sp) if sp.rows.len() == 1));
        let a = solve_scaled(&p, &sparse, 1e-8, 100);
        let b = solve_scaled(&p, &System::Dense, 1e-8, 100);
        assert_eq!(a.status, SolverStatus::Solved);
        assert_eq!(b.status, SolverStatus::Solved);
        let dx =
            a.x.iter()
                .zip(&b.x)
                .map(|(u, v)| (u - v).abs())
                .fold(0.0, f64::max);
        assert!(dx < 1e-6, "max |x_sparse - x_dense| = {dx}");
        // The budget binds (the objective pushes every x_j up).
        let used: f64 = p
            .blocks
            .last()
            .unwrap()
            .columns
            .iter()
            .map(|c| c.entries[0].2 * a.x[c.var])
            .sum();
        assert!((used - n as f64 / 10.0).abs() < 1e-6, "{used}");
    }
}
