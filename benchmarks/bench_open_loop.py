"""Open-loop benchmark: 1 day at 120 s on the offline default (issue 2 target: <= 0.1 s of
integration after build). Writes benchmarks/results/open_loop.json.

Run: .venv/bin/python benchmarks/bench_open_loop.py
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from machine import machine_info  # benchmarks/ is the script's folder

from ghmpc.model import GreenhouseModel
from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator

OUT = Path(__file__).parent / "results" / "open_loop.json"


def main() -> None:
    dt, n = 120.0, 720
    t0 = time.perf_counter()
    model = GreenhouseModel()
    _ = model.ode
    t_model = time.perf_counter() - t0
    t0 = time.perf_counter()
    w = prepare_weather(model, DEFAULT_START, n, dt)
    t_data = time.perf_counter() - t0
    u = np.full(4, 50.0)
    t0 = time.perf_counter()
    x0 = initial_state(model, w, u, dt)
    t_spin = time.perf_counter() - t0
    D = w.matrix()[:n]
    U = np.tile(u, (n, 1))
    results = {}
    for tol in (1e-6, 1e-7, 1e-8, 1e-9):  # 1e-7 is what the CLI uses
        t0 = time.perf_counter()
        sim = PlantSimulator(model, dt, rtol=tol, atol=tol)
        sim.integrator.mapaccum("run", n)
        t_build = time.perf_counter() - t0
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            X = sim.run(x0, U, D)
            times.append(time.perf_counter() - t0)
        results[f"rtol={tol:g}"] = {
            "build_s": t_build,
            "integration_median_s": statistics.median(times),
            "integration_min_s": min(times),
            "final_t_air_C": float(X[-1, 1] - 273.15),
        }
    report = {
        "benchmark": "open loop, 1 day at 120 s (720 steps), corrected model, offline default",
        "machine": {**machine_info(), "processor": platform.processor()},
        "model_build_s": t_model,
        "weather_and_disturbances_s": t_data,
        "spin_up_25h_rk4_s": t_spin,
        "cvodes": results,
        "reference_platform": {"integration_s": 2.0, "spin_up_s": 14.0, "source": "docs/experiments.md, The reference platform, run"},
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
