"""The app's run pool: runs leave the web process for a bounded set of workers, through a fair
queue (docs/app.md "Runs", docs/deploy.md).

One :class:`Pool` per server process (:func:`get_pool`) holds the queue and a dispatcher thread.
The workers are a dask ``LocalCluster`` of processes started once (or a running scheduler), as
the sweeps use (:func:`ghmpc.experiments.execution.dask_client`); ``GHMPC_APP_POOL=threads`` runs
them in threads of the server instead (development and tests; the page says which). A job's
state travels through files in its run folder, never through the server's memory, so a worker
in another process, a reloaded page and a second server look at the same thing::

    <run folder>/job.json     what to run: label, number, session, settings, actuator choice
    <run folder>/status.json  queued (place, queue length, expected wait: the dispatcher),
                              running (phase, step, times: the worker), or finished
    <run folder>/cancel       the user's request to stop (an empty file)

Fairness: a session holds at most ``max_jobs`` queued and running jobs (:class:`QueueFullError`
past that), and the next job to run is the oldest queued one of the session served least
recently (round robin over the sessions): of the runs waiting together, every session's first
runs before anyone's second. Cancelling a queued job removes it; a running job stops after its
current step, or at once while its controller compiles (the C compiler is killed). A worker that dies (a crash, the memory limit) fails only its own job: dask starts
a new worker process, the scheduler does not retry the job (``allowed-failures`` 0 on the local
cluster), and the job's status says what happened.
"""

from __future__ import annotations

import atexit
import contextlib
import heapq
import json
import logging
import os
import threading
import time
import traceback
import uuid
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ghmpc.app import jobs, limits, store
from ghmpc.app.config import AppConfig
from ghmpc.app.config import load as load_config
from ghmpc.app.limits import PRIOR_SETUP_S
from ghmpc.control import registry
from ghmpc.errors import GhmpcError

log = logging.getLogger(__name__)

JOB_FILE = "job.json"
STATUS_FILE = "status.json"
CANCEL_FILE = "cancel"
#: States a job is not finished in.
ACTIVE = (jobs.QUEUED, jobs.RUNNING)
#: Seconds between two looks of the dispatcher at its workers.
POLL_S = 0.2
#: Seconds between two status files of a running job (and of the queue's places and waits).
WRITE_EVERY_S = 0.5
PUBLISH_EVERY_S = 2.0
#: Seconds before the pool tries again to start workers that failed to start.
RETRY_START_S = 10.0
#: Seconds between two removals of old sessions by the dispatcher.
CLEANUP_EVERY_S = 3600.0


class QueueFullError(GhmpcError, RuntimeError):
    """The browser session already holds its most queued and running jobs."""


# ---------------------------------------------------------------------------- status files
def write_status(folder: Path, status: dict[str, Any]) -> None:
    """Replace the job's status file at once (readers see the old or the new one)."""
    tmp = folder / f".{STATUS_FILE}.{os.getpid()}.{threading.get_ident()}.tmp"
    tmp.write_text(json.dumps(status))
    os.replace(tmp, folder / STATUS_FILE)


def read_status(folder: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((folder / STATUS_FILE).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def request_cancel(folder: Path) -> None:
    (folder / CANCEL_FILE).touch()


def snapshot_of(label: str, st: dict[str, Any], cancel_asked: bool,
                now: float | None = None) -> jobs.JobSnapshot:
    """A :class:`~ghmpc.app.jobs.JobSnapshot` of a status file's contents."""
    now = time.time() if now is None else now
    status = str(st.get("status", jobs.QUEUED))
    started, finished = st.get("started"), st.get("finished")
    done, total = int(st.get("done", 0)), int(st.get("total", 0))
    elapsed = 0.0 if started is None else max(0.0, (finished or now) - float(started))
    cancelling = status in ACTIVE and cancel_asked
    remaining: float | None = None
    if status == jobs.DONE:
        remaining = 0.0
    elif status == jobs.RUNNING and not cancelling:
        remaining = jobs.remaining_time(now, st.get("first_step"), done, total)
    phase = str(st.get("phase", status))
    if cancelling:
        phase = ("cancelling: the run stops after the current step" if status == jobs.RUNNING
                 else "cancelling: the run leaves the queue")
    return jobs.JobSnapshot(label, status, phase, done, total, elapsed, remaining,
                            st.get("error"), st.get("details"), cancelling,
                            place=st.get("place"), queued=int(st.get("queued", 0)),
                            wait_s=st.get("wait_s"))


@dataclass(frozen=True)
class JobView:
    """The page's handle of a job: everything it shows is read from the job's folder."""

    folder: Path
    label: str
    number: int

    def snapshot(self) -> jobs.JobSnapshot:
        st = read_status(self.folder)
        if st is None:  # another page of the session collected it, or the status is torn
            if (self.folder / store.RUN_FILE).is_file():
                try:
                    wall = float(json.loads((self.folder / store.RUN_FILE).read_text())["wall_s"])
                except (OSError, ValueError, KeyError, TypeError):
                    wall = 0.0
                st = {"status": jobs.DONE, "started": 0.0, "finished": wall}
            elif not self.folder.exists():
                st = {"status": jobs.CANCELLED,
                      "error": "was removed by another page of this session"}
            else:
                st = {"status": jobs.FAILED, "error": "the run's status file is unreadable"}
        return snapshot_of(self.label, st, (self.folder / CANCEL_FILE).exists())

    def cancel(self) -> None:
        """Ask the job to stop: a queued one leaves the queue, a running one stops after its
        current step."""
        request_cancel(self.folder)
        for pool in list(LIVE):
            pool.cancel(self.folder)

    @property
    def cancel_requested(self) -> bool:
        return (self.folder / CANCEL_FILE).exists()


def session_jobs(session: str) -> list[JobView]:
    """The jobs of a browser session that the page has not collected yet (folders with a status
    file), oldest first."""
    base = store.session_dir(session) / "runs"
    found = []
    for folder in sorted(base.glob("*")) if base.is_dir() else []:
        if not (folder / STATUS_FILE).is_file():
            continue
        try:
            spec = json.loads((folder / JOB_FILE).read_text())
            found.append(JobView(folder, str(spec["label"]), int(spec["number"])))
        except (OSError, ValueError, KeyError):
            continue  # being written, or not a job of this app
    return found


def collected(view: JobView) -> None:
    """The page has shown a finished job: a finished run (its :data:`store.RUN_FILE`, written
    last) keeps only the run's files, any other folder goes (its partial files)."""
    if (view.folder / store.RUN_FILE).is_file():
        for name in (STATUS_FILE, JOB_FILE, CANCEL_FILE):
            (view.folder / name).unlink(missing_ok=True)
    else:
        store.delete_folder(view.folder)


# ---------------------------------------------------------------------------- the worker
class _Reporter:
    """The worker's side of a job's status file: phases, steps, cancel requests."""

    def __init__(self, folder: Path, base: dict[str, Any]) -> None:
        self.folder = folder
        self.state = {**base, "status": jobs.RUNNING, "phase": "starting", "done": 0, "total": 0,
                      "started": time.time(), "first_step": None, "finished": None,
                      "error": None, "details": None, "place": None, "wait_s": None}
        self._last = 0.0
        self._cancel = folder / CANCEL_FILE
        self.write()

    def write(self) -> None:
        self._last = time.monotonic()
        write_status(self.folder, self.state)

    def set_phase(self, text: str) -> None:
        self.state["phase"] = text
        self.write()

    def phase(self, text: str) -> None:
        self.set_phase(text)
        self.check_cancel()

    def check_cancel(self) -> None:
        """Raise :class:`~ghmpc.app.jobs.Cancelled` once the user asked to stop."""
        if self._cancel.exists():
            raise jobs.Cancelled()

    def progress(self, done: int, total: int) -> None:
        if self.state["first_step"] is None:
            self.state["first_step"], self.state["phase"] = time.time(), "running"
        self.state["done"], self.state["total"] = int(done), int(total)
        if done >= total:
            self.state["phase"] = jobs.AFTER_STEPS
        if time.monotonic() - self._last >= WRITE_EVERY_S or done >= total:
            self.write()
        if self._cancel.exists():
            raise jobs.Cancelled()

    def finish(self, status: str, error: str | None = None, details: str | None = None
               ) -> dict[str, Any]:
        self.state.update(status=status, phase=status, error=error, details=details,
                          finished=time.time())
        self.write()
        return dict(self.state)


def _lower_priority(nice: int) -> None:
    """Give this thread (Linux: the nice value is per thread) at least ``nice``, so that the
    web server's threads come first on a busy machine."""
    if nice <= 0 or not hasattr(os, "setpriority"):
        return
    try:
        if os.getpriority(os.PRIO_PROCESS, 0) < nice:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError:  # not permitted here: the run goes on at the same priority
        pass


def work(folder_text: str) -> dict[str, Any]:
    """Run the job in ``folder_text`` (a worker's task; importable, so dask sends it by name):
    the scenario is written into the folder and the status file tells its phases and steps.
    Returns the final status. Every failure of the run is caught and reported in the status."""
    from ghmpc.ocp import codegen
    from ghmpc.scenario.settings import RunSettings

    folder = Path(folder_text)
    spec = json.loads((folder / JOB_FILE).read_text())
    _lower_priority(int(spec.get("nice", 0)))
    base = {"submitted": spec.get("submitted")}
    rep = _Reporter(folder, base)
    if (folder / CANCEL_FILE).exists():
        return rep.finish(jobs.CANCELLED, error="cancelled by the user before it started")
    # a cancel is seen at each phase, every step, and every POLL_S of the C compile (which
    # takes up to two minutes on a loaded machine: the compiler is killed)
    try:
        s = RunSettings.from_dict(spec["settings"])
        # the host's cost limits, as the page checked them (a job file written otherwise
        # carries none: the worker's own environment's apply)
        limits.check_job(s, spec.get("limits") or limits.limits_of(load_config()))
        choice = store.choice_from_dict(spec["choice"])
        with codegen.cancel_check(rep.check_cancel):
            store.run_into(folder, str(spec["label"]), int(spec["number"]), s, choice,
                           progress=rep.progress, phase=rep.phase)
    except jobs.Cancelled:
        st = rep.state
        return rep.finish(jobs.CANCELLED, error=jobs.cancelled_text(
            int(st["done"] or 0), int(st["total"] or 0), str(st["phase"])))
    except GhmpcError as exc:
        return rep.finish(jobs.FAILED, error=str(exc))
    except Exception as exc:  # noqa: BLE001 - anything else is shown on the page
        log.exception("app run in %s failed", folder)
        return rep.finish(jobs.FAILED, error=f"unexpected error: {type(exc).__name__}: {exc}",
                          details=traceback.format_exc())
    return rep.finish(jobs.DONE)


# ---------------------------------------------------------------------------- the pool
@dataclass
class _Entry:
    folder: Path
    session: str
    label: str
    steps: int
    controller: str
    submitted: float
    client: str = ""
    started: float | None = None
    future: Any = field(default=None, repr=False)


class Pool:
    """A fair queue in front of ``config.workers`` workers (see the module's text).

    ``work_fn(folder)`` is the task a worker runs (:func:`work`; tests give their own)."""

    def __init__(self, config: AppConfig, work_fn: Callable[[str], Any] = work) -> None:
        self.config = config
        self.work_fn = work_fn
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._queue: list[_Entry] = []
        self._running: list[_Entry] = []
        #: the dispatch count when each session was last served (round robin)
        self._served: dict[str, int] = {}
        self._tick = 0
        self._step_s = registry.prior_step_times()
        self._setup_s = PRIOR_SETUP_S
        self._stack = contextlib.ExitStack()
        self._executor: Any = None
        self._capacity = config.workers
        self._start_error: str | None = None
        self._retry_at = 0.0
        self._published = 0.0
        self._cleaned = 0.0
        self._thread: threading.Thread | None = None
        self.started_at = time.time()
        LIVE.add(self)

    # ------------------------------------------------------------------ page side
    def submit(self, folder: Path, session: str, label: str, number: int, settings: dict[str, Any],
               choice: dict[str, Any], steps: int, controller: str,
               client: str | None = None) -> JobView:
        """Queue a run into ``folder`` (a new run folder of ``session``, asked for by
        ``client``, default: the session); a :class:`QueueFullError` when the session, the
        client or the whole pool holds as many jobs as the host allows already."""
        client = client or session
        with self._lock:
            refusal = self._refusal_locked(session, client)
            if refusal:
                raise QueueFullError(refusal)
            now = time.time()
            spec = {"label": label, "number": number, "session": session, "settings": settings,
                    "choice": choice, "submitted": now, "nice": self.config.nice,
                    "controller": controller, "steps": steps,
                    "limits": limits.limits_of(self.config)}
            (folder / JOB_FILE).write_text(json.dumps(spec))
            entry = _Entry(folder, session, label, int(steps), controller, now, client)
            self._queue.append(entry)
            write_status(folder, {"status": jobs.QUEUED, "phase": "queued", "submitted": now,
                                  "place": None, "queued": len(self._queue)})
            self._publish_locked(now)
        self._ensure_thread()
        self._wake.set()
        return JobView(folder, label, number)

    def cancel(self, folder: Path) -> bool:
        """Remove a queued job (True), or leave a running one to see its cancel file."""
        with self._lock:
            entry = next((e for e in self._queue if e.folder == folder), None)
            if entry is None:
                return False
            self._queue.remove(entry)
            st = read_status(folder) or {}
            write_status(folder, {**st, "status": jobs.CANCELLED, "phase": jobs.CANCELLED,
                                  "finished": time.time(), "place": None,
                                  "error": "cancelled by the user while it waited in the queue"})
            self._publish_locked(time.time())
        self._wake.set()
        return True

    def refusal(self, session: str, client: str | None = None) -> str | None:
        """Why a new run of ``session`` from ``client`` would not be queued now (None: it
        would be)."""
        with self._lock:
            return self._refusal_locked(session, client or session)

    def _refusal_locked(self, session: str, client: str) -> str | None:
        held = self._queue + self._running
        cfg = self.config
        mine = sum(e.session == session for e in held)
        if mine >= cfg.max_jobs:
            return (f"this session already has {mine} run(s) queued or running, the most the "
                    f"host allows (GHMPC_APP_MAX_JOBS={cfg.max_jobs}): wait for one to "
                    "finish, or cancel one")
        theirs = sum(e.client == client for e in held)
        if theirs >= cfg.max_client_jobs:
            return (f"this computer already has {theirs} run(s) queued or running, over all "
                    f"its tabs, the most the host allows (GHMPC_APP_MAX_CLIENT_JOBS="
                    f"{cfg.max_client_jobs}): wait for one to finish, or cancel one")
        if len(held) >= cfg.max_queue:
            return (f"the class's queue is full ({len(held)} runs queued or running, "
                    f"GHMPC_APP_MAX_QUEUE={cfg.max_queue}): try again when some have finished")
        return None

    def held(self, session: str) -> int:
        with self._lock:
            return sum(e.session == session for e in self._queue + self._running)

    def counts(self) -> tuple[int, int]:
        """(queued, running) jobs of every session."""
        with self._lock:
            return len(self._queue), len(self._running)

    # ------------------------------------------------------------------ order and estimates
    def _order_locked(self) -> list[_Entry]:
        """The queue in the order it runs: next is always the oldest queued job of the session
        served least recently (a session never served first; ties by submission), i.e. round
        robin over the sessions, so no session waits behind another's second run."""
        heads: dict[str, list[_Entry]] = {}
        for e in sorted(self._queue, key=lambda e: e.submitted):
            heads.setdefault(e.session, []).append(e)
        served, tick, order = dict(self._served), self._tick, []
        while heads:
            session = min(heads, key=lambda k: (served.get(k, -1), heads[k][0].submitted))
            order.append(heads[session].pop(0))
            if not heads[session]:
                del heads[session]
            tick += 1
            served[session] = tick
        return order

    def estimate_s(self, controller: str, steps: int) -> float:
        """Expected seconds of a run (learned from the runs this pool finished)."""
        per = self._step_s.get(controller)
        if per is None:  # a controller registered since the pool started
            per = registry.prior_step_times().get(controller, max(self._step_s.values()))
        return self._setup_s + per * steps

    def _remaining_locked(self, e: _Entry, now: float) -> float:
        st = read_status(e.folder) or {}
        left = jobs.remaining_time(now, st.get("first_step"), int(st.get("done", 0)),
                                   int(st.get("total", 0)))
        if left is not None:
            return left
        began = st.get("started") or e.started or now
        return max(0.0, self.estimate_s(e.controller, e.steps) - (now - float(began)))

    def waits(self) -> list[tuple[Path, float]]:
        """The queue in order with each job's expected wait [s]."""
        with self._lock:
            return self._waits_locked(time.time())

    def _waits_locked(self, now: float) -> list[tuple[Path, float]]:
        # list scheduling: each job goes to the worker that is free first
        free = sorted(self._remaining_locked(e, now) for e in self._running)
        free += [0.0] * max(0, self._capacity - len(free))
        heapq.heapify(free)
        out = []
        for e in self._order_locked():
            t = heapq.heappop(free) if free else 0.0
            out.append((e.folder, t))
            heapq.heappush(free, t + self.estimate_s(e.controller, e.steps))
        return out

    def _publish_locked(self, now: float) -> None:
        """Write each queued job's place and expected wait into its status file."""
        waits = self._waits_locked(now)
        for place, (folder, wait) in enumerate(waits, start=1):
            st = read_status(folder) or {}
            if st.get("status", jobs.QUEUED) != jobs.QUEUED:
                continue
            write_status(folder, {**st, "status": jobs.QUEUED, "place": place,
                                  "queued": len(waits), "wait_s": wait,
                                  "phase": f"queued: place {place} of {len(waits)}"})
        self._published = now

    def _learn(self, st: dict[str, Any], controller: str) -> None:
        try:
            started, first, finished = (float(st[k]) for k in ("started", "first_step", "finished"))
            total = int(st["total"])
        except (KeyError, TypeError, ValueError):
            return
        if total > 1 and finished > first >= started:
            per = (finished - first) / (total - 1)
            self._step_s[controller] = 0.5 * self._step_s.get(controller, per) + 0.5 * per
            self._setup_s = 0.5 * self._setup_s + 0.5 * (first - started)

    # ------------------------------------------------------------------ the dispatcher
    def _ensure_thread(self) -> None:
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._loop, name="ghmpc-app-pool",
                                                daemon=True)
                self._thread.start()

    def _start_executor(self) -> None:
        if self.config.pool == "threads":
            from concurrent.futures import ThreadPoolExecutor

            self._executor = self._stack.enter_context(
                ThreadPoolExecutor(self.config.workers, thread_name_prefix="ghmpc-app-run"))
            self._capacity = self.config.workers
            return
        # distributed is imported (its config defaults loaded) before the set below: leaving a
        # dask.config.set block restores the config as it was, and would drop the defaults
        # that importing distributed inside it added
        import dask
        import distributed  # noqa: F401

        from ghmpc.experiments.execution import dask_client

        # a job whose worker dies is not run again on another worker: it fails alone
        with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
            client = self._stack.enter_context(
                dask_client(self.config.scheduler, self.config.workers, processes=True))
        self._executor = client
        # every worker, and each one dask starts again after a crash, imports the model and
        # the controller once, before its first run rather than during it
        from ghmpc.app.warm import WarmWorker

        client.register_plugin(WarmWorker(), name="ghmpc-app-warm")
        self._capacity = self._threads()

    def _threads(self) -> int:
        if self.config.pool == "threads" or self._executor is None:
            return self.config.workers
        try:
            return max(1, int(sum(self._executor.nthreads().values())))
        except Exception:  # noqa: BLE001 - a scheduler that cannot answer: one at a time
            return 1

    def _loop(self) -> None:
        # the dispatcher's threads, and so the cluster's event loop and the worker processes
        # it starts (a new thread or process inherits its creator's nice value), run below the
        # web server's threads: the workers starting and importing the model with the first
        # visit must not slow that visit's page
        _lower_priority(self.config.nice)
        while not self._stop.is_set():
            try:
                self._step()
            except Exception:  # noqa: BLE001 - the dispatcher must go on serving
                log.exception("the app's run pool hit an error; it goes on")
            self._wake.wait(POLL_S)
            self._wake.clear()

    def start(self) -> Pool:
        """Start the dispatcher, which starts the workers (the page calls this on every visit,
        so that the workers are up before the first Run)."""
        self._ensure_thread()
        return self

    def _step(self) -> None:
        if self._executor is None:
            if time.monotonic() < self._retry_at:
                with self._lock:
                    waiting = bool(self._queue)
                if waiting:
                    self._fail_queued(f"the run pool could not start ({self._start_error}); "
                                      "tell the person hosting the app")
                return
            try:
                self._start_executor()
                self._start_error = None
            except Exception as exc:  # noqa: BLE001 - shown on every waiting job
                self._start_error = f"{type(exc).__name__}: {exc}"
                self._retry_at = time.monotonic() + RETRY_START_S
                log.error("the app's run pool could not start: %s", self._start_error)
                self._fail_queued(f"the run pool could not start ({self._start_error}); "
                                  "tell the person hosting the app")
                return
        now = time.time()
        self._reap()
        with self._lock:
            free = bool(self._queue) and len(self._running) < self._capacity
        # asked of the scheduler outside the lock: every page run takes that lock (its
        # refusal, its submit), and a busy or remote scheduler may take seconds to answer
        capacity = self._threads() if free else None
        with self._lock:
            if capacity is not None:
                self._capacity = capacity
            started = False
            while self._queue and len(self._running) < self._capacity:
                e = self._order_locked()[0]
                self._queue.remove(e)
                e.started = now
                self._tick += 1
                self._served[e.session] = self._tick
                e.future = self._submit(e)
                self._running.append(e)
                started = True
            if started or now - self._published >= PUBLISH_EVERY_S:
                self._publish_locked(now)
        if now - self._cleaned >= CLEANUP_EVERY_S:
            self._cleaned = now
            self.cleanup(now)

    def _submit(self, e: _Entry) -> Any:
        if self.config.pool == "threads":
            return self._executor.submit(self.work_fn, str(e.folder))
        return self._executor.submit(self.work_fn, str(e.folder), pure=False,
                                     key=f"ghmpc-app-{e.folder.name}-{uuid.uuid4().hex[:8]}")

    def _reap(self) -> None:
        with self._lock:
            finished = [e for e in self._running if e.future is not None and e.future.done()]
        for e in finished:
            try:
                e.future.result()
            except Exception as exc:  # noqa: BLE001 - the job fails, the pool goes on
                self._lost(e, exc)
            st = read_status(e.folder) or {}
            with self._lock:
                self._running.remove(e)
                if st.get("status") == jobs.DONE:
                    self._learn(st, e.controller)
            with contextlib.suppress(Exception):
                e.future.release()  # dask: drop the result from the cluster

    def _lost(self, e: _Entry, exc: BaseException) -> None:
        """The worker's task did not return: its process died, or the pool lost it."""
        st = read_status(e.folder) or {}
        if st.get("status") not in (None, *ACTIVE):
            return  # the worker wrote its end before it went
        name = type(exc).__name__
        if name in ("KilledWorker", "CommClosedError", "FutureCancelledError", "CancelledError"):
            why = (f"the worker process running it stopped unexpectedly ({name}: {exc}); the "
                   "run is lost, the other runs go on. Run it again; if it stops again, try a "
                   "shorter run (the worker may have hit its memory limit)")
        else:
            why = f"unexpected error in the run pool: {name}: {exc}"
        log.error("app run %s failed: %s", e.label, why)
        write_status(e.folder, {**st, "status": jobs.FAILED, "phase": jobs.FAILED, "error": why,
                                "finished": time.time(), "place": None,
                                "details": "".join(traceback.format_exception(exc))[-4000:]})

    def _fail_queued(self, why: str) -> None:
        with self._lock:
            failed, self._queue = self._queue, []
        for e in failed:
            write_status(e.folder, {"status": jobs.FAILED, "phase": jobs.FAILED, "error": why,
                                    "submitted": e.submitted, "finished": time.time()})

    def cleanup(self, now: float | None = None) -> list[Path]:
        """Remove the sessions untouched for ``config.keep_days``, except those with a job."""
        with self._lock:
            busy = {e.session for e in self._queue + self._running}
        return store.remove_old_sessions(self.config.keep_days, now=now, keep=busy)

    def close(self) -> None:
        """Stop the dispatcher and the workers (queued jobs stay queued on disk)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(10)
        self._stack.close()
        self._executor = None
        LIVE.discard(self)


def fail_orphans(reason: str = "the app server restarted before this run finished") -> int:
    """Mark the queued and running jobs on disk that no pool of this process holds as failed
    (a server that stopped while they waited or ran); returns how many."""
    sessions = store.data_dir() / "sessions"
    held = {e.folder for p in list(LIVE) for e in p._queue + p._running}
    n = 0
    for path in sessions.glob("*/runs/*/" + STATUS_FILE) if sessions.is_dir() else []:
        st = read_status(path.parent) or {}
        if st.get("status") in ACTIVE and path.parent not in held:
            write_status(path.parent, {**st, "status": jobs.FAILED, "phase": jobs.FAILED,
                                       "error": f"{reason}; run it again",
                                       "finished": time.time()})
            n += 1
    return n


#: Every pool of this process that is not closed (a cancel reaches the one that holds the job).
LIVE: weakref.WeakSet[Pool] = weakref.WeakSet()
#: The pools of this process by their settings (one in a server; tests change the settings).
POOLS: dict[AppConfig, Pool] = {}
_POOLS_LOCK = threading.Lock()


def get_pool(config: AppConfig | None = None) -> Pool:
    """This process's pool for ``config`` (default: the host's settings), made on first use;
    jobs left active on disk by an earlier server are marked failed then."""
    config = load_config() if config is None else config
    with _POOLS_LOCK:
        pool = POOLS.get(config)
        if pool is None:
            if not POOLS:
                atexit.register(close_pools)  # a local cluster's processes end with the server
            fail_orphans()
            pool = POOLS[config] = Pool(config)
        return pool


def close_pools() -> None:
    """Close every pool of this process (at exit: a local cluster's processes end with it)."""
    with _POOLS_LOCK:
        pools = list(POOLS.values())
        POOLS.clear()
    for pool in pools:
        pool.close()
