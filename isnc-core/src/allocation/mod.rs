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
//! problem's feasibility is monotone in K~); [`allocate_near`] (the flight pipeline's) starts
//! that search at the previous slot's K~.
//!
//! **Precoder for one schedule** (a design that the exact verifier must never reject):
//! * zero forcing among the served users: w_k ∝ c_k, column k of U (U^H U)^{-1} (U the unit
//!   user directions), so no served user hears another (but for a relieved user, below);
//! * the AN beam lies in the null space of the served users, aimed at the predicted E-UAV:
//!   w_e ∝ (I - P_U) a = v (the AN never hurts the users, and more AN is both more jamming margin
//!   and more sensing gain);
//! * powers: every SINR exactly at Gamma (1 + margin), p_k = Gamma' |c_k|^2 / g_k, the AN
//!   filling the budget;
//! * robust masking: a user whose leakage fails gets m v^ added to its beam. v^ is orthogonal to
//!   every served channel, so no user's signal or interference changes, only the power; AN along
//!   the beam masks the beam against every perturbation of the wiretap channel (measured: the
//!   worst-case leakage of a failing user fell from 0.0196 to below 0.01 bit/s/Hz). Up to
//!   [`MASK_ROUNDS`] rounds, the mask's size found along the phase that cancels the beam's
//!   component along the predicted wiretap channel by the slope of the leakage certificate
//!   (convex in the size; its derivative is read at the certificate's maximiser), at most
//!   [`MASK_EVALS`] certificates;
//! * relief (`relief`): where the screen (a necessary condition of the masking) rejects zero
//!   forcing because one user's beam power alone leaks, that user's beam leaves zero forcing
//!   for a blend of it and the user's matched filter, x = (1 - alpha) c_h + alpha u_h, alpha
//!   the minimiser of the schedule's power price (up to [`RELIEF_STEPS`] steps that raise the
//!   weight of the user's own power by [`RELIEF_GROWTH`]); the other users' powers absorb the
//!   interference it causes exactly, and the masking runs as for zero forcing;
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
//! factorisation and its inverse; at most ceil(log2 (K + 1)) schedule designs (2 more with a
//! hint, 2 in all when the hint's K~ holds or rises by one), each with at most
//! K leakage certificates per masking round plus [`MASK_EVALS`] per masked user
//! ([`GOLDEN_STEPS`] + 2 more in the trust region's hard case), and where the screen rejects a
//! schedule O(K~) per relief step; the
//! chosen schedule's K~^2 beam combinations and K~ (K~ + 1) dot products to verify them.
//! Measured on the Cortex-M4F: see the README's firmware section.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The triangular factorisations read most clearly with row and column indices.
#![allow(clippy::needless_range_loop)]

use crate::array::{cast_steering, dotc, dotc_n, Steering};
use crate::channel::Precoders;
use crate::params::{Params, M_E};
use crate::tracking::PosteriorInformation;
use crate::{finite, Error, Real, K_MAX};
use nalgebra::Complex;

mod certificate;
mod ellipsoid;
mod gram;
mod masking;
mod mse;
mod relief;
mod search;
#[cfg(test)]
mod tests;

use certificate::*;
pub use certificate::{worst_case_leakage, LeakageBound};
pub use ellipsoid::{
    allocate_over_set, certifies_over_set, residual_unit, worst_case_leakage_over_set,
    EllipsoidSet, SET_FAMILY, SET_LEVEL, SET_RESIDUAL,
};
pub use gram::jam_only_into;
use gram::*;
use masking::*;
use mse::*;
use relief::*;
pub use relief::{RELIEF_GROWTH, RELIEF_STEPS};
pub use search::{allocate, allocate_into, allocate_near, allocate_schedule};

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
/// Steps of the golden-section search of a user's mask size where its certificate has no
/// unique maximiser (the hard case of the trust-region problem).
pub const GOLDEN_STEPS: usize = 6;
/// Leakage certificates per masked user in the slope search of its mask size.
pub const MASK_EVALS: usize = 4;
/// The slope search stops when its step or bracket is below this fraction of the largest mask.
pub const MASK_TOLERANCE: f64 = 0.005;
/// Safeguarded Newton steps of the leakage certificate (the loop's bound; measured: 2.2 on
/// average with [`NEWTON_STOP`], 4.0 with a stop at 1e-5).
const NEWTON_STEPS: usize = 12;
/// Relative Newton step below which the leakage certificate stops.
const NEWTON_STOP: f64 = 1e-3;

/// One slot's allocation problem, everything the allocator reads (fixed arrays).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotProblem<T: Real> {
    /// System parameters (p_max, R_min, R_Leakage, noise powers, MSE_max, K = `users`).
    pub params: Params<T>,
    /// omega >= 0, the weight of the tracking MSE in the objective (eq. ProblemFormulation;
    /// the mission's, [`crate::mission::Mission::omega`]).
    pub omega: T,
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
    /// The set C3 is robust over in place of the ball (ISNC-E: the covariance's set, built by
    /// `Onboard::problem_into` when the mission asks for it, [`crate::mission::Uncertainty`]);
    /// `None`: the paper's ball of radius sigma_h.
    pub set: Option<EllipsoidSet<T>>,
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

/// Obj(K~) of eq. ProblemFormulation for `served` users and tracking MSE `mse` at weight
/// `omega`.
pub fn objective<T: Real>(params: &Params<T>, omega: T, served: usize, mse: T) -> T {
    let k = T::lit(params.users.max(1) as f64);
    (T::lit(served as f64) / k - omega * mse / params.mse_max) / (T::one() + omega)
}

/// Channel correlation rho = |h_k^H h^_be| / (|h_k| |h^_be|) (0 for a zero channel).
pub fn correlation<T: Real>(h_k: &Steering<T>, h_be: &Steering<T>) -> T {
    rho(
        dotc(h_k, h_k).re,
        dotc(h_k, h_be),
        dotc(h_be, h_be).re.root(),
    )
}

/// rho = |h_k^H h^_be| / (|h_k| |h^_be|) from |h_k|^2, h_k^H h^_be and |h^_be|.
fn rho<T: Real>(n2: T, zb: Complex<T>, hn: T) -> T {
    let n = n2.root() * hn;
    if n > T::zero() {
        zb.norm_sqr().root() / n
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
    /// A problem with `params`, no channels and no information, to be filled in place (e.g. by
    /// `Onboard::problem_into`); it does not pass [`SlotProblem::validate`].
    pub fn zeroed(params: Params<T>) -> Self {
        Self {
            params,
            omega: T::zero(),
            h: [Steering::zeros(); K_MAX],
            h_be: Steering::zeros(),
            sigma_h2: T::zero(),
            info: PosteriorInformation {
                prior_covariance: nalgebra::Matrix6::zeros(),
                per_gain: nalgebra::Matrix6::zeros(),
            },
            a_e: Steering::zeros(),
            set: None,
        }
    }

    /// The same problem in another scalar type (e.g. what the flight computer sees of a host
    /// problem: `f64` -> `f32`), each real rounded once.
    pub fn cast<U: Real>(&self) -> SlotProblem<U> {
        SlotProblem {
            params: self.params.cast(),
            omega: crate::cast(self.omega),
            h: self.h.each_ref().map(cast_steering),
            h_be: cast_steering(&self.h_be),
            sigma_h2: crate::cast(self.sigma_h2),
            info: self.info.cast(),
            a_e: cast_steering(&self.a_e),
            set: self.set.as_ref().map(EllipsoidSet::cast),
        }
    }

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
        finite(self.omega, "omega")?;
        if self.omega < T::zero() {
            return Err(Error::InvalidParameter {
                field: "omega",
                reason: "must not be negative",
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
        if let Some(set) = &self.set {
            let mut sum = set.rho;
            for x in set.m.as_slice() {
                sum += x.re.abs() + x.im.abs();
            }
            finite(sum, "uncertainty set")?;
            if set.rho < T::zero() {
                return Err(Error::InvalidParameter {
                    field: "set.rho",
                    reason: "must not be negative",
                });
            }
        }
        MseModel::new(&self.info)
    }

    /// Users 0..K sorted by ascending correlation rho_k (stable), users with a zero channel
    /// last; entries past K are the identity.
    pub fn correlation_order(&self) -> [usize; K_MAX] {
        self.correlations().order
    }

    fn correlations(&self) -> Correlations<T> {
        let k = self.params.users.min(K_MAX);
        let hn = dotc(&self.h_be, &self.h_be).re.root();
        let zero = Complex::new(T::zero(), T::zero());
        let mut c = Correlations {
            n2: [T::zero(); K_MAX],
            zb: [zero; K_MAX],
            hn,
            order: core::array::from_fn(|i| i),
        };
        let mut rho_k = [T::zero(); K_MAX];
        for (i, h) in self.h.iter().enumerate() {
            let [n2, zb] = dotc_n(h, [h, &self.h_be]);
            c.n2[i] = n2.re;
            c.zb[i] = zb;
            // A user without a channel (h_k = 0, e.g. no channel knowledge) can never be
            // served: it sorts last instead of first (rho <= 1 for every other user).
            rho_k[i] = if c.n2[i] > T::zero() {
                rho(c.n2[i], c.zb[i], hn)
            } else {
                T::lit(2.0)
            };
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
