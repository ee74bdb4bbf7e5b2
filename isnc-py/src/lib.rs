//! `isnc._isnc`, the extension module under the Python package `isnc` (python/isnc): the host
//! library of isnc (`isnc-host`) called directly, never the CLI. The Python layer
//! (python/isnc/__init__.py) adds the docstrings users read, pandas frames and the `.pyi` stubs;
//! this module converts: scenarios, one closed-loop run as numpy arrays, the reproduction's runs
//! and claims, the calibration map, one slot's allocation (core or SDP, verified), the error
//! bound, one tracker step, and the host's and the core's errors as Python exceptions carrying
//! the Rust error's text.
//!
//! Every long call releases the GIL (`Python::detach`): other Python threads run meanwhile.

use isnc_core::bound::{self, BoundInput};
use isnc_core::nalgebra::{Matrix3, Matrix6, Vector3, Vector4, Vector6};
use isnc_core::tracking::Tracker;
use isnc_core::{sensing, OwnState};
use isnc_host::paper::{calibrate, reproduce, runs};
use isnc_host::reference::slot_file::CVec;
use isnc_host::scenario::Override;
use isnc_host::sim::closed_loop::{RunConfig, RunRequest};
use isnc_host::sim::metrics::summarize;
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};
use std::path::PathBuf;

mod slot;
use slot::solve_slot_json;

pyo3::create_exception!(
    _isnc,
    IsncError,
    pyo3::exceptions::PyException,
    "An error of isnc's host library; the message is the Rust error's text."
);
pyo3::create_exception!(
    _isnc,
    ScenarioError,
    IsncError,
    "A scenario that does not load or validate (the message names the file and the key)."
);
pyo3::create_exception!(
    _isnc,
    ArgumentError,
    IsncError,
    "An argument the library rejects (a scheme, an allocator, a count), as the CLI would."
);
pyo3::create_exception!(
    _isnc,
    SlotError,
    IsncError,
    "A slot problem the allocators refuse (a shape, a non-finite value, a covariance that is not \
     positive definite, ...); the message names the field."
);
pyo3::create_exception!(
    _isnc,
    CoreError,
    IsncError,
    "An input the on-board core rejects (e.g. lambda outside (-1, 1), L outside 1..=8)."
);

/// The host's error as the Python exception of its kind, with its text.
fn py_err(e: isnc_host::Error) -> PyErr {
    let text = e.to_string();
    match e {
        isnc_host::Error::Scenario { .. } => ScenarioError::new_err(text),
        isnc_host::Error::Argument { .. } => ArgumentError::new_err(text),
        isnc_host::Error::Core(_) => CoreError::new_err(text),
        isnc_host::Error::Slot { .. } => SlotError::new_err(text),
        _ => IsncError::new_err(text),
    }
}

/// A TOML value as the Python object it reads as.
fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => PyString::new(py, s).into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(x) => PyFloat::new(py, *x).into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => PyString::new(py, &d.to_string()).into_any(),
        toml::Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| toml_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A Python value as a TOML value: bool, int, float (numpy scalars too), str, sequences and
/// dicts of them.
fn py_to_toml(v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            t.insert(k.extract::<String>()?, py_to_toml(&x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    if let Ok(items) = v.try_iter() {
        let a = items
            .map(|x| py_to_toml(&x?))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(a));
    }
    Err(PyValueError::new_err(format!(
        "{}: not a scenario value (bool, int, float, str, a list or a dict of them)",
        v.repr()?
    )))
}

/// A loaded, validated scenario (a preset or a TOML file), as the CLI's `--scenario` loads it.
#[pyclass(module = "isnc._isnc", name = "Scenario")]
#[derive(Clone)]
struct PyScenario {
    inner: isnc_host::Scenario,
}

#[pymethods]
impl PyScenario {
    /// A shipped preset by name (`paper`, `table-literal`, `ideal-sic`).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        isnc_host::Scenario::preset(name)
            .map(|inner| Self { inner })
            .map_err(py_err)
    }

    /// A scenario from a TOML file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        isnc_host::Scenario::load(&path)
            .map(|inner| Self { inner })
            .map_err(py_err)
    }

    /// A scenario by spec: a path to an existing file, else a preset name (the CLI's rule).
    #[staticmethod]
    fn resolve(spec: &str) -> PyResult<Self> {
        isnc_host::Scenario::resolve(spec)
            .map(|inner| Self { inner })
            .map_err(py_err)
    }

    /// A scenario from TOML text; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(text: &str, origin: &str) -> PyResult<Self> {
        isnc_host::Scenario::parse(text, std::path::Path::new(origin))
            .map(|inner| Self { inner })
            .map_err(py_err)
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Where it was loaded from.
    #[getter]
    fn file(&self) -> String {
        self.inner.file.display().to_string()
    }

    /// The world's default seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Number of slots N.
    #[getter]
    fn slots(&self) -> usize {
        self.inner.params().slots
    }

    /// Number of ground users K.
    #[getter]
    fn users(&self) -> usize {
        self.inner.params().users
    }

    /// The content hash the run cache files its runs under.
    #[getter]
    fn hash(&self) -> PyResult<String> {
        runs::Source::of(&self.inner)
            .map(|s| s.hash)
            .map_err(py_err)
    }

    /// The scenario's TOML text.
    fn to_toml(&self) -> String {
        self.inner.text.to_string()
    }

    /// The value at a dotted key, in the file's form; KeyError when the file does not set it.
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        match self.inner.get(key) {
            Some(v) => toml_to_py(py, &v),
            None => Err(pyo3::exceptions::PyKeyError::new_err(key.to_string())),
        }
    }

    /// A copy with `key` set to `value`, validated as the file is (ScenarioError otherwise).
    fn with_value(&self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<Self> {
        let o = Override::new(key, py_to_toml(value)?)
            .map_err(|m| ScenarioError::new_err(format!("scenario {}: {m}", self.file())))?;
        self.inner
            .with_overrides(&[o])
            .map(|inner| Self { inner })
            .map_err(py_err)
    }

    /// A copy with `KEY=VALUE` overrides applied, as the CLI's `--set` (ScenarioError otherwise).
    fn with_set(&self, overrides: Vec<String>) -> PyResult<Self> {
        let parsed = overrides
            .iter()
            .map(|s| s.parse::<Override>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|m| ArgumentError::new_err(format!("argument set: {m}")))?;
        self.inner
            .with_overrides(&parsed)
            .map(|inner| Self { inner })
            .map_err(py_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, file={:?}, seed={}, slots={}, users={})",
            self.inner.name,
            self.file(),
            self.inner.seed,
            self.slots(),
            self.users()
        )
    }
}

/// An array of one value per slot.
fn column<'py, T: numpy::Element>(
    py: Python<'py>,
    slots: &[isnc_host::SlotMetrics],
    f: impl Fn(&isnc_host::SlotMetrics) -> T,
) -> Bound<'py, PyArray1<T>> {
    PyArray1::from_vec(py, slots.iter().map(f).collect())
}

/// An N x 3 array of positions.
fn positions<'py>(
    py: Python<'py>,
    slots: &[isnc_host::SlotMetrics],
    f: impl Fn(&isnc_host::SlotMetrics) -> [f64; 3],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = slots.iter().flat_map(&f).collect();
    let a = Array2::from_shape_vec((slots.len(), 3), flat)
        .map_err(|e| IsncError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, a))
}

/// One closed-loop run: the per-slot arrays and the run's summary (a JSON text).
#[pyfunction]
#[pyo3(signature = (scenario, scheme = "isnc", lam = None, omega = None, look_ahead = None, seed = None, allocator = "core"))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    scheme: &str,
    lam: Option<f64>,
    omega: Option<f64>,
    look_ahead: Option<usize>,
    seed: Option<u64>,
    allocator: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = &scenario.inner;
    let cfg = RunConfig::request(
        sc,
        &RunRequest {
            scheme: Some(scheme),
            chase: lam,
            omega,
            look_ahead,
            allocator: Some(allocator),
            seed,
        },
    )
    .map_err(py_err)?;
    let slots = py.detach(|| isnc_host::run(sc, &cfg)).map_err(py_err)?;
    let summary = summarize(&slots, sc.params().users);
    let d = PyDict::new(py);
    d.set_item("n", column(py, &slots, |s| s.n as i64))?;
    d.set_item("rate", column(py, &slots, |s| s.rate_sum))?;
    d.set_item("served", column(py, &slots, |s| s.served as i64))?;
    d.set_item("scheduled", column(py, &slots, |s| s.scheduled as i64))?;
    d.set_item("nmse", column(py, &slots, |s| s.nmse_lin))?;
    d.set_item("est_err", column(py, &slots, |s| s.est_err_lin))?;
    d.set_item("pos_err", column(py, &slots, |s| s.position_error()))?;
    d.set_item(
        "leakage_violations",
        column(py, &slots, |s| s.leakage_violations as i64),
    )?;
    d.set_item("nav_feasible", column(py, &slots, |s| s.nav_feasible))?;
    d.set_item(
        "sigma_h2",
        column(py, &slots, |s| s.sigma_h2.unwrap_or(f64::NAN)),
    )?;
    d.set_item("q_b", positions(py, &slots, |s| s.q_b)?)?;
    d.set_item("q_e", positions(py, &slots, |s| s.q_e)?)?;
    d.set_item("q_e_hat", positions(py, &slots, |s| s.q_e_hat)?)?;
    let meta = serde_json::json!({
        "run": cfg.slug(),
        "config": cfg,
        "summary": summary,
        "errors": slots.iter().filter_map(|s| s.error.clone()).collect::<Vec<_>>(),
    });
    d.set_item("_meta", meta.to_string())?;
    Ok(d)
}

/// The reproduction's runs (from, or into, `cache`) and claims, as a JSON text: `runs`, one
/// object per run and seed with the columns of runs.csv; `claims`, one object per scenario and
/// claim with its parts' intervals.
#[pyfunction]
#[pyo3(signature = (scenarios, seeds, cache, seed = None, allocator = "core", overrides = Vec::new()))]
fn reproduce_json(
    py: Python<'_>,
    scenarios: Vec<String>,
    seeds: usize,
    cache: PathBuf,
    seed: Option<u64>,
    allocator: &str,
    overrides: Vec<String>,
) -> PyResult<String> {
    if !(1..=reproduce::MAX_SEEDS).contains(&seeds) {
        return Err(ArgumentError::new_err(format!(
            "argument seeds: {seeds}: between 1 and {}",
            reproduce::MAX_SEEDS
        )));
    }
    let overrides = overrides
        .iter()
        .map(|s| s.parse::<Override>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|m| ArgumentError::new_err(format!("argument set: {m}")))?;
    let allocator = isnc_host::sim::closed_loop::Allocator::by_name(allocator).map_err(py_err)?;
    py.detach(|| -> isnc_host::Result<String> {
        let sources = scenarios
            .iter()
            .map(|s| runs::Source::load_with(s, &overrides))
            .collect::<isnc_host::Result<Vec<_>>>()?;
        let campaign = reproduce::campaign(sources, allocator, seed, seeds)?;
        let outcome = runs::run_jobs(
            &campaign.sources,
            &campaign.jobs,
            &cache,
            &runs::RunOptions {
                shard: None,
                keep_slots: true,
                label: "isnc.reproduce".into(),
            },
        )?;
        let results: Vec<runs::RunResult> = outcome.results.into_iter().flatten().collect();
        Ok(reproduce_document(&results, &campaign, outcome.ran, outcome.loaded).to_string())
    })
    .map_err(py_err)
}

/// A real in the JSON document: a number, or (JSON has none) the text `inf`, `-inf` or `nan`,
/// which the Python layer reads back as the float.
fn real(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else if x.is_nan() {
        serde_json::json!("nan")
    } else if x > 0.0 {
        serde_json::json!("inf")
    } else {
        serde_json::json!("-inf")
    }
}

/// The runs table and the claims of a finished campaign.
fn reproduce_document(
    results: &[runs::RunResult],
    campaign: &reproduce::Campaign,
    ran: usize,
    loaded: usize,
) -> serde_json::Value {
    let mut rows = Vec::new();
    for src in &campaign.sources {
        let mut set: Vec<&runs::RunResult> = runs::RunSet::of(results, &src.hash).runs;
        set.sort_by_key(|r| (r.config.slug(), r.config.seed));
        for r in set {
            let (c, s) = (&r.config, &r.summary);
            rows.push(serde_json::json!({
                "scenario": c.scenario,
                "variant": src.label,
                "run": c.slug(),
                "seed": c.seed,
                "scheme": c.scheme.label,
                "lambda": c.chase,
                "L": c.look_ahead,
                "omega": c.omega,
                "allocator": format!("{:?}", c.allocator),
                "mean_nmse_lin": real(s.mean_nmse_lin),
                "mean_est_err_lin": real(s.mean_est_err_lin),
                "mean_pos_err_m": real(s.mean_pos_err_m),
                "avg_rate": real(s.avg_rate),
                "rate_per_served": real(s.rate_per_served()),
                "mean_served": real(s.mean_served),
                "scheduled_user_slots": s.scheduled_user_slots,
                "leakage_violations": s.leakage_violations,
                "leakage_violations_covered": s.leakage_violations_covered,
                "invalid_nav_slots": s.invalid_nav_slots.len(),
                "errors": s.errors,
                "alloc_us_median": real(s.alloc_us_median),
                "wall_s": real(r.wall_s),
            }));
        }
    }
    let mut judged = Vec::new();
    for i in 0..campaign.scenarios {
        for c in reproduce::claims_of(results, campaign, i) {
            let parts: Vec<serde_json::Value> = c
                .parts
                .iter()
                .map(|p| {
                    serde_json::json!({
                        "label": p.label,
                        "mean": p.interval.map(|x| real(x.mean)),
                        "lo": p.interval.map(|x| real(x.lo)),
                        "hi": p.interval.map(|x| real(x.hi)),
                        "n": p.interval.map(|x| x.n),
                        "relation": p.relation,
                        "shown": p.shown,
                        "verdict": p.verdict.label(),
                    })
                })
                .collect();
            let deciding = c.deciding().and_then(|p| p.interval);
            judged.push(serde_json::json!({
                "scenario": campaign.sources[i].scenario.name,
                "id": c.id,
                "claim": c.claim,
                "section": c.section,
                "quote": c.quote,
                "test": c.test,
                "measured": c.measured,
                "verdict": c.verdict.label(),
                "holds": c.holds(),
                "why": c.why,
                "mean": deciding.map(|x| real(x.mean)),
                "lo": deciding.map(|x| real(x.lo)),
                "hi": deciding.map(|x| real(x.hi)),
                "parts": parts,
            }));
        }
    }
    serde_json::json!({ "runs": rows, "claims": judged, "ran": ran, "loaded": loaded })
}

/// The calibration map (from, or into, `cache`) as a JSON text: `map`, one object per cell and
/// claim with the columns of map.csv (`calibrate::MapRow`, reals in full); `best`, the best
/// cell's name; `ran`, `loaded`; `cells`, `seeds`. The checks and their texts are the CLI's
/// (`calibrate::map`).
#[pyfunction]
#[pyo3(signature = (scenario, seeds, cache, echo_dbm = None, q_scale = None, tracker_model = None, seed = None, allocator = "core"))]
#[allow(clippy::too_many_arguments)]
fn calibrate_json(
    py: Python<'_>,
    scenario: &PyScenario,
    seeds: usize,
    cache: PathBuf,
    echo_dbm: Option<Vec<f64>>,
    q_scale: Option<Vec<f64>>,
    tracker_model: Option<Vec<String>>,
    seed: Option<u64>,
    allocator: &str,
) -> PyResult<String> {
    let allocator = isnc_host::Allocator::by_name(allocator).map_err(py_err)?;
    let sc = scenario.inner.clone();
    py.detach(move || -> isnc_host::Result<String> {
        let base = runs::Source::of(&sc)?;
        let map = calibrate::map(
            base,
            &calibrate::Request {
                echo_dbm,
                q_scales: q_scale,
                models: tracker_model,
                seeds,
                seed,
                allocator,
            },
        )?;
        let outcome = runs::run_jobs(
            &map.sources,
            &map.jobs,
            &cache,
            &runs::RunOptions {
                shard: None,
                keep_slots: false,
                label: "isnc.calibrate".into(),
            },
        )?;
        let results: Vec<runs::RunResult> = outcome.results.into_iter().flatten().collect();
        let judged = calibrate::judge(&results, &map.sources, &map.cells);
        let best = calibrate::best(&judged).map(|b| b.cell.name());
        let rows: Vec<serde_json::Value> = calibrate::map_rows(&judged, &map.sources)
            .into_iter()
            .map(|r| map_row(&r))
            .collect();
        Ok(serde_json::json!({
            "map": rows,
            "best": best,
            "ran": outcome.ran,
            "loaded": outcome.loaded,
            "cells": map.cells.len(),
            "seeds": map.seeds,
        })
        .to_string())
    })
    .map_err(py_err)
}

/// A row of the map with its reals as [`real`] writes them (an infinite interval end stays
/// infinite; `None`: not measured).
fn map_row(r: &calibrate::MapRow) -> serde_json::Value {
    let opt = |x: Option<f64>| x.map(real);
    serde_json::json!({
        "echo_dbm": real(r.echo_dbm),
        "q_scale": real(r.q_scale),
        "tracker_model": r.tracker_model,
        "cell": r.cell,
        "claim": r.claim,
        "verdict": r.verdict,
        "deciding_test": r.deciding_test,
        "mean": opt(r.mean),
        "lo": opt(r.lo),
        "hi": opt(r.hi),
        "claims_held": r.claims_held,
        "claims_held_1_8": r.claims_held_1_8,
        "isnc_gs_ratio_mean": real(r.isnc_gs_ratio_mean),
        "isnc_gs_ratio_lo": real(r.isnc_gs_ratio_lo),
        "isnc_gs_ratio_hi": real(r.isnc_gs_ratio_hi),
        "leakage_violations": r.leakage_violations,
        "scheduled_user_slots": r.scheduled_user_slots,
        "leakage_rate": real(r.leakage_rate),
        "leakage_rate_lo": real(r.leakage_rate_lo),
        "leakage_rate_hi": real(r.leakage_rate_hi),
        "leakage_violations_covered": r.leakage_violations_covered,
        "seeds": r.seeds,
        "scenario_hash": r.scenario_hash,
    })
}

/// A complex vector from its real and imaginary parts.
fn cvec((re, im): (Vec<f64>, Vec<f64>)) -> CVec {
    CVec { re, im }
}

/// A core error as the Python exception (CoreError, the text `core: ...`).
fn core_err(e: isnc_core::Error) -> PyErr {
    py_err(isnc_host::Error::Core(e))
}

/// sigma_h^2 as the scenario's pipeline computes it (`Onboard::bound_of`): the committed int8
/// network's bound (`isnc_core::bound::error_bound`) for the predicted E-UAV position `q_e`, its
/// 3 x 3 position covariance and the planned I-UAV position `q_b`, fed as `input` says
/// (default: the scenario's `[bound] input`), times the scenario's `bound.margin`.
#[pyfunction]
#[pyo3(signature = (scenario, q_e, covariance, q_b, input = None))]
fn error_bound(
    scenario: &PyScenario,
    q_e: [f64; 3],
    covariance: [[f64; 3]; 3],
    q_b: [f64; 3],
    input: Option<&str>,
) -> PyResult<f64> {
    let sc = &scenario.inner;
    let m = sc.mission();
    let input = match input {
        None => m.bound_input,
        Some("covariance") => BoundInput::Covariance,
        Some("paper") => BoundInput::Paper,
        Some(other) => {
            return Err(ArgumentError::new_err(format!(
                "argument input: {other:?}: covariance or paper"
            )))
        }
    };
    let cov = Matrix3::from_fn(|i, j| covariance[i][j]);
    let s = bound::error_bound(
        sc.params(),
        &Vector3::from(q_e),
        &cov,
        &Vector3::from(q_b),
        input,
    )
    .map_err(core_err)?;
    Ok(s * m.bound_margin)
}

/// A 6 x 6 numpy array.
fn matrix6<'py>(py: Python<'py>, m: &Matrix6<f64>) -> Bound<'py, PyArray2<f64>> {
    PyArray2::from_owned_array(py, Array2::from_shape_fn((6, 6), |(i, j)| m[(i, j)]))
}

/// One slot of the scenario's tracker (`isnc_core::tracking::Tracker`): from the posterior
/// (`x`, `covariance`) of the previous slot, the prediction, the posterior information at the
/// own state (`Tracker::information`) and the update with the echo `z` (None: missed) received
/// with the AN beam `w_e` from own state (`q_b`, `v_b`). A fresh tracker each call: an IMM
/// starts from its stationary mode probabilities, the gate's rejection count from 0.
#[pyfunction]
#[pyo3(signature = (scenario, x, covariance, q_b, v_b, w_e, z = None))]
#[allow(clippy::too_many_arguments)]
fn track_step<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    x: [f64; 6],
    covariance: [[f64; 6]; 6],
    q_b: [f64; 3],
    v_b: [f64; 3],
    w_e: (Vec<f64>, Vec<f64>),
    z: Option<[f64; 4]>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = &scenario.inner;
    let params = sc.params();
    let w_e = cvec(w_e)
        .to_steering("w_e")
        .map_err(|m| ArgumentError::new_err(format!("argument w_e: {m}")))?;
    let own = OwnState {
        q: Vector3::from(q_b),
        v: Vector3::from(v_b),
    };
    let p0 = Matrix6::from_fn(|i, j| covariance[i][j]);
    let mut t = Tracker::new(*sc.config.tracker(), params.slot_s, Vector6::from(x), p0)
        .map_err(core_err)?;
    t.predict();
    let (x_pred, p_pred) = (*t.predicted(), *t.predicted_covariance());
    let info = t.information(params, &own).map_err(core_err)?;
    let z = z.map(Vector4::from);
    let report = t.update(params, z.as_ref(), &own, &w_e).map_err(core_err)?;
    let d = PyDict::new(py);
    d.set_item("x_pred", PyArray1::from_slice(py, x_pred.as_slice()))?;
    d.set_item("P_pred", matrix6(py, &p_pred))?;
    d.set_item("per_gain", matrix6(py, &info.per_gain))?;
    d.set_item("x", PyArray1::from_slice(py, t.estimate().as_slice()))?;
    d.set_item("P", matrix6(py, t.covariance()))?;
    d.set_item("kind", report.kind.name())?;
    d.set_item("nis", report.nis)?;
    d.set_item("snr", report.snr)?;
    Ok(d)
}

/// The noise-free echo measurement g_n(x) (`isnc_core::sensing::measure`, the scenario's
/// azimuth model) of E-UAV state `x` from own state (`q_b`, `v_b`): [r (m), r_dot (m/s),
/// azimuth (rad), sin(elevation)].
#[pyfunction]
fn measure<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    x: [f64; 6],
    q_b: [f64; 3],
    v_b: [f64; 3],
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let own = OwnState {
        q: Vector3::from(q_b),
        v: Vector3::from(v_b),
    };
    let z = sensing::measure(
        scenario.inner.config.tracker().azimuth,
        &Vector6::from(x),
        &own,
    )
    .map_err(core_err)?;
    Ok(PyArray1::from_slice(py, z.as_slice()))
}

/// The extension module.
#[pymodule]
fn _isnc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(reproduce_json, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate_json, m)?)?;
    m.add_function(wrap_pyfunction!(solve_slot_json, m)?)?;
    m.add_function(wrap_pyfunction!(error_bound, m)?)?;
    m.add_function(wrap_pyfunction!(track_step, m)?)?;
    m.add_function(wrap_pyfunction!(measure, m)?)?;
    m.add("IsncError", m.py().get_type::<IsncError>())?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add("ArgumentError", m.py().get_type::<ArgumentError>())?;
    m.add("CoreError", m.py().get_type::<CoreError>())?;
    m.add("SlotError", m.py().get_type::<SlotError>())?;
    m.add("MAX_SEEDS", reproduce::MAX_SEEDS)?;
    Ok(())
}
