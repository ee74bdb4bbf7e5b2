"""isnc from Python: the host library of isnc (the Rust workspace's ``isnc-host``), called
directly, with numpy arrays out.

Scenarios load and validate as the ``isnc`` CLI loads them (the same errors), a closed-loop run
returns its per-slot arrays, and the reproduction returns the runs table and the paper's claims
with their 95 % intervals, reading and filling the same run cache as ``isnc reproduce``.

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
from typing import Any, Dict, Iterable, List, Optional, Sequence, Union

import numpy as np

from . import _isnc
from ._isnc import ArgumentError, CoreError, IsncError, ScenarioError

__all__ = [
    "Scenario",
    "run",
    "reproduce",
    "IsncError",
    "ScenarioError",
    "ArgumentError",
    "CoreError",
    "DEFAULT_CACHE",
    "PRESETS",
]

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

    ``scheme``: ``isnc``, ``gs``, ``wns`` or ``scss``; ``lam`` (lambda, in (-1, 1)), ``omega`` and
    ``L`` (1..=8) default to the scenario's mission (0.5, 0 and 5 for the presets), ``seed`` to the
    scenario's seed (2024 for ``paper``); ``allocator``: ``core`` (on-board) or ``sdp`` (the
    paper's SDP, the reference).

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
