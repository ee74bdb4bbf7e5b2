"""Type stubs of the isnc package (see isnc/__init__.py for the full docstrings)."""

import os
from typing import Any, Dict, Iterable, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PRESETS: Tuple[str, ...]
DEFAULT_CACHE: str
MAX_SEEDS: int
M_TX: int

class IsncError(Exception):
    """An error of isnc's host library; the message is the Rust error's text."""

class ScenarioError(IsncError):
    """A scenario that does not load or validate (the message names the file and the key)."""

class ArgumentError(IsncError):
    """An argument the library rejects (a scheme, an allocator, a count)."""

class CoreError(IsncError):
    """An input the on-board core rejects (lambda outside (-1, 1), L outside 1..=8, ...)."""

class SlotError(IsncError):
    """A slot problem the allocators refuse; the message names the field."""

class Scenario:
    """A loaded, validated scenario; fields by dotted key in the file's units."""

    @classmethod
    def preset(cls, name: str) -> "Scenario": ...
    @classmethod
    def load(cls, path: Union[str, "os.PathLike[str]"]) -> "Scenario": ...
    @classmethod
    def resolve(cls, spec: str) -> "Scenario": ...
    @classmethod
    def from_toml(cls, text: str, origin: str = ...) -> "Scenario": ...
    @property
    def name(self) -> str: ...
    @property
    def file(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def slots(self) -> int: ...
    @property
    def users(self) -> int: ...
    @property
    def hash(self) -> str: ...
    def to_toml(self) -> str: ...
    def __getitem__(self, key: str) -> Any: ...
    def get(self, key: str, default: Any = ...) -> Any: ...
    def __setitem__(self, key: str, value: Any) -> None: ...
    def with_values(self, **values: Any) -> "Scenario": ...
    def with_set(self, overrides: Iterable[str]) -> "Scenario": ...

def run(
    scenario: Union[Scenario, str],
    scheme: str = ...,
    lam: Optional[float] = ...,
    omega: Optional[float] = ...,
    L: Optional[int] = ...,
    seed: Optional[int] = ...,
    allocator: str = ...,
) -> Dict[str, Any]:
    """One closed-loop run: per-slot arrays (`rate`, `served`, `nmse`, `pos_err`, `q_b`,
    `q_e`, `q_e_hat`, ...) plus `run`, `config`, `summary`, `errors`."""

def reproduce(
    scenarios: Union[str, Sequence[str]] = ...,
    seeds: int = ...,
    seed: Optional[int] = ...,
    allocator: str = ...,
    cache: Union[str, "os.PathLike[str]", None] = ...,
    set: Sequence[str] = ...,
    as_frame: Optional[bool] = ...,
) -> Dict[str, Any]:
    """The paper's Section IV as data: `runs`, `claims`, `parts` tables, `ran`, `loaded`."""

def calibrate(
    scenario: Union[Scenario, str] = ...,
    seeds: int = ...,
    echo_dbm: Optional[Sequence[float]] = ...,
    q_scale: Optional[Sequence[float]] = ...,
    tracker_model: Optional[Sequence[str]] = ...,
    seed: Optional[int] = ...,
    allocator: str = ...,
    cache: Union[str, "os.PathLike[str]", None] = ...,
    as_frame: Optional[bool] = ...,
) -> Dict[str, Any]:
    """The calibration map as data: `map` (a row per cell and claim, map.csv's columns),
    `best`, `ran`, `loaded`, `cells`, `seeds`."""

def solve_slot(
    scenario: Union[Scenario, str],
    channels: npt.ArrayLike,
    h_be: npt.ArrayLike,
    sigma_h2: float,
    a_e: npt.ArrayLike,
    prior_covariance: npt.ArrayLike,
    per_gain: npt.ArrayLike,
    omega: Optional[float] = ...,
    allocator: str = ...,
    precision: str = ...,
    full: bool = ...,
    all_schedules: bool = ...,
    clarabel: bool = ...,
) -> Dict[str, Any]:
    """One slot by the core allocator or the SDP, verified: `served_users`, `w` (K x 16
    complex), `w_e` (16 complex), `objective`, `mse`, `verified`, `violations`, ..."""

def error_bound(
    scenario: Union[Scenario, str],
    q_e: npt.ArrayLike,
    covariance: npt.ArrayLike,
    q_b: npt.ArrayLike,
    input: Optional[str] = ...,
) -> float:
    """sigma_h^2 (W) of the int8 bound network times the scenario's margin, as the pipeline."""

def track_step(
    scenario: Union[Scenario, str],
    x: npt.ArrayLike,
    covariance: npt.ArrayLike,
    q_b: npt.ArrayLike,
    v_b: npt.ArrayLike,
    w_e: npt.ArrayLike,
    z: Optional[npt.ArrayLike] = ...,
) -> Dict[str, Any]:
    """One tracker slot: `x_pred`, `P_pred`, `per_gain`, `x`, `P` (numpy), `kind`, `nis`,
    `snr`."""

def measure(
    scenario: Union[Scenario, str],
    x: npt.ArrayLike,
    q_b: npt.ArrayLike,
    v_b: npt.ArrayLike,
) -> npt.NDArray[np.float64]:
    """The noise-free echo measurement [range, range rate, azimuth, sin elevation]."""
