"""The clairvoyant bound (ghmpc.control.bound, ``ghmpc bound``): it is a bound on every
controller of the same short scenario, the plant realises what its plan promised, its command
writes the run's files and bound.json, and the league scales each controller by it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.control import bound, registry
from ghmpc.control.bound import MAX_INTERVALS
from ghmpc.control.report import SHARE_LABEL, bound_shares
from ghmpc.errors import ParameterError
from ghmpc.scenario.run import run_scenario
from ghmpc.scenario.settings import RunSettings

runner = CliRunner()
#: Six daylight hours at 300 s (72 intervals), the MPC at N = 12: a short league.
COMMON = dict(days=0.25, dt=300.0, horizon=12, offline=True, start="2024-10-11T06:00:00Z")
#: How close the plant's realised net is to the plan's [EUR]: the plan's dynamics are the
#: Radau collocation at 300 s, the plant's CVODES.
PLAYBACK_TOL_EUR = 1e-3
SHORT = ["--days", "0.05", "--dt", "300", "--offline"]


#: The league's controllers besides the bound, by league name: the day-ahead NMPC too.
CONTROLLERS = ("none", "rule", "nempc", "nempc-day")


@pytest.fixture(scope="module")
def league():
    names = registry.league_names()  # a league column: a controller and its settings
    runs = {c: run_scenario(RunSettings(controller=names[c][0], **COMMON, **names[c][1]))
            for c in CONTROLLERS}
    return {**runs, "bound": run_scenario(RunSettings(controller="bound", **COMMON))}


#: Windows of 1.5 h kept and 1.5 h beyond (18 intervals of 300 s each, the default's
#: ratio): the six hours in three windows, the last one to the end, no polish (the default).
WINDOWS = {"WINDOW_S": 5400.0, "OVERLAP_S": 5400.0}


@pytest.fixture(scope="module")
def windowed():
    """The bound of the league's six hours solved window by window."""
    with pytest.MonkeyPatch.context() as mp:
        for name, value in WINDOWS.items():
            mp.setattr(bound, name, value)
        return run_scenario(RunSettings(controller="bound", **COMMON))


def test_no_controller_earns_more_than_the_bound(league):
    nets = {c: r.kpis["net"] for c, r in league.items()}
    assert "(up to 24.0 h," in league["nempc-day"].kpis["meta"]["mpc_horizon"]
    for c in CONTROLLERS:
        assert nets["bound"] >= nets[c], nets
    # the solve improved on its first guess, the economic MPC's closed loop a day ahead (the
    # bound's series reaches past the period as far as its guide looks)
    solved = league["bound"].result.stats["bound"]
    assert solved["guide_horizon"] == "12 x 300 s + 23 x 3600 s (up to 24.0 h, the coarse " \
        "intervals fixed in time)", solved["guide_horizon"]
    assert solved["planned_net_eur"] >= solved["guess_planned_net_eur"], solved


def test_the_guide_looks_a_day_ahead_where_the_grid_allows():
    """The bound's guide looks a day ahead (or as far as the run's MPC, if further), hourly
    after the fine intervals; with a dt that an hour is no whole number of, only the fine
    intervals."""
    from ghmpc.control.bound import GUIDE_HOURS, guide_grid, guide_hours

    assert guide_hours(0.0) == GUIDE_HOURS == 24.0 and guide_hours(48.0) == 48.0
    day = guide_grid(120.0, 30)
    assert day.grid_at(0) == (1,) * 30 + (30,) * 23 and day.span_steps == 720
    assert guide_grid(120.0, 30, 48.0).span_steps == 1440
    assert guide_grid(420.0, 12).grid_at(0) == (1,) * 12  # 3600 s is not a whole multiple
    assert guide_grid(120.0, 30, 0.0).grid_at(0) == (1,) * 30


def test_the_plant_realises_the_plan(league):
    """The played-back trajectory's net is the OCP's objective: the plan's dynamics are the
    plant's discretised, its objective the ledger's (no terminal value, no penalties)."""
    run = league["bound"]
    solved = run.result.stats["bound"]
    assert solved["converged"], solved["solver_status"]
    assert solved["planned_net_eur"] == pytest.approx(-solved["objective_eur"], abs=1e-9)
    # the seedlings are the spun-up crop (the crop does not grow in the spin-up)
    seed = run.kpis["physical"]["dry_weight_start_g_m2"]
    first = run.result.frame.iloc[0]
    assert first["x_sdw"] + first["x_nsdw"] == pytest.approx(seed, rel=1e-12)
    assert abs(run.kpis["net"] - solved["planned_net_eur"]) <= PLAYBACK_TOL_EUR
    # interval by interval too: the plan's terms of each step against the realised ledger
    plan = run.result.frame["plan_profit_eur"].to_numpy()[:-1]
    assert np.isfinite(plan).all()
    assert plan.sum() == pytest.approx(solved["planned_net_eur"], abs=1e-9)


def test_the_windowed_bound_is_a_bound_the_plant_realises(league, windowed):
    """A period longer than a window is solved window by window and stitched: its
    played-back plan still earns more than every controller, at least its first guess as
    planned, and the plant realises what it planned."""
    solved = windowed.result.stats["bound"]
    win = solved["windows"]
    assert win["windows"] == 3 and (win["keep_intervals"], win["overlap_intervals"]) == (18, 18)
    assert (win["polish_iterations"], win["polish_status"]) == (0, "none")
    assert win["windows_iterations"] == solved["iterations"] > 0
    assert win["stitched_violation"] <= bound.PLAN_FEASIBLE_TOL
    assert solved["plan"] in ("stitched", "guide")
    assert solved["planned_net_eur"] >= max(solved["guess_planned_net_eur"],
                                            win["stitched_planned_net_eur"]) - 1e-9
    net = windowed.kpis["net"]
    for c in CONTROLLERS:
        assert net >= league[c].kpis["net"], (c, net, league[c].kpis["net"])
    assert abs(net - solved["planned_net_eur"]) <= PLAYBACK_TOL_EUR
    plan = windowed.result.frame["plan_profit_eur"].to_numpy()[:-1]
    assert plan.sum() == pytest.approx(solved["planned_net_eur"], abs=1e-9)


def test_a_polish_never_ends_below_the_stitched_plan():
    """Asked for, one warm-started whole-period solve polishes the stitched windows: the plan
    played back is at least the stitched one as planned, and its iterations are counted."""
    from ghmpc.control.bound import solve_bound
    from ghmpc.scenario.build import prepare_scenario

    s = RunSettings(days=0.05, dt=300.0, offline=True)
    inputs = prepare_scenario(s)
    sol = solve_bound(inputs.model, s.economics, s.limits, s.dt, inputs.x0, inputs.series,
                      s.n_steps, window=(4, 2), polish=50)
    win = sol.windows
    assert win["windows"] == 3 and 0 < win["polish_iterations"] <= 50
    assert win["polish_status"] != "none"
    assert sol.iterations == win["windows_iterations"] + win["polish_iterations"]
    assert sol.plan in ("solved", "best_iterate", "stitched")
    assert sol.planned_net >= win["stitched_planned_net_eur"] - 1e-9
    with pytest.raises(ParameterError, match="polish"):
        solve_bound(inputs.model, s.economics, s.limits, s.dt, inputs.x0, inputs.series,
                    s.n_steps, window=(4, 2), polish=-1)


def test_a_solve_cut_short_is_never_below_its_guide(caplog):
    """Windows cut to one IPOPT iteration each: the plan played back is the best feasible
    one, at least the guide's own (its closed loop's inputs and states), and the solve's
    status is the least converged window's. The run's series, loaded for its own MPC, is too
    short for a day-ahead guide: the guide plans its fine intervals and says so."""
    from ghmpc.control.bound import guide_inputs, solve_bound
    from ghmpc.scenario.build import prepare_scenario

    s = RunSettings(days=0.05, dt=300.0, offline=True)
    inputs = prepare_scenario(s)
    n = s.n_steps
    with caplog.at_level("INFO", logger="ghmpc.control.bound"):
        u, states, _, grid = guide_inputs(inputs.model, s.economics, s.limits, s.dt,
                                          inputs.x0, inputs.series, n, 6)
    assert grid == "6 x 300 s (0.5 h)"
    assert "guide plans 6 x 300 s (0.5 h), not 24 h ahead (the weather ends sooner)" in caplog.text
    sol = solve_bound(inputs.model, s.economics, s.limits, s.dt, inputs.x0, inputs.series, n,
                      guess_inputs=u, guess_states=states, window=(4, 2),
                      ipopt={"max_iter": 1})
    assert sol.windows["windows"] == 3 and sol.status == "Maximum_Iterations_Exceeded"
    assert sol.windows["polish_status"] == "none"
    assert sol.planned_net >= sol.guess_net - 1e-9
    if sol.plan == "guide":
        np.testing.assert_allclose(sol.u, u, atol=1e-9)


def test_a_signal_stops_the_windows(monkeypatch):
    """A stop requested during a window's solve ends it at IPOPT's next iteration and no
    further window is solved."""
    from ghmpc import interrupt
    from ghmpc.control.bound import solve_bound
    from ghmpc.scenario.build import prepare_scenario

    s = RunSettings(days=0.05, dt=300.0, offline=True)
    inputs = prepare_scenario(s)
    monkeypatch.setattr(interrupt, "requested", lambda: 2)
    sol = solve_bound(inputs.model, s.economics, s.limits, s.dt, inputs.x0, inputs.series,
                      s.n_steps, window=(4, 2))
    assert sol.status == "User_Requested_Stop" and sol.windows["windows"] == 1
    assert sol.iterations <= 1


def test_the_bound_is_not_charged_its_solve(league):
    run = league["bound"]
    assert run.kpis["eur"]["energy_solver"] == 0.0
    assert run.result.stats["bound"]["solve_cpu_s"] > 0
    assert league["nempc"].kpis["eur"]["energy_solver"] < 0


def test_the_league_share_of_the_bound_gain(league):
    runs = {c: r.kpis for c, r in league.items()}
    shares = bound_shares(runs)
    assert shares is not None
    assert shares["none"] == 0.0 and shares["bound"] == 1.0
    gain = runs["bound"]["net"] - runs["none"]["net"]
    assert shares["nempc"] == pytest.approx((runs["nempc"]["net"] - runs["none"]["net"]) / gain)
    assert bound_shares({c: runs[c] for c in ("none", "nempc")}) is None
    # a bound that gains nothing leaves the share undefined
    flat = {**runs, "bound": {**runs["bound"], "net": runs["none"]["net"]}}
    assert all(math.isnan(v) for v in bound_shares(flat).values())


def test_ghmpc_bound_writes_its_files(tmp_path):
    out = tmp_path / "bound"
    res = runner.invoke(app, ["bound", *SHORT, "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("trajectory.parquet", "kpis.json", "scenario.json", "report.md",
                 "trajectory.png", "bound.json"):
        assert (out / name).is_file(), name
    record = json.loads((out / "bound.json").read_text())
    kpis = json.loads((out / "kpis.json").read_text())
    assert record["net_eur"] == kpis["net"]
    assert record["control_grid"]["intervals"] == round(0.05 * 86400 / 300)
    assert record["control_grid"]["dt_s"] == 300.0
    for key in ("solver_status", "iterations", "solve_wall_s", "solve_cpu_s", "peak_rss_mb"):
        assert key in record["solver"], key
    assert "how_it_is_a_bound" in record and "solver_energy" in record
    assert json.loads((out / "scenario.json").read_text())["controller"] == "bound"
    assert "## Clairvoyant bound" in (out / "report.md").read_text()
    # a finished run is kept unless --overwrite, as for ghmpc run
    again = runner.invoke(app, ["bound", *SHORT, "--out", str(out)])
    assert again.exit_code == 2 and "--overwrite" in again.output
    # --resume rebuilds the results from the checkpoint, which holds the plan: no new solve
    resumed = runner.invoke(app, ["bound", *SHORT, "--out", str(out), "--resume"])
    assert resumed.exit_code == 0, resumed.output
    assert json.loads((out / "bound.json").read_text()) == record


def test_a_signal_stops_the_solve_at_the_next_iteration(monkeypatch):
    """A stop requested during the whole-period solve ends IPOPT at its next iteration (the
    closed loop then stops the run, ghmpc.interrupt), not when the solve is done."""
    from ghmpc import interrupt
    from ghmpc.control.bound import solve_bound
    from ghmpc.scenario.build import prepare_scenario

    s = RunSettings(days=0.05, dt=300.0, offline=True)
    inputs = prepare_scenario(s)
    monkeypatch.setattr(interrupt, "requested", lambda: 2)
    sol = solve_bound(inputs.model, s.economics, s.limits, s.dt, inputs.x0, inputs.series,
                      s.n_steps)
    assert sol.status == "User_Requested_Stop" and sol.iterations <= 1


def test_the_league_runs_the_bound_once(tmp_path):
    out = tmp_path / "league"
    res = runner.invoke(app, ["league", "--controllers", "none,bound", "--forecast",
                              "perfect,persistence", *SHORT, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "bound" / "bound.json").is_file()
    assert not (out / "bound-persistence").exists()
    assert SHARE_LABEL in (out / "league.md").read_text()


@pytest.mark.parametrize("args, word", [
    (["--days", str(MAX_INTERVALS * 120 / 86400 + 1), "--dt", "120"], "intervals"),
    (["--days", "0.05", "--controller", "nempc"], "--controller"),
    (["--days", "0.05", "--forecast", "noisy"], "--forecast"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, word):
    res = runner.invoke(app, ["bound", *args, "--offline", "--out", str(tmp_path / "b")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and word in lines[0], res.output
    assert not (tmp_path / "b").exists()


def test_a_league_with_a_bound_too_long_is_refused(tmp_path):
    res = runner.invoke(app, ["league", "--controllers", "none,bound", "--days",
                              str(MAX_INTERVALS * 120 / 86400 + 1), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "intervals" in res.output, res.output


def test_a_guess_that_is_not_finite_starts_from_every_actuator_off(caplog):
    """A guide's trajectory through states where the model is not finite (a long open-loop
    roll-out can reach them) is not IPOPT's start: the solve starts from every actuator off."""
    from ghmpc.control.bound import solve_bound
    from ghmpc.scenario.build import prepare_scenario

    s = RunSettings(days=0.05, dt=300.0, offline=True)
    inputs = prepare_scenario(s)
    n = s.n_steps
    states = np.repeat(inputs.x0[None, :], n + 1, axis=0)
    states[n // 2] = np.nan
    with caplog.at_level("WARNING", logger="ghmpc.control.bound"):
        sol = solve_bound(inputs.model, s.economics, s.limits, s.dt, inputs.x0, inputs.series,
                          n, guess_inputs=np.zeros((n, inputs.model.n_u)), guess_states=states)
    assert "not finite" in caplog.text
    assert sol.converged and np.isfinite(sol.guess_net)
