"""comcal.estimate and comcal.replay against `comcal estimate --json` and
`comcal replay --json`, on files the CLI's run writes."""

import numpy as np
import pytest

import comcal
from conftest import without_wall

DURATION_S = 200


@pytest.fixture(scope="module")
def flown(cli, tmp_path_factory):
    d = tmp_path_factory.mktemp("flown")
    csv, log = d / "t.csv", d / "run.log"
    cli("run", "--scenario", "paper", "--seed", 4, "--duration", DURATION_S, "--quiet",
        "--export-telemetry", csv, "--log", log, as_json=False)
    return csv, log


def test_estimate_equals_the_cli(flown, cli):
    csv, _ = flown
    got = comcal.estimate(csv)
    want = cli("estimate", csv, "--json")
    assert without_wall(got.to_dict()) == without_wall(want)
    assert set(got.methods) == set(want["methods"])
    assert got.timeseries["t_s"].size > 0
    assert "measured_tilt_max_primary_1_nrad" in got.timeseries


def test_estimate_from_arrays_equals_estimate_from_the_file(flown):
    csv, _ = flown
    t = comcal.read_telemetry_csv(csv)
    assert isinstance(t["columns"]["t_ns"], np.ndarray)
    a = comcal.estimate(csv).to_dict()
    b = comcal.estimate(t).to_dict()
    for d in (a, b):
        d.pop("telemetry")
    assert without_wall(a) == without_wall(b)


def test_a_damaged_telemetry_csv_names_its_line(flown, tmp_path):
    csv, _ = flown
    lines = csv.read_text().split("\n")
    k = next(i for i, l in enumerate(lines) if l.startswith("craft,"))
    lines[k] = lines[k].replace("accel_x_m_s2", "accel_x_mm_s2")
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines))
    with pytest.raises(comcal.TelemetryError, match="accel_x_mm_s2"):
        comcal.estimate(bad)


def test_replay_verifies_and_equals_the_cli(flown, cli):
    _, log = flown
    got = comcal.replay(log)
    want = cli("replay", log, "--json")
    assert without_wall(got.to_dict()) == without_wall(want)
    assert got.replay["mismatches"] == 0 if "mismatches" in got.replay else True
    assert got.timeseries["t_s"].size > 0


def test_an_edited_log_does_not_verify(flown, tmp_path):
    _, log = flown
    data = bytearray(log.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "edited.log"
    bad.write_bytes(bytes(data))
    with pytest.raises(comcal.ReplayMismatch) as e:
        comcal.replay(bad)
    assert e.value.report is None or "replay" in e.value.report
