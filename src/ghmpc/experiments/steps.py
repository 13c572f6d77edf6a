"""The paper's step-response experiment (docs/experiments.md, "The paper's figures"): open loop, one actuator at a time.

The climate is spun up with every actuator off (25 h at the first weather row, the crop
frozen), then at t = 0 one actuator jumps to 100 % and stays there — ventilation, heating,
humidification or CO2 enrichment — or nothing changes ("no step"). The structural (SDW) and
non-structural (NSDW) dry weights are compared with the no-step run. The paper's qualitative
claims are checked with explicit thresholds (:data:`CLAIM_THRESHOLDS`), in each model variant.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pandas as pd

from ghmpc.errors import ParameterError
from ghmpc.experiments.report import header_lines, sources_lines, write_report
from ghmpc.jsonio import clean_json, json_default
from ghmpc.scenario.spec import DEFAULT_START

if TYPE_CHECKING:
    from ghmpc.model.model import GreenhouseModel

#: Step name -> the climate channel (:data:`ghmpc.model.climate.CHANNELS`) whose actuators run
#: at 100 % for the whole run, the others off; None: all off.
STEPS: dict[str, str | None] = {
    "no step": None,
    "ventilation": "air_flow",
    "heating": "heat",
    "humidification": "water",
    "co2": "carbon_dioxide",
}


def step_inputs(model: GreenhouseModel, channel: str | None) -> np.ndarray:
    """Constant inputs [%] of a step: 100 % for the actuators that feed ``channel``."""
    u = np.zeros(model.n_u)
    if channel is not None:
        u[list(model.actuators.delivering(channel))] = 100.0
    return u
#: Thresholds of the claim checks, as fractions of the no-step run's total dry-weight growth.
CLAIM_THRESHOLDS: dict[str, float] = {
    "barely": 0.10,  # |change of total dry-weight growth| below 10 % of the no-step growth
    "faster_conversion": 0.10,  # SDW growth at least 10 % above no step
    "unchanged_nsdw": 0.10,  # |change of NSDW build-up| below 10 % of the no-step build-up
    "strong": 0.25,  # NSDW growth at least 25 % above no step
}


@dataclass
class StepsResult:
    out: Path
    frames: dict[str, dict[str, pd.DataFrame]]  # variant -> step -> trajectory
    growth: pd.DataFrame
    claims: list[dict[str, Any]]
    report: Path


def simulate_steps(variant: str, *, days: float = 1.0, dt: float = 120.0,
                   start: str = DEFAULT_START, weather_file: str | None = None,
                   place: str | None = None, offline: bool = True,
                   seed_weight: float = 500.0) -> tuple[dict[str, pd.DataFrame], Any]:
    """Trajectories of every :data:`STEPS` entry in one variant (same weather, same spin-up).

    A variant without the C1 fixes gets the calm-wind floor
    (:data:`~ghmpc.scenario.spec.CALM_WIND_FLOOR`), noted in the weather's notes. The model
    and weather are the scenario layer's (:mod:`ghmpc.scenario.build`).

    Returns ``(step -> trajectory frame, weather input)``.
    """
    from ghmpc.scenario import RunSettings
    from ghmpc.scenario.build import build_model, scenario_weather
    from ghmpc.scenario.weather import floor_wind
    from ghmpc.sim.openloop import initial_state
    from ghmpc.sim.simulator import PlantSimulator, trajectory_frame

    if not 0 < days <= 366:
        raise ParameterError("days", days, "a value in (0, 366] days")
    scenario = RunSettings(controller="none", variant=variant, days=days, dt=dt, start=start,
                           weather_file=weather_file, place=place, offline=offline,
                           seed_weight=seed_weight, economics="paper")  # its actuators
    model = build_model(scenario)
    n = scenario.n_steps
    weather = scenario_weather(scenario, model, n_points=n)
    floor_wind(weather, scenario.wind_floor)
    D = weather.matrix()
    x0 = initial_state(model, weather, np.zeros(model.n_u), dt, seed_fresh_weight=seed_weight)
    sim = PlantSimulator(model, dt, rtol=1e-7, atol=1e-7)
    frames = {}
    for name, channel in STEPS.items():
        U = np.tile(step_inputs(model, channel), (n, 1))
        X = sim.run(x0, U, D[:n])
        frames[name] = trajectory_frame(model, weather.times[: n + 1], X, U, D[: n + 1])
    return frames, weather


def growth_table(frames: Mapping[str, Mapping[str, pd.DataFrame]]) -> pd.DataFrame:
    """Per variant and step: final SDW/NSDW, growth over the run, and differences to no step.

    Differences ``d_*`` (step − no step, at the end of the run) are in g m⁻²; ``d_*_pct`` are
    the same differences in percent of the no-step run's *total* dry-weight growth (NSDW alone
    can end a day near zero net growth, which would make a per-pool percentage meaningless).
    """
    rows = []
    for variant, by_step in frames.items():
        ref = by_step["no step"]
        g_ref = _growth(ref)
        for step, f in by_step.items():
            g = _growth(f)
            row: dict[str, Any] = {"variant": variant, "step": step,
                                   "sdw_end": float(f["x_sdw"].iloc[-1]),
                                   "nsdw_end": float(f["x_nsdw"].iloc[-1]),
                                   "sdw_growth": g["sdw"], "nsdw_growth": g["nsdw"],
                                   "dw_growth": g["dw"]}
            for pool in ("sdw", "nsdw", "dw"):
                d = g[pool] - g_ref[pool]
                row[f"d_{pool}"] = d
                row[f"d_{pool}_pct"] = 100.0 * d / abs(g_ref["dw"]) if abs(g_ref["dw"]) > 1e-9 else math.nan
            row.update(t_air_mean=float(f["t_air"].mean()), t_air_max=float(f["t_air"].max()),
                       co2_ppm_mean=float(f["co2_ppm"].mean()), rh_mean=float(f["rh"].mean()))
            rows.append(row)
    return pd.DataFrame(rows)


def _growth(f: pd.DataFrame) -> dict[str, float]:
    sdw = float(f["x_sdw"].iloc[-1] - f["x_sdw"].iloc[0])
    nsdw = float(f["x_nsdw"].iloc[-1] - f["x_nsdw"].iloc[0])
    return {"sdw": sdw, "nsdw": nsdw, "dw": sdw + nsdw}


def check_claims(growth: pd.DataFrame) -> list[dict[str, Any]]:
    """The paper's four qualitative claims, judged per variant with :data:`CLAIM_THRESHOLDS`.

    Every change is step − no step at the end of the run, in percent of the no-step total
    dry-weight growth G:

    * ventilation and humidification barely change growth: ``|d total| <= 10 %`` of G;
    * heating speeds NSDW -> SDW conversion (``d SDW >= +10 %`` of G) without changing total NSDW
      build-up — read as the assimilate made, SDW + NSDW growth: ``|d total| <= 10 %`` of G;
      both: "yes", one: "partly";
    * CO2 enrichment strongly increases NSDW: ``d NSDW >= +25 %`` of G.
    """
    th = CLAIM_THRESHOLDS
    out = []
    for key, g in growth.groupby("variant", sort=False):
        variant = str(key)
        by = g.set_index("step")

        def pct(step: str, col: str, by: pd.DataFrame = by) -> float:
            return float(cast(float, by.at[step, f"{col}_pct"])) if step in by.index else math.nan

        for step, text in (("ventilation", "ventilation barely changes growth"),
                           ("humidification", "humidification barely changes growth")):
            p = pct(step, "d_dw")
            ok = abs(p) <= 100 * th["barely"] if math.isfinite(p) else None
            out.append(_claim(variant, text, ok,
                              f"d total {p:+.1f} % of G (threshold ±{100 * th['barely']:.0f} %)"))
        p_sdw, p_dw = pct("heating", "d_sdw"), pct("heating", "d_dw")
        faster = p_sdw >= 100 * th["faster_conversion"] if math.isfinite(p_sdw) else None
        same = abs(p_dw) <= 100 * th["unchanged_nsdw"] if math.isfinite(p_dw) else None
        verdict = None if faster is None or same is None else (
            "yes" if faster and same else "partly" if faster or same else "no")
        out.append({"variant": variant,
                    "claim": "heating speeds NSDW→SDW conversion without changing total NSDW build-up",
                    "holds": verdict == "yes", "verdict": verdict or "n/a",
                    "evidence": f"d SDW {p_sdw:+.1f} % of G (needs ≥ +{100 * th['faster_conversion']:.0f} %), "
                                f"d total (assimilate made) {p_dw:+.1f} % of G (needs within "
                                f"±{100 * th['unchanged_nsdw']:.0f} %), d NSDW "
                                f"{pct('heating', 'd_nsdw'):+.1f} % of G"})
        p = pct("co2", "d_nsdw")
        ok = p >= 100 * th["strong"] if math.isfinite(p) else None
        out.append(_claim(variant, "CO2 enrichment strongly increases NSDW", ok,
                          f"d NSDW {p:+.1f} % of G (needs ≥ +{100 * th['strong']:.0f} %)"))
    return out


def _claim(variant: str, text: str, ok: bool | None, evidence: str) -> dict[str, Any]:
    return {"variant": variant, "claim": text, "holds": bool(ok),
            "verdict": "n/a" if ok is None else "yes" if ok else "no", "evidence": evidence}


def plot_steps(frames: Mapping[str, Mapping[str, pd.DataFrame]], path: Path) -> Path:
    """SDW and NSDW (and air temperature, CO2) of every step; one row per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(frames)
    fig, axes = plt.subplots(len(variants), 4, figsize=(16, 3.6 * len(variants)), squeeze=False)
    for i, variant in enumerate(variants):
        for step, f in frames[variant].items():
            hours = (pd.to_datetime(f["time"]) - pd.to_datetime(f["time"].iloc[0])).dt.total_seconds() / 3600
            style = {"color": "k", "lw": 1.6} if step == "no step" else {"lw": 1.0}
            axes[i][0].plot(hours, f["x_sdw"], label=step, **style)
            axes[i][1].plot(hours, f["x_nsdw"], label=step, **style)
            axes[i][2].plot(hours, f["t_air"], label=step, **style)
            axes[i][3].plot(hours, f["co2_ppm"], label=step, **style)
        for j, lab in enumerate(("SDW [g/m²]", "NSDW [g/m²]", "air [°C]", "CO2 [ppm]")):
            axes[i][j].set_ylabel(lab)
            axes[i][j].set_title(f"{variant}: {lab.split(' ')[0]}", fontsize=10)
            axes[i][j].set_xlabel("hours after the step")
        axes[i][3].set_yscale("log")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("open-loop steps from off to 100 % (one actuator at a time)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def run_steps(out: str | Path, *, days: float = 1.0, dt: float = 120.0,
              variants: Sequence[str] = ("faithful", "corrected"),
              start: str = DEFAULT_START, weather_file: str | None = None,
              place: str | None = None, offline: bool = True, seed_weight: float = 500.0,
              command: str = "") -> StepsResult:
    """Run the steps in every variant; write ``growth.csv``, ``claims.json``, trajectories
    (``<variant>/<step>.parquet``), ``steps.png`` and ``report.md``."""
    import time

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    frames: dict[str, dict[str, pd.DataFrame]] = {}
    weathers = {}
    for variant in variants:
        frames[variant], weathers[variant] = simulate_steps(
            variant, days=days, dt=dt, start=start, weather_file=weather_file, place=place,
            offline=offline, seed_weight=seed_weight)
        (out / variant).mkdir(exist_ok=True)
        for step, f in frames[variant].items():
            f.to_parquet(out / variant / f"{step.replace(' ', '_')}.parquet", index=False)
    wall = time.perf_counter() - t0
    growth = growth_table(frames)
    growth.to_csv(out / "growth.csv", index=False)
    claims = check_claims(growth)
    (out / "claims.json").write_text(json.dumps(clean_json(claims), indent=2, default=json_default))
    fig = plot_steps(frames, out / "steps.png")
    lines = _report_lines(out, growth, claims, fig, days=days, dt=dt, start=start, wall=wall,
                          command=command, weathers=weathers, seed_weight=seed_weight)
    report = write_report(out / "report.md", lines)
    return StepsResult(out, frames, growth, claims, report)


def _report_lines(out: Path, growth: pd.DataFrame, claims: Sequence[Mapping[str, Any]], fig: Path, *,
                  days: float, dt: float, start: str, wall: float, command: str,
                  weathers: Mapping[str, Any], seed_weight: float) -> list[str]:
    from ghmpc.control.report import to_markdown

    n = max(1, int(round(days * 86400 / dt)))
    site = next(iter(weathers.values())).location.name if weathers else ""
    lines = header_lines(
        "Step responses (open loop)", command or f"ghmpc reproduce steps --out {out}",
        [f"* {days:g} days from {start} at {dt:g} s ({n} steps); site {site}; seedlings "
         f"{seed_weight:g} g/m² fresh weight",
         "* climate spun up 25 h with every actuator off (crop frozen), then one actuator at 100 % "
         "from t = 0; the plant is integrated with CVODES",
         f"* wall time {wall:.1f} s"])
    lines += ["## The paper's claims, checked", "",
              "| variant | claim | shows it? | evidence |", "|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c['variant']} | {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
    lines += ["", "Thresholds are ours (the paper states the claims qualitatively): "
              + ", ".join(f"{k} = {100 * v:.0f} %" for k, v in CLAIM_THRESHOLDS.items())
              + "; G is the no-step run's total dry-weight growth over the run (end − start).", ""]
    lines += ["## Growth over the run and differences to no step", "",
              "Growth = end − start [g/m² dry weight]; d = step − no step at the end [g/m²]; "
              "d % = d in percent of G, the no-step total growth.", ""]
    for variant, g in growth.groupby("variant", sort=False):
        t = g.set_index("step")[["sdw_growth", "nsdw_growth", "dw_growth", "d_sdw", "d_sdw_pct",
                                 "d_nsdw", "d_nsdw_pct", "d_dw", "d_dw_pct", "t_air_mean",
                                 "t_air_max", "co2_ppm_mean", "rh_mean"]]
        t.index.name = "step"
        t.columns = ["SDW growth", "NSDW growth", "total growth", "d SDW", "d SDW %", "d NSDW",
                     "d NSDW %", "d total", "d total %", "air mean [°C]", "air max [°C]",
                     "CO2 mean [ppm]", "RH mean [%]"]
        lines += [f"### `{variant}`", "", to_markdown(t, floatfmt=".3f")]
    lines += [f"![steps]({fig.name})", "",
              "Trajectories: `<variant>/<step>.parquet` (the `ghmpc simulate` columns).", ""]
    srcs = [w.sources for w in weathers.values()]
    notes = [n for w in weathers.values() for n in w.notes]
    lines += sources_lines(srcs, notes)
    return lines


__all__ = ["CLAIM_THRESHOLDS", "STEPS", "StepsResult", "check_claims", "growth_table", "plot_steps",
           "run_steps", "simulate_steps", "step_inputs"]
