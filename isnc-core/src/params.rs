//! System parameters: Table I of the paper, in SI units.
//!
//! Units (docs/design.md §3): beta0^2 = -50 dB is the channel power gain at 1 m, so `beta0 =
//! 10^(-2.5)` is an amplitude; noise powers are in W (-99 dBm = 1.259e-13 W); `p_max` = 30 dBm = 1
//! W. The range coefficient `c_tau_us2` is in **microseconds squared** (sigma_tau^2 = c_tau / SNR
//! us^2), `c_nu_hz2` in Hz^2, `c_theta` and `c_phi` in rad^2.
//!
//! **Written once.** Every field of Table I is declared in one list below (its doc, its unit,
//! its value in Table I, its admissible range and, where the file form differs from SI, its key
//! and unit in a scenario file); the struct, [`Params::table_i`], [`Params::cast`], the
//! validation and the recording's wire format ([`crate::recording`]) are all made from that
//! list. The trade-off parameters lambda and omega, which Table I gives as ranges, are the
//! mission's ([`crate::mission::Mission`]).
//!
//! **File form** (the `serde` feature): the field names below in SI units, except the powers,
//! which a scenario file gives as Table I prints them: `beta0_sq_db` (beta0^2 in dB) and
//! `noise_user_dbm`, `noise_eve_dbm`, `noise_echo_dbm`, `p_max_dbm` (dBm); vectors as
//! `[x, y, z]`. The adapters convert on load ([`db`]).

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

/// The admissible range of a field of Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Range {
    /// A count between 1 and [`K_MAX`] (the users).
    Users,
    /// A count of at least 1.
    AtLeastOne,
    /// Finite and > 0.
    Positive,
    /// Finite and >= 0.
    NonNegative,
    /// Finite.
    Finite,
}

/// What a pass over the fields of Table I does with each (the wire format's reader and
/// writer): a count (`users`, `slots`) or a real, in the order of the list.
pub(crate) trait Visit<T> {
    /// A count field.
    fn count(&mut self, x: &mut usize);
    /// A real field (a vector field is three, x, y, z).
    fn real(&mut self, x: &mut T);
}

/// A field of kind `count`, `real` or `vector` in another scalar type `U`.
macro_rules! field_cast {
    (count, $x:expr, $u:ty) => {
        $x
    };
    (real, $x:expr, $u:ty) => {
        <$u>::lit($x.to_f64())
    };
    (vector, $x:expr, $u:ty) => {
        $x.map(|c| <$u>::lit(c.to_f64()))
    };
}

/// Table I's value of a field: a count, a real (`f64`) or `[x, y, z]`.
macro_rules! field_value {
    (count, $v:expr) => {
        $v
    };
    (real, $v:expr) => {
        T::lit($v)
    };
    (vector, $v:expr) => {{
        let v: [f64; 3] = $v;
        Vector3::new(T::lit(v[0]), T::lit(v[1]), T::lit(v[2]))
    }};
}

/// One pass of a [`Visit`] over a field.
macro_rules! field_visit {
    (count, $x:expr, $v:expr) => {
        $v.count(&mut $x)
    };
    (real, $x:expr, $v:expr) => {
        $v.real(&mut $x)
    };
    (vector, $x:expr, $v:expr) => {
        for c in $x.iter_mut() {
            $v.real(c);
        }
    };
}

/// The range check of a field, naming it (vector components as `name.x`, `.y`, `.z`).
macro_rules! field_check {
    (count, $x:expr, $name:expr, $range:expr) => {
        check_count($x, $name, $range)?
    };
    (real, $x:expr, $name:expr, $range:expr) => {
        check_real($x, $name, $range)?
    };
    (vector, $x:expr, $name:expr, $range:expr) => {{
        check_real($x.x, concat!($name, ".x"), $range)?;
        check_real($x.y, concat!($name, ".y"), $range)?;
        check_real($x.z, concat!($name, ".z"), $range)?;
    }};
}

/// The list of Table I's fields, once: `doc, name: type [kind] = Table I value, range [, file
/// key and its serde adapter]`, the kind `count`, `real` or `vector` saying how a field is
/// cast, read and written. Makes [`Params`] and everything that enumerates its fields.
macro_rules! table_i {
    ($(
        $(#[doc = $doc:literal])*
        $name:ident : $ty:ty [$kind:ident] = $value:expr, $range:ident $(, file $key:literal with $with:literal)?;
    )*) => {
        /// Table I of the paper as a typed struct (SI units). Build it with
        /// [`Params::table_i`] (or load it from a scenario file) and adjust fields, then call
        /// [`Params::validate`]: every consumer in this crate assumes validated params.
        ///
        /// With the `serde` feature it (de)serialises in its file form (module docs): the
        /// field names in SI units, the powers in dB / dBm under the keys
        /// [`Params::file_key`] names.
        #[derive(Debug, Clone, Copy, PartialEq)]
        #[cfg_attr(
            feature = "serde",
            derive(serde::Serialize, serde::Deserialize),
            serde(
                deny_unknown_fields,
                bound(
                    serialize = "T: Real + serde::Serialize",
                    deserialize = "T: Real + serde::Deserialize<'de>"
                )
            )
        )]
        pub struct Params<T> {
            $(
                $(#[doc = $doc])*
                $(#[cfg_attr(feature = "serde", serde(rename = $key, with = $with))])?
                pub $name: $ty,
            )*
        }

        impl<T: Real> Params<T> {
            /// Table I of the paper as printed, but for the echo noise floor: sigma_b^2 =
            /// -99 dBm, the users' thermal floor (ideal self-interference cancellation, the
            /// `ideal-sic` preset). Table I's -50 dBm is the `table-literal` preset; the
            /// default `paper` preset's -85 dBm is chosen by the calibration map
            /// (docs/design.md §3).
            pub fn table_i() -> Self {
                Self { $($name: field_value!($kind, $value),)* }
            }

            /// The same parameters in another scalar type (e.g. `f64` -> `f32` for the
            /// firmware), each real rounded once.
            pub fn cast<U: Real>(&self) -> Params<U> {
                Params { $($name: field_cast!($kind, self.$name, U),)* }
            }

            /// The key of field `field` in a scenario file (its name unless the file gives it
            /// in dB: `beta0` is `beta0_sq_db`, `noise_user` is `noise_user_dbm`, ...); a vector
            /// component `a_max.x` is the key of `a_max`.
            pub fn file_key(field: &str) -> &str {
                let name = field.split('.').next().unwrap_or(field);
                $($(if name == stringify!($name) {
                    return $key;
                })?)*
                name
            }

            /// Every field in the list's order (the wire format's reader and writer).
            pub(crate) fn visit(&mut self, v: &mut impl Visit<T>) {
                $(field_visit!($kind, self.$name, v);)*
            }

            /// Each field in its range, the first failure naming the field.
            fn check_fields(&self) -> Result<(), Error> {
                $(field_check!($kind, self.$name, stringify!($name), Range::$range);)*
                Ok(())
            }
        }
    };
}

table_i! {
    /// Number of ground users K (1 ..= [`K_MAX`]).
    users: usize [count] = 10, Users;
    /// Slot duration delta (s).
    slot_s: T [real] = 1.0, Positive;
    /// Number of slots N.
    slots: usize [count] = 187, AtLeastOne;
    /// Maximum I-UAV speed V_max (m/s).
    v_max: T [real] = 30.0, Positive;
    /// Maximum acceleration per axis [A_cc^x, A_cc^y, A_cc^z] (m/s^2).
    a_max: Vector3<T> [vector] = [4.0, 4.0, 2.0], Positive;
    /// Channel amplitude gain at 1 m, beta0 (beta0^2 = -50 dB).
    beta0: T [real] = libm::pow(10.0, -2.5), Positive, file "beta0_sq_db" with "db::amplitude";
    /// Lower corner of the flight box q_min (m).
    q_min: Vector3<T> [vector] = [0.0, 0.0, 50.0], Finite;
    /// Upper corner of the flight box q_max (m).
    q_max: Vector3<T> [vector] = [500.0, 500.0, 100.0], Finite;
    /// Radar cross-section of the E-UAV, vartheta_e (m^2).
    rcs: T [real] = 0.1, Positive;
    /// Minimum rate of a served user R_min (bit/s/Hz).
    r_min: T [real] = 5.0, Positive;
    /// Tolerable leakage rate R_Leakage (bit/s/Hz).
    r_leak: T [real] = 0.01, NonNegative;
    /// Normalisation of the tracking MSE, MSE_max.
    mse_max: T [real] = 10.0, Positive;
    /// Safety distance d_min (m).
    d_min: T [real] = 10.0, NonNegative;
    /// Noise power at each GU, sigma_k^2 (W; -99 dBm).
    noise_user: T [real] = db::watts(-99.0), Positive, file "noise_user_dbm" with "db::power";
    /// Noise power at the E-UAV, sigma_e^2 (W; -99 dBm).
    noise_eve: T [real] = db::watts(-99.0), Positive, file "noise_eve_dbm" with "db::power";
    /// Echo noise + residual self-interference at the I-UAV, sigma_b^2 (W).
    noise_echo: T [real] = db::watts(-99.0), Positive, file "noise_echo_dbm" with "db::power";
    /// Carrier frequency f_c (Hz).
    carrier_hz: T [real] = 3e9, Positive;
    /// Speed of light c (m/s).
    light_speed: T [real] = 3e8, Positive;
    /// Transmit power budget p_max (W; 30 dBm).
    p_max: T [real] = db::watts(30.0), Positive, file "p_max_dbm" with "db::power";
    /// Matched-filter gain G_MF.
    g_mf: T [real] = 1e4, Positive;
    /// Delay CRB coefficient c_tau (us^2): sigma_tau^2 = c_tau / SNR.
    c_tau_us2: T [real] = 1e-6, Positive;
    /// Doppler CRB coefficient c_nu (Hz^2).
    c_nu_hz2: T [real] = 50.0, Positive;
    /// Azimuth CRB coefficient c_theta (rad^2).
    c_theta: T [real] = 0.1, Positive;
    /// Elevation CRB coefficient c_phi (rad^2).
    c_phi: T [real] = 0.1, Positive;
}

fn invalid(field: &'static str, reason: &'static str) -> Error {
    Error::InvalidParameter { field, reason }
}

fn check_count(x: usize, name: &'static str, range: Range) -> Result<(), Error> {
    match range {
        Range::Users if x == 0 || x > K_MAX => {
            Err(invalid(name, "must be between 1 and K_MAX = 10"))
        }
        Range::AtLeastOne if x == 0 => Err(invalid(name, "must be at least 1")),
        _ => Ok(()),
    }
}

fn check_real<T: Real>(x: T, name: &'static str, range: Range) -> Result<(), Error> {
    if !x.is_finite() {
        return Err(invalid(name, "must be finite"));
    }
    match range {
        Range::Positive if x <= T::zero() => Err(invalid(name, "must be positive")),
        Range::NonNegative if x < T::zero() => Err(invalid(name, "must not be negative")),
        _ => Ok(()),
    }
}

impl<T: Real> Params<T> {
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
    /// (q_min < q_max on every axis, the flight box above the ground, where the GUs are:
    /// q_min.z > 0). The error names the field.
    pub fn validate(&self) -> Result<(), Error> {
        self.check_fields()?;
        let names = [
            ("q_min.x", "q_max.x"),
            ("q_min.y", "q_max.y"),
            ("q_min.z", "q_max.z"),
        ];
        for (i, (_, hi)) in names.into_iter().enumerate() {
            if self.q_max[i] <= self.q_min[i] {
                return Err(invalid(hi, "must exceed q_min on every axis"));
            }
        }
        if self.q_min.z <= T::zero() {
            return Err(invalid(
                "q_min.z",
                "the flight box must lie above the GUs on the ground (z = 0)",
            ));
        }
        Ok(())
    }
}

/// The file form's power units: Table I gives beta0^2 in dB and the noise powers and p_max in
/// dBm; the struct holds the amplitude beta0 and watts. The `serde` adapters convert on load
/// (and back on save).
pub mod db {
    /// dBm to W: 10^((dBm - 30) / 10).
    pub fn watts(dbm: f64) -> f64 {
        libm::pow(10.0, (dbm - 30.0) / 10.0)
    }

    /// W to dBm: 10 log10(W) + 30.
    pub fn dbm(watts: f64) -> f64 {
        10.0 * libm::log10(watts) + 30.0
    }

    /// The `serde` adapter of a power given in dBm.
    #[cfg(feature = "serde")]
    pub mod power {
        use crate::Real;
        use serde::{Deserialize, Deserializer, Serializer};

        /// Writes the power in dBm.
        pub fn serialize<T: Real, S: Serializer>(x: &T, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_f64(super::dbm(x.to_f64()))
        }

        /// Reads a power in dBm as W.
        pub fn deserialize<'de, T: Real, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
            Ok(T::lit(super::watts(f64::deserialize(d)?)))
        }
    }

    /// The `serde` adapter of the channel gain at 1 m, given as beta0^2 in dB.
    #[cfg(feature = "serde")]
    pub mod amplitude {
        use crate::Real;
        use serde::{Deserialize, Deserializer, Serializer};

        /// Writes beta0^2 in dB, 20 log10(beta0).
        pub fn serialize<T: Real, S: Serializer>(x: &T, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_f64(20.0 * libm::log10(x.to_f64()))
        }

        /// Reads beta0^2 in dB as the amplitude beta0 = 10^(dB / 20).
        pub fn deserialize<'de, T: Real, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
            Ok(T::lit(libm::pow(10.0, f64::deserialize(d)? / 20.0)))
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
        assert_eq!((p.users, p.slots), (10, 187));
        assert_eq!(p.a_max, Vector3::new(4.0, 4.0, 2.0));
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
        let mut p = Params::<f64>::table_i();
        p.a_max.y = -1.0;
        assert_eq!(
            p.validate(),
            Err(Error::InvalidParameter {
                field: "a_max.y",
                reason: "must be positive"
            })
        );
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
        let mut p = Params::<f32>::table_i();
        p.q_min.z = 0.0;
        assert!(matches!(
            p.validate(),
            Err(Error::InvalidParameter {
                field: "q_min.z",
                ..
            })
        ));
        let mut p = Params::<f32>::table_i();
        p.r_leak = -0.1;
        assert!(matches!(
            p.validate(),
            Err(Error::InvalidParameter {
                field: "r_leak",
                reason: "must not be negative"
            })
        ));
    }

    #[test]
    fn cast_round_trips_within_f32_precision() {
        let p = Params::<f64>::table_i();
        let q = p.cast::<f32>().cast::<f64>();
        assert!(((q.noise_user - p.noise_user) / p.noise_user).abs() < 1e-7);
        assert_eq!(q.users, p.users);
        assert!((q.a_max - p.a_max).norm() < 1e-6);
    }

    #[test]
    fn file_keys_name_the_db_fields() {
        assert_eq!(Params::<f64>::file_key("beta0"), "beta0_sq_db");
        assert_eq!(Params::<f64>::file_key("noise_echo"), "noise_echo_dbm");
        assert_eq!(Params::<f64>::file_key("a_max.z"), "a_max");
        assert_eq!(Params::<f64>::file_key("g_mf"), "g_mf");
    }

    #[test]
    fn db_conversions_invert() {
        for dbm in [-99.0, -85.0, -50.0, 0.0, 30.0] {
            assert!((db::dbm(db::watts(dbm)) - dbm).abs() < 1e-12, "{dbm}");
        }
        assert_eq!(db::watts(30.0), 1.0);
    }
}
