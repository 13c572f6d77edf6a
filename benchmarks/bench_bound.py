"""The clairvoyant bound (docs/control.md, "The clairvoyant bound"): for each period, one
``ghmpc league`` of the offline default scenario (dt = 120 s, N = 30, ``--economics``: market unless given)
with the bound among its columns, run as a user runs it (a subprocess, under ``/usr/bin/time
-v`` where there is one, for the league process's peak memory). Recorded per period:
the bound's solve (IPOPT's status, iterations, wall and CPU time, the process's peak
memory, the NLP's size), how far the plant's realised net is from the plan's, and every
column's net and share of the bound's gain over no control,
``(net - net_none) / (net_bound - net_none)``.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_bound.py [--days 3,15]
[--economics market] [--controllers bound,none,rule,nempc] (any column ``ghmpc league``
takes). Writes benchmarks/results/bound.json after each period, keyed ``<days>_days_<economics>``
(entries of other periods and economics already in the file are kept).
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
from typing import Any

from machine import calibration, git_commit, machine_info  # benchmarks/ is the script's folder

from ghmpc.control.report import bound_shares

OUT = Path(__file__).parent / "results" / "bound.json"
GHMPC = [sys.executable, "-m", "ghmpc.cli"]
#: The league's settings besides the period.
SETTINGS = ["--dt", "120", "--horizon", "30", "-q"]
#: bound.json's solver figures kept per period.
SOLVER_KEYS = ("solver_status", "iterations", "solve_wall_s", "solve_cpu_s", "build_s",
               "peak_rss_mb", "rss_before_solve_mb", "guess_planned_net_eur", "guide_wall_s",
               "guide_horizon", "variables", "constraints", "derivatives", "plan", "windows")
#: The thread counts of the numerical libraries, recorded with each period (the bound's
#: figures are measured on one core: OMP_NUM_THREADS=1).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def peak_rss_mb(path: Path) -> float | None:
    """The peak resident memory [MB] of the league process, from ``/usr/bin/time -v``'s
    report in ``path``, or None."""
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if "Maximum resident set size" in line:
            return int(line.rsplit(":", 1)[1]) / 1024.0
    return None


def league(days: float, controllers: str, folder: Path, log_to: Path,
           economics: str = "paper") -> dict[str, Any]:
    """One league of ``days`` into ``folder`` and its figures; its output (with the bound's
    progress every 50 IPOPT iterations) goes to ``log_to``."""
    cmd = [*GHMPC, "-v", "league", "--controllers", controllers, "--days", f"{days:g}",
           *SETTINGS, "--economics", economics, "--out", str(folder)]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("GHMPC_JIT", None)
    timed = Path("/usr/bin/time").is_file()
    rusage = log_to.with_suffix(".time")
    t0 = time.perf_counter()
    with open(log_to, "w", encoding="utf-8") as log:
        proc = subprocess.run(["/usr/bin/time", "-v", "-o", str(rusage), *cmd] if timed else
                              cmd, stdout=log, stderr=subprocess.STDOUT, env=env, check=False)
    wall = time.perf_counter() - t0
    shown = ["ghmpc", *cmd[len(GHMPC) + 1:-2], "--out", "DIR"]
    row: dict[str, Any] = {"command": " ".join(shown), "exit_code": proc.returncode,
                           "league_wall_s": wall, "days": days,
                           "league_peak_rss_mb": peak_rss_mb(rusage) if timed else None,
                           "threads": {v: os.environ.get(v) for v in THREAD_VARS}}
    if proc.returncode != 0:
        row["log_tail"] = log_to.read_text(encoding="utf-8")[-2000:]
        return row
    runs = {c: json.loads((folder / c / "kpis.json").read_text(encoding="utf-8"))
            for c in controllers.split(",")}
    record = json.loads((folder / "bound" / "bound.json").read_text(encoding="utf-8"))
    shares = bound_shares(runs)
    row.update({
        "economics": runs["bound"]["meta"]["economics"],
        "plan": record["solver"].get("plan", "solved"),
        "intervals": record["control_grid"]["intervals"],
        "dt_s": record["control_grid"]["dt_s"],
        "bound": {k: record["solver"].get(k) for k in SOLVER_KEYS},
        "planned_net_eur": record["planned_net_eur"],
        "realised_net_eur": record["net_eur"],
        "realised_minus_planned_eur": record["realised_minus_planned_eur"],
        "nets_eur": {c: k["net"] for c, k in runs.items()},
        "shares_of_bound_gain": shares,
        "solver_cpu_s": {c: k["solver"]["cpu_s_total"] for c, k in runs.items()},
        "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "git_commit": git_commit(),
    })
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", default="1,3", help="comma-separated periods [days]")
    ap.add_argument("--controllers", default="bound,none,rule,nempc",
                    help="the league's columns, any that ghmpc league takes (e.g. nempc-day), "
                         "bound and none at least; the bound first, so that the process's "
                         "peak memory up to its solve is its own")
    ap.add_argument("--economics", default="market",
                    help="the leagues' economics preset (market: the default)")
    ap.add_argument("--log", type=Path, default=Path(tempfile.gettempdir()) / "bench_bound.log",
                    help="where each league's output goes (the bound's progress with it)")
    args = ap.parse_args()
    at_start = calibration()
    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if "bound" not in names or "none" not in names:
        ap.error("--controllers must name bound and none (the share of the bound's gain)")
    for days in (float(d) for d in args.days.split(",")):
        with tempfile.TemporaryDirectory(prefix="ghmpc-bound-") as tmp:
            row = league(days, args.controllers, Path(tmp) / "league", args.log,
                         args.economics)
        previous = json.loads(OUT.read_text()).get("periods", {}) if OUT.exists() else {}
        OUT.parent.mkdir(parents=True, exist_ok=True)
        OUT.write_text(json.dumps({"machine": machine_info(at_start=at_start),
                                   "periods": {**previous,
                                               f"{days:g}_days_{args.economics}": row}},
                                  indent=2))
        print(json.dumps(row, indent=1), flush=True)


if __name__ == "__main__":
    main()
