"""App load benchmark (issue 16, issue 34 item 3): N sessions each start the default 1-day
economic MPC (120 s, horizon 30) at once on one ``ghmpc app`` server of this checkout, on
127.0.0.1.

How it drives the sessions: most are *light* sessions (``benchmarks/light_client.py``):
Streamlit's WebSocket protocol spoken as the page's JavaScript speaks it, without a browser, so
that the server does for each what it does for a browser's page (the page's script runs, the
click, the 1-s and 3-s fragment polls of the running or queued job), while the clients cost
the machine almost nothing. Each opens the page, presses Run, and stays open, as a student's
page does, until the page it is sent shows the run finished and its results (*click to
results*). ``--browsers`` of the sessions are real pages instead (Playwright on Debian's
chromium, ``/usr/bin/chromium``): each opens the page, presses Run and waits until it says the
run is queued or running, closes its tab, and opens the session's address (``?session=``)
again when the run is done on disk (its ``status.json`` in the server's data folder), waiting
until the Results tab draws the paper's KPI table and a chart. The bench process and the
sessions' browser run at nice 10, below the server (whose runs are niced by the app itself,
also to 10).

While runs wait in the queue, a probe session that runs nothing, in a chromium of its own at
nice 5 (below the server, above the runs: a student's browser draws on its own machine),
measures a page interaction (the house length changed; the derived floor area redrawn), a
light probe session the same change as the server answers it, and HTTP GETs time
Streamlit's health endpoint (``/_stcore/health``) and the page. The CPU seconds of the server
process, of its worker processes and of the clients (the bench process with the light
sessions, the browsers) are recorded apart, with the machine's CPU time by kind over the same
span (/proc/stat: idle and stolen time included). The server's peak memory is its own peak RSS
(VmHWM) and the peak RSS of its worker processes (psutil). Each run's own wall and CPU
seconds in its worker are recorded by a worker preload (``benchmarks/app_load_worker.py``).
Writes ``benchmarks/results/app_load.json``.

Beyond one machine (issue 34 item 4): ``--scheduler-workers N`` starts a ``dask scheduler``
process and N ``dask worker`` processes (one thread each, each its own process group, at the
nice value of the app's own workers, :data:`CLUSTER_NICE`), checks that every worker imports
ghmpc from this checkout and sees the compile cache, and serves the app with
``GHMPC_APP_SCHEDULER`` pointing at that scheduler: the same load then runs on workers in
other processes, as on a cluster. Besides the all-done time it records each run's CPU seconds
in its worker, the workers' total CPU, and a projection for a host with ``--project-cores``
cores (:func:`project`: the measured runs list-scheduled on that many workers, each taking its
CPU seconds measured here, plus the measured time from the first click to the first run's
start and from the last run's end to its results drawn). The entry goes into
``benchmarks/results/app_load_scheduler.json`` under the worker count, beside the other
counts' entries. Everything the bench starts is stopped on exit, a Ctrl-C or SIGTERM included.

Run: .venv/bin/python benchmarks/bench_app_load.py [--sessions 30] [--workers 2] [--browsers 3]
     .venv/bin/python benchmarks/bench_app_load.py --sessions 30 --scheduler-workers 4
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import heapq
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from app_load_worker import RUNS_DIR_ENV, probe
from light_client import LightSession
from machine import machine_info  # benchmarks/ is the script's folder

from ghmpc.app.server import CHROMIUM, CHROMIUM_ARGS, free_port, serve_app

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "app_load.json"
#: The file of the runs on a dask scheduler (``--scheduler-workers``), one entry a worker count.
SCHEDULER_OUT = HERE / "results" / "app_load_scheduler.json"
#: The nice value of the bench's clients (this process, the sessions' browser): below the
#: server.
BROWSER_NICE = 10
#: The nice value of the probe's own browser: below the server, above the runs. A student's
#: browser draws on a machine of its own; here it shares two cores with the workers, and at
#: their nice value its drawing would wait on the runs, which no student's page does.
PROBE_NICE = 5
#: The nice value of the bench's dask scheduler and workers: that of the app's own workers
#: (``GHMPC_APP_NICE``'s default), below the server.
CLUSTER_NICE = 10
#: The worker preload that times each run in its worker, and the workers' dask settings (the
#: same as the app's local cluster's, docs/experiments.md "Workers").
WORKER_PRELOAD = HERE / "app_load_worker.py"
WORKER_DASK_CONFIG = HERE.parent / "examples" / "dask-workers.yaml"
#: The app pool's dask keys start so (``ghmpc.app.pool.Pool._submit``).
RUN_KEY_PREFIX = "ghmpc-app-"
#: Cores of the host the projection is for (``--project-cores``).
PROJECT_CORES = 16
PROJECTION_HOW = (
    "the runs measured here, in the order they started, list-scheduled on one worker per core "
    "of the projected host (each run to the worker free first), each run taking the CPU "
    "seconds it took in its worker here; plus the measured time from the first click to the "
    "first run's start (submission, queue, dispatch) and from the last run's end to its "
    "results drawn. Assumes a run on a core of its own takes about its CPU seconds (a run is "
    "one thread, CPU-bound), cores as fast as this machine's (`machine.calibration`), and "
    "the server's own CPU on spare capacity; the lead and tail were measured on this loaded "
    "machine, so they overstate a quiet host's. `waves_x_median_s` is the cruder "
    "ceil(runs / cores) x the median run CPU")
TARGET = {"sessions": 30, "failed": 0, "interaction_s": 2.0, "all_done_s": 600.0}


def _pct(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[k]


def _summary(values: list[float]) -> dict[str, float | int | None]:
    return {"n": len(values), "median": statistics.median(values) if values else None,
            "p95": _pct(values, 0.95), "max": max(values) if values else None}


class Monitor(threading.Thread):
    """Samples the server's and its workers' memory, the load average, and the queue on disk,
    and probes the health endpoint and the page while runs are queued. The workers are the
    server's child processes, or those of ``worker_roots`` (the ``dask worker`` processes of
    ``--scheduler-workers``, whose children run)."""

    def __init__(self, url: str, pid: int, data_dir: Path, every: float = 1.0,
                 worker_roots: list[int] | None = None) -> None:
        super().__init__(daemon=True)
        import psutil

        self.proc = psutil.Process(pid)
        self.worker_roots = worker_roots
        self.url, self.data_dir, self.every = url, data_dir, every
        self.stop = threading.Event()
        self.server_peak_mb = 0.0
        self.workers_peak_mb = 0.0
        self.total_peak_mb = 0.0
        self.workers_seen = 0
        self.loads: list[float] = []
        self.health_s: list[float] = []
        self.page_s: list[float] = []
        self.queue_peak = 0
        self.states: dict[str, int] = {}
        #: the ``--user-data-dir=`` arguments of the probe's browser's processes
        self.probe_dirs: set[str] = set()
        self.proc_stat: list[tuple[float, list[int]]] = []
        self.opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))

    def statuses(self) -> dict[Path, dict[str, Any]]:
        out = {}
        for path in self.data_dir.glob("sessions/*/runs/*/status.json"):
            try:
                out[path.parent] = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
        return out

    def _get(self, path: str) -> float | None:
        t0 = time.perf_counter()
        try:
            with self.opener.open(self.url + path, timeout=10) as resp:
                resp.read()
        except OSError:
            return None
        return time.perf_counter() - t0

    def run(self) -> None:
        import psutil

        while not self.stop.is_set():
            try:
                server = self.proc.memory_info().rss / 2**20
                kids = _processes([(pid, "children") for pid in self.worker_roots]) \
                    if self.worker_roots is not None else self.proc.children(recursive=True)
                workers = 0.0
                for kid in kids:
                    try:
                        workers += kid.memory_info().rss / 2**20
                    except psutil.Error:
                        continue
                self.server_peak_mb = max(self.server_peak_mb, server)
                self.workers_peak_mb = max(self.workers_peak_mb, workers)
                self.total_peak_mb = max(self.total_peak_mb, server + workers)
                self.workers_seen = max(self.workers_seen, len(kids))
            except psutil.Error:
                pass
            self._renice_browsers()
            self.loads.append(os.getloadavg()[0])
            self.proc_stat.append((time.time(), _proc_stat()))
            states: dict[str, int] = {}
            for st in self.statuses().values():
                states[st.get("status", "?")] = states.get(st.get("status", "?"), 0) + 1
            self.states = states
            self.queue_peak = max(self.queue_peak, states.get("queued", 0))
            if states.get("queued", 0) > 0:
                for path, store in (("/_stcore/health", self.health_s), ("/", self.page_s)):
                    took = self._get(path)
                    if took is not None:
                        store.append(took)
            self.stop.wait(self.every)

    def _renice_browsers(self) -> None:
        """Chromium, run as root, raises some of its processes' priority itself (its GPU
        process to -8): every chromium process of this bench is set to its browser's nice
        value again (:data:`PROBE_NICE` for the probe's, :data:`BROWSER_NICE` else)."""
        for kid, cmd in chromium_processes():
            want = PROBE_NICE if any(d in cmd for d in self.probe_dirs) else BROWSER_NICE
            try:
                if kid.nice() != want:
                    kid.nice(want)
            except Exception:  # noqa: BLE001 - psutil.Error, or no right to raise a priority
                continue

    def machine_cpu_s(self, t0: float, t1: float) -> dict[str, float] | None:
        """The machine's CPU seconds by kind (/proc/stat) between the samples nearest to
        ``t0`` and ``t1``: where the cores' time went, the idle and stolen time included."""
        inside = [row for row in self.proc_stat if t0 <= row[0] <= t1]
        if len(inside) < 2 or not inside[0][1]:
            return None
        tick = os.sysconf("SC_CLK_TCK")
        names = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
        first, last = inside[0][1], inside[-1][1]
        out = {n: (b - a) / tick for n, a, b in zip(names, first, last, strict=False)}
        out["wall_s"] = inside[-1][0] - inside[0][0]
        return {k: round(v, 1) for k, v in out.items()}

    def vm_hwm_mb(self) -> float | None:
        try:
            for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
        except OSError:
            return None
        return None


def _proc_stat() -> list[int]:
    """The machine's cumulative CPU ticks by kind (/proc/stat's first line), or []."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            return [int(v) for v in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return []


def chromium_processes() -> list[tuple[Any, str]]:
    """This bench's chromium processes with their command lines."""
    import psutil

    out = []
    for kid in psutil.Process().children(recursive=True):
        try:
            cmd = " ".join(kid.cmdline())
        except psutil.Error:
            continue
        if "chromium" in cmd:
            out.append((kid, cmd))
    return out


def _user_data_dirs() -> set[str]:
    """The ``--user-data-dir=`` arguments of this bench's chromium processes."""
    return {part for _, cmd in chromium_processes() for part in cmd.split()
            if part.startswith("--user-data-dir=")}


async def _submit(browser: Any, url: str, gate: asyncio.Semaphore, i: int) -> dict[str, Any]:
    """Open a session, press Run, wait until the page says the run is queued or running."""
    async with gate:
        context = await browser.new_context(viewport={"width": 1400, "height": 1600})
        try:
            page = await context.new_page()
            await page.goto(url)
            await page.get_by_role("tab", name="4 · Control & run").click(timeout=120_000)
            run = page.get_by_role("button", name="▶ Run")
            await run.wait_for(timeout=120_000)
            t_click = time.time()
            await run.click(timeout=120_000)
            said = page.get_by_text("is queued", exact=False).or_(
                page.get_by_text("is running", exact=False))
            await said.first.wait_for(timeout=120_000)
            t_said = time.time()
            sid = page.url.split("session=")[1][:32]
            return {"i": i, "sid": sid, "t_click": t_click, "submit_s": t_said - t_click}
        finally:
            await context.close()


async def _show_results(browser: Any, url: str, gate: asyncio.Semaphore, sid: str) -> float:
    """Open the session again and wait until the Results tab draws the KPI tables and a chart;
    returns the time then."""
    async with gate:
        context = await browser.new_context(viewport={"width": 1400, "height": 1600})
        try:
            page = await context.new_page()
            await page.goto(f"{url}/?session={sid}")
            await page.get_by_role("tab", name="Results").click(timeout=120_000)
            panel = page.get_by_role("tabpanel", name="Results")
            # the league table, then the run's KPI table (its first tab)
            await panel.locator("[data-testid='stTable']").nth(1).wait_for(timeout=120_000)
            chart = panel.locator("[data-testid='stPlotlyChart'] .main-svg").first
            await chart.wait_for(timeout=120_000)
            return time.time()
        finally:
            await context.close()


async def _probe(browser: Any, url: str, monitor: Monitor, done: asyncio.Event,
                 out: list[float]) -> None:
    """A session that runs nothing: while runs are queued, change the house length and time
    until the derived floor area is redrawn."""
    context = await browser.new_context(viewport={"width": 1400, "height": 1600})
    try:
        page = await context.new_page()
        await page.goto(url)
        await page.get_by_role("tab", name="1 · Structure").wait_for(timeout=120_000)
        length = 25
        while not done.is_set():
            if monitor.states.get("queued", 0) > 0:
                length = 26 if length == 25 else 25
                box = page.get_by_label("Length [m]", exact=True)
                t0 = time.perf_counter()
                await box.fill(str(length))
                await box.press("Enter")
                await page.get_by_text(f"{length * 10:.2f}", exact=True).first.wait_for(
                    timeout=120_000)
                out.append(time.perf_counter() - t0)
            await asyncio.sleep(5)
    finally:
        await context.close()


async def _light(url: str, i: int, opened: list[int], start: asyncio.Event) -> dict[str, Any]:
    """A light session: open the page, press Run once all sessions are open, stay open until
    the page shows the run finished (its results are drawn by the same page run)."""
    session = LightSession(url)
    try:
        await session.open()
        opened.append(i)
        await start.wait()
        t_click = time.time()
        await session.click("▶ Run")
        t_answered = time.time()  # the click's page run has finished
        while not (session.shows("is queued") or session.shows("is running")
                   or session.shows("finished in") or session.shows("failed")):
            await asyncio.sleep(0.1)
        t_said = time.time()
        sid = session.query.split("session=")[1][:32]
        t_results = await session.wait_for_text("finished in", timeout=24 * 3600.0)
        return {"i": i, "sid": sid, "t_click": t_click, "submit_s": t_said - t_click,
                "answered_s": t_answered - t_click,
                "t_results": t_results, "full_runs": session.full_runs,
                "fragment_runs": session.fragment_runs}
    finally:
        await session.close()


def _processes(roots: list[tuple[int, str]]) -> list[Any]:
    """The live processes of ``(pid, which)`` pairs: ``which`` is "self" (the process) or
    "children" (its descendants)."""
    import psutil

    out = []
    for pid, which in roots:
        try:
            proc = psutil.Process(pid)
            out += [proc] if which == "self" else proc.children(recursive=True)
        except psutil.Error:
            continue
    return out


def _cpu(groups: dict[str, list[tuple[int, str]]]) -> dict[str, float]:
    """CPU seconds (user + system) of each group of processes (see :func:`_processes`)."""
    import psutil

    out: dict[str, float] = {}
    for group, roots in groups.items():
        total = 0.0
        for proc in _processes(roots):
            try:
                t = proc.cpu_times()
            except psutil.Error:
                continue
            total += t.user + t.system
        out[group] = total
    return out


async def _light_probe(url: str, monitor: Monitor, done: asyncio.Event,
                       out: list[float]) -> None:
    """The probe's interaction as the server answers it: a light session changes the house
    length while runs are queued and times until the page run that redraws it has come back
    (no browser's drawing in it)."""
    session = LightSession(url)
    try:
        await session.open()
        length = 25.0
        while not done.is_set():
            if monitor.states.get("queued", 0) > 0:
                length = 26.0 if length == 25.0 else 25.0
                t0 = time.perf_counter()
                await session.set_number("Length [m]", length)
                out.append(time.perf_counter() - t0)
            await asyncio.sleep(5)
    finally:
        await session.close()


async def drive(url: str, sessions: int, browsers: int, monitor: Monitor,
                deadline: float) -> dict[str, Any]:
    from playwright.async_api import async_playwright

    async with async_playwright() as pw:
        # the probe's browser first, on its own (its processes at PROBE_NICE), then the
        # sessions' browser
        before = _user_data_dirs()
        probe_browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                                 args=CHROMIUM_ARGS)
        monitor.probe_dirs = _user_data_dirs() - before
        browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                           args=CHROMIUM_ARGS)
        gate = asyncio.Semaphore(max(1, browsers))
        done = asyncio.Event()
        interactions: list[float] = []
        served: list[float] = []
        probe = asyncio.create_task(_probe(probe_browser, url, monitor, done, interactions))
        light_probe = asyncio.create_task(_light_probe(url, monitor, done, served))
        start, opened = asyncio.Event(), []
        lights = [asyncio.create_task(_light(url, i, opened, start))
                  for i in range(browsers, sessions)]
        # the light sessions open first, then every session presses Run
        while (len(opened) + sum(t.done() for t in lights) < len(lights)
               and time.time() < deadline):
            await asyncio.sleep(0.2)
        start.set()
        subs = await asyncio.gather(*(_submit(browser, url, gate, i) for i in range(browsers)),
                                    return_exceptions=True)
        ok = [s for s in subs if isinstance(s, dict)]
        submit_errors = [f"{type(s).__name__}: {s}" for s in subs if not isinstance(s, dict)]
        by_sid = {s["sid"]: s for s in ok}
        shown: dict[str, asyncio.Task[float]] = {}
        failed: dict[str, str] = {}
        finished_at: dict[str, float] = {}
        while time.time() < deadline:
            for folder, st in monitor.statuses().items():
                sid = folder.parent.parent.name
                if sid not in by_sid or sid in shown or sid in failed:
                    continue
                if st.get("status") == "done":
                    finished_at[sid] = float(st.get("finished") or time.time())
                    shown[sid] = asyncio.create_task(_show_results(browser, url, gate, sid))
                elif st.get("status") in ("failed", "cancelled"):
                    failed[sid] = str(st.get("error"))
            if len(shown) + len(failed) >= len(by_sid) and all(t.done() for t in shown.values()):
                break
            await asyncio.sleep(1.0)
        try:
            light_out = await asyncio.wait_for(
                asyncio.gather(*lights, return_exceptions=True), max(1.0, deadline - time.time()))
        except TimeoutError:
            light_out = [t.result() if t.done() and t.exception() is None
                         else (t.exception() if t.done() else TimeoutError("not finished"))
                         for t in lights]
        done.set()
        await asyncio.gather(probe, light_probe, return_exceptions=True)
        results: dict[str, float] = {}
        for sid, task in shown.items():
            if task.done() and task.exception() is None:
                results[sid] = task.result()
            elif task.done():
                failed[sid] = f"results not drawn: {task.exception()}"
            else:
                task.cancel()
        await browser.close()
        await probe_browser.close()
    light_ok = [r for r in light_out if isinstance(r, dict)]
    light_errors = [f"{type(r).__name__}: {r}" for r in light_out if not isinstance(r, dict)]
    clicks = [s["t_click"] for s in ok] + [r["t_click"] for r in light_ok]
    drawn = list(results.values()) + [r["t_results"] for r in light_ok]
    return {
        "submitted": len(ok) + len(light_ok), "submit_errors": submit_errors + light_errors,
        "submit_s": [s["submit_s"] for s in ok] + [r["submit_s"] for r in light_ok],
        "click_to_results_s": [results[sid] - by_sid[sid]["t_click"] for sid in results]
        + [r["t_results"] - r["t_click"] for r in light_ok],
        "click_to_finished_s": [finished_at[sid] - by_sid[sid]["t_click"] for sid in finished_at],
        "completed": len(results) + len(light_ok), "failed": failed,
        "all_done_s": (max(drawn) - min(clicks)) if drawn and clicks else None,
        "first_click": min(clicks, default=None), "last_drawn": max(drawn, default=None),
        "interaction_s": interactions, "served_interaction_s": served,
        "light_sessions": {"n": len(light_ok), "page_runs": sum(r["full_runs"] for r in light_ok),
                           "fragment_runs": sum(r["fragment_runs"] for r in light_ok)},
        "per_session": per_session(ok, light_ok, results, finished_at, min(clicks, default=0.0)),
    }


def per_session(browser_subs: list[dict[str, Any]], light: list[dict[str, Any]],
                results: Mapping[str, float], finished_at: Mapping[str, float],
                first_click: float) -> list[dict[str, Any]]:
    """Each submitted session's times: its click after the first one, click to "is queued",
    to the click's page run finished (light sessions: a later "is queued" is then the
    client's, or a fragment's, not the click's), to its run done on disk (browser sessions)
    and to its results shown [s], in click order (which sessions waited, where the summaries
    only say how long)."""
    def since(t: float | None, t0: float) -> float | None:
        return None if t is None else round(t - t0, 2)

    rows = [{"kind": "browser", "i": s["i"], "click_s": since(s["t_click"], first_click),
             "submit_s": round(s["submit_s"], 2), "answered_s": None,
             "finished_s": since(finished_at.get(s["sid"]), s["t_click"]),
             "results_s": since(results.get(s["sid"]), s["t_click"])} for s in browser_subs]
    rows += [{"kind": "light", "i": r["i"], "click_s": since(r["t_click"], first_click),
              "submit_s": round(r["submit_s"], 2),
              "answered_s": round(r["answered_s"], 2),
              "finished_s": None,
              "results_s": since(r["t_results"], r["t_click"])} for r in light]
    return sorted(rows, key=lambda r: (r["click_s"], r["i"]))


def _wall_times(data_dir: Path) -> list[float]:
    out = []
    for path in data_dir.glob("sessions/*/runs/*/app_run.json"):
        try:
            out.append(float(json.loads(path.read_text())["wall_s"]))
        except (OSError, ValueError, KeyError):
            continue
    return out


def _run_records(folder: Path) -> list[dict[str, Any]]:
    """The app runs the worker preload timed (``benchmarks/app_load_worker.py``), in the
    order they started."""
    out = []
    for path in folder.glob("*.json"):
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if str(rec.get("key", "")).startswith(RUN_KEY_PREFIX):
            out.append(rec)
    return sorted(out, key=lambda r: float(r["t_start"]))


def project(runs: list[dict[str, Any]], cores: int, first_click: float | None,
            last_drawn: float | None) -> dict[str, Any] | None:
    """The all-done time of the same load on a host with ``cores`` cores, one worker each
    (:data:`PROJECTION_HOW`): ``runs`` (records with ``t_start``, ``t_end`` [s since the
    epoch] and ``cpu_s`` [s]) list-scheduled in their order on ``cores`` workers, plus the
    measured lead (first click to first start) and tail (last end to last results drawn)."""
    if not runs or cores < 1:
        return None
    ordered = sorted(runs, key=lambda r: float(r["t_start"]))
    cpu = [float(r["cpu_s"]) for r in ordered]
    free = [0.0] * cores
    for c in cpu:  # each run to the worker free first; free stays a heap
        heapq.heappush(free, heapq.heappop(free) + c)
    makespan = max(free)
    lead = max(0.0, float(ordered[0]["t_start"]) - first_click) if first_click else 0.0
    end = max(float(r["t_end"]) for r in ordered)
    tail = max(0.0, last_drawn - end) if last_drawn else 0.0
    waves = math.ceil(len(cpu) / cores)
    return {"cores": cores, "runs": len(cpu), "waves": waves,
            "run_cpu_median_s": statistics.median(cpu), "runs_makespan_s": makespan,
            "lead_s": lead, "tail_s": tail, "all_done_s": lead + makespan + tail,
            "waves_x_median_s": waves * statistics.median(cpu), "how": PROJECTION_HOW}


def cluster_commands(port: int, workers: int, scratch: Path,
                     python: str = sys.executable) -> tuple[str, list[str], list[list[str]]]:
    """The scheduler's address, the ``dask scheduler`` command on 127.0.0.1:``port`` and
    ``workers`` ``dask worker`` commands (one thread each, a scratch folder each under
    ``scratch``, the run clock preloaded), of ``python``'s environment."""
    dask = [python, "-m", "dask"]
    scheduler = [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                 "--no-dashboard"]
    address = f"tcp://127.0.0.1:{port}"
    worker_cmds = [[*dask, "worker", address, "--nthreads", "1", "--name", f"bench-worker-{i}",
                    "--host", "127.0.0.1", "--no-dashboard",
                    "--local-directory", str(scratch / f"worker-{i}"),
                    "--preload", str(WORKER_PRELOAD)] for i in range(workers)]
    return address, scheduler, worker_cmds


def this_checkout_src() -> Path:
    """The folder this process imports ghmpc from (the checkout's ``src``)."""
    import ghmpc

    return Path(ghmpc.__file__).resolve().parents[1]


def cluster_env(base: Mapping[str, str], runs_dir: Path) -> dict[str, str]:
    """The scheduler's and workers' environment: ``base`` with this checkout's ``src`` first
    on ``PYTHONPATH``, the workers' dask settings of the app's local cluster, no retry of a
    run whose worker died (as the local pool), and the run clock's folder."""
    src = str(this_checkout_src())
    rest = [p for p in base.get("PYTHONPATH", "").split(os.pathsep) if p and p != src]
    return {**base, "PYTHONPATH": os.pathsep.join([src, *rest]),
            "DASK_CONFIG": str(WORKER_DASK_CONFIG),
            "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0", RUNS_DIR_ENV: str(runs_dir)}


def _at_least_nice(nice: int) -> None:
    """In a child before it runs its program: a nice value of at least ``nice``."""
    current = os.getpriority(os.PRIO_PROCESS, 0)
    if current < nice:
        os.setpriority(os.PRIO_PROCESS, 0, nice)


def check_workers(found: Mapping[str, Mapping[str, Any]], expected_ghmpc: Path,
                  expected_cache: Path, nice: int) -> list[str]:
    """What is wrong with the workers' answers to :func:`app_load_worker.probe` (empty:
    nothing)."""
    problems = []
    for address, f in sorted(found.items()):
        if Path(f["ghmpc"]) != expected_ghmpc:
            problems.append(f"{address} imports ghmpc from {f['ghmpc']}, not {expected_ghmpc}")
        if Path(f["cache_dir"]) != expected_cache:
            problems.append(f"{address} looks for the compile cache in {f['cache_dir']}, "
                            f"not {expected_cache}")
        if int(f["nice"]) < nice:
            problems.append(f"{address} runs at nice {f['nice']}, not {nice}")
        if not f["run_clock"]:
            problems.append(f"{address} has no run clock (the preload {WORKER_PRELOAD})")
    return problems


@dataclass
class Cluster:
    address: str
    scheduler_pid: int
    worker_pids: list[int]
    commands: list[list[str]]
    workers: dict[str, dict[str, Any]]


def _spawn(cmd: list[str], env: Mapping[str, str], log: IO[bytes],
           nice: int) -> subprocess.Popen[bytes]:
    # a process group of its own: a Ctrl-C in the terminal reaches the bench alone, which
    # stops the group (the worker process a nanny starts is in its group)
    return subprocess.Popen(cmd, env=dict(env), stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=lambda: _at_least_nice(nice))


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


def _stop(procs: list[subprocess.Popen[bytes]], timeout: float = 20.0,
          grace: float = 5.0) -> None:
    """SIGTERM each process (dask closes a nanny's worker process with it), wait up to
    ``timeout`` seconds together, then SIGKILL what is left of each one's process group
    (each was started in a group of its own, :func:`_spawn`)."""
    for proc in procs:
        if proc.poll() is None:
            proc.terminate()
    deadline = time.monotonic() + timeout
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(grace)
        # the group's other members (a nanny's worker process): a grace, then SIGKILL, then
        # another grace (a zombie that nobody reaps would stay in the group: give up then)
        for last in (False, True):
            until = time.monotonic() + grace
            while _group_alive(proc.pid) and time.monotonic() < until:
                time.sleep(0.1)
            if not _group_alive(proc.pid) or last:
                break
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)


@contextlib.contextmanager
def dask_cluster(workers: int, home: Path, env: Mapping[str, str], cache: Path,
                 nice: int = CLUSTER_NICE, timeout: float = 180.0) -> Iterator[Cluster]:
    """A ``dask scheduler`` and ``workers`` ``dask worker`` processes on 127.0.0.1 (output to
    ``home/dask.log``), each checked (:func:`check_workers`) once up; all stopped on exit."""
    from distributed import Client

    address, scheduler_cmd, worker_cmds = cluster_commands(free_port(), workers, home / "dask")
    procs: list[subprocess.Popen[bytes]] = []
    with (home / "dask.log").open("wb") as log:
        try:
            procs.append(_spawn(scheduler_cmd, env, log, nice))
            procs += [_spawn(cmd, env, log, nice) for cmd in worker_cmds]
            with Client(address, timeout=f"{timeout}s") as client:
                client.wait_for_workers(workers, timeout=timeout)
                found = client.run(probe)
            problems = check_workers(found, this_checkout_src() / "ghmpc" / "__init__.py",
                                     cache / "codegen", nice)
            if problems:
                raise RuntimeError("the bench's dask workers are not as the app needs them: "
                                   + "; ".join(problems))
            yield Cluster(address, procs[0].pid, [p.pid for p in procs[1:]],
                          [scheduler_cmd, *worker_cmds], found)
        finally:
            _stop(procs[1:] + procs[:1])  # the workers first, then their scheduler


def _terminate_as_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def bench(sessions: int, workers: int, browsers: int, max_minutes: float,
          cold_cache: bool = False, scheduler_workers: int = 0,
          project_cores: int = PROJECT_CORES) -> dict[str, Any]:
    """The load of ``sessions`` on one server, whose runs go to its own ``workers`` or, with
    ``scheduler_workers``, to a dask scheduler with that many workers in other processes."""
    with tempfile.TemporaryDirectory(prefix="ghmpc-bench-load-") as home, \
            contextlib.ExitStack() as stack:
        data_dir = Path(home) / "app-data"
        runs_dir = Path(home) / "run-clock"
        runs_dir.mkdir()
        env = {**os.environ, "HOME": home, "GHMPC_APP_DIR": str(data_dir),
               "GHMPC_APP_POOL": "dask", "GHMPC_APP_WORKERS": str(workers),
               "GHMPC_APP_MAX_JOBS": "2", "STREAMLIT_BROWSER_GATHER_USAGE_STATS": "false"}
        # a server compiles the NMPC's derivatives once in its life (docs/control.md): the
        # user's compile cache unless --cold-cache
        cache = Path(home) / "cache" if cold_cache else Path(
            os.environ.get("GHMPC_CACHE_DIR") or Path.home() / ".cache" / "ghmpc")
        env["GHMPC_CACHE_DIR"] = str(cache)
        cluster: Cluster | None = None
        if scheduler_workers:
            cluster = stack.enter_context(dask_cluster(
                scheduler_workers, Path(home), cluster_env(env, runs_dir), cache))
            env = {**env, "GHMPC_APP_SCHEDULER": cluster.address,
                   "GHMPC_APP_WORKERS": str(scheduler_workers)}
        else:  # the server's local cluster's workers time their runs too
            env = {**env, RUNS_DIR_ENV: str(runs_dir),
                   "DASK_DISTRIBUTED__WORKER__PRELOAD": json.dumps([str(WORKER_PRELOAD)])}
        log = stack.enter_context((Path(home) / "app.log").open("wb"))
        app = stack.enter_context(serve_app(env, home, log))
        url, proc = app.url, app.proc
        monitor = Monitor(url, proc.pid, data_dir,
                          worker_roots=cluster.worker_pids if cluster else None)
        monitor.start()
        load_before = os.getloadavg()
        # the clients below the server: this process (the light sessions) and the
        # browsers it starts from now on
        os.nice(BROWSER_NICE - os.nice(0))
        groups: dict[str, list[tuple[int, str]]] = {"server": [(proc.pid, "self")]}
        if cluster is None:
            groups["workers"] = [(proc.pid, "children")]
        else:  # the worker processes; their nannies (the `dask worker` processes) apart
            groups["workers"] = [(pid, "children") for pid in cluster.worker_pids]
            groups["nannies"] = [(pid, "self") for pid in cluster.worker_pids]
            groups["scheduler"] = [(cluster.scheduler_pid, "self")]
        cpu0, own0 = _cpu(groups), os.times()
        t0 = time.time()
        out = asyncio.run(drive(url, sessions, browsers, monitor, t0 + max_minutes * 60))
        t1 = time.time()
        cpu1, own1 = _cpu(groups), os.times()  # the server and the cluster are not reaped
        # yet: only the browsers' processes are in this process's children's times
        monitor.stop.set()
        monitor.join(10)
        walls = _wall_times(data_dir)
        runs = _run_records(runs_dir)
        hwm = monitor.vm_hwm_mb()
        stack.close()  # the server, then the cluster: its log is complete
        tail = (Path(home) / "app.log").read_text(errors="replace")[-3000:]
        if cluster is not None and (out["failed"] or out["submit_errors"]):
            tail += "\n--- dask.log ---\n" + (Path(home) / "dask.log").read_text(
                errors="replace")[-3000:]
    interactions = out["interaction_s"]
    health = monitor.health_s
    cpu_s = {**{group: cpu1[group] - cpu0[group] for group in groups},
             "light_clients_and_bench": (own1.user + own1.system) - (own0.user + own0.system),
             "browsers": (own1.children_user + own1.children_system)
             - (own0.children_user + own0.children_system)}
    result = {
        "method": "one `ghmpc app` server on 127.0.0.1; all but --browsers sessions are light "
                  "sessions (Streamlit's WebSocket protocol, benchmarks/light_client.py: the "
                  "page's script runs, the click and the fragment polls as a page makes them), "
                  "each open from its click until the page shows its results; the browser "
                  "sessions (Playwright on /usr/bin/chromium) press Run, close the tab and open "
                  "the session's address again when the run is done on disk; a chromium probe "
                  "session in a browser of its own times a page interaction while runs are queued; "
                  "HTTP GETs time /_stcore/health and / meanwhile; nice values in `nice`",
        "scenario": {"controller": "nempc", "days": 1.0, "dt_s": 120.0, "horizon": 30,
                     "steps": 720, "weather": "offline default",
                     "jit": "the app's default: compiled when a C compiler exists"},
        "sessions": sessions, "workers": scheduler_workers or workers,
        "pool": "a dask scheduler and `dask worker` processes started by the bench "
                "(GHMPC_APP_SCHEDULER)" if cluster else "the server's local cluster",
        "browser_sessions": browsers,
        "light_sessions": out["light_sessions"],
        # from the first session opened to the last results drawn
        "cpu_s": {k: round(v, 2) for k, v in cpu_s.items()},
        # the machine's cores over the same span (/proc/stat): what the groups above do not
        # name went to other processes, idle or stolen time
        "machine_cpu_s": monitor.machine_cpu_s(t0, t1),
        "nice": {"server": 0, "runs": CLUSTER_NICE, "light_clients_and_bench": BROWSER_NICE,
                 "session_browser": BROWSER_NICE,
                 "probe_browser": PROBE_NICE if monitor.probe_dirs else BROWSER_NICE},
        # each run's own figures in its worker (benchmarks/app_load_worker.py)
        "run_cpu_s": _summary([float(r["cpu_s"]) for r in runs]),
        "run_cpu_total_s": round(sum(float(r["cpu_s"]) for r in runs), 2),
        "run_wall_in_worker_s": _summary([float(r["t_end"]) - float(r["t_start"])
                                          for r in runs]),
        "runs_in_workers": [{"worker": r["worker"], "cpu_s": round(float(r["cpu_s"]), 2),
                             "wall_s": round(float(r["t_end"]) - float(r["t_start"]), 2),
                             "state": r["state"]} for r in runs],
        "projection": project(runs, project_cores, out["first_click"], out["last_drawn"]),
        "compile_cache": "cold (compiled during the runs)" if cold_cache else "warm",
        "submitted": out["submitted"], "completed": out["completed"],
        "failed": len(out["failed"]), "failures": out["failed"],
        "not_finished": sessions - out["completed"] - len(out["failed"]),
        "submit_errors": out["submit_errors"],
        "click_to_results_s": _summary(out["click_to_results_s"]),
        "click_to_finished_on_disk_s": _summary(out["click_to_finished_s"]),
        "click_to_queued_s": _summary(out["submit_s"]),
        "per_session": out["per_session"],
        "run_wall_s": _summary(walls),
        "all_done_s": out["all_done_s"],
        # the chromium probe's interaction (the browser's drawing on this machine included),
        # and the light probe's: the server's answer alone
        "while_queued": {"page_interaction_s": _summary(interactions),
                         "served_interaction_s": _summary(out["served_interaction_s"]),
                         "health_s": _summary(health), "page_get_s": _summary(monitor.page_s),
                         "queue_peak": monitor.queue_peak},
        "memory_mb": {"server_peak_rss": monitor.server_peak_mb, "server_vm_hwm": hwm,
                      "workers_peak_rss_sum": monitor.workers_peak_mb,
                      "server_and_workers_peak": monitor.total_peak_mb,
                      "child_processes_seen": monitor.workers_seen},
        "load_average_1min": {"before": load_before[0], "max": max(monitor.loads, default=None),
                              "mean": statistics.fmean(monitor.loads) if monitor.loads else None},
        "target": TARGET,
        "server_log_tail": tail if out["failed"] or out["submit_errors"] else "",
    }
    if cluster is not None:
        result["scheduler"] = {
            "workers": scheduler_workers, "threads_per_worker": 1, "nice": CLUSTER_NICE,
            "commands": [" ".join(cmd) for cmd in cluster.commands],
            "environment": "this checkout's src first on PYTHONPATH, DASK_CONFIG="
                           "examples/dask-workers.yaml, DASK_DISTRIBUTED__SCHEDULER__"
                           "ALLOWED_FAILURES=0, the server's GHMPC_CACHE_DIR",
            "checked": {"ghmpc": sorted({w["ghmpc"] for w in cluster.workers.values()}),
                        "cache_dir": sorted({w["cache_dir"] for w in cluster.workers.values()}),
                        "cache_files": sorted({w["cache_files"]
                                               for w in cluster.workers.values()}),
                        "nice": sorted({w["nice"] for w in cluster.workers.values()})}}
    slowest = _pct(interactions, 0.95)  # the target: the page interaction's p95 while queued
    result["meets_target"] = bool(
        sessions >= TARGET["sessions"] and out["completed"] == sessions and not out["failed"]
        and slowest is not None and slowest <= TARGET["interaction_s"]
        and out["all_done_s"] is not None and out["all_done_s"] <= TARGET["all_done_s"])
    return result


SCHEDULER_WHAT = (
    "benchmarks/bench_app_load.py --scheduler-workers N: the load of app_load.json with the "
    "server's runs on a dask scheduler and N `dask worker` processes (one thread each, nice "
    "10) that the bench starts on this machine; one entry a worker count, under `runs`. On "
    "this machine the workers share its cores: `run_cpu_s` (each run's CPU seconds in its "
    "worker) and `projection` (the all-done time on a host of `projection.cores` cores) say "
    "what more cores give")


def with_entry(old: Mapping[str, Any] | None, workers: int,
               result: dict[str, Any]) -> dict[str, Any]:
    """The scheduler results file with ``result`` as the entry of ``workers`` workers (the
    other counts' entries of ``old`` kept), the entries by worker count, the latest entry's
    machine at the top."""
    runs = {**((old or {}).get("runs") or {}), str(workers): result}
    return {"what": SCHEDULER_WHAT, "projection_how": PROJECTION_HOW,
            "machine": result.get("machine"),
            "runs": {k: runs[k] for k in sorted(runs, key=int)}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=30)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="GHMPC_APP_WORKERS of the server (default: the cores)")
    parser.add_argument("--browsers", type=int, default=3,
                        help="sessions in chromium (the others are light sessions)")
    parser.add_argument("--max-minutes", type=float, default=40.0,
                        help="stop waiting for runs after this long")
    parser.add_argument("--cold-cache", action="store_true",
                        help="compile the NMPC's derivatives afresh (a new server's first run)")
    parser.add_argument("--scheduler-workers", type=int, default=0, metavar="N",
                        help="run on a dask scheduler with N `dask worker` processes that the "
                             "bench starts (GHMPC_APP_SCHEDULER; --workers is then unused)")
    parser.add_argument("--project-cores", type=int, default=PROJECT_CORES,
                        help="cores of the host the all-done time is projected for")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"results file (default: {OUT.relative_to(HERE.parent)}, with "
                             f"--scheduler-workers {SCHEDULER_OUT.relative_to(HERE.parent)})")
    args = parser.parse_args()
    if args.sessions < 1 or args.workers < 1 or not 0 <= args.browsers <= args.sessions:
        parser.error("--sessions and --workers must be at least 1, --browsers 0 to --sessions")
    if args.scheduler_workers < 0 or args.project_cores < 1:
        parser.error("--scheduler-workers must be at least 0, --project-cores at least 1")
    # a SIGTERM (a service manager, `kill`) stops the bench as a Ctrl-C does: the server,
    # the cluster and the browsers are stopped on the way out
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    result = bench(args.sessions, args.workers, args.browsers, args.max_minutes,
                   args.cold_cache, args.scheduler_workers, args.project_cores)
    import playwright
    import streamlit

    result["machine"] = {**machine_info(), "streamlit": streamlit.__version__,
                         "playwright": getattr(playwright, "__version__", "?"),
                         "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    out = args.out or (SCHEDULER_OUT if args.scheduler_workers else OUT)
    if args.scheduler_workers:
        old = json.loads(out.read_text()) if out.is_file() else None
        written = with_entry(old, args.scheduler_workers, result)
    else:
        written = result
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(written, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "server_log_tail"}, indent=2))


if __name__ == "__main__":
    main()
