"""A structure-exploiting SQP for a stage-wise NLP (docs/control.md, "The fast path").

The NLP is the one :class:`~ghmpc.ocp.nlp.HorizonNLP` lays out (and IPOPT solves too):
decision vector ``[z_0, w_0, z_1, w_1, ..., z_N]``; stage ``k`` depends on
``y_k = [z_k, w_k, z_{k+1}]`` through its rows ``g_k`` (first the equalities of the dynamics,
then the inequalities) and its cost ``l_k``; a terminal cost ``l_N(z_N)``. The stage's controls
are ``w_k = [q_k, a_k]``: free controls ``q_k`` (inputs, slacks) and *dependent* variables
``a_k`` (the collocation states; none for RK4 shooting), and the equality rows are exactly as
many as ``a_k`` and ``z_{k+1}`` together, so that they define ``(a_k, z_{k+1})`` from
``(z_k, q_k)``.

Every iteration evaluates one compiled stage function mapped over the horizon (rows, their
Jacobian, cost gradient, Hessian of the stage's Lagrangian) and then, stage by stage:

1. **condenses** the linearised dynamics: ``E_r dr = -(e + E_s ds)`` gives
   ``dr = M ds + m`` for ``r = (a_k, z_{k+1})`` and ``s = (z_k, q_k)`` (one small LU per
   stage), so the QP sees only states and free controls, with the linear dynamics
   ``dz_{k+1} = A_k dz_k + B_k dq_k + b_k`` (Leineweber et al. 2003 eliminate the
   collocation variables the same way);
2. projects the Lagrangian Hessian onto ``(z_k, q_k)`` (``T^T H T`` with ``T = [I; M]``) and
   makes the QP convex without changing it where the horizon's reduced Hessian is positive
   definite: curvature shifted between stages by a backward Riccati recursion, only the free
   controls' flat or negative directions changed (Verschueren et al. 2017; ``convexify``), and
   where there are such directions, the inequality rows active at the iterate first given an
   augmented-Lagrangian term that vanishes on their active set (Bertsekas 1982;
   ``row_penalty``), so that the recursion sees what those rows hold;
3. solves the QP in the optimal-control form of HPIPM (Frison & Diehl 2020) through CasADi's
   ``hpipm`` conic interface, whose Riccati recursion costs O(N);
4. expands the step and recovers the multipliers of the eliminated rows from the QP's
   dynamics multipliers: ``mu_k = -E_r^{-T} [(H dy + grad l)_r + G_r^T nu_k + (0; pi_k)]``.

Full steps are taken; the solve stops when both the constraint violation and the
stationarity residual of the *NLP* are below the tolerance (``Solve_Succeeded``), and reports
``Maximum_Iterations_Exceeded``, ``Stalled`` (the residuals no longer fall fast),
``Search_Direction_Failed`` or ``Invalid_Number_Detected`` otherwise, so that the controller falls back to IPOPT. The object mimics the call and
``stats()`` of a CasADi ``nlpsol``.

References: G. Frison, M. Diehl (2020), HPIPM: a high-performance quadratic programming
framework for model predictive control, IFAC-PapersOnLine 53(2), 6563-6569.
R. Verschueren, M. Zanon, R. Quirynen, M. Diehl (2017), A sparsity preserving convexification
procedure for indefinite quadratic programs arising in direct optimal control, SIAM J. Optim.
27(4), 2085-2109.
D.P. Bertsekas (1982), Constrained Optimization and Lagrange Multiplier Methods, Academic
Press.
D.B. Leineweber, I. Bauer, H.G. Bock, J.P. Schlöder (2003), An efficient multiple shooting
based reduced SQP strategy for large-scale dynamic process optimization, Part I, Computers &
Chemical Engineering 27(2), 157-166.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ghmpc.ocp import blasfeo
from ghmpc.ocp import sqp_kernels as kernels
from ghmpc.ocp.feasibility import max_violation
from ghmpc.ocp.nlp import HorizonParams
from ghmpc.ocp.solvers import SQPOptions

#: The parts of a solve that ``stats()["t_wall_parts"]`` times [s]; the rest of
#: ``t_wall_total`` is the glue between them (numpy's small operations, the step's expansion).
PARTS: tuple[str, ...] = ("evaluate", "hessian", "condense", "reduce", "convexify", "hpipm",
                          "residuals", "sweep")

#: What :meth:`StructuredSQP._evaluate` computes (the rest of its dict are its inputs).
_EVALUATED: tuple[str, ...] = ("g", "jac", "cost", "grad", "tgrad", "thess")


class StructuredSQP:
    """Condensing SQP with HPIPM QPs for a stage-wise OCP (see the module docstring).

    Parameters
    ----------
    stage
        ``stage(z_k, w_k, z_next, d_k, s_k) -> (g_k, l_k)`` (SX Function), whose first
        ``n_alg + nz`` rows are the equalities of the dynamics; ``s_k`` the stage signals.
    terminal
        ``terminal(z_N, d_N) -> l_N`` or None.
    params
        The layout of the parameter vector (horizon ``n``, state size ``nz`` per stage).
    nw
        Controls per stage.
    n_alg
        Dependent variables at the end of ``w_k`` (collocation states; 0 for shooting).
    compile
        ``compile(functions, name)`` returning an object whose ``result()`` is
        ``(functions, note)`` (e.g. :func:`ghmpc.ocp.codegen.start_compile`, which
        compiles in the background while the QP is set up and numba's kernels load), or None
        for interpreted evaluation.
    """

    def __init__(self, stage: ca.Function, terminal: ca.Function | None, params: HorizonParams,
                 nw: int, options: SQPOptions | None = None,
                 compile: Callable[..., Any] | None = None, n_alg: int = 0) -> None:
        self.opt = options or SQPOptions()
        self.params = params
        n, nz = params.n, params.nz
        self.n, self.nz, self.nw, self.n_alg = n, nz, nw, n_alg
        self.nq = nq = nw - n_alg  # free controls per stage
        self.ns = ns = nz + nq  # QP variables per stage
        self.ny = ny = nz + nw + nz  # y_k = [z_k, w_k, z_{k+1}] = [s_k, r_k]
        self.ng = ng = stage.size1_out(0)
        self.n_eq = n_eq = n_alg + nz
        self.n_in = ng - n_eq
        if self.n_in < 0:
            raise ValueError(f"stage has {ng} rows, fewer than the {n_eq} equalities")
        n_d = params.nd
        y, d = ca.SX.sym("y", ny), ca.SX.sym("d", n_d)
        sig = ca.SX.sym("s", params.signals.size)
        lam = ca.SX.sym("lam", ng)
        g, cost = stage(y[:nz], y[nz: nz + nw], y[nz + nw:], d, sig)
        jac_sp = ca.jacobian(g, y)
        # transposed (ny x ng, column-major): the mapped output is then (n, ng, ny) C-ordered,
        # the layout every stage-wise kernel reads, with no copy of the (largest) output
        jac = ca.densify(jac_sp).T
        # the dependent variables must be defined by the equalities
        dep = jac_sp[:n_eq, ns:].sparsity()
        if n_eq and ca.sprank(dep) < n_eq:
            raise ValueError("the dynamics rows do not define the dependent variables")
        self._blocks = _unit_rows(dep, n_eq)
        self._elastic = _elastic_columns(jac_sp.sparsity(), n_eq, nz, ns)
        grad = ca.densify(ca.gradient(cost, y))
        hess = ca.densify(ca.hessian(cost + ca.dot(lam, g), y)[0])
        # two functions: the residual check needs no Hessian, and a converged warm start
        # stops there; the Hessian's evaluates the rows and gradients with it, which the
        # first iteration, whose point always needs its Hessian unless the warm start is
        # already converged, takes from one call (0.52 ms where the two took 0.72 at N = 30,
        # measured; a later iteration's Hessian costs 0.1 ms more than alone)
        funcs = [ca.Function("ghmpc_sqp_stage", [y, d, sig], [g, jac, cost, grad]),
                 ca.Function("ghmpc_sqp_hess", [y, d, sig, lam], [g, jac, cost, grad, hess])]
        if terminal is not None:
            zt, dt_ = ca.SX.sym("zt", nz), ca.SX.sym("dt", n_d)
            t = terminal(zt, dt_)
            funcs.append(ca.Function("ghmpc_sqp_terminal", [zt, dt_],
                                     [t, ca.densify(ca.gradient(t, zt)),
                                      ca.densify(ca.hessian(t, zt)[0])]))
        self.note = "interpreted SX"
        compiling = compile(funcs, "nempc_sqp") if compile is not None else None
        self._n_d = n_d
        blk = nz + nw
        self._blk = blk
        self.nv = n * blk + nz
        # y_k's positions in the NLP's decision vector, and the QP's variables' (s_k, z_N)
        self._y_idx = np.stack([np.arange(k * blk, k * blk + ny) for k in range(n)])
        self._s_idx = np.concatenate([np.arange(k * blk, k * blk + ns) for k in range(n)]
                                     + [np.arange(n * blk, n * blk + nz)])
        self._build_qp()
        self._stats: dict[str, object] = {}
        self._parts = dict.fromkeys(PARTS, 0.0)
        #: the iterations of the last solve, which ``fused_hessian`` follows (a controller's
        #: checkpoint keeps it, so that a resumed run repeats the uninterrupted one)
        self.last_iter = 0
        # numba's machine code loaded now (compiled on the first use on a machine, while the
        # C compiler runs): it cost the first step 0.2 s otherwise (measured)
        kernels.warm()
        if compiling is not None:
            funcs, self.note = compiling.result()
        # fresh outputs per call: an evaluation's arrays outlive the next one (a swept or a
        # shortened step is evaluated beside the iterate), and writing them in place saves
        # copying them
        self._stage_map = _Buffered(funcs[0].map(n), fresh=True, reuse=True)
        self._hess_map = _Buffered(funcs[1].map(n), fresh=True, reuse=True)
        self._terminal = (_Buffered(funcs[2], fresh=True, reuse=True) if terminal is not None
                          else None)

    # ------------------------------------------------------------------ QP structure
    def _build_qp(self) -> None:
        n, nz, ns, n_in = self.n, self.nz, self.ns, self.n_in
        nv = n * ns + nz
        self.nv_qp = nv
        # Hessian: dense stage blocks (ns x ns) and the terminal block (full symmetric pattern)
        rows, cols = [], []
        for k in range(n):
            r, c = np.meshgrid(np.arange(ns), np.arange(ns), indexing="ij")
            rows.append(k * ns + r.ravel(order="F"))
            cols.append(k * ns + c.ravel(order="F"))
        r, c = np.meshgrid(np.arange(nz), np.arange(nz), indexing="ij")
        rows.append(n * ns + r.ravel(order="F"))
        cols.append(n * ns + c.ravel(order="F"))
        self._h_sp, self._h_perm = _pattern(nv, nv, np.concatenate(rows), np.concatenate(cols))
        # rows in HPIPM's order [dyn_0, ineq_0, dyn_1, ...]: dyn_k = [A_k B_k] s_k - z_{k+1}
        nr = nz + n_in
        rows, cols = [], []
        for k in range(n):
            r, c = np.meshgrid(np.arange(nr), np.arange(ns), indexing="ij")
            rows.append(k * nr + r.ravel(order="F"))
            cols.append(k * ns + c.ravel(order="F"))
        for k in range(n):  # the -I on z_{k+1}
            rows.append(k * nr + np.arange(nz))
            cols.append((k + 1) * ns + np.arange(nz))
        self._a_sp, self._a_perm = _pattern(n * nr, nv, np.concatenate(rows),
                                            np.concatenate(cols))
        self._a_const = -np.ones(n * nz)
        opts: dict[str, Any] = {
            "N": n, "nx": [nz] * (n + 1), "nu": [ns - nz] * n + [0], "ng": [n_in] * n + [0],
            "print_problem": False, "error_on_fail": False,
            # bounds beyond this (scaled units) are absent: HPIPM's default 1e8 kept its
            # complementarity residual above tolerance for hundreds of iterations (measured)
            "inf": 1e4,
            "hpipm": {"mode": self.opt.hpipm_mode, "iter_max": self.opt.hpipm_iter_max,
                      "warm_start": 0, "mu0": self.opt.hpipm_mu0,
                      "res_g_max": self.opt.hpipm_tol,
                      "res_b_max": self.opt.hpipm_tol, "res_d_max": self.opt.hpipm_tol,
                      "res_m_max": self.opt.hpipm_tol},
        }
        blasfeo.activate()  # before the first HPIPM conic loads the plugin
        self.qp = ca.conic("ghmpc_qp", "hpipm", {"h": self._h_sp, "a": self._a_sp}, opts)
        self._qp = _Buffered(self.qp)
        # HPIPM again at its looser tolerances where the tight ones end at its step-length
        # floor or iteration cap (26 of 10,800 QP steps in 15 days, measured)
        loose = dict(opts["hpipm"])
        loose.update({f"res_{r}_max": self.opt.hpipm_tol_retry for r in "gbdm"})
        self._qp_retry = _Buffered(ca.conic("ghmpc_qp_retry", "hpipm",
                                            {"h": self._h_sp, "a": self._a_sp},
                                            {**opts, "hpipm": loose}))

    # ------------------------------------------------------------------ evaluation
    def _timed(self, part: str, f: Callable[..., Any], *args: Any) -> Any:
        """``f(*args)``, its wall time added to ``part`` of this solve's ``t_wall_parts``."""
        t = time.perf_counter()
        try:
            return f(*args)
        finally:
            self._parts[part] += time.perf_counter() - t

    def _evaluate(self, w: np.ndarray, p: np.ndarray) -> dict[str, Any]:
        return self._timed("evaluate", self._evaluate_now, w, p)

    def _evaluate_now(self, w: np.ndarray, p: np.ndarray,
                      lam_g: np.ndarray | None = None) -> dict[str, Any]:
        """The stage functions at ``w``; with ``lam_g``, the Lagrangian's Hessian too
        (``"hess"``, from the same call)."""
        n, ny, ng = self.n, self.ny, self.ng
        Y = w[self._y_idx].T  # (ny, n)
        _, D, S, _ = self.params.unpack(p)
        if lam_g is None:
            g, jac, cost, grad = self._stage_map(Y, D[:, :n], S)
        else:
            g, jac, cost, grad, H = self._hess_map(Y, D[:, :n], S, lam_g.reshape(n, ng).T)
        out: dict[str, Any] = {
            "g": g,  # (ng, n) column-major: stage-wise, the NLP's row order
            "jac": jac.reshape(n, ng, ny),  # C-contiguous
            "cost": cost, "grad": grad.reshape(n, ny),  # (n, ny)
            "Y": Y, "D": D, "S": S}
        if lam_g is not None:
            out["hess"] = H.reshape(n, ny, ny)
        if self._terminal is not None:
            t, tg, th = self._terminal(w[self.n * self._blk:], D[:, n])
            out.update(t=float(t[0]), tgrad=tg, thess=th.reshape(self.nz, self.nz))
        return out

    def _hessian(self, ev: dict[str, Any], lam_g: np.ndarray) -> np.ndarray:
        """The stage Hessians of the Lagrangian, (n, ny, ny)."""
        return self._timed("hessian", self._hessian_now, ev, lam_g)

    def _hessian_now(self, ev: dict[str, Any], lam_g: np.ndarray) -> np.ndarray:
        n, ny = self.n, self.ny
        L = lam_g.reshape(n, self.ng).T
        H = self._hess_map(ev["Y"], ev["D"][:, :n], ev["S"], L)[4]
        return H.reshape(n, ny, ny)  # each block symmetric: the order does not matter

    def _objective(self, ev: dict[str, Any]) -> float:
        return float(ev["cost"].sum()) + (float(ev["t"]) if self._terminal is not None else 0.0)

    def _scatter(self, per_stage: np.ndarray, terminal: np.ndarray | None) -> np.ndarray:
        """Sum of stage vectors over ``y_k`` (overlapping at ``z_{k+1}``) in NLP order."""
        out = np.zeros(self.nv)
        np.add.at(out, self._y_idx.ravel(), per_stage.ravel())
        if terminal is not None:
            out[self.n * self._blk:] += terminal
        return out

    def _multiplier_estimate(self, ev: dict[str, Any], lam_g: np.ndarray, lam_x: np.ndarray,
                             w: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
                             ) -> tuple[np.ndarray, np.ndarray]:
        """:func:`~ghmpc.ocp.sqp_kernels.multiplier_estimate` at the current point."""
        n, nz = self.n, self.nz
        kappa = (ev["tgrad"] if self._terminal is not None else np.zeros(nz)) \
            + lam_x[n * self._blk:]
        c = np.ascontiguousarray
        L, lx = kernels.multiplier_estimate(
            c(ev["jac"]), c(ev["grad"]), c(kappa), c(lam_g.reshape(n, self.ng)), c(lam_x),
            self._y_idx, w, lbx, ubx, nz, self.ns, self.n_eq, self.opt.active_tol,
            *self._blocks)
        return L.ravel(), lx

    def _better_multipliers(self, w: np.ndarray, ev: dict[str, Any], lam_g: np.ndarray,
                            lam_x: np.ndarray, du: float, lbx: np.ndarray, ubx: np.ndarray,
                            lbg: np.ndarray, ubg: np.ndarray,
                            ) -> tuple[np.ndarray, np.ndarray, float, bool]:
        """The multipliers and stationarity residual ``du`` at ``w``: the given ones, or the
        first-order estimate where that fits better (after a QP on a modified Hessian its
        multipliers may fit the new point badly), and whether the estimate was taken."""
        if du <= self.opt.tol_du or not self.opt.estimate_multipliers:
            return lam_g, lam_x, du, False
        lg_e, lx_e = self._timed("residuals", self._multiplier_estimate, ev, lam_g, lam_x, w,
                                 lbx, ubx)
        du_e = self._timed("residuals", self._stationarity, ev, lg_e, lx_e, lbx, ubx)
        if du_e < du:
            return lg_e, lx_e, du_e, True
        return lam_g, lam_x, du, False

    def _residuals(self, *args: Any) -> tuple[float, float]:
        """The constraint violation and the stationarity residual at ``w`` (the arguments of
        :meth:`_residuals_now`)."""
        return self._timed("residuals", self._residuals_now, *args)

    def _residuals_now(self, w: np.ndarray, ev: dict[str, Any], lam_g: np.ndarray,
                       lam_x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                       ubg: np.ndarray) -> tuple[float, float]:
        g = ev["g"]
        pr = max(float(np.max(np.maximum(lbg - g, 0.0), initial=0.0)),
                 float(np.max(np.maximum(g - ubg, 0.0), initial=0.0)),
                 float(np.max(np.maximum(lbx - w, 0.0), initial=0.0)),
                 float(np.max(np.maximum(w - ubx, 0.0), initial=0.0)))
        return pr, self._stationarity(ev, lam_g, lam_x, lbx, ubx)

    def _stationarity(self, ev: dict[str, Any], lam_g: np.ndarray, lam_x: np.ndarray,
                      lbx: np.ndarray, ubx: np.ndarray) -> float:
        """The stationarity residual of the Lagrangian at the evaluated point."""
        L = lam_g.reshape(self.n, self.ng)
        per_stage = ev["grad"] + _vec_mat(L, ev["jac"])
        stat = self._scatter(per_stage, ev.get("tgrad")) + lam_x
        stat[lbx == ubx] = 0.0  # the initial state is a parameter
        return float(np.max(np.abs(stat), initial=0.0))

    # ------------------------------------------------------------------ solve
    def __call__(self, *, x0: Any, p: Any, lbx: Any, ubx: Any, lbg: Any, ubg: Any,
                 lam_x0: Any = None, lam_g0: Any = None) -> dict[str, Any]:
        t0 = time.perf_counter()
        self._parts = dict.fromkeys(PARTS, 0.0)
        opt = self.opt
        w = np.array(x0, float).ravel().copy()
        p = np.asarray(p, float).ravel()
        lbx, ubx = np.asarray(lbx, float), np.asarray(ubx, float)
        lbg, ubg = np.asarray(lbg, float), np.asarray(ubg, float)
        lam_g = np.zeros(self.n * self.ng) if lam_g0 is None else np.array(lam_g0, float).ravel()
        lam_x = np.zeros(self.nv) if lam_x0 is None else np.array(lam_x0, float).ravel()
        # a warm start from the previous plan may violate the new bounds by a hair
        w = np.clip(w, lbx, ubx)
        status, it, t_qp, t_eval, qp_iters = "Maximum_Iterations_Exceeded", 0, 0.0, 0.0, 0
        since, backtracks, last, n_estimated, n_sweeps = 0, 0, None, 0, 0
        ev = None
        pr = du = pr_start = du_start = np.inf
        for it in range(opt.max_iter + 1):
            te = time.perf_counter()
            if opt.max_iter > 0 and (it == 0 or (opt.fused_hessian and it < self.last_iter)):
                # with its Hessian (see __init__); a later iterate too where the last solve
                # went on from it: the Hessian then comes at the QP's multipliers
                ev = self._timed("hessian", self._evaluate_now, w, p, lam_g)
            else:
                ev = self._evaluate(w, p)
            t_eval += time.perf_counter() - te
            # every evaluated output, derivatives included: a NaN in a Jacobian alone would
            # reach the multiplier estimate's factorisation, which refuses it
            if not all(np.all(np.isfinite(ev[k])) for k in _EVALUATED if k in ev):
                status = "Invalid_Number_Detected"
                break
            pr_prev, du_prev = pr, du
            pr, du = self._residuals(w, ev, lam_g, lam_x, lbx, ubx, lbg, ubg)
            if it == 0:
                pr_start, du_start = pr, du
            if it >= 1:
                lam_g, lam_x, du, better = self._better_multipliers(w, ev, lam_g, lam_x, du, lbx,
                                                                    ubx, lbg, ubg)
                n_estimated += better
            if pr <= opt.tol_pr and du <= opt.tol_du:
                status = "Solve_Succeeded"
                break
            if opt.feasibility_sweep and it >= 1 and du <= opt.tol_du and pr <= opt.sweep_max_pr:
                # stationary but not yet feasible enough: the dynamics' own Newton step (no
                # QP) usually finishes the solve
                n_sweeps += 1
                te = time.perf_counter()
                done = self._try_sweep(w, ev, p, lam_g, lam_x, lbx, ubx, lbg, ubg)
                t_eval += time.perf_counter() - te
                if done is not None:
                    w, ev, lam_g, lam_x, pr, du = done
                    status = "Solve_Succeeded"
                    break
            if it == opt.max_iter:
                break
            # a Newton step from the shifted plan cuts the residuals by 100x or more (measured);
            # less, from the first step on, is a step outside Newton's region
            stalled = it >= since + 1 and \
                max(pr / max(pr_prev, opt.tol_pr), du / max(du_prev, opt.tol_du)) > opt.stall_ratio
            r_prev = max(pr_prev / opt.tol_pr, du_prev / opt.tol_du)
            if stalled and backtracks < opt.max_backtracks and last is not None and \
                    r_prev > opt.backtrack_above:
                # a shorter step along the last one, if it lowers the residuals enough
                w0, lg0, lx0, dw0, lg1, lx1 = last
                for alpha in (0.5, 0.25):
                    backtracks += 1
                    w_a = np.clip(w0 + alpha * dw0, lbx, ubx)
                    lg_a, lx_a = lg0 + alpha * (lg1 - lg0), lx0 + alpha * (lx1 - lx0)
                    ev_a = self._evaluate(w_a, p)
                    if not np.all(np.isfinite(ev_a["g"])):
                        continue
                    pr_a, du_a = self._residuals(w_a, ev_a, lg_a, lx_a, lbx, ubx, lbg, ubg)
                    lg_a, lx_a, du_a, _ = self._better_multipliers(w_a, ev_a, lg_a, lx_a, du_a,
                                                                   lbx, ubx, lbg, ubg)
                    if max(pr_a / opt.tol_pr, du_a / opt.tol_du) <= (1 - 0.1 * alpha) * r_prev:
                        w, lam_g, lam_x, ev, pr, du = w_a, lg_a, lx_a, ev_a, pr_a, du_a
                        stalled, since = False, it
                        break
            if stalled:
                # no longer converging fast (a Newton step on a modified Hessian, or from a
                # guess outside Newton's region): the caller hands the step to IPOPT
                status = "Stalled"
                break
            te = time.perf_counter()
            if "hess" not in ev:  # the first iterate's came with its evaluation
                ev["hess"] = self._hessian(ev, lam_g)
            t_eval += time.perf_counter() - te
            if not np.all(np.isfinite(ev["hess"])):
                status = "Invalid_Number_Detected"
                break
            tq = time.perf_counter()
            step = self._qp_step(w, ev, lbx, ubx, lbg, ubg, lam_x, lam_g)
            t_qp += time.perf_counter() - tq
            if step is None:
                status = "Search_Direction_Failed"
                break
            dw, lam_g_new, lam_x_new, n_qp = step
            qp_iters += n_qp
            last = (w, lam_g, lam_x, dw, lam_g_new, lam_x_new)
            w = np.clip(w + dw, lbx, ubx)
            lam_g, lam_x = lam_g_new, lam_x_new
        self.last_iter = it
        self._stats = {
            "return_status": status, "success": status == "Solve_Succeeded",
            "iter_count": it, "qp_iterations": qp_iters, "primal_residual": pr,
            "dual_residual": du, "t_wall_total": time.perf_counter() - t0,
            "t_wall_nlp_stage": t_eval, "t_wall_qp": t_qp,
            # iterations whose multipliers were the first-order estimate, not the QP's
            "multipliers_estimated": n_estimated,
            # dynamics-only Newton steps tried (each one evaluation, no QP)
            "feasibility_sweeps": n_sweeps,
            # the residuals of the starting point (a shifted plan: how far the new horizon's
            # problem moved its optimum)
            "start_primal_residual": pr_start, "start_dual_residual": du_start,
            # where the wall time went (PARTS; the rest is glue)
            "t_wall_parts": dict(self._parts),
        }
        f = self._objective(ev) if ev is not None else np.nan
        g = ev["g"] if ev is not None else np.full(self.n * self.ng, np.nan)
        return {"x": w, "f": f, "g": g, "lam_g": lam_g, "lam_x": lam_x}

    def _try_sweep(self, w: np.ndarray, ev: dict[str, Any], p: np.ndarray, lam_g: np.ndarray,
                   lam_x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                   ubg: np.ndarray) -> tuple[Any, ...] | None:
        """The point after :func:`~ghmpc.ocp.sqp_kernels.feasibility_sweep` (states and
        dependent variables moved, free controls held) with its multipliers and residuals, if
        it meets both tolerances; None otherwise (the iterate is kept)."""
        swept = self._sweep(w, ev, p, lbx, ubx, lbg, ubg)
        if swept is None:
            return None
        w_s, ev_s = swept
        pr_s, du_s = self._residuals(w_s, ev_s, lam_g, lam_x, lbx, ubx, lbg, ubg)
        lg, lx, du_s, _ = self._better_multipliers(w_s, ev_s, lam_g, lam_x, du_s, lbx, ubx,
                                                   lbg, ubg)
        if pr_s <= self.opt.tol_pr and du_s <= self.opt.tol_du:
            return w_s, ev_s, lg, lx, pr_s, du_s
        return None

    def repair(self, *, x: Any, p: Any, lbx: Any, ubx: Any, lbg: Any, ubg: Any
               ) -> dict[str, Any] | None:
        """A nearly feasible point ``x`` made feasible by one Newton step on the dynamics with
        the free controls held (:func:`~ghmpc.ocp.sqp_kernels.feasibility_sweep`, the soft
        limits' slacks taking up what the moved states exceed): ``{"x", "f", "g",
        "primal_residual"}`` if the constraint violation is then within ``tol_pr``, else None.
        Stationarity is not asked for: this is how the controller makes a plan of a solve
        that stalled at a kink of the model (docs/control.md, "Stalled solves")."""
        p = np.asarray(p, float).ravel()
        lbx, ubx = np.asarray(lbx, float), np.asarray(ubx, float)
        lbg, ubg = np.asarray(lbg, float), np.asarray(ubg, float)
        w = np.clip(np.array(x, float).ravel(), lbx, ubx)
        ev = self._evaluate(w, p)
        if not np.all(np.isfinite(ev["g"])):
            return None
        swept = self._sweep(w, ev, p, lbx, ubx, lbg, ubg)
        if swept is None:
            return None
        w_s, ev_s = swept
        pr = max_violation(w_s, ev_s["g"], lbx, ubx, lbg, ubg)
        if pr > self.opt.tol_pr:
            return None
        return {"x": w_s, "f": self._objective(ev_s), "g": ev_s["g"], "primal_residual": pr}

    def _sweep(self, w: np.ndarray, ev: dict[str, Any], p: np.ndarray, lbx: np.ndarray,
               ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray
               ) -> tuple[np.ndarray, dict[str, Any]] | None:
        """The point after one feasibility sweep from ``w`` and its evaluation, or None when
        the sweep fails or gives non-finite values."""
        n, ng, n_eq = self.n, self.ng, self.n_eq
        E = np.ascontiguousarray(ev["jac"][:, :n_eq, :])
        e = np.ascontiguousarray(ev["g"].reshape(n, ng)[:, :n_eq])
        try:
            dr = self._timed("sweep", kernels.feasibility_sweep, E, e, self.nz, self.ns,
                             *self._blocks)
        except Exception:  # a singular E_r (numba raises LinAlgError or ValueError)
            return None
        if not np.all(np.isfinite(dr)):
            return None
        w_s = w.copy()
        w_s[self._y_idx[:, self.ns:].ravel()] += dr.ravel()
        w_s = np.clip(w_s, lbx, ubx)
        rows = self._elastic[0]
        if rows.size:
            # an inequality row with its own elastic control (a soft limit's slack) that the
            # moved states violate: that control takes up the violation (the row is linear in
            # it), as it would in the QP's step. The rows at the moved point to first order
            # along the move (what is left is of the order of the move squared), so that one
            # evaluation serves; where that leaves a row violated, it is corrected again
            dy = (w_s - w)[self._y_idx]
            J = ev["jac"][:, n_eq + rows, :]
            g_lin = ev["g"].reshape(n, ng)[:, n_eq + rows] + _mat_vec(J, dy)
            w_s = self._take_up(w_s, self._elastic_excess(g_lin, lbg, ubg), ev["jac"], lbx,
                                ubx)
        ev_s = self._evaluate(w_s, p)
        if not (np.all(np.isfinite(ev_s["g"])) and np.all(np.isfinite(ev_s["grad"]))):
            return None
        if rows.size:
            excess = self._elastic_excess(ev_s["g"].reshape(n, ng)[:, n_eq + rows], lbg, ubg)
            if np.max(np.abs(excess)) > 0.1 * self.opt.tol_pr:
                w_s = self._take_up(w_s, excess, ev_s["jac"], lbx, ubx)
                ev_s = self._evaluate(w_s, p)
                if not (np.all(np.isfinite(ev_s["g"])) and np.all(np.isfinite(ev_s["grad"]))):
                    return None
        return w_s, ev_s

    def _elastic_excess(self, g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> np.ndarray:
        """How far each elastic control's row, whose values are ``g`` (n, rows), lies
        outside its bounds, signed as the move back in (0 within them)."""
        n, ng, n_eq = self.n, self.ng, self.n_eq
        rows = self._elastic[0]
        lo = lbg.reshape(n, ng)[:, n_eq + rows]
        hi = ubg.reshape(n, ng)[:, n_eq + rows]
        return np.where(g > hi, hi - g, np.where(g < lo, lo - g, 0.0))

    def _take_up(self, w: np.ndarray, excess: np.ndarray, jac: np.ndarray, lbx: np.ndarray,
                 ubx: np.ndarray) -> np.ndarray:
        """``w`` with each elastic control moved by what brings its row back within its
        bounds (:meth:`_elastic_excess`; the row is linear in it, its entry in ``jac``)."""
        if not np.any(excess != 0.0):
            return w
        rows, cols = self._elastic
        a = jac[:, self.n_eq + rows, cols]
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = np.where((excess != 0.0) & (a != 0.0), excess / a, 0.0)
        w = w.copy()
        idx = self._y_idx[:, cols]
        w[idx] = np.clip(w[idx] + shift, lbx[idx], ubx[idx])
        return w

    def _solve_qp(self, w: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
                  ubg: np.ndarray, Hr: np.ndarray, gr: np.ndarray, Gr: np.ndarray,
                  g_in: np.ndarray, AB: np.ndarray, b: np.ndarray, Ht: np.ndarray,
                  g_t: np.ndarray, active: np.ndarray | None,
                  rows_at: np.ndarray | None = None) -> tuple[Any, ...] | None:
        """Steps 2-3 of the module docstring on the condensed stage terms: the convexified QP
        (``active``: the free controls held at a bound, for ``riccati``; ``rows_at``: the
        inequality rows active at the iterate, (n, n_in), +1 at the upper bound, -1 at the
        lower, 0 inactive) solved by HPIPM. Returns its step, row and bound multipliers, the
        curvature shift (or None) and HPIPM's iterations; None when HPIPM fails."""
        n, nz, ng, n_eq = self.n, self.nz, self.ng, self.n_eq
        shift = None
        mode = self.opt.convexify
        if mode == "riccati" and active is not None:
            c = np.ascontiguousarray
            Hr, gr, Ht, AB, b = c(Hr), c(gr), c(Ht), c(AB), c(b)
            Hs, gs, shift, n_flat = self._timed("convexify", kernels.shift_curvature, Hr, Ht,
                                                gr, AB, b, nz, self.opt.min_eig, active)
            if n_flat and rows_at is not None and rows_at.any() and self.opt.row_penalty > 0:
                Hp, gp = self._timed("convexify", self._row_penalty, Hr, gr, Gr, g_in, lbg,
                                     ubg, rows_at)
                Hs, gs, shift, _ = self._timed("convexify", kernels.shift_curvature, Hp, Ht,
                                               gp, AB, b, nz, self.opt.min_eig, active)
            Hr, gr = Hs, gs
            Ht = self.opt.min_eig * np.eye(nz)  # the terminal curvature is shifted into N-1
        else:
            Hr = _convexify(Hr, self.opt.min_eig, mode)
            Ht = _convexify(Ht[None], self.opt.min_eig, mode)[0] \
                if self._terminal is not None else self.opt.min_eig * np.eye(nz)
        h_nz = np.concatenate([Hr.transpose(0, 2, 1).ravel(), Ht.ravel(order="F")])[self._h_perm]
        # rows [dyn_k; ineq_k], column-major per stage block
        rows = np.concatenate([AB, Gr], axis=1)  # (n, nz + n_in, ns)
        a_nz = np.concatenate([rows.transpose(0, 2, 1).ravel(), self._a_const])[self._a_perm]
        lbg_k, ubg_k = lbg.reshape(n, ng)[:, n_eq:], ubg.reshape(n, ng)[:, n_eq:]
        lo = np.concatenate([-b, lbg_k - g_in], axis=1).ravel()
        hi = np.concatenate([-b, ubg_k - g_in], axis=1).ravel()
        si = self._s_idx
        nv, na = self.nv_qp, lo.size
        qp_in = (h_nz, np.concatenate([gr.ravel(), g_t]), a_nz, lo, hi, lbx[si] - w[si],
                 ubx[si] - w[si], np.zeros(nv), np.zeros(nv), np.zeros(na), np.zeros(0),
                 np.zeros(0))
        st: dict[str, Any] = {}
        for qp in (self._qp, self._qp_retry):
            try:
                x_qp, _, lam_a, lam_xq = self._timed("hpipm", qp, *qp_in)
            except RuntimeError:
                return None
            st = qp.stats()
            if st.get("success", False):
                break
        else:
            return None
        ds = x_qp.copy()
        if not np.all(np.isfinite(ds)):
            return None
        return ds, lam_a.copy(), lam_xq.copy(), shift, int(st.get("iter_count", 0))

    def _row_penalty(self, Hr: np.ndarray, gr: np.ndarray, Gr: np.ndarray, g_in: np.ndarray,
                     lbg: np.ndarray, ubg: np.ndarray, rows_at: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """The stage blocks and gradients with ``rho_j (a_j ds - c_j)^2 / 2`` added for every
        active row ``j`` (``a_j`` its row of ``Gr``, ``c_j`` its bound less its value,
        ``rho_j = row_penalty / |a_j|^2``): zero, with a zero gradient, wherever the row is
        at its bound (:attr:`SQPOptions.row_penalty`)."""
        n, n_eq = self.n, self.n_eq
        lo = lbg.reshape(n, self.ng)[:, n_eq:]
        hi = ubg.reshape(n, self.ng)[:, n_eq:]
        with np.errstate(invalid="ignore"):
            target = np.where(rows_at > 0, hi - g_in, np.where(rows_at < 0, lo - g_in, 0.0))
        norm2 = np.einsum("kjs,kjs->kj", Gr, Gr)
        rho = np.where((rows_at != 0) & (norm2 > 0.0),
                       self.opt.row_penalty / np.where(norm2 > 0.0, norm2, 1.0), 0.0)
        GrT = Gr.transpose(0, 2, 1)  # (n, ns, n_in)
        Hp = Hr + np.matmul(GrT * rho[:, None, :], Gr)
        gp = gr - np.matmul(GrT, (rho * target)[:, :, None])[:, :, 0]
        return np.ascontiguousarray(Hp), np.ascontiguousarray(gp)

    def _qp_step(self, w: np.ndarray, ev: dict[str, Any], lbx: np.ndarray, ubx: np.ndarray,
                 lbg: np.ndarray, ubg: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int] | None:
        n, nz, ns, ny, ng, n_eq = self.n, self.nz, self.ns, self.ny, self.ng, self.n_eq
        J, gv, H = ev["jac"], ev["g"].reshape(n, ng), ev["hess"]  # H: symmetric blocks
        E, G = J[:, :n_eq, :], J[:, n_eq:, :]
        # 1. condense: dr = M ds + m from E_s ds + E_r dr + e = 0
        try:
            M, m, Er_inv, Er_diag = self._timed(
                "condense", kernels.condense, np.ascontiguousarray(E),
                np.ascontiguousarray(gv[:, :n_eq]), ns, *self._blocks)
        except Exception:  # a singular E_r (numba raises LinAlgError or ValueError)
            return None
        # 2. the reduced Hessian and gradient, the inequality rows in (z_k, q_k)
        c = np.ascontiguousarray
        Hr, gr, Gr, g_in = self._timed("reduce", kernels.reduce, c(H), c(ev["grad"]), c(G),
                                       c(gv[:, n_eq:]), M, m)
        AB = M[:, -nz:, :]  # dz_{k+1} = [A B] ds_k + b_k
        b = m[:, -nz:]
        if self._terminal is not None:
            Ht, g_t = 0.5 * (ev["thess"] + ev["thess"].T), ev["tgrad"].copy()
        else:
            Ht, g_t = np.zeros((nz, nz)), np.zeros(nz)
        active = None
        if self.opt.convexify == "riccati":
            # free controls held at a bound by their multiplier: the recursion treats them as
            # fixed (their curvature does not matter while they stay there)
            qi = self._y_idx[:, nz: ns]
            wq, lo_q, hi_q, lq = w[qi], lbx[qi], ubx[qi], lam_x[qi]
            tol, tol_lam = self.opt.active_tol, self.opt.active_lam
            active = ((wq - lo_q <= tol) & (lq < -tol_lam)) | ((hi_q - wq <= tol) & (lq > tol_lam))
        rows_at = None
        if active is not None and self.n_in:
            # inequality rows held at a bound by their multiplier (the soft limits' rows)
            lg = lam_g.reshape(n, ng)[:, n_eq:]
            tol_lam = self.opt.active_lam
            up = (lg > tol_lam) & np.isfinite(ubg.reshape(n, ng)[:, n_eq:])
            dn = (lg < -tol_lam) & np.isfinite(lbg.reshape(n, ng)[:, n_eq:])
            rows_at = up.astype(np.int64) - dn.astype(np.int64)
        qp_args = (w, lbx, ubx, lbg, ubg, Hr, gr, Gr, g_in, AB, b, Ht, g_t)
        sol = self._solve_qp(*qp_args, active, rows_at)
        if sol is None:
            return None
        if active is not None and self.opt.release_tol > 0:
            # a held control that the QP moves off its bound had the wrong curvature and no
            # coupling in that QP: solved again with it free (the Newton step of the QP's own
            # active set; halved the hand-overs to IPOPT with a 500 g/m2 crop, measured)
            dq = sol[0][: n * ns].reshape(n, ns)[:, nz:]
            released = active & (np.abs(dq) > self.opt.release_tol)
            if released.any():
                n_first = sol[4]
                again = self._solve_qp(*qp_args, active & ~released, rows_at)
                if again is not None:
                    sol = again[:4] + (again[4] + n_first,)
        ds, lam_a, lam_xq, shift, n_qp_iter = sol
        si = self._s_idx
        lam_a = lam_a.reshape(n, nz + self.n_in)
        pi, nu = lam_a[:, :nz].copy(), lam_a[:, nz:]
        if shift is not None:  # the dynamics multipliers of the QP before the shift
            dz_next = np.concatenate([ds[: n * ns].reshape(n, ns)[1:, :nz].ravel(),
                                      ds[n * ns:]]).reshape(n, nz)
            pi += _mat_vec(shift, dz_next)
        # 4. expand: the step of every NLP variable, and the eliminated rows' multipliers
        S = ds[: n * ns].reshape(n, ns)
        dr = _mat_vec(M, S) + m
        dw = np.zeros(self.nv)
        dw[si] = ds
        for_r = self._y_idx[:, ns: ny - nz]  # the dependent controls a_k
        dw[for_r.ravel()] = dr[:, : self.n_alg].ravel()
        dy = np.concatenate([S, dr], axis=1)
        force = (_mat_vec(H, dy) + ev["grad"])[:, ns:] + _vec_mat(nu, G[:, :, ns:])
        force[:, -nz:] += pi
        mu = kernels.eliminated_multipliers(Er_inv, Er_diag, np.ascontiguousarray(force),
                                            *self._blocks)
        lam_g = np.concatenate([mu, nu], axis=1).ravel()
        lam_x = np.zeros(self.nv)
        lam_x[si] = lam_xq
        return dw, lam_g, lam_x, n_qp_iter

    def stats(self) -> dict[str, object]:
        return dict(self._stats)


class _Buffered:
    """A CasADi Function evaluated in place on numpy arrays (``Function.buffer``): converting
    its dense outputs to numpy cost more than evaluating them (3 ms against 0.4 ms per
    horizon, measured). Outputs are reused: each call overwrites the previous results; with
    ``fresh``, each call writes new arrays, which stay the caller's. With ``reuse`` (the
    compiled stage functions) one buffer serves every call, its inputs and outputs set anew
    each time (a new buffer costs 19 us, 7 of them a step at N = 30, measured); HPIPM's
    buffer is made anew per call: its interface returned the first QP's solution again when
    one buffer was re-evaluated with new inputs."""

    def __init__(self, f: ca.Function, fresh: bool = False, reuse: bool = False) -> None:
        self.f = f
        self.fresh = fresh
        self.reuse = reuse
        self._n_in = [f.nnz_in(i) for i in range(f.n_in())]
        self._n_out = [f.nnz_out(i) for i in range(f.n_out())]
        self.out = [np.zeros(k) for k in self._n_out]
        self._buf: Any = None
        self._pair: tuple[ca.FunctionBuffer, Any] | None = None

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        if self.fresh:
            self.out = [np.empty(k) for k in self._n_out]
        pair = self._pair if self._pair is not None else self.f.buffer()
        if self.reuse:
            self._pair = pair
        buf, evaluate = pair
        keep = []
        for i, a in enumerate(args):
            arr = np.ascontiguousarray(np.asarray(a, float).ravel(order="F"))
            if arr.size != self._n_in[i]:
                raise ValueError(f"{self.f.name()}: input {i} has {arr.size} values, "
                                 f"expected {self._n_in[i]}")
            keep.append(arr)
            # (casadi's stubs list a size argument; its binding takes the buffer alone)
            buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        for i, o in enumerate(self.out):
            buf.set_res(i, memoryview(o))  # type: ignore[call-arg, arg-type]
        evaluate()
        self._buf = buf
        return self.out

    def stats(self) -> dict[str, Any]:
        return dict(self._buf.stats())


def _mat_vec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A_k x_k`` for every stage ``k`` (batched matmul: 2-3x faster than ``einsum`` on these
    sizes, measured)."""
    return np.matmul(A, x[..., None])[..., 0]


def _vec_mat(x: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``x_k^T A_k`` for every stage ``k``."""
    return np.matmul(x[:, None, :], A)[:, 0]


def _unit_rows(sp: ca.Sparsity, n_eq: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows of ``E_r`` (pattern ``sp``) with a single entry in a column that no other row
    has, and those columns (solved by a division), and the remaining rows and columns (one
    square solve): ``core_r, core_c, unit_r, unit_c``."""
    rows, cols = (np.array(v, np.int64) for v in sp.get_triplet())
    per_row = np.bincount(rows, minlength=n_eq)
    per_col = np.bincount(cols, minlength=n_eq)
    unit = [(r, c) for r, c in zip(rows, cols, strict=True)
            if per_row[r] == 1 and per_col[c] == 1]
    unit_r = np.array([r for r, _ in unit], np.int64)
    unit_c = np.array([c for _, c in unit], np.int64)
    core_r = np.setdiff1d(np.arange(n_eq), unit_r)
    core_c = np.setdiff1d(np.arange(n_eq), unit_c)
    return core_r, core_c, unit_r, unit_c


def _elastic_columns(jac_sp: ca.Sparsity, n_eq: int, nz: int, ns: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Inequality rows (counted from the first inequality) paired with a free control that
    enters no other row of the stage (a soft limit's slack), and those controls' positions in
    ``y_k``."""
    rows, cols = (np.array(v, np.int64) for v in jac_sp.get_triplet())
    pairs = []
    for c in range(nz, ns):
        r = rows[cols == c]
        if r.size == 1 and r[0] >= n_eq:
            pairs.append((int(r[0]) - n_eq, c))
    pairs.sort()
    return (np.array([r for r, _ in pairs], np.int64), np.array([c for _, c in pairs], np.int64))


def _convexify(H: np.ndarray, min_eig: float, how: str) -> np.ndarray:
    """Each symmetric block made positive definite: eigenvalues below ``min_eig`` raised to it
    (``clip``), or their magnitudes taken first (``reflect``); ``none`` leaves H as it is."""
    if how == "none":
        return H
    lam, V = np.linalg.eigh(H)
    if np.all(lam >= min_eig):
        return H
    lam = np.maximum(np.abs(lam) if how == "reflect" else lam, min_eig)
    return np.einsum("kij,kj,klj->kil", V, lam, V)


def _pattern(nr: int, nc: int, rows: np.ndarray, cols: np.ndarray
             ) -> tuple[ca.Sparsity, np.ndarray]:
    """A sparsity pattern from unique (row, col) entries, and the permutation that takes
    values listed in the entries' order to CasADi's column-major nonzero order."""
    key = cols.astype(np.int64) * nr + rows
    order = np.argsort(key, kind="stable")
    sp = ca.Sparsity.triplet(nr, nc, rows[order].tolist(), cols[order].tolist())
    return sp, order
