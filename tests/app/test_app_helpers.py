"""The app's pure helpers: layers, run storage, explanations, background jobs, figures,
lessons, CLI."""

from __future__ import annotations

import io
import json
import math
import os
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest

from ghmpc.app import charts, explain, jobs, layers, lessons, store
from ghmpc.app import cli as app_cli
from ghmpc.control.base import Limits
from ghmpc.errors import ParameterError, SolverError, WeatherDataError
from ghmpc.model.actuators import size_actuators
from ghmpc.scenario.build import build_model
from ghmpc.scenario.settings import RunSettings

from ..waiting import HUNG_S
from .conftest import unusual_settings


# ---------------------------------------------------------------------------- layers
def test_geometry_and_surfaces_table():
    geo = layers.build_geometry("gable", 25, 10, 4, 30, 90)
    table = layers.surfaces_table(geo)
    assert list(table["faces"]) == ["E", "W", "S", "N", "S", "N"]
    assert table["area [m²]"].sum() == pytest.approx(geo.cover_area)
    d = layers.derived_quantities(geo)
    assert d["floor area [m²]"] == 250.0
    assert d["cover / floor [-]"] == pytest.approx(geo.cover_area / 250.0)
    with pytest.raises(ParameterError, match="length"):
        layers.build_geometry("gable", -1, 10, 4, 30, 90)
    assert layers.build_geometry("gable", 25, 10, 4, 30, 90, "faithful").faithful


@pytest.mark.parametrize(("az", "label"), [(0, "N"), (11, "N"), (12, "NNE"), (90, "E"),
                                           (180, "S"), (270, "W"), (359, "N"), (225, "SW")])
def test_compass_label(az, label):
    assert layers.compass_label(az) == label


def test_actuator_choice_and_table():
    geo = layers.build_geometry("flat", 20, 10, 4, 0, 90)
    auto = size_actuators(geo)
    choice = layers.ActuatorChoice(enabled=(True, False, True, True),
                                   scale_pct=(200.0, 100.0, 50.0, 100.0))
    assert not choice.is_default and layers.ActuatorChoice().is_default
    chosen = choice.apply(auto)
    assert chosen.fan.max_actuation == pytest.approx(2 * auto.fan.max_actuation)
    assert chosen.heater.max_actuation == 0
    assert chosen.humidifier.max_actuation == pytest.approx(0.5 * auto.humidifier.max_actuation)
    table = layers.actuator_table(auto, choice, mean_price=0.2, mean_carbon_intensity=300.0,
                                  social_cost_co2=0.001)
    fan = table.iloc[0]
    kw = chosen.fan.max_power / 1000
    assert fan["power at 100 % [kW]"] == pytest.approx(kw)
    assert fan["cost at 100 % [EUR/h]"] == pytest.approx(kw * 0.2)
    assert fan["emissions at 100 % [kg CO2e/h]"] == pytest.approx(kw * 0.3)
    assert fan["social cost at 100 % [EUR/h]"] == pytest.approx(kw * 300 * 0.001)
    total = table.iloc[-1]
    assert total["actuator"] == "Total"
    assert total["power at 100 % [kW]"] == pytest.approx(table.iloc[:4]["power at 100 % [kW]"].sum())
    with pytest.raises(ParameterError, match="fan scale"):
        layers.ActuatorChoice(scale_pct=(250.0, 100.0, 100.0, 100.0))


def test_app_model_equals_runner_model_when_unchanged():
    s = RunSettings(shape="lean_to", length=30, width=8, wall_height=3, roof_tilt=20)
    ours = layers.build_app_model(s, layers.ActuatorChoice())
    theirs = build_model(s)
    assert ours.geometry == theirs.geometry
    assert ours.actuators == theirs.actuators
    changed = layers.build_app_model(s, layers.ActuatorChoice(enabled=(True, True, True, False)))
    assert changed.actuators[theirs.input_names[3]].max_actuation == 0
    assert changed.actuators.fan == theirs.actuators.fan


def test_make_settings_checks():
    assert layers.make_settings(days=2.0).days == 2.0
    with pytest.raises(ParameterError, match="days"):
        layers.make_settings(days=16.0)
    with pytest.raises(ParameterError, match="t_air_min"):
        layers.make_settings(t_air_min=31.0, t_air_max=30.0)
    with pytest.raises(ParameterError, match="social_cost_co2"):
        layers.make_settings(social_cost_co2=-1.0)
    with pytest.raises(ParameterError, match="solver"):
        layers.make_settings(solver="sqp")


def test_location_preview_offline():
    s = RunSettings(days=0.5, dt=300, offline=True)
    model = build_model(s)
    prev = layers.location_preview(s, model)
    assert len(prev.times) == len(prev.price) == len(prev.carbon_intensity)
    assert list(prev.direct.columns) == [srf.name for srf in model.geometry.surfaces]
    assert (prev.direct.to_numpy() >= 0).all() and (prev.diffuse.to_numpy() >= 0).all()
    assert prev.sources["weather"].kind == "offline default"
    assert prev.sources["price"].kind == "offline default"
    note = layers.offline_site_note(prev.weather, s)
    assert note and "Greensboro" in note
    text = layers.describe_source(prev.sources["price"])
    assert "offline default" in text and "offline mode requested" in text


def test_the_preview_cache_leaves_out_only_settings_the_preview_does_not_use():
    """Layer 2's preview is cached by the settings less the control layer's
    (``main.PREVIEW_IGNORES``): a change of every one of those keeps the key, and the preview
    made from the changed settings is the same."""
    from ghmpc.app import main

    base = dict(days=0.25, dt=600, offline=True, economics="market")  # a gas price too
    a = RunSettings(**base)
    now = a.to_dict()
    changed: dict[str, object] = dict(
        controller="rule", horizon=now["horizon"] + 5, solver="ipopt",
        transcription="multiple_shooting", jit=True, forecast="noisy", forecast_seed=3,
        seed_weight=now["seed_weight"] + 20.0, t_air_min=now["t_air_min"] + 1.0,
        t_air_max=now["t_air_max"] - 1.0, rh_max=now["rh_max"] - 2.0,
        co2_max=now["co2_max"] - 100.0, co2_vent_max=a.co2_vent_max + 10.0,
        **{k: not getattr(a, k) for k in ("co2_cost", "limit_cost", "co2_dosing_stop")},
        **{k: now[k] * 1.5 for k in ("lettuce_price", "social_cost_co2", "price_air_low",
                                     "price_air_high", "price_co2_high", "price_rh_high")})
    day_ahead = {"horizon_hours": 24.0}  # with collocation only: changed on its own
    assert set(changed) | set(day_ahead) == set(main.PREVIEW_IGNORES)
    b = RunSettings(**base, **changed)
    assert all(now.get(k) != b.to_dict().get(k) for k in changed)
    assert main.preview_key(a) == main.preview_key(b) == \
        main.preview_key(RunSettings(**base, **day_ahead))
    one, other = (layers.location_preview(s, layers.build_app_model(s, layers.ActuatorChoice()))
                  for s in (a, b))
    pd.testing.assert_frame_equal(one.weather.weather, other.weather.weather)
    pd.testing.assert_frame_equal(one.direct, other.direct)
    pd.testing.assert_frame_equal(one.diffuse, other.diffuse)
    np.testing.assert_array_equal(one.price, other.price)
    np.testing.assert_array_equal(one.carbon_intensity, other.carbon_intensity)
    assert one.signals.keys() == other.signals.keys()
    for name in one.signals:
        np.testing.assert_array_equal(one.signals[name], other.signals[name])
    # what the preview does use changes the key
    assert main.preview_key(RunSettings(**{**base, "length": 30.0})) != main.preview_key(a)


def test_location_preview_of_the_bleiswijk_weather(tmp_path):
    s = RunSettings(days=0.5, dt=300, offline=True, weather_dataset="bleiswijk")
    prev = layers.location_preview(s, build_model(s))
    assert prev.weather.location.name == "Bleiswijk, NL"
    assert prev.times[0] == pd.Timestamp("2009-10-20", tz="UTC")  # the default start moved
    note = layers.offline_site_note(prev.weather, s)
    assert note and "window's first day" in note
    values, _, _ = layers.scenario_widgets(s, tmp_path)
    assert values["weather_dataset"] == "bleiswijk" and values["loc_mode"] == "Offline default site"
    inside = RunSettings(days=0.5, dt=300, offline=True, start="2009-12-01T00:00:00Z")
    prev = layers.location_preview(inside, build_model(inside))
    assert "measured weather of Bleiswijk" in layers.offline_site_note(prev.weather, inside)


def test_save_upload_private_and_checked(tmp_path):
    from ghmpc.data.offline import default_weather

    frame = default_weather("2024-10-11", "2024-10-12")
    data = frame.to_csv(date_format="%Y-%m-%dT%H:%M:%SZ", index_label="time").encode()
    path = layers.save_upload(data)
    assert path.name == "weather.csv" and path.parent.name.startswith("ghmpc-app-")
    assert (path.parent.stat().st_mode & 0o077) == 0  # a private folder
    with pytest.raises(WeatherDataError, match="at most 20 MB"):
        layers.save_upload(b"x" * (layers.MAX_UPLOAD_BYTES + 1), tmp_path)
    with pytest.raises(WeatherDataError, match="empty"):
        layers.save_upload(b"", tmp_path)
    with pytest.raises(WeatherDataError):
        layers.save_upload(b"time,temp_air\n2024-01-01T00:00Z,500\n", tmp_path)


def test_upload_errors_name_the_users_file(tmp_path):
    """Not the server's temporary weather.csv (issue 14, item 13)."""
    bad = (b"time,temp_air\n2024-01-01T00:00Z,5\n", b"temp_air\n5\n", b"\xff\xfe\x00garbage",
           b"time,temp_air,relative_humidity,wind_speed,ghi,dni,dhi\nyesterday,1,2,3,4,5,6\n")
    for data in bad:
        with pytest.raises(WeatherDataError) as info:
            layers.save_upload(data, tmp_path, name="my site 2023.csv")
        message = str(info.value)
        assert "'my site 2023.csv'" in message, message
        assert str(tmp_path) not in message and "weather.csv" not in message, message
    assert not (tmp_path / "weather.csv").exists()  # a rejected file is not kept
    with pytest.raises(WeatherDataError, match="'x.csv' is empty"):
        layers.save_upload(b"", tmp_path, name="x.csv")


def test_changed_actuators_run_into_a_folder_and_back(tmp_path):
    """A run is written where ``ghmpc run --out`` writes it and read back unchanged."""
    s = RunSettings(controller="rule", days=0.05, dt=300, offline=True)
    choice = layers.ActuatorChoice(enabled=(True, False, True, True))
    phases = []
    rec = store.run_into(tmp_path, "#3 my run", 3, s, choice, phase=phases.append)
    # run_scenario's phases in order (no compile for the rule-based controller)
    assert phases == ["starting", *(layers.PHASE_TEXT[name] for name in
                                    ("weather", "spin-up", "build", "run", "write"))]
    frame = rec.frame
    assert len(frame) == s.n_steps + 1
    heat = rec.model.input_names[1]  # the default preset's heat source
    assert rec.model.actuators[heat].max_actuation == 0
    assert rec.kpis["physical"][f"energy_{heat}_kwh"] == 0
    assert rec.choice == choice and rec.settings.actuator_scale[1] == 0.0
    assert (rec.label, rec.number, rec.site) == ("#3 my run", 3, "Greensboro, NC (TMY3 723170)")
    back = pd.read_csv(io.BytesIO(rec.file("csv")))
    assert len(back) == len(frame) and "t_air" in back
    pq = pd.read_parquet(io.BytesIO(rec.file("parquet")))
    np.testing.assert_allclose(pq["t_air"], frame["t_air"])
    kp = json.loads(rec.file("kpis"))
    assert kp["total"] == pytest.approx(rec.kpis["total"])
    scen = layers.parse_scenario(rec.file("scenario"))
    assert scen.actuator_scale == (1.0, 0.0, 1.0, 1.0) and scen.days == s.days
    again = store.load_run(tmp_path)
    assert again.kpis == rec.kpis and again.choice == choice
    pd.testing.assert_frame_equal(again.frame, frame)


# ---------------------------------------------------------------------------- explain
def _frame(co2, t_air, rh):
    n = len(co2)
    return pd.DataFrame({"time": pd.date_range("2024-10-11", periods=n, freq="300s", tz="UTC"),
                         "co2_ppm": co2, "t_air": t_air, "rh": rh})


def test_soft_limit_steps_and_marginal_cost():
    lim = Limits(co2_max=1200, t_air_min=10, t_air_max=30, rh_max=90, price_air_low=3.0,
                 price_air_high=2.0, price_co2_high=0.4, price_rh_high=0.1)
    fr = _frame([400, 1400, 1200, 800], [20, 9, 31.5, 20], [50, 95, 90, 60])
    steps = explain.soft_limit_steps(fr, lim)
    assert len(steps) == 3  # the state at the end of each interval stands for it
    row = steps.iloc[0]  # co2 +2 units, air 1 K below, RH +5 %RH
    assert row["CO2 above max: state"] == "violated"
    assert row["CO2 above max: excess [100 ppm]"] == pytest.approx(2.0)
    assert row["CO2 above max: marginal cost [EUR/100 ppm/h]"] == pytest.approx(0.4)
    assert row["air below min: marginal cost [EUR/K/h]"] == pytest.approx(3.0)
    assert row["RH above max: excess [%RH]"] == pytest.approx(5.0)
    assert row["RH above max: marginal cost [EUR/%RH/h]"] == pytest.approx(0.1)
    assert row["air above max: state"] == "inactive"
    assert row["air above max: marginal cost [EUR/K/h]"] == 0.0
    at_limit = steps.iloc[1]
    assert at_limit["CO2 above max: state"] == "at limit"
    assert at_limit["CO2 above max: marginal cost [EUR/100 ppm/h]"] == pytest.approx(0.4)
    assert at_limit["air above max: excess [K]"] == pytest.approx(1.5)
    summary = explain.soft_limit_summary(fr, lim, 300.0).set_index("limit")
    h = 300 / 3600
    assert summary.loc["CO2 above max", "degree-hours [unit·h]"] == pytest.approx(h * 2)
    assert summary.loc["CO2 above max", "limit cost [EUR]"] == pytest.approx(-h * 2 * 0.4)
    assert summary.loc["air above max", "limit cost [EUR]"] == pytest.approx(-h * 1.5 * 2.0)
    assert summary.loc["air above max", "hours violated"] == pytest.approx(h)
    assert summary.loc["CO2 above max", "hours at limit"] == pytest.approx(h)
    assert "not* shown" in explain.explanation_text(lim)
    assert "3 EUR per K·h" in explain.explanation_text(lim)
    assert explain.multiplier_columns(fr) == []
    assert explain.shadow_prices(fr, 300.0) is None


def test_no_negative_excess_for_a_limit_never_reached():
    """A limit kept with room to spare has excess 0, not its (negative) distance (item 15)."""
    lim = Limits()
    fr = _frame([400, 500, 450], [20, 21, 19], [60, 70, 65])
    summary = explain.soft_limit_summary(fr, lim, 300.0)
    assert (summary["largest excess [unit]"] == 0).all()
    steps = explain.soft_limit_steps(fr, lim)
    excess = [c for c in steps.columns if "excess" in c]
    assert (steps[excess] == 0).all().all()


def test_shadow_prices_in_the_units_of_the_limit_prices():
    """lam_* [EUR per unit per step] become EUR per K·h, per 100 ppm·h, per %RH·h (item 15)."""
    fr = _frame([400, 1300, 1300], [20, 9, 9], [50, 95, 95])
    dt = 300.0  # 1/12 h
    fr["lam_t_air_min"] = [0.5 / 12, 4e-14, np.nan]  # 0.5 EUR per K·h; round-off; no step
    fr["lam_t_air_max"] = [0.0, 0.0, np.nan]
    fr["lam_co2_max"] = [0.002 / 12, 0.0, np.nan]  # per ppm: 0.2 EUR per 100 ppm·h
    fr["lam_rh_max"] = [0.0, 0.05 / 12, np.nan]
    fr["shadow_t_air"] = [1.0, 2.0, np.nan]
    table = explain.shadow_prices(fr, dt)
    assert list(table.columns) == ["time", "air below min [EUR per K·h]",
                                   "air above max [EUR per K·h]",
                                   "CO2 above max [EUR per 100 ppm·h]",
                                   "RH above max [EUR per %RH·h]"]  # no lam_*, no shadow_*
    assert len(table) == 2  # one row per step
    first, second = table.iloc[0], table.iloc[1]
    assert first["air below min [EUR per K·h]"] == pytest.approx(0.5)
    assert first["CO2 above max [EUR per 100 ppm·h]"] == pytest.approx(0.2)
    assert second["air below min [EUR per K·h]"] == 0.0  # 4e-14 is round-off
    assert second["RH above max [EUR per %RH·h]"] == pytest.approx(0.05)
    text = explain.explanation_text(Limits(), multipliers=True)
    assert "shadow price" in text and "EUR per 100 ppm·h" in text


def test_explanation_uses_the_ledger_prices():
    """The app explains the same limit cost the KPIs charge (one ledger)."""
    from ghmpc.control.kpi import compute_kpis
    from ghmpc.model import GreenhouseModel
    from ghmpc.sim.simulator import trajectory_frame

    model = GreenhouseModel()
    x = np.tile(model.x0(500.0), (4, 1))
    x[:, 1] = 273.15 + np.array([20.0, 8.0, 33.0, 20.0])
    fr = trajectory_frame(model, pd.date_range("2024-10-11", periods=4, freq="300s", tz="UTC"),
                          x, np.zeros((3, 4)))
    lim = Limits()
    summary = explain.soft_limit_summary(fr, lim, 300.0)
    k = compute_kpis(model, fr, 300.0, 0.1, 200.0, limits=lim)
    assert summary["limit cost [EUR]"].sum() == pytest.approx(k["limit_cost"], rel=1e-9)
    assert k["limit_cost"] < 0


# ---------------------------------------------------------------------------- jobs
def _stepper(n, delay=0.01, fail_at=None):
    def target(progress, phase):
        phase("warming up")
        for k in range(n):
            time.sleep(delay)
            if fail_at is not None and k == fail_at:
                raise SolverError("no convergence (test)")
            progress(k + 1, n)
        return "result"
    return target


def test_job_done_with_progress_and_time():
    job = jobs.Job("a", _stepper(5)).start()
    assert job.join(HUNG_S)
    snap = job.snapshot()
    assert (snap.status, snap.done, snap.total, snap.fraction) == (jobs.DONE, 5, 5, 1.0)
    assert snap.remaining_s == 0.0 and snap.elapsed_s > 0
    assert job.result == "result"


def test_job_cancel_stops_after_the_current_step():
    started = threading.Event()

    def target(progress, phase):
        for k in range(10_000):
            time.sleep(0.002)
            started.set()
            progress(k + 1, 10_000)

    job = jobs.Job("c", target).start()
    assert started.wait(HUNG_S)
    job.cancel()
    assert job.join(HUNG_S)
    snap = job.snapshot()
    assert snap.status == jobs.CANCELLED and snap.done < 10_000
    assert "cancelled by the user" in snap.error and job.result is None


def test_job_failures_are_kept_not_raised():
    job = jobs.Job("f", _stepper(5, fail_at=2)).start()
    assert job.join(HUNG_S)
    snap = job.snapshot()
    assert snap.status == jobs.FAILED and snap.error == "no convergence (test)"

    def broken(progress, phase):
        raise ZeroDivisionError("boom")

    job = jobs.Job("g", broken).start()
    assert job.join(HUNG_S)
    snap = job.snapshot()
    assert snap.status == jobs.FAILED and "ZeroDivisionError: boom" in snap.error
    assert "Traceback" in snap.details


def test_cancel_shows_at_once_without_an_estimate():
    """Right after Cancel the snapshot says so, with no remaining time (item 14)."""
    job = jobs.Job("r", _stepper(1))
    job.status, job.started, job.phase = jobs.RUNNING, time.monotonic() - 10, "running"
    job.first_step, job.done, job.total = time.monotonic() - 4, 5, 9
    assert job.snapshot().remaining_s is not None and not job.snapshot().cancelling
    job.cancel()
    snap = job.snapshot()
    assert snap.cancelling and snap.remaining_s is None
    assert snap.phase.startswith("cancelling") and snap.status == jobs.RUNNING


def test_phases_set_the_job_phase_without_tracing():
    seen = []

    def target(progress, phase):
        seen.append(job.snapshot().phase)  # "starting"
        phase("phase A")
        seen.append(job.snapshot().phase)
        phase("phase B")
        seen.append(job.snapshot().phase)
        traced.append(sys.gettrace() is not previous)
        progress(1, 2)
        seen.append(job.snapshot().phase)
        progress(2, 2)
        seen.append(job.snapshot().phase)
        return "ok"

    previous = sys.gettrace()
    traced = []
    job = jobs.Job("m", target)
    job.start()
    assert job.join(HUNG_S) and job.result == "ok"
    assert seen == ["starting", "phase A", "phase B", "running", jobs.AFTER_STEPS]
    assert traced == [False]  # the worker thread runs untraced
    assert job.snapshot().phase == jobs.DONE
    assert sys.gettrace() is previous


def test_every_phase_of_a_run_has_its_text():
    from ghmpc.scenario.build import RUN_PHASES

    assert set(layers.PHASE_TEXT) == set(RUN_PHASES)


def test_remaining_time_estimate():
    job = jobs.Job("r", _stepper(1))
    job.status, job.started = jobs.RUNNING, time.monotonic() - 10
    job.first_step, job.done, job.total = time.monotonic() - 4, 5, 9
    assert job.snapshot().remaining_s == pytest.approx(4.0, abs=0.1)  # 1 s per step, 4 left


@pytest.mark.parametrize(("s", "text"), [(None, "—"), (5.2, "5 s"), (65, "1 min 05 s"),
                                         (3725, "1 h 02 min")])
def test_format_seconds(s, text):
    assert jobs.format_seconds(s) == text


# ---------------------------------------------------------------------------- charts
@pytest.mark.parametrize("shape", ["gable", "lean_to", "flat", "tunnel"])
def test_house_figure_closed_outline_and_compass(shape):
    geo = layers.build_geometry(shape, 20, 8, 3, 25, 30)
    pts = charts.cross_section(geo)
    area = 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1)
                         in zip(pts, pts[1:] + pts[:1], strict=True)))
    assert area == pytest.approx(geo.cross_section, rel=1e-9)  # the outline is the true section
    fig = charts.house_figure(geo)
    mesh = fig.data[0]
    assert len(mesh.x) == 2 * len(pts)
    assert max(mesh.z) == pytest.approx(geo.ridge_height)
    labels = [t for tr in fig.data if tr.type == "scatter3d" and tr.mode == "text" for t in tr.text]
    assert {"N", "E", "S", "W", "front"} <= set(labels)
    # the front end faces the azimuth: its marker lies in that direction from the centre
    front = next(tr for tr in fig.data if tr.type == "scatter3d" and list(tr.text or []) == ["front"])
    assert math.degrees(math.atan2(front.x[0], front.y[0])) % 360 == pytest.approx(30.0)


def _shoelace(xs, ys):
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for x0, y0, x1, y1
                         in zip(xs, ys, list(xs[1:]) + [xs[0]], list(ys[1:]) + [ys[0]],
                                strict=True)))


@pytest.mark.parametrize("shape", ["gable", "lean_to", "flat", "tunnel"])
@pytest.mark.parametrize("azimuth", [0.0, 30.0, 215.0])
def test_house_plan_figure_true_scale_and_orientation(shape, azimuth):
    geo = layers.build_geometry(shape, 20, 8, 3, 25, azimuth)
    fig = charts.house_plan_figure(geo)
    assert all(tr.type == "scatter" for tr in fig.data)  # flat SVG traces only
    floor = next(tr for tr in fig.data if tr.name == "floor")
    assert _shoelace(floor.x[:-1], floor.y[:-1]) == pytest.approx(geo.floor_area, rel=1e-9)
    section = next(tr for tr in fig.data if tr.name == "cross-section")
    assert _shoelace(section.x[:-1], section.y[:-1]) == pytest.approx(geo.cross_section,
                                                                      rel=1e-9)
    assert max(section.y) == pytest.approx(geo.ridge_height)
    front = next(tr for tr in fig.data if tr.name == "front")
    assert math.degrees(math.atan2(front.x[0], front.y[0])) % 360 == pytest.approx(azimuth % 360)
    labels = {t for tr in fig.data if tr.mode == "text" for t in tr.text}
    assert {"N", "E", "S", "W"} <= labels
    # the north arrow points up the plan, and both views keep true scale
    north = [a for a in fig.layout.annotations if a.arrowcolor == "#c1121f"]
    assert len(north) == 1 and north[0].x == 0.0 and north[0].y > 0
    assert fig.layout.yaxis.scaleanchor == "x" and fig.layout.yaxis2.scaleanchor == "x2"


def test_charts_draw_times_as_utc_datetimes_without_a_zone():
    times = pd.date_range("2024-10-11", periods=3, freq="h", tz="Europe/Amsterdam")
    drawn = charts.plot_times(times)
    assert drawn.dtype.kind == "M"  # an array plotly copies and encodes at once
    assert list(pd.DatetimeIndex(drawn)) == list(times.tz_convert("UTC").tz_localize(None))
    assert list(pd.DatetimeIndex(charts.plot_times(drawn))) == list(pd.DatetimeIndex(drawn))


def test_energy_series_matches_kpis():
    s = RunSettings(controller="rule", days=0.05, dt=300, offline=True)
    run = layers.run_app_scenario(s)
    es = charts.energy_series(run.result.frame, run.model, s.dt)
    energy = [a for a in run.model.input_names if f"energy_{a}_kwh" in run.kpis["physical"]]
    assert len(energy) == 3  # bought CO2 is drawn in kg, not kWh
    for a in energy:
        assert es[f"energy_{a}_kwh"].iloc[-1] == pytest.approx(
            run.kpis["physical"][f"energy_{a}_kwh"], rel=1e-9, abs=1e-12)
        assert es[f"emissions_{a}_kg"].iloc[-1] == pytest.approx(
            run.kpis["physical"][f"emissions_{a}_kg"], rel=1e-9, abs=1e-12)
    for fig in (charts.growth_figure(run.result.frame, run.model),
                charts.climate_figure(run.result.frame, Limits()),
                charts.actuation_figure(run.result.frame, run.model.actuators.specs),
                charts.energy_figure(run.result.frame, run.model, s.dt,
                                     run.kpis["physical"]),
                charts.solver_figure(run.result.frame),
                charts.comparison_figure({"a": run.result.frame}, run.model)):
        assert fig.data
        legend, margin = fig.layout.legend, fig.layout.margin
        if fig.layout.showlegend is not False and legend.orientation == "h":
            # at the foot of the figure, in a margin of its own: not over the x axis's
            # tick labels (the Energy tab's legend covered them, issue 33, item 11)
            assert (legend.yref, legend.y, legend.yanchor) == ("container", 0.0, "bottom")
            assert margin.b >= 80


# ---------------------------------------------------------------------------- lessons, CLI
def test_lessons_exist_and_are_linked():
    for key, title in lessons.LESSONS.items():
        text = lessons.lesson_text(key)
        assert text.startswith("# ") and len(text.split()) > 150, key
        assert title.split(":")[0].lower() in text.splitlines()[0].lower()
    linked = {k for keys in lessons.LAYER_LESSONS.values() for k in keys}
    assert linked == set(lessons.LESSONS)
    with pytest.raises(KeyError):
        lessons.lesson_text("nope")


def test_streamlit_command_defaults_and_forwarding():
    cmd = app_cli.streamlit_command(["--server.port", "8600"])
    assert cmd[1:4] == ["-m", "streamlit", "run"] and cmd[4].endswith("main.py")
    assert cmd[-2:] == ["--server.port", "8600"]
    assert cmd[cmd.index("--server.headless") + 1] == "true"
    cmd = app_cli.streamlit_command(["--server.headless=false"])
    assert cmd.count("--server.headless") == 0 and "--server.headless=false" in cmd


def test_ghmpc_app_command_execs_streamlit(monkeypatch):
    from typer.testing import CliRunner

    from ghmpc.cli import app

    seen = {}

    def fake_exec(path, argv):
        seen["argv"] = argv
        raise SystemExit(0)

    monkeypatch.setattr(app_cli.os, "execv", fake_exec)
    result = CliRunner().invoke(app, ["app", "--server.port", "8612"])
    assert result.exit_code == 0, result.output
    assert seen["argv"][-2:] == ["--server.port", "8612"]
    assert str(app_cli.MAIN_SCRIPT) in seen["argv"]


def test_thin_keeps_ends_and_bounds_rows():
    frame = pd.DataFrame({"time": np.arange(10_001), "y": np.arange(10_001.0)})
    drawn = charts.thin(frame, max_rows=2500)
    assert len(drawn) <= 2502 and drawn["y"].iloc[0] == 0 and drawn["y"].iloc[-1] == 10_000
    assert len(charts.thin(frame.iloc[:100])) == 100  # a short frame is drawn whole


# ---------------------------------------------------------------------------- storage
def test_session_ids_never_name_another_folder(app_data_dir):
    sid = store.new_session_id()
    assert store.is_session_id(sid) and store.session_dir(sid).parent.parent == app_data_dir
    for bad in ("../../etc", "ABCDEF" * 6, "", None, "0" * 31, "0" * 32 + "/x"):
        assert not store.is_session_id(bad)
    with pytest.raises(ParameterError, match="32 hexadecimal digits"):
        store.session_dir("../x")
    with pytest.raises(ParameterError, match="a folder under"):
        store.delete_folder(app_data_dir.parent)


def test_default_data_dir_under_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("GHMPC_APP_DIR")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert store.data_dir() == tmp_path / "ghmpc" / "app"


def test_unfinished_and_broken_runs(app_data_dir):
    sid = store.new_session_id()
    unfinished = store.new_run_dir(sid, 1, "#1 rule")
    (unfinished / "trajectory.parquet").write_bytes(b"partial")
    broken = store.new_run_dir(sid, 2, "#2 rule")
    (broken / store.RUN_FILE).write_text("{not json")
    runs, problems = store.load_runs(sid)
    assert runs == [] and len(problems) == 1 and problems[0].startswith("002-2_rule")
    assert store.next_number(sid) == 3  # numbers are never reused, finished or not
    assert store.load_runs(store.new_session_id()) == ([], [])


def test_old_sessions_are_removed(app_data_dir, monkeypatch):
    old, new, kept = (store.new_session_id() for _ in range(3))
    for sid in (old, new, kept):
        store.new_run_dir(sid, 1, "run")
    past = time.time() - 40 * 86400
    for path in [store.session_dir(old), *store.session_dir(old).rglob("*"),
                 store.session_dir(kept), *store.session_dir(kept).rglob("*")]:
        os.utime(path, (past, past))
    removed = store.remove_old_sessions(keep=kept)
    assert removed == [store.session_dir(old)]
    assert store.session_dir(new).is_dir() and store.session_dir(kept).is_dir()
    monkeypatch.setenv(store.KEEP_DAYS_ENV, "0")
    assert store.keep_days() == 0.0
    monkeypatch.setenv(store.KEEP_DAYS_ENV, "soon")
    assert store.keep_days() == store.DEFAULT_KEEP_DAYS


# ---------------------------------------------------------------------------- scenario files
@pytest.mark.parametrize(("data", "message"), [
    (b"", "'s.json' is empty"),
    (b"{", "'s.json' is not JSON: Expecting property name"),
    (b"\xff\xfe", "'s.json' is not UTF-8"),
    (b"[1, 2]", "'s.json' holds a JSON list"),
    (b'{"dayz": 1}', "did you mean 'days'?"),
    (b'{"days": "two"}', "scenario days = 'two'"),
    (b'{"days": 30}', "days = 30.0 is not allowed"),
    (b'{"t_air_min": 31}', "'s.json': "),
    (b" " * (layers.MAX_SCENARIO_BYTES + 1), "at most 256 kB"),
])
def test_bad_scenario_files_say_why(data, message):
    with pytest.raises(layers.ScenarioFileError) as info:
        layers.parse_scenario(data, "s.json")
    assert message in str(info.value)


def test_scenario_widgets_cover_every_setting(tmp_path):
    s = unusual_settings(place="Valencia", transcription="multiple_shooting")
    values, hidden, notes = layers.scenario_widgets(s, tmp_path)
    assert notes == []
    assert hidden == {"corrections": "stomatal_resistance_vanthoor", "transcription": "multiple_shooting"}
    assert values["loc_mode"] == "Place" and values["place"] == "Valencia"
    assert (values["start_date"].isoformat(), values["start_hour"]) == ("2024-03-02", 6)
    assert values["lettuce_price_eur_kg"] == pytest.approx(6.1)
    assert values["social_cost_eur_t"] == pytest.approx(200.0)
    assert values["act_on_heater"] is False and values["act_scale_fan"] == 150
    assert values["act_scale_co2"] == 50 and values["online"] is False
    assert (values["economics"], values["heat_source"]) == ("market", "heat_pump")
    assert values["co2_dosing_stop"] is True
    outside = tmp_path.parent / "elsewhere.csv"
    values, _, notes = layers.scenario_widgets(RunSettings(weather_file=str(outside),
                                                           latitude=1.0, longitude=2.0), tmp_path)
    assert values["loc_mode"] == "Weather file" and values["weather_path"] is None
    assert "not one uploaded in this session" in notes[0]


def test_actuator_display_has_no_none_or_nan():
    """The Total row leaves the maxima empty (item 17)."""
    geo = layers.build_geometry("gable", 25, 10, 4, 30, 90)
    table = layers.actuator_table(size_actuators(geo), layers.ActuatorChoice(), 0.1, 200.0, 1e-3)
    shown = layers.actuator_display(table)
    cells = shown.to_numpy().ravel().tolist()
    assert all(isinstance(c, str) for c in cells)
    assert not any(c.lower() in ("none", "nan") for c in cells)
    total = shown.iloc[-1]
    assert total["actuator"] == "Total" and total["chosen max"] == ""
    assert total["power at 100 % [kW]"] == layers.number_text(table.iloc[-1]["power at 100 % [kW]"])
    assert layers.number_text(1234.5) == "1,234.50" and layers.number_text(0.00123) == "< 0.01"
    assert layers.number_text(float("nan")) == "" and layers.number_text(-0.0) == "0.00"
