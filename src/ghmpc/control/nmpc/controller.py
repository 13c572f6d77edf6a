"""The economic NMPC controller (docs/control.md, "Economic NMPC"): each step it solves the
economic OCP (:mod:`ghmpc.control.nmpc.problem`) from the measured state over the forecast,
warm-started by shifting the previous plan, down the solve ladder
(:mod:`ghmpc.control.nmpc.ladder`), and applies the plan's first input; when no rung gives a
plan it applies the shifted previous plan, counted and logged, never silently. It reports the
plan's shadow prices and first-interval terms.

``solver="hpipm"`` (default) is the structured SQP with HPIPM QPs (:mod:`ghmpc.ocp.sqp`),
started from a converged IPOPT solve and handing the steps it does not converge to IPOPT;
``solver="ipopt"`` is IPOPT with MUMPS alone (:mod:`ghmpc.control.nmpc.solvers`); ``fatrop``
and ``sqp`` (CasADi's sqpmethod) are there for comparison. No solver has a CPU-time cap;
every return status is checked.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ghmpc.control.base import Decision, Economics, Forecast, Limits
from ghmpc.control.ledger import Ledger
from ghmpc.control.nmpc.ladder import Counters, SolveLadder
from ghmpc.control.nmpc.problem import EconomicOCP, economic_ocp
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.control.scaling import SCALING
from ghmpc.errors import ParameterError, check_range
from ghmpc.model.model import N_X, GreenhouseModel
from ghmpc.ocp.transcription import RADAU3, lagrange_values

log = logging.getLogger(__name__)


@dataclass
class EconomicMPC:
    """Economic NMPC controller (implements :class:`ghmpc.control.base.Controller`)."""

    model: GreenhouseModel
    settings: MPCSettings = field(default_factory=MPCSettings)
    economics: Economics = field(default_factory=Economics)
    limits: Limits = field(default_factory=Limits)
    #: input bounds [%], one per actuator; None: 0 and 100 % for each of the model's
    u_min: tuple[float, ...] | None = None
    u_max: tuple[float, ...] | None = None
    name: str = "nempc"
    #: the ledger the objective is built from; a variant may price more stage signals
    #: (:data:`~ghmpc.control.ledger.STAGE_SIGNALS`), which the forecast then supplies
    ledger_class: type[Ledger] = field(default=Ledger, repr=False)

    def __post_init__(self) -> None:
        lower, upper = self.model.input_bounds
        self.u_min = tuple(lower) if self.u_min is None else self.u_min
        self.u_max = tuple(100.0 for _ in upper) if self.u_max is None else self.u_max
        for j in range(self.model.n_u):
            check_range(f"u_min[{j}]", self.u_min[j], 0, 100, unit="%")
            check_range(f"u_max[{j}]", self.u_max[j], self.u_min[j], 100, unit="%")
        #: the steps of dt the horizon covers (its forecast is one row more)
        self.horizon = self.settings.span_steps
        t0 = time.perf_counter()
        self.ocp: EconomicOCP = economic_ocp(self.model, self.settings, self.economics,
                                             self.limits, self.u_min, self.u_max,
                                             self.ledger_class)
        self.counters = Counters()
        self.ladder = SolveLadder(self.ocp, self.counters)
        self.build_time_s = time.perf_counter() - t0
        self._warm: dict[str, np.ndarray] | None = None
        self._u_prev = np.zeros(self.model.n_u)

    def wait_compiled(self) -> None:
        """Until every library this controller compiles in the background is in the compile
        cache (the IPOPT start's derivatives are otherwise waited for at the first step)."""
        self.ladder.wait_compiled()

    # ------------------------------------------------------------------ views
    @property
    def ledger(self) -> Ledger:
        """The ledger the objective is built from (:mod:`ghmpc.control.ledger`)."""
        return self.ocp.ledger

    @property
    def solver(self) -> Any:
        """The settings' solver (a CasADi ``nlpsol``, or the structured SQP)."""
        return self.ladder.solver

    @property
    def derivatives(self) -> str:
        """How the solvers' derivatives are evaluated (the report's "MPC derivatives")."""
        return self.ladder.derivatives

    @property
    def stats(self) -> dict[str, int]:
        """:attr:`counters` as a dict (what the closed loop records)."""
        return self.counters.as_dict()

    def predict(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The MPC's own discrete model: the state after one interval from physical ``x`` with
        inputs ``u`` [%] and disturbance row ``d`` held (the RK4 map, or the Radau collocation
        equations solved by Newton's method). A plant that steps with this is the plant the
        MPC plans for, which the economic-consistency tests use."""
        z = SCALING.to_scaled(np.asarray(x, float))
        step = self.ocp.transcription.step(z, np.asarray(u, float) / 100.0, d)
        return SCALING.to_physical(step)

    def planned_states(self) -> np.ndarray | None:
        """The physical states ``x_0 … x_N`` of the last applied plan, (N + 1, 11), or None
        before the first successful solve."""
        if self._warm is None:
            return None
        lay = self.ocp.layout
        return np.vstack([SCALING.to_physical(self._warm["x"][lay.z(k)][:N_X])
                          for k in range(lay.n + 1)])

    def _grid(self, k: int) -> tuple[int, ...]:
        """The grid of the solve at step ``k`` (:meth:`MPCSettings.grid_at`)."""
        return self.settings.grid_at(k) if self.ocp.multirate else self.ocp.grid

    @property
    def _kept_end(self) -> int:
        """The plan's last intervals a warm start keeps at the horizon's end
        (:attr:`MPCSettings.warm_end`, at most N - 1); none on a day-ahead horizon."""
        return 0 if self.ocp.multirate else min(self.settings.warm_end, self.settings.horizon - 1)

    @property
    def _shifted_stages(self) -> int | None:
        """The stages a warm start shifts by one: a day-ahead horizon's fine ones, whose
        coarse stages, a step later, are nearly where they were; else all but the kept end,
        or all (None)."""
        if self.ocp.multirate:
            return self.settings.horizon
        return self.settings.horizon - self._kept_end if self._kept_end else None

    def _shifted_warm(self, k: int | None = None) -> dict[str, np.ndarray]:
        """The previous plan and its multipliers one step on, to the solve at step ``k``
        (docs/control.md, "Economic NMPC", item "Warm start"): shifted by one interval, the
        last of the shifted stages repeated; the plan's kept end stays at the horizon's end,
        its states moved by the plan's drift over the repeated interval, so that they join
        it. A day-ahead horizon on a fixed coarse grid: :meth:`_shifted_fixed`."""
        assert self._warm is not None
        if k is not None and self.ocp.multirate and self.settings.coarse_grid == "fixed":
            shifted = self._shifted_fixed(self._grid(k - 1), self._grid(k))
            if shifted is not None:
                return shifted
        lay, stages = self.ocp.layout, self._shifted_stages
        out = self._shift_plan(stages)
        if self._kept_end and stages is not None:
            old = self._warm["x"]
            # the repeated stage starts where its copy ended: every later state by as much
            drift = old[lay.z(stages)][:N_X] - old[lay.z(stages - 1)][:N_X]
            self._move_states(out["x"], drift, stages - 1, stages - 1)
        return out

    def _shift_plan(self, stages: int | None) -> dict[str, np.ndarray]:
        """The previous plan and its multipliers shifted by one stage (:func:`_shift`)."""
        assert self._warm is not None
        block = self.ocp.layout.nz + self.ocp.layout.nw_stage
        return {key: _shift(val, block if key != "lam_g" else self.ocp.ng_stage, stages)
                for key, val in self._warm.items()}

    def _move_states(self, x: np.ndarray, drift: np.ndarray, first_state: int,
                     first_points: int) -> None:
        """``drift`` added, in place, to the states of ``x`` from node ``first_state`` to the
        horizon's end and to the collocation states of the stages from ``first_points`` on."""
        lay = self.ocp.layout
        points = lay.n_coll // N_X
        for k in range(first_state, lay.n + 1):
            start = lay.z(k).start
            x[start: start + N_X] += drift
        if points:  # collocation (none for shooting)
            for k in range(first_points, lay.n):
                coll = lay.w(k).start + lay.collocation.start
                x[coll: coll + lay.n_coll] += np.tile(drift, points)

    def _shifted_fixed(self, before: tuple[int, ...], now: tuple[int, ...]
                       ) -> dict[str, np.ndarray] | None:
        """The previous plan on the grid ``before`` moved to the next step's grid ``now``, both
        with the coarse intervals fixed in time (:attr:`MPCSettings.coarse_grid`); None if
        ``now`` does not follow ``before``. The fine stages shift by one. Where the first
        coarse interval was longer than one step, its first step becomes the last fine
        interval and the rest of it the first coarse one: their states are its collocation
        polynomial's at their points, every later stage stays as it was. Where it was one
        step, every stage shifts by one and the last is repeated, its states moved by the
        plan's drift over it."""
        assert self._warm is not None
        lay, fine = self.ocp.layout, self.settings.horizon
        n, nu = lay.n, lay.nu
        first = before[fine]  # the old first coarse interval's length, in steps of dt
        old = self._warm
        if first == 1:
            out = self._shift_plan(None)
            xo = old["x"]
            self._move_states(out["x"], xo[lay.z(n)][:N_X] - xo[lay.z(n - 1)][:N_X], n, n - 1)
            return out
        if now[fine] != first - 1:
            return None
        out = self._shift_plan(fine)
        x, xo = out["x"], old["x"]
        points = lay.n_coll // N_X
        coll = lay.collocation
        # the old first coarse interval's polynomial through its start, collocation points
        # and end, on its own time (0 at its start, 1 at its end)
        nodes = (0.0,) + RADAU3[:points] + (1.0,)
        values = np.vstack([xo[lay.z(fine)][:N_X]]
                           + [xo[lay.w(fine)][coll][i * N_X: (i + 1) * N_X]
                              for i in range(points)]
                           + [xo[lay.z(fine + 1)][:N_X]])

        def at(t: float) -> np.ndarray:
            return np.asarray(lagrange_values(nodes, t) @ values)

        cut = 1.0 / first  # where its first step ends
        last = fine - 1  # the new last fine interval
        x[lay.z(last)] = xo[lay.z(fine)]
        w_last, w_first = lay.w(last).start, lay.w(fine).start
        x[w_last: w_last + nu] = xo[lay.w(fine)][:nu]
        z_f = lay.z(fine)
        x[z_f.start: z_f.start + N_X] = at(cut)
        if lay.nz > N_X:  # the input before the first coarse interval: the last fine one's
            x[z_f.start + N_X: z_f.stop] = xo[lay.w(fine)][:nu]
        for i, tau in enumerate(RADAU3[:points]):
            a = w_last + coll.start + i * N_X
            x[a: a + N_X] = at(tau * cut)
            b = w_first + coll.start + i * N_X
            x[b: b + N_X] = at(cut + tau * (1.0 - cut))
        # a stage's terms are per its length (its costs, its rows' multipliers; the rows that
        # carry the previous input excepted): the shortened interval's multipliers shrink
        ng = self.ocp.ng_stage
        head = lay.nz - N_X
        out["lam_g"][fine * ng + head: (fine + 1) * ng] *= 1.0 - cut
        out["lam_x"][lay.w(fine)] *= 1.0 - cut
        return out

    def describe_horizon(self) -> str:
        """The horizon's grid in words (:meth:`MPCSettings.describe_grid`), for reports."""
        return self.settings.describe_grid()

    # ------------------------------------------------------------------ controller protocol
    def reset(self, x0: np.ndarray, u_prev: np.ndarray) -> None:
        """Forget the warm start; the next solve starts from ``x0`` held and ``u_prev``."""
        self._warm = None
        self._u_prev = np.asarray(u_prev, float).copy()
        self.counters = self.ladder.counters = Counters()
        if hasattr(self.ladder.solver, "last_iter"):  # the same run whatever ran before it
            self.ladder.solver.last_iter = 0

    def decide(self, k: int, x: np.ndarray, forecast: Forecast) -> Decision:
        """Solve the OCP from state ``x`` with the forecast for the next N intervals."""
        ocp, span = self.ocp, self.horizon
        D = np.asarray(forecast.disturbances, float)
        if D.shape[0] < span + 1:
            raise ParameterError("forecast length", D.shape[0],
                                 f"at least the horizon's steps + 1 = {span + 1} rows")
        z0 = ocp.state_variable(SCALING.to_scaled(x), self._u_prev / 100.0)
        signals = ocp.ledger.stage_params
        S = signals.pack({name: forecast.signal(name) for name in signals.names}, span)
        grid = self._grid(k)
        D, S = ocp.stage_data(D[: span + 1], S, grid)
        p = ocp.params.pack(z0, D.T, S, self._u_prev / 100.0)
        if not np.all(np.isfinite(p)):
            return self._fallback(k, "NaN in forecast or state", 0.0, 0.0, 0)
        lay = ocp.layout
        lbw, ubw = ocp.lbw.copy(), ocp.ubw.copy()
        lbw[lay.z(0)] = z0
        ubw[lay.z(0)] = z0
        args: dict[str, object] = {"p": p, "lbx": lbw, "ubx": ubw, "lbg": ocp.lbg,
                                   "ubg": ocp.ubg}
        if self._warm is None:
            args["x0"] = ocp.initial_guess(z0, D, self._u_prev, grid=grid)
        else:
            shifted = self._shifted_warm(k)
            w0 = shifted["x"]
            w0[lay.z(0)] = z0
            args["x0"] = w0
            if self.settings.solver != "ipopt":
                args["lam_x0"] = shifted["lam_x"]
                args["lam_g0"] = shifted["lam_g"]
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        out = self.ladder.solve(args, self._warm is not None,
                                lambda: ocp.initial_guess(z0, D, self._u_prev, grid=grid))
        wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
        if not out.usable or out.sol is None:
            return self._fallback(k, out.status, wall, cpu, out.iterations)
        sol = out.sol
        wopt = np.array(sol["x"]).ravel()
        self._warm = {"x": wopt, "lam_x": np.array(sol["lam_x"]).ravel(),
                      "lam_g": np.array(sol["lam_g"]).ravel()}
        u = np.clip(wopt[lay.w(0)][:self.model.n_u] * 100.0, self.u_min, self.u_max)
        u[ocp.inactive] = 0.0
        self._u_prev = u.copy()
        # converged: the stated tolerance met; an acceptable-level iterate or one at the
        # iteration cap is applied but counted apart (kpis.json "suboptimal_applied")
        converged = out.ok and out.status.startswith("Solve_Succeeded")
        info = {"objective": float(sol["f"]), **self.ladder.kkt_residuals(),
                **ocp.shadow_prices(np.array(sol["lam_g"]).ravel(), wopt, D[0],
                                    self.model.geometry.volume, S[:, 0]),
                **ocp.first_interval_terms(wopt, D[0], S[:, 0])}
        return Decision(u=u, status=out.status, converged=converged, solve_time_s=wall,
                        cpu_time_s=cpu, iterations=out.iterations, info=info)

    def _fallback(self, k: int, status: str, wall: float, cpu: float, iters: int) -> Decision:
        """Apply the shifted previous plan (its input for this step), or hold the last input."""
        c = self.counters
        c.failures += 1
        c.fallbacks += 1
        lay = self.ocp.layout
        if self._warm is not None:
            plan = self._warm["x"]
            u = np.clip(plan[lay.w(1)][:self.model.n_u] * 100.0, self.u_min, self.u_max)
            self._warm = self._shifted_warm(k)
        else:  # hold the last input, within the bounds (a u0 outside them made every later
            # step infeasible under a rate limit)
            u = np.clip(self._u_prev, self.u_min, self.u_max)
        u[self.ocp.inactive] = 0.0
        n, shown = c.fallbacks, self.settings.fallback_warnings
        what = "the shifted previous plan" if self._warm is not None else "the last input held"
        # the first few and then every 100th: a hard 15-day run has hundreds, each one in the
        # trajectory's solver_status and counted in the report
        level = logging.WARNING if n <= shown or n % 100 == 0 else logging.DEBUG
        log.log(level, "MPC step %d: solver status %r; applying %s (fallback %d of this run%s)",
                k, status, what, n,
                f"; the first {shown} and every 100th are shown" if n == shown else "")
        self._u_prev = u.copy()
        return Decision(u=u, status=status, converged=False, solve_time_s=wall, cpu_time_s=cpu,
                        iterations=iters, fallback=True)

    # ------------------------------------------------------------------ persistence (resume)
    def get_state(self) -> dict[str, np.ndarray]:
        """Warm start, previous input and the structured SQP's own history (the iterations
        of its last solve), for checkpoints."""
        out = {"u_prev": self._u_prev.copy()}
        if self._warm is not None:
            out.update({f"warm_{k}": v.copy() for k, v in self._warm.items()})
        last = getattr(self.ladder.solver, "last_iter", None)
        if last is not None:
            out["sqp_last_iter"] = np.array([last], np.int64)
        return out

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self._u_prev = np.asarray(state["u_prev"], float).copy()
        if "warm_x" in state:
            self._warm = {k: np.asarray(state[f"warm_{k}"], float).copy()
                          for k in ("x", "lam_x", "lam_g")}
        else:
            self._warm = None
        if "sqp_last_iter" in state and hasattr(self.ladder.solver, "last_iter"):
            self.ladder.solver.last_iter = int(np.asarray(state["sqp_last_iter"]).ravel()[0])


def _shift(vec: np.ndarray, block: int, stages: int | None = None) -> np.ndarray:
    """A stage-wise vector shifted by one stage of ``block`` entries, the last stage
    repeated; with ``stages``, only the first that many stages are shifted (the last of
    them repeated) and the others kept."""
    out = vec.copy()
    if stages is None:
        out[: -block] = vec[block:]
    else:
        out[: (stages - 1) * block] = vec[block: stages * block]
    return out


__all__ = ["EconomicMPC"]
