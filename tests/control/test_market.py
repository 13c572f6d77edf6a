"""The market preset's seams: a gas boiler priced at the gas signal, bought CO2 priced per kg
and kept apart from the kWh, the heat pump's COP, the presets in scenarios and reports."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from ghmpc.control.base import Economics, Forecast
from ghmpc.control.kpi import compute_kpis
from ghmpc.control.ledger import Ledger
from ghmpc.control.presets import PRESETS, social_cost_note
from ghmpc.control.rule import RuleBasedController
from ghmpc.errors import ParameterError
from ghmpc.model import GreenhouseModel, size_actuators
from ghmpc.model.actuators import installed_specs
from ghmpc.scenario.spec import Scenario
from ghmpc.sim.simulator import trajectory_frame

DT = 120.0
N = 30
GAS_PRICE = 0.05  # EUR/kWh, a value no default has
# the IPCC default emission factor of natural gas, 56 100 kg CO2 per TJ, per kWh [g/kWh]
GAS_G_PER_KWH = 56_100e3 / 1e12 * 3.6e6


def model_with(heat: str, co2: str = "pure") -> GreenhouseModel:
    base = GreenhouseModel()
    return GreenhouseModel(actuators=size_actuators(base.geometry, installed_specs(heat, co2)))


def book_of(model: GreenhouseModel, u_pct: tuple[float, ...]) -> dict[str, np.ndarray]:
    states = np.tile(model.x0(), (N + 1, 1))
    inputs = np.tile(np.asarray(u_pct, float), (N, 1))
    return Ledger(model, Economics(social_cost_co2=0.001), dt=DT).price_trajectory(
        states, inputs, np.full(N, 0.2), np.full(N, 300.0),
        signals={"gas_price": np.full(N, GAS_PRICE)})


def test_a_boiler_burns_gas_priced_at_the_gas_signal_and_emits_at_the_gas_factor():
    model = model_with("boiler")
    boiler = model.actuators["boiler"]
    book = book_of(model, (0.0, 50.0, 0.0, 0.0))
    # half the sized heat, burnt at 90 %, over one step [kWh]
    kwh = 0.5 * boiler.max_actuation / 0.90 * DT / 3.6e6
    assert_allclose(book["energy_kwh"][:, 1], kwh, rtol=1e-12)
    assert_allclose(book["energy"][:, 1], -GAS_PRICE * kwh, rtol=1e-12)
    assert_allclose(book["emissions_g"][:, 1], GAS_G_PER_KWH * kwh, rtol=1e-9)
    assert_allclose(book["emissions"][:, 1], -0.001 * GAS_G_PER_KWH * kwh, rtol=1e-9)


def test_a_heat_pump_draws_electricity_at_its_cop():
    model = model_with("heat_pump")
    pump = model.actuators["heat_pump"]
    book = book_of(model, (0.0, 100.0, 0.0, 0.0))
    kwh = pump.max_actuation / 3.5 * DT / 3.6e6
    assert_allclose(book["energy_kwh"][:, 1], kwh, rtol=1e-12)
    assert_allclose(book["energy"][:, 1], -0.2 * kwh, rtol=1e-12)  # the electricity price


def test_bought_co2_is_priced_per_kg_and_never_counted_as_electricity():
    model = model_with("electric")
    supply = model.actuators["pure_co2"]
    u = (0.0, 0.0, 0.0, 40.0)
    book = book_of(model, u)
    kg = 0.4 * supply.max_actuation * DT / 3600.0
    assert_allclose(book["energy_kwh"][:, 3], kg, rtol=1e-12)
    assert_allclose(book["energy"][:, 3], -0.10 * kg, rtol=1e-12)
    assert np.all(book["emissions_g"][:, 3] == 0.0)
    times = pd.date_range("2024-10-11", periods=N + 1, freq=f"{DT:g}s", tz="UTC")
    frame = trajectory_frame(model, times, np.tile(model.x0(), (N + 1, 1)),
                             np.vstack([np.tile(u, (N, 1)), np.full((1, 4), np.nan)]))
    k = compute_kpis(model, frame, DT, 0.2, 300.0)
    assert_allclose(k["physical"]["bought_pure_co2_kg"], N * kg, rtol=1e-12)
    assert "energy_pure_co2_kwh" not in k["physical"]
    assert k["physical"]["energy_total_kwh"] == 0.0  # nothing else ran
    assert_allclose(k["physical"]["co2_injected_kg"], N * kg, rtol=1e-12)
    assert k["meta"]["loads"]["pure_co2"] == {"carrier": "pure_co2", "unit": "kg"}


def test_a_boiler_needs_the_gas_price_and_a_paper_model_does_not_carry_it():
    paper = Ledger(GreenhouseModel())
    assert paper.stage_params.names == ("price", "carbon_intensity")
    market = Ledger(model_with("boiler"))
    assert "gas_price" in market.stage_params.names
    with pytest.raises(ParameterError, match="gas_price"):
        market.price_trajectory(np.tile(GreenhouseModel().x0(), (3, 1)), np.zeros((2, 4)),
                                np.zeros(2), np.zeros(2))


def test_the_rule_heats_with_whichever_heat_source_is_installed():
    cold = GreenhouseModel().x0()
    cold[:7] = 273.15 + 5.0
    fc = Forecast(GreenhouseModel.example_disturbance(t_out=0.0).reshape(1, -1),
                  np.array([0.1]), np.array([200.0]))
    for heat in ("electric", "boiler", "heat_pump"):
        u = RuleBasedController(model_with(heat)).decide(0, cold, fc).u
        assert u[1] > 90.0, heat


def test_a_market_scenario_takes_the_presets_values_and_records_them():
    s = Scenario.of(economics="market")
    m = PRESETS["market"]
    assert (s.economics.lettuce_price, s.economics.social_cost_co2) == (
        m.lettuce_price, m.social_cost_co2)
    flat = s.to_dict()
    assert flat["economics"] == "market"
    # the market preset is the default, and every scenario.json names its preset
    assert Scenario() == s and Scenario.of(economics="paper").to_dict()["economics"] == "paper"
    assert "heat_source" not in Scenario().to_dict()
    assert s.limits.co2_dosing_stop and not Scenario.of(economics="paper").limits.co2_dosing_stop
    assert Scenario.from_dict(flat) == s
    # a value of the scenario's own beats the preset's
    own = Scenario.of(economics="market", lettuce_price=0.002)
    assert own.economics.lettuce_price == 0.002


def test_the_presets_set_the_humidity_and_cold_limits_growers_set():
    from ghmpc.control.base import Limits
    from ghmpc.control.presets import LIMIT_FIELDS

    paper, market = PRESETS["paper"], PRESETS["market"]
    # the default limits are the market preset's; the paper's are reproduce's
    assert all(getattr(market, f) == getattr(Limits(), f) for f in LIMIT_FIELDS)
    assert Limits.of_preset("paper") == Scenario.of(economics="paper").limits
    limits = Scenario.of(economics="market").limits
    assert {f: getattr(limits, f) for f in LIMIT_FIELDS} == {
        f: getattr(market, f) for f in LIMIT_FIELDS}
    # venting from a lower RH, and humidity and cold priced well above the paper's
    assert market.rh_max < paper.rh_max
    assert market.price_rh_high >= 10 * paper.price_rh_high
    assert market.price_air_low >= 5 * paper.price_air_low
    assert Scenario.of(economics="market", rh_max=92.0).limits.rh_max == 92.0
    flat = Scenario.of(economics="market").to_dict()
    assert Scenario.from_dict(flat).limits == limits


def test_a_market_scenario_installs_the_boiler_unless_it_names_another_heat_source():
    from ghmpc.scenario.build import build_model

    assert build_model(Scenario.of(economics="market")).input_names == (
        "fan", "boiler", "humidifier", "pure_co2")
    assert build_model(Scenario.of(economics="market", heat_source="heat_pump")).input_names[1] \
        == "heat_pump"
    assert build_model(Scenario.of(economics="paper")).input_names == (
        "fan", "heater", "humidifier", "co2")
    assert build_model(Scenario()).input_names[1] == "boiler"


@pytest.mark.parametrize("key, value", [("economics", "cheap"), ("heat_source", "wood")])
def test_an_unknown_preset_or_heat_source_is_refused_by_name(key, value):
    with pytest.raises(ParameterError, match=key):
        Scenario.from_dict({key: value})


def test_the_report_line_states_the_social_cost_rate_and_its_source():
    note = social_cost_note("market", PRESETS["market"].social_cost_co2)
    assert note.startswith("990 EUR/t")
    assert "Umweltbundesamt" in note or "UBA" in note
    assert "set in the scenario" in social_cost_note("market", 0.0002)
    assert social_cost_note("paper", 0.001).startswith("1,000 EUR/t")


def test_a_market_report_states_the_price_of_bought_co2(tmp_path):
    """The report's prices line gives the price per kg of what a run buys at a constant price
    (the gas price, a signal, is under its data sources); a paper run buys nothing such."""
    from typer.testing import CliRunner

    from ghmpc.cli import app
    from ghmpc.control.ledger import CARRIERS

    runner = CliRunner()
    for economics, says in (("market", True), ("paper", False)):
        out = tmp_path / economics
        res = runner.invoke(app, ["run", "--controller", "rule", "--days", "0.02", "--dt", "300",
                                  "--economics", economics, "--out", str(out), "-q"])
        assert res.exit_code == 0, res.output
        line = next(ln for ln in (out / "report.md").read_text().splitlines()
                    if ln.startswith("* prices"))
        price = f"bought pure CO2 {CARRIERS['pure_co2'].price:.2f} EUR/kg"
        assert (price in line) is says, line
        assert ("OCAP" in line) is says, line


def test_the_nmpc_may_not_dose_above_co2_max_with_the_dosing_stop():
    from ghmpc.control.base import Limits
    from ghmpc.control.nmpc.problem import co2_dosing_allowed, economic_ocp
    from ghmpc.control.nmpc.settings import MPCSettings
    from ghmpc.model.parameters import PhysicalConstants

    model = model_with("boiler")
    limits = Limits(co2_dosing_stop=True)
    x = model.x0()
    k = PhysicalConstants()

    def allowed(ppm: float) -> float:
        # ppm -> kg m-3 at the air temperature, the ideal gas (docs/model.md, "Auxiliary quantities")
        x[model.state_index.c_co2] = ppm * 1e-6 * k.m_co2 * k.p_atm / (k.r_gas * x[model.state_index.t_air])
        return float(co2_dosing_allowed(model, x, limits)[0])

    assert allowed(limits.co2_max - 50.0) > 0.99
    assert allowed(limits.co2_max + 30.0) < 0.05
    assert allowed(limits.co2_max + 200.0) < 1e-8
    # one row per dosing actuator and stage, only with the stop
    settings = MPCSettings(horizon=2, dt=DT)
    bounds = model.input_bounds
    with_stop = economic_ocp(model, settings, Economics(), limits, *bounds)
    without = economic_ocp(model, settings, Economics(), Limits(co2_dosing_stop=False), *bounds)
    no_vent = economic_ocp(model, settings, Economics(), Limits(co2_vent_max=100.0), *bounds)
    # the CO2 stop and the vent stop; the vent stop only below 100 %
    assert with_stop.ng_stage == without.ng_stage + 2 == no_vent.ng_stage + 1


def test_dosing_is_cut_back_as_the_fan_vents_beyond_co2_vent_max():
    """Full below the threshold, 1 % at full ventilation, linear between (bar the smoothed
    corner), and concave in the fan, so the (fan, dosing) set it allows is convex."""
    import casadi as ca

    from ghmpc.control.base import Limits
    from ghmpc.control.nmpc.problem import co2_dosing_allowed

    model = model_with("boiler")
    limits = Limits()
    assert limits.co2_dosing_stop and limits.co2_vent_max == PRESETS["market"].co2_vent_max == 30
    fan = model.input_names.index("fan")
    u = ca.SX.sym("u", model.n_u)
    _, vent = co2_dosing_allowed(model, np.asarray(model.x0(), float), limits, u)
    f = ca.Function("f", [u], [vent, ca.hessian(vent, u)[0]])

    def at(pct: float) -> tuple[float, float]:
        v = np.zeros(model.n_u)
        v[fan] = pct
        value, hess = f(v)
        return float(value), float(hess[fan, fan])

    assert at(0.0)[0] > 0.999 and at(20.0)[0] > 0.99
    assert at(100.0)[0] == pytest.approx(0.01, abs=1e-6)
    assert at(65.0)[0] == pytest.approx(1 - 0.99 * 0.35 / 0.7, abs=1e-3)  # on the line
    assert all(at(p)[1] <= 0.0 for p in (0.0, 25.0, 30.0, 35.0, 60.0, 100.0))  # concave
    # without the dosing stop, or at 100 %, no vent bound
    assert len(co2_dosing_allowed(model, model.x0(), Limits(co2_vent_max=100.0), u)) == 1


def test_the_dosing_stop_has_a_finite_derivative_far_above_the_limit():
    """An SQP or IPOPT iterate can sit thousands of ppm above the limit: the stop's derivative
    must stay a number there (as 1/(1 + e^z) it was inf/inf = NaN and the step fell back)."""
    import casadi as ca

    from ghmpc.control.base import Limits
    from ghmpc.control.nmpc.problem import co2_dosing_allowed

    model = model_with("boiler")
    from ghmpc.model.model import N_X

    x = ca.SX.sym("x", N_X)
    (stop,) = co2_dosing_allowed(model, x, Limits(co2_dosing_stop=True))
    f = ca.Function("f", [x], [stop, ca.jacobian(stop, x)])
    x0 = np.asarray(model.x0(), dtype=float).ravel()
    for scale in (0.5, 1.0, 10.0, 100.0):  # 200 to 40,000 ppm
        xs = x0.copy()
        xs[model.state_index.c_co2] *= scale
        value, jac = (np.asarray(v, dtype=float) for v in f(xs))
        assert np.all(np.isfinite(value)) and np.all(np.isfinite(jac)), scale
        assert 0.0 <= value.item() <= 1.0


def test_the_gas_price_source_gives_its_cited_constant_hourly_in_utc():
    from ghmpc.data import sources
    from ghmpc.data.location import Location

    site = Location(latitude=52.0, longitude=4.4, name="Bleiswijk", timezone="Europe/Amsterdam")
    frame, meta = sources.get("gas_price", site, "2024-10-11T00:00Z", "2024-10-12T00:00Z")
    assert list(frame.columns) == ["gas_price"]
    assert str(frame.index.tz) == "UTC" and len(frame) == 25
    assert (frame["gas_price"] == 0.040).all()
    assert "TTF" in meta.source
