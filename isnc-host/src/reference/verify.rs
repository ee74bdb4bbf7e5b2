//! The exact verifier of an allocation: C1 (power), C2 (SINR, eq. DownlinkRate) and the robust
//! C3 (worst-case leakage over the whole uncertainty ball, eq. EavesdroppingUAVRate) of eq.
//! ProblemFormulation, for any allocation (the core's or the SDP's), in `f64`.
//!
//! **Robust leakage.** For user k and a leakage SINR level gamma, C3 holds iff
//! max_{|d| <= sigma_h} (h^ + d)^H A (h^ + d) <= gamma sigma_e^2 / M_e with
//! A = W_k - gamma W_e (Hermitian, indefinite); the S-lemma is exact for one ball, so this is the
//! exact test (docs/design.md §4). The maximum is a trust-region subproblem, solved in A's
//! eigenbasis (A = sum_i lambda_i u_i u_i^H, eta_i = u_i^H h^):
//!
//! * dual (upper bound, any mu >= max(lambda_max, 0)):
//!   phi(mu) = mu sigma^2 + sum_i |eta_i|^2 lambda_i mu / (mu - lambda_i);
//! * primal (lower bound, a point of the ball): d(mu) = (mu I - A)^{-1} A h^ =
//!   sum_i lambda_i eta_i / (mu - lambda_i) u_i, with |d(mu)| decreasing in mu; at the mu where
//!   |d(mu)| <= sigma the point is feasible, and in the hard case (h^ orthogonal to the top
//!   eigenvector) it is completed along that eigenvector to the boundary;
//! * mu is found by geometric bisection of phi'(mu) = sigma^2 - |d(mu)|^2. The interior case
//!   (A negative semidefinite: the maximum can be at h^ + d in A's null space, mu = 0) is the
//!   mu_lo = 0 end of the same search.
//!
//! Both bounds are returned; they agree to ~1e-12 relative, and the decision uses the upper one.
//! The worst-case leakage SINR itself (max over the ball of M_e x^H W_k x / (M_e x^H W_e x +
//! sigma_e^2)) is the root in gamma of the decreasing function above, found by bisection.
//!
//! **Over a set.** A problem with the covariance's uncertainty set ([`SlotProblem::set`],
//! ISNC-E) is judged over that set instead: the bound of
//! [`crate::reference::ellipsoid::worst_case_over_set`] (exact without the set's residual ball,
//! an upper bound with it), in place of the ball's maximum.
//!
//! **Tolerance.** Relative [`TOLERANCE`] = 1e-6 on each constraint: power <= p_max (1 + tol),
//! SINR >= Gamma (1 - tol), worst-case leakage SINR <= gamma (1 + tol).

use crate::reference::ellipsoid::worst_case_over_set;
use isnc_core::allocation::{leakage_target, sinr_target, SlotProblem};
use isnc_core::array::Steering;
use isnc_core::channel::Precoders;
use isnc_core::params::{M_E, M_TX};
use isnc_core::K_MAX;
use nalgebra::{Complex, SMatrix};

/// Relative tolerance of every check.
pub const TOLERANCE: f64 = 1e-6;

/// A Hermitian matrix of the transmit space (W_k, W_e).
pub type Covariance = SMatrix<Complex<f64>, M_TX, M_TX>;

/// Bounds on max over |d| <= sigma of (h + d)^H A (h + d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorstCase {
    /// Value at a point of the ball (a lower bound on the maximum).
    pub lower: f64,
    /// Dual bound (an upper bound on the maximum).
    pub upper: f64,
    /// The maximising perturbation found (|d| <= sigma).
    pub d: Steering<f64>,
}

/// The trust-region maximum max_{|d| <= sigma} (h + d)^H A (h + d) for Hermitian `a`.
pub fn worst_case_quadratic(a: &Covariance, h: &Steering<f64>, sigma: f64) -> WorstCase {
    let herm = (a + a.adjoint()) * Complex::new(0.5, 0.0);
    let eig = herm.symmetric_eigen();
    let lambda = eig.eigenvalues;
    let u = eig.eigenvectors;
    let eta: [Complex<f64>; M_TX] = std::array::from_fn(|i| u.column(i).dotc(h));
    let p: [f64; M_TX] = std::array::from_fn(|i| eta[i].norm_sqr());
    let top = (0..M_TX)
        .max_by(|&i, &j| lambda[i].total_cmp(&lambda[j]))
        .unwrap_or(0);
    let lmax = lambda[top];
    let f = |x: &Steering<f64>| (x.adjoint() * herm * x)[(0, 0)].re;
    let d_of = |mu: f64| {
        let mut d = Steering::zeros();
        for i in 0..M_TX {
            let den = mu - lambda[i];
            if lambda[i] != 0.0 && p[i] > 0.0 && den > 0.0 {
                d += u.column(i) * (eta[i] * (lambda[i] / den));
            }
        }
        d
    };
    let s2 = sigma * sigma;
    if s2 <= 0.0 {
        let v = f(h);
        return WorstCase {
            lower: v,
            upper: v,
            d: Steering::zeros(),
        };
    }
    let phi = |mu: f64| {
        let mut v = mu * s2;
        for i in 0..M_TX {
            if lambda[i] != 0.0 && p[i] > 0.0 {
                v += p[i] * lambda[i] * mu / (mu - lambda[i]);
            }
        }
        v
    };
    let slope = |mu: f64| {
        let mut v = s2;
        for i in 0..M_TX {
            if lambda[i] != 0.0 && p[i] > 0.0 {
                let r = lambda[i] / (mu - lambda[i]);
                v -= p[i] * r * r;
            }
        }
        v
    };
    let mu_lo = lmax.max(0.0);
    let sum: f64 = (0..M_TX).map(|i| p[i] * lambda[i] * lambda[i]).sum();
    let t_hi = sum.sqrt() / sigma;
    let mu = if t_hi <= 0.0 {
        mu_lo
    } else {
        let (mut lo, mut hi) = (t_hi * 1e-14, t_hi * 1.000_001);
        if slope(mu_lo + lo) >= 0.0 {
            mu_lo + lo
        } else {
            for _ in 0..80 {
                let mid = (lo * hi).sqrt();
                if slope(mu_lo + mid) >= 0.0 {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            mu_lo + hi
        }
    };
    let upper = phi(mu);
    // Primal point: d(mu) is inside the ball (slope >= 0); complete it to the boundary along the
    // top eigenvector when that helps (hard case).
    let mut d = d_of(mu);
    let dn2 = d.norm_squared();
    if dn2 > s2 {
        d *= Complex::new((s2 / dn2).sqrt(), 0.0);
    }
    if lmax > 0.0 {
        let rest = (s2 - d.norm_squared()).max(0.0).sqrt();
        if rest > 0.0 {
            let ut = u.column(top).into_owned();
            let g = ut.dotc(&(herm * (h + d)));
            let phase = if g.norm() > 0.0 {
                g / g.norm()
            } else {
                Complex::new(1.0, 0.0)
            };
            // |d + rho phase u|^2 = sigma^2: rho = -b + sqrt(b^2 + sigma^2 - |d|^2).
            let b = (phase.conj() * ut.dotc(&d)).re;
            let rho = -b + (b * b + rest * rest).sqrt();
            d += ut * (phase * rho);
        }
    }
    let lower = f(&(h + d));
    WorstCase {
        lower,
        upper: upper.max(lower),
        d,
    }
}

/// Worst-case leakage SINR max over |d| <= sigma of M_e |(h+d)^H w|^2-form ratio
/// M_e x^H W_k x / (M_e x^H W_e x + sigma_e^2), x = h + d, by bisection on the level gamma of
/// the decreasing function gamma -> max_x x^H (W_k - gamma W_e) x - gamma sigma_e^2 / M_e.
pub fn worst_leakage_sinr(
    h: &Steering<f64>,
    sigma: f64,
    w_k: &Covariance,
    w_e: &Covariance,
    noise_eve: f64,
) -> f64 {
    leakage_sinr_by(
        &|a| worst_case_quadratic(a, h, sigma).upper,
        w_k,
        w_e,
        noise_eve,
    )
}

/// [`worst_leakage_sinr`] with the worst case of a form A over the uncertainty given by
/// `worst` (the ball's exact one, or the set's bound).
fn leakage_sinr_by(
    worst: &dyn Fn(&Covariance) -> f64,
    w_k: &Covariance,
    w_e: &Covariance,
    noise_eve: f64,
) -> f64 {
    let c = noise_eve / M_E as f64;
    let num = worst(w_k).max(0.0);
    if num <= 0.0 {
        return 0.0;
    }
    let excess = |g: f64| worst(&(w_k - w_e * Complex::new(g, 0.0))) - g * c;
    let (mut lo, mut hi) = (0.0, num / c);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if hi - lo <= 1e-12 * hi {
            break;
        }
        if excess(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// The check of one served user.
#[derive(Debug, Clone, PartialEq)]
pub struct UserCheck {
    /// User index.
    pub user: usize,
    /// SINR with the predicted-free (exact) user channel.
    pub sinr: f64,
    /// Its rate R_k (bit/s/Hz).
    pub rate: f64,
    /// C2 holds within tolerance.
    pub sinr_ok: bool,
    /// Worst-case leakage rate over the uncertainty ball (bit/s/Hz).
    pub worst_leakage_rate: f64,
    /// C3 holds within tolerance (decided by the exact trust-region test at gamma (1 + tol)).
    pub leakage_ok: bool,
}

/// The verdict on one allocation.
#[derive(Debug, Clone, PartialEq)]
pub struct Verification {
    /// Total transmit power (W).
    pub power: f64,
    /// C1 holds within tolerance.
    pub power_ok: bool,
    /// One entry per served user.
    pub users: Vec<UserCheck>,
    /// Predicted tracking MSE Tr C_e\[n\] at the AN gain a^H W_e a.
    pub mse: f64,
    /// The AN gain a^H W_e a.
    pub sensing_gain: f64,
}

impl Verification {
    /// Every constraint holds.
    pub fn ok(&self) -> bool {
        self.power_ok && self.users.iter().all(|u| u.sinr_ok && u.leakage_ok)
    }

    /// Human-readable list of the violated constraints.
    pub fn violations(&self) -> Vec<String> {
        let mut v = Vec::new();
        if !self.power_ok {
            v.push(format!("C1: power {:.9} W", self.power));
        }
        for u in &self.users {
            if !u.sinr_ok {
                v.push(format!("C2: user {} rate {:.6}", u.user, u.rate));
            }
            if !u.leakage_ok {
                v.push(format!(
                    "C3: user {} worst-case leakage {:.6}",
                    u.user, u.worst_leakage_rate
                ));
            }
        }
        v
    }
}

/// w w^H.
pub fn outer(w: &Steering<f64>) -> Covariance {
    w * w.adjoint()
}

/// Verifies beamforming vectors (the transmitted allocation).
pub fn verify(problem: &SlotProblem<f64>, pre: &Precoders<f64>, tol: f64) -> Verification {
    let w: [Covariance; K_MAX] = std::array::from_fn(|k| outer(&pre.w[k]));
    verify_covariances(problem, &pre.served, &w, &outer(&pre.w_e), tol)
}

/// Verifies covariance matrices W_k, W_e (e.g. an SDP solution before rank-one extraction).
pub fn verify_covariances(
    problem: &SlotProblem<f64>,
    served: &[bool; K_MAX],
    w: &[Covariance; K_MAX],
    w_e: &Covariance,
    tol: f64,
) -> Verification {
    check(problem, served, w, w_e, tol, true)
}

/// Whether beamforming vectors pass every check: the verdict of [`verify`] without the
/// reported worst-case leakage rates (each a bisection over the level, ~40 trust-region
/// solves), for searches that try many candidates.
pub fn holds(problem: &SlotProblem<f64>, pre: &Precoders<f64>, tol: f64) -> bool {
    let w: [Covariance; K_MAX] = std::array::from_fn(|k| outer(&pre.w[k]));
    covariances_hold(problem, &pre.served, &w, &outer(&pre.w_e), tol)
}

/// [`holds`] for covariance matrices.
pub fn covariances_hold(
    problem: &SlotProblem<f64>,
    served: &[bool; K_MAX],
    w: &[Covariance; K_MAX],
    w_e: &Covariance,
    tol: f64,
) -> bool {
    check(problem, served, w, w_e, tol, false).ok()
}

/// The checks; `rates`: also the worst-case leakage rates (else NaN).
fn check(
    problem: &SlotProblem<f64>,
    served: &[bool; K_MAX],
    w: &[Covariance; K_MAX],
    w_e: &Covariance,
    tol: f64,
    rates: bool,
) -> Verification {
    let p = &problem.params;
    let quad = |m: &Covariance, h: &Steering<f64>| (h.adjoint() * m * h)[(0, 0)].re;
    let mut power = w_e.trace().re;
    for (s, wk) in served.iter().zip(w.iter()) {
        if *s {
            power += wk.trace().re;
        }
    }
    let big_gamma = sinr_target(p);
    let gamma = leakage_target(p);
    let hn = problem.h_be.norm();
    let e = problem.h_be / Complex::new(hn, 0.0);
    let sigma = problem.sigma_h2.sqrt() / hn;
    // The worst case of a form over the problem's uncertainty, around the unit centre: the
    // ball's (exact), or the set's (`crate::reference::ellipsoid`; exact without its residual).
    let set = problem.set.map(|s| s.scaled(1.0 / hn));
    let worst = |a: &Covariance| match &set {
        Some(set) => worst_case_over_set(a, &e, set),
        None => worst_case_quadratic(a, &e, sigma).upper,
    };
    let mut users = Vec::new();
    for k in 0..p.users.min(K_MAX) {
        if !served[k] {
            continue;
        }
        let h = &problem.h[k];
        let mut interference = quad(w_e, h) + p.noise_user;
        for j in 0..p.users.min(K_MAX) {
            if served[j] && j != k {
                interference += quad(&w[j], h);
            }
        }
        let sinr = quad(&w[k], h) / interference;
        // Exact C3 at gamma (1 + tol), in units normalised by |h^_be|^2.
        let g = gamma * (1.0 + tol);
        let a = w[k] - w_e * Complex::new(g, 0.0);
        let limit = g * p.noise_eve / (M_E as f64 * hn * hn);
        let leak = if rates {
            leakage_sinr_by(&worst, &w[k], w_e, p.noise_eve / (hn * hn))
        } else {
            f64::NAN
        };
        users.push(UserCheck {
            user: k,
            sinr,
            rate: (1.0 + sinr).log2(),
            sinr_ok: sinr >= big_gamma * (1.0 - tol),
            worst_leakage_rate: (1.0 + leak).log2(),
            leakage_ok: worst(&a) <= limit,
        });
    }
    let sensing_gain = quad(w_e, &problem.a_e);
    let mse = problem
        .info
        .mse(sensing_gain.max(0.0))
        .unwrap_or(f64::INFINITY);
    Verification {
        power,
        power_ok: power <= p.p_max * (1.0 + tol),
        users,
        mse,
        sensing_gain,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_vec(rng: &mut ChaCha8Rng, s: f64) -> Steering<f64> {
        Steering::from_fn(|_, _| {
            Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * s
        })
    }

    /// Projected gradient ascent on the ball from many starts: a lower bound found independently.
    fn ascent(a: &Covariance, h: &Steering<f64>, sigma: f64, rng: &mut ChaCha8Rng) -> f64 {
        let f = |x: &Steering<f64>| (x.adjoint() * a * x)[(0, 0)].re;
        let norm_a = a.norm();
        let mut best = f(h);
        for _ in 0..40 {
            let mut d = random_vec(rng, 1.0);
            d *= Complex::new(sigma / d.norm(), 0.0);
            for _ in 0..400 {
                let grad = a * (h + d) * Complex::new(2.0, 0.0);
                d += grad * Complex::new(0.1 / norm_a, 0.0);
                let n = d.norm();
                if n > sigma {
                    d *= Complex::new(sigma / n, 0.0);
                }
            }
            best = best.max(f(&(h + d)));
        }
        best
    }

    #[test]
    fn trust_region_bounds_agree_and_beat_sampling() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        for case in 0..60 {
            let h = random_vec(&mut rng, 1.0);
            let sigma = [0.05, 0.5, 2.0, 6.0][case % 4];
            let a = match case % 3 {
                // Rank-2 leakage matrix w w^H - gamma v v^H.
                0 => {
                    let w = random_vec(&mut rng, 0.05);
                    let v = random_vec(&mut rng, 0.3);
                    outer(&w) - outer(&v) * Complex::new(0.0069, 0.0)
                }
                // Negative semidefinite (interior case possible).
                1 => {
                    let v = random_vec(&mut rng, 0.3);
                    let u = random_vec(&mut rng, 0.2);
                    -(outer(&v) + outer(&u))
                }
                // Full-rank indefinite.
                _ => {
                    let m = Covariance::from_fn(|_, _| {
                        Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0))
                    });
                    m + m.adjoint()
                }
            };
            let wc = worst_case_quadratic(&a, &h, sigma);
            let scale = a.norm() * (h.norm() + sigma).powi(2);
            assert!(wc.d.norm() <= sigma * (1.0 + 1e-9));
            assert!(
                wc.upper - wc.lower <= 1e-9 * scale,
                "case {case}: gap {} (scale {scale})",
                wc.upper - wc.lower
            );
            let found = ascent(&a, &h, sigma, &mut rng);
            assert!(
                found <= wc.upper + 1e-9 * scale,
                "case {case}: ascent {found} > {}",
                wc.upper
            );
            assert!(
                found >= wc.lower - 1e-3 * scale,
                "case {case}: ascent {found} << {}",
                wc.lower
            );
            // Random points of the ball never exceed the bound.
            for _ in 0..2000 {
                let mut d = random_vec(&mut rng, 1.0);
                d *= Complex::new(sigma * rng.gen_range(0.0f64..1.0).sqrt() / d.norm(), 0.0);
                let x = h + d;
                assert!((x.adjoint() * a * x)[(0, 0)].re <= wc.upper + 1e-9 * scale);
            }
        }
    }

    #[test]
    fn hard_and_interior_cases() {
        // Hard case: h orthogonal to the top eigenvector.
        let mut a = Covariance::zeros();
        a[(0, 0)] = Complex::new(2.0, 0.0);
        a[(1, 1)] = Complex::new(-1.0, 0.0);
        let mut h = Steering::zeros();
        h[1] = Complex::new(1.0, 0.0);
        let wc = worst_case_quadratic(&a, &h, 0.5);
        // max over d: d = (t, s) with t^2 + s^2 <= 0.25: 2 t^2 - (1 + s)^2, best s = -0.5? No:
        // f = 2 t^2 - (1 + s)^2 with t^2 = 0.25 - s^2 -> 0.5 - 2 s^2 - (1 + s)^2, max at s = -1/3.
        let s = -1.0 / 3.0;
        let expect = 0.5 - 2.0 * s * s - (1.0f64 + s).powi(2);
        assert!((wc.upper - expect).abs() < 1e-9, "{} vs {expect}", wc.upper);
        assert!((wc.lower - expect).abs() < 1e-9, "{} vs {expect}", wc.lower);
        // Interior case: A <= 0 and h within sigma of A's null space: maximum 0.
        let mut a = Covariance::zeros();
        a[(0, 0)] = Complex::new(-1.0, 0.0);
        let mut h = Steering::zeros();
        h[0] = Complex::new(0.3, 0.0);
        h[2] = Complex::new(1.0, 0.0);
        let wc = worst_case_quadratic(&a, &h, 0.5);
        assert!(wc.upper.abs() < 1e-12 && wc.lower.abs() < 1e-12, "{wc:?}");
        // ... and beyond reach: maximum -(0.3 - 0.2)^2.
        let wc = worst_case_quadratic(&a, &h, 0.2);
        assert!(
            (wc.upper + 0.01).abs() < 1e-9 && (wc.lower + 0.01).abs() < 1e-9,
            "{wc:?}"
        );
    }

    #[test]
    fn worst_leakage_sinr_matches_direct_maximisation() {
        // One-dimensional check: h, w, v all along e_0 -> the worst case is at |x| = |h| + sigma
        // (the ratio increases with |x|).
        let mut h = Steering::zeros();
        h[0] = Complex::new(1.0, 0.0);
        let mut w = Steering::zeros();
        w[0] = Complex::new(0.01, 0.0);
        let mut v = Steering::zeros();
        v[0] = Complex::new(0.5, 0.0);
        let noise = 1e-3;
        let s = worst_leakage_sinr(&h, 0.2, &outer(&w), &outer(&v), noise);
        let x2 = 1.2f64 * 1.2;
        let me = M_E as f64;
        let expect = me * 1e-4 * x2 / (me * 0.25 * x2 + noise);
        assert!((s / expect - 1.0).abs() < 1e-9, "{s} vs {expect}");
    }
}
