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
browsers run at nice 10, below the server (whose runs are niced by the app itself).

While runs wait in the queue, a probe session in chromium that runs nothing measures a page
interaction (the house length changed; the derived floor area redrawn), and HTTP GETs time
Streamlit's health endpoint (``/_stcore/health``) and the page. The CPU seconds of the server
process, of its worker processes and of the clients (the bench process with the light
sessions, the browsers) are recorded apart. The server's peak memory is its own peak RSS
(VmHWM) and the peak RSS of its worker processes (psutil). Writes
``benchmarks/results/app_load.json``.

Run: .venv/bin/python benchmarks/bench_app_load.py [--sessions 30] [--workers 2] [--browsers 3]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

from light_client import LightSession
from machine import machine_info  # benchmarks/ is the script's folder

from ghmpc.app.server import CHROMIUM, CHROMIUM_ARGS, serve_app

OUT = Path(__file__).parent / "results" / "app_load.json"
#: The nice value of the bench's clients (this process, its browsers): below the server.
BROWSER_NICE = 10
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
    and probes the health endpoint and the page while runs are queued."""

    def __init__(self, url: str, pid: int, data_dir: Path, every: float = 1.0) -> None:
        super().__init__(daemon=True)
        import psutil

        self.proc = psutil.Process(pid)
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
                kids = self.proc.children(recursive=True)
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
        process to -8): every chromium process of this bench is set to nice 10 again."""
        import psutil

        for kid in psutil.Process().children(recursive=True):
            try:
                if "chromium" in " ".join(kid.cmdline()) and kid.nice() < BROWSER_NICE:
                    kid.nice(BROWSER_NICE)
            except (psutil.Error, OSError):
                continue

    def vm_hwm_mb(self) -> float | None:
        try:
            for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
        except OSError:
            return None
        return None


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
        while not (session.shows("is queued") or session.shows("is running")
                   or session.shows("finished in") or session.shows("failed")):
            await asyncio.sleep(0.1)
        t_said = time.time()
        sid = session.query.split("session=")[1][:32]
        t_results = await session.wait_for_text("finished in", timeout=24 * 3600.0)
        return {"i": i, "sid": sid, "t_click": t_click, "submit_s": t_said - t_click,
                "t_results": t_results, "full_runs": session.full_runs,
                "fragment_runs": session.fragment_runs}
    finally:
        await session.close()


def _cpu(pids: dict[str, list[int]]) -> dict[str, float]:
    """CPU seconds (user + system) of each group of processes, and their children."""
    import psutil

    out: dict[str, float] = {}
    for group, roots in pids.items():
        total = 0.0
        for pid in roots:
            try:
                proc = psutil.Process(pid)
                procs = [proc] if group != "workers" else proc.children(recursive=True)
                for p in procs:
                    t = p.cpu_times()
                    total += t.user + t.system
            except psutil.Error:
                continue
        out[group] = total
    return out


def _browser_cpu(since: float) -> float:
    import psutil

    total = 0.0
    for proc in psutil.process_iter(["cmdline", "cpu_times", "create_time"]):
        cmd = " ".join(proc.info["cmdline"] or [])
        if "chromium" in cmd and proc.info["cpu_times"] and (proc.info["create_time"] or 0) >= since:
            total += proc.info["cpu_times"].user + proc.info["cpu_times"].system
    return total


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
        browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                           args=CHROMIUM_ARGS)
        gate = asyncio.Semaphore(max(1, browsers))
        done = asyncio.Event()
        interactions: list[float] = []
        served: list[float] = []
        probe = asyncio.create_task(_probe(browser, url, monitor, done, interactions))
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
        "interaction_s": interactions, "served_interaction_s": served,
        "light_sessions": {"n": len(light_ok), "page_runs": sum(r["full_runs"] for r in light_ok),
                           "fragment_runs": sum(r["fragment_runs"] for r in light_ok)},
    }


def _wall_times(data_dir: Path) -> list[float]:
    out = []
    for path in data_dir.glob("sessions/*/runs/*/app_run.json"):
        try:
            out.append(float(json.loads(path.read_text())["wall_s"]))
        except (OSError, ValueError, KeyError):
            continue
    return out


def bench(sessions: int, workers: int, browsers: int, max_minutes: float,
          cold_cache: bool = False) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="ghmpc-bench-load-") as home:
        data_dir = Path(home) / "app-data"
        env = {**os.environ, "HOME": home, "GHMPC_APP_DIR": str(data_dir),
               "GHMPC_APP_POOL": "dask", "GHMPC_APP_WORKERS": str(workers),
               "GHMPC_APP_MAX_JOBS": "2", "STREAMLIT_BROWSER_GATHER_USAGE_STATS": "false"}
        # a server compiles the NMPC's derivatives once in its life (docs/control.md): the
        # user's compile cache unless --cold-cache
        cache = Path(home) / "cache" if cold_cache else Path(
            os.environ.get("GHMPC_CACHE_DIR") or Path.home() / ".cache" / "ghmpc")
        env["GHMPC_CACHE_DIR"] = str(cache)
        with (Path(home) / "app.log").open("wb") as log, serve_app(env, home, log) as app:
            url, proc = app.url, app.proc
            monitor = Monitor(url, proc.pid, data_dir)
            monitor.start()
            load_before = os.getloadavg()
            # the clients below the server: this process (the light sessions) and the
            # browsers it starts from now on
            os.nice(BROWSER_NICE - os.nice(0))
            groups = {"server": [proc.pid], "workers": [proc.pid]}
            cpu0, own0 = _cpu(groups), os.times()
            t0 = time.time()
            out = asyncio.run(drive(url, sessions, browsers, monitor, t0 + max_minutes * 60))
            cpu1, own1 = _cpu(groups), os.times()  # the server is not reaped yet: only the
            # browsers' processes are in this process's children's times
            monitor.stop.set()
            monitor.join(10)
            walls = _wall_times(data_dir)
            hwm = monitor.vm_hwm_mb()
        tail = (Path(home) / "app.log").read_text(errors="replace")[-3000:]
    interactions = out["interaction_s"]
    health = monitor.health_s
    cpu_s = {"server": cpu1["server"] - cpu0["server"],
             "workers": cpu1["workers"] - cpu0["workers"],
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
                  "session times a page interaction while runs are queued; HTTP GETs time "
                  "/_stcore/health and / meanwhile; clients at nice 10",
        "scenario": {"controller": "nempc", "days": 1.0, "dt_s": 120.0, "horizon": 30,
                     "steps": 720, "weather": "offline default",
                     "jit": "the app's default: compiled when a C compiler exists"},
        "sessions": sessions, "workers": workers, "browser_sessions": browsers,
        "light_sessions": out["light_sessions"],
        # from the first session opened to the last results drawn
        "cpu_s": {k: round(v, 2) for k, v in cpu_s.items()},
        "compile_cache": "cold (compiled during the runs)" if cold_cache else "warm",
        "submitted": out["submitted"], "completed": out["completed"],
        "failed": len(out["failed"]), "failures": out["failed"],
        "not_finished": sessions - out["completed"] - len(out["failed"]),
        "submit_errors": out["submit_errors"],
        "click_to_results_s": _summary(out["click_to_results_s"]),
        "click_to_finished_on_disk_s": _summary(out["click_to_finished_s"]),
        "click_to_queued_s": _summary(out["submit_s"]),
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
    slowest = _pct(interactions, 0.95)  # the target: the page interaction's p95 while queued
    result["meets_target"] = bool(
        sessions >= TARGET["sessions"] and out["completed"] == sessions and not out["failed"]
        and slowest is not None and slowest <= TARGET["interaction_s"]
        and out["all_done_s"] is not None and out["all_done_s"] <= TARGET["all_done_s"])
    return result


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
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    if args.sessions < 1 or args.workers < 1 or not 0 <= args.browsers <= args.sessions:
        parser.error("--sessions and --workers must be at least 1, --browsers 0 to --sessions")
    result = bench(args.sessions, args.workers, args.browsers, args.max_minutes,
                   args.cold_cache)
    import playwright
    import streamlit

    result["machine"] = {**machine_info(), "streamlit": streamlit.__version__,
                         "playwright": getattr(playwright, "__version__", "?"),
                         "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "server_log_tail"}, indent=2))


if __name__ == "__main__":
    main()
