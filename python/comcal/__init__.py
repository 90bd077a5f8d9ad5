"""comcal from Python: the centre-of-mass calibration simulator.

    import comcal
    r = comcal.run("paper", seed=7, duration_s=600)
    print(r.rms_error_um, r.timeseries["fused_estimate_x_um"][-1])

Every function wraps the same library as the ``comcal`` CLI and gives the
same figures as its ``--json``: ``run``, ``montecarlo``, ``design``,
``estimate``, ``replay``, ``scenario``; ``comcal.dask.montecarlo`` spreads
a campaign over a Dask cluster. The simulations release the GIL.
"""

import json as _json
import os as _os

import numpy as _np

from . import _comcal
from .errors import (
    ComcalError,
    MergeError,
    NoStatistics,
    ReplayMismatch,
    RunFailed,
    ScenarioError,
    TelemetryError,
)

__all__ = [
    "run", "montecarlo", "montecarlo_merge", "design", "estimate", "replay",
    "scenario", "scenario_names", "scenario_to_toml", "scenario_from_toml",
    "montecarlo_shard", "read_telemetry_csv", "write_telemetry_csv",
    "Result", "ComcalError", "ScenarioError", "RunFailed", "NoStatistics",
    "MergeError", "TelemetryError", "ReplayMismatch", "MAX_RUNS",
]

MAX_RUNS = _comcal.MAX_RUNS
"""Most runs one Monte Carlo call (or one shard) flies, as the CLI."""


class Result:
    """A result: the CLI's ``--json`` object, its fields as attributes.

    ``r.data`` is the whole dict; ``r.rms_error_um``, ``r.estimate_um``...
    are its fields (a nested object stays a dict). ``r.timeseries``, where
    the call has one, maps each column of docs/telemetry-format.md "Time
    series" (``t_s``, ``fused_estimate_x_um``, ``fused_sigma_x_um``, ...,
    ``truth_tilt_max_A_B_nrad``) to a numpy array (NaN where the CSV's
    cell is empty).
    """

    def __init__(self, data, timeseries=None):
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "timeseries", timeseries)

    def __getattr__(self, name):
        data = object.__getattribute__(self, "data")
        if name in data:
            return data[name]
        raise AttributeError(f"comcal result has no field {name!r}")

    def __setattr__(self, name, value):
        raise AttributeError("comcal results are read-only")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self.data))

    def __repr__(self):
        keys = ", ".join(list(self.data)[:6])
        return f"<comcal.Result {keys}, ...>"

    def to_dict(self):
        """The result as the CLI's ``--json`` prints it."""
        return self.data


def _columns(cols):
    return {name: _np.asarray(values, dtype=_np.float64) for name, values in cols}


def _spec(scenario):
    """A scenario as the extension takes it: a name, a path or a dict."""
    if isinstance(scenario, _os.PathLike):
        return _os.fspath(scenario)
    return scenario


def _outcome(what, js, cols, status, reason, exit_code):
    data = _json.loads(js)
    if status != "ok":
        # A result comcal did not compute is never given as one.
        raise RunFailed(
            f"comcal {what}: {reason} (exit {exit_code}); no estimate is reported",
            status=status, reason=reason, exit_code=exit_code, summary=data,
        )
    return Result(data, _columns(cols))


def scenario(name="optimal", set=None, duration_s=None):
    """The scenario as a dict with every key (``comcal scenarios show``).

    ``name`` is a built-in's name, a ``.toml`` path or a dict of keys;
    ``set`` maps dotted keys (``truth.primary.thrust_noise_n``, array
    elements as ``name[i]``) to values, applied as ``--set`` applies them.
    The dict goes back into every function that takes a scenario, and to
    TOML by ``scenario_to_toml``.
    """
    return _comcal.scenario_table(_spec(name), set, duration_s)


def scenario_names():
    """The built-in scenarios' names."""
    return _comcal.scenario_names()


def scenario_to_toml(scenario):
    """A scenario (name, path or dict) as TOML with every key, as
    ``comcal scenarios show`` prints it; ``--scenario FILE.toml`` reads it."""
    return _comcal.scenario_toml(_spec(scenario))


def scenario_from_toml(text):
    """A scenario's TOML text as the dict ``scenario`` gives."""
    import tempfile

    # Read through a file so that `extends = "NAME"` resolves as the CLI's.
    with tempfile.TemporaryDirectory() as d:
        path = _os.path.join(d, "scenario.toml")
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
        return _comcal.scenario_table(path)


def run(scenario="optimal", seed=None, duration_s=None, set=None):
    """Fly a scenario once (``comcal run --json``).

    Returns a ``Result`` with the summary's fields as attributes
    (``estimate_um``, ``sigma_um``, ``error_um``, ``rms_error_um``,
    ``bound_um``, ``max_tilt_nrad``...) and ``timeseries``. Raises
    ``ScenarioError`` for a value out of range, ``RunFailed`` when the run
    gave no valid estimate.
    """
    out = _comcal.run(_spec(scenario), seed, duration_s, set)
    return _outcome("run", *out)


def _stats(js):
    data = _json.loads(js)
    if "rms_error_um" not in data:
        raise NoStatistics(
            f"comcal montecarlo: none of the {data.get('runs')} runs produced a "
            "valid estimate: no statistics",
            stats=data,
        )
    return Result(data)


def _range(runs, seed_range):
    if seed_range is None:
        return 0, runs
    a, b = seed_range
    return int(a), int(b)


def montecarlo(scenario="optimal", runs=20, seed=1, duration_s=None, set=None,
               seed_range=None):
    """A Monte Carlo campaign (``comcal montecarlo --json``): runs
    ``0..runs`` (or ``seed_range=(a, b)``) of campaign ``seed``, in
    parallel on this machine's cores.

    Returns a ``Result`` of the statistics (``rms_error_um``,
    ``mean_error_um``, ``runs_within_3_sigma``, ``runs_failed``...).
    Raises ``NoStatistics`` when no run produced a valid estimate.
    """
    a, b = _range(runs, seed_range)
    return _stats(_comcal.montecarlo_stats(_spec(scenario), seed, a, b, duration_s, set))


def montecarlo_shard(scenario="optimal", seed=1, seed_range=(0, 20),
                     duration_s=None, set=None):
    """Runs ``seed_range`` of campaign ``seed`` as a shard: the JSON text
    that ``comcal montecarlo --seed-range A..B --out FILE`` writes."""
    a, b = seed_range
    return _comcal.montecarlo_shard(_spec(scenario), seed, int(a), int(b), duration_s, set)


def montecarlo_merge(shards):
    """Shards merged with ``comcal montecarlo-merge``'s checks.

    ``shards``: paths of shard files, or (name, JSON text) pairs. Returns
    the statistics; raises ``MergeError`` for shards that are not one
    campaign.
    """
    named = []
    for s in shards:
        if isinstance(s, (str, _os.PathLike)):
            with open(s, encoding="utf-8") as f:
                named.append((_os.fspath(s), f.read()))
        else:
            name, text = s
            named.append((str(name), text))
    return _stats(_comcal.montecarlo_merge(named))


def design(thrust_noise_un=0.3, duration_s=3600.0, probe_s=200.0,
           tilt_limit_nrad=8.0, seed=2026, name="designed", triangle=False,
           set=None, both=False):
    """``comcal design --json``: the excitation that minimises the
    predicted bound. The ``Result`` has the design's fields (``schedule``,
    ``flown_bound_um``, ``probes``...) and ``scenario_dict``, the designed
    scenario's keys, ready for ``run``. ``both=True`` searches the
    both-at-once phases too (``comcal design --both``)."""
    js, table = _comcal.design(thrust_noise_un, duration_s, probe_s,
                               tilt_limit_nrad, seed, name, triangle, set,
                               both)
    data = _json.loads(js)
    data["scenario_dict"] = table
    return Result(data)


def estimate(telemetry):
    """``comcal estimate FILE --json`` on a telemetry CSV
    (docs/telemetry-format.md), a path; or, given a dict of arrays, on the
    CSV those columns make (as ``read_telemetry_csv`` gives them). Returns the
    estimate (fused, each model's, each host method's in ``methods``) and
    ``timeseries`` with the primary's measured tilts."""
    if isinstance(telemetry, dict):
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            path = _os.path.join(d, "telemetry.csv")
            write_telemetry_csv(path, telemetry)
            return _outcome("estimate", *_comcal.estimate(path))
    return _outcome("estimate", *_comcal.estimate(_os.fspath(telemetry)))


def replay(path, seal_key=None):
    """``comcal replay FILE --json``: the log's flight software replayed
    and every reply compared. Returns the summary (``replay`` holds the
    verification) and, the log being verified, ``timeseries``; raises
    ``ReplayMismatch`` when it does not verify."""
    key = None if seal_key is None else _os.fspath(seal_key)
    js, verified, cols = _comcal.replay(_os.fspath(path), key)
    data = _json.loads(js)
    if not verified:
        raise ReplayMismatch(
            f"replay: NOT VERIFIED: {_os.fspath(path)}; the summary covers the intact part only",
            report=data,
        )
    return Result(data, _columns(cols))


from ._telemetry import read_telemetry_csv, write_telemetry_csv  # noqa: E402
