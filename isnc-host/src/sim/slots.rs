//! The planned slots of closed-loop ISNC (or ISNC-E) runs as slot problems: the one slot source
//! of `isnc check allocation` and `isnc slot dump`. Each slot file holds the problem the run's pipeline
//! built for the slot, with its provenance ([`crate::reference::slot_file`]).

use super::closed_loop::{self, Allocator, Observer, RunConfig};
use super::schemes::Scheme;
use crate::error::{Error, Result};
use crate::reference::slot_file::{Geometry, SlotFile};
use crate::scenario::Scenario;
use isnc_core::onboard::Onboard;
use isnc_core::pipeline::SlotPlan;
use isnc_core::state::{position, TargetState};

/// Where a slot of the source came from: the run's lambda and the scale on its bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlotSpec {
    /// lambda of eq. Navigation_Destination of the run it was planned in.
    pub chase: f64,
    /// The factor on the DNN bound sigma_h^2 the run's pipeline computed (on a problem with a
    /// set, on the set's quadratic size too: M and rho times its square root).
    pub sigma_scale: f64,
}

/// A slot with its label.
#[derive(Debug, Clone)]
pub struct LabeledSlot {
    /// Where it was taken from.
    pub spec: SlotSpec,
    /// The problem.
    pub file: SlotFile,
}

/// The lambda values of the closed-loop runs `isnc check allocation` takes its slots from.
pub const CHECK_CHASE: [f64; 4] = [0.95, 0.5, 0.1, -0.95];
/// The scales `isnc check allocation` applies to the DNN bound sigma_h^2 of each slot.
pub const CHECK_SIGMA_SCALES: [f64; 3] = [0.5, 1.0, 2.0];

/// Collects the planned slots of a closed-loop run as slot files: the problem each slot's
/// pipeline built, with its provenance.
struct Keep<'a> {
    scenario: &'a Scenario,
    scheme: &'static Scheme,
    chase: f64,
    files: Vec<SlotFile>,
}

impl Observer<f64> for Keep<'_> {
    fn planned(
        &mut self,
        n: usize,
        onboard: &Onboard<f64>,
        plan: &SlotPlan<'_, f64, Error>,
        truth: &TargetState<f64>,
    ) {
        let Some(problem) = plan.problem else {
            return;
        };
        let source = format!(
            "closed-loop {} {} run, lambda = {}, L = 5, slot {n}",
            self.scenario.name, self.scheme.label, self.chase
        );
        let own = plan.flight.own();
        let x = onboard.tracker().predicted();
        let geometry = Geometry {
            q_b: own.q.into(),
            v_b: own.v.into(),
            alpha_e_pred: std::array::from_fn(|i| x[i]),
            q_e_true: position(truth).into(),
        };
        self.files
            .push(SlotFile::of(problem, source, Some(geometry)));
    }
}

/// The slot source of `isnc check allocation` and `isnc slot dump`: the planned slots of
/// closed-loop runs of a scheme that plans slots (ISNC; ISNC-E, whose problems carry its set) of the scenario (L = 5, core allocator, world seed `seed`), one run at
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
    /// Simulates the four runs of `scheme` in `scenario` with world seed `seed`.
    pub fn new(scenario: &'a Scenario, seed: u64, scheme: &'static Scheme) -> Result<Self> {
        let mut runs = Vec::with_capacity(CHECK_CHASE.len());
        for chase in CHECK_CHASE {
            let cfg = RunConfig {
                scenario: scenario.name.clone(),
                scheme,
                chase,
                look_ahead: 5,
                omega: 0.0,
                allocator: Allocator::Core,
                seed,
                faults: Default::default(),
            };
            let mut keep = Keep {
                scenario,
                scheme,
                chase,
                files: Vec::new(),
            };
            closed_loop::run_observed(scenario, &cfg, &mut keep)?;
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
    /// period; 4 x lcm(187, 3) = 2244 when every run plans all 187 slots, 744 for `paper` and
    /// `ideal-sic` at seed 1, where the shortest run plans 186).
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
        file.scale_uncertainty(scale);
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
/// [`SlotSource`] of `scheme` with world seed `seed`. `n` must be in `1..=SlotSource::len()` (an error
/// naming `--slots` otherwise).
pub fn paper_slots(
    scenario: &Scenario,
    n: usize,
    seed: u64,
    scheme: &'static Scheme,
) -> Result<Vec<LabeledSlot>> {
    if n == 0 {
        return Err(Error::Argument {
            name: "--slots",
            message: "must be at least 1".into(),
        });
    }
    let source = SlotSource::new(scenario, seed, scheme)?;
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
    use isnc_core::allocation::SlotProblem;
    use std::path::Path;

    fn slot() -> SlotFile {
        let s = Scenario::preset("paper").unwrap();
        SlotSource::new(&s, 1, &crate::sim::schemes::ISNC)
            .unwrap()
            .get(5, "--index")
            .unwrap()
            .file
    }

    #[test]
    fn a_file_is_the_problem_the_pipeline_built_and_round_trips() {
        let f = slot();
        let text = f.to_json();
        let back: SlotFile = serde_json::from_str(&text).unwrap();
        let p = back.to_problem(Path::new("x.json")).unwrap();
        let q = f.to_problem(Path::new("x.json")).unwrap();
        // Through JSON the reals are exact (float_roundtrip); the powers pass through dBm.
        assert_eq!(p.h, q.h);
        assert_eq!(p.info, q.info);
        assert_eq!(p.sigma_h2, q.sigma_h2);
        assert!((p.params.noise_user / q.params.noise_user - 1.0).abs() < 1e-15);
        assert_eq!(p.params.users, 10);
        // The information is the tracker's: prior_covariance is C[n|n-1], per_gain PSD.
        assert!(q.info.prior_covariance.cholesky().is_some());
        assert!(q.info.per_gain.symmetric_eigenvalues().min() > -1e-9 * q.info.per_gain.amax());
    }

    /// ISNC-E's slots carry their set: it round-trips exactly, a file without one is the ball's
    /// (the key is left out, so the ball's files are unchanged), and a malformed set is named.
    #[test]
    fn a_set_round_trips_and_a_malformed_one_is_named() {
        let f = slot();
        assert!(!f.to_json().contains("\"set\""));
        let q = f.to_problem(Path::new("x.json")).unwrap();
        assert_eq!(q.set, None);
        let m = nalgebra::SMatrix::<nalgebra::Complex<f64>, 16, 3>::from_fn(|i, j| {
            nalgebra::Complex::new(1e-3 * (i + j) as f64, -2e-4 * i as f64)
        });
        let with_set = SlotProblem {
            set: Some(isnc_core::allocation::EllipsoidSet { m, rho: 3e-4 }),
            ..q
        };
        let g = SlotFile::of(&with_set, "test".into(), None);
        let back: SlotFile = serde_json::from_str(&g.to_json()).unwrap();
        assert_eq!(
            back.to_problem(Path::new("x.json")).unwrap().set,
            with_set.set
        );
        let mut bad = back.clone();
        bad.set.as_mut().unwrap().m.pop();
        let e = bad
            .to_problem(Path::new("bad.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("set.m: expected 3 columns"), "{e}");
        let mut bad = back;
        bad.set.as_mut().unwrap().rho = -1.0;
        let e = bad
            .to_problem(Path::new("bad.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("set.rho"), "{e}");
    }

    #[test]
    fn malformed_files_name_the_problem() {
        let mut f = slot();
        f.channels.pop();
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("channels"), "{e}");
        let mut f = slot();
        f.h_be.re.pop();
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("h_be"), "{e}");
        let mut f = slot();
        f.prior_covariance[0][0] = -1.0;
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("prior_covariance"), "{e}");
        let mut f = slot();
        f.per_gain[0][1] += 1.0;
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("per_gain") && e.contains("symmetric"), "{e}");
        let mut f = slot();
        for i in 0..6 {
            f.per_gain[i][i] = -f.per_gain[i][i] - 1.0;
        }
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("per_gain") && e.contains("semidefinite"), "{e}");
        let mut f = slot();
        f.omega = -1.0;
        let e = f.to_problem(Path::new("bad.json")).unwrap_err().to_string();
        assert!(e.contains("omega"), "{e}");
    }
}
