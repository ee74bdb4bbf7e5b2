//! The worst case of the leakage quadratic over a covariance-shaped uncertainty set, the
//! reference for a set other than the paper's ball (docs/design.md §4, "An uncertainty set shaped
//! by the covariance: measured").
//!
//! The set is an ellipsoid of the position error mapped through the channel's Jacobian, plus a
//! ball for what the linearisation leaves out:
//!
//! ```text
//! S = { M z + r : z in R^3, |z| <= 1, r in C^16, |r| <= rho },  M = kappa J L,
//! ```
//!
//! with J = dh/dq at the predicted E-UAV position (`isnc_core::channel::los_jacobian`), C = L L^T
//! the position covariance and kappa^2 the set's level on the NEES (so M z, |z| <= 1, is
//! { J e : e^T C^{-1} e <= kappa^2 }). The position error is real, so z is a real vector.
//!
//! **The bound** ([`worst_case_over_set`], two multipliers of the S-procedure). For the leakage
//! form A (Hermitian) and any mu > max(lambda_max(A), 0), maximising over r first,
//!
//! ```text
//! max_{|r| <= rho} (c + r)^H A (c + r) <= mu rho^2 + c^H B(mu) c,  B(mu) = mu A (mu I - A)^{-1}
//! ```
//!
//! (the concave maximum of (c + r)^H A (c + r) - mu (|r|^2 - rho^2), reached at
//! r = (mu I - A)^{-1} A c). With c = h + M z this is a real quadratic in z,
//! z^T H z + 2 g^T z + h^H B h with H = Re(M^H B M) and g = Re(M^H B h), whose maximum over
//! |z| <= 1 is a trust-region problem in 3 real dimensions, solved exactly by its dual
//! min over tau >= max(lambda_max(H), 0) of tau + g^T (tau I - H)^{-1} g (the S-lemma). So
//!
//! ```text
//! psi(mu) = mu rho^2 + h^H B(mu) h + TR(H(mu), g(mu))
//! ```
//!
//! bounds the maximum over S for every mu. psi is convex in mu (each eigenvalue of B(mu),
//! lambda mu / (mu - lambda) = lambda + lambda^2 / (mu - lambda), is convex for mu > lambda, and a
//! maximum of convex functions is convex), so its minimum is found by a golden-section search on
//! log(mu - mu_lo). With rho = 0 the bound is exact (mu -> infinity, B = A: the trust-region
//! problem alone); with rho > 0 it is the two-multiplier S-procedure, sufficient and not exact in
//! general (measured by the tests against sampled points of S).

use super::verify::Covariance;
use isnc_core::array::Steering;
use isnc_core::params::M_TX;
use nalgebra::{Complex, Matrix3, SMatrix, Vector3};

/// The set S = { M z + r : |z| <= 1 (real), |r| <= rho } around the predicted channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidSet {
    /// M = kappa J L: the image of the unit ball of the whitened position error (16 x 3).
    pub m: SMatrix<Complex<f64>, M_TX, 3>,
    /// rho: the radius of the residual ball.
    pub rho: f64,
}

impl EllipsoidSet {
    /// The set { J e : e^T C^{-1} e <= kappa^2 } (+) { |r| <= rho } for the Jacobian `jac`, the
    /// position covariance's Cholesky factor `l` (C = L L^T) and the level `kappa2`.
    pub fn new(
        jac: &SMatrix<Complex<f64>, M_TX, 3>,
        l: &Matrix3<f64>,
        kappa2: f64,
        rho: f64,
    ) -> Self {
        Self {
            m: jac * l.map(|x| Complex::new(x * kappa2.sqrt(), 0.0)),
            rho,
        }
    }
}

/// max over |z| <= 1 (z in R^3) of z^T H z + 2 g^T z, by the trust-region dual
/// min_{tau > max(lambda_max(H), 0)} tau + sum_i (v_i^T g)^2 / (tau - lambda_i): its root of
/// 1 - sum_i (v_i^T g)^2 / (tau - lambda_i)^2 by geometric bisection (every tau is an upper
/// bound, and the minimum is the exact maximum).
fn trust_region_3(h: &Matrix3<f64>, g: &Vector3<f64>) -> f64 {
    let eig = h.symmetric_eigen();
    let lambda = eig.eigenvalues;
    let gp = eig.eigenvectors.transpose() * g;
    let p = gp.map(|x| x * x);
    let tau_lo = lambda.max().max(0.0);
    let gn = p.sum().sqrt();
    if gn <= 0.0 {
        return tau_lo;
    }
    let phi = |t: f64| t + (0..3).map(|i| p[i] / (t - lambda[i])).sum::<f64>();
    let slope = |t: f64| {
        1.0 - (0..3)
            .map(|i| p[i] / ((t - lambda[i]) * (t - lambda[i])))
            .sum::<f64>()
    };
    // tau - lambda_i >= tau - tau_lo, so the slope is >= 0 from tau_lo + |g| on.
    let (mut lo, mut hi) = (gn * 1e-15, gn * 1.000_001);
    if slope(tau_lo + lo) >= 0.0 {
        return phi(tau_lo + lo);
    }
    for _ in 0..100 {
        let mid = (lo * hi).sqrt();
        if slope(tau_lo + mid) >= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    phi(tau_lo + hi)
}

/// An upper bound on max over d in `set` of (h + d)^H A (h + d), the module's psi minimised over
/// mu (exact when `set.rho` = 0). Computed in A's eigenbasis over its eigenvalues above 1e-13 of
/// the largest (a leakage form has rank 2); the others add at most their largest positive value
/// times (|h| + |M|_F + rho)^2, which is added.
pub fn worst_case_over_set(a: &Covariance, h: &Steering<f64>, set: &EllipsoidSet) -> f64 {
    let herm = (a + a.adjoint()) * Complex::new(0.5, 0.0);
    let eig = herm.symmetric_eigen();
    let scale = eig.eigenvalues.amax();
    let reach = h.norm() + set.m.norm() + set.rho;
    // (lambda_i, u_i^H M, u_i^H h) of the eigenvalues kept; the largest positive one dropped.
    let mut kept = Vec::with_capacity(M_TX);
    let mut dropped = 0.0f64;
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        let u = eig.eigenvectors.column(i);
        if l.abs() > 1e-13 * scale {
            kept.push((l, u.adjoint() * set.m, u.dotc(h)));
        } else {
            dropped = dropped.max(l);
        }
    }
    let rest = dropped * reach * reach;
    // h^H B h + TR(H, g) for B = sum_i b(lambda_i) u_i u_i^H.
    let inner = |b: &dyn Fn(f64) -> f64| {
        let (mut hm, mut g, mut c) = (Matrix3::zeros(), Vector3::zeros(), 0.0);
        for (l, mi, eta) in &kept {
            let bi = b(*l);
            hm += (mi.adjoint() * mi).map(|x| x.re * bi);
            g += mi.adjoint().map(|x| (x * eta).re * bi);
            c += eta.norm_sqr() * bi;
        }
        c + trust_region_3(&((hm + hm.transpose()) * 0.5), &g)
    };
    if set.rho <= 0.0 || scale <= 0.0 {
        return inner(&|l| l) + rest;
    }
    let mu_lo = eig.eigenvalues.max().max(0.0);
    let psi = |t: f64| {
        let mu = mu_lo + scale * t.exp();
        mu * set.rho * set.rho + inner(&|l| l * mu / (mu - l))
    };
    // Golden section on t = ln((mu - mu_lo) / scale) over [-30, 30]; every value is a bound.
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (-30.0f64, 30.0f64);
    let (mut x1, mut x2) = (hi - r * (hi - lo), lo + r * (hi - lo));
    let (mut f1, mut f2) = (psi(x1), psi(x2));
    for _ in 0..90 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - r * (hi - lo);
            f1 = psi(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + r * (hi - lo);
            f2 = psi(x2);
        }
    }
    f1.min(f2) + rest
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::verify::{outer, worst_case_quadratic};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn c(r: &mut ChaCha8Rng) -> Complex<f64> {
        Complex::new(r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0))
    }

    /// A leakage form w w^H - gamma v v^H, a centre h and a set's M, at random.
    fn case(
        r: &mut ChaCha8Rng,
        m_scale: f64,
    ) -> (Covariance, Steering<f64>, SMatrix<Complex<f64>, M_TX, 3>) {
        let w = Steering::from_fn(|_, _| c(r));
        let v = Steering::from_fn(|_, _| c(r)) * Complex::new(2.0, 0.0);
        let gamma = r.gen_range(0.05..1.0);
        let a = outer(&w) - outer(&v) * Complex::new(gamma, 0.0);
        let h = Steering::from_fn(|_, _| c(r));
        let m = SMatrix::<Complex<f64>, M_TX, 3>::from_fn(|_, _| c(r) * m_scale);
        (a, h, m)
    }

    fn quad(a: &Covariance, x: &Steering<f64>) -> f64 {
        (x.adjoint() * a * x)[(0, 0)].re
    }

    fn unit_ball_point(r: &mut ChaCha8Rng) -> Vector3<f64> {
        loop {
            let z = Vector3::from_fn(|_, _| r.gen_range(-1.0..1.0));
            if z.norm_squared() <= 1.0 {
                // Half the points on the sphere, where a maximum of an indefinite form lies.
                return if r.gen_bool(0.5) { z / z.norm() } else { z };
            }
        }
    }

    #[test]
    fn without_a_residual_the_bound_is_the_exact_maximum_over_the_ellipsoid() {
        let mut r = ChaCha8Rng::seed_from_u64(28);
        for _ in 0..20 {
            let (a, h, m) = case(&mut r, 0.3);
            let set = EllipsoidSet { m, rho: 0.0 };
            let bound = worst_case_over_set(&a, &h, &set);
            let sampled = (0..20_000)
                .map(|_| {
                    quad(
                        &a,
                        &(h + m * unit_ball_point(&mut r).map(|x| Complex::new(x, 0.0))),
                    )
                })
                .fold(f64::NEG_INFINITY, f64::max);
            let scale = a.norm() * (h.norm() + m.norm()).powi(2);
            assert!(
                sampled <= bound + 1e-12 * scale,
                "sampled {sampled} above the bound {bound}"
            );
            assert!(
                bound - sampled <= 5e-5 * scale,
                "bound {bound}, sampled {sampled}"
            );
        }
    }

    #[test]
    fn a_ball_alone_gives_the_exact_trust_region_maximum() {
        let mut r = ChaCha8Rng::seed_from_u64(29);
        for _ in 0..20 {
            let (a, h, _) = case(&mut r, 0.0);
            let rho = r.gen_range(0.1..2.0);
            let set = EllipsoidSet {
                m: SMatrix::zeros(),
                rho,
            };
            let bound = worst_case_over_set(&a, &h, &set);
            let exact = worst_case_quadratic(&a, &h, rho);
            let rel = (bound - exact.upper).abs() / exact.upper.abs().max(1.0);
            assert!(
                rel < 1e-6,
                "bound {bound}, exact {} (lower {})",
                exact.upper,
                exact.lower
            );
        }
    }

    #[test]
    fn with_a_residual_the_bound_lies_above_every_point_of_the_set() {
        let mut r = ChaCha8Rng::seed_from_u64(30);
        let mut gaps = Vec::new();
        for _ in 0..20 {
            let (a, h, m) = case(&mut r, 0.3);
            let rho = r.gen_range(0.05..0.5);
            let set = EllipsoidSet { m, rho };
            let bound = worst_case_over_set(&a, &h, &set);
            // The exact maximum over r for each sampled z: a lower bound on the set's maximum.
            let sampled = (0..3_000)
                .map(|_| {
                    let centre = h + m * unit_ball_point(&mut r).map(|x| Complex::new(x, 0.0));
                    worst_case_quadratic(&a, &centre, rho).lower
                })
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                sampled <= bound * (1.0 + 1e-9),
                "sampled {sampled} above the bound {bound}"
            );
            gaps.push((bound - sampled) / bound.abs());
        }
        gaps.sort_by(f64::total_cmp);
        // The two-multiplier bound is close, not exact: its gap to the points found.
        assert!(
            gaps[gaps.len() / 2] < 5e-3,
            "median gap {}",
            gaps[gaps.len() / 2]
        );
    }
}
