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
//! valid design wins and the search stops there.
//!
//! **Precoder for one schedule** (a design that the exact verifier must never reject):
//! * user beams zero-force the other served users: w_k ∝ column k of U (U^H U)^{-1}, U the unit
//!   user directions. A user whose robust leakage fails is switched to the beam that also nulls
//!   the predicted wiretap direction h^_be (column k of [U, e] ([U, e]^H [U, e])^{-1});
//! * minimum power for SINR = Gamma (1 + margin): |w_k|^2 = Gamma sigma_k^2 |c_k|^2 / |h_k|^2,
//!   refined against the actual residual interference;
//! * the AN beam lies in the null space of the served users, aimed at the predicted E-UAV:
//!   w_e ∝ (I - P_U) a, with all the remaining power (the AN never hurts the users, and more AN is
//!   both more jamming margin and more sensing gain);
//! * C3 is checked exactly, not by a triangle inequality: for A = w_k w_k^H - gamma w_e w_e^H
//!   (rank 2) the worst case max_{|d| <= sigma} (h + d)^H A (h + d) has the dual bound
//!   phi(mu) = mu sigma^2 + sum_i |zeta_i|^2 lambda_i mu / (mu - lambda_i), mu >= max(lambda_1, 0)
//!   (S-lemma, exact for one ball), with lambda_i, zeta_i the eigenvalues of A and the coordinates
//!   of h along its eigenvectors; [`worst_case_leakage`] minimises phi by bisection. Any mu gives a
//!   valid upper bound, so the check is a certificate.
//!
//! All checks carry safety margins (see the constants) so that an `f32` design passes the `f64`
//! verifier. Cost per schedule: two Cholesky factorisations of an 11 x 11 complex Gram matrix,
//! K~^2 16-element dot products and K~ scalar bisections; at most K + 1 schedules.

use crate::array::Steering;
use crate::channel::Precoders;
use crate::params::{Params, M_E};
use crate::tracking::PosteriorInformation;
use crate::{finite, Error, Real, K_MAX};
use nalgebra::{Complex, SMatrix};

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
/// Refinement passes of the user powers against the residual interference.
const REFINE_PASSES: usize = 3;
/// Bisection steps of the leakage certificate (geometric, over 9 decades).
const BISECTION_STEPS: usize = 36;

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
            for x in v.as_slice() {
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
        for x in self
            .info
            .prior
            .as_slice()
            .iter()
            .chain(self.info.per_gain.as_slice())
        {
            finite(*x, "posterior information")?;
        }
        self.info.mse(T::zero())?;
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
/// found by geometric bisection on mu - max(lambda_1, 0).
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
    let b1 = dotc(&q1, v);
    let r = v - q1 * b1;
    let b2 = r.norm();
    let eta1 = dotc(&q1, h);
    let has_q2 = b2 > T::lit(1e-12) * v2.sqrt();
    let (b2, eta2) = if has_q2 {
        (b2, dotc(&r.unscale(b2), h))
    } else {
        (zero, Complex::new(zero, zero))
    };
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
    let mut hi = t_hi * T::lit(1.000_001);
    let mut lo = t_hi * T::lit(1e-9);
    if slope(mu_lo + lo) >= zero {
        return LeakageBound {
            value: phi(mu_lo + lo),
            scale,
        };
    }
    for _ in 0..BISECTION_STEPS {
        let mid = (lo * hi).sqrt();
        if slope(mu_lo + mid) >= zero {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let value = phi(mu_lo + lo).min(phi(mu_lo + hi));
    LeakageBound { value, scale }
}

/// Schedule-independent quantities, normalised for `f32`: unit user directions, user gains
/// |h_k|^2 / sigma_k^2, the unit wiretap direction and the normalised uncertainty and limit.
struct Prepared<T: Real> {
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

fn prepare<T: Real>(p: &SlotProblem<T>) -> Prepared<T> {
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
    Prepared {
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
    }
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
            g[(i, j)] = if i == j { one } else { dotc(vi, vj) };
        }
        for (c, x) in vi.as_slice().iter().enumerate() {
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

/// x^H y over the storage slices (nalgebra's generic iterators cost ~20x more on the M4F).
#[inline]
fn dotc<T: Real>(x: &Steering<T>, y: &Steering<T>) -> Complex<T> {
    let (mut re, mut im) = (T::zero(), T::zero());
    for (a, b) in x.as_slice().iter().zip(y.as_slice()) {
        re += a.re * b.re + a.im * b.im;
        im += a.re * b.im - a.im * b.re;
    }
    Complex::new(re, im)
}

/// Column i of the ZF solution as a vector c_i.
fn column<T: Real>(
    x: &SMatrix<Complex<T>, GRAM, { crate::params::M_TX }>,
    i: usize,
) -> Steering<T> {
    // Column-major storage: element (i, k) at i + GRAM k.
    let i = i.min(GRAM - 1);
    let mut c = Steering::zeros();
    for (ck, x) in c
        .as_mut_slice()
        .iter_mut()
        .zip(x.as_slice().iter().skip(i).step_by(GRAM))
    {
        *ck = x.conj();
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
    let mut interference = dotc(u, w_e).norm_sqr();
    for (j, b) in beams.iter().enumerate().take(k) {
        if j != i {
            interference += dotc(u, b).norm_sqr();
        }
    }
    g * dotc(&beams[i], u).norm_sqr() / (T::one() + g * interference)
}

/// The design for the schedule of the first `k` users in correlation order, or `None` if this
/// design finds no allocation that passes its own (conservative) checks.
fn design<T: Real>(problem: &SlotProblem<T>, pre: &Prepared<T>, k: usize) -> Option<Design<T>> {
    let zero = T::zero();
    let a = &problem.a_e;
    let mut precoders = Precoders::jam_only(a, pre.power);
    if k == 0 {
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
    vecs[k.min(GRAM - 1)] = pre.e;
    let zf_null = zero_forcing(&vecs, k + 1);

    // AN direction: a projected onto the null space of the served users.
    let mut v = *a;
    for (i, u) in vecs.iter().enumerate().take(k) {
        v -= column(&zf_users, i) * dotc(u, a);
    }
    let vn2 = v.norm_squared();
    if !(vn2 > T::lit(1e-6) * a.norm_squared()) {
        return None;
    }
    let v_unit = v.unscale(vn2.sqrt());

    let mut null = [false; K_MAX];
    let mut beams = [Steering::<T>::zeros(); K_MAX];
    for _round in 0..=k {
        // Unit beams and their minimum powers (|u_i^H c_i| = 1 by construction).
        let mut user_power = zero;
        for (i, (b, nl)) in beams.iter_mut().zip(null.iter()).enumerate().take(k) {
            let c = match (nl, &zf_null) {
                (true, Some(z)) => column(z, i),
                _ => column(&zf_users, i),
            };
            let cn2 = c.norm_squared();
            let q = pre.sinr_design * cn2 / pre.gain[pre.order[i]];
            *b = c * Complex::new((q / cn2).sqrt(), zero);
            user_power += q;
        }
        let mut p_e = pre.power - user_power;
        if !(p_e > zero) {
            return None;
        }
        let mut w_e = v_unit * Complex::new(p_e.sqrt(), zero);
        // Refine the powers against the residual interference (ZF is exact only in exact
        // arithmetic), keeping the total at the budget.
        for _ in 0..REFINE_PASSES {
            let mut scale = [T::one(); K_MAX];
            for (i, s) in scale.iter_mut().enumerate().take(k) {
                let sinr = sinr_of(pre, k, i, &beams, &w_e);
                if !(sinr > zero) {
                    return None;
                }
                *s = (pre.sinr_design / sinr).max(T::one());
            }
            user_power = zero;
            for (b, s) in beams.iter_mut().zip(scale.iter()).take(k) {
                *b *= Complex::new(s.sqrt(), zero);
                user_power += b.norm_squared();
            }
            p_e = pre.power - user_power;
            if !(p_e > zero) {
                return None;
            }
            w_e = v_unit * Complex::new(p_e.sqrt(), zero);
        }
        for i in 0..k {
            if !(sinr_of(pre, k, i, &beams, &w_e) >= pre.sinr_check) {
                return None;
            }
        }
        // Robust leakage (C3), certified per user.
        let mut failed = false;
        let mut switched = false;
        for (b, nl) in beams.iter().zip(null.iter_mut()).take(k) {
            let bound = worst_case_leakage(&pre.e, pre.sigma, b, &w_e, pre.gamma_core);
            let ok = bound.value + T::lit(LEAKAGE_ROUNDING) * bound.scale <= pre.leak_limit;
            if !ok {
                failed = true;
                if !*nl && zf_null.is_some() {
                    *nl = true;
                    switched = true;
                }
            }
        }
        if !failed {
            for (i, b) in beams.iter().enumerate().take(k) {
                let user = pre.order[i];
                if let (Some(s), Some(w)) =
                    (precoders.served.get_mut(user), precoders.w.get_mut(user))
                {
                    *s = true;
                    *w = *b;
                }
            }
            precoders.w_e = w_e;
            let g = a.dotc(&w_e).norm_sqr();
            return Some(Design {
                precoders,
                sensing_gain: g,
            });
        }
        if !switched {
            return None;
        }
    }
    None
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
    let pre = prepare(problem);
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
    let mse = problem.info.mse(d.sensing_gain)?;
    Ok(Some(Allocation {
        precoders: d.precoders,
        served: k,
        objective: objective(&problem.params, k, mse),
        mse,
        sensing_gain: d.sensing_gain,
        order: pre.order,
    }))
}

/// The on-board allocation of one slot: the candidate schedules K~ = K, K-1, ..., 0 of the
/// correlation-sorted users, each with the robust zero-forcing design of this module; the
/// argmax of Obj(K~) (with omega = 0 the first valid K~ from the top). K~ = 0 (all power as AN)
/// is always valid, so an allocation always exists for valid inputs.
pub fn allocate<T: Real>(problem: &SlotProblem<T>) -> Result<Allocation<T>, Error> {
    problem.validate()?;
    let pre = prepare(problem);
    let mut best: Option<Allocation<T>> = None;
    for k in (0..=problem.params.users.min(K_MAX)).rev() {
        if let Some(a) = finish(problem, &pre, k)? {
            let better = best.is_none_or(|b| a.objective > b.objective);
            if better {
                best = Some(a);
            }
            if problem.params.omega <= T::zero() {
                break;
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
    fn correlation_order_is_ascending() {
        let p = problem(4, 0.05);
        let o = p.correlation_order();
        for w in o.windows(2) {
            assert!(correlation(&p.h[w[0]], &p.h_be) <= correlation(&p.h[w[1]], &p.h_be));
        }
    }
}
