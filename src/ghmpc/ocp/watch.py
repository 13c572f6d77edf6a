"""Watching IPOPT's iterates (docs/control.md, "Economic NMPC", *Stalled solves*).

IPOPT returns its last iterate. On the faithful model, whose right-hand side switches between
regimes (``if_else`` Nusselt correlations, the day indicator, the stomatal VPD factor), a
solve can reach the kink of such a switch and cycle there: the objective stays put to seven
digits while the stationarity residual cannot fall below about 0.1 and the constraint
violation alternates between 1e-11 and 1e-5, until the iteration cap ends it on whichever
iterate came last. :class:`IterateWatch` is CasADi's ``iteration_callback`` of an IPOPT
instance: it keeps the best feasible iterate among the solve's last :data:`STALL_WINDOW` + 1
(the lowest objective among those that meet every bound and constraint within
``FEASIBLE_TOL``) and stops the solve once the objective has been flat over them with such an
iterate among them. The controller applies that iterate as a valid, suboptimal plan, counted
apart from the converged steps, instead of the last iterate or the shifted previous plan.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ghmpc.ocp.feasibility import FEASIBLE_TOL, max_violation

#: Iterations over which the objective must not move (beyond :data:`STALL_REL`) for a solve to
#: count as stalled. A converging warm-started solve takes 4-16 iterations in all, its
#: objective moving until the last few.
STALL_WINDOW = 10
#: Largest relative spread (of ``max(1, |f|)``) of the objective over the window of a stall.
STALL_REL = 1e-8


class IterationCallback(ca.Callback):
    """An ``iteration_callback`` of one IPOPT instance of an NLP with ``nx`` variables,
    ``ng`` constraints and ``np_`` parameters: IPOPT calls :meth:`observe` with each iterate
    (iteration 0 is the starting point), whose True stops the solve (IPOPT then reports
    ``User_Requested_Stop``)."""

    def __init__(self, nx: int, ng: int, np_: int, name: str) -> None:
        ca.Callback.__init__(self)
        self._dims = {"x": nx, "f": 1, "g": ng, "lam_x": nx, "lam_g": ng, "lam_p": np_}
        self.construct(name, {})

    # ---- casadi.Callback protocol
    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._dims[str(ca.nlpsol_out(i))], 1)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: Sequence[Any], res: Sequence[Any]) -> int:
        """The iterate as raw buffers, read in place and copied only where :meth:`observe`
        keeps it (a version converting all five vectors to numpy cost 0.45 ms an iteration
        against 0.11-0.13 ms, about 10 % of an IPOPT step against 2 %, in a probe); writes 1
        to stop."""
        x, f, g, lam_x, lam_g = (np.frombuffer(a, dtype=np.float64) for a in arg[:5])
        np.frombuffer(res[0], dtype=np.float64)[0] = 1.0 if self.observe(x, f, g, lam_x,
                                                                         lam_g) else 0.0
        return 0

    def observe(self, x: np.ndarray, f: np.ndarray, g: np.ndarray, lam_x: np.ndarray,
                lam_g: np.ndarray) -> bool:
        raise NotImplementedError


class StopWhen(IterationCallback):
    """Stops an IPOPT solve at the first iteration at which ``stop()`` is true (a signal
    received during a long solve), counts the iterations and tells ``report(iteration, f)``
    of each, if given (a long solve's progress)."""

    def __init__(self, nx: int, ng: int, np_: int, stop: Callable[[], object],
                 report: Callable[[int, float], None] | None = None) -> None:
        self.stop, self.report, self.iterations = stop, report, 0
        super().__init__(nx, ng, np_, "stop_when")

    def observe(self, x: np.ndarray, f: np.ndarray, g: np.ndarray, lam_x: np.ndarray,
                lam_g: np.ndarray) -> bool:
        if self.report is not None:
            self.report(self.iterations, float(f[0]))
        self.iterations += 1
        return bool(self.stop())


class IterateWatch(IterationCallback):
    """The ``iteration_callback`` of one IPOPT instance of an NLP with ``nx`` variables,
    ``ng`` constraints and ``np_`` parameters.

    :meth:`arm` before each solve (the bounds define feasibility); afterwards :attr:`best` is
    the best feasible iterate (``x``, ``f``, ``g``, ``lam_x``, ``lam_g``, ``iteration``,
    ``violation``) among the solve's last ``window + 1`` iterates, or ``None``, and
    :attr:`stalled` says whether the watch stopped the solve (IPOPT then reports
    ``User_Requested_Stop``). Only the last iterates count: where the solver settled, not an
    early feasible iterate far from the optimum (in the faithful 3-day quality run, IPOPT at
    its cap had applied the iterate of its third iteration)."""

    def __init__(self, nx: int, ng: int, np_: int, *, window: int = STALL_WINDOW,
                 rel: float = STALL_REL, tol: float = FEASIBLE_TOL,
                 near_tol: float | None = None) -> None:
        self.window, self.rel, self.tol = int(window), float(rel), float(tol)
        #: with a ``near_tol``, a stall also stops the solve when no iterate was feasible but
        #: one violated the constraints by at most ``near_tol`` (:attr:`nearest`, the one of
        #: least violation), for the caller to repair
        self.near_tol = near_tol
        self._bounds: tuple[np.ndarray, ...] | None = None
        self._recent: deque[dict[str, Any]] = deque(maxlen=self.window + 1)
        self.stalled = False
        #: the return status of the last solve (set by the caller)
        self.status = ""
        #: (objective, violation) of each iterate of the last solve
        self.history: list[tuple[float, float]] = []
        super().__init__(nx, ng, np_, "iterate_watch")

    # ---- the watch itself
    def arm(self, lbx: Any, ubx: Any, lbg: Any, ubg: Any) -> None:
        """Forget the last solve; the next one is judged against these bounds."""
        self._bounds = tuple(np.asarray(b, float).ravel() for b in (lbx, ubx, lbg, ubg))
        self._recent = deque(maxlen=self.window + 1)
        self.stalled, self.history, self.status = False, [], ""

    def violation(self, x: np.ndarray, g: np.ndarray) -> float:
        """The largest bound or constraint violation of an iterate (scaled units)."""
        if self._bounds is None:
            raise RuntimeError("IterateWatch.arm() must be called before a solve")
        return max_violation(x, g, *self._bounds)

    @property
    def best(self) -> dict[str, Any] | None:
        """The feasible iterate of lowest objective among the last ``window + 1``."""
        ok = [it for it in self._recent if it["violation"] <= self.tol]
        return min(ok, key=lambda it: it["f"]) if ok else None

    @property
    def nearest(self) -> dict[str, Any] | None:
        """With ``near_tol``: the least violated of the last ``window + 1`` iterates if its
        violation is within ``near_tol``."""
        if self.near_tol is None or not self._recent:
            return None
        it = min(self._recent, key=lambda it: it["violation"])
        return it if it["violation"] <= self.near_tol else None  # then it has its vectors

    def observe(self, x: np.ndarray, f: np.ndarray, g: np.ndarray, lam_x: np.ndarray,
                lam_g: np.ndarray) -> bool:
        """Record one iterate; True when the solve has stalled (the objective flat over the
        last ``window + 1`` iterates) with a feasible iterate among them (or, with
        ``near_tol``, a nearly feasible one)."""
        fx = float(np.asarray(f).ravel()[0])
        viol = self.violation(x, g) if np.isfinite(fx) else float("inf")
        self.history.append((fx, viol))
        entry: dict[str, Any] = {"f": fx, "iteration": len(self.history) - 1, "violation": viol}
        if viol <= max(self.tol, self.near_tol or self.tol):  # a candidate: keep its vectors
            entry.update(x=np.array(x), g=np.array(g), lam_x=np.array(lam_x),
                         lam_g=np.array(lam_g))
        self._recent.append(entry)
        if len(self._recent) <= self.window or (self.best is None and self.nearest is None):
            return False
        last = [it["f"] for it in self._recent]
        if not all(np.isfinite(last)):
            return False
        self.stalled = max(last) - min(last) <= self.rel * max(1.0, abs(fx))
        return self.stalled

    def solution(self) -> dict[str, ca.DM]:
        """The best feasible iterate in the form of an ``nlpsol`` result."""
        best = self.best
        if best is None:
            raise RuntimeError("no feasible iterate among the last ones")
        return {k: ca.DM(best[k]) for k in ("x", "f", "g", "lam_x", "lam_g")}


__all__ = ["STALL_REL", "STALL_WINDOW", "IterateWatch", "IterationCallback", "StopWhen"]
