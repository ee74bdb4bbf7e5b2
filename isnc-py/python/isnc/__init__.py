"""isnc from Python: the host library of isnc (the Rust workspace's ``isnc-host``), called
directly, with numpy arrays out.

Scenarios load and validate as the ``isnc`` CLI loads them (the same errors), a closed-loop run
returns its per-slot arrays, and the reproduction (and the calibration map) return the runs
table and the paper's claims with their 95 % intervals, reading and filling the same run cache
as ``isnc reproduce`` (``isnc calibrate``). One slot's pieces are there too: the allocators on a
slot problem made of numpy arrays (:func:`solve_slot`), the error bound (:func:`error_bound`) and
one tracker step (:func:`track_step`).

>>> import isnc
>>> sc = isnc.Scenario.preset("paper")
>>> r = isnc.run(sc, seed=2024)
>>> float(r["rate"].mean())  # doctest: +SKIP
13.4...

Every call that runs the closed loop releases the GIL. Errors are :class:`IsncError` subclasses
carrying the Rust error's text.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _isnc
from ._isnc import ArgumentError, CoreError, IsncError, ScenarioError, SlotError

__all__ = [
    "Scenario",
    "run",
    "reproduce",
    "calibrate",
    "solve_slot",
    "error_bound",
    "track_step",
    "measure",
    "IsncError",
    "ScenarioError",
    "ArgumentError",
    "CoreError",
    "SlotError",
    "DEFAULT_CACHE",
    "PRESETS",
    "MAX_SEEDS",
    "M_TX",
]

#: Largest number of seeds :func:`reproduce` and :func:`calibrate` accept.
MAX_SEEDS: int = _isnc.MAX_SEEDS

#: The shipped presets (embedded in the library).
PRESETS = ("paper", "table-literal", "ideal-sic")

#: The run cache ``isnc reproduce`` and ``isnc calibrate`` use by default (relative to the
#: working directory): a run done by either is loaded here, and the other way round.
DEFAULT_CACHE = os.path.join("out", "reproduce", "cache")


class Scenario:
    """A loaded, validated scenario: Table I, the GU layout, the E-UAV, the tracker, the default
    mission and the seed, as in ``scenarios/*.toml``.

    Fields are read and changed by their dotted key in the file, in the file's units (powers in
    dB / dBm): ``sc["system.noise_echo_dbm"]``, ``sc["tracker.gate_nis"] = 12``. A change is
    validated as the file is (the CLI's ``--set``); a rejected value raises
    :class:`ScenarioError` and leaves the scenario unchanged.
    """

    __slots__ = ("_inner",)

    def __init__(self, inner: "_isnc.Scenario") -> None:
        self._inner = inner

    @classmethod
    def preset(cls, name: str) -> "Scenario":
        """A shipped preset: ``paper``, ``table-literal`` or ``ideal-sic``."""
        return cls(_isnc.Scenario.preset(name))

    @classmethod
    def load(cls, path: Union[str, "os.PathLike[str]"]) -> "Scenario":
        """A scenario from a TOML file."""
        return cls(_isnc.Scenario.load(os.fspath(path)))

    @classmethod
    def resolve(cls, spec: str) -> "Scenario":
        """A path to an existing TOML file, else a preset name (the CLI's ``--scenario``)."""
        return cls(_isnc.Scenario.resolve(spec))

    @classmethod
    def from_toml(cls, text: str, origin: str = "<string>") -> "Scenario":
        """A scenario from TOML text; ``origin`` names it in errors."""
        return cls(_isnc.Scenario.from_toml(text, origin))

    @property
    def name(self) -> str:
        """The scenario's ``name``."""
        return self._inner.name

    @property
    def file(self) -> str:
        """Where it was loaded from (``paper (embedded preset)`` for a preset)."""
        return self._inner.file

    @property
    def seed(self) -> int:
        """The world's default seed (``seed`` in the file)."""
        return self._inner.seed

    @property
    def slots(self) -> int:
        """Number of slots N (``system.slots``)."""
        return self._inner.slots

    @property
    def users(self) -> int:
        """Number of ground users K (``system.users``)."""
        return self._inner.users

    @property
    def hash(self) -> str:
        """The content hash the run cache files this scenario's runs under."""
        return self._inner.hash

    def to_toml(self) -> str:
        """The scenario's TOML text (after changes: re-serialised, without comments)."""
        return self._inner.to_toml()

    def __getitem__(self, key: str) -> Any:
        """The value at dotted ``key`` (e.g. ``system.p_max_dbm``); KeyError if not set."""
        return self._inner.get(key)

    def get(self, key: str, default: Any = None) -> Any:
        """The value at dotted ``key``, or ``default`` when the file does not set it."""
        try:
            return self._inner.get(key)
        except KeyError:
            return default

    def __setitem__(self, key: str, value: Any) -> None:
        """Sets dotted ``key`` to ``value``, validated (ScenarioError, unchanged, if rejected)."""
        self._inner = self._inner.with_value(key, value)

    def with_values(self, **values: Any) -> "Scenario":
        """A copy with fields changed; keyword names use ``__`` for the dots
        (``sc.with_values(system__noise_echo_dbm=-75)``)."""
        inner = self._inner
        for k, v in values.items():
            inner = inner.with_value(k.replace("__", "."), v)
        return Scenario(inner)

    def with_set(self, overrides: Iterable[str]) -> "Scenario":
        """A copy with ``KEY=VALUE`` overrides applied exactly as the CLI's ``--set``."""
        return Scenario(self._inner.with_set(list(overrides)))

    def __repr__(self) -> str:
        return repr(self._inner)


def _scenario(s: Union[Scenario, str]) -> Scenario:
    return s if isinstance(s, Scenario) else Scenario.resolve(s)


def run(
    scenario: Union[Scenario, str],
    scheme: str = "isnc",
    lam: Optional[float] = None,
    omega: Optional[float] = None,
    L: Optional[int] = None,
    seed: Optional[int] = None,
    allocator: str = "core",
) -> Dict[str, Any]:
    """One closed-loop run, as ``isnc run`` (and each run of ``isnc reproduce``) runs it.

    ``scheme``: ``isnc``, ``gs``, ``wns``, ``scss`` or ``isnc-set`` (ISNC-E, beyond the paper:
    robust over the set shaped by the tracker's covariance); ``lam`` (lambda, in (-1, 1)),
    ``omega`` and ``L`` (1..=8) default to the scenario's mission (0.5, 0 and 5 for the presets),
    ``seed`` to the scenario's seed (2024 for ``paper``); ``allocator``: ``core`` (on-board) or
    ``sdp`` (the paper's SDP, the reference; not for ``isnc-set``).

    Returns a dict of numpy arrays, one entry per slot n = 1..N:

    * ``n`` (int), ``rate`` (bit/s/Hz: the summed secure rate of the securely served users;
      ``rate.mean() / K`` is the run's average rate per user), ``served`` and ``scheduled``
      (users), ``leakage_violations`` (scheduled users whose true leakage exceeds R_Leakage),
      ``nav_feasible`` (bool), ``sigma_h2`` (the bound used, W; NaN when none);
    * ``nmse`` (Tr C_e / MSE_max), ``est_err`` (|alpha_e - alpha_hat|^2 / MSE_max), ``pos_err``
      (m, |q_e - q_e_hat|);
    * ``q_b``, ``q_e``, ``q_e_hat`` (N x 3, m): the I-UAV, the true E-UAV and its estimate;

    and ``run`` (the run's name), ``config`` and ``summary`` (dicts: the run's settings, and its
    averages as ``runs.csv`` has them), ``errors`` (the core's error messages, if any slot had
    one). The values equal the CLI's ``isnc run --csv`` and reproduce's
    ``series/<run>.seeds.csv`` for the same run.
    """
    sc = _scenario(scenario)
    d = _isnc.run(sc._inner, scheme, lam, omega, L, seed, allocator)
    meta = json.loads(d.pop("_meta"))
    d.update(meta)
    return d


_NONFINITE = {"inf": float("inf"), "-inf": float("-inf"), "nan": float("nan")}


def _number(v: Any) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)) or v in _NONFINITE or v is None


def _table(rows: List[Dict[str, Any]], as_frame: Optional[bool]) -> Any:
    """Rows of equal keys as a dict of numpy arrays, or a pandas DataFrame. A numeric column
    with a missing value (None) or a real is float (None: NaN); the texts ``inf``, ``-inf`` and
    ``nan`` of the JSON document are those floats."""
    cols: Dict[str, Any] = {}
    keys = list(rows[0].keys()) if rows else []
    for k in keys:
        vals = [r[k] for r in rows]
        if all(isinstance(v, bool) for v in vals):
            cols[k] = np.array(vals, dtype=bool)
        elif all(_number(v) for v in vals) and not all(v is None for v in vals):
            if all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
                cols[k] = np.array(vals, dtype=np.int64)
            else:
                cols[k] = np.array(
                    [np.nan if v is None else _NONFINITE.get(v, v) if isinstance(v, str) else v
                     for v in vals],
                    dtype=float,
                )
        else:
            cols[k] = np.array(vals, dtype=object)
    if as_frame is not False:
        try:
            import pandas as pd  # type: ignore
        except ImportError:
            if as_frame:
                raise
        else:
            return pd.DataFrame(cols)
    return cols


def reproduce(
    scenarios: Union[str, Sequence[str]] = ("paper",),
    seeds: int = 20,
    seed: Optional[int] = None,
    allocator: str = "core",
    cache: Union[str, "os.PathLike[str]", None] = None,
    set: Sequence[str] = (),
    as_frame: Optional[bool] = None,
) -> Dict[str, Any]:
    """The paper's Section IV over ``seeds`` world-noise seeds, as ``isnc reproduce`` runs it
    (the same plan of runs, the same claims), returned as data; no files but the cache.

    ``scenarios``: preset names or TOML files; ``seed``: the first seed (default: each scenario's);
    ``set``: ``KEY=VALUE`` overrides as the CLI's ``--set``; ``cache``: the run cache (default
    :data:`DEFAULT_CACHE`, the CLI's default): finished runs load from it, new ones are written to
    it, so a campaign the CLI ran is not run again and the other way round. Progress is drawn on
    stderr.

    Returns ``{"runs": ..., "claims": ..., "parts": ..., "ran": int, "loaded": int}``: ``runs`` a
    row per run and seed with the columns of ``runs.csv``; ``claims`` a row per scenario and claim
    (``id``, ``claim``, ``verdict``, ``holds``, and the deciding inequality's ``mean``, ``lo``,
    ``hi``: its two-sided 95 % Student-t interval over the seeds); ``parts`` a row per inequality.
    Each table is a pandas DataFrame when pandas is installed (``as_frame=False``: always a dict
    of numpy arrays).
    """
    names = [scenarios] if isinstance(scenarios, str) else list(scenarios)
    cache = DEFAULT_CACHE if cache is None else os.fspath(cache)
    doc = json.loads(
        _isnc.reproduce_json(names, int(seeds), cache, seed, allocator, [str(s) for s in set])
    )
    parts = []
    for c in doc["claims"]:
        for p in c.pop("parts"):
            parts.append({"scenario": c["scenario"], "id": c["id"], **p})
    return {
        "runs": _table(doc["runs"], as_frame),
        "claims": _table(doc["claims"], as_frame),
        "parts": _table(parts, as_frame),
        "ran": doc["ran"],
        "loaded": doc["loaded"],
    }


def calibrate(
    scenario: Union[Scenario, str] = "paper",
    seeds: int = 10,
    echo_dbm: Optional[Sequence[float]] = None,
    q_scale: Optional[Sequence[float]] = None,
    tracker_model: Optional[Sequence[str]] = None,
    seed: Optional[int] = None,
    allocator: str = "core",
    cache: Union[str, "os.PathLike[str]", None] = None,
    as_frame: Optional[bool] = None,
) -> Dict[str, Any]:
    """The calibration map, as ``isnc calibrate`` makes it (the same grid, the same checks and
    error texts, the same claims), returned as data; no files but the cache.

    Every cell is a variant of ``scenario``: ``system.noise_echo_dbm`` = each of ``echo_dbm``
    (dBm; default -99, -95, -90, ..., -50), ``tracker.process_noise`` times each of ``q_scale``
    (default 1, 0.3, 0.1, 0.03) and ``tracker.model`` each of ``tracker_model`` (default ``cv``,
    and ``imm`` when the scenario format has it), judged over ``seeds`` world-noise seeds from
    ``seed`` (default: the scenario's) exactly as :func:`reproduce` judges a scenario. ``cache``
    (default :data:`DEFAULT_CACHE`) is shared with the CLI and :func:`reproduce`: a cell equal to
    a scenario already run is loaded, not run. Progress is drawn on stderr; the GIL is released.

    Returns ``{"map": ..., "best": str or None, "ran": int, "loaded": int, "cells": int,
    "seeds": int}``: ``map`` a row per cell and claim with the columns of ``map.csv``
    (docs/outputs.md; reals in full, NaN where the CSV is empty), a pandas DataFrame when pandas
    is installed (``as_frame=False``: a dict of numpy arrays); ``best`` the best cell's name
    (most claims holding, then the lowest leakage rate, then the highest ISNC/GS ratio).
    Refusals (an unknown tracker model, an empty axis, too many cells or cell-seeds, seeds
    outside 1..=:data:`MAX_SEEDS`) raise :class:`ArgumentError` with the CLI's text.
    """
    sc = _scenario(scenario)
    cache = DEFAULT_CACHE if cache is None else os.fspath(cache)
    floats = lambda v: None if v is None else [float(x) for x in v]
    doc = json.loads(
        _isnc.calibrate_json(
            sc._inner,
            int(seeds),
            cache,
            floats(echo_dbm),
            floats(q_scale),
            None if tracker_model is None else [str(m) for m in tracker_model],
            seed,
            allocator,
        )
    )
    return {
        "map": _table(doc["map"], as_frame),
        "best": doc["best"],
        "ran": doc["ran"],
        "loaded": doc["loaded"],
        "cells": doc["cells"],
        "seeds": doc["seeds"],
    }


#: Transmit antennas M_b (the UPA's 4 x 4): the length of every beam and channel.
M_TX = 16


def _complex(name: str, a: Any, ndim: int) -> "np.ndarray":
    x = np.asarray(a)
    if x.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-d array, got shape {x.shape}")
    return x.astype(complex)


def _parts(x: "np.ndarray") -> Any:
    return (x.real.tolist(), x.imag.tolist())


def _real(name: str, a: Any, shape: Tuple[int, ...]) -> List[Any]:
    x = np.asarray(a, dtype=float)
    if x.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {x.shape}")
    return x.tolist()


def solve_slot(
    scenario: Union[Scenario, str],
    channels: Any,
    h_be: Any,
    sigma_h2: float,
    a_e: Any,
    prior_covariance: Any,
    per_gain: Any,
    omega: Optional[float] = None,
    allocator: str = "core",
    precision: str = "f32",
    full: bool = False,
    all_schedules: bool = False,
    clarabel: bool = False,
    set_m: Any = None,
    set_rho: Optional[float] = None,
) -> Dict[str, Any]:
    """One slot's robust resource allocation, as ``isnc slot solve`` solves a slot file (the same
    code, the same numbers): the problem of eq. ProblemFormulation made of numpy arrays and the
    scenario's Table I, solved by the on-board allocator (``allocator="core"``, in ``precision``
    ``f32`` as on the flight computer or ``f64``) or the paper's SDP (``"sdp"``: ``full``
    formulation, ``all_schedules``, ``clarabel`` as the CLI's flags), then judged by the exact
    verifier (C1, C2, and the robust C3 by its exact worst case over the uncertainty ball).

    ``channels``: the users' channels h_k[n], K x 16 complex (K = the scenario's users);
    ``h_be``: the predicted wiretap channel (16 complex); ``sigma_h2``: the bound on its squared
    error (W); ``a_e``: the steering vector toward the predicted E-UAV (16 complex);
    ``prior_covariance``: C_e[n|n-1] (6 x 6, symmetric positive definite); ``per_gain``: the
    information per unit of AN gain (6 x 6, symmetric positive semidefinite), so that
    C_e^{-1}[n](g) = C_e^{-1}[n|n-1] + g per_gain; ``omega`` (default: the scenario's mission).
    ``set_m`` (16 x 3 complex, M = kappa J L) and ``set_rho`` (the residual ball's radius), both
    or neither: the problem is robust over ISNC-E's set S = { M z + r : |z| <= 1, |r| <= rho }
    instead of the ball (``sigma_h2`` is then not used by C3), for both allocators and the
    verifier. A slot file of ``isnc slot dump`` holds exactly these (complex vectors as
    ``re``/``im``; ``set`` with ``m`` as the three columns, for ``--scheme isnc-set``).

    Returns a dict: ``served`` (int), ``served_users`` (int array, 0-based), ``order`` (the
    correlation order), ``w`` (K x 16 complex: user k's beam, zero for an unserved user), ``w_e``
    (16 complex, the AN beam), ``objective``, ``mse`` (Tr C_e[n] at the AN's gain),
    ``sensing_gain``, ``power`` (W), ``rates`` and ``worst_leakage_rates`` (bit/s/Hz per served
    user), ``verified`` (bool: the exact verifier's verdict) and ``violations`` (its findings),
    ``solve_ms``; for the SDP also ``source``, ``unknown_schedules`` and ``schedules``.

    A problem the allocators refuse raises :class:`SlotError` with the Rust error's text (the
    field named, e.g. ``slot <arrays>: prior_covariance: not positive definite``); a failure of
    the core allocator :class:`CoreError`.
    """
    sc = _scenario(scenario)
    ch = _complex("channels", channels, 2)
    out = json.loads(
        _isnc.solve_slot_json(
            sc._inner,
            [(r.real.tolist(), r.imag.tolist()) for r in ch],
            _parts(_complex("h_be", h_be, 1)),
            float(sigma_h2),
            _parts(_complex("a_e", a_e, 1)),
            np.asarray(prior_covariance, dtype=float).tolist(),
            np.asarray(per_gain, dtype=float).tolist(),
            None if omega is None else float(omega),
            allocator,
            precision,
            bool(full),
            bool(all_schedules),
            bool(clarabel),
            None if set_m is None else [_parts(c) for c in _complex("set_m", set_m, 2).T],
            None if set_rho is None else float(set_rho),
        )
    )
    w = np.zeros((ch.shape[0], M_TX), dtype=complex)
    for b in out.pop("w"):
        w[b["user"]] = np.array(b["re"]) + 1j * np.array(b["im"])
    out["w"] = w
    out["w_e"] = np.array(out["w_e"]["re"]) + 1j * np.array(out["w_e"]["im"])
    for k in ("served_users", "order"):
        out[k] = np.array(out[k], dtype=np.int64)
    for k in ("rates", "worst_leakage_rates"):
        out[k] = np.array(out[k], dtype=float)
    return out


def error_bound(
    scenario: Union[Scenario, str],
    q_e: Any,
    covariance: Any,
    q_b: Any,
    input: Optional[str] = None,
) -> float:
    """sigma_h^2 (W), the bound on the wiretap channel's squared prediction error, as the
    scenario's pipeline computes it each slot: the committed int8 network of Fig.
    ChannelPredictModel (``isnc_core::bound::error_bound``) for the predicted E-UAV position
    ``q_e`` (3, m), its position covariance (3 x 3, m^2: on board the position block of
    C_e[n|n-1]) and the planned I-UAV position ``q_b`` (3, m), times the scenario's
    ``bound.margin``. ``input``: ``"covariance"`` (the whole covariance and the calibrated
    margin) or ``"paper"`` (its diagonal, as the paper feeds it); default the scenario's
    ``[bound] input``. Inputs the core refuses (a covariance that is not one, a prediction beyond
    the bound's domain, coinciding positions) raise :class:`CoreError`.
    """
    sc = _scenario(scenario)
    return _isnc.error_bound(
        sc._inner,
        _real("q_e", q_e, (3,)),
        _real("covariance", covariance, (3, 3)),
        _real("q_b", q_b, (3,)),
        input,
    )


def track_step(
    scenario: Union[Scenario, str],
    x: Any,
    covariance: Any,
    q_b: Any,
    v_b: Any,
    w_e: Any,
    z: Any = None,
) -> Dict[str, Any]:
    """One slot of the scenario's E-UAV tracker (the core's EKF, ``isnc_core::tracking``): from
    the previous posterior ``x`` (6: position m, velocity m/s) and ``covariance`` (6 x 6), the
    prediction, then the update with the echo ``z`` (4: range m, range rate m/s, azimuth rad,
    sin elevation, as :func:`measure` gives; None: a missed echo) received from own state
    ``q_b``, ``v_b`` (3 each) with the AN beam ``w_e`` (16 complex; its gain toward the E-UAV sets
    the echo's SNR). Each call starts a fresh tracker (an IMM from its stationary mode
    probabilities, the gate's rejection count from 0).

    Returns ``x_pred``, ``P_pred`` (alpha_e[n|n-1], C_e[n|n-1]), ``per_gain`` (the information per
    unit of AN gain at the prediction, as :func:`solve_slot` takes it), ``x``, ``P`` (the
    posterior), ``kind`` (``accepted``, ``missed``, ``no-signal``, ``rejected``, ``readmitted``,
    ``reinitialized``), ``nis`` and ``snr``. Inputs the core refuses (a covariance that is not
    positive definite, a non-finite value) raise :class:`CoreError` with its text.
    """
    sc = _scenario(scenario)
    return _isnc.track_step(
        sc._inner,
        _real("x", x, (6,)),
        _real("covariance", covariance, (6, 6)),
        _real("q_b", q_b, (3,)),
        _real("v_b", v_b, (3,)),
        _parts(_complex("w_e", w_e, 1)),
        None if z is None else _real("z", z, (4,)),
    )


def measure(scenario: Union[Scenario, str], x: Any, q_b: Any, v_b: Any) -> "np.ndarray":
    """The noise-free echo measurement g_n(x) of E-UAV state ``x`` (6) from own state ``q_b``,
    ``v_b``, in the scenario's azimuth model: [range m, range rate m/s, azimuth rad, sin
    elevation] (eq. MeasurementModel_I)."""
    sc = _scenario(scenario)
    return _isnc.measure(
        sc._inner, _real("x", x, (6,)), _real("q_b", q_b, (3,)), _real("v_b", v_b, (3,))
    )
