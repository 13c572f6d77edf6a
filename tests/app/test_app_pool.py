"""The app's run pool and the host's settings (issue 16): fair queue and per-session limit,
places and expected waits on disk, cancel of a queued job, a crashing worker failing only its
own job, cleanup by age, jobs orphaned by a restart, and settings with bad values."""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import pytest

from ghmpc.app import jobs, pool, store
from ghmpc.app.config import AppConfig, AppConfigError, load

from ..waiting import HUNG_S, wait_for
from .conftest import MAIN

#: Jobs of the fake worker by folder name: released when their event is set.
GATES: dict[str, threading.Event] = {}
STARTED: list[str] = []


def _fake_work(folder_text: str) -> dict:
    """A worker task that reports like pool.work, and waits for its gate (if any)."""
    folder = Path(folder_text)
    STARTED.append(folder.name)
    pool.write_status(folder, {"status": jobs.RUNNING, "phase": "running", "done": 0,
                               "total": 1000, "started": time.time()})
    gate = GATES.get(folder.name)
    if gate is not None:
        assert gate.wait(HUNG_S), "the test never released the job"
    st = {"status": jobs.DONE, "phase": jobs.DONE, "done": 1000, "total": 1000,
          "started": time.time() - 1, "first_step": time.time() - 0.5, "finished": time.time()}
    pool.write_status(folder, st)
    return st


def _job(session: str, number: int, name: str | None = None) -> Path:
    return store.new_run_dir(session, number, name or f"#{number} run")


def _submit(p: pool.Pool, session: str, number: int, controller: str = "nempc",
            steps: int = 720) -> Path:
    folder = _job(session, number)
    p.submit(folder, session, f"#{number} run", number, {}, {}, steps, controller)
    return folder


def _wait_for(predicate, what: str = "the pool") -> None:
    wait_for(predicate, what)


def _status(folder: Path) -> dict:
    return pool.read_status(folder) or {}


@pytest.fixture
def threads_pool():
    made: list[pool.Pool] = []

    def make(workers: int = 1, max_jobs: int = 2, work_fn=_fake_work, **extra) -> pool.Pool:
        p = pool.Pool(AppConfig(pool="threads", workers=workers, max_jobs=max_jobs, **extra),
                      work_fn=work_fn)
        made.append(p)
        return p

    GATES.clear()
    STARTED.clear()
    yield make
    for gate in GATES.values():
        gate.set()
    for p in made:
        p.close()


# ---------------------------------------------------------------------------- queue
def test_every_sessions_first_run_before_anyones_second(threads_pool):
    p = threads_pool(workers=1, max_jobs=2)
    a, b, c = (store.new_session_id() for _ in range(3))
    GATES["001-1_run"] = threading.Event()  # a's first run holds the only worker
    a1 = _submit(p, a, 1)
    _wait_for(lambda: STARTED == ["001-1_run"])
    a2 = _submit(p, a, 2)
    b1 = _submit(p, b, 3)
    c1 = _submit(p, c, 4)
    # a's second run was queued first, yet b's and c's first runs come before it
    order = [f for f, _ in p.waits()]
    assert order == [b1, c1, a2]
    places = {f: _status(f)["place"] for f in (a2, b1, c1)}
    assert places == {b1: 1, c1: 2, a2: 3}
    assert all(_status(f)["queued"] == 3 for f in (a2, b1, c1))
    waits = [_status(f)["wait_s"] for f in (b1, c1, a2)]
    assert waits[0] > 0 and waits[0] < waits[1] < waits[2]  # each waits for those ahead
    assert _status(a1)["status"] == jobs.RUNNING
    # the session's limit counts queued and running runs
    with pytest.raises(pool.QueueFullError, match="GHMPC_APP_MAX_JOBS=2"):
        _submit(p, a, 5)
    assert p.held(a) == 2 and p.counts() == (3, 1)
    GATES["001-1_run"].set()
    _wait_for(lambda: all(_status(f).get("status") == jobs.DONE for f in (a1, a2, b1, c1)))
    assert STARTED == ["001-1_run", "003-3_run", "004-4_run", "002-2_run"]


def test_the_dispatcher_asks_the_scheduler_outside_the_pools_lock(threads_pool):
    """A scheduler slow to say its worker threads (busy, or across a network) must not hold
    up the pages: each page run takes the pool's lock for its refusal and its submit."""
    p = threads_pool(workers=1)
    asked, answer = threading.Event(), threading.Event()

    def slow_threads() -> int:
        asked.set()
        assert answer.wait(HUNG_S), "the test never answered"
        return 1

    p._threads = slow_threads  # the pool asks this of its executor before it dispatches
    a, b = store.new_session_id(), store.new_session_id()
    a1 = _submit(p, a, 1)
    assert asked.wait(HUNG_S), "the dispatcher never asked for the threads"
    paged = threading.Event()

    def page() -> None:  # another student's page run meanwhile
        assert p.refusal(b) is None
        _submit(p, b, 2)
        paged.set()

    threading.Thread(target=page, daemon=True).start()
    assert paged.wait(HUNG_S), "a page waited for the scheduler's answer"
    assert _status(a1)["status"] == jobs.QUEUED  # nothing dispatched without the answer
    answer.set()
    _wait_for(lambda: _status(a1).get("status") == jobs.DONE)


def test_expected_wait_learns_from_finished_runs(threads_pool):
    p = threads_pool(workers=1)
    before = p.estimate_s("nempc", 720)
    folder = _submit(p, store.new_session_id(), 1, steps=2)
    _wait_for(lambda: _status(folder).get("status") == jobs.DONE)
    _wait_for(lambda: p.counts() == (0, 0))
    # the fake run's 999 steps after the first took 0.5 s: far below the prior
    assert p.estimate_s("nempc", 720) < before


def test_cancelling_a_queued_job_removes_it(threads_pool):
    p = threads_pool(workers=1, max_jobs=3)
    s1, s2 = store.new_session_id(), store.new_session_id()
    GATES["001-1_run"] = threading.Event()
    first = _submit(p, s1, 1)
    _wait_for(lambda: STARTED == ["001-1_run"])
    second, third = _submit(p, s2, 2), _submit(p, s2, 3)
    assert _status(third)["place"] == 2
    view = pool.JobView(second, "#2 run", 2)
    view.cancel()
    snap = view.snapshot()
    assert snap.status == jobs.CANCELLED and snap.finished
    assert snap.error == "cancelled by the user while it waited in the queue"
    assert _status(third)["place"] == 1 and _status(third)["queued"] == 1  # moved up
    assert p.held(s2) == 1
    GATES["001-1_run"].set()
    _wait_for(lambda: _status(third).get("status") == jobs.DONE)
    assert "002-2_run" not in STARTED  # it never ran
    assert _status(first)["status"] == jobs.DONE


def test_cancel_of_a_running_job_is_a_file_the_worker_sees(threads_pool, tmp_path):
    folder = _job(store.new_session_id(), 1)
    view = pool.JobView(folder, "#1 run", 1)
    pool.write_status(folder, {"status": jobs.RUNNING, "phase": "running", "done": 3,
                               "total": 10, "started": time.time() - 5,
                               "first_step": time.time() - 4})
    assert view.snapshot().remaining_s is not None and not view.cancel_requested
    view.cancel()  # no pool holds it queued: the running worker must see the file
    snap = view.snapshot()
    assert view.cancel_requested and snap.cancelling and snap.remaining_s is None
    assert snap.phase == "cancelling: the run stops after the current step"
    rep = pool._Reporter(folder, {})
    with pytest.raises(jobs.Cancelled):
        rep.progress(1, 10)


def test_a_real_run_through_the_pool_writes_a_run_folder(threads_pool):
    """pool.work runs the scenario into the folder and reports its phases on disk."""
    from ghmpc.app import layers

    p = threads_pool(workers=1, work_fn=pool.work)
    sid = store.new_session_id()
    s = layers.make_settings(controller="rule", days=0.05, dt=300.0)
    folder = _job(sid, 1, "#1 rule")
    view = p.submit(folder, sid, "#1 rule", 1, s.to_dict(), layers.ActuatorChoice().to_dict(),
                    s.n_steps, s.controller)
    _wait_for(lambda: view.snapshot().finished, what="the rule run")
    snap = view.snapshot()
    assert snap.status == jobs.DONE, snap.error
    assert (snap.done, snap.total) == (s.n_steps, s.n_steps)
    assert [j.label for j in pool.session_jobs(sid)] == ["#1 rule"]
    pool.collected(view)
    assert pool.session_jobs(sid) == []  # a collected run is an ordinary stored run
    runs, problems = store.load_runs(sid)
    assert [r.label for r in runs] == ["#1 rule"] and not problems
    assert len(runs[0].frame) == s.n_steps + 1


def test_cancel_in_the_compile_phase_kills_the_compiler(threads_pool, tmp_path, monkeypatch):
    """Issue 33, item 12: a cancel while the NMPC's C compile runs (125 s on a loaded machine)
    took effect only after it. The fake compiler would take 300 s and write a mark when done;
    the test waits for the phase, cancels, and waits for the cancelled status: the mark is
    never written, so the compiler was killed rather than waited for."""
    from ghmpc.app import layers

    done = tmp_path / "compiled"
    fake = tmp_path / "slow-cc"
    fake.write_text(f"#!/bin/sh\nsleep 300\necho done > {done}\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("GHMPC_JIT", "1")
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path / "cache"))  # nothing compiled yet
    p = threads_pool(workers=1, work_fn=pool.work)
    sid = store.new_session_id()
    s = layers.make_settings(controller="nempc", days=0.05, dt=300.0, horizon=4)
    folder = _job(sid, 1, "#1 nempc")
    view = p.submit(folder, sid, "#1 nempc", 1, s.to_dict(), layers.ActuatorChoice().to_dict(),
                    s.n_steps, s.controller)
    _wait_for(lambda: "compiling" in str(_status(folder).get("phase")), "the compile phase")
    view.cancel()
    _wait_for(lambda: view.snapshot().finished, "the cancelled run")
    snap = view.snapshot()
    assert snap.status == jobs.CANCELLED
    assert "before its first step (while compiling" in snap.error, snap.error
    assert not done.exists()
    assert not list((tmp_path / "cache").rglob("*.tmp"))


# ---------------------------------------------------------------------------- a crashing worker
def _crash_or_finish(folder_text: str) -> dict:
    if "crash" in Path(folder_text).name:
        os._exit(3)  # the worker process dies, as in a segfault or the OOM killer
    return _fake_work(folder_text)


@pytest.mark.allow_hosts(["127.0.0.1", "localhost"])  # dask's LocalCluster on TCP localhost
def test_a_crashing_worker_fails_only_its_own_job():
    pytest.importorskip("distributed")
    import cloudpickle

    # the worker process cannot import this test module: send the task by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    p = pool.Pool(AppConfig(pool="dask", workers=1, max_jobs=2), work_fn=_crash_or_finish)
    try:
        s1, s2 = store.new_session_id(), store.new_session_id()
        crash = _job(s1, 1, "#1 crash")
        p.submit(crash, s1, "#1 crash", 1, {}, {}, 10, "rule")
        other = _submit(p, s2, 2)
        _wait_for(lambda: all(pool.read_status(f) and pool.JobView(f, "", 0).snapshot().finished
                              for f in (crash, other)), what="the two jobs")
        failed = pool.JobView(crash, "#1 crash", 1).snapshot()
        assert failed.status == jobs.FAILED
        assert "the worker process running it stopped unexpectedly" in failed.error
        assert "the other runs go on" in failed.error
        assert _status(other)["status"] == jobs.DONE  # the next job ran on a new worker
        again = _submit(p, s2, 3)  # and the pool keeps serving
        _wait_for(lambda: _status(again).get("status") == jobs.DONE)
    finally:
        p.close()
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


# ---------------------------------------------------------------------------- cleanup, restarts
def test_cleanup_by_age_keeps_sessions_with_jobs(threads_pool):
    p = threads_pool(workers=1, keep_days=1.0)
    old, fresh, busy = (store.new_session_id() for _ in range(3))
    _job(old, 1)
    _job(fresh, 1)
    GATES["001-1_run"] = threading.Event()
    _submit(p, busy, 1)
    _wait_for(lambda: STARTED == ["001-1_run"])
    past = time.time() - 2 * 86400
    for sid in (old, busy):
        for path in [store.session_dir(sid), *store.session_dir(sid).rglob("*")]:
            os.utime(path, (past, past))
    removed = p.cleanup()
    assert removed == [store.session_dir(old)]
    assert store.session_dir(fresh).is_dir() and store.session_dir(busy).is_dir()
    GATES["001-1_run"].set()
    _wait_for(lambda: p.counts() == (0, 0))
    assert store.session_dir(busy) in p.cleanup(now=time.time() + 2 * 86400)


def test_jobs_left_by_a_stopped_server_are_failed(app_data_dir):
    sid = store.new_session_id()
    folder = _job(sid, 1)
    (folder / pool.JOB_FILE).write_text('{"label": "#1 run", "number": 1}')
    pool.write_status(folder, {"status": jobs.RUNNING, "phase": "running"})
    assert pool.fail_orphans() == 1
    snap = pool.session_jobs(sid)[0].snapshot()
    assert snap.status == jobs.FAILED and "server restarted" in snap.error
    assert pool.fail_orphans() == 0


# ---------------------------------------------------------------------------- settings
def test_settings_defaults_and_values():
    cfg = load({})
    assert (cfg.pool, cfg.max_jobs, cfg.max_results, cfg.max_days, cfg.keep_days) == (
        "dask", 2, 20, 15.0, 30.0)
    assert cfg.workers >= 1 and cfg.scheduler is None
    cfg = load({"GHMPC_APP_WORKERS": "3", "GHMPC_APP_MAX_DAYS": "2.5", "GHMPC_APP_POOL": "threads",
                "GHMPC_APP_SCHEDULER": "tcp://127.0.0.1:8786", "GHMPC_APP_MAX_JOBS": " 1 ",
                "GHMPC_APP_KEEP_DAYS": "0.5", "GHMPC_APP_MAX_RESULTS": ""})
    assert (cfg.workers, cfg.max_days, cfg.pool, cfg.max_jobs, cfg.keep_days) == (
        3, 2.5, "threads", 1, 0.5)
    assert cfg.scheduler == "tcp://127.0.0.1:8786" and cfg.max_results == 20  # empty: default
    assert "3 thread(s)" in cfg.where


@pytest.mark.parametrize(("name", "value", "allowed"), [
    ("WORKERS", "two", "a whole number from 1 to 256"),
    ("WORKERS", "0", "a whole number from 1 to 256"),
    ("MAX_JOBS", "1.5", "a whole number from 1 to 100"),
    ("MAX_DAYS", "-1", "above 0 and at most 366"),
    ("MAX_DAYS", "nan", "above 0 and at most 366"),
    ("KEEP_DAYS", "soon", "a number of days, 0 or more"),
    ("POOL", "celery", "one of dask, threads"),
    ("SCHEDULER", "localhost:8786", "tcp://HOST:PORT"),
    ("NICE", "25", "from 0 to 19"),
])
def test_bad_settings_name_the_variable(name, value, allowed):
    with pytest.raises(AppConfigError) as err:
        load({"GHMPC_APP_" + name: value})
    text = str(err.value)
    assert text.startswith(f"GHMPC_APP_{name} = {value!r} is not allowed") and allowed in text


def test_ghmpc_app_stops_on_a_bad_setting(monkeypatch):
    from typer.testing import CliRunner

    from ghmpc.app import cli as app_cli
    from ghmpc.cli import app

    def no_exec(path, argv):  # the server must not start
        raise AssertionError("streamlit was started")

    monkeypatch.setattr(app_cli.os, "execv", no_exec)
    monkeypatch.setenv("GHMPC_APP_MAX_JOBS", "many")
    result = CliRunner().invoke(app, ["app"])
    assert result.exit_code == 2
    assert "GHMPC_APP_MAX_JOBS = 'many' is not allowed" in result.output


def test_the_host_limit_on_days_reaches_the_page(monkeypatch):
    from ghmpc.app import layers
    from ghmpc.errors import ParameterError

    monkeypatch.setenv("GHMPC_APP_MAX_DAYS", "2")
    with pytest.raises(ParameterError, match="days = 3"):
        layers.make_settings(days=3.0)
    assert layers.make_settings(days=2.0).days == 2.0


# ---------------------------------------------------------------------------- the page
def test_the_page_shows_the_queue_and_cancels_a_queued_run(monkeypatch):
    """One worker, one run per session: a second session's run waits with its place and
    expected wait, and its Cancel takes it out of the queue."""
    AppTest = pytest.importorskip("streamlit.testing.v1").AppTest
    monkeypatch.setenv("GHMPC_APP_WORKERS", "1")
    monkeypatch.setenv("GHMPC_APP_MAX_JOBS", "1")
    first = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    first.run()
    first.number_input(key="days").set_value(1.0)
    first.number_input(key="dt").set_value(300.0)
    first.number_input(key="horizon").set_value(4)
    first.run()
    first.button(key="run_button").click().run()
    assert first.button(key="run_button").disabled  # the session holds its one run
    assert any("at most 1 queued or running" in c.value for c in first.caption)
    second = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    second.run()
    second.selectbox(key="controller").select("rule").run()
    second.button(key="run_button").click().run()
    metrics = {m.label: m.value for m in second.metric}
    assert metrics["Place in the queue"] == "1 of 1"
    assert metrics["Expected wait"] not in ("—", "0 s")
    assert any("is queued" in c.value for c in second.caption)
    second.button(key="cancel_button").click().run()
    wait_for(lambda: second.session_state["job"] is None, "the queued run's cancel",
             poll_s=0.1, then=second.run)
    assert any("cancelled by the user while it waited in the queue" in w.value
               for w in second.warning)
    assert not second.session_state["runs"]
    first.session_state["job"].cancel()  # in whatever phase it is: compiling, running
    wait_for(lambda: first.session_state["job"] is None, "the running run's cancel",
             poll_s=0.2, then=first.run)
    assert any("cancelled by the user" in w.value for w in first.warning)


def test_a_job_collected_by_another_page_of_the_session(app_data_dir):
    """Two tabs of one session: the one that did not collect the run sees it finished (or
    gone), never a failure, and collecting a finished run never deletes it."""
    sid = store.new_session_id()
    folder = _job(sid, 1)
    (folder / store.RUN_FILE).write_text('{"wall_s": 42.0}')
    view = pool.JobView(folder, "#1 run", 1)
    snap = view.snapshot()  # no status file any more: the other tab collected it
    assert snap.status == jobs.DONE and snap.elapsed_s == 42.0
    pool.collected(view)
    assert (folder / store.RUN_FILE).is_file()
    gone = pool.JobView(_job(sid, 2), "#2 run", 2)
    store.delete_folder(gone.folder)
    snap = gone.snapshot()
    assert snap.status == jobs.CANCELLED and "another page of this session" in snap.error
