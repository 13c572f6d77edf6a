"""The day-ahead horizon: N intervals of dt, then coarse ones (docs/control.md, "A day-ahead
horizon")."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ghmpc.control.base import Forecast
from ghmpc.control.nmpc.controller import EconomicMPC, _shift
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.errors import ParameterError
from ghmpc.model import GreenhouseModel
from ghmpc.scenario.weather import prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator

DT = 300.0
N = 4
HOURS = 6.0


def test_the_grid_is_n_fine_intervals_then_coarse_ones():
    s = MPCSettings(horizon=30, dt=120.0, horizon_hours=24.0)
    assert s.grid == (1,) * 30 + (30,) * 23
    assert (s.n_intervals, s.span_steps, s.multirate) == (53, 720, True)
    assert s.describe_grid() == \
        "30 x 120 s + 23 x 3600 s (up to 24.0 h, the coarse intervals fixed in time)"
    sliding = MPCSettings(horizon=30, dt=120.0, horizon_hours=24.0, coarse_grid="sliding")
    assert sliding.describe_grid() == "30 x 120 s + 23 x 3600 s (24.0 h)"
    assert s.tail_s == 0.0 and MPCSettings().tail_s == 1800.0  # no terminal value by default
    assert MPCSettings(horizon_hours=24.0, terminal_tail_s=600.0).tail_s == 600.0
    # a day-ahead horizon that does not end on a coarse interval ends past it
    assert MPCSettings(horizon=30, dt=120.0, horizon_hours=2.5).grid == (1,) * 30 + (30, 30)
    # within the fine part: no coarse interval
    short = MPCSettings(horizon=30, dt=120.0, horizon_hours=0.5)
    assert (short.grid, short.multirate) == ((1,) * 30, False)
    assert MPCSettings().grid == (1,) * 30 and MPCSettings().describe_grid() == \
        "30 x 120 s (1.0 h)"


def test_a_fixed_coarse_grid_shortens_its_first_interval_step_by_step():
    s = MPCSettings(horizon=30, dt=120.0, horizon_hours=24.0)
    fine = (1,) * 30
    assert s.grid_at(0) == s.grid
    assert s.grid_at(1) == fine + (29,) + (30,) * 22
    assert s.grid_at(29) == fine + (1,) + (30,) * 22
    assert s.grid_at(30) == s.grid_at(60) == s.grid  # the next hour: the grid has rolled on
    # the coarse boundaries stay where they were: the span falls by one step a step
    assert [sum(s.grid_at(k)) for k in (0, 1, 29, 30)] == [720, 719, 691, 720]
    sliding = MPCSettings(horizon=30, dt=120.0, horizon_hours=24.0, coarse_grid="sliding")
    assert {sliding.grid_at(k) for k in range(31)} == {sliding.grid}
    assert MPCSettings().grid_at(7) == (1,) * 30  # no coarse intervals: nothing to fix


@pytest.mark.parametrize("bad, word", [
    ({"horizon_hours": 24.0, "coarse_dt": 1000.0}, "coarse_dt"),
    ({"horizon_hours": 24.0, "transcription": "multiple_shooting"}, "horizon_hours"),
    ({"horizon_hours": -1.0}, "horizon_hours"),
    ({"horizon_hours": 200.0}, "horizon_hours"),
    ({"horizon_hours": 24.0, "coarse_grid": "clock"}, "coarse_grid"),
    ({"coarse_grid": "clock"}, "coarse_grid"),  # a controller option, checked without H too
])
def test_a_bad_day_ahead_setting_is_refused_by_name(bad, word):
    with pytest.raises(ParameterError, match=word):
        MPCSettings(dt=120.0, **bad)


@pytest.fixture(scope="module")
def model():
    return GreenhouseModel()


@pytest.fixture(scope="module")
def weather(model):
    return prepare_weather(model, pd.Timestamp("2024-10-11T06:00:00Z"), 200, DT)


@pytest.fixture(scope="module")
def mpc(model):
    return EconomicMPC(model, MPCSettings(horizon=N, dt=DT, horizon_hours=HOURS))


def _forecast(weather, k, n, price):
    D = weather.matrix()
    return Forecast(D[k: k + n + 1], np.asarray(price)[k: k + n + 1], np.full(n + 1, 200.0))


def test_a_coarse_stage_sees_the_mean_of_the_rows_it_covers(mpc):
    ocp, span = mpc.ocp, mpc.horizon
    assert span == N + 6 * 12  # 20 min of 5-min steps, then hours to 6 h 20 min
    rng = np.random.default_rng(1)
    D = rng.uniform(0, 1, (span + 1, 7))
    S = rng.uniform(0, 1, (ocp.ledger.stage_params.size, span))
    Ds, Ss = ocp.stage_data(D, S)
    assert Ds.shape == (N + 6 + 1, 7) and Ss.shape == (S.shape[0] + 1, N + 6)
    np.testing.assert_array_equal(Ds[:N], D[:N])
    np.testing.assert_allclose(Ds[N + 1], D[N + 12: N + 24].mean(axis=0))
    np.testing.assert_allclose(Ss[:-1, N + 2], S[:, N + 24: N + 36].mean(axis=1))
    np.testing.assert_array_equal(Ds[-1], D[span])
    np.testing.assert_array_equal(Ss[-1], [1] * N + [12] * 6)


def test_a_coarse_stage_prices_its_whole_length(mpc, model, weather):
    """Energy, emissions and the limit cost of a stage are per interval: 12 steps of dt cost
    12 times one; the crop increment is the states' difference, whatever the length."""
    ocp, lay = mpc.ocp, mpc.ocp.layout
    x = initial_state(model, weather, np.zeros(model.n_u), DT)
    from ghmpc.control.scaling import SCALING

    z = ocp.state_variable(SCALING.to_scaled(x), np.zeros(model.n_u))
    w = np.zeros(lay.nw_stage)
    w[: model.n_u] = 0.6  # every actuator at 60 %
    w[lay.slacks] = 0.3
    z_next = z * 1.001
    d = weather.matrix()[0]
    s = np.r_[np.full(ocp.ledger.stage_params.size, 0.1), 1.0]
    one = ocp.stage_terms(z=z, w=w, z_next=z_next, d=d, p=s)
    s[-1] = 12.0
    twelve = ocp.stage_terms(z=z, w=w, z_next=z_next, d=d, p=s)
    for key in ("energy", "emissions", "limit_cost"):
        assert float(one[key]) != 0.0
        assert float(twelve[key]) == pytest.approx(12 * float(one[key]), rel=1e-12)
    assert float(twelve["crop"]) == float(one["crop"])


def test_the_plan_over_coarse_intervals_follows_the_plant(mpc, model, weather):
    """The day-ahead plan's states at its coarse stages' ends stay near the plant's (CVODES)
    under the plan's inputs held over every step of dt: the hour-long collocation elements
    and their mean forecast rows are a faithful coarse model, not only a solver's device."""
    n_rows = mpc.horizon + 1
    price = np.full(200, 0.25)
    x0 = initial_state(model, weather, np.zeros(model.n_u), DT)
    mpc.reset(x0, np.zeros(model.n_u))
    dec = mpc.decide(0, x0, _forecast(weather, 0, mpc.horizon, price))
    assert dec.converged, dec.status
    lay, ocp = mpc.ocp.layout, mpc.ocp
    plan_u = np.array([mpc._warm["x"][lay.w(k)][: model.n_u] * 100 for k in range(lay.n)])
    U = np.repeat(plan_u, ocp.grid, axis=0)
    assert U.shape == (mpc.horizon, model.n_u) and np.ptp(U) > 1.0  # the plan does something
    sim = PlantSimulator(model, DT, rtol=1e-8, atol=1e-8)
    X = sim.run(x0, np.clip(U, 0, 100), weather.matrix()[: n_rows - 1])
    planned = mpc.planned_states()
    ends = np.cumsum(ocp.grid)
    for k in range(N, lay.n):
        x_plant, x_plan = X[ends[k]], planned[k + 1]
        assert np.max(np.abs(x_plan[:3] - x_plant[:3])) < 1.0, k  # cover, air, canopy [K]
        np.testing.assert_allclose(x_plan[9:], x_plant[9:], rtol=0.01)  # the crop


def test_a_warm_start_shifts_the_fine_stages_and_keeps_the_coarse_ones():
    vec = np.arange(6 * 2 + 2, dtype=float)  # six stages of two entries, and the end state
    out = _shift(vec, 2, stages=3)
    np.testing.assert_array_equal(out[:4], vec[2:6])  # fine stages 0, 1 <- 1, 2
    np.testing.assert_array_equal(out[4:], vec[4:])  # the last fine one repeated, coarse kept
    np.testing.assert_array_equal(_shift(vec, 2)[:-2], vec[2:])


def _shifted_guesses(model, weather, coarse_grid, steps):
    """A closed loop of the day-ahead MPC on ``coarse_grid``: each warm start's constraint
    violation beyond the first stage (whose start is the measured state), each step's plan
    and grid, and each step's iterations."""
    import casadi as ca

    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, horizon_hours=HOURS,
                                         coarse_grid=coarse_grid))
    ocp = mpc.ocp
    g_of = ca.Function("g", [ocp.nlp["x"], ocp.nlp["p"]], [ocp.nlp["g"]])
    violations, plans, iterations = [], [], []
    solve = mpc.ladder.solve

    def watched(args, warm, cold):
        if warm:
            g = np.asarray(g_of(args["x0"], args["p"])).reshape(ocp.layout.n, -1)
            lo, hi = (np.asarray(args[b]).reshape(g.shape) for b in ("lbg", "ubg"))
            violations.append(np.maximum(np.maximum(lo - g, g - hi), 0.0)[1:].max())
        return solve(args, warm, cold)

    mpc.ladder.solve = watched
    x = initial_state(model, weather, np.zeros(model.n_u), DT)
    mpc.reset(x, np.zeros(model.n_u))
    sim = PlantSimulator(model, DT, rtol=1e-8, atol=1e-8)
    price = np.full(200, 0.25)
    for k in range(steps):
        dec = mpc.decide(k, x, _forecast(weather, k, mpc.horizon, price))
        assert dec.converged, (k, dec.status)
        plans.append(({key: v.copy() for key, v in mpc._warm.items()}, mpc._grid(k)))
        iterations.append(dec.iterations)
        x = sim.step(x, dec.u, weather.matrix()[k])
    return mpc, np.array(violations), plans, iterations


def test_a_fixed_coarse_grid_keeps_the_plan_where_it_was(model, weather):
    """On the fixed grid the warm start carries every coarse interval but the first over as
    it was, the first one's first step becomes the last fine interval, and the grid rolls on
    once that interval is one step long: the new problem starts far nearer its solution than
    on the sliding grid (whose coarse intervals each move by a step) and takes fewer
    iterations (docs/control.md, "A day-ahead horizon")."""
    steps = 15  # 12 steps of 5 min to the hour: one roll at step 12
    mpc, fixed, plans, it_fixed = _shifted_guesses(model, weather, "fixed", steps)
    _, sliding, _, it_sliding = _shifted_guesses(model, weather, "sliding", steps)
    lay, fine = mpc.ocp.layout, N
    assert [g[fine] for _, g in plans] == [12 - k % 12 for k in range(steps)]
    mpc._warm = plans[4][0]  # the plan of step 4, moved on to step 5's grid
    guess = mpc._shifted_fixed(plans[4][1], mpc._grid(5))
    old = plans[4][0]["x"]
    assert guess is not None
    for k in range(fine + 1, lay.n):  # later coarse intervals as they were
        np.testing.assert_array_equal(guess["x"][lay.z(k)], old[lay.z(k)])
        np.testing.assert_array_equal(guess["x"][lay.w(k)], old[lay.w(k)])
    # the new last fine interval runs the old first coarse one's inputs from its start
    np.testing.assert_array_equal(guess["x"][lay.w(fine - 1)][: lay.nu],
                                  old[lay.w(fine)][: lay.nu])
    np.testing.assert_array_equal(guess["x"][lay.z(fine - 1)], old[lay.z(fine)])
    assert mpc._shifted_fixed(plans[4][1], mpc._grid(7)) is None  # not the next step's grid
    mpc._warm = plans[11][0]  # one step left in the first coarse interval: all shift by one
    rolled = mpc._shifted_fixed(plans[11][1], mpc._grid(12))
    assert rolled is not None
    old = plans[11][0]["x"]
    for k in range(fine, lay.n - 1):
        np.testing.assert_array_equal(rolled["x"][lay.w(k)], old[lay.w(k + 1)])
    assert np.median(fixed) < 0.25 * np.median(sliding), (fixed, sliding)
    assert np.median(it_fixed[1:]) < np.median(it_sliding[1:])


def test_the_day_ahead_mpc_runs_a_closed_loop(model, weather):
    from ghmpc.control.closed_loop import Series, run_closed_loop

    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, horizon_hours=3.0))
    x0 = initial_state(model, weather, np.zeros(model.n_u), DT)
    n = 6
    D = weather.matrix()
    series = Series(weather.times, D, np.full(len(D), 0.25), np.full(len(D), 200.0))
    res = run_closed_loop(model, mpc, series, series, n, x0, DT)
    assert len(res.frame) == n + 1 and np.all(np.isfinite(res.x_final))
    assert mpc.stats["fallbacks"] == 0
    assert mpc.planned_states().shape == (N + 3 + 1, 11)


def test_a_scenario_names_its_day_ahead_horizon_and_the_league_offers_it():
    from ghmpc.app.limits import RunLimitError, check_run_cost, mpc_intervals
    from ghmpc.control import registry
    from ghmpc.scenario import RunSettings

    day = RunSettings(horizon_hours=24.0)
    assert day.to_dict()["horizon_hours"] == 24.0
    assert "horizon_hours" not in RunSettings().to_dict()  # a late key: older ids unchanged
    assert (day.lookahead_steps, RunSettings().lookahead_steps) == (720, 30)
    assert RunSettings.from_dict(day.to_dict()) == day
    with pytest.raises(ParameterError, match="horizon_hours"):
        RunSettings(horizon_hours=24.0, transcription="multiple_shooting")
    assert registry.league_names()["nempc-day"] == ("nempc", {"horizon_hours": 24.0})
    # the app's cost of a run counts every interval of an optimisation
    assert mpc_intervals(day) == 53 and mpc_intervals(RunSettings()) == 30
    with pytest.raises(RunLimitError, match="horizon_hours"):
        check_run_cost(day.replace(days=1.0), max_cost=720 * 40, max_run_s=1e9)
    check_run_cost(RunSettings(days=1.0), max_cost=720 * 40, max_run_s=1e9)


def test_a_day_ahead_run_records_its_grid(tmp_path):
    import json

    from ghmpc.scenario import RunSettings, run_scenario

    s = RunSettings(days=0.02, horizon=10, horizon_hours=2.0, offline=True)
    run_scenario(s, tmp_path)
    grid = "10 x 120 s + 2 x 3600 s (up to 2.3 h, the coarse intervals fixed in time)"
    kpis = json.loads((tmp_path / "kpis.json").read_text())
    assert kpis["meta"]["mpc_horizon"] == grid
    assert kpis["forecast"]["horizon_steps"] == 70
    assert f"horizon {grid}" in (tmp_path / "report.md").read_text()
    assert json.loads((tmp_path / "scenario.json").read_text())["horizon_hours"] == 2.0
