"""KPIs against hand-computed figures on tiny hand-made trajectory tables."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from ghmpc.control.base import Economics, Limits
from ghmpc.control.kpi import EUR_ROWS, compute_kpis
from ghmpc.control.report import kpi_table, league_table, to_markdown
from ghmpc.errors import ParameterError
from ghmpc.model.climate import saturation_vapour_density
from ghmpc.model.parameters import PhysicalConstants
from ghmpc.sim.simulator import trajectory_frame

# The reference's greenhouse 25 × 10 × 4 m, V = 1500 m³ (docs/model.md, "Actuators", checkpoint H), written out
# independently of the code
V = 1500.0
A_C = 0.75 * 25 * 10  # cultivated area [m²] = 187.5
ETA = 0.8
MAX_POWER = {  # electric power at 100 % [W]: p_unit · a_max / η
    "fan": 5.0 * (V * 10 / 3600) / ETA,
    "heater": 1.0 * (1.2 * 25 * (V * 10 / 3600) * 1003.2) / ETA,
    "humidifier": 50.0 * (V * 6.9 / 1000) / ETA,
    "co2": 4400.0 * (0.009 * V) / ETA,
}
ACTS = ("fan", "heater", "humidifier", "co2")


@pytest.fixture(scope="module")
def model(faithful_model):
    """The reference's geometry, so that the actuator figures of docs/model.md apply."""
    return faithful_model


def frame_of(inputs, *, t_air=None, co2=None, rh=None, sdw=(1.5, 3.0), nsdw=(3.5, 7.0),
             extra=None) -> pd.DataFrame:
    """A trajectory table of n + 1 rows for n rows of inputs; biomass linear from start to end."""
    u = np.atleast_2d(np.asarray(inputs, dtype=float))
    n = u.shape[0]
    rows = n + 1
    df = pd.DataFrame({"time": pd.date_range("2024-10-11", periods=rows, freq="h", tz="UTC")})
    df["t_air"] = 20.0 if t_air is None else t_air
    df["co2_ppm"] = 600.0 if co2 is None else co2
    df["rh"] = 70.0 if rh is None else rh
    # the state columns behind the readable ones (the inverse of trajectory_frame's outputs)
    k = PhysicalConstants()
    t_k = df["t_air"].to_numpy(float) + 273.15
    for name in ("t_cover", "t_veg", "t_medium", "t_tray", "t_floor", "t_soil"):
        df[name] = df["t_air"]
    csat = np.array([float(saturation_vapour_density(t)) for t in t_k])
    df["vapour_density"] = df["rh"].to_numpy(float) / 100.0 * csat
    df["co2_density"] = df["co2_ppm"].to_numpy(float) / 1e6 * k.m_co2 * k.p_atm / (k.r_gas * t_k)
    df["x_sdw"] = np.linspace(*sdw, rows)
    df["x_nsdw"] = np.linspace(*nsdw, rows)
    for j, a in enumerate(ACTS):
        df[f"u_{a}"] = np.append(u[:, j], np.nan)
    for name, values in (extra or {}).items():
        df[name] = values
    return df


def test_default_powers_match_spec(model):
    # docs/model.md, "Actuators", at 100 %: 26.0417 W, 156 750 W, 646.875 W, 74 250 W
    assert_allclose([MAX_POWER[a] for a in ACTS], [26.0417, 156750.0, 646.875, 74250.0], rtol=1e-5)
    assert_allclose(np.array(model.actuators.unit_powers_over_eff) * 100,
                    [MAX_POWER[a] for a in ACTS], rtol=1e-9)


def test_heater_one_hour_full(model):
    k = compute_kpis(model, frame_of([[0, 100, 0, 0]]), 3600.0, [0.1], [200.0],
                     Economics.of_preset("paper"), Limits.of_preset("paper"))
    assert_allclose(k["eur"]["energy_heater"], -0.1 * MAX_POWER["heater"] / 1000, rtol=1e-12)
    # 156.75 kWh × 200 g/kWh × 0.001 EUR/g
    assert_allclose(k["eur"]["co2_heater"], -MAX_POWER["heater"] / 1000 * 200 * 0.001, rtol=1e-12)
    assert_allclose(k["physical"]["energy_heater_kwh"], 156.75, rtol=1e-12)
    assert_allclose(k["physical"]["emissions_heater_kg"], 156.75 * 0.2, rtol=1e-12)
    for a in ("fan", "humidifier", "co2", "solver"):
        assert k["eur"][f"energy_{a}"] == 0.0 and k["eur"][f"co2_{a}"] == 0.0


def test_spec_costs_per_300s_step(model):
    # docs/model.md, "Actuators": EUR per 300 s step at 100 % and 0.0612 EUR/kWh, and gCO2 per step at 200 g/kWh
    k = compute_kpis(model, frame_of([[100, 100, 100, 100]]), 300.0, 0.0612, 200.0,
                     Economics.of_preset("paper"), Limits.of_preset("paper"))
    assert_allclose([-k["eur"][f"energy_{a}"] for a in ACTS],
                    [1.32813e-4, 0.799425, 3.29906e-3, 0.378675], rtol=1e-5)
    assert_allclose([1000 * k["physical"][f"emissions_{a}_kg"] for a in ACTS],
                    [0.434028, 2612.5, 10.7813, 1237.5], rtol=1e-5)
    assert_allclose([-k["eur"][f"co2_{a}"] for a in ACTS],
                    [4.34028e-4, 2.6125, 1.07813e-2, 1.2375], rtol=1e-5)


def test_varying_inputs_prices_and_intensities(model):
    u = np.array([[10, 0, 50, 0], [0, 30, 0, 100], [100, 60, 20, 10]], dtype=float)
    price = np.array([0.05, 0.20, -0.01])
    intensity = np.array([100.0, 300.0, 50.0])
    dt = 600.0
    econ = Economics(social_cost_co2=0.002)
    k = compute_kpis(model, frame_of(u), dt, price, intensity, econ, Limits.of_preset("paper"))
    for j, a in enumerate(ACTS):
        kwh = [u[i, j] / 100 * MAX_POWER[a] * dt / 3600 / 1000 for i in range(3)]
        cost = -sum(p * e for p, e in zip(price, kwh, strict=True))
        co2 = -0.002 * sum(c * e for c, e in zip(intensity, kwh, strict=True))
        assert_allclose(k["eur"][f"energy_{a}"], cost, rtol=1e-12)
        assert_allclose(k["eur"][f"co2_{a}"], co2, rtol=1e-12)
        assert_allclose(k["physical"][f"energy_{a}_kwh"], sum(kwh), rtol=1e-12)
    assert_allclose(k["physical"]["energy_total_kwh"],
                    sum(k["physical"][f"energy_{a}_kwh"] for a in ACTS), rtol=1e-12)
    # CO2 injected: 110 % · 10 min of 13.5 kg/h
    assert_allclose(k["physical"]["co2_injected_kg"], 1.1 * 13.5 * dt / 3600, rtol=1e-12)


def test_inputs_are_clipped_like_the_actuators(model):
    k = compute_kpis(model, frame_of([[0, 150, -20, 0]]), 3600.0, 0.1, 200.0)
    assert_allclose(k["eur"]["energy_heater"], -0.1 * MAX_POWER["heater"] / 1000, rtol=1e-12)
    assert k["eur"]["energy_humidifier"] == 0.0


def test_lettuce_and_seedlings(model):
    # biomass 1.5 + 3.5 = 5 g/m² dry at the start, 3 + 7 = 10 at the end; dry ratio 0.1
    f = frame_of([[0, 0, 0, 0]] * 4)
    k = compute_kpis(model, f, 3600.0, 0.1, 200.0, Economics.of_preset("paper"), Limits.of_preset("paper"))
    assert_allclose(k["eur"]["lettuce_revenue"], 0.0054 * 100.0 * A_C, rtol=1e-12)  # 101.25
    assert_allclose(k["eur"]["seedlings"], -0.0054 * 50.0 * A_C, rtol=1e-12)
    assert_allclose(k["physical"]["fresh_weight_start_g_m2"], 50.0, rtol=1e-12)
    assert_allclose(k["physical"]["fresh_weight_end_g_m2"], 100.0, rtol=1e-12)
    assert_allclose(k["physical"]["yield_increase_pct"], 100.0, rtol=1e-12)
    assert_allclose(k["physical"]["harvest_kg"], 100.0 * A_C / 1000, rtol=1e-12)
    # seedlings bought before a spin-up that grew them
    k2 = compute_kpis(model, f, 3600.0, 0.1, 200.0, Economics.of_preset("paper"),
                      seed_dry_weight=[0.6, 1.4])
    assert_allclose(k2["eur"]["seedlings"], -0.0054 * 20.0 * A_C, rtol=1e-12)
    assert_allclose(k2["physical"]["yield_increase_pct"], 400.0, rtol=1e-12)


def test_solver_rows(model):
    f = frame_of([[0, 0, 0, 0]] * 2)
    k = compute_kpis(model, f, 120.0, 0.1, 200.0, Economics.of_preset("paper"), Limits.of_preset("paper"))
    assert k["eur"]["energy_solver"] == 0.0 and k["eur"]["co2_solver"] == 0.0
    assert k["physical"]["energy_solver_kwh"] == 0.0
    # 1 s + 2 s of CPU at 15 W: 45 J = 1.25e-5 kWh
    k = compute_kpis(model, f, 120.0, [0.1, 0.3], [200.0, 400.0], Economics.of_preset("paper"), Limits.of_preset("paper"),
                     solver_cpu_s=[1.0, 2.0])
    assert_allclose(k["physical"]["energy_solver_kwh"], 45.0 / 3.6e6, rtol=1e-12)
    assert_allclose(k["eur"]["energy_solver"], -(0.1 * 15 + 0.3 * 30) / 3.6e6, rtol=1e-12)
    assert_allclose(k["eur"]["co2_solver"], -0.001 * (200 * 15 + 400 * 30) / 3.6e6, rtol=1e-12)
    assert_allclose(k["solver"]["cpu_s_total"], 3.0)
    k = compute_kpis(model, f, 120.0, 0.1, 200.0, Economics(cpu_power=30.0),
                     solver_cpu_s=[1.0, 2.0])
    assert_allclose(k["physical"]["energy_solver_kwh"], 90.0 / 3.6e6, rtol=1e-12)


def test_total_is_sum_of_rows_and_signs(model):
    rng = np.random.default_rng(3)
    u = rng.uniform(0, 100, size=(12, 4))
    k = compute_kpis(model, frame_of(u), 300.0, rng.uniform(0.01, 0.3, 12),
                     rng.uniform(50, 500, 12), Economics.of_preset("paper"), Limits.of_preset("paper"),
                     solver_cpu_s=rng.uniform(0, 1, 12))
    eur = k["eur"]
    assert set(eur) == {*EUR_ROWS, "total"}
    assert_allclose(eur["total"], sum(eur[r] for r in EUR_ROWS), rtol=1e-12)
    assert k["total"] == eur["total"]
    assert eur["lettuce_revenue"] > 0 and eur["seedlings"] < 0
    for r in EUR_ROWS:
        if r.startswith(("energy_", "co2_")):
            assert eur[r] < 0, r
    json.dumps(k)  # the kpis.json contract: plain numbers


def test_limit_hours(model):
    # 6 intervals of 10 min; row 0 (the initial state) does not count
    t_air = [5.0, 20.0, 8.0, 9.0, 31.0, 20.0, 20.0]
    co2 = [2000.0, 600.0, 1300.0, 1300.0, 1300.0, 600.0, 1200.0]
    rh = [95.0, 70.0, 70.0, 92.0, 70.0, 70.0, 90.0]
    f = frame_of([[0, 0, 0, 0]] * 6, t_air=t_air, co2=co2, rh=rh)
    k = compute_kpis(model, f, 600.0, 0.1, 200.0, Economics.of_preset("paper"), Limits.of_preset("paper"))
    h = k["limits_hours"]
    assert_allclose(h["t_air_below_min"], 2 / 6)
    assert_allclose(h["t_air_above_max"], 1 / 6)
    assert_allclose(h["co2_above_max"], 3 / 6)  # 1200 is not above 1200
    assert_allclose(h["rh_above_max"], 1 / 6)
    k = compute_kpis(model, f, 600.0, 0.1, 200.0,
                     limits=Limits(t_air_min=20.5, co2_max=2500.0))
    assert_allclose(k["limits_hours"]["t_air_below_min"], 5 / 6)
    assert k["limits_hours"]["co2_above_max"] == 0.0
    assert k["physical"]["t_air_max_c"] == 31.0 and k["physical"]["co2_max_ppm"] == 1300.0


def test_degree_hours_and_limit_cost(model):
    """Degree-hours above/below each limit and their cost at the documented prices; the same
    state at the end of each interval stands for it; net = total + limit cost."""
    t_air = [5.0, 20.0, 8.0, 9.0, 31.0, 20.0, 20.0]
    co2 = [2000.0, 600.0, 1300.0, 1300.0, 1300.0, 600.0, 1200.0]
    rh = [95.0, 70.0, 70.0, 92.0, 70.0, 70.0, 90.0]
    f = frame_of([[0, 0, 0, 0]] * 6, t_air=t_air, co2=co2, rh=rh)
    lim = Limits.of_preset("paper")  # 0.5, 2.0, 0.2 and 0.05 EUR, 10-30 °C, 1200 ppm, 90 %
    k = compute_kpis(model, f, 600.0, 0.1, 200.0, Economics.of_preset("paper"), lim)
    dh = k["degree_hours"]
    h = 600.0 / 3600.0
    assert_allclose(dh["air_low"], (2.0 + 1.0) * h, rtol=1e-9)  # 8 and 9 °C under 10 °C
    assert_allclose(dh["air_high"], 1.0 * h, rtol=1e-9)
    assert_allclose(dh["co2_high"], 3 * 100.0 * h, rtol=1e-6)
    assert_allclose(dh["rh_high"], 2.0 * h, rtol=1e-6)
    expected = -(0.5 * 3.0 * h + 2.0 * 1.0 * h + 0.2 * 3.0 * h + 0.05 * 2.0 * h)
    assert_allclose(k["limit_cost"], expected, rtol=1e-6)
    assert k["limit_cost"] < 0
    assert_allclose(k["net"], k["total"] + k["limit_cost"], rtol=1e-12)
    assert set(k["limit_cost_eur"]) == {"air_low", "air_high", "co2_high", "rh_high"}
    free = compute_kpis(model, f, 600.0, 0.1, 200.0, Economics.of_preset("paper"),
                        replace(lim, price_air_low=0, price_air_high=0, price_co2_high=0,
                                price_rh_high=0))
    assert free["limit_cost"] == 0.0 and free["degree_hours"] == dh


def test_solver_statistics_from_columns(model):
    extra = {
        "solve_time_s": [0.1, 0.2, 0.3, 0.4, np.nan],
        "iterations": [10, 20, 30, 40, np.nan],
        "converged": [True, True, False, True, None],
        "fallback": [False, False, True, False, None],
        "solver_status": ["Solve_Succeeded", "Solve_Succeeded", "Maximum_Iterations_Exceeded",
                          "Solve_Succeeded", None],
    }
    f = frame_of([[0, 0, 0, 0]] * 4, extra=extra)
    s = compute_kpis(model, f, 300.0, 0.1, 200.0)["solver"]
    assert s["steps"] == 4
    assert_allclose(s["solve_time_median_s"], 0.25)
    assert_allclose(s["solve_time_p95_s"], 0.385)  # linear interpolation between 0.3 and 0.4
    assert_allclose(s["solve_time_max_s"], 0.4)
    assert_allclose(s["iterations_mean"], 25.0)
    assert_allclose(s["converged_share"], 0.75)
    assert s["fallbacks"] == 1
    assert s["suboptimal_applied"] == 0  # the unconverged step was a fallback
    assert s["status_counts"] == {"Solve_Succeeded": 3, "Maximum_Iterations_Exceeded": 1}
    # a step applied without converging and without a fallback (an iterate at the cap)
    extra["fallback"] = [False, False, False, False, None]
    s = compute_kpis(model, frame_of([[0, 0, 0, 0]] * 4, extra=extra), 300.0, 0.1, 200.0)["solver"]
    assert s["suboptimal_applied"] == 1 and s["fallbacks"] == 0
    # without the columns only the step count and CPU total
    s = compute_kpis(model, frame_of([[0, 0, 0, 0]]), 300.0, 0.1, 200.0)["solver"]
    assert s == {"steps": 1, "cpu_s_total": 0.0}


def test_works_on_a_simulator_trajectory_frame(model):
    x0 = model.x0(50.0)
    states = np.tile(x0, (4, 1))
    inputs = np.array([[0, 100, 0, 0]] * 3, dtype=float)
    times = pd.date_range("2024-10-11", periods=4, freq="5min", tz="UTC")
    f = trajectory_frame(model, times, states, inputs, with_fluxes=False)
    k = compute_kpis(model, f, 300.0, 0.0612, 200.0, Economics.of_preset("paper"), Limits.of_preset("paper"))
    assert_allclose(k["eur"]["energy_heater"], -3 * 0.799425, rtol=1e-5)
    assert_allclose(k["eur"]["lettuce_revenue"], -k["eur"]["seedlings"], rtol=1e-12)


def test_bad_inputs_are_rejected(model):
    f = frame_of([[0, 0, 0, 0]] * 3)
    with pytest.raises(ParameterError, match="price"):
        compute_kpis(model, f, 300.0, [0.1, 0.1], 200.0)
    with pytest.raises(ParameterError, match="solver_cpu_s"):
        compute_kpis(model, f, 300.0, 0.1, 200.0, solver_cpu_s=[1.0])
    g = f.copy()
    g.loc[1, "u_heater"] = np.nan
    with pytest.raises(ParameterError, match="row 1"):
        compute_kpis(model, g, 300.0, 0.1, 200.0)
    with pytest.raises(ParameterError, match="frame columns"):
        compute_kpis(model, f.drop(columns="rh"), 300.0, 0.1, 200.0)
    with pytest.raises(ParameterError, match="dt"):
        compute_kpis(model, f, 0.0, 0.1, 200.0)


# ---------------------------------------------------------------------- tables
@pytest.fixture()
def two_runs(model):
    f0 = frame_of([[0, 0, 0, 0]] * 2)
    f1 = frame_of([[10, 50, 0, 100]] * 2, sdw=(1.5, 6.0), nsdw=(3.5, 14.0))
    return {
        "No control": compute_kpis(model, f0, 3600.0, 0.1, 200.0),
        "Rule": compute_kpis(model, f1, 3600.0, 0.1, 200.0, solver_cpu_s=[0.01, 0.01]),
    }


def test_kpi_table_rows(two_runs):
    t = kpi_table(two_runs["Rule"])
    assert list(t.index) == [
        "Crop value at end (lettuce)", "Energy (Fan)", "Energy (Heater)", "Energy (Humidifier)",
        "Energy (CO2 gen.)", "Energy (Solver)", "CO2 (Fan)", "CO2 (Heater)", "CO2 (Humidifier)",
        "CO2 (CO2 gen.)", "CO2 (Solver)", "Seedlings (crop value at start)",
        "Total (money, CO2 rows included)", "Money without the CO2 rows", "Limit cost",
        "Net (total + limit cost)",
    ]
    assert list(t.columns) == ["EUR"]
    total = t.loc["Total (money, CO2 rows included)", "EUR"]
    assert_allclose(total, t["EUR"].iloc[:12].sum(), rtol=1e-12)
    co2 = t.loc[[i for i in t.index if i.startswith("CO2 (")], "EUR"].sum()
    assert_allclose(t.loc["Money without the CO2 rows", "EUR"], total - co2, rtol=1e-12)
    assert_allclose(t.loc["Net (total + limit cost)", "EUR"],
                    total + t.loc["Limit cost", "EUR"], rtol=1e-12)
    assert_allclose(t.loc["Energy (Heater)", "EUR"], -2 * 0.5 * 0.1 * MAX_POWER["heater"] / 1000)


def test_league_table_and_markdown(two_runs):
    lt = league_table(two_runs)
    assert list(lt.columns) == ["No control", "Rule"] and len(lt) == 16
    assert lt.loc["Energy (Heater)", "No control"] == 0.0
    lp = league_table(two_runs, physical=True)
    assert len(lp) == 16 + 12 and "Energy [kWh]" in lp.index and "Air below limit [K·h]" in lp.index
    md = to_markdown(lt)
    lines = md.strip().splitlines()
    assert len(lines) == 2 + 16
    assert lines[0].startswith("| KPI") and "No control" in lines[0] and "Rule" in lines[0]
    assert set(lines[1].replace("|", "").replace(" ", "")) <= {"-", ":"}
    assert lines[1].rstrip(" |").endswith(":")  # numbers right-aligned
    assert len({len(line) for line in lines}) == 1  # columns aligned
    solver_line = next(line for line in lines if line.startswith("| Energy (Solver)"))
    assert "-" in solver_line.split("|")[3]  # a tiny cost is not rounded to 0.00
    assert "0.00 " not in solver_line.split("|")[3]
    assert "| 2.50" in to_markdown(pd.DataFrame({"a": [2.5]}), floatfmt=".2f")
