"""A dask worker preload of ``benchmarks/bench_app_load.py``: every task's wall and CPU seconds
in its worker, each written as it ends to ``$GHMPC_BENCH_RUNS_DIR/<pid>-<n>.json``.

The CPU seconds are the worker process's (user + system, :func:`time.process_time`) from the
moment the task starts executing to the moment it ends: with one thread a worker, as the app's
pool runs them, that is the run's own CPU and the little the worker's event loop spends
meanwhile (heartbeats, the status of the task). Loaded by ``dask worker --preload FILE`` (the
bench's own cluster) or ``distributed.worker.preload`` (the app server's local cluster); a
worker without ``GHMPC_BENCH_RUNS_DIR`` in its environment records nothing. Only the standard
library and distributed are imported (ghmpc only by :func:`probe`): the file is copied into
each worker's scratch folder and imported from there, as the module ``app_load_worker``, so
that the bench's ``Client.run(probe)`` finds :func:`probe` by name.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from distributed import Worker
from distributed.diagnostics.plugin import WorkerPlugin

#: The folder the records go to (set by the bench in the workers' environment).
RUNS_DIR_ENV = "GHMPC_BENCH_RUNS_DIR"
PLUGIN_NAME = "ghmpc-bench-run-clock"


class RunClock(WorkerPlugin):
    """Times each task from ``executing`` to its next state (``memory``, ``error``, ...)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.address = ""
        self.started: dict[Any, tuple[float, float]] = {}
        self.count = 0

    def setup(self, worker: Worker) -> None:
        self.address = str(worker.address)

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        if finish == "executing":
            self.started[key] = (time.time(), time.process_time())
        elif start == "executing" and key in self.started:
            t_start, cpu_start = self.started.pop(key)
            self.count += 1
            record = {"key": str(key), "state": finish, "t_start": t_start,
                      "t_end": time.time(), "cpu_s": time.process_time() - cpu_start,
                      "pid": os.getpid(), "worker": self.address}
            name = f"{os.getpid()}-{self.count}.json"
            tmp = self.folder / f".{name}.tmp"
            try:
                tmp.write_text(json.dumps(record))
                os.replace(tmp, self.folder / name)
            except OSError:  # the bench has gone (its folder with it): nothing to record
                pass


def probe(dask_worker: Any = None) -> dict[str, Any]:
    """Run on each worker (``Client.run``): where it imports ghmpc from, where it looks for
    the compile cache and what is in it, its nice value, and whether the run clock is on."""
    import sys

    import ghmpc
    from ghmpc.ocp import codegen

    cache = codegen.cache_dir()
    plugins = getattr(dask_worker, "plugins", None) or {}
    return {"ghmpc": str(Path(ghmpc.__file__).resolve()), "version": ghmpc.__version__,
            "python": sys.executable, "cache_dir": str(cache),
            "cache_files": len(list(cache.glob("*"))) if cache.is_dir() else 0,
            "nice": os.getpriority(os.PRIO_PROCESS, 0), "run_clock": PLUGIN_NAME in plugins,
            "runs_dir": os.environ.get(RUNS_DIR_ENV)}


async def dask_setup(worker: Any) -> None:
    folder = os.environ.get(RUNS_DIR_ENV)
    if folder and isinstance(worker, Worker):
        await worker.plugin_add(RunClock(folder), name=PLUGIN_NAME)
