//! The motion models: the constant-velocity transition F and the process noise of each mode
//! (eq. StateEvolution), and the IMM's mixing and moment matching.
//!
//! IMM (interacting multiple model) with modes j = 0 (quiet) and 1 (jump), Markov transition
//! probabilities p_ij = P(mode j at n | mode i at n-1) and mode probabilities mu_i\[n-1\]:
//!
//! * **Mixing**: c_j = sum_i p_ij mu_i, mu_{i|j} = p_ij mu_i / c_j,
//!   x0_j = sum_i mu_{i|j} x_i, P0_j = sum_i mu_{i|j} (P_i + (x_i - x0_j)(x_i - x0_j)^T).
//! * **Mode prediction** (eq. StatePrediction, CovarianceMatrixPrediction per mode):
//!   x_j\[n|n-1\] = F x0_j, P_j\[n|n-1\] = F P0_j F^T + Q_j.
//! * **Combination** (what the rest of the slot sees, [`super::Tracker::predicted`] and
//!   [`super::Tracker::predicted_covariance`]): the moment-matched Gaussian
//!   x = sum_j c_j x_j, C = sum_j c_j (P_j + (x_j - x)(x_j - x)^T), so C\[n|n-1\] carries the
//!   jump mode's probability mass: it is the honest prior of the allocation's MSE model.
//! * **Mode update**: mu_j\[n\] proportional to c_j N(nu_j; 0, S_j), nu_j and S_j the innovation and
//!   its covariance at mode j's prediction.
//!
//! GPB1 ([`super::TrackerModel::Gpb1`]) keeps one Gaussian (alpha\[n-1\], C\[n-1\]) and the mode
//! probabilities: the mode-conditioned predictions N(F alpha, F C F^T + Q_j) share their mean, so
//! their mixture is N(F alpha, F C F^T + sum_j c_j Q_j) exactly ([`gpb1_predict`]); the modes'
//! likelihoods N(nu; 0, S_j) at the one innovation nu give mu_j\[n\], and the update runs once,
//! from the prior the measurement selects, F C F^T + sum_j mu_j\[n\] Q_j (the moment-matched
//! prior of the modes' posterior weights, where GPB1 proper updates each mode and merges the
//! posteriors).

use super::config::ImmConfig;
use crate::Real;
use nalgebra::{Matrix6, Vector6};

/// F = [[I, delta I], [0, I]] (eq. StateEvolution).
pub(super) fn transition<T: Real>(slot_s: T) -> Matrix6<T> {
    let mut f = Matrix6::identity();
    for i in 0..3 {
        f[(i, i + 3)] = slot_s;
    }
    f
}

/// Q_1 - Q_0, what a velocity jump adds: [[delta^2/3 J, delta/2 J], [delta/2 J, J]]
/// ([`ImmConfig`]).
pub(super) fn jump_increment<T: Real>(c: &ImmConfig<T>, slot_s: T) -> Matrix6<T> {
    let mut q = Matrix6::zeros();
    for i in 0..3 {
        let j = c.jump_variance[i];
        q[(i, i)] = j * slot_s * slot_s / T::lit(3.0);
        q[(i, i + 3)] = j * slot_s * T::lit(0.5);
        q[(i + 3, i)] = j * slot_s * T::lit(0.5);
        q[(i + 3, i + 3)] = j;
    }
    q
}

/// Q_1 of the jump mode: Q_0 + [`jump_increment`].
pub(super) fn jump_noise<T: Real>(c: &ImmConfig<T>, slot_s: T) -> Matrix6<T> {
    Matrix6::from_diagonal(&c.quiet_noise) + jump_increment(c, slot_s)
}

/// GPB1's predicted mode probabilities c_j = sum_i p_ij mu_i and its prediction covariance
/// from the propagated posterior `fpf` = F C\[n-1\] F^T: sum_j c_j (F C F^T + Q_j) =
/// F C F^T + Q_0 + c_1 (Q_1 - Q_0), the mixture of the mode-conditioned predictions (exact: they
/// share the mean).
pub(super) fn gpb1_predict<T: Real>(
    c: &ImmConfig<T>,
    fpf: &Matrix6<T>,
    dq: &Matrix6<T>,
    mu: &[T; 2],
) -> ([T; 2], Matrix6<T>) {
    let m = markov(c);
    let c1 = m[0][1] * mu[0] + m[1][1] * mu[1];
    let p = fpf + Matrix6::from_diagonal(&c.quiet_noise) + dq * c1;
    ([T::one() - c1, c1], (p + p.transpose()) * T::lit(0.5))
}

/// One Gaussian: a mode's prediction or posterior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Gaussian<T: Real> {
    pub x: Vector6<T>,
    pub p: Matrix6<T>,
}

/// The moment-matched Gaussian of the mixture sum_j w_j N(g_j) (weights summing to 1). Out
/// of line: one copy for its three call sites.
#[inline(never)]
pub(super) fn combine<T: Real>(w: &[T; 2], g: &[Gaussian<T>; 2]) -> Gaussian<T> {
    let x = g[0].x * w[0] + g[1].x * w[1];
    let mut p = Matrix6::zeros();
    for (wj, gj) in w.iter().zip(g) {
        let d = gj.x - x;
        p += (gj.p + d * d.transpose()) * *wj;
    }
    Gaussian {
        x,
        p: (p + p.transpose()) * T::lit(0.5),
    }
}

/// The Markov matrix [[p00, p01], [p10, p11]].
fn markov<T: Real>(c: &ImmConfig<T>) -> [[T; 2]; 2] {
    [
        [T::one() - c.switch_prob, c.switch_prob],
        [T::one() - c.stay_prob, c.stay_prob],
    ]
}

/// IMM mixing and mode prediction. Returns the predicted mode probabilities c_j and the
/// mode predictions (x_j\[n|n-1\], P_j\[n|n-1\]) from the posteriors `post` with probabilities `mu`.
pub(super) fn imm_predict<T: Real>(
    c: &ImmConfig<T>,
    f: &Matrix6<T>,
    q_jump: &Matrix6<T>,
    mu: &[T; 2],
    post: &[Gaussian<T>; 2],
) -> ([T; 2], [Gaussian<T>; 2]) {
    let m = markov(c);
    let q = [Matrix6::from_diagonal(&c.quiet_noise), *q_jump];
    let mut cj = [T::zero(); 2];
    let mut pred = *post;
    for j in 0..2 {
        cj[j] = m[0][j] * mu[0] + m[1][j] * mu[1];
        // c_j >= min(p_0j, p_1j) mu-weighted > 0 unless both p_ij vanish (p11 = 0: then the jump
        // mode is entered only from the quiet mode, and c_1 = p01 mu_0 > 0 while mu_0 > 0).
        let w = if cj[j] > T::zero() {
            [m[0][j] * mu[0] / cj[j], m[1][j] * mu[1] / cj[j]]
        } else {
            [T::one(), T::zero()]
        };
        let mixed = combine(&w, post);
        let p = f * mixed.p * f.transpose() + q[j];
        pred[j] = Gaussian {
            x: f * mixed.x,
            p: (p + p.transpose()) * T::lit(0.5),
        };
    }
    (cj, pred)
}

/// Posterior mode probabilities mu_j proportional to c_j exp(ell_j), ell_j the mode's
/// log-likelihood up to a common constant (-(NIS_j + ln det S_j) / 2). Computed relative to the
/// largest term, so no exponential overflows; a mode probability below 1e-6 is lifted to 1e-6
/// (no mode dies: the next waypoint must be able to revive it).
pub(super) fn mode_probabilities<T: Real>(c: &[T; 2], ell: &[T; 2]) -> [T; 2] {
    let top = ell[0].at_least(ell[1]);
    let w = [c[0] * (ell[0] - top).exp(), c[1] * (ell[1] - top).exp()];
    let sum = w[0] + w[1];
    let floor = T::lit(1e-6);
    let mu1 = (w[1] / sum).at_least(floor).at_most(T::one() - floor);
    [T::one() - mu1, mu1]
}

/// ln sum_j c_j exp(ell_j), relative to the largest term (no exponential overflows): the
/// log-density of the IMM's predictive mixture from its modes' log-likelihoods `ell`.
pub(super) fn log_mixture<T: Real>(c: &[T; 2], ell: &[T; 2]) -> T {
    let top = ell[0].at_least(ell[1]);
    let sum = c[0] * (ell[0] - top).exp() + c[1] * (ell[1] - top).exp();
    top + sum.ln()
}
