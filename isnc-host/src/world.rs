//! The simulated world: ground truth the I-UAV never sees.
//!
//! * The E-UAV flies its [`Route`] at z_min; slot n is at t = n delta (slot 0 is the time of the
//!   initial estimate).
//! * Echo measurements are drawn as the paper models them (eq. MeautrementModel_II): additive
//!   Gaussian noise on (range, range rate, azimuth, sin(phi)) with variances c_i / SNR at the TRUE
//!   geometry and the AN beam actually transmitted (eq. MFsnr). An echo with no signal (SNR = 0)
//!   is not detected.
//! * True channels h_k and h_be for judging rates and leakage.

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
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The ground truth of one run and its random measurement noise.
#[derive(Debug, Clone)]
pub struct World {
    params: Params<f64>,
    users: [Vector3<f64>; K_MAX],
    route: Route,
    azimuth: AzimuthModel,
    rng: ChaCha8Rng,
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
        })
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

    /// True E-UAV state in slot `n`.
    pub fn eve(&self, n: usize) -> TargetState<f64> {
        self.route.state_at(n as f64 * self.params.slot_s)
    }

    /// Initial estimate alpha_e[0] = truth + N(0, diag(sd^2)) and its covariance diag(sd^2).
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
        if snr.is_nan() || snr <= 0.0 {
            return Ok(None);
        }
        let g = sensing::measure(self.azimuth, &truth, own)?;
        let var = sensing::unit_snr_variances(&self.params, self.azimuth, &truth, own)? / snr;
        let mut noise = Vector4::zeros();
        for i in 0..4 {
            let e: f64 = StandardNormal.sample(&mut self.rng);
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
