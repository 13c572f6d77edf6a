"""The NLP solver backends of CasADi, each with a typed options class.

:func:`nlpsol` builds the backend an options object names (``IpoptOptions``: IPOPT with MUMPS;
``SqpMethodOptions``: CasADi's ``sqpmethod`` with ``qrqp``; ``FatropOptions``: fatrop with
its stage-structure detection); :class:`SQPOptions` are those of the structured SQP with
HPIPM QPs (:class:`ghmpc.ocp.sqp.StructuredSQP`). Every field of the first three is the plugin
option of the same name.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import casadi as ca


@dataclass(frozen=True)
class IpoptOptions:
    """IPOPT's options (``extra``: any further IPOPT option by name, applied last)."""

    print_level: int = 0
    tol: float = 1e-6
    max_iter: int = 3000
    acceptable_tol: float = 1e-6
    acceptable_iter: int = 15
    mu_strategy: str = "monotone"
    bound_push: float = 1e-2
    bound_frac: float = 1e-2
    nlp_scaling_method: str = "gradient-based"
    linear_solver: str = "mumps"
    mumps_permuting_scaling: int = 7
    mumps_scaling: int = 77
    fixed_variable_treatment: str = "make_parameter"
    hessian_approximation: str = "exact"
    extra: dict[str, object] = field(default_factory=dict)

    def plugin_options(self) -> dict[str, object]:
        """The ``ipopt`` options dict of ``nlpsol`` (the banner suppressed)."""
        out: dict[str, object] = {"sb": "yes"}
        out.update({f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"})
        return {**out, **self.extra}


@dataclass(frozen=True)
class SqpMethodOptions:
    """CasADi's ``sqpmethod`` with the ``qrqp`` QP solver, silent, never raising on failure."""

    max_iter: int = 50
    tol_pr: float = 1e-6
    tol_du: float = 1e-6
    hessian_approximation: str = "exact"

    def plugin_options(self) -> dict[str, object]:
        return {"qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False,
                                                   "error_on_fail": False},
                "print_iteration": False, "print_header": False, "print_status": False,
                "max_iter": self.max_iter, "tol_pr": self.tol_pr, "tol_du": self.tol_du,
                "hessian_approximation": self.hessian_approximation, "error_on_fail": False}


@dataclass(frozen=True)
class FatropOptions:
    """fatrop with automatic structure detection; ``equality`` flags each constraint row."""

    equality: tuple[bool, ...]
    print_level: int = 0
    tol: float = 1e-8
    max_iter: int = 1000

    def plugin_options(self) -> dict[str, object]:
        return {"structure_detection": "auto", "equality": list(self.equality), "expand": True,
                "fatrop": {"print_level": self.print_level, "tol": self.tol,
                           "max_iter": self.max_iter}}


@dataclass(frozen=True)
class SQPOptions:
    """Options of the structured SQP.

    tol_pr
        Largest constraint violation of a converged iterate (scaled NLP units).
    tol_du
        Largest stationarity residual of a converged iterate (objective units per scaled
        variable unit).
    max_iter
        SQP iterations per solve.
    min_eig
        Smallest eigenvalue left in each stage's Hessian block after clipping.
    convexify
        ``riccati`` (default: curvature shifted between stages along the linearised dynamics,
        and only the reduced Hessian of each stage's free controls projected, so that the QP
        is unchanged wherever the horizon's reduced Hessian is positive definite; Verschueren
        et al. 2017), ``clip`` (eigenvalues of each stage block below ``min_eig`` raised to
        it), ``reflect`` (their magnitudes taken first) or ``none`` (HPIPM then fails on this
        problem's QPs, measured).
    hpipm_mode
        HPIPM's preset (``speed_abs``, ``speed``, ``balance``, ``robust``).
    hpipm_iter_max
        Interior-point iterations of one QP.
    """

    tol_pr: float = 1e-6
    tol_du: float = 1e-6
    max_iter: int = 20
    min_eig: float = 1e-6
    convexify: str = "riccati"
    hpipm_mode: str = "speed"
    hpipm_iter_max: int = 50
    #: HPIPM's initial barrier parameter: 0.1 took 9 interior-point iterations per QP where
    #: the default took 11 (measured)
    hpipm_mu0: float = 0.1
    #: HPIPM's exit tolerances on its stationarity, equality, inequality and complementarity
    #: residuals: its defaults (1e-6 in ``speed`` mode) left the SQP's stationarity residual
    #: stuck at 1e-6; 1e-10 handed 4 of 240 steps at N = 60 to IPOPT where 1e-8 handed 9
    #: (measured)
    hpipm_tol: float = 1e-10
    #: the tolerances of a second HPIPM solve where the first fails
    hpipm_tol_retry: float = 1e-8
    #: a free control within ``active_tol`` of a bound whose multiplier exceeds ``active_lam``
    #: (pushing it out) is held there (``riccati``); an interior point's iterates sit about
    #: 1e-9 inside their bounds
    active_tol: float = 1e-6
    active_lam: float = 1e-8
    #: from the first Newton step on, residuals that fall by less than this factor (after the
    #: shorter steps) end the solve as ``Stalled`` (the fast path then hands the step to IPOPT)
    stall_ratio: float = 0.3
    #: replace the QP's multipliers by the first-order estimate at the new point when that
    #: fits the stationarity better (measured: 1-2 iterations a step instead of 2-3, and a
    #: third of the hand-overs to IPOPT)
    estimate_multipliers: bool = True
    #: shorter steps (1/2, 1/4 of the last) tried per solve before it ends as stalled
    max_backtracks: int = 8
    #: no shorter steps once the residuals are within this factor of the tolerances: there a
    #: stall is a floor (the stationarity residual stuck at 1-2e-6 while the constraint
    #: violation alternated; the shorter steps kept it going to the iteration cap, and IPOPT
    #: then finished it in one iteration, measured)
    backtrack_above: float = 10.0
    #: an iterate that meets ``tol_du`` with a constraint violation up to ``sweep_max_pr``
    #: tries one Newton step on the dynamics alone before the next QP
    feasibility_sweep: bool = True
    sweep_max_pr: float = 1e-3
    #: a control held at a bound (``riccati``) that the QP moves by more than this solves
    #: the QP again with it free (0: never)
    release_tol: float = 1e-3
    #: where the curvature shift meets a flat or negative direction (``riccati``), the
    #: inequality rows active at the iterate (multiplier beyond ``active_lam``) get the term
    #: ``row_penalty / |a|^2 (a ds - c)^2 / 2`` (``a ds = c`` the row at its bound) and the shift
    #: is made again: the term vanishes on the rows' active set, so that the QP's step and
    #: multipliers are unchanged while the rows stay active, and the recursion sees the
    #: directions those rows hold (0 turns it off). 30 handed as many solves on to IPOPT as
    #: 10 or fewer, up to 5x fewer, in every measurement of docs/control.md (item 3 of the
    #: fast path)
    row_penalty: float = 30.0
    #: evaluate an iterate after the first with its Hessian in one call where the last
    #: solve needed a QP from that iteration on (the day-ahead grid's second of two
    #: iterations; the Hessian then at the QP's multipliers, not the first-order estimate)
    fused_hessian: bool = True


BackendOptions = IpoptOptions | SqpMethodOptions | FatropOptions


def nlpsol(name: str, nlp: dict[str, Any], common: dict[str, Any], options: BackendOptions
           ) -> ca.Function:
    """The CasADi ``nlpsol`` of ``nlp`` with the backend ``options`` name, on top of the
    ``common`` ``nlpsol`` options (``expand``, derivative Functions, callbacks)."""
    opts: dict[str, Any] = dict(common)
    if isinstance(options, IpoptOptions):
        opts["ipopt"] = options.plugin_options()
        return ca.nlpsol(name, "ipopt", nlp, opts)
    opts.update(options.plugin_options())
    plugin = "sqpmethod" if isinstance(options, SqpMethodOptions) else "fatrop"
    return ca.nlpsol(name, plugin, nlp, opts)


__all__ = ["BackendOptions", "FatropOptions", "IpoptOptions", "SQPOptions", "SqpMethodOptions",
           "nlpsol"]
