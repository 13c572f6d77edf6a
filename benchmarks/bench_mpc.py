"""MPC benchmark (targets, issue 32: N = 30, Ts = 120 s: median solve <= 5 ms, p99 <= 20 ms,
>= 99.5 % converged, the first step <= 100 ms; N = 60 median <= 25 ms; the day-ahead horizon
(30 x 120 s + 23 x 3600 s) median <= 20 ms and 15 days in <= 2 min).

Runs the closed loop on the offline default for ``--steps`` steps per configuration and writes
per-step solve statistics (wall and process CPU time: the CPU time is the fairer figure on a
shared machine), a breakdown (solver callbacks vs. the solver's own linear algebra), the load
average before and after, and a table of the targets against the configurations measured in
the same run with their ratio to the IPOPT reference (``ref30``: IPOPT, collocation, the
default settings) to benchmarks/results/mpc.json.

``fast30_generic`` and ``fast60_generic`` are the fast path on casadi's own BLASFEO instead of
the AVX2 build (``GHMPC_BLASFEO=generic``): the A/B of docs/control.md, "BLASFEO".

Each configuration runs in a child process of its own. With ``--repeat R`` each
configuration's closed loop runs R times, the configurations taken in turn (A, B, ..., A,
B, ...), and each step's time is the least of its R repeats': the
host's speed varies by up to 1.8x within minutes (``machine.calibration``), and a slower host
only adds time; the path (statuses, iterations) is the same in every repeat
(``repeats_identical``).

Run: .venv/bin/python benchmarks/bench_mpc.py [--steps 240] [--repeat 3]
     [--configs fast30,ref30,fast60,ref60,fast_day,ref_day,fast30_generic]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from machine import calibration, machine_info  # benchmarks/ is the script's folder

from ghmpc.control.base import Forecast
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.model import GreenhouseModel
from ghmpc.ocp import blasfeo
from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator

OUT = Path(__file__).parent / "results" / "mpc.json"
CONFIGS = {
    # the defaults of `ghmpc run` (the fast path: structured SQP + HPIPM, IPOPT as its start
    # and fallback; collocation, compiled where a compiler is found)
    "fast30": dict(horizon=30),
    "fast60": dict(horizon=60),
    # the day-ahead horizon (docs/control.md, "A day-ahead horizon"), fast path and IPOPT
    "fast_day": dict(horizon=30, horizon_hours=24.0),
    "ref_day": dict(horizon=30, horizon_hours=24.0, solver="ipopt"),
    # the day-ahead horizon with its coarse intervals sliding with the present (the fine
    # intervals' end) instead of fixed in time (MPCSettings.coarse_grid)
    "fast_day_sliding": dict(horizon=30, horizon_hours=24.0, coarse_grid="sliding"),
    # the IPOPT reference path (`--solver ipopt`)
    "ref30": dict(horizon=30, solver="ipopt"),
    "ref60": dict(horizon=60, solver="ipopt"),
    "default60": dict(horizon=60, solver="ipopt"),
    "coll30": dict(horizon=30, transcription="collocation"),
    "ms30": dict(horizon=30, transcription="multiple_shooting"),
    "coll60": dict(horizon=60, transcription="collocation"),
    "coll30jit": dict(horizon=30, transcription="collocation", jit=True),
    "coll60jit": dict(horizon=60, transcription="collocation", jit=True),
    "ms30jit": dict(horizon=30, transcription="multiple_shooting", jit=True),
    "fatrop30": dict(horizon=30, transcription="collocation", solver="fatrop"),
    "sqp30jit": dict(horizon=30, transcription="multiple_shooting", solver="hpipm", jit=True),
}
#: the fast path on casadi's own (generic) BLASFEO instead of the AVX2 build (docs/control.md,
#: "BLASFEO"): run in a child process, since a process links one BLASFEO
GENERIC = {"fast30_generic": "fast30", "fast60_generic": "fast60"}


def bench_child(name: str, steps: int) -> dict[str, Any]:
    """:func:`bench` of configuration ``name`` in a child process of its own (``GHMPC_BLASFEO
    =generic`` for :data:`GENERIC`'s): one configuration's solvers do not slow another's
    (fast30 after IPOPT's ref30 in one process: 6.0-6.5 ms where it took 5.75 alone)."""
    env = dict(os.environ)
    if name in GENERIC:
        env["GHMPC_BLASFEO"] = "generic"
    out = subprocess.run([sys.executable, __file__, "--one", GENERIC.get(name, name),
                          "--raw", "--steps", str(steps)], capture_output=True, text=True,
                         env=env)
    if out.returncode:
        raise SystemExit(f"bench_mpc: {name} failed (exit {out.returncode}):\n"
                         + "\n".join(out.stderr.strip().splitlines()[-15:]))
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench(name: str, steps: int, dt: float = 120.0) -> dict[str, Any]:
    """One closed loop of ``steps`` steps of configuration ``name``: what it did (statuses,
    iterations, hand-overs) and, under ``"raw"``, its per-step times (:func:`summarise`
    turns them into the file's statistics)."""
    cfg = CONFIGS[name]
    model = GreenhouseModel()
    settings = MPCSettings(dt=dt, **cfg)  # type: ignore[arg-type]
    n_h = settings.span_steps  # the forecast's steps (a day-ahead horizon's whole span)
    w = prepare_weather(model, DEFAULT_START, steps + n_h + 1, dt)
    D = w.matrix()
    x = initial_state(model, w, np.zeros(4), dt)
    t0 = time.perf_counter()
    mpc = EconomicMPC(model, settings)
    build = time.perf_counter() - t0
    sim = PlantSimulator(model, dt, rtol=1e-7, atol=1e-7)
    mpc.reset(x, np.zeros(4))
    load_start = os.getloadavg()[0]
    solve, cpu, iters, conv, evals, plant, status = [], [], [], [], [], [], []
    qp_ms, qp_iters, handovers = [], [], []  # the fast path: per SQP iteration, hand-overs
    builds = []  # per step: IPOPT instances built on first use inside its solve [s]
    t_run = time.perf_counter()
    for k in range(steps):
        fc = Forecast(D[k: k + n_h + 1], np.full(n_h + 1, 0.0612), np.full(n_h + 1, 200.0))
        built = mpc.ladder.build_s
        dec = mpc.decide(k, x, fc)
        builds.append(mpc.ladder.build_s - built)
        st = mpc.solver.stats()
        evals.append(sum(v for key, v in st.items() if key.startswith("t_wall_nlp")))
        solve.append(dec.solve_time_s)
        cpu.append(dec.cpu_time_s)
        iters.append(dec.iterations)
        conv.append(dec.converged)
        status.append(dec.status)
        if dec.status == "Solve_Succeeded" and "t_wall_qp" in st and st["iter_count"]:
            qp_ms.append(1e3 * st["t_wall_qp"] / st["iter_count"])
            qp_iters.append(st["qp_iterations"] / st["iter_count"])
        else:
            qp_ms.append(float("nan"))
        if "IPOPT after SQP" in dec.status:
            handovers.append({"step": k, "iterations": dec.iterations, "status": dec.status})
        t_p = time.perf_counter()
        x = sim.step(x, dec.u, D[k])
        plant.append(time.perf_counter() - t_p)
    run = time.perf_counter() - t_run
    return {
        "config": cfg,
        "grid": settings.describe_grid(),
        "derivatives": mpc.derivatives,
        "blasfeo": blasfeo.status(),
        "load_average_1min_at_start": load_start,
        "load_average_1min_at_end": os.getloadavg()[0],
        "steps": steps,
        "build_s": build,
        "iterations": {"median": float(np.median(iters)), "mean": float(np.mean(iters)),
                       "max": int(np.max(iters))},
        "converged_share": float(np.mean(conv)),
        "retries": int(mpc.stats.get("retries", 0)),
        # the fast path: steps IPOPT solved (the cold start, and SQP steps handed over)
        "ipopt_starts": int(mpc.stats.get("ipopt_starts", 0)),
        "ipopt_fallbacks": int(mpc.stats.get("ipopt_fallbacks", 0)),
        "statuses": dict(Counter(status)),
        # steps by iterations (the SQP's own steps, or IPOPT's per solve)
        "iterations_histogram": {str(k): v for k, v in sorted(Counter(iters).items())},
        # HPIPM's interior-point iterations per QP, median over the SQP's own steps
        "hpipm_iterations_per_qp": float(np.median(qp_iters)) if qp_iters else None,
        "handovers": handovers,
        "first_step_status": status[0],
        "raw": {"solve": solve, "cpu": cpu, "evals": evals, "plant": plant, "qp_ms": qp_ms,
                "builds": builds, "run": run},
        # each step's status and iterations: repeats are combined only along one path
        "path": [f"{s}/{i}" for s, i in zip(status, iters, strict=True)],
    }


def summarise(r: dict[str, Any]) -> dict[str, Any]:
    """``r`` with its per-step times (``r["raw"]``) replaced by their statistics."""
    raw = r.pop("raw")
    r.pop("path", None)
    solve_a, steps = np.array(raw["solve"]), len(raw["solve"])
    cpu, evals, plant = np.array(raw["cpu"]), np.array(raw["evals"]), np.array(raw["plant"])
    qp = np.array(raw["qp_ms"])
    run = raw["run"]
    per_step = run / steps
    later_builds = float(np.sum(raw.get("builds", [0.0])[1:]))
    for h in r["handovers"]:
        h["ms"] = 1e3 * float(solve_a[h["step"]])
    r.update({
        "solve_ms": {"median": 1e3 * float(np.median(solve_a)), "mean": 1e3 * float(solve_a.mean()),
                     "p95": 1e3 * float(np.percentile(solve_a, 95)),
                     "p99": 1e3 * float(np.percentile(solve_a, 99)), "max": 1e3 * float(solve_a.max())},
        "cpu_ms": {"median": 1e3 * float(np.median(cpu)), "mean": 1e3 * float(np.mean(cpu)),
                   "p99": 1e3 * float(np.percentile(cpu, 99))},
        # the fast path's QP per SQP iteration (condensing, convexification, HPIPM,
        # expansion), median over the SQP's own steps
        "qp_ms_per_sqp_iteration": float(np.nanmedian(qp)) if np.isfinite(qp).any() else None,
        # the first step: the cold start (the SQP from the rolled-out guess, or IPOPT where
        # that stops short), solvers built on first use included
        "first_step_ms": 1e3 * float(solve_a[0]),
        "solve_ms_after_first_step": {
            "median": 1e3 * float(np.median(solve_a[1:])),
            "p99": 1e3 * float(np.percentile(solve_a[1:], 99)),
            "max": 1e3 * float(solve_a[1:].max())},
        "breakdown_ms_per_step": {
            "model_and_derivative_evaluations": 1e3 * float(np.mean(evals)),
            "solver_internal": 1e3 * float(np.mean(solve_a) - np.mean(evals)),
            "plant_cvodes": 1e3 * float(np.mean(plant)),
            "python_overhead": 1e3 * float(per_step - np.mean(solve_a) - np.mean(plant)),
        },
        "projected_15_days_min": per_step * 10801 / 60.0,
        # the first step (the solvers' construction and the cold start) counted once, not
        # once per 240 steps: the later steps' mean wall time per step times 10,800, plus it
        "projected_15_days_min_first_step_once": float(
            ((run - solve_a[0]) / (steps - 1) * 10800 + solve_a[0]) / 60.0),
        # IPOPT instances built on first use after the first step (the fast path's hand-over
        # and fallback solvers, at their first use) [s]: once a run, like the first step
        "later_builds_s": later_builds,
        # the first step and those builds counted once: the later steps' mean wall time
        # without the builds times 10,800, plus both
        "projected_15_days_min_one_time_once": float(
            ((run - solve_a[0] - later_builds) / (steps - 1) * 10800 + solve_a[0]
             + later_builds) / 60.0),
    })
    return r


def fastest(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Repeats of one configuration's closed loop as one: each step's time the least of its
    repeats' (a host that slows down adds time, it never removes any), the run's time the
    shortest; the rest is the first repeat's, and ``repeats_identical`` says whether every
    repeat took the same path (statuses and iterations step by step)."""
    first = runs[0]
    out = dict(first)
    raws = [r["raw"] for r in runs]
    out["raw"] = {key: (min(x["run"] for x in raws) if key == "run" else
                        np.fmin.reduce([np.asarray(x[key], float) for x in raws]).tolist())
                  for key in first["raw"]}
    out["repeats"] = len(runs)
    out["repeats_identical"] = all(r["path"] == first["path"] for r in runs)
    out["load_average_1min_at_end"] = runs[-1]["load_average_1min_at_end"]
    return out


TARGETS = {"N30_median_ms": 5, "N30_p99_ms": 20, "N30_converged": 0.995,
           "first_step_ms": 100, "N60_median_ms": 25, "day_median_ms": 20, "15_days_min": 2}


def against_targets(runs: dict[str, dict]) -> dict[str, object]:
    """Each N = 30 / 60 and day-ahead configuration of one invocation against the targets,
    with its ratio to ``ref30`` measured in the same invocation (the IPOPT reference: median
    solve time; > 1 is faster than the reference). Runs from other invocations saw another
    machine load, so they are not compared."""
    ref = runs.get("ref30")
    out: dict[str, object] = {}
    for name, r in runs.items():
        n = int(r["config"].get("horizon", 30))
        day = bool(r["config"].get("horizon_hours"))
        if n not in (30, 60) and not day:
            continue
        row: dict[str, object] = {"median_ms": r["solve_ms"]["median"],
                                  "cpu_median_ms": r.get("cpu_ms", {}).get("median"),
                                  "converged_share": r["converged_share"],
                                  "first_step_ms": r.get("first_step_ms"),
                                  "projected_15_days_min": r["projected_15_days_min"],
                                  "load_average_at_end": r.get("load_average_1min_at_end")}
        row["converged_met"] = r["converged_share"] >= TARGETS["N30_converged"]
        if day:
            row["median_met"] = r["solve_ms"]["median"] <= TARGETS["day_median_ms"]
        elif n == 30:
            row["median_met"] = r["solve_ms"]["median"] <= TARGETS["N30_median_ms"]
            p99 = r["solve_ms"].get("p99")
            row["p99_ms"] = p99
            row["p99_met"] = p99 is not None and p99 <= TARGETS["N30_p99_ms"]
            # the first step builds the solvers it uses
            p99_later = r.get("solve_ms_after_first_step", {}).get("p99")
            row["p99_after_first_step_ms"] = p99_later
            row["p99_after_first_step_met"] = bool(p99_later is not None and
                                                   p99_later <= TARGETS["N30_p99_ms"])
            first = r.get("first_step_ms")
            row["first_step_met"] = first is not None and first <= TARGETS["first_step_ms"]
            if ref is not None:
                row["speed_ratio_vs_ref30"] = ref["solve_ms"]["median"] / r["solve_ms"]["median"]
        else:
            row["median_met"] = r["solve_ms"]["median"] <= TARGETS["N60_median_ms"]
        row["15_days_met"] = r["projected_15_days_min"] <= TARGETS["15_days_min"]
        once = r.get("projected_15_days_min_first_step_once")
        row["projected_15_days_min_first_step_once"] = once
        row["15_days_first_step_once_met"] = bool(once is not None and
                                                  once <= TARGETS["15_days_min"])
        one_time = r.get("projected_15_days_min_one_time_once")
        row["projected_15_days_min_one_time_once"] = one_time
        row["15_days_one_time_once_met"] = bool(one_time is not None and
                                                one_time <= TARGETS["15_days_min"])
        out[name] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=240)
    ap.add_argument("--configs",
                    default="fast30,ref30,fast60,ref60,fast_day,ref_day,fast_day_sliding,"
                            "fast30_generic")
    ap.add_argument("--repeat", type=int, default=1,
                    help="closed loops per configuration, the configurations taken in turn; "
                         "each step's time the least of its repeats'")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # one config, its JSON on stdout
    ap.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)  # with its raw times
    args = ap.parse_args()
    if args.one:
        r = bench(args.one, args.steps)
        print(json.dumps(r if args.raw else summarise(r)))
        return
    at_start = calibration()
    names = [name.strip() for name in args.configs.split(",")]
    done: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    for _ in range(max(1, args.repeat)):
        for name in names:
            done[name].append(bench_child(name, args.steps))
    results = {}
    for name in names:
        results[name] = summarise(fastest(done[name]))
        print(name, json.dumps(results[name], indent=1))
    prev = json.loads(OUT.read_text()) if OUT.exists() else {}
    prev.setdefault("runs", {}).update(results)
    prev["machine"] = machine_info(at_start=at_start)
    prev["targets"] = TARGETS
    prev["against_targets"] = {"configs": list(results), **against_targets(results)}
    prev["reference_platform"] = {"collocation_N30_median_s": 0.48, "euler_N30_median_s": 0.154,
                                  "15_days_min": 34, "source": "docs/experiments.md, The reference platform, run"}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(prev, indent=2))


if __name__ == "__main__":
    main()
