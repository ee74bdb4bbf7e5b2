//! Small dense linear algebra where nalgebra's costs what the slot cannot pay, bit-identical to
//! nalgebra's.

use crate::Real;
use nalgebra::{Cholesky, Const, SMatrix};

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
}
