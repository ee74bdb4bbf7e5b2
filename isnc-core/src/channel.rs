//! Line-of-sight channels and the secrecy rates.
//!
//! * h_k = beta0 / d_k a(q_k - q_b) (eq. ReceivedSignalModelI_LoS), the I-UAV -> GU k channel;
//! * h_be = beta0 / d_e a(q_e - q_b) (eq. EffectiveChannel), the effective wiretap channel after the
//!   E-UAV's MRC; the predicted h^_be\[n|n-1\] (eq. PredictedChannel) is the same formula at the
//!   predicted position;
//! * R_k = log2(1 + u_k |h_k^H w_k|^2 / (sum_{k' != k} u_k' |h_k^H w_k'|^2 + |h_k^H w_e|^2 + sigma_k^2))
//!   (eq. DownlinkRate);
//! * R_e^k = log2(1 + u_k M_e |h_be^H w_k|^2 / (M_e |h_be^H w_e|^2 + sigma_e^2))
//!   (eq. EavesdroppingUAVRate).

use crate::array::{direction_cosines, steering_from_cosines, Steering};
use crate::params::{Params, M_E, M_TX, TX_COLS, TX_ROWS};
use crate::{Error, Real, K_MAX};
use nalgebra::{SMatrix, Vector3};
use num_complex::Complex;

/// LoS channel from `from` to `to`: beta0 / |to - from| a(to - from).
///
/// Errors: those of [`direction_cosines`]; [`Error::NonFinite`] if beta0 / d is not finite (the
/// steering entries have modulus 1, so the channel is finite exactly when it is).
#[inline(always)]
pub fn los<T: Real>(beta0: T, from: &Vector3<T>, to: &Vector3<T>) -> Result<Steering<T>, Error> {
    let (u, v, d) = direction_cosines(&(to - from))?;
    let gain = crate::finite(beta0 / d, "channel amplitude beta0 / d")?;
    Ok(steering_from_cosines(u, v) * Complex::new(gain, T::zero()))
}

/// The Jacobian dh/dq of the LoS channel h(q) = beta0 / d a(q - `from`) at q = `to`
/// (16 x 3, column n the derivative along axis n), with dq = q - from, d = |dq|, (u, v) =
/// (dx, dy) / d and element (i, j) of a the phase -pi (i u + j v) (eq. UPASteeringVector):
///
///   dh_m / dq = h_m ( -dq / d^2 - j pi (i du/dq + j dv/dq) ),
///   du/dq = (e_x - u dq / d) / d,  dv/dq = (e_y - v dq / d) / d.
///
/// The first-order part of the wiretap channel's prediction error: h(q^ + e) = h(q^) + J e +
/// O(|e|^2) for a position error e (the uncertainty set of docs/design.md §4, "ISNC-E: an
/// uncertainty set shaped by the covariance"). Errors: those of [`los`].
pub fn los_jacobian<T: Real>(
    beta0: T,
    from: &Vector3<T>,
    to: &Vector3<T>,
) -> Result<SMatrix<Complex<T>, M_TX, 3>, Error> {
    Ok(los_with_jacobian(beta0, from, to)?.1)
}

/// The LoS channel ([`los`]) and its Jacobian ([`los_jacobian`]) together, the channel computed
/// once.
pub fn los_with_jacobian<T: Real>(
    beta0: T,
    from: &Vector3<T>,
    to: &Vector3<T>,
) -> Result<(Steering<T>, SMatrix<Complex<T>, M_TX, 3>), Error> {
    let dq = to - from;
    let h = los(beta0, from, to)?;
    let (u, v, d) = direction_cosines(&dq)?;
    let unit = dq / d;
    let du = (Vector3::x() - unit * u) / d;
    let dv = (Vector3::y() - unit * v) / d;
    let radial = -unit / d;
    let mut jac = SMatrix::<Complex<T>, M_TX, 3>::zeros();
    for i in 0..TX_ROWS {
        for j in 0..TX_COLS {
            let m = i * TX_COLS + j;
            let (fi, fj) = (T::lit(i as f64), T::lit(j as f64));
            for n in 0..3 {
                let phase = -T::pi() * (fi * du[n] + fj * dv[n]);
                jac[(m, n)] = h[m] * Complex::new(radial[n], phase);
            }
        }
    }
    Ok((h, jac))
}

/// The precoding decision of one slot: which users are served (u_k), their beams w_k and the AN
/// beam w_e. Beams of unserved users are ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Precoders<T: Real> {
    /// u_k: user k is served this slot.
    pub served: [bool; K_MAX],
    /// w_k, one per user (transmit power |w_k|^2 in W).
    pub w: [Steering<T>; K_MAX],
    /// The AN beam w_e.
    pub w_e: Steering<T>,
}

impl<T: Real> Precoders<T> {
    /// The same precoders in another scalar type (each entry rounded once; exact from `f32`
    /// to `f64`).
    pub fn cast<U: Real>(&self) -> Precoders<U> {
        Precoders {
            served: self.served,
            w: self.w.each_ref().map(crate::array::cast_steering),
            w_e: crate::array::cast_steering(&self.w_e),
        }
    }

    /// Nobody served and all power `p` as AN along the unit-norm direction `beam`
    /// (w_e = [`Precoders::jam_beam`]).
    pub fn jam_only(beam: &Steering<T>, p: T) -> Self {
        Self {
            served: [false; K_MAX],
            w: [Steering::zeros(); K_MAX],
            w_e: Self::jam_beam(beam, p),
        }
    }

    /// The AN beam of [`Precoders::jam_only`]: w_e = sqrt(p) beam / ||beam||, the zero beam for
    /// a zero `beam`.
    pub fn jam_beam(beam: &Steering<T>, p: T) -> Steering<T> {
        let n = beam.norm_squared().root();
        if n > T::zero() {
            beam * Complex::new(p.root() / n, T::zero())
        } else {
            Steering::zeros()
        }
    }

    /// Total transmit power sum_k u_k |w_k|^2 + |w_e|^2 (C1 of eq. ProblemFormulation).
    pub fn power(&self) -> T {
        let mut p = self.w_e.norm_squared();
        for (s, w) in self.served.iter().zip(self.w.iter()) {
            if *s {
                p += w.norm_squared();
            }
        }
        p
    }

    /// Number of served users.
    pub fn served_count(&self) -> usize {
        self.served.iter().filter(|s| **s).count()
    }
}

/// SINR of user `k` with channel `h_k` (the argument of log2(1 + .) in eq. DownlinkRate).
/// Zero when `k` is not served or out of range.
pub fn user_sinr<T: Real>(h_k: &Steering<T>, k: usize, pre: &Precoders<T>, noise: T) -> T {
    if k >= K_MAX || !pre.served[k] {
        return T::zero();
    }
    let signal = h_k.dotc(&pre.w[k]).norm_sqr();
    let mut interference = h_k.dotc(&pre.w_e).norm_sqr() + noise;
    for (j, (s, w)) in pre.served.iter().zip(pre.w.iter()).enumerate() {
        if *s && j != k {
            interference += h_k.dotc(w).norm_sqr();
        }
    }
    signal / interference
}

/// Achievable rate R_k (bit/s/Hz) of user `k` (eq. DownlinkRate).
pub fn user_rate<T: Real>(h_k: &Steering<T>, k: usize, pre: &Precoders<T>, noise: T) -> T {
    (T::one() + user_sinr(h_k, k, pre, noise)).log2()
}

/// Leakage rate R_e^k (bit/s/Hz) of user `k` to an E-UAV with effective channel `h_be`
/// (eq. EavesdroppingUAVRate; the E-UAV cancels the other users' signals, the worst case).
pub fn leakage_rate<T: Real>(h_be: &Steering<T>, k: usize, pre: &Precoders<T>, noise_eve: T) -> T {
    if k >= K_MAX || !pre.served[k] {
        return T::zero();
    }
    let me = T::lit(M_E as f64);
    let s = me * h_be.dotc(&pre.w[k]).norm_sqr();
    let an = me * h_be.dotc(&pre.w_e).norm_sqr() + noise_eve;
    (T::one() + s / an).log2()
}

/// All users' channels h_k from the I-UAV at `q_b` (entries past `params.users` are zero).
pub fn user_channels<T: Real>(
    params: &Params<T>,
    q_b: &Vector3<T>,
    users: &[Vector3<T>; K_MAX],
) -> Result<[Steering<T>; K_MAX], Error> {
    let mut h = [Steering::zeros(); K_MAX];
    user_channels_into(params, q_b, users, &mut h)?;
    Ok(h)
}

/// [`user_channels`] written into `h` (no copy of the K_MAX channels through the stack); on an
/// error `h` holds the channels computed so far.
pub fn user_channels_into<T: Real>(
    params: &Params<T>,
    q_b: &Vector3<T>,
    users: &[Vector3<T>; K_MAX],
    h: &mut [Steering<T>; K_MAX],
) -> Result<(), Error> {
    for (k, (hk, q)) in h.iter_mut().zip(users.iter()).enumerate() {
        *hk = if k < params.users {
            los(params.beta0, q_b, q)?
        } else {
            Steering::zeros()
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn los_gain_is_beta0_squared_m_over_d_squared() {
        let p = Params::<f64>::table_i();
        let h = los(
            p.beta0,
            &Vector3::new(0.0, 0.0, 100.0),
            &Vector3::new(30.0, 40.0, 100.0),
        )
        .unwrap();
        // |h|^2 = beta0^2 M / d^2 with d = 50
        assert!((h.norm_squared() - 1e-5 * 16.0 / 2500.0).abs() < 1e-18);
    }

    #[test]
    fn the_jacobian_is_the_channels_central_difference() {
        let p = Params::<f64>::table_i();
        let from = Vector3::new(250.0, 250.0, 75.0);
        for to in [
            Vector3::new(230.0, 290.0, 95.0),
            Vector3::new(262.0, 244.0, 60.0),
            Vector3::new(400.0, 90.0, 100.0),
        ] {
            let jac = los_jacobian(p.beta0, &from, &to).unwrap();
            let step = 1e-4;
            for n in 0..3 {
                let mut e = Vector3::zeros();
                e[n] = step;
                let fd = (los(p.beta0, &from, &(to + e)).unwrap()
                    - los(p.beta0, &from, &(to - e)).unwrap())
                    / Complex::new(2.0 * step, 0.0);
                let err = (fd - jac.column(n)).norm() / jac.column(n).norm();
                assert!(err < 1e-7, "axis {n} at {to:?}: relative error {err:e}");
            }
        }
    }

    #[test]
    fn rates_match_hand_computation() {
        // One user, w_1 = h/|h| sqrt(P): SINR = P |h|^2 / (|h^H w_e|^2 + sigma^2).
        let p = Params::<f64>::table_i();
        let qb = Vector3::new(250.0, 250.0, 75.0);
        let h = los(p.beta0, &qb, &Vector3::new(200.0, 300.0, 0.0)).unwrap();
        let mut pre = Precoders::jam_only(&Steering::zeros(), 0.0);
        pre.served[0] = true;
        pre.w[0] = h * Complex::new(0.5f64.sqrt() / h.norm(), 0.0);
        let sinr = user_sinr(&h, 0, &pre, p.noise_user);
        let expect = 0.5 * h.norm_squared() / p.noise_user;
        assert!((sinr / expect - 1.0).abs() < 1e-12);
        assert!((user_rate(&h, 0, &pre, p.noise_user) - (1.0 + expect).log2()).abs() < 1e-9);
        // Unserved users have zero rate; the leakage to a co-located E-UAV equals M_e |h^H w|^2 / sigma_e^2.
        assert_eq!(user_rate(&h, 1, &pre, p.noise_user), 0.0);
        let le = leakage_rate(&h, 0, &pre, p.noise_eve);
        let expect = (1.0 + 16.0 * h.dotc(&pre.w[0]).norm_sqr() / p.noise_eve).log2();
        assert!((le - expect).abs() < 1e-9);
        assert!((pre.power() - 0.5).abs() < 1e-12);
    }
}
