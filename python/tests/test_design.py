"""comcal.design's refusals name the argument and its range."""

import pytest

import comcal


@pytest.mark.parametrize("kw,field", [
    ({"probe_s": 10.0}, "probe_s"),
    ({"duration_s": 50.0}, "duration_s"),
    ({"tilt_limit_nrad": 20.0}, "tilt_limit_nrad"),
    ({"thrust_noise_un": -1.0}, "thrust_noise_un"),
])
def test_an_argument_out_of_range_names_itself(kw, field):
    with pytest.raises(comcal.ScenarioError) as e:
        comcal.design(**kw)
    assert e.value.field == field
    assert e.value.allowed


def test_a_short_design_equals_the_cli(cli):
    # Short for CI: 300 s with 100 s probes (the figures are the CLI's,
    # not the paper's).
    got = comcal.design(duration_s=300.0, probe_s=100.0)
    want = cli("design", "--duration", 300, "--probe", 100, "--json", "--quiet")
    got_dict = dict(got.to_dict())
    table = got_dict.pop("scenario_dict")
    assert got_dict == want
    assert table["name"] == "designed"
    # The designed scenario flies from its dict.
    r = comcal.run(table, duration_s=60.0)
    assert r.scenario == "designed"
