"""Which preset field costs the fast path its one-iteration steps (docs/control.md, "One MPC
step"): the economic MPC of ``bench_mpc.py``'s ``fast30`` (default greenhouse, 50 g/m²
seedlings, dt = 120 s, N = 30, the offline default weather, a flat 0.0612 EUR/kWh) over the
first ``--steps`` steps, under the market preset, the paper preset, each preset's economics
with the other's limits, and the market preset with one of its limit fields at the paper's
value; and the market preset with the SQP's row penalty at its former 10
(``SQPOptions.row_penalty``, 30 now); and the market preset, and its variant with the paper's
``price_rh_high``, with the whole plan shifted by the warm start (``MPCSettings.warm_end`` 0
instead of 1). Recorded per variant: the median step time, the
histogram of SQP iterations (the first step left out), the steps handed to IPOPT, and the
median residuals of the SQP's starting point (the shifted previous plan: how far the new
horizon's problem moved the optimum), and the SQP's wall time per step by part
(``StructuredSQP.stats()["t_wall_parts"]``: evaluation, Hessian, condensing, reduction,
convexification, HPIPM, residuals with the multiplier estimate, feasibility sweep; the glue
is the rest).

Run: .venv/bin/python benchmarks/bench_sqp_limits.py [--steps 80]
Writes benchmarks/results/sqp_limits.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from machine import machine_info  # benchmarks/ is the script's folder

from ghmpc.control.base import Economics, Forecast, Limits
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.control.nmpc.solvers import sqp_options
from ghmpc.model import GreenhouseModel
from ghmpc.ocp.sqp import PARTS
from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator

OUT = Path(__file__).parent / "results" / "sqp_limits.json"
DT, N = 120.0, 30


#: The SQP's row penalty before it was raised to its default (docs/control.md, item 3).
FORMER_ROW_PENALTY = 10.0


Variant = tuple[Economics, Limits, float | None, int | None]


def variants() -> dict[str, Variant]:
    """Each variant's economics, limits, row penalty and ``warm_end`` (None: the default)."""
    mk, pk = Economics.of_preset("market"), Economics.of_preset("paper")
    lm, lp = Limits.of_preset("market"), Limits.of_preset("paper")
    out: dict[str, Variant] = {
        "market": (mk, lm, None, None), "paper": (pk, lp, None, None),
        "market economics, paper limits": (mk, lp, None, None),
        "paper economics, market limits": (pk, lm, None, None)}
    for f in fields(Limits):
        if getattr(lm, f.name) != getattr(lp, f.name):
            out[f"market, paper {f.name}"] = (mk, replace(lm, **{f.name: getattr(lp, f.name)}),
                                              None, None)
    out[f"market, row penalty {FORMER_ROW_PENALTY:g}"] = (mk, lm, FORMER_ROW_PENALTY, None)
    # the whole plan shifted (MPCSettings.warm_end 0): what the end arc costs the warm start
    out["market, warm_end 0"] = (mk, lm, None, 0)
    out["market, paper price_rh_high, warm_end 0"] = (
        mk, replace(lm, price_rh_high=lp.price_rh_high), None, 0)
    return out


def run(economics: Economics, limits: Limits, steps: int,
        row_penalty: float | None = None, warm_end: int | None = None) -> dict[str, Any]:
    model = GreenhouseModel()
    w = prepare_weather(model, DEFAULT_START, steps + N + 1, DT)
    D = w.matrix()
    x = initial_state(model, w, np.zeros(4), DT)
    st = MPCSettings(dt=DT, horizon=N)
    if warm_end is not None:
        st = replace(st, warm_end=warm_end)
    if row_penalty is not None:
        st = replace(st, sqp=replace(sqp_options(st), row_penalty=row_penalty))
    mpc = EconomicMPC(model, st, economics=economics, limits=limits)
    sim = PlantSimulator(model, DT, rtol=1e-7, atol=1e-7)
    mpc.reset(x, np.zeros(4))
    times, iterations, handed = [], [], 0
    start_pr, start_du = [], []
    parts: dict[str, list[float]] = {name: [] for name in PARTS}
    sqp_wall, glue = [], []
    sqp = mpc.solver  # the structured SQP (the fast path's first rung)
    for k in range(steps):
        fc = Forecast(D[k: k + N + 1], np.full(N + 1, 0.0612), np.full(N + 1, 200.0))
        t0 = time.perf_counter()
        dec = mpc.decide(k, x, fc)
        times.append(time.perf_counter() - t0)
        iterations.append(int(dec.iterations))
        if k > 0:
            stats = sqp.stats()
            start_pr.append(float(stats["start_primal_residual"]))
            start_du.append(float(stats["start_dual_residual"]))
            spent = stats["t_wall_parts"]
            for name in PARTS:
                parts[name].append(float(spent[name]))
            sqp_wall.append(float(stats["t_wall_total"]))
            glue.append(sqp_wall[-1] - sum(spent.values()))
        handed += k > 0 and "IPOPT after SQP" in dec.status
        x = sim.step(x, dec.u, D[k])
    hist = Counter(iterations[1:])
    return {"median_ms": 1e3 * float(np.median(times[1:])),
            "iterations_histogram": {str(k): hist[k] for k in sorted(hist)},
            "one_iteration_share": hist[1] / max(1, steps - 1),
            "ipopt_handovers": int(handed), "steps": steps,
            # the warm start's residuals (the shifted plan in the new horizon's problem)
            "start_primal_residual_median": float(np.median(start_pr)),
            "start_dual_residual_median": float(np.median(start_du)),
            # the SQP's own wall time per step and where it went (StructuredSQP.stats()
            # "t_wall_parts"; glue: the rest), medians over the steps after the first [ms]
            "sqp_ms_median": 1e3 * float(np.median(sqp_wall)),
            "parts_ms_median": {name: 1e3 * float(np.median(v)) for name, v in parts.items()},
            "glue_ms_median": 1e3 * float(np.median(glue))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=80)
    args = ap.parse_args()
    out: dict[str, Any] = {"variants": {}}
    for name, (econ, lim, rho, keep) in variants().items():
        out["variants"][name] = row = run(econ, lim, args.steps, rho, keep)
        print(f"{name:40s} {row['median_ms']:6.1f} ms  {row['iterations_histogram']}  "
              f"IPOPT {row['ipopt_handovers']}", flush=True)
    out["machine"] = machine_info()
    OUT.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
