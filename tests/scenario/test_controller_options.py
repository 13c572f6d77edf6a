"""A controller's own settings nest in the scenario's ``controller_options`` and are checked
once, by the controller's settings class (issue 30, item 5): in scenario files, TOML, on the
command line and in the report."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.control import registry
from ghmpc.errors import ParameterError
from ghmpc.scenario import RunSettings

runner = CliRunner()


def test_the_mpc_is_built_with_the_scenario_options():
    s = RunSettings.from_dict({"controller_options": {
        "move_penalty": 1e-5, "salvage_warm": "feasible", "sqp": {"max_iter": 10}}})
    ms = registry._mpc_settings(s)
    assert ms.move_penalty == 1e-5 and ms.salvage_warm == "feasible"
    assert ms.sqp is not None and ms.sqp.max_iter == 10
    assert ms.horizon == s.horizon and ms.dt == s.dt  # the scenario's own, not the options'
    # files keep them: scenario.json, TOML, and a scenario without them has no such key
    assert RunSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    assert RunSettings.from_toml(s.to_toml()) == s
    assert "controller_options" not in RunSettings().to_dict()
    hash(s)  # the frozen scenario stays hashable


@pytest.mark.parametrize(("options", "words"), [
    ({"movepenalty": 1e-5}, "did you mean 'move_penalty'"),
    ({"horizon": 4}, "controller_options.horizon"),
    ({"salvage_warm": "maybe"}, "'any', 'feasible' or 'off'"),
    ({"sqp": {"maxiter": 3}}, "a field of SQPOptions"),
    ({"move_penalty": -1.0}, "move_penalty"),
])
def test_a_bad_option_is_one_error_when_the_scenario_is_made(options, words):
    with pytest.raises(ParameterError) as err:
        RunSettings.from_dict({"controller_options": options})
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_controller_without_settings_takes_no_options():
    with pytest.raises(ParameterError, match="has no settings"):
        RunSettings.from_dict({"controller": "none", "controller_options": {"heat_night": 12}})


def test_the_rule_controller_runs_with_its_options_from_the_command_line(tmp_path):
    out = tmp_path / "rule"
    res = runner.invoke(app, ["run", "--controller", "rule", "--days", "0.05", "--offline",
                              "--start", "2024-01-15T00:00:00Z", "--controller-options",
                              "heat_night=12,heat_day=12", "--out", str(out)])
    assert res.exit_code == 0, res.output
    recorded = json.loads((out / "scenario.json").read_text())
    assert recorded["controller_options"] == {"heat_night": 12, "heat_day": 12}
    assert "controller options: `heat_night=12`, `heat_day=12`" in (out / "report.md").read_text()
    warm = tmp_path / "warm"
    res = runner.invoke(app, ["run", "--scenario", str(out / "scenario.json"),
                              "--controller-options", "heat_night=18,heat_day=18",
                              "--out", str(warm)])
    assert res.exit_code == 0, res.output
    # a January night in Greensboro: the set point the options give is the one the rules hold
    cold = json.loads((out / "kpis.json").read_text())
    hot = json.loads((warm / "kpis.json").read_text())
    heat = "energy_boiler_kwh"  # the default (market) preset's heat
    assert hot["physical"][heat] > cold["physical"][heat] > 0


def test_a_bad_option_on_the_command_line_exits_2_and_writes_nothing(tmp_path):
    out = tmp_path / "bad"
    res = runner.invoke(app, ["run", "--controller", "rule", "--controller-options",
                              "heatnight=12", "--out", str(out)])
    assert res.exit_code == 2
    assert "did you mean 'heat_night'" in res.output and not out.exists()
    res = runner.invoke(app, ["run", "--controller", "rule", "--controller-options",
                              "heat_night", "--out", str(out)])
    assert res.exit_code == 2 and "name=value pairs" in res.output and not out.exists()


def test_command_line_pairs_nest_by_dots_and_read_json_values():
    from ghmpc.scenario.options import parse_pairs

    assert parse_pairs("--controller-options", "move_penalty=1e-5, sqp.max_iter=10,"
                       "salvage_warm=feasible,verbose=true") == {
        "move_penalty": 1e-5, "sqp": {"max_iter": 10}, "salvage_warm": "feasible",
        "verbose": True}
