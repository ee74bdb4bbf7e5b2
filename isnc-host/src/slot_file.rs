//! Slot allocation problems as data.
//!
//! A [`SlotFile`] is one slot's robust resource allocation problem as JSON: the user channels
//! h_k\[n\], the predicted wiretap channel h^_be\[n|n-1\] and its error bound sigma_h^2, the steering
//! vector a toward the predicted E-UAV, the prediction covariance C_e\[n|n-1\], the Jacobian G_n
//! (eq. SensingMatrix), the information weights D (Q_beta^{-1} = SNR D) and the SNR coefficient
//! kappa (SNR = kappa |a^H w_e|^2, eq. MFsnr), and the parameters. Complex vectors are
//! `{"re": [...], "im": [...]}`. [`SlotFile::to_problem`] rebuilds the core's [`SlotProblem`]
//! with C_e^{-1}\[n\](g) = C_e^{-1}\[n|n-1\] + g kappa G^T D G (eq. CovPosteriorMSEInverse).
//!
//! **Where slots come from.** [`paper_slots`] (closed-loop ISNC runs) is the one slot source of `isnc check allocation`.
//! Until the closed-loop world is on this branch it draws *synthetic* slots from the paper
//! scenario's geometry: the scenario's GUs and parameters; the E-UAV at z = z_min with a speed
//! of 5-10 m/s (the route over the GUs in N slots); a posterior C_e\[n-1\] with position
//! variances log-uniform in [0.01, 5] m^2 and velocity variances in [0.01, 1] (m/s)^2, the
//! estimate drawn from it, predicted by the scenario's EKF ([`Tracker::predict`]); the I-UAV at
//! the navigation destination (1 - lambda) q_Com + lambda q^_e (eq. Navigation_Destination)
//! plus 10 m of horizontal jitter, at a uniform altitude in the box, at least d_min from the
//! E-UAV; sigma_h^2 = scale x |h^_be|^2 (the DNN bound is another module's).

use crate::error::{Error, Result};
use crate::scenario::Scenario;
use isnc_core::allocation::SlotProblem;
use isnc_core::array::{steering, Steering};
use isnc_core::channel::los;
use isnc_core::params::{Params, M_TX};
use isnc_core::sensing::{information_weights, linearize, snr_coefficient};
use isnc_core::state::{position, OwnState};
use isnc_core::tracking::{PosteriorInformation, Tracker};
use isnc_core::K_MAX;
use nalgebra::{Complex, Matrix4, Matrix4x6, Matrix6, Vector3, Vector4, Vector6};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A complex vector as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CVec {
    /// Real parts.
    pub re: Vec<f64>,
    /// Imaginary parts.
    pub im: Vec<f64>,
}

impl CVec {
    /// From a transmit-space vector.
    pub fn from_steering(v: &Steering<f64>) -> Self {
        Self {
            re: v.iter().map(|c| c.re).collect(),
            im: v.iter().map(|c| c.im).collect(),
        }
    }

    /// To a transmit-space vector (16 entries), naming `what` in errors.
    pub fn to_steering(&self, what: &str) -> std::result::Result<Steering<f64>, String> {
        if self.re.len() != M_TX || self.im.len() != M_TX {
            return Err(format!(
                "{what}: expected {M_TX} re and im entries, got {} and {}",
                self.re.len(),
                self.im.len()
            ));
        }
        Ok(Steering::from_fn(|i, _| {
            Complex::new(self.re[i], self.im[i])
        }))
    }
}

fn a3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Where the slot came from (provenance only; the allocation does not read it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// I-UAV position q_b\[n\] (m).
    pub q_b: [f64; 3],
    /// I-UAV velocity (m/s).
    pub v_b: [f64; 3],
    /// Predicted E-UAV state alpha_e\[n|n-1\].
    pub alpha_e_pred: [f64; 6],
    /// True E-UAV position q_e\[n\] (m).
    pub q_e_true: [f64; 3],
}

/// One slot's allocation problem as written to / read from JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotFile {
    /// Free text: how the slot was made.
    pub source: String,
    /// System parameters.
    pub params: Params<f64>,
    /// User channels h_k\[n\], one per user (K entries).
    pub channels: Vec<CVec>,
    /// Predicted wiretap channel h^_be\[n|n-1\].
    pub h_be: CVec,
    /// Bound on the squared prediction error |dh|^2.
    pub sigma_h2: f64,
    /// Steering vector a toward the predicted E-UAV.
    pub a_e: CVec,
    /// Prediction covariance C_e\[n|n-1\] (6 x 6, rows).
    pub c_pred: Vec<Vec<f64>>,
    /// Jacobian G_n of the measurement model at the prediction (4 x 6, rows).
    pub jacobian: Vec<Vec<f64>>,
    /// Information weights D: Q_beta^{-1} = SNR D.
    pub info_weights: Vec<f64>,
    /// kappa with SNR = kappa |a^H w_e|^2 (eq. MFsnr) at the predicted distance.
    pub snr_coefficient: f64,
    /// Provenance.
    #[serde(default)]
    pub geometry: Option<Geometry>,
}

fn matrix<const R: usize, const C: usize>(
    rows: &[Vec<f64>],
    what: &str,
) -> std::result::Result<nalgebra::SMatrix<f64, R, C>, String> {
    if rows.len() != R || rows.iter().any(|r| r.len() != C) {
        return Err(format!("{what}: expected {R} rows of {C} numbers"));
    }
    Ok(nalgebra::SMatrix::from_fn(|i, j| rows[i][j]))
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

impl SlotFile {
    /// Reads a slot file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Slot {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The core's problem; `path` names the file in errors. Both allocators read a slot file
    /// through here, so both refuse the same files ([`SlotFile::check_values`]): a malformed
    /// shape, a non-finite or negative weight, a covariance that is not symmetric positive
    /// definite, or a value the f32 core cannot represent, each with the field named.
    pub fn to_problem(&self, path: &Path) -> Result<SlotProblem<f64>> {
        let err = |message: String| Error::Slot {
            path: path.to_path_buf(),
            message,
        };
        let params = self.params;
        params.validate().map_err(|e| err(format!("params: {e}")))?;
        if self.channels.len() != params.users {
            return Err(err(format!(
                "channels: {} channels for params.users = {}",
                self.channels.len(),
                params.users
            )));
        }
        let mut h = [Steering::zeros(); K_MAX];
        for (i, c) in self.channels.iter().enumerate() {
            h[i] = c.to_steering(&format!("channels[{i}]")).map_err(err)?;
        }
        let c_pred: Matrix6<f64> = matrix(&self.c_pred, "c_pred").map_err(err)?;
        let g: Matrix4x6<f64> = matrix(&self.jacobian, "jacobian").map_err(err)?;
        if self.info_weights.len() != 4 {
            return Err(err("info_weights: expected 4 numbers".into()));
        }
        let h_be = self.h_be.to_steering("h_be").map_err(err)?;
        let a_e = self.a_e.to_steering("a_e").map_err(err)?;
        self.check_values(&h[..params.users], &h_be, &a_e, &c_pred)
            .map_err(err)?;
        let d = Vector4::from_column_slice(&self.info_weights);
        if c_pred.cholesky().is_none() {
            return Err(err("c_pred: not positive definite".into()));
        }
        let per_gain = g.transpose() * Matrix4::from_diagonal(&d) * g * self.snr_coefficient;
        let problem = SlotProblem {
            params,
            h,
            h_be,
            sigma_h2: self.sigma_h2,
            info: PosteriorInformation {
                prior_covariance: c_pred,
                per_gain,
            },
            a_e,
        };
        problem.validate().map_err(|e| err(e.to_string()))?;
        // The flight computer's view: the same problem in f32 must pass the core's own checks
        // (a catch-all behind the per-field ones above, e.g. for an information matrix whose
        // product overflows f32).
        crate::commands::slot::to_f32(&problem)
            .validate()
            .map_err(|e| err(format!("not representable in the f32 core: {e}")))?;
        Ok(problem)
    }

    /// The per-value checks of [`SlotFile::to_problem`], each naming its field: every number
    /// finite; `snr_coefficient`, `info_weights` and `sigma_h2` not negative (kappa and D are
    /// powers and weights, eq. MFsnr and Q_beta^{-1} = SNR D); `c_pred` symmetric; and every value
    /// within what the f32 core represents: entries, and the vectors' squared norms, below
    /// `f32::MAX`, and each channel's SNR p_max |h|^2 / sigma^2 (what the core's SINRs are made of) too.
    fn check_values(
        &self,
        h: &[Steering<f64>],
        h_be: &Steering<f64>,
        a_e: &Steering<f64>,
        c_pred: &Matrix6<f64>,
    ) -> std::result::Result<(), String> {
        let limit = f64::from(f32::MAX);
        let number = |what: &str, x: f64| -> std::result::Result<(), String> {
            if !x.is_finite() {
                Err(format!("{what}: {x} is not a finite number"))
            } else if x.abs() > limit {
                Err(format!(
                    "{what}: {x:e} is beyond the f32 core's range (|x| <= {limit:.3e})"
                ))
            } else {
                Ok(())
            }
        };
        let not_negative = |what: &str, x: f64| -> std::result::Result<(), String> {
            number(what, x)?;
            if x < 0.0 {
                return Err(format!("{what}: {x} must not be negative"));
            }
            Ok(())
        };
        let p = &self.params;
        let vector = |what: &str, v: &Steering<f64>, noise: Option<f64>| {
            for (i, z) in v.iter().enumerate() {
                number(&format!("{what}[{i}].re"), z.re)?;
                number(&format!("{what}[{i}].im"), z.im)?;
            }
            let norm2: f64 = v.iter().map(|z| z.norm_sqr()).sum();
            number(&format!("{what}: |{what}|^2"), norm2)?;
            if let Some(noise) = noise {
                number(
                    &format!("{what}: the SNR p_max |{what}|^2 / noise"),
                    p.p_max * norm2 / noise,
                )?;
            }
            Ok::<(), String>(())
        };
        for (k, hk) in h.iter().enumerate() {
            vector(&format!("channels[{k}]"), hk, Some(p.noise_user))?;
        }
        vector("h_be", h_be, Some(p.noise_eve))?;
        vector("a_e", a_e, None)?;
        not_negative("sigma_h2", self.sigma_h2)?;
        not_negative("snr_coefficient", self.snr_coefficient)?;
        for (i, d) in self.info_weights.iter().enumerate() {
            not_negative(&format!("info_weights[{i}]"), *d)?;
        }
        for (i, row) in self.jacobian.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                number(&format!("jacobian[{i}][{j}]"), *x)?;
            }
        }
        let scale = c_pred.amax();
        for i in 0..6 {
            for j in 0..6 {
                number(&format!("c_pred[{i}][{j}]"), c_pred[(i, j)])?;
                if (c_pred[(i, j)] - c_pred[(j, i)]).abs() > 1e-9 * scale {
                    return Err(format!(
                        "c_pred: not symmetric ([{i}][{j}] = {}, [{j}][{i}] = {})",
                        c_pred[(i, j)],
                        c_pred[(j, i)]
                    ));
                }
            }
        }
        Ok(())
    }
}

/// One kind of synthetic slot: the navigation trade-off lambda and the uncertainty scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotSpec {
    /// lambda of eq. Navigation_Destination, in (-1, 1).
    pub chase: f64,
    /// sigma_h^2 scale: relative to |h^_be|^2 for [`synthetic`] slots, to the DNN bound for
    /// [`paper_slots`].
    pub sigma_scale: f64,
}

/// A slot with its label.
#[derive(Debug, Clone)]
pub struct LabeledSlot {
    /// The spec it was drawn with.
    pub spec: SlotSpec,
    /// The problem.
    pub file: SlotFile,
}

fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    (rng.gen_range(lo.ln()..hi.ln())).exp()
}

/// One synthetic slot of the paper scenario (see the module doc for the distribution).
pub fn synthetic(scenario: &Scenario, spec: &SlotSpec, rng: &mut ChaCha8Rng) -> Result<SlotFile> {
    let valid = spec.chase.abs() < 1.0 && spec.sigma_scale >= 0.0 && spec.sigma_scale.is_finite();
    if !valid {
        return Err(Error::Argument {
            name: "spec",
            message: format!(
                "lambda {} must be in (-1, 1), scale {} >= 0",
                spec.chase, spec.sigma_scale
            ),
        });
    }
    let p = scenario.params;
    let std = Normal::new(0.0, 1.0).map_err(|e| Error::Argument {
        name: "normal",
        message: e.to_string(),
    })?;
    // E-UAV truth at n-1 and the posterior estimate around it.
    let heading: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    let speed = rng.gen_range(5.0..10.0);
    let truth = Vector6::new(
        rng.gen_range(50.0..450.0),
        rng.gen_range(50.0..450.0),
        p.q_min.z,
        speed * heading.sin(),
        speed * heading.cos(),
        0.0,
    );
    let pv = log_uniform(rng, 0.01, 5.0);
    let vv = log_uniform(rng, 0.01, 1.0);
    let c_post = Matrix6::from_diagonal(&Vector6::new(pv, pv, pv, vv, vv, vv));
    let est = truth + Vector6::from_fn(|i, _| c_post[(i, i)].sqrt() * std.sample(rng));
    let mut tracker = Tracker::new(scenario.tracker, p.slot_s, est, c_post)?;
    tracker.predict();
    let x_pred = *tracker.predicted();
    let c_pred = *tracker.predicted_covariance();
    let q_true = position(&truth) + Vector3::new(truth[3], truth[4], truth[5]) * p.slot_s;
    let q_pred = position(&x_pred);
    let q_com = p.communication_point(&scenario.users);
    let dest = q_com * (1.0 - spec.chase) + q_pred * spec.chase;
    let mut q_b = dest;
    for attempt in 0..1000 {
        q_b = Vector3::new(
            dest.x + 10.0 * std.sample(rng),
            dest.y + 10.0 * std.sample(rng),
            rng.gen_range(p.q_min.z..p.q_max.z),
        );
        for i in 0..3 {
            q_b[i] = q_b[i].clamp(p.q_min[i], p.q_max[i]);
        }
        if (q_b - q_pred).norm() >= p.d_min && (q_b - q_true).norm() >= p.d_min {
            break;
        }
        if attempt == 999 {
            return Err(Error::Argument {
                name: "spec",
                message: "no I-UAV position at least d_min from the E-UAV".into(),
            });
        }
    }
    let v_b = Vector3::new(5.0 * std.sample(rng), 5.0 * std.sample(rng), 0.0);
    let own = OwnState { q: q_b, v: v_b };
    slot_file(
        scenario,
        &x_pred,
        &c_pred,
        &own,
        &q_true,
        spec.sigma_scale * los(p.beta0, &q_b, &q_pred)?.norm_squared(),
        format!(
            "synthetic {} slot: lambda = {}, sigma_h^2 = {} |h_be|^2",
            scenario.name, spec.chase, spec.sigma_scale
        ),
    )
}

/// The slot file of one planned slot: the prediction alpha_e\[n|n-1\], C_e\[n|n-1\], the planned own
/// state, the true E-UAV position (provenance) and the bound sigma_h^2.
pub fn slot_file(
    scenario: &Scenario,
    x_pred: &Vector6<f64>,
    c_pred: &Matrix6<f64>,
    own: &OwnState<f64>,
    q_true: &Vector3<f64>,
    sigma_h2: f64,
    source: String,
) -> Result<SlotFile> {
    let p = scenario.params;
    let (q_b, v_b) = (own.q, own.v);
    let q_pred = position(x_pred);
    let mut channels = Vec::with_capacity(p.users);
    for q in scenario.users.iter().take(p.users) {
        channels.push(CVec::from_steering(&los(p.beta0, &q_b, q)?));
    }
    let h_be = los(p.beta0, &q_b, &q_pred)?;
    let a_e = steering(&(q_pred - q_b))?;
    let lin = linearize(scenario.tracker.azimuth, x_pred, own)?;
    let mut d = information_weights(&p, scenario.tracker.azimuth, x_pred, own)?;
    if !lin.azimuth_observable {
        d[2] = 0.0;
    }
    let kappa = snr_coefficient(&p, (q_pred - q_b).norm());
    Ok(SlotFile {
        source,
        params: p,
        channels,
        h_be: CVec::from_steering(&h_be),
        sigma_h2,
        a_e: CVec::from_steering(&a_e),
        c_pred: rows(c_pred),
        jacobian: rows(&lin.jacobian),
        info_weights: d.iter().copied().collect(),
        snr_coefficient: kappa,
        geometry: Some(Geometry {
            q_b: a3(&q_b),
            v_b: a3(&v_b),
            alpha_e_pred: std::array::from_fn(|i| x_pred[i]),
            q_e_true: a3(q_true),
        }),
    })
}

/// The lambda values of the closed-loop runs `isnc check allocation` takes its slots from.
pub const CHECK_CHASE: [f64; 4] = [0.95, 0.5, 0.1, -0.95];
/// The scales `isnc check allocation` applies to the DNN bound sigma_h^2 of each slot.
pub const CHECK_SIGMA_SCALES: [f64; 3] = [0.5, 1.0, 2.0];

/// Collects the planned slots of a closed-loop run as slot files.
struct Keep<'a> {
    scenario: &'a Scenario,
    chase: f64,
    files: Vec<SlotFile>,
    error: Option<Error>,
}

impl crate::closed_loop::Observer for Keep<'_> {
    fn planned(
        &mut self,
        n: usize,
        tracker: &Tracker<f64>,
        own: &OwnState<f64>,
        sigma_h2: f64,
        truth: &Vector6<f64>,
    ) {
        let source = format!(
            "closed-loop {} ISNC run, lambda = {}, L = 5, slot {n}",
            self.scenario.name, self.chase
        );
        match slot_file(
            self.scenario,
            tracker.predicted(),
            tracker.predicted_covariance(),
            own,
            &position(truth),
            sigma_h2,
            source,
        ) {
            Ok(f) => self.files.push(f),
            Err(e) => self.error = self.error.take().or(Some(e)),
        }
    }
}

/// The slot source of `isnc check allocation` and `isnc slot dump`: the planned slots of
/// closed-loop ISNC runs of the scenario (L = 5, core allocator, world seed `seed`), one run at
/// each lambda of [`CHECK_CHASE`]. Slot `i` is taken from the run at lambda
/// `CHECK_CHASE[i % 4]`, spread over the run by a stride of 37, with the DNN bound sigma_h^2
/// scaled by [`CHECK_SIGMA_SCALES`] in turn; the source holds [`SlotSource::len`] distinct
/// slots and refuses an index beyond them (it never wraps).
pub struct SlotSource<'a> {
    scenario: &'a Scenario,
    runs: Vec<Vec<SlotFile>>,
}

/// Greatest common divisor.
fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// The stride that spreads the picks over a run (coprime with the paper's 187 slots).
const STRIDE: usize = 37;

impl<'a> SlotSource<'a> {
    /// Simulates the four runs of `scenario` with world seed `seed`.
    pub fn new(scenario: &'a Scenario, seed: u64) -> Result<Self> {
        use crate::closed_loop::{run_observed, Allocator, RunConfig, Scheme};
        let mut runs = Vec::with_capacity(CHECK_CHASE.len());
        for chase in CHECK_CHASE {
            let cfg = RunConfig {
                scenario: scenario.name.clone(),
                scheme: Scheme::Isnc,
                chase,
                look_ahead: 5,
                omega: 0.0,
                allocator: Allocator::Core,
                seed,
                faults: Default::default(),
            };
            let mut keep = Keep {
                scenario,
                chase,
                files: Vec::new(),
                error: None,
            };
            run_observed(scenario, &cfg, &mut keep)?;
            if let Some(e) = keep.error {
                return Err(e);
            }
            if keep.files.is_empty() {
                return Err(Error::Argument {
                    name: "--scenario",
                    message: format!("the closed-loop run at lambda = {chase} planned no slot"),
                });
            }
            runs.push(keep.files);
        }
        Ok(Self { scenario, runs })
    }

    /// Distinct picks per lambda from a run of `len` planned slots: the period of
    /// (stride position, scale) = lcm(len / gcd(len, 37), 3).
    fn period(len: usize) -> usize {
        let positions = len / gcd(len, STRIDE);
        let scales = CHECK_SIGMA_SCALES.len();
        positions / gcd(positions, scales) * scales
    }

    /// Number of distinct slots: valid indices are `0..len()` (4 lambda x the shortest run's
    /// period; 4 x lcm(187, 3) = 2244 for the shipped scenarios).
    pub fn len(&self) -> usize {
        CHECK_CHASE.len()
            * self
                .runs
                .iter()
                .map(|r| Self::period(r.len()))
                .min()
                .unwrap_or(0)
    }

    /// Never true: every run planned a slot ([`SlotSource::new`] refuses otherwise).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Slot `i`; an index at or beyond [`SlotSource::len`] is an error naming `flag`.
    pub fn get(&self, i: usize, flag: &'static str) -> Result<LabeledSlot> {
        if i >= self.len() {
            return Err(Error::Argument {
                name: flag,
                message: format!(
                    "{i} is out of range: scenario {}'s slot source holds {} slots (0..{})",
                    self.scenario.name,
                    self.len(),
                    self.len()
                ),
            });
        }
        let lam = i % CHECK_CHASE.len();
        let m = i / CHECK_CHASE.len();
        let scale = CHECK_SIGMA_SCALES[m % CHECK_SIGMA_SCALES.len()];
        let files = &self.runs[lam];
        let j = (m * STRIDE + 11) % files.len();
        let mut file = files[j].clone();
        file.sigma_h2 *= scale;
        file.source = format!("{}, sigma_h^2 x {scale}", file.source);
        Ok(LabeledSlot {
            spec: SlotSpec {
                chase: CHECK_CHASE[lam],
                sigma_scale: scale,
            },
            file,
        })
    }
}

/// The slots of `isnc check allocation`: the first `n` slots of the scenario's
/// [`SlotSource`] with world seed `seed`. `n` must be in `1..=SlotSource::len()` (an error
/// naming `--slots` otherwise).
pub fn paper_slots(scenario: &Scenario, n: usize, seed: u64) -> Result<Vec<LabeledSlot>> {
    if n == 0 {
        return Err(Error::Argument {
            name: "--slots",
            message: "must be at least 1".into(),
        });
    }
    let source = SlotSource::new(scenario, seed)?;
    if n > source.len() {
        return Err(Error::Argument {
            name: "--slots",
            message: format!(
                "{n} slots asked, scenario {}'s slot source holds {} distinct slots",
                scenario.name,
                source.len()
            ),
        });
    }
    (0..n).map(|i| source.get(i, "--slots")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn json_round_trip_and_information_matches_the_tracker() {
        let s = Scenario::preset("paper").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let spec = SlotSpec {
            chase: 0.5,
            sigma_scale: 0.1,
        };
        let f = synthetic(&s, &spec, &mut rng).unwrap();
        let text = f.to_json();
        let back: SlotFile = serde_json::from_str(&text).unwrap();
        assert_eq!(back, f);
        let p = back.to_problem(Path::new("x.json")).unwrap();
        // Independent path: the tracker's own information form at the same prediction.
        let g = f.geometry.as_ref().unwrap();
        let own = OwnState {
            q: Vector3::from(g.q_b),
            v: Vector3::from(g.v_b),
        };
        let c_pred: Matrix6<f64> = matrix(&f.c_pred, "c").unwrap();
        // A tracker whose prediction is exactly (alpha_pred, c_pred): zero process noise and
        // F^{-1} applied to the prediction.
        let mut cfg = s.tracker;
        cfg.process_noise = Vector6::zeros();
        let mut finv = Matrix6::identity();
        for i in 0..3 {
            finv[(i, i + 3)] = -s.params.slot_s;
        }
        let x_prev = finv * Vector6::from(g.alpha_e_pred);
        let c_prev = finv * c_pred * finv.transpose();
        let mut t = Tracker::new(
            cfg,
            s.params.slot_s,
            x_prev,
            (c_prev + c_prev.transpose()) * 0.5,
        )
        .unwrap();
        t.predict();
        let info = t.information(&s.params, &own).unwrap();
        let rel = |a: &Matrix6<f64>, b: &Matrix6<f64>| (a - b).norm() / b.norm();
        assert!(rel(&p.info.per_gain, &info.per_gain) < 1e-9);
        assert!(rel(&p.info.prior_covariance, &info.prior_covariance) < 1e-9);
        assert!((p.sigma_h2 / p.h_be.norm_squared() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn malformed_files_name_the_problem() {
        let s = Scenario::preset("paper").unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let spec = SlotSpec {
            chase: 0.1,
            sigma_scale: 0.01,
        };
        let mut f = synthetic(&s, &spec, &mut rng).unwrap();
        f.channels.pop();
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("channels"), "{e}");
        let mut f = synthetic(&s, &spec, &mut rng).unwrap();
        f.h_be.re.pop();
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("h_be"), "{e}");
        let mut f = synthetic(&s, &spec, &mut rng).unwrap();
        f.c_pred[0][0] = -1.0;
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("c_pred"), "{e}");
    }
}
