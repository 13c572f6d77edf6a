"""Write benchmarks/RESULTS.md from the benchmark results files (``benchmarks/results/*.json``).

One section per results file: what it measures, the command that writes it, the machine,
calibration and commit the file records, and its headline figures as tables. Every figure of
the page comes from a file, so the page is as current as the files; a file this script has no
section for still gets one (its top-level figures). ``--check`` exits 1 when the committed
page differs from what the files give (a test runs it; no benchmark runs).

    python benchmarks/make_results_md.py [--check] [--results DIR] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
OUT = HERE / "RESULTS.md"

Json = Mapping[str, Any]
Table = tuple[str, Sequence[str], list[list[str]]]  # (caption, header, rows)


# ------------------------------------------------------------------ formatting
def fmt(v: Any, spec: str = ".1f", unit: str = "") -> str:
    """A figure as the page shows it: ``–`` where missing, a true minus sign."""
    if v is None or isinstance(v, bool) or not isinstance(v, int | float):
        return "–" if v is None else str(v)
    if not math.isfinite(float(v)):
        return "–"
    return (format(float(v), spec) + unit).replace("-", "−")


def pct(v: Any, spec: str = ".1f") -> str:
    """A share (0..1) as a percentage."""
    return "–" if v is None else fmt(100 * float(v), spec, " %")


def yes(v: Any) -> str:
    return "–" if v is None else ("yes" if v else "no")


def get(d: Any, *path: str) -> Any:
    """``d[path[0]][path[1]]...``, or None where a key is missing."""
    for key in path:
        if not isinstance(d, Mapping) or key not in d:
            return None
        d = d[key]
    return d


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A Markdown table; the columns after the first are right-aligned."""
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------ provenance
def commit_of(d: Json) -> str | None:
    """The commit a file records (top level or under ``machine``)."""
    for path in (("git_commit",), ("commit",), ("machine", "git_commit"), ("machine", "commit")):
        c = get(d, *path)
        if c:
            return str(c)
    return None


def date_of(d: Json) -> str | None:
    """When a file says it was written: its own date, or the latest of its entries'."""
    for path in (("machine", "date"), ("written_at",), ("date",)):
        if get(d, *path):
            return str(get(d, *path))
    stamps = [str(v["measured_at"]) for v in _entries(d) if "measured_at" in v]
    return max(stamps) if stamps else None


def _entries(d: Json) -> list[Json]:
    """The dict values one level or two below the top (entries such as ``runs.<name>``)."""
    out: list[Json] = []
    for v in d.values():
        if isinstance(v, Mapping):
            out.append(v)
            out += [w for w in v.values() if isinstance(w, Mapping)]
    return out


def machine_lines(d: Json) -> list[str]:
    """The machine, calibration and commit a file records, as list items."""
    m = d.get("machine") or {}
    cpu = ", ".join(x for x in (
        str(m.get("cpu_model") or m.get("processor") or "") or None,
        f"{m['cpu_mhz']:.0f} MHz" if m.get("cpu_mhz") else None,
        f"{m.get('cores') or m.get('cpus') or d.get('cores')} cores"
        if (m.get("cores") or m.get("cpus") or d.get("cores")) else None,
        "AVX2" if m.get("avx2") else None, f"Python {m['python']}" if m.get("python") else None)
        if x)
    lines = [f"machine: {cpu or 'not recorded'}"]
    cal = m.get("calibration")
    if cal:
        figs = " / ".join(fmt(cal.get(k), ".3f") for k in
                          ("python_loop_s", "numpy_kernels_s", "casadi_sx_vm_s"))
        drift = m.get("calibration_drift")
        lines.append(f"calibration (interpreter loop / numpy kernels / CasADi SX VM, s, "
                     f"`benchmarks/machine.py`): {figs}"
                     + (f"; drift over the script {fmt(drift, '.2f')}" if drift else ""))
    else:
        lines.append("calibration: not recorded (compare its figures with care)")
    lines.append(f"commit: {commit_of(d) or 'not recorded'}")
    when = date_of(d)
    if when:
        lines.append(f"written: {when}")
    return lines


# ------------------------------------------------------------------ sections
class Section(NamedTuple):
    """How a results file is shown: its title, command, what it measures, its tables."""

    title: str
    command: str
    what: str
    tables: Callable[[Json], list[Table]]


def _solve_row(name: str, r: Json, runs: Json) -> list[str]:
    s, it = r.get("solve_ms") or {}, r.get("iterations") or {}
    after = r.get("solve_ms_after_first_step") or {}
    config = r.get("config") or {}
    ref_name = "ref_day" if config.get("horizon_hours") else f"ref{config.get('horizon')}"
    ref_median = get(runs, ref_name, "solve_ms", "median")
    ratio = ref_median / s["median"] if ref_median and s.get("median") else None
    took = None if config.get("solver") == "ipopt" else r.get("ipopt_fallbacks")
    return [f"`{name}`", " / ".join(fmt(s.get(k)) for k in ("median", "mean", "p99")),
            fmt(after.get("p99")), fmt(r.get("first_step_ms"), ".0f"),
            f"{fmt(it.get('median'), 'g')} / {fmt(it.get('mean'), '.1f')}",
            pct(r.get("converged_share")),
            "–" if took is None else f"{took} of {r.get('steps')}",
            fmt(r.get("projected_15_days_min_one_time_once",
                      r.get("projected_15_days_min_first_step_once",
                            r.get("projected_15_days_min")))),
            fmt(ratio, ".1f", "×")]


def mpc_tables(d: Json) -> list[Table]:
    runs = d.get("runs", {})
    configs = list(get(d, "against_targets", "configs") or [])
    head = ["configuration", "median / mean / p99 solve [ms]", "p99 after the first step [ms]",
            "first step [ms]", "iterations median / mean", "converged", "steps IPOPT took over",
            "15 days, projected (one-time costs once) [min]",
            "IPOPT median / this (same horizon)"]
    out: list[Table] = [("The script's default configurations (one invocation)", head,
                         [_solve_row(n, runs[n], runs) for n in configs if n in runs])]
    others = [n for n in runs if n not in configs]
    if others:
        out.append(("Other configurations the file keeps (earlier invocations: compare through "
                    "the calibration, not as they stand)",
                    ["configuration", "settings", "derivatives", "median / mean solve [ms]",
                     "iterations median", "converged"],
                    [[f"`{n}`", ", ".join(f"{k}={v}" for k, v in runs[n].get("config", {}).items()),
                      str(runs[n].get("derivatives", "–")).split(" (")[0],
                      " / ".join(fmt(get(runs[n], "solve_ms", k)) for k in ("median", "mean")),
                      fmt(get(runs[n], "iterations", "median"), "g"),
                      pct(runs[n].get("converged_share"))] for n in others]))
    t = d.get("targets") or {}
    met = d.get("against_targets") or {}
    rows = [["N = 30 median", f"≤ {t.get('N30_median_ms')} ms", yes(get(met, "fast30", "median_met"))],
            ["N = 30 p99 after the first step", f"≤ {t.get('N30_p99_ms')} ms",
             yes(get(met, "fast30", "p99_after_first_step_met"))],
            ["N = 30 converged", f"≥ {pct(t.get('N30_converged'))}",
             yes(get(met, "fast30", "converged_met"))],
            ["N = 60 median", f"≤ {t.get('N60_median_ms')} ms", yes(get(met, "fast60", "median_met"))],
            ["15 days (one-time costs once)", f"≤ {t.get('15_days_min')} min",
             yes(get(met, "fast30", "15_days_one_time_once_met"))]]
    if "first_step_ms" in t:
        rows.insert(3, ["N = 30 first step", f"≤ {t.get('first_step_ms')} ms",
                        yes(get(met, "fast30", "first_step_met"))])
    if "day_median_ms" in t:
        rows += [["day-ahead median", f"≤ {t.get('day_median_ms')} ms",
                  yes(get(met, "fast_day", "median_met"))],
                 ["day-ahead 15 days (one-time costs once)", f"≤ {t.get('15_days_min')} min",
                  yes(get(met, "fast_day", "15_days_one_time_once_met"))]]
    out.append(("Targets, the fast path (`fast30`, `fast60`, `fast_day`)",
                ["target", "limit", "met"], rows))
    return out


def runs_tables(d: Json) -> list[Table]:
    rows = []
    for name, r in (d.get("runs") or {}).items():
        rows.append([f"`{name}`", fmt(r.get("wall_s")), fmt(r.get("cpu_s")),
                     fmt(r.get("load_average_1min_before"), ".1f"), fmt(r.get("target_s"), "g"),
                     yes(r.get("met")), fmt(r.get("solve_median_ms")), fmt(r.get("solve_p99_ms")),
                     pct(r.get("converged_share"), ".2f"), str(r.get("measured_at", "–"))])
    # the CPU seconds (the command's and its compilers') do not depend on the machine's load
    return [("Whole commands", ["command", "wall [s]", "CPU [s]", "load before", "target [s]",
                                "met", "median step [ms]", "p99 step [ms]", "converged",
                                "measured"], rows)]


def app_tables(d: Json) -> list[Table]:
    rows = [[label, fmt(d.get(key))] for label, key in (
        ("server up", "server_up_s"), ("page ready", "page_ready_s"),
        ("click to the plotted results", "click_to_plotted_results_s"),
        ("run on disk to its results drawn", "disk_to_drawn_s"))]
    tables: list[Table] = [("Times [s]", ["from the start", "s"], rows)]
    server = d.get("server_cpu_s") or {}
    if server:
        target = d.get("target") or {}
        cpu_rows = [[f"widget change: {k}", fmt(v, ".3f")]
                    for k, v in (server.get("widget_change") or {}).items()]
        cpu_rows += [
            [f"widget change, median / max (target {fmt(target.get('widget_change_cpu_s'), 'g')})",
             f"{fmt(server.get('widget_change_median'), '.3f')} / "
             f"{fmt(server.get('widget_change_max'), '.3f')}"],
            [f"results draw (target {fmt(target.get('results_draw_cpu_s'), 'g')})",
             fmt(server.get("results_draw"), ".3f")],
            ["per second while the run runs", fmt(server.get("while_running_per_s"), ".3f")],
            ["per second idle (subtracted above)", fmt(server.get("idle_per_s"), ".3f")],
            ["first page", fmt(server.get("first_page"), ".2f")]]
        tables.append(("The web server's CPU seconds per interaction", ["interaction", "CPU-s"],
                       cpu_rows))
    cpu = d.get("cpu_s_click_to_drawn") or d.get("cpu_s_click_to_finished") or {}
    tables.append(("CPU seconds from the click to the drawn results", ["process", "CPU-s"],
                   [[k.replace("_", " "), fmt(v, ".2f")] for k, v in cpu.items()]))
    return tables


def _stats_row(label: str, s: Any) -> list[str]:
    s = s or {}
    return [label, str(s.get("n", "–")), fmt(s.get("median")), fmt(s.get("p95")), fmt(s.get("max"))]


def app_load_tables(d: Json) -> list[Table]:
    head = ["[s]", "n", "median", "p95", "max"]
    rows = [_stats_row(label, d.get(key)) for label, key in (
        ("click to queued", "click_to_queued_s"), ("click to finished on disk",
                                                   "click_to_finished_on_disk_s"),
        ("click to drawn results", "click_to_results_s"), ("run wall", "run_wall_s"))]
    rows.append(_stats_row("page interaction while queued",
                           get(d, "while_queued", "page_interaction_s")))
    if get(d, "while_queued", "served_interaction_s"):
        rows.append(_stats_row("the server's answer to it (light probe)",
                               get(d, "while_queued", "served_interaction_s")))
    t = d.get("target") or {}
    summary = [["sessions submitted / completed / failed",
                f"{d.get('submitted')} / {d.get('completed')} / {d.get('failed')}"],
               ["all done", f"{fmt(d.get('all_done_s'))} s (target {fmt(t.get('all_done_s'), 'g')} s)"],
               ["page interaction target", f"{fmt(t.get('interaction_s'), 'g')} s"],
               ["peak memory, server and workers", fmt(get(d, "memory_mb", "server_and_workers_peak"),
                                                       ".0f", " MB")],
               ["meets the target", yes(d.get("meets_target"))]]
    if d.get("browser_sessions") is not None:
        light = d.get("light_sessions") or {}
        summary.insert(1, ["sessions in chromium / light (WebSocket)",
                           f"{d.get('browser_sessions')} / {light.get('n', '–')}"])
    if get(d, "run_cpu_s", "n"):
        rows.insert(4, _stats_row("run CPU in its worker", d.get("run_cpu_s")))
        rows.insert(4, _stats_row("run wall in its worker", d.get("run_wall_in_worker_s")))
    proj = d.get("projection") or {}
    if proj:
        summary.insert(-1, [f"projected all done on {proj.get('cores')} cores",
                            f"{fmt(proj.get('all_done_s'))} s ({proj.get('waves')} wave"
                            f"{'' if proj.get('waves') == 1 else 's'}; `projection` says how)"])
    tables: list[Table] = [("Load", ["", ""], summary), ("Times", head, rows)]
    cpu = d.get("cpu_s") or {}
    if cpu:
        tables.append(("CPU seconds from the first session to the last results",
                       ["processes", "CPU-s"],
                       [[k.replace("_", " "), fmt(v, ".1f")] for k, v in cpu.items()]))
    machine = d.get("machine_cpu_s") or {}
    if machine:
        tables.append(("The machine's cores over the same span (/proc/stat)",
                       ["kind", "CPU-s"],
                       [[k.replace("_", " "), fmt(v, ".1f")] for k, v in machine.items()]))
    return tables


def app_load_scheduler_tables(d: Json) -> list[Table]:
    """The worker counts side by side, then each count's tables as for ``app_load.json``."""
    runs = d.get("runs") or {}
    head = ["workers", "sessions", "completed / failed", "all done [s]", "run CPU, median [s]",
            "run wall in its worker, median [s]", "workers' CPU [s]", "projected all done [s]",
            "written"]
    rows = [[str(n), str(r.get("sessions", "–")), f"{r.get('completed')} / {r.get('failed')}",
             fmt(r.get("all_done_s")), fmt(get(r, "run_cpu_s", "median")),
             fmt(get(r, "run_wall_in_worker_s", "median")), fmt(get(r, "cpu_s", "workers")),
             fmt(get(r, "projection", "all_done_s")), str(get(r, "machine", "date") or "–")]
            for n, r in runs.items()]
    cores = {get(r, "projection", "cores") for r in runs.values()} - {None}
    caption = "All done against the workers" + (
        f" (projected: on {', '.join(map(str, sorted(cores)))} cores, `projection_how`)"
        if cores else "")
    tables: list[Table] = [(caption, head, rows)]
    for n, r in runs.items():
        tables += [(f"{n} workers: {sub}", header, body)
                   for sub, header, body in app_load_tables(r)]
    return tables


def env_tables(d: Json) -> list[Table]:
    rows = [[f"`{k}`", fmt(v.get("build_s"), ".2f"),
             fmt(v.get("episode_s_median", v.get("episode_s")), ".2f"),
             fmt(v.get("ms_per_step"), ".2f"), str(v.get("steps", "–"))]
            for k, v in d.items() if isinstance(v, Mapping) and "steps" in v]
    return [(f"Target: {d.get('target', '–')}",
             ["configuration", "build [s]", "episode [s]", "per step [ms]", "steps"], rows)]


def breakdown_tables(d: Json) -> list[Table]:
    rows = [[name, fmt(get(r, "solve_ms", "mean")), fmt(get(r, "per_solve_ms", "evaluations")),
             fmt(get(r, "per_solve_ms", "ipopt_internal")), fmt(r.get("iterations_mean")),
             pct(r.get("converged_share"))] for name, r in (d.get("runs") or {}).items()]
    return [("Mean per solve [ms]", ["configuration", "solve", "evaluations", "IPOPT itself",
                                     "iterations", "converged"], rows)]


def open_loop_tables(d: Json) -> list[Table]:
    rows = [[k, fmt(v.get("integration_median_s"), ".3f"), fmt(v.get("final_t_air_C"), ".4f")]
            for k, v in (d.get("cvodes") or {}).items()]
    setup = [[label, fmt(d.get(key), ".3f")] for label, key in (
        ("model build", "model_build_s"), ("weather and disturbances", "weather_and_disturbances_s"),
        ("25 h spin-up (RK4)", "spin_up_25h_rk4_s"))]
    return [(str(d.get("benchmark", "")), ["CVODES", "integration, median [s]",
                                           "final air temperature [°C]"], rows),
            ("Set-up", ["", "s"], setup)]


def variants(d: Json) -> list[tuple[str, Json]]:
    """The model variants a quality file holds, with their entries."""
    return [(v, d[v]) for v in ("corrected", "faithful") if isinstance(d.get(v), Mapping)]


def plan_quality_tables(d: Json) -> list[Table]:
    rows = []
    for v, r in variants(d):
        rows.append([v, f"{r.get('same_plan')} of {r.get('compared')} ({pct(r.get('same_plan_share'))})",
                     str(r.get("fast_better")), str(r.get("fast_worse")),
                     f"{fmt(r.get('objective_gap_sum_better'), '.2f')} / "
                     f"+{fmt(r.get('objective_gap_sum_worse'), '.3f')}",
                     str(r.get("steps_du_over_1pt")),
                     f"{fmt(r.get('cpu_s_ipopt'))} / {fmt(r.get('cpu_s_fast'))}"])
    return [(f"{fmt(d.get('days'), 'g')} days; the same plan: objectives within "
             f"{d.get('same_plan_tolerance_rel')} relative",
             ["variant", "same plan", "fast lower (better)", "fast higher (worse)",
              "sum of the differences, better / worse", "first inputs > 1 point apart",
              "solver CPU, IPOPT / fast [s]"], rows)]


def quality_tables(d: Json) -> list[Table]:
    out = [_quality_table(d, "")]
    ahead = d.get("day_ahead")
    if isinstance(ahead, Mapping):
        out.append(_quality_table(ahead, f", day-ahead horizon of {fmt(ahead.get('horizon_hours'), 'g')} h "
                                         f"(commit {ahead.get('git_commit', '–')})"))
    return out


def _quality_table(d: Json, what: str) -> Table:
    rows = []
    for v, r in variants(d):
        pair = next((p for p in r.get("pairs", []) if p.get("eps") == 0.0), None) or {}
        f, i = pair.get("fast", {}), pair.get("ipopt", {})
        med, worst = r.get("median_relative_difference", {}), r.get("max_relative_difference", {})
        rows.append([v, f"{fmt(f.get('money_total_eur'), '.3f')} / {fmt(i.get('money_total_eur'), '.3f')}",
                     f"{fmt(f.get('net_eur'), '.3f')} / {fmt(i.get('net_eur'), '.3f')}",
                     f"{pct(med.get('money_total_eur'), '.2f')} / {pct(med.get('net_eur'), '.2f')}",
                     f"{pct(worst.get('money_total_eur'), '.2f')} / {pct(worst.get('net_eur'), '.2f')}",
                     pct(get(r, "ipopt_spread", "net_eur"), ".2g"),
                     pct(r.get("fast_converged_min")),
                     fmt(r.get("solver_cpu_ratio_ipopt_over_fast"), ".1f", "×"),
                     yes(r.get("money_met") and r.get("net_met") and r.get("converged_met"))])
    return (f"{fmt(d.get('days'), 'g')} days{what}, {d.get('perturbed')} for eps in "
            f"{d.get('perturbations')}; target: within {pct(d.get('target_rel'))} of IPOPT, "
            f"≥ {pct(d.get('target_converged'))} converged",
            ["variant", "money, fast / IPOPT (eps = 0) [EUR]", "net, fast / IPOPT (eps = 0) [EUR]",
             "difference money / net, median pair", "worst pair", "IPOPT against itself, net spread",
             "converged, fast (lowest)", "solver CPU, IPOPT / fast", "met"], rows)


def startup_tables(d: Json) -> list[Table]:
    w = get(d, "worker", "one_day_run_s") or {}
    cb = d.get("cold_build") or {}
    return [("A 1-day run [s]", ["where", "s"], [[k.replace("_", " "), fmt(v)] for k, v in w.items()]),
            ("Cold controller build and first step [s]", ["compiles", "build", "first step", "total"],
             [[k.replace("_", " "), fmt(v.get("build_s")), fmt(v.get("first_step_s"), ".2f"),
               fmt(v.get("total_s"))] for k, v in cb.items() if isinstance(v, Mapping)])]


def table_tables(d: Json) -> list[Table]:
    rows = [[f"`{name}`", fmt(r.get("wall_min"), ".2f"), fmt(r.get("total_eur"), ",.0f"),
             fmt(r.get("net_eur"), ",.0f"),
             f"{fmt(r.get('solve_median_ms'))} / {fmt(r.get('solve_mean_ms'))}",
             pct(r.get("converged_share"), ".2f"), str(r.get("handed_to_ipopt", "–")),
             str(r.get("shifted_plan_applied", "–")), str(r.get("suboptimal_applied", "–"))]
            for name, r in (d.get("runs") or {}).items()]
    s = d.get("settings") or {}
    return [(f"{fmt(s.get('days'), 'g')} days at {fmt(s.get('dt'), 'g')} s, N = {s.get('horizon')}, "
             f"seedlings {fmt(s.get('seed_weight'), 'g')} g/m²; the command took "
             f"{fmt(d.get('wall_min'), '.2f')} min (target {fmt(d.get('target_min'), 'g')} min, "
             f"met: {yes(d.get('met'))})",
             ["variant/controller", "wall [min]", "total [EUR]", "net [EUR]",
              "median / mean step [ms]", "converged", "handed to IPOPT", "shifted plan applied",
              "suboptimal applied"], rows)]


def paper_prices_tables(d: Json) -> list[Table]:
    rows = [[f"`{name}`", fmt(r.get("ghmpc_total"), ",.0f"), fmt(r.get("ghmpc_net"), ",.0f"),
             fmt(r.get("kwh"), ",.0f"), fmt(r.get("paper_style_total_no_seedlings"), ",.0f"),
             fmt(r.get("paper_style_money_no_seedlings"), ",.0f")]
            for name, r in (d.get("runs") or {}).items()]
    return [(f"At {d.get('price_eur_kwh')} EUR/kWh and {d.get('intensity_g_kwh')} gCO2eq/kWh",
             ["variant/controller", "ghmpc total [EUR]", "ghmpc net [EUR]", "energy [kWh]",
              "paper-style total [EUR]", "paper-style money [EUR]"], rows)]


def qp_tables(d: Json) -> list[Table]:
    q = d.get("qp") or {}
    rows = [[k, fmt(v.get("ms_per_call")), fmt(v.get("cost"), ".4f"), yes(v.get("success"))]
            for k, v in (d.get("solvers") or {}).items()]
    dense = [[k.replace("_ms", "").replace("_", " "), fmt(v, ".2f")]
             for k, v in (d.get("dense") or {}).items()]
    return [(f"A dense QP of {q.get('variables')} variables and {q.get('rows')} rows, cold; "
             f"BLAS threads {d.get('blas_threads')}, casadi {d.get('casadi')}",
             ["solver", "ms a call", "cost", "solved"], rows),
            ("Dense linear algebra", ["operation", "ms"], dense)]


def canopy_tables(d: Json) -> list[Table]:
    rows = [[str(r.get("light")), fmt(r.get("t_out_c"), "g"), fmt(r.get("inputs_pct"), "g"),
             str(r.get("variant")), fmt(r.get("t_air_c")), fmt(r.get("t_veg_c")),
             fmt(r.get("dT_veg_air_k"), ".2f")] for r in d.get("rows", [])]
    return [(f"Steady state after {fmt(d.get('hours'), 'g')} h",
             ["light", "outdoor [°C]", "inputs [%]", "variant", "air [°C]", "canopy [°C]",
              "canopy − air [K]"], rows)]


def validation_tables(d: Json) -> list[Table]:
    rows = []
    for name, t in (d.get("targets") or {}).items():
        if "relative_difference" in t:
            fig = f"{pct(t['relative_difference'])} (ghmpc {fmt(t.get('ghmpc_mj_m2'))}, " \
                  f"GreenLight {fmt(t.get('greenlight_mj_m2'))} MJ/m²)"
            limit = f"± {pct(t.get('limit'), '.0f')}"
        else:
            fig = (f"mean {fmt(t.get('mean_difference'), '.2f')}, largest "
                   f"{fmt(t.get('max_abs_difference'), '.2f')}; {t.get('days_within')} of "
                   f"{t.get('days')} days within")
            limit = f"± {fmt(t.get('limit'), 'g')}"
        rows.append([name.replace("_", " "), fig, limit, yes(t.get("met"))])
    return [(f"{d.get('days')} days from {d.get('start')}; {d.get('weather_source', '')}",
             ["figure (ghmpc − GreenLight)", "value", "limit", "met"], rows)]


def bound_tables(d: Json) -> list[Table]:
    periods = list((d.get("periods") or {}).values())
    solve, nets = [], []
    for r in periods:
        b = r.get("bound") or {}
        win = b.get("windows") or {}
        how = (f"{win['windows']} windows ({win.get('keep_intervals')} + "
               f"{win.get('overlap_intervals')}), polish {win.get('polish_status', '–')}"
               if win.get("windows") else "one solve")
        solve.append([fmt(r.get("days"), "g"), str(r.get("economics", "–")),
                      fmt(r.get("intervals"), ",.0f"), how, str(b.get("plan", "–")),
                      str(b.get("solver_status", "–")), fmt(b.get("iterations"), ".0f"),
                      fmt(b.get("solve_wall_s")), fmt(b.get("solve_cpu_s")),
                      fmt(b.get("peak_rss_mb"), ",.0f"), fmt(b.get("variables"), ",.0f"),
                      fmt(r.get("realised_minus_planned_eur"), ".4f"),
                      str(r.get("measured_at", "–"))])
        net, share = r.get("nets_eur") or {}, r.get("shares_of_bound_gain") or {}
        nets.append([fmt(r.get("days"), "g"), str(r.get("economics", "–")),
                     *(fmt(net.get(c), ",.2f") for c in ("none", "rule", "nempc", "bound")),
                     *(pct(share.get(c)) for c in ("rule", "nempc"))])
    return [("The solve", ["days", "economics", "intervals", "solved as", "played back",
                           "status", "iterations", "wall [s]", "CPU [s]",
                           "peak memory [MB]", "variables", "realised − planned [EUR]",
                           "measured"], solve),
            ("Net of each controller and share of the bound's gain over none",
             ["days", "economics", "none [EUR]", "rule [EUR]", "nempc [EUR]", "bound [EUR]",
              "rule's share", "nempc's share"], nets)]


def horizon_tables(d: Json) -> list[Table]:
    nets, cost = [], []
    for r in (d.get("periods") or {}).values():
        net, share = r.get("nets_eur") or {}, r.get("shares_of_bound_gain") or {}
        value = r.get("value_of_a_perfect_forecast_eur") or {}
        nets.append([fmt(r.get("days"), "g"), str(r.get("economics", "–")),
                     *(fmt(net.get(c), ",.2f") for c in ("none", "rule", "nempc", "nempc-day")),
                     fmt(r.get("bound_net_eur"), ",.2f"),
                     *(pct(share.get(c)) for c in ("rule", "nempc", "nempc-day")),
                     *(fmt((value.get(c) or {}).get("noisy"), ",.2f")
                       for c in ("nempc", "nempc-day"))])
        for c in ("nempc", "nempc-day"):
            sv = (r.get("solver") or {}).get(c) or {}
            cost.append([fmt(r.get("days"), "g"), str(r.get("economics", "–")), f"`{c}`",
                         fmt(sv.get("cpu_s_total"), ",.0f"),
                         fmt(1e3 * sv["solve_time_median_s"] if sv.get("solve_time_median_s")
                             is not None else None),
                         fmt(1e3 * sv["solve_time_p95_s"] if sv.get("solve_time_p95_s")
                             is not None else None),
                         pct(sv.get("converged_share"))])
    return [("Net of each controller (perfect forecast), share of the bound's gain over none, "
             "value of a perfect forecast (net on the actual weather − net on the noisy one)",
             ["days", "economics", "none [EUR]", "rule [EUR]", "1-h NMPC [EUR]",
              "day-ahead NMPC [EUR]", "bound [EUR]", "rule's share", "1-h share",
              "day-ahead share", "1-h forecast value [EUR]", "day-ahead forecast value [EUR]"],
             nets),
            ("What each horizon costs (perfect forecast)",
             ["days", "economics", "column", "solver CPU [s]", "median step [ms]",
              "p95 step [ms]", "converged"], cost)]


def sqp_limits_tables(d: Json) -> list[Table]:
    rows = [[name, fmt(v.get("median_ms")), pct(v.get("one_iteration_share")),
             str(v.get("ipopt_handovers", "–")),
             ", ".join(f"{k}: {n}" for k, n in (v.get("iterations_histogram") or {}).items()),
             f"{fmt(v.get('start_primal_residual_median'), '.2g')} / "
             f"{fmt(v.get('start_dual_residual_median'), '.2g')}"]
            for name, v in (d.get("variants") or {}).items()]
    tables: list[Table] = [("The fast path's steps by preset field",
                            ["variant", "median step [ms]", "steps in one SQP iteration",
                             "handed to IPOPT", "SQP iterations: steps",
                             "warm start's residuals, primal / dual (median)"], rows)]
    timed = {name: v for name, v in (d.get("variants") or {}).items()
             if isinstance(v.get("parts_ms_median"), Mapping)}
    if timed:
        parts = list(next(iter(timed.values()))["parts_ms_median"])
        tables.append((
            "Where the SQP's time of a step goes (medians per step over the steps after the "
            "first, ms; glue: the SQP's wall time less its timed parts)",
            ["variant", "SQP", *parts, "glue"],
            [[name, fmt(v.get("sqp_ms_median"), ".2f"),
              *(fmt(v["parts_ms_median"].get(p), ".2f") for p in parts),
              fmt(v.get("glue_ms_median"), ".2f")] for name, v in timed.items()]))
    return tables


def warm_end_tables(d: Json) -> list[Table]:
    rows = [[case, keep, fmt(r.get("net_eur"), ".2f"), pct(r.get("converged_share"), ".2f"),
             str(r.get("handed_to_ipopt", "–")), fmt(r.get("solve_median_ms"), ".1f"),
             fmt(r.get("solver_cpu_s"), ".0f")]
            for case, pair in (d.get("cases") or {}).items() for keep, r in pair.items()]
    return [("Whole runs with the plan's end kept and with the whole plan shifted (two runs "
             "at a time: the CPU seconds compare within a pair)",
             ["case", "start", "net [EUR]", "converged", "handed to IPOPT",
              "median solve [ms]", "solver CPU [s]"], rows)]


def app_draw_tables(d: Json) -> list[Table]:
    what = {"length_flat": "house length, flat views (default)",
            "length_3d": "house length, 3-D view", "lettuce_price": "layer 4 lettuce price"}
    rows = [[what.get(name, name), fmt(v.get("median_s"), ".2f"), fmt(v.get("p95_s"), ".2f"),
             fmt(v.get("first_s"), ".2f")]
            for name, v in (d.get("interactions") or {}).items()]
    return [(f"Widget change to its answer on the page, {d.get('changes', '–')} changes each "
             f"(the first left out of median and p95), browser at nice "
             f"{d.get('browser_nice', '–')}",
             ["interaction", "median [s]", "p95 [s]", "first [s]"], rows)]


def generic_tables(d: Json) -> list[Table]:
    rows = [[f"`{k}`", fmt(v, ".4g") if isinstance(v, int | float) else str(v)]
            for k, v in d.items() if isinstance(v, int | float | str | bool) and k != "machine"]
    return [("Top-level figures", ["key", "value"], rows)]


_PY = ".venv/bin/python"

#: One section per results file (by stem), in the page's order.
SECTIONS: dict[str, Section] = {
    "mpc": Section(
        "One MPC step", f"{_PY} benchmarks/bench_mpc.py --steps 240 --repeat 3",
        "Per-step solve time, iterations and convergence of the economic MPC over the first "
        "240 steps of the offline default (default greenhouse, dt = 120 s, collocation), for "
        "the fast path (`fast*`: structured SQP with HPIPM, the default), IPOPT (`ref*`) and "
        "the fast path on casadi's generic BLASFEO (`*_generic`), all in one invocation; with "
        "`--repeat 3` each closed loop runs three times, the configurations in turn, and each "
        "step's time is the least of its three.",
        mpc_tables),
    "sqp_limits": Section(
        "Which preset field slows the fast path", f"{_PY} benchmarks/bench_sqp_limits.py",
        "The fast path of `mpc.json`'s `fast30` over the first 80 steps under the market and "
        "the paper preset, each one's economics with the other's limits, and the market preset "
        "with one limit field at the paper's value, and the market preset with the former row "
        "penalty: median step, SQP iterations, hand-overs to IPOPT, the warm start's "
        "residuals, and the SQP's time by part.", sqp_limits_tables),
    "warm_end": Section(
        "The warm start's kept end over whole runs",
        f"{_PY} benchmarks/bench_warm_end.py --fifteen-days",
        "`ghmpc run` of the NMPC with `warm_end` 1 (the default) and 0 (the whole plan "
        "shifted): 3 days from 50 g/m² seedlings, corrected and faithful, and 15 days of the "
        "default scenario.", warm_end_tables),
    "runs": Section(
        "Whole commands", f"{_PY} benchmarks/bench_runs.py --skip-cold --fifteen-days",
        "Wall time of `ghmpc run` (1 and 15 days) and of `make run`'s league, each run as a "
        "user runs it (a subprocess), with the compiled code cached and with empty caches.",
        runs_tables),
    "app": Section(
        "The app, one run", f"{_PY} benchmarks/bench_app.py",
        "A 1-day economic MPC started from `ghmpc app` in Chromium (Playwright): from the click "
        "on Run to the plotted results, from the run on disk to its results drawn, and the web "
        "server's CPU seconds per widget change and per results draw (net of its idle CPU).",
        app_tables),
    "app_draw": Section(
        "A page interaction in the browser", f"PYTHONPATH=src {_PY} benchmarks/bench_app_draw.py",
        "One headless chromium against `ghmpc app` on a quiet machine, no run queued: the wall "
        "time from a widget change to its answer drawn, the house in its flat views and in "
        "3-D (drawn in software without a graphics card), and a change that redraws no "
        "figure.", app_draw_tables),
    "app_load": Section(
        "The app under load", f"{_PY} benchmarks/bench_app_load.py",
        "N sessions each start the default 1-day run on one app server with 2 workers: "
        "queueing, completion and page responsiveness while runs wait (the file's `method` says "
        "how the sessions were driven; with light sessions, the CPU of the server, its workers "
        "and the clients apart).",
        app_load_tables),
    "app_load_scheduler": Section(
        "The app under load, runs on a dask scheduler",
        f"{_PY} benchmarks/bench_app_load.py --scheduler-workers N",
        "The same load with the server's runs on a `dask scheduler` and N `dask worker` "
        "processes the bench starts (`GHMPC_APP_SCHEDULER`), one entry a worker count. The "
        "workers share this machine's cores: each run's CPU seconds in its worker and the "
        "projected all-done time on a larger host say what more cores give.",
        app_load_scheduler_tables),
    "quality": Section(
        "Quality of the fast path: closed-loop totals", f"{_PY} benchmarks/bench_quality.py",
        "The same 3-day closed loop with the fast path and with IPOPT, for both model "
        "variants, on an ensemble of rounding-level changes of the seedling weight.",
        quality_tables),
    "plan_quality": Section(
        "Quality of the fast path: plan by plan", f"{_PY} benchmarks/bench_plan_quality.py",
        "IPOPT drives a 3-day closed loop; at every step the fast path solves the same OCP "
        "from the same state, so that differences do not compound.", plan_quality_tables),
    "bound": Section(
        "The clairvoyant bound", f"{_PY} benchmarks/bench_bound.py --days 1,3",
        "One `ghmpc league --controllers bound,none,rule,nempc` per period (offline default, "
        "dt = 120 s, N = 30): the bound's whole-period IPOPT solve, its peak memory (the "
        "league's process, the bound its first column), the plant's realised net against the "
        "plan's, and each controller's share of the bound's gain over no control.",
        bound_tables),
    "horizon": Section(
        "How close to the bound, by horizon",
        f"{_PY} benchmarks/bench_horizon.py --days 3,15 --economics market,paper",
        "One `ghmpc league --controllers none,rule,nempc,nempc-day --forecast perfect,noisy` "
        "per period and preset (offline default, dt = 120 s, N = 30, corrected model): the "
        "1-hour and the day-ahead NMPC (30 x 120 s + 23 x 3600 s), their share of the "
        "clairvoyant bound's gain over no control where bound.json holds the bound of the "
        "same scenario, the value of a perfect forecast for each horizon, and their solver "
        "time.", horizon_tables),
    "table": Section(
        "The 15-day table", f"{_PY} benchmarks/bench_table.py",
        "`ghmpc reproduce table --days 15` (the paper's 8 runs on 2 workers): the command's "
        "wall time and each run's totals and solver figures.", table_tables),
    "table_at_paper_prices": Section(
        "The 15-day table at the paper's prices",
        f"{_PY} benchmarks/table_at_paper_prices.py results/reproduce/table15",
        "Each run of the 15-day table re-priced at the paper's constant electricity price "
        "and carbon intensity, next to ghmpc's own totals.", paper_prices_tables),
    "startup": Section(
        "Start-up and workers", f"{_PY} benchmarks/bench_startup.py",
        "The app's 1-day run in this process and in a dask worker (as configured, and with "
        "dask's own malloc trim threshold); the cold controller build with its two C "
        "libraries compiled side by side or one after the other.", startup_tables),
    "mpc_breakdown": Section(
        "Where an IPOPT solve spends its time", f"{_PY} benchmarks/bench_mpc_breakdown.py",
        "180 steps of day 6 (seedlings 500 g/m², N = 30, IPOPT): solve time split into "
        "CasADi's evaluations and IPOPT itself, per derivative mode and MUMPS setting.",
        breakdown_tables),
    "qp": Section(
        "Dense QP solvers", f"OPENBLAS_NUM_THREADS=1 {_PY} benchmarks/bench_qp.py",
        "CasADi's conic interfaces on a dense QP the size of a condensed N = 30 OCP, and the "
        "dense factorisations a convexification would need.", qp_tables),
    "env": Section(
        "The Gymnasium environment", f"{_PY} benchmarks/bench_env.py",
        "1-day episodes at 120 s with random actions, with a perfect and a noisy forecast, "
        "and two plants stepped asynchronously.", env_tables),
    "open_loop": Section(
        "Open loop", f"{_PY} benchmarks/bench_open_loop.py",
        "One day at 120 s of the corrected model without control: set-up and CVODES "
        "integration at three tolerances.", open_loop_tables),
    "canopy_air_midday": Section(
        "Canopy − air temperature at midday", f"{_PY} benchmarks/canopy_air_midday.py",
        "A 96-h steady state under constant light and weather, with the reference's stomatal "
        "resistance and with Vanthoor's (docs/model.md).", canopy_tables),
    "validation": Section(
        "Validation against GreenLight", f"{_PY} benchmarks/validate_greenlight.py",
        "ghmpc's corrected model against GreenLight 2.0.5 on 30 days of measured Bleiswijk "
        "weather, day by day (docs/validation.md).", validation_tables),
}


def section(stem: str, d: Json) -> str:
    """One results file's section of the page."""
    sec = SECTIONS.get(stem) or Section(
        stem.replace("_", " ").capitalize(), "see the script that writes it",
        "A results file this page has no section for yet (`benchmarks/make_results_md.py`, "
        "`SECTIONS`).", generic_tables)
    parts = [f"## {sec.title} (`results/{stem}.json`)", "", sec.what, "",
             f"Command: `{sec.command}`", ""]
    parts += [f"* {line}" for line in machine_lines(d)] + [""]
    for caption, header, rows in sec.tables(d):
        parts += [f"**{caption}**" if caption else "", "", table(header, rows), ""]
    return "\n".join(parts)


HEADER = """# Benchmark results

Generated by `benchmarks/make_results_md.py` from `benchmarks/results/*.json`: do not edit by
hand. Rerun a benchmark's command to refresh its file, then `python benchmarks/make_results_md.py`
(`--check` says whether this page is up to date; the test suite runs it).

Each file records the machine it ran on and, where the script does, a calibration
(`benchmarks/machine.py`: three fixed workloads timed best of five). The host's speed varies
over time by a factor of 2–3.6, so figures of two files, or of one file's entries measured at
different times, compare through the ratio of their calibrations, not as they stand; ratios
measured within one invocation (the fast path against IPOPT in `mpc.json`) hold on any speed.
"""


def render(results: Path = RESULTS) -> str:
    """The page from every ``*.json`` directly in ``results``: known sections first, in
    :data:`SECTIONS` order, then any other file by name."""
    files = {p.stem: p for p in sorted(results.glob("*.json"))}
    order = [s for s in SECTIONS if s in files] + sorted(set(files) - set(SECTIONS))
    body = [section(stem, json.loads(files[stem].read_text(encoding="utf-8"))) for stem in order]
    return HEADER + "\n" + "\n".join(body).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the page is not up to date")
    ap.add_argument("--results", type=Path, default=RESULTS, help="folder of the results files")
    ap.add_argument("--out", type=Path, default=OUT, help="the page to write or check")
    args = ap.parse_args(argv)
    text = render(args.results)
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
        if current != text:
            print(f"{args.out} is not up to date: run python benchmarks/make_results_md.py",
                  file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
