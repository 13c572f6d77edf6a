"""Execution of a list of tasks: serially in this process, on a dask ``LocalCluster`` of
processes (``n_workers`` workers, one thread each), or on an existing cluster (``scheduler``
address). Results are handed to a callback as each task finishes; SIGINT/SIGTERM stop the
tasks and close a local cluster (docs/reliability.md)."""

from __future__ import annotations

import contextlib
import logging
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from ghmpc import interrupt
from ghmpc.errors import GhmpcError, ParameterError

log = logging.getLogger(__name__)

#: Seconds to wait for an existing dask scheduler to answer (``--connect-timeout``).
CONNECT_TIMEOUT_S = 5.0
#: Address schemes of a dask scheduler.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")
#: Seconds between two looks at the running tasks (and at a pending Ctrl-C).
POLL_S = 0.2
#: The dask settings of a local cluster's workers (docs/experiments.md, "Workers").
#: ``MALLOC_TRIM_THRESHOLD_``: dask's nannies set it to 64 KiB before starting a worker, which
#: also switches off glibc's adaptive mmap threshold, so every allocation above 128 KiB is an
#: mmap and a munmap with fresh page faults: the app's 1-day NMPC run took 14.7 s in such a
#: worker against 10.2 s in a worker without it (benchmarks/bench_startup.py).
#: ``profile``: the worker's statistical profiler samples the running task's stack every
#: 10 ms under the GIL; the runs are profiled with ``benchmarks/`` scripts, not by dask.
WORKER_CONFIG: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
}


class SchedulerError(GhmpcError, RuntimeError):
    """An existing dask scheduler (``--scheduler``) did not answer."""


def check_scheduler_address(address: str) -> str:
    """``address`` if it reads as a dask scheduler address (``tcp://HOST:PORT``), else a
    :class:`~ghmpc.errors.ParameterError`."""
    from urllib.parse import urlsplit

    allowed = "an address such as tcp://HOST:PORT (schemes: " + ", ".join(SCHEDULER_SCHEMES) + ")"
    try:
        parts = urlsplit(str(address))
        port = parts.port
    except ValueError:
        raise ParameterError("--scheduler", address, allowed) from None
    if parts.scheme not in SCHEDULER_SCHEMES or not parts.hostname or (
            parts.scheme != "inproc" and port is None):
        raise ParameterError("--scheduler", address, allowed)
    return str(address)


def check_scheduler(address: str, connect_timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Connect to the scheduler at ``address`` and disconnect: a :class:`SchedulerError` within
    ``connect_timeout`` seconds when nothing answers, before any file is written."""
    with dask_client(address, connect_timeout=connect_timeout):
        pass


#: A task's key: a tuple naming what it runs (e.g. ``("faithful", "nempc")``), or text.
TaskKey = tuple[str, ...] | str


@dataclass(frozen=True)
class Task:
    """One unit of work: ``func(**kwargs)`` (importable, picklable), higher priority first.
    ``key`` names it: a tuple of its coordinates in a grid (or text), unique among the tasks."""

    key: TaskKey
    func: Callable[..., Any]
    kwargs: dict[str, Any] = field(default_factory=dict)
    priority: int = 0


@dataclass
class Outcome:
    task: Task
    ok: bool
    value: Any = None
    error: str = ""
    error_type: str = ""


def _call(func: Callable[..., Any], kwargs: dict[str, Any]) -> Any:
    return func(**kwargs)


@contextlib.contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (an ignored signal stays ignored in a child):
    a Ctrl-C in a terminal reaches the whole process group, and each worker printed a
    ``KeyboardInterrupt`` traceback while this process stopped the cluster. A Ctrl-C while the
    cluster starts (a few seconds) is lost."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int = 2, *, processes: bool = True,
                connect_timeout: float = CONNECT_TIMEOUT_S) -> Iterator[Any]:
    """A dask ``Client``: on ``scheduler`` (``tcp://HOST:PORT``) if given, else on a new
    ``LocalCluster`` of ``workers`` worker processes with one thread each, on 127.0.0.1 and
    without a dashboard, configured by :data:`WORKER_CONFIG`. The cluster is closed on exit,
    also on an exception or a Ctrl-C; an existing cluster is left running. A scheduler that does not answer within
    ``connect_timeout`` seconds is a :class:`SchedulerError`."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the installed extras
        raise GhmpcError("parallel runs need the 'sweep' extra: pip install 'ghmpc[sweep]'") from exc
    if scheduler:
        check_scheduler_address(scheduler)
        timeout = float(connect_timeout)
        if not 0 < timeout <= 600:
            raise ParameterError("--connect-timeout", connect_timeout, "a value in (0, 600] s")
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(
                f"no dask scheduler answered at {scheduler} within {timeout:g} s "
                f"({type(exc).__name__}); start it, correct --scheduler, raise "
                "--connect-timeout, or drop --scheduler to run on a local cluster") from None
        try:
            yield client
        finally:
            client.close()
        return
    if workers < 1:
        raise ParameterError("workers", workers, "at least 1 (0 runs serially without dask)")
    quiet = not logging.getLogger().isEnabledFor(logging.INFO)
    if quiet:  # the scheduler and nannies run in this process and log every connection at INFO
        for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core"):
            logging.getLogger(name).setLevel(logging.WARNING)
    import dask

    # set while the cluster lives: a worker started again after a crash or a restart reads
    # the settings of this process then
    with dask.config.set(WORKER_CONFIG):
        with _workers_ignore_sigint():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                                   host="127.0.0.1", dashboard_address=":0",
                                   silence_logs=logging.ERROR)
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


def execute(tasks: Sequence[Task], *, workers: int = 2, scheduler: str | None = None,
            processes: bool = True,
            on_result: Callable[[Outcome], None] | None = None,
            progress: Any = None,
            connect_timeout: float = CONNECT_TIMEOUT_S) -> list[Outcome]:
    """Run ``tasks``; call ``on_result`` as each finishes; return the outcomes in task order.

    ``workers=0`` (and no ``scheduler``) runs them one after the other in this process, highest
    priority first. A task that raises is an outcome with ``ok=False`` and the error text; the
    other tasks go on. ``progress`` (a :class:`ghmpc.progress.TaskProgress`) hears of every
    finished task and is ticked while waiting. SIGINT/SIGTERM stop the tasks, close a local
    cluster and raise :class:`ghmpc.interrupt.RunInterrupted` (the outcomes recorded so far
    have been handed to ``on_result``).
    """
    outcomes: dict[TaskKey, Outcome] = {}
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ParameterError("task keys", keys, "unique keys")

    def record(o: Outcome) -> None:
        outcomes[o.task.key] = o
        if on_result is not None:
            on_result(o)
        if progress is not None:
            progress.update(len(outcomes), sum(not v.ok for v in outcomes.values()))

    if not tasks:
        return []
    if progress is not None:
        progress.start(len(tasks))
    if workers == 0 and not scheduler:
        for t in sorted(tasks, key=lambda t: -t.priority):
            interrupt.check()
            try:
                record(Outcome(t, True, _call(t.func, t.kwargs)))
            except Exception as exc:  # noqa: BLE001 - every failure is recorded, the rest go on
                record(Outcome(t, False, None, error_text(exc), type(exc).__name__))
        return [outcomes[k] for k in keys]
    with interrupt.deferred(), dask_client(scheduler, workers, processes=processes,
                                           connect_timeout=connect_timeout) as client:
        suffix = uuid.uuid4().hex[:8]  # keys unique on a shared scheduler
        pending = sorted(tasks, key=lambda t: -t.priority)
        futures: dict[Any, Task] = {}

        def submit_next() -> None:
            t = pending.pop(0)
            fut = client.submit(_call, t.func, t.kwargs, key=f"{key_text(t.key)}-{suffix}",
                                pure=False, priority=t.priority)
            futures[fut] = t

        # Hand out only as many tasks as there are worker threads, and the next one when one
        # finishes: submitted all at once, tasks of unknown length are spread over the workers
        # up front, and a worker that finishes its share early idles while another still has
        # a queue (observed: 30 min of one idle worker in the 15-day table).
        for _ in range(min(max(1, _threads(client)), len(pending))):
            submit_next()
        while futures:
            # polled rather than blocking in as_completed, so that a Ctrl-C is seen at once
            interrupt.check()
            finished = [f for f in futures if f.done()]
            if not finished:
                if progress is not None:
                    progress.tick()
                time.sleep(POLL_S)
                continue
            for fut in finished:
                t = futures.pop(fut)
                try:
                    record(Outcome(t, True, fut.result()))
                except Exception as exc:  # noqa: BLE001 - a failed task (or a lost worker) is recorded
                    record(Outcome(t, False, None, error_text(exc), type(exc).__name__))
                fut.release()
            free = max(1, _threads(client)) - len(futures)
            for _ in range(min(max(free, 0), len(pending))):
                submit_next()
    return [outcomes[k] for k in keys]


def _threads(client: Any) -> int:
    """Worker threads of the cluster now (workers may join or leave an existing cluster)."""
    try:
        return int(sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - a scheduler that cannot answer: one task at a time
        return 1


def error_text(exc: BaseException, limit: int = 4000) -> str:
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    tb = "".join(traceback.format_tb(exc.__traceback__)[-3:]) if exc.__traceback__ else ""
    full = f"{text}\n{tb}".strip()
    return full[:limit]


def key_text(key: TaskKey) -> str:
    """A task key as text: a tuple's parts joined by ``/`` (``faithful/nempc``)."""
    return "/".join(map(str, key)) if isinstance(key, tuple) else str(key)


__all__ = ["CONNECT_TIMEOUT_S", "Outcome", "SchedulerError", "Task", "TaskKey",
           "check_scheduler", "check_scheduler_address", "dask_client", "error_text", "execute",
           "key_text"]
