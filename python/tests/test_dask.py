"""comcal.dask.montecarlo on a LocalCluster of two worker processes gives
the figures of `comcal montecarlo --json` for the same campaign seed."""

import pytest

import comcal
import comcal.dask

distributed = pytest.importorskip("dask.distributed")

RUNS, SEED, DURATION_S = 6, 11, 120


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as c:
            yield c


def test_dask_equals_the_cli(client, cli):
    want = cli("montecarlo", "--scenario", "optimal", "--runs", RUNS, "--seed", SEED,
               "--duration", DURATION_S, "--json", "--quiet")
    got = comcal.dask.montecarlo(client, "optimal", runs=RUNS, seed=SEED,
                                 duration_s=DURATION_S, shard_runs=2)
    assert got.to_dict() == want
    assert got.rms_error_um == want["rms_error_um"]


def test_dask_with_set_equals_the_local_campaign(client):
    set_ = {"truth.primary.thrust_noise_n": 5e-7}
    want = comcal.montecarlo("paper", runs=3, seed=SEED, duration_s=DURATION_S, set=set_)
    got = comcal.dask.montecarlo(client, "paper", runs=3, seed=SEED, duration_s=DURATION_S,
                                 set=set_)
    assert got.to_dict() == want.to_dict()


def test_shard_ranges_cover_the_campaign_once():
    assert comcal.dask.shard_ranges(7, 3) == [(0, 3), (3, 6), (6, 7)]
    with pytest.raises(comcal.ScenarioError):
        comcal.dask.shard_ranges(0, 3)
