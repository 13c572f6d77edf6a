"""`ghmpc simulate` writes the contracted files on the offline default."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.sim.simulator import TRAJECTORY_COLUMNS

runner = CliRunner()


@pytest.fixture(scope="module")
def one_day(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    res = runner.invoke(app, ["simulate", "--days", "1", "--dt", "120", "--inputs", "50,50,50,50",
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_files_and_columns(one_day):
    frame = pd.read_csv(one_day / "trajectory.csv")
    assert list(frame.columns[: len(TRAJECTORY_COLUMNS)]) == list(TRAJECTORY_COLUMNS)
    assert len(frame) == 721  # 720 steps of 120 s plus the initial state
    assert (one_day / "trajectory.png").stat().st_size > 10_000
    summary = json.loads((one_day / "summary.json").read_text())
    assert summary["settings"]["steps"] == 720
    assert "offline default" in summary["data_sources"]["weather"]["kind"]
    assert summary["timing_s"]["wall"] > 0


def test_trajectory_is_physical(one_day):
    f = pd.read_csv(one_day / "trajectory.csv")
    assert f["t_air"].between(-10, 70).all()
    assert f["rh"].between(0, 100.5).all()
    assert (f["co2_ppm"] > 300).all()
    # the crop grows: total dry weight at the end exceeds the seedlings'
    assert f["x_sdw"].iloc[-1] + f["x_nsdw"].iloc[-1] > f["x_sdw"].iloc[0] + f["x_nsdw"].iloc[0]
    assert f["u_boiler"].iloc[:-1].eq(50).all()  # the default preset's heat source
    assert pd.to_datetime(f["time"]).is_monotonic_increasing


def test_weather_file_roundtrip_and_bad_file(tmp_path):
    from ghmpc.data.offline import default_weather
    from ghmpc.data.weather import write_weather_csv

    w = default_weather("2024-10-11", "2024-10-12")
    good = tmp_path / "w.csv"
    write_weather_csv(w, good)
    res = runner.invoke(app, ["simulate", "--days", "0.25", "--weather", str(good),
                              "--latitude", "36.1", "--longitude", "-79.95", "--start", "2024-10-11",
                              "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    bad = tmp_path / "bad.csv"
    frame = w.copy()
    frame["wind_speed"] = frame["wind_speed"] * 3.6 + 30  # km/h-looking
    write_weather_csv(frame, bad)
    res = runner.invoke(app, ["simulate", "--days", "0.25", "--weather", str(bad),
                              "--out", str(tmp_path / "o2")])
    assert res.exit_code == 2
    assert "km/h" in res.output
    missing = tmp_path / "missing.csv"
    write_weather_csv(w.drop(columns=["dni"]), missing)
    res = runner.invoke(app, ["simulate", "--weather", str(missing), "--out", str(tmp_path / "o3")])
    assert res.exit_code == 2
    assert "dni" in res.output


def test_bad_options(tmp_path):
    res = runner.invoke(app, ["simulate", "--inputs", "50,50,50", "--out", str(tmp_path)])
    assert res.exit_code != 0
    res = runner.invoke(app, ["simulate", "--length", "-3", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "length" in res.output
    res = runner.invoke(app, ["simulate", "--shape", "dome", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "shape" in res.output


def test_faithful_variant_runs(tmp_path):
    res = runner.invoke(app, ["simulate", "--days", "0.1", "--variant", "faithful",
                              "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["settings"]["model"]["variant"] == "faithful"
    assert s["data_sources"]["disturbances"]["wind_unit_fed"].startswith("km/h")
