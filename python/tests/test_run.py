"""comcal.run against the CLI's `run --json` and `--timeseries`."""

import csv
import math
import threading
import sys

import numpy as np
import pytest

import comcal
from conftest import without_wall

DURATION_S = 300


@pytest.fixture(scope="module")
def paper():
    return comcal.run("paper", seed=5, duration_s=DURATION_S)


def test_summary_fields_are_attributes_and_equal_the_cli(paper, cli):
    want = cli("run", "--scenario", "paper", "--seed", 5, "--duration", DURATION_S, "--json", "--quiet")
    assert without_wall(paper.to_dict()) == without_wall(want)
    assert paper.estimate_um == want["estimate_um"]
    assert paper.rms_error_um == want["rms_error_um"]
    assert paper.seed == 5
    with pytest.raises(AttributeError):
        paper.no_such_field


def test_timeseries_are_numpy_arrays_equal_to_the_cli_csv(paper, cli, tmp_path):
    path = tmp_path / "ts.csv"
    cli("run", "--scenario", "paper", "--seed", 5, "--duration", DURATION_S,
        "--quiet", "--timeseries", path, as_json=False)
    with open(path) as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    ts = paper.timeseries
    assert list(ts) == header
    for k, name in enumerate(header):
        col = ts[name]
        assert isinstance(col, np.ndarray) and col.dtype == np.float64
        want = np.array([float(r[k]) if r[k] else math.nan for r in body])
        np.testing.assert_array_equal(col, want, err_msg=name)
    # The history the issue asks for: time, estimate, sigma, every beam's tilt.
    assert np.all(np.diff(ts["t_s"]) > 0)
    assert ts["t_s"][-1] <= DURATION_S
    beams = [n for n in header if n.startswith("truth_tilt_max_")]
    assert len(beams) >= 2
    # The last estimate frame is the summary's estimate (um, rounded the same).
    last = [ts[f"fused_estimate_{a}_um"][-1] for a in "xyz"]
    np.testing.assert_allclose(last, paper.estimate_um, rtol=1e-9)


def test_a_key_out_of_range_names_the_key_and_its_range():
    with pytest.raises(comcal.ScenarioError) as e:
        comcal.run("paper", duration_s=60, set={"truth.dt_s": 5.0})
    assert e.value.field == "truth.dt_s"
    assert "0.01" in e.value.allowed and "0.2" in e.value.allowed
    assert isinstance(e.value, ValueError)


def test_a_bad_duration_names_duration_s():
    with pytest.raises(comcal.ScenarioError) as e:
        comcal.run("paper", duration_s=-1.0)
    assert e.value.field == "duration_s"
    assert "> 0 s" in e.value.allowed


def test_an_unknown_key_is_refused_by_name():
    with pytest.raises(comcal.ScenarioError) as e:
        comcal.run("paper", duration_s=60, set={"truth.primary.thrust_nosie_n": 1e-7})
    assert e.value.field == "truth.primary.thrust_nosie_n"
    assert "thrust_noise_n" in str(e.value)


def test_an_unknown_scenario_is_refused():
    with pytest.raises(comcal.ScenarioError, match="no built-in scenario 'papr'"):
        comcal.run("papr")


def test_set_changes_the_run_as_the_cli_set_does(cli):
    got = comcal.run("optimal", seed=2, duration_s=120, set={"truth.primary.thrust_noise_n": 6e-7})
    want = cli("run", "--seed", 2, "--duration", 120, "--set",
               "truth.primary.thrust_noise_n=6e-7", "--json", "--quiet")
    assert without_wall(got.to_dict()) == without_wall(want)


def test_runs_release_the_gil():
    # With a long switch interval the main thread gets the GIL back from
    # the worker only when the worker gives it up: if the run held it,
    # the main thread would first run after the run had finished.
    old = sys.getswitchinterval()
    sys.setswitchinterval(30.0)
    entered, state = threading.Event(), {"done": False}

    def work():
        entered.set()
        comcal._comcal.run("paper", 1, 60.0, None)
        state["done"] = True

    try:
        t = threading.Thread(target=work)
        t.start()
        entered.wait()
        ran_during_the_run = not state["done"]
        t.join()
    finally:
        sys.setswitchinterval(old)
    assert ran_during_the_run
    assert state["done"]
