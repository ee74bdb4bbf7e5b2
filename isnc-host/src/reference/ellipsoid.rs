//! The worst case of the leakage quadratic over a covariance-shaped uncertainty set, the
//! reference for a set other than the paper's ball (docs/design.md §4, "ISNC-E: an uncertainty
//! set shaped by the covariance").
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

use super::verify::{outer, Covariance, TOLERANCE};
use isnc_core::allocation::{leakage_target, EllipsoidSet, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::channel::Precoders;
use isnc_core::params::M_E;
use isnc_core::params::M_TX;
use nalgebra::{Complex, Matrix3, Vector3};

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
pub fn worst_case_over_set(a: &Covariance, h: &Steering<f64>, set: &EllipsoidSet<f64>) -> f64 {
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

/// Whether `d` lies in `set`: the squared distance of `d` from the ellipsoid { M z : |z| <= 1 }
/// (a convex least-squares problem over the unit ball: z = G^{-1} b inside, else
/// (G + tau I) z = b with |z| = 1, tau by bisection; G = Re(M^H M), b = Re(M^H d)) at most rho^2
/// (relative tolerance 1e-9).
pub fn contains(set: &EllipsoidSet<f64>, d: &Steering<f64>) -> bool {
    let g = (set.m.adjoint() * set.m).map(|x| x.re);
    let b = (set.m.adjoint() * d).map(|x| x.re);
    let eig = ((g + g.transpose()) * 0.5).symmetric_eigen();
    let bp = eig.eigenvectors.transpose() * b;
    let z_of = |tau: f64| {
        let c = Vector3::from_fn(|i, _| {
            let den = eig.eigenvalues[i] + tau;
            if den > 0.0 {
                bp[i] / den
            } else {
                0.0
            }
        });
        eig.eigenvectors * c
    };
    let mut z = z_of(0.0);
    if z.norm_squared() > 1.0 {
        let (mut lo, mut hi) = (0.0, b.norm().max(f64::MIN_POSITIVE));
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if z_of(mid).norm_squared() > 1.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        z = z_of(hi);
    }
    let residual = d - set.m * z.map(|x| Complex::new(x, 0.0));
    residual.norm_squared() <= set.rho * set.rho * (1.0 + 1e-9) + 1e-300
}

/// The served users of `pre` whose robust leakage C3 over `set` around `h` fails: the bound
/// [`worst_case_over_set`] of W_k - gamma W_e above gamma sigma_e^2 / M_e, gamma the leakage
/// target with the verifier's tolerance ([`TOLERANCE`]).
pub fn leaking_users(
    problem: &SlotProblem<f64>,
    pre: &Precoders<f64>,
    h: &Steering<f64>,
    set: &EllipsoidSet<f64>,
) -> Vec<usize> {
    let gamma = leakage_target(&problem.params) * (1.0 + TOLERANCE);
    let limit = gamma * problem.params.noise_eve / M_E as f64;
    let an = outer(&pre.w_e) * Complex::new(gamma, 0.0);
    (0..problem.params.users)
        .filter(|&k| pre.served[k])
        .filter(|&k| worst_case_over_set(&(outer(&pre.w[k]) - an), h, set) > limit)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::verify::worst_case_quadratic;
    use isnc_core::allocation::{
        certifies_over_set, worst_case_leakage_over_set, LEAKAGE_ROUNDING,
    };
    use isnc_core::array::cast_steering;
    use nalgebra::SMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn c(r: &mut ChaCha8Rng) -> Complex<f64> {
        Complex::new(r.gen_range(-1.0..1.0), r.gen_range(-1.0..1.0))
    }

    /// A design (w, v, gamma), a centre h and a set's M, at random.
    struct Case {
        w: Steering<f64>,
        v: Steering<f64>,
        gamma: f64,
        h: Steering<f64>,
        m: SMatrix<Complex<f64>, M_TX, 3>,
    }

    impl Case {
        fn draw(r: &mut ChaCha8Rng, m_scale: f64) -> Self {
            Self {
                w: Steering::from_fn(|_, _| c(r)),
                v: Steering::from_fn(|_, _| c(r)) * Complex::new(2.0, 0.0),
                gamma: r.gen_range(0.05..1.0),
                h: Steering::from_fn(|_, _| c(r)),
                m: SMatrix::from_fn(|_, _| c(r) * m_scale),
            }
        }

        /// The leakage form w w^H - gamma v v^H.
        fn form(&self) -> Covariance {
            outer(&self.w) - outer(&self.v) * Complex::new(self.gamma, 0.0)
        }
    }

    fn case(
        r: &mut ChaCha8Rng,
        m_scale: f64,
    ) -> (Covariance, Steering<f64>, SMatrix<Complex<f64>, M_TX, 3>) {
        let c = Case::draw(r, m_scale);
        (c.form(), c.h, c.m)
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

    #[test]
    fn the_cores_certificate_is_the_references_bound_on_random_designs() {
        let mut r = ChaCha8Rng::seed_from_u64(31);
        let mut worst = [0.0f64; 3];
        let mut decisions = [0usize; 2];
        for n in 0..100_000 {
            let m_scale = r.gen_range(0.01..0.5);
            let mut case = Case::draw(&mut r, m_scale);
            // Beams of every relative size, some orthogonal to the AN beam.
            case.w *= Complex::new(r.gen_range(0.01..3.0), 0.0);
            if n % 7 == 0 {
                let p = case.v.dotc(&case.w) / case.v.norm_squared();
                case.w -= case.v * p;
            }
            let rho = if n % 4 == 0 {
                0.0
            } else {
                r.gen_range(0.01..0.5)
            };
            let set = EllipsoidSet { m: case.m, rho };
            let core = worst_case_leakage_over_set(&case.h, &set, &case.w, &case.v, case.gamma);
            let reference = worst_case_over_set(&case.form(), &case.h, &set);
            let rel = (core.value - reference).abs() / core.scale;
            let slot = usize::from(rho > 0.0);
            worst[slot] = worst[slot].max(rel);
            // The firmware's arithmetic: the same inputs rounded to f32.
            let f32_set = EllipsoidSet {
                m: case.m.map(|x| Complex::new(x.re as f32, x.im as f32)),
                rho: rho as f32,
            };
            let single = worst_case_leakage_over_set(
                &cast_steering(&case.h),
                &f32_set,
                &cast_steering(&case.w),
                &cast_steering(&case.v),
                case.gamma as f32,
            );
            worst[2] = worst[2].max((f64::from(single.value) - reference).abs() / core.scale);
            // The decision the allocator asks for, at limits 1e-6 of the scale on either side
            // of the bound's test (value + rounding <= limit): the minimisation's answer.
            let test = core.value + LEAKAGE_ROUNDING * core.scale;
            for (side, pass) in [(1.0, true), (-1.0, false)] {
                let limit = test + side * 1e-6 * core.scale;
                let decided =
                    certifies_over_set(&case.h, &set, &case.w, &case.v, case.gamma, limit);
                decisions[usize::from(decided != pass)] += 1;
            }
        }
        eprintln!("core vs reference {worst:?}, decisions right / wrong {decisions:?}");
        assert_eq!(decisions[1], 0, "decisions other than the minimisation's");
        // Measured: 7e-16, 3.0e-9 and 1.3e-7 (f32) of the scale; the decisions 200 000 of 200 000.
        assert!(
            worst[0] < 1e-12,
            "without a residual: {:e} of the scale",
            worst[0]
        );
        assert!(
            worst[1] < 1e-7,
            "with a residual: {:e} of the scale",
            worst[1]
        );
        assert!(worst[2] < 1e-5, "in f32: {:e} of the scale", worst[2]);
    }

    #[test]
    fn the_set_contains_its_points_and_not_the_points_beyond() {
        let mut r = ChaCha8Rng::seed_from_u64(32);
        for _ in 0..200 {
            let case = Case::draw(&mut r, 0.3);
            let set = EllipsoidSet {
                m: case.m,
                rho: 0.1,
            };
            let z = unit_ball_point(&mut r);
            let y = case.m * z.map(|x| Complex::new(x, 0.0));
            // A unit direction orthogonal (in Re <., .>) to the ellipsoid's real span {M z}: the
            // distance of y + t n from the ellipsoid is at least t, and t where y is inside.
            let e = Steering::from_fn(|_, _| c(&mut r));
            let g = (case.m.adjoint() * case.m).map(|x| x.re);
            let coef = g.try_inverse().unwrap() * (case.m.adjoint() * e).map(|x| x.re);
            let mut n = e - case.m * coef.map(|x| Complex::new(x, 0.0));
            n *= Complex::new(1.0 / n.norm(), 0.0);
            assert!(contains(&set, &(y + n * Complex::new(0.099, 0.0))));
            assert!(!contains(&set, &(y + n * Complex::new(0.101, 0.0))));
            // Twice as far as the boundary along the span: at least sigma_min(M) away.
            let out = case.m * (z * (2.0 / z.norm())).map(|x| Complex::new(x, 0.0));
            let sigma_min = g.symmetric_eigenvalues().min().sqrt();
            assert!(
                sigma_min <= 0.1 || !contains(&set, &out),
                "sigma_min {sigma_min}"
            );
        }
    }

    #[test]
    fn the_allocation_over_the_set_holds_c1_c2_and_the_set_by_the_reference() {
        use crate::reference::verify::verify;
        use crate::scenario::Scenario;
        use isnc_core::allocation::{
            allocate, allocate_over_set, Allocation, SET_LEVEL, SET_RESIDUAL,
        };
        let sc = Scenario::resolve("paper").unwrap();
        let (mut over_set, mut over_ball, mut over_ball_set) = (0, 0, 0usize);
        let mut ball_fails_set = 0;
        for slot in crate::sim::slots::paper_slots(&sc, 40, 11, &crate::sim::schemes::ISNC).unwrap()
        {
            let file = &slot.file;
            let problem = file.to_problem(std::path::Path::new("slot")).unwrap();
            let g = file.geometry.as_ref().unwrap();
            let c = Matrix3::from_fn(|i, j| file.prior_covariance[i][j]);
            let q_e = Vector3::new(g.alpha_e_pred[0], g.alpha_e_pred[1], g.alpha_e_pred[2]);
            let set = EllipsoidSet::around(
                file.params.beta0,
                &Vector3::from(g.q_b),
                &q_e,
                &c,
                (SET_LEVEL, SET_RESIDUAL),
            )
            .unwrap();
            let mut a = Allocation::empty();
            allocate_over_set(&problem, &set, None, &mut a).unwrap();
            // The problem that carries its set is allocated over it (what flies), and the
            // verifier judges its C3 over the set.
            let with_set = SlotProblem {
                set: Some(set),
                ..problem
            };
            assert_eq!(allocate(&with_set).unwrap(), a);
            assert!(verify(&with_set, &a.precoders, TOLERANCE).ok());
            let ball_design = allocate(&problem).unwrap();
            ball_fails_set +=
                usize::from(!verify(&with_set, &ball_design.precoders, TOLERANCE).ok());
            let v = verify(&problem, &a.precoders, TOLERANCE);
            assert!(
                v.power_ok && v.users.iter().all(|u| u.sinr_ok),
                "{:?}",
                v.violations()
            );
            let leaking = leaking_users(&problem, &a.precoders, &problem.h_be, &set);
            assert!(leaking.is_empty(), "users {leaking:?} leak over the set");
            over_set += a.served;
            over_ball += allocate(&problem).unwrap().served;
            // The paper's ball as a set: the family serves what the core's search serves.
            let ball = EllipsoidSet {
                m: nalgebra::SMatrix::zeros(),
                rho: problem.sigma_h2.sqrt(),
            };
            allocate_over_set(&problem, &ball, None, &mut a).unwrap();
            over_ball_set += a.served;
        }
        // Measured: 110 users over the set, 127 by the core and 127 by the family over the ball.
        assert!(over_set > 0);
        // The ball's designs serve more than the set allows: the verifier over the set rejects
        // some of them (it does judge over the set).
        assert!(ball_fails_set > 0, "every ball design holds over the set");
        assert!(
            over_ball_set.abs_diff(over_ball) * 50 <= over_ball,
            "{over_ball_set} vs {over_ball}"
        );
    }
}
