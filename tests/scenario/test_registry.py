"""The controller registry (ghmpc.control.registry): a controller registered from outside the
package runs through ``run_scenario``, ``ghmpc run`` and ``ghmpc league`` and gets its ETA prior
in the app's pool, with no other change to the code."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.control import registry
from ghmpc.control.base import Decision
from ghmpc.errors import ParameterError
from ghmpc.model.model import N_U
from ghmpc.scenario import run_scenario
from ghmpc.scenario.spec import Scenario, flat_meta

runner = CliRunner()
#: What the fake controller holds every actuator at. [%]
LEVEL = 37.0
SHORT = ["--days", "0.05", "--dt", "300", "--offline"]


class ConstantInput:
    """Every actuator at :data:`LEVEL` percent, always."""

    name = "constant"
    horizon = 0

    def __init__(self, level: float) -> None:
        self.level = level

    def reset(self, x0: np.ndarray, u_prev: np.ndarray) -> None:
        pass

    def decide(self, k: int, x: np.ndarray, forecast: object) -> Decision:
        return Decision(u=np.full(N_U, self.level), status="ok")


def _make_constant(scenario: Scenario, model: object) -> ConstantInput:
    return ConstantInput(LEVEL)


@pytest.fixture
def constant():
    info = registry.register(registry.ControllerInfo(
        "constant", "every actuator at a fixed level", _make_constant, prior_step_s=0.003,
        variants={"low": {"co2_cost": False}}))
    yield info
    registry.unregister("constant")


def test_a_registered_controller_runs_through_run_scenario(constant, tmp_path):
    s = Scenario.of(controller="constant", days=0.05, dt=300.0, offline=True)
    run = run_scenario(s, tmp_path / "run", plot=False)
    frame = run.result.frame
    steps = frame.iloc[:s.n_steps]
    for col in run.model.actuators.input_columns:
        assert np.allclose(steps[col], LEVEL), col
    assert run.kpis["meta"]["controller"] == "constant"
    # no solver: no solver energy priced, no jit recorded in its checkpoint key
    assert json.loads((tmp_path / "run" / "scenario.json").read_text())["controller"] == "constant"
    report = (tmp_path / "run" / "report.md").read_text()
    assert "every actuator at a fixed level" in report
    assert "No optimisation" in report


def test_the_cli_takes_a_registered_controller_and_refuses_an_unknown_one(constant, tmp_path):
    res = runner.invoke(app, ["run", "--controller", "constant", *SHORT, "--quiet",
                              "--out", str(tmp_path / "ok")])
    assert res.exit_code == 0, res.output
    frame = pd.read_parquet(tmp_path / "ok" / "trajectory.parquet")
    from ghmpc.scenario.build import build_model

    columns = list(build_model(Scenario.of(controller="constant")).actuators.input_columns)
    assert np.allclose(frame[columns].iloc[:-1], LEVEL)
    res = runner.invoke(app, ["run", "--controller", "constnat", *SHORT,
                              "--out", str(tmp_path / "bad")])
    assert res.exit_code == 2
    text = " ".join(res.output.split())
    assert "controller = 'constnat'" in text and "did you mean 'constant'?" in text


def test_league_offers_a_registered_controller_and_its_variants(constant):
    from ghmpc.cli import _league_plan

    base = Scenario.of(days=0.05, dt=300.0, offline=True)
    plan = _league_plan(base, "none,constant,constant-low", ["perfect"])
    assert [s.control.controller for s in plan.values()] == ["none", "constant", "constant"]
    assert [s.economics.co2_in_objective for s in plan.values()] == [True, True, False]
    with pytest.raises(ParameterError, match="constant-low"):
        _league_plan(base, "constant-high", ["perfect"])


def test_the_pool_and_the_settings_read_the_registry():
    from ghmpc.app import pool
    from ghmpc.app.config import AppConfig

    p = pool.Pool(AppConfig(pool="threads", workers=1))
    try:
        registry.register(registry.ControllerInfo("constant", "every actuator at a fixed level",
                                                  _make_constant, prior_step_s=0.003))
        # the prior of a controller registered after the pool started
        assert p.estimate_s("constant", 1000) == pytest.approx(pool.PRIOR_SETUP_S + 3.0)
        meta = flat_meta("controller")
        assert meta.choice_labels["constant"] == "every actuator at a fixed level"
        assert "constant (every actuator at a fixed level)" in meta.help_line()
    finally:
        registry.unregister("constant")
        p.close()


def test_unknown_and_doubled_names_are_refused():
    with pytest.raises(ParameterError, match="did you mean 'nempc'"):
        registry.get("nmpc")
    with pytest.raises(ParameterError, match="not registered yet"):
        registry.register(registry.get("rule"))
    with pytest.raises(ParameterError, match="letters, digits"):
        registry.ControllerInfo("a b", "", _make_constant)
