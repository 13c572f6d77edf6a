"""From a :class:`~ghmpc.scenario.spec.Scenario` to the objects a run needs: the model, the
disturbance / price / carbon-intensity frame with its initial state and forecast source, and
the controller. Each is built here only (docs/architecture.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ghmpc.control import registry
from ghmpc.control.closed_loop import Series
from ghmpc.control.forecast import make_forecast
from ghmpc.control.ledger import CARRIERS
from ghmpc.control.presets import PRESET_HEAT_SOURCE, preset
from ghmpc.data.location import Location
from ghmpc.model import GreenhouseModel, size_actuators
from ghmpc.model.actuators import installed_specs
from ghmpc.scenario.spec import Scenario, build_geometry
from ghmpc.scenario.weather import (
    floor_wind,
    historical_weather,
    prepare_weather,
)
from ghmpc.sim.inputs import WeatherInput
from ghmpc.sim.openloop import initial_state


def build_model(s: Scenario) -> GreenhouseModel:
    """The greenhouse model of a scenario: its variant (with the corrections), geometry and
    auto-sized actuators scaled by ``actuator_scale``."""
    v = s.model_variant()
    geo = build_geometry(s)
    base = size_actuators(geo, installed_specs(*installed_sources(s)))
    scale = s.plant.actuator_scale
    acts = base if all(f == 1.0 for f in scale) else base.scaled(scale)
    return GreenhouseModel(geometry=geo, actuators=acts, variant=v)


def installed_sources(s: Scenario) -> tuple[str, str]:
    """The heat and CO2 sources a scenario installs: its ``heat_source``, or its economics
    preset's (:mod:`ghmpc.control.presets`), and the preset's CO2 source."""
    chosen = preset(s.economics.preset)
    heat = s.plant.heat_source
    return (chosen.heat_source if heat == PRESET_HEAT_SOURCE else heat), chosen.co2_source


def site_location(s: Scenario) -> Any:
    """The scenario's coordinates as a :class:`~ghmpc.data.location.Location`, or None."""
    p = s.period
    if p.latitude is None or p.longitude is None:
        return None
    return Location(p.latitude, p.longitude, 0.0, f"{p.latitude:g}, {p.longitude:g}")


def weather_source(s: Scenario) -> dict[str, Any]:
    """Where the scenario's weather comes from, as keyword arguments of
    :func:`~ghmpc.scenario.weather.prepare_weather`."""
    return {"weather_file": s.data.weather_file, "location": site_location(s),
            "place": s.period.place, "offline": s.data.offline,
            "dataset": s.data.weather_dataset}


def _noted(weather: WeatherInput, note: str | None) -> WeatherInput:
    """``weather`` with the note of a moved start (:meth:`Scenario.run_start`) first."""
    if note is not None:
        weather.notes.insert(0, note)
    return weather


def scenario_weather(s: Scenario, model: GreenhouseModel, n_points: int | None = None,
                     dt: float | None = None) -> WeatherInput:
    """The actual weather of a scenario (before the calm-wind floor): ``n_points`` grid
    intervals of ``dt`` [s] (default: the run's steps plus the horizon)."""
    n = s.n_steps + s.lookahead_steps + 1 if n_points is None else n_points
    start, note = s.run_start()
    return _noted(prepare_weather(model, start, n, s.dt if dt is None else dt,
                                  **weather_source(s)), note)


def economic_series(s: Scenario, weather: WeatherInput) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Electricity price [EUR/kWh] and carbon intensity [gCO2eq/kWh] on the weather grid, with
    sources."""
    from ghmpc.data import sources as data_sources
    from ghmpc.data.meta import local_meta

    times = weather.times
    start, end = times[0], times[-1]
    offline = s.data.offline
    sources: dict[str, Any] = {}
    ci_frame, ci_meta = data_sources.get_carbon_intensity(weather.economic_location, start, end,
                                                          offline=offline)
    sources["carbon_intensity"] = ci_meta
    override = s.data.price_override
    if override is not None:
        price = np.full(len(times), float(override))
        sources["price"] = local_meta(f"user override {override} EUR/kWh", "user")
    else:
        pr_frame, pr_meta = data_sources.get_prices(weather.economic_location, start, end,
                                                     offline=offline)
        price = hold(pr_frame["price"], times)
        sources["price"] = pr_meta
    ci = hold(ci_frame["carbon_intensity"], times)
    return price, ci, sources


def carrier_signals(model: GreenhouseModel, s: Scenario, weather: WeatherInput
                    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The stage signals besides electricity that the model's carriers are priced at (the gas
    price of a boiler), each from the data source of that name, on the weather grid."""
    from ghmpc.data import sources as data_sources

    names = sorted({ref for spec in model.actuators.specs
                    for ref in (CARRIERS[spec.carrier].price, CARRIERS[spec.carrier].intensity)
                    if isinstance(ref, str) and ref not in ("price", "carbon_intensity")})
    times = weather.times
    out: dict[str, np.ndarray] = {}
    metas: dict[str, Any] = {}
    for name in names:
        frame, meta = data_sources.get(name, weather.economic_location, times[0], times[-1],
                                       offline=s.data.offline)
        out[name], metas[name] = hold(frame[name], times), meta
    return out, metas


def hold(series: pd.Series, times: pd.DatetimeIndex) -> np.ndarray:
    """Zero-order hold of an hourly series (value valid for [t, t + 1 h)) onto ``times``."""
    s = series.sort_index()
    idx = s.index.get_indexer(times, method="ffill")
    idx = np.where(idx < 0, 0, idx)
    return s.to_numpy(float)[idx]


@dataclass
class ScenarioInputs:
    """What a scenario runs on (:func:`prepare_scenario`): shared by the closed-loop run and
    the Gymnasium environment (``ghmpc.env``), so both see the same plant and series."""

    model: GreenhouseModel
    weather: WeatherInput
    series: Series
    x0: np.ndarray
    forecaster: Any
    calm_grid_points: int
    sources: dict[str, Any]


#: A run's phase callback: called with the name of each phase (:data:`RUN_PHASES`) as it starts.
PhaseFn = Callable[[str], None]
#: The phases of a run, in the order they come: the weather, prices and carbon intensity; the
#: plant's spin-up to its initial state; building the controller; compiling its derivatives
#: (only when the C library is not cached); the closed loop; writing the run's files (only
#: with an output folder).
RUN_PHASES = ("weather", "spin-up", "build", "compile", "run", "write")


def _no_phase(_name: str) -> None:
    pass


def prepare_scenario(s: Scenario, *, phase: PhaseFn | None = None) -> ScenarioInputs:
    """Model, actual weather (with the calm-wind floor), price and carbon series, initial
    state and forecast source; ``phase("weather")`` and ``phase("spin-up")`` as those start."""
    say = phase or _no_phase
    model = build_model(s)
    say("weather")
    d, floor = s.data, s.wind_floor
    (start, note), n_points = s.run_start(), s.n_steps + s.lookahead_steps + 1
    fc_weather = None
    if d.forecast == "historical":
        weather, fc_weather = historical_weather(model, start, n_points, s.dt,
                                                 location=site_location(s),
                                                 place=s.period.place, offline=d.offline)
        floor_wind(fc_weather, floor)
    else:
        weather = _noted(prepare_weather(model, start, n_points, s.dt, **weather_source(s)),
                         note)
    calm = floor_wind(weather, floor)
    price, ci, econ_sources = economic_series(s, weather)
    extra, extra_sources = carrier_signals(model, s, weather)
    econ_sources.update(extra_sources)
    series = Series(weather.times, weather.matrix(), price, ci, extra)
    say("spin-up")
    x0 = initial_state(model, weather, np.zeros(model.n_u), s.dt,
                       seed_fresh_weight=s.plant.seed_weight)
    unit = str(weather.sources.get("disturbances", {}).get("wind_unit_fed", "m/s"))
    forecaster = make_forecast(d.forecast, series, s.dt, seed=d.forecast_seed,
                               forecast_weather=fc_weather, wind_unit=unit, wind_floor=floor)
    sources = {**weather.sources, **econ_sources}
    if fc_weather is not None:
        sources["forecast_weather"] = fc_weather.sources.get("weather")
    return ScenarioInputs(model, weather, series, x0, forecaster, calm, sources)


def make_controller(s: Scenario, model: GreenhouseModel) -> Any:
    """The scenario's controller for ``model``, made by its factory in the controller registry
    (:mod:`ghmpc.control.registry`)."""
    return registry.get(s.control.controller).factory(s, model)


__all__ = ["RUN_PHASES", "PhaseFn", "ScenarioInputs", "build_model", "carrier_signals",
           "economic_series", "hold", "installed_sources", "make_controller",
           "prepare_scenario", "scenario_weather", "site_location", "weather_source"]
