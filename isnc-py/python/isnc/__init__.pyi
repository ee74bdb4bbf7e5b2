"""Type stubs of the isnc package (see isnc/__init__.py for the full docstrings)."""

import os
from typing import Any, Dict, Iterable, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PRESETS: Tuple[str, ...]
DEFAULT_CACHE: str

class IsncError(Exception):
    """An error of isnc's host library; the message is the Rust error's text."""

class ScenarioError(IsncError):
    """A scenario that does not load or validate (the message names the file and the key)."""

class ArgumentError(IsncError):
    """An argument the library rejects (a scheme, an allocator, a count)."""

class CoreError(IsncError):
    """An input the on-board core rejects (lambda outside (-1, 1), L outside 1..=8, ...)."""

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
