"""Faults: data sources that answer nonsense, a corrupted HTTP cache, solver failures (counted,
reported in the KPIs' solver block), plant failures, a full disk while a run writes its results,
a damaged checkpoint. A run that fails while writing leaves what it wrote before readable, and
``resume`` then completes it with the same numbers as an uninterrupted run.

Already covered in tests/data and not repeated: HTTP 4xx/5xx, timeouts, connection errors and
non-JSON answers through ``get_json`` and ``sources.get_weather``, retries, stale cache, the
corrupted cache moved aside by ``make_session``; forced MPC failure and a NaN forecast for one
``decide`` call (tests/control/test_nempc.py).
"""

from __future__ import annotations

import errno
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import responses
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.errors import DataSourceError, ParameterError, ResultWriteError, SolverError
from ghmpc.scenario.run import run_scenario
from ghmpc.scenario.settings import RunSettings

runner = CliRunner()
PAYLOADS = Path(__file__).parents[1] / "data" / "payloads"
PAST_NOW = pd.Timestamp("2024-11-01T00:00Z")
STATE_INPUT_COLUMNS = ["t_cover", "t_air", "t_veg", "t_medium", "t_tray", "t_floor", "t_soil",
                       "vapour_density", "co2_density", "x_sdw", "x_nsdw", "u_fan", "u_heater", "u_humidifier",
                       "u_co2"]


@pytest.fixture
def mocked():
    """Every request through `requests` is mocked; unmatched ones raise ConnectionError."""
    with responses.RequestsMock(assert_all_requests_are_fired=False) as rsps:
        yield rsps


@pytest.fixture
def session(tmp_path):
    from ghmpc.data.http import make_session

    s = make_session(tmp_path / "http_cache.sqlite", backoff_factor=0)
    yield s
    s.close()


def _historical_forecast() -> dict:
    return json.loads((PAYLOADS / "openmeteo_historical_forecast.json").read_text("utf-8"))


def _spoilt(change):
    def make():
        p = _historical_forecast()
        change(p)
        return p

    return make


def _set_hourly(name, values):
    def change(p):
        p["hourly"][name] = values(p["hourly"][name])

    return change


# ------------------------------------------------------------------ data sources: nonsense JSON
NONSENSE = [
    ("list", lambda: [], "not a JSON object"),
    ("empty object", lambda: {}, "lacks data"),
    ("hourly text", lambda: {"hourly": "x"}, "has no 'time' array"),
    ("bad stamps", lambda: {"hourly": {"time": ["soon"]}}, "time stamps are unreadable"),
    ("short column", _spoilt(_set_hourly("temperature_2m", lambda v: v[:3])), "has 3 values"),
    ("500 °C", _spoilt(_set_hourly("temperature_2m", lambda v: [500.0] * len(v))),
     "fail the weather schema"),
    ("null column", _spoilt(_set_hourly("wind_speed_10m", lambda v: [None] * len(v))),
     "wind"),
]


@pytest.mark.parametrize(("body", "reason"), [pytest.param(c[1], c[2], id=c[0]) for c in NONSENSE])
def test_weather_api_nonsense_falls_back_visibly(session, mocked, body, reason, clock):
    clock(PAST_NOW)
    from ghmpc.data import sources
    from ghmpc.data.location import BRATISLAVA

    mocked.add(responses.GET, re.compile(r"https://.*open-meteo\.com/.*"), json=body())
    frame, meta = sources.get_weather(BRATISLAVA, "2024-10-11", "2024-10-12", session=session)
    assert meta.fallback_used and meta.kind == "offline default"
    assert reason in meta.fallback_reason
    assert frame.index[0] <= pd.Timestamp("2024-10-11T00:00Z")
    assert frame.index[-1] >= pd.Timestamp("2024-10-12T00:00Z")


@pytest.mark.parametrize("body", [[], {"data": "x"}, {"data": [{"from": "yesterday"}]}],
                         ids=["list", "data text", "bad rows"])
def test_carbon_api_nonsense_falls_back_to_the_yearly_table(session, mocked, body):
    from ghmpc.data import sources
    from ghmpc.data.location import Location

    london = Location(51.5, -0.13, 11, "London", "Europe/London", "GB")
    mocked.add(responses.GET, re.compile(r"https://api\.carbonintensity\.org\.uk/.*"), json=body)
    frame, meta = sources.get_carbon_intensity(london, "2024-10-11", "2024-10-12",
                                               session=session)
    assert meta.fallback_used and "UK Carbon Intensity" in meta.fallback_reason
    assert frame["carbon_intensity"].notna().all() and (frame["carbon_intensity"] > 0).all()


def test_geocoding_nonsense_falls_back_but_no_result_is_an_error(session, mocked):
    """A broken answer falls back to the place table; an answer without results means the API
    knows no such place, which is an error (docs/data-sources.md)."""
    from ghmpc.data import sources

    url = re.compile(r"https://geocoding-api\.open-meteo\.com/.*")
    mocked.add(responses.GET, url, json=["not", "an", "object"])
    loc, meta = sources.geocode("Bratislava", session=session)
    assert meta.fallback_used and loc.country == "SK"
    mocked.replace(responses.GET, url, json={"generationtime_ms": 0.1})
    with pytest.raises(DataSourceError, match="no place named 'Atlantis'"):
        sources.geocode("Atlantis", session=session)


def test_corrupted_cache_through_the_default_session(mocked, tmp_path, caplog, clock):
    """The getters' own session (from $GHMPC_CACHE_DIR) survives a cache file that is not a
    database: moved aside, a fresh cache answers, and the next call comes from it."""
    clock(PAST_NOW)
    from ghmpc.data import openmeteo as om
    from ghmpc.data import sources
    from ghmpc.data.location import BRATISLAVA

    cache = tmp_path / "cache" / "http_cache.sqlite"
    cache.parent.mkdir(parents=True)
    cache.write_bytes(b"\x00garbage, not sqlite\x00" * 64)
    mocked.get(om.HISTORICAL_FORECAST_URL, json=_historical_forecast())
    _, m1 = sources.get_weather(BRATISLAVA, "2024-10-11", "2024-10-12")
    _, m2 = sources.get_weather(BRATISLAVA, "2024-10-11", "2024-10-12")
    assert (m1.kind, m2.kind) == ("live", "cache")
    assert "unreadable" in caplog.text
    assert len(list(cache.parent.glob("http_cache.sqlite.corrupt-*"))) == 1
    assert len(mocked.calls) == 1


def test_run_with_every_request_failing_completes_on_fallbacks(mocked, tmp_path):
    """``ghmpc run --place`` online, with the network down: geocoding, weather, carbon and prices
    all fall back, the run completes and every fallback is stated in kpis.json and report.md."""
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", "--controller", "none", "--days", "0.05", "--dt", "300",
                              "--place", "Bratislava", "--start", "2024-10-11", "--out", str(out)])
    assert res.exit_code == 0, (res.output, res.exception)
    assert len(mocked.calls) >= 2  # it did try: geocoding and weather
    kpis = json.loads((out / "kpis.json").read_text())
    src = kpis["sources"]
    for name in ("geocoding", "weather", "carbon_intensity", "price"):
        assert src[name]["fallback_used"] is True, name
        assert src[name]["kind"] == "offline default", name
        assert src[name]["fallback_reason"], name
    assert "cannot connect" in src["weather"]["fallback_reason"]
    report = (out / "report.md").read_text()
    assert report.count("(offline default)") >= 4


# ------------------------------------------------------------------------------ solver failures
DT = 300.0
N = 4


@pytest.fixture(scope="module")
def setup():
    from ghmpc.control.closed_loop import Series
    from ghmpc.model import GreenhouseModel
    from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
    from ghmpc.sim.openloop import initial_state

    model = GreenhouseModel()
    weather = prepare_weather(model, DEFAULT_START, 40, DT, offline=True)
    x0 = initial_state(model, weather, np.zeros(4), DT)
    D = weather.matrix()
    series = Series(weather.times, D, np.full(len(D), 0.0612), np.full(len(D), 200.0))
    return model, series, x0


def _kpis(model, result, series, n):
    from ghmpc.control.kpi import compute_kpis

    return compute_kpis(model, result.frame, DT, series.price[:n], series.carbon_intensity[:n])


@pytest.mark.parametrize("solver", ["hpipm", "ipopt"])
def test_infeasible_start_falls_back_is_counted_and_recovers(setup, solver):
    """A previous input of 250 % under a 1 %/step rate limit: the first NLP is infeasible. The
    fallback holds the input within its bounds, so the next steps are feasible again (for the
    fast path the first step is IPOPT's start, and so is the next one after the fallback)."""
    from ghmpc.control.closed_loop import run_closed_loop
    from ghmpc.control.nmpc.controller import EconomicMPC
    from ghmpc.control.nmpc.settings import MPCSettings

    model, series, x0 = setup
    ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, rate_limit=1.0, solver=solver))
    n = 4
    res = run_closed_loop(model, ctl, series, series, n, x0, DT, u0=np.array([0, 250.0, 0, 0]))
    kp = _kpis(model, res, series, n)["solver"]
    assert kp["fallbacks"] == 1 == res.stats["fallbacks"]
    infeasible = [k for k in kp["status_counts"] if k.startswith("Infeasible_Problem_Detected")]
    assert len(infeasible) == 1 and kp["status_counts"][infeasible[0]] == 1
    assert kp["converged_share"] == pytest.approx(3 / 4)
    assert res.frame["u_heater"].iloc[0] == 100.0  # held, within the bounds
    assert res.frame["converged"].iloc[1:n].all()


def test_nan_in_the_forecast_falls_back_for_every_step_that_sees_it(setup):
    from ghmpc.control.closed_loop import Series, run_closed_loop
    from ghmpc.control.nmpc.controller import EconomicMPC
    from ghmpc.control.nmpc.settings import MPCSettings

    model, series, x0 = setup
    D = series.disturbances.copy()
    D[6, 0] = np.nan  # outdoor temperature of one forecast row
    forecast = Series(series.times, D, series.price, series.carbon_intensity)
    n = 10
    ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT))
    res = run_closed_loop(model, ctl, series, forecast, n, x0, DT)
    fell = res.frame["fallback"].iloc[:n].astype(bool).to_numpy()
    expected = np.array([k <= 6 <= k + N for k in range(n)])
    np.testing.assert_array_equal(fell, expected)
    kp = _kpis(model, res, series, n)["solver"]
    assert kp["fallbacks"] == expected.sum() == res.stats["fallbacks"]
    assert kp["status_counts"]["NaN in forecast or state"] == expected.sum()
    assert np.isfinite(res.frame[STATE_INPUT_COLUMNS].to_numpy()[:n]).all()


def test_solver_crashes_in_a_scenario_run_are_reported(tmp_path, monkeypatch):
    """The solver raising (as IPOPT does on NaN in its functions) on some steps of a full run:
    each is a fallback, and kpis.json and report.md say how many."""
    from ghmpc.control.nmpc.ladder import Outcome, SolveLadder

    real = SolveLadder._solve
    calls = {"n": 0}

    def flaky(self, args, solver=None):
        calls["n"] += 1
        # the fast path: step 0 is IPOPT's start; step 1 the SQP; step 2 the SQP, IPOPT after
        # it and IPOPT's cold retry all fail: one fallback
        if calls["n"] in (3, 4, 5):
            return Outcome(None, "solver error: Error in Function::call for 'nlp_grad_f' [NaN]",
                           0, False)
        return real(self, args, solver)

    monkeypatch.setattr(SolveLadder, "_solve", flaky)
    s = RunSettings(controller="nempc", days=6 * DT / 86400, dt=DT, horizon=N, offline=True)
    run = run_scenario(s, tmp_path)
    kpis = json.loads((tmp_path / "kpis.json").read_text())
    assert kpis["solver"]["fallbacks"] == 1
    assert kpis["solver"]["converged_share"] == pytest.approx(5 / 6)
    assert any("NaN" in k for k in kpis["solver"]["status_counts"])
    assert run.result.stats["retries"] >= 1
    report = (tmp_path / "report.md").read_text()
    assert re.search(r"fallbacks \(shifted previous plan\)\s*\|\s*1\s*\|", report), report


def test_plant_failure_names_the_step_and_keeps_earlier_parts(setup, tmp_path):
    from ghmpc.control.closed_loop import Series, run_closed_loop
    from ghmpc.control.rule import NoControl

    model, series, x0 = setup
    D = series.disturbances.copy()
    D[5, :] = np.nan
    plant = Series(series.times, D, series.price, series.carbon_intensity)
    with pytest.raises(SolverError, match="plant failed at step 5"):
        run_closed_loop(model, NoControl(), plant, series, 8, x0, DT, out_dir=tmp_path,
                        chunk_steps=2)
    parts = sorted((tmp_path / "trajectory.parts").glob("part-*.parquet"))
    assert [p.name for p in parts] == ["part-00000.parquet", "part-00001.parquet"]
    assert pd.concat(map(pd.read_parquet, parts))["step"].tolist() == [0, 1, 2, 3]
    with np.load(tmp_path / "checkpoint.npz") as ck:
        assert int(ck["k"]) == 4


@pytest.mark.parametrize("dt", [900.0, 3600.0])
def test_long_sampling_times_spin_up_finite(dt):
    """The climate spin-up is explicit RK4; above ~600 s one step diverged to NaN (and the run
    died blaming the controller). It now takes sub-steps of at most 300 s."""
    s = RunSettings(controller="rule", days=2 * dt / 86400, dt=dt, horizon=1, offline=True)
    run = run_scenario(s)
    columns = [c for c in STATE_INPUT_COLUMNS if not c.startswith("u_")]
    columns += run.model.actuators.input_columns
    assert np.isfinite(run.result.frame[columns].to_numpy()[:-1]).all()
    assert 5 < run.result.frame["t_air"].iloc[0] < 40


def test_diverging_spin_up_is_a_solver_error(setup, monkeypatch):
    import ghmpc.sim.openloop as ol
    from ghmpc.scenario.weather import DEFAULT_START, prepare_weather

    model, _, _ = setup
    monkeypatch.setattr(ol, "spin_up", lambda m, x0, *a, **k: np.full_like(x0, np.nan))
    weather = prepare_weather(model, DEFAULT_START, 4, DT, offline=True)
    with pytest.raises(SolverError, match="spin-up .* diverged"):
        ol.initial_state(model, weather, np.zeros(4), DT)


# ------------------------------------------------------------------------------- full disk
RULE = RunSettings(controller="rule", days=0.1, dt=DT, offline=True)  # 29 steps
CHUNK = 4


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of RULE."""
    out = tmp_path_factory.mktemp("reference")
    run_scenario(RULE, out, chunk_steps=CHUNK)
    return pd.read_parquet(out / "trajectory.parquet")


def _enospc(path):
    return OSError(errno.ENOSPC, "No space left on device", str(path))


def _assert_same(out: Path, reference: pd.DataFrame) -> None:
    again = pd.read_parquet(out / "trajectory.parquet")
    np.testing.assert_array_equal(again[STATE_INPUT_COLUMNS].to_numpy(),
                                  reference[STATE_INPUT_COLUMNS].to_numpy())
    assert not list(out.rglob("*.tmp"))


def test_disk_full_while_writing_a_part(tmp_path, monkeypatch, reference):
    real = pd.DataFrame.to_parquet
    parts_written = []

    def to_parquet(self, path, *args, **kwargs):
        if "trajectory.parts" in str(path):
            parts_written.append(path)
            if len(parts_written) == 3:  # the third part: half a file, then the disk is full
                Path(path).write_bytes(b"PAR1 half a file")
                raise _enospc(path)
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", to_parquet)
    with pytest.raises(ResultWriteError) as err:
        run_scenario(RULE, tmp_path, chunk_steps=CHUNK)
    assert isinstance(err.value, OSError) and err.value.errno == errno.ENOSPC
    assert_msg = str(err.value)
    assert "part-00002.parquet" in assert_msg and "No space left" in assert_msg
    assert "--resume" in assert_msg
    parts = sorted((tmp_path / "trajectory.parts").glob("part-*"))
    assert [p.name for p in parts] == ["part-00000.parquet", "part-00001.parquet"]
    assert pd.concat(map(pd.read_parquet, parts))["step"].tolist() == list(range(8))
    with np.load(tmp_path / "checkpoint.npz") as ck:
        assert int(ck["k"]) == 8
    assert not (tmp_path / "trajectory.parquet").exists()
    monkeypatch.undo()
    res = run_scenario(RULE, tmp_path, resume=True, chunk_steps=CHUNK)
    assert res.result.resumed_from == 8
    _assert_same(tmp_path, reference)


def test_disk_full_while_writing_a_checkpoint(tmp_path, monkeypatch, reference):
    import os

    import ghmpc.control.closed_loop as cl

    real = os.replace
    seen = []

    def replace(src, dst):
        if str(dst).endswith("checkpoint.npz"):
            seen.append(dst)
            if len(seen) == 2:
                raise _enospc(dst)
        return real(src, dst)

    monkeypatch.setattr(cl.os, "replace", replace)
    with pytest.raises(ResultWriteError, match=r"checkpoint\.npz: No space left"):
        run_scenario(RULE, tmp_path, chunk_steps=CHUNK)
    monkeypatch.undo()
    with np.load(tmp_path / "checkpoint.npz") as ck:  # the first one, intact
        assert int(ck["k"]) == CHUNK
    # part 1 was written but not checkpointed: resume drops it and computes it again
    res = run_scenario(RULE, tmp_path, resume=True, chunk_steps=CHUNK)
    assert res.result.resumed_from == CHUNK
    _assert_same(tmp_path, reference)


def test_disk_full_while_writing_the_results_cli(tmp_path, monkeypatch, reference):
    """Through ``ghmpc run``: exit code 2 and the reason; no truncated trajectory.parquet;
    ``--resume`` writes the results, identical to the uninterrupted run."""
    real = pd.DataFrame.to_parquet

    def to_parquet(self, path, *args, **kwargs):
        if "trajectory.parquet" in str(path) and "parts" not in str(path):
            Path(path).write_bytes(b"PAR1 truncated")
            raise _enospc(path)
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", to_parquet)
    args = ["run", "--controller", "rule", "--days", "0.1", "--dt", "300", "--offline",
            "--out", str(tmp_path)]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, (res.output, res.exception)
    assert_msg = " ".join(res.output.split())
    assert "No space left on device" in assert_msg and "--resume" in assert_msg
    assert not (tmp_path / "trajectory.parquet").exists()
    assert not list(tmp_path.rglob("*.tmp"))
    monkeypatch.undo()
    res = runner.invoke(app, [*args, "--resume"])
    assert res.exit_code == 0, (res.output, res.exception)
    _assert_same(tmp_path, reference)


def test_resume_with_another_chunk_size_continues_the_stopped_run(tmp_path, reference):
    """A run stopped with 4-step parts, resumed by the CLI (360-step parts): the parts on disk
    keep their numbering and the result is the same."""
    from ghmpc.scenario.settings import RunSettings as RS

    s = RS.from_dict({"controller": "rule", "days": 0.1, "dt": 300.0, "offline": True})
    stopped = tmp_path / "run"
    run_scenario(s, stopped, chunk_steps=CHUNK)
    (stopped / "trajectory.parquet").unlink()
    # roll the run back to step 12, as if it had been killed there
    with np.load(stopped / "checkpoint.npz") as ck:
        data = {k: np.array(v) for k, v in ck.items()}
    parts = pd.concat(map(pd.read_parquet, sorted((stopped / "trajectory.parts").glob("*"))))
    row = parts.set_index("step").loc[12]
    data["k"], data["x"] = np.array(12), row[[f"x{j}" for j in range(11)]].to_numpy(float)
    np.savez(stopped / "checkpoint.npz", **data)
    res = runner.invoke(app, ["run", "--controller", "rule", "--days", "0.1", "--dt", "300",
                              "--offline", "--out", str(stopped), "--resume"])
    assert res.exit_code == 0, (res.output, res.exception)
    _assert_same(stopped, reference)
    assert json.loads((stopped / "kpis.json").read_text())["meta"]["resumed_from"] == 12


def test_damaged_checkpoint_is_a_clear_error(tmp_path):
    run_scenario(RULE, tmp_path, chunk_steps=CHUNK)
    (tmp_path / "checkpoint.npz").write_bytes(b"PK\x03\x04 not really a zip")
    res = runner.invoke(app, ["run", "--controller", "rule", "--days", "0.1", "--dt", "300",
                              "--offline", "--out", str(tmp_path), "--resume"])
    assert res.exit_code == 2, (res.output, res.exception)
    assert_msg = " ".join(res.output.split())
    assert "checkpoint.npz" in assert_msg and "damaged" in assert_msg
    with pytest.raises(ParameterError, match="drop --resume"):
        run_scenario(RULE, tmp_path, resume=True, chunk_steps=CHUNK)


def test_an_acceptable_level_solve_is_applied_but_not_counted_converged(setup, monkeypatch):
    """IPOPT stopping at its acceptable level: the plan is applied (no fallback), the step is
    not "converged", and the KPIs count it apart; every step records its KKT residuals."""
    from ghmpc.control.closed_loop import run_closed_loop
    from ghmpc.control.nmpc.controller import EconomicMPC
    from ghmpc.control.nmpc.ladder import SolveLadder
    from ghmpc.control.nmpc.settings import MPCSettings

    model, series, x0 = setup
    real = SolveLadder._solve
    calls = {"n": 0}

    def acceptable_once(self, args, solver=None):
        out = real(self, args, solver)
        if self.counters.solves == 1 and not calls["n"]:  # the first solve of step 1
            calls["n"] += 1
            out.status = "Solved_To_Acceptable_Level"
        return out

    monkeypatch.setattr(SolveLadder, "_solve", acceptable_once)
    ctl = EconomicMPC(model, MPCSettings(horizon=N, dt=DT))
    n = 4
    res = run_closed_loop(model, ctl, series, series, n, x0, DT)
    frame = res.frame.iloc[:n]
    assert frame["converged"].tolist() == [True, False, True, True]
    assert not frame["fallback"].astype(bool).any()
    kp = _kpis(model, res, series, n)["solver"]
    assert kp["converged_share"] == pytest.approx(3 / 4) and kp["suboptimal_applied"] == 1
    assert (frame["kkt_primal"] < 1e-4).all() and (frame["kkt_dual"] >= 0).all()
