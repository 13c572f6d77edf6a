"""Quality of the fast path against the IPOPT reference (docs/control.md, "Quality"): the same
3-day closed loop (offline default, N = 30, Ts = 120 s) with ``--solver hpipm`` (the default)
and ``--solver ipopt``, for the corrected and the faithful variant. Target: the money total
and the net (money plus the limit cost) within 0.5 % of IPOPT's, and >= 99.5 % of the steps
converged to the stated tolerance.

A closed loop that crosses the faithful model's regime switches (jumps in the Nusselt and
VPD laws) can part into different outcomes after a change no larger than rounding, for IPOPT
against itself as much as for the fast path against IPOPT. So each variant is run on an
ensemble of such changes: the seedling weight scaled by ``1 + eps`` for each ``eps`` of
``--perturbations`` (1e-10 of 50 g/m2: nothing a grower could measure), each eps by both
solvers. Recorded per variant: every matched pair (fast and IPOPT on the same eps) and its
relative differences; their median (the figure the target is judged on) and maximum; and
IPOPT's own spread, each IPOPT run against IPOPT's unperturbed run, which is how well the
reference itself defines the totals.

Both runs price the solver's own electricity (``eur.energy_solver``), which the faster path
uses less of; the comparison is also given without it, so that the plans themselves are
compared. With ``--workers 2`` two runs share the machine, so the solve times recorded here
are not the speed figures (those are in mpc.json).

With ``--horizon-hours H`` both paths plan over the day-ahead horizon (``--horizon-hours``
of ``ghmpc run``: 30 intervals of 120 s, then hourly ones up to H hours) and the comparison is
kept under the file's ``day_ahead`` entry, beside the 1-hour horizon's.

Run: .venv/bin/python benchmarks/bench_quality.py [--days 3] [--variants corrected,faithful]
     [--perturbations 0,1e-10,-1e-10,1e-9,-1e-9] [--workers 2] [--keep DIR]
     [--horizon-hours 24]
Writes benchmarks/results/quality.json as the runs finish (``"complete": false`` until the
last one).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from machine import git_commit, machine_info  # benchmarks/ is the script's folder

OUT = Path(__file__).parent / "results" / "quality.json"
TARGET_REL = 0.005
#: Seedlings of every run [g m⁻² fresh], those of the recorded results (docs/control.md).
SEED_WEIGHT = 50.0
TARGET_CONVERGED = 0.995
COMPARED = ("money_total_eur", "net_eur", "money_without_solver_energy_eur",
            "lettuce_revenue_eur", "energy_actuators_kwh")


def _row(kpis: dict[str, Any], wall: float) -> dict[str, Any]:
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


def run_one(variant: str, solver: str, eps: float, days: float,
            keep: Path | None = None, horizon_hours: float = 0.0) -> dict[str, Any]:
    """One 3-day closed loop; the seedling weight scaled by ``1 + eps``; with ``keep`` its
    files (no plot) in ``keep/<variant>_<solver>_<eps>``; a day-ahead horizon of
    ``horizon_hours`` (0: the N = 30 horizon alone)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from ghmpc.scenario import Scenario, run_scenario

    base = Scenario()
    s = base.replace(controller="nempc", days=days, dt=120.0, horizon=30, variant=variant,
                     solver=solver, seed_weight=SEED_WEIGHT * (1.0 + eps),
                     horizon_hours=horizon_hours)
    t0 = time.perf_counter()
    out = None if keep is None else keep / f"{variant}_{solver}_{eps:g}"
    run = run_scenario(s, out, plot=False)
    return _row(run.kpis, time.perf_counter() - t0)


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-9)


def _compare(fast: dict[str, Any], ref: dict[str, Any]) -> dict[str, float]:
    return {key: _rel(float(fast[key]), float(ref[key])) for key in COMPARED}


def summarise(runs: dict[float, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """The matched pairs of one variant (``runs[eps][solver]``), their median and maximum
    relative differences, and IPOPT's spread around its unperturbed run."""
    pairs: list[dict[str, Any]] = [{"eps": eps, "relative_difference": _compare(r["hpipm"], r["ipopt"]),
              "fast": r["hpipm"], "ipopt": r["ipopt"]}
             for eps, r in sorted(runs.items()) if "hpipm" in r and "ipopt" in r]
    out: dict[str, Any] = {"pairs": pairs}
    if not pairs:
        return out
    med = {k: statistics.median(p["relative_difference"][k] for p in pairs) for k in COMPARED}
    worst = {k: max(p["relative_difference"][k] for p in pairs) for k in COMPARED}
    out.update(median_relative_difference=med, max_relative_difference=worst)
    ref0 = runs.get(0.0, {}).get("ipopt")
    if ref0 is not None:
        others = [r["ipopt"] for eps, r in runs.items() if eps != 0.0 and "ipopt" in r]
        out["ipopt_spread"] = {k: max((_rel(float(o[k]), float(ref0[k])) for o in others),
                                      default=None) for k in ("money_total_eur", "net_eur")}
        out["ipopt_range"] = {k: [min(float(r["ipopt"][k]) for r in runs.values() if "ipopt" in r),
                                  max(float(r["ipopt"][k]) for r in runs.values() if "ipopt" in r)]
                              for k in ("money_total_eur", "net_eur")}
    fast_conv = min(float(p["fast"]["converged_share"]) for p in pairs)
    cpu_fast = sum(float(p["fast"]["solver_cpu_s"]) for p in pairs)
    cpu_ref = sum(float(p["ipopt"]["solver_cpu_s"]) for p in pairs)
    out.update(
        money_met=med["money_total_eur"] <= TARGET_REL,
        net_met=med["net_eur"] <= TARGET_REL,
        fast_converged_min=fast_conv,
        converged_met=fast_conv >= TARGET_CONVERGED,
        solver_cpu_ratio_ipopt_over_fast=cpu_ref / max(cpu_fast, 1e-9),
    )
    if 0.0 in runs and "hpipm" in runs[0.0] and "ipopt" in runs[0.0]:  # the single-run comparison, ε = 0
        out["unperturbed"] = {"relative_difference": _compare(runs[0.0]["hpipm"],
                                                              runs[0.0]["ipopt"])}
    return out


def _kept(path: Path) -> dict[str, Any]:
    """The quality file already at ``path`` ({} if none); anything else there is the user's
    and is refused rather than overwritten."""
    if not path.exists():
        return {}
    try:
        kept = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        kept = None
    if not isinstance(kept, dict) or "target_rel" not in kept:
        print(f"error: --out {path} exists and is not a quality results file; name a new file",
              file=sys.stderr)
        sys.exit(2)
    return kept


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", type=float, default=3.0)
    ap.add_argument("--variants", default="corrected,faithful")
    ap.add_argument("--perturbations", default="0,1e-10,-1e-10,1e-9,-1e-9",
                    help="relative changes of the seedling weight, one matched pair each")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--keep", type=Path, default=None,
                    help="folder for each run's files (trajectory.parquet, kpis.json, ...)")
    ap.add_argument("--horizon-hours", type=float, default=0.0,
                    help="a day-ahead horizon of this many hours (kept under 'day_ahead')")
    args = ap.parse_args()
    variants = args.variants.split(",")
    eps_list = [float(e) for e in args.perturbations.split(",")]
    out: dict[str, Any] = {"days": args.days, "target_rel": TARGET_REL,
                           "target_converged": TARGET_CONVERGED, "perturbations": eps_list,
                           "perturbed": "seedling weight x (1 + eps)", "workers": args.workers,
                           "git_commit": git_commit(), "complete": False,
                           "machine": machine_info(),
                           "load_average_1min_at_start": os.getloadavg()[0]}
    if args.horizon_hours:
        out["horizon_hours"] = args.horizon_hours
    # a day-ahead comparison is kept beside the file's 1-hour one, and the other way round
    kept = _kept(args.out)

    def write() -> None:
        whole = ({**kept, "day_ahead": out} if args.horizon_hours
                 else {**out, **({"day_ahead": kept["day_ahead"]} if "day_ahead" in kept
                                 else {})})
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(whole, indent=2))

    runs: dict[str, dict[float, dict[str, dict[str, Any]]]] = {v: {} for v in variants}
    jobs = [(v, solver, eps) for v in variants for eps in eps_list for solver in ("ipopt", "hpipm")]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {pool.submit(run_one, v, solver, eps, args.days, args.keep,
                               args.horizon_hours): (v, solver, eps)
                   for v, solver, eps in jobs}
        for fut in as_completed(futures):
            v, solver, eps = futures[fut]
            row = fut.result()
            runs[v].setdefault(eps, {})[solver] = row
            print(f"{v} {solver} eps={eps:g}: money {row['money_total_eur']:.3f} EUR, "
                  f"net {row['net_eur']:.3f} EUR, converged {row['converged_share']:.4f}",
                  flush=True)
            for name in variants:
                out[name] = summarise(runs[name])
            write()
    out.update(complete=True, wall_s=time.perf_counter() - t0,
               load_average_1min_at_end=os.getloadavg()[0])
    out["machine"] = {**out["machine"], **machine_info(at_start=out["machine"]["calibration"])}
    write()
    for name in variants:
        s = out[name]
        print(name, json.dumps({k: s.get(k) for k in ("median_relative_difference",
                                                      "max_relative_difference", "ipopt_spread",
                                                      "money_met", "net_met", "converged_met")},
                               indent=1))


if __name__ == "__main__":
    main()
