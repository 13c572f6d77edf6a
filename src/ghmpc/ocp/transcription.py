"""Transcriptions of an ODE ``dz/dt = f(z, v, d)`` over one interval (docs/control.md,
"Economic NMPC").

Each gives, for one interval of length ``dt`` with the input held, the equality rows that tie
the interval's start, its extra variables (none for shooting, the collocation states for Radau)
and the interval-end state variable ``x_next`` together: first the *gap* rows of the form
``x_next - F(...)`` (none when ``x_next`` is itself the last collocation point), then the
other rows, and the interval end as an expression of the stage's own variables; a first guess
for the extra variables; and the numeric one-interval map a plant can be stepped with. The
sizes of ``z``, ``v`` and ``d`` are the :class:`Dims` given; the fixed-step rule of the
shooting map and the first guesses is the caller's (one RK4 step, ``step(f, z, h)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

#: Radau IIA collocation points of degree 3 on (0, 1] (Hairer & Wanner, Solving ODEs II, IV.5)
RADAU3 = (0.155051025721682, 0.644948974278318, 1.0)

Rhs = Callable[[ca.SX, ca.SX, ca.SX], ca.SX]
#: one fixed step ``step(f, z, h)`` of ``dz/dt = f(z)`` of length ``h``
Step = Callable[[Callable[[ca.SX], ca.SX], ca.SX, float], ca.SX]


@dataclass(frozen=True)
class Dims:
    """Sizes of the state ``z``, the input ``v`` and the disturbance ``d`` of an interval."""

    nx: int
    nu: int
    nd: int


def rk4_map(rhs: Rhs, dt: float, substeps: int, taus: tuple[float, ...], dims: Dims,
            step: Step) -> ca.Function:
    """``F(z, v, d) -> [z(τ dt) for τ in taus]`` by ``substeps`` fixed steps each."""
    z, v, d = ca.SX.sym("z", dims.nx), ca.SX.sym("v", dims.nu), ca.SX.sym("d", dims.nd)
    pts = []
    for tau in taus:
        zk = z
        for _ in range(substeps):
            zk = step(lambda zz: rhs(zz, v, d), zk, tau * dt / substeps)
        pts.append(zk)
    return ca.Function("rk4", [z, v, d], [ca.horzcat(*pts)])


class RK4Shooting:
    """Multiple shooting with ``substeps`` fixed RK4 steps per interval: no extra variables."""

    name = "multiple_shooting"
    n_coll = 0

    def __init__(self, rhs: Rhs, dt: float, dims: Dims, step: Step, substeps: int = 1) -> None:
        self._map = rk4_map(rhs, dt, substeps, (1.0,), dims, step)

    def stage(self, xk: ca.SX, vk: ca.SX, dk: ca.SX, wc: ca.SX, x_next: ca.SX,
              scale: ca.SX | float = 1.0) -> tuple[ca.SX | None, list[ca.SX], ca.SX]:
        """The gap ``x_next - RK4(xk, vk, dk)``, no other rows, and the RK4 end point
        (``scale``, the interval's length in units of ``dt``, must be 1: fixed RK4 steps
        sized for ``dt`` are not stable over longer intervals)."""
        if not isinstance(scale, float | int) or scale != 1:
            raise ValueError("multiple shooting has intervals of dt only")
        x_end = self._map(xk, vk, dk)
        return x_next - x_end, [], x_end

    def first_guess(self, x: np.ndarray, v: np.ndarray, d: np.ndarray, steps: int = 1
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Extra variables (none) and the interval-end state from ``x`` with ``v`` held."""
        if steps != 1:
            raise ValueError("multiple shooting has intervals of dt only")
        return np.zeros(0), np.array(self._map(x, v, d)).ravel()

    def step(self, z: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The scaled state after one interval."""
        return np.array(self._map(z, v, d)).ravel()


class RadauCollocation:
    """Radau IIA collocation of degree 3, one element per interval.

    The last Radau point is the interval end. With ``end_is_state`` (the default) it *is* the
    next stage's state variable, so the extra variables are the states at the first two
    points and there is no gap row: 22 variables and 33 rows per interval. Without it (for
    fatrop's structure detection, which wants explicit gap rows ``x_next - x_end``) all three
    points are extra variables: 33 variables and 44 rows.
    """

    name = "collocation"

    def __init__(self, rhs: Rhs, dt: float, dims: Dims, step: Step, substeps: int = 1,
                 end_is_state: bool = True) -> None:
        self._rhs, self._dt, self._dims = rhs, dt, dims
        self._step, self._substeps = step, substeps
        self.end_is_state = end_is_state
        self.n_coll = (2 if end_is_state else 3) * dims.nx
        #: RK4 from the interval start to each collocation point: the first guesses, by the
        #: interval's length in steps of ``dt``
        self._guesses = {1: rk4_map(rhs, dt, substeps, RADAU3, dims, step)}
        self._guess = self._guesses[1]
        self._newton: ca.Function | None = None

    def _guess_map(self, steps: int) -> ca.Function:
        if steps not in self._guesses:  # RK4's own step stays dt's (a stable one)
            self._guesses[steps] = rk4_map(self._rhs, steps * self._dt, steps * self._substeps,
                                           RADAU3, self._dims, self._step)
        return self._guesses[steps]

    def _equations(self, xk: ca.SX, vk: ca.SX, dk: ca.SX, zc: ca.SX,
                   scale: ca.SX | float = 1.0) -> list[ca.SX]:
        taus = (0.0,) + RADAU3  # Lagrange basis on (0, t1, t2, 1)
        pts = [xk] + [zc[:, j] for j in range(3)]
        rows = []
        for j in range(1, 4):
            deriv: ca.SX = ca.SX(0)
            for r in range(4):
                deriv = deriv + lagrange_derivative(taus, r, taus[j]) * pts[r]
            if isinstance(scale, float | int) and scale == 1:
                rows.append(deriv - self._dt * self._rhs(pts[j], vk, dk))
            else:  # divided by the length, the rows of a long interval weigh as a short one's
                rows.append(deriv / scale - self._dt * self._rhs(pts[j], vk, dk))
        return rows

    def stage(self, xk: ca.SX, vk: ca.SX, dk: ca.SX, wc: ca.SX, x_next: ca.SX,
              scale: ca.SX | float = 1.0) -> tuple[ca.SX | None, list[ca.SX], ca.SX]:
        """The gap (None when the last point is ``x_next``), the collocation equations and
        the last point, over an interval of ``scale`` times ``dt`` (a symbol: one stage
        function for intervals of any length; Radau IIA is stiffly accurate, so a long
        element damps the fast modes it does not resolve)."""
        nx = self._dims.nx
        if self.end_is_state:
            zc = ca.horzcat(ca.reshape(wc, nx, 2), x_next)
            return None, self._equations(xk, vk, dk, zc, scale), x_next
        zc = ca.reshape(wc, nx, 3)
        return x_next - zc[:, 2], self._equations(xk, vk, dk, zc, scale), zc[:, 2]

    def first_guess(self, x: np.ndarray, v: np.ndarray, d: np.ndarray, steps: int = 1
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The collocation states and the interval-end state by RK4 from ``x`` with ``v``
        held, over ``steps`` intervals of ``dt``."""
        pts = np.array(self._guess_map(steps)(x, v, d))
        extra = pts[:, :2] if self.end_is_state else pts
        return extra.ravel(order="F"), pts[:, -1].copy()

    def step(self, z: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The collocation equations solved by Newton's method from the RK4 guess."""
        dims = self._dims
        if self._newton is None:
            zc = ca.SX.sym("zc", dims.nx, 3)
            z0, vv, dd = (ca.SX.sym("z0", dims.nx), ca.SX.sym("v", dims.nu),
                          ca.SX.sym("d", dims.nd))
            g = ca.Function("g", [ca.vec(zc), ca.vertcat(z0, vv, dd)],
                            [ca.vertcat(*self._equations(z0, vv, dd, zc))])
            self._newton = ca.rootfinder("collocation_step", "newton", g, {"abstol": 1e-12})
        guess = np.array(self._guess(z, v, d)).ravel(order="F")
        sol = np.array(self._newton(guess, np.r_[z, v, d])).ravel()
        return sol[-dims.nx:]


def make_transcription(name: str, rhs: Rhs, dt: float, dims: Dims, step: Step, substeps: int,
                       end_is_state: bool = True) -> RK4Shooting | RadauCollocation:
    """The transcription called ``name`` (``multiple_shooting`` or ``collocation``);
    ``end_is_state``: see :class:`RadauCollocation`."""
    if name == "multiple_shooting":
        return RK4Shooting(rhs, dt, dims, step, substeps)
    return RadauCollocation(rhs, dt, dims, step, substeps, end_is_state)


def lagrange_derivative(taus: tuple[float, ...], r: int, t: float) -> float:
    """Derivative at ``t`` of the r-th Lagrange basis polynomial on the nodes ``taus``."""
    total = 0.0
    for j, tj in enumerate(taus):
        if j == r:
            continue
        term = 1.0 / (taus[r] - tj)
        for m_, tm in enumerate(taus):
            if m_ in (r, j):
                continue
            term *= (t - tm) / (taus[r] - tm)
        total += term
    return total


def lagrange_values(taus: tuple[float, ...], t: float) -> np.ndarray:
    """The Lagrange basis polynomials on the nodes ``taus`` at ``t``: the weights that give a
    polynomial through values at the nodes its value at ``t``."""
    out = np.ones(len(taus))
    for r, tr in enumerate(taus):
        for m_, tm in enumerate(taus):
            if m_ != r:
                out[r] *= (t - tm) / (tr - tm)
    return out


__all__ = ["RADAU3", "Dims", "Step", "RK4Shooting", "RadauCollocation", "lagrange_derivative",
           "lagrange_values", "make_transcription", "rk4_map"]
