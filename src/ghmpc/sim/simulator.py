"""Plant simulator: CVODES on the model's CasADi Function, zero-order hold over each step.

The same :class:`~ghmpc.model.GreenhouseModel` Function the MPC discretises is integrated here.
Inputs and disturbances are held constant over each sampling interval. States are scaled
internally (temperatures by 300 K, vapour by 0.01, CO2 by 0.001 kg m⁻³, biomass by 10 g m⁻²) so one
relative and one absolute tolerance suit them all.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
import pandas as pd

from ghmpc.errors import ParameterError, SolverError, check_range
from ghmpc.model.actuators import ACTUATOR_SPECS
from ghmpc.model.climate import DISTURBANCES, STATES, T_K
from ghmpc.model.climate import relative_humidity as _relative_humidity
from ghmpc.model.integrators import rk4_step
from ghmpc.model.model import INPUTS, IX, N_D, N_X, GreenhouseModel
from ghmpc.model.parameters import Variant

log = logging.getLogger(__name__)

#: Scale of each state in the integrator, by name (see the module docstring).
STATE_SCALE_BY_NAME: dict[str, float] = {
    **{name: 300.0 for name in STATES if name.startswith("t_")},
    "c_w": 0.01, "c_co2": 0.001, "x_sdw": 10.0, "x_nsdw": 10.0,
}
STATE_SCALE = np.array([STATE_SCALE_BY_NAME[name] for name in STATES])

#: The reference's loose CVODES settings (docs/model.md, "Plant integration"), used when ``tight_integration`` is off.
REFERENCE_CVODES = {
    "abstol": 1e-2,
    "reltol": 1e-2,
    "max_num_steps": 100,
    "linear_multistep_method": "bdf",
    "nonlinear_solver_iteration": "newton",
    "newton_scheme": "direct",
    "max_step_size": 100.0,
    "min_step_size": 1.0,
    "step0": 1e-4,
    "scale_abstol": True,
}
TIGHT_CVODES = {
    "abstol": 1e-9,
    "reltol": 1e-9,
    "max_num_steps": 20000,
    "linear_multistep_method": "bdf",
    "newton_scheme": "direct",
}

#: Columns of the trajectory table (the ``ghmpc simulate`` contract).
TRAJECTORY_COLUMNS: tuple[str, ...] = (
    "time", "t_cover", "t_air", "t_veg", "t_medium", "t_tray", "t_floor", "t_soil",
    "vapour_density", "co2_density", "co2_ppm", "rh", "x_sdw", "x_nsdw",
    *(f"u_{name}" for name in INPUTS),
)


def contract_frame(frame: Any, specs: Any) -> Any:
    """A trajectory table as the files hold it: :data:`TRAJECTORY_COLUMNS` first, then the rest.

    The files' input columns name roles: ``u_heater`` is the signal of whatever heats (a
    boiler's as well, which also has its own ``u_boiler``), ``u_co2`` that of whatever supplies
    CO2, so that a file of any installed actuators has the columns its format promises.
    ``specs`` are the model's actuator specs, in input order."""
    out = frame.copy()
    for role in ACTUATOR_SPECS:
        column = f"u_{role.name}"
        if column not in out.columns:
            same = next(s for s in specs if s.delivers == role.delivers)
            out[column] = out[f"u_{same.name}"]
    return out[list(TRAJECTORY_COLUMNS) + [c for c in out.columns if c not in TRAJECTORY_COLUMNS]]


#: The trajectory table's column of each state (°C for the temperatures, the rest as is).
STATE_COLUMNS: tuple[str, ...] = tuple(
    {"c_w": "vapour_density", "c_co2": "co2_density"}.get(name, name) for name in STATES)
#: Fluxes reported next to the states [W] (and CO2 flows [kg m-3 s-1]).
REPORTED_FLUXES: tuple[str, ...] = (
    "q_heater", "q_vent_air_out", "q_conv_air_cover", "q_rad_cover_sky", "q_transp_veg_air",
    "q_sun_veg_vis", "q_sun_int", "mc_generator", "mc_phot", "mc_resp", "r_air", "u_par",
)


@dataclass
class PlantSimulator:
    """Integrates the model over sampling intervals of ``dt`` seconds.

    Parameters
    ----------
    model
        The greenhouse model.
    dt
        Sampling interval. [s], in (0, 3600]
    tight
        Tight tolerances (``None``: from ``model.variant.tight_integration``).
    rtol, atol
        Tolerances of the tight integration (on scaled states).
    """

    model: GreenhouseModel
    dt: float
    tight: bool | None = None
    rtol: float = 1e-9
    atol: float = 1e-9
    _stats: dict[str, float] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.dt = check_range("dt", self.dt, 0, 3600, low_open=True, unit="s")
        if self.tight is None:
            self.tight = self.model.variant.tight_integration

    @cached_property
    def integrator(self) -> ca.Function:
        """``F(x0[11], u[n_u], d[7]) -> x1[11]`` over one interval."""
        n_u = self.model.n_u
        z = ca.SX.sym("z", N_X)
        p = ca.SX.sym("p", n_u + N_D)
        scale = ca.DM(STATE_SCALE)
        xdot = self.model.ode(z * scale, p[:n_u], p[n_u:])
        dae = {"x": z, "p": p, "ode": xdot / scale}
        if self.tight:
            opts: dict[str, Any] = dict(TIGHT_CVODES, reltol=self.rtol, abstol=self.atol)
        else:
            opts = dict(REFERENCE_CVODES)
        raw = ca.integrator("plant", "cvodes", dae, 0.0, self.dt, opts)
        x = ca.MX.sym("x", N_X)
        u = ca.MX.sym("u", n_u)
        d = ca.MX.sym("d", N_D)
        res = raw(x0=x / scale, p=ca.vertcat(u, d))
        return ca.Function("plant_step", [x, u, d], [res["xf"] * scale], ["x", "u", "d"], ["x_next"])

    def step(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """State after one interval with inputs ``u`` [%] and disturbances ``d`` held."""
        try:
            out = np.array(self.integrator(x, u, d)).ravel()
        except RuntimeError as exc:
            raise SolverError(f"plant integration failed over one {self.dt:g} s step: {exc}") from exc
        if not np.all(np.isfinite(out)):
            raise SolverError(
                f"plant integration returned non-finite states {out.tolist()} from x = "
                f"{np.asarray(x).tolist()}, u = {np.asarray(u).tolist()}"
            )
        return out

    def run(self, x0: np.ndarray, inputs: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Integrate ``n`` intervals in one CasADi call.

        Parameters
        ----------
        x0
            Initial state (11).
        inputs
            (n, n_u) inputs [%], one row per interval (one column per actuator).
        dist
            (n, 7) disturbances, one row per interval (zero-order hold).

        Returns
        -------
        (n + 1, 11) states at the interval boundaries.
        """
        inputs = np.atleast_2d(np.asarray(inputs, float))
        dist = np.atleast_2d(np.asarray(dist, float))
        n, n_u = inputs.shape[0], self.model.n_u
        if inputs.shape != (n, n_u) or dist.shape != (n, N_D):
            raise ParameterError("inputs/disturbances shape", (inputs.shape, dist.shape),
                                 f"(n, {n_u}) and (n, {N_D}) with the same n")
        if n == 0:
            return np.asarray(x0, float).reshape(1, N_X)
        t0 = time.perf_counter()
        acc = self.integrator.mapaccum("plant_run", n)
        try:
            xs = np.array(acc(x0, inputs.T, dist.T)).T
        except RuntimeError as exc:
            raise SolverError(f"plant integration failed: {exc}") from exc
        self._stats["last_run_s"] = time.perf_counter() - t0
        out = np.vstack([np.asarray(x0, float).reshape(1, N_X), xs])
        if not np.all(np.isfinite(out)):
            bad = int(np.argmax(~np.isfinite(out).all(axis=1)))
            raise SolverError(f"plant integration produced non-finite states at step {bad}")
        return out


def rk4_step_function(model: GreenhouseModel, dt: float, *, freeze_crop: bool) -> ca.Function:
    """One fixed RK4 step of ``dt`` (the reference's spin-up integrator, docs/model.md, "Plant integration")."""
    x = ca.SX.sym("x", N_X)
    u = ca.SX.sym("u", model.n_u)
    d = ca.SX.sym("d", N_D)
    frozen = IX.crop if freeze_crop else ()
    mask = ca.DM([0.0 if j in frozen else 1.0 for j in range(N_X)])

    def f(xx: ca.SX) -> ca.SX:
        return model.ode(xx, u, d) * mask

    return ca.Function("rk4", [x, u, d], [rk4_step(f, x, dt)])


def spin_up(
    model: GreenhouseModel,
    x0: np.ndarray,
    u: np.ndarray,
    d: np.ndarray,
    dt: float = 300.0,
    n_steps: int = 300,
    *,
    grow_crop: bool = False,
) -> np.ndarray:
    """Bring the climate states to a consistent point with constant inputs and weather.

    ``n_steps`` fixed RK4 steps of ``dt`` with ``u`` and ``d`` held. The reference also grows the
    crop during spin-up (docs/model.md, "Corrections", C9); here the biomass is frozen unless ``grow_crop``.
    """
    if n_steps < 0:
        raise ParameterError("n_steps", n_steps, "a whole number >= 0")
    step = rk4_step_function(model, dt, freeze_crop=not grow_crop)
    acc = step.mapaccum("spin", n_steps) if n_steps else None
    if acc is None:
        return np.asarray(x0, float)
    xs = np.array(acc(x0, np.tile(np.asarray(u, float).reshape(-1, 1), n_steps),
                      np.tile(np.asarray(d, float).reshape(-1, 1), n_steps)))
    return xs[:, -1]


def relative_humidity(t_air_k: np.ndarray, c_w: np.ndarray,
                      variant: Variant | None = None) -> np.ndarray:
    """Inside relative humidity from air temperature [K] and water density [kg m⁻³] (the
    model's :func:`~ghmpc.model.climate.relative_humidity`, evaluated on arrays, for
    ``variant``; ``None``: the faithful forms). [%]"""
    t = np.atleast_1d(np.asarray(t_air_k, float))
    c = np.broadcast_to(np.asarray(c_w, float), t.shape)
    s, w = ca.SX.sym("t"), ca.SX.sym("c_w")
    rh = ca.Function("rh", [w, s], [_relative_humidity(w, s, variant)]).map(t.size)
    return np.array(rh(c.reshape(1, -1), t.reshape(1, -1))).ravel()


def trajectory_intervals(frame: pd.DataFrame, dt: float,
                         columns: Sequence[str]) -> tuple[int, float]:
    """``(n, dt)`` of a trajectory table of n + 1 rows (:func:`trajectory_frame`) that has
    ``columns``, with ``dt`` [s] checked; a missing column or fewer than 2 rows is a
    :class:`~ghmpc.errors.ParameterError` naming it."""
    dt = check_range("dt", dt, 0, None, low_open=True, unit="s")
    missing = [c for c in columns if c not in frame]
    if missing:
        raise ParameterError("frame columns", missing, "a trajectory table with states and inputs",
                             "build it with ghmpc.sim.simulator.trajectory_frame")
    n = len(frame) - 1
    if n < 1:
        raise ParameterError("frame", f"{len(frame)} rows", "at least 2 rows (n + 1 for n intervals)")
    return n, dt


def frame_states(frame: pd.DataFrame) -> np.ndarray:
    """The (n + 1, 11) state matrix behind a trajectory table (the inverse of
    :func:`trajectory_frame`'s state columns)."""
    out = np.empty((len(frame), N_X))
    for name, col in zip(STATES, STATE_COLUMNS, strict=True):
        out[:, IX[name]] = frame[col].to_numpy(float) + (T_K if name.startswith("t_") else 0.0)
    return out


def trajectory_frame(
    model: GreenhouseModel,
    times: pd.DatetimeIndex,
    states: np.ndarray,
    inputs: np.ndarray,
    dist: np.ndarray | None = None,
    *,
    with_fluxes: bool = True,
) -> pd.DataFrame:
    """The trajectory table: states in readable units, inputs, and the main fluxes.

    ``states`` has one more row than ``inputs``; the inputs of row ``k`` are those applied over
    ``[t_k, t_k+1)``, so the last row's inputs are empty (NaN).
    """
    n1 = states.shape[0]
    if len(times) != n1 or inputs.shape[0] not in (n1 - 1, n1):
        raise ParameterError("trajectory sizes", (len(times), states.shape, inputs.shape),
                             "times and states of n+1 rows, inputs of n rows")
    u = np.full((n1, model.n_u), np.nan)
    u[: inputs.shape[0]] = inputs
    # the readable columns are the model's outputs (docs/model.md, "Outputs and fluxes")
    out = model.output_values(states)
    cols: dict[str, Any] = {"time": times, "co2_ppm": out["co2_ppm"], "rh": out["rh"]}
    for name, col in zip(STATES, STATE_COLUMNS, strict=True):
        cols[col] = out[name] if name.startswith("t_") else states[:, IX[name]]
    for j, col in enumerate(model.actuators.input_columns):
        cols[col] = u[:, j]
    # the table's columns, then the inputs of actuators beyond the default ones
    order = [*TRAJECTORY_COLUMNS, *(c for c in model.actuators.input_columns
                                    if c not in TRAJECTORY_COLUMNS)]
    frame = pd.DataFrame({col: cols[col] for col in order if col in cols})
    if with_fluxes and dist is not None:
        d = np.full((n1, N_D), np.nan)
        d[: dist.shape[0]] = dist[:n1]
        d[dist.shape[0]:] = dist[-1]
        uu = np.where(np.isnan(u), 0.0, u)
        fmap = model.flux_function.map(n1)
        res = fmap(x=states.T, u=uu.T, d=d.T)
        for name in REPORTED_FLUXES:
            frame[name] = np.array(res[name]).ravel()
        for j, name in enumerate(DISTURBANCES):
            frame[f"d_{name}"] = d[:, j]
    return frame


__all__ = [
    "contract_frame",
    "PlantSimulator", "REFERENCE_CVODES", "STATE_COLUMNS", "TRAJECTORY_COLUMNS",
    "frame_states", "rk4_step_function", "relative_humidity", "spin_up", "trajectory_frame",
    "trajectory_intervals",
]
