//! Robust resource allocation on board (Section III-C): channel-correlation scheduling and a
//! closed-form robust precoder, fixed-size, no SDP.
//!
//! **The problem** (eq. ProblemFormulation): choose the served set u_k, the user beams w_k and the
//! AN beam w_e to maximise
//!
//! Obj = 1/(1+omega) sum_k u_k / K - omega/(1+omega) Tr C_e[n] / MSE_max
//!
//! subject to C1 (sum_k u_k |w_k|^2 + |w_e|^2 <= p_max), C2 (SINR_k >= Gamma = 2^R_min - 1 for
//! served users, eq. DownlinkRate) and C3 (the leakage SINR of eq. EavesdroppingUAVRate stays
//! below gamma = 2^R_leak - 1 for every wiretap channel h = h^_be + dh, |dh| <= sigma_h). The
//! tracking MSE is Tr C_e[n](g) with C_e^{-1}[n] = C_e^{-1}[n|n-1] + g kappa G^T D G
//! (eq. CovPosteriorMSEInverse), g = |a^H w_e|^2 the AN gain toward the predicted E-UAV
//! ([`PosteriorInformation`]). Since the MSE falls as g grows, for a fixed schedule the problem is
//! "maximise g".
//!
//! **Scheduling** (channel correlation-based user scheduling): users sorted by ascending
//! rho_k = |h_k^H h^_be| / (|h_k| |h^_be|); candidate schedules are the first K~ = 0..K of them and
//! the answer is argmax_K~ Obj(K~). With omega = 0 the objective is K~/K, so the largest K~ with a
//! valid design wins. The search ascends and stops after [`LOOKAHEAD`] schedules in a row without
//! a valid design (the exact problem's feasibility is monotone in K~).
//!
//! **Precoder for one schedule** (a design that the exact verifier must never reject):
//! * the AN beam lies in the null space of the served users, aimed at the predicted E-UAV:
//!   w_e ∝ (I - P_U) a = v, with all the power the users leave (the AN then never hurts the
//!   users, and more AN is both more jamming margin and more sensing gain);
//! * user beam directions, two families: zero forcing among the served users
//!   (w_k ∝ column k of U (U^H U)^{-1}, U the unit user directions), and, if that fails, the
//!   power-minimising beams restricted to the complement of e = h^_be / |h^_be| (uplink-downlink
//!   duality fixed point, [`dual_beams`]);
//! * powers for given directions by [`powers`]: every SINR exactly at Gamma (1 + margin), the AN
//!   filling the budget (the best split for those directions; it accounts exactly for any
//!   residual interference);
//! * robust masking: a user whose leakage fails gets m v^ added to its beam. v^ is orthogonal to
//!   every served channel, so no user's signal or interference changes, only the power; AN along
//!   the beam masks the beam against every perturbation of the wiretap channel (measured: the
//!   worst-case leakage of a failing user fell from 0.0196 to below 0.01 bit/s/Hz).
//!   [`mask`] searches phase and size of m; the powers are re-solved; up to [`MASK_ROUNDS`]
//!   rounds. (The beam that nulls e is on this line: c_null - c_users ∝ v.)
//! * C3 is checked exactly, not by a triangle inequality: for A = w_k w_k^H - gamma w_e w_e^H
//!   (rank 2) the worst case max_{|d| <= sigma} (h + d)^H A (h + d) has the dual bound
//!   phi(mu) = mu sigma^2 + sum_i |zeta_i|^2 lambda_i mu / (mu - lambda_i), mu >= max(lambda_1, 0)
//!   (S-lemma, exact for one ball), with lambda_i, zeta_i the eigenvalues of A and the coordinates
//!   of h along its eigenvectors; [`worst_case_leakage`] minimises phi (Newton on the secular
//!   equation). Any mu gives a valid upper bound, so the check is a certificate.
//!
//! All checks carry safety margins (see the constants) so that an `f32` design passes the `f64`
//! verifier. Cost: per schedule one Cholesky factorisation of an 11 x 11 complex Gram matrix
//! and a 10 x 10 LU per power solve; for a failing schedule up to 2 x [`MASK_ROUNDS`] masking
//! rounds of ~25 scalar leakage bounds per failing user and at most [`DUAL_ITERATIONS`] duality
//! steps. At most K + 1 schedules, of which at most LOOKAHEAD fail.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::array::Steering;
use crate::channel::Precoders;
use crate::params::{Params, M_E};
use crate::tracking::PosteriorInformation;
use crate::{finite, Error, Real, K_MAX};
use nalgebra::{Complex, Matrix6, SMatrix};

/// Size of the fixed Gram matrices: up to K_MAX users plus the wiretap direction.
pub const GRAM: usize = K_MAX + 1;

/// Design SINR target: Gamma (1 + SINR_DESIGN_MARGIN).
pub const SINR_DESIGN_MARGIN: f64 = 2e-3;
/// Accepted SINR: at least Gamma (1 + SINR_CHECK_MARGIN) after refinement.
pub const SINR_CHECK_MARGIN: f64 = 1e-3;
/// Power used: p_max (1 - POWER_MARGIN).
pub const POWER_MARGIN: f64 = 1e-4;
/// Leakage SINR allowed by the core: gamma (1 - LEAKAGE_MARGIN).
pub const LEAKAGE_MARGIN: f64 = 1e-3;
/// Rounding allowance of the leakage certificate, relative to [`LeakageBound::scale`].
pub const LEAKAGE_ROUNDING: f64 = 1e-4;
/// Consecutive schedules without a valid design after which [`allocate`] stops ascending.
pub const LOOKAHEAD: usize = 2;
/// Rounds of masking (and power re-solving) per beam family.
pub const MASK_ROUNDS: usize = 3;
/// Steps of the golden-section search of a user's beam between the two zero-forcing beams.
const GOLDEN_STEPS: usize = 8;
/// Iterations (at most) of the uplink-downlink duality fixed point (power-minimising beams).
pub const DUAL_ITERATIONS: usize = 40;
/// Safeguarded Newton steps of the leakage certificate.
const NEWTON_STEPS: usize = 12;

/// One slot's allocation problem, everything the allocator reads (fixed arrays).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotProblem<T: Real> {
    /// System parameters (p_max, R_min, R_Leakage, noise powers, MSE_max, omega, K = `users`).
    pub params: Params<T>,
    /// User channels h_k[n] (eq. ReceivedSignalModelI_LoS); entries past `params.users` unused.
    pub h: [Steering<T>; K_MAX],
    /// Predicted wiretap channel h^_be[n|n-1] (eq. PredictedChannel).
    pub h_be: Steering<T>,
    /// Bound sigma_h^2 on |dh|^2 of the wiretap prediction error (W / W units of |h|^2).
    pub sigma_h2: T,
    /// Posterior information as a function of the AN gain (eq. CovPosteriorMSEInverse).
    pub info: PosteriorInformation<T>,
    /// Steering vector a toward the predicted E-UAV: the sensing gain is g = |a^H w_e|^2.
    pub a_e: Steering<T>,
}

/// The allocation of one slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation<T: Real> {
    /// Served users (original indices), their beams and the AN beam.
    pub precoders: Precoders<T>,
    /// K~: the number of served users (the first K~ of [`Allocation::order`]).
    pub served: usize,
    /// Obj(K~) of eq. ProblemFormulation.
    pub objective: T,
    /// Predicted tracking MSE Tr C_e[n] at the chosen AN beam.
    pub mse: T,
    /// AN gain g = |a^H w_e|^2 toward the predicted E-UAV.
    pub sensing_gain: T,
    /// Users by ascending correlation with the predicted wiretap channel.
    pub order: [usize; K_MAX],
}

/// SINR target Gamma = 2^R_min - 1 of C2.
pub fn sinr_target<T: Real>(params: &Params<T>) -> T {
    T::lit(2.0).powf(params.r_min) - T::one()
}

/// Leakage SINR limit gamma = 2^R_Leakage - 1 of C3.
pub fn leakage_target<T: Real>(params: &Params<T>) -> T {
    T::lit(2.0).powf(params.r_leak) - T::one()
}

/// Obj(K~) of eq. ProblemFormulation for `served` users and tracking MSE `mse`.
pub fn objective<T: Real>(params: &Params<T>, served: usize, mse: T) -> T {
    let w = params.omega;
    let k = T::lit(params.users.max(1) as f64);
    (T::lit(served as f64) / k - w * mse / params.mse_max) / (T::one() + w)
}

/// Channel correlation rho = |h_k^H h^_be| / (|h_k| |h^_be|) (0 for a zero channel).
pub fn correlation<T: Real>(h_k: &Steering<T>, h_be: &Steering<T>) -> T {
    let n = h_k.norm() * h_be.norm();
    if n > T::zero() {
        h_k.dotc(h_be).norm_sqr().sqrt() / n
    } else {
        T::zero()
    }
}

impl<T: Real> SlotProblem<T> {
    /// Checks the inputs: valid params, finite channels, a non-zero wiretap channel and steering
    /// vector, sigma_h^2 >= 0, a positive definite prior information and finite per-gain
    /// information.
    pub fn validate(&self) -> Result<(), Error> {
        self.params.validate()?;
        let vec_finite = |v: &Steering<T>, what| -> Result<(), Error> {
            for x in v.iter() {
                finite(x.re, what)?;
                finite(x.im, what)?;
            }
            Ok(())
        };
        for h in self.h.iter().take(self.params.users) {
            vec_finite(h, "user channel")?;
        }
        vec_finite(&self.h_be, "predicted wiretap channel")?;
        vec_finite(&self.a_e, "E-UAV steering vector")?;
        if self.h_be.norm_squared() <= T::zero() {
            return Err(Error::InvalidParameter {
                field: "h_be",
                reason: "the predicted wiretap channel must not be zero",
            });
        }
        if self.a_e.norm_squared() <= T::zero() {
            return Err(Error::InvalidParameter {
                field: "a_e",
                reason: "the steering vector must not be zero",
            });
        }
        finite(self.sigma_h2, "sigma_h^2")?;
        if self.sigma_h2 < T::zero() {
            return Err(Error::InvalidParameter {
                field: "sigma_h2",
                reason: "must not be negative",
            });
        }
        for x in self.info.prior.iter().chain(self.info.per_gain.iter()) {
            finite(*x, "posterior information")?;
        }
        MseModel::new(&self.info)?;
        Ok(())
    }

    /// Users 0..K sorted by ascending correlation rho_k (stable); entries past K are the
    /// identity.
    pub fn correlation_order(&self) -> [usize; K_MAX] {
        let k = self.params.users.min(K_MAX);
        let mut order = [0usize; K_MAX];
        let mut rho = [T::zero(); K_MAX];
        for (i, (o, r)) in order.iter_mut().zip(rho.iter_mut()).enumerate() {
            *o = i;
            if let Some(h) = self.h.get(i) {
                *r = correlation(h, &self.h_be);
            }
        }
        // Insertion sort of the first k by rho (K <= 10).
        for i in 1..k {
            let mut j = i;
            while j > 0 {
                let (a, b) = (order[j - 1], order[j]);
                if rho[b] < rho[a] {
                    order.swap(j - 1, j);
                    j -= 1;
                } else {
                    break;
                }
            }
        }
        order
    }
}

/// An upper bound on max over |d| <= sigma of (h + d)^H (w w^H - gamma v v^H) (h + d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeakageBound<T> {
    /// The bound phi(mu) at the mu found (a valid upper bound for any mu; near the minimum).
    pub value: T,
    /// Magnitude of the quadratic over the ball, (|w|^2 + gamma |v|^2)(|h| + sigma)^2: the scale
    /// of rounding errors in `value`.
    pub scale: T,
}

/// The dual (S-lemma) bound of the robust leakage constraint C3 for one user:
/// max_{|d| <= sigma} (h + d)^H A (h + d), A = w w^H - gamma v v^H, with w = w_k, v = w_e.
///
/// A has rank <= 2: in the orthonormal basis q1 = w/|w|, q2 ∝ v - q1 (q1^H v) it is the 2 x 2
/// matrix B = [[|w|^2 - gamma |b1|^2, -gamma b1 b2], [-gamma b2 conj(b1), -gamma b2^2]]
/// (b1 = q1^H v, b2 = |v - q1 b1|), with eigenvalues lambda_1 >= 0 >= lambda_2
/// (lambda_1 lambda_2 = -gamma |w|^2 b2^2). With zeta_i the coordinates of h along the
/// eigenvectors, the bound is phi(mu) = mu sigma^2 + sum_i |zeta_i|^2 lambda_i mu / (mu - lambda_i)
/// for mu > max(lambda_1, 0); its minimum over mu is the exact maximum (trust-region duality).
/// phi'(mu) = sigma^2 - sum_i |zeta_i|^2 lambda_i^2 / (mu - lambda_i)^2 is increasing; its root is
/// found by safeguarded Newton steps on the Moré-Sorensen form of the secular equation.
pub fn worst_case_leakage<T: Real>(
    h: &Steering<T>,
    sigma: T,
    w: &Steering<T>,
    v: &Steering<T>,
    gamma: T,
) -> LeakageBound<T> {
    let zero = T::zero();
    let alpha2 = w.norm_squared();
    let v2 = v.norm_squared();
    let reach = h.norm() + sigma;
    let scale = (alpha2 + gamma * v2) * reach * reach;
    if alpha2 <= zero {
        // A = -gamma v v^H is negative semidefinite: the maximum is at most 0.
        return LeakageBound { value: zero, scale };
    }
    let alpha = alpha2.sqrt();
    let q1 = w.unscale(alpha);
    let b1 = q1.dotc(v);
    let r = v - q1 * b1;
    let b2 = r.norm();
    let eta1 = q1.dotc(h);
    let has_q2 = b2 > T::lit(1e-12) * v2.sqrt();
    let (b2, eta2) = if has_q2 {
        (b2, r.unscale(b2).dotc(h))
    } else {
        (zero, Complex::new(zero, zero))
    };
    trs_bound(alpha2, b1, b2, eta1, eta2, scale, sigma, gamma)
}

/// Inner products that determine the leakage bound of a beam x against the AN beam v and the
/// wiretap direction h: |x|^2, x^H v, x^H h, |v|^2, v^H h, |h|^2.
#[derive(Debug, Clone, Copy)]
struct LeakageGram<T: Real> {
    xx: T,
    xv: Complex<T>,
    xh: Complex<T>,
    vv: T,
    vh: Complex<T>,
    hh: T,
}

/// [`worst_case_leakage`] from inner products only (b2 from |v|^2 - |b1|^2, so less accurate
/// when v is nearly parallel to x): for searches; acceptance uses the vector form.
fn leakage_from_gram<T: Real>(g: &LeakageGram<T>, sigma: T, gamma: T) -> LeakageBound<T> {
    let zero = T::zero();
    let reach = g.hh.sqrt() + sigma;
    let scale = (g.xx + gamma * g.vv) * reach * reach;
    if g.xx <= zero {
        return LeakageBound { value: zero, scale };
    }
    let alpha = g.xx.sqrt();
    let b1 = g.xv.unscale(alpha);
    let eta1 = g.xh.unscale(alpha);
    let b2sq = g.vv - b1.norm_sqr();
    let (b2, eta2) = if b2sq > T::lit(1e-12) * g.vv {
        let b2 = b2sq.sqrt();
        (b2, (g.vh - b1.conj() * eta1).unscale(b2))
    } else {
        (zero, Complex::new(zero, zero))
    };
    trs_bound(g.xx, b1, b2, eta1, eta2, scale, sigma, gamma)
}

/// The trust-region bound from the 2 x 2 reduction (see [`worst_case_leakage`]).
#[allow(clippy::too_many_arguments)]
fn trs_bound<T: Real>(
    alpha2: T,
    b1: Complex<T>,
    b2: T,
    eta1: Complex<T>,
    eta2: Complex<T>,
    scale: T,
    sigma: T,
    gamma: T,
) -> LeakageBound<T> {
    let zero = T::zero();
    let b11 = alpha2 - gamma * b1.norm_sqr();
    let b22 = -gamma * b2 * b2;
    let b12 = b1 * (-gamma * b2);
    let det = -gamma * alpha2 * b2 * b2;
    let half = T::lit(0.5);
    let m = (b11 + b22) * half;
    let dd = (b11 - b22) * half;
    let delta = (dd * dd + b12.norm_sqr()).sqrt();
    let (l1, l2) = if m >= zero {
        let l1 = m + delta;
        (l1, if l1 > zero { det / l1 } else { zero })
    } else {
        let l2 = m - delta;
        (det / l2, l2)
    };
    // Eigenvector of lambda_1: the larger of (b12, l1 - b11) and (l1 - b22, conj(b12)).
    let c = |x: T| Complex::new(x, zero);
    let (x1, x2) = {
        let (a1, a2) = (b12, c(l1 - b11));
        let (c1, c2) = (c(l1 - b22), b12.conj());
        let na = a1.norm_sqr() + a2.norm_sqr();
        let nc = c1.norm_sqr() + c2.norm_sqr();
        let (y1, y2, n) = if na >= nc { (a1, a2, na) } else { (c1, c2, nc) };
        if n > zero {
            let s = n.sqrt();
            (y1.unscale(s), y2.unscale(s))
        } else {
            (c(T::one()), c(zero))
        }
    };
    let zeta1 = x1.conj() * eta1 + x2.conj() * eta2;
    let zeta2 = -x2 * eta1 + x1 * eta2;
    let (p1, p2) = (zeta1.norm_sqr(), zeta2.norm_sqr());
    let s2 = sigma * sigma;
    if s2 <= zero {
        return LeakageBound {
            value: p1 * l1 + p2 * l2,
            scale,
        };
    }
    let term = |p: T, l: T, mu: T| {
        if l == zero {
            zero
        } else {
            p * l * mu / (mu - l)
        }
    };
    let phi = |mu: T| mu * s2 + term(p1, l1, mu) + term(p2, l2, mu);
    let slope = |mu: T| {
        let d1 = if l1 == zero { zero } else { l1 / (mu - l1) };
        let d2 = if l2 == zero { zero } else { l2 / (mu - l2) };
        s2 - p1 * d1 * d1 - p2 * d2 * d2
    };
    let mu_lo = l1.max(zero);
    // Every mu - lambda_i >= t, so slope(mu_lo + t) >= 0 for t >= sqrt(sum p_i lambda_i^2) / sigma.
    let t_hi = (p1 * l1 * l1 + p2 * l2 * l2).sqrt() / sigma;
    if t_hi <= zero {
        return LeakageBound {
            value: phi(mu_lo),
            scale,
        };
    }
    // Root of phi' by safeguarded Newton on the Moré-Sorensen form
    // q(t) = 1/sqrt(S(t)) - 1/sigma, S(t) = sum_i p_i lambda_i^2 / (t + mu_lo - lambda_i)^2:
    // increasing and concave, so Newton from the left climbs monotonically to the root.
    let mut hi = t_hi * T::lit(1.000_001);
    let mut lo = t_hi * T::lit(1e-9);
    if slope(mu_lo + lo) >= zero {
        return LeakageBound {
            value: phi(mu_lo + lo),
            scale,
        };
    }
    let inv_sigma = T::one() / sigma;
    let mut t = lo;
    for _ in 0..NEWTON_STEPS {
        let (mut s_sum, mut s_der) = (zero, zero);
        for (p, l) in [(p1, l1), (p2, l2)] {
            if l != zero {
                let den = t + mu_lo - l;
                let c = p * l * l / (den * den);
                s_sum += c;
                s_der += c / den;
            }
        }
        let root = s_sum.sqrt();
        let q = T::one() / root - inv_sigma;
        if q >= zero {
            hi = hi.min(t);
        } else {
            lo = lo.max(t);
        }
        // q'(t) = S^{-3/2} sum p lambda^2 / (t + c)^3
        let dq = s_der / (s_sum * root);
        let step = if dq > zero { t - q / dq } else { hi };
        t = if step > lo && step < hi {
            step
        } else {
            (lo * hi).sqrt()
        };
        if hi - lo <= T::lit(1e-7) * hi {
            break;
        }
    }
    let value = phi(mu_lo + t).min(phi(mu_lo + hi));
    LeakageBound { value, scale }
}

/// The tracking MSE Tr C_e[n](g) = Tr (J0 + g J1)^{-1} in a form that stays accurate in `f32`
/// (eq. CovPosteriorMSEInverse). J1 = kappa G^T D G has rank <= 4 and entries ~1e8 times J0's,
/// so J0 + g J1 is numerically singular in `f32`. Instead: J1 = F F^T by a pivoted Cholesky
/// factorisation (stopped at the numerical rank), and by Woodbury
/// Tr (J0 + g F F^T)^{-1} = Tr C0 - Tr (F^T C0)^T (I/g + F^T C0 F)^{-1} (F^T C0), C0 = J0^{-1}.
#[derive(Debug, Clone, Copy)]
struct MseModel<T: Real> {
    c0: Matrix6<T>,
    f: Matrix6<T>,
}

impl<T: Real> MseModel<T> {
    fn new(info: &PosteriorInformation<T>) -> Result<Self, Error> {
        let not_pd = Error::NotPositiveDefinite {
            what: "posterior information",
        };
        let half = T::lit(0.5);
        let j0 = (info.prior + info.prior.transpose()) * half;
        let c0 = j0.cholesky().ok_or(not_pd)?.inverse();
        let mut a = (info.per_gain + info.per_gain.transpose()) * half;
        let mut f = Matrix6::zeros();
        let amax = (0..6).fold(T::zero(), |m, i| m.max(a[(i, i)]));
        // Numerical rank: pivots below 64 eps of the largest are rounding noise.
        let tol = amax * T::default_epsilon() * T::lit(64.0);
        for col in 0..6 {
            let mut p = 0;
            for i in 1..6 {
                if a[(i, i)] > a[(p, p)] {
                    p = i;
                }
            }
            let d = a[(p, p)];
            if !(d > tol) {
                break;
            }
            let s = d.sqrt();
            let v = a.column(p).into_owned() / s;
            a -= v * v.transpose();
            f.set_column(col, &v);
        }
        Ok(Self { c0, f })
    }

    fn mse(&self, g: T) -> Result<T, Error> {
        let tr0 = self.c0.trace();
        if !(g > T::zero()) {
            return Ok(tr0);
        }
        let ft_c0 = self.f.transpose() * self.c0;
        let m = Matrix6::identity() / g + ft_c0 * self.f;
        let chol = m.cholesky().ok_or(Error::NotPositiveDefinite {
            what: "posterior information",
        })?;
        let x = chol.solve(&ft_c0);
        Ok(tr0 - ft_c0.component_mul(&x).sum())
    }
}

/// Schedule-independent quantities, normalised for `f32`: unit user directions, user gains
/// |h_k|^2 / sigma_k^2, the unit wiretap direction and the normalised uncertainty and limit.
struct Prepared<T: Real> {
    mse: MseModel<T>,
    order: [usize; K_MAX],
    unit: [Steering<T>; K_MAX],
    gain: [T; K_MAX],
    e: Steering<T>,
    sigma: T,
    leak_limit: T,
    gamma_core: T,
    sinr_design: T,
    sinr_check: T,
    power: T,
}

fn prepare<T: Real>(p: &SlotProblem<T>) -> Result<Prepared<T>, Error> {
    let params = &p.params;
    let mut unit = [Steering::zeros(); K_MAX];
    let mut gain = [T::zero(); K_MAX];
    for ((u, g), h) in unit.iter_mut().zip(gain.iter_mut()).zip(p.h.iter()) {
        let n = h.norm();
        if n > T::zero() {
            *u = h.unscale(n);
            *g = n * n / params.noise_user;
        }
    }
    let hn = p.h_be.norm();
    let gamma = leakage_target(params);
    let gamma_core = gamma * (T::one() - T::lit(LEAKAGE_MARGIN));
    let me = T::lit(M_E as f64);
    let big_gamma = sinr_target(params);
    Ok(Prepared {
        mse: MseModel::new(&p.info)?,
        order: p.correlation_order(),
        unit,
        gain,
        e: p.h_be.unscale(hn),
        sigma: p.sigma_h2.sqrt() / hn,
        leak_limit: gamma_core * params.noise_eve / (me * hn * hn),
        gamma_core,
        sinr_design: big_gamma * (T::one() + T::lit(SINR_DESIGN_MARGIN)),
        sinr_check: big_gamma * (T::one() + T::lit(SINR_CHECK_MARGIN)),
        power: params.p_max * (T::one() - T::lit(POWER_MARGIN)),
    })
}

/// Zero-forcing columns c_i (i < n) for the unit vectors `vecs[0..n]`: vecs_j^H c_i = delta_ij.
/// `None` if the Gram matrix is singular.
fn zero_forcing<T: Real>(
    vecs: &[Steering<T>; GRAM],
    n: usize,
) -> Option<SMatrix<Complex<T>, GRAM, { crate::params::M_TX }>> {
    let one = Complex::new(T::one(), T::zero());
    let mut g = SMatrix::<Complex<T>, GRAM, GRAM>::identity();
    let mut rhs = SMatrix::<Complex<T>, GRAM, { crate::params::M_TX }>::zeros();
    for (i, vi) in vecs.iter().enumerate().take(n) {
        for (j, vj) in vecs.iter().enumerate().take(n) {
            g[(i, j)] = if i == j { one } else { vi.dotc(vj) };
        }
        for (c, x) in vi.iter().enumerate() {
            rhs[(i, c)] = x.conj();
        }
    }
    let chol = g.cholesky()?;
    // Reject near-singular Gram matrices: the ZF beams would be numerically meaningless.
    let l = chol.l_dirty();
    let mut min_diag = T::one();
    for i in 0..n.min(GRAM) {
        min_diag = min_diag.min(l[(i, i)].re);
    }
    if !(min_diag > T::lit(1e-3)) {
        return None;
    }
    // Row i of G^{-1} V^H is c_i^H.
    Some(chol.solve(&rhs))
}

/// Column i of the ZF solution as a vector c_i.
fn column<T: Real>(
    x: &SMatrix<Complex<T>, GRAM, { crate::params::M_TX }>,
    i: usize,
) -> Steering<T> {
    let mut c = Steering::zeros();
    for (k, ck) in c.iter_mut().enumerate() {
        *ck = x[(i.min(GRAM - 1), k)].conj();
    }
    c
}

/// A valid design for one schedule.
struct Design<T: Real> {
    precoders: Precoders<T>,
    sensing_gain: T,
}

/// SINR of served slot `i` (position in the schedule) in noise-normalised units.
fn sinr_of<T: Real>(
    pre: &Prepared<T>,
    k: usize,
    i: usize,
    beams: &[Steering<T>; K_MAX],
    w_e: &Steering<T>,
) -> T {
    let u = &pre.unit[pre.order[i]];
    let g = pre.gain[pre.order[i]];
    let mut interference = u.dotc(w_e).norm_sqr();
    for (j, b) in beams.iter().enumerate().take(k) {
        if j != i {
            interference += u.dotc(b).norm_sqr();
        }
    }
    g * beams[i].dotc(u).norm_sqr() / (T::one() + g * interference)
}

/// Powers for fixed unit directions (`dirs`, `an`): the user powers p(p_e) = p0 + p_e p1 meet
/// every SINR at the design target exactly, (diag(g_k |u_k^H d_k|^2) - Gamma' F) p =
/// Gamma' (1 + p_e g_k |u_k^H a^|^2), and the AN power p_e fills the budget. This is the best
/// split for these directions (more AN is more jamming margin and more sensing gain). Returns
/// the scaled beams and w_e, or `None` if the directions admit no positive powers within the
/// budget.
fn powers<T: Real>(
    pre: &Prepared<T>,
    k: usize,
    dirs: &[Steering<T>; K_MAX],
    an: &Steering<T>,
) -> Option<([Steering<T>; K_MAX], Steering<T>)> {
    let zero = T::zero();
    let g = pre.sinr_design;
    let mut m = SMatrix::<T, K_MAX, K_MAX>::identity();
    let mut r0 = SMatrix::<T, K_MAX, 1>::zeros();
    let mut r1 = SMatrix::<T, K_MAX, 1>::zeros();
    for i in 0..k {
        let u = &pre.unit[pre.order[i]];
        let gi = pre.gain[pre.order[i]];
        for (j, d) in dirs.iter().enumerate().take(k) {
            let c = gi * u.dotc(d).norm_sqr();
            m[(i, j)] = if i == j { c } else { -g * c };
        }
        r0[i] = g;
        r1[i] = g * gi * u.dotc(an).norm_sqr();
    }
    let lu = m.lu();
    let p0 = lu.solve(&r0)?;
    let p1 = lu.solve(&r1)?;
    let (mut s0, mut s1) = (zero, zero);
    for i in 0..k {
        if !(p0[i] > zero && p1[i] >= zero) {
            return None;
        }
        s0 += p0[i];
        s1 += p1[i];
    }
    let p_e = (pre.power - s0) / (T::one() + s1);
    if !(p_e > zero) {
        return None;
    }
    let mut beams = [Steering::zeros(); K_MAX];
    for (i, (b, d)) in beams.iter_mut().zip(dirs.iter()).enumerate().take(k) {
        *b = d * Complex::new((p0[i] + p_e * p1[i]).sqrt(), zero);
    }
    Some((beams, an * Complex::new(p_e.sqrt(), zero)))
}

/// Robust leakage certificate of one user beam against the AN beam (C3).
fn leakage_ok<T: Real>(pre: &Prepared<T>, w: &Steering<T>, w_e: &Steering<T>) -> bool {
    let b = worst_case_leakage(&pre.e, pre.sigma, w, w_e, pre.gamma_core);
    b.value + T::lit(LEAKAGE_ROUNDING) * b.scale <= pre.leak_limit
}

/// Golden-section minimisation of `f` over [lo, hi] (GOLDEN_STEPS evaluations).
fn golden_section<T: Real>(f: impl Fn(T) -> T, lo: T, hi: T) -> T {
    let r = T::lit(0.618_033_988_749_894_8);
    let (mut a, mut b) = (lo, hi);
    let mut x1 = b - r * (b - a);
    let mut x2 = a + r * (b - a);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..GOLDEN_STEPS {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - r * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + r * (b - a);
            f2 = f(x2);
        }
    }
    if f1 <= f2 {
        x1
    } else {
        x2
    }
}

/// Unit vector of `v` (zero stays zero).
fn unit<T: Real>(v: &Steering<T>) -> Steering<T> {
    let n = v.norm();
    if n > T::zero() {
        v.unscale(n)
    } else {
        *v
    }
}

/// Power-minimising beams within the orthogonal complement of the wiretap direction e:
/// the uplink-downlink duality fixed point lambda_k = 1 / ((1 + 1/Gamma') h'_k^H (I + sum_j
/// lambda_j h'_j h'_j^H)^{-1} h'_k) for the projected, noise-normalised channels
/// h'_k = (I - e e^H) h_k / sigma_k (a user's SINR only sees h'_k for beams orthogonal to e),
/// evaluated in the Gram domain: with B = Lambda^{1/2} G', M = I + B Lambda^{1/2},
/// h'_k^H (I + H' Lambda H'^H)^{-1} h'_k = G'_kk - (B^H M^{-1} B)_kk, and the beams
/// d_k ∝ H' Lambda^{1/2} M^{-1} e_k. `None` if the SINR-only power already exceeds the budget.
fn dual_beams<T: Real>(pre: &Prepared<T>, k: usize) -> Option<[Steering<T>; K_MAX]> {
    let zero = T::zero();
    let one = Complex::new(T::one(), zero);
    let mut hp = [Steering::<T>::zeros(); K_MAX];
    for (i, h) in hp.iter_mut().enumerate().take(k) {
        let u = &pre.unit[pre.order[i]];
        let p = u - pre.e * pre.e.dotc(u);
        *h = p * Complex::new(pre.gain[pre.order[i]].sqrt(), zero);
    }
    let mut gram = SMatrix::<Complex<T>, K_MAX, K_MAX>::identity();
    for i in 0..k {
        for j in 0..k {
            gram[(i, j)] = hp[i].dotc(&hp[j]);
        }
    }
    let factor = T::one() + T::one() / pre.sinr_design;
    let mut lambda = [zero; K_MAX];
    let mut last = None;
    for _ in 0..DUAL_ITERATIONS {
        let mut sq = [zero; K_MAX];
        for (s, l) in sq.iter_mut().zip(lambda.iter()) {
            *s = l.sqrt();
        }
        let mut b = SMatrix::<Complex<T>, K_MAX, K_MAX>::zeros();
        let mut m = SMatrix::<Complex<T>, K_MAX, K_MAX>::identity();
        for i in 0..k {
            for j in 0..k {
                b[(i, j)] = gram[(i, j)] * Complex::new(sq[i], zero);
            }
        }
        for i in 0..k {
            for j in 0..k {
                m[(i, j)] = b[(i, j)] * Complex::new(sq[j], zero)
                    + if i == j {
                        one
                    } else {
                        Complex::new(zero, zero)
                    };
            }
        }
        let chol = m.cholesky()?;
        let x = chol.solve(&b);
        let mut total = zero;
        let mut change = zero;
        for i in 0..k {
            let mut q = gram[(i, i)].re;
            for j in 0..k {
                q -= (b[(j, i)].conj() * x[(j, i)]).re;
            }
            if !(q > zero) {
                return None;
            }
            let next = T::one() / (factor * q);
            change = change.max((next - lambda[i]).abs() / next);
            lambda[i] = next;
            total += next;
        }
        last = Some(chol);
        if total > pre.power {
            return None;
        }
        if change < T::lit(1e-6) {
            break;
        }
    }
    // M^{-1} at the last iterate (the beams use lambda and M consistently up to the last step).
    let m_inv = last?.inverse();
    let mut dirs = [Steering::<T>::zeros(); K_MAX];
    for (i, d) in dirs.iter_mut().enumerate().take(k) {
        let mut v = Steering::<T>::zeros();
        for (j, h) in hp.iter().enumerate().take(k) {
            v += h * (m_inv[(j, i)] * Complex::new(lambda[j].sqrt(), zero));
        }
        // Keep the beam exactly orthogonal to e (rounding).
        v -= pre.e * pre.e.dotc(&v);
        *d = unit(&v);
    }
    Some(dirs)
}

/// The design for the schedule of the first `k` users in correlation order, or `None` if this
/// design finds no allocation that passes its own (conservative) checks. Tried in order:
/// zero-forcing beams (switching users whose leakage fails to the beam that also nulls e),
/// then power-minimising beams orthogonal to e ([`dual_beams`]).
fn design<T: Real>(problem: &SlotProblem<T>, pre: &Prepared<T>, k: usize) -> Option<Design<T>> {
    let a = &problem.a_e;
    if k == 0 {
        let precoders = Precoders::jam_only(a, pre.power);
        let g = a.dotc(&precoders.w_e).norm_sqr();
        return Some(Design {
            precoders,
            sensing_gain: g,
        });
    }
    let k = k.min(problem.params.users).min(K_MAX);
    let mut vecs = [Steering::zeros(); GRAM];
    for (v, o) in vecs.iter_mut().zip(pre.order.iter()).take(k) {
        *v = pre.unit[*o];
    }
    let zf_users = zero_forcing(&vecs, k)?;
    let an_all = null_an(&vecs, k, &zf_users, a)?;

    let accept = |beams: &[Steering<T>; K_MAX], w_e: &Steering<T>| -> Option<Design<T>> {
        for i in 0..k {
            if !(sinr_of(pre, k, i, beams, w_e) >= pre.sinr_check) {
                return None;
            }
            if !leakage_ok(pre, &beams[i], w_e) {
                return None;
            }
        }
        let mut precoders = Precoders::jam_only(a, T::zero());
        for (i, b) in beams.iter().enumerate().take(k) {
            let user = pre.order[i];
            if let (Some(s), Some(w)) = (precoders.served.get_mut(user), precoders.w.get_mut(user))
            {
                *s = true;
                *w = *b;
            }
        }
        precoders.w_e = *w_e;
        Some(Design {
            precoders,
            sensing_gain: a.dotc(w_e).norm_sqr(),
        })
    };

    // A family of beam directions with the AN direction `an`, then robust masking of the users
    // whose leakage fails: adding m an to a beam (an orthogonal to the served channels) changes
    // no user's signal or interference, and AN along the beam direction masks it against every
    // perturbation of the wiretap channel ([`mask`]); the powers are then re-solved (exactly,
    // including any AN or masking that reaches other users). Err: the users still failing.
    let family =
        |mut dirs: [Steering<T>; K_MAX], an: &Steering<T>| -> Result<Design<T>, [bool; K_MAX]> {
            let mut failing = [false; K_MAX];
            for _round in 0..MASK_ROUNDS {
                let Some((beams, w_e)) = powers(pre, k, &dirs, an) else {
                    return Err(failing);
                };
                if let Some(d) = accept(&beams, &w_e) {
                    return Ok(d);
                }
                let mut moved = false;
                for (i, (d, b)) in dirs.iter_mut().zip(beams.iter()).enumerate().take(k) {
                    failing[i] = !leakage_ok(pre, b, &w_e);
                    if !failing[i] {
                        continue;
                    }
                    if let Some(m) = mask(pre, b, &w_e, an) {
                        *d = unit(&m);
                        moved = true;
                    }
                }
                if !moved {
                    return Err(failing);
                }
            }
            Err(failing)
        };
    let mut zf = [Steering::<T>::zeros(); K_MAX];
    for (i, d) in zf.iter_mut().enumerate().take(k) {
        *d = unit(&column(&zf_users, i));
    }
    // Zero forcing, then power-minimising beams orthogonal to e, each with masking.
    if let Ok(d) = family(zf, &an_all) {
        return Some(d);
    }
    family(dual_beams(pre, k)?, &an_all).ok()
}

/// The AN direction: `a` projected onto the null space of `vecs[0..n]` (with their ZF columns
/// `zf`), normalised; `None` if almost nothing of `a` is left.
fn null_an<T: Real>(
    vecs: &[Steering<T>; GRAM],
    n: usize,
    zf: &SMatrix<Complex<T>, GRAM, { crate::params::M_TX }>,
    a: &Steering<T>,
) -> Option<Steering<T>> {
    let mut v = *a;
    for (i, u) in vecs.iter().enumerate().take(n) {
        v -= column(zf, i) * u.dotc(a);
    }
    if !(v.norm_squared() > T::lit(1e-6) * a.norm_squared()) {
        return None;
    }
    Some(unit(&v))
}

/// Robust masking of one user beam `w` against the AN beam `w_e` (direction `an`): the beam
/// w + s |w| phi an that minimises the leakage bound, over three phases phi (the one that cancels the
/// beam's component along e, and +-90 degrees from it) and s in [0, 1.5 sqrt(gamma |w_e|^2) / |w|]
/// (beyond that the added component alone would leak more than gamma allows): a coarse grid,
/// then golden section. `None` if nothing improves on `w`.
fn mask<T: Real>(
    pre: &Prepared<T>,
    w: &Steering<T>,
    w_e: &Steering<T>,
    an: &Steering<T>,
) -> Option<Steering<T>> {
    let zero = T::zero();
    let wn = w.norm();
    if !(wn > zero) {
        return None;
    }
    // Inner products of the candidates w + c an, from a few dot products.
    let (w_v, an_v) = (w.dotc(w_e), an.dotc(w_e));
    let (w_h, an_h) = (w.dotc(&pre.e), an.dotc(&pre.e));
    let (w_an, an2) = (w.dotc(an), an.norm_squared());
    let (vv, vh, hh) = (w_e.norm_squared(), w_e.dotc(&pre.e), pre.e.norm_squared());
    let ww = w.norm_squared();
    let cost_c = |c: Complex<T>| {
        let g = LeakageGram {
            xx: ww + T::lit(2.0) * (c * w_an).re + c.norm_sqr() * an2,
            xv: w_v + c.conj() * an_v,
            xh: w_h + c.conj() * an_h,
            vv,
            vh,
            hh,
        };
        let b = leakage_from_gram(&g, pre.sigma, pre.gamma_core);
        b.value + T::lit(LEAKAGE_ROUNDING) * b.scale
    };
    let cost = |x: &Steering<T>| {
        let b = worst_case_leakage(&pre.e, pre.sigma, x, w_e, pre.gamma_core);
        b.value + T::lit(LEAKAGE_ROUNDING) * b.scale
    };
    let base = cost(w);
    let ew = pre.e.dotc(w);
    let ea = pre.e.dotc(an);
    let cancel = -(ew * ea.conj());
    let phi0 = if cancel.norm_sqr() > zero {
        cancel.unscale(cancel.norm_sqr().sqrt())
    } else {
        Complex::new(T::one(), zero)
    };
    let s_max = T::lit(1.5) * (pre.gamma_core * w_e.norm_squared()).sqrt() / wn;
    let coef = |phi: Complex<T>, s: T| phi * Complex::new(s * wn, zero);
    let j = Complex::new(zero, T::one());
    let mut best = (base, phi0, zero);
    for phi in [phi0, phi0 * j, -(phi0 * j)] {
        for f in [0.1, 0.25, 0.5, 0.75, 1.0] {
            let s = s_max * T::lit(f);
            let c = cost_c(coef(phi, s));
            if c < best.0 {
                best = (c, phi, s);
            }
        }
    }
    if !(best.0 < base) {
        return None;
    }
    let (_, phi, s0) = best;
    let s = golden_section(
        |x| cost_c(coef(phi, x)),
        s0 * T::lit(0.5),
        (s0 * T::lit(1.5)).min(s_max),
    );
    let pick = if cost_c(coef(phi, s)) < cost_c(coef(phi, s0)) {
        s
    } else {
        s0
    };
    let c = w + an * coef(phi, pick);
    // The accurate bound decides; the search used the inner-product form.
    if cost(&c) < base {
        Some(c)
    } else {
        None
    }
}

/// The design for the schedule of the first `k_tilde` users in correlation order (k_tilde = 0:
/// all power as AN toward the predicted E-UAV), or `None` if the design finds no allocation that
/// passes its checks. The building block of [`allocate`]; the host's reference uses it as a
/// feasibility certificate.
pub fn allocate_schedule<T: Real>(
    problem: &SlotProblem<T>,
    k_tilde: usize,
) -> Result<Option<Allocation<T>>, Error> {
    problem.validate()?;
    let pre = prepare(problem)?;
    finish(problem, &pre, k_tilde)
}

fn finish<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k: usize,
) -> Result<Option<Allocation<T>>, Error> {
    if k > problem.params.users {
        return Ok(None);
    }
    let Some(d) = design(problem, pre, k) else {
        return Ok(None);
    };
    let mse = pre.mse.mse(d.sensing_gain)?;
    Ok(Some(Allocation {
        precoders: d.precoders,
        served: k,
        objective: objective(&problem.params, k, mse),
        mse,
        sensing_gain: d.sensing_gain,
        order: pre.order,
    }))
}

/// The on-board allocation of one slot: the candidate schedules K~ = 0, 1, ..., K of the
/// correlation-sorted users, each with the robust design of this module, and the argmax of
/// Obj(K~). Feasibility is monotone in K~ for the exact problem (dropping a user keeps an
/// allocation feasible) and nearly so for this design, so the search ascends and stops after
/// [`LOOKAHEAD`] consecutive schedules without a valid design: the cost is that of the
/// successful schedules plus at most LOOKAHEAD failing ones (failing designs are the expensive
/// ones). K~ = 0 (all power as AN) is always valid, so an allocation always exists for valid
/// inputs.
pub fn allocate<T: Real>(problem: &SlotProblem<T>) -> Result<Allocation<T>, Error> {
    problem.validate()?;
    let pre = prepare(problem)?;
    let mut best: Option<Allocation<T>> = None;
    let mut misses = 0;
    for k in 0..=problem.params.users.min(K_MAX) {
        match finish(problem, &pre, k)? {
            Some(a) => {
                misses = 0;
                if best.is_none_or(|b| a.objective >= b.objective) {
                    best = Some(a);
                }
            }
            None => {
                misses += 1;
                if misses >= LOOKAHEAD {
                    break;
                }
            }
        }
    }
    best.ok_or(Error::InvalidParameter {
        field: "params",
        reason: "no schedule admits an allocation",
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::{leakage_rate, los, user_rate};
    use nalgebra::{Matrix6, Vector3};
    use rand::{Rng, SeedableRng};

    fn problem(seed: u64, scale: f64) -> SlotProblem<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let params = Params::<f64>::table_i();
        let q_b = Vector3::new(
            rng.gen_range(100.0..400.0),
            rng.gen_range(100.0..400.0),
            rng.gen_range(50.0..100.0),
        );
        let mut h = [Steering::zeros(); K_MAX];
        for hk in h.iter_mut() {
            let q = Vector3::new(rng.gen_range(50.0..450.0), rng.gen_range(50.0..450.0), 0.0);
            *hk = los(params.beta0, &q_b, &q).unwrap();
        }
        let q_e = Vector3::new(
            q_b.x + rng.gen_range(-80.0..80.0),
            q_b.y + rng.gen_range(-80.0..80.0),
            50.0,
        );
        let h_be = los(params.beta0, &q_b, &q_e).unwrap();
        let a_e = crate::array::steering(&(q_e - q_b)).unwrap();
        let prior = Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 0.5, 0.5, 0.5));
        let mut per_gain = Matrix6::zeros();
        for i in 0..3 {
            per_gain[(i, i)] = 100.0;
        }
        SlotProblem {
            params,
            h,
            h_be,
            sigma_h2: scale * h_be.norm_squared(),
            info: PosteriorInformation { prior, per_gain },
            a_e,
        }
    }

    /// Brute force lower bound on the worst case: sampled points of the ball's surface.
    fn sampled_max(
        h: &Steering<f64>,
        sigma: f64,
        w: &Steering<f64>,
        v: &Steering<f64>,
        g: f64,
    ) -> f64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let f = |x: &Steering<f64>| x.dotc(w).norm_sqr() - g * x.dotc(v).norm_sqr();
        let mut best = f(h);
        // Directions concentrated on span{w, v, h} plus noise, where the maximiser lives.
        for _ in 0..20_000 {
            let mut d = Steering::<f64>::zeros();
            for (c, base) in [
                (rng.gen_range(-1.0..1.0), w),
                (rng.gen_range(-1.0..1.0), v),
                (rng.gen_range(-1.0..1.0), h),
            ] {
                let ph = Complex::from_polar(1.0, rng.gen_range(0.0..6.3));
                d += base.unscale(base.norm().max(1e-300)) * ph * Complex::new(c, 0.0);
            }
            let n = d.norm();
            if n > 0.0 {
                let x = h + d * Complex::new(sigma / n, 0.0);
                best = best.max(f(&x));
            }
        }
        best
    }

    #[test]
    fn leakage_bound_is_an_upper_bound_and_tight() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let rv = |rng: &mut rand_chacha::ChaCha8Rng, s: f64| {
            let mut x = Steering::<f64>::zeros();
            for c in x.iter_mut() {
                *c = Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * s;
            }
            x
        };
        for case in 0..30 {
            let h = rv(&mut rng, 1.0);
            let w = rv(&mut rng, 0.05);
            let v = rv(&mut rng, 0.3);
            let sigma = [0.0, 0.1, 1.0, 3.0][case % 4] * h.norm() / 4.0;
            let g = 0.0069;
            let b = worst_case_leakage(&h, sigma, &w, &v, g);
            let s = sampled_max(&h, sigma, &w, &v, g);
            assert!(
                b.value >= s - 1e-12 * b.scale,
                "case {case}: bound {} < sample {}",
                b.value,
                s
            );
            assert!(
                b.value - s <= 1e-2 * b.scale,
                "case {case}: bound {} vs sample {}",
                b.value,
                s
            );
        }
    }

    #[test]
    fn allocation_meets_rates_power_and_never_exceeds_k() {
        for seed in 0..20 {
            let p = problem(seed, 0.05);
            let a = allocate(&p).unwrap();
            assert_eq!(a.served, a.precoders.served_count());
            assert!(a.precoders.power() <= p.params.p_max * (1.0 + 1e-9));
            let gamma = sinr_target(&p.params);
            for k in 0..K_MAX {
                if a.precoders.served[k] {
                    let r = user_rate(&p.h[k], k, &a.precoders, p.params.noise_user);
                    assert!(r >= p.params.r_min, "seed {seed} user {k} rate {r}");
                    let le = leakage_rate(&p.h_be, k, &a.precoders, p.params.noise_eve);
                    assert!(le <= p.params.r_leak, "seed {seed} user {k} leakage {le}");
                    let s =
                        crate::channel::user_sinr(&p.h[k], k, &a.precoders, p.params.noise_user);
                    assert!(s >= gamma);
                }
            }
            assert!((a.sensing_gain - p.a_e.dotc(&a.precoders.w_e).norm_sqr()).abs() < 1e-9);
        }
    }

    #[test]
    fn f32_and_f64_choose_alike() {
        let mut same = 0;
        for seed in 0..20 {
            let p = problem(seed, 0.05);
            let p32 = SlotProblem::<f32> {
                params: p.params.cast(),
                h: p.h
                    .map(|h| h.map(|c| Complex::new(c.re as f32, c.im as f32))),
                h_be: p.h_be.map(|c| Complex::new(c.re as f32, c.im as f32)),
                sigma_h2: p.sigma_h2 as f32,
                info: PosteriorInformation {
                    prior: p.info.prior.cast(),
                    per_gain: p.info.per_gain.cast(),
                },
                a_e: p.a_e.map(|c| Complex::new(c.re as f32, c.im as f32)),
            };
            let a = allocate(&p).unwrap();
            let b = allocate(&p32).unwrap();
            if a.served == b.served {
                same += 1;
                assert!(((b.mse as f64) / a.mse - 1.0).abs() < 1e-3);
            }
        }
        assert!(same >= 18, "{same}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut p = problem(1, 0.05);
        p.sigma_h2 = -1.0;
        assert!(matches!(
            allocate(&p),
            Err(Error::InvalidParameter {
                field: "sigma_h2",
                ..
            })
        ));
        let mut p = problem(1, 0.05);
        p.h[3][2].re = f64::NAN;
        assert!(matches!(allocate(&p), Err(Error::NonFinite { .. })));
        let mut p = problem(1, 0.05);
        p.h_be = Steering::zeros();
        assert!(matches!(
            allocate(&p),
            Err(Error::InvalidParameter { field: "h_be", .. })
        ));
        let mut p = problem(1, 0.05);
        p.info.prior = Matrix6::zeros();
        assert!(matches!(
            allocate(&p),
            Err(Error::NotPositiveDefinite { .. })
        ));
    }

    #[test]
    fn hopeless_uncertainty_serves_nobody_but_jams() {
        // sigma_h >= |h_be|: the ball contains directions the AN cannot cover.
        let p = problem(2, 4.0);
        let a = allocate(&p).unwrap();
        assert_eq!(a.served, 0);
        assert!((a.precoders.power() / p.params.p_max - 1.0).abs() < 1e-3);
        assert!(a.sensing_gain > 15.9 * 0.99);
    }

    #[test]
    fn f32_mse_model_matches_f64_information_form() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..200 {
            // Rank-4 J1 with entries ~1e8, J0 from variances in [0.01, 10].
            let mut g = nalgebra::Matrix4x6::<f64>::zeros();
            for x in g.iter_mut() {
                *x = rng.gen_range(-1.0..1.0);
            }
            let d = nalgebra::Vector4::from_fn(|_, _| rng.gen_range(1.0..50.0));
            let j1 = g.transpose() * nalgebra::Matrix4::from_diagonal(&d) * g * 1e7;
            let var = nalgebra::Vector6::from_fn(|_, _| 10f64.powf(rng.gen_range(-2.0..1.0)));
            let j0 = Matrix6::from_diagonal(&var.map(|v| 1.0 / v));
            let info = PosteriorInformation {
                prior: j0,
                per_gain: j1,
            };
            let info32 = PosteriorInformation {
                prior: j0.map(|x| x as f32),
                per_gain: j1.map(|x| x as f32),
            };
            let m64 = MseModel::new(&info).unwrap();
            let m32 = MseModel::new(&info32).unwrap();
            for gain in [0.0, 1e-3, 1.0, 16.0] {
                // Independent, well-conditioned reference: the Kalman form
                // C = C0 - C0 G^T (G C0 G^T + R)^{-1} G C0, R = diag(1 / (gain 1e7 d)).
                let c0 = Matrix6::from_diagonal(&var);
                let exact = if gain > 0.0 {
                    let r = nalgebra::Matrix4::from_diagonal(&d.map(|x| 1.0 / (gain * 1e7 * x)));
                    let s = g * c0 * g.transpose() + r;
                    let k = c0 * g.transpose() * s.try_inverse().unwrap();
                    (c0 - k * g * c0).trace()
                } else {
                    c0.trace()
                };
                let e64 = m64.mse(gain).unwrap();
                assert!(
                    (e64 / exact - 1.0).abs() < 1e-9,
                    "gain {gain}: {e64} vs {exact}"
                );
                let e32 = m32.mse(gain as f32).unwrap() as f64;
                assert!(
                    (e32 / exact - 1.0).abs() < 1e-3,
                    "gain {gain}: {e32} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn correlation_order_is_ascending() {
        let p = problem(4, 0.05);
        let o = p.correlation_order();
        for w in o.windows(2) {
            assert!(correlation(&p.h[w[0]], &p.h_be) <= correlation(&p.h[w[1]], &p.h_be));
        }
    }
}
