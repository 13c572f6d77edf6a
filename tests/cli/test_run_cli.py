"""`ghmpc run` and `ghmpc league`: contracted files, KPIs, scenario round trip, resume."""

from __future__ import annotations

import json
import re

import pandas as pd
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.sim.simulator import TRAJECTORY_COLUMNS

runner = CliRunner()
SHORT = ["--days", "0.1", "--dt", "300", "--horizon", "6", "--offline"]


@pytest.fixture(scope="module")
def nempc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    res = runner.invoke(app, ["run", "--controller", "nempc", *SHORT, "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_run_writes_contracted_files(nempc_run):
    frame = pd.read_parquet(nempc_run / "trajectory.parquet")
    for col in (*TRAJECTORY_COLUMNS, "solve_time_s", "solver_status", "iterations"):
        assert col in frame.columns, col
    n = round(0.1 * 86400 / 300)
    assert len(frame) == n + 1
    assert frame["solver_status"].iloc[:-1].notna().all()
    kpis = json.loads((nempc_run / "kpis.json").read_text())
    rows = kpis["eur"]
    assert kpis["total"] == pytest.approx(sum(v for k, v in rows.items() if k != "total"), rel=1e-9)
    assert rows["lettuce_revenue"] > 0 and rows["seedlings"] < 0
    assert kpis["solver"]["converged_share"] >= 0.9
    report = (nempc_run / "report.md").read_text()
    assert "Crop value at end" in report and "Data sources" in report
    assert "offline default" in report
    assert (nempc_run / "trajectory.png").exists()


def test_plausibility_recomputes_from_the_trajectory(nempc_run):
    """kpis.json carries the plausibility section, and it recomputes from trajectory.parquet
    and the scenario file alone; report.md shows it."""
    from ghmpc.control.plausibility import ENVELOPES, plausibility
    from ghmpc.scenario.build import build_model
    from ghmpc.scenario.spec import Scenario

    kpis = json.loads((nempc_run / "kpis.json").read_text())
    section = kpis["plausibility"]
    assert list(section["figures"]) == [e.key for e in ENVELOPES]
    s = Scenario.load(nempc_run / "scenario.json")
    frame = pd.read_parquet(nempc_run / "trajectory.parquet")
    again = json.loads(json.dumps(plausibility(build_model(s), frame, s.dt)))
    assert again == section
    figs = section["figures"]
    assert figs["t_air_max_c"]["value"] == pytest.approx(kpis["physical"]["t_air_max_c"])
    assert figs["rh_max"]["value"] == pytest.approx(kpis["physical"]["rh_max_pct"])
    assert figs["co2_dosed_g_m2_day"]["inside"] is None  # 0.1 days: rates per day not judged
    assert figs["rh_max"]["inside"] in (True, False)
    assert section["n_outside"] == len(section["outside"])
    assert "## Plausibility" in (nempc_run / "report.md").read_text()


def test_scenario_file_reproduces_the_run(nempc_run, tmp_path):
    scenario = nempc_run / "scenario.json"
    res = runner.invoke(app, ["run", "--scenario", str(scenario), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    a = pd.read_parquet(nempc_run / "trajectory.parquet")
    b = pd.read_parquet(tmp_path / "trajectory.parquet")
    cols = ["t_air", "co2_ppm", "rh", "x_sdw", *(c for c in a if c.startswith("u_"))]
    pd.testing.assert_frame_equal(a[cols], b[cols])


def test_bad_scenario_file(tmp_path):
    bad = tmp_path / "s.json"
    bad.write_text(json.dumps({"controler": "nempc"}))
    res = runner.invoke(app, ["run", "--scenario", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "controler" in res.output and "controller" in res.output
    bad.write_text(json.dumps({"days": "one"}))
    res = runner.invoke(app, ["run", "--scenario", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "days" in res.output
    bad.write_bytes(b"\xff\xfe{")
    res = runner.invoke(app, ["run", "--scenario", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code != 0


def test_resume_cli_continues(tmp_path):
    args = ["run", "--controller", "rule", *SHORT, "--out", str(tmp_path)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    first = pd.read_parquet(tmp_path / "trajectory.parquet")
    res = runner.invoke(app, [*args, "--resume"])  # finished run: resume is a no-op re-read
    assert res.exit_code == 0, res.output
    again = pd.read_parquet(tmp_path / "trajectory.parquet")
    pd.testing.assert_frame_equal(first[["t_air", "u_boiler"]], again[["t_air", "u_boiler"]])


def test_league_table(tmp_path):
    res = runner.invoke(app, ["league", "--days", "0.05", "--dt", "300", "--horizon", "4",
                              "--controllers", "none,rule", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "league.md").read_text()
    assert "none" in text and "rule" in text and "Total" in text
    assert "Figures outside their plausibility envelope" in text
    assert re.search(r"^\* none: \d+", text, re.M) and re.search(r"^\* rule: \d+", text, re.M)
    assert (tmp_path / "none" / "kpis.json").exists()


def test_faithful_no_control_runs_through_calm_wind(tmp_path):
    """The faithful model's leakage fails at exactly zero wind; the run setting calm_wind_floor
    (0.1 km/h by default for faithful) carries a 2-day run through the calm hours, and the
    report says so."""
    out = tmp_path / "faithful"
    res = runner.invoke(app, ["run", "--variant", "faithful", "--controller", "none", "--days", "2",
                              "--offline", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "net" in res.output
    report = (out / "report.md").read_text()
    assert "calm wind raised to at least 0.1" in report
    assert json.loads((out / "scenario.json").read_text())["calm_wind_floor"] == 0.1
    kpis = json.loads((out / "kpis.json").read_text())
    assert kpis["meta"]["calm_grid_points"] > 0 and kpis["meta"]["n_steps"] == 1440


def test_run_defaults_to_the_fast_path_and_ipopt_stays_the_reference(tmp_path):
    """`ghmpc run` solves with the structured SQP (from the cold guess) and records the solver in
    scenario.json, so that `--scenario` replays it; `--solver ipopt` is the reference path."""
    out = tmp_path / "fast"
    res = runner.invoke(app, ["run", "--controller", "nempc", *SHORT, "--out", str(out)])
    assert res.exit_code == 0, res.output
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["solver"] == "hpipm" and scenario["transcription"] == "collocation"
    frame = pd.read_parquet(out / "trajectory.parquet")
    status = frame["solver_status"].iloc[:-1]
    assert status.iloc[0] == "Solve_Succeeded (SQP start)"
    assert (status == "Solve_Succeeded").sum() >= len(status) // 2  # the SQP's own steps
    kpis = json.loads((out / "kpis.json").read_text())
    assert kpis["solver"]["converged_share"] >= 0.9
    assert kpis["meta"]["mpc_derivatives"].startswith("stage-wise SQP + HPIPM")
    assert "MPC derivatives: stage-wise SQP + HPIPM" in (out / "report.md").read_text()
    ref = tmp_path / "ref"
    res = runner.invoke(app, ["run", "--controller", "nempc", "--solver", "ipopt", *SHORT,
                              "--out", str(ref)])
    assert res.exit_code == 0, res.output
    ref_status = pd.read_parquet(ref / "trajectory.parquet")["solver_status"].iloc[:-1]
    assert not ref_status.str.contains("start").any()
    assert json.loads((ref / "scenario.json").read_text())["solver"] == "ipopt"
