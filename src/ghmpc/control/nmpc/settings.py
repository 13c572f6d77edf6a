"""Settings of the economic MPC (docs/control.md, "Economic NMPC")."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ghmpc.errors import ParameterError, check_range
from ghmpc.ocp.solvers import SQPOptions  # at run time: a scenario's options build it by name

#: Size of one slack unit per soft limit, in physical units (K, K, ppm, %RH): the slacks are
#: of order one in the NLP.
SLACK_UNIT: dict[str, float] = {"air_low": 1.0, "air_high": 1.0, "co2_high": 100.0,
                                "rh_high": 10.0}
SUCCESS = {"Solve_Succeeded", "Solved_To_Acceptable_Level", "Feasible_Point_Found"}

Transcription = Literal["multiple_shooting", "collocation"]
SolverName = Literal["ipopt", "fatrop", "sqp", "hpipm"]


#: The values of ``GHMPC_JIT`` that switch compiling on and off.
JIT_ON, JIT_OFF = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def jit_from_env() -> bool | None:
    """``GHMPC_JIT``: True (compile), False (do not), None (unset: whenever a compiler is found).

    Raises
    ------
    ParameterError
        For any other value, naming the accepted ones.
    """
    env = os.environ.get("GHMPC_JIT", "").strip().lower()
    if env in JIT_ON or env in JIT_OFF:
        return env in JIT_ON
    if env:
        raise ParameterError("GHMPC_JIT", env, f"one of {', '.join(JIT_ON + JIT_OFF)}, or unset")
    return None


#: The day-ahead horizon of the ``nempc-day`` league column and of the clairvoyant bound's
#: guide (docs/control.md, "A day-ahead horizon"). [h]
DAY_AHEAD_HOURS = 24.0


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the economic MPC.

    Parameters
    ----------
    horizon
        Number of intervals N of ``dt``. [-], 1..500
    dt
        Interval length (= sampling time). [s]
    horizon_hours
        A day-ahead horizon: after the N intervals of ``dt``, intervals of ``coarse_dt`` until
        the horizon reaches this many hours (the last one may end past it); 0: none, the
        horizon is the N intervals. Collocation only. [h], 0..168
    coarse_dt
        Length of the intervals beyond the first N of a day-ahead horizon, a whole multiple
        of ``dt``. [s]
    coarse_grid
        Where a day-ahead horizon's coarse intervals lie from one step to the next: ``fixed``
        (default): in time, their boundaries every ``coarse_dt`` from where the first step put
        them, so that the first coarse interval shortens by ``dt`` each step and, once it is
        a single ``dt``, joins the fine ones and the next coarse interval is added at the end
        (the horizon spans ``coarse_dt - dt`` less at most); ``sliding``: they begin where the
        fine ones end at every step (the horizon's span fixed).
    warm_end
        Intervals at the end of the previous plan that its warm start keeps at the end of the
        horizon instead of shifting them (its end arc, which the next plan has again); 0
        shifts the whole plan and repeats its last interval; at most ``horizon - 1`` are kept.
        Not used by a day-ahead horizon (see ``coarse_grid`` and docs/control.md, "A day-ahead
        horizon", for its warm start). [-]
    substeps
        RK4 steps per interval (multiple shooting).
    transcription
        ``multiple_shooting`` or ``collocation`` (Radau, degree 3).
    solver
        ``hpipm`` (default, the fast path: the structured SQP of :mod:`ghmpc.ocp.sqp`,
        started and backed up by IPOPT), ``ipopt`` (the reference path), ``fatrop`` or
        ``sqp`` (CasADi's sqpmethod).
    objective
        ``increment`` (ghmpc, C5) or ``faithful`` (the reference's, docs/control.md, "Economic NMPC").
    terminal_tail_s
        Duration over which the growth rate at the horizon end is rewarded; ``None`` = half
        the horizon, or 0 with a day-ahead horizon (:attr:`tail_s`). [s]
    move_penalty
        Penalty on input changes. [EUR per %² per step]
    rate_limit
        Largest input change per step, or ``None``. [% per step]
    slack_quadratic
        Small quadratic penalty on the soft-limit slacks, for numerics only (it keeps the
        slacks unique where a limit price is 0); the limits themselves are priced linearly by
        the ledger (:class:`~ghmpc.control.base.Limits`). [EUR per slack unit² per hour, the
        units being 1 K, 1 K, 100 ppm and 10 %RH]
    tol
        Solver tolerance.
    max_iter
        Iteration limit of one solve.
    jit
        Compile the stage derivatives with the system C compiler (faster solves; the library
        is cached by content hash). ``None`` (default): compile whenever a C compiler is
        found and the transcription is collocation (seconds to compile); RK4 shooting's stage
        Hessian takes minutes to compile, so it is compiled only with ``jit=True``. The
        environment variable ``GHMPC_JIT=0`` turns the default off (``1`` on). Which path
        ran is in :attr:`EconomicMPC.derivatives` and the run's report.
    """

    horizon: int = 30
    dt: float = 120.0
    horizon_hours: float = 0.0
    coarse_dt: float = 3600.0
    coarse_grid: Literal["fixed", "sliding"] = "fixed"
    warm_end: int = 1
    substeps: int = 1
    transcription: Transcription = "collocation"
    solver: SolverName = "hpipm"
    objective: Literal["increment", "faithful"] = "increment"
    terminal_tail_s: float | None = None
    move_penalty: float = 1e-6
    rate_limit: float | None = None
    slack_quadratic: float = 0.01
    tol: float = 1e-6
    max_iter: int = 80
    jit: bool | None = None
    #: ``stagewise``: derivatives assembled from one stage's (compiled with ``jit``); ``expanded``:
    #: CasADi differentiates the expanded NLP; ``None``: stage-wise with ``jit``, else expanded
    #: (the faster choice of each, measured). fatrop always differentiates itself.
    derivatives: Literal["stagewise", "expanded"] | None = None
    hessian: Literal["exact", "limited-memory"] = "exact"
    verbose: bool = False
    #: Extra options passed to the solver plugin (e.g. ``{"mu_oracle": "probing"}`` for IPOPT).
    solver_options: dict[str, object] = field(default_factory=dict)
    #: The structured SQP's options (``hpipm``); ``None``: :class:`~ghmpc.ocp.solvers.SQPOptions`
    #: with ``tol`` as both tolerances and at most ``sqp_max_iter`` iterations.
    sqp: SQPOptions | None = None
    #: SQP iterations before the fast path hands a step to IPOPT: a warm-started solve
    #: converges in 1-5 (measured: none later in 240 steps), so more mean a hard step that
    #: IPOPT solves faster (a day at 500 g/m2: mean step 14.1 ms at 6 against 16.7 ms at 10)
    sqp_max_iter: int = 6
    #: Iterations of the warm-started IPOPT that takes over from the SQP (the start from the
    #: shifted guess that follows a failure keeps ``max_iter``). In two 5-day faithful runs at
    #: 500 g/m2 (with and without the CO2 cost), 266 of its 401 solves converged, 260 of them
    #: within 16 iterations and 6 within 30-53; the other 135 ran to the cap of 80, about
    #: 0.4 s each beyond 25 iterations (a start near the solution at a tiny barrier
    #: parameter that is not converging soon is trapped).
    handover_max_iter: int = 25
    #: Largest constraint violation of an SQP iterate that warm-starts the hand-over IPOPT,
    #: and of an iterate of the fast path's IPOPT solves that may be repaired when none was
    #: feasible (scaled units)
    handover_near: float = 1e-3
    #: A warm hand-over that stalls or reaches its cap: ``"any"`` applies its best feasible
    #: iterate, or else its least violated one repaired; ``"feasible"`` only the former; both
    #: without IPOPT from the shifted guess, which ``"off"`` runs as well
    salvage_warm: Literal["any", "feasible", "off"] = "any"
    #: Fallback steps of a run logged as warnings before only every 100th is (the others at
    #: DEBUG; all are in the trajectory's ``solver_status`` and the report's status counts)
    fallback_warnings: int = 5

    def __post_init__(self) -> None:
        if not isinstance(self.horizon, int | np.integer) or not 1 <= self.horizon <= 500:
            raise ParameterError("horizon", self.horizon, "a whole number of steps in [1, 500]")
        check_range("dt", self.dt, 1, 3600, unit="s")
        check_range("horizon_hours", self.horizon_hours, 0, 168, unit="h")
        if not isinstance(self.warm_end, int | np.integer) or self.warm_end < 0:
            raise ParameterError("warm_end", self.warm_end, "a whole number of intervals, at least 0")
        if self.coarse_grid not in ("fixed", "sliding"):
            raise ParameterError("coarse_grid", self.coarse_grid, "'fixed' or 'sliding'")
        if self.horizon_hours:
            check_range("coarse_dt", self.coarse_dt, self.dt, 86400, unit="s")
            ratio = self.coarse_dt / self.dt
            if abs(ratio - round(ratio)) > 1e-9:
                raise ParameterError("coarse_dt", self.coarse_dt,
                                     f"a whole multiple of dt = {self.dt:g} s")
            if self.transcription != "collocation":
                raise ParameterError("horizon_hours", self.horizon_hours, "0 with "
                                     f"{self.transcription}", "a day-ahead horizon needs "
                                     "collocation, whose intervals may be long")
        if not 1 <= int(self.substeps) <= 50:
            raise ParameterError("substeps", self.substeps, "a whole number in [1, 50]")
        if self.transcription not in ("multiple_shooting", "collocation"):
            raise ParameterError("transcription", self.transcription,
                                 "'multiple_shooting' or 'collocation'")
        if self.solver not in ("ipopt", "fatrop", "sqp", "hpipm"):
            raise ParameterError("solver", self.solver, "'hpipm', 'ipopt', 'fatrop' or 'sqp'")
        if self.derivatives not in (None, "stagewise", "expanded"):
            raise ParameterError("derivatives", self.derivatives, "'stagewise', 'expanded' or None")
        if self.hessian not in ("exact", "limited-memory"):
            raise ParameterError("hessian", self.hessian, "'exact' or 'limited-memory'")
        if self.objective not in ("increment", "faithful"):
            raise ParameterError("objective", self.objective, "'increment' or 'faithful'")
        if self.rate_limit is not None:
            check_range("rate_limit", self.rate_limit, 0, 100, low_open=True, unit="%/step")
        check_range("move_penalty", self.move_penalty, 0, 1.0)
        check_range("slack_quadratic", self.slack_quadratic, 0, 100.0)
        for name in ("max_iter", "sqp_max_iter", "handover_max_iter"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 1:
                raise ParameterError(name, value, "a whole number of iterations, at least 1")
        check_range("handover_near", self.handover_near, 0, 1.0, low_open=True)
        if self.salvage_warm not in ("any", "feasible", "off"):
            raise ParameterError("salvage_warm", self.salvage_warm, "'any', 'feasible' or 'off'")
        if not isinstance(self.fallback_warnings, int | np.integer) or self.fallback_warnings < 0:
            raise ParameterError("fallback_warnings", self.fallback_warnings,
                                 "a whole number, at least 0")

    @property
    def compiled(self) -> bool:
        """Whether the stage derivatives are to be compiled (``jit`` resolved)."""
        if self.jit is not None:
            return bool(self.jit)
        env = jit_from_env()
        if env is False:
            return False
        from ghmpc.ocp.codegen import find_compiler

        return find_compiler() is not None and (self.transcription == "collocation" or bool(env))

    @property
    def grid(self) -> tuple[int, ...]:
        """The length of each interval of the horizon, in steps of ``dt``: N ones, then (a
        day-ahead horizon) ``coarse_dt / dt`` for each coarse interval."""
        fine = (1,) * int(self.horizon)
        rest = self.horizon_hours * 3600.0 - self.horizon * self.dt
        if not self.horizon_hours or rest <= 1e-9:
            return fine
        steps = round(self.coarse_dt / self.dt)
        return fine + (steps,) * math.ceil(rest / self.coarse_dt - 1e-9)

    def grid_at(self, k: int) -> tuple[int, ...]:
        """The grid of the solve at step ``k`` of a run (:attr:`grid` at ``k = 0``): with a
        ``fixed`` coarse grid, the first coarse interval is ``coarse_dt / dt - k mod (coarse_dt
        / dt)`` steps of ``dt`` long."""
        grid = self.grid
        if self.coarse_grid != "fixed" or len(grid) <= self.horizon:
            return grid
        steps = grid[self.horizon]
        first = steps - int(k) % steps
        return grid[: self.horizon] + (first,) + grid[self.horizon + 1:]

    @property
    def multirate(self) -> bool:
        """Whether the horizon has intervals longer than ``dt``."""
        return len(self.grid) > self.horizon

    @property
    def n_intervals(self) -> int:
        """The horizon's intervals (stages of the OCP)."""
        return len(self.grid)

    @property
    def span_steps(self) -> int:
        """The steps of ``dt`` the horizon covers: the forecast it needs is one row more."""
        return sum(self.grid)

    def describe_grid(self) -> str:
        """The horizon's grid in words, for reports: ``30 x 120 s + 23 x 3600 s (up to 24.0 h,
        the coarse intervals fixed in time)``."""
        grid = self.grid
        parts = [f"{self.horizon} x {self.dt:g} s"]
        if self.multirate:
            parts.append(f"{len(grid) - self.horizon} x {self.coarse_dt:g} s")
        span = f"{self.span_steps * self.dt / 3600:.1f} h"
        if self.multirate and self.coarse_grid == "fixed":
            span = f"up to {span}, the coarse intervals fixed in time"
        return f"{' + '.join(parts)} ({span})"

    @property
    def tail_s(self) -> float:
        """``terminal_tail_s``, or by default half the horizon; a day-ahead horizon's default
        is 0: its plan's increments cover a day, and a growth rate credited for half of it at
        whatever hour the horizon ends biased the plans (docs/control.md, "A day-ahead
        horizon", with the runs that measured it)."""
        if self.terminal_tail_s is not None:
            return self.terminal_tail_s
        return 0.0 if self.multirate else 0.5 * self.horizon * self.dt


__all__ = ["DAY_AHEAD_HOURS", "JIT_OFF", "JIT_ON", "MPCSettings", "SLACK_UNIT", "SUCCESS",
           "SolverName", "Transcription", "jit_from_env"]
