//! The conic modelling layer of the reference: affine forms over Clarabel's variables and the
//! builder of its rows `A x + s = b`, `s` in the cones.
//!
//! A complex Hermitian PSD matrix X = A + jB (B antisymmetric) is PSD iff the real symmetric
//! [[A, -B], [B, A]] is; that 2n x 2n matrix enters Clarabel's `PSDTriangleConeT` as its svec
//! (upper triangle by columns, off-diagonals times sqrt 2).

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use nalgebra::{Complex, DMatrix};

/// const + sum coef x[var] (real).
#[derive(Debug, Clone, Default)]
pub(super) struct Lin {
    pub(super) c: f64,
    pub(super) t: Vec<(usize, f64)>,
}

impl Lin {
    pub(super) fn constant(c: f64) -> Self {
        Self { c, t: Vec::new() }
    }
    pub(super) fn var(i: usize, coef: f64) -> Self {
        Self {
            c: 0.0,
            t: vec![(i, coef)],
        }
    }
    pub(super) fn add(mut self, o: &Lin, s: f64) -> Self {
        self.c += s * o.c;
        self.t.extend(o.t.iter().map(|(i, v)| (*i, v * s)));
        self
    }
    pub(super) fn scale(mut self, s: f64) -> Self {
        self.c *= s;
        for t in &mut self.t {
            t.1 *= s;
        }
        self
    }
}

/// const + sum coef x[var] (complex coefficients, real variables).
#[derive(Debug, Clone, Default)]
pub(super) struct LinC {
    c: Complex<f64>,
    t: Vec<(usize, Complex<f64>)>,
}

impl LinC {
    pub(super) fn add(mut self, o: &LinC, s: Complex<f64>) -> Self {
        self.c += s * o.c;
        self.t.extend(o.t.iter().map(|(i, v)| (*i, v * s)));
        self
    }
    pub(super) fn add_real(mut self, o: &Lin, s: f64) -> Self {
        self.c += Complex::new(s * o.c, 0.0);
        self.t
            .extend(o.t.iter().map(|(i, v)| (*i, Complex::new(v * s, 0.0))));
        self
    }
    pub(super) fn re(&self) -> Lin {
        Lin {
            c: self.c.re,
            t: self.t.iter().map(|(i, v)| (*i, v.re)).collect(),
        }
    }
    pub(super) fn im(&self) -> Lin {
        Lin {
            c: self.c.im,
            t: self.t.iter().map(|(i, v)| (*i, v.im)).collect(),
        }
    }
    pub(super) fn conj(mut self) -> Self {
        self.c = self.c.conj();
        for t in &mut self.t {
            t.1 = t.1.conj();
        }
        self
    }
}

/// An r x r Hermitian matrix variable: r diagonal reals, then (re, im) per pair i < j.
#[derive(Debug, Clone, Copy)]
pub(super) struct HermVar {
    /// Index of the first variable.
    pub(super) base: usize,
    /// Dimension r.
    pub(super) r: usize,
}

impl HermVar {
    pub(super) fn len(r: usize) -> usize {
        r * r
    }
    fn pair(&self, i: usize, j: usize) -> usize {
        // index of (i, j), i < j, among the pairs ordered by j then i
        self.base + self.r + 2 * (j * (j - 1) / 2 + i)
    }
    pub(super) fn entry(&self, i: usize, j: usize) -> LinC {
        let one = Complex::new(1.0, 0.0);
        let jj = Complex::new(0.0, 1.0);
        if i == j {
            LinC {
                c: Complex::new(0.0, 0.0),
                t: vec![(self.base + i, one)],
            }
        } else if i < j {
            let p = self.pair(i, j);
            LinC {
                c: Complex::new(0.0, 0.0),
                t: vec![(p, one), (p + 1, jj)],
            }
        } else {
            self.entry(j, i).conj()
        }
    }
    pub(super) fn trace(&self) -> Lin {
        Lin {
            c: 0.0,
            t: (0..self.r).map(|i| (self.base + i, 1.0)).collect(),
        }
    }
    /// v^H X v.
    pub(super) fn quad(&self, v: &[Complex<f64>]) -> Lin {
        let mut t = Vec::with_capacity(self.r * self.r);
        for i in 0..self.r {
            t.push((self.base + i, v[i].norm_sqr()));
            for j in (i + 1)..self.r {
                let z = v[i].conj() * v[j];
                let p = self.pair(i, j);
                t.push((p, 2.0 * z.re));
                t.push((p + 1, -2.0 * z.im));
            }
        }
        Lin { c: 0.0, t }
    }
    pub(super) fn value(&self, x: &[f64]) -> DMatrix<Complex<f64>> {
        DMatrix::from_fn(self.r, self.r, |i, j| {
            let e = self.entry(i, j);
            e.t.iter().fold(e.c, |acc, (k, v)| acc + v * x[*k])
        })
    }
}

/// Rows of Clarabel's A x + s = b, s in the cones.
#[derive(Default)]
pub(super) struct Builder {
    rows: usize,
    ti: Vec<usize>,
    tj: Vec<usize>,
    tv: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
}

impl Builder {
    pub(super) fn row(&mut self, l: &Lin, s: f64) {
        // s_row = s * l(x) = b - A x  ->  b = s c, A = -s coef
        self.b.push(s * l.c);
        for (j, v) in &l.t {
            if *v != 0.0 {
                self.ti.push(self.rows);
                self.tj.push(*j);
                self.tv.push(-s * v);
            }
        }
        self.rows += 1;
    }
    pub(super) fn nonneg(&mut self, forms: &[Lin]) {
        if forms.is_empty() {
            return;
        }
        for f in forms {
            self.row(f, 1.0);
        }
        self.cones
            .push(SupportedConeT::NonnegativeConeT(forms.len()));
    }
    /// (f_0, f_1, ..., f_n) in the second-order cone: f_0 >= |(f_1, ..., f_n)|.
    pub(super) fn soc(&mut self, forms: &[Lin]) {
        for f in forms {
            self.row(f, 1.0);
        }
        self.cones
            .push(SupportedConeT::SecondOrderConeT(forms.len()));
    }
    /// A real symmetric n x n affine matrix (upper entries) is PSD.
    pub(super) fn psd_real(&mut self, n: usize, entry: impl Fn(usize, usize) -> Lin) {
        let sqrt2 = std::f64::consts::SQRT_2;
        for q in 0..n {
            for p in 0..=q {
                self.row(&entry(p, q), if p == q { 1.0 } else { sqrt2 });
            }
        }
        self.cones.push(SupportedConeT::PSDTriangleConeT(n));
    }
    /// A Hermitian n x n affine matrix (entry(i, j) for i <= j) is PSD, via its real embedding.
    pub(super) fn psd_herm(&mut self, n: usize, entry: impl Fn(usize, usize) -> LinC) {
        let get = |i: usize, j: usize| {
            if i <= j {
                entry(i, j)
            } else {
                entry(j, i).conj()
            }
        };
        self.psd_real(2 * n, |p, q| {
            if q < n {
                get(p, q).re()
            } else if p >= n {
                get(p - n, q - n).re()
            } else {
                get(p, q - n).im().scale(-1.0)
            }
        });
    }
    pub(super) fn matrix(&self, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(
            self.rows,
            n,
            self.ti.clone(),
            self.tj.clone(),
            self.tv.clone(),
        )
    }
}
