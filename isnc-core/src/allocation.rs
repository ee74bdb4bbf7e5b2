//! Robust resource allocation on board (Section III-C): channel-correlation scheduling and a
//! closed-form robust zero-forcing precoder with masking, fixed-size, no SDP.
//!
//! **The problem** (eq. ProblemFormulation): choose the served set u_k, the user beams w_k and the
//! AN beam w_e to maximise
//!
//! Obj = 1/(1+omega) sum_k u_k / K - omega/(1+omega) Tr C_e\[n\] / MSE_max
//!
//! subject to C1 (sum_k u_k |w_k|^2 + |w_e|^2 <= p_max), C2 (SINR_k >= Gamma = 2^R_min - 1 for
//! served users, eq. DownlinkRate) and C3 (the leakage SINR of eq. EavesdroppingUAVRate stays
//! below gamma = 2^R_leak - 1 for every wiretap channel h = h^_be + dh, |dh| <= sigma_h). The
//! tracking MSE is Tr C_e\[n\](g) with C_e^{-1}\[n\] = C_e^{-1}\[n|n-1\] + g kappa G^T D G
//! (eq. CovPosteriorMSEInverse), g = |a^H w_e|^2 the AN gain toward the predicted E-UAV
//! ([`PosteriorInformation`]). Since the MSE falls as g grows, for a fixed schedule the problem is
//! "maximise g".
//!
//! **Scheduling** (channel correlation-based user scheduling): users sorted by ascending
//! rho_k = |h_k^H h^_be| / (|h_k| |h^_be|); candidate schedules are the first K~ = 0..K of them and
//! the answer is argmax_K~ Obj(K~). With omega = 0 the objective is K~/K, so the largest K~ with a
//! valid design wins: [`allocate`] bisects over the power-feasible schedules (the exact
//! problem's feasibility is monotone in K~).
//!
//! **Precoder for one schedule** (a design that the exact verifier must never reject):
//! * zero forcing among the served users: w_k ∝ c_k, column k of U (U^H U)^{-1} (U the unit
//!   user directions), so no served user hears another;
//! * the AN beam lies in the null space of the served users, aimed at the predicted E-UAV:
//!   w_e ∝ (I - P_U) a = v (the AN never hurts the users, and more AN is both more jamming margin
//!   and more sensing gain);
//! * powers: every SINR exactly at Gamma (1 + margin), p_k = Gamma' |c_k|^2 / g_k, the AN
//!   filling the budget;
//! * robust masking: a user whose leakage fails gets m v^ added to its beam. v^ is orthogonal to
//!   every served channel, so no user's signal or interference changes, only the power; AN along
//!   the beam masks the beam against every perturbation of the wiretap channel (measured: the
//!   worst-case leakage of a failing user fell from 0.0196 to below 0.01 bit/s/Hz). Up to
//!   [`MASK_ROUNDS`] rounds, the mask's size found by golden section along the phase that
//!   cancels the beam's component along the predicted wiretap channel;
//! * C3 is checked exactly, not by a triangle inequality: for A = w_k w_k^H - gamma w_e w_e^H
//!   (rank 2) the worst case max_{|d| <= sigma} (h + d)^H A (h + d) has the dual bound
//!   phi(mu) = mu sigma^2 + sum_i |zeta_i|^2 lambda_i mu / (mu - lambda_i), mu >= max(lambda_1, 0)
//!   (S-lemma, exact for one ball), with lambda_i, zeta_i the eigenvalues of A and the coordinates
//!   of h along its eigenvectors; [`worst_case_leakage`] minimises phi (Newton on the secular
//!   equation). Any mu gives a valid upper bound, so the check is a certificate.
//!
//! **Everything in the Gram domain.** Every schedule is a prefix of the correlation order, so one
//! Cholesky factorisation G = U^H U = L L^H of all K users serves every schedule (its leading
//! blocks), and with M = L^{-1} the zero-forcing norms, the AN's null-space projection and the
//! coordinates of the wiretap direction are partial sums over M (see `Factor`). In the basis
//! (c_k / |c_k|, v^) the beam, the AN and the wiretap direction are 2-vectors, so the schedule
//! search, the powers and every leakage certificate of the masking cost O(K~^2) scalars, not
//! vectors. Only the chosen schedule's beams are built as vectors, and checked as vectors (SINR
//! with all interference, and the leakage certificate): rounding that fails them sends the
//! search to a smaller schedule.
//!
//! All checks carry safety margins (see the constants) so that an `f32` design passes the `f64`
//! verifier. Cost per slot: 3 K + K (K - 1) / 2 vector dot products, one K x K Cholesky
//! factorisation and its inverse; at most ceil(log2 (K + 1)) schedule designs, each with at most
//! K leakage certificates per masking round plus [`GOLDEN_STEPS`] + 2 per masked user; the
//! chosen schedule's K~^2 beam combinations and K~ (K~ + 1) dot products to verify them.
//! Measured on the Cortex-M4F: see the README's firmware section.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The triangular factorisations read most clearly with row and column indices.
#![allow(clippy::needless_range_loop)]

use crate::array::Steering;
use crate::channel::Precoders;
use crate::params::{Params, M_E};
use crate::tracking::PosteriorInformation;
use crate::{finite, Error, Real, K_MAX};
use nalgebra::Complex;

/// Size of the fixed Gram matrices: up to K_MAX users plus the wiretap direction.
pub const GRAM: usize = K_MAX + 1;

/// Design SINR target: Gamma (1 + SINR_DESIGN_MARGIN).
pub const SINR_DESIGN_MARGIN: f64 = 2e-3;
/// Accepted SINR: at least Gamma (1 + SINR_CHECK_MARGIN) on the built beams, interference included.
pub const SINR_CHECK_MARGIN: f64 = 1e-3;
/// Power used: p_max (1 - POWER_MARGIN).
pub const POWER_MARGIN: f64 = 1e-4;
/// Leakage SINR allowed by the core: gamma (1 - LEAKAGE_MARGIN).
pub const LEAKAGE_MARGIN: f64 = 1e-3;
/// Rounding allowance of the leakage certificate, relative to [`LeakageBound::scale`].
pub const LEAKAGE_ROUNDING: f64 = 1e-4;
/// Rounds of robust masking per schedule.
pub const MASK_ROUNDS: usize = 3;
/// Steps of the golden-section search of a user's mask size.
pub const GOLDEN_STEPS: usize = 6;
/// Safeguarded Newton steps of the leakage certificate.
const NEWTON_STEPS: usize = 12;

/// One slot's allocation problem, everything the allocator reads (fixed arrays).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotProblem<T: Real> {
    /// System parameters (p_max, R_min, R_Leakage, noise powers, MSE_max, omega, K = `users`).
    pub params: Params<T>,
    /// User channels h_k\[n\] (eq. ReceivedSignalModelI_LoS); entries past `params.users` unused.
    pub h: [Steering<T>; K_MAX],
    /// Predicted wiretap channel h^_be\[n|n-1\] (eq. PredictedChannel).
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
    /// Predicted tracking MSE Tr C_e\[n\] at the chosen AN beam.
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
    rho(
        dotc(h_k, h_k).re,
        dotc(h_k, h_be),
        dotc(h_be, h_be).re.sqrt(),
    )
}

/// rho = |h_k^H h^_be| / (|h_k| |h^_be|) from |h_k|^2, h_k^H h^_be and |h^_be|.
fn rho<T: Real>(n2: T, zb: Complex<T>, hn: T) -> T {
    let n = n2.sqrt() * hn;
    if n > T::zero() {
        zb.norm_sqr().sqrt() / n
    } else {
        T::zero()
    }
}

/// The inner products the scheduling reads, per user (original index): |h_k|^2 and
/// h_k^H h^_be, with |h^_be| and the correlation order (see [`SlotProblem::correlation_order`]).
struct Correlations<T: Real> {
    n2: [T; K_MAX],
    zb: [Complex<T>; K_MAX],
    hn: T,
    order: [usize; K_MAX],
}

impl<T: Real> SlotProblem<T> {
    /// Checks the inputs: valid params, finite channels, a non-zero wiretap channel and steering
    /// vector, sigma_h^2 >= 0, a positive definite prior information and finite per-gain
    /// information.
    pub fn validate(&self) -> Result<(), Error> {
        self.checked_mse_model().map(|_| ())
    }

    /// [`SlotProblem::validate`], returning the MSE model it builds.
    fn checked_mse_model(&self) -> Result<MseModel<T>, Error> {
        self.params.validate()?;
        let vec_finite = |v: &Steering<T>, what| -> Result<(), Error> {
            // One sum per vector: finite iff every entry is (an overflow to inf also fails).
            let mut sum = T::zero();
            for x in v.as_slice() {
                sum += x.re.abs() + x.im.abs();
            }
            finite(sum, what).map(|_| ())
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
        let mut sum = T::zero();
        for x in self
            .info
            .prior_covariance
            .as_slice()
            .iter()
            .chain(self.info.per_gain.as_slice())
        {
            sum += x.abs();
        }
        finite(sum, "posterior information")?;
        MseModel::new(&self.info)
    }

    /// Users 0..K sorted by ascending correlation rho_k (stable); entries past K are the
    /// identity.
    pub fn correlation_order(&self) -> [usize; K_MAX] {
        self.correlations().order
    }

    fn correlations(&self) -> Correlations<T> {
        let k = self.params.users.min(K_MAX);
        let hn = dotc(&self.h_be, &self.h_be).re.sqrt();
        let zero = Complex::new(T::zero(), T::zero());
        let mut c = Correlations {
            n2: [T::zero(); K_MAX],
            zb: [zero; K_MAX],
            hn,
            order: core::array::from_fn(|i| i),
        };
        let mut rho_k = [T::zero(); K_MAX];
        for (i, h) in self.h.iter().enumerate() {
            c.n2[i] = dotc(h, h).re;
            c.zb[i] = dotc(h, &self.h_be);
            rho_k[i] = rho(c.n2[i], c.zb[i], hn);
        }
        let (order, rho) = (&mut c.order, &rho_k);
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
        c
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
    let alpha2 = dotc(w, w).re;
    let v2 = dotc(v, v).re;
    let reach = dotc(h, h).re.sqrt() + sigma;
    let scale = (alpha2 + gamma * v2) * reach * reach;
    if alpha2 <= zero {
        // A = -gamma v v^H is negative semidefinite: the maximum is at most 0.
        return LeakageBound { value: zero, scale };
    }
    let alpha = alpha2.sqrt();
    let q1 = scaled(w, T::one() / alpha);
    let b1 = dotc(&q1, v);
    let mut r = *v;
    axpy(&mut r, &q1, -b1);
    let b2 = dotc(&r, &r).re.sqrt();
    let eta1 = dotc(&q1, h);
    let has_q2 = b2 > T::lit(1e-12) * v2.sqrt();
    let (b2, eta2) = if has_q2 {
        (b2, dotc(&r, h).unscale(b2))
    } else {
        (zero, Complex::new(zero, zero))
    };
    // B in the basis (q1, q2).
    let b = Hermitian2 {
        b11: alpha2 - gamma * b1.norm_sqr(),
        b12: b1 * (-gamma * b2),
        b22: -gamma * b2 * b2,
        det: -gamma * alpha2 * b2 * b2,
    };
    LeakageBound {
        value: b.trust_region_max(eta1, eta2, sigma),
        scale,
    }
}

/// A 2 x 2 Hermitian matrix B = [[b11, b12], [conj(b12), b22]] with det(B) = `det` <= 0 given
/// separately (the callers know it in a form without cancellation).
#[derive(Debug, Clone, Copy)]
struct Hermitian2<T: Real> {
    b11: T,
    b12: Complex<T>,
    b22: T,
    det: T,
}

impl<T: Real> Hermitian2<T> {
    /// max_{|d| <= sigma} (z + d)^H B (z + d) for z = (z1, z2), from the dual (see
    /// [`worst_case_leakage`]): the minimum over mu of phi(mu), or an upper bound near it.
    fn trust_region_max(&self, eta1: Complex<T>, eta2: Complex<T>, sigma: T) -> T {
        let zero = T::zero();
        let (b11, b12, b22, det) = (self.b11, self.b12, self.b22, self.det);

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
            return p1 * l1 + p2 * l2;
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
            return phi(mu_lo);
        }
        // Root of phi' by safeguarded Newton on the Moré-Sorensen form
        // q(t) = 1/sqrt(S(t)) - 1/sigma, S(t) = sum_i p_i lambda_i^2 / (t + mu_lo - lambda_i)^2:
        // increasing and concave, so Newton from the left climbs monotonically to the root.
        let mut hi = t_hi * T::lit(1.000_001);
        let mut lo = t_hi * T::lit(1e-9);
        if slope(mu_lo + lo) >= zero {
            return phi(mu_lo + lo);
        }
        let inv_sigma = T::one() / sigma;
        // Start at the largest one-term root, t_i = sqrt(p_i) |lambda_i| / sigma - (mu_lo - lambda_i):
        // every term is at most S, so S(t_i) >= sigma^2 there and t_i is left of the root (exact
        // when one term dominates).
        let mut t = lo;
        for (p, l) in [(p1, l1), (p2, l2)] {
            let ti = p.sqrt() * l.abs() * inv_sigma - (mu_lo - l);
            if ti > t && ti < hi {
                t = ti;
            }
        }
        lo = t;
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
            let next = if step > lo && step < hi {
                step
            } else {
                (lo * hi).sqrt()
            };
            // Newton climbs to the root from the left; phi is flat (quadratic) at its minimum, so
            // a relative step of 1e-5 leaves ~1e-10 of the bound.
            let done = (next - t).abs() <= T::lit(1e-5) * next || hi - lo <= T::lit(1e-7) * hi;
            t = next;
            if done {
                break;
            }
        }
        phi(mu_lo + t).min(phi(mu_lo + hi))
    }
}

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
struct MseModel<T: Real> {
    tr0: T,
    rank: usize,
    /// Rows j < rank: B = F^T C0.
    b: [[T; 6]; 6],
    /// S = B F (rank x rank).
    s: [[T; 6]; 6],
}

impl<T: Real> MseModel<T> {
    fn new(info: &PosteriorInformation<T>) -> Result<Self, Error> {
        let zero = T::zero();
        let half = T::lit(0.5);
        let c0 = (info.prior_covariance + info.prior_covariance.transpose()) * half;
        if c0.cholesky().is_none() {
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
        let amax = (0..6).fold(zero, |m, i| m.max(a[i][i]));
        // Numerical rank: pivots below 64 eps of the largest are rounding noise.
        let tol = amax * T::default_epsilon() * T::lit(64.0);
        let mut rank = 0;
        for fj in f.iter_mut() {
            let p = (1..6).fold(0, |p, i| if a[i][i] > a[p][p] { i } else { p });
            let d = a[p][p];
            if !(d > tol) {
                break;
            }
            let inv = T::one() / d.sqrt();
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

    fn mse(&self, g: T) -> Result<T, Error> {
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
            let ljj = d.sqrt();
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

/// Smallest Cholesky pivot L_ii of the users' Gram matrix a schedule may have: below it the
/// zero-forcing beams are numerically meaningless (their power grows as 1 / L_ii^2).
const PIVOT_MIN: f64 = 1e-3;
/// Smallest fraction |(I - P_U) a|^2 / |a|^2 of the steering vector left for the AN.
const NULL_SPACE_MIN: f64 = 1e-6;

/// Conjugated dot product x^H y over the slices, in real arithmetic (on the Cortex-M4F
/// nalgebra's iterators cost ~20x more per element).
fn dotc<T: Real>(x: &Steering<T>, y: &Steering<T>) -> Complex<T> {
    let (mut re, mut im) = (T::zero(), T::zero());
    for (a, b) in x.as_slice().iter().zip(y.as_slice()) {
        re += a.re * b.re + a.im * b.im;
        im += a.re * b.im - a.im * b.re;
    }
    Complex::new(re, im)
}

/// x s over the slices (nalgebra's element-wise operations are as slow as its iterators there).
fn scaled<T: Real>(x: &Steering<T>, s: T) -> Steering<T> {
    let mut y = *x;
    for a in y.as_mut_slice() {
        *a = Complex::new(a.re * s, a.im * s);
    }
    y
}

/// y += x c over the slices.
fn axpy<T: Real>(y: &mut Steering<T>, x: &Steering<T>, c: Complex<T>) {
    for (a, b) in y.as_mut_slice().iter_mut().zip(x.as_slice()) {
        *a += b * c;
    }
}

/// The schedules in the Gram domain. With U = [u_0 .. u_{K-1}] the unit user directions in
/// correlation order, the schedule of K~ users uses the first K~ columns U_K~, so its Gram matrix
/// G_K~ = U_K~^H U_K~ is the leading block of G = U^H U = L L^H, its Cholesky factor is the
/// leading block of L and G_K~^{-1} = M_K~^H M_K~ with M = L^{-1} (lower triangular, its leading
/// blocks are the inverses of L's). One factorisation serves every schedule:
///
/// * zero forcing: c_i = U G^{-1} e_i has u_j^H c_i = delta_ij and |c_i|^2 = (G^{-1})_ii =
///   sum_{l = i}^{K~-1} |M_li|^2;
/// * the AN direction v = (I - P_U) a has |v|^2 = |a|^2 - |y_{<K~}|^2 with y = M U^H a;
/// * the wiretap direction e enters through x = M U^H e: c_i^H e = (M^H x)_i over the prefix and
///   v^H e = conj(a^H e - y^H x).
struct Factor<T: Real> {
    /// M = L^{-1}, row-major, lower triangle.
    m: [[Complex<T>; K_MAX]; K_MAX],
    /// x = M U^H e.
    x: [Complex<T>; K_MAX],
    /// y = M U^H a.
    y: [Complex<T>; K_MAX],
    /// |a|^2.
    a2: T,
    /// a^H e.
    ae: Complex<T>,
    /// Schedules 0..=valid have every pivot L_ii > PIVOT_MIN.
    valid: usize,
}

impl<T: Real> Factor<T> {
    /// Factors the first `k` of `unit`, with z = U^H e given (the correlations computed it).
    #[inline(never)]
    fn build(
        &mut self,
        unit: &[Steering<T>; K_MAX],
        k: usize,
        e: &Steering<T>,
        z: &[Complex<T>; K_MAX],
        a: &Steering<T>,
    ) {
        let zero = Complex::new(T::zero(), T::zero());
        let mut l = [[zero; K_MAX]; K_MAX];
        let f = self;
        f.a2 = dotc(a, a).re;
        f.ae = dotc(a, e);
        f.valid = 0;
        for r in 0..k.min(K_MAX) {
            let ur = &unit[r];
            // Row r of L: G_rc = sum_l L_rl conj(L_cl).
            let mut d = ur.norm_squared();
            for c in 0..r {
                let mut s = dotc(ur, &unit[c]);
                for t in 0..c {
                    s -= l[r][t] * l[c][t].conj();
                }
                let lrc = s.unscale(l[c][c].re);
                d -= lrc.norm_sqr();
                l[r][c] = lrc;
            }
            if !(d > T::lit(PIVOT_MIN * PIVOT_MIN)) {
                break;
            }
            let lrr = d.sqrt();
            l[r][r] = Complex::new(lrr, T::zero());
            // Row r of M = L^{-1}, and the forward substitutions for x and y.
            let (mut sx, mut sy) = (z[r], dotc(ur, a));
            for c in 0..r {
                sx -= l[r][c] * f.x[c];
                sy -= l[r][c] * f.y[c];
            }
            f.x[r] = sx.unscale(lrr);
            f.y[r] = sy.unscale(lrr);
            f.m[r][r] = Complex::new(T::one() / lrr, T::zero());
            for c in 0..r {
                let mut s = zero;
                for t in c..r {
                    s += l[r][t] * f.m[t][c];
                }
                f.m[r][c] = -s.unscale(lrr);
            }
            f.valid = r + 1;
        }
    }
}

/// Schedule-independent quantities, normalised for `f32`, users in correlation order: unit
/// directions u_i, gains g_i = |h_i|^2 / sigma_i^2, the unit wiretap direction e, the
/// normalised uncertainty sigma_h / |h^_be| and leakage limit, and the Gram-domain [`Factor`].
struct Prepared<T: Real> {
    mse: MseModel<T>,
    order: [usize; K_MAX],
    unit: [Steering<T>; K_MAX],
    gain: [T; K_MAX],
    e: Steering<T>,
    factor: Factor<T>,
    sigma: T,
    /// (|e| + sigma)^2 = (1 + sigma)^2: the rounding scale of the leakage bounds.
    reach2: T,
    leak_limit: T,
    gamma_core: T,
    sinr_design: T,
    sinr_check: T,
    power: T,
}

/// Validates the problem and prepares it.
#[inline(never)]
fn prepare<T: Real>(p: &SlotProblem<T>, pre: &mut Prepared<T>) -> Result<(), Error> {
    pre.mse = p.checked_mse_model()?;
    let params = &p.params;
    let c = p.correlations();
    pre.order = c.order;
    let (users, hn) = (params.users.min(K_MAX), c.hn);
    // u_i^H e = h^H h^_be / (|h| |h^_be|), from the correlations' inner products.
    let zero = Complex::new(T::zero(), T::zero());
    let mut z = [zero; K_MAX];
    for i in 0..K_MAX {
        let o = pre.order[i];
        let (u, g) = (&mut pre.unit[i], &mut pre.gain[i]);
        *u = Steering::zeros();
        *g = T::zero();
        if let (Some(h), Some(n2), Some(zb)) = (p.h.get(o), c.n2.get(o), c.zb.get(o)) {
            if *n2 > T::zero() {
                let inv = T::one() / n2.sqrt();
                *u = scaled(h, inv);
                *g = *n2 / params.noise_user;
                z[i] = zb.scale(inv / hn);
            }
        }
    }
    pre.e = scaled(&p.h_be, T::one() / hn);
    pre.factor.build(&pre.unit, users, &pre.e, &z, &p.a_e);
    let sigma = p.sigma_h2.sqrt() / hn;
    let gamma = leakage_target(params);
    let gamma_core = gamma * (T::one() - T::lit(LEAKAGE_MARGIN));
    let me = T::lit(M_E as f64);
    let big_gamma = sinr_target(params);
    pre.sigma = sigma;
    pre.reach2 = (T::one() + sigma) * (T::one() + sigma);
    pre.leak_limit = gamma_core * params.noise_eve / (me * hn * hn);
    pre.gamma_core = gamma_core;
    pre.sinr_design = big_gamma * (T::one() + T::lit(SINR_DESIGN_MARGIN));
    pre.sinr_check = big_gamma * (T::one() + T::lit(SINR_CHECK_MARGIN));
    pre.power = params.p_max * (T::one() - T::lit(POWER_MARGIN));
    Ok(())
}

impl<T: Real> Prepared<T> {
    /// K_p: the largest schedule (at most `users`) whose zero-forcing powers and AN null space
    /// pass [`Schedule::new`]'s tests, incrementally: adding user r raises |c_i|^2 by |M_ri|^2
    /// for every i <= r and lowers |v|^2 by |y_r|^2, so all schedules cost O(K^2).
    fn power_feasible(&self, users: usize) -> usize {
        let f = &self.factor;
        let (mut p_users, mut v2) = (T::zero(), f.a2);
        let mut k_p = 0;
        for r in 0..users.min(f.valid) {
            for i in 0..=r {
                p_users += self.sinr_design * f.m[r][i].norm_sqr() / self.gain[i];
            }
            v2 -= f.y[r].norm_sqr();
            if !(v2 > T::lit(NULL_SPACE_MIN) * f.a2 && self.power - p_users > T::zero()) {
                break;
            }
            k_p = r + 1;
        }
        k_p
    }

    /// All zero, to be filled in place by [`prepare`] (the firmware's stack is small).
    fn zeroed() -> Self {
        let zero = Complex::new(T::zero(), T::zero());
        Self {
            mse: MseModel {
                tr0: T::zero(),
                rank: 0,
                b: [[T::zero(); 6]; 6],
                s: [[T::zero(); 6]; 6],
            },
            order: [0; K_MAX],
            unit: [Steering::zeros(); K_MAX],
            gain: [T::zero(); K_MAX],
            e: Steering::zeros(),
            factor: Factor {
                m: [[zero; K_MAX]; K_MAX],
                x: [zero; K_MAX],
                y: [zero; K_MAX],
                a2: T::zero(),
                ae: zero,
                valid: 0,
            },
            sigma: T::zero(),
            reach2: T::zero(),
            leak_limit: T::zero(),
            gamma_core: T::zero(),
            sinr_design: T::zero(),
            sinr_check: T::zero(),
            power: T::zero(),
        }
    }
}

/// One schedule's zero-forcing design in the Gram domain: user i gets the beam
/// w_i = sqrt(p_i) c_i / |c_i| + m_i v^ (m_i its robust mask, v^ the unit AN direction), the AN
/// beam is sqrt(p_e) v^. Since v^ is orthogonal to every served channel, user i's SINR is
/// g_i p_i / |c_i|^2 whatever the masks, so p_i = Gamma' |c_i|^2 / g_i meets C2 exactly, and the
/// AN takes the rest of the budget: p_e = p_max - sum_i (p_i + |m_i|^2).
struct Schedule<T: Real> {
    k: usize,
    /// User powers p_i (W) and their square roots.
    p: [T; K_MAX],
    sqrt_p: [T; K_MAX],
    /// |c_i|^2 = (G^{-1})_ii.
    c2: [T; K_MAX],
    /// Mask coefficients m_i.
    mask: [Complex<T>; K_MAX],
    /// (c_i / |c_i|)^H e.
    eta1: [Complex<T>; K_MAX],
    /// v^^H e.
    eta2: Complex<T>,
    /// |v|^2 (the sensing gain is p_e |v|^2).
    v2: T,
}

impl<T: Real> Schedule<T> {
    /// The zero-forcing schedule of the first `k` users, or `None` if its Gram matrix is
    /// ill-conditioned, the AN has no null space left or the SINRs alone exceed the budget.
    fn new(pre: &Prepared<T>, k: usize) -> Option<Self> {
        let f = &pre.factor;
        if k > f.valid {
            return None;
        }
        let zero = Complex::new(T::zero(), T::zero());
        let mut s = Self {
            k,
            p: [T::zero(); K_MAX],
            sqrt_p: [T::zero(); K_MAX],
            c2: [T::zero(); K_MAX],
            mask: [zero; K_MAX],
            eta1: [zero; K_MAX],
            eta2: zero,
            v2: f.a2,
        };
        let mut yx = zero;
        for l in 0..k {
            s.v2 -= f.y[l].norm_sqr();
            yx += f.y[l].conj() * f.x[l];
        }
        if !(s.v2 > T::lit(NULL_SPACE_MIN) * f.a2) {
            return None;
        }
        s.eta2 = (f.ae - yx).unscale(s.v2.sqrt());
        for i in 0..k {
            let (mut c2, mut ce) = (T::zero(), zero);
            for l in i..k {
                c2 += f.m[l][i].norm_sqr();
                ce += f.m[l][i].conj() * f.x[l];
            }
            s.c2[i] = c2;
            s.eta1[i] = ce.unscale(c2.sqrt());
            s.p[i] = pre.sinr_design * c2 / pre.gain[i];
            s.sqrt_p[i] = s.p[i].sqrt();
        }
        (s.an_power(pre) > T::zero()).then_some(s)
    }

    /// p_e = p_max - sum_i (p_i + |m_i|^2).
    fn an_power(&self, pre: &Prepared<T>) -> T {
        let mut p = pre.power;
        for i in 0..self.k {
            p -= self.p[i] + self.mask[i].norm_sqr();
        }
        p
    }

    /// Robust leakage bound of user i with its mask plus `extra`, with the rounding allowance.
    /// In the orthonormal basis (q_i = c_i / |c_i|, v^) the beam is x = (sqrt(p_i), c), the AN
    /// beam (0, sqrt(p_e)) and e has the coordinates (eta1_i, eta2), so
    /// A = x x^H - gamma w_e w_e^H = [[p_i, sqrt(p_i) conj(c)], [.., |c|^2 - gamma p_e]] with
    /// det A = -gamma p_i p_e ([`worst_case_leakage`] in this basis).
    fn leakage(&self, pre: &Prepared<T>, i: usize, p_e: T, extra: Complex<T>) -> T {
        let c = self.mask[i] + extra;
        let (p, c2) = (self.p[i], c.norm_sqr());
        let a = Hermitian2 {
            b11: p,
            b12: c.conj() * Complex::new(self.sqrt_p[i], T::zero()),
            b22: c2 - pre.gamma_core * p_e,
            det: -pre.gamma_core * p * p_e,
        };
        let value = a.trust_region_max(self.eta1[i], self.eta2, pre.sigma);
        let scale = (p + c2 + pre.gamma_core * p_e) * pre.reach2;
        value + T::lit(LEAKAGE_ROUNDING) * scale
    }

    /// Robust masking: up to [`MASK_ROUNDS`] rounds, each masking every user whose leakage
    /// fails ([`Schedule::mask_one`]); the AN power shrinks by the masks' power. `Some(p_e)`
    /// once every user passes. The worst-case leakage of a beam only grows as the AN power
    /// shrinks, so the schedule is rejected at once when a failing user's mask cannot improve
    /// it, or in the last masking round cannot make it pass (users are visited from the most
    /// correlated with the wiretap channel, the likeliest to fail).
    fn make_robust(&mut self, pre: &Prepared<T>) -> Option<T> {
        let zero = Complex::new(T::zero(), T::zero());
        for round in 0..=MASK_ROUNDS {
            let p_e = self.an_power(pre);
            if !(p_e > T::zero()) {
                return None;
            }
            let mut all_pass = true;
            for i in (0..self.k).rev() {
                let leak = self.leakage(pre, i, p_e, zero);
                if leak <= pre.leak_limit {
                    continue;
                }
                all_pass = false;
                if round == MASK_ROUNDS {
                    return None;
                }
                let (d, after) = self.mask_one(pre, i, p_e, leak)?;
                if round + 1 == MASK_ROUNDS && !(after <= pre.leak_limit) {
                    return None;
                }
                self.mask[i] += d;
            }
            if all_pass {
                return Some(p_e);
            }
        }
        None
    }

    /// The mask increment d for user i (beam x = w_i + m_i v^, leakage bound `leak`) that
    /// minimises its leakage bound over x + d v^, with d along the phase that cancels the beam's
    /// component along e and |d| in [0, 1.5 sqrt(gamma p_e)] (beyond that the added AN alone
    /// would leak more than gamma allows), by golden section. AN along the beam masks it
    /// against every perturbation of the wiretap channel; v^ is orthogonal to every served
    /// channel, so no user's signal or interference changes, only the power. Returns the
    /// increment and the leakage bound with it, `None` if nothing improves on `leak`.
    fn mask_one(&self, pre: &Prepared<T>, i: usize, p_e: T, leak: T) -> Option<(Complex<T>, T)> {
        let zero = T::zero();
        // e^H x and e^H v^: the phase that cancels x's component along e.
        let ex = (self.eta1[i] * Complex::new(self.sqrt_p[i], zero)
            + self.mask[i].conj() * self.eta2)
            .conj();
        let cancel = -(ex * self.eta2);
        let phi0 = if cancel.norm_sqr() > zero {
            cancel.unscale(cancel.norm_sqr().sqrt())
        } else {
            Complex::new(T::one(), zero)
        };
        let s_max = T::lit(1.5) * (pre.gamma_core * p_e).sqrt();
        let coef = |s: T| phi0 * Complex::new(s, zero);
        let (s, best) = golden_section(|x| self.leakage(pre, i, p_e, coef(x)), zero, s_max);
        (best < leak).then(|| (coef(s), best))
    }

    /// The beams as vectors into `out`: c_i = U G^{-1} e_i with G^{-1} = M^H M over the prefix,
    /// v = a - U G^{-1} U^H a (G^{-1} U^H a = M^H y). `false` if v vanished.
    fn beams(&self, pre: &Prepared<T>, a: &Steering<T>, p_e: T, out: &mut Precoders<T>) -> bool {
        let f = &pre.factor;
        let k = self.k;
        let zero = Complex::new(T::zero(), T::zero());
        let mut v = *a;
        for j in 0..k {
            let mut t = zero;
            for l in j..k {
                t += f.m[l][j].conj() * f.y[l];
            }
            axpy(&mut v, &pre.unit[j], -t);
        }
        let vn = dotc(&v, &v).re.sqrt();
        if !(vn > zero.re) {
            return false;
        }
        let v_hat = scaled(&v, T::one() / vn);
        *out = Precoders::jam_only(&v_hat, p_e);
        for i in 0..k {
            let user = pre.order[i];
            let (Some(s), Some(w)) = (out.served.get_mut(user), out.w.get_mut(user)) else {
                return false;
            };
            *s = true;
            *w = Steering::zeros();
            axpy(w, &v_hat, self.mask[i]);
            let scale = (self.p[i] / self.c2[i]).sqrt();
            for j in 0..k {
                // (G^{-1})_ji = sum_{l >= max(i, j)} conj(M_lj) M_li.
                let mut g = zero;
                for l in i.max(j)..k {
                    g += f.m[l][j].conj() * f.m[l][i];
                }
                axpy(w, &pre.unit[j], g * Complex::new(scale, zero.re));
            }
        }
        true
    }
}

/// Golden-section minimisation of `f` over [lo, hi] (GOLDEN_STEPS + 2 evaluations): the best
/// point found and its value.
fn golden_section<T: Real>(f: impl Fn(T) -> T, lo: T, hi: T) -> (T, T) {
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
        (x1, f1)
    } else {
        (x2, f2)
    }
}

/// The acceptance test on the vectors (what the exact verifier checks, with margins): every
/// served user's SINR, interference included, at least Gamma (1 + SINR_CHECK_MARGIN), and its
/// robust leakage certificate ([`worst_case_leakage`]) within the limit.
fn accept<T: Real>(pre: &Prepared<T>, k: usize, precoders: &Precoders<T>) -> bool {
    let w_e = &precoders.w_e;
    for i in 0..k {
        let user = pre.order[i];
        let (u, g) = (&pre.unit[i], pre.gain[i]);
        let Some(w) = precoders.w.get(user) else {
            return false;
        };
        let mut interference = dotc(u, w_e).norm_sqr();
        for j in (0..k).filter(|j| *j != i) {
            if let Some(x) = precoders.w.get(pre.order[j]) {
                interference += dotc(u, x).norm_sqr();
            }
        }
        let sinr = g * dotc(u, w).norm_sqr() / (T::one() + g * interference);
        if !(sinr >= pre.sinr_check) {
            return false;
        }
        let b = worst_case_leakage(&pre.e, pre.sigma, w, w_e, pre.gamma_core);
        if !(b.value + T::lit(LEAKAGE_ROUNDING) * b.scale <= pre.leak_limit) {
            return false;
        }
    }
    true
}

/// The robust zero-forcing schedule of the first `k >= 1` users in the Gram domain, or `None`:
/// zero forcing with the AN in the users' null space ([`Schedule::new`]) and robust masking
/// ([`Schedule::make_robust`]). Returns the schedule and its AN power.
#[inline(never)]
fn robust_schedule<T: Real>(pre: &Prepared<T>, k: usize) -> Option<(Schedule<T>, T)> {
    let mut s = Schedule::new(pre, k)?;
    let p_e = s.make_robust(pre)?;
    Some((s, p_e))
}

impl<T: Real> Allocation<T> {
    /// Nobody served, no power: a slot for [`allocate_into`].
    pub fn empty() -> Self {
        Self {
            precoders: Precoders::jam_only(&Steering::zeros(), T::zero()),
            served: 0,
            objective: T::zero(),
            mse: T::zero(),
            sensing_gain: T::zero(),
            order: core::array::from_fn(|i| i),
        }
    }

    /// Completes an allocation of `k` users whose precoders are set: sensing gain, tracking MSE
    /// and objective.
    fn complete(
        &mut self,
        problem: &SlotProblem<T>,
        pre: &Prepared<T>,
        k: usize,
    ) -> Result<(), Error> {
        let g = dotc(&problem.a_e, &self.precoders.w_e).norm_sqr();
        self.served = k;
        self.sensing_gain = g;
        self.mse = pre.mse.mse(g)?;
        self.objective = objective(&problem.params, k, self.mse);
        Ok(())
    }
}

/// The beams of a robust schedule as vectors into `out`, if they pass the acceptance test on
/// the vectors ([`accept`]): the Gram-domain design is exact in exact arithmetic, the test
/// catches rounding. `Ok(false)` if they fail.
#[inline(never)]
fn materialize<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    (s, p_e): &(Schedule<T>, T),
    out: &mut Allocation<T>,
) -> Result<bool, Error> {
    if !s.beams(pre, &problem.a_e, *p_e, &mut out.precoders) || !accept(pre, s.k, &out.precoders) {
        return Ok(false);
    }
    out.complete(problem, pre, s.k)?;
    Ok(true)
}

/// All power as AN toward the predicted E-UAV, nobody served (K~ = 0, always valid).
fn jam_only<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    out.precoders = Precoders::jam_only(&problem.a_e, pre.power);
    out.complete(problem, pre, 0)
}

/// The design for the schedule of the first `k` users in correlation order into `out`, or
/// `Ok(false)` if it finds no allocation that passes its own (conservative) checks
/// ([`robust_schedule`], then [`materialize`]).
fn design<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k: usize,
    out: &mut Allocation<T>,
) -> Result<bool, Error> {
    if k > problem.params.users.min(K_MAX) {
        return Ok(false);
    }
    if k == 0 {
        jam_only(problem, pre, out)?;
        return Ok(true);
    }
    match robust_schedule(pre, k) {
        Some(s) => materialize(problem, pre, &s, out),
        None => Ok(false),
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
    let mut pre = Prepared::zeroed();
    prepare(problem, &mut pre)?;
    let mut out = Allocation::empty();
    out.order = pre.order;
    Ok(design(problem, &pre, k_tilde, &mut out)?.then_some(out))
}

/// The on-board allocation of one slot: the argmax of Obj(K~) over the candidate schedules
/// K~ = 0, 1, ..., K of the correlation-sorted users, each with the robust design of this module.
///
/// The largest schedule whose zero-forcing powers fit the budget, K_p, is found in the Gram
/// domain (cheap). With omega = 0 the objective is K~ / K, so the answer is the largest valid
/// schedule, found by bisection over 0..=K_p (the exact problem's feasibility is monotone in
/// K~: dropping a user keeps an allocation feasible; this design's is nearly so). At most
/// ceil(log2(K_p + 1)) designs; measured, trying K_p first (usually infeasible) cost 25 % more
/// at the median slot. With omega > 0 every schedule
/// up to K_p is designed and compared. K~ = 0 (all power as AN) is always valid, so an
/// allocation always exists for valid inputs.
pub fn allocate<T: Real>(problem: &SlotProblem<T>) -> Result<Allocation<T>, Error> {
    let mut out = Allocation::empty();
    allocate_into(problem, &mut out)?;
    Ok(out)
}

/// [`allocate`] into `out` (overwritten), for callers that keep the ~1.5 KiB allocation off
/// the return path (the firmware's stack).
pub fn allocate_into<T: Real>(
    problem: &SlotProblem<T>,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    let mut pre = Prepared::zeroed();
    prepare(problem, &mut pre)?;
    let k_p = pre.power_feasible(problem.params.users.min(K_MAX));
    out.order = pre.order;
    if problem.params.omega > T::zero() {
        best_objective(problem, &pre, k_p, out)
    } else {
        largest_valid(problem, &pre, k_p, out)
    }
}

/// omega > 0: the argmax of Obj(K~) over every schedule up to `k_p`.
#[inline(never)]
fn best_objective<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k_p: usize,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    jam_only(problem, pre, out)?;
    let mut candidate = *out;
    for k in 1..=k_p {
        if design(problem, pre, k, &mut candidate)? && candidate.objective >= out.objective {
            *out = candidate;
        }
    }
    Ok(())
}

/// omega = 0: the largest valid schedule up to `k_p`. The search runs in the Gram domain; only
/// the winner's beams are built and tested as vectors (if rounding fails them, the next smaller
/// schedule is tried).
#[inline(never)]
fn largest_valid<T: Real>(
    problem: &SlotProblem<T>,
    pre: &Prepared<T>,
    k_p: usize,
    out: &mut Allocation<T>,
) -> Result<(), Error> {
    let mut hi = k_p + 1;
    while let Some((k, s)) = largest_robust(pre, hi) {
        if materialize(problem, pre, &s, out)? {
            return Ok(());
        }
        hi = k;
    }
    jam_only(problem, pre, out)
}

/// The largest K~ in 1..hi with a robust schedule, by bisection (see [`allocate`]).
fn largest_robust<T: Real>(pre: &Prepared<T>, hi: usize) -> Option<(usize, (Schedule<T>, T))> {
    // Largest robust schedule in [lo, hi): lo = 0 stands for "none found".
    let (mut lo, mut hi) = (0, hi);
    let mut best = None;
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        match robust_schedule(pre, mid) {
            Some(s) => {
                lo = mid;
                best = Some((mid, s));
            }
            None => hi = mid,
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::{leakage_rate, los, user_rate};
    use nalgebra::{Matrix6, SMatrix, Vector3};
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
        let prior_covariance =
            Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 2.0, 2.0, 2.0));
        let mut per_gain = Matrix6::zeros();
        for i in 0..3 {
            per_gain[(i, i)] = 100.0;
        }
        SlotProblem {
            params,
            h,
            h_be,
            sigma_h2: scale * h_be.norm_squared(),
            info: PosteriorInformation {
                prior_covariance,
                per_gain,
            },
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
                    prior_covariance: p.info.prior_covariance.cast(),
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
        p.info.prior_covariance = Matrix6::zeros();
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
            let c0 = Matrix6::from_diagonal(&var);
            let info = PosteriorInformation {
                prior_covariance: c0,
                per_gain: j1,
            };
            let info32 = PosteriorInformation {
                prior_covariance: c0.map(|x| x as f32),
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

    /// The Gram-domain schedule against zero forcing computed directly from the vectors
    /// (nalgebra's inverse of U^H U, the projection of a, the masked 2 x 2 leakage against the
    /// vector certificate).
    #[test]
    fn gram_domain_schedule_matches_the_vectors() {
        type Mat = SMatrix<Complex<f64>, { crate::params::M_TX }, 4>;
        for seed in 0..30 {
            let p = problem(seed, 0.05);
            let mut pre = Prepared::zeroed();
            prepare(&p, &mut pre).unwrap();
            let k = 4;
            let Some(mut s) = Schedule::new(&pre, k) else {
                continue;
            };
            let u = Mat::from_fn(|r, c| pre.unit[c][r]);
            let g_inv = (u.adjoint() * u).try_inverse().unwrap();
            let zf = u * g_inv;
            let v = p.a_e - u * (g_inv * (u.adjoint() * p.a_e));
            let v_hat = v.unscale(v.norm());
            assert!((s.v2 / v.norm_squared() - 1.0).abs() < 1e-9);
            assert!((s.eta2 - v_hat.dotc(&pre.e)).norm() < 1e-9);
            for i in 0..k {
                let c = zf.column(i).into_owned();
                assert!((s.c2[i] / c.norm_squared() - 1.0).abs() < 1e-9);
                let eta1 = c.unscale(c.norm()).dotc(&pre.e);
                assert!((s.eta1[i] - eta1).norm() < 1e-9);
            }
            // A mask on user 0, the AN at 30 % of the budget: both certificates agree.
            s.mask[0] = Complex::new(0.3, -0.2) * s.sqrt_p[0];
            let p_e = 0.3 * p.params.p_max;
            let c = zf.column(0).into_owned();
            let w = c * Complex::new(s.sqrt_p[0] / c.norm(), 0.0) + v_hat * s.mask[0];
            let w_e = v_hat * Complex::new(p_e.sqrt(), 0.0);
            let b = worst_case_leakage(&pre.e, pre.sigma, &w, &w_e, pre.gamma_core);
            let exact = b.value + LEAKAGE_ROUNDING * b.scale;
            let gram = s.leakage(&pre, 0, p_e, Complex::new(0.0, 0.0));
            assert!((gram - exact).abs() <= 1e-9 * b.scale, "{gram} vs {exact}");
        }
    }

    /// allocate returns the largest schedule the design validates (omega = 0), and the argmax
    /// of the objective over every schedule (omega > 0), against an exhaustive search.
    #[test]
    fn allocate_finds_the_best_valid_schedule() {
        let mut largest = 0;
        for seed in 0..40 {
            let mut p = problem(seed, [0.01, 0.05, 0.2][seed as usize % 3]);
            let valid: [Option<Allocation<f64>>; K_MAX + 1] =
                core::array::from_fn(|k| allocate_schedule(&p, k).unwrap());
            let best = (0..=K_MAX).rev().find(|k| valid[*k].is_some()).unwrap();
            let a = allocate(&p).unwrap();
            assert!(valid[a.served].is_some());
            if a.served == best {
                largest += 1;
            }
            p.params.omega = 2.0;
            let a = allocate(&p).unwrap();
            let top = (0..=K_MAX)
                .filter_map(|k| allocate_schedule(&p, k).unwrap())
                .map(|x| x.objective)
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (a.objective - top).abs() < 1e-12,
                "{} vs {top}",
                a.objective
            );
        }
        // Feasibility of this design is nearly monotone in K~: bisection rarely stops short.
        assert!(largest >= 38, "{largest} of 40");
    }
}
