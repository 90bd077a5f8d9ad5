"""comcal.scenario: a dict with every key that round-trips to TOML."""

import pytest

import comcal


def test_scenario_names_hold_the_paper_and_optimal():
    names = comcal.scenario_names()
    assert "paper" in names and "optimal" in names


def test_scenario_toml_is_what_scenarios_show_prints(cli):
    p = cli("scenarios", "show", "paper", as_json=False)
    assert comcal.scenario_to_toml("paper") == p.stdout


def test_the_dict_round_trips_through_toml():
    d = comcal.scenario("paper")
    assert d["name"] == "paper"
    assert comcal.scenario_from_toml(comcal.scenario_to_toml(d)) == d


def test_a_dict_flies_as_its_named_scenario():
    a = comcal.run("paper", seed=9, duration_s=60)
    b = comcal.run(comcal.scenario("paper"), seed=9, duration_s=60)
    assert {k: v for k, v in a.to_dict().items() if k not in ("wall_s", "sim_wall_ratio")} == \
        {k: v for k, v in b.to_dict().items() if k not in ("wall_s", "sim_wall_ratio")}


def test_set_and_duration_apply_to_the_dict():
    d = comcal.scenario("paper", set={"onboard.float": "f32"}, duration_s=77.0)
    assert d["onboard"]["float"] == "f32"
    assert d["duration_s"] == 77.0


def test_a_toml_file_is_a_scenario(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('extends = "paper"\nduration_s = 90.0\n')
    d = comcal.scenario(p)
    assert d["duration_s"] == 90.0 and d["name"] == "paper"


def test_a_bad_value_in_a_dict_names_its_key():
    d = comcal.scenario("paper")
    d["truth"]["dt_s"] = 1.0
    with pytest.raises(comcal.ScenarioError) as e:
        comcal.scenario(d)
    assert e.value.field == "truth.dt_s"
