"""The Streamlit script through ``streamlit.testing.v1.AppTest``: every layer, bad input,
short runs (rule, none, a tiny NEMPC), cancel, failures, the league table, runs on disk,
scenario files, values kept across mode switches, and lessons."""

from __future__ import annotations

import json

import pytest

from ghmpc.app import store
from ghmpc.errors import DataSourceError, SolverError

from ..waiting import HUNG_S, wait_for
from .conftest import MAIN, unusual_settings

AppTest = pytest.importorskip("streamlit.testing.v1").AppTest


def _errors(app) -> list[str]:
    return [e.value for e in app.error]


def _metric(app, label: str) -> str:
    for m in app.metric:
        if m.label == label:
            return m.value
    raise AssertionError(f"no metric {label!r}; metrics: {[m.label for m in app.metric]}")


def _results_tables(app) -> list:
    """The st.table frames of the Results tab (league table first), not layer 3's."""
    return [tb.value for tb in app.table if "chosen max" not in tb.value.columns]


def _short(app, controller: str, days: float = 0.05, dt: float = 300.0, horizon: int = 4):
    app.selectbox(key="controller").select(controller).run()
    app.number_input(key="days").set_value(days)
    app.number_input(key="dt").set_value(dt)
    if controller == "nempc":  # the horizon widget is disabled for the others
        app.number_input(key="horizon").set_value(horizon)
    return app.run()


def _run_to_end(app):
    app.button(key="run_button").click().run()
    wait_for(lambda: app.session_state["job"] is None, "the run", poll_s=0.2, then=app.run)
    return app.run()


# ---------------------------------------------------------------------------- layer 1
def test_structure_every_shape(at):
    for shape, n_surfaces in (("gable", 6), ("lean_to", 5), ("flat", 5), ("tunnel", 12)):
        at.selectbox(key="shape").select(shape)
        at.number_input(key="length").set_value(20.0)
        at.number_input(key="width").set_value(8.0)
        at.run()
        assert not _errors(at) and not at.exception, (shape, _errors(at))
        assert _metric(at, "floor area [m²]") == "160.00"
        surfaces = at.dataframe[0].value
        assert len(surfaces) == n_surfaces, shape
        assert {"tilt [°]", "azimuth [°]", "area [m²]"} <= set(surfaces.columns)
        assert '"mesh3d"' not in _house(at, "house_plan"), "the 3-D view drawn unasked"
    # the 3-D view on request, and the flat views again without it
    at.toggle(key="house_view_3d").set_value(True).run()
    assert '"mesh3d"' in _house(at, "house_3d") and not _errors(at)
    at.toggle(key="house_view_3d").set_value(False).run()
    assert '"mesh3d"' not in _house(at, "house_plan")


def _house(app, key: str) -> str:
    """The figure spec of layer 1's house chart, which must be the one drawn under ``key``."""
    (chart,) = [c for c in app.get("plotly_chart") if "-house_" in c.proto.id]
    assert chart.proto.id.endswith(f"-{key}"), chart.proto.id
    return chart.proto.spec


def test_structure_updates_and_rotates(at):
    at.number_input(key="azimuth").set_value(0.0).run()
    faces = list(at.dataframe[0].value["faces"])
    assert faces[:4] == ["N", "S", "E", "W"]  # front end north, right wall east


def test_structure_negative_length_is_an_error(at):
    at.number_input(key="length").set_value(-5.0).run()
    assert not at.exception
    errs = _errors(at)
    assert any("length = -5.0 is not allowed" in e for e in errs), errs
    assert at.button(key="run_button").disabled


# ---------------------------------------------------------------------------- layer 2
def test_location_offline_default_says_where_the_data_are(at):
    warnings = " ".join(w.value for w in at.warning)
    assert "Greensboro" in warnings
    captions = " ".join(c.value for c in at.caption)
    assert "Weather:" in captions and "offline default" in captions
    assert "Price:" in captions and "Carbon intensity:" in captions
    assert len(at.get("plotly_chart")) >= 4  # house, weather, sunlight per surface, economics


def test_location_place_offline_table(at):
    at.radio(key="loc_mode").set_value("Place").run()
    at.text_input(key="place").set_value("Bratislava").run()
    assert not _errors(at) and not at.exception
    assert any("Bratislava (SK)" in s.value for s in at.success)
    assert any("another site" in w.value for w in at.warning)


def test_location_unknown_place_is_an_error(at):
    at.radio(key="loc_mode").set_value("Place").run()
    at.text_input(key="place").set_value("Atlantiss").run()
    assert not at.exception
    errs = _errors(at)
    assert len(errs) == 1 and "Atlantis" in errs[0], errs  # once, not again from the preview
    texts = errs + [c.value for c in at.caption] + [w.value for w in at.warning]
    # the suggestions from the offline city list, once
    assert sum("did you mean" in x for x in texts) == 1, texts


def test_values_survive_mode_switches(at):
    """A widget that is not drawn keeps its value (issue 14, item 10)."""
    at.radio(key="loc_mode").set_value("Place").run()
    at.text_input(key="place").set_value("Vienna").run()
    at.radio(key="loc_mode").set_value("Coordinates").run()
    at.number_input(key="latitude").set_value(40.0).run()
    at.radio(key="loc_mode").set_value("Offline default site").run()
    at.checkbox(key="price_override_on").check().run()
    at.number_input(key="price_override").set_value(0.25).run()
    at.checkbox(key="price_override_on").uncheck().run()
    at.selectbox(key="shape").select("flat").run()  # no roof tilt widget
    at.radio(key="loc_mode").set_value("Place").run()
    assert at.text_input(key="place").value == "Vienna"
    assert any("Vienna (AT)" in s.value for s in at.success)
    at.checkbox(key="price_override_on").check().run()
    assert at.number_input(key="price_override").value == 0.25
    at.selectbox(key="shape").select("gable").run()
    assert at.number_input(key="roof_tilt").value == 30.0
    at.radio(key="loc_mode").set_value("Coordinates").run()
    assert at.number_input(key="latitude").value == 40.0


def test_location_failing_api_falls_back_visibly(at, monkeypatch):
    from dataclasses import replace

    from ghmpc.data import geocoding, sources

    def down(*_args, **_kwargs):
        raise DataSourceError("HTTP 503 from the test's fake API")

    monkeypatch.setattr(geocoding, "search", down)
    monkeypatch.setitem(sources.SOURCES, "weather",  # the registry's Open-Meteo entry
                        replace(sources.SOURCES["weather"], getter=down))
    at.radio(key="loc_mode").set_value("Place").run()
    at.text_input(key="place").set_value("Bratislava")
    at.toggle(key="online").set_value(True).run()
    assert not at.exception and not _errors(at), _errors(at)
    warnings = " ".join(w.value for w in at.warning)
    assert "weather: online source not used" in warnings and "HTTP 503" in warnings
    captions = " ".join(c.value for c in at.caption)
    assert "fallback: HTTP 503" in captions


def test_location_weather_upload(at):
    from ghmpc.data.offline import default_weather

    frame = default_weather("2024-10-11", "2024-10-13")
    text = frame.to_csv(date_format="%Y-%m-%dT%H:%M:%SZ", index_label="time")
    at.radio(key="loc_mode").set_value("Weather file").run()
    at.file_uploader(key="weather_upload").set_value(
        ("weather.csv", text.encode(), "text/csv")).run()
    assert not at.exception, [e.value for e in at.exception]
    assert any("'weather.csv' accepted" in s.value for s in at.success), _errors(at)
    path = at.session_state["weather_path"]
    assert path.endswith("weather.csv") and f"/{at.session_state['sid']}/uploads/" in path
    at.number_input(key="latitude").set_value(36.1)
    at.number_input(key="longitude").set_value(-79.95)
    at.radio(key="loc_mode").set_value("Place").run()
    at.radio(key="loc_mode").set_value("Weather file").run()  # away and back: still the file
    assert at.session_state["weather_path"] and at.number_input(key="latitude").value == 36.1
    assert any("Using the weather file 'weather.csv' given before" in s.value
               for s in at.success), [s.value for s in at.success]
    _short(at, "none", days=0.05)
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    rec = at.session_state["runs"]["#1 none"]
    assert rec.sources["weather"].kind == "file"
    assert rec.settings.weather_file == at.session_state["weather_path"]


def test_location_bad_weather_upload(at):
    at.radio(key="loc_mode").set_value("Weather file").run()
    at.file_uploader(key="weather_upload").set_value(
        ("w.csv", b"time,temp_air\n2024-01-01T00:00Z,500\n", "text/csv")).run()
    assert not at.exception
    errs = [e for e in _errors(at) if "Weather file rejected" in e]
    assert len(errs) == 1 and "'w.csv'" in errs[0], _errors(at)
    assert "/tmp" not in errs[0] and "weather.csv" not in errs[0], errs
    assert at.button(key="run_button").disabled


# ---------------------------------------------------------------------------- layer 3
def _number(text: str) -> float:
    return float(text.replace(",", ""))


def _heat_spec(at):
    """The spec of the heat source the page's economics preset and heat source install."""
    from ghmpc.app import layers

    return layers.installed_actuators(at.session_state["economics"],
                                      at.session_state["heat_source"])[1]


def test_actuators_disable_and_scale(at):
    before = float(_metric(at, "Power at full output [kW]").replace(",", ""))
    at.checkbox(key="act_on_heater").uncheck()
    at.slider(key="act_scale_fan").set_value(200).run()
    table = next(d.value for d in at.table if "chosen max" in d.value.columns)
    heat = _heat_spec(at)  # the default preset's heat source, in the heater's place
    heater, fan, total = table.loc[heat.label], table.loc["Fan"], table.loc["Total"]
    assert heater["chosen max"] == "0.00" and heater["power at 100 % [kW]"] == "0.00"
    assert _number(fan["chosen max"]) == pytest.approx(2 * _number(fan["auto-sized max"]),
                                                       rel=1e-3)
    assert total["chosen max"] == "" and total["unit"] == ""  # no "None" (item 17)
    assert _number(total["power at 100 % [kW]"]) > 0
    after = float(_metric(at, "Power at full output [kW]").replace(",", ""))
    assert after < before
    # the choice travels in the scenario (RunSettings.actuator_scale)
    from ghmpc.app import layers

    s = layers.with_actuators(layers.make_settings(), layers.ActuatorChoice(
        enabled=(True, False, True, True), scale_pct=(200.0, 100.0, 100.0, 100.0)))
    assert s.actuator_scale == (2.0, 0.0, 1.0, 1.0)


# ---------------------------------------------------------------------------- layer 4
def test_control_bad_values_are_errors(at):
    for key, value, message in (("days", 20.0, "days = 20.0"),
                                ("t_air_min", 35.0, "t_air_min = 35.0"),
                                ("horizon", 6000, "horizon = 6000")):
        good = at.session_state[key]
        at.number_input(key=key).set_value(value).run()
        assert not at.exception
        assert any(message in e for e in _errors(at)), (key, _errors(at))
        assert at.button(key="run_button").disabled
        at.number_input(key=key).set_value(good).run()
        assert not _errors(at), _errors(at)


def test_control_widgets_take_their_bounds_from_the_settings(at):
    from ghmpc.scenario.spec import flat_meta

    for key in ("dt", "co2_max", "rh_max", "seed_weight", "horizon"):
        meta, widget = flat_meta(key), at.number_input(key=key)
        assert (widget.min, widget.max) == (None if meta.low_open else meta.low, meta.high), key
        assert widget.label.startswith(meta.widget_label()), key
    # a value outside the bounds is held at the bound, which the scenario accepts
    at.number_input(key="dt").set_value(5.0).run()
    assert at.session_state["dt"] == flat_meta("dt").low and not _errors(at)


# ---------------------------------------------------------------------------- runs
def test_rule_run_then_none_run_and_league(at):
    _short(at, "rule")
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    assert any("finished in" in s.value for s in at.success)
    assert _metric(at, "Total [EUR]")
    assert float(_metric(at, "Fresh weight at end [g/m²]")) > 0
    _short(at, "none")
    _run_to_end(at)
    league = _results_tables(at)[0]
    assert list(league.columns) == ["#1 rule", "#2 none"]
    # every row with its unit (issue 33, item 11)
    assert "Crop value at end (lettuce) [EUR]" in league.index
    assert "Net (total + limit cost) [EUR]" in league.index
    assert {"Energy [kWh]", "Air above limit [K·h]"} <= set(league.index)
    kpi = _results_tables(at)[1]  # the selected run's paper table
    assert "Energy (Solver)" in kpi.index
    texts = " ".join(m.value for m in at.markdown)
    assert "not* shown" in texts  # the explanation view says what it shows
    summary = next(d.value for d in at.dataframe if "largest excess [unit]" in d.value.columns)
    assert (summary["largest excess [unit]"] >= 0).all()  # never a negative "excess" (item 15)


def test_figures_outside_their_envelope_are_warned_and_listed_first(at, monkeypatch):
    """A run's plausibility: a warning per figure outside (here the air maximum, against an
    envelope lowered for the test), and the table in the KPIs tab with that figure first."""
    import dataclasses

    from ghmpc.control import plausibility as pl

    lowered = tuple(dataclasses.replace(e, high=-50.0) if e.key == "t_air_max_c" else e
                    for e in pl.ENVELOPES)
    monkeypatch.setattr(pl, "ENVELOPES", lowered)
    _short(at, "rule")
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    warned = [w.value for w in at.warning if "lies outside its envelope" in w.value]
    air = [w for w in warned if w.startswith("Air temperature max ")]
    assert len(air) == 1 and "≤ -50 °C" in air[0], warned
    table = next(d.value for d in at.dataframe if "envelope" in d.value.columns)
    status = list(table["status"])
    n_out = status.count("OUTSIDE")
    assert n_out == len(warned) and status[:n_out] == ["OUTSIDE"] * n_out  # outside first
    assert "Air temperature max" in list(table["figure"].iloc[:n_out])
    assert any("figures lie outside their envelope" in t.value for t in at.text)


def test_tiny_nempc_run(at):
    _short(at, "nempc", days=0.05, dt=300.0, horizon=4)
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    solver = next(d.value for d in at.dataframe if "statistic" in d.value.columns)
    stats = dict(zip(solver["statistic"], solver["value"], strict=True))
    assert "Solve_Succeeded" in stats["status_counts"]
    assert int(stats["steps"]) == 14
    summary = next(d.value for d in at.dataframe if "limit cost [EUR]" in d.value.columns)
    assert len(summary) == 4
    assert len(at.get("download_button")) == 4
    # the explanation shows shadow prices in EUR per unit·h, not the solver's lam_* columns
    frames = [d.value for d in at.dataframe]
    assert not any(str(c).startswith(("lam_", "shadow_")) for f in frames for c in f.columns)
    shadow = next(f for f in frames if "CO2 above max [EUR per 100 ppm·h]" in f.columns)
    assert {"air below min [EUR per K·h]", "RH above max [EUR per %RH·h]"} <= set(shadow.columns)
    assert "shadow price" in " ".join(m.value for m in at.markdown)


def test_cancel_a_run(at):
    # long enough (2,880 steps) that the cancel, not the end of the run, stops it: a 1-day
    # run at a cached compile ends in 2 s, before the page's next runs
    _short(at, "nempc", days=10.0, dt=300.0, horizon=4)
    at.button(key="run_button").click().run()
    wait_for(lambda: at.session_state["job"].snapshot().done >= 2, "the run's second step",
             poll_s=0.1)
    at.run()
    assert at.get("progress"), "no progress bar while running"
    # next to the Run button too (issue 33, item 11): the bars at the top are out of view
    control = at.tabs[3]
    assert control.get("progress"), "no progress next to the Run button"
    assert any("'#1 nempc' is running:" in c.value and "step" in c.value
               for c in control.get("caption")), [c.value for c in control.get("caption")]
    at.button(key="cancel_button").click().run()
    if at.session_state["job"] is not None:  # the page says so at once, every part of it
        assert _metric(at, "Remaining (estimate)") == "stopping"
        assert any("Cancelling '#1 nempc'" in c.value for c in at.caption)
    wait_for(lambda: at.session_state["job"] is None, "the cancel", poll_s=0.1, then=at.run)
    assert any("cancelled by the user" in w.value for w in at.warning)
    assert not at.session_state["runs"]
    runs_dir = store.session_dir(at.session_state["sid"]) / "runs"
    assert not any(runs_dir.iterdir())  # the cancelled run's partial files are removed


def test_solver_failure_is_shown(at, monkeypatch):
    from ghmpc.app import layers

    def failing(*_args, **_kwargs):
        raise SolverError("IPOPT gave up (test)")

    monkeypatch.setattr(layers, "run_app_scenario", failing)
    _short(at, "rule")
    _run_to_end(at)
    assert not at.exception
    assert any("failed: IPOPT gave up (test)" in e for e in _errors(at)), _errors(at)


def test_changed_actuators_reach_the_run(at):
    at.checkbox(key="act_on_heater").uncheck()
    _short(at, "rule")
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    rec = at.session_state["runs"]["#1 rule"]
    heat = _heat_spec(at)
    assert rec.model.actuators[heat.name].max_actuation == 0
    assert rec.kpis["physical"][f"energy_{heat.name}_kwh"] == 0
    assert rec.settings.actuator_scale[1] == 0.0  # the scenario file holds the choice


# ---------------------------------------------------------------------------- disk and files
def test_runs_come_back_in_a_new_session_and_can_be_deleted(at):
    """A reload is a new Streamlit session with the same ?session= (item 11)."""
    _short(at, "rule")
    _run_to_end(at)
    sid = at.session_state["sid"]
    assert at.query_params["session"] == [sid] or at.query_params["session"] == sid
    folder = at.session_state["runs"]["#1 rule"].folder
    assert (folder / "report.md").is_file() and (folder / store.RUN_FILE).is_file()
    total = at.session_state["runs"]["#1 rule"].kpis["total"]

    again = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    again.query_params["session"] = sid
    again.run()
    assert not again.exception, [e.value for e in again.exception]
    assert list(again.session_state["runs"]) == ["#1 rule"]
    assert again.session_state["runs"]["#1 rule"].kpis["total"] == total
    assert any("read back from disk" in i.value for i in again.info)
    assert _results_tables(again)[0].columns.tolist() == ["#1 rule"]  # in the league table
    _short(again, "none")
    _run_to_end(again)
    assert list(again.session_state["runs"]) == ["#1 rule", "#2 none"]  # numbers go on
    again.selectbox(key="run_view").select("#1 rule").run()
    again.button(key="delete_run").click().run()
    assert list(again.session_state["runs"]) == ["#2 none"] and not folder.exists()
    again.button(key="delete_all_runs").click().run()
    assert not again.session_state["runs"] and not any(folder.parent.iterdir())
    assert any("No runs yet" in i.value for i in again.info)


def test_a_reloaded_page_finds_its_running_run(at):
    _short(at, "rule", days=0.2)
    at.button(key="run_button").click().run()
    job = at.session_state["job"]
    again = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    again.query_params["session"] = at.session_state["sid"]
    again.run()
    assert again.session_state["job"] == job  # the new session shows the run's progress
    wait_for(lambda: again.session_state["job"] is None, "the run", poll_s=0.2,
             then=again.run)
    assert list(again.session_state["runs"]) == ["#1 rule"]


def test_a_bad_session_id_in_the_address_starts_a_new_session():
    app = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    app.query_params["session"] = "../../etc"
    app.run()
    assert not app.exception
    assert store.is_session_id(app.session_state["sid"])
    assert any("'../../etc', which is not one of this app's" in w.value for w in app.warning)


def test_scenario_file_fills_every_layer_and_runs(at, app_data_dir):
    """A downloaded scenario.json loads back into the widgets (item 12)."""
    s = unusual_settings(days=0.05, dt=300)
    data = json.dumps(s.to_dict()).encode()
    at.file_uploader(key="scenario_upload").set_value(("mine.json", data, "application/json"))
    at.run()
    assert not at.exception and not _errors(at), _errors(at)
    assert any("Loaded 'mine.json'" in m.value for m in at.success)
    assert at.radio(key="loc_mode").value == "Place"
    assert at.text_input(key="place").value == "Vienna"
    assert at.selectbox(key="shape").value == "lean_to"
    assert at.slider(key="act_scale_fan").value == 150
    assert at.checkbox(key="act_on_heater").value is False
    assert any("stomatal_resistance_vanthoor" in i.value for i in at.info)  # kept, shown
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    ran = next(iter(at.session_state["runs"].values())).settings
    assert ran.to_dict() == {**s.to_dict(), "jit": ran.jit, "calm_wind_floor": ran.calm_wind_floor}


def test_bad_scenario_file_is_a_message(at):
    at.file_uploader(key="scenario_upload").set_value(
        ("broken.json", b'{"days": 1, "shape": "dome"}', "application/json")).run()
    assert not at.exception
    errs = _errors(at)
    assert any(e.startswith("Scenario not loaded: 'broken.json'") and "dome" in e
               for e in errs), errs
    assert at.selectbox(key="shape").value == "gable"  # nothing was changed


def test_a_scenario_error_goes_once_a_scenario_loads_or_a_run_starts(at):
    """Issue 33, item 11: "Scenario not loaded" stayed in the sidebar through later actions."""
    def not_loaded(app) -> list[str]:
        return [e for e in _errors(app) if e.startswith("Scenario not loaded")]

    bad = ("broken.json", b'{"days": 1, "shape": "dome"}', "application/json")
    at.file_uploader(key="scenario_upload").set_value(bad).run()
    assert not_loaded(at)
    good = json.dumps(unusual_settings(controller="none", days=0.05, dt=300).to_dict()).encode()
    at.file_uploader(key="scenario_upload").set_value(("mine.json", good, "application/json"))
    at.run()
    assert not not_loaded(at) and any("Loaded 'mine.json'" in m.value for m in at.success)
    at.file_uploader(key="scenario_upload").set_value(bad).run()
    assert not_loaded(at)
    _run_to_end(at)  # the run of the widgets, not of the file given up on
    assert not not_loaded(at), not_loaded(at)
    at.number_input(key="days").set_value(0.1).run()  # and it does not come back
    assert not not_loaded(at)


# ---------------------------------------------------------------------------- lessons
def test_education_mode_shows_lessons_inline(at):
    texts = " ".join(m.value for m in at.markdown)
    assert "The crop model" in texts  # the Lessons tab always has them
    titles_before = len([e for e in at.expander if e.label.startswith("📖 Lesson")])
    assert titles_before >= 4
    at.toggle(key="education").set_value(True).run()
    assert not [e for e in at.expander if e.label.startswith("📖 Lesson")]
    assert "# The greenhouse model" in " ".join(m.value for m in at.markdown)


def test_forecast_kind_in_the_location_layer(at):
    """Layer 2 offers the forecast kinds (issue 15): a noisy forecast with its seed reaches the
    run's settings; 'historical' is offered only online with a place name."""
    offered = at.selectbox(key="forecast").options
    assert any("noisy" in o for o in offered) and not any("historical" in o for o in offered)
    at.selectbox(key="forecast").select("noisy").run()
    at.number_input(key="forecast_seed").set_value(7).run()
    _short(at, "rule")
    _run_to_end(at)
    assert not at.exception and not _errors(at), _errors(at)
    rec = next(iter(at.session_state["runs"].values()))
    assert (rec.settings.forecast, rec.settings.forecast_seed) == ("noisy", 7)
    assert "[noisy]" in rec.label  # told apart from a perfect-forecast run side by side
    at.radio(key="loc_mode").set_value("Place").run()
    at.toggle(key="online").set_value(True).run()
    assert any("historical" in o for o in at.selectbox(key="forecast").options)
