"""The solvers of the economic MPC's NLP and their options from :class:`MPCSettings`
(docs/control.md)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.ocp.solvers import (
    BackendOptions,
    FatropOptions,
    IpoptOptions,
    SqpMethodOptions,
    SQPOptions,
    nlpsol,
)

if TYPE_CHECKING:
    from ghmpc.control.nmpc.problem import EconomicOCP


def ipopt_options(st: MPCSettings) -> IpoptOptions:
    """IPOPT as the MPC runs it. It is warm-started with the shifted primal solution only
    (``bound_push``, ``bound_frac`` 1e-4): restarting from the previous multipliers at a tiny
    barrier parameter (``warm_start_init_point``) made it stall whenever the active set
    changed (measured: 10 failures in 60 steps, against 0 in 720). The problem is scaled by
    SCALING already; MUMPS' own scaling of the KKT matrix cost 40 % of IPOPT's time for no
    fewer iterations (measured)."""
    return IpoptOptions(print_level=5 if st.verbose else 0, tol=st.tol, max_iter=st.max_iter,
                        acceptable_tol=1e-4, acceptable_iter=5, mu_strategy="adaptive",
                        bound_push=1e-4, bound_frac=1e-4, mumps_permuting_scaling=0,
                        mumps_scaling=0, hessian_approximation=st.hessian,
                        extra=dict(st.solver_options))


#: Consecutive iterates at IPOPT's acceptable level (1e-4) after which the fast path's
#: fallback (IPOPT from the shifted guess) stops: IPOPT's own default. With the reference's 5
#: (:func:`ipopt_options`), 11 of the 2,160 steps of 3 corrected days ended there, one to a
#: few iterations short of the tolerance (their residuals about 1e-6); with 15, 1 did
#: (docs/control.md, "The fast path").
FALLBACK_ACCEPTABLE_ITER = 15
#: Iterations of the fast path's fallback on a day-ahead grid, at least: IPOPT from the
#: shifted guess needs more of them there than on N intervals of dt (the steps of 15 paper
#: days that ran through the whole ladder to the cap of 80 converged in 97-98 iterations,
#: replayed), so with the cap a step failed after 185 iterations of three solves where one
#: solve of about 100 would have converged (docs/control.md, "A day-ahead horizon").
DAY_AHEAD_FALLBACK_MAX_ITER = 200


def ipopt_fallback_options(st: MPCSettings) -> IpoptOptions:
    """IPOPT solving a step for the fast path from the shifted guess (the SQP's iterate far
    from feasible, or its warm hand-over failed) and its cold retry: the reference's options
    (:func:`ipopt_options`), but :data:`FALLBACK_ACCEPTABLE_ITER` acceptable iterates before
    it stops short of the tolerance and, on a day-ahead grid, at least
    :data:`DAY_AHEAD_FALLBACK_MAX_ITER` iterations."""
    cap = max(st.max_iter, DAY_AHEAD_FALLBACK_MAX_ITER) if st.multirate else st.max_iter
    return replace(ipopt_options(st), acceptable_iter=FALLBACK_ACCEPTABLE_ITER, max_iter=cap)


def ipopt_handover_options(st: MPCSettings) -> IpoptOptions:
    """IPOPT taking over a step the structured SQP did not converge, from the SQP's nearly
    feasible iterate and its multipliers: a small barrier parameter and bound pushes, so that
    it does not move away from that point first (4-6 iterations where the start from the
    shifted guess took 7-9, over one day, measured), and at most
    :attr:`MPCSettings.handover_max_iter` iterations."""
    warm: dict[str, object] = {
        "warm_start_init_point": "yes", "mu_init": 1e-5, "warm_start_bound_push": 1e-6,
        "warm_start_bound_frac": 1e-6, "warm_start_mult_bound_push": 1e-6,
        "warm_start_slack_bound_push": 1e-6, "max_iter": st.handover_max_iter}
    return replace(ipopt_options(st), extra={**warm, **st.solver_options})


def sqp_options(st: MPCSettings) -> SQPOptions:
    """The structured SQP's options: :attr:`MPCSettings.sqp`, or by default the settings'
    tolerance, at most :attr:`MPCSettings.sqp_max_iter` iterations and HPIPM's initial
    barrier parameter times the grid's longest interval in steps of ``dt``: a stage's costs
    and multipliers are per its length, so an hourly interval's complementarity products are
    that many times a fine one's (day-ahead, 30 x 2 min + hourly: 14 interior-point iterations
    per QP instead of 18, median step 23.4 ms instead of 26.6, the same statuses over 240
    steps; on the 1-hour horizon the factor is 1, where 10 times the barrier took 8 iterations
    instead of 6; measured with benchmarks/bench_mpc.py)."""
    if st.sqp is not None:
        return st.sqp
    base = SQPOptions()
    return SQPOptions(tol_pr=st.tol, tol_du=st.tol, max_iter=min(st.max_iter, st.sqp_max_iter),
                      hpipm_mu0=base.hpipm_mu0 * max(st.grid))


def backend_options(st: MPCSettings, equality: list[bool]) -> BackendOptions:
    """The options of the CasADi backend ``st.solver`` names (ipopt, sqp, fatrop)."""
    if st.solver == "ipopt":
        return ipopt_options(st)
    if st.solver == "sqp":
        return SqpMethodOptions(max_iter=st.max_iter, tol_pr=st.tol, tol_du=1e-4,
                                hessian_approximation=st.hessian)
    return FatropOptions(equality=tuple(equality), print_level=5 if st.verbose else 0,
                         tol=st.tol, max_iter=st.max_iter)


def make_solver(st: MPCSettings, ocp: EconomicOCP, opts: dict[str, Any],
                backend: BackendOptions | None = None) -> tuple[Any, str | None]:
    """The solver ``st.solver`` of ``ocp`` (a CasADi ``nlpsol`` with the common ``nlpsol``
    options ``opts``, or the structured SQP with the same call signature) and, for the SQP,
    the note on how its stage functions are evaluated; ``backend``: other options than the
    settings' for the CasADi backend."""
    if st.solver == "hpipm":
        from ghmpc.ocp.codegen import start_compile
        from ghmpc.ocp.sqp import StructuredSQP

        sqp = StructuredSQP(ocp.stage, ocp.terminal, ocp.params, ocp.layout.nw_stage,
                            sqp_options(st), compile=start_compile if st.compiled else None,
                            n_alg=ocp.layout.n_coll)
        return sqp, f"stage-wise SQP + HPIPM, {sqp.note}"
    return nlpsol("nempc", ocp.nlp, opts, backend or backend_options(st, ocp.equality)), None


__all__ = ["DAY_AHEAD_FALLBACK_MAX_ITER", "FALLBACK_ACCEPTABLE_ITER", "backend_options",
           "ipopt_fallback_options", "ipopt_handover_options", "ipopt_options", "make_solver",
           "sqp_options"]
