"""Monte Carlo on a Dask cluster: seed-range shards as tasks, merged with
the checks of ``comcal montecarlo-merge``.

    from dask.distributed import Client
    import comcal.dask
    st = comcal.dask.montecarlo(Client(), "optimal", runs=256, seed=1)

gives the same statistics as ``comcal montecarlo --runs 256 --seed 1
--json``: run i's seed comes from the campaign seed and i alone, so where a
run flies does not change it.
"""

import json

from . import _comcal, _spec, _stats, scenario as _scenario


def shard_ranges(runs, shard_runs):
    """``[(a, b), ...]`` covering ``0..runs`` in shards of at most
    ``shard_runs`` runs."""
    if runs < 1:
        from .errors import ScenarioError

        e = ScenarioError(f"runs {runs}: must be 1 to {_comcal.MAX_RUNS}")
        e.field, e.allowed, e.got = "runs", f"1 to {_comcal.MAX_RUNS}", str(runs)
        raise e
    step = max(1, int(shard_runs))
    return [(a, min(a + step, runs)) for a in range(0, runs, step)]


def _shard(scenario, seed, a, b):
    # On the worker: one shard, flown on its cores with the GIL released.
    return _comcal.montecarlo_shard(scenario, seed, a, b, None, None)


def montecarlo(client, scenario="optimal", runs=20, seed=1, duration_s=None,
               set=None, shard_runs=None):
    """A Monte Carlo campaign on ``client``'s cluster.

    The scenario is resolved here (``set`` and ``duration_s`` applied and
    checked, so a bad value fails before any task is sent) and sent whole
    to every task; runs ``0..runs`` are cut into seed ranges of
    ``shard_runs`` (default: about two shards per worker), each flown by
    one task as ``comcal montecarlo --seed-range A..B --out`` would, and
    the shards gathered and merged with ``montecarlo-merge``'s checks
    (same build, scenario digest and campaign seed, every run's seed
    derived, no duplicate, no gap). Returns the statistics as
    ``comcal.montecarlo`` does.
    """
    table = _scenario(_spec(scenario), set=set, duration_s=duration_s)
    if shard_runs is None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        shard_runs = max(1, -(-runs // (2 * workers)))
    ranges = shard_ranges(runs, shard_runs)
    futures = [
        # Not pure: two campaigns of one seed and range but another
        # scenario must not share a task.
        client.submit(_shard, table, seed, a, b, pure=False)
        for a, b in ranges
    ]
    texts = client.gather(futures)
    named = [(f"shard {a}..{b}", t) for (a, b), t in zip(ranges, texts)]
    return _stats(_comcal.montecarlo_merge(named))


def shard_stats(text):
    """A shard's JSON text as a dict (to look at one before merging)."""
    return json.loads(text)
