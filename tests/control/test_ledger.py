"""Economic consistency: the MPC's objective and the KPIs are one ledger.

These are the tests that would have caught the x10 terminal reward: the objective's terms are
compared with independently computed physical values, and the value the applied plans add up to
is compared with the KPI net total of the trajectory they produced.
"""

from __future__ import annotations

import numpy as np
import pytest

from ghmpc.control.base import LIMIT_KEYS, Economics, Forecast, Limits
from ghmpc.control.kpi import compute_kpis
from ghmpc.control.ledger import Ledger
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.control.scaling import SCALING
from ghmpc.model import IX, STATES, GreenhouseModel
from ghmpc.scenario.spec import parse_start
from ghmpc.scenario.weather import prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator, trajectory_frame

DT = 300.0
N = 12
START = parse_start("2024-10-13")  # cold nights: the air limit binds
STEPS = 288  # one day


@pytest.fixture(scope="module")
def model():
    return GreenhouseModel()


@pytest.fixture(scope="module")
def weather(model):
    return prepare_weather(model, START, STEPS + N + 1, DT, offline=True)


@pytest.fixture(scope="module")
def x0(model, weather):
    return initial_state(model, weather, np.zeros(4), DT, seed_fresh_weight=500.0)


def _series(weather, n):
    rng = np.random.default_rng(0)
    price = 0.05 + 0.1 * rng.random(n)  # a time-varying price and intensity
    ci = 150.0 + 200.0 * rng.random(n)
    return price, ci


def test_state_index_follows_the_state_order():
    assert [getattr(IX, name) for name in STATES] == list(range(len(STATES)))
    x = np.arange(11.0) + 300.0
    np.testing.assert_allclose(SCALING.to_physical(SCALING.to_scaled(x)), x, rtol=1e-14)


def test_terminal_value_is_price_times_tail_times_physical_growth(model, weather, x0):
    """The terminal reward: V · T_tail · (dx_sdw + dx_nsdw)/dt with the rate in g m⁻² s⁻¹ at
    the plan's last state, computed here from the model's own right-hand side."""
    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, terminal_tail_s=1800.0))
    d = weather.matrix()[150]  # around midday: the crop grows
    x = x0.copy()
    x[IX.c_co2] *= 1.5
    xdot = np.array(model.ode(x, np.zeros(4), d)).ravel()
    rate = xdot[IX.x_sdw] + xdot[IX.x_nsdw]
    assert rate > 0
    econ = Economics()
    a_c = model.surfaces.cultivated_fraction * model.geometry.floor_area
    expected = econ.lettuce_price * a_c / model.lettuce.dry_ratio * 1800.0 * rate
    z = SCALING.to_scaled(x)  # the stage state (no previous input without a rate limit)
    assert float(mpc.ocp.terminal_value(z, d)) == pytest.approx(expected, rel=1e-12)


def test_stage_terms_are_the_ledger_in_physical_units(model, weather, x0):
    """The objective's crop, energy, emission and limit terms of one interval, evaluated on
    scaled variables, equal the ledger's on physical ones."""
    limits = Limits(t_air_min=18.0)
    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT), limits=limits)
    ledger = Ledger(model, Economics(), limits, DT)
    rng = np.random.default_rng(1)
    x, x_next = x0.copy(), x0.copy()
    x_next[IX.x_sdw] += 0.3
    x_next[IX.x_nsdw] += 0.7
    x_next[IX.t_air] = 273.15 + 15.0  # 3 K below the limit
    u = rng.uniform(0, 100, 4)
    d = weather.matrix()[0]
    lay = mpc.ocp.layout
    w = np.zeros(lay.nw_stage)
    w[:4] = u / 100
    w[lay.collocation] = np.tile(SCALING.to_scaled(x_next), 2)  # the first two Radau points
    w[lay.slacks] = np.maximum(np.array(ledger.stage_function(x, x_next, u, [0.1, 250.0])[3])
                               .ravel(), 0) / [1, 1, 100, 10]
    # the interval end is the next stage's state variable (the last Radau point)
    v = w[:4]  # the previous input equal to this one: no move penalty
    terms = mpc.ocp.stage_terms(z=mpc.ocp.state_variable(SCALING.to_scaled(x), v), w=w,
                            z_next=mpc.ocp.state_variable(SCALING.to_scaled(x_next), v),
                            d=d, p=[0.1, 250.0])
    book = ledger.price_trajectory(np.vstack([x, x_next]), u[None, :], [0.1], [250.0])
    kwh = u * np.asarray(model.actuators.unit_powers_over_eff) * DT / 3.6e6  # P·dt, by hand
    np.testing.assert_allclose(book["energy_kwh"][0, :4], kwh, rtol=1e-12)
    assert float(terms["crop"]) == pytest.approx(ledger.crop_value_per_dry_g_m2 * 1.0, rel=1e-12)
    assert float(terms["energy"]) == pytest.approx(book["energy"][0, :4].sum(), rel=1e-12)
    assert float(terms["emissions"]) == pytest.approx(book["emissions"][0, :4].sum(), rel=1e-12)
    assert float(terms["limit_cost"]) == pytest.approx(book["limit_cost"].sum(), rel=1e-9)
    # 3 K below for 300 s at the price of cold air
    assert book["limit_cost"][0, LIMIT_KEYS.index("air_low")] == pytest.approx(
        -3.0 * limits.price_air_low * DT / 3600, rel=1e-9)


def _closed_loop(model, weather, x0, mpc, price, ci, plant):
    D = weather.matrix()
    x = x0.copy()
    states, inputs, planned = [x], [], []
    mpc.reset(x, np.zeros(4))
    for k in range(STEPS):
        fc = Forecast(D[k: k + N + 1], price[k: k + N + 1], ci[k: k + N + 1])
        dec = mpc.decide(k, x, fc)
        assert not dec.fallback, dec.status
        planned.append(dec.info["plan_profit_eur"])
        x = plant(x, dec.u, D[k])
        states.append(x)
        inputs.append(dec.u)
    frame = trajectory_frame(model, weather.times[: STEPS + 1], np.vstack(states),
                             np.vstack(inputs), D[: STEPS + 1])
    return frame, np.array(planned)


def test_applied_stage_values_add_up_to_the_kpi_net_total(model, weather, x0):
    """A 1-day closed loop whose plant is the MPC's own discretisation (each step lands on the
    state the plan predicted): the applied stage values of the objective add up to the KPI net
    total (crop increment, energy, CO2 cost and limit cost) to 1e-6 relative."""
    price, ci = _series(weather, STEPS + N + 1)
    # the paper's cold price, which the MPC trades against heating: the limit cost takes part
    econ, limits = Economics.of_preset("paper"), Limits.of_preset("paper")
    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT), economics=econ, limits=limits)

    def own_discretisation(x, u, d):
        return mpc.planned_states()[1]

    frame, planned = _closed_loop(model, weather, x0, mpc, price, ci, own_discretisation)
    k = compute_kpis(model, frame, DT, price[:STEPS], ci[:STEPS], econ, limits)
    assert k["degree_hours"]["air_low"] > 1.0  # the limit cost takes part
    assert k["net"] == pytest.approx(k["total"] + k["limit_cost"], rel=1e-12)
    assert planned.sum() == pytest.approx(k["net"], rel=1e-6)
    # the plant above is the MPC's own model: one step of it from the first state and input
    # lands on the state the plan predicted
    x1 = mpc.predict(x0, frame[["u_fan", "u_heater", "u_humidifier", "u_co2"]].iloc[0].to_numpy(),
                     weather.matrix()[0])
    np.testing.assert_allclose(x1[list(IX.crop)], frame[["x_sdw", "x_nsdw"]].iloc[1], rtol=1e-6)


def test_plans_promise_what_the_plant_delivers(model, weather, x0):
    """With the real (CVODES) plant, the value each plan predicted for the interval it applied
    adds up to the realised KPI net within 1 %."""
    price, ci = _series(weather, STEPS + N + 1)
    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT))
    sim = PlantSimulator(model, DT, rtol=1e-8, atol=1e-8)
    frame, planned = _closed_loop(model, weather, x0, mpc, price, ci, sim.step)
    k = compute_kpis(model, frame, DT, price[:STEPS], ci[:STEPS], Economics(), Limits())
    assert planned.sum() == pytest.approx(k["net"], rel=1e-2, abs=0.05)


def test_no_limit_cost_leaves_the_limits_out_of_the_objective(model, weather, x0):
    """--no-limit-cost: the plan carries no limit term (and no slacks); the KPIs still charge
    the limits."""
    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT),
                      economics=Economics(limit_cost_in_objective=False),
                      limits=Limits(t_air_min=25.0))
    D = weather.matrix()
    dec = mpc.decide(0, x0, Forecast(D[: N + 1], np.full(N + 1, 0.1), np.full(N + 1, 200.0)))
    assert dec.converged
    assert dec.info["plan_limit_cost_eur"] == 0.0
    assert dec.info["lam_t_air_min"] == 0.0
