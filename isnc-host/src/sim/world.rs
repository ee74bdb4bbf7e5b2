//! The simulated world: ground truth the I-UAV never sees.
//!
//! * The E-UAV flies its [`Route`] at z_min; slot n is at t = n delta (slot 0 is the time of the
//!   initial estimate).
//! * Echo measurements are drawn as the paper models them (eq. MeautrementModel_II): additive
//!   Gaussian noise on (range, range rate, azimuth, sin(phi)) with variances c_i / SNR at the TRUE
//!   geometry and the AN beam actually transmitted (eq. MFsnr). An echo with no signal (SNR = 0)
//!   is not detected.
//! * True channels h_k and h_be for judging rates and leakage.
//! * Faults ([`Faults`], all off by default): missed echoes, heavy-tailed outliers, NaN or
//!   infinite echo values, an error on the I-UAV's own INS state (noise, bias, drift, non-finite
//!   values), a burst of lost slots, slot timing jitter, E-UAV manoeuvres outside the
//!   constant-velocity model (a sharp detour, a speed change, a climb, hovering, a reversal),
//!   stale GU positions, failed antenna elements, and the on-board faults the closed loop injects
//!   through [`World::slot_faults`] (missing GU channel knowledge, allocator failures, deadline
//!   misses, a shifted input of the bound DNN).
//!
//! The faults added for `isnc stress` draw their randomness from a second stream of the seed
//! (`fault_rng`), so a run with them sees the same echo noise as the fault-free run of the seed
//! until a fault changes what is drawn (common random numbers), and a fault-free run draws
//! exactly what it drew before these faults existed.

use crate::error::Result;
use crate::scenario::Scenario;
use crate::sim::route::Route;
use isnc_core::array::Steering;
use isnc_core::channel;
use isnc_core::params::{Params, M_TX};
use isnc_core::sensing::{self, AzimuthModel};
use isnc_core::state::{position, OwnState, TargetState};
use isnc_core::tracking::Measurement;
use isnc_core::{K_MAX, L_MAX};
use nalgebra::{Complex, Matrix6, Vector3, Vector4};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn is_zero_f(x: &f64) -> bool {
    *x == 0.0
}

fn is_zero_u(x: &usize) -> bool {
    *x == 0
}

/// Faults injected by the world. The default injects none.
///
/// The probabilistic and on-board faults act in the fault window [`Faults::window_start`],
/// [`Faults::window_len`] (the whole run by default); bursts and manoeuvres have their own
/// slots. Fields after `speed_factor` are left out of the serialized form while they are off, so
/// the run keys of earlier fault settings are unchanged.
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
    /// Length of the detour or of the climb (slots).
    pub manoeuvre_len: usize,
    /// Speed factor from the manoeuvre slot on (1 = unchanged; 0 = none set).
    pub speed_factor: f64,
    /// Slots the speed factor lasts (0 = to the end of the run).
    #[serde(skip_serializing_if = "is_zero_u")]
    pub speed_slots: usize,
    /// E-UAV climb (m, negative: descent) from the manoeuvre slot, linear over `manoeuvre_len`
    /// slots, then held.
    #[serde(skip_serializing_if = "is_zero_f")]
    pub climb_m: f64,
    /// The E-UAV hovers (stops, velocity 0) for this many slots after the manoeuvre slot, then
    /// flies on along its route.
    #[serde(skip_serializing_if = "is_zero_u")]
    pub hover_slots: usize,
    /// The E-UAV flies back along its route for this many slots after the manoeuvre slot (after
    /// any hover), then forward again.
    #[serde(skip_serializing_if = "is_zero_u")]
    pub reverse_slots: usize,
    /// First slot of the fault window (0 or 1 = from slot 1).
    #[serde(skip_serializing_if = "is_zero_u")]
    pub window_start: usize,
    /// Length of the fault window (slots, 0 = to the end of the run).
    #[serde(skip_serializing_if = "is_zero_u")]
    pub window_len: usize,
    /// Probability that a detected echo carries a NaN in one of its four values.
    #[serde(skip_serializing_if = "is_zero_f")]
    pub echo_nan_prob: f64,
    /// Probability that a detected echo carries +-inf in one of its four values.
    #[serde(skip_serializing_if = "is_zero_f")]
    pub echo_inf_prob: f64,
    /// Probability that the INS reports a non-finite own state (NaN or +-inf in one entry).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub ins_nonfinite_prob: f64,
    /// A constant INS position bias (m), in a direction drawn once per run.
    #[serde(skip_serializing_if = "is_zero_f")]
    pub ins_bias_m: f64,
    /// INS drift (m per slot): a position error growing linearly through the window, in a
    /// direction drawn once per run, with the matching velocity error (drift / delta).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub ins_drift_m: f64,
    /// Slot timing jitter: the true duration of slot n is delta (1 + j u_n), u_n ~ U(-1, 1);
    /// the I-UAV plans and tracks with delta.
    #[serde(skip_serializing_if = "is_zero_f")]
    pub slot_jitter: f64,
    /// Stale GU knowledge: every GU is this far (m, a horizontal direction drawn per GU) from the
    /// position the I-UAV knows.
    #[serde(skip_serializing_if = "is_zero_f")]
    pub gu_shift_m: f64,
    /// Missing GU channel knowledge: this many GUs (drawn once per run) have no channel on board
    /// (their h_k is zero in the slot problem).
    #[serde(skip_serializing_if = "is_zero_u")]
    pub missing_users: usize,
    /// Probability that the allocation stage fails (an injected [`isnc_core::Error::NoSolution`]).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub allocator_fail_prob: f64,
    /// Probability that the slot misses its deadline: the allocation comes too late (the slot
    /// falls back to jam-only) and so does the echo's processing (a predict-only slot).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub deadline_miss_prob: f64,
    /// Shifted input distribution of the bound DNN: both positions it is fed are moved by
    /// (s, s, 0) m (the geometry, hence the reference gain, unchanged; the network's inputs
    /// leave the training box for s beyond its half-width).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub bound_shift_m: f64,
    /// Shifted input distribution of the bound DNN: the position variances it is fed are scaled
    /// by this factor (0 = unchanged; below 1: an over-confident tracker).
    #[serde(skip_serializing_if = "is_zero_f")]
    pub bound_variance_scale: f64,
    /// This many transmit elements (drawn once per run) radiate nothing; the I-UAV does not know.
    #[serde(skip_serializing_if = "is_zero_u")]
    pub failed_elements: usize,
}

impl Faults {
    /// Whether slot `n` is in the fault window.
    pub fn in_window(&self, n: usize) -> bool {
        n >= self.window_start && (self.window_len == 0 || n < self.window_start + self.window_len)
    }
}

/// The on-board faults of one slot, drawn by [`World::slot_faults`] and injected by the closed
/// loop's stages.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlotFaults {
    /// The allocation stage fails.
    pub allocator_fails: bool,
    /// The slot misses its deadline (allocation and update).
    pub deadline_missed: bool,
    /// GUs whose channel is missing on board.
    pub missing: [bool; K_MAX],
    /// The bound DNN's input shift: (position offset, variance factor), if any.
    pub bound_input: Option<(Vector3<f64>, f64)>,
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
    /// The second random stream (the faults added for `isnc stress`).
    fault_rng: ChaCha8Rng,
    /// Per-run draws of the faults: INS bias and drift directions, GU displacements, missing
    /// GUs, failed elements, true slot times (jitter).
    ins_bias: Vector3<f64>,
    ins_drift: Vector3<f64>,
    gu_shift: [Vector3<f64>; K_MAX],
    missing: [bool; K_MAX],
    element_ok: [bool; M_TX],
    slot_times: Vec<f64>,
}

/// A direction uniform on the unit sphere.
fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let mut e = || -> f64 { StandardNormal.sample(rng) };
        let v = Vector3::new(e(), e(), e());
        if v.norm() > 1e-6 {
            return v / v.norm();
        }
    }
}

/// A random entry index below `len` and the value that replaces it: NaN, or +-inf.
fn corrupt(rng: &mut ChaCha8Rng, len: usize, nan: bool) -> (usize, f64) {
    let i = rng.gen_range(0..len);
    let x = if nan {
        f64::NAN
    } else if rng.gen::<bool>() {
        f64::INFINITY
    } else {
        f64::NEG_INFINITY
    };
    (i, x)
}

impl World {
    /// The world of `scenario`, with noise drawn from `seed`.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self> {
        let p = scenario.params();
        let route = Route::over_users(&scenario.users()[..p.users], p.q_min.z, p.slots, p.slot_s)?;
        let mut fault_rng = ChaCha8Rng::seed_from_u64(seed);
        fault_rng.set_stream(1);
        Ok(Self {
            params: *p,
            users: *scenario.users(),
            route,
            azimuth: scenario.config.tracker().azimuth,
            rng: ChaCha8Rng::seed_from_u64(seed),
            faults: Faults::default(),
            fault_rng,
            ins_bias: Vector3::zeros(),
            ins_drift: Vector3::zeros(),
            gu_shift: [Vector3::zeros(); K_MAX],
            missing: [false; K_MAX],
            element_ok: [true; M_TX],
            slot_times: Vec::new(),
        })
    }

    /// Injects `faults` from now on (and draws their per-run parts from the fault stream).
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
        let r = &mut self.fault_rng;
        self.ins_bias = unit_vector(r) * faults.ins_bias_m;
        self.ins_drift = unit_vector(r) * faults.ins_drift_m;
        for s in self.gu_shift.iter_mut() {
            let a: f64 = r.gen_range(0.0..std::f64::consts::TAU);
            *s = Vector3::new(a.cos(), a.sin(), 0.0) * faults.gu_shift_m;
        }
        let users = self.params.users.min(K_MAX);
        let mut order: Vec<usize> = (0..users).collect();
        order.shuffle(r);
        self.missing = [false; K_MAX];
        for &k in order.iter().take(faults.missing_users) {
            self.missing[k] = true;
        }
        let mut elements: Vec<usize> = (0..M_TX).collect();
        elements.shuffle(r);
        self.element_ok = [true; M_TX];
        for &m in elements.iter().take(faults.failed_elements) {
            self.element_ok[m] = false;
        }
        self.slot_times.clear();
        if faults.slot_jitter != 0.0 {
            let dt = self.params.slot_s;
            let mut t = 0.0;
            self.slot_times.push(t);
            for n in 1..=self.params.slots + L_MAX + 1 {
                let u = r.gen_range(-1.0..1.0);
                let j = if faults.in_window(n) {
                    faults.slot_jitter * u
                } else {
                    0.0
                };
                t += dt * (1.0 + j);
                self.slot_times.push(t);
            }
        }
    }

    /// The faults injected.
    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    /// The true time of slot `n` (s): n delta, or the jittered time.
    pub fn time(&self, n: usize) -> f64 {
        let dt = self.params.slot_s;
        match self.slot_times.get(n) {
            Some(t) => *t,
            None => match self.slot_times.last() {
                Some(t) => t + (n + 1 - self.slot_times.len()) as f64 * dt,
                None => n as f64 * dt,
            },
        }
    }

    /// The true duration of slot `n` (s), the time the I-UAV flies its plan for.
    pub fn slot_duration(&self, n: usize) -> f64 {
        if self.slot_times.is_empty() {
            self.params.slot_s
        } else {
            self.time(n) - self.time(n.saturating_sub(1))
        }
    }

    /// The own state the INS reports in slot `n` for the true own state `own` (with the INS
    /// faults: noise, bias, drift, non-finite values).
    pub fn ins(&mut self, n: usize, own: &OwnState<f64>) -> OwnState<f64> {
        let f = self.faults;
        if !f.in_window(n) {
            return *own;
        }
        let mut out = *own;
        let (sq, sv) = (f.ins_position_sd, f.ins_velocity_sd);
        if sq > 0.0 || sv > 0.0 {
            let mut e = || -> f64 { StandardNormal.sample(&mut self.rng) };
            out = OwnState {
                q: own.q + Vector3::new(e(), e(), e()) * sq.max(0.0),
                v: own.v + Vector3::new(e(), e(), e()) * sv.max(0.0),
            };
        }
        if f.ins_bias_m != 0.0 {
            out.q += self.ins_bias;
        }
        if f.ins_drift_m != 0.0 {
            let k = (n + 1).saturating_sub(f.window_start.max(1)) as f64;
            out.q += self.ins_drift * k;
            out.v += self.ins_drift / self.params.slot_s;
        }
        if f.ins_nonfinite_prob > 0.0 && self.fault_rng.gen::<f64>() < f.ins_nonfinite_prob {
            let nan = self.fault_rng.gen::<bool>();
            let (i, x) = corrupt(&mut self.fault_rng, 6, nan);
            if i < 3 {
                out.q[i] = x;
            } else {
                out.v[i - 3] = x;
            }
        }
        out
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

    /// GU positions (as the I-UAV knows them).
    pub fn users(&self) -> &[Vector3<f64>; K_MAX] {
        &self.users
    }

    /// The rate at which the E-UAV advances along its route in the `k`-th slot after the
    /// manoeuvre slot (k >= 1): 0 hovering, -1 reversing, the speed factor, else 1.
    fn route_rate(&self, k: usize) -> f64 {
        let f = &self.faults;
        if k <= f.hover_slots {
            return 0.0;
        }
        if k <= f.hover_slots + f.reverse_slots {
            return -1.0;
        }
        if f.speed_factor > 0.0 && (f.speed_slots == 0 || k <= f.speed_slots) {
            f.speed_factor
        } else {
            1.0
        }
    }

    /// True E-UAV state in slot `n` (with the manoeuvre and timing faults).
    pub fn eve(&self, n: usize) -> TargetState<f64> {
        let dt = self.params.slot_s;
        let f = &self.faults;
        let m = f.manoeuvre_slot;
        if m == 0 || n <= m {
            return self.route.state_at(self.time(n));
        }
        // Route time: each slot after m advances it by its rate (a speed change, a hover, a
        // reversal) times the slot's true duration.
        let (t, rate) = if self.slot_times.is_empty() {
            let steps: f64 = (1..=n - m).map(|k| self.route_rate(k)).sum();
            ((m as f64 + steps) * dt, self.route_rate(n - m))
        } else {
            let t = (1..=n - m).fold(self.time(m), |t, k| {
                t + self.route_rate(k) * (self.time(m + k) - self.time(m + k - 1))
            });
            (t, self.route_rate(n - m))
        };
        let mut x = self.route.state_at(t);
        for i in 3..6 {
            x[i] *= rate;
        }
        let len = f.manoeuvre_len.max(1) as f64;
        let k = (n - m) as f64;
        // Sharp detour: a triangular lateral excursion over `manoeuvre_len` slots.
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
        // Climb: linear over `manoeuvre_len` slots, then held.
        if f.climb_m != 0.0 {
            x[2] += f.climb_m * (k / len).min(1.0);
            if k < len {
                x[5] += f.climb_m / (len * dt);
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

    /// Whether the failed-elements fault acts in slot `n`.
    fn elements_failed(&self, n: usize) -> bool {
        self.faults.failed_elements > 0 && self.faults.in_window(n)
    }

    /// `v` through the transmit array of slot `n`: the entries of failed elements zeroed. For a
    /// channel h and a beam w, (m o h)^H w = h^H (m o w): masking the channel is masking what is
    /// radiated.
    pub fn through_array(&self, n: usize, v: &Steering<f64>) -> Steering<f64> {
        if !self.elements_failed(n) {
            return *v;
        }
        let mut out = *v;
        for (x, ok) in out.iter_mut().zip(self.element_ok.iter()) {
            if !ok {
                *x = Complex::new(0.0, 0.0);
            }
        }
        out
    }

    /// True MF SNR of slot `n` for own state `own` and AN beam `w_e` (as radiated: failed
    /// elements radiate nothing).
    pub fn snr(&self, n: usize, own: &OwnState<f64>, w_e: &Steering<f64>) -> Result<f64> {
        let w = self.through_array(n, w_e);
        Ok(sensing::mf_snr(
            &self.params,
            &own.q,
            &position(&self.eve(n)),
            &w,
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
        let active = f.in_window(n);
        let lost = f.burst_start > 0 && n >= f.burst_start && n < f.burst_start + f.burst_len;
        let missed =
            f.missed_echo_prob > 0.0 && active && self.rng.gen::<f64>() < f.missed_echo_prob;
        if snr.is_nan() || snr <= 0.0 || lost || missed {
            return Ok(None);
        }
        let g = sensing::measure(self.azimuth, &truth, own)?;
        let var = sensing::unit_snr_variances(&self.params, self.azimuth, &truth, own)? / snr;
        let outlier = f.outlier_prob > 0.0 && active && self.rng.gen::<f64>() < f.outlier_prob;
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
        if active {
            for (p, nan) in [(f.echo_nan_prob, true), (f.echo_inf_prob, false)] {
                if p > 0.0 && self.fault_rng.gen::<f64>() < p {
                    let (i, x) = corrupt(&mut self.fault_rng, 4, nan);
                    z[i] = x;
                }
            }
        }
        Ok(Some(z))
    }

    /// True effective channels h_k of slot `n` from `q_b` to every GU (at the GUs' true
    /// positions, through the array as it radiates).
    pub fn user_channels(&self, n: usize, q_b: &Vector3<f64>) -> Result<[Steering<f64>; K_MAX]> {
        let f = &self.faults;
        let mut h = if f.gu_shift_m != 0.0 && f.in_window(n) {
            let mut users = self.users;
            for (u, s) in users.iter_mut().zip(self.gu_shift.iter()) {
                *u += s;
            }
            channel::user_channels(&self.params, q_b, &users)?
        } else {
            channel::user_channels(&self.params, q_b, &self.users)?
        };
        if self.elements_failed(n) {
            for h_k in h.iter_mut() {
                *h_k = self.through_array(n, h_k);
            }
        }
        Ok(h)
    }

    /// True effective wiretap channel h_be of slot `n` from `q_b` (eq. EffectiveChannel), through
    /// the array as it radiates.
    pub fn wiretap_channel(&self, n: usize, q_b: &Vector3<f64>) -> Result<Steering<f64>> {
        let h = channel::los(self.params.beta0, q_b, &position(&self.eve(n)))?;
        Ok(self.through_array(n, &h))
    }

    /// The on-board faults of slot `n` (draws from the fault stream; call once per slot).
    pub fn slot_faults(&mut self, n: usize) -> SlotFaults {
        let f = self.faults;
        let mut out = SlotFaults::default();
        if !f.in_window(n) {
            return out;
        }
        let r = &mut self.fault_rng;
        out.allocator_fails = f.allocator_fail_prob > 0.0 && r.gen::<f64>() < f.allocator_fail_prob;
        out.deadline_missed = f.deadline_miss_prob > 0.0 && r.gen::<f64>() < f.deadline_miss_prob;
        if f.missing_users > 0 {
            out.missing = self.missing;
        }
        if f.bound_shift_m != 0.0 || f.bound_variance_scale != 0.0 {
            let scale = if f.bound_variance_scale > 0.0 {
                f.bound_variance_scale
            } else {
                1.0
            };
            let s = f.bound_shift_m;
            out.bound_input = Some((Vector3::new(s, s, 0.0), scale));
        }
        out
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
        assert_eq!(w.ins(1, &own), own);
        w.set_faults(Faults {
            ins_position_sd: 2.0,
            ..Faults::default()
        });
        let var = (0..4000)
            .map(|_| (w.ins(1, &own).q - own.q).norm_squared() / 3.0)
            .sum::<f64>()
            / 4000.0;
        assert!((var / 4.0 - 1.0).abs() < 0.1, "INS variance {var}");
    }
}
