from typing import Any, Mapping, Optional

from . import Result, _ScenarioSpec

def shard_ranges(runs: int, shard_runs: int) -> list[tuple[int, int]]: ...
def montecarlo(
    client: Any,
    scenario: _ScenarioSpec = ...,
    runs: int = ...,
    seed: int = ...,
    duration_s: Optional[float] = ...,
    set: Optional[Mapping[str, Any]] = ...,
    shard_runs: Optional[int] = ...,
) -> Result: ...
def shard_stats(text: str) -> dict[str, Any]: ...
