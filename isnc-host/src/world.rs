//! The simulated world: ground truth the I-UAV never sees.
//!
//! * The E-UAV flies its [`Route`] at z_min; slot n is at t = n delta (slot 0 is the time of the
//!   initial estimate).
//! * Echo measurements are drawn as the paper models them (eq. MeautrementModel_II): additive
//!   Gaussian noise on (range, range rate, azimuth, sin(phi)) with variances c_i / SNR at the TRUE
//!   geometry and the AN beam actually transmitted (eq. MFsnr). An echo with no signal (SNR = 0)
//!   is not detected.
//! * True channels h_k and h_be for judging rates and leakage.
//! * Faults ([`Faults`], all off by default): missed echoes, heavy-tailed outliers, an error on
//!   the I-UAV's own INS state, a burst of lost slots, and an E-UAV manoeuvre outside the
//!   constant-velocity model (a sharp detour, a speed change).

use crate::error::Result;
use crate::route::Route;
use crate::scenario::Scenario;
use isnc_core::array::Steering;
use isnc_core::channel;
use isnc_core::params::Params;
use isnc_core::sensing::{self, AzimuthModel};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::Measurement;
use isnc_core::K_MAX;
use nalgebra::{Matrix6, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Faults injected by the world. The default injects none.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Probability that a slot's echo is not detected.
    pub missed_echo_prob: f64,
    /// Probability that a detected echo is an outlier: its noise is scaled by `outlier_scale`
    /// and drawn from a Student-t with 2 degrees of freedom (heavy-tailed).
    pub outlier_prob: f64,
    /// Noise scale of outliers (x the modelled sd).
    pub outlier_scale: f64,
    /// Standard deviation of the INS error on the I-UAV's own position (m) and velocity
    /// (m/s): the on-board pipeline sees the true own state plus this error.
    pub ins_position_sd: f64,
    /// INS velocity error sd (m/s).
    pub ins_velocity_sd: f64,
    /// First slot of a burst of lost slots (no echo), 0 = none.
    pub burst_start: usize,
    /// Length of the burst (slots).
    pub burst_len: usize,
    /// Slot at which the E-UAV manoeuvres, 0 = none.
    pub manoeuvre_slot: usize,
    /// Sharp detour: peak lateral displacement (m) of a triangular detour of `manoeuvre_len`
    /// slots, perpendicular to the route.
    pub detour_m: f64,
    /// Length of the detour (slots).
    pub manoeuvre_len: usize,
    /// Speed factor from the manoeuvre slot on (1 = unchanged; 0 = none set).
    pub speed_factor: f64,
}

/// The ground truth of one run and its random measurement noise.
#[derive(Debug, Clone)]
pub struct World {
    params: Params<f64>,
    users: [Vector3<f64>; K_MAX],
    route: Route,
    azimuth: AzimuthModel,
    rng: ChaCha8Rng,
    faults: Faults,
}

impl World {
    /// The world of `scenario`, with noise drawn from `seed`.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self> {
        let p = scenario.params;
        let route = Route::over_users(&scenario.users[..p.users], p.q_min.z, p.slots, p.slot_s)?;
        Ok(Self {
            params: p,
            users: scenario.users,
            route,
            azimuth: scenario.tracker.azimuth,
            rng: ChaCha8Rng::seed_from_u64(seed),
            faults: Faults::default(),
        })
    }

    /// Injects `faults` from now on.
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
    }

    /// The own state the INS reports for the true own state `own` (with the INS error fault).
    pub fn ins(&mut self, own: &OwnState<f64>) -> OwnState<f64> {
        let (sq, sv) = (self.faults.ins_position_sd, self.faults.ins_velocity_sd);
        if sq <= 0.0 && sv <= 0.0 {
            return *own;
        }
        let mut e = || -> f64 { StandardNormal.sample(&mut self.rng) };
        OwnState {
            q: own.q + Vector3::new(e(), e(), e()) * sq.max(0.0),
            v: own.v + Vector3::new(e(), e(), e()) * sv.max(0.0),
        }
    }

    /// Replaces the physical parameters the world draws echoes with (e.g. SCSS's MF gain reduced
    /// by delta_Sen, eq. MFsnrII).
    pub fn set_params(&mut self, params: Params<f64>) {
        self.params = params;
    }

    /// The E-UAV's route.
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// GU positions.
    pub fn users(&self) -> &[Vector3<f64>; K_MAX] {
        &self.users
    }

    /// True E-UAV state in slot `n` (with the manoeuvre fault).
    pub fn eve(&self, n: usize) -> TargetState<f64> {
        let dt = self.params.slot_s;
        let f = &self.faults;
        let m = f.manoeuvre_slot;
        if m == 0 || n <= m {
            return self.route.state_at(n as f64 * dt);
        }
        // Speed change: time runs at `speed_factor` after slot m.
        let factor = if f.speed_factor > 0.0 {
            f.speed_factor
        } else {
            1.0
        };
        let t = (m as f64 + (n - m) as f64 * factor) * dt;
        let mut x = self.route.state_at(t);
        for i in 3..6 {
            x[i] *= factor;
        }
        // Sharp detour: a triangular lateral excursion over `manoeuvre_len` slots.
        let len = f.manoeuvre_len.max(1) as f64;
        let k = (n - m) as f64;
        if f.detour_m != 0.0 && k < len {
            let dir = Vector3::new(-x[4], x[3], 0.0);
            let norm = dir.norm();
            if norm > 0.0 {
                let side = dir / norm;
                let (offset, rate) = if k < len / 2.0 {
                    (2.0 * k / len, 2.0 / len)
                } else {
                    (2.0 * (len - k) / len, -2.0 / len)
                };
                for i in 0..3 {
                    x[i] += side[i] * f.detour_m * offset;
                    x[i + 3] += side[i] * f.detour_m * rate / dt;
                }
            }
        }
        x
    }

    /// Initial estimate alpha_e\[0\] = truth + N(0, diag(sd^2)) and its covariance diag(sd^2).
    pub fn initial_estimate(
        &mut self,
        sd: &nalgebra::Vector6<f64>,
    ) -> (TargetState<f64>, Matrix6<f64>) {
        let mut x = self.eve(0);
        for i in 0..6 {
            let e: f64 = StandardNormal.sample(&mut self.rng);
            x[i] += sd[i] * e;
        }
        (x, Matrix6::from_diagonal(&sd.component_mul(sd)))
    }

    /// True MF SNR of slot `n` for own state `own` and AN beam `w_e`.
    pub fn snr(&self, n: usize, own: &OwnState<f64>, w_e: &Steering<f64>) -> Result<f64> {
        Ok(sensing::mf_snr(
            &self.params,
            &own.q,
            &position(&self.eve(n)),
            w_e,
        )?)
    }

    /// The echo measurement of slot `n` (None when the echo carries no signal).
    pub fn echo(
        &mut self,
        n: usize,
        own: &OwnState<f64>,
        w_e: &Steering<f64>,
    ) -> Result<Option<Measurement<f64>>> {
        let truth = self.eve(n);
        let snr = self.snr(n, own, w_e)?;
        let f = self.faults;
        let lost = f.burst_start > 0 && n >= f.burst_start && n < f.burst_start + f.burst_len;
        let missed = f.missed_echo_prob > 0.0 && self.rng.gen::<f64>() < f.missed_echo_prob;
        if snr.is_nan() || snr <= 0.0 || lost || missed {
            return Ok(None);
        }
        let g = sensing::measure(self.azimuth, &truth, own)?;
        let var = sensing::unit_snr_variances(&self.params, self.azimuth, &truth, own)? / snr;
        let outlier = f.outlier_prob > 0.0 && self.rng.gen::<f64>() < f.outlier_prob;
        let mut noise = Vector4::zeros();
        for i in 0..4 {
            let mut e: f64 = StandardNormal.sample(&mut self.rng);
            if outlier {
                // Student-t with 2 d.o.f.: N / sqrt(chi2_2 / 2), chi2_2 = -2 ln U.
                let u: f64 = self.rng.gen_range(f64::MIN_POSITIVE..1.0);
                e = e / (-u.ln()).sqrt() * f.outlier_scale.max(1.0);
            }
            noise[i] = var[i].sqrt() * e;
        }
        let mut z = g + noise;
        if self.azimuth == AzimuthModel::Full {
            z[2] = sensing::wrap_angle(z[2]);
        }
        Ok(Some(z))
    }

    /// True channels h_k from `q_b` to every GU.
    pub fn user_channels(&self, q_b: &Vector3<f64>) -> Result<[Steering<f64>; K_MAX]> {
        Ok(channel::user_channels(&self.params, q_b, &self.users)?)
    }

    /// True effective wiretap channel h_be of slot `n` from `q_b` (eq. EffectiveChannel).
    pub fn wiretap_channel(&self, n: usize, q_b: &Vector3<f64>) -> Result<Steering<f64>> {
        Ok(channel::los(
            self.params.beta0,
            q_b,
            &position(&self.eve(n)),
        )?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use isnc_core::array::steering;
    use nalgebra::Complex;

    fn world() -> World {
        // The high-SNR preset: the echo noise these tests bound is small there.
        World::new(&Scenario::preset("ideal-sic").unwrap(), 1).unwrap()
    }

    fn beam(w: &World, n: usize, own: &OwnState<f64>) -> Steering<f64> {
        steering(&(position(&w.eve(n)) - own.q)).unwrap() * Complex::new(0.25, 0.0)
    }

    #[test]
    fn echoes_follow_the_noise_model_and_faults_remove_them() {
        let mut w = world();
        let own = OwnState {
            q: Vector3::new(250.0, 250.0, 75.0),
            v: Vector3::zeros(),
        };
        let z = w.echo(10, &own, &beam(&w, 10, &own)).unwrap().unwrap();
        let g = sensing::measure(AzimuthModel::Full, &w.eve(10), &own).unwrap();
        assert!(
            (z[0] - g[0]).abs() < 0.01,
            "range error {} m at high SNR",
            z[0] - g[0]
        );
        assert_eq!(
            w.echo(10, &own, &Steering::zeros()).unwrap(),
            None,
            "no AN, no echo"
        );
        w.set_faults(Faults {
            missed_echo_prob: 0.3,
            burst_start: 50,
            burst_len: 10,
            ..Faults::default()
        });
        let mut missed = 0;
        for n in 1..=187 {
            let e = w.echo(n, &own, &beam(&w, n, &own)).unwrap();
            if (50..60).contains(&n) {
                assert!(e.is_none());
            } else {
                missed += usize::from(e.is_none());
            }
        }
        let frac = missed as f64 / 177.0;
        assert!((0.2..0.4).contains(&frac), "missed fraction {frac}");
    }

    #[test]
    fn manoeuvres_leave_the_route() {
        let plain = world();
        let mut w = world();
        w.set_faults(Faults {
            manoeuvre_slot: 40,
            detour_m: 30.0,
            manoeuvre_len: 10,
            ..Faults::default()
        });
        let d = (position(&w.eve(45)) - position(&plain.eve(45))).norm();
        assert!((d - 30.0).abs() < 1e-9, "detour peak {d}");
        assert_eq!(w.eve(39), plain.eve(39));
        assert_eq!(w.eve(60), plain.eve(60));
        w.set_faults(Faults {
            manoeuvre_slot: 40,
            speed_factor: 2.0,
            ..Faults::default()
        });
        let v = w.eve(41).fixed_rows::<3>(3).norm();
        assert!((v - 2.0 * plain.route().speed()).abs() < 1e-9);
    }

    #[test]
    fn ins_error_has_the_stated_spread() {
        let mut w = world();
        let own = OwnState {
            q: Vector3::new(1.0, 2.0, 3.0),
            v: Vector3::zeros(),
        };
        assert_eq!(w.ins(&own), own);
        w.set_faults(Faults {
            ins_position_sd: 2.0,
            ..Faults::default()
        });
        let var = (0..4000)
            .map(|_| (w.ins(&own).q - own.q).norm_squared() / 3.0)
            .sum::<f64>()
            / 4000.0;
        assert!((var / 4.0 - 1.0).abs() < 0.1, "INS variance {var}");
    }
}
