"""An NLP over a horizon of stages: the stage-ordered layout, the mapped MX problem, and
its exact derivatives assembled from one stage's (docs/control.md, "Speed")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ghmpc.ocp.signals import StageParams


@dataclass
class Layout:
    """Where each stage's variables sit in the stage-ordered decision vector
    ``[z_0, w_0, z_1, w_1, ..., z_N]``."""

    n: int
    nz: int  # augmented state size per stage
    nw_stage: int  # controls per stage (inputs + slacks + collocation)
    n_coll: int
    n_s: int  # soft-limit slacks per stage (0 when the limits are not in the objective)
    nu: int  # inputs per stage, at the head of the controls

    @property
    def slacks(self) -> slice:
        """The slacks within a stage's controls ``w_k``."""
        return slice(self.nu, self.nu + self.n_s)

    @property
    def collocation(self) -> slice:
        """The collocation states within a stage's controls ``w_k``."""
        return slice(self.nu + self.n_s, self.nu + self.n_s + self.n_coll)

    def z(self, k: int) -> slice:
        start = k * (self.nz + self.nw_stage)
        return slice(start, start + self.nz)

    def w(self, k: int) -> slice:
        start = k * (self.nz + self.nw_stage) + self.nz
        return slice(start, start + self.nw_stage)

    @property
    def size(self) -> int:
        return self.n * (self.nz + self.nw_stage) + self.nz


@dataclass(frozen=True)
class HorizonParams:
    """Where each part sits in the horizon NLP's parameter vector
    ``[z_0; vec(D); vec(S); u_prev]``: ``z_0`` the initial stage state (``nz``), ``D`` the
    (nd, N + 1) disturbances of the stages, ``S`` the (``signals.size``, N) stage signals of
    the N intervals laid out by :class:`~ghmpc.ocp.signals.StageParams`, ``u_prev`` the
    ``nu_prev`` inputs applied before the horizon (none where the state carries them)."""

    n: int
    nz: int
    nd: int
    signals: StageParams
    nu_prev: int = 0

    @property
    def z0(self) -> slice:
        return slice(0, self.nz)

    @property
    def d(self) -> slice:
        return slice(self.nz, self.nz + self.nd * (self.n + 1))

    @property
    def s(self) -> slice:
        start = self.d.stop
        return slice(start, start + self.signals.size * self.n)

    @property
    def u_prev(self) -> slice:
        return slice(self.s.stop, self.s.stop + self.nu_prev)

    @property
    def size(self) -> int:
        return self.u_prev.stop

    def pack(self, z0: np.ndarray, D: np.ndarray, S: np.ndarray,
             u_prev: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector from ``z_0``, the (nd, N + 1) ``D``, the (n_s, N) ``S`` and
        ``u_prev``."""
        parts = [np.asarray(z0, float), np.asarray(D, float).ravel(order="F"),
                 np.asarray(S, float).ravel(order="F")]
        if self.nu_prev:
            parts.append(np.asarray(u_prev, float))
        return np.concatenate(parts)

    def unpack(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(z_0, D, S, u_prev)`` of a parameter vector (numpy), D (nd, N + 1), S (n_s, N)."""
        n = self.n
        return (p[self.z0], p[self.d].reshape(n + 1, self.nd).T,
                p[self.s].reshape(n, self.signals.size).T, p[self.u_prev])


class HorizonNLP:
    """The horizon's symbols: decision vector ``W`` and parameters ``P`` laid out by
    :class:`HorizonParams` (``D`` the (nd, N + 1) disturbances, ``S`` the stage signals of
    the N intervals, ``u_prev`` the input applied before the horizon, scaled to 0..1).

    ``move_weight`` > 0 adds the move penalty ``move_weight * sum_k |v_k - v_{k-1}|^2`` (with
    ``v_{-1} = u_prev``) as one quadratic over the inputs of consecutive stages, so that the
    state need not carry the previous input (``u_prev_param``: ``u_prev`` is a parameter).
    """

    def __init__(self, layout: Layout, nd: int, signals: StageParams, move_weight: float = 0.0,
                 u_prev_param: bool = False) -> None:
        n, nz, nu = layout.n, layout.nz, layout.nu
        self.layout = layout
        self.params = HorizonParams(n, nz, nd, signals, nu if u_prev_param else 0)
        self.move_weight = float(move_weight)
        self.W = ca.MX.sym("w", layout.size)
        self.p_z0 = ca.MX.sym("z0", nz)
        self.p_d = ca.MX.sym("d", nd, n + 1)
        self.p_s = ca.MX.sym("s", signals.size, n)
        parts = [self.p_z0, ca.vec(self.p_d), ca.vec(self.p_s)]
        self.p_uprev = ca.MX.sym("u_prev", nu) if u_prev_param else None
        if self.p_uprev is not None:
            parts.append(self.p_uprev)
        elif self.move_weight:
            raise ValueError("a move penalty across stages needs u_prev as a parameter")
        self.P = ca.vertcat(*parts)

    def _inputs(self) -> ca.MX:
        """The inputs ``v_0 … v_{N-1}`` as an (nu, N) matrix."""
        lay = self.layout
        cols = [self.W[lay.w(k).start: lay.w(k).start + lay.nu] for k in range(lay.n)]
        return ca.horzcat(*cols)

    def move_term(self) -> tuple[ca.MX, ca.MX, ca.DM]:
        """The move penalty, its gradient in ``W`` and its constant Hessian (upper triangle).
        Zero when there is no cross-stage move penalty."""
        W = self.W
        if not self.move_weight or self.p_uprev is None:
            return ca.MX(0), ca.MX(W.shape[0], 1), ca.DM(W.shape[0], W.shape[0])
        V = self._inputs()
        prev = ca.horzcat(self.p_uprev, V[:, :-1])
        q = self.move_weight * ca.sumsqr(V - prev)
        grad = ca.gradient(q, W)
        hess = ca.evalf(ca.triu(ca.hessian(q, W)[0]))
        return q, grad, ca.sparsify(hess)

    def plain(self, stage: ca.Function, terminal: ca.Function | None) -> dict[str, ca.MX]:
        """The NLP as one mapped MX expression; the solver differentiates it."""
        lay, W, P, p_d, p_s = self.layout, self.W, self.P, self.p_d, self.p_s
        n, nz, blk = lay.n, lay.nz, lay.nz + lay.nw_stage
        Wm = ca.reshape(W[: n * blk], blk, n)
        zN = W[n * blk:]
        Znext = ca.horzcat(Wm[:nz, 1:], zN) if n > 1 else zN
        Gm, Jm = stage.map(n)(Wm[:nz, :], Wm[nz:, :], Znext, p_d[:, :n], p_s)
        J = ca.sum2(Jm) + self.move_term()[0]
        if terminal is not None:
            J = J + terminal(zN, p_d[:, n])
        return {"x": W, "p": P, "f": J, "g": ca.vec(Gm)}

    def stage_derivative_functions(self, stage: ca.Function, terminal: ca.Function | None
                                   ) -> list[ca.Function]:
        """One stage's objective value and gradient, constraints and Jacobian, and Lagrangian
        Hessian (and the terminal's), as SX Functions of ``y_k = [z_k, w_k, z_{k+1}]``: what
        :meth:`stagewise_derivatives` maps over the horizon (and compiles)."""
        lay = self.layout
        nz, blk = lay.nz, lay.nz + lay.nw_stage
        ny = blk + nz
        ng = stage.size1_out(0)
        ys = ca.SX.sym("y", ny)
        d_s, s_s = ca.SX.sym("d", self.params.nd), ca.SX.sym("s", self.params.signals.size)
        sig, lam = ca.SX.sym("sigma"), ca.SX.sym("lam", ng)
        g_s, j_s = stage(ys[:nz], ys[nz:blk], ys[blk:], d_s, s_s)
        ins = [ys, d_s, s_s]
        # value and derivative together: IPOPT asks for both at the same point, and the
        # objective alone is cheap (its terms use the interval-end state variable, not the
        # transcription's end point)
        funcs = [
            ca.Function("ghmpc_grad", ins, [j_s, ca.densify(ca.gradient(j_s, ys))]),
            ca.Function("ghmpc_jac", ins, [g_s, ca.jacobian(g_s, ys)]),
            ca.Function("ghmpc_hess", [*ins, sig, lam],
                        [ca.triu(ca.hessian(sig * j_s + ca.dot(lam, g_s), ys)[0])]),
        ]
        if terminal is not None:
            zt, dt_ = ca.SX.sym("zt", nz), ca.SX.sym("dt", self.params.nd)
            t_s = terminal(zt, dt_)
            funcs += [ca.Function("ghmpc_term", [zt, dt_], [t_s, ca.densify(ca.gradient(t_s, zt))]),
                      ca.Function("ghmpc_term_hess", [zt, dt_, sig],
                                  [ca.triu(ca.hessian(sig * t_s, zt)[0])])]
        return funcs

    def stagewise_derivatives(self, stage: ca.Function, terminal: ca.Function | None, jit: bool,
                              compiled: Any = None, name: str = "ocp_stage"
                              ) -> tuple[dict[str, ca.Function], str]:
        """The NLP's exact derivatives, written per stage and assembled.

        Stage k's constraints and cost depend only on ``y_k = [z_k, w_k, z_{k+1}]``, a
        contiguous slice of the decision vector. The gradient, constraint Jacobian and
        Lagrangian Hessian of one stage are SX Functions (compiled to C with ``jit``, or
        taken from ``compiled``, a :class:`ghmpc.ocp.codegen.Compilation` of
        :meth:`stage_derivative_functions` started earlier), mapped over the horizon;
        constant 0/1 matrices scatter their nonzeros into the NLP's sparse matrices (the
        overlapping ``z_{k+1}`` blocks of the Hessian add up). Evaluating them costs a
        fraction of differentiating the mapped MX graph (measured in
        ``benchmarks/bench_mpc.py``), and their C is one stage, not N inlined copies.
        """
        lay, W, P, p_d, p_s = self.layout, self.W, self.P, self.p_d, self.p_s
        n, nz, blk = lay.n, lay.nz, lay.nz + lay.nw_stage
        ny = blk + nz
        ng = stage.size1_out(0)
        note = "stage-wise, interpreted SX"
        if compiled is not None:
            funcs, how = compiled.result()
            note = f"stage-wise, {how}"
        else:
            funcs = self.stage_derivative_functions(stage, terminal)
            if jit:
                from ghmpc.ocp.codegen import compile_functions

                funcs, how = compile_functions(funcs, name)
                note = f"stage-wise, {how}"
        f_grad, f_jac, f_hess = funcs[:3]

        # y_k for all stages: one gather of the decision vector
        idx = np.concatenate([np.arange(k * blk, k * blk + ny) for k in range(n)])
        Y = ca.reshape(W[idx.tolist()], ny, n)
        D = p_d[:, :n]
        zN = W[n * blk:]
        Jm, Gr = f_grad.map(n)(Y, D, p_s)
        Gm, Jb = f_jac.map(n)(Y, D, p_s)
        q_move, g_move, h_move = self.move_term()
        f = ca.sum2(Jm) + q_move
        if terminal is not None:
            f_t, g_t = funcs[3](zN, p_d[:, n])
            f = f + f_t
        G = ca.vec(Gm)

        # gradient: scatter-add of the stage gradients (and the terminal one)
        rows = [idx]
        if terminal is not None:
            rows.append(np.arange(n * blk, n * blk + nz))
        r = np.concatenate(rows)
        A = ca.DM(ca.Sparsity.triplet(lay.size, r.size, r.tolist(), list(range(r.size))), 1.0)
        vals = [ca.vec(Gr)]
        if terminal is not None:
            vals.append(g_t)
        grad = ca.mtimes(A, ca.vertcat(*vals)) + g_move

        # constraint Jacobian: the stages' row blocks are disjoint, so a permutation suffices
        sp_b = f_jac.sparsity_out(1)
        bi, bj = (np.array(v) for v in sp_b.get_triplet())
        ri = np.concatenate([k * ng + bi for k in range(n)])
        cj = np.concatenate([k * blk + bj for k in range(n)])
        order = np.lexsort((ri, cj))  # column-major, as casadi stores nonzeros
        sp_j = ca.Sparsity.triplet(n * ng, lay.size, ri.tolist(), cj.tolist())
        jac = ca.MX(sp_j, Jb.nz[order.tolist()])

        # Lagrangian Hessian (upper triangle): overlapping blocks add
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", n * ng)
        sp_h = f_hess.sparsity_out(0)
        hi, hj = (np.array(v) for v in sp_h.get_triplet())
        hr = [np.concatenate([k * blk + hi for k in range(n)])]
        hc = [np.concatenate([k * blk + hj for k in range(n)])]
        hv = [ca.vec(f_hess.map(n)(Y, D, p_s, lam_f, ca.reshape(lam_g, ng, n)).nz[:])]
        if terminal is not None:
            ti, tj = (np.array(v) for v in funcs[4].sparsity_out(0).get_triplet())
            hr.append(n * blk + ti)
            hc.append(n * blk + tj)
            hv.append(ca.vec(funcs[4](zN, p_d[:, n], lam_f).nz[:]))
        if h_move.nnz():
            mi, mj = (np.array(v) for v in h_move.sparsity().get_triplet())
            hr.append(mi)
            hc.append(mj)
            hv.append(lam_f * ca.DM(h_move.nonzeros()))
        hr_a, hc_a = np.concatenate(hr), np.concatenate(hc)
        sp_hf, where = pattern_of(lay.size, hr_a, hc_a)
        S = ca.DM(ca.Sparsity.triplet(sp_hf.nnz(), hr_a.size, where.tolist(),
                                      list(range(hr_a.size))), 1.0)
        hess = ca.MX(sp_hf, ca.mtimes(S, ca.vertcat(*hv)))

        fns = {
            "grad_f": ca.Function("nlp_grad_f", [W, P], [f, grad], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("nlp_jac_g", [W, P], [G, jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [W, P, lam_f, lam_g], [hess],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }
        return fns, note


def pattern_of(n: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    """Sparsity of the union of (row, col) entries and each entry's nonzero index in it."""
    # an empty block (a terminal term without curvature) is a float array: indices are ints
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    key = cols * n + rows
    uniq, where = np.unique(key, return_inverse=True)  # sorted by column, then row
    sp = ca.Sparsity.triplet(n, n, (uniq % n).tolist(), (uniq // n).tolist())
    return sp, where


__all__ = ["HorizonNLP", "HorizonParams", "Layout", "pattern_of"]
