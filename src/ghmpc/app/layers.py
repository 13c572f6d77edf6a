"""Pure helpers behind the app's four layers: widget values in, model objects and tables out.

Nothing here imports Streamlit, so every piece can be tested without a browser. A run is the
scenario layer's (:func:`ghmpc.scenario.run_scenario`): the widgets make a scenario
(:func:`make_settings`), the actuator choice travels in its ``actuator_scale``.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ghmpc.control.ledger import CARRIERS
from ghmpc.errors import GhmpcError, ParameterError, WeatherDataError, check_range
from ghmpc.format import fmt_number
from ghmpc.model import GreenhouseModel
from ghmpc.model.actuators import (
    ACTUATOR_LABELS,
    ACTUATOR_NAMES,
    ActuatorSet,
    ActuatorSpec,
    installed_specs,
)
from ghmpc.model.geometry import Geometry
from ghmpc.scenario import RunSettings, ScenarioRun
from ghmpc.scenario import build as scenario_build
from ghmpc.scenario import spec as scenario_spec
from ghmpc.scenario.weather import WeatherInput

#: Longest run the app accepts unless the host sets another (``GHMPC_APP_MAX_DAYS``). [days]
MAX_DAYS = 15.0
#: Largest weather CSV the app accepts. [bytes]
MAX_UPLOAD_BYTES = 20 * 1024 * 1024
#: Largest actuator scale. [% of the auto-sized maximum]
MAX_SCALE_PCT = 200.0
#: Points of the location preview (the grid step is raised to stay below this).
PREVIEW_POINTS = 2000

_COMPASS = ("N", "NNE", "NE", "ENE", "E", "ESE", "SE", "SSE",
            "S", "SSW", "SW", "WSW", "W", "WNW", "NW", "NNW")


# ---------------------------------------------------------------------------- layer 1: structure
def build_geometry(shape: str, length: float, width: float, wall_height: float,
                   roof_tilt: float, azimuth: float, variant: str = "corrected") -> Geometry:
    """The greenhouse the run will use (the faithful variant uses the reference's formulas).

    Raises
    ------
    ParameterError
        For a value outside its range (e.g. a negative length), naming field and range.
    """
    return scenario_spec.build_geometry(RunSettings(
        shape=shape, length=length, width=width, wall_height=wall_height, roof_tilt=roof_tilt,
        azimuth=azimuth, variant=variant))


def compass_label(azimuth: float) -> str:
    """16-point compass name of a direction (N 0°, E 90°)."""
    return _COMPASS[int(((azimuth % 360.0) + 11.25) // 22.5) % 16]


def surfaces_table(geo: Geometry) -> pd.DataFrame:
    """One row per cover surface: tilt [°], azimuth [°], the direction it faces, area [m²]."""
    rows = [{"surface": s.name, "tilt [°]": s.tilt, "azimuth [°]": s.azimuth,
             "faces": "up" if s.tilt == 0 else compass_label(s.azimuth), "area [m²]": s.area}
            for s in geo.surfaces]
    return pd.DataFrame(rows)


def derived_quantities(geo: Geometry) -> dict[str, float]:
    """The headline numbers of layer 1 (floor, cover and roof area [m²], volume [m³],
    ridge height [m], cover-to-floor ratio [-])."""
    return {"floor area [m²]": geo.floor_area, "cover area [m²]": geo.cover_area,
            "roof area [m²]": geo.roof_area, "volume [m³]": geo.volume,
            "ridge height [m]": geo.ridge_height,
            "cover / floor [-]": geo.cover_area / geo.floor_area}


# ---------------------------------------------------------------------------- layer 3: actuators
@dataclass(frozen=True)
class ActuatorChoice:
    """What the user did to the auto-sized actuators, in model order
    (:data:`~ghmpc.model.actuators.ACTUATOR_NAMES`).

    Parameters
    ----------
    enabled
        Whether each actuator is installed.
    scale_pct
        Maximum as a share of the auto-sized value. [%], in [0, 200]
    """

    enabled: tuple[bool, ...] = tuple(True for _ in ACTUATOR_NAMES)
    scale_pct: tuple[float, ...] = tuple(100.0 for _ in ACTUATOR_NAMES)

    def __post_init__(self) -> None:
        if len(self.enabled) != len(ACTUATOR_NAMES) or len(self.scale_pct) != len(ACTUATOR_NAMES):
            raise ParameterError("actuator choice", (self.enabled, self.scale_pct),
                                 f"{len(ACTUATOR_NAMES)} values each ({', '.join(ACTUATOR_NAMES)})")
        for name, scale in zip(ACTUATOR_NAMES, self.scale_pct, strict=True):
            check_range(f"{name} scale", scale, 0, MAX_SCALE_PCT, unit="%")

    @property
    def is_default(self) -> bool:
        """All installed at 100 %: the run is exactly :func:`run_scenario`'s."""
        return all(self.enabled) and all(s == 100.0 for s in self.scale_pct)

    def factors(self) -> tuple[float, ...]:
        """Multiplier of each auto-sized maximum (0 for a disabled actuator)."""
        return tuple((s / 100.0) if on else 0.0
                     for on, s in zip(self.enabled, self.scale_pct, strict=True))

    def apply(self, auto: ActuatorSet) -> ActuatorSet:
        """The auto-sized set with the chosen maxima (0 disables an actuator)."""
        return auto.scaled(self.factors())

    def to_dict(self) -> dict[str, dict[str, float | bool]]:
        return {name: {"enabled": bool(on), "scale_pct": float(s)}
                for name, on, s in zip(ACTUATOR_NAMES, self.enabled, self.scale_pct, strict=True)}


def installed_actuators(economics: str, heat_source: str) -> tuple[ActuatorSpec, ...]:
    """The actuators a scenario of the economics preset ``economics`` and ``heat_source``
    installs (:func:`ghmpc.scenario.build.installed_sources`), in input order."""
    s = RunSettings(economics=economics, heat_source=heat_source)
    return installed_specs(*scenario_build.installed_sources(s))


def _carrier_mean(ref: str | float, means: Mapping[str, float]) -> float:
    """A carrier's mean price or intensity: the mean of its stage signal, or its constant."""
    return float(means.get(ref, math.nan)) if isinstance(ref, str) else float(ref)


def actuator_table(auto: ActuatorSet, choice: ActuatorChoice, mean_price: float,
                   mean_carbon_intensity: float, social_cost_co2: float,
                   signals: Mapping[str, float] | None = None) -> pd.DataFrame:
    """Per actuator at full output: what it does, its energy carrier, maximum, power [kW],
    cost [EUR/h] at ``mean_price`` [EUR/kWh], emissions [kg CO2e/h] at
    ``mean_carbon_intensity`` [gCO2eq/kWh] and their social cost [EUR/h] at
    ``social_cost_co2`` [EUR/g]; plus a total. The means stand for the electricity signals,
    ``signals`` for the means of the other stage signals a carrier is priced at (the gas
    price of a boiler); a carrier priced by a constant (:data:`~ghmpc.control.ledger.CARRIERS`)
    uses its own. A carrier bought by mass (pure CO2) has no power: its cost is that of its
    kg."""
    chosen = choice.apply(auto)
    means = {**(signals or {}), "price": mean_price, "carbon_intensity": mean_carbon_intensity}
    rows = []
    for a_auto, a in zip(auto, chosen, strict=True):
        carrier = CARRIERS.get(a.spec.carrier)
        draw = a.max_power / 1000.0  # kW, or kg/h of a carrier counted in kg
        kw = draw if carrier is None or carrier.unit == "kWh" else math.nan
        price = _carrier_mean(carrier.price, means) if carrier else math.nan
        intensity = _carrier_mean(carrier.intensity, means) if carrier else math.nan
        rows.append({
            "actuator": a.spec.label,
            "what it does": a.spec.does,
            "carrier": a.spec.carrier,
            "unit": a.spec.unit,
            "auto-sized max": a_auto.max_actuation,
            "chosen max": a.max_actuation,
            "power at 100 % [kW]": kw,
            "cost at 100 % [EUR/h]": draw * price,
            "emissions at 100 % [kg CO2e/h]": draw * intensity / 1000.0,
            "social cost at 100 % [EUR/h]": draw * intensity * social_cost_co2,
        })
    table = pd.DataFrame(rows)
    total = {c: table[c].sum() for c in table.columns if c.endswith("]")}
    table = pd.concat([table, pd.DataFrame([{"actuator": "Total", "unit": "", **total}])],
                      ignore_index=True)
    return table


def build_app_model(s: RunSettings, choice: ActuatorChoice) -> GreenhouseModel:
    """The run's model: :func:`ghmpc.scenario.build_model` with the actuator choice."""
    return scenario_build.build_model(with_actuators(s, choice))


# ---------------------------------------------------------------------------- layer 4: settings
def max_days() -> float:
    """The longest run the host allows (``GHMPC_APP_MAX_DAYS``, default :data:`MAX_DAYS`)."""
    from ghmpc.app.config import load

    return load().max_days


#: The MPC solvers the app offers (the others are for the command line's experiments).
APP_SOLVERS = ("hpipm", "ipopt", "fatrop")


def make_settings(**values: Any) -> RunSettings:
    """:class:`RunSettings` from widget values, with the app's own checks (at most
    :func:`max_days` days; limits and economics validated now rather than at run time)."""
    from ghmpc.app import limits
    from ghmpc.app.config import load

    s = RunSettings(**values)
    host = load()
    check_range("days", s.days, 0, host.max_days, low_open=True, unit="days (the app's limit)")
    if s.n_steps < 1 or s.days * 86400 < s.dt:
        raise ParameterError("days", s.days, f"at least one sampling interval ({s.dt:g} s)")
    if s.solver not in APP_SOLVERS:
        raise ParameterError("solver", s.solver, f"one of {list(APP_SOLVERS)}")
    limits.check_job(s, limits.limits_of(host))  # as the worker checks it
    return s


def forecast_kinds(online: bool, place_mode: bool) -> tuple[str, ...]:
    """The forecast kinds the location layer offers (docs/forecasts.md): ``historical`` (the
    Open-Meteo historical-forecast run against the archive) needs the network and a place."""
    from ghmpc.control.forecast import FORECAST_KINDS

    return tuple(k for k in FORECAST_KINDS if k != "historical" or (online and place_mode))


def scenario_weather(s: RunSettings, model: GreenhouseModel, n_points: int | None = None,
                     dt: float | None = None) -> WeatherInput:
    """The weather the run uses (:func:`ghmpc.scenario.build.scenario_weather`): ``n_points``
    grid intervals of ``dt`` [s] (default: the run's steps plus the horizon)."""
    return scenario_build.scenario_weather(s, model, n_points, dt)


@dataclass
class LocationPreview:
    """What layer 2 shows: the run's weather with its site, irradiance per surface, price and
    carbon intensity on the same grid, and where each came from."""

    weather: WeatherInput
    direct: pd.DataFrame  # [W m⁻²] per surface
    diffuse: pd.DataFrame  # [W m⁻²] per surface
    price: np.ndarray  # [EUR/kWh]
    carbon_intensity: np.ndarray  # [gCO2eq/kWh]
    sources: dict[str, Any] = field(default_factory=dict)
    #: the other stage signals the model's carriers are priced at (``gas_price`` [EUR/kWh])
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def times(self) -> pd.DatetimeIndex:
        return self.weather.times


def location_preview(s: RunSettings, model: GreenhouseModel) -> LocationPreview:
    """Weather, sunlight per surface, price and carbon intensity over the run's period, on a
    grid of at most :data:`PREVIEW_POINTS` points."""
    from ghmpc.data.solar import surface_irradiance

    span = s.days * 86400.0
    dt = min(3600.0, max(s.dt, span / PREVIEW_POINTS))
    n = max(1, int(math.ceil(span / dt)))
    weather = scenario_weather(s, model, n_points=n, dt=dt)
    dist = weather.disturbances
    _, direct, diffuse = surface_irradiance(weather.times, weather.location, model.geometry,
                                            dist["ghi"].to_numpy(float), dist["dni"].to_numpy(float),
                                            dist["dhi"].to_numpy(float))
    price, ci, econ = scenario_build.economic_series(s, weather)
    signals, signal_sources = scenario_build.carrier_signals(model, s, weather)
    return LocationPreview(weather, direct, diffuse, price, ci,
                           {**weather.sources, **econ, **signal_sources}, signals)


def describe_source(meta: Any) -> str:
    """One line for a chart caption (:func:`ghmpc.data.sources.describe`): the source's label
    and units from the registry, where the data came from, the kind and, for a fallback, why."""
    from ghmpc.data.sources import describe

    return describe(meta)


def source_caption(key: str, sources: dict[str, Any]) -> str:
    """``"Carbon intensity: <describe_source>"``: what a run recorded under ``key``, named."""
    return f"{key.replace('_', ' ').capitalize()}: {describe_source(sources.get(key))}"


def offline_site_note(weather: WeatherInput, s: RunSettings) -> str | None:
    """A warning when the weather (and the sun) are not for the place the user chose."""
    if weather.notes:
        return " ".join(weather.notes)
    kind = getattr(weather.sources.get("weather"), "kind", None)
    if kind == "offline default" and s.weather_file is None:
        from ghmpc.data.bleiswijk import BLEISWIJK_LOCATION

        what = ("the measured weather of" if weather.location == BLEISWIJK_LOCATION
                else "the typical year of")
        return (f"The offline default weather is {what} {weather.location.name}; "
                "solar geometry uses that site. For your own site, choose a place with "
                "online data, or upload a weather CSV.")
    return None


# ---------------------------------------------------------------------------- weather upload
def save_upload(data: bytes, folder: str | Path | None = None,
                name: str = "the uploaded file") -> Path:
    """Store an uploaded weather CSV as ``weather.csv`` in a private temporary folder (or in
    ``folder``, which the caller created) and check it with
    :func:`ghmpc.data.weather.read_weather_csv`. No name given by the user is used for
    writing; ``name`` (the user's file name) is the one error messages give.

    Raises
    ------
    WeatherDataError
        When the file is larger than :data:`MAX_UPLOAD_BYTES` or fails the weather schema.
    """
    from ghmpc.data.weather import read_weather_csv

    shown = f"'{name}'"
    if len(data) > MAX_UPLOAD_BYTES:
        raise WeatherDataError(f"{shown} is {len(data) / 2**20:.1f} MB; the app "
                               f"accepts at most {MAX_UPLOAD_BYTES // 2**20} MB")
    if not data:
        raise WeatherDataError(f"{shown} is empty")
    where = Path(tempfile.mkdtemp(prefix="ghmpc-app-")) if folder is None else Path(folder)
    path = where / "weather.csv"
    path.write_bytes(data)
    try:
        read_weather_csv(path)
    except WeatherDataError as exc:
        path.unlink(missing_ok=True)
        raise WeatherDataError(_rename(str(exc), path, shown)) from None
    return path


def _rename(message: str, path: Path, shown: str) -> str:
    """``message`` with the server's file (full path, or its bare name in front) replaced by
    the user's."""
    message = message.replace(f"weather file {path}", shown).replace(str(path), shown)
    if message.startswith(f"{path.name}:"):
        message = shown + message[len(path.name):]
    return message


# ---------------------------------------------------------------------------- runs
ProgressFn = Callable[[int, int], None]


#: What the page says in each phase of :func:`ghmpc.scenario.run_scenario` (its ``phase``
#: callback, :data:`ghmpc.scenario.build.RUN_PHASES`); from the first step on the progress
#: callback tells the phase.
PHASE_TEXT = {
    "weather": "loading the weather, prices and carbon intensity",
    "spin-up": "spinning up the greenhouse climate (25 h)",
    "build": "building the controller",
    "compile": "compiling the controller's derivatives (C compiler; cached for later runs)",
    "run": "first step (the MPC's first optimisation is the slowest)",
    "write": "writing the run's files",
}


def run_app_scenario(s: RunSettings, choice: ActuatorChoice | None = None,
                     progress: ProgressFn | None = None,
                     phase: Callable[[str], None] | None = None,
                     out: str | Path | None = None) -> ScenarioRun:
    """:func:`ghmpc.scenario.run_scenario` with the actuator choice carried in the scenario's
    ``actuator_scale`` (so the scenario file reproduces it); with ``out`` the run's files are
    written there as ``ghmpc run --out`` writes them, but for the PNG plot (the page draws its
    own charts)."""
    from ghmpc.scenario import run as scenario_run

    choice = ActuatorChoice() if choice is None else choice
    say = phase or (lambda _text: None)
    say("starting")
    run = scenario_run.run_scenario(with_actuators(s, choice), out=out, progress=progress,
                                    plot=False, phase=lambda name: say(PHASE_TEXT[name]))
    run.kpis["meta"] = {**run.kpis.get("meta", {}), "actuators": choice.to_dict()}
    return run


def with_actuators(s: RunSettings, choice: ActuatorChoice) -> RunSettings:
    """The settings with the actuator choice as ``actuator_scale``."""
    return s.replace(actuator_scale=choice.factors())


# ---------------------------------------------------------------------------- downloads
def trajectory_csv(frame: pd.DataFrame, specs: Sequence[ActuatorSpec]) -> bytes:
    """The trajectory as CSV (UTC ISO time stamps), in the files' columns
    (:func:`~ghmpc.sim.simulator.contract_frame`; ``specs``: the model's actuators)."""
    from ghmpc.sim.simulator import contract_frame

    return contract_frame(frame, specs).to_csv(index=False,
                                               date_format="%Y-%m-%dT%H:%M:%SZ").encode("utf-8")


# ---------------------------------------------------------------------------- scenario upload
#: Largest scenario file the app reads. [bytes]
MAX_SCENARIO_BYTES = 256 * 1024
#: Scenario fields no widget shows; a loaded file's values are kept for its runs.
HIDDEN_FIELDS = ("corrections", "transcription", "calm_wind_floor")


#: The folder a scenario's weather file is moved into when it is not one of the session's
#: uploads (it never exists).
NOT_UPLOADED = "not-uploaded"


def _uploaded_file(path: str, folder: str | Path | None) -> bool:
    """Whether ``path`` is a file under ``folder`` (False without a folder)."""
    if folder is None:
        return False
    try:
        p = Path(path).resolve()
        return Path(folder).resolve() in p.parents and p.is_file()
    except (OSError, ValueError):  # a NUL byte, a name too long
        return False


class ScenarioFileError(GhmpcError, ValueError):
    """A loaded scenario file that the app cannot use; the message names the file."""


def parse_scenario(data: bytes, name: str = "the scenario file",
                   weather_folder: str | Path | None = None) -> RunSettings:
    """The settings of a ``scenario.json`` (as the app and ``ghmpc run`` write it), checked as
    the app checks its own widgets (:func:`make_settings`).

    A ``weather_file`` that is not a file under ``weather_folder`` (the session's uploads) is
    replaced by a name that does not exist before any check looks at it: a scenario never
    learns whether a server path exists or is a folder (:func:`scenario_widgets` then asks
    for the file's upload, whatever the path was).

    Raises
    ------
    ScenarioFileError
        Naming the file and the problem: empty or too large, not UTF-8 JSON, not an object, an
        unknown key, a wrong type or a value out of range.
    """
    shown = f"'{name}'"
    if not data:
        raise ScenarioFileError(f"{shown} is empty")
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioFileError(f"{shown} is {len(data) / 1024:.0f} kB; a scenario file has at "
                                f"most {MAX_SCENARIO_BYTES // 1024} kB")
    try:
        raw = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioFileError(f"{shown} is not UTF-8 text (a scenario.json is)") from None
    except json.JSONDecodeError as exc:
        raise ScenarioFileError(f"{shown} is not JSON: {exc.msg} at line {exc.lineno}, "
                                f"column {exc.colno}") from None
    except RecursionError:  # brackets nested deeper than Python's stack
        raise ScenarioFileError(f"{shown} nests its brackets too deep for a scenario file "
                                "(a scenario.json is an object of plain values)") from None
    except ValueError as exc:  # a number of more digits than Python converts
        raise ScenarioFileError(f"{shown} holds a value JSON numbers cannot carry "
                                f"({str(exc).split(':')[0]})") from None
    if not isinstance(raw, dict):
        raise ScenarioFileError(f"{shown} holds a JSON {type(raw).__name__}, not an object of "
                                "settings like a downloaded scenario.json")
    if isinstance(raw.get("weather_file"), str) and \
            not _uploaded_file(raw["weather_file"], weather_folder):
        raw["weather_file"] = str(Path(weather_folder or tempfile.gettempdir()) / NOT_UPLOADED
                                  / (Path(raw["weather_file"]).name.replace("\0", "")[:100]
                                     or "weather.csv"))
    try:
        s = RunSettings.from_dict(raw)
        return make_settings(**s.to_dict())
    except ParameterError as exc:
        raise ScenarioFileError(f"{shown}: {exc}") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        # a value of the right JSON type that no setting can hold (a list of lists for a
        # number, ...): the settings' own checks did not name it
        raise ScenarioFileError(f"{shown}: a setting holds a value the app cannot use "
                                f"({type(exc).__name__})") from None


def scenario_widgets(s: RunSettings, weather_folder: Path | None = None
                     ) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """What loading ``s`` puts into the page: ``(widget values by key, hidden settings kept
    for the runs, notes for the user)``. A weather file is used only when it lies under
    ``weather_folder`` (the session's uploads): a scenario never opens other server files."""
    import datetime as dt

    from ghmpc.scenario.spec import parse_start

    notes: list[str] = []
    start = parse_start(s.start)
    if start.minute or start.second:
        notes.append(f"The app starts runs on the hour: {s.start} became "
                     f"{start.floor('h').isoformat()}.")
    values: dict[str, Any] = {
        "controller": s.controller, "days": float(s.days), "dt": float(s.dt),
        "horizon": int(s.horizon), "horizon_hours": float(s.horizon_hours),
        "variant": s.variant, "co2_cost": bool(s.co2_cost),
        "solver": s.solver, "shape": s.shape, "length": float(s.length),
        "width": float(s.width), "wall_height": float(s.wall_height),
        "azimuth": float(s.azimuth), "online": not s.offline,
        "start_date": dt.date(start.year, start.month, start.day), "start_hour": int(start.hour),
        "seed_weight": float(s.seed_weight),
        "lettuce_price_eur_kg": float(s.lettuce_price) * 1000.0,
        "social_cost_eur_t": float(s.social_cost_co2) * 1e6,
        "price_override_on": s.price_override is not None,
        "co2_max": float(s.co2_max), "t_air_min": float(s.t_air_min),
        "t_air_max": float(s.t_air_max), "rh_max": float(s.rh_max),
        "limit_cost": bool(s.limit_cost), "co2_dosing_stop": bool(s.co2_dosing_stop),
        "co2_vent_max": float(s.co2_vent_max),
        "economics": s.economics.preset, "heat_source": s.heat_source,
        "forecast": s.forecast, "forecast_seed": int(s.forecast_seed),
        "weather_dataset": s.weather_dataset,
        **{f"price_{k}": float(getattr(s, f"price_{k}")) for k in
           ("air_low", "air_high", "co2_high", "rh_high")},
    }
    if s.shape in ("gable", "lean_to"):
        values["roof_tilt"] = float(s.roof_tilt)
    if s.price_override is not None:
        values["price_override"] = float(s.price_override)
    if s.latitude is not None and s.longitude is not None:
        values["latitude"], values["longitude"] = float(s.latitude), float(s.longitude)
    values["weather_path"] = None
    if s.place:
        values["loc_mode"], values["place"] = "Place", s.place
    elif s.weather_file:
        values["loc_mode"] = "Weather file"
        path = Path(s.weather_file)
        if weather_folder is not None and _uploaded_file(s.weather_file, weather_folder):
            values["weather_path"] = str(path)
        else:
            notes.append(f"The scenario's weather file ({path.name}) is not one uploaded in "
                         "this session: upload it in layer 2 to run.")
    elif s.latitude is not None and s.longitude is not None:
        values["loc_mode"] = "Coordinates"
    else:
        values["loc_mode"] = "Offline default site"
    for name, factor in zip(ACTUATOR_NAMES, s.actuator_scale, strict=True):
        pct = float(factor) * 100.0
        values[f"act_on_{name}"] = pct > 0
        shown = min(MAX_SCALE_PCT, 5.0 * round(pct / 5.0)) if pct > 0 else 100.0
        if pct > 0 and abs(shown - pct) > 1e-9:
            notes.append(f"{ACTUATOR_LABELS[name]} size {pct:g} % became {shown:g} % (the "
                         "slider's 5 % steps).")
        values[f"act_scale_{name}"] = int(shown)
    defaults = RunSettings()
    hidden = {k: getattr(s, k) for k in HIDDEN_FIELDS if getattr(s, k) != getattr(defaults, k)}
    if "calm_wind_floor" in hidden and \
            s.replace(calm_wind_floor=None).wind_floor == s.wind_floor:
        hidden.pop("calm_wind_floor")  # the variant's own floor, written by value
    return values, hidden, notes


# ---------------------------------------------------------------------------- display
def number_text(value: Any, digits: int = 2) -> str:
    """A table cell by the one number format (:mod:`ghmpc.format`), with an empty cell for a
    missing value (never "None" or "nan"); text passes through."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, str):
        return value
    return fmt_number(value, "", digits)


def actuator_display(table: pd.DataFrame) -> pd.DataFrame:
    """:func:`actuator_table` as text for the page: numbers formatted, the Total row's cells
    that have no total (the maxima, in different units) left empty."""
    shown = table.copy().astype(object)
    for col in shown.columns:
        if col not in ("actuator", "what it does", "carrier", "unit"):
            shown[col] = [number_text(v) for v in table[col]]
    return shown.fillna("")
