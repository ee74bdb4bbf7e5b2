//! Small dense linear algebra where nalgebra's costs what the slot cannot pay: the Cholesky
//! factor bit-identical to nalgebra's, and a 3 x 3 symmetric eigensolver.

use crate::Real;
use nalgebra::{Cholesky, Const, Matrix3, SMatrix, Vector3};

/// `m.cholesky()` (nalgebra's `Cholesky::new`): the same operations in the same order, so the
/// same bits and the same `None`, with the square root of [`Real::root`]. On the Cortex-M4F that
/// is the FPU's `vsqrt.f32` where nalgebra calls libm's software `sqrtf` (~50 instructions a
/// root; both are correctly rounded, so equal). Reads the lower triangle of `m`; the factor's
/// upper triangle is `m`'s, as nalgebra leaves it (its solves read the lower one).
pub(crate) fn cholesky<T: Real, const N: usize>(
    m: &SMatrix<T, N, N>,
) -> Option<Cholesky<T, Const<N>>> {
    let mut a = *m;
    for j in 0..N {
        // nalgebra: column j (rows j..) += -a_jk column k, as a_ik (-a_jk) 1 + 1 a_ij
        // (`axpy`; the products by one are exact).
        for k in 0..j {
            let factor = -a[(j, k)];
            for i in j..N {
                a[(i, j)] = factor * a[(i, k)] + a[(i, j)];
            }
        }
        let diag = a[(j, j)];
        // nalgebra: None for a zero diagonal, and `try_sqrt`'s None below zero (and for NaN):
        // a factor exactly when the pivot is positive.
        let denom = match diag.partial_cmp(&T::zero()) {
            Some(core::cmp::Ordering::Greater) => diag.root(),
            _ => return None,
        };
        a[(j, j)] = denom;
        for i in j + 1..N {
            a[(i, j)] /= denom;
        }
    }
    Some(Cholesky::pack_dirty(a))
}

/// Cyclic Jacobi sweeps (at most) of [`symmetric_eigen_3`] (it converges quadratically; the
/// test checks the accuracy on random matrices of every conditioning).
const JACOBI_SWEEPS: usize = 8;

/// The eigenvalues and orthonormal eigenvectors (columns) of a symmetric 3 x 3 matrix `m` (its
/// upper triangle is read), by cyclic Jacobi rotations until the off-diagonal part is below the
/// arithmetic's epsilon of the diagonal: A = V diag(lambda) V^T to a few epsilons of |A|,
/// eigenvalues unsorted. nalgebra's `symmetric_eigen` (Householder tridiagonalisation, then
/// implicit QR, for any size) computes the same to the same accuracy at several times the
/// instructions on the Cortex-M4F; ISNC-E's certificate solves one per trust-region problem.
// `!(off > tol)`: a NaN stops the sweeps too.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub(crate) fn symmetric_eigen_3<T: Real>(m: &Matrix3<T>) -> (Vector3<T>, Matrix3<T>) {
    let (zero, one) = (T::zero(), T::one());
    let mut a = *m;
    for (p, q) in [(1, 0), (2, 0), (2, 1)] {
        a[(p, q)] = a[(q, p)];
    }
    let mut v = Matrix3::identity();
    let eps = T::default_epsilon();
    for _ in 0..JACOBI_SWEEPS {
        let off = a[(0, 1)] * a[(0, 1)] + a[(0, 2)] * a[(0, 2)] + a[(1, 2)] * a[(1, 2)];
        let diag = a[(0, 0)] * a[(0, 0)] + a[(1, 1)] * a[(1, 1)] + a[(2, 2)] * a[(2, 2)];
        if !(off > eps * eps * diag) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let apq = a[(p, q)];
            if apq == zero {
                continue;
            }
            // The rotation that zeroes a_pq: t = tan(angle), the smaller root of
            // t^2 + 2 theta t - 1 = 0 (Rutishauser's form; for a huge theta t = 1 / (2 theta)).
            let theta = (a[(q, q)] - a[(p, p)]) / (apq + apq);
            let big = T::lit(1e15);
            let t = if theta.abs() > big {
                one / (theta + theta)
            } else {
                let t = one / (theta.abs() + (theta * theta + one).root());
                if theta < zero {
                    -t
                } else {
                    t
                }
            };
            let c = one / (t * t + one).root();
            let s = t * c;
            a[(p, p)] -= t * apq;
            a[(q, q)] += t * apq;
            a[(p, q)] = zero;
            a[(q, p)] = zero;
            let r = 3 - p - q;
            let (arp, arq) = (a[(r, p)], a[(r, q)]);
            a[(r, p)] = c * arp - s * arq;
            a[(p, r)] = a[(r, p)];
            a[(r, q)] = s * arp + c * arq;
            a[(q, r)] = a[(r, q)];
            for i in 0..3 {
                let (vp, vq) = (v[(i, p)], v[(i, q)]);
                v[(i, p)] = c * vp - s * vq;
                v[(i, q)] = s * vp + c * vq;
            }
        }
    }
    (Vector3::new(a[(0, 0)], a[(1, 1)], a[(2, 2)]), v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix4, Matrix6};
    use rand::{Rng, SeedableRng};

    fn random<T: Real, const N: usize>(
        rng: &mut rand_chacha::ChaCha8Rng,
        spd: bool,
    ) -> SMatrix<T, N, N> {
        let b = SMatrix::<f64, N, N>::from_fn(|_, _| rng.gen_range(-1.0..1.0));
        let scale = 10f64.powi(rng.gen_range(-6..6));
        let m = if spd {
            (b * b.transpose() + SMatrix::<f64, N, N>::identity() * rng.gen_range(0.0..1e-3))
                * scale
        } else {
            (b + b.transpose()) * scale
        };
        m.map(crate::cast)
    }

    /// The factor, and whether there is one, are nalgebra's to the bit, in both scalars, for
    /// positive definite, ill-conditioned and indefinite matrices (the replay's bit identity
    /// with the firmware rests on the host computing what the firmware computes).
    #[test]
    fn the_factor_is_nalgebras_to_the_bit() {
        fn check<T: Real, const N: usize>(rng: &mut rand_chacha::ChaCha8Rng) {
            for i in 0..2000 {
                let m: SMatrix<T, N, N> = random(rng, i % 4 != 0);
                let ours = cholesky(&m).map(|c| c.l_dirty().clone_owned());
                let theirs = m.cholesky().map(|c| c.l_dirty().clone_owned());
                assert_eq!(ours.is_some(), theirs.is_some(), "{m}");
                if let (Some(a), Some(b)) = (ours, theirs) {
                    for (x, y) in a.iter().zip(b.iter()) {
                        assert!(x == y || !(x.is_finite() || y.is_finite()), "{a} vs {b}");
                    }
                }
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        check::<f32, 4>(&mut rng);
        check::<f32, 6>(&mut rng);
        check::<f64, 4>(&mut rng);
        check::<f64, 6>(&mut rng);
        // Zero, negative and NaN pivots are refused as nalgebra refuses them.
        for m in [
            Matrix4::<f32>::zeros(),
            -Matrix4::identity(),
            Matrix4::repeat(f32::NAN),
        ] {
            assert!(cholesky(&m).is_none() && m.cholesky().is_none());
        }
        let m = Matrix6::<f64>::identity();
        assert_eq!(
            cholesky(&m).unwrap().solve(&m),
            m.cholesky().unwrap().solve(&m)
        );
    }

    /// Jacobi's eigenpairs against nalgebra's: the same eigenvalues to a few epsilons of |A|, an
    /// orthonormal V and A V = V diag(lambda), in both scalars, for random, rank-deficient and
    /// nearly repeated spectra over twelve orders of magnitude.
    #[test]
    fn the_3x3_eigenpairs_match_nalgebras() {
        fn check<T: Real>(rng: &mut rand_chacha::ChaCha8Rng, tol: f64) {
            for i in 0..20_000 {
                let b = Matrix3::<f64>::from_fn(|_, _| rng.gen_range(-1.0..1.0));
                let scale = 10f64.powi(rng.gen_range(-6..6));
                let m = match i % 4 {
                    0 => (b + b.transpose()) * scale,
                    // Rank 2 (an ISNC-E form's H is a sum of few outer products).
                    1 => {
                        let (x, y) = (b.column(0), b.column(1));
                        (x * x.transpose() - y * y.transpose() * 0.5) * scale
                    }
                    // Two eigenvalues within 1e-9 of each other.
                    2 => {
                        let q = b.qr().q();
                        let d = Vector3::new(1.0, 1.0 + 1e-9, -0.3);
                        q * Matrix3::from_diagonal(&d) * q.transpose() * scale
                    }
                    _ => Matrix3::from_diagonal(&b.column(0).into_owned()) * scale,
                };
                let mt: Matrix3<T> = m.map(crate::cast);
                let (l, v) = symmetric_eigen_3(&mt);
                let (l, v) = (l.map(|x| x.to_f64()), v.map(|x| x.to_f64()));
                let norm = m.norm();
                let e = m.symmetric_eigenvalues();
                let (mut ours, mut theirs) = ([l[0], l[1], l[2]], [e[0], e[1], e[2]]);
                ours.sort_by(f64::total_cmp);
                theirs.sort_by(f64::total_cmp);
                for (a, b) in ours.iter().zip(&theirs) {
                    assert!((a - b).abs() <= tol * norm, "{m}: {ours:?} vs {theirs:?}");
                }
                let orth = (v.transpose() * v - Matrix3::identity()).norm();
                assert!(orth <= tol, "{m}: V^T V - I = {orth}");
                let res = (m * v - v * Matrix3::from_diagonal(&l)).norm();
                assert!(res <= tol * norm, "{m}: residual {res}");
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        check::<f64>(&mut rng, 1e-13);
        check::<f32>(&mut rng, 1e-5);
    }
}
