"""A run's files: ``trajectory.parquet``, ``kpis.json``, ``scenario.json``, ``report.md`` and
the PNG plot (docs/kpis.md describes the KPIs, docs/architecture.md the layers)."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from ghmpc import __version__
from ghmpc.control import registry
from ghmpc.data.sources import source_lines
from ghmpc.errors import ResultWriteError
from ghmpc.format import fmt_energy_kwh, fmt_mass_kg, fmt_money
from ghmpc.jsonio import json_default

if TYPE_CHECKING:
    from ghmpc.scenario.result import ScenarioRun


def write_outputs(run: ScenarioRun, out: Path, *, plot: bool = True) -> None:
    """trajectory.parquet, kpis.json, scenario.json, report.md and, with ``plot``, the PNG plot
    (``trajectory.png``; the app draws its own charts and leaves it out: it is a second or more
    of a run's wall time, matplotlib's import included).

    The trajectory and the KPIs are written to a temporary file and renamed, so a failed write
    (disk full) never leaves a truncated result; the error is a :class:`ResultWriteError`.
    """
    try:
        _write_outputs(run, out, plot)
    except ResultWriteError:
        raise
    except OSError as exc:
        raise ResultWriteError(exc.errno, f"cannot write the results in {out}: "
                               f"{exc.strerror or exc}; free space and rerun with --resume "
                               "(the run's parts and checkpoint are kept)") from exc


def _replace_atomically(path: Path, write: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def _write_outputs(run: ScenarioRun, out: Path, plot: bool) -> None:
    from ghmpc.control.report import kpi_table, limits_table, to_markdown
    from ghmpc.sim.simulator import contract_frame

    out.mkdir(parents=True, exist_ok=True)
    frame = run.result.frame
    written = contract_frame(frame, run.model.actuators.specs)
    _replace_atomically(out / "trajectory.parquet",
                        lambda p: written.to_parquet(p, index=False))
    payload = {**run.kpis, "sources": run.sources, "settings": run.settings.to_dict()}
    text = json.dumps(payload, indent=2, default=json_default)
    _replace_atomically(out / "kpis.json", lambda p: p.write_text(text))
    # the scenario file records the calm-wind floor that was applied, by value
    scenario = {**run.settings.to_dict(), "calm_wind_floor": run.settings.wind_floor}
    (out / "scenario.json").write_text(json.dumps(scenario, indent=2))
    s = run.settings
    flat = s.to_dict()
    bound = _bound_record(run)
    if bound is not None:
        (out / "bound.json").write_text(json.dumps(bound, indent=2, default=json_default))
    if plot:
        from ghmpc.plots import plot_trajectory

        plot_trajectory(frame, out / "trajectory.png",
                        f"{flat['controller']} — {run.weather.location.name} — {flat['variant']}",
                        limits=s.limits, weather=run.weather.weather,
                        timezone=run.weather.location.timezone,
                        dry_ratio=run.model.lettuce.dry_ratio,
                        actuators=run.model.actuators.specs)
    table = kpi_table(run.kpis, specs=run.model.actuators.specs)
    k = run.kpis
    sv = k.get("solver", {})
    moved, moved_note = s.run_start()
    start_text = f"{moved:%Y-%m-%dT%H:%M:%SZ}" if moved_note else flat["start"]
    ctrl = registry.get(flat["controller"])
    lines = [
        f"# ghmpc run: {ctrl.name} ({ctrl.label})",
        "",
        f"* command: `ghmpc run --scenario {out / 'scenario.json'}`",
        f"* ghmpc {__version__}, Python {platform.python_version()}",
        f"* {flat['days']:g} days from {start_text} at {s.dt:g} s ({s.n_steps} steps), horizon "
        + k.get("meta", {}).get("mpc_horizon", str(flat["horizon"])),
        f"* site: {run.weather.location.name} ({run.weather.location.latitude:g}, "
        f"{run.weather.location.longitude:g}), time zone {run.weather.location.timezone} "
        f"(times here are UTC, the plot's local); variant "
        f"`{flat['variant']}`"
        + (f" with `{flat['corrections']}`" if flat['corrections'] else "")
        + (f"; calm wind raised to at least {s.wind_floor:g}" if s.wind_floor else ""),
        _areas_line(k.get("meta", {}), s.greenhouse.shape),
        _prices_line(s.economics, k.get("meta", {}).get("loads", {})),
        "* objective: the KPIs' net over the whole period, every term of it (below, "
        "\"Clairvoyant bound\")" if bound is not None else
        f"* objective: CO2 cost {'in' if flat['co2_cost'] else 'not in'} it, limit cost "
        f"{'in' if flat['limit_cost'] else 'not in'} it" if ctrl.has_solver else
        f"* controller `{ctrl.name}`, {ctrl.label} (no objective; it is charged the same "
        "ledger)",
        *([f"* controller options: {_options_text(s.control.controller_options)}"]
          if s.control.controller_options else []),
        *([f"* MPC derivatives: {k['meta']['mpc_derivatives']}"]
          if k.get("meta", {}).get("mpc_derivatives") else []),
        f"* wall time {run.result.wall_s:.1f} s (controller build {run.build_s:.1f} s)"
        + (f", the sum of the pieces of a run stopped and resumed at step "
           f"{run.result.resumed_from}" if run.result.resumed_from else ""),
        "",
        "## Money",
        "",
        f"**Net {fmt_money(k['net'])}** = total {fmt_money(k['total'])} (money, the CO2 rows "
        f"included) + limit cost {fmt_money(k['limit_cost'])}, over the whole run of {flat['days']:g} "
        "days. Revenues are positive, costs negative; the crop row is the value of the whole "
        "standing crop at the end, the seedlings row its value at the start (definitions: "
        "docs/kpis.md).",
        "",
        to_markdown(table),
        "",
        "## Limits: hours outside, degree-hours and their cost",
        "",
        to_markdown(limits_table(k)),
        "",
        "## Crop, energy, emissions",
        "",
        to_markdown(_physical_table(k)),
        "",
        *_plausibility_lines(k.get("plausibility")),
        *_bound_lines(bound),
        "## Solver",
        "",
        to_markdown(_solver_summary(sv)) if ctrl.has_solver and
        sv.get("solve_time_median_s") is not None else
        f"No optimisation ({ctrl.label}).",
        "",
        *_forecast_lines(k.get("forecast")),
        "## Data sources",
        "",
    ]
    lines += source_lines(run.sources)
    for note in run.weather.notes:
        lines.append(f"* note: {note}")
    lines += ["", "![trajectory](trajectory.png)", ""] if plot else [""]
    (out / "report.md").write_text("\n".join(lines))


def _bound_record(run: ScenarioRun) -> dict[str, Any] | None:
    """bound.json of a run of the clairvoyant bound (its controller's ``bound`` statistics),
    or None for any other run."""
    solved = (run.result.stats or {}).get("bound")
    if not isinstance(solved, dict):
        return None
    from ghmpc.control.bound import bound_record
    from ghmpc.control.ledger import Ledger

    first = run.result.frame.iloc[0]
    value = Ledger(run.model, run.settings.economics).crop_value_per_dry_g_m2
    dry_x0 = sum(float(first[name]) for name in ("x_sdw", "x_nsdw"))
    offset = value * (dry_x0 - float(run.kpis["physical"]["dry_weight_start_g_m2"]))
    return bound_record(solved, run.kpis, offset)


def _bound_lines(bound: dict[str, Any] | None) -> list[str]:
    """The report's section on the clairvoyant bound (bound.json), or nothing."""
    if bound is None:
        return []
    sv, grid = bound["solver"], bound["control_grid"]
    # a windowed period: how it was solved and which plan played (a polish at its cap is no
    # failure when the stitched plan plays)
    method = (f" Solved by {bound['method']}; played back: {bound['played_back']}."
              if "method" in bound else "")
    guide = f", horizon {sv['guide_horizon']}," if sv.get("guide_horizon") else ""
    return [
        "## Clairvoyant bound", "",
        f"One optimal control problem over the whole period ({grid['intervals']:,} intervals "
        f"of {grid['dt_s']:g} s; inputs {grid['inputs']}; dynamics {grid['dynamics']}), "
        f"{bound['knowledge']} known, objective {bound['objective']}.{method} IPOPT (MUMPS), "
        f"last solve: {sv['solver_status']} after {sv['iterations']:,} iterations in all, "
        f"{sv['solve_wall_s']:,.1f} s "
        f"wall, {sv['solve_cpu_s']:,.1f} s CPU, peak memory {sv['peak_rss_mb']:,.0f} MB; "
        f"{sv['variables']:,} variables, {sv['constraints']:,} constraints; started from "
        f"the economic MPC's closed loop{guide} (planned net "
        f"{fmt_money(sv['guess_planned_net_eur'])}, {sv['guide_wall_s']:,.1f} s).", "",
        f"Planned net {fmt_money(bound['planned_net_eur'])}, realised by the plant "
        f"{fmt_money(bound['net_eur'])} (difference "
        f"{fmt_money(bound['realised_minus_planned_eur'])}: the collocation against CVODES).",
        "",
        f"{bound['how_it_is_a_bound']} {bound['local_optimum']} {bound['solver_energy']}", ""]


def _options_text(options: Any, prefix: str = "") -> str:
    """``name=value`` of each controller option (a nested table's fields as ``table.name``)."""
    parts = []
    for name, value in options.items():
        if isinstance(value, dict):
            parts.append(_options_text(value, f"{prefix}{name}."))
        else:
            parts.append(f"`{prefix}{name}={value}`")
    return ", ".join(parts)


def _areas_line(meta: dict[str, Any], shape: str) -> str:
    """The floor and cultivated areas the money rows are totals over."""
    floor, crop = meta.get("floor_area_m2"), meta.get("cultivated_area_m2")
    if floor is None or crop is None:
        return f"* greenhouse: {shape}"
    def area(x: float) -> str:
        return f"{x:,.1f}".removesuffix(".0")

    return (f"* greenhouse: {shape}, floor {area(floor)} m², cultivated {area(crop)} m² "
            f"({100 * crop / floor:.0f} %); the crop and money rows are for the whole house")


def _prices_line(economics: Any, loads: dict[str, Any]) -> str:
    """The economics preset, the lettuce price, the social cost of carbon with the rate's
    source, and the price of each carrier the run's ``loads`` (``meta.loads``) draw at a
    constant price (docs/kpis.md, "Economics presets"); signals are under "Data sources"."""
    from ghmpc.control.ledger import CARRIERS
    from ghmpc.control.presets import social_cost_note

    fixed = [CARRIERS[name] for name in dict.fromkeys(v["carrier"] for v in loads.values())
             if name in CARRIERS and not isinstance(CARRIERS[name].price, str)]
    return (f"* prices (economics `{economics.preset}`): lettuce "
            f"{fmt_money(economics.lettuce_price * 1000, 'EUR/kg')} fresh weight; social cost "
            f"of carbon {social_cost_note(economics.preset, economics.social_cost_co2)}"
            + "".join(f"; {c.label} {fmt_money(float(c.price), 'EUR/' + c.unit)} ({c.source})"
                      for c in fixed))


def _plausibility_lines(section: dict[str, Any] | None) -> list[str]:
    """The report's plausibility section: the figures outside their envelope first (marked),
    then the rest (docs/kpis.md, "Plausibility")."""
    if not section:
        return []
    from ghmpc.control.plausibility import plausibility_table
    from ghmpc.control.report import to_markdown

    table = plausibility_table(section)
    table["status"] = [f"**{v}**" if v == "OUTSIDE" else v for v in table["status"]]
    n, total = section["n_outside"], len(section["figures"])
    lead = (f"**{n} of {total} figures lie outside** the envelope a grower or a greenhouse "
            "physicist would accept; they come first." if n else
            f"All {total} figures judged lie inside their envelopes.")
    return ["## Plausibility", "",
            f"{lead} Each envelope, its source and what a value outside means: docs/kpis.md, "
            f"\"Plausibility\"; {section['daylight']}.", "",
            to_markdown(table), ""]


def _forecast_lines(fe: dict[str, Any] | None) -> list[str]:
    """The report's forecast section: kind, seed and RMSE at a few lead times."""
    if not fe:
        return []
    from ghmpc.control.forecast import forecast_table_rows
    from ghmpc.control.report import to_markdown

    seed = f", seed {fe['seed']}" if fe.get("seed") is not None else ""
    lines = ["## Forecast", "",
             f"The controller planned on the `{fe['kind']}` forecast{seed}; the plant lived the "
             "actual weather (docs/forecasts.md). RMSE of what it was told, by lead time:", ""]
    header, rows = forecast_table_rows(fe)
    table = pd.DataFrame([r[1:] for r in rows], columns=header[1:],
                         index=pd.Index([r[0] for r in rows], name=header[0]))
    return [*lines, to_markdown(table), ""]


def _physical_table(kpis: dict[str, Any]) -> pd.DataFrame:
    from ghmpc.model.actuators import ACTUATOR_SPECS, BOILER, HEAT_PUMP, PURE_CO2

    p = kpis["physical"]
    specs = (*ACTUATOR_SPECS, BOILER, HEAT_PUMP, PURE_CO2)
    loads = kpis.get("meta", {}).get("loads", {})
    carriers = {v["carrier"] for v in loads.values() if v["unit"] == "kWh"} or {"electricity"}
    total = "Electricity [kWh]" if carriers == {"electricity"} else (
        f"Energy, {' and '.join(sorted(carriers))} [kWh]")
    rows = [
        ("Fresh weight, start → end [g/m²]",
         f"{p['fresh_weight_start_g_m2']:,.0f} → {p['fresh_weight_end_g_m2']:,.0f}"),
        ("Yield increase [%]", f"{p['yield_increase_pct']:,.1f}"),
        ("Harvest [kg fresh]", fmt_mass_kg(p["harvest_kg"], "")),
        (total, fmt_energy_kwh(p["energy_total_kwh"], "")),
        # the heat sources' share, the largest load of a heated house
        *((f"of which {a.label.lower()} [kWh]", fmt_energy_kwh(p[f"energy_{a.name}_kwh"], ""))
          for a in specs if a.delivers == "heat" and f"energy_{a.name}_kwh" in p),
        # a carrier bought by mass, never added to the kWh
        *((f"{a.label} bought [kg]", fmt_mass_kg(p[f"bought_{a.name}_kg"], ""))
          for a in specs if f"bought_{a.name}_kg" in p),
        ("Emissions [kg CO2e]", fmt_mass_kg(p["emissions_total_kg"], "")),
        ("CO2 injected [kg]", fmt_mass_kg(p["co2_injected_kg"], "")),
        ("Air temperature, min / max [°C]", f"{p['t_air_min_c']:.1f} / {p['t_air_max_c']:.1f}"),
        ("CO2, max [ppm]", f"{p['co2_max_ppm']:,.0f}"),
        ("RH, max [%]", f"{p['rh_max_pct']:.1f}"),
        ("Mean electricity price [EUR/kWh]", f"{p['mean_price_eur_kwh']:.4f}"),
        ("Mean carbon intensity [g/kWh]", f"{p['mean_carbon_intensity_g_kwh']:.0f}"),
        *([("Mean gas price [EUR/kWh]", f"{p['mean_gas_price']:.4f}")]
          if "mean_gas_price" in p else []),
    ]
    return pd.DataFrame({"value": [v for _, v in rows]},
                        index=pd.Index([n for n, _ in rows], name="figure"))


def _solver_summary(sv: dict[str, Any]) -> pd.DataFrame:
    conv = sv.get("converged_share")
    rows = [
        ("steps", f"{sv.get('steps', 0):,}"),
        ("converged (stated tolerance met)", "" if conv is None else f"{100 * conv:.1f} %"),
        ("applied without meeting it (acceptable level, the best feasible iterate of a solve "
         "that stalled or reached its iteration cap, or a repaired one)",
         f"{sv.get('suboptimal_applied', 0)}"),
        ("fallbacks (shifted previous plan)", f"{sv.get('fallbacks', 0)}"),
        ("solve time median / p95 / max [ms]",
         f"{1e3 * sv['solve_time_median_s']:.0f} / {1e3 * sv['solve_time_p95_s']:.0f} / "
         f"{1e3 * sv['solve_time_max_s']:.0f}"),
        ("iterations mean / max", f"{sv.get('iterations_mean', 0):.1f} / {sv.get('iterations_max', 0)}"),
        ("solver CPU [s]", f"{sv.get('cpu_s_total', 0.0):,.1f}"),
    ]
    return pd.DataFrame({"value": [v for _, v in rows]},
                        index=pd.Index([n for n, _ in rows], name="solver"))


__all__ = ["write_outputs"]
