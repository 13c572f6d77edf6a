"""Quality of the fast path against the IPOPT reference (docs/control.md, "Speed"): the same
3-day closed loop (offline default, N = 30, Ts = 120 s) with ``--solver hpipm`` (the default)
and ``--solver ipopt``, for the corrected and the faithful variant. Target: the money total
and the net (money plus the limit cost) within 0.5 % of IPOPT's, and >= 99.5 % of the steps
converged to the stated tolerance.

Both runs price the solver's own electricity (``eur.energy_solver``), which the faster path
uses less of; the comparison is also given without it, so that the plans themselves are
compared.

Run: .venv/bin/python benchmarks/bench_quality.py [--days 3] [--variants corrected,faithful]
Writes benchmarks/results/quality.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from ghmpc.scenario import Scenario, run_scenario

OUT = Path(__file__).parent / "results" / "quality.json"
TARGET_REL = 0.005
TARGET_CONVERGED = 0.995


def _row(kpis: dict, wall: float) -> dict[str, object]:
    eur, solver = kpis["eur"], kpis["solver"]
    return {
        "money_total_eur": eur["total"],
        "net_eur": kpis["net"],
        "money_without_solver_energy_eur": eur["total"] - eur["energy_solver"],
        "lettuce_revenue_eur": eur["lettuce_revenue"],
        "limit_cost_eur": kpis["limit_cost"],
        "energy_actuators_kwh": kpis["physical"]["energy_total_kwh"]
        - kpis["physical"]["energy_solver_kwh"],
        "converged_share": solver["converged_share"],
        "fallbacks": solver["fallbacks"],
        "status_counts": solver["status_counts"],
        "solve_time_median_ms": 1e3 * solver["solve_time_median_s"],
        "solve_time_mean_ms": 1e3 * solver["solve_time_mean_s"],
        "solver_cpu_s": solver["cpu_s_total"],
        "wall_s": wall,
        "mpc_derivatives": kpis["meta"].get("mpc_derivatives"),
    }


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", type=float, default=3.0)
    ap.add_argument("--variants", default="corrected,faithful")
    args = ap.parse_args()
    out: dict[str, object] = {"days": args.days, "target_rel": TARGET_REL,
                              "target_converged": TARGET_CONVERGED,
                              "machine": {"python": platform.python_version(),
                                          "cores": os.cpu_count()},
                              "load_average_1min_at_start": os.getloadavg()[0]}
    for variant in args.variants.split(","):
        rows = {}
        for solver in ("hpipm", "ipopt"):
            s = Scenario().replace(controller="nempc", days=args.days, dt=120.0, horizon=30,
                                   variant=variant, solver=solver)
            t0 = time.perf_counter()
            run = run_scenario(s)
            rows[solver] = _row(run.kpis, time.perf_counter() - t0)
            print(variant, solver, json.dumps(rows[solver]), flush=True)
        fast, ref = rows["hpipm"], rows["ipopt"]
        cmp = {key: _rel(float(fast[key]), float(ref[key]))  # type: ignore[arg-type]
               for key in ("money_total_eur", "net_eur", "money_without_solver_energy_eur",
                           "lettuce_revenue_eur", "energy_actuators_kwh")}
        out[variant] = {
            "fast": fast, "ipopt": ref, "relative_difference": cmp,
            "money_met": cmp["money_total_eur"] <= TARGET_REL,
            "net_met": cmp["net_eur"] <= TARGET_REL,
            "converged_met": float(fast["converged_share"]) >= TARGET_CONVERGED,  # type: ignore[arg-type]
            "solver_cpu_ratio_ipopt_over_fast":
                float(ref["solver_cpu_s"]) / max(float(fast["solver_cpu_s"]), 1e-9),  # type: ignore[arg-type]
        }
    out["load_average_1min_at_end"] = os.getloadavg()[0]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2))
    print(json.dumps({v: out[v] for v in args.variants.split(",")}, indent=1)[:3000])


if __name__ == "__main__":
    main()
