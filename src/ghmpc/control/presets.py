"""Economics presets: the prices a run is scored with and the heat and CO2 sources it installs,
as one named set (docs/kpis.md, "Economics presets").

``paper`` is the reference platform's (Wadinger et al., ECC 2025, Table I): 5.4 EUR per kg of
fresh lettuce, 1000 EUR/t social cost, a resistive electric heater and a CO2 generator run on
electricity. ``market`` is what a grower in north-western Europe faces: a wholesale lettuce
price, heat from a condensing gas boiler, pure CO2 bought per kg and the German Environment
Agency's social cost of carbon. A scenario's own ``lettuce_price``, ``social_cost_co2`` and
``heat_source`` override a preset's.
"""

from __future__ import annotations

from dataclasses import dataclass

from ghmpc.errors import ParameterError


@dataclass(frozen=True)
class EconomicsPreset:
    """One preset.

    Parameters
    ----------
    name
        ``paper`` or ``market``.
    lettuce_price
        Price of fresh lettuce. [EUR per g fresh weight]
    lettuce_source
        Where that price comes from.
    social_cost_co2
        Social cost of carbon. [EUR per gCO2eq]
    social_cost_source
        Where that value comes from (printed in every report).
    heat_source
        The heat source installed unless the scenario names one
        (:data:`~ghmpc.model.actuators.HEAT_SOURCES`).
    co2_source
        The CO2 source installed (:data:`~ghmpc.model.actuators.CO2_SOURCES`).
    co2_dosing_stop
        Whether dosing stops at the CO2 limit as a hard bound.
    co2_max
        The CO2 limit, where dosing stops with ``co2_dosing_stop``. [ppm]
    co2_vent_max
        The ventilation above which dosing is cut back with ``co2_dosing_stop``, to 1 % at full
        ventilation: a climate computer's CO2 set point that falls as the vents open.
        [% of the fan]
    rh_max, price_rh_high
        The humidity limit [%] and the price of RH above it [EUR per %RH·h]: the disease risk
        (docs/kpis.md, "Economics presets").
    t_air_min, price_air_low
        The lowest air temperature the crop is kept at [°C] and the price of air below it
        [EUR per K·h].
    """

    name: str
    lettuce_price: float
    lettuce_source: str
    social_cost_co2: float
    social_cost_source: str
    heat_source: str
    co2_source: str
    co2_dosing_stop: bool
    co2_max: float = 1200.0
    co2_vent_max: float = 100.0
    rh_max: float = 90.0
    price_rh_high: float = 0.05
    t_air_min: float = 10.0
    price_air_low: float = 0.5


#: Where the reference's social cost of carbon comes from: its 1000 EUR/t, the order of the
#: estimate of Bilal and Känzig (USD 1,065 per t CO2).
SOCIAL_COST_SOURCE = ("the reference platform's default, after Bilal and Känzig 2024, "
                      "NBER Working Paper 32450: USD 1,065 per t")

#: The presets, by name.
PRESETS: dict[str, EconomicsPreset] = {
    "paper": EconomicsPreset(
        "paper", 0.0054, "the reference platform's 5.4 EUR/kg (Wadinger et al., ECC 2025, Table I)",
        0.001, SOCIAL_COST_SOURCE,
        "electric", "generator", False),
    "market": EconomicsPreset(
        "market", 0.0018,
        "Belgian auction butterhead, 0.40 EUR a head in December (Freshplaza, \"Belgian market "
        "wants large and heavy lettuce\"), over a 225 g head (Be Fresh Produce)",
        0.00099,
        "German Environment Agency (UBA), Methodological Convention 4.0: 990 EUR2025/t CO2eq "
        "for 2025 emissions at a 0 % pure rate of time preference (GIVE model, Rennert et al. "
        "2022; 345 EUR/t at 1 %)",
        "boiler", "pure", True,
        # dosing to 1000 ppm by day, cut back as the fan vents beyond 30 %, venting from 87 %
        # RH: a Dutch house's set points; humidity priced 20x and cold 10x the paper's, above
        # what venting and the boiler's heat cost, so that the MPC acts on them (docs/kpis.md,
        # "Economics presets")
        co2_max=1000.0, co2_vent_max=30.0, rh_max=87.0, price_rh_high=1.0, t_air_min=10.0,
        price_air_low=5.0),
}
#: The scenario settings of :class:`ghmpc.control.base.Limits` a preset sets.
LIMIT_FIELDS: tuple[str, ...] = ("co2_max", "co2_vent_max", "rh_max", "price_rh_high", "t_air_min",
                                 "price_air_low")
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)
#: The preset of a scenario that names none: the market's, everywhere but ``ghmpc reproduce``
#: (which pins the paper's, :func:`ghmpc.experiments.table.table_base`).
DEFAULT_PRESET = "market"
#: The preset of a ``scenario.json`` written before the presets existed: it records every
#: setting of its time but not ``economics``, and its prices were the paper's.
LEGACY_PRESET = "paper"
#: ``heat_source`` that stands for the preset's own.
PRESET_HEAT_SOURCE = "auto"


def preset(name: str) -> EconomicsPreset:
    """The preset called ``name``."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError("economics", name, " | ".join(PRESETS)) from None


def social_cost_note(preset_name: str, social_cost_co2: float) -> str:
    """The report line of the social cost of carbon: its rate and where it comes from."""
    p = preset(preset_name)
    rate = social_cost_co2 * 1e6
    source = (p.social_cost_source if social_cost_co2 == p.social_cost_co2
              else "set in the scenario, social_cost_co2")
    return f"{rate:,.0f} EUR/t CO2e ({source})"


__all__ = ["DEFAULT_PRESET", "LEGACY_PRESET", "LIMIT_FIELDS", "PRESETS", "PRESET_HEAT_SOURCE", "PRESET_NAMES", "SOCIAL_COST_SOURCE",
           "EconomicsPreset",
           "preset", "social_cost_note"]
