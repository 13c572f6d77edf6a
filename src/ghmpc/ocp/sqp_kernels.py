"""The stage-by-stage linear algebra of the structured SQP (:mod:`ghmpc.ocp.sqp`), compiled
with numba.

Each SQP iteration condenses 30-60 stages (a 37 x 37 solve each) and runs one backward
recursion over them (small matrix products and an 8 x 8 eigendecomposition per stage). Written
with numpy, the per-call overhead of those small operations cost 3 ms per iteration, as much as
the QP itself (measured); compiled, they cost a few hundred microseconds. numba caches the
machine code next to this file (or in ``NUMBA_CACHE_DIR``), so only the first process compiles.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def condense(E: np.ndarray, e: np.ndarray, ns: int, core_r: np.ndarray, core_c: np.ndarray,
             unit_r: np.ndarray, unit_c: np.ndarray,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per stage, ``E_r dr = -(e + E_s ds)`` solved as ``dr = M ds + m``.

    ``E`` (n, n_eq, ns + n_eq) holds ``[E_s, E_r]``, ``e`` (n, n_eq) the residuals. Rows
    ``unit_r`` have one entry in ``E_r``, in the columns ``unit_c`` that no other row has (the
    previous-input rows ``v_prev' - v = 0``): they are divided out; the other rows and columns
    (``core_r``, ``core_c``) are one square solve. Returns ``M`` (n, n_eq, ns), ``m``
    (n, n_eq), the core blocks' inverses and the unit entries, which the multiplier recovery
    reuses.
    """
    n, neq = E.shape[0], E.shape[1]
    nc, nu = core_r.size, unit_r.size
    M = np.empty((n, neq, ns))
    m = np.empty((n, neq))
    inv = np.empty((n, nc, nc))
    diag = np.empty((n, nu))
    Ec = np.empty((nc, nc))
    Rc = np.empty((nc, ns + 1))
    for k in range(n):
        Ek = E[k]
        for a in range(nc):
            for b in range(nc):
                Ec[a, b] = Ek[core_r[a], ns + core_c[b]]
            Rc[a, :ns] = Ek[core_r[a], :ns]
            Rc[a, ns] = e[k, core_r[a]]
        if nc:
            Ei = np.linalg.inv(Ec)
            inv[k] = Ei
            X = Ei @ Rc
            for a in range(nc):
                M[k, core_c[a]] = -X[a, :ns]
                m[k, core_c[a]] = -X[a, ns]
        for a in range(nu):
            d = Ek[unit_r[a], ns + unit_c[a]]
            diag[k, a] = d
            M[k, unit_c[a]] = -Ek[unit_r[a], :ns] / d
            m[k, unit_c[a]] = -e[k, unit_r[a]] / d
    return M, m, inv, diag


@njit(cache=True)
def feasibility_sweep(E: np.ndarray, e: np.ndarray, nz: int, ns: int, core_r: np.ndarray,
                      core_c: np.ndarray, unit_r: np.ndarray, unit_c: np.ndarray) -> np.ndarray:
    """One Newton step on the dynamics alone, the free controls held: from ``dz_0 = 0``, stage
    by stage, ``E_r dr_k = -(e_k + E_z dz_k)`` and ``dz_{k+1}`` the last ``nz`` entries of
    ``dr_k`` (one square solve per stage, with one right-hand side; the blocks as in
    :func:`condense`). Returns ``dr`` (n, n_eq): the steps of ``(a_k, z_{k+1})``."""
    n, neq = E.shape[0], E.shape[1]
    nc, nu = core_r.size, unit_r.size
    dr = np.empty((n, neq))
    dz = np.zeros(nz)
    Ec = np.empty((nc, nc))
    rc = np.empty(nc)
    for k in range(n):
        Ek = E[k]
        for a in range(nc):
            for b in range(nc):
                Ec[a, b] = Ek[core_r[a], ns + core_c[b]]
            acc = e[k, core_r[a]]
            for i in range(nz):
                acc += Ek[core_r[a], i] * dz[i]
            rc[a] = -acc
        if nc:
            x = np.linalg.solve(Ec, rc)
            for a in range(nc):
                dr[k, core_c[a]] = x[a]
        for a in range(nu):
            acc = e[k, unit_r[a]]
            for i in range(nz):
                acc += Ek[unit_r[a], i] * dz[i]
            dr[k, unit_c[a]] = -acc / Ek[unit_r[a], ns + unit_c[a]]
        dz = dr[k, neq - nz:].copy()
    return dr


@njit(cache=True)
def reduce(H: np.ndarray, grad: np.ndarray, G: np.ndarray, g_in: np.ndarray, M: np.ndarray,
           m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each stage's QP terms in ``s = (z_k, q_k)`` once ``dr = M ds + m`` is substituted.

    With ``T = [I; M]`` and ``t = [0; m]``: the Hessian ``T^T H T``, the gradient
    ``T^T (grad + H t)``, the inequality rows ``G T`` and their offset ``g_in + G t``, written
    blockwise (``H_ss + H_sr M + (H_sr M)^T + M^T H_rr M``) to skip the identity's products.
    """
    n, ns = H.shape[0], M.shape[2]
    n_in = G.shape[1]
    Hr = np.empty((n, ns, ns))
    gr = np.empty((n, ns))
    Gr = np.empty((n, n_in, ns))
    gi = np.empty((n, n_in))
    for k in range(n):
        Hk = H[k]
        Mk = np.ascontiguousarray(M[k])
        Hsr = np.ascontiguousarray(Hk[:ns, ns:])
        Hrr = np.ascontiguousarray(Hk[ns:, ns:])
        HrrM = Hrr @ Mk
        X = Hsr @ Mk
        Hr[k] = Hk[:ns, :ns] + X + X.T + np.ascontiguousarray(Mk.T) @ HrrM
        mk = np.ascontiguousarray(m[k])
        gf_s = grad[k, :ns] + Hsr @ mk
        gf_r = grad[k, ns:] + Hrr @ mk
        gr[k] = gf_s + np.ascontiguousarray(Mk.T) @ gf_r
        if n_in:
            Gk = G[k]
            Gs = np.ascontiguousarray(Gk[:, :ns])
            Grr = np.ascontiguousarray(Gk[:, ns:])
            Gr[k] = Gs + Grr @ Mk
            gi[k] = g_in[k] + Grr @ mk
    return Hr, gr, Gr, gi


@njit(cache=True)
def eliminated_multipliers(inv: np.ndarray, diag: np.ndarray, force: np.ndarray,
                           core_r: np.ndarray, core_c: np.ndarray, unit_r: np.ndarray,
                           unit_c: np.ndarray) -> np.ndarray:
    """``mu_k = -E_r^{-T} force_k`` for every stage, from :func:`condense`'s blocks."""
    n, neq = force.shape
    nc = core_r.size
    mu = np.empty((n, neq))
    fc = np.empty(nc)
    for k in range(n):
        for a in range(nc):
            fc[a] = force[k, core_c[a]]
        if nc:
            x = np.ascontiguousarray(inv[k].T) @ fc
            for a in range(nc):
                mu[k, core_r[a]] = -x[a]
        for a in range(unit_r.size):
            mu[k, unit_r[a]] = -force[k, unit_c[a]] / diag[k, a]
    return mu


@njit(cache=True)
def shift_curvature(Hr: np.ndarray, Ht: np.ndarray, gr: np.ndarray, AB: np.ndarray,
                    b: np.ndarray, nz: int, min_eig: float, active: np.ndarray,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A convex QP with the same solution wherever the horizon's reduced Hessian is positive
    definite (the convexification of Verschueren, Zanon, Quirynen & Diehl 2017, SIAM J. Optim.
    27(4)).

    Adding ``1/2 dz_{k+1}^T P_{k+1} dz_{k+1}`` to stage ``k`` (written through the dynamics
    ``dz_{k+1} = [A_k B_k] ds_k + b_k``, ``AB`` and ``b``) and subtracting it from stage ``k + 1``
    leaves the objective unchanged on the dynamics. ``P_k`` from a backward Riccati recursion
    from ``P_N = Ht`` (the terminal block, which becomes zero) makes every stage block
    ``[[S^T R^-1 S, S^T], [S, R]]`` positive semidefinite. A stage's reduced Hessian ``R`` in
    its free controls is changed only where it is not positive definite: eigen-directions with
    curvature below ``min_eig`` get ``min_eig`` and lose their coupling ``S`` to the state, so
    that the QP takes them to their bounds (as an eigenvalue clip does) without ``1/min_eig``
    entering the recursion. Free controls in ``active`` (n, nq), held at a bound by their
    multiplier, are left out of the recursion with only their own curvature: that does not
    change the step while they stay there.

    Returns the new stage blocks (n, ns, ns), the stage gradients, ``P_{k+1}`` per stage
    (the QP's dynamics multipliers are those of the unshifted QP minus ``P_{k+1} dz_{k+1}``)
    and the number of eigen-directions that were raised to ``min_eig`` (0: the QP is the
    Newton QP).
    """
    n, ns = Hr.shape[0], Hr.shape[1]
    nq = ns - nz
    out = np.empty_like(Hr)
    gr = gr.copy()
    P_next = np.empty((n, nz, nz))
    P = np.ascontiguousarray(Ht).copy()
    idx = np.empty(nq, np.int64)
    n_flat = 0
    for k in range(n - 1, -1, -1):
        F = np.ascontiguousarray(AB[k])
        PF = P @ F
        Gk = Hr[k] + np.ascontiguousarray(F.T) @ PF
        gr[k] += np.ascontiguousarray(PF.T) @ np.ascontiguousarray(b[k])
        P_next[k] = P
        nf = 0
        for j in range(nq):
            if not active[k, j]:
                idx[nf] = j
                nf += 1
        S = np.zeros((nq, nz))
        R = np.zeros((nq, nq))
        for j in range(nq):  # a control held at a bound: its own curvature, no coupling
            if active[k, j]:
                R[j, j] = max(abs(Gk[nz + j, nz + j]), min_eig)
        SK = np.zeros((nz, nz))
        if nf > 0:
            Rf = np.empty((nf, nf))
            Sf = np.empty((nf, nz))
            for a in range(nf):
                ia = nz + idx[a]
                Sf[a] = Gk[ia, :nz]
                for c in range(nf):
                    ic = nz + idx[c]
                    Rf[a, c] = 0.5 * (Gk[ia, ic] + Gk[ic, ia])
            lam, V = np.linalg.eigh(Rf)
            W = np.ascontiguousarray(V.T) @ Sf  # (nf, nz): the coupling per eigen-direction
            Ws = np.empty_like(W)
            lam_c = np.empty(nf)
            for a in range(nf):
                if lam[a] >= min_eig:
                    Ws[a] = W[a] / lam[a]
                    lam_c[a] = lam[a]
                else:  # flat or negative: curvature min_eig, decoupled from the state
                    n_flat += 1
                    W[a] = 0.0
                    Ws[a] = 0.0
                    lam_c[a] = min_eig
            SK = np.ascontiguousarray(W.T) @ Ws
            S_f = V @ W
            R_f = (V * lam_c) @ np.ascontiguousarray(V.T)
            for a in range(nf):
                S[idx[a]] = S_f[a]
                for c in range(nf):
                    R[idx[a], idx[c]] = R_f[a, c]
        P = Gk[:nz, :nz] - SK
        P = 0.5 * (P + np.ascontiguousarray(P.T))
        for i in range(nz):
            for j in range(nz):
                out[k, i, j] = SK[i, j] + (min_eig if i == j else 0.0)
        out[k, :nz, nz:] = S.T
        out[k, nz:, :nz] = S
        out[k, nz:, nz:] = R
    return out, gr, P_next, n_flat


@njit(cache=True)
def multiplier_estimate(J: np.ndarray, grad: np.ndarray, kappa_end: np.ndarray,
                        lam_g: np.ndarray, lam_x: np.ndarray, y_idx: np.ndarray,
                        w: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, nz: int, ns: int,
                        n_eq: int, at_bound: float, core_r: np.ndarray, core_c: np.ndarray,
                        unit_r: np.ndarray, unit_c: np.ndarray,
                        ) -> tuple[np.ndarray, np.ndarray]:
    """First-order multipliers at the current point, by one backward sweep over the stages.

    Keeps the inequality rows' multipliers and the states' bound multipliers; sets each stage's
    dynamics multipliers so that stationarity holds exactly in its eliminated variables and in
    ``z_{k+1}`` (``E_r^T mu_k = -(grad_r + G_r^T nu_k + (0; kappa_k))``, ``kappa_k`` the next
    stage's force on ``z_{k+1}``, ``kappa_end`` the terminal's), and the free controls' bound
    multipliers to what their stationarity asks where the control is within ``at_bound`` of a
    bound that the sign allows (0 elsewhere). After a QP on a modified Hessian the QP's own
    multipliers can be far off while the step is good (at N = 60 the stationarity
    residual rose 30-fold while the constraint violation fell to 1e-7); these are the
    multipliers that point fits best. ``lam_g`` is (n, ng), ``lam_x`` the NLP's. ``E_r^T``
    is solved in the blocks of :func:`condense` (one square solve of the core rows, a division
    per unit row), and the small products are loops: this runs on every SQP iteration after
    the first, and the full solve and the transposed copies took most of its time.
    """
    n, ng, ny = J.shape[0], J.shape[1], J.shape[2]
    nr = ny - ns
    nc = core_r.size
    L = lam_g.copy()
    lx = lam_x.copy()
    kappa = kappa_end.copy()
    nq = ns - nz
    force = np.empty(nr)
    A = np.empty((nc, nc))
    f = np.empty(nc)
    for k in range(n - 1, -1, -1):
        Jk = J[k]
        for c in range(nr):
            acc = grad[k, ns + c]
            for i in range(n_eq, ng):
                acc += Jk[i, ns + c] * L[k, i]
            force[c] = acc
        for i in range(nz):
            force[nr - nz + i] += kappa[i]
        # E_r^T mu = -force: the unit rows' single entries lie in columns no other row has
        for a in range(unit_r.size):
            L[k, unit_r[a]] = -force[unit_c[a]] / Jk[unit_r[a], ns + unit_c[a]]
        if nc:
            for a in range(nc):
                f[a] = -force[core_c[a]]
                for b in range(nc):
                    A[a, b] = Jk[core_r[b], ns + core_c[a]]
            mu = np.linalg.solve(A, f)
            for b in range(nc):
                L[k, core_r[b]] = mu[b]
        kappa = np.empty(nz)
        for j in range(nz):
            acc = grad[k, j] + lx[y_idx[k, j]]
            for i in range(ng):
                acc += Jk[i, j] * L[k, i]
            kappa[j] = acc
        for j in range(nq):
            gq = grad[k, nz + j]
            for i in range(ng):
                gq += Jk[i, nz + j] * L[k, i]
            v = y_idx[k, nz + j]
            if w[v] - lbx[v] <= at_bound and gq > 0.0:
                lx[v] = -gq
            elif ubx[v] - w[v] <= at_bound and gq < 0.0:
                lx[v] = -gq
            else:
                lx[v] = 0.0
    return L, lx


def warm() -> None:
    """Compile (or load from numba's cache) every kernel for the argument types the SQP
    passes, on tiny arrays: a first run then does not pay for it (the app's workers call it
    as they start)."""
    idx = np.arange(2, dtype=np.int64)
    none = np.zeros(0, np.int64)
    M, m, inv, diag = condense(np.ones((1, 2, 3)) + np.eye(2, 3)[None], np.ones((1, 2)), 1,
                               idx, idx, none, none)
    reduce(np.eye(3)[None].copy(), np.ones((1, 3)), np.ones((1, 1, 3)), np.ones((1, 1)), M, m)
    eliminated_multipliers(inv, diag, np.ones((1, 2)), idx, idx, none, none)
    feasibility_sweep(np.ones((1, 2, 3)) + np.eye(2, 3)[None], np.ones((1, 2)), 1, 1, idx, idx,
                      none, none)
    shift_curvature(np.eye(2)[None].copy(), np.eye(1), np.ones((1, 2)), np.ones((1, 1, 2)),
                    np.ones((1, 1)), 1, 1e-6, np.zeros((1, 1), np.bool_))
    # one stage: z (1), q (1), r = (z_next) (1); one equality row
    multiplier_estimate(np.array([[[1.0, 1.0, 1.0]]]), np.ones((1, 3)), np.ones(1),
                        np.ones((1, 1)), np.zeros(3), np.array([[0, 1, 2]], np.int64),
                        np.zeros(3), -np.ones(3), np.ones(3), 1, 2, 1, 1e-6,
                        np.zeros(1, np.int64), np.zeros(1, np.int64), none, none)


__all__ = ["condense", "eliminated_multipliers", "feasibility_sweep", "multiplier_estimate",
           "reduce",
           "shift_curvature", "warm"]
