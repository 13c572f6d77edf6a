"""What the warm start's kept end does to whole runs (docs/control.md, "Warm start"): the
same ``ghmpc run`` of the NMPC with ``MPCSettings.warm_end`` 1 (the default: the plan's last
interval kept at the horizon's end) and 0 (the whole plan shifted), run as a user runs it (a
subprocess, output to a file), two at a time on the two cores. The cases: 3 days from 50 g/m²
seedlings (``bench_quality.py``'s scenario), corrected and faithful; and with ``--fifteen-days``
15 days of the default scenario (500 g/m², ``bench_runs.py``'s). Recorded per run: the net,
the money total, the converged share, the steps handed from the SQP to IPOPT, the solver's
CPU seconds (inflated by the run beside it: compare the pair, not with ``runs.json``).

Run: .venv/bin/python benchmarks/bench_warm_end.py [--fifteen-days]
Writes benchmarks/results/warm_end.json as the runs finish.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from machine import machine_info  # benchmarks/ is the script's folder

OUT = Path(__file__).parent / "results" / "warm_end.json"
GHMPC = [sys.executable, "-m", "ghmpc.cli", "run", "--controller", "nempc", "--dt", "120",
         "--horizon", "30", "-q"]
#: case -> its options of ``ghmpc run``
CASES = {"3 days, corrected, 50 g/m2": ["--days", "3", "--seed-weight", "50"],
         "3 days, faithful, 50 g/m2": ["--days", "3", "--seed-weight", "50",
                                       "--variant", "faithful"]}
FIFTEEN = {"15 days, corrected, 500 g/m2": ["--days", "15"]}


def run_one(options: list[str], warm_end: int, folder: Path) -> dict[str, Any]:
    """One run into ``folder`` and the figures of its kpis.json."""
    cmd = [*GHMPC, *options, "--controller-options", f"warm_end={warm_end}",
           "--out", str(folder)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(folder.with_suffix(".log"), "w", encoding="utf-8") as log:
        code = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                              check=False).returncode
    row: dict[str, Any] = {"command": " ".join(cmd[1:]), "exit_code": code}
    if code != 0:
        return row
    kpis = json.loads((folder / "kpis.json").read_text(encoding="utf-8"))
    solver = kpis["solver"]
    counts = solver["status_counts"]
    row.update(net_eur=kpis["net"], money_total_eur=kpis["total"],
               converged_share=solver["converged_share"],
               handed_to_ipopt=sum(n for s, n in counts.items() if "after SQP" in s),
               steps=solver["steps"], solver_cpu_s=solver["cpu_s_total"],
               solve_time_total_s=solver["solve_time_total_s"],
               solve_median_ms=1e3 * solver["solve_time_median_s"])
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fifteen-days", action="store_true", help="also the 15-day runs")
    args = ap.parse_args()
    cases = {**CASES, **(FIFTEEN if args.fifteen_days else {})}
    out: dict[str, Any] = {"cases": {}, "machine": machine_info()}
    with tempfile.TemporaryDirectory(prefix="ghmpc-warm-end-") as tmp, \
            ThreadPoolExecutor(max_workers=2) as pool:
        for i, (case, options) in enumerate(cases.items()):
            futures = {keep: pool.submit(run_one, options, keep, Path(tmp) / f"{i}_{keep}")
                       for keep in (1, 0)}
            out["cases"][case] = row = {f"warm_end {k}": f.result() for k, f in futures.items()}
            print(case, json.dumps(row), flush=True)
            OUT.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
