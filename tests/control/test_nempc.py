"""Economic NMPC: discretisation accuracy, economics, constraints, failures, resume."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

from ghmpc.control.base import Economics, Forecast, Limits
from ghmpc.control.closed_loop import Series, run_closed_loop
from ghmpc.control.ledger import STAGE_SIGNALS, Ledger
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.model import GreenhouseModel
from ghmpc.model.actuators import ACTUATOR_NAMES
from ghmpc.ocp.signals import Signal
from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator

DT = 300.0
N = 8


@pytest.fixture(scope="module")
def model():
    return GreenhouseModel()


@pytest.fixture(scope="module")
def weather(model):
    return prepare_weather(model, DEFAULT_START, 400, DT)


@pytest.fixture(scope="module")
def x0(model, weather):
    return initial_state(model, weather, np.zeros(4), DT)


def _forecast(weather, k, n, price=0.0612, ci=200.0):
    D = weather.matrix()
    p = np.full(n + 1, price) if np.isscalar(price) else np.asarray(price)[k: k + n + 1]
    return Forecast(D[k: k + n + 1], p, np.full(n + 1, ci))


@pytest.mark.parametrize("transcription", ["multiple_shooting", "collocation"])
def test_discretisation_error_against_cvodes(model, weather, x0, transcription):
    """One hour of 120-s intervals with varying inputs: the MPC's discrete model (RK4 with one
    step, or Radau-3 collocation) stays within 0.05 K and 1 % of CVODES (rtol 1e-9)."""
    dt = 120.0
    w = prepare_weather(model, DEFAULT_START, 40, dt)
    D = w.matrix()
    rng = np.random.default_rng(3)
    U = rng.uniform(0, 100, (30, 4))
    mpc = EconomicMPC(model, MPCSettings(horizon=2, dt=dt, transcription=transcription))
    sim = PlantSimulator(model, dt, rtol=1e-9, atol=1e-9)
    x_ref = sim.run(x0, U, D[:30])[-1]
    # the discrete model: the NLP's own dynamics (RK4 map, or the collocation equations
    # solved by Newton's method)
    x = x0.copy()
    for k in range(30):
        x = mpc.predict(x, U[k], D[k])
    assert np.max(np.abs(x[:7] - x_ref[:7])) < 0.05
    np.testing.assert_allclose(x[7:], x_ref[7:], rtol=1e-2)


@pytest.fixture(scope="module")
def mpc(model):
    return EconomicMPC(model, MPCSettings(horizon=N, dt=DT))


def test_first_solve_converges_and_respects_bounds(mpc, weather, x0):
    mpc.reset(x0, np.zeros(4))
    dec = mpc.decide(0, x0, _forecast(weather, 0, N))
    assert dec.converged, dec.status
    assert np.all(dec.u >= 0) and np.all(dec.u <= 100)
    assert dec.iterations > 0 and dec.solve_time_s > 0


def test_higher_price_means_less_heating(model, weather, x0):
    """A cold night with an 18 °C lower air limit: with electricity 20x dearer the MPC heats
    less (it prefers paying the soft-limit penalty)."""
    from ghmpc.control.base import Limits

    cold = weather.matrix().copy()
    cold[:, 0] -= 12.0  # colder outside
    cold[:, 1] -= 12.0
    w = Forecast(cold[: N + 1], np.full(N + 1, 0.05), np.full(N + 1, 200.0))
    heat = []
    for price in (0.05, 1.0):
        ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT),
                          economics=Economics(co2_in_objective=False),
                          limits=Limits(t_air_min=18.0))
        ctl.reset(x0, np.zeros(4))
        dec = ctl.decide(0, x0, Forecast(w.disturbances, np.full(N + 1, price), w.carbon_intensity))
        assert dec.converged, dec.status
        heat.append(dec.u[1])
    assert heat[0] > 5.0  # it does heat when electricity is cheap
    assert heat[1] < heat[0]


def test_co2_cost_reduces_emissions(model, weather, x0):
    """Same scenario with and without the social cost of CO2: fewer emissions with it."""
    from ghmpc.control.kpi import compute_kpis

    D = weather.matrix()
    n = 24  # 2 hours
    series = Series(weather.times, D, np.full(len(D), 0.0612), np.full(len(D), 400.0))
    emissions = {}
    for co2 in (False, True):
        eco = Economics(co2_in_objective=co2, social_cost_co2=0.005)
        ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT), economics=eco)
        res = run_closed_loop(model, ctl, series, series, n, x0, DT)
        k = compute_kpis(model, res.frame, DT, series.price[:n], series.carbon_intensity[:n], eco)
        emissions[co2] = k["physical"]["emissions_total_kg"]
    assert emissions[True] <= emissions[False] + 1e-9


def test_forced_failure_is_counted_and_falls_back(model, weather, x0):
    ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, max_iter=1))
    ctl.reset(x0, np.zeros(4))
    dec = ctl.decide(0, x0, _forecast(weather, 0, N))
    assert not dec.converged and dec.fallback
    assert ctl.counters.failures == 1
    assert "Maximum_Iterations" in dec.status
    np.testing.assert_array_equal(dec.u, np.zeros(4))  # no previous plan: hold the last input


def test_nan_forecast_falls_back(mpc, weather, x0):
    mpc.reset(x0, np.zeros(4))
    fc = _forecast(weather, 0, N)
    fc.disturbances = fc.disturbances.copy()
    fc.disturbances[3, 0] = np.nan
    dec = mpc.decide(0, x0, fc)
    assert dec.fallback and not dec.converged
    assert "NaN" in dec.status


def test_inactive_actuator_stays_off(weather, x0):
    from ghmpc.model import make_geometry, size_actuators

    geo = make_geometry("gable")
    m = GreenhouseModel(geometry=geo, actuators=size_actuators(geo).with_maxima(heater=0.0))
    ctl = EconomicMPC(m, MPCSettings(horizon=N, dt=DT))
    ctl.reset(x0, np.zeros(4))
    dec = ctl.decide(0, x0, _forecast(weather, 0, N))
    assert dec.u[1] == 0.0


def test_resume_gives_identical_results(tmp_path, model, weather, x0):
    D = weather.matrix()
    series = Series(weather.times, D, np.full(len(D), 0.0612), np.full(len(D), 200.0))
    n = 12
    ref = run_closed_loop(model, EconomicMPC(model, MPCSettings(horizon=N, dt=DT)), series,
                          series, n, x0, DT, out_dir=tmp_path / "a", chunk_steps=4)
    # an interrupted run: stop after 8 steps, then resume in a new process-like controller
    part = run_closed_loop(model, EconomicMPC(model, MPCSettings(horizon=N, dt=DT)), series,
                           series, 8, x0, DT, out_dir=tmp_path / "b", chunk_steps=4,
                           run_key={"n": n})
    assert len(part.frame) == 9
    import json

    run_json = json.loads((tmp_path / "b" / "run.json").read_text())
    assert run_json["n_steps"] == 8
    res = run_closed_loop(model, EconomicMPC(model, MPCSettings(horizon=N, dt=DT)), series,
                          series, n, x0, DT, out_dir=tmp_path / "b", chunk_steps=4,
                          resume=True, run_key={"n": n})
    assert res.resumed_from == 8
    cols = ["t_air", "co2_ppm", "x_sdw", "x_nsdw", "u_fan", "u_heater", "u_humidifier", "u_co2"]
    np.testing.assert_array_equal(res.frame[cols].to_numpy(), ref.frame[cols].to_numpy())


def test_resume_refuses_other_settings(tmp_path, model, weather, x0):
    from ghmpc.control.rule import NoControl
    from ghmpc.errors import ParameterError

    D = weather.matrix()
    series = Series(weather.times, D, np.full(len(D), 0.0612), np.full(len(D), 200.0))
    run_closed_loop(model, NoControl(), series, series, 4, x0, DT, out_dir=tmp_path,
                    chunk_steps=2, run_key={"a": 1})
    with pytest.raises(ParameterError, match="another run"):
        run_closed_loop(model, NoControl(), series, series, 6, x0, DT, out_dir=tmp_path,
                        chunk_steps=2, resume=True, run_key={"a": 2})


def test_settings_are_validated():
    from ghmpc.errors import ParameterError

    with pytest.raises(ParameterError, match="horizon"):
        MPCSettings(horizon=0)
    with pytest.raises(ParameterError, match="solver"):
        MPCSettings(solver="cplex")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="dt"):
        MPCSettings(dt=-1)
    with pytest.raises(ParameterError, match="salvage_warm"):
        MPCSettings(salvage_warm="some")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="handover_max_iter"):
        MPCSettings(handover_max_iter=0)
    with pytest.raises(ParameterError, match="handover_near"):
        MPCSettings(handover_near=0.0)
    with pytest.raises(ParameterError, match="fallback_warnings"):
        MPCSettings(fallback_warnings=-1)


def test_the_backends_options_come_from_the_settings():
    """Every option of the structured SQP is reachable through ``MPCSettings.sqp``; without
    it, the settings' tolerance and the SQP's own iteration cap apply, and HPIPM's first
    barrier parameter scales with the grid's longest interval. IPOPT's options are the
    settings' (``solver_options`` on top), the warm hand-over's add its warm start and
    ``handover_max_iter``, and the fast path's fallback waits longer at the acceptable level."""
    from ghmpc.control.nmpc.solvers import (
        DAY_AHEAD_FALLBACK_MAX_ITER,
        FALLBACK_ACCEPTABLE_ITER,
        ipopt_fallback_options,
        ipopt_handover_options,
        ipopt_options,
        sqp_options,
    )
    from ghmpc.ocp.solvers import SQPOptions

    mine = SQPOptions(row_penalty=3.0, hpipm_mode="robust")
    assert sqp_options(MPCSettings(sqp=mine)) is mine
    default = sqp_options(MPCSettings(tol=1e-7, max_iter=80, sqp_max_iter=4))
    assert (default.tol_pr, default.tol_du, default.max_iter) == (1e-7, 1e-7, 4)
    assert sqp_options(MPCSettings(max_iter=3)).max_iter == 3
    # HPIPM's first barrier parameter grows with the longest interval (hourly at 120 s: 30x)
    assert default.hpipm_mu0 == SQPOptions().hpipm_mu0
    day = sqp_options(MPCSettings(dt=120.0, horizon=30, horizon_hours=24.0))
    assert day.hpipm_mu0 == 30 * SQPOptions().hpipm_mu0
    st = MPCSettings(tol=1e-5, max_iter=40, handover_max_iter=7,
                     solver_options={"mu_oracle": "probing"})
    plain = ipopt_options(st).plugin_options()
    assert plain["tol"] == 1e-5 and plain["max_iter"] == 40 and plain["mu_oracle"] == "probing"
    warm = ipopt_handover_options(st).plugin_options()
    assert warm["max_iter"] == 7 and warm["warm_start_init_point"] == "yes"
    assert warm["mu_oracle"] == "probing" and warm["tol"] == 1e-5
    # the fast path's fallback from the shifted guess: the reference's options, but it does
    # not stop at the acceptable level as soon
    fallback = ipopt_fallback_options(st).plugin_options()
    assert fallback["acceptable_iter"] == FALLBACK_ACCEPTABLE_ITER > plain["acceptable_iter"]
    assert {k: v for k, v in fallback.items() if k != "acceptable_iter"} == \
        {k: v for k, v in plain.items() if k != "acceptable_iter"}
    # and on a day-ahead grid it may take more iterations than a solve of the N intervals
    day = MPCSettings(max_iter=40, horizon_hours=24.0)
    assert ipopt_fallback_options(day).max_iter == DAY_AHEAD_FALLBACK_MAX_ITER > 40
    assert ipopt_options(day).max_iter == 40


def test_shooting_and_collocation_agree(model, weather, x0):
    """Both transcriptions of the same OCP: optimal costs within 2 % (plus 0.01 EUR) and the
    first inputs within 5 percentage points, from the same state and forecast."""
    res = {}
    for tr in ("multiple_shooting", "collocation"):
        ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, transcription=tr))
        ctl.reset(x0, np.zeros(4))
        dec = ctl.decide(0, x0, _forecast(weather, 60, N))  # daytime forecast
        assert dec.converged, (tr, dec.status)
        res[tr] = dec
    a, b = res["multiple_shooting"], res["collocation"]
    assert abs(a.info["objective"] - b.info["objective"]) <= 0.02 * abs(b.info["objective"]) + 0.01
    np.testing.assert_allclose(a.u, b.u, atol=5.0)


def test_shadow_prices_are_the_dynamics_multipliers_at_the_interval_end(model):
    """shadow_t_air / shadow_co2 carry stage 0's dynamics multipliers to z_1: for shooting that
    is the gap row's own multiplier; collocation (no gap row) gives the same value within the
    transcriptions' difference (RK4 with 4 substeps, 120 s intervals)."""
    from ghmpc.control.scaling import SCALING
    from ghmpc.model import IX

    dt, n = 120.0, 10
    weather = prepare_weather(model, DEFAULT_START, n + 2, dt)
    D = weather.matrix()
    x0 = initial_state(model, weather, np.zeros(4), dt)
    out = {}
    for tr in ("multiple_shooting", "collocation"):
        # the paper's: with the market's CO2 limit and dosing stop the CO2 multiplier is ~0
        mpc = EconomicMPC(model, MPCSettings(horizon=n, dt=dt, transcription=tr, substeps=4,
                                             solver="ipopt"),
                          economics=Economics.of_preset("paper"), limits=Limits.of_preset("paper"))
        mpc.reset(x0, np.zeros(4))
        dec = mpc.decide(0, x0, Forecast(D[: n + 1], np.full(n + 1, 0.0612),
                                         np.full(n + 1, 200.0)))
        assert dec.converged, dec.status
        out[tr] = dec.info
        if tr == "multiple_shooting":
            lam_gap = mpc._warm["lam_g"][IX.t_air]  # the gap rows head stage 0
            assert dec.info["shadow_t_air"] == pytest.approx(
                SCALING.per_physical_unit(IX.t_air, lam_gap), rel=1e-9)
    a, b = out["multiple_shooting"], out["collocation"]
    assert a["shadow_t_air"] != 0.0
    assert b["shadow_t_air"] == pytest.approx(a["shadow_t_air"], rel=0.01)
    # CO2's multiplier is small and rests on nearly flat directions (the generator is off, and
    # the saturating CO2 response of D7 flattens them further): the transcriptions agree on its
    # sign and size only
    assert b["shadow_co2"] * a["shadow_co2"] > 0.0
    assert b["shadow_co2"] == pytest.approx(a["shadow_co2"], rel=0.5)


@dataclass(frozen=True)
class _TariffLedger(Ledger):
    """A ledger that prices one more stage signal: a tariff on the heater's energy on top of
    the electricity price (the way a gas price enters: a signal and the term that uses it)."""

    signals: ClassVar[tuple[Signal, ...]] = (
        *STAGE_SIGNALS, Signal("heat_tariff", "EUR/kWh", "surcharge on the heater's energy"))

    @cached_property
    def stage_function(self) -> ca.Function:
        base = Ledger.stage_function.func(self)  # type: ignore[attr-defined]
        x, xn = ca.SX.sym("x", base.size1_in(0)), ca.SX.sym("x_next", base.size1_in(1))
        u, p = ca.SX.sym("u", base.size1_in(2)), ca.SX.sym("p", self.stage_params.size)
        crop, energy, emissions, excess, kwh = base(x, xn, u, p)
        heater = np.zeros(kwh.shape[0])
        heater[ACTUATOR_NAMES.index("heater")] = 1.0
        tariff = self.stage_params.split(p)["heat_tariff"]
        return ca.Function("tariff_stage", [x, xn, u, p],
                           [crop, energy - tariff * ca.DM(heater) * kwh, emissions, excess, kwh],
                           base.name_in(), base.name_out())


@pytest.mark.parametrize("solver", ["ipopt", "hpipm"])
def test_a_third_stage_signal_is_a_ledger_term_and_a_forecast_series(model, weather, x0,
                                                                     solver):
    """A stage signal declared by a ledger variant reaches the NLP by name: at a zero tariff
    the plan is the standard ledger's; a dear one makes the MPC heat less on a cold night,
    and the plan's energy cost of the first interval includes it. Two steps, so that the fast
    path's structured SQP (the second step) sees the signal too. A forecast without the
    series is refused by name."""
    from ghmpc.control.base import Limits
    from ghmpc.errors import ParameterError

    cold = weather.matrix().copy()
    cold[:, :2] -= 12.0
    n = 4
    heat, energy = [], []
    runs = (("standard", Ledger, 0.0), ("free", _TariffLedger, 0.0),
            ("dear", _TariffLedger, 1.0))
    for _, ledger_class, tariff in runs:
        ctl = EconomicMPC(model, MPCSettings(horizon=n, dt=DT, solver=solver),
                          economics=Economics(co2_in_objective=False),
                          limits=Limits(t_air_min=18.0), ledger_class=ledger_class)
        assert ctl.ledger.stage_params.size == (3 if ledger_class is _TariffLedger else 2)
        ctl.reset(x0, np.zeros(4))
        for k in range(2):
            fc = Forecast(cold[k: k + n + 1], np.full(n + 1, 0.05), np.full(n + 1, 200.0),
                          signals={"heat_tariff": np.full(n + 1, tariff)})
            dec = ctl.decide(k, x0, fc)
            assert dec.converged and not dec.fallback, dec.status
        heat.append(dec.u[1])
        energy.append(dec.info["plan_energy_eur"])
    assert heat[0] > 5.0
    assert heat[1] == pytest.approx(heat[0], rel=1e-6, abs=1e-6)
    assert energy[1] == pytest.approx(energy[0], rel=1e-6, abs=1e-9)
    assert heat[2] < heat[0]
    with pytest.raises(ParameterError, match="heat_tariff"):
        ctl.decide(2, x0, Forecast(cold[: n + 1], np.full(n + 1, 0.05), np.full(n + 1, 200.0)))
