"""KPI tables and labels: one run's or a league's KPIs laid out and printed.

:func:`kpi_table` and :func:`league_table` lay out the dicts of
:func:`ghmpc.control.kpi.compute_kpis` like the paper's table (Wadinger et al., ECC 2025,
Table I; docs/experiments.md, "The paper's figures"), :func:`limits_table` the limits,
:func:`league_report` the league's page, and :func:`to_markdown` prints any of them without
``tabulate``. Labels and units: docs/kpis.md, "Tables".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ghmpc.control import registry
from ghmpc.control.base import LIMIT_KEYS, limit_price_unit
from ghmpc.control.kpi import DEGREE_HOUR_UNITS, SOLVER_LOAD
from ghmpc.control.plausibility import outside_summary
from ghmpc.errors import ParameterError
from ghmpc.format import fmt_energy_kwh, fmt_mass_kg, fmt_money, fmt_number
from ghmpc.model.actuators import ACTUATOR_SPECS, BOILER, HEAT_PUMP, PURE_CO2, ActuatorSpec


def row_labels_of(specs: Sequence[ActuatorSpec] = ACTUATOR_SPECS) -> dict[str, str]:
    """Labels of the paper's table per EUR row, the loads by their specs' short labels."""
    short = {**{s.name: s.short_label for s in specs}, SOLVER_LOAD: "Solver"}
    return {
        "lettuce_revenue": "Crop value at end (lettuce)",
        **{f"energy_{a}": f"Energy ({label})" for a, label in short.items()},
        **{f"co2_{a}": f"CO2 ({label})" for a, label in short.items()},
        "seedlings": "Seedlings (crop value at start)",
        "total": "Total (money, CO2 rows included)",
    }

#: Every actuator a scenario can install: the default four and the heat and CO2 sources that
#: stand in for the heater and the generator (labels of tables that hold runs of either).
KNOWN_SPECS: tuple[ActuatorSpec, ...] = (*ACTUATOR_SPECS, BOILER, HEAT_PUMP, PURE_CO2)
#: Labels of the paper's table, per EUR row (default actuators).
ROW_LABELS: dict[str, str] = row_labels_of()
#: The money summary rows after the total, per run: (key, label).
SUMMARY_ROWS: tuple[tuple[str, str], ...] = (
    ("money_without_co2", "Money without the CO2 rows"),
    ("limit_cost", "Limit cost"),
    ("net", "Net (total + limit cost)"),
)
#: Physical and limit rows :func:`league_table` adds with ``physical=True``: (section, key, label).
PHYSICAL_ROWS: tuple[tuple[str, str, str], ...] = (
    ("physical", "energy_total_kwh", "Energy [kWh]"),
    ("physical", "emissions_total_kg", "Emissions [kg CO2e]"),
    ("physical", "fresh_weight_end_g_m2", "Fresh weight at end [g/m²]"),
    ("physical", "yield_increase_pct", "Yield increase [%]"),
    ("limits_hours", "co2_above_max", "CO2 above limit [h]"),
    ("limits_hours", "t_air_below_min", "Air below limit [h]"),
    ("limits_hours", "t_air_above_max", "Air above limit [h]"),
    ("limits_hours", "rh_above_max", "RH above limit [h]"),
    ("degree_hours", "air_low", "Air below limit [K·h]"),
    ("degree_hours", "air_high", "Air above limit [K·h]"),
    ("degree_hours", "co2_high", "CO2 above limit [ppm·h]"),
    ("degree_hours", "rh_high", "RH above limit [%RH·h]"),
)

def summary_values(kpis: Mapping[str, Any]) -> dict[str, float]:
    """The money summary of a run [EUR]: the total without the CO2 rows (what a controller that
    ignores the social cost is paid), the limit cost and the net."""
    eur = kpis["eur"]
    co2 = sum(float(v) for k, v in eur.items() if k.startswith("co2_"))
    out = {"money_without_co2": float(eur["total"]) - co2}
    if "limit_cost" in kpis:  # KPIs written before the ledger have no limit cost
        out["limit_cost"] = float(kpis["limit_cost"])
        out["net"] = float(kpis["net"])
    return out


def kpi_table(kpis: Mapping[str, Any], column: str = "EUR",
              specs: Sequence[ActuatorSpec] = KNOWN_SPECS) -> pd.DataFrame:
    """The EUR rows of one run, in the order the run booked them, labelled like the paper's
    table (one column ``column``; the loads by the short labels of ``specs``, a load without a
    spec by its name), then the money summary (:data:`SUMMARY_ROWS`)."""
    eur = kpis["eur"]
    keys = [*(k for k in eur if k != "total"), "total"]
    labels = row_labels_of(specs)
    summary = summary_values(kpis)
    extra = [(label, summary[key]) for key, label in SUMMARY_ROWS if key in summary]
    df = pd.DataFrame({column: [float(eur[k]) for k in keys] + [v for _, v in extra]},
                      index=pd.Index([labels.get(k, k) for k in keys] + [lab for lab, _ in extra],
                                     name="KPI"))
    return df


#: Per limit (ledger order): label, the limit's key in ``meta.limits``, its hours key.
_LIMIT_ROWS: dict[str, tuple[str, str, str]] = {
    "air_low": ("Air below the minimum", "t_air_min", "t_air_below_min"),
    "air_high": ("Air above the maximum", "t_air_max", "t_air_above_max"),
    "co2_high": ("CO2 above the maximum", "co2_max", "co2_above_max"),
    "rh_high": ("RH above the maximum", "rh_max", "rh_above_max"),
}
_LIMIT_VALUE_UNITS: dict[str, str] = {"air_low": "°C", "air_high": "°C", "co2_high": "ppm",
                                      "rh_high": "%"}


def limits_table(kpis: Mapping[str, Any]) -> pd.DataFrame:
    """One row per limit: the limit, hours outside, degree-hours, price and cost [EUR]."""
    meta = kpis.get("meta", {})
    prices = list(meta.get("limit_prices", {}).values())
    rows = []
    for j, key in enumerate(LIMIT_KEYS):
        label, lim_key, hours_key = _LIMIT_ROWS[key]
        rows.append({
            "limit": label,
            "at": f"{float(meta.get('limits', {}).get(lim_key, math.nan)):g} {_LIMIT_VALUE_UNITS[key]}",
            "hours outside [h]": float(kpis["limits_hours"][hours_key]),
            "degree-hours": float(kpis["degree_hours"][key]),
            "unit": DEGREE_HOUR_UNITS[key],
            "price": f"{prices[j]:g} {limit_price_unit(key)}" if j < len(prices) else "",
            "cost [EUR]": float(kpis["limit_cost_eur"][key]),
        })
    return pd.DataFrame(rows).set_index("limit")


def league_table(runs: Mapping[str, Mapping[str, Any]], *, physical: bool = False) -> pd.DataFrame:
    """One column per controller (``name -> kpis``), rows as in :func:`kpi_table`; with
    ``physical`` also energy, emissions, final fresh weight, yield increase and limit hours."""
    if not runs:
        raise ParameterError("runs", {}, "at least one run (name -> kpis)")
    cols = [kpi_table(k, column=name) for name, k in runs.items()]
    df = pd.concat(cols, axis=1)
    if physical:
        extra = pd.DataFrame(
            {name: [float(k.get(sec, {}).get(key, math.nan)) for sec, key, _ in PHYSICAL_ROWS]
             for name, k in runs.items()},
            index=pd.Index([label for _, _, label in PHYSICAL_ROWS], name="KPI"),
        )
        df = pd.concat([df, extra])
    return df


def _format_value(v: Any, floatfmt: str | None) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        f = float(v)
        if math.isnan(f):
            return ""
        if floatfmt is not None:
            return format(f, floatfmt)
        if f == 0.0:
            return "0"
        return fmt_number(f)  # the rule of ghmpc.format: no exponents, no -0.00, "< 0.01"
    return str(v)


def to_markdown(df: pd.DataFrame, floatfmt: str | None = None, *, right: bool = False) -> str:
    """A GitHub-flavoured Markdown table of ``df``, index first, numbers right-aligned.

    Written here so that reports need no ``tabulate``. ``floatfmt`` (e.g. ``".2f"``) formats all
    floats; by default the rule of :mod:`ghmpc.format` (two decimals with thousands separators,
    ``< 0.01`` below 0.005, zero below 1e-9). ``right``: right-align every column but the index
    (for numbers already formatted as text).
    """
    header = [str(df.index.name or ""), *(str(c) for c in df.columns)]
    body = [[str(idx), *(_format_value(v, floatfmt) for v in row)]
            for idx, row in zip(df.index, df.itertuples(index=False), strict=True)]
    numeric = [False] + [right or pd.api.types.is_numeric_dtype(df[c]) for c in df.columns]
    widths = [max([len(header[j]), 3, *(len(r[j]) for r in body)]) for j in range(len(header))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if num else c.ljust(w)
                                 for c, w, num in zip(cells, widths, numeric, strict=True)) + " |"

    rule = "| " + " | ".join(("-" * (w - 1) + ":") if num else "-" * w
                             for w, num in zip(widths, numeric, strict=True)) + " |"
    return "\n".join([line(header), rule, *(line(r) for r in body)]) + "\n"


#: Unit of each :data:`PHYSICAL_ROWS` label's figure, for :func:`league_report`.
_PHYSICAL_FORMAT = {"kWh": fmt_energy_kwh, "kg CO2e": fmt_mass_kg}


def _cell(label: str, v: float) -> str:
    unit = label[label.rfind("[") + 1: -1] if label.endswith("]") else "EUR"
    if unit == "EUR":
        return fmt_money(v, "")
    return _PHYSICAL_FORMAT.get(unit, lambda x, _u: fmt_number(x, "", 1))(v, "")


#: The league's row of :func:`bound_shares`.
SHARE_LABEL = "Share of the bound's gain over no control [%]"


def bound_shares(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, float] | None:
    """Each column's share of the clairvoyant bound's gain over no control,
    ``(net - net_none) / (net_bound - net_none)``, by the controller each run names
    (``meta.controller``: :data:`~ghmpc.control.registry.BOUND` and
    :data:`~ghmpc.control.registry.NO_CONTROL`); None unless the league has both. NaN
    everywhere when the bound gains nothing over no control (the share is then undefined)."""
    def column_of(name: str) -> str | None:
        return next((c for c, k in runs.items()
                     if k.get("meta", {}).get("controller") == name), None)

    bound, zero = column_of(registry.BOUND), column_of(registry.NO_CONTROL)
    if bound is None or zero is None:
        return None
    net0 = float(runs[zero]["net"])
    gain = float(runs[bound]["net"]) - net0
    return {c: (float(k["net"]) - net0) / gain if gain > 0 else math.nan
            for c, k in runs.items()}


def league_cells(runs: Mapping[str, Mapping[str, Any]], *, physical: bool = True
                 ) -> pd.DataFrame:
    """:func:`league_table` as text: every row label with its unit (``[EUR]`` for the money
    rows), numbers by the rule of :mod:`ghmpc.format`, and with a bound and no control
    among the columns the share of the bound's gain (:func:`bound_shares`) after the net;
    for ``league.md`` and the terminal."""
    df = league_table(runs, physical=physical)
    shares = bound_shares(runs)
    if shares is not None:
        at = list(df.index).index(dict(SUMMARY_ROWS)["net"]) + 1
        row = pd.DataFrame({c: [100.0 * shares[c]] for c in df.columns},
                           index=pd.Index([SHARE_LABEL]))
        df = pd.concat([df.iloc[:at], row, df.iloc[at:]])
    labels = [lab if lab.endswith("]") else f"{lab} [EUR]" for lab in df.index]
    return pd.DataFrame({c: [_cell(lab, v) for lab, v in zip(labels, df[c], strict=True)]
                         for c in df.columns}, index=pd.Index(labels, name="KPI (over the run)"))


def league_report(runs: Mapping[str, Mapping[str, Any]], *, days: float, start: str, dt: float,
                  horizon: int, variant: str, limits: Any, extra: str = "",
                  folder: Callable[[str], str] | None = None) -> str:
    """``league.md``: one column per controller, every row with its unit, the limits and their
    prices stated, numbers by the rule of :mod:`ghmpc.format`. ``limits``: the
    :class:`~ghmpc.control.base.Limits` (or run settings) the runs were charged with;
    ``extra``: markdown placed after the table (e.g. the value of a perfect forecast);
    ``folder(column)``: each run's folder (default: the column's name)."""
    where = folder or (lambda n: n)
    cells = league_cells(runs)
    lim = (f"air {limits.t_air_min:g}–{limits.t_air_max:g} °C, CO2 at most {limits.co2_max:g} "
           f"ppm, RH at most {limits.rh_max:g} %; priced at {limits.price_air_low:g} EUR per "
           f"K·h below and {limits.price_air_high:g} EUR per K·h above the air band, "
           f"{limits.price_co2_high:g} EUR per 100 ppm·h of CO2 and {limits.price_rh_high:g} "
           "EUR per %RH·h of RH above their limits")
    return (
        f"# Controller league\n\n{days:g} days from {start}, dt {dt:g} s, horizon {horizon}, "
        f"variant {variant}; every controller is charged the same ledger (docs/kpis.md).\n\n"
        f"Limits: {lim}.\n\n"
        "How to read it: every amount is a total over the whole run of "
        f"{days:g} days, not a rate per day. EUR rows first (revenues positive, costs "
        "negative); the crop row is the value of the whole standing crop at the end, the "
        "seedlings row its value at the start. *Total* is the money, the social cost of the "
        "CO2 rows included; *Money without the CO2 rows* is what a controller that ignores that "
        "cost (nempc-money) optimises; *Limit cost* prices the degree-hours outside the limits; "
        "*Net* = total + limit cost is what the economic MPC maximises. Energy, emissions, "
        "hours and degree-hours outside each limit follow."
        + (f" *{SHARE_LABEL[:-4]}* = (net − net of none) / (net of the bound − net of none): "
           "the share of what the clairvoyant bound gains over no control that each "
           "controller gains (the bound's net is a feasible plan's, an estimate of the best "
           "possible from below; docs/control.md, \"The clairvoyant bound\")."
           if bound_shares(runs) is not None else "")
        + f"\n\n{to_markdown(cells, right=True)}\n"
        "Figures outside their plausibility envelope (docs/kpis.md, \"Plausibility\"; each "
        "run's report lists them all):\n\n"
        + "".join(f"* {n}: {outside_summary(k.get('plausibility'))}\n" for n, k in runs.items())
        + f"\n{extra}Per-run reports: "
        + ", ".join(f"[{n}]({where(n)}/report.md)" for n in runs) + "\n")


__all__ = [
    "KNOWN_SPECS", "PHYSICAL_ROWS", "ROW_LABELS", "SHARE_LABEL", "SUMMARY_ROWS", "bound_shares",
    "kpi_table", "league_cells",
    "league_report", "league_table", "limits_table", "row_labels_of", "summary_values",
    "to_markdown",
]
