"""Sweep throughput on 1 vs 2 dask worker processes (scaling ratio).

Eight short scenarios (rule-based and no control, 4 places, ``--days`` days at 120 s, offline)
through :func:`ghmpc.experiments.sweep.run_sweep` on a LocalCluster of 1 and then 2 worker
processes (one thread each). The clusters are started and warmed up (ghmpc imported on every
worker) before the clock starts, so the figures are the sweep's own: scheduling, runs, and the
Parquet writes of the driver. Writes benchmarks/results/sweep.json.

Run: .venv/bin/python benchmarks/bench_sweep.py [--days 2] [--repeat 1]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from machine import machine_info  # benchmarks/ is the script's folder

OUT = Path(__file__).parent / "results" / "sweep.json"
PLACES = ["Bratislava", "Madrid", "Oslo", "Amsterdam"]


def _warm() -> str:
    import ghmpc.experiments.sweep  # noqa: F401
    import ghmpc.scenario  # noqa: F401

    return "ok"


def measure(workers: int, days: float) -> dict[str, object]:
    from dask.distributed import Client, LocalCluster

    from ghmpc.experiments.sweep import config_from_dict, run_sweep

    cfg = config_from_dict({"name": "bench", "base": {"days": days, "dt": 120.0, "horizon": 1,
                                                      "offline": True},
                            "grid": {"place": PLACES, "controller": ["rule", "none"]}})
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=":0")
    client = Client(cluster)
    try:
        client.run(_warm)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_sweep(cfg, tmp, scheduler=cluster.scheduler_address)
            wall = time.perf_counter() - t0
            runs = res.frame["wall_s"].astype(float)
            statuses = res.frame["status"].value_counts().to_dict()
    finally:
        client.close()
        cluster.close()
    return {"workers": workers, "scenarios": res.total, "wall_s": wall,
            "scenarios_per_min": 60.0 * res.total / wall, "scenario_wall_mean_s": float(runs.mean()),
            "scenario_wall_sum_s": float(runs.sum()), "status": statuses}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    load0 = os.getloadavg()
    results: dict[str, list[dict[str, object]]] = {"1": [], "2": []}
    for _ in range(args.repeat):
        for w in (1, 2):
            r = measure(w, args.days)
            results[str(w)].append(r)
            print(f"{w} worker(s): {r['wall_s']:.1f} s for {r['scenarios']} scenarios "
                  f"({r['scenarios_per_min']:.1f}/min)")
    best = {w: min(float(r["wall_s"]) for r in rs) for w, rs in results.items()}
    ratio = best["1"] / best["2"]
    payload = {
        "machine": {**machine_info(),
                    "load_average_before": load0, "load_average_after": os.getloadavg()},
        "scenarios": {"places": PLACES, "controllers": ["rule", "none"], "days": args.days,
                      "dt_s": 120.0},
        "runs": results,
        "best_wall_s": best,
        "scaling_ratio_1_to_2_workers": ratio,
        "parallel_efficiency": ratio / 2.0,
        "note": "wall time of run_sweep on a warmed-up LocalCluster (processes, 1 thread each); "
                "the machine may be shared, see the load averages",
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(payload, indent=2))
    print(f"scaling ratio {ratio:.2f} (efficiency {ratio / 2:.0%}); wrote {OUT}")


if __name__ == "__main__":
    main()
