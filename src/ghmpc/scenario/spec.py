"""What a run *is*: a nested, frozen :class:`Scenario`, its flat dict form and its TOML form.

A scenario has eight sections: the greenhouse (geometry), the place and period, the data
sources, the model variant, the plant settings (actuator sizes, seedlings, the calm-wind
floor), the operating limits, the economics and the controller settings. The limits and the
economics *are* :class:`ghmpc.control.base.Limits` and :class:`~ghmpc.control.base.Economics`:
their defaults are declared there only.

**On the field.** Every setting is declared with :func:`ghmpc.setting.setting`: its help, unit,
bounds and choices live in the field's metadata, each section checks its fields against them
when it is made, and the command line's help, the app's widgets and docs/settings.md read
them (:func:`flat_meta`). The controllers are those of :mod:`ghmpc.control.registry`.

**Flat form.** Every setting also has one flat name, the same in ``scenario.json``, on the
command line of ``ghmpc run`` (``--co2-max``) and in sweep/TOML files (:data:`FLAT`). The flat
dict holds every key ``scenario.json`` files have had since issue 15 and ``economics``, the
preset; settings added later (:data:`LATE_KEYS`) are written only when they differ from their
default. A file of the complete older form without ``economics`` (:data:`RECORD_KEYS`) was
scored with the paper's prices and loads with them.

**TOML form.** One table per section, keyed by the flat names (docs/architecture.md)::

    [period]
    start = "2024-10-11T00:00:00Z"
    days = 1.0
    [control]
    controller = "rule"

Top-level flat keys are accepted as well.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import pandas as pd

from ghmpc.control import registry
from ghmpc.control.base import Economics, Limits
from ghmpc.control.forecast import FORECAST_KINDS
from ghmpc.control.presets import LEGACY_PRESET, LIMIT_FIELDS, PRESET_HEAT_SOURCE, preset
from ghmpc.data import dates
from ghmpc.data.bleiswijk import BLEISWIJK_WINDOW, in_bleiswijk_window
from ghmpc.data.location import Location
from ghmpc.data.offline import OFFLINE_DATASETS
from ghmpc.errors import ParameterError, check_range
from ghmpc.model.actuators import ACTUATOR_NAMES, HEAT_SOURCES
from ghmpc.model.geometry import SHAPES, Geometry, make_geometry
from ghmpc.scenario.variants import build_variant, parse_variant, split_switches, variant_spec
from ghmpc.setting import (
    Options,
    SettingMeta,
    build_settings,
    check_settings,
    setting,
    setting_meta,
)

if TYPE_CHECKING:
    from ghmpc.model.parameters import Variant

#: Transcriptions of the MPC's NLP (docs/control.md).
TRANSCRIPTIONS = ("multiple_shooting", "collocation")
#: The start of the paper's runs (Wadinger et al., ECC 2025; docs/experiments.md).
DEFAULT_START = "2024-10-11T00:00:00Z"
#: Smallest wind fed to a model without the C1 fixes, in the unit it is fed in (km/h for the
#: faithful variant): with exactly zero wind the faithful leakage term has a NaN Jacobian
#: (docs/model.md, C1) and CVODES fails. 0.1 is the resolution of the Open-Meteo wind the
#: reference reads, i.e. the smallest non-zero value it could be given.
CALM_WIND_FLOOR = 0.1
#: Longest MPC horizon. [s]
MAX_HORIZON_S = 7 * 86400


def parse_start(start: str | pd.Timestamp | None) -> pd.Timestamp:
    """A start time as a UTC stamp (:func:`ghmpc.data.dates.parse_date`); None is
    :data:`DEFAULT_START`."""
    return dates.parse_date(start, "start", pd.Timestamp(DEFAULT_START))


#: What the controller is told about the weather (docs/forecasts.md).
FORECAST_CHOICES: dict[str, str] = dict(zip(FORECAST_KINDS, (
    "it knows the future weather", "now's weather held over the horizon",
    "errors that grow with lead time, seeded", "Open-Meteo's archived forecast run, online"),
    strict=True))
#: The built-in offline weathers (docs/data-sources.md).
WEATHER_DATASET_CHOICES: dict[str, str] = dict(zip(OFFLINE_DATASETS, (
    "Bleiswijk NL for runs in 20 Oct 2009 - 7 Feb 2010, else the Greensboro NC typical year",
    "Greensboro NC, typical year, NREL TMY3",
    "Bleiswijk NL, measured 20 Oct 2009 - 7 Feb 2010, GreenLight"), strict=True))
#: The MPC's NLP solvers (docs/control.md).
SOLVER_CHOICES: dict[str, str] = {
    "hpipm": "structured SQP with HPIPM QPs, IPOPT as start and fallback",
    "ipopt": "the reference interior point",
    "fatrop": "",
    "sqp": "",
}
#: NLP solvers of the economic MPC.
SOLVERS = tuple(SOLVER_CHOICES)
#: The greenhouse shapes (docs/model.md, "Geometry").
SHAPE_CHOICES: dict[str, str] = {s: {"lean_to": "lean-to"}.get(s, "") for s in SHAPES}


@dataclass(frozen=True)
class GreenhouseSpec:
    """The greenhouse: shape and dimensions (docs/model.md, "Geometry")."""

    shape: str = setting("gable", "shape of the greenhouse", choices=SHAPE_CHOICES,
                         label="Shape")
    length: float = setting(25.0, "greenhouse length", unit="m", low=0, high=1000,
                            low_open=True, label="Length")
    width: float = setting(10.0, "greenhouse width", unit="m", low=0, high=500, low_open=True,
                           label="Width")
    wall_height: float = setting(4.0, "wall height", unit="m", low=0, high=50, low_open=True)
    roof_tilt: float = setting(30.0, "roof tilt (a lean-to's at most 60°)", unit="°", low=0,
                               high=80, label="Roof tilt")
    azimuth: float = setting(90.0, "direction the gable end faces, N = 0, E = 90", unit="°",
                             low=0, high=360, label="Azimuth of the front end")

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class Period:
    """Where and when: start, length and sampling time, and the site (a place name, or
    coordinates)."""

    start: str = setting(DEFAULT_START, "start time, ISO 8601 (UTC)", label="Start")
    days: float = setting(1.0, "length of the run", unit="days", low=0, high=366,
                          low_open=True, label="Run length")
    dt: float = setting(120.0, "sampling time", unit="s", low=10, high=3600)
    latitude: float | None = setting(None, "site of the weather file or of the coordinates",
                                     unit="°N", low=-90, high=90, label="Latitude")
    longitude: float | None = setting(None, "site of the weather file or of the coordinates",
                                      unit="°E", low=-180, high=180, label="Longitude")
    place: str | None = setting(None, "place name (geocoded; online with cache and offline "
                                "fallback)", label="Place name")

    def __post_init__(self) -> None:
        check_settings(self)
        if self.days * 86400 < self.dt:
            raise ParameterError("days", self.days,
                                 f"at least one sampling interval of dt = {self.dt:g} s "
                                 f"({self.dt / 86400:.4g} days)")
        parse_start(self.start)
        if (self.latitude is None) != (self.longitude is None):
            raise ParameterError("latitude/longitude", (self.latitude, self.longitude),
                                 "both or neither")
        if self.latitude is not None and self.longitude is not None:
            Location(self.latitude, self.longitude)

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.days * 86400 / self.dt)))


@dataclass(frozen=True)
class DataSpec:
    """Where the weather, prices and forecast come from (docs/data-sources.md,
    docs/forecasts.md)."""

    weather_file: str | None = setting(None, "weather CSV (time + pvlib columns)")
    offline: bool = setting(False, "never go online")
    price_override: float | None = setting(
        None, "constant electricity price instead of the price series", unit="EUR/kWh", low=-1,
        high=10, label="Electricity price")
    forecast: str = setting("perfect", "what the controller plans on, the plant always lives "
                            "the actual weather (docs/forecasts.md)", choices=FORECAST_CHOICES,
                            label="Forecast used for planning")
    forecast_seed: int = setting(0, "seed of the noisy forecast's errors", low=0,
                                 label="Seed of the errors")
    weather_dataset: str = setting("auto", "built-in offline weather (docs/data-sources.md)",
                                   choices=WEATHER_DATASET_CHOICES, label="Offline weather")

    def __post_init__(self) -> None:
        if not isinstance(self.forecast_seed, int) or isinstance(self.forecast_seed, bool) \
                or self.forecast_seed < 0:
            raise ParameterError("forecast_seed", self.forecast_seed, "a whole number >= 0")
        check_settings(self)
        if self.weather_dataset != "auto" and self.weather_file is not None:
            raise ParameterError("weather_dataset", self.weather_dataset,
                                 "auto with a weather file",
                                 "the built-in weathers replace the file: drop one of "
                                 "--weather and --weather-dataset")
        if self.weather_dataset != "auto" and self.forecast == "historical":
            raise ParameterError("weather_dataset", self.weather_dataset,
                                 "auto with the historical forecast",
                                 "the historical kind takes its weather from the ERA5 archive")

        if self.weather_file is not None and Path(self.weather_file).is_dir():
            raise ParameterError("weather_file", self.weather_file, "a CSV file",
                                 f"{self.weather_file} is a folder; give the file in it")
        if self.forecast == "historical" and self.weather_file is not None:
            raise ParameterError("forecast", "historical", "a run without a weather file",
                                 "the historical kind takes the actual weather from the ERA5 "
                                 "archive; use --place or coordinates")


@dataclass(frozen=True)
class ModelSpec:
    """The model variant (docs/model.md, "Corrections"): ``faithful`` or ``corrected``, with
    correction switches turned on on top of it (an ablation)."""

    variant: str = setting("corrected", "model variant: faithful | corrected | "
                           "<variant>+<switch>... (docs/model.md, Corrections)",
                           label="Model variant")
    corrections: tuple[str, ...] = setting((), "correction switches on top of the variant, "
                                           "comma-separated")

    def __post_init__(self) -> None:
        base, switches = parse_variant(self.variant, self.corrections)
        object.__setattr__(self, "variant", base)
        object.__setattr__(self, "corrections", switches)

    @property
    def spec(self) -> str:
        """``faithful``, ``corrected`` or ``<variant>+<switch>...`` (:mod:`~ghmpc.scenario.variants`)."""
        return variant_spec(self.variant, self.corrections)


#: Bounds of each multiplier of ``actuator_scale``.
ACTUATOR_SCALE_RANGE = (0.0, 2.0)


@dataclass(frozen=True)
class PlantSpec:
    """The plant beyond its geometry: actuator sizes, seedlings and the calm-wind floor."""

    actuator_scale: tuple[float, ...] = setting(
        tuple(1.0 for _ in ACTUATOR_NAMES), f"multipliers of the auto-sized maxima "
        f"{','.join(ACTUATOR_NAMES)}, each in [{ACTUATOR_SCALE_RANGE[0]:g}, "
        f"{ACTUATOR_SCALE_RANGE[1]:g}] (0 disables)")
    # the reference's initial crop (x_sdw 15, x_nsdw 35 g m⁻² dry), the paper's table's: large
    # enough that a 1-day league shows the economic MPC dosing and venting (README)
    seed_weight: float = setting(500.0, "seedling fresh weight", unit="g/m²", low=0, high=2000,
                                 low_open=True)
    heat_source: str = setting(
        PRESET_HEAT_SOURCE, "what heats the air: auto (the economics preset's: paper electric, "
        "market gas), electric (resistive), boiler (natural gas) or heat_pump (docs/model.md)",
        choices=(PRESET_HEAT_SOURCE, *HEAT_SOURCES), label="Heat source")
    calm_wind_floor: float | None = setting(
        None, "smallest wind fed to the model, in the unit the variant feeds (default: "
        f"{CALM_WIND_FLOOR:g} for faithful, whose leakage term fails at exactly zero wind; "
        "0 = off)", low=0, high=10)

    def __post_init__(self) -> None:
        scale = self.actuator_scale
        if not isinstance(scale, tuple | list) or len(scale) != len(ACTUATOR_NAMES):
            raise ParameterError("actuator_scale", scale,
                                 f"{len(ACTUATOR_NAMES)} multipliers [{', '.join(ACTUATOR_NAMES)}]")
        for name, f in zip(ACTUATOR_NAMES, scale, strict=True):
            check_range(f"actuator_scale[{name}]", f, *ACTUATOR_SCALE_RANGE)
        object.__setattr__(self, "actuator_scale", tuple(float(f) for f in scale))
        check_settings(self)


@dataclass(frozen=True)
class ControlSpec:
    """The controller and, for the economic MPC, its NLP (docs/control.md)."""

    controller: str = setting(registry.DEFAULT_CONTROLLER, "the controller",
                              choices=registry.labels, label="Controller")
    horizon: int = setting(30, "MPC horizon", unit="steps", low=1, label="Horizon")
    horizon_hours: float = setting(
        0.0, "day-ahead MPC horizon: after the horizon's steps, hourly intervals up to this "
        "many hours (docs/control.md, \"A day-ahead horizon\"); 0: none", unit="h", low=0,
        high=168, label="Day-ahead horizon")
    solver: str = setting("hpipm", "NLP solver of the MPC (docs/control.md)",
                          choices=SOLVER_CHOICES, label="Solver")
    transcription: str = setting("collocation", "transcription of the MPC's NLP",
                                 choices=TRANSCRIPTIONS)
    jit: bool | None = setting(
        None, "compile the MPC's stage derivatives with the C compiler (about 2x faster "
        "solves; cached in ~/.cache/ghmpc). Default: compiled whenever a C compiler is found "
        "(collocation); the report says which path ran")
    controller_options: dict[str, Any] = setting(
        help="the controller's own settings by field name: MPCSettings' for nempc (e.g. "
        "move_penalty, salvage_warm, sqp = {max_iter = 10}), RuleSettings' for rule (e.g. "
        "heat_night, co2_setpoint); on the command line name=value pairs, comma-separated",
        default_factory=Options)

    def __post_init__(self) -> None:
        info = registry.get(self.controller)
        if not isinstance(self.horizon, int) or isinstance(self.horizon, bool) or self.horizon < 1:
            raise ParameterError("horizon", self.horizon, "a whole number of steps >= 1")
        check_settings(self)
        options = self.controller_options
        if options and info.settings is None:
            raise ParameterError("controller_options", dict(options), "none",
                                 f"controller {self.controller!r} has no settings")
        if options:  # checked once, here, by the controller's own settings class
            assert info.settings is not None
            build_settings(info.settings, options, "controller_options",
                           reserved=info.scenario_settings)
        object.__setattr__(self, "controller_options", Options(options))


#: The sections of a scenario: attribute name -> class.
SECTIONS: dict[str, type] = {
    "greenhouse": GreenhouseSpec, "period": Period, "data": DataSpec, "model": ModelSpec,
    "plant": PlantSpec, "limits": Limits, "economics": Economics, "control": ControlSpec,
}

#: Flat name -> (section, field), in the order of a ``scenario.json``.
FLAT: dict[str, tuple[str, str]] = {
    "controller": ("control", "controller"), "days": ("period", "days"),
    "dt": ("period", "dt"), "horizon": ("control", "horizon"), "start": ("period", "start"),
    "variant": ("model", "variant"), "corrections": ("model", "corrections"),
    "actuator_scale": ("plant", "actuator_scale"),
    "co2_cost": ("economics", "co2_in_objective"), "solver": ("control", "solver"),
    "transcription": ("control", "transcription"), "jit": ("control", "jit"),
    **{k: ("greenhouse", k) for k in ("shape", "length", "width", "wall_height", "roof_tilt",
                                      "azimuth")},
    "latitude": ("period", "latitude"), "longitude": ("period", "longitude"),
    "place": ("period", "place"), "weather_file": ("data", "weather_file"),
    "offline": ("data", "offline"), "seed_weight": ("plant", "seed_weight"),
    "lettuce_price": ("economics", "lettuce_price"),
    "social_cost_co2": ("economics", "social_cost_co2"),
    "price_override": ("data", "price_override"),
    **{k: ("limits", k) for k in ("co2_max", "t_air_min", "t_air_max", "rh_max")},
    "limit_cost": ("economics", "limit_cost_in_objective"),
    **{k: ("limits", k) for k in ("price_air_low", "price_air_high", "price_co2_high",
                                  "price_rh_high")},
    "calm_wind_floor": ("plant", "calm_wind_floor"),
    "forecast": ("data", "forecast"), "forecast_seed": ("data", "forecast_seed"),
    "cpu_power": ("economics", "cpu_power"), "default_price": ("economics", "default_price"),
    "weather_dataset": ("data", "weather_dataset"),
    "controller_options": ("control", "controller_options"),
    "economics": ("economics", "preset"), "heat_source": ("plant", "heat_source"),
    "co2_dosing_stop": ("limits", "co2_dosing_stop"), "co2_vent_max": ("limits", "co2_vent_max"),
    "horizon_hours": ("control", "horizon_hours"),
}
#: Flat keys a ``scenario.json`` holds only when they differ from their default (settings
#: added after the file format was fixed, so that older files keep their sweep ids).
LATE_KEYS: tuple[str, ...] = ("cpu_power", "default_price", "weather_dataset",
                             "controller_options", "heat_source", "co2_dosing_stop",
                             "co2_vent_max", "horizon_hours")
#: The keys every ``scenario.json`` written before the economics presets holds; such a file,
#: without ``economics``, was scored with :data:`~ghmpc.control.presets.LEGACY_PRESET`'s
#: prices, and loads with them (``economics`` is always written now).
RECORD_KEYS: frozenset[str] = frozenset(FLAT) - set(LATE_KEYS) - {"economics"}
#: Flat keys whose default follows the economics preset (:mod:`ghmpc.control.presets`): a
#: scenario that names a preset and not these gets the preset's values.
PRESET_KEYS: tuple[str, ...] = ("lettuce_price", "social_cost_co2", "co2_dosing_stop",
                                 *LIMIT_FIELDS)


@dataclass(frozen=True)
class FlatField:
    """What a flat key accepts: its Python type, whether None is allowed, a tuple length (its
    help and bounds: :func:`flat_meta`)."""

    name: str
    section: str
    attr: str
    kind: type
    optional: bool
    length: int = 0  # > 0: a tuple of this many numbers


def _flat_fields() -> dict[str, FlatField]:
    out = {}
    for key, (sec, attr) in FLAT.items():
        hint = typing.get_type_hints(SECTIONS[sec])[attr]
        args = typing.get_args(hint)
        optional = type(None) in args
        if typing.get_origin(hint) is dict:  # a table of settings by name
            out[key] = FlatField(key, sec, attr, dict, optional)
            continue
        if typing.get_origin(hint) is tuple:
            kind = float if args[0] is float else str
            length = len(args)
            if args[-1] is Ellipsis:  # numbers: as many as the default has (one per actuator)
                default = next(f.default for f in dataclasses.fields(SECTIONS[sec])
                               if f.name == attr)
                length = len(default) if kind is float else 0  # type: ignore[arg-type]
            out[key] = FlatField(key, sec, attr, kind, False, length)
            continue
        kind = next(a for a in args if a is not type(None)) if args else hint
        out[key] = FlatField(key, sec, attr, kind, optional)
    return out


#: The flat keys with their types.
FLAT_FIELDS: dict[str, FlatField] = _flat_fields()


def flat_meta(key: str) -> SettingMeta:
    """The documentation and bounds of the flat setting ``key`` (:mod:`ghmpc.setting`), named
    by its flat name."""
    sec, attr = FLAT[key]
    return dataclasses.replace(setting_meta(SECTIONS[sec], attr), name=key)


@dataclass(frozen=True)
class Scenario:
    """Everything that defines a closed-loop run; :meth:`to_dict` is its ``scenario.json``.

    Build one from flat settings with :meth:`from_dict` (checked types) or :meth:`of`, change
    one with :meth:`replace` (flat names), read a flat value with :meth:`flat`. Every value is
    checked when the scenario is made, so a run never fails on a setting midway.
    """

    greenhouse: GreenhouseSpec = field(default_factory=GreenhouseSpec)
    period: Period = field(default_factory=Period)
    data: DataSpec = field(default_factory=DataSpec)
    model: ModelSpec = field(default_factory=ModelSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    limits: Limits = field(default_factory=Limits)
    economics: Economics = field(default_factory=Economics)
    control: ControlSpec = field(default_factory=ControlSpec)

    def __post_init__(self) -> None:
        for name, cls in SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"scenario {name}", getattr(self, name), f"a {cls.__name__}")
        c, p, d = self.control, self.period, self.data
        if c.horizon * p.dt > MAX_HORIZON_S:
            raise ParameterError("horizon", c.horizon, f"at most {int(MAX_HORIZON_S // p.dt)} "
                                 f"steps of {p.dt:g} s (7 days)")
        if d.weather_dataset != "auto" and p.place is not None:
            raise ParameterError("weather_dataset", d.weather_dataset, "auto with a place",
                                 "a built-in weather has its own site: drop one of --place "
                                 "and --weather-dataset")
        _ = self.lookahead_steps  # a day-ahead horizon the grid does not allow is refused now
        self.run_start()  # a named weather the run does not fit into is refused now
        if d.weather_file is not None and p.latitude is None and p.place is None:
            raise ParameterError("weather_file", d.weather_file, "a file with its site given",
                                 "give latitude and longitude (--latitude/--longitude) or a "
                                 "place (--place)")
        build_geometry(self)  # a greenhouse that cannot be built is refused now

    # ------------------------------------------------------------------ derived values
    @property
    def n_steps(self) -> int:
        """Closed-loop steps: ``days`` at ``dt``."""
        return self.period.n_steps

    @property
    def dt(self) -> float:
        return float(self.period.dt)

    @property
    def lookahead_steps(self) -> int:
        """Steps of ``dt`` the controller's forecast reaches past now (its rows are one
        more): the MPC's horizon, or a day-ahead horizon's span
        (:attr:`~ghmpc.control.nmpc.settings.MPCSettings.span_steps`); for the clairvoyant
        bound, the span of its guide's (:func:`ghmpc.control.bound.guide_grid`)."""
        c = self.control
        if c.controller == registry.BOUND:
            from ghmpc.control.bound import guide_grid, guide_hours

            return guide_grid(self.dt, c.horizon, guide_hours(c.horizon_hours)).span_steps
        return int(c.horizon) if not c.horizon_hours else self.mpc_grid().span_steps

    def mpc_grid(self) -> Any:
        """The MPC's horizon grid as :class:`~ghmpc.control.nmpc.settings.MPCSettings` (its
        ``grid``, ``n_intervals``, ``span_steps``), ``coarse_dt`` from the controller
        options."""
        from ghmpc.control.nmpc.settings import MPCSettings

        c = self.control
        coarse = c.controller_options.get("coarse_dt", MPCSettings.coarse_dt)
        return MPCSettings(horizon=c.horizon, dt=self.dt, horizon_hours=c.horizon_hours,
                           coarse_dt=coarse, transcription=c.transcription)  # type: ignore[arg-type]

    def run_start(self) -> tuple[pd.Timestamp, str | None]:
        """The run's first stamp (UTC) and, when it is not ``start``, the note that says why.

        With ``weather_dataset = "bleiswijk"`` the weather the run needs (its days plus the
        MPC horizon) must lie inside the dataset's window; a start left at its default moves
        to the window's first day, any other start outside it is refused.
        """
        start = parse_start(self.period.start)
        if self.data.weather_dataset != "bleiswijk":
            return start, None
        span = pd.Timedelta(seconds=self.dt * (self.n_steps + self.lookahead_steps + 1))
        if in_bleiswijk_window(start, start + span):
            return start, None
        first, last = BLEISWIJK_WINDOW
        window = f"{first:%Y-%m-%d %H:%M} .. {last:%Y-%m-%d %H:%M} UTC"
        if start != parse_start(DEFAULT_START):
            raise ParameterError("start", self.period.start,
                                 f"a run inside the Bleiswijk weather's window {window}",
                                 "change start (--start) or weather_dataset (--weather-dataset)")
        moved = first.ceil("D")
        if not in_bleiswijk_window(moved, moved + span):
            raise ParameterError("days", self.period.days,
                                 f"a run that fits into the Bleiswijk weather's window {window} "
                                 "(with the MPC horizon)", "shorten days (--days)")
        return moved, (f"weather_dataset bleiswijk: the default start {DEFAULT_START} lies "
                       f"outside its window {window}, so the run starts at the window's first "
                       f"day, {moved:%Y-%m-%dT%H:%M:%SZ}")

    def model_variant(self) -> Variant:
        """The :class:`~ghmpc.model.parameters.Variant`, with the ``corrections`` switched on."""
        return build_variant(self.model.variant, self.model.corrections)

    @property
    def wind_floor(self) -> float:
        """``calm_wind_floor``, or the variant's default when it is None:
        :data:`CALM_WIND_FLOOR` for a variant without ``smooth_numerics``, else 0 (off)."""
        if self.plant.calm_wind_floor is not None:
            return float(self.plant.calm_wind_floor)
        return 0.0 if self.model_variant().smooth_numerics else CALM_WIND_FLOOR

    # ------------------------------------------------------------------ the flat form
    def flat(self, key: str) -> Any:
        """The value of one flat setting (``corrections`` as ``a,b`` text)."""
        try:
            sec, attr = FLAT[key]
        except KeyError:
            raise ParameterError("scenario key", key, f"one of {sorted(FLAT)}") from None
        v = getattr(getattr(self, sec), attr)
        return ",".join(v) if key == "corrections" else v

    def to_dict(self) -> dict[str, Any]:
        """The flat settings (a ``scenario.json``). ``calm_wind_floor`` None stands for the
        variant's default, so a file switched to another variant gets that variant's floor."""
        out = {key: self.flat(key) for key in FLAT}
        for key in LATE_KEYS:
            sec, attr = FLAT[key]
            if out[key] == getattr(SECTIONS[sec](), attr):
                out.pop(key)
        return out

    @staticmethod
    def sections_of(base: Scenario | None = None, **flat: Any) -> dict[str, Any]:
        """The sections of ``base`` (default: the defaults) with flat settings, or whole
        sections by name, changed."""
        sections = {n: getattr(base, n) for n in SECTIONS} if base is not None else {}
        for name in SECTIONS:
            # "economics" is a section and, as text, the flat key of the preset
            if name in flat and isinstance(flat[name], SECTIONS[name]):
                sections[name] = flat.pop(name)
        if isinstance(flat.get("economics"), str):
            chosen = preset(flat["economics"])
            for key in PRESET_KEYS:
                flat.setdefault(key, getattr(chosen, key))
        unknown = sorted(set(flat) - set(FLAT))
        if unknown:
            hint = difflib.get_close_matches(unknown[0], list(FLAT), n=1)
            raise ParameterError("scenario key", unknown[0], f"one of {sorted(FLAT)}",
                                 f"did you mean {hint[0]!r}?" if hint else "")
        changes: dict[str, dict[str, Any]] = {}
        for key, val in flat.items():
            sec, attr = FLAT[key]
            if key == "corrections":
                val = tuple(split_switches(val))
            changes.setdefault(sec, {})[attr] = val
        for sec, kw in changes.items():
            current = sections.get(sec)
            sections[sec] = (dataclasses.replace(current, **kw) if current is not None
                             else SECTIONS[sec](**kw))
        return sections

    @classmethod
    def of(cls, base: Scenario | None = None, **flat: Any) -> Self:
        """A scenario of this class from flat settings on top of ``base`` (default: the
        defaults); also takes whole sections by name. Values are not type-coerced
        (:meth:`from_dict` is the checked way in)."""
        obj = cls.__new__(cls)
        Scenario.__init__(obj, **Scenario.sections_of(base, **flat))
        return obj

    def replace(self, **flat: Any) -> Self:
        """A copy with flat settings (or whole sections) changed, checked again."""
        return type(self).of(self, **flat)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Self:
        """From a flat dict (a scenario file); unknown keys and wrong types are errors naming
        the key."""
        if not isinstance(data, Mapping):
            raise ParameterError("scenario", type(data).__name__, "an object of settings")
        flat = check_flat(data)
        if "economics" not in flat and RECORD_KEYS <= flat.keys():
            flat["economics"] = LEGACY_PRESET
        return cls.of(None, **flat)

    # ------------------------------------------------------------------ files
    def to_toml(self) -> str:
        """The scenario as TOML: one table per section, keyed by the flat names; None values
        (no setting) are left out."""
        by_section: dict[str, list[str]] = {sec: [] for sec in SECTIONS}
        for key, val in self.to_dict().items():
            if val is not None:
                by_section.setdefault(FLAT[key][0], []).append(f"{key} = {_toml_value(val)}")
        return "\n".join(f"[{sec}]\n" + "\n".join(lines) + "\n"
                         for sec, lines in by_section.items() if lines)

    @classmethod
    def from_toml(cls, text: str, source: str = "<toml>") -> Self:
        """From :meth:`to_toml`'s form (section tables of flat names, or flat keys)."""
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError("scenario", source, "valid TOML", str(exc)) from None
        return cls.from_dict(flatten_tables(data, source))

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """A scenario file: ``.toml`` (:meth:`from_toml`), else JSON (a ``scenario.json``)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError("scenario", str(p), "a readable scenario file", str(exc)) from None
        if p.suffix.lower() == ".toml":
            return cls.from_toml(text, str(p))
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError("scenario", str(p), "a JSON object of settings",
                                 f"{exc.msg} at line {exc.lineno}") from None
        return cls.from_dict(data)


def flatten_tables(data: Mapping[str, Any], source: str = "<toml>") -> dict[str, Any]:
    """Flat settings from a dict of section tables of flat names (and flat keys)."""
    flat: dict[str, Any] = {}
    for key, val in data.items():
        if key in SECTIONS and isinstance(val, Mapping):
            for k, v in val.items():
                if k in FLAT and FLAT[k][0] != key:
                    raise ParameterError(f"{source} [{key}]", k,
                                         f"a key of [{key}]", f"{k} belongs in [{FLAT[k][0]}]")
                flat[k] = v
        else:
            flat[key] = val
    return flat


def check_flat(data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with its values checked against :data:`FLAT_FIELDS` (ints for floats are
    cast, lists for tuples; dates of a TOML file become ISO text)."""
    import datetime as _dt

    clean: dict[str, Any] = {}
    for key, val in data.items():
        f = FLAT_FIELDS.get(key)
        if f is None:
            hint = difflib.get_close_matches(str(key), list(FLAT), n=1)
            raise ParameterError("scenario key", key, f"one of {sorted(FLAT)}",
                                 f"did you mean {hint[0]!r}?" if hint else "")
        if isinstance(val, _dt.date):
            val = val.isoformat()
        if f.length or key == "corrections" and isinstance(val, list | tuple):
            if not isinstance(val, list | tuple) or (f.length and len(val) != f.length) or not all(
                    isinstance(v, f.kind) or f.kind is float and isinstance(v, int)
                    and not isinstance(v, bool) for v in val):
                raise ParameterError(f"scenario {key}", val, f"a list of {f.length} numbers"
                                     if f.length else "a list of switch names")
            clean[key] = tuple(f.kind(v) for v in val)
            continue
        if val is None:
            if not f.optional:
                raise ParameterError(f"scenario {key}", val, f"a {f.kind.__name__}")
        elif isinstance(val, bool) and f.kind is not bool:
            raise ParameterError(f"scenario {key}", val, f"a {f.kind.__name__}")
        elif not isinstance(val, f.kind):
            if f.kind is float and isinstance(val, int):
                val = float(val)
            else:
                raise ParameterError(f"scenario {key}", val, f"a {f.kind.__name__}")
        clean[key] = val
    return clean


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):  # an inline table
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return json.dumps(str(v))  # a TOML basic string is a JSON string


def run_key(s: Scenario, *, resolved: bool = True) -> dict[str, Any]:
    """The settings that identify a run's checkpoints: :meth:`Scenario.to_dict` without the
    forecast fields while they hold their defaults, so runs started before issue 15 resume.

    ``resolved``: ``calm_wind_floor`` and ``jit`` as the run applies them (the variant's floor,
    whether the MPC's derivatives are compiled; no MPC, no ``jit``), so the run's own
    ``scenario.json``, which records the floor applied, resumes its checkpoint. False: as
    given, the key of checkpoints written before (still accepted on resume)."""
    key = s.to_dict()
    if s.data.forecast == "perfect":
        key.pop("forecast")
        if s.data.forecast_seed == 0:
            key.pop("forecast_seed")
    if resolved:
        key["calm_wind_floor"] = s.wind_floor
        compiled = registry.get(s.control.controller).compiled
        key["jit"] = compiled(s) if compiled is not None else None
    return key


def same_settings(stored: Mapping[str, Any] | None, current: Mapping[str, Any]) -> bool:
    """Whether a stored flat settings dict names the same scenario as ``current``: equal
    values, a key missing on either side counting as its default (so a folder written before
    a new field existed still matches while the field has its default), the calm-wind floor
    by its value."""
    if stored is None:
        return False

    def norm(d: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = json.loads(json.dumps(dict(d), default=str))
        try:
            out["calm_wind_floor"] = Scenario.from_dict(out).wind_floor
        except (ParameterError, TypeError):
            pass
        return out

    defaults = norm(Scenario().to_dict())
    a, b = norm(stored), norm(current)
    return all(a.get(k, defaults.get(k)) == b.get(k, defaults.get(k)) for k in set(a) | set(b))


def build_geometry(s: Scenario) -> Geometry:
    """The scenario's greenhouse; a variant without the true geometry (correction A6) uses
    the reference's formulas (docs/model.md, "Geometry")."""
    g = s.greenhouse
    return make_geometry(g.shape, length=g.length, width=g.width, wall_height=g.wall_height,
                         roof_tilt=g.roof_tilt, azimuth=g.azimuth,
                         faithful=not s.model_variant().true_geometry)


__all__ = [
    "ACTUATOR_SCALE_RANGE", "CALM_WIND_FLOOR", "ControlSpec", "DEFAULT_START", "DataSpec", "FLAT",
    "FLAT_FIELDS", "FORECAST_CHOICES", "FlatField", "GreenhouseSpec", "LATE_KEYS", "ModelSpec", "Period", "PlantSpec", "RECORD_KEYS",
    "SECTIONS", "SHAPE_CHOICES", "SOLVERS", "SOLVER_CHOICES", "Scenario", "TRANSCRIPTIONS", "build_geometry", "check_flat",
    "WEATHER_DATASET_CHOICES", "flat_meta", "flatten_tables", "parse_start", "run_key", "same_settings",
]
