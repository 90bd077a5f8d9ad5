import os
from typing import Any, Iterable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from .errors import (
    ComcalError as ComcalError,
    MergeError as MergeError,
    NoStatistics as NoStatistics,
    ReplayMismatch as ReplayMismatch,
    RunFailed as RunFailed,
    ScenarioError as ScenarioError,
    TelemetryError as TelemetryError,
)
from ._telemetry import (
    read_telemetry_csv as read_telemetry_csv,
    write_telemetry_csv as write_telemetry_csv,
)

_ScenarioSpec = Union[str, "os.PathLike[str]", Mapping[str, Any]]
_Settings = Mapping[str, Any]

__all__ = [
    "run", "montecarlo", "montecarlo_merge", "design", "estimate", "replay",
    "scenario", "scenario_names", "scenario_to_toml", "scenario_from_toml",
    "montecarlo_shard", "read_telemetry_csv", "write_telemetry_csv",
    "Result", "ComcalError", "ScenarioError", "RunFailed", "NoStatistics",
    "MergeError", "TelemetryError", "ReplayMismatch", "MAX_RUNS",
]

MAX_RUNS: int

class Result:
    data: dict[str, Any]
    timeseries: Optional[dict[str, npt.NDArray[np.float64]]]
    def __init__(
        self,
        data: dict[str, Any],
        timeseries: Optional[dict[str, npt.NDArray[np.float64]]] = ...,
    ) -> None: ...
    def __getattr__(self, name: str) -> Any: ...
    def to_dict(self) -> dict[str, Any]: ...

def scenario(
    name: _ScenarioSpec = ..., set: Optional[_Settings] = ..., duration_s: Optional[float] = ...
) -> dict[str, Any]: ...
def scenario_names() -> list[str]: ...
def scenario_to_toml(scenario: _ScenarioSpec) -> str: ...
def scenario_from_toml(text: str) -> dict[str, Any]: ...
def run(
    scenario: _ScenarioSpec = ...,
    seed: Optional[int] = ...,
    duration_s: Optional[float] = ...,
    set: Optional[_Settings] = ...,
) -> Result: ...
def montecarlo(
    scenario: _ScenarioSpec = ...,
    runs: int = ...,
    seed: int = ...,
    duration_s: Optional[float] = ...,
    set: Optional[_Settings] = ...,
    seed_range: Optional[Tuple[int, int]] = ...,
) -> Result: ...
def montecarlo_shard(
    scenario: _ScenarioSpec = ...,
    seed: int = ...,
    seed_range: Tuple[int, int] = ...,
    duration_s: Optional[float] = ...,
    set: Optional[_Settings] = ...,
) -> str: ...
def montecarlo_merge(
    shards: Iterable[Union[str, "os.PathLike[str]", Tuple[str, str]]],
) -> Result: ...
def design(
    thrust_noise_un: float = ...,
    duration_s: float = ...,
    probe_s: float = ...,
    tilt_limit_nrad: float = ...,
    seed: int = ...,
    name: str = ...,
    triangle: bool = ...,
    set: Optional[_Settings] = ...,
    both: bool = ...,
) -> Result: ...
def estimate(telemetry: Union[str, "os.PathLike[str]", Mapping[str, Any]]) -> Result: ...
def replay(
    path: Union[str, "os.PathLike[str]"], seal_key: Optional[Union[str, "os.PathLike[str]"]] = ...
) -> Result: ...
