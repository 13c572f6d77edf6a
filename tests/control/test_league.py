"""The controller league on the default 1-day scenario (offline default weather from 11 Oct).

The NMPC runs with a 1-hour horizon at 300 s sampling (N = 12) to keep the test short; the
1-day league at 120 s (N = 30) is what `make run` produces.
"""

from __future__ import annotations

import numpy as np
import pytest

from ghmpc.scenario.run import run_scenario
from ghmpc.scenario.settings import RunSettings

COMMON = dict(days=1.0, dt=300.0, horizon=12, offline=True)


@pytest.fixture(scope="module")
def league():
    runs = {}
    for name, ctrl, co2 in (("none", "none", True), ("rule", "rule", True),
                            ("nempc", "nempc", True), ("nempc-money", "nempc", False)):
        runs[name] = run_scenario(RunSettings(controller=ctrl, co2_cost=co2, **COMMON))
    return runs


def test_nempc_beats_the_baselines_on_net_profit(league):
    """Scored by one rule, money and the limits' prices (the net): the MPC wins."""
    nets = {k: v.kpis["net"] for k, v in league.items()}
    assert nets["nempc"] > nets["none"], nets
    assert nets["nempc"] > nets["rule"], nets


def test_nempc_solves_converge(league):
    solver = league["nempc"].kpis["solver"]
    assert solver["converged_share"] >= 0.99
    assert solver["fallbacks"] == 0


def test_closed_loop_respects_input_bounds_and_limits(league):
    for name in ("nempc", "nempc-money", "rule"):
        f = league[name].result.frame
        u = f[list(league[name].model.actuators.input_columns)].iloc[:-1].to_numpy()
        assert np.all(u >= 0) and np.all(u <= 100), name
    f, limits = league["nempc"].result.frame, league["nempc"].settings.limits
    assert f["co2_ppm"].max() <= limits.co2_max + 25  # the dosing stop, and the plant's lag
    assert f["t_air"].min() >= limits.t_air_min - 0.5
    # the NMPC keeps the air inside the band at least as well as doing nothing
    hours = {k: v.kpis["limits_hours"] for k, v in league.items()}
    assert sum(hours["nempc"].values()) <= sum(hours["none"].values()) + 0.25


def test_co2_cost_lowers_emissions(league):
    e_co2 = league["nempc"].kpis["physical"]["emissions_total_kg"]
    e_money = league["nempc-money"].kpis["physical"]["emissions_total_kg"]
    assert e_co2 <= e_money + 1e-9
    # without the social cost energy is effectively cheaper: at least as much heating
    heat = league["nempc"].model.input_names[1]
    kwh = {k: league[k].kpis["physical"][f"energy_{heat}_kwh"] for k in ("nempc", "nempc-money")}
    assert kwh["nempc-money"] >= kwh["nempc"] - 1e-6
