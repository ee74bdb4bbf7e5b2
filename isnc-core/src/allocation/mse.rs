//! The tracking MSE as a function of the AN gain, in a form that holds in `f32`.

use super::*;

/// The tracking MSE Tr C_e\[n\](g) = Tr (C0^{-1} + g J1)^{-1}, C0 = C_e\[n|n-1\], in a form that
/// stays accurate in `f32` (eq. CovPosteriorMSEInverse). J1 = kappa G^T D G has rank r <= 4
/// and entries ~1e8 times C0^{-1}'s, so C0^{-1} + g J1 is numerically singular in `f32`.
/// Instead: J1 = F F^T by a pivoted Cholesky factorisation (stopped at the numerical rank), and
/// by Woodbury
///
/// Tr C(g) = Tr C0 - Tr B^T (I/g + B F)^{-1} B = Tr C0 - |L^{-1} B|_F^2,  B = F^T C0 (r x 6),
///
/// with L L^T = I/g + B F (r x r). B and B F are computed once per slot; an evaluation is an
/// r x r Cholesky factorisation and r x 6 forward substitutions.
#[derive(Debug, Clone, Copy)]
pub(super) struct MseModel<T: Real> {
    pub(super) tr0: T,
    pub(super) rank: usize,
    /// Rows j < rank: B = F^T C0.
    pub(super) b: [[T; 6]; 6],
    /// S = B F (rank x rank).
    pub(super) s: [[T; 6]; 6],
}

impl<T: Real> MseModel<T> {
    pub(super) fn new(info: &PosteriorInformation<T>) -> Result<Self, Error> {
        let zero = T::zero();
        let half = T::lit(0.5);
        let c0 = (info.prior_covariance + info.prior_covariance.transpose()) * half;
        if crate::linalg::cholesky(&c0).is_none() {
            return Err(Error::NotPositiveDefinite {
                what: "predicted covariance",
            });
        }
        let mut a = [[zero; 6]; 6];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (info.per_gain[(i, j)] + info.per_gain[(j, i)]) * half;
            }
        }
        // Pivoted Cholesky J1 = F F^T; columns f_j as rows of `f`.
        let mut f = [[zero; 6]; 6];
        let amax = (0..6).fold(zero, |m, i| m.at_least(a[i][i]));
        // Numerical rank: pivots below 64 eps of the largest are rounding noise.
        let tol = amax * T::default_epsilon() * T::lit(64.0);
        let mut rank = 0;
        for fj in f.iter_mut() {
            let p = (1..6).fold(0, |p, i| if a[i][i] > a[p][p] { i } else { p });
            let d = a[p][p];
            if !(d > tol) {
                break;
            }
            let inv = T::one() / d.root();
            for (x, row) in fj.iter_mut().zip(a.iter()) {
                *x = row[p] * inv;
            }
            for (i, row) in a.iter_mut().enumerate() {
                for (j, x) in row.iter_mut().enumerate() {
                    *x -= fj[i] * fj[j];
                }
            }
            rank += 1;
        }
        let mut b = [[zero; 6]; 6];
        let mut s = [[zero; 6]; 6];
        for j in 0..rank {
            for c in 0..6 {
                let mut t = zero;
                for i in 0..6 {
                    t += f[j][i] * c0[(i, c)];
                }
                b[j][c] = t;
            }
        }
        for j in 0..rank {
            for l in 0..rank {
                let mut t = zero;
                for c in 0..6 {
                    t += b[j][c] * f[l][c];
                }
                s[j][l] = t;
            }
        }
        Ok(Self {
            tr0: c0.trace(),
            rank,
            b,
            s,
        })
    }

    pub(super) fn mse(&self, g: T) -> Result<T, Error> {
        if !(g > T::zero()) {
            return Ok(self.tr0);
        }
        let r = self.rank;
        let not_pd = Error::NotPositiveDefinite {
            what: "posterior information",
        };
        // L L^T = I/g + S, in place (lower triangle).
        let mut l = self.s;
        let inv_g = T::one() / g;
        for j in 0..r {
            for k in 0..j {
                let ljk = l[j][k];
                for i in j..r {
                    l[i][j] -= l[i][k] * ljk;
                }
            }
            let d = l[j][j] + inv_g;
            if !(d > T::zero()) {
                return Err(not_pd);
            }
            let ljj = d.root();
            l[j][j] = ljj;
            for row in l.iter_mut().take(r).skip(j + 1) {
                row[j] /= ljj;
            }
        }
        // |L^{-1} B|_F^2, column by column.
        let mut sum = T::zero();
        for c in 0..6 {
            let mut x = [T::zero(); 6];
            for j in 0..r {
                let mut t = self.b[j][c];
                for k in 0..j {
                    t -= l[j][k] * x[k];
                }
                x[j] = t / l[j][j];
                sum += x[j] * x[j];
            }
        }
        Ok(self.tr0 - sum)
    }
}
