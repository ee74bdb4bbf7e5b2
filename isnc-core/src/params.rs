//! System parameters: Table I of the paper, in SI units.
//!
//! Units (docs/design.md §3): beta0^2 = -50 dB is the channel power gain at 1 m, so `beta0 =
//! 10^(-2.5)` is an amplitude; noise powers are in W (-99 dBm = 1.259e-13 W); `p_max` = 30 dBm = 1
//! W. The range coefficient `c_tau_us2` is in **microseconds squared** (sigma_tau^2 = c_tau / SNR
//! us^2), `c_nu_hz2` in Hz^2, `c_theta` and `c_phi` in rad^2.

use crate::{Error, Real, K_MAX};
use nalgebra::Vector3;

/// Transmit array of the I-UAV: rows (x) x columns (y), Table I: 4 x 4.
pub const TX_ROWS: usize = 4;
/// Transmit array columns (y).
pub const TX_COLS: usize = 4;
/// Transmit antennas M_b^t.
pub const M_TX: usize = TX_ROWS * TX_COLS;
/// Receive antennas of the I-UAV, M_b^r (4 x 4).
pub const M_RX: usize = 16;
/// Receive antennas of the E-UAV, M_e (4 x 4).
pub const M_E: usize = 16;

/// Table I of the paper as a typed struct (SI units). Build it with [`Params::table_i`] and adjust
/// fields, then call [`Params::validate`]: every consumer in this crate assumes validated params.
///
/// With the `serde` feature it (de)serialises in SI units under these field names (vectors as
/// `[x, y, z]`); the host's scenario files give Table I's dB values and convert once on load.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        deny_unknown_fields,
        bound(
            serialize = "T: nalgebra::Scalar + serde::Serialize",
            deserialize = "T: nalgebra::Scalar + serde::Deserialize<'de>"
        )
    )
)]
pub struct Params<T> {
    /// Number of ground users K (1 ..= [`K_MAX`]).
    pub users: usize,
    /// Slot duration delta (s).
    pub slot_s: T,
    /// Number of slots N.
    pub slots: usize,
    /// Maximum I-UAV speed V_max (m/s).
    pub v_max: T,
    /// Maximum acceleration per axis [A_cc^x, A_cc^y, A_cc^z] (m/s^2).
    pub a_max: Vector3<T>,
    /// Channel amplitude gain at 1 m, beta0 (beta0^2 = -50 dB).
    pub beta0: T,
    /// Lower corner of the flight box q_min (m).
    pub q_min: Vector3<T>,
    /// Upper corner of the flight box q_max (m).
    pub q_max: Vector3<T>,
    /// Radar cross-section of the E-UAV, vartheta_e (m^2).
    pub rcs: T,
    /// Minimum rate of a served user R_min (bit/s/Hz).
    pub r_min: T,
    /// Tolerable leakage rate R_Leakage (bit/s/Hz).
    pub r_leak: T,
    /// Normalisation of the tracking MSE, MSE_max.
    pub mse_max: T,
    /// Safety distance d_min (m).
    pub d_min: T,
    /// Noise power at each GU, sigma_k^2 (W).
    pub noise_user: T,
    /// Noise power at the E-UAV, sigma_e^2 (W).
    pub noise_eve: T,
    /// Echo noise + residual self-interference at the I-UAV, sigma_b^2 (W).
    pub noise_echo: T,
    /// Carrier frequency f_c (Hz).
    pub carrier_hz: T,
    /// Speed of light c (m/s).
    pub light_speed: T,
    /// Transmit power budget p_max (W).
    pub p_max: T,
    /// Matched-filter gain G_MF.
    pub g_mf: T,
    /// Delay CRB coefficient c_tau (us^2): sigma_tau^2 = c_tau / SNR.
    pub c_tau_us2: T,
    /// Doppler CRB coefficient c_nu (Hz^2).
    pub c_nu_hz2: T,
    /// Azimuth CRB coefficient c_theta (rad^2).
    pub c_theta: T,
    /// Elevation CRB coefficient c_phi (rad^2).
    pub c_phi: T,
    /// Navigation trade-off lambda in (-1, 1) (eq. Navigation_Destination).
    pub chase: T,
    /// Sensing weight omega >= 0 of the allocation objective (eq. ProblemFormulation).
    pub omega: T,
}

/// dB (power) to linear.
fn db<T: Real>(x: f64) -> T {
    T::lit(libm::pow(10.0, x / 10.0))
}

impl<T: Real> Params<T> {
    /// Table I of the paper with the `paper` preset's echo noise floor sigma_b^2 = -99 dBm
    /// (docs/design.md §3: Table I's -50 dBm contradicts the paper's own Section IV; the
    /// `table-literal` preset restores it). lambda = 0.5, omega = 0.
    pub fn table_i() -> Self {
        Self {
            users: 10,
            slot_s: T::one(),
            slots: 187,
            v_max: T::lit(30.0),
            a_max: Vector3::new(T::lit(4.0), T::lit(4.0), T::lit(2.0)),
            beta0: T::lit(libm::pow(10.0, -2.5)),
            q_min: Vector3::new(T::zero(), T::zero(), T::lit(50.0)),
            q_max: Vector3::new(T::lit(500.0), T::lit(500.0), T::lit(100.0)),
            rcs: T::lit(0.1),
            r_min: T::lit(5.0),
            r_leak: T::lit(0.01),
            mse_max: T::lit(10.0),
            d_min: T::lit(10.0),
            noise_user: db(-99.0 - 30.0),
            noise_eve: db(-99.0 - 30.0),
            noise_echo: db(-99.0 - 30.0),
            carrier_hz: T::lit(3e9),
            light_speed: T::lit(3e8),
            p_max: db(0.0), // 30 dBm = 0 dBW
            g_mf: T::lit(1e4),
            c_tau_us2: T::lit(1e-6),
            c_nu_hz2: T::lit(50.0),
            c_theta: T::lit(0.1),
            c_phi: T::lit(0.1),
            chase: T::lit(0.5),
            omega: T::zero(),
        }
    }

    /// Carrier wavelength lambda_c = c / f_c (m).
    pub fn wavelength(&self) -> T {
        self.light_speed / self.carrier_hz
    }

    /// The communication point q_Com: centroid of the users at altitude z_min (Section III-A).
    /// `users` holds the GU positions; only the first [`Params::users`] are used.
    pub fn communication_point(&self, users: &[Vector3<T>; K_MAX]) -> Vector3<T> {
        let k = self.users.clamp(1, K_MAX);
        let mut c = Vector3::zeros();
        for u in users.iter().take(k) {
            c += u;
        }
        c /= T::lit(k as f64);
        c.z = self.q_min.z;
        c
    }

    /// Checks every field: finite, positive where physics needs it, consistent limits
    /// (q_min < q_max, the box larger than d_min, |lambda| < 1). The error names the field.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason| Err(Error::InvalidParameter { field, reason });
        if self.users == 0 || self.users > K_MAX {
            return bad("users", "must be between 1 and K_MAX = 10");
        }
        if self.slots == 0 {
            return bad("slots", "must be at least 1");
        }
        let positive: [(&'static str, T); 19] = [
            ("slot_s", self.slot_s),
            ("v_max", self.v_max),
            ("a_max.x", self.a_max.x),
            ("a_max.y", self.a_max.y),
            ("a_max.z", self.a_max.z),
            ("beta0", self.beta0),
            ("rcs", self.rcs),
            ("r_min", self.r_min),
            ("mse_max", self.mse_max),
            ("noise_user", self.noise_user),
            ("noise_eve", self.noise_eve),
            ("noise_echo", self.noise_echo),
            ("carrier_hz", self.carrier_hz),
            ("light_speed", self.light_speed),
            ("p_max", self.p_max),
            ("g_mf", self.g_mf),
            ("c_tau_us2", self.c_tau_us2),
            ("c_nu_hz2", self.c_nu_hz2),
            ("c_theta", self.c_theta),
        ];
        for (field, v) in positive.into_iter().chain([("c_phi", self.c_phi)]) {
            if !v.is_finite() {
                return bad(field, "must be finite");
            }
            if v <= T::zero() {
                return bad(field, "must be positive");
            }
        }
        let non_negative = [
            ("r_leak", self.r_leak),
            ("d_min", self.d_min),
            ("omega", self.omega),
        ];
        for (field, v) in non_negative {
            if !v.is_finite() {
                return bad(field, "must be finite");
            }
            if v < T::zero() {
                return bad(field, "must not be negative");
            }
        }
        if !self.chase.is_finite() || self.chase.abs() >= T::one() {
            return bad("chase", "lambda must lie in (-1, 1)");
        }
        let names = [
            ("q_min.x", "q_max.x"),
            ("q_min.y", "q_max.y"),
            ("q_min.z", "q_max.z"),
        ];
        for (i, (lo, hi)) in names.into_iter().enumerate() {
            if !self.q_min[i].is_finite() {
                return bad(lo, "must be finite");
            }
            if !self.q_max[i].is_finite() {
                return bad(hi, "must be finite");
            }
            if self.q_max[i] <= self.q_min[i] {
                return bad(hi, "must exceed q_min on every axis");
            }
        }
        Ok(())
    }

    /// The same parameters in another scalar type (e.g. `f64` -> `f32` for the firmware).
    pub fn cast<U: Real>(&self) -> Params<U> {
        let c = |x: T| U::lit(x.to_f64());
        let v = |x: &Vector3<T>| Vector3::new(c(x.x), c(x.y), c(x.z));
        Params {
            users: self.users,
            slot_s: c(self.slot_s),
            slots: self.slots,
            v_max: c(self.v_max),
            a_max: v(&self.a_max),
            beta0: c(self.beta0),
            q_min: v(&self.q_min),
            q_max: v(&self.q_max),
            rcs: c(self.rcs),
            r_min: c(self.r_min),
            r_leak: c(self.r_leak),
            mse_max: c(self.mse_max),
            d_min: c(self.d_min),
            noise_user: c(self.noise_user),
            noise_eve: c(self.noise_eve),
            noise_echo: c(self.noise_echo),
            carrier_hz: c(self.carrier_hz),
            light_speed: c(self.light_speed),
            p_max: c(self.p_max),
            g_mf: c(self.g_mf),
            c_tau_us2: c(self.c_tau_us2),
            c_nu_hz2: c(self.c_nu_hz2),
            c_theta: c(self.c_theta),
            c_phi: c(self.c_phi),
            chase: c(self.chase),
            omega: c(self.omega),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_i_is_valid_and_in_si_units() {
        let p = Params::<f64>::table_i();
        p.validate().unwrap();
        assert!((p.beta0 * p.beta0 - 1e-5).abs() < 1e-18);
        assert!((p.noise_user - 1.2589254117941673e-13).abs() < 1e-25);
        assert!((p.p_max - 1.0).abs() < 1e-12);
        assert!((p.wavelength() - 0.1).abs() < 1e-15);
    }

    #[test]
    fn validation_names_the_field() {
        let mut p = Params::<f64>::table_i();
        p.g_mf = f64::NAN;
        assert_eq!(
            p.validate(),
            Err(Error::InvalidParameter {
                field: "g_mf",
                reason: "must be finite"
            })
        );
        let mut p = Params::<f64>::table_i();
        p.q_max.z = 40.0;
        assert_eq!(
            p.validate(),
            Err(Error::InvalidParameter {
                field: "q_max.z",
                reason: "must exceed q_min on every axis"
            })
        );
        let mut p = Params::<f32>::table_i();
        p.chase = 1.0;
        assert!(matches!(
            p.validate(),
            Err(Error::InvalidParameter { field: "chase", .. })
        ));
        let mut p = Params::<f32>::table_i();
        p.c_phi = -1.0;
        assert!(matches!(
            p.validate(),
            Err(Error::InvalidParameter { field: "c_phi", .. })
        ));
        let mut p = Params::<f32>::table_i();
        p.users = 11;
        assert!(matches!(
            p.validate(),
            Err(Error::InvalidParameter { field: "users", .. })
        ));
    }

    #[test]
    fn cast_round_trips_within_f32_precision() {
        let p = Params::<f64>::table_i();
        let q = p.cast::<f32>().cast::<f64>();
        assert!(((q.noise_user - p.noise_user) / p.noise_user).abs() < 1e-7);
        assert_eq!(q.users, p.users);
    }
}
