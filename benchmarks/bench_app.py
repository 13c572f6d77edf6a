"""App benchmark: what one browser session costs the server, and click-to-plotted-results of
a 1-day economic MPC at 120 s (N = 30), in a real browser (Debian chromium driven by
Playwright) against ``ghmpc app`` on 127.0.0.1.

Measures:

* the server process's CPU seconds per interaction (psutil, the Streamlit process: its script
  runs, the dask scheduler and the pool's dispatcher): a widget change in each layer and in
  the Results tab, a tab switch, and the *results draw*: from the moment the run's folder is
  complete on disk (its ``app_run.json``, written last) until the page has drawn its results
  (the page's 1-s poll sees the run end, then the page runs once with the new run). Each
  figure is the CPU from the action until the page's script is done and 0.5 s more, with the
  server's idle CPU over that window subtracted (measured first, with the page open and idle;
  it is recorded too). Chromium is niced to 10 so that the server is not slowed by it.
* *disk to drawn*: the wall time from the run's folder complete on disk to its KPI table and
  first chart visible in the Results tab (the tab is open while the run runs);
* from the click on Run: when the page says the run finished and when the results are drawn;
  the run's wall time as the app reports it, and the CPU seconds the browser, the web server
  and the run workers used meanwhile.

Writes benchmarks/results/app.json.

Run: .venv/bin/python benchmarks/bench_app.py [--days 1] [--dt 120] [--horizon 30]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from machine import calibration, machine_info  # benchmarks/ is the script's folder

from ghmpc.app.server import CHROMIUM, CHROMIUM_ARGS, serve_app
from ghmpc.scenario.spec import ControlSpec

OUT = Path(__file__).parent / "results" / "app.json"
#: The issue's targets: server CPU seconds per widget change and per results draw, and seconds
#: from a run on disk to its results drawn.
TARGET = {"widget_change_cpu_s": 0.3, "results_draw_cpu_s": 0.5, "disk_to_drawn_s": 5.0}
#: Seconds after the page's script is done that an interaction's CPU is still counted (the
#: server sends the last messages after the script ends).
TAIL_S = 0.5
#: The page's script is done (the ``data-test-script-state`` Streamlit's frontend keeps).
SCRIPT_DONE = ("() => { const a = document.querySelector(\"[data-testid='stApp']\");"
               " return a && a.getAttribute('data-test-script-state') === 'notRunning'; }")


def cpu_seconds() -> dict[str, float]:
    """CPU seconds used so far by the browser's renderer and its other processes, the
    Streamlit server and the run pool's worker processes (psutil, installed with dask's
    distributed; empty without it)."""
    try:
        import psutil
    except ImportError:
        return {}
    out = {"browser_renderer": 0.0, "browser_other": 0.0, "web_server": 0.0, "run_workers": 0.0}
    for proc in psutil.process_iter(["cmdline", "cpu_times"]):
        cmd = " ".join(proc.info["cmdline"] or [])
        times = proc.info["cpu_times"]
        if times is None:
            continue
        if "chromium" in cmd:
            kind = "browser_renderer" if "--type=renderer" in cmd else "browser_other"
        elif "streamlit" in cmd:
            kind = "web_server"
        elif "spawn_main" in cmd:  # the dask LocalCluster's worker processes
            kind = "run_workers"
        else:
            continue
        out[kind] += times.user + times.system
    return out


class ServerCpu:
    """The Streamlit server process's CPU seconds (user + system, all its threads)."""

    def __init__(self, pid: int) -> None:
        import psutil

        self.proc = psutil.Process(pid)
        self.idle_per_s = 0.0

    def now(self) -> float:
        t = self.proc.cpu_times()
        return float(t.user + t.system)

    def measure_idle(self, seconds: float = 5.0) -> float:
        c0, t0 = self.now(), time.perf_counter()
        time.sleep(seconds)
        self.idle_per_s = (self.now() - c0) / (time.perf_counter() - t0)
        return self.idle_per_s

    def interaction(self, page: Any, act: Callable[[], None], done: Callable[[], None]) -> float:
        """CPU seconds of ``act`` (a click, a value typed) until ``done`` (waits for what it
        draws) and the page's script have finished, net of the idle CPU."""
        c0, t0 = self.now(), time.perf_counter()
        act()
        done()
        page.wait_for_function(SCRIPT_DONE, polling=100, timeout=600_000)
        time.sleep(TAIL_S)
        return round(self.now() - c0 - self.idle_per_s * (time.perf_counter() - t0), 3)


def _nice_browser(browser_pid_hint: float) -> None:
    """Renice the chromium processes started after ``browser_pid_hint`` (a time) to 10."""
    import psutil

    for proc in psutil.process_iter(["cmdline", "create_time"]):
        cmd = " ".join(proc.info["cmdline"] or [])
        if "chromium" in cmd and (proc.info["create_time"] or 0) >= browser_pid_hint - 1:
            try:
                proc.nice(10)
            except (psutil.Error, OSError):
                pass


def bench(days: float, dt: float, horizon: int) -> dict[str, object]:
    from playwright.sync_api import expect, sync_playwright

    with tempfile.TemporaryDirectory(prefix="ghmpc-bench-app-") as home:
        t_start = time.perf_counter()
        # a fresh HOME for the app's sessions, but the compiled MPC code cached as on a
        # machine that has run ghmpc before (the target is with the code cached)
        from ghmpc.ocp.codegen import cache_dir

        data = Path(home) / "app-data"
        env = {**os.environ, "HOME": home, "GHMPC_CACHE_DIR": str(cache_dir().parent),
               "GHMPC_APP_DIR": str(data)}
        with serve_app(env, home, stop_timeout=15) as app:
            url = app.url
            server_up_s = time.perf_counter() - t_start
            server = ServerCpu(app.proc.pid)
            with sync_playwright() as pw:
                launched = time.time()
                browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                             args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": 1400, "height": 1600})
                t0 = time.perf_counter()
                c0 = server.now()
                page.goto(url)
                page.get_by_role("tab", name="4 · Control & run").click()
                page.get_by_role("button", name="▶ Run").wait_for(timeout=60_000)
                page.wait_for_function(SCRIPT_DONE, polling=100, timeout=600_000)
                page_ready_s = time.perf_counter() - t0
                first_page_cpu = server.now() - c0
                _nice_browser(launched)
                idle = server.measure_idle()
                cpu: dict[str, float] = {}

                shown = ["4 · Control & run"]

                def tab(name: str) -> None:
                    page.get_by_role("tab", name=name).click()
                    shown[0] = name

                def typed(label: str, value: object, shows: str) -> float:
                    panel = page.get_by_role("tabpanel", name=shown[0])
                    box = panel.get_by_label(label, exact=True)

                    def act() -> None:
                        box.fill(str(value))
                        box.press("Enter")

                    def done() -> None:
                        expect(panel.get_by_text(shows, exact=False).first).to_be_visible(
                            timeout=120_000)

                    used = server.interaction(page, act, done)
                    print(f"{label} = {value}: {used:.3f} CPU-s", file=sys.stderr)
                    return used

                # layer 4: the run's length, step and horizon (the run the bench makes), each
                # changed away from the value wanted and back
                n_steps = max(1, round(days * 86400 / dt))
                steps_of = lambda d, h: f"{round(d * 86400 / h)} steps of {h:g} s"  # noqa: E731
                for label, there, back, shows_there, shows_back in (
                        ("Run length [days] (at most 15)", 2 * days, days,
                         f"{2 * days:g} days from", f"{days:g} days from"),
                        ("Sampling time [s]", 2 * dt, dt, steps_of(days, 2 * dt),
                         steps_of(days, dt)),
                        ("Horizon [steps]", horizon + 1, horizon,
                         f"optimisation of {horizon + 1} steps", f"optimisation of {horizon} steps")):
                    name = "layer 4: " + label.split(" [")[0].lower()
                    cpu[name] = typed(label, there, shows_there)
                    cpu[name + ", back"] = typed(label, back, shows_back)
                cpu["layer 4: lettuce price"] = typed("Lettuce price [EUR/kg fresh]", 2.5,
                                                      "lettuce 2.5 EUR/kg fresh")
                tab("1 · Structure")
                cpu["layer 1: length"] = typed("Length [m]", 30, "300.00")
                tab("4 · Control & run")
                expect(page.get_by_text(f"{n_steps} steps of {dt:g} s", exact=False)).to_be_visible()
                # the Results tab is open while the run runs: the results are drawn as soon
                # as the page learns that the run has ended
                cpu_before = cpu_seconds()
                t_click = time.perf_counter()
                page.get_by_role("button", name="▶ Run").click()
                page.get_by_text("queued", exact=False).or_(
                    page.get_by_text("is running", exact=False)).first.wait_for(timeout=600_000)
                tab("Results")
                t_running, c_running = time.perf_counter(), server.now()
                runs = data / "sessions"
                t_disk = c_disk = None
                while t_disk is None:  # the event: the run's folder complete on disk
                    if any(runs.glob("*/runs/*/app_run.json")):
                        t_disk, c_disk = time.perf_counter(), server.now()
                    else:
                        time.sleep(0.05)
                panel = page.get_by_role("tabpanel", name="Results")
                kpi = panel.locator("[data-testid='stTable']").filter(
                    has_text="Net (total + limit cost)")
                expect(kpi.first).to_be_visible(timeout=600_000)
                chart = panel.locator("[data-testid='stPlotlyChart'] .main-svg").first
                expect(chart).to_be_visible(timeout=600_000)
                t_plotted = time.perf_counter()
                page.wait_for_function(SCRIPT_DONE, polling=100, timeout=600_000)
                time.sleep(TAIL_S)
                results_draw = round(server.now() - c_disk
                                     - idle * (time.perf_counter() - t_disk), 3)
                cpu_after = cpu_seconds()
                done = page.get_by_text("finished in", exact=False)
                expect(done).to_be_visible(timeout=60_000)
                message = done.inner_text()
                # interactions with a finished run on the page
                panel.get_by_role("tab", name="Explanation").click()
                cpu["results: limit steps filter"] = server.interaction(
                    page, lambda: panel.get_by_text("Only steps where a limit is violated",
                                                    exact=False).click(),
                    lambda: expect(panel.get_by_text(re.compile(r"(\d+) of \1 steps shown"))).to_be_visible(
                        timeout=120_000))
                tab("1 · Structure")
                cpu["layer 1: length, with a run"] = typed("Length [m]", 25, "250.00")
                tab("4 · Control & run")
                cpu["layer 4: lettuce price, with a run"] = typed(
                    "Lettuce price [EUR/kg fresh]", 2.0, "lettuce 2 EUR/kg fresh")
                browser.close()
    reported = re.search(r"finished in ([^:]+?) and was saved", message)
    widget = list(cpu.values())
    return {
        "scenario": {"controller": "nempc", "days": days, "dt_s": dt, "horizon": horizon,
                     "steps": n_steps, "weather": "offline default",
                     "solver": ControlSpec().solver,
                     "transcription": "collocation (the default)"},
        "server_up_s": server_up_s,
        "page_ready_s": page_ready_s,
        "click_to_plotted_results_s": t_plotted - t_click,
        "disk_to_drawn_s": t_plotted - t_disk,
        "app_reported_wall": reported.group(1).strip() if reported else message,
        # the server process's CPU seconds per interaction, net of its idle CPU
        "server_cpu_s": {
            "idle_per_s": round(idle, 4),
            "first_page": round(first_page_cpu, 3),
            "widget_change": cpu,
            "widget_change_median": statistics.median(widget),
            "widget_change_max": max(widget),
            "results_draw": results_draw,
            # per second while the run is queued or running: the page's polls of its state,
            # the pool's dispatcher and the dask scheduler (the run itself is in a worker)
            "while_running_per_s": round((c_disk - c_running) / (t_disk - t_running) - idle, 4),
        },
        "target": TARGET,
        "meets_target": {
            "widget_change": max(widget) <= TARGET["widget_change_cpu_s"],
            "results_draw": results_draw <= TARGET["results_draw_cpu_s"],
            "disk_to_drawn": t_plotted - t_disk <= TARGET["disk_to_drawn_s"]},
        # who used the 2 cores from the click to the drawn results (browser, web server,
        # run workers): on this machine the browser shares them with the server
        "cpu_s_click_to_drawn": {k: round(cpu_after.get(k, 0.0) - v, 2)
                                 for k, v in cpu_before.items()},
        "note": "includes the controller build, weather/prices and the page's 1-s polling of "
                "the background run",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=1.0)
    parser.add_argument("--dt", type=float, default=120.0)
    parser.add_argument("--horizon", type=int, default=30)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    at_start = calibration()
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    result = bench(args.days, args.dt, args.horizon)
    result["load_average_1_5_15"] = {"before": load_before,
                                     "after": os.getloadavg() if load_before else None}
    import playwright
    import streamlit

    result["machine"] = {**machine_info(at_start=at_start), "streamlit": streamlit.__version__,
                         "playwright": getattr(playwright, "__version__", "?"),
                         "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
