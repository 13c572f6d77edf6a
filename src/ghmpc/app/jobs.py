"""Job states, snapshots for the page, phases by milestones, and the in-memory thread job.

The app's runs go through the run pool (:mod:`ghmpc.app.pool`: worker processes, a fair queue,
state on disk), which uses this module's :class:`JobSnapshot`, :func:`milestone_tracer`,
:func:`remaining_time` and :class:`Cancelled`. :class:`Job` is the older in-memory form: one
run in a daemon thread of this process, polled through :meth:`Job.snapshot`.

The worker never touches Streamlit: it updates a :class:`Job` under a lock and the page polls
:meth:`Job.snapshot`. Cancelling sets an event that the progress callback checks after every
step; it then raises :class:`Cancelled`, which unwinds the closed loop and is caught here.

Phases before the first step (loading data, building and compiling the controller, the first
solve) are seen through *milestones*: functions whose entry, in the worker thread only, sets the
phase. A trace function of that thread compares each called code object with the milestones'
(one set look-up per Python call; the target itself is not changed). It is removed when the
last milestone is entered (the closed loop): a trace function is called on every Python call,
and cost 1-2 s of a 12-s 1-day NMPC run measured. From there the progress callback tells the
phase: "running", then :data:`AFTER_STEPS` when the last step is done.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ghmpc.errors import GhmpcError

log = logging.getLogger(__name__)

#: States of a job.
QUEUED, RUNNING, DONE, FAILED, CANCELLED = "queued", "running", "done", "failed", "cancelled"
#: The phase once the last step is done (the run's milestones end with its closed loop).
AFTER_STEPS = "computing the KPIs and writing the run to disk"


class Cancelled(Exception):
    """Raised by the progress callback to stop a run the user cancelled."""


_Cancelled = Cancelled


@dataclass(frozen=True)
class JobSnapshot:
    """A consistent copy of a job's state for the page."""

    label: str
    status: str
    phase: str
    done: int
    total: int
    elapsed_s: float
    remaining_s: float | None
    error: str | None
    details: str | None
    cancelling: bool = False
    #: a queued job's place in the run pool's queue (1 = next), the queue's length and the
    #: expected wait [s] (:mod:`ghmpc.app.pool`)
    place: int | None = None
    queued: int = 0
    wait_s: float | None = None

    @property
    def fraction(self) -> float:
        return 0.0 if self.total <= 0 else min(1.0, self.done / self.total)

    @property
    def finished(self) -> bool:
        return self.status in (DONE, FAILED, CANCELLED)


@dataclass
class Job:
    """One run of ``target(progress=..., phase=...)`` in a daemon thread."""

    label: str
    target: Callable[..., Any]
    meta: dict[str, Any] = field(default_factory=dict)
    #: ``(function, phase text)``: entering the function in the worker sets the phase.
    milestones: Sequence[tuple[Callable[..., Any], str]] = ()
    status: str = QUEUED
    phase: str = "queued"
    done: int = 0
    total: int = 0
    result: Any = None
    error: str | None = None
    details: str | None = None
    started: float | None = None
    first_step: float | None = None
    finished_at: float | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _cancel: threading.Event = field(default_factory=threading.Event, repr=False)
    _thread: threading.Thread | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ control
    def start(self) -> Job:
        with self._lock:
            if self._thread is not None:
                return self
            self.started = time.monotonic()
            self.status, self.phase = RUNNING, "starting"
            self._thread = threading.Thread(target=self._work, name=f"ghmpc-run-{self.label}",
                                            daemon=True)
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Ask the run to stop after its current step (the snapshot says so at once)."""
        self._cancel.set()

    @property
    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the worker; True when it has finished."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.snapshot().finished

    # ------------------------------------------------------------------ worker side
    def _progress(self, done: int, total: int) -> None:
        now = time.monotonic()
        with self._lock:
            if self.first_step is None:
                self.first_step = now
                self.phase = "running"
            self.done, self.total = int(done), int(total)
            if done >= total:
                self.phase = AFTER_STEPS
        if self._cancel.is_set():
            raise _Cancelled()

    def _phase(self, text: str) -> None:
        with self._lock:
            self.phase = text
        if self._cancel.is_set():
            raise _Cancelled()

    def _tracer(self) -> Callable[..., Any] | None:
        return milestone_tracer(self.milestones, self._set_phase)

    def _set_phase(self, text: str) -> None:
        with self._lock:
            self.phase = text

    def _work(self) -> None:
        tracer = self._tracer()
        previous = sys.gettrace()
        if tracer is not None:
            sys.settrace(tracer)
        try:
            result = self.target(progress=self._progress, phase=self._phase)
        except _Cancelled:
            self._finish(CANCELLED, error=f"cancelled by the user after {self.done} of "
                                          f"{self.total} steps")
        except GhmpcError as exc:
            self._finish(FAILED, error=str(exc))
        except Exception as exc:  # noqa: BLE001 - anything else is shown, never crashes the page
            log.exception("run %s failed", self.label)
            self._finish(FAILED, error=f"unexpected error: {type(exc).__name__}: {exc}",
                         details=traceback.format_exc())
        else:
            with self._lock:
                self.result = result
            self._finish(DONE)
        finally:
            if tracer is not None:
                sys.settrace(previous)

    def _finish(self, status: str, error: str | None = None, details: str | None = None) -> None:
        with self._lock:
            self.status, self.error, self.details = status, error, details
            self.phase = status
            self.finished_at = time.monotonic()

    # ------------------------------------------------------------------ page side
    def snapshot(self) -> JobSnapshot:
        with self._lock:
            now = self.finished_at or time.monotonic()
            elapsed = 0.0 if self.started is None else now - self.started
            remaining: float | None = None
            cancelling = self.status == RUNNING and self._cancel.is_set()
            if self.status != RUNNING or cancelling:
                remaining = 0.0 if self.status == DONE else None
            else:
                remaining = remaining_time(now, self.first_step, self.done, self.total)
            phase = "cancelling: the run stops after the current step" if cancelling else self.phase
            return JobSnapshot(self.label, self.status, phase, self.done, self.total,
                               elapsed, remaining, self.error, self.details, cancelling)


def remaining_time(now: float, first_step: float | None, done: int, total: int) -> float | None:
    """Seconds left of a running job at its pace since the first step (None before two steps:
    the first callback comes after step 1, so the clock since then covers ``done - 1``)."""
    if first_step is None or done <= 1 or total <= 0:
        return None
    per_step = (now - first_step) / (done - 1)
    return max(0.0, per_step * (total - done))


def milestone_tracer(milestones: Sequence[tuple[Callable[..., Any], str]],
                     set_phase: Callable[[str], None]) -> Callable[..., Any] | None:
    """A trace function (``sys.settrace``) that calls ``set_phase(text)`` when one of the
    milestones' functions is entered, and hands every event on to the thread's previous trace
    function (a coverage tool's); None without milestones. Entering the last milestone puts
    the previous trace function back (see the module's text)."""
    codes = {getattr(fn, "__code__", None): text for fn, text in milestones}
    codes.pop(None, None)
    if not codes:
        return None
    last = getattr(milestones[-1][0], "__code__", None)
    previous = sys.gettrace()

    def trace(frame: Any, event: Any, arg: Any) -> Any:
        if event == "call":
            text = codes.get(frame.f_code)
            if text is not None:
                set_phase(text)
                if frame.f_code is last:  # the last milestone: the thread is not traced on
                    sys.settrace(previous)
        return previous(frame, event, arg) if previous is not None else None

    return trace


def format_seconds(seconds: float | None) -> str:
    """``1 min 05 s``-style duration; an em dash when unknown."""
    if seconds is None:
        return "—"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    m, s = divmod(s, 60)
    if m < 60:
        return f"{m} min {s:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"
