"""The clairvoyant bound (docs/control.md, "The clairvoyant bound"): the whole period as one
optimal control problem with perfect knowledge of the weather, the prices and the carbon
intensity, solved once by IPOPT (MUMPS) and played back to the plant.

The problem is the economic MPC's (:func:`~ghmpc.control.nmpc.problem.economic_ocp`: the
ledger's stage terms on the model's Radau collocation over every interval of ``dt``) with
the whole period as its horizon and the KPIs' net as its objective:

* every ledger term that the KPIs' net counts: crop increment, energy, the social cost of the
  emissions and the limit cost, whatever the scenario's objective switches (``co2_cost``,
  ``limit_cost``) and model variant (the real ``dt`` priced, never the reference's 300 s);
* no terminal value (the KPIs value the crop standing at the end, which the increments
  already add up to), no move penalty and no quadratic slack term, so the objective is the
  ledger's alone;
* the input bounds of the plant and the CO2 dosing stop, no rate limit.

A period longer than a window (:data:`WINDOW_S` kept and :data:`OVERLAP_S` beyond it, 1 day
and 1 day) is not solved from its first guess in one go (15 days at 120 s would take about
2,500 IPOPT iterations): the windows are solved one after the other, each from the state
the previous one planned at its start, and the kept part of each (all of the last) is
stitched into a plan of the whole period, which is a feasible point of the whole-period
problem (each window meets the same dynamics and bounds, and each starts where the previous
one ended). Every kept interval is thus planned with at least a day of the future in view,
as far as the day-ahead NMPC looks. On request (``polish``, default :data:`POLISH_MAX_ITER`,
none) one whole-period solve polishes the stitched plan, warm started at it and its stitched
multipliers with a small barrier parameter. The plan played back is the best by planned net
among the polish's result, the best feasible iterate the polish went through, the stitched
plan and the first guess (the guide's closed loop), each only if it meets the constraints
within :data:`PLAN_FEASIBLE_TOL` (:attr:`BoundSolution.plan` says which): the bound is never
below its guide.

:class:`ClairvoyantBound` is a controller (``bound`` in :mod:`ghmpc.control.registry`): the
closed loop hands it the plant's own series before the first step (:meth:`foresee`), it solves
at step 0 from the measured state and then applies its plan interval by interval, so the plant
simulated at ``dt`` by the normal closed loop makes the trajectory and the normal ledger scores
it. Its solve is an offline computation, not a controller's: its CPU time is not charged as
solver electricity (each decision's ``cpu_time_s`` is 0; the time is in :attr:`solution`).

How it is a bound: a causal controller on the same plant, input grid and bounds can earn at
most the clairvoyant optimum. The plan played back is a feasible input sequence, so its
realised net is at most that optimum: it estimates the bound from below, as a local optimum of
a nonconvex problem whose dynamics are the collocation of the plant's ODE (the realised and
the planned net differ by the discretisation error, recorded).
"""

from __future__ import annotations

import json
import logging
import resource
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ghmpc import interrupt
from ghmpc.control.base import Decision, Economics, Forecast, Limits
from ghmpc.control.closed_loop import Series
from ghmpc.control.nmpc.problem import EconomicOCP, economic_ocp
from ghmpc.control.nmpc.settings import DAY_AHEAD_HOURS, MPCSettings
from ghmpc.control.scaling import SCALING
from ghmpc.errors import GhmpcError, ParameterError
from ghmpc.model.model import GreenhouseModel
from ghmpc.ocp.feasibility import max_violation
from ghmpc.ocp.solvers import IpoptOptions, nlpsol
from ghmpc.ocp.watch import StopWhen
from ghmpc.sim.simulator import frame_states

log = logging.getLogger(__name__)

#: Most intervals one bound solves: 20 days at 120 s. 15 days took the league process from
#: 1.0 to 1.8 GB in its solve (docs/control.md, "The clairvoyant bound"), which fits any host
#: that runs the MPC; its time grows faster than the period.
MAX_INTERVALS = 14_400
#: IPOPT's iteration cap for the whole-period problem of a period that is not windowed, and
#: for each window.
MAX_ITER = 1000
#: A period longer than a window's :data:`WINDOW_S` and :data:`OVERLAP_S` is solved window by
#: window: each window keeps this much of its plan [s] ...
WINDOW_S = 86_400.0
#: ... and plans this much beyond it [s], so that the kept day does not end as if the world
#: did (no terminal value: without the overlap, a window's plan runs its stocks down). A day,
#: the day-ahead NMPC's horizon: with 6 h that controller earned 0.37 EUR more than the
#: bound on 15 market days (docs/control.md, "Long periods").
OVERLAP_S = 86_400.0
#: IPOPT's iteration cap for the whole-period polish of the stitched windows' plan; 0: no
#: polish. With a day's overlap the stitched plan is at the polished optimum or above it on 3
#: days, and a polish of 15 days ran to its cap of 200 iterations (940 s CPU) without a
#: better plan.
POLISH_MAX_ITER = 0
#: The polish's IPOPT options: warm started at the stitched plan and its multipliers with a
#: small barrier parameter (3 days of the market default: 43 iterations to the whole-period
#: optimum, against 132 from the stitched plan cold and 87 from the guide cold).
POLISH_IPOPT: dict[str, Any] = {
    "extra": {"warm_start_init_point": "yes", "mu_init": 1e-4,
              "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
              "warm_start_slack_bound_push": 1e-6}}
#: Largest constraint violation (scaled) of a plan whose planned net is trusted when the
#: played-back plan is chosen. A window that ends at IPOPT's acceptable level leaves the
#: stitched plan a violation of about 1e-5 (7.4e-6 and 9.8e-6 on 15 days of the two
#: presets); with a tighter tolerance that plan would give way to the guide's.
PLAN_FEASIBLE_TOL = 1e-4
#: The planned terms of each interval, in the order of :attr:`BoundSolution.terms` columns.
TERMS = ("crop", "energy", "emissions", "limit_cost")
#: How far ahead the economic MPC that guides the bound looks [h]: the league's day-ahead
#: NMPC's (``nempc-day``). The windows' local optimum lies near their first guess: guided by
#: the 1-hour NMPC's closed loop, the bound of 15 paper days is 1,972.45 EUR, below the
#: day-ahead NMPC's 1,974.68, and 1,979.82 guided by the day-ahead NMPC (docs/control.md,
#: "The clairvoyant bound").
GUIDE_HOURS = DAY_AHEAD_HOURS


#: How the realised net is a bound, for bound.json and the report.
HOW_A_BOUND = (
    "A causal controller on the same plant, input grid (one input per interval of dt, held "
    "over it) and input bounds earns at most the clairvoyant optimum of the whole period. "
    "This plan is one feasible input sequence of that problem: a local optimum, found by "
    "IPOPT (for a long period window by window, stitched), of a nonconvex NLP whose "
    "dynamics are the Radau collocation of the plant's ODE (or the initial guess, where "
    "that is better: played_back). "
    "Played back to the plant, its realised net is therefore at most the optimum: an "
    "estimate of the bound from below. A controller whose net exceeded it would show that "
    "the optimum found is not the global one.")
#: How a windowed period is solved, for bound.json.
WINDOWED = (
    "overlapping windows (solver windows: keep_intervals kept, overlap_intervals beyond), each "
    "from the state the previous one planned at its start and started from the previous "
    "window's plan over the overlap and the initial guess after it; their kept parts "
    "stitched into a feasible point of the whole-period problem (stitched_planned_net_eur), "
    "with their multipliers, and, if polish_iterations is above 0, polished by one "
    "warm-started whole-period IPOPT solve of at most that many iterations (polish_status)")
#: What the played-back plan can be, for bound.json.
PLANS = ("the best by planned net of those that meet the constraints within "
         f"{PLAN_FEASIBLE_TOL:g}: solved (the last solve's result), best_iterate (the best "
         "feasible iterate of a solve that did not converge), stitched (the windows') and "
         "guide (the initial guess, the economic MPC's closed loop); every one is a feasible "
         "input sequence on dt")
#: Why the bound's CPU time is not charged, for bound.json and the report.
SOLVER_ENERGY = (
    "The bound's solve is an offline computation, not a controller's: its CPU time is not "
    "charged as solver electricity (each step's cpu_time_s is 0, so energy_solver is 0); "
    "every controller it is compared with pays its own, so the comparison favours none.")


def bound_settings(dt: float, jit: bool | None = None, tol: float = 1e-6) -> MPCSettings:
    """The settings of the bound's OCP: IPOPT on Radau collocation at ``dt``, the ledger's
    objective alone (no terminal value, move penalty or slack quadratic)."""
    return MPCSettings(horizon=1, dt=dt, solver="ipopt", transcription="collocation",
                       objective="increment", terminal_tail_s=0.0, move_penalty=0.0,
                       slack_quadratic=0.0, tol=tol, max_iter=MAX_ITER, jit=jit)


def bound_economics(economics: Economics) -> Economics:
    """The economics of the bound's objective: every term of the KPIs' net."""
    return replace(economics, co2_in_objective=True, limit_cost_in_objective=True)


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far. [MB]"""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class BoundSolution:
    """The bound's plan and how it was found."""

    #: (n, n_u) inputs of the plan [%]
    u: np.ndarray
    #: (n, 4) the plan's ledger terms per interval [EUR], :data:`TERMS` order
    terms: np.ndarray
    #: the OCP's objective value: minus the plan's net [EUR]
    objective: float
    status: str
    iterations: int
    wall_s: float
    cpu_s: float
    build_s: float
    peak_rss_mb: float
    n_variables: int
    n_constraints: int
    derivatives: str
    primal_infeasibility: float = float("nan")
    #: the process's peak resident memory before the solve [MB]
    rss_before_mb: float = float("nan")
    #: the net of the first guess as the OCP prices it [EUR]
    guess_net: float = float("nan")
    #: wall time of the closed loop that made the first guess (0: none) [s]
    guide_s: float = 0.0
    #: the horizon grid of the economic MPC whose closed loop made the first guess
    #: (:meth:`MPCSettings.describe_grid`; empty: none)
    guide: str = ""
    #: which plan is played back: ``solved`` (the whole-period solve's), ``stitched`` (the
    #: windows') or ``guide`` (the first guess's)
    plan: str = "solved"
    #: a windowed period's windows: their count, iterations, time, statuses and the polish's
    windows: dict[str, Any] = field(default_factory=dict)

    @property
    def planned_net(self) -> float:
        """The plan's net as the OCP predicts it (the crop as increments from the initial
        state). [EUR]"""
        return float(self.terms.sum())

    @property
    def converged(self) -> bool:
        return self.status == "Solve_Succeeded"

    def describe(self) -> dict[str, Any]:
        return {"objective_eur": self.objective, "planned_net_eur": self.planned_net,
                "solver_status": self.status, "converged": self.converged,
                "iterations": self.iterations, "solve_wall_s": self.wall_s,
                "solve_cpu_s": self.cpu_s, "build_s": self.build_s,
                "peak_rss_mb": self.peak_rss_mb, "rss_before_solve_mb": self.rss_before_mb,
                "guess_planned_net_eur": self.guess_net, "guide_wall_s": self.guide_s,
                "guide_horizon": self.guide, "variables": self.n_variables,
                "constraints": self.n_constraints, "derivatives": self.derivatives,
                "primal_infeasibility": self.primal_infeasibility,
                "plan": self.plan, "windows": self.windows,
                **{f"planned_{k}_eur": float(self.terms[:, j].sum())
                   for j, k in enumerate(TERMS)}}

    # a checkpoint holds arrays only (closed_loop._save_checkpoint)
    def to_arrays(self) -> dict[str, np.ndarray]:
        scalars = np.array([self.objective, self.iterations, self.wall_s, self.cpu_s,
                            self.build_s, self.peak_rss_mb, self.n_variables,
                            self.n_constraints, self.primal_infeasibility, self.rss_before_mb,
                            self.guess_net, self.guide_s])
        return {"u": self.u, "terms": self.terms, "scalars": scalars,
                "status": np.array(self.status), "derivatives": np.array(self.derivatives),
                "plan": np.array(self.plan), "windows": np.array(json.dumps(self.windows)),
                "guide": np.array(self.guide)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> BoundSolution:
        sc = np.asarray(a["scalars"], float)
        return cls(u=np.asarray(a["u"], float), terms=np.asarray(a["terms"], float),
                   objective=float(sc[0]), status=str(a["status"]), iterations=int(sc[1]),
                   wall_s=float(sc[2]), cpu_s=float(sc[3]), build_s=float(sc[4]),
                   peak_rss_mb=float(sc[5]), n_variables=int(sc[6]),
                   n_constraints=int(sc[7]), derivatives=str(a["derivatives"]),
                   primal_infeasibility=float(sc[8]), rss_before_mb=float(sc[9]),
                   guess_net=float(sc[10]), guide_s=float(sc[11]),
                   plan=str(a["plan"]) if "plan" in a else "solved",
                   windows=json.loads(str(a["windows"])) if "windows" in a else {},
                   guide=str(a["guide"]) if "guide" in a else "")


def bound_record(solved: dict[str, Any], kpis: dict[str, Any], crop_offset_eur: float
                 ) -> dict[str, Any]:
    """bound.json: the solve (``solved``, :attr:`ClairvoyantBound.stats` ``bound``), its
    control grid, the realised net of the run ``kpis`` against the plan's and how it is a
    bound. ``crop_offset_eur``: the value of the crop at the initial state less that of the
    seedlings bought, which the KPIs count and the plan's increments do not. [EUR]"""
    predicted = float(solved["planned_net_eur"]) + crop_offset_eur
    realised = float(kpis["net"])
    dt = float(solved["dt_s"])
    return {
        "net_eur": realised,
        "objective_eur": float(solved["objective_eur"]),
        "planned_net_eur": predicted,
        "realised_minus_planned_eur": realised - predicted,
        "realised_minus_planned_rel": (realised - predicted) / max(abs(predicted), 1.0),
        "solver": {k: solved[k] for k in (
            "solver_status", "converged", "iterations", "solve_wall_s", "solve_cpu_s",
            "build_s", "peak_rss_mb", "rss_before_solve_mb", "guess_planned_net_eur",
            "guide_wall_s", "guide_horizon", "variables", "constraints", "derivatives",
            "primal_infeasibility", "plan", "windows") if k in solved},
        "planned_terms_eur": {k: float(solved[f"planned_{k}_eur"]) for k in TERMS},
        "control_grid": {
            "dt_s": dt, "intervals": int(solved["intervals"]),
            "hours": int(solved["intervals"]) * dt / 3600.0,
            "inputs": "one per interval of dt, held over it (the plant's own grid)",
            "dynamics": "Radau IIA collocation, degree 3, one element per interval (the "
                        "economic MPC's transcription); the plant integrates the same ODE "
                        "with CVODES"},
        "objective": "the KPIs' net: crop increment, energy, the social cost of the "
                     "emissions and the limit cost, from the ledger (no terminal value, no "
                     "move or slack penalty)",
        "knowledge": "the actual weather, prices and carbon intensity of the whole period",
        "initial_guess": "the economic MPC's closed loop on the actual weather (its inputs "
                         "and the plant's states, each interval's collocation points from "
                         "its state; its horizon solver guide_horizon, a day ahead unless "
                         "the run's own MPC looks further): solver guess_planned_net_eur, "
                         "guide_wall_s",
        "method": (WINDOWED if solved.get("windows") else
                   "one whole-period IPOPT solve from the initial guess"),
        "played_back": f"the {solved.get('plan', 'solved')} plan ({PLANS})",
        "how_it_is_a_bound": HOW_A_BOUND,
        "solver_energy": SOLVER_ENERGY,
        "local_optimum": "IPOPT finds a local optimum of a nonconvex problem; another start "
                         "may find a better one.",
    }


def check_intervals(n: int) -> int:
    """``n`` if the bound solves that many intervals, else a :class:`ParameterError`."""
    if not isinstance(n, int | np.integer) or not 1 <= n <= MAX_INTERVALS:
        raise ParameterError("bound intervals", n, f"1 to {MAX_INTERVALS} intervals of dt",
                             "the whole-period problem of a longer run does not fit this "
                             "machine's budget; shorten --days or raise --dt")
    return int(n)


def _derivatives(ocp: EconomicOCP, compiled: bool) -> tuple[dict[str, Any], str]:
    """``nlpsol`` options with the stage-wise derivatives (compiled when ``compiled``), or
    the expanded problem's when they are not compiled (faster interpreted, measured for the
    MPC)."""
    if compiled:
        fns, how = ocp.horizon.stagewise_derivatives(ocp.stage, None, True, name="bound_stage")
        if not how.startswith("stage-wise, interpreted"):
            return {"expand": False, **fns}, how
        log.warning("bound derivatives: %s; using the expanded SX derivatives", how)
    return {"expand": True}, "expanded SX, interpreted"


def _columns(ocp: EconomicOCP, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stage states, controls and next states of plan ``w``, one column per interval."""
    lay, n = ocp.layout, ocp.layout.n
    blk = lay.nz + lay.nw_stage
    Wm = w[: n * blk].reshape(n, blk).T
    Zn = np.column_stack([Wm[: lay.nz, 1:], w[n * blk:, None]])
    return Wm[: lay.nz], Wm[lay.nz:], Zn


def _plan_terms(ocp: EconomicOCP, w: np.ndarray, D: np.ndarray, S: np.ndarray) -> np.ndarray:
    """(n, 4) ledger terms of each interval of plan ``w`` [EUR], :data:`TERMS` order."""
    Z, Wk, Zn = _columns(ocp, w)
    res = ocp.stage_terms.map(ocp.layout.n)(Z, Wk, Zn, D[:-1].T, S)
    return np.column_stack([np.array(res[j]).ravel() for j in range(len(TERMS))])


def _fill_slacks(ocp: EconomicOCP, w: np.ndarray, D: np.ndarray, S: np.ndarray) -> bool:
    """Set the soft-limit slacks of plan ``w`` to its states' excess (in place), so that a
    guess is feasible in them and its limit cost the ledger's; whether every constraint of
    the plan is finite."""
    lay = ocp.layout
    Z, Wk, Zn = _columns(ocp, w)
    # the stage's rows after the dynamics: excess / unit - slack (<= 0); with slack 0 they
    # are the excess in slack units
    Wk = Wk.copy()
    Wk[lay.slacks, :] = 0.0
    G = np.array(ocp.stage.map(lay.n)(Z, Wk, Zn, D[:-1].T, S)[0])
    excess = G[ocp.row_limits: ocp.row_limits + lay.n_s, :]
    for k in range(lay.n):
        w[lay.w(k)][lay.slacks] = np.maximum(excess[:, k], 0.0)
    return bool(np.all(np.isfinite(G)))


#: A long solve logs its progress (``--verbose``) every this many iterations.
LOG_EVERY = 50


def _log_progress(iteration: int, f: float) -> None:
    if iteration % LOG_EVERY == 0:
        log.info("bound: IPOPT iteration %d, planned net %.2f EUR", iteration, -f)


class _BestIterate(StopWhen):
    """:class:`StopWhen` that also keeps the best feasible iterate of a solve (the lowest
    objective among those within :data:`PLAN_FEASIBLE_TOL` of every bound and constraint):
    a solve that ends at its iteration cap on an infeasible iterate still yields a plan."""

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        super().__init__(nx, ng, np_, interrupt.requested, _log_progress)
        self.bounds: tuple[np.ndarray, ...] = ()
        self.best: tuple[np.ndarray, float, float, int] | None = None

    def arm(self, *bounds: np.ndarray) -> None:
        """Forget the last solve; the next one is judged against these bounds (lbx, ubx,
        lbg, ubg)."""
        self.bounds, self.best, self.iterations = bounds, None, 0

    def observe(self, x: np.ndarray, f: np.ndarray, g: np.ndarray, lam_x: np.ndarray,
                lam_g: np.ndarray) -> bool:
        fx = float(f[0])
        if np.isfinite(fx) and (self.best is None or fx < self.best[1]):
            viol = max_violation(x, g, *self.bounds)
            if viol <= PLAN_FEASIBLE_TOL:
                self.best = (np.array(x), fx, viol, self.iterations)
        return super().observe(x, f, g, lam_x, lam_g)


@dataclass
class _Problem:
    """One bound NLP over ``n`` intervals of ``dt``, built once and solved from any start
    state over any rows of the series (the windows of one length share one)."""

    ocp: EconomicOCP
    solver: Any
    derivatives: str
    u_min: tuple[float, ...]
    u_max: tuple[float, ...]
    #: the solver's iteration callback (CasADi holds no reference to it)
    stop: _BestIterate

    @property
    def n(self) -> int:
        return self.ocp.layout.n

    def data(self, series: Series, start: int) -> tuple[np.ndarray, np.ndarray]:
        """The (n + 1, 7) disturbances and the stage signals of the intervals ``start`` ..
        ``start + n - 1`` of ``series``."""
        rows = slice(start, start + self.n + 1)
        fc = Forecast(series.disturbances[rows], series.price[rows],
                      series.carbon_intensity[rows], series.window(start, self.n + 1))
        signals = self.ocp.params.signals
        return (np.asarray(fc.disturbances, float),
                signals.pack({name: fc.signal(name) for name in signals.names}, self.n))

    def guess(self, z0: np.ndarray, D: np.ndarray, S: np.ndarray, v_prev: np.ndarray,
              inputs: np.ndarray | None, states: np.ndarray | None) -> np.ndarray:
        """A first guess from the (n, n_u) ``inputs`` [%] and the (n + 1, 11) scaled
        ``states`` (each interval's collocation points from its state), slacks filled;
        every actuator off if that guess is not finite."""
        ocp = self.ocp
        guess = ocp.initial_guess(z0, D, v_prev, inputs=inputs, states=states)
        if not _fill_slacks(ocp, guess, D, S):
            log.warning("bound: the guided first guess is not finite; starting from every "
                        "actuator off")
            guess = ocp.initial_guess(z0, D, v_prev)
            _fill_slacks(ocp, guess, D, S)
        return guess

    def solve(self, z0: np.ndarray, D: np.ndarray, S: np.ndarray, v_prev: np.ndarray,
              guess: np.ndarray, lam_x: np.ndarray | None = None,
              lam_g: np.ndarray | None = None) -> dict[str, Any]:
        """IPOPT from ``guess`` (and multipliers ``lam_x``, ``lam_g``) with the first state
        fixed at ``z0``: the plan ``w``, its multipliers, status, iterations, wall and CPU
        time and its largest constraint violation (scaled)."""
        ocp, lay = self.ocp, self.ocp.layout
        p = ocp.params.pack(z0, D.T, S, v_prev / 100.0)
        if not np.all(np.isfinite(p)):
            raise ParameterError("bound inputs", "NaN in the series or the initial state",
                                 "finite weather, prices, carbon intensity and state")
        lbw, ubw = ocp.lbw.copy(), ocp.ubw.copy()
        lbw[lay.z(0)] = z0
        ubw[lay.z(0)] = z0
        warm = {} if lam_x is None else {"lam_x0": lam_x, "lam_g0": lam_g}
        self.stop.arm(lbw, ubw, ocp.lbg, ocp.ubg)
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        sol = self.solver(x0=guess, p=p, lbx=lbw, ubx=ubw, lbg=ocp.lbg, ubg=ocp.ubg, **warm)
        wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
        stats = self.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w = np.array(sol["x"]).ravel()
        if not np.all(np.isfinite(w)):
            raise GhmpcError(f"the bound's solve ended with non-finite values ({status})")
        g = np.array(sol["g"]).ravel()
        log.debug("bound solver times: %s", {k: round(v, 2) for k, v in stats.items()
                                             if k.startswith("t_wall") and v > 0.1})
        return {"w": w, "lam_x": np.array(sol["lam_x"]).ravel(),
                "lam_g": np.array(sol["lam_g"]).ravel(), "f": float(sol["f"]),
                "status": status, "iterations": int(stats.get("iter_count", 0)),
                "wall_s": wall, "cpu_s": cpu,
                "violation": max_violation(w, g, lbw, ubw, ocp.lbg, ocp.ubg),
                "best": self.stop.best}

    def inputs(self, w: np.ndarray) -> np.ndarray:
        """The (n, n_u) inputs [%] of plan ``w``, within the plant's bounds."""
        lay = self.ocp.layout
        blk = lay.nz + lay.nw_stage
        u = w[: lay.n * blk].reshape(lay.n, blk)[:, lay.nz: lay.nz + lay.nu] * 100.0
        u = np.clip(u, self.u_min, self.u_max)
        u[:, self.ocp.inactive] = 0.0
        return u


def _problem(model: GreenhouseModel, economics: Economics, limits: Limits,
             st: MPCSettings, n: int, backend: IpoptOptions | None) -> _Problem:
    """The bound's NLP over ``n`` intervals and its IPOPT instance (``backend``), whose
    iterations a signal stops (:mod:`ghmpc.interrupt`) and a long solve logs; no instance
    without ``backend`` (a windowed period's whole problem that is not polished: it prices
    and reads plans only)."""
    lower, upper = model.input_bounds
    u_min, u_max = tuple(lower), tuple(100.0 for _ in upper)
    ocp = economic_ocp(model, st, bound_economics(economics), limits, u_min, u_max,
                       horizon=n)
    # the terminal function is the zero tail's: left out of the problem
    nlp = {**ocp.nlp, "f": ocp.horizon.plain(ocp.stage, None)["f"]}
    opts, how = _derivatives(ocp, st.compiled)
    # a signal stops the solve at IPOPT's next iteration, and the closed loop then stops the
    # run (ghmpc.interrupt): a long solve is not waited for
    stop = _BestIterate(ocp.layout.size, ocp.ng, ocp.params.size)
    solver = None if backend is None else nlpsol(
        "bound", nlp, {"print_time": False, "iteration_callback": stop, **opts}, backend)
    return _Problem(ocp, solver, how, u_min, u_max, stop)


def window_intervals(dt: float) -> tuple[int, int]:
    """The intervals of ``dt`` each window of a long period keeps (:data:`WINDOW_S`) and
    plans beyond them (:data:`OVERLAP_S`), at least one each."""
    return max(1, round(WINDOW_S / dt)), max(1, round(OVERLAP_S / dt))


def _ipopt(st: MPCSettings, verbose: bool, ipopt: dict[str, object] | None,
           **changes: Any) -> IpoptOptions:
    extra = {**({"print_timing_statistics": "yes"} if verbose else {}),
             **changes.pop("extra", {}), **(ipopt or {})}
    return IpoptOptions(**{"print_level": 5 if verbose else 0, "tol": st.tol,
                           "max_iter": st.max_iter, "acceptable_tol": 1e-4,
                           "acceptable_iter": 5, "mu_strategy": "monotone",
                           "mumps_permuting_scaling": 0, "mumps_scaling": 0, **changes},
                        extra=extra)


def solve_bound(model: GreenhouseModel, economics: Economics, limits: Limits, dt: float,
                x0: np.ndarray, series: Series, n: int, *, jit: bool | None = None,
                u_prev: np.ndarray | None = None, verbose: bool = False,
                ipopt: dict[str, object] | None = None,
                guess_inputs: np.ndarray | None = None,
                guess_states: np.ndarray | None = None,
                window: tuple[int, int] | None = None,
                polish: int | None = None) -> BoundSolution:
    """The clairvoyant plan of ``n`` intervals of ``dt`` from the physical state ``x0`` over
    the first ``n + 1`` rows of ``series`` (see the module docstring); ``ipopt``: further
    IPOPT options by name; ``guess_inputs``: the (n, n_u) inputs [%] of a plan to start from
    and ``guess_states`` the (n + 1, 11) physical states they drove the plant through (each
    interval's collocation filled from its state), else every actuator off; a guess whose
    constraints are not finite is replaced by that.

    ``window``: the intervals each window keeps and plans beyond them (default
    :func:`window_intervals`); a period longer than both is solved window by window and
    stitched, then polished by at most ``polish`` whole-period iterations (default
    :data:`POLISH_MAX_ITER`; 0: none) (module docstring). The plan played back is the best by planned
    net of the solve, the stitched windows' and the guess (which must come from a plant's
    trajectory); :attr:`BoundSolution.plan` says which."""
    n = check_intervals(n)
    if len(series.times) < n + 1:
        raise ParameterError("bound series rows", len(series.times), f">= {n + 1}")
    keep, overlap = window_intervals(dt) if window is None else window
    if keep < 1 or overlap < 1:
        raise ParameterError("bound window", window, "at least one interval kept and one "
                             "of overlap")
    polish = POLISH_MAX_ITER if polish is None else int(polish)
    if polish < 0:
        raise ParameterError("bound polish iterations", polish, "0 (none) or more")
    t0 = time.perf_counter()
    st = bound_settings(dt, jit)
    windowed = n > keep + overlap
    # a windowed period's whole-period solve polishes the stitched plan: warm started, a
    # small barrier, a bounded number of iterations
    backend = None if windowed and not polish else _ipopt(
        st, verbose, ipopt, **({**POLISH_IPOPT, "max_iter": polish} if windowed else {}))
    whole = _problem(model, economics, limits, st, n, backend)
    ocp, lay = whole.ocp, whole.ocp.layout
    v_prev = np.zeros(model.n_u) if u_prev is None else np.asarray(u_prev, float)
    z0 = ocp.state_variable(SCALING.to_scaled(np.asarray(x0, float)), v_prev / 100.0)
    D, S = whole.data(series, 0)
    if not (np.all(np.isfinite(D)) and np.all(np.isfinite(S)) and np.all(np.isfinite(z0))):
        raise ParameterError("bound inputs", "NaN in the series or the initial state",
                             "finite weather, prices, carbon intensity and state")
    scaled = None if guess_states is None else np.array(
        [SCALING.to_scaled(np.asarray(x, float)) for x in guess_states])
    guide = whole.guess(z0, D, S, v_prev, guess_inputs, scaled)
    guess_terms = _plan_terms(ocp, guide, D, S)
    build_s = time.perf_counter() - t0
    rss_before = peak_rss_mb()
    windows: dict[str, Any] = {}
    start, lam_x, lam_g = guide, None, None
    if windowed:
        stitched = _stitch(model, economics, limits, st, verbose, ipopt, series, n, z0,
                           v_prev, guess_inputs, scaled, keep, overlap)
        windows = stitched["record"]
        if stitched["status"] == "User_Requested_Stop":  # the closed loop stops the run
            return BoundSolution(
                u=whole.inputs(guide), terms=guess_terms, objective=-float(guess_terms.sum()),
                status=stitched["status"], iterations=windows["windows_iterations"],
                wall_s=windows["windows_wall_s"], cpu_s=windows["windows_cpu_s"],
                build_s=build_s, peak_rss_mb=peak_rss_mb(), n_variables=lay.size,
                n_constraints=int(ocp.ng), derivatives=whole.derivatives,
                rss_before_mb=rss_before, guess_net=float(guess_terms.sum()), plan="guide",
                windows=windows)
        start, lam_x, lam_g = stitched["w"], stitched["lam_x"], stitched["lam_g"]
        windows["stitched_planned_net_eur"] = float(_plan_terms(ocp, start, D, S).sum())
    if windowed and not polish:  # the stitched plan as it is
        res = {"w": start, "status": windows["window_status"], "iterations": 0,
               "wall_s": 0.0, "cpu_s": 0.0, "violation": windows["stitched_violation"],
               "best": None, "f": -windows["stitched_planned_net_eur"]}
    else:
        res = whole.solve(z0, D, S, v_prev, start, lam_x, lam_g)
    res["wall_s"] += windows.get("windows_wall_s", 0.0)
    res["cpu_s"] += windows.get("windows_cpu_s", 0.0)
    if windowed:
        windows.update(polish_iterations=res["iterations"],
                       polish_status=res["status"] if polish else "none")
        res["iterations"] += windows["windows_iterations"]
    # the plan played back: the best feasible one by planned net
    own = "stitched" if windowed and not polish else "solved"
    candidates = {own: (res["w"], res["violation"])}
    if res["best"] is not None and res["status"] != "Solve_Succeeded":
        candidates["best_iterate"] = (res["best"][0], res["best"][2])
        if windowed:
            windows["polish_best_iterate"] = res["best"][3]
    if windowed and polish:
        candidates["stitched"] = (start, windows["stitched_violation"])
    if guess_inputs is not None and guess_states is not None:
        candidates["guide"] = (guide, 0.0)
    nets = {name: float(_plan_terms(ocp, w, D, S).sum())
            for name, (w, viol) in candidates.items() if viol <= PLAN_FEASIBLE_TOL}
    plan = max(nets, key=lambda name: nets[name]) if nets else own
    if plan != own:
        log.info("bound: the %s plan (planned net %.2f EUR) is played back, not the "
                 "solve's (%s, planned net %.2f EUR)", plan, nets[plan], res["status"],
                 -res["f"])
    w, viol = candidates[plan]
    terms = _plan_terms(ocp, w, D, S)
    log.info("bound: %s after %d iterations, %.1f s, planned net %.2f EUR (%s plan)",
             res["status"], res["iterations"], res["wall_s"], terms.sum(), plan)
    return BoundSolution(u=whole.inputs(w), terms=terms, objective=-float(terms.sum()),
                         status=res["status"], iterations=res["iterations"],
                         wall_s=res["wall_s"], cpu_s=res["cpu_s"], build_s=build_s,
                         peak_rss_mb=peak_rss_mb(), rss_before_mb=rss_before,
                         n_variables=lay.size, guess_net=float(guess_terms.sum()),
                         n_constraints=int(ocp.ng), derivatives=whole.derivatives,
                         primal_infeasibility=viol, plan=plan, windows=windows)


def _stitch(model: GreenhouseModel, economics: Economics, limits: Limits, st: MPCSettings,
            verbose: bool, ipopt: dict[str, object] | None, series: Series, n: int,
            z0: np.ndarray, v_prev: np.ndarray, guess_inputs: np.ndarray | None,
            scaled: np.ndarray | None, keep: int, overlap: int) -> dict[str, Any]:
    """The windows of a long period, stitched: each plans ``keep + overlap`` intervals (up
    to the period's end) from the previous one's state at its start, starting from the
    previous window's plan over the overlap and the guide after it; the first ``keep``
    intervals of each (all of the last) are the stitched plan, with their multipliers.
    Stops after the window in which a stop was requested (``status``)."""
    blk = st_blk = 0
    problems: dict[int, _Problem] = {}
    backend = _ipopt(st, verbose, ipopt)
    record: dict[str, Any] = {"windows": 0, "windows_iterations": 0, "windows_wall_s": 0.0,
                              "windows_cpu_s": 0.0, "window_statuses": {},
                              "keep_intervals": keep, "overlap_intervals": overlap}
    w_all = lam_x_all = lam_g_all = np.zeros(0)
    z_start, s, prev, status = z0, 0, None, ""
    worst = 0.0
    while s < n:
        m = min(keep + overlap, n - s)
        last = s + m == n
        kept = m if last else keep
        prob = problems.get(m)
        if prob is None:
            prob = problems[m] = _problem(model, economics, limits, st, m, backend)
        lay = prob.ocp.layout
        if not blk:
            blk, st_blk = lay.nz + lay.nw_stage, prob.ocp.ng_stage
            size = n * blk + lay.nz
            w_all, lam_x_all = np.zeros(size), np.zeros(size)
            lam_g_all = np.zeros(n * st_blk)
        D, S = prob.data(series, s)
        guess = prob.guess(z_start, D, S, v_prev,
                           None if guess_inputs is None else guess_inputs[s: s + m],
                           None if scaled is None else scaled[s: s + m + 1])
        if prev is not None:  # the overlap as the previous window planned it
            shared = min(overlap, m)
            guess[: shared * blk] = prev[keep * blk: (keep + shared) * blk]
            guess[lay.z(0)] = z_start
        res = prob.solve(z_start, D, S, v_prev, guess)
        w = res["w"]
        record["windows"] += 1
        record["windows_iterations"] += res["iterations"]
        record["windows_wall_s"] += res["wall_s"]
        record["windows_cpu_s"] += res["cpu_s"]
        counts = record["window_statuses"]
        counts[res["status"]] = counts.get(res["status"], 0) + 1
        worst = max(worst, res["violation"])
        log.info("bound: window %d (intervals %d-%d of %d): %s after %d iterations, %.1f s",
                 record["windows"], s, s + m, n, res["status"], res["iterations"],
                 res["wall_s"])
        if res["status"] == "User_Requested_Stop":
            status = res["status"]
            break
        span = slice(s * blk, (s + kept) * blk)
        w_all[span] = w[: kept * blk]
        lam_x_all[span] = res["lam_x"][: kept * blk]
        if s > 0:  # the window's fixed first state is free in the whole period
            lam_x_all[s * blk: s * blk + lay.nz] = 0.0
        lam_g_all[s * st_blk: (s + kept) * st_blk] = res["lam_g"][: kept * st_blk]
        z_start = w[lay.z(kept)].copy()
        if last:
            w_all[n * blk:] = z_start
            lam_x_all[n * blk:] = res["lam_x"][m * blk:]
        prev, s = w, s + kept
    record["stitched_violation"] = worst
    # the windows' status: the least converged of them
    record["window_status"] = max(record["window_statuses"], key=_status_rank, default="")
    return {"w": w_all, "lam_x": lam_x_all, "lam_g": lam_g_all, "status": status,
            "record": record}


def _status_rank(status: str) -> int:
    return {"Solve_Succeeded": 0, "Solved_To_Acceptable_Level": 1}.get(status, 2)


def guide_hours(horizon_hours: float) -> float:
    """How far ahead the bound's guide looks for a scenario whose MPC looks ``horizon_hours``
    ahead [h]: :data:`GUIDE_HOURS` or the scenario's, whichever is longer."""
    return max(float(horizon_hours), GUIDE_HOURS)


def guide_grid(dt: float, horizon: int, hours: float = GUIDE_HOURS,
               jit: bool | None = None) -> MPCSettings:
    """The horizon of the economic MPC whose closed loop guides the bound: ``horizon``
    intervals of ``dt``, then hourly to ``hours`` ahead (a day-ahead horizon, docs/control.md);
    only the ``horizon`` intervals where ``hours`` is 0 or no day-ahead grid fits ``dt``
    (an hour that is not a whole number of intervals)."""
    if hours:
        try:
            return MPCSettings(horizon=int(horizon), dt=dt, horizon_hours=hours, jit=jit)
        except ParameterError:
            pass
    return MPCSettings(horizon=int(horizon), dt=dt, jit=jit)


def guide_inputs(model: GreenhouseModel, economics: Economics, limits: Limits, dt: float,
                 x0: np.ndarray, series: Series, n: int, horizon: int, *,
                 jit: bool | None = None, u_prev: np.ndarray | None = None,
                 hours: float = GUIDE_HOURS) -> tuple[np.ndarray, np.ndarray, float, str]:
    """The inputs [%] and the plant's (n + 1, 11) physical states of the economic MPC's
    closed loop (``horizon`` intervals, then hourly to ``hours`` ahead: :func:`guide_grid`;
    the bound's objective, the actual weather as its forecast) over the ``n`` intervals of
    ``series`` from ``x0``, its wall time [s] and its horizon grid
    (:meth:`MPCSettings.describe_grid`): the bound's first guess, a plan whose net
    the bound's local optimum then starts from. A series too short for the day-ahead grid
    (the weather beyond the period's end) leaves the guide its ``horizon`` intervals."""
    from ghmpc.control.closed_loop import run_closed_loop
    from ghmpc.control.nmpc.controller import EconomicMPC

    room = len(series.times) - n - 1
    st = guide_grid(dt, max(1, min(int(horizon), room)), hours, jit)
    why = f"an hour is not a whole number of {dt:g} s"
    if st.span_steps > room:
        st, why = guide_grid(dt, st.horizon, 0.0, jit), "the weather ends sooner"
    if st.span_steps * dt < hours * 3600.0 - 1e-6:  # a weaker first guess: said, not hidden
        log.warning("bound: the guide plans %s, not %g h ahead (%s)", st.describe_grid(),
                    hours, why)
    t0 = time.perf_counter()
    mpc = EconomicMPC(model, st, economics=bound_economics(economics), limits=limits)
    res = run_closed_loop(model, mpc, series, series, n, x0, dt, u0=u_prev)
    u = res.frame[list(model.actuators.input_columns)].to_numpy(float)[:n]
    return u, frame_states(res.frame), time.perf_counter() - t0, st.describe_grid()


@dataclass
class ClairvoyantBound:
    """The bound as a controller (implements :class:`ghmpc.control.base.Controller`): the
    closed loop gives it the plant's series (:meth:`foresee`); at step 0 it solves the whole
    period (:func:`solve_bound`), then applies its plan."""

    model: GreenhouseModel
    economics: Economics = field(default_factory=Economics)
    limits: Limits = field(default_factory=Limits)
    dt: float = 120.0
    n_steps: int = 1
    jit: bool | None = None
    #: the horizon of the economic MPC whose closed loop is the first guess; 0: no guide,
    #: every actuator off
    guide_horizon: int = 30
    #: and how far it looks ahead [h] (:func:`guide_grid`; 0: ``guide_horizon`` intervals)
    guide_hours: float = GUIDE_HOURS
    name: str = "bound"
    #: the closed loop's forecast is not used: the plant's series comes by :meth:`foresee`
    horizon: int = 0
    solution: BoundSolution | None = None
    derivatives: str = "IPOPT (MUMPS), one whole-period solve"
    #: the intervals each window of a long period keeps and plans beyond them (None:
    #: :func:`window_intervals`)
    window: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        check_intervals(self.n_steps)
        self._series: Series | None = None

    def foresee(self, plant: Series, n_steps: int) -> None:
        """The series the plant will live, before the first step (perfect knowledge)."""
        if n_steps != self.n_steps:
            raise ParameterError("bound steps", n_steps, f"{self.n_steps}, the scenario's")
        self._series = plant

    def reset(self, x0: np.ndarray, u_prev: np.ndarray) -> None:
        self.solution = None
        self._u_prev = np.asarray(u_prev, float).copy()

    def decide(self, k: int, x: np.ndarray, forecast: Forecast) -> Decision:
        wall = 0.0
        if self.solution is None:
            if k != 0 or self._series is None:
                raise GhmpcError("the bound plans at step 0 from the whole period's series "
                                 "(the closed loop's foresee); it has no plan at step "
                                 f"{k}")
            guess = states = None
            guide_s, grid = 0.0, ""
            if self.guide_horizon:
                guess, states, guide_s, grid = guide_inputs(
                    self.model, self.economics, self.limits, self.dt, x, self._series,
                    self.n_steps, self.guide_horizon, jit=self.jit, u_prev=self._u_prev,
                    hours=self.guide_hours)
            self.solution = solve_bound(self.model, self.economics, self.limits, self.dt, x,
                                        self._series, self.n_steps, jit=self.jit,
                                        u_prev=self._u_prev, guess_inputs=guess,
                                        guess_states=states, window=self.window)
            self.solution.guide_s, self.solution.guide = guide_s, grid
            how = ("windows stitched, one whole-period polish" if self.solution.windows else
                   "one whole-period solve")
            self.derivatives = f"IPOPT (MUMPS), {how}; {self.solution.derivatives}"
            wall = self.solution.wall_s
        sol = self.solution
        info = {f"plan_{t}_eur": float(sol.terms[k, j]) for j, t in enumerate(TERMS)}
        info["plan_profit_eur"] = float(sol.terms[k].sum())
        first = k == 0
        # the offline solve is not charged as solver electricity: cpu_time_s 0
        return Decision(u=sol.u[k].copy(), status=sol.status if first else "plan",
                        converged=sol.converged, solve_time_s=wall, cpu_time_s=0.0,
                        iterations=sol.iterations if first else 0, info=info)

    @property
    def stats(self) -> dict[str, Any]:
        """``{"bound": BoundSolution.describe()}`` once solved (the run writes bound.json)."""
        if self.solution is None:
            return {}
        return {"bound": {**self.solution.describe(), "dt_s": self.dt,
                          "intervals": self.n_steps}}

    def get_state(self) -> dict[str, np.ndarray]:
        return {} if self.solution is None else self.solution.to_arrays()

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        if state:
            self.solution = BoundSolution.from_arrays(state)


__all__ = ["BoundSolution", "ClairvoyantBound", "GUIDE_HOURS", "HOW_A_BOUND", "MAX_INTERVALS",
           "SOLVER_ENERGY", "TERMS", "bound_economics", "bound_record", "bound_settings",
           "check_intervals", "guide_grid", "guide_hours", "guide_inputs", "peak_rss_mb",
           "solve_bound"]
