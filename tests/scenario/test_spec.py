"""The scenario: nested sections, the flat form of scenario.json files, TOML, the one variant
grammar, and `ghmpc run` options made from its fields."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.control.base import Economics, Limits
from ghmpc.errors import ParameterError
from ghmpc.scenario import RunSettings, Scenario, parse_variant
from ghmpc.scenario.spec import FLAT

runner = CliRunner()

#: A scenario.json as `ghmpc run` wrote it before the scenario layer (RunSettings.to_dict()).
OLD_FILE = {
    "controller": "rule", "days": 0.5, "dt": 300.0, "horizon": 6,
    "start": "2024-07-01T00:00:00Z", "variant": "faithful", "corrections": "reciprocal_radiation",
    "actuator_scale": [1.0, 0.5, 1.0, 0.0], "co2_cost": False, "solver": "ipopt",
    "transcription": "collocation", "jit": False, "shape": "gable", "length": 30.0,
    "width": 8.0, "wall_height": 3.0, "roof_tilt": 20.0, "azimuth": 180.0, "latitude": None,
    "longitude": None, "place": None, "weather_file": None, "offline": True,
    "seed_weight": 500.0, "lettuce_price": 0.006, "social_cost_co2": 0.002,
    "price_override": 0.2, "co2_max": 1100.0, "t_air_min": 12.0, "t_air_max": 28.0,
    "rh_max": 85.0, "limit_cost": False, "price_air_low": 0.4, "price_air_high": 1.5,
    "price_co2_high": 0.1, "price_rh_high": 0.02, "calm_wind_floor": 0.1,
    "forecast": "noisy", "forecast_seed": 3,
}


def test_old_scenario_files_load_into_the_sections_and_write_back_the_same():
    s = Scenario.from_dict(OLD_FILE)
    assert s.greenhouse.length == 30.0 and s.greenhouse.azimuth == 180.0
    assert s.period.days == 0.5 and s.control.controller == "rule" and s.control.horizon == 6
    assert s.model.variant == "faithful" and s.model.corrections == ("reciprocal_radiation",)
    assert s.limits == Limits(co2_max=1100.0, t_air_min=12.0, t_air_max=28.0, rh_max=85.0,
                              price_air_low=0.4, price_air_high=1.5, price_co2_high=0.1,
                              price_rh_high=0.02, co2_dosing_stop=False, co2_vent_max=100.0)
    assert s.economics.co2_in_objective is False and s.economics.limit_cost_in_objective is False
    assert s.plant.actuator_scale == (1.0, 0.5, 1.0, 0.0)
    assert s.model_variant().name == "faithful+reciprocal_radiation"
    # written before the presets, it was scored with the paper's, and now says so
    assert s.economics.preset == "paper"
    assert json.loads(json.dumps(s.to_dict())) == {**OLD_FILE, "economics": "paper",
                                                   "co2_dosing_stop": False, "co2_vent_max": 100.0}
    # the compatibility view reads the same file by its flat names
    r = RunSettings.from_dict(OLD_FILE)
    assert r.co2_max == 1100.0 and r.controller == "rule" and r.corrections == "reciprocal_radiation"
    assert r.limits == s.limits and r.to_dict() == s.to_dict()


def test_a_file_that_names_no_preset_gets_the_default_one_unless_it_is_an_old_record():
    """A partial file is a user's: the default (market) preset; a complete record without
    ``economics`` is an older run's: the paper's prices it was scored with, electric heat."""
    partial = Scenario.from_dict({"days": 2.0, "co2_max": 1100.0})
    assert partial.economics.preset == "market" and partial.limits.co2_max == 1100.0
    assert partial.limits.co2_dosing_stop and partial.to_dict()["economics"] == "market"
    old = Scenario.from_dict({k: v for k, v in OLD_FILE.items()})
    assert old.economics.preset == "paper" and not old.limits.co2_dosing_stop
    from ghmpc.scenario.build import installed_sources

    assert installed_sources(old)[0] == "electric" and installed_sources(partial)[0] == "boiler"
    # one key short of a record: a user's file
    short = dict(OLD_FILE)
    short.pop("forecast_seed")
    assert Scenario.from_dict(short).economics.preset == "market"


def test_defaults_of_limits_and_economics_are_theirs():
    s = Scenario()
    assert s.limits == Limits() and s.economics == Economics()
    flat = s.to_dict()
    assert flat["co2_max"] == Limits().co2_max and flat["lettuce_price"] == Economics().lettuce_price
    assert set(flat) <= set(FLAT)
    # settings added after the file format was fixed are written only when changed
    assert "cpu_power" not in flat
    assert Scenario.of(cpu_power=20.0).to_dict()["cpu_power"] == 20.0


def test_toml_round_trip_and_flat_toml():
    s = Scenario.from_dict(OLD_FILE)
    text = s.to_toml()
    assert "[greenhouse]" in text and "[limits]" in text and "latitude" not in text
    assert Scenario.from_toml(text) == s
    assert Scenario.from_toml('controller = "none"\ndays = 2\n').period.days == 2.0
    with pytest.raises(ParameterError, match="belongs in \\[limits\\]"):
        Scenario.from_toml("[period]\nco2_max = 900.0\n")


def test_replace_checks_again_and_bad_values_name_the_key():
    s = Scenario()
    assert s.replace(days=2.0).n_steps == 2 * 720
    with pytest.raises(ParameterError, match="horizon"):
        s.replace(horizon=0)
    with pytest.raises(ParameterError, match="did you mean 'co2_max'"):
        Scenario.from_dict({"co2max": 1000})
    with pytest.raises(ParameterError, match="scenario days"):
        Scenario.from_dict({"days": "one"})
    with pytest.raises(ParameterError, match="t_air_min"):
        s.replace(t_air_min=35.0)


def test_one_variant_grammar():
    assert parse_variant("faithful+reciprocal_radiation", "smooth_numerics") == (
        "faithful", ("reciprocal_radiation", "smooth_numerics"))
    assert parse_variant("faithful", "sky_model") == (
        "faithful", ("sky_model",))
    # a spec in the variant field and the same switches in corrections are one scenario
    a = Scenario.of(variant="faithful+sky_model")
    b = Scenario.of(variant="faithful", corrections="sky_model")
    assert a == b and a.to_dict()["corrections"] == "sky_model"
    with pytest.raises(ParameterError, match="did you mean 'sky_model'"):
        parse_variant("faithful+sky_mode")
    with pytest.raises(ParameterError, match="variant"):
        parse_variant("exact")


def test_run_options_reach_every_setting(tmp_path):
    """Geometry, limits and economics on the command line, with the names of scenario.json;
    a TOML scenario file with options on top."""
    toml = tmp_path / "s.toml"
    toml.write_text('[period]\ndays = 0.05\ndt = 300.0\n[control]\ncontroller = "none"\n'
                    '[data]\noffline = true\n')
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", "--scenario", str(toml), "--shape", "lean_to",
                              "--wall-height", "3.5", "--co2-max", "1000", "--lettuce-price",
                              "0.006", "--actuator-scale", "1,0.5,1,1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "scenario.json").read_text())
    assert rec["shape"] == "lean_to" and rec["wall_height"] == 3.5 and rec["co2_max"] == 1000.0
    assert rec["lettuce_price"] == 0.006 and rec["actuator_scale"] == [1.0, 0.5, 1.0, 1.0]
    assert rec["controller"] == "none" and rec["days"] == 0.05
    res = runner.invoke(app, ["run", "--actuator-scale", "1,2", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "actuator_scale" in res.output


def test_option_names_of_earlier_issues_stay_valid():
    wide = {"COLUMNS": "200"}
    run_help = runner.invoke(app, ["run", "--help"], env=wide).output
    for name in ("--weather", "--seed", "--quiet", "--calm-wind-floor", "--no-co2-cost",
                 "--wall-height", "--forecast-seed", "--scenario", "--overwrite"):
        assert name in run_help, name
    table_help = runner.invoke(app, ["reproduce", "table", "--help"], env=wide).output
    for name in ("--online", "--workers", "--connect-timeout", "--no-jit", "--seed-weight"):
        assert name in table_help, name
