"""What every controller sees and returns, and the economic settings shared by controllers,
closed loop and KPIs."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ghmpc.errors import ParameterError, check_range
from ghmpc.model.actuators import DEFAULT_PRICE, DEFAULT_SOCIAL_COST


@dataclass(frozen=True)
class Limits:
    """Soft operating limits (SPEC §0 item 3), enforced by the MPC with slack penalties and
    reported as hours outside by the KPIs.

    Parameters
    ----------
    co2_max
        Upper CO2 limit. [ppm]
    t_air_min, t_air_max
        Air temperature band. [°C]
    rh_max
        Upper relative humidity. [%]
    """

    co2_max: float = 1200.0
    t_air_min: float = 10.0
    t_air_max: float = 30.0
    rh_max: float = 90.0

    def __post_init__(self) -> None:
        check_range("co2_max", self.co2_max, 300, 10000, unit="ppm")
        check_range("t_air_min", self.t_air_min, -20, 40, unit="°C")
        check_range("t_air_max", self.t_air_max, -10, 60, unit="°C")
        check_range("rh_max", self.rh_max, 10, 100, unit="%")
        if self.t_air_min >= self.t_air_max:
            raise ParameterError("t_air_min", self.t_air_min, f"a value below t_air_max = {self.t_air_max}")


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
    cpu_power
        Power of one busy CPU core, to price the solver's own energy (SPEC §0 item 4). [W]
    default_price
        Electricity price when no series is given. [EUR/kWh]
    """

    lettuce_price: float = 0.0054
    social_cost_co2: float = DEFAULT_SOCIAL_COST
    co2_in_objective: bool = True
    cpu_power: float = 15.0
    default_price: float = DEFAULT_PRICE

    def __post_init__(self) -> None:
        check_range("lettuce_price", self.lettuce_price, 0, 1, unit="EUR/g")
        check_range("social_cost_co2", self.social_cost_co2, 0, 1, unit="EUR/g")
        check_range("cpu_power", self.cpu_power, 0, 1000, unit="W")
        check_range("default_price", self.default_price, -1, 10, unit="EUR/kWh")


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
    """

    disturbances: np.ndarray
    price: np.ndarray
    carbon_intensity: np.ndarray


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

    ``horizon`` is how many future stages it needs in the forecast (0 for rules).
    """

    name: str
    horizon: int

    def reset(self, x0: np.ndarray, u_prev: np.ndarray) -> None: ...

    def decide(self, k: int, x: np.ndarray, forecast: Forecast) -> Decision: ...
