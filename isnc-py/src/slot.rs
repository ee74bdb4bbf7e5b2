//! One slot's allocation from numpy arrays: the problem built and checked as a slot file is,
//! solved by the core allocator or the SDP and verified exactly (`isnc slot solve`'s output).

use super::{cvec, py_err, ArgumentError, PyScenario};
use isnc_host::precision::Precision;
use isnc_host::reference::sdp::{Formulation, Schedules, SdpSettings, SdpSolver};
use isnc_host::reference::slot_file::{SetFile, SlotFile};
use isnc_host::reference::slot_solve::{self, SolveOptions};
use pyo3::prelude::*;

/// One slot solved by the core allocator or the SDP and verified exactly
/// (`slot_solve::solve`, what `isnc slot solve` prints), as a JSON text. The problem is built
/// from the arrays and the scenario's Table I and checked as a slot file is
/// (`SlotFile::to_problem`, with `SlotProblem::validate`): a refusal is a SlotError with the
/// Rust error's text.
#[pyfunction]
#[pyo3(signature = (scenario, channels, h_be, sigma_h2, a_e, prior_covariance, per_gain, omega = None, allocator = "core", precision = "f32", full = false, all_schedules = false, clarabel = false, set_m = None, set_rho = None))]
#[allow(clippy::too_many_arguments)]
pub(super) fn solve_slot_json(
    py: Python<'_>,
    scenario: &PyScenario,
    channels: Vec<(Vec<f64>, Vec<f64>)>,
    h_be: (Vec<f64>, Vec<f64>),
    sigma_h2: f64,
    a_e: (Vec<f64>, Vec<f64>),
    prior_covariance: Vec<Vec<f64>>,
    per_gain: Vec<Vec<f64>>,
    omega: Option<f64>,
    allocator: &str,
    precision: &str,
    full: bool,
    all_schedules: bool,
    clarabel: bool,
    set_m: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    set_rho: Option<f64>,
) -> PyResult<String> {
    let set = match (set_m, set_rho) {
        (Some(m), Some(rho)) => Some(SetFile {
            m: m.into_iter().map(cvec).collect(),
            rho,
        }),
        (None, None) => None,
        _ => return Err(ArgumentError::new_err(
            "argument set_m, set_rho: give both (the set's M and its residual radius) or neither",
        )),
    };
    let allocator = isnc_host::Allocator::by_name(allocator).map_err(py_err)?;
    let precision = match precision {
        "f32" => Precision::F32,
        "f64" => Precision::F64,
        p => {
            return Err(ArgumentError::new_err(format!(
                "argument precision: {p:?}: f32 or f64"
            )))
        }
    };
    let sc = &scenario.inner;
    let file = SlotFile {
        source: "isnc.solve_slot".into(),
        params: *sc.params(),
        omega: omega.unwrap_or(sc.mission().omega),
        channels: channels.into_iter().map(cvec).collect(),
        h_be: cvec(h_be),
        sigma_h2,
        a_e: cvec(a_e),
        prior_covariance,
        per_gain,
        geometry: None,
        set,
    };
    let options = SolveOptions {
        allocator,
        precision,
        sdp: SdpSettings {
            formulation: if full {
                Formulation::Full
            } else {
                Formulation::Reduced
            },
            schedules: if all_schedules {
                Schedules::All
            } else {
                Schedules::Search
            },
            solver: if clarabel {
                SdpSolver::Clarabel
            } else {
                SdpSolver::NormalEquations
            },
            ..SdpSettings::default()
        },
    };
    py.detach(|| -> isnc_host::Result<String> {
        let problem = file.to_problem(std::path::Path::new("<arrays>"))?;
        let out = slot_solve::solve(&problem, &options)?;
        out.check_finite()?;
        serde_json::to_string(&out).map_err(|e| isnc_host::Error::Solver {
            solver: "json",
            message: e.to_string(),
        })
    })
    .map_err(py_err)
}
