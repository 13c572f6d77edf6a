"""The 15-day table's wall time against its target (docs/experiments.md, "Timing"): the paper's
8 runs (no control, rule-based, NEMPC with and without the CO2 cost, in both model variants)
on 2 workers, target <= 10 min.

Runs ``ghmpc reproduce table --days 15 --controllers none,nempc,nempc-money,rule`` as a user
does (a subprocess, output to a file) into a temporary folder, or, with ``--from DIR``, reads a
finished run of that command; writes the command's own wall time (its ``results.json``) and
each run's wall time and solver figures (its ``kpis.json``), and its solve time split by kind
of step (its trajectory), to benchmarks/results/table.json.

Run: .venv/bin/python benchmarks/bench_table.py [--from DIR] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import calibration, machine_info  # benchmarks/ is the script's folder

OUT = Path(__file__).parent / "results" / "table.json"
CONTROLLERS = "none,nempc,nempc-money,rule"
TARGET_MIN = 10.0


def solve_split(trajectory: Path) -> dict[str, object]:
    """The run's solve time [s] by kind of step, from its trajectory's solver columns: solved by
    the structured SQP itself (``sqp``: a converged step of the default fast path; the table
    runs no other NMPC solver), handed to IPOPT after it (the SQP's attempt included), and the
    rest (IPOPT start, cold retries, solver errors, and a rule controller's own decisions):
    where a faster path would save time."""
    if not trajectory.exists():
        return {}
    import pandas as pd

    f = pd.read_parquet(trajectory, columns=["solve_time_s", "solver_status"]).dropna()
    status = f["solver_status"].astype(str)
    kind = pd.Series("other", index=f.index)
    kind[status == "Solve_Succeeded"] = "sqp"
    kind[status.str.contains("after SQP", regex=False)] = "handed_to_ipopt"
    by = f["solve_time_s"].groupby(kind).agg(["sum", "count", "mean"])
    return {"solve_s_by_kind": {k: {"sum_s": float(r["sum"]), "steps": int(r["count"]),
                                    "mean_ms": 1e3 * float(r["mean"])}
                                for k, r in by.iterrows()}}


def summarise(folder: Path) -> dict[str, object]:
    results = json.loads((folder / "results.json").read_text())
    runs: dict[str, object] = {}
    for kpis_file in sorted(folder.glob("*/*/kpis.json")):
        k = json.loads(kpis_file.read_text())
        row: dict[str, object] = {"wall_min": float(k["meta"]["wall_s"]) / 60.0,
                                  # what a speed change did to the results
                                  "total_eur": k.get("eur", {}).get("total"),
                                  "net_eur": k.get("net")}
        solver = k.get("solver")
        if solver and solver.get("solve_time_median_s") is not None:
            counts = solver["status_counts"]
            row.update({
                "solve_median_ms": 1e3 * solver["solve_time_median_s"],
                "solve_mean_ms": 1e3 * solver["solve_time_mean_s"],
                "converged_share": solver["converged_share"],
                "handed_to_ipopt": sum(n for s, n in counts.items() if "after SQP" in s),
                # the run's own counts (a cold retry may also end converged or applied)
                "shifted_plan_applied": int(solver["fallbacks"]),
                "suboptimal_applied": int(solver.get("suboptimal_applied", 0)),
            })
            row.update(solve_split(kpis_file.parent / "trajectory.parquet"))
        runs[f"{kpis_file.parent.parent.name}/{kpis_file.parent.name}"] = row
    wall_min = float(results["wall_s"]) / 60.0
    commit = [line.split(":", 1)[1].strip() for line in
              (folder / "report.md").read_text().splitlines() if line.startswith("* git commit:")]
    return {"git_commit": commit[0] if commit else None, "settings": results["settings"], "failed": results["failed"], "runs": runs,
            "wall_min": wall_min, "target_min": TARGET_MIN, "met": wall_min <= TARGET_MIN}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--from", dest="src", type=Path, help="a finished table folder to read")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    at_start = calibration() if args.src is None else None
    with tempfile.TemporaryDirectory(prefix="ghmpc-bench-table-") as tmp:
        folder = args.src
        out: dict[str, object] = {}
        if folder is None:
            folder = Path(tmp) / "table"
            cmd = [sys.executable, "-m", "ghmpc.cli", "reproduce", "table", "--days", "15",
                   "--controllers", CONTROLLERS, "--workers", str(args.workers), "-q",
                   "--out", str(folder)]
            env = {**os.environ, "MPLBACKEND": "Agg"}
            env.pop("GHMPC_JIT", None)
            load = os.getloadavg()[0]
            with open(Path(tmp) / "log.txt", "w") as log:
                t0 = time.perf_counter()
                proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                      check=False)
            out = {"command": " ".join(cmd[1:]), "exit_code": proc.returncode,
                   "process_wall_min": (time.perf_counter() - t0) / 60.0,
                   "load_average_1min_before": load,
                   "load_average_1min_after": os.getloadavg()[0]}
            if proc.returncode != 0:
                raise SystemExit(f"the table command failed ({proc.returncode})")
        else:
            out = {"read_from": str(folder)}
        out.update(summarise(folder))
    out["machine"] = machine_info(calibrate=args.src is None, at_start=at_start)
    out["written_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
