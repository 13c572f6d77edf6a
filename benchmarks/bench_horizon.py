"""How close to the best possible, by horizon (docs/control.md, "A day-ahead horizon"): for
each period and economics preset, one ``ghmpc league`` of the offline default scenario
(dt = 120 s, N = 30, corrected model) with no control, the rule controller, the 1-hour NMPC
(``nempc``) and the day-ahead NMPC (``nempc-day``: 30 x 120 s then hourly to 24 h), each on a
perfect and on a noisy forecast, run as a user runs it (a subprocess).

Recorded per period and preset: every column's net, its solver CPU time and step times, the
value of a perfect forecast for each horizon (net on the actual weather less net on the noisy
forecast), and, where ``benchmarks/results/bound.json`` holds the clairvoyant bound of the same
scenario (``bench_bound.py``: same period, economics and settings), each column's share of the
bound's gain over no control, ``(net - net_none) / (net_bound - net_none)``.

Run: .venv/bin/python benchmarks/bench_horizon.py [--days 3,15] [--economics market,paper]
     [--forecast perfect,noisy]
Writes benchmarks/results/horizon.json after each league (entries already in the file are
kept); ``--rescore`` runs nothing and scores the file's leagues against bound.json as it is
(after ``bench_bound.py`` measured more bounds).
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

from machine import calibration, machine_info  # benchmarks/ is the script's folder

from ghmpc.control.forecast import league_column, league_folder

OUT = Path(__file__).parent / "results" / "horizon.json"
BOUND = Path(__file__).parent / "results" / "bound.json"
GHMPC = [sys.executable, "-m", "ghmpc.cli"]
#: The league's settings besides the period, the economics and the forecasts (bench_bound's).
SETTINGS = ["--dt", "120", "--horizon", "30", "-q"]
CONTROLLERS = "none,rule,nempc,nempc-day"
#: The horizons compared: league column -> what it is.
HORIZONS = {"nempc": "1 h (30 x 120 s)", "nempc-day": "24 h (30 x 120 s + 23 x 3600 s)"}


def bound_net(days: float, economics: str) -> tuple[float | None, str | None]:
    """The clairvoyant bound's realised net of the same scenario from bound.json, and its
    entry's key; (None, None) when the file has none."""
    if not BOUND.exists():
        return None, None
    periods = json.loads(BOUND.read_text(encoding="utf-8")).get("periods", {})
    for key, row in periods.items():
        same = (row.get("exit_code") == 0 and float(row.get("days", -1)) == days
                and row.get("economics") == economics and row.get("dt_s") == 120.0)
        if same and row.get("realised_net_eur") is not None:
            return float(row["realised_net_eur"]), key
    return None, None


def league(days: float, economics: str, kinds: list[str], folder: Path, log_to: Path
           ) -> dict[str, Any]:
    """One league into ``folder`` and its figures (its output goes to ``log_to``)."""
    cmd = [*GHMPC, "league", "--controllers", CONTROLLERS, "--days", f"{days:g}", *SETTINGS,
           "--economics", economics, "--forecast", ",".join(kinds), "--out", str(folder)]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("GHMPC_JIT", None)
    t0 = time.perf_counter()
    with open(log_to, "w", encoding="utf-8") as log:
        proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, check=False)
    wall = time.perf_counter() - t0
    shown = ["ghmpc", *cmd[len(GHMPC):-2], "--out", "DIR"]
    row: dict[str, Any] = {"command": " ".join(shown), "exit_code": proc.returncode,
                           "league_wall_s": wall, "days": days, "economics": economics}
    if proc.returncode != 0:
        row["log_tail"] = log_to.read_text(encoding="utf-8")[-2000:]
        return row
    columns = [league_column(c, k) for c in CONTROLLERS.split(",") for k in kinds
               if k == "perfect" or c in HORIZONS]
    runs = {c: json.loads((folder / league_folder(c) / "kpis.json").read_text(encoding="utf-8"))
            for c in columns if (folder / league_folder(c) / "kpis.json").exists()}
    nets = {c: float(k["net"]) for c, k in runs.items()}
    solver = {c: {key: k["solver"].get(key) for key in
                  ("cpu_s_total", "solve_time_median_s", "solve_time_p95_s", "converged_share",
                   "fallbacks")}
              for c, k in runs.items() if isinstance(k.get("solver"), dict)}
    value = {c: {kind: nets[c] - nets[league_column(c, kind)] for kind in kinds
                 if kind != "perfect" and league_column(c, kind) in nets}
             for c in HORIZONS if c in nets}
    row.update({
        "horizons": HORIZONS,
        "nets_eur": nets,
        "value_of_a_perfect_forecast_eur": value,
        "solver": solver,
        "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    })
    return scored(row)


def scored(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` with the bound of its scenario from bound.json and each column's share of the
    bound's gain over no control (None where bound.json has no such bound)."""
    nets = row.get("nets_eur") or {}
    bound, key = bound_net(float(row["days"]), str(row["economics"]))
    shares = None
    if bound is not None and "none" in nets and bound > nets["none"]:
        shares = {c: (v - nets["none"]) / (bound - nets["none"]) for c, v in nets.items()}
    return {**row, "bound_net_eur": bound, "bound_entry": key and f"bound.json periods.{key}",
            "shares_of_bound_gain": shares}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", default="3,15", help="comma-separated periods [days]")
    ap.add_argument("--economics", default="market,paper", help="comma-separated presets")
    ap.add_argument("--forecast", default="perfect,noisy",
                    help="comma-separated forecast kinds (perfect first)")
    ap.add_argument("--log", type=Path, default=Path(tempfile.gettempdir()) / "bench_horizon.log",
                    help="where each league's output goes")
    ap.add_argument("--rescore", action="store_true",
                    help="run nothing: score the file's leagues against bound.json as it is now")
    args = ap.parse_args()
    if args.rescore:
        d = json.loads(OUT.read_text(encoding="utf-8"))
        d["periods"] = {k: scored(r) if r.get("exit_code") == 0 else r
                        for k, r in d["periods"].items()}
        OUT.write_text(json.dumps(d, indent=2))
        return
    kinds = [k.strip() for k in args.forecast.split(",") if k.strip()]
    at_start = calibration()
    for days in (float(d) for d in args.days.split(",")):
        for economics in (e.strip() for e in args.economics.split(",") if e.strip()):
            with tempfile.TemporaryDirectory(prefix="ghmpc-horizon-") as tmp:
                row = league(days, economics, kinds, Path(tmp) / "league", args.log)
            previous = json.loads(OUT.read_text()).get("periods", {}) if OUT.exists() else {}
            OUT.parent.mkdir(parents=True, exist_ok=True)
            OUT.write_text(json.dumps(
                {"machine": machine_info(at_start=at_start),
                 "periods": {**previous, f"{days:g}_days_{economics}": row}}, indent=2))
            print(json.dumps(row, indent=1), flush=True)


if __name__ == "__main__":
    main()
