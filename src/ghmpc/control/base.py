"""What every controller sees and returns, and the economic settings shared by controllers,
closed loop and KPIs."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ghmpc.control.presets import DEFAULT_PRESET, LIMIT_FIELDS, PRESET_NAMES, PRESETS, preset
from ghmpc.errors import ParameterError
from ghmpc.model.actuators import DEFAULT_PRICE
from ghmpc.setting import check_settings, setting

#: The priced limit violations, in the order of every per-limit vector.
LIMIT_KEYS: tuple[str, ...] = ("air_low", "air_high", "co2_high", "rh_high")
#: Physical unit of each violation (degree-hours are these times hours).
LIMIT_UNITS: dict[str, str] = {"air_low": "K", "air_high": "K", "co2_high": "ppm",
                               "rh_high": "%RH"}
#: Size of the unit each price refers to: EUR per (this many units) per hour.
PRICE_UNIT: dict[str, float] = {"air_low": 1.0, "air_high": 1.0, "co2_high": 100.0,
                                "rh_high": 1.0}


#: The default preset, whose values are the defaults of :class:`Limits` and :class:`Economics`.
_DEFAULT = PRESETS[DEFAULT_PRESET]


def limit_price_unit(key: str) -> str:
    """The unit of a limit's price: ``EUR per K·h``, ``EUR per 100 ppm·h``."""
    return f"EUR per {PRICE_UNIT[key]:g} {LIMIT_UNITS[key]}·h".replace("per 1 ", "per ")


@dataclass(frozen=True)
class Limits:
    """Operating limits and what a violation costs (``docs/kpis.md``, "Limit cost").

    Every controller is charged the same limit cost in its KPIs; the economic MPC minimises
    exactly this cost (unless ``Economics.limit_cost_in_objective`` is off).

    Parameters
    ----------
    co2_max
        Upper CO2 limit. [ppm]
    t_air_min, t_air_max
        Air temperature band. [°C]
    rh_max
        Upper relative humidity. [%]
    price_air_low
        Cost of air below ``t_air_min``: slower growth, chilling and condensation on the crop
        (disease). [EUR per K·h]
    price_air_high
        Cost of air above ``t_air_max``: heat stress, tipburn and bolting of lettuce. [EUR per K·h]
    price_co2_high
        Cost of CO2 above ``co2_max``: no further growth, stomatal closure, CO2 lost to
        ventilation, and the workers' exposure limit. [EUR per 100 ppm·h]
    price_rh_high
        Cost of RH above ``rh_max``: Botrytis and downy-mildew risk. [EUR per %RH·h]
    co2_vent_max
        With ``co2_dosing_stop``, dosing is cut back while the fan runs above this, linearly to
        1 % of full dosing at full ventilation: CO2 is not dosed into air that is vented out (a
        climate computer's CO2 set point lowered as the vents open, Priva Compass manual, "CO2
        dosing - settings"). [%]
    co2_dosing_stop
        Whether CO2 dosing stops at ``co2_max`` as a hard bound (a climate computer's dosing
        set point), not only at a price the optimiser may outbid (docs/kpis.md, "Economics
        presets").
    """

    co2_max: float = setting(_DEFAULT.co2_max, "upper CO2 limit", unit="ppm", low=300, high=10000,
                             label="CO2 max")
    t_air_min: float = setting(_DEFAULT.t_air_min, "lower air temperature limit", unit="°C", low=-20, high=40,
                               label="Air min")
    t_air_max: float = setting(30.0, "upper air temperature limit", unit="°C", low=-10, high=60,
                               label="Air max")
    rh_max: float = setting(_DEFAULT.rh_max, "upper relative humidity limit", unit="%", low=10, high=100,
                            label="RH max")
    price_air_low: float = setting(_DEFAULT.price_air_low, "cost of air below the limit",
                                   unit=limit_price_unit("air_low"), low=0, high=1000,
                                   label="below it")
    price_air_high: float = setting(2.0, "cost of air above the limit",
                                    unit=limit_price_unit("air_high"), low=0, high=1000,
                                    label="above it")
    price_co2_high: float = setting(0.2, "cost of CO2 above the limit",
                                    unit=limit_price_unit("co2_high"), low=0, high=1000,
                                    label="above it")
    price_rh_high: float = setting(_DEFAULT.price_rh_high, "cost of RH above the limit",
                                   unit=limit_price_unit("rh_high"), low=0, high=1000,
                                   label="above it")
    co2_vent_max: float = setting(_DEFAULT.co2_vent_max, "ventilation above which CO2 dosing is "
                                  "cut back, with the dosing stop (100: never)", unit="%", low=0,
                                  high=100,
                                  label="Dosing cut back when venting above")
    co2_dosing_stop: bool = setting(_DEFAULT.co2_dosing_stop, "CO2 dosing stops at the CO2 limit, a hard bound "
                                    "(the market preset's), not only a price",
                                    label="Stop dosing at CO2 max")

    @classmethod
    def of_preset(cls, name: str) -> Limits:
        """The limits the economics preset ``name`` sets (the rest at their defaults)."""
        chosen = preset(name)
        return cls(**{k: getattr(chosen, k) for k in (*LIMIT_FIELDS, "co2_dosing_stop")})

    def __post_init__(self) -> None:
        check_settings(self)
        if self.t_air_min >= self.t_air_max:
            raise ParameterError("t_air_min", self.t_air_min, f"a value below t_air_max = {self.t_air_max}")

    @property
    def prices(self) -> tuple[float, float, float, float]:
        """Price of each violation in :data:`LIMIT_KEYS` order, per :data:`PRICE_UNIT`·h."""
        return tuple(float(getattr(self, f"price_{k}")) for k in LIMIT_KEYS)  # type: ignore[return-value]


@dataclass(frozen=True)
class Economics:
    """Prices and weights of the economic objective and the KPIs.

    Parameters
    ----------
    lettuce_price
        Price of fresh lettuce. [EUR per g fresh weight] (reference: 5.4 EUR/kg)
    social_cost_co2
        Social cost of CO2. [EUR per gCO2eq] (reference: 0.001, i.e. 1000 EUR/t)
    co2_in_objective
        Whether the MPC prices emissions at ``social_cost_co2``.
    limit_cost_in_objective
        Whether the MPC minimises the limit cost of :class:`Limits` (the KPIs always report
        it).
    cpu_power
        Power of one busy CPU core, to price the solver's own energy (docs/kpis.md, "Solver energy"). [W]
    default_price
        Electricity price when no series is given. [EUR/kWh]
    preset
        The economics preset the run was set up with (:mod:`ghmpc.control.presets`): its
        prices and the heat and CO2 sources the greenhouse installs.
    """

    lettuce_price: float = setting(_DEFAULT.lettuce_price, "price of fresh lettuce", unit="EUR/g", low=0,
                                   high=1)
    social_cost_co2: float = setting(_DEFAULT.social_cost_co2, "social cost of CO2", unit="EUR/gCO2eq",
                                     low=0, high=1)
    co2_in_objective: bool = setting(True, "social cost of CO2 in the objective",
                                     label="CO2 cost in the objective")
    limit_cost_in_objective: bool = setting(
        True, "the MPC minimises the limit cost (the KPIs report it either way)",
        label="Limit cost in the objective")
    cpu_power: float = setting(15.0, "power of one busy CPU core, prices the solver's energy",
                               unit="W", low=0, high=1000)
    default_price: float = setting(DEFAULT_PRICE, "electricity price when no series is given",
                                   unit="EUR/kWh", low=-1, high=10)
    preset: str = setting(DEFAULT_PRESET, "economics preset: paper (the reference's prices, "
                          "electric heat and CO2) or market (wholesale lettuce, gas boiler, "
                          "bought CO2; docs/kpis.md)", choices=PRESET_NAMES, label="Economics")

    @classmethod
    def of_preset(cls, name: str) -> Economics:
        """The economics of the preset ``name``: its prices (the rest at their defaults)."""
        chosen = preset(name)
        return cls(lettuce_price=chosen.lettuce_price, social_cost_co2=chosen.social_cost_co2,
                   preset=name)

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass
class Forecast:
    """What a controller knows at step ``k`` about the next ``N`` intervals.

    Attributes
    ----------
    disturbances
        (N + 1, 7) canonical model disturbances for stages k..k+N.
    price
        (N + 1,) electricity price. [EUR/kWh]
    carbon_intensity
        (N + 1,) grid carbon intensity. [gCO2eq/kWh]
    signals
        (N + 1,) series of any other stage signal, by name (e.g. a gas price).
    """

    disturbances: np.ndarray
    price: np.ndarray
    carbon_intensity: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def signal(self, name: str) -> np.ndarray:
        """The series of the stage signal ``name`` (``price``, ``carbon_intensity`` or one
        of :attr:`signals`)."""
        if name in ("price", "carbon_intensity"):
            return np.asarray(getattr(self, name), float)
        if name not in self.signals:
            raise ParameterError("forecast signal", name,
                                 f"one of price, carbon_intensity{''.join(', ' + k for k in self.signals)}",
                                 "the forecast must supply every signal the ledger prices")
        return np.asarray(self.signals[name], float)


@dataclass
class Decision:
    """A controller's answer for one step."""

    u: np.ndarray  # (4,) inputs [%]
    status: str = "ok"  # solver return status, or "ok"/"rule"/"off"
    converged: bool = True
    solve_time_s: float = 0.0  # wall time of the decision
    cpu_time_s: float = 0.0  # process CPU time of the decision (priced as solver energy)
    iterations: int = 0
    fallback: bool = False  # True when the applied u is a fallback plan
    info: dict[str, float] = field(default_factory=dict)


class Controller(Protocol):
    """A feedback controller: ``decide(k, x, forecast) -> Decision``.

    ``horizon`` is how many future stages it needs in the forecast (0 for rules). A
    controller with a method ``foresee(plant, n_steps)`` is told the series the plant will
    live (:class:`~ghmpc.control.closed_loop.Series`) before the first step: the clairvoyant
    bound (:mod:`ghmpc.control.bound`), which knows the whole period.
    """

    name: str
    horizon: int

    def reset(self, x0: np.ndarray, u_prev: np.ndarray) -> None: ...

    def decide(self, k: int, x: np.ndarray, forecast: Forecast) -> Decision: ...
