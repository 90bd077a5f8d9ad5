"""comcal.montecarlo and the shard merge against `comcal montecarlo --json`."""

import json

import pytest

import comcal

# Small for CI: what is checked is equality with the CLI, not accuracy.
RUNS, SEED, DURATION_S = 4, 3, 120


@pytest.fixture(scope="module")
def want(cli):
    return cli("montecarlo", "--scenario", "paper", "--runs", RUNS, "--seed", SEED,
               "--duration", DURATION_S, "--json", "--quiet")


def test_montecarlo_equals_the_cli(want):
    got = comcal.montecarlo("paper", runs=RUNS, seed=SEED, duration_s=DURATION_S)
    assert got.to_dict() == want
    assert got.rms_error_um == want["rms_error_um"]
    assert got.runs == RUNS


def test_shards_merged_equal_the_unsharded_campaign(want):
    a = comcal.montecarlo_shard("paper", seed=SEED, seed_range=(0, 1), duration_s=DURATION_S)
    b = comcal.montecarlo_shard("paper", seed=SEED, seed_range=(1, RUNS), duration_s=DURATION_S)
    assert comcal.montecarlo_merge([("b", b), ("a", a)]).to_dict() == want


def test_shard_files_merge_as_the_cli_writes_them(cli, tmp_path, want):
    paths = []
    for r in ("0..2", f"2..{RUNS}"):
        p = tmp_path / f"shard-{r}.json"
        cli("montecarlo", "--scenario", "paper", "--seed", SEED, "--duration", DURATION_S,
            "--seed-range", r, "--out", p, "--quiet", as_json=False)
        paths.append(p)
    assert comcal.montecarlo_merge(paths).to_dict() == want


def test_merge_refuses_what_is_not_one_campaign():
    a = comcal.montecarlo_shard("paper", seed=SEED, seed_range=(0, 1), duration_s=DURATION_S)
    c = comcal.montecarlo_shard("paper", seed=SEED, seed_range=(2, 3), duration_s=DURATION_S)
    with pytest.raises(comcal.MergeError, match="run 0 appears in both a and a again"):
        comcal.montecarlo_merge([("a", a), ("a again", a)])
    with pytest.raises(comcal.MergeError, match="missing: 1"):
        comcal.montecarlo_merge([("a", a), ("c", c)])
    other = comcal.montecarlo_shard("paper", seed=SEED + 1, seed_range=(1, 2), duration_s=DURATION_S)
    with pytest.raises(comcal.MergeError, match="campaign seed 4 differs"):
        comcal.montecarlo_merge([("a", a), ("other", other)])
    forged = json.loads(a)
    forged["runs"][0]["seed"] ^= 1
    with pytest.raises(comcal.MergeError):
        comcal.montecarlo_merge([("forged", json.dumps(forged))])
    with pytest.raises(comcal.MergeError):
        comcal.montecarlo_merge([])


def test_a_run_count_out_of_range_names_runs():
    with pytest.raises(comcal.ScenarioError) as e:
        comcal.montecarlo("paper", runs=0)
    assert e.value.field == "runs"
    assert "1 to 1000000" in e.value.allowed
