//! The normal equations M dx = rhs of [`super`]: M's assembly from the blocks and the NT
//! scalings, and its factorisation, dense below [`SPARSE_MIN`] variables, sparse with the
//! dense rows as a low-rank term above; every solve iteratively refined.

use super::{Blocks, REFINEMENTS};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, Par};
use nalgebra::DMatrix;

impl Blocks {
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

/// Cholesky of M (with a small diagonal shift where it is needed) and the solve.
pub(super) struct Normal {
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
pub(super) enum System {
    Dense,
    Sparse(Box<Sparsity>),
}

/// Variables below which the normal matrix is factored dense.
const SPARSE_MIN: usize = 300;

/// A 1 x 1 block is a low-rank row where it touches more than n / DENSE_ROW_FRACTION variables.
const DENSE_ROW_FRACTION: usize = 8;

/// The fixed structure of the sparse path.
pub(super) struct Sparsity {
    n: usize,
    /// The low-rank rows (blocks of dimension 1): block index, and the row as a dense vector.
    pub(super) rows: Vec<(usize, Vec<f64>)>,
    skip: Vec<bool>,
    /// Upper triangle of M_s, compressed by columns (rows sorted).
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Per block, the value index of its pair (ii, jj), at jj (jj + 1) / 2 + ii.
    pos: Vec<Vec<usize>>,
    symbolic: faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
}

impl System {
    pub(super) fn new(problem: &Blocks) -> Self {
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
    pub(super) fn factor<'a>(&'a self, problem: &Blocks, q: &[DMatrix<f64>]) -> Option<Factor<'a>> {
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
pub(super) struct SparseFactor<'a> {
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
pub(super) enum Factor<'a> {
    Dense(Normal),
    Sparse(SparseFactor<'a>),
}

impl Factor<'_> {
    /// Solves M x = rhs, iteratively refined.
    pub(super) fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        match self {
            Factor::Dense(d) => d.solve(rhs),
            Factor::Sparse(f) => f.solve(rhs),
        }
    }
}
