"""The ghmpc educational app (Streamlit script; start it with ``ghmpc app``).

Four layers build a scenario — structure, location, actuators, control — each showing what it
derives as the user types; a downloaded scenario.json can be loaded back into them. Runs go to a
bounded pool of workers through a fair queue (:mod:`ghmpc.app.pool`: worker processes of a dask
cluster by default), with a progress bar, their phase or place in the queue and a Cancel button;
each run is written to the browser session's folder (:mod:`ghmpc.app.store`, named by
``?session=`` in the address), so a reload lists them again, and they are compared in a league
table. Every failure is shown as a message on the page.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import logging
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd
import streamlit as st

from ghmpc.app import charts, explain, jobs, layers, lessons, pool, store
from ghmpc.app.config import AppConfig, AppConfigError
from ghmpc.app.config import load as load_config
from ghmpc.app.text import plain, relative_to, run_name, scrub_paths
from ghmpc.control import registry
from ghmpc.control.base import LIMIT_KEYS
from ghmpc.control.ledger import CARRIERS
from ghmpc.control.plausibility import outside_messages, plausibility_table
from ghmpc.control.presets import PRESET_HEAT_SOURCE, PRESETS, preset, social_cost_note
from ghmpc.control.report import PHYSICAL_ROWS, kpi_table, league_cells
from ghmpc.data import gas
from ghmpc.data import sources as data_sources
from ghmpc.data.meta import SourceMeta
from ghmpc.errors import GhmpcError
from ghmpc.model.actuators import (
    ACTUATOR_NAMES,
    CO2_SOURCES,
    DEFAULT_CARBON_INTENSITY,
    DEFAULT_PRICE,
    HEAT_SOURCES,
    size_actuators,
)
from ghmpc.model.geometry import Geometry
from ghmpc.scenario import RunSettings
from ghmpc.scenario.spec import PRESET_KEYS, SHAPES, flat_meta, parse_start

#: Key prefixes of widgets drawn per run (kept like :data:`DEFAULTS` while another is shown).
PER_RUN_WIDGETS = ("only_active_",)
LOCATION_MODES = ("Offline default site", "Place", "Coordinates", "Weather file")


def _choice_labels(key: str) -> dict[str, str]:
    """``name (description)`` of each value of a setting with choices, from its field."""
    return {k: f"{k} ({v})" if v else k for k, v in flat_meta(key).choice_labels.items()}


#: How the location layer names the built-in offline weathers (docs/data-sources.md).
OFFLINE_WEATHER_LABELS = _choice_labels("weather_dataset")
#: How the location layer names the forecast kinds (docs/forecasts.md).
FORECAST_LABELS = _choice_labels("forecast")
#: Scenario settings whose widget shows the setting itself: its default is the field's.
FIELD_WIDGETS = ("shape", "length", "width", "wall_height", "roof_tilt", "azimuth", "forecast",
                 "forecast_seed", "weather_dataset", "controller", "co2_cost", "co2_max",
                 "t_air_min", "t_air_max", "rh_max", "horizon", "limit_cost",
                 *(f"price_{k}" for k in LIMIT_KEYS), "dt", "days", "solver", "variant",
                 "seed_weight", "economics", "heat_source", "co2_dosing_stop", "co2_vent_max",
                 "horizon_hours")
#: The app's own unit of a setting shown scaled: widget key -> (flat key, factor).
SCALED_WIDGETS = {"social_cost_eur_t": ("social_cost_co2", 1e6),  # EUR/g -> EUR/t
                  "lettuce_price_eur_kg": ("lettuce_price", 1e3)}  # EUR/g -> EUR/kg
#: The widgets whose value follows the economics preset: widget key -> flat key
#: (:data:`~ghmpc.scenario.spec.PRESET_KEYS`).
PRESET_WIDGETS: dict[str, str] = {
    next((w for w, (flat, _) in SCALED_WIDGETS.items() if flat == key), key): key
    for key in PRESET_KEYS}
#: The address's keys of the choices a reload keeps: the economics preset and the heat source.
ADDRESS_WIDGETS = ("economics", "heat_source")


def preset_widget_values(name: str) -> dict[str, Any]:
    """The values of :data:`PRESET_WIDGETS` under the economics preset ``name``, in the
    widgets' units."""
    chosen, out = preset(name), {}
    for key, flat in PRESET_WIDGETS.items():
        value = getattr(chosen, flat)
        out[key] = round(value * SCALED_WIDGETS[key][1], 9) if key in SCALED_WIDGETS else value
    return out


def preset_label(name: str) -> str:
    """``market (1.8 EUR/kg lettuce, Gas boiler, Pure CO2 supply, 990 EUR/t CO2)``: what the
    preset sets, from its values."""
    p = preset(name)
    return (f"{name} ({p.lettuce_price * 1e3:g} EUR/kg lettuce, "
            f"{HEAT_SOURCES[p.heat_source].label}, {CO2_SOURCES[p.co2_source].label}, "
            f"{p.social_cost_co2 * 1e6:,.0f} EUR/t CO2)")


def heat_source_label(name: str, economics: str) -> str:
    """``boiler (Gas boiler: burns natural gas to heat the air)``; ``auto`` names the
    preset's."""
    if name == PRESET_HEAT_SOURCE:
        spec = HEAT_SOURCES[preset(economics).heat_source]
        return f"{name} (the {economics} preset's: {spec.label})"
    spec = HEAT_SOURCES[name]
    return f"{name} ({spec.label}: {spec.does})"


_START = parse_start(None)
#: The limits' widgets, a column each: (limit, its price, their steps).
LIMIT_WIDGETS = (("t_air_min", "price_air_low", 1.0, 0.1), ("t_air_max", "price_air_high", 1.0, 0.1),
                 ("co2_max", "price_co2_high", 50.0, 0.05), ("rh_max", "price_rh_high", 1.0, 0.01))

#: Every widget's key and default value (widgets take their value from the session state,
#: which keeps them while a widget is not drawn: see :func:`init_state`). Scenario settings
#: take their field's default; the example site and the override's first price are the app's.
DEFAULTS: dict[str, Any] = {
    "education": False,
    # layer 1: the house drawn in 3-D only on request
    "house_view_3d": False,
    **{key: flat_meta(key).default for key in FIELD_WIDGETS},
    **{key: round(flat_meta(flat).default * f, 9) for key, (flat, f) in SCALED_WIDGETS.items()},
    # layer 2
    "loc_mode": "Offline default site", "place": "Bratislava", "latitude": 48.15,
    "longitude": 17.11, "start_date": _START.date(), "start_hour": _START.hour, "online": False,
    # layer 3
    **{f"act_on_{a}": True for a in ACTUATOR_NAMES},
    **{f"act_scale_{a}": round(100 * f) for a, f in
       zip(ACTUATOR_NAMES, flat_meta("actuator_scale").default, strict=True)},
    # layer 4
    "price_override_on": False, "price_override": 0.10,
    "run_label": "",
}
# the prices and limits the default preset sets (the fields' defaults under paper)
DEFAULTS.update(preset_widget_values(DEFAULTS["economics"]))


def label_of(key: str) -> str:
    """The widget title of a flat setting, with its unit (``Run length [days]``)."""
    return flat_meta(key).widget_label()


def bounds_of(key: str) -> dict[str, Any]:
    """``min_value``/``max_value`` of a number widget from the setting's closed bounds (an
    open bound, such as a length's 0, is left to the scenario, whose message names it)."""
    m = flat_meta(key)
    kind = int if isinstance(m.default, int) and not isinstance(m.default, bool) else float
    out: dict[str, Any] = {}
    if m.low is not None and not m.low_open:
        out["min_value"] = kind(m.low)
    if m.high is not None and not m.high_open:
        out["max_value"] = kind(m.high)
    return out


RunRecord = store.StoredRun
log = logging.getLogger(__name__)
#: Characters of a message shown at most (an error quoting a user's file can be long).
MESSAGE_CHARS = 600


def scrubbed(text: object) -> str:
    """``text`` with the session's folder and the app's data folder named, not spelled out:
    the page never shows an absolute server folder."""
    out = str(text)
    sid = st.session_state.get("sid")
    if sid:
        out = scrub_paths(out, store.session_dir(sid).resolve(), "the session's folder")
        out = scrub_paths(out, store.session_dir(sid), "the session's folder")
    out = scrub_paths(out, store.data_dir().resolve(), "the app's folder")
    return scrub_paths(out, store.data_dir(), "the app's folder")


def message(text: object) -> str:
    """A message for the page built from text a user may control (an error quoting a file,
    a column, a run name): plain text, no server folders, at most :data:`MESSAGE_CHARS`."""
    return plain(scrubbed(text), MESSAGE_CHARS)


def shown_path(path: str | Path) -> str:
    """A run's or an upload's folder as the page names it: relative to the session."""
    return relative_to(path, store.session_dir(st.session_state.sid))


# ---------------------------------------------------------------------------- state
def host_config() -> AppConfig:
    """The host's settings (``GHMPC_APP_*``, docs/deploy.md); a bad one stops the page with a
    message naming it."""
    try:
        return load_config()
    except AppConfigError as exc:
        st.error(f"The app's settings are wrong, so it cannot run: {plain(exc)}. Tell the person "
                 "hosting it (docs/deploy.md lists the settings).")
        st.stop()
        raise  # st.stop() raised already; this keeps the type checkers informed


def session_id() -> str:
    """The browser session's id, kept in the address (``?session=``) so that a reload finds
    the session's runs folder again; a new one when the address has none (or a bad one)."""
    ss = st.session_state
    sid = ss.get("sid")
    if sid is None:
        given = st.query_params.get("session")
        if store.is_session_id(given):
            sid = given
        else:
            sid = store.new_session_id()
            if given is not None:
                ss.session_note = (f"The address names the session '{plain(given, 40)}', which is not one "
                                   "of this app's (32 hexadecimal digits): a new session was "
                                   "started.")
        ss.sid = sid
        store.remove_old_sessions(host_config().keep_days, keep=sid)
    if st.query_params.get("session") != sid:
        st.query_params["session"] = str(sid)
    return str(sid)


def client_id() -> str:
    """Who asks for runs, for the host's runs-per-client limit: the browser's IP address, so
    that a new tab (a new session id) does not queue more. Streamlit gives no address for a
    browser on the server itself (localhost; also every student behind a reverse proxy on the
    same machine): then the session stands for the client (docs/deploy.md, "Limits")."""
    try:
        ip = st.context.ip_address
    except Exception:  # noqa: BLE001 - no browser connection (AppTest, bare mode)
        ip = None
    return f"ip:{ip}" if ip else f"session:{st.session_state.sid}"


def init_state() -> None:
    ss = st.session_state
    first = "runs" not in ss
    if "economics" not in ss:  # a new page: the address may name the preset and heat source
        from_address(ss)
    for key, value in DEFAULTS.items():
        if key in ss:
            # Streamlit drops the state of a widget that a run does not draw (the place name
            # while "Where" is another mode); assigning it marks it as the app's own value
            ss[key] = ss[key]
        else:
            ss[key] = value
    for key in [k for k in ss if str(k).startswith(PER_RUN_WIDGETS)]:
        ss[key] = ss[key]  # likewise the widgets of a run that is not shown now
    sid = session_id()
    to_address(ss)
    # the session's runs in the pool, read from their folders (a reload finds them again)
    ss.jobs = pool.session_jobs(sid)
    ss.job = ss.jobs[0] if ss.jobs else None
    ss.setdefault("last_outcome", None)
    ss.setdefault("weather_path", None)
    ss.setdefault("weather_name", None)
    ss.setdefault("weather_hash", None)
    ss.setdefault("weather_upload_error", None)
    ss.setdefault("hidden_settings", {})
    ss.setdefault("scenario_message", None)
    if first:
        runs, problems = store.load_runs(sid)
        ss.runs = {r.label: r for r in runs}
        ss.store_problems = problems
        if runs:
            ss.compare_runs = [r.label for r in runs]
            ss.last_outcome = ("info", f"{len(runs)} earlier run(s) of this session were read "
                               "back from disk: see the Results tab.", None)


def from_address(ss: Any) -> None:
    """A new page's economics preset and heat source from the address (``?economics=``,
    ``?heat_source=``, written by :func:`to_address`), so that a reload keeps them; the
    preset sets its prices and limits. A value that is not one of the choices is ignored."""
    for key in ADDRESS_WIDGETS:
        given = st.query_params.get(key)
        if given in flat_meta(key).choice_names:
            ss[key] = given
    name = ss.get("economics", DEFAULTS["economics"])
    ss.update(preset_widget_values(name))
    ss.preset_values = preset_widget_values(name)


def to_address(ss: Any) -> None:
    """The economics preset and heat source in the address while they are not the defaults."""
    for key in ADDRESS_WIDGETS:
        value = ss.get(key)
        if value != DEFAULTS[key]:
            if st.query_params.get(key) != value:
                st.query_params[key] = str(value)
        elif key in st.query_params:
            del st.query_params[key]


def preset_chosen() -> None:
    """Economics selector callback: the widgets the preset governs take the new preset's
    values, but for those the user changed (a value other than the one the last preset set)."""
    ss = st.session_state
    new = preset_widget_values(ss.economics)
    before = ss.get("preset_values") or {}
    for key, value in new.items():
        if key not in before or ss.get(key) == before[key]:
            ss[key] = value
    ss.preset_values = new


def collect_finished_jobs() -> None:
    """Move the session's finished runs into its results (or keep their errors)."""
    ss = st.session_state
    for job in list(ss.get("jobs", [])):
        snap = job.snapshot()
        if snap.finished:
            ss.jobs.remove(job)
            _collect(job, snap)
    ss.job = ss.jobs[0] if ss.jobs else None


def _collect(job: pool.JobView, snap: jobs.JobSnapshot) -> None:
    ss = st.session_state
    rec = None
    if snap.status == jobs.DONE:
        try:
            rec = store.load_run(job.folder)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            snap = dataclasses.replace(snap, status=jobs.FAILED, error="its files could not be "
                                       f"read back: {type(exc).__name__}: {exc}")
    if rec is None:
        store.delete_folder(job.folder)  # an unfinished run's partial files
    else:
        pool.collected(job)  # the folder is now a stored run like any other
    if rec is not None:
        runs: dict[str, RunRecord] = ss.runs
        runs[snap.label] = rec
        # (a page opened after the run ended has read it back from disk already)
        ss.compare_runs = [k for k in ss.get("compare_runs", [])
                           if k in runs and k != snap.label] + [snap.label]
        ss.run_view = snap.label
        ss.last_outcome = ("success", f"Run {snap.label!r} finished in "
                           f"{jobs.format_seconds(snap.elapsed_s)} and was saved in "
                           f"{shown_path(rec.folder)}: see the Results tab.", None)
    elif snap.status == jobs.CANCELLED:
        ss.last_outcome = ("warning", f"Run {snap.label!r} {snap.error}.", None)
    else:
        if snap.details:  # the worker's traceback: for the host, not for the page
            log.error("run %s failed:\n%s", job.folder, snap.details)
        ss.last_outcome = ("error", f"Run {snap.label!r} failed: {snap.error}", None)


def delete_run(label: str) -> None:
    """Button callback: remove a run from the page and its folder from disk."""
    ss = st.session_state
    rec = ss.runs.pop(label, None)
    if rec is None:
        return
    store.delete_folder(rec.folder)
    ss.compare_runs = [k for k in ss.get("compare_runs", []) if k in ss.runs]
    if ss.get("run_view") == label:
        ss.pop("run_view", None)
    ss.last_outcome = ("info", f"Run {label!r} was deleted (its folder "
                       f"{shown_path(rec.folder)} too).", None)
    ss.runs_changed = True  # the sidebar and the Run button count the runs: the whole page


def delete_all_runs() -> None:
    """Button callback: delete every run of the session."""
    labels = list(st.session_state.runs)
    for label in labels:
        delete_run(label)
    st.session_state.last_outcome = ("info", f"Deleted the {len(labels)} run(s) of this "
                                     "session and their folders.", None)


def choice_from_state() -> layers.ActuatorChoice:
    ss = st.session_state
    return layers.ActuatorChoice(
        enabled=tuple(bool(ss[f"act_on_{a}"]) for a in ACTUATOR_NAMES),
        scale_pct=tuple(float(ss[f"act_scale_{a}"]) for a in ACTUATOR_NAMES),
    )


def start_iso() -> str:
    ss = st.session_state
    day = ss.start_date
    if isinstance(day, dt.datetime):
        day = day.date()
    if not isinstance(day, dt.date):
        day = DEFAULTS["start_date"]
    return f"{day.isoformat()}T{int(ss.start_hour):02d}:00:00Z"


def settings_from_state() -> RunSettings:
    """The scenario the widgets describe (raises :class:`ParameterError` for bad values)."""
    ss = st.session_state
    mode = ss.loc_mode
    place = ss.place.strip() if mode == "Place" and isinstance(ss.place, str) else None
    lat = lon = None
    if mode in ("Coordinates", "Weather file"):
        lat, lon = float(ss.latitude), float(ss.longitude)
    weather_file = ss.weather_path if mode == "Weather file" else None
    # the built-in weathers serve the modes without weather of their own
    dataset = ss.weather_dataset if mode in ("Offline default site", "Coordinates") else "auto"
    return layers.make_settings(
        controller=ss.controller, days=float(ss.days), dt=float(ss.dt), horizon=int(ss.horizon),
        horizon_hours=float(ss.horizon_hours),
        start=start_iso(), variant=ss.variant, co2_cost=bool(ss.co2_cost), solver=ss.solver,
        shape=ss.shape, length=float(ss.length), width=float(ss.width),
        wall_height=float(ss.wall_height),
        roof_tilt=float(ss.roof_tilt) if ss.shape in ("gable", "lean_to") else 0.0,
        azimuth=float(ss.azimuth), latitude=lat, longitude=lon, place=place or None,
        weather_file=weather_file, offline=not bool(ss.online), weather_dataset=dataset,
        forecast=ss.forecast, forecast_seed=int(ss.forecast_seed),
        seed_weight=float(ss.seed_weight), lettuce_price=float(ss.lettuce_price_eur_kg) / 1000.0,
        social_cost_co2=float(ss.social_cost_eur_t) / 1e6,
        price_override=float(ss.price_override) if ss.price_override_on else None,
        co2_max=float(ss.co2_max), t_air_min=float(ss.t_air_min), t_air_max=float(ss.t_air_max),
        rh_max=float(ss.rh_max), limit_cost=bool(ss.limit_cost),
        **{f"price_{k}": float(ss[f"price_{k}"]) for k in LIMIT_KEYS},
        economics=ss.economics, heat_source=ss.heat_source,
        co2_dosing_stop=bool(ss.co2_dosing_stop), co2_vent_max=float(ss.co2_vent_max),
        # the NMPC's derivatives compiled when a C compiler exists (about 2x faster solves)
        jit=_have_compiler(),
        # settings of a loaded scenario that no widget shows (corrections, ...)
        **ss.get("hidden_settings", {}),
    )


def horizon_grid(s: Any) -> str:
    """The MPC's horizon in words (its intervals and hours) of settings or session state."""
    from ghmpc.control.nmpc.settings import MPCSettings

    try:
        return MPCSettings(horizon=int(s.horizon), dt=float(s.dt),
                           horizon_hours=float(s.horizon_hours)).describe_grid()
    except GhmpcError as exc:  # the control layer's check names the bad value
        return plain(message(exc))


def _have_compiler() -> bool:
    from ghmpc.ocp.codegen import find_compiler

    return find_compiler() is not None


# ---------------------------------------------------------------------------- cached work
# What a page run draws is computed once per process for its inputs and kept (st.cache_resource:
# the objects are shared, never copied, and no page changes them), so that a page run that
# changes one widget recomputes only what that widget touches.
#: Settings the location preview (layer 2) does not depend on: a change of one draws layer 2
#: from the cache (tests/app/test_app_helpers.py checks that the preview stays the same).
PREVIEW_IGNORES = ("controller", "horizon", "co2_cost", "solver", "transcription", "jit",
                   "seed_weight", "lettuce_price", "social_cost_co2", "co2_max", "t_air_min",
                   "t_air_max", "rh_max", "limit_cost", *(f"price_{k}" for k in LIMIT_KEYS),
                   "forecast", "forecast_seed", "co2_dosing_stop", "co2_vent_max", "horizon_hours")
#: Finished runs whose figures and tables the server process keeps, over all sessions.
RUN_VIEWS = 16


def preview_key(s: RunSettings) -> str:
    """The settings the location preview depends on, as the key of its cache."""
    values = {k: v for k, v in s.to_dict().items() if k not in PREVIEW_IGNORES}
    return json.dumps(values, sort_keys=True)


@st.cache_resource(max_entries=32, show_spinner=False)
def cached_preview(key: str) -> layers.LocationPreview:
    """The location preview of the settings :func:`preview_key` made ``key`` of."""
    s = RunSettings.from_dict(json.loads(key))
    model = layers.build_app_model(s, layers.ActuatorChoice())
    return layers.location_preview(s, model)


@st.cache_resource(max_entries=32, show_spinner=False)
def preview_figures(key: str) -> dict[str, Any]:
    """Layer 2's charts of :func:`cached_preview`'s preview."""
    preview = cached_preview(key)
    return {"weather": charts.weather_figure(preview.weather.weather),
            "poa": charts.irradiance_figure(preview.direct, preview.diffuse),
            "econ": charts.economics_figure(preview.times, preview.price,
                                            preview.carbon_intensity)}


@st.cache_resource(max_entries=32, show_spinner=False)
def structure_view(shape: str, length: float, width: float, wall_height: float, roof_tilt: float,
                   azimuth: float, variant: str
                   ) -> tuple[Geometry, dict[str, float], Any, pd.DataFrame]:
    """Layer 1's greenhouse (:func:`ghmpc.app.layers.build_geometry`; its errors are raised,
    not kept), its derived quantities, plan and end view, and surfaces."""
    geo = layers.build_geometry(shape, length, width, wall_height, roof_tilt, azimuth, variant)
    return (geo, layers.derived_quantities(geo), charts.house_plan_figure(geo),
            layers.surfaces_table(geo))


@st.cache_resource(max_entries=32, show_spinner=False)
def house_3d(geo: Geometry) -> Any:
    """Layer 1's 3-D view, drawn only when asked for (a browser without a graphics card draws
    it in software: about 0.6 s more a change, ``benchmarks/bench_app_draw.py``)."""
    return charts.house_figure(geo)


@dataclasses.dataclass(frozen=True)
class RunView:
    """What the Results tab draws of one finished run, computed once from its files."""

    drawn_rows: int
    rows: int
    figures: dict[str, Any]
    kpis: pd.DataFrame
    physical: pd.DataFrame
    solver: pd.DataFrame
    plausibility: pd.DataFrame | None
    explanation: str
    shadow: pd.DataFrame | None  # the steps with a binding limit
    shadow_steps: int
    limit_summary: pd.DataFrame
    steps: pd.DataFrame  # per step, every limit's state and excess
    active_steps: pd.DataFrame  # the steps where a limit is violated or just met


@st.cache_resource(max_entries=RUN_VIEWS, show_spinner=False)
def run_view(folder: str, stamp: float, _rec: RunRecord) -> RunView:
    """The figures and tables of the run in ``folder`` (its trajectory written at ``stamp``):
    made on the first page run that shows it, then kept."""
    rec = _rec
    s, k, frame = rec.settings, rec.kpis, rec.frame
    drawn, model, limits = charts.thin(frame), rec.model, s.limits
    figures = {"growth": charts.growth_figure(drawn, model),
               "climate": charts.climate_figure(drawn, limits),
               "act": charts.actuation_figure(drawn, model.actuators.specs),
               "energy": charts.energy_figure(frame, model, s.dt, k["physical"])}
    if registry.get(s.controller).has_solver:
        figures["solver"] = charts.solver_figure(drawn)
    shadow = explain.shadow_prices(frame, s.dt)
    binding = None
    if shadow is not None:
        values = [c for c in shadow.columns if c != "time"]
        binding = shadow[(shadow[values] > 0).any(axis=1)]
    steps = explain.soft_limit_steps(frame, limits)
    figures["limits"] = charts.soft_limit_figure(steps)
    state_cols = [c for c in steps.columns if c.endswith(": state")]
    section = k.get("plausibility")
    return RunView(
        drawn_rows=len(drawn), rows=len(frame), figures=figures, kpis=kpi_table(k),
        physical=pd.DataFrame({"value": [float(k[sec][key]) for sec, key, _ in PHYSICAL_ROWS]},
                              index=pd.Index([lab for _, _, lab in PHYSICAL_ROWS], name="KPI")),
        solver=_solver_table(k.get("solver", {})),
        plausibility=plausibility_table(section).reset_index() if section else None,
        explanation=explain.explanation_text(limits, multipliers=shadow is not None),
        shadow=binding, shadow_steps=0 if shadow is None else len(shadow),
        limit_summary=explain.soft_limit_summary(frame, limits, s.dt), steps=steps,
        active_steps=steps[(steps[state_cols] != "inactive").any(axis=1)])


@st.cache_resource(max_entries=RUN_VIEWS, show_spinner=False)
def comparison_view(runs: tuple[tuple[str, str, float], ...], _recs: tuple[RunRecord, ...]
                    ) -> tuple[pd.DataFrame, Any]:
    """The league table and the overlaid chart of ``runs`` (label, folder, trajectory stamp)."""
    chosen = dict(zip((label for label, _, _ in runs), _recs, strict=True))
    return (league_cells({k: r.kpis for k, r in chosen.items()}),
            charts.comparison_figure({k: charts.thin(r.frame) for k, r in chosen.items()},
                                     _recs[0].model))


@st.cache_data(max_entries=64, show_spinner=False, ttl=600)
def cached_geocode(name: str, offline: bool) -> tuple[dict[str, Any] | None, dict[str, Any] | str]:
    """``(location fields, meta)`` or ``(None, error message)`` (errors are cached too)."""
    from dataclasses import asdict

    from ghmpc.data import sources

    try:
        loc, meta = sources.geocode(name, offline=offline)
    except GhmpcError as exc:
        return None, str(exc)
    return asdict(loc), meta.to_dict()


def guarded(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """Run a page section; show any error in it instead of breaking the page."""
    try:
        return fn(*args, **kwargs)
    except GhmpcError as exc:
        st.error(message(exc))
    except Exception as exc:  # noqa: BLE001 - the page must survive anything
        # the traceback names server files: it goes to the server's log, not to the page
        log.exception("page section %s failed", getattr(fn, "__name__", fn))
        st.error(f"Unexpected error in this part of the page ({type(exc).__name__}); the "
                 "details are in the server's log. Other parts of the page still work.")
    return None


# ---------------------------------------------------------------------------- lessons
def lesson_links(layer: str) -> None:
    """The lessons that explain a layer: inline in education mode, else collapsed."""
    for key in lessons.LAYER_LESSONS.get(layer, ()):
        title = lessons.LESSONS[key]
        if st.session_state.education:
            with st.container(border=True):
                st.markdown(lessons.lesson_text(key))
        else:
            with st.expander(f"📖 Lesson: {title}"):
                st.markdown(lessons.lesson_text(key))


# ---------------------------------------------------------------------------- layer 1
def layer_structure() -> Geometry | None:
    st.subheader("1 · Structure")
    st.caption("Shape and size of the greenhouse. Derived quantities update as you type.")
    ss = st.session_state
    c1, c2, c3 = st.columns(3)
    shapes = flat_meta("shape").choice_labels
    c1.selectbox(label_of("shape"), SHAPES, key="shape", format_func=lambda s: shapes.get(s) or s)
    c2.number_input(label_of("length"), key="length", step=1.0, format="%.2f",
                    **bounds_of("length"))
    c3.number_input(label_of("width"), key="width", step=1.0, format="%.2f",
                    **bounds_of("width"))
    c1.number_input(label_of("wall_height"), key="wall_height", step=0.5, format="%.2f",
                    **bounds_of("wall_height"))
    if ss.shape in ("gable", "lean_to"):
        c2.number_input(label_of("roof_tilt"), key="roof_tilt", step=1.0, format="%.1f",
                        **bounds_of("roof_tilt"))
    else:
        c2.caption("Roof tilt: " + ("flat roof (0°)" if ss.shape == "flat"
                                     else "set by the arch (8 facets)"))
    c3.number_input(label_of("azimuth") + " (N = 0, E = 90)", key="azimuth", step=5.0,
                    format="%.1f", **bounds_of("azimuth"))
    if ss.variant == "faithful" and ss.shape != "gable":
        st.warning("The faithful variant only has the gable shape; choose 'corrected' in "
                   "layer 4 for other shapes.")
    try:
        geo, derived, house, surfaces = structure_view(
            ss.shape, float(ss.length), float(ss.width), float(ss.wall_height),
            float(ss.roof_tilt) if ss.shape in ("gable", "lean_to") else 0.0,
            float(ss.azimuth), ss.variant)
    except GhmpcError as exc:
        st.error(f"Structure: {message(exc)}")
        return None
    cols = st.columns(len(derived))
    for col, (name, value) in zip(cols, derived.items(), strict=True):
        col.metric(name, f"{value:,.2f}")
    left, right = st.columns([3, 2])
    with left:
        if st.toggle("3-D view", key="house_view_3d",
                     help="Turn the house around in 3-D (slower to draw on a computer "
                          "without a graphics card)."):
            st.plotly_chart(house_3d(geo), key="house_3d")
        else:
            st.plotly_chart(house, key="house_plan")
    with right:
        st.markdown("**Cover surfaces**")
        st.dataframe(surfaces, hide_index=True, key="surfaces_table")
        if geo.faithful:
            st.caption("Faithful variant: the reference's geometry formulas (roof slant over "
                       "the full width, 1.5 × L·W·H volume).")
    lesson_links("structure")
    return geo


# ---------------------------------------------------------------------------- layer 2
def _weather_removed() -> None:
    """Uploader callback: the user removed the file (or chose another)."""
    ss = st.session_state
    if ss.get("weather_upload") is None:
        ss.weather_path = ss.weather_name = ss.weather_hash = ss.weather_upload_error = None
        free_uploads()


def weather_files_in_use() -> list[str]:
    """The weather files the session still needs: the one chosen and those of its queued or
    running runs."""
    ss = st.session_state
    used = [ss.weather_path] if ss.get("weather_path") else []
    for job in ss.get("jobs", []):
        try:
            spec = json.loads((job.folder / pool.JOB_FILE).read_text())
        except (OSError, ValueError):
            continue
        if spec.get("settings", {}).get("weather_file"):
            used.append(str(spec["settings"]["weather_file"]))
    return used


def free_uploads() -> None:
    """Remove the session's uploaded files that nothing needs any more (its finished runs
    keep their scenario; the upload quota counts only what stays)."""
    store.free_uploads(st.session_state.sid, keep=weather_files_in_use())


def _upload_widget() -> None:
    ss = st.session_state
    up = st.file_uploader(f"Weather CSV (at most {layers.MAX_UPLOAD_BYTES // 2**20} MB)",
                          type=["csv"], key="weather_upload", on_change=_weather_removed)
    st.caption("Columns: `time` (ISO 8601, UTC unless an offset is given), `temp_air` °C, "
               "`relative_humidity` %, `wind_speed` m/s, `ghi`, `dni`, `dhi` W/m², optionally "
               "`cloud_cover` %. Give the file's site as coordinates below.")
    if up is not None:
        data = up.getvalue()
        digest = hashlib.sha256(data).hexdigest()
        if digest != ss.weather_hash:
            ss.weather_hash, ss.weather_name = digest, up.name
            ss.weather_path = None
            free_uploads()  # the file it replaces, unless a queued run reads it
            folder = None
            try:
                cfg = host_config()
                store.check_space(ss.sid, len(data), cfg.upload_mb, cfg.disk_mb)
                folder = store.upload_dir(ss.sid, digest)
                ss.weather_path = str(layers.save_upload(data, folder, name=up.name))
                ss.weather_upload_error = None
            except GhmpcError as exc:
                if folder is not None:  # a rejected file leaves nothing behind
                    store.delete_folder(folder)
                ss.weather_upload_error = str(exc)
    if ss.weather_upload_error:
        st.error(f"Weather file rejected: {message(ss.weather_upload_error)}")
    elif ss.weather_path:
        name = plain(ss.weather_name or Path(ss.weather_path).name)
        st.success(f"Weather file '{name}' accepted." if up is not None else
                   f"Using the weather file '{name}' given before.")


def layer_location(geo: Geometry | None) -> layers.LocationPreview | None:
    st.subheader("2 · Location and data")
    ss = st.session_state
    c1, c2, c3 = st.columns([2, 1, 1])
    c1.radio("Where", LOCATION_MODES, key="loc_mode", horizontal=True)
    c2.date_input("Start date", key="start_date", min_value=dt.date(1940, 1, 1),
                  max_value=dt.date(2099, 12, 31))
    c3.number_input("Start hour [UTC]", key="start_hour", min_value=0, max_value=23, step=1)
    st.toggle("Online data (Open-Meteo, grid and price APIs; falls back to offline defaults)",
              key="online")
    mode = ss.loc_mode
    # what the controller plans on; the plant always lives the actual weather
    kinds = layers.forecast_kinds(bool(ss.online), mode == "Place")
    f1, f2 = st.columns([3, 1])
    if ss.forecast not in kinds:
        f1.warning(f"Forecast '{ss.forecast}' needs the online toggle and a place name; "
                   "the controller now plans on a perfect forecast.")
        ss.forecast = "perfect"
    f1.selectbox(label_of("forecast") + " (the greenhouse always lives the actual weather; "
                 "see the lesson on forecasts)", kinds, key="forecast",
                 format_func=lambda k: FORECAST_LABELS.get(k, k))
    if ss.forecast == "noisy":
        f2.number_input(label_of("forecast_seed"), key="forecast_seed", step=1,
                        **bounds_of("forecast_seed"))
    place_ok = True
    if mode == "Place":
        st.text_input("Place name (e.g. 'Bratislava' or 'Valencia, ES')", key="place")
        name = ss.place.strip() if isinstance(ss.place, str) else ""
        loc, meta = cached_geocode(name, not ss.online) if name else (None, "type a place name.")
        place_ok = loc is not None
        if loc is None:
            # one message: the geocoder's, with its "did you mean" from the same list
            st.error(f"Place: {message(meta)}")
        else:
            st.success(f"{plain(loc['name'])} ({plain(loc['country'])}): {loc['latitude']:.3f}° N, "
                       f"{loc['longitude']:.3f}° E, {loc['altitude']:.0f} m")
            st.caption("Place from: " + message(layers.describe_source(meta)))
        if not ss.online:
            from ghmpc.data.geocoding import offline_description

            st.caption("Offline: places known without the network — " + offline_description())
    if mode in ("Offline default site", "Coordinates"):
        st.selectbox(label_of("weather_dataset"), tuple(OFFLINE_WEATHER_LABELS), key="weather_dataset",
                     format_func=lambda k: OFFLINE_WEATHER_LABELS.get(k, k))
    if mode in ("Coordinates", "Weather file"):
        if mode == "Weather file":
            _upload_widget()
        a, b = st.columns(2)
        a.number_input(label_of("latitude"), key="latitude", step=0.5, format="%.4f",
                       **bounds_of("latitude"))
        b.number_input(label_of("longitude"), key="longitude", step=0.5, format="%.4f",
                       **bounds_of("longitude"))
        if mode == "Coordinates":
            st.info("With coordinates alone the run uses the offline default weather (the "
                    "runner fetches online weather only for a place name); give a weather file "
                    "for your site's own data.")
        elif not ss.weather_path:
            st.info("Upload a weather file to use it; until then the run has none.")
    if geo is None:
        st.info("Fix the structure (layer 1) to see sunlight on its surfaces.")
        return None
    if mode == "Weather file" and not ss.weather_path:
        return None
    if not place_ok:
        return None  # the place's error is above; the preview would only repeat it
    try:
        s = settings_from_state()
    except GhmpcError as exc:
        st.error(f"Cannot show the data until the settings are valid: {message(exc)}")
        return None
    with st.spinner("Loading weather, prices and carbon intensity ..."):
        key = preview_key(s)
        preview, figures = cached_preview(key), preview_figures(key)
    w = preview.weather
    st.markdown(f"**Site used for weather and sun:** {plain(w.location.name)} "
                f"({w.location.latitude:.2f}° N, {w.location.longitude:.2f}° E) — "
                f"{s.days:g} days from {s.start}")
    note = layers.offline_site_note(w, s)
    if note:
        st.warning(message(note))
    for src in data_sources.fetched_sources():  # the sources with an online and offline form
        used = preview.sources.get(src.supplies)
        if isinstance(used, SourceMeta) and used.fallback_used and ss.online:
            st.warning(f"{src.supplies.replace('_', ' ')}: online source not used — "
                       f"{message(used.fallback_reason)}")
    st.plotly_chart(figures["weather"], key="weather_chart")
    st.caption(message(layers.source_caption("weather", preview.sources)))
    st.plotly_chart(figures["poa"], key="poa_chart")
    st.caption("Sunlight per surface: pvlib solar position and isotropic-sky transposition "
               f"({preview.sources.get('disturbances', {}).get('irradiance', '')}), computed "
               f"for {w.location.name}.")
    st.plotly_chart(figures["econ"], key="econ_chart")
    st.caption(message(layers.source_caption("price", preview.sources)))
    st.caption(message(layers.source_caption("carbon_intensity", preview.sources)))
    for name in preview.signals:  # the gas price of a boiler
        st.caption(message(layers.source_caption(name, preview.sources)))
    lesson_links("location")
    return preview


# ---------------------------------------------------------------------------- layer 3
def layer_actuators(geo: Geometry | None, preview: layers.LocationPreview | None) -> None:
    st.subheader("3 · Actuators")
    ss = st.session_state
    st.caption("Each actuator is sized from the house volume; switch it off or scale its "
               "maximum (0–200 % of the auto-sized value).")
    # the preset bound now: AppTest calls format_func outside the script run
    st.selectbox(label_of("heat_source"), flat_meta("heat_source").choice_names,
                 key="heat_source", format_func=partial(heat_source_label, economics=ss.economics))
    specs = layers.installed_actuators(ss.economics, ss.heat_source)
    st.caption(f"Installed: {specs[1].label} for heat and {specs[3].label} for CO2 (the CO2 "
               f"source is the {ss.economics} preset's, layer 4).")
    cols = st.columns(len(ACTUATOR_NAMES))
    # the keys are the input slots' (heater, co2): a choice stays with its slot
    for col, name, spec in zip(cols, ACTUATOR_NAMES, specs, strict=True):
        with col:
            st.checkbox(spec.label, key=f"act_on_{name}")
            st.slider(f"{spec.label} size [%]", min_value=0,
                      max_value=int(layers.MAX_SCALE_PCT), step=5, key=f"act_scale_{name}",
                      disabled=not ss[f"act_on_{name}"])
    if geo is None:
        st.info("Fix the structure (layer 1) to size the actuators.")
        return
    choice = choice_from_state()
    if ss.price_override_on:
        price, price_src = float(ss.price_override), "your price override"
    elif preview is not None:
        price, price_src = float(preview.price.mean()), "mean of the location's price series"
    else:
        price, price_src = DEFAULT_PRICE, "ghmpc default price"
    if preview is not None:
        ci, ci_src = float(preview.carbon_intensity.mean()), "mean of the location's series"
        signals = {k: float(v.mean()) for k, v in preview.signals.items()}
        signal_src = "mean of the location's series"
    else:
        ci, ci_src = DEFAULT_CARBON_INTENSITY, "ghmpc default"
        signals, signal_src = {gas.NAME: gas.DEFAULT_GAS_PRICE}, "ghmpc default"
    auto = size_actuators(geo, specs)
    table = layers.actuator_table(auto, choice, price, ci, float(ss.social_cost_eur_t) / 1e6,
                                  signals)
    total = table.iloc[-1]
    m1, m2, m3, m4 = st.columns(4)
    m1.metric("Power at full output [kW]", f"{total['power at 100 % [kW]']:,.1f}")
    m2.metric("Cost per hour at full output [EUR/h]", f"{total['cost at 100 % [EUR/h]']:,.2f}")
    m3.metric("Emissions per hour [kg CO2e/h]", f"{total['emissions at 100 % [kg CO2e/h]']:,.1f}")
    m4.metric("Social cost per hour [EUR/h]", f"{total['social cost at 100 % [EUR/h]']:,.2f}")
    # a static table wraps to the page's width (no columns cut off); the Total row leaves the
    # maxima, which have different units, empty
    st.table(layers.actuator_display(table).set_index("actuator"))
    others = [carrier_text(spec, signals, signal_src) for spec in specs
              if spec.carrier != "electricity"]
    st.caption(f"At {price:.4f} EUR/kWh ({message(price_src)}) and {ci:.0f} gCO2eq/kWh ({message(ci_src)})"
               + "".join(f"; {text}" for text in others) + ". "
               "Units of the maxima: " + ", ".join(f"{spec.label} {spec.unit}"
                                                   for spec in specs) + ".")
    lesson_links("actuators")


def carrier_text(spec: Any, signals: dict[str, float], source: str) -> str:
    """How the actuator caption prices an actuator that draws no electricity: ``Gas boiler:
    gas at 0.0400 EUR/kWh (source)``, ``Pure CO2 supply: bought at 0.10 EUR/kg, 0 gCO2eq/kg``."""
    carrier = CARRIERS[spec.carrier]
    if isinstance(carrier.price, str):
        price = signals.get(carrier.price, float("nan"))
        what = f"{carrier.price.replace('_', ' ')} {price:.4f} EUR/{carrier.unit} ({source})"
    else:
        what = f"bought at {carrier.price:.2f} EUR/{carrier.unit}"
    if not isinstance(carrier.intensity, str):
        what += f", {carrier.intensity:g} gCO2eq/{carrier.unit}"
    return f"{spec.label}: {what}"


# ---------------------------------------------------------------------------- layer 4
def layer_control() -> RunSettings | None:
    st.subheader("4 · Control")
    ss = st.session_state
    c1, c2, c3 = st.columns(3)
    controllers = registry.labels()
    no_solver = not registry.has_solver(ss.controller)
    c1.selectbox(label_of("controller"), tuple(controllers), key="controller",
                 format_func=lambda c: f"{c} — {controllers[c]}" if c in controllers else c)
    solvers = flat_meta("solver").choice_labels
    c1.selectbox(label_of("solver"), layers.APP_SOLVERS, key="solver",
                 format_func=lambda c: f"{c} — {solvers[c]}" if solvers.get(c) else c,
                 disabled=no_solver)
    c1.selectbox(label_of("variant"), ("corrected", "faithful"), key="variant")
    c2.number_input(label_of("days") + f" (at most {host_config().max_days:g})", key="days",
                    step=0.25, format="%.3f", min_value=0.0)
    c2.number_input(label_of("dt"), key="dt", step=30.0, format="%.0f", **bounds_of("dt"))
    c2.number_input(label_of("horizon"), key="horizon", step=1, disabled=no_solver,
                    **bounds_of("horizon"))
    c2.number_input(label_of("horizon_hours"), key="horizon_hours", step=6.0, format="%.0f",
                    disabled=no_solver, **bounds_of("horizon_hours"),
                    help="0: the horizon is its steps alone. More: after them, hourly "
                         "intervals up to this many hours, so that the plan sees the day's "
                         "sun and prices (each step costs more).")
    c2.caption(f"Look-ahead: {horizon_grid(ss)}.")
    c3.toggle(label_of("co2_cost"), key="co2_cost", disabled=no_solver)
    c3.selectbox(label_of("economics"), tuple(PRESETS), key="economics",
                 format_func=preset_label, on_change=preset_chosen,
                 help="Sets the lettuce price, the social cost of CO2, the limits it names "
                      "and the heat and CO2 sources (layer 3); a value you changed here stays.")
    c3.number_input("Social cost of CO2 [EUR/t]", key="social_cost_eur_t", step=50.0,
                    min_value=0.0)
    c3.number_input("Lettuce price [EUR/kg fresh]", key="lettuce_price_eur_kg", step=0.1,
                    min_value=0.0)
    c3.caption(message(preset_sources(ss.economics, float(ss.lettuce_price_eur_kg),
                                      float(ss.social_cost_eur_t))))
    c3.checkbox("Override the electricity price", key="price_override_on")
    if ss.price_override_on:
        c3.number_input(label_of("price_override"), key="price_override", step=0.01,
                        format="%.4f", **bounds_of("price_override"))
    st.markdown("**Limits and what a violation costs** (every controller is charged this "
                "limit cost in its KPIs; the MPC minimises it)")
    for col, (limit, price, step, price_step) in zip(st.columns(4), LIMIT_WIDGETS, strict=True):
        col.number_input(label_of(limit), key=limit, step=step, **bounds_of(limit))
        col.number_input(label_of(price), key=price, step=price_step, **bounds_of(price))
    st.toggle(label_of("limit_cost"), key="limit_cost", disabled=no_solver,
              help="Off: the MPC ignores the limits (the KPIs still charge them).")
    d1, d2 = st.columns([3, 2])
    d1.toggle(label_of("co2_dosing_stop"), key="co2_dosing_stop", disabled=no_solver,
              help="On: the MPC stops dosing CO2 at the CO2 limit, a bound rather than a "
                   "price (the rule controller doses only below its own set point).")
    d2.number_input(label_of("co2_vent_max"), key="co2_vent_max", step=5.0,
                    disabled=no_solver or not ss.co2_dosing_stop, **bounds_of("co2_vent_max"),
                    help="With the dosing stop: above this ventilation signal the MPC's dosing is cut "
                         "back, to 1 % at full ventilation (CO2 dosed into vented air leaves "
                         "with it); 100 turns it off.")
    with st.expander("More"):
        st.number_input(label_of("seed_weight"), key="seed_weight", step=10.0,
                        **bounds_of("seed_weight"))
    hidden = ss.get("hidden_settings") or {}
    if hidden:
        h1, h2 = st.columns([4, 1])
        h1.info("Kept from the loaded scenario (no widget shows them): "
                + ", ".join(f"{plain(k)} = {plain(repr(v))}" for k, v in hidden.items()))
        h2.button("Drop them", key="drop_hidden", on_click=lambda: ss.update(hidden_settings={}))
    try:
        s = settings_from_state()
    except GhmpcError as exc:
        st.error(f"Control: {message(exc)}")
        return None
    steps_txt = f"{s.n_steps} steps of {s.dt:g} s"
    if registry.has_solver(s.controller):
        steps_txt += f", one optimisation over {horizon_grid(s)} each"
    st.caption(f"The run: {s.days:g} days from {s.start}, {steps_txt}.")
    return s


def preset_sources(name: str, lettuce_eur_kg: float, social_eur_t: float) -> str:
    """The caption of the economics selector: where the lettuce price and the social cost of
    CO2 come from (a value other than the preset's is named as the scenario's own, as the
    reports name it: :func:`~ghmpc.control.presets.social_cost_note`)."""
    own = lettuce_eur_kg == preset_widget_values(name)["lettuce_price_eur_kg"]
    lettuce = preset(name).lettuce_source if own else "set in the scenario, lettuce_price"
    return (f"Economics '{name}': lettuce {lettuce_eur_kg:g} EUR/kg fresh ({lettuce}); "
            f"social cost of CO2 {social_cost_note(name, social_eur_t / 1e6)}.")


def run_controls(s: RunSettings | None, geo: Geometry | None) -> None:
    ss = st.session_state
    cfg = host_config()
    held: list[pool.JobView] = ss.jobs
    busy = len(held) >= cfg.max_jobs
    st.text_input("Run name (optional)", key="run_label", max_chars=40)
    if len(ss.runs) + len(held) >= cfg.max_results:
        st.warning(f"This session keeps at most {cfg.max_results} runs: delete one in the "
                   "Results tab to run again.")
        busy = True
    problems = []
    if geo is None:
        problems.append("the structure (layer 1)")
    if s is None:
        problems.append("the control settings (layer 4)")
    if s is not None and ss.loc_mode == "Weather file" and not ss.weather_path:
        problems.append("the weather file (layer 2)")
    if problems:
        st.warning("Fix " + " and ".join(problems) + " to run.")
    elif not busy:
        refusal = pool.get_pool(cfg).refusal(ss.sid, client_id())
        if refusal:
            st.warning(f"Not now: {refusal}.")
            busy = True
    # the run is queued in the button's callback, before the script runs: one page run
    # answers the click (a rerun after it would double the server's work at a class's click)
    st.button("▶ Run", key="run_button", type="primary", disabled=busy or bool(problems),
              on_click=run_clicked)
    # a cancel is said by the page run the click starts (not by the next refresh)
    for job in held:
        if job.cancel_requested:  # also when it has just stopped: the bar says how it ended
            snap = job.snapshot()
            st.caption(f"Cancelling '{plain(job.label)}': " + ("it leaves the queue."
                       if snap.status == jobs.QUEUED else "it stops after the current step."))
    # the bars at the top of the page are out of view from the button: the runs' state is
    # also here, refreshed as often as they are
    st.fragment(run_every=ss.get("poll_every"))(run_status)()
    if len(held) >= cfg.max_jobs:
        st.caption(f"A session holds at most {cfg.max_jobs} queued or running run(s) "
                   "(set by the host): Run is enabled again when one ends.")
    st.caption(f"Runs go to {cfg.where}, first come first served, one session's second run "
               "after everyone's first.")


def run_status() -> None:
    """Under the Run button, each held run: queued (place, expected wait), or running (phase,
    step, a bar), or being cancelled."""
    for job in st.session_state.get("jobs", []):
        snap = job.snapshot()
        if job.cancel_requested or snap.finished:  # a cancel is said outside (run_controls)
            continue
        elif snap.status == jobs.QUEUED:
            where = (f"place {snap.place} of {snap.queued}, expected wait "
                     f"{jobs.format_seconds(snap.wait_s)}" if snap.place else "joining the queue")
            st.caption(f"⏳ '{plain(job.label)}' is queued: {where}.")
        else:
            step = f", step {snap.done} of {snap.total}" if snap.total else ""
            st.caption(f"▶ '{plain(job.label)}' is running: {plain(snap.phase)}{step}.")
            st.progress(snap.fraction)


def run_clicked() -> None:
    """Run button callback: queue the run the widgets describe (the button is enabled only
    when they describe a valid one; a value changed since is checked again here)."""
    ss = st.session_state
    cfg = host_config()
    if len(ss.get("jobs", [])) >= cfg.max_jobs:
        return
    try:
        s = settings_from_state()
    except GhmpcError as exc:
        ss.last_outcome = ("error", f"Not run: {exc}", None)
        return
    start_job(s, choice_from_state(), cfg)


def start_job(s: RunSettings, choice: layers.ActuatorChoice, cfg: AppConfig | None = None) -> None:
    """Queue a run of ``s`` in the run pool (a message on the page when the session is full)."""
    ss = st.session_state
    cfg = host_config() if cfg is None else cfg
    try:
        store.check_space(ss.sid, 0, cfg.upload_mb, cfg.disk_mb)
    except GhmpcError as exc:
        ss.last_outcome = ("error", f"Not run: {exc}", None)
        return
    number = store.next_number(ss.sid)
    base = run_name(ss.run_label) if isinstance(ss.run_label, str) else ""
    if not base:
        base = s.controller + ("" if not registry.has_solver(s.controller) or s.co2_cost
                               else " (money only)")
        if s.forecast != "perfect":  # side by side with a perfect-forecast run: its value
            base += f" [{s.forecast}]"
        if s.economics.preset != DEFAULTS["economics"]:  # likewise the economics preset
            base += f" [{s.economics.preset}]"
    label = f"#{number} {base}"
    folder = store.new_run_dir(ss.sid, number, label)
    try:
        view = pool.get_pool(cfg).submit(folder, ss.sid, label, number, s.to_dict(),
                                         choice.to_dict(), s.n_steps, s.controller,
                                         client=client_id())
    except GhmpcError as exc:  # the session's queue is full
        store.delete_folder(folder)
        ss.last_outcome = ("error", f"Run {label!r} was not queued: {exc}", None)
        return
    ss.jobs = [*ss.get("jobs", []), view]
    ss.job = ss.jobs[0]
    ss.last_outcome = None
    if ss.get("scenario_message") and ss.scenario_message[0] == "error":
        ss.scenario_message = None  # about a file given up on: it is not what runs


# ---------------------------------------------------------------------------- progress
def progress_panel() -> None:
    ss = st.session_state
    held: list[pool.JobView] = ss.get("jobs", [])
    if not held:
        outcome = ss.get("last_outcome")
        if outcome:
            kind, text, _details = outcome  # a traceback went to the server's log
            getattr(st, kind)(message(text))
        return
    snaps = [job.snapshot() for job in held]
    # the bars first: a Cancel click is seen only where its button is drawn, and a rerun
    # before that would drop it (a click as the run left the queue was lost)
    for n, (job, snap) in enumerate(zip(held, snaps, strict=True)):
        job_bar(job, snap, "cancel_button" if n == 0 else f"cancel_button_{job.number}")
    # a finished run, or a run that left the queue (the bar was drawn every 3 s while it
    # waited, and would notice its end up to 3 s late): the whole page again
    if any(snap.finished for snap in snaps) or poll_every(snaps) != ss.get("poll_every"):
        st.rerun()


def poll_every(snaps: list[jobs.JobSnapshot]) -> float | None:
    """Seconds between two refreshes of the job bars: every second while a run of the session
    runs, every 3 s while its runs only wait in the queue (thirty waiting pages cost the server
    less), never without runs."""
    if any(snap.status == jobs.RUNNING for snap in snaps):
        return 1.0
    return 3.0 if snaps else None


def job_bar(job: pool.JobView, snap: jobs.JobSnapshot, key: str) -> None:
    """One job's bar: its place in the queue and expected wait, or its phase, step and times."""
    c1, c2, c3 = st.columns([1, 1, 1])
    if snap.status == jobs.QUEUED:
        where = (f"place {snap.place} of {snap.queued}" if snap.place else "joining the queue")
        st.progress(0.0, text=plain(f"{snap.label}: {snap.phase if snap.cancelling else 'queued, ' + where}"))
        c1.metric("Place in the queue", f"{snap.place} of {snap.queued}" if snap.place else "—")
        c2.metric("Expected wait", "leaving" if snap.cancelling else
                  jobs.format_seconds(snap.wait_s))
    else:
        text = f"{snap.label}: {snap.phase}"
        if snap.total:
            text += f" — step {snap.done} of {snap.total}"
        st.progress(snap.fraction, text=plain(text))
        c1.metric("Elapsed", jobs.format_seconds(snap.elapsed_s))
        if snap.cancelling:
            remaining = "stopping"
        elif snap.remaining_s is None:
            remaining = "after 2 steps"  # the estimate needs the time of a step
        else:
            remaining = jobs.format_seconds(snap.remaining_s)
        c2.metric("Remaining (estimate)", remaining)
    if c3.button("✖ Cancel", key=key, disabled=snap.cancelling):
        job.cancel()
        st.rerun()  # the whole page, so that every part of it says "cancelling" at once


# ---------------------------------------------------------------------------- results
def styled(table: pd.DataFrame) -> Any:
    """A KPI table with readable numbers (the values stay numbers)."""
    return table.style.format(layers.number_text)


def _solver_table(solver: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for key, value in solver.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k}: {v}" for k, v in value.items())
        rows.append({"statistic": key, "value": str(value) if not isinstance(value, float)
                     else f"{value:.4g}"})
    return pd.DataFrame(rows)


def results_fragment() -> None:
    """The Results tab as a fragment of the page: its own widgets run only it again, but a run
    deleted there changes the rest of the page too (the sidebar's list, the Run button)."""
    if st.session_state.pop("runs_changed", False):
        st.rerun(scope="app")
    guarded(results_section)


def results_section() -> None:
    ss = st.session_state
    runs: dict[str, RunRecord] = ss.runs
    st.subheader("Results")
    if not runs:
        st.info("No runs yet: set up layers 1–4 and press Run.")
        lesson_links("results")
        return
    labels = list(runs)
    st.markdown("**League table of this session's runs** (EUR rows as in the paper's table; "
                "revenues positive, costs negative)")
    ss.compare_runs = [k for k in ss.get("compare_runs", []) if k in runs]
    chosen = st.multiselect("Compare", labels, key="compare_runs")
    if chosen:  # every row with its unit, numbers by the reports' rule
        table, figure = comparison_view(
            tuple((k, str(runs[k].folder), runs[k].stamp) for k in chosen),
            tuple(runs[k] for k in chosen))
        st.table(table)
        st.plotly_chart(figure, key="compare_chart")
    if ss.get("run_view") not in labels:
        ss.run_view = labels[-1]
    v1, v2 = st.columns([3, 1], vertical_alignment="bottom")
    view = v1.selectbox("Show run", labels, key="run_view")
    v2.button("🗑 Delete this run", key="delete_run", on_click=delete_run, args=(view,),
              help="Removes the run from the page and its folder from disk.")
    rec = runs[view]
    guarded(run_details, rec)
    cfg = host_config()
    with st.expander(f"Where the runs are kept ({len(runs)} of at most {cfg.max_results})"):
        st.markdown("Each run is a folder in `runs/` of the session's folder on the server, with the "
                    "files `ghmpc run --out` writes (trajectory, KPIs, scenario, report). The "
                    "address of this page names the session (`?session=`): reloading it, or "
                    "opening it later, shows these runs again. Sessions untouched for "
                    f"{cfg.keep_days:g} days are removed (`{store.KEEP_DAYS_ENV}`).")
        st.button("Delete all runs of this session", key="delete_all_runs",
                  on_click=delete_all_runs)
    lesson_links("results")


def run_details(rec: RunRecord) -> None:
    s, k = rec.settings, rec.kpis
    view = run_view(str(rec.folder), rec.stamp, rec)
    figures = view.figures
    phys = k["physical"]
    st.markdown(f"### {plain(rec.label)}")
    installed = ""
    if (s.economics.preset, s.heat_source) != (DEFAULTS["economics"], DEFAULTS["heat_source"]):
        heat, co2 = (rec.model.actuators.specs[i].label for i in (1, 3))
        installed = f"; economics {s.economics.preset}, {heat} and {co2}"
    st.caption(f"{s.controller}, {s.days:g} days from {s.start} at {s.dt:g} s, horizon "
               f"{s.horizon}, variant {s.variant}, CO2 cost {'on' if s.co2_cost else 'off'}"
               f"{installed}; site {plain(rec.site)}; wall time "
               f"{jobs.format_seconds(rec.wall_s)}.")
    m = st.columns(5)
    m[0].metric("Total [EUR]", f"{k['total']:,.2f}")
    m[1].metric("Fresh weight at end [g/m²]", f"{phys['fresh_weight_end_g_m2']:,.1f}")
    m[2].metric("Energy [kWh]", f"{phys['energy_total_kwh']:,.1f}")
    m[3].metric("Emissions [kg CO2e]", f"{phys['emissions_total_kg']:,.2f}")
    m[4].metric("Hours outside limits", f"{sum(k['limits_hours'].values()):,.2f}")
    for note in rec.notes:
        st.warning(message(note))
    for outside in outside_messages(k.get("plausibility") or {}):
        st.warning(message(outside))
    fallbacks = int(k.get("solver", {}).get("fallbacks", 0) or 0)
    if fallbacks:
        st.warning(f"The solver did not converge in {fallbacks} step(s); the shifted previous "
                   "plan was applied there (see Solver).")
    with st.expander("Data sources of this run"):
        for name, meta in rec.sources.items():
            st.markdown(f"* **{plain(name)}**: {message(layers.describe_source(meta))}")
    t_kpi, t_growth, t_climate, t_act, t_energy, t_solver, t_explain, t_dl = st.tabs(
        ["KPIs", "Growth", "Climate", "Actuation", "Energy & CO2", "Solver", "Explanation",
         "Downloads"])
    if view.drawn_rows < view.rows:
        st.caption(f"Charts draw {view.drawn_rows} of the {view.rows} rows (evenly spaced); the "
                   "KPIs and downloads use every row.")
    with t_kpi:
        st.markdown("**KPI table** (as in the paper; EUR, revenues positive, costs negative)")
        st.table(styled(view.kpis))
        st.markdown("**Physical figures and limit hours**")
        st.table(styled(view.physical))
        plausibility_view(k.get("plausibility"), view.plausibility, rec.label)
    with t_growth:
        st.plotly_chart(figures["growth"], key=f"growth_{rec.label}")
    with t_climate:
        st.plotly_chart(figures["climate"], key=f"climate_{rec.label}")
    with t_act:
        st.plotly_chart(figures["act"], key=f"act_{rec.label}")
        if not rec.choice.is_default:
            parts = [f"{spec.label} " + (f"{v['scale_pct']:g} %" if v["enabled"] else "off")
                     for spec, v in zip(rec.model.actuators.specs, rec.choice.to_dict().values(),
                                        strict=True)]
            st.caption("Actuators of this run: " + ", ".join(parts))
    with t_energy:
        st.plotly_chart(figures["energy"], key=f"energy_{rec.label}")
    with t_solver:
        st.dataframe(view.solver, hide_index=True, key=f"solver_table_{rec.label}")
        if "solver" in figures:
            st.plotly_chart(figures["solver"], key=f"solver_{rec.label}")
        else:
            st.caption(f"{s.controller} ({registry.get(s.controller).label}) solves no "
                       "optimisation problem.")
    with t_explain:
        explanation(rec, view)
    with t_dl:
        downloads(rec)


def plausibility_view(section: dict[str, Any] | None, table: pd.DataFrame | None,
                      label: str) -> None:
    """Every figure against its published envelope, those outside first (their warnings stand
    above the tabs); plain text, so that units and signs print as they are."""
    st.markdown("**Plausibility**")
    if not section or table is None:
        st.caption("This run's KPIs were written without the plausibility figures.")
        return
    n = section["n_outside"]
    st.text(f"{n} of {len(section['figures'])} figures lie outside their envelope"
            + (" (listed first)." if n else ".")
            + f" Sources and reasons: docs/kpis.md, Plausibility. {section['daylight']}.")
    st.dataframe(table, hide_index=True, key=f"plausibility_{label}")


def explanation(rec: RunRecord, view: RunView) -> None:
    st.markdown(view.explanation)
    if view.shadow is not None:
        values = [c for c in view.shadow.columns if c != "time"]
        st.markdown(f"**Shadow prices of the limits** ({len(view.shadow)} of {view.shadow_steps} "
                    "steps with a binding limit shown; the others are 0)")
        st.dataframe(view.shadow, hide_index=True, key=f"shadow_prices_{rec.label}",
                     column_config={c: st.column_config.NumberColumn(c, format="%.3f")
                                    for c in values})
    st.markdown("**Limits over the run**")
    st.dataframe(view.limit_summary, hide_index=True, key=f"limit_summary_{rec.label}")
    st.plotly_chart(view.figures["limits"], key=f"limits_{rec.label}")
    only = st.checkbox("Only steps where a limit is violated or just met", value=True,
                       key=f"only_active_{rec.label}")
    shown = view.active_steps if only else view.steps
    st.caption(f"{len(shown)} of {len(view.steps)} steps shown.")
    st.dataframe(shown, hide_index=True, key=f"limit_steps_{rec.label}")


def downloads(rec: RunRecord) -> None:
    """The run folder's files, read eagerly (a deferred download's file can be gone after a
    rerun); a click downloads without rerunning the page."""
    slug = rec.slug
    buttons = (("csv", "Trajectory CSV", "trajectory.csv", "text/csv"),
               ("parquet", "Trajectory Parquet", "trajectory.parquet",
                "application/octet-stream"),
               ("kpis", "KPI JSON", "kpis.json", "application/json"),
               ("scenario", "Scenario JSON", "scenario.json", "application/json"))
    for col, (name, label, suffix, mime) in zip(st.columns(len(buttons)), buttons, strict=True):
        try:
            data = rec.file(name)
        except OSError as exc:
            col.error(f"{label}: the file is gone from {plain(shown_path(rec.folder))} "
                      f"({message(exc.strerror or type(exc).__name__)}).")
            continue
        col.download_button(label, data=data, file_name=f"{slug}_{suffix}", mime=mime,
                            key=f"dl_{name}_{rec.number}", on_click="ignore")
    st.caption(f"The files are in {plain(shown_path(rec.folder))} on the server. Load the scenario JSON back with *Load a "
               "scenario* (sidebar), or reproduce the run on the command line: `ghmpc run "
               f"--scenario {slug}_scenario.json --out results/{slug}`.")
    if rec.settings.weather_file:
        st.warning("The scenario names the uploaded weather file by its path on the server; "
                   "on your machine, pass your own file with `--weather FILE`.")


# ---------------------------------------------------------------------------- scenario file
def _load_scenario() -> None:
    """Uploader callback (before the script runs, so it may set every widget's value)."""
    ss = st.session_state
    up = ss.get("scenario_upload")
    if up is None:  # the file was removed: so is what was said about it
        ss.scenario_message = None
        return
    uploads = store.session_dir(ss.sid) / "uploads"
    try:
        s = layers.parse_scenario(up.getvalue(), up.name, weather_folder=uploads)
        values, hidden, notes = layers.scenario_widgets(s, uploads)
    except GhmpcError as exc:
        ss.scenario_message = ("error", f"Scenario not loaded: {exc}")
        return
    except Exception as exc:  # noqa: BLE001 - a file no check foresaw must not break the page
        log.exception("scenario file %r could not be loaded", up.name)
        ss.scenario_message = ("error", f"Scenario not loaded: '{up.name}' could not be read "
                               f"({type(exc).__name__}; the details are in the server's log)")
        return
    for key, value in values.items():
        ss[key] = value
    # the file's own prices and limits, where they are not its preset's, count as chosen
    ss.preset_values = preset_widget_values(values["economics"])
    if values.get("weather_path"):
        ss.weather_name, ss.weather_upload_error = Path(values["weather_path"]).name, None
    ss.hidden_settings = hidden
    text = (f"Loaded '{up.name}': layers 1–4 show its settings; press Run in layer 4 to run "
            "it.")
    ss.scenario_message = ("success", " ".join([text, *notes]))


def scenario_loader() -> None:
    st.file_uploader("Load a scenario (a downloaded scenario.json)", type=["json"],
                     key="scenario_upload", on_change=_load_scenario)
    said = st.session_state.get("scenario_message")
    if said:
        getattr(st, said[0])(message(said[1]))


# ---------------------------------------------------------------------------- the page
def lessons_tab() -> None:
    st.subheader("Lessons")
    for key, title in lessons.LESSONS.items():
        with st.expander(title, expanded=st.session_state.education):
            st.markdown(lessons.lesson_text(key))


def page() -> None:
    st.set_page_config(page_title="ghmpc — greenhouse MPC", page_icon="🥬", layout="wide")
    init_state()
    collect_finished_jobs()
    with st.sidebar:
        st.title("🥬 ghmpc")
        st.caption("Greenhouse climate and economic model predictive control of lettuce, "
                   "for learning.")
        st.toggle("Education mode (lessons inline)", key="education")
        scenario_loader()
        runs = st.session_state.runs
        if runs:
            st.markdown("**Runs this session** (kept on disk)")
            for label, rec in runs.items():
                st.caption(f"{plain(label)}: {rec.kpis['total']:,.2f} EUR")
        for problem in st.session_state.get("store_problems", []):
            st.warning(f"A saved run could not be read: {message(problem)}")
        note = st.session_state.get("session_note")
        if note:
            st.warning(note)  # built with the address's text made plain (session_id)
    st.title("Greenhouse MPC lab")
    pool.get_pool(host_config()).start()  # the workers come up with the first visitor
    every = st.session_state.poll_every = poll_every([j.snapshot() for j in st.session_state.jobs])
    st.fragment(run_every=every)(progress_panel)()
    tabs = st.tabs(["1 · Structure", "2 · Location", "3 · Actuators", "4 · Control & run",
                    "Results", "Lessons"])
    with tabs[0]:
        geo = guarded(layer_structure)
    with tabs[1]:
        preview = guarded(layer_location, geo)
    with tabs[2]:
        guarded(layer_actuators, geo, preview)
    with tabs[3]:
        s = guarded(layer_control)
        guarded(run_controls, s, geo)
        lesson_links("control")
    with tabs[4]:
        # a widget of the Results tab (Compare, Show run, a filter) runs only the tab again
        st.fragment(results_fragment)()
    with tabs[5]:
        guarded(lessons_tab)


if __name__ == "__main__":
    page()
