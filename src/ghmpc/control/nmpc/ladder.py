"""The economic MPC's solve ladder: what one step tries, in order, until a plan may be applied
(docs/control.md, "Economic NMPC" and "The fast path").

1. **Start**: on the fast path (``solver="hpipm"``), the first step (no warm start) is a
   converged IPOPT solve, whose solution and multipliers warm-start the structured SQP.
2. **Solve**: the settings' solver from the shifted previous plan.
3. **Hand-over** (fast path): a step the SQP does not converge goes to IPOPT, warm-started from
   the SQP's iterate where that is nearly feasible, else from the shifted guess.
4. **Salvage**: an IPOPT solve that stalls or reaches its cap applies its best feasible
   iterate, or (fast path) its least violated one repaired by the SQP's Newton step on the
   dynamics (:class:`~ghmpc.ocp.watch.IterateWatch`).
5. **Retry**: one solve from the cold initial guess.
6. **Shifted plan**: the caller applies the previous plan shifted by one stage.

Each rung's result is an :class:`Outcome`; what happened is counted in :class:`Counters`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ghmpc.control.nmpc.problem import EconomicOCP
from ghmpc.control.nmpc.settings import SUCCESS, MPCSettings
from ghmpc.control.nmpc.solvers import ipopt_fallback_options, ipopt_handover_options, make_solver
from ghmpc.ocp.feasibility import FEASIBLE_TOL, max_violation
from ghmpc.ocp.solvers import BackendOptions
from ghmpc.ocp.watch import IterateWatch

log = logging.getLogger(__name__)

#: Suffix of the status of a step that applies a feasible iterate short of the tolerance.
APPLIED = " (feasible iterate applied)"
#: IPOPT statuses after which the best feasible iterate of the solve is applied: the watch's
#: stall stop and the iteration cap (a cold restart there usually ends at the same cap)
_APPLY_AFTER = ("User_Requested_Stop", "Maximum_Iterations_Exceeded")


@dataclass
class Counters:
    """What the steps of a run did (``EconomicMPC.stats`` is this as a dict)."""

    solves: int = 0
    #: steps that applied the shifted previous plan (or held the input), and all failures
    failures: int = 0
    fallbacks: int = 0
    #: cold retries after a failed warm-started solve
    retries: int = 0
    #: the fast path's first steps solved by the SQP from the cold guess, those IPOPT
    #: started, and its steps handed to IPOPT
    sqp_starts: int = 0
    ipopt_starts: int = 0
    ipopt_fallbacks: int = 0
    #: nearly feasible iterates made feasible and applied
    repaired: int = 0
    #: best feasible iterates applied short of the tolerance
    suboptimal: int = 0
    #: iterates applied at an acceptable level (converged, not to the stated tolerance)
    acceptable: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass
class Outcome:
    """The result of one rung: the solution (an ``nlpsol`` result, or None), the solver's
    status, its iterations, whether it converged (``ok``) and whether its iterate may be
    applied short of convergence (``applied``)."""

    sol: dict[str, Any] | None
    status: str
    iterations: int
    ok: bool
    applied: bool = False

    @property
    def usable(self) -> bool:
        """Whether the plan may be applied."""
        return self.sol is not None and (self.ok or self.applied)


def _primal(args: dict[str, object]) -> dict[str, object]:
    """A solve's arguments without the multipliers (IPOPT is warm-started with the primal
    guess only, :func:`~ghmpc.control.nmpc.solvers.ipopt_options`)."""
    return {key: val for key, val in args.items() if key not in ("lam_x0", "lam_g0")}


class SolveLadder:
    """The solvers of one :class:`EconomicOCP` and the ladder over them (module docstring).

    ``solver`` is the settings' solver; IPOPT on the same NLP (the fast path's start,
    hand-over and fallback) is built on first use. ``derivatives`` says how the solvers'
    derivatives are evaluated (the run's report, "MPC derivatives")."""

    def __init__(self, ocp: EconomicOCP, counters: Counters) -> None:
        self.ocp, self.counters = ocp, counters
        st = ocp.settings
        self.settings = st
        #: the objective and constraints are the expanded SX problem (the fastest interpreted
        #: evaluation, and the solver may differentiate them for its final multipliers;
        #: fatrop detects the stage structure on it), but for the fast path's IPOPT start and
        #: hand-over (:meth:`_ipopt_solver`)
        self._opts: dict[str, object] = {"print_time": False, "expand": True}
        #: IPOPT on the same NLP: the solver itself, or (fast path) the converged start and
        #: fallback of the structured SQP, built on first use
        self._ipopt: Any = None
        self._ipopt_start: Any = None
        self._ipopt_handover: Any = None
        #: wall time [s] spent building IPOPT instances on first use, inside a step's solve
        #: (a one-time cost of a run, which benchmarks/bench_mpc.py counts once)
        self.build_s = 0.0
        #: the IterateWatch of each IPOPT instance, by id of the solver
        self._watches: dict[int, IterateWatch] = {}
        #: constraint violation of an applied best feasible iterate (its residuals are not
        #: the solver's last ones)
        self.applied_primal: float | None = None
        #: the fast path's IPOPT derivatives, compiled in the background while the SQP's own
        #: compile and numba's run (on a fresh machine, 8 s of cc that came after 13 s)
        self._stage_compilation: Any = None
        hz = ocp.horizon
        if st.solver == "hpipm" and st.compiled and st.derivatives in (None, "stagewise"):
            from ghmpc.ocp.codegen import OPT_LIGHT, start_compile

            # evaluated for the first step and the rare fallbacks only: the light optimisation
            self._stage_compilation = start_compile(
                hz.stage_derivative_functions(ocp.stage, ocp.terminal), "nempc_stage", OPT_LIGHT)
        self.solver: Any
        if st.solver == "hpipm":
            self.solver, solver_note = make_solver(st, ocp, self._opts)
            self.derivatives = str(solver_note)
        else:
            self.solver, self.derivatives = self._make_nlpsol(st)
            if st.solver == "ipopt":
                self._ipopt = self.solver
        self.last_solver = self.solver
        if st.jit is None and not st.compiled and st.solver != "fatrop":
            self.derivatives += (" (not compiled: RK4 shooting's stage Hessian compiles in "
                                 "minutes; pass jit=True / --jit)"
                                 if st.transcription == "multiple_shooting" else
                                 " (not compiled: no C compiler found, or GHMPC_JIT=0)")
        if st.solver == "hpipm":  # which BLASFEO the QPs run on (docs/control.md, "BLASFEO")
            from ghmpc.ocp import blasfeo

            self.derivatives += f"; HPIPM's BLASFEO: {blasfeo.status()}"

    # ------------------------------------------------------------------ the solvers
    def wait_compiled(self) -> None:
        """Until the background compile of the IPOPT start's derivatives is done."""
        if self._stage_compilation is not None:
            self._stage_compilation.result()

    def _make_nlpsol(self, st: MPCSettings, expand: bool = True, near_tol: float | None = None,
                     backend: BackendOptions | None = None) -> tuple[Any, str]:
        """A CasADi ``nlpsol`` of the NLP (IPOPT, fatrop or sqpmethod) and the note on how
        its derivatives are evaluated; ``expand=False`` keeps the objective and constraints
        as the MX graph of the mapped stage (see :meth:`_ipopt_solver`). IPOPT gets an
        :class:`~ghmpc.ocp.watch.IterateWatch` (``near_tol``: see there)."""
        ocp = self.ocp
        opts = {**self._opts, "expand": expand}
        watch = None
        if st.solver == "ipopt":  # its best feasible iterate and stall stop (watch.py)
            watch = IterateWatch(ocp.layout.size, ocp.ng, ocp.params.size, near_tol=near_tol)
            opts["iteration_callback"] = watch
        note = "expanded SX, interpreted"
        jit = st.compiled
        stagewise = st.derivatives == "stagewise" or (st.derivatives is None and jit)
        # IPOPT takes the assembled derivatives as nlpsol options; sqpmethod has no such
        # options (casadi refuses grad_f) and fatrop differentiates itself
        if stagewise and st.solver == "ipopt":
            fns, how = ocp.horizon.stagewise_derivatives(ocp.stage, ocp.terminal, jit,
                                                         compiled=self._stage_compilation,
                                                         name="nempc_stage")
            if st.derivatives is None and how.startswith("stage-wise, interpreted"):
                # compiling failed: interpreted stage maps are slower than the expanded SX
                # derivatives (107 against 71 ms per solve, measured), so keep those
                log.warning("MPC derivatives: %s; using the expanded SX derivatives", how)
                note = f"expanded SX, interpreted ({how})"
            else:
                opts.update(fns)
                note = how
        solver, _ = make_solver(st, ocp, opts, backend=backend)
        if watch is not None:
            self._watches[id(solver)] = watch
        return solver, note

    def _ipopt_solver(self, kind: str = "fallback") -> Any:
        """IPOPT on the same NLP, built on first use by the fast path: ``start`` solves its
        cold start, ``handover`` is warm-started from the SQP's iterate and multipliers
        (:func:`~ghmpc.control.nmpc.solvers.ipopt_handover_options`), ``fallback`` starts from
        the shifted or the initial guess (and is the solver itself when IPOPT is).

        Only the fallback's objective and constraints are expanded to SX. Expanding cost
        0.43-0.47 s of a build and 0.45 s more of the first solve, against 0.05 s to build the
        MX problem, whose solves are 10-15 % slower (measured on the 1-day default): paid
        once for the fallback, whose cold solves run to 80 iterations in long runs, but not
        for the one cold start or the 4-16 iterations of a hand-over."""
        ipopt = replace(self.settings, solver="ipopt")
        if kind == "handover":
            if self._ipopt_handover is None:
                self._ipopt_handover, _ = self._build(
                    ipopt, expand=False, near_tol=ipopt.handover_near,
                    backend=ipopt_handover_options(ipopt))
            return self._ipopt_handover
        if kind == "start":
            if self._ipopt_start is None:
                self._ipopt_start, note = self._build(ipopt, expand=False)
                self.derivatives += f"; IPOPT start and fallback: {note}"
            return self._ipopt_start
        if kind != "fallback":
            raise ValueError(f"unknown IPOPT instance {kind!r}")
        if self._ipopt is None:
            # on the fast path its nearly feasible iterates may be repaired (_salvage), and it
            # does not stop at the acceptable level as soon as the reference
            fast = self.settings.solver == "hpipm"
            self._ipopt, _ = self._build(
                ipopt, near_tol=ipopt.handover_near if fast else None,
                backend=ipopt_fallback_options(ipopt) if fast else None)
        return self._ipopt

    def _build(self, *args: Any, **kw: Any) -> tuple[Any, str]:
        """:meth:`_make_nlpsol`, its wall time added to :attr:`build_s`."""
        t = time.perf_counter()
        try:
            return self._make_nlpsol(*args, **kw)
        finally:
            self.build_s += time.perf_counter() - t

    # ------------------------------------------------------------------ the ladder
    def solve(self, args: dict[str, object], warm: bool,
              cold_guess: Callable[[], np.ndarray]) -> Outcome:
        """One step's ladder from ``args`` (the ``nlpsol`` arguments, warm-started when
        ``warm``) down to, but not including, the shifted previous plan; ``cold_guess()`` is
        the retry's initial guess."""
        c = self.counters
        fast = self.settings.solver == "hpipm"
        self.applied_primal = None
        if fast and not warm:
            # the structured SQP from the cold guess converges in 4-5 iterations from most
            # starts (docs/control.md, "The fast path"); where it does not, a converged IPOPT
            # solve (and its multipliers) starts it
            out = self._attempt(args, may_apply=False)
            if out.ok:
                out.status = f"{out.status} (SQP start)"
                c.sqp_starts += 1
            else:
                tried = out.iterations
                out = self._attempt(args, self._ipopt_solver("start"))
                out.status = f"{out.status} (IPOPT start)"
                out.iterations += tried
                c.ipopt_starts += 1
        else:
            # the SQP's own iterate is never applied short of the tolerance: IPOPT takes over
            out = self._attempt(args, may_apply=not fast)
            if fast and not out.ok:
                handed = self._hand_over(args, out)
                handed.iterations += out.iterations
                out = handed
        c.solves += 1
        if not out.ok and not out.applied and warm:
            # a warm start can trap the interior point at a tiny barrier parameter:
            # one retry from the cold initial guess before giving up
            c.retries += 1
            cold = {**_primal(args), "x0": cold_guess()}
            again = self._attempt(cold, self._ipopt_solver() if fast else None)
            again.status = again.status if again.ok else f"{out.status}; cold retry: {again.status}"
            again.iterations += out.iterations
            out = again
        if out.applied and not out.ok:
            # a valid, slightly suboptimal plan: the best feasible iterate of a solve that
            # stalled or reached its iteration cap (:meth:`_attempt`)
            c.suboptimal += 1
        elif out.ok and not out.status.startswith("Solve_Succeeded"):
            # an acceptable-level iterate is applied but counted apart
            c.acceptable += 1
        return out

    def _hand_over(self, args: dict[str, object], sqp: Outcome) -> Outcome:
        """IPOPT's solve of a step the structured SQP did not converge (instead of applying a
        capped or stalled iterate): where that iterate is nearly feasible, IPOPT warm-started
        from it and its multipliers (4-6 iterations where a start from the shifted guess took
        10-25, over one day, measured with a probe). Where that warm start stalls or reaches
        its cap, its best feasible iterate is applied, or else its least violated one,
        repaired (:meth:`_salvage`; :attr:`MPCSettings.salvage_warm`). IPOPT from the shifted
        guess solves the step otherwise (the SQP's iterate far from feasible, a warm start
        that ended on a solver error or left nothing to apply), and when that fails too, the
        same salvage over both solves' iterates."""
        self.counters.ipopt_fallbacks += 1
        st = self.settings
        sol, status = sqp.sol, sqp.status
        near = float(self.solver.stats().get("primal_residual", np.inf)) <= st.handover_near
        iters, watches = 0, []
        if near and sol is not None and np.all(np.isfinite(np.asarray(sol["x"]))):
            warm = {**args, "x0": np.asarray(sol["x"]), "lam_x0": np.asarray(sol["lam_x"]),
                    "lam_g0": np.asarray(sol["lam_g"])}
            handover = self._ipopt_solver("handover")
            out = self._attempt(warm, handover, may_apply=False)
            iters = out.iterations
            if out.ok:
                return Outcome(out.sol, f"{out.status} (IPOPT after SQP: {status})", iters, True)
            watches.append(self._watches[id(handover)])
            status = f"{status}; warm IPOPT: {out.status}"
            # stalled or at its cap near the SQP's iterate: its best feasible (or repaired)
            # iterate is applied without IPOPT from the shifted guess, which converged in 5 of
            # 89 such steps (3 faithful days at 500 g/m2) at up to 80 iterations; over the
            # 15-day table no total moved by more than 0.2 % (docs/control.md, "Stalled
            # solves")
            salvaged = (self._salvage(watches, args, repair=st.salvage_warm == "any")
                        if st.salvage_warm in ("any", "feasible") else None)
            if salvaged is not None:
                return Outcome(salvaged[0], f"{salvaged[1]}{APPLIED} (IPOPT after SQP: {status})",
                               iters, False, True)
        fallback = self._ipopt_solver()
        out = self._attempt(_primal(args), fallback, may_apply=False)
        iters += out.iterations
        if not out.ok:
            watches.append(self._watches[id(fallback)])
            salvaged = self._salvage(watches, args)
            if salvaged is not None:
                return Outcome(salvaged[0], f"{salvaged[1]}{APPLIED} (IPOPT after SQP: {status})",
                               iters, False, True)
        return Outcome(out.sol, f"{out.status} (IPOPT after SQP: {status})", iters, out.ok)

    def _salvage(self, watches: list[IterateWatch], args: dict[str, object],
                 repair: bool = True) -> tuple[dict, str] | None:
        """A plan from IPOPT solves that did not converge (on the faithful model, the kinks of
        its switches, where IPOPT cycles): the best feasible iterate of any of them (lowest
        objective), or else their least violated iterate (within
        :attr:`MPCSettings.handover_near`) made feasible by the SQP's dynamics-only Newton
        step (:meth:`~ghmpc.ocp.sqp.StructuredSQP.repair`; not with ``repair=False``).
        Returns the solution and its status, or None. The iteration of the applied iterate
        is left out of the status, which a run counts by kind (``status_counts``)."""
        # as for a single solve (_attempt): only a stall or the cap, not a solver error
        watches = [w for w in watches if w.status.startswith(_APPLY_AFTER)]
        feasible = [(w, w.best) for w in watches if w.best is not None]
        if feasible:
            w, best = min(feasible, key=lambda c: c[1]["f"])
            self.applied_primal = float(best["violation"])
            return w.solution(), "Objective_Stalled" if w.stalled else w.status
        near = [w.nearest for w in watches if w.nearest is not None]
        if not repair or not near or not hasattr(self.solver, "repair"):
            return None
        it = min(near, key=lambda n: n["violation"])
        fixed = self.solver.repair(x=it["x"], p=args["p"], lbx=args["lbx"], ubx=args["ubx"],
                                   lbg=args["lbg"], ubg=args["ubg"])
        if fixed is None:
            return None
        self.counters.repaired += 1
        self.applied_primal = float(fixed["primal_residual"])
        sol = {"x": fixed["x"], "f": fixed["f"], "g": fixed["g"], "lam_x": it["lam_x"],
               "lam_g": it["lam_g"]}
        return sol, "Repaired"

    def _feasible_at_cap(self, out: Outcome, args: dict[str, object]) -> bool:
        """True when the solve stopped at ``max_iter`` on an iterate that satisfies every
        constraint and bound within ``FEASIBLE_TOL`` (scaled units)."""
        sol = out.sol
        if sol is None or not out.status.startswith("Maximum_Iterations_Exceeded"):
            return False
        viol = max_violation(np.array(sol["x"]).ravel(), np.array(sol["g"]).ravel(),
                             np.asarray(args["lbx"]), np.asarray(args["ubx"]), self.ocp.lbg,
                             self.ocp.ubg)
        return viol <= FEASIBLE_TOL

    def _solve(self, args: dict[str, object], solver: Any = None) -> Outcome:
        """One call of ``solver`` (default: the settings' solver), its status checked."""
        solver = self.solver if solver is None else solver
        self.last_solver = solver
        try:
            sol = solver(**args)
        except (RuntimeError, np.linalg.LinAlgError) as exc:  # e.g. NaN in the functions
            return Outcome(None, f"solver error: {exc}", 0, False)
        st = solver.stats()
        status = str(st.get("return_status", "unknown"))
        iters = int(st.get("iter_count", 0))
        ok = bool(st.get("success", False)) or status in SUCCESS
        if status.lstrip("-").isdigit():  # fatrop reports a bare return code
            status = f"{'Solve_Succeeded' if ok else 'failed'} ({self.settings.solver} code {status})"
        if ok and not np.all(np.isfinite(np.array(sol["x"]).ravel())):
            ok, status = False, f"{status} (non-finite solution)"
        return Outcome(sol, status, iters, ok)

    def _attempt(self, args: dict[str, object], solver: Any = None, may_apply: bool = True
                 ) -> Outcome:
        """One solve (:meth:`_solve`) and whether its result may be applied short of the
        tolerance. An IPOPT solve stopped by its :class:`~ghmpc.ocp.watch.IterateWatch` (the
        objective stalled) or by the iteration cap gives the best feasible iterate it passed
        (``applied``; status ``Objective_Stalled`` or the cap's, with :data:`APPLIED`); other
        solvers at their cap give their last iterate if it is feasible
        (:meth:`_feasible_at_cap`)."""
        watch = self._watches.get(id(self.solver if solver is None else solver))
        if watch is not None:
            watch.arm(args["lbx"], args["ubx"], args["lbg"], args["ubg"])
        out = self._solve(args, solver)
        if watch is not None:
            watch.status = out.status
        if out.ok or not may_apply:
            return out
        salvaged = self._salvage([watch], args, repair=False) if watch is not None else None
        if salvaged is not None:
            return Outcome(salvaged[0], f"{salvaged[1]}{APPLIED}", out.iterations, False, True)
        if watch is not None and watch.stalled:  # flat, nothing feasible: see _hand_over
            return Outcome(out.sol, "Objective_Stalled (no feasible iterate)", out.iterations,
                           False)
        if watch is None and self._feasible_at_cap(out, args):
            return Outcome(out.sol, f"{out.status}{APPLIED}", out.iterations, False, True)
        return out

    def kkt_residuals(self) -> dict[str, float]:
        """The last solve's final constraint violation and stationarity residual (the
        solver's own measures: IPOPT's unscaled ``inf_pr`` and scaled ``inf_du``, the SQP's
        primal and dual residuals), recorded per step as ``kkt_primal`` and ``kkt_dual``."""
        st = self.last_solver.stats()
        if self.applied_primal is not None:  # the best feasible iterate, not the last one
            return {"kkt_primal": self.applied_primal, "kkt_dual": float("nan")}
        if "primal_residual" in st:
            return {"kkt_primal": float(st["primal_residual"]),
                    "kkt_dual": float(st["dual_residual"])}
        it = st.get("iterations") or {}
        pr, du = it.get("inf_pr") or [np.nan], it.get("inf_du") or [np.nan]
        return {"kkt_primal": float(pr[-1]), "kkt_dual": float(du[-1])}


__all__ = ["APPLIED", "Counters", "Outcome", "SolveLadder"]
