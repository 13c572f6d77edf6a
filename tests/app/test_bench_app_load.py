"""benchmarks/bench_app_load.py's scheduler path (issue 34 item 4): the dask scheduler and
worker commands it starts, their environment, the check of the workers, the run clock, the
projection to a larger host, the results file's entries and their page; and that stopping
the cluster leaves no process of its groups. Nothing here starts dask or opens a socket."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import time
from pathlib import Path
from types import ModuleType

import pytest

pytest.importorskip("distributed")

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def _load(name: str) -> ModuleType:
    """A script of benchmarks/ as a module (its own imports resolved from that folder, as
    when it runs)."""
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up there
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCHMARKS))
    return module


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    return _load("bench_app_load")


def test_the_cluster_is_one_scheduler_and_one_single_threaded_worker_process_each(bench, tmp_path):
    address, scheduler, workers = bench.cluster_commands(8786, 4, tmp_path, python="/py")
    assert address == "tcp://127.0.0.1:8786"
    assert scheduler[:4] == ["/py", "-m", "dask", "scheduler"]
    assert scheduler[scheduler.index("--port") + 1] == "8786"
    assert len(workers) == 4
    for i, cmd in enumerate(workers):
        assert cmd[:5] == ["/py", "-m", "dask", "worker", address]
        assert cmd[cmd.index("--nthreads") + 1] == "1"
        assert "--nworkers" not in cmd  # one worker process (and its nanny) a command
        assert Path(cmd[cmd.index("--preload") + 1]) == bench.WORKER_PRELOAD
        assert cmd[cmd.index("--local-directory") + 1] == str(tmp_path / f"worker-{i}")
    assert len({cmd[cmd.index("--name") + 1] for cmd in workers}) == 4
    assert bench.WORKER_PRELOAD.is_file() and bench.WORKER_DASK_CONFIG.is_file()


def test_the_workers_import_this_checkout_with_the_app_clusters_settings(bench, tmp_path):
    src = bench.this_checkout_src()
    assert (src / "ghmpc" / "__init__.py").is_file()
    env = bench.cluster_env({"PYTHONPATH": os.pathsep.join(["/elsewhere", str(src)]),
                             "GHMPC_CACHE_DIR": "/cache"}, tmp_path)
    assert env["PYTHONPATH"].split(os.pathsep) == [str(src), "/elsewhere"]
    assert env["GHMPC_CACHE_DIR"] == "/cache"  # the server's compile cache, passed on
    assert env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] == "0"
    assert Path(env["DASK_CONFIG"]) == bench.WORKER_DASK_CONFIG
    assert env[bench.RUNS_DIR_ENV] == str(tmp_path)
    assert bench.cluster_env({}, tmp_path)["PYTHONPATH"] == str(src)


def test_a_worker_that_is_not_as_the_app_needs_is_named(bench):
    ghmpc, cache = Path("/co/src/ghmpc/__init__.py"), Path("/cache/codegen")
    good = {"ghmpc": str(ghmpc), "cache_dir": str(cache), "nice": 10, "run_clock": True}
    assert bench.check_workers({"tcp://a:1": good}, ghmpc, cache, 10) == []
    bad = {"ghmpc": "/site-packages/ghmpc/__init__.py", "cache_dir": "/root/.cache/x",
           "nice": 0, "run_clock": False}
    problems = bench.check_workers({"tcp://a:1": good, "tcp://b:2": bad}, ghmpc, cache, 10)
    assert len(problems) == 4 and all(p.startswith("tcp://b:2") for p in problems)
    assert "/site-packages/ghmpc" in problems[0] and "/root/.cache/x" in problems[1]


def test_the_run_clock_records_a_task_from_executing_to_its_end(tmp_path):
    worker = _load("app_load_worker")
    clock = worker.RunClock(tmp_path)
    clock.transition("ghmpc-app-001-a-1234", "ready", "executing")
    sum(i * i for i in range(10_000))  # some CPU
    clock.transition("ghmpc-app-001-a-1234", "executing", "memory")
    clock.transition("other", "executing", "memory")  # never seen executing: nothing
    (record,) = [json.loads(p.read_text()) for p in tmp_path.glob("*.json")]
    assert record["key"] == "ghmpc-app-001-a-1234" and record["state"] == "memory"
    assert record["t_end"] >= record["t_start"] and record["cpu_s"] >= 0
    assert record["pid"] == os.getpid()


def test_the_runs_records_are_the_apps_runs_in_the_order_they_started(bench, tmp_path):
    for i, (key, start) in enumerate([("ghmpc-app-b", 5.0), ("ghmpc-app-a", 1.0),
                                      ("warm-up", 0.0)]):
        (tmp_path / f"{i}.json").write_text(json.dumps(
            {"key": key, "t_start": start, "t_end": start + 1, "cpu_s": 1.0}))
    (tmp_path / "torn.json").write_text("{")
    assert [r["key"] for r in bench._run_records(tmp_path)] == ["ghmpc-app-a", "ghmpc-app-b"]


def _runs(cpu: list[float], t0: float = 100.0) -> list[dict]:
    return [{"t_start": t0 + i, "t_end": t0 + i + c, "cpu_s": c} for i, c in enumerate(cpu)]


def test_the_projection_list_schedules_the_runs_cpu_on_the_cores(bench):
    # 30 runs of 10 CPU-s on 16 cores: two waves; the lead and tail as measured
    runs = _runs([10.0] * 30)
    last_end = max(r["t_end"] for r in runs)
    p = bench.project(runs, 16, first_click=97.0, last_drawn=last_end + 4.0)
    assert p["waves"] == 2 and p["runs"] == 30
    assert p["runs_makespan_s"] == pytest.approx(20.0)
    assert p["lead_s"] == pytest.approx(3.0) and p["tail_s"] == pytest.approx(4.0)
    assert p["all_done_s"] == pytest.approx(27.0)
    assert p["waves_x_median_s"] == pytest.approx(20.0)
    # one long run among short ones: the list schedule, not waves x median
    p = bench.project(_runs([30.0, 5.0, 5.0, 5.0]), 2, None, None)
    assert p["runs_makespan_s"] == pytest.approx(30.0) and p["waves_x_median_s"] == 10.0
    assert p["lead_s"] == 0.0 and p["tail_s"] == 0.0
    assert bench.project([], 16, None, None) is None


def test_an_entry_replaces_its_worker_count_and_keeps_the_others(bench):
    first = bench.with_entry(None, 4, {"all_done_s": 40.0, "machine": {"date": "d1"}})
    both = bench.with_entry(first, 2, {"all_done_s": 80.0, "machine": {"date": "d2"}})
    assert list(both["runs"]) == ["2", "4"] and both["machine"] == {"date": "d2"}
    again = bench.with_entry(both, 4, {"all_done_s": 30.0, "machine": {"date": "d3"}})
    assert again["runs"]["4"]["all_done_s"] == 30.0 and again["runs"]["2"]["all_done_s"] == 80.0
    assert again["projection_how"] == bench.PROJECTION_HOW


def test_the_results_page_shows_the_worker_counts_side_by_side(bench, tmp_path):
    pages = _load("make_results_md")
    entry = {"sessions": 30, "completed": 30, "failed": 0, "all_done_s": 700.0,
             "run_cpu_s": {"n": 30, "median": 12.0, "p95": 13.0, "max": 14.0},
             "run_wall_in_worker_s": {"n": 30, "median": 24.0, "p95": 26.0, "max": 27.0},
             "cpu_s": {"server": 30.0, "workers": 370.0},
             "projection": {"cores": 16, "all_done_s": 60.0, "waves": 2},
             "machine": {"date": "2026-12-24T18:00:00Z"}}
    d = bench.with_entry(bench.with_entry(None, 2, entry), 4, {**entry, "all_done_s": 650.0})
    (tmp_path / "app_load_scheduler.json").write_text(json.dumps(d))
    text = pages.render(tmp_path)
    assert "runs on a dask scheduler (`results/app_load_scheduler.json`)" in text
    assert "| 2 | 30 | 30 / 0 | 700.0 | 12.0 | 24.0 | 370.0 | 60.0 |" in text
    assert "| 4 | 30 | 30 / 0 | 650.0 |" in text
    assert "| projected all done on 16 cores | 60.0 s (2 waves" in text
    assert "**4 workers: CPU seconds from the first session" in text
    assert "| run CPU in its worker | 30 | 12.0 | 13.0 | 14.0 |" in text


def test_stopping_the_cluster_leaves_no_process_of_its_groups(bench, tmp_path):
    import psutil

    # a leader that ignores SIGTERM and a child of its own, as a nanny and its worker
    script = "import signal, subprocess, sys, time\n" \
             "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n" \
             "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])\n" \
             "print('up', flush=True)\ntime.sleep(600)\n"
    with (tmp_path / "log").open("wb") as log:
        proc = bench._spawn([sys.executable, "-c", script], {**os.environ}, log, nice=5)
    while "up" not in (tmp_path / "log").read_text():
        if proc.poll() is not None:
            pytest.fail("the leader exited before it was up")
        time.sleep(0.05)
    pgid = proc.pid
    assert os.getpgid(proc.pid) == pgid != os.getpgid(0)  # a group of its own
    assert psutil.Process(proc.pid).nice() >= 5
    bench._stop([proc], timeout=0.5, grace=0.5)
    assert proc.returncode is not None
    left = [p for p in psutil.process_iter(["status"]) if _in_group(p, pgid)
            and p.info["status"] != psutil.STATUS_ZOMBIE]
    assert left == []


def _in_group(proc, pgid: int) -> bool:
    try:
        return os.getpgid(proc.pid) == pgid
    except OSError:
        return False


def test_the_machine_cpu_is_the_proc_stat_difference_over_the_span(bench):
    """The machine's CPU seconds by kind between the samples inside the span: what the
    bench's process groups leave unnamed (idle, stolen, other processes') is seen."""
    import types

    tick = os.sysconf("SC_CLK_TCK")
    monitor = types.SimpleNamespace(proc_stat=[
        (99.0, [0] * 8),  # before the span: not used
        (100.0, [10, 0, 5, 50, 0, 0, 0, 0]),
        (110.0, [10 + 15 * tick, 2 * tick, 5 + tick, 50 + 2 * tick, 0, 0, 0, 0]),
        (200.0, [10 ** 9] * 8)])  # after the span: not used
    out = bench.Monitor.machine_cpu_s(monitor, 100.0, 150.0)
    assert out == {"user": 15.0, "nice": 2.0, "system": 1.0, "idle": 2.0, "iowait": 0.0,
                   "irq": 0.0, "softirq": 0.0, "steal": 0.0, "wall_s": 10.0}
    assert bench.Monitor.machine_cpu_s(monitor, 300.0, 400.0) is None
    assert bench._proc_stat()[:4] and all(v >= 0 for v in bench._proc_stat())


def test_the_probes_browser_runs_above_the_runs_and_the_sessions_browser_with_them(
        bench, monkeypatch):
    """The probe's chromium processes (found by their profile folder) are set to PROBE_NICE,
    every other chromium process of the bench to BROWSER_NICE; both below the server."""
    import types

    class Proc:
        def __init__(self, nice):
            self.value = nice

        def nice(self, value=None):
            if value is None:
                return self.value
            self.value = value

    probe, session, raised = Proc(10), Proc(10), Proc(-8)
    procs = [(probe, "chromium --type=renderer --user-data-dir=/tmp/probe-1"),
             (session, "chromium --type=renderer --user-data-dir=/tmp/sessions-2"),
             (raised, "chromium --type=gpu-process --user-data-dir=/tmp/sessions-2")]
    monitor = types.SimpleNamespace(probe_dirs={"--user-data-dir=/tmp/probe-1"})
    monkeypatch.setattr(bench, "chromium_processes", lambda: procs)
    bench.Monitor._renice_browsers(monitor)
    assert (probe.value, session.value, raised.value) == (bench.PROBE_NICE,
                                                          bench.BROWSER_NICE, bench.BROWSER_NICE)
    assert 0 < bench.PROBE_NICE < bench.CLUSTER_NICE <= bench.BROWSER_NICE


def test_each_session_is_kept_in_click_order_with_its_own_times(bench):
    # two browser sessions (one whose results were never drawn) and one light session
    subs = [{"i": 1, "sid": "b", "t_click": 105.0, "submit_s": 2.5},
            {"i": 0, "sid": "a", "t_click": 100.0, "submit_s": 300.0}]
    light = [{"i": 2, "t_click": 101.0, "submit_s": 0.4, "answered_s": 0.3, "t_results": 161.0}]
    rows = bench.per_session(subs, light, results={"a": 420.0}, finished_at={"a": 415.0},
                             first_click=100.0)
    assert [r["i"] for r in rows] == [0, 2, 1]
    assert rows[0] == {"kind": "browser", "i": 0, "click_s": 0.0, "submit_s": 300.0,
                       "answered_s": None, "finished_s": 315.0, "results_s": 320.0}
    assert rows[1]["kind"] == "light" and rows[1]["results_s"] == 60.0
    assert rows[1]["answered_s"] == 0.3
    assert rows[1]["finished_s"] is None
    assert rows[2]["click_s"] == 5.0 and rows[2]["results_s"] is None
