"""The economic MPC's optimal control problem: one stage written once, the terminal value, the
bounds and the layout, as pure functions of the model, the economics, the limits and the
settings (docs/control.md, "Economic NMPC").

The problem over ``N`` intervals of ``dt``:

* **Dynamics**: :meth:`GreenhouseModel.ode_linear_inputs` in scaled states
  (:data:`~ghmpc.control.scaling.SCALING`) and inputs ``v = u / 100``, discretised by Radau
  collocation (degree 3, one element per interval, the default; its last point is the next
  stage's state) or by multiple shooting with fixed RK4 steps (:mod:`ghmpc.ocp.transcription`).
  The state carries the previous input only where a stage needs it (a rate limit, or
  fatrop/HPIPM, which want stage-local terms); otherwise the move penalty is one quadratic over
  consecutive inputs (:class:`~ghmpc.ocp.nlp.HorizonNLP`).
* **Objective** (``increment``, default): minus the lettuce revenue of each interval's biomass
  increment, plus a terminal reward for the growth rate left at the horizon end over
  ``terminal_tail_s``, plus energy cost at the time-varying price, plus (switchable) the social
  cost of the emissions at the time-varying grid carbon intensity, plus the limit cost of the
  soft limits (CO2, air temperature, RH), all from one :class:`~ghmpc.control.ledger.Ledger`
  and its stage signals, plus small move and slack penalties for numerics. ``faithful``
  reproduces the reference's objective: biomass *level* reward at the start of each interval,
  no terminal term, move penalty ``1/(1000 dt)``.
* **A day-ahead horizon** (``horizon_hours``): after the first N intervals of ``dt``, intervals
  of ``coarse_dt`` (:attr:`MPCSettings.grid`). Each interval's length is one more stage signal
  (``interval``, in steps of ``dt``), so one stage function serves every interval: the
  collocation and the ledger's energy, emissions and limit cost scale with it; a coarse
  interval sees the mean of the forecast's rows it covers.
* **Decision variables are staged** ``[x_0, u_0, s_0, (collocation_0), x_1, ..., x_N]`` and the
  constraints stage by stage (:class:`~ghmpc.ocp.nlp.Layout`), for structure-exploiting
  solvers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ghmpc.control.base import LIMIT_KEYS, Economics, Limits
from ghmpc.control.ledger import REFERENCE_ACTUATOR_STEP_S, Ledger
from ghmpc.control.nmpc.settings import SLACK_UNIT, MPCSettings
from ghmpc.control.scaling import SCALING
from ghmpc.model.climate import T_K
from ghmpc.model.integrators import rk4_step
from ghmpc.model.model import IX, N_D, N_X, GreenhouseModel
from ghmpc.ocp.nlp import HorizonNLP, HorizonParams, Layout
from ghmpc.ocp.signals import Signal, StageParams
from ghmpc.ocp.transcription import Dims, RadauCollocation, Rhs, RK4Shooting, make_transcription


@dataclass(frozen=True, eq=False)
class EconomicOCP:
    """The economic OCP of one controller (see the module docstring); built by
    :func:`economic_ocp`."""

    settings: MPCSettings
    #: the ledger the objective is built from (its stage signals are the problem's)
    ledger: Ledger
    transcription: RK4Shooting | RadauCollocation
    layout: Layout
    #: the horizon NLP's symbols and parameter layout
    horizon: HorizonNLP
    #: whether a stage's state carries the previous input
    prev_in_state: bool
    #: ``stage(z, w, z_next, d, p) -> (g, l)``: the rows and cost of one interval
    stage: ca.Function
    #: ``terminal(z_N, d_N) -> l_N``, or None (faithful objective)
    terminal: ca.Function | None
    #: the objective's terms of one interval, for reports and the economic-consistency tests
    stage_terms: ca.Function
    #: value of the growth left at the horizon end [EUR] of the scaled state, or None
    terminal_value: ca.Function | None
    #: ``(d dynamics rows / d z_next)^T lam`` of ``(z, w, z_next, d, p, lam)``: the multiplier
    #: of an additive perturbation of the interval-end state, from the dynamics rows only
    end_multiplier: ca.Function
    #: the NLP as one mapped MX expression (``x``, ``p``, ``f``, ``g``)
    nlp: dict[str, ca.MX]
    #: whether each constraint row is an equality, and the rows' bounds
    equality: list[bool]
    lbg: np.ndarray
    ubg: np.ndarray
    #: first soft-limit row of a stage, and rows per stage
    row_limits: int
    ng_stage: int
    #: bounds of the decision vector (the initial state is fixed per solve)
    lbw: np.ndarray
    ubw: np.ndarray
    #: actuators sized to zero: held at 0
    inactive: np.ndarray
    #: each interval's length in steps of ``dt`` (:attr:`MPCSettings.grid`)
    grid: tuple[int, ...] = ()

    @property
    def multirate(self) -> bool:
        return any(g != 1 for g in self.grid)

    def stage_data(self, D: np.ndarray, S: np.ndarray, grid: tuple[int, ...] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The stages' disturbances (N + 1, nd) and signals (n_s, N) from a forecast's
        rows at every step of ``dt``: ``D`` (span + 1, nd) and the ledger's signals ``S``
        (n_ledger, span). A coarse interval takes the mean of the rows it covers (the
        energy an hour's sun brings, the price an hour's kWh pays); a day-ahead stage's
        signals end with its length. ``grid``: the step's own (:meth:`MPCSettings.grid_at`),
        by default :attr:`grid`."""
        if not self.multirate:
            return D, S
        lengths = np.asarray(self.grid if grid is None else grid)
        starts = np.r_[0, np.cumsum(lengths)]
        Ds = np.empty((lengths.size + 1, D.shape[1]))
        Ss = np.empty((S.shape[0] + 1, lengths.size))
        for k, (a, b) in enumerate(zip(starts[:-1], starts[1:], strict=True)):
            Ds[k] = D[a] if b - a == 1 else D[a:b].mean(axis=0)
            Ss[:-1, k] = S[:, a] if b - a == 1 else S[:, a:b].mean(axis=1)
        Ds[-1] = D[starts[-1]]
        Ss[-1] = lengths
        return Ds, Ss

    @property
    def params(self) -> HorizonParams:
        return self.horizon.params

    @property
    def ng(self) -> int:
        return int(self.nlp["g"].shape[0])

    def state_variable(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A stage's state variable from the scaled state ``z`` and the previous input
        ``v = u / 100``: ``z``, with ``v`` appended where the state carries it."""
        return np.r_[z, v] if self.prev_in_state else np.asarray(z, float).copy()

    def initial_guess(self, z0: np.ndarray, D: np.ndarray, u_prev: np.ndarray,
                      inputs: np.ndarray | None = None, states: np.ndarray | None = None,
                      grid: tuple[int, ...] | None = None) -> np.ndarray:
        """A dynamically consistent first guess: the discrete model rolled out from ``z0``
        with the previous input ``u_prev`` [%] held, or with the (N, n_u) ``inputs`` [%] of
        each interval (collocation points filled by RK4 from the interval start); with the
        (N + 1, 11) scaled ``states`` of a trajectory those inputs drove, each interval starts
        from its state instead of the roll-out's (no drift over a long horizon). ``grid``: the
        intervals' lengths, by default :attr:`grid`."""
        lay = self.layout
        grid = self.grid if grid is None else grid
        w = np.zeros(lay.size)
        v = np.clip(u_prev / 100.0, 0, 1)
        x = z0[:N_X].copy()
        for k in range(lay.n + 1):
            w[lay.z(k)] = self.state_variable(x, v) if k > 0 else z0  # v: the input before
            if k < lay.n:
                if inputs is not None:
                    v = np.clip(np.asarray(inputs[k], float) / 100.0, 0, 1)
                wk = np.zeros(lay.nw_stage)
                wk[:lay.nu] = v
                if states is not None:
                    x = np.asarray(states[k], float)
                    w[lay.z(k)][:N_X] = x
                coll, x = (self.transcription.first_guess(x, v, D[k], grid[k])
                           if self.multirate else self.transcription.first_guess(x, v, D[k]))
                if lay.n_coll:
                    wk[lay.collocation] = coll
                w[lay.w(k)] = wk
                if not np.all(np.isfinite(x)):  # keep the held state if the rollout blows up
                    x = z0[:N_X].copy()
        if states is not None:
            w[lay.z(lay.n)][:N_X] = np.asarray(states[lay.n], float)
        return w

    def first_interval_terms(self, w: np.ndarray, d0: np.ndarray, s0: np.ndarray
                             ) -> dict[str, float]:
        """The ledger's terms of the first interval of plan ``w`` [EUR]: ``plan_crop_eur``
        (the crop term of the objective: its increment, or its level for the faithful
        objective), ``plan_energy_eur``, ``plan_emissions_eur`` (0 when the CO2 cost is not
        in the objective), ``plan_limit_cost_eur`` and their sum ``plan_profit_eur``."""
        lay = self.layout
        terms = self.stage_terms(z=w[lay.z(0)], w=w[lay.w(0)], z_next=w[lay.z(1)], d=d0, p=s0)
        out = {f"plan_{k}_eur": float(terms[k])
               for k in ("crop", "energy", "emissions", "limit_cost")}
        out["plan_profit_eur"] = sum(out.values())
        return out

    def shadow_prices(self, lam_g: np.ndarray, w: np.ndarray, d0: np.ndarray, volume: float,
                      s0: np.ndarray) -> dict[str, float]:
        """Multipliers of the first interval of plan ``w``, in money per physical unit.

        ``lam_<limit>`` [EUR per ppm, K, K, %RH per step]: what relaxing that soft limit by one
        unit at the end of the first interval would save (0 when the limit is not binding);
        ``s0`` the first stage's signals.
        ``shadow_t_air`` [EUR/K] and ``shadow_co2`` [EUR per kg of CO2 in the greenhouse of
        ``volume`` m³]: the multipliers of the dynamics for air temperature and CO2 at the end
        of the first interval, i.e. how much one more kelvin (kilogram) there would lower the
        cost of the plan (negative: it would raise it).
        """
        lay = self.layout
        # stage 0's rows: the equalities (gap, collocation), then the soft limits
        first_limit = self.row_limits
        names = {"air_low": "lam_t_air_min", "air_high": "lam_t_air_max",
                 "co2_high": "lam_co2_max", "rh_high": "lam_rh_max"}
        out = {names[key]: (float(lam_g[first_limit + j]) / SLACK_UNIT[key] if lay.n_s else 0.0)
               for j, key in enumerate(LIMIT_KEYS)}
        # stage 0's dynamics multipliers carried to the interval-end state: (dh_0/dz_1)^T lam_0,
        # which is lam of the gap z_1 - x_end for shooting; one unit more of z_1 lowers the
        # plan's cost by it (casadi's sign convention: grad f + J^T lam = 0)
        lam_end = np.array(self.end_multiplier(w[lay.z(0)], w[lay.w(0)], w[lay.z(1)],
                                               d0, s0, lam_g[:first_limit])).ravel()
        out["shadow_t_air"] = SCALING.per_physical_unit(IX.t_air, lam_end[IX.t_air])
        out["shadow_co2"] = SCALING.per_physical_unit(IX.c_co2, lam_end[IX.c_co2]) / volume
        return out


def scaled_rhs(model: GreenhouseModel) -> Rhs:
    """The model's right-hand side in scaled state ``z`` and inputs ``v = u / 100``."""
    def rhs(z: ca.SX, v: ca.SX, d: ca.SX) -> ca.SX:
        return SCALING.rate_to_scaled(model.ode_linear_inputs(SCALING.to_physical(z), 100 * v, d))
    return rhs


def economic_ocp(model: GreenhouseModel, settings: MPCSettings, economics: Economics,
                 limits: Limits, u_min: tuple[float, ...], u_max: tuple[float, ...],
                 ledger_class: type[Ledger] = Ledger, horizon: int | None = None) -> EconomicOCP:
    """The economic OCP of ``model`` (see the module docstring) over ``horizon`` intervals
    (``None``: the settings' horizon; the clairvoyant bound, :mod:`ghmpc.control.bound`, sets
    the whole period, beyond the MPC's largest horizon)."""
    st, eco, m = settings, economics, model
    n_u = m.n_u  # one input per actuator the model installs
    n = st.n_intervals if horizon is None else int(horizon)
    grid = st.grid if horizon is None else (1,) * n
    # fatrop's structure detection wants explicit gap rows and stage-local terms
    structured = st.solver == "fatrop"
    # RK4 (the shooting map, the collocation's first guess) sub-steps to the model's stable
    # step (D1's fog settles in a minute; a 300-s RK4 step would amplify it)
    substeps = max(st.substeps, math.ceil(st.dt / m.rk4_step_limit - 1e-9))
    tr = make_transcription(st.transcription, scaled_rhs(m), st.dt, Dims(N_X, n_u, N_D),
                            rk4_step, substeps, end_is_state=not structured)
    n_coll = tr.n_coll
    n_s = len(LIMIT_KEYS) if eco.limit_cost_in_objective else 0
    # the previous input is a state only where a stage needs it: a rate limit, or a
    # structure-exploiting solver (the move penalty then stays stage-local); otherwise the
    # move penalty couples consecutive stages' inputs in one quadratic (HorizonNLP)
    prev_in_state = st.rate_limit is not None or st.solver in ("fatrop", "hpipm")
    nz = N_X + (n_u if prev_in_state else 0)  # state (+ previous input, scaled /100)
    nw = n_u + n_s + n_coll
    lay = Layout(n, nz, nw, n_coll, n_s, n_u)
    faithful_obj = st.objective == "faithful"
    # the objective's prices: one ledger with the KPIs; the faithful objective (the
    # reference's, docs/control.md) prices energy over the reference's 300 s step
    ledger = ledger_class(m, eco, limits, st.dt,
                          None if m.variant.actuator_dt_is_ts else REFERENCE_ACTUATOR_STEP_S)
    multirate = any(g != 1 for g in grid)
    # a day-ahead horizon's stages carry their length (in steps of dt) as the last signal
    signals = (StageParams(ledger.stage_params.signals + (INTERVAL_SIGNAL,)) if multirate
               else ledger.stage_params)
    r_move = (1.0 / (1000.0 * st.dt)) if faithful_obj else st.move_penalty
    slack_unit = ca.DM([SLACK_UNIT[k] for k in LIMIT_KEYS])

    # ---- one stage, written once (SX) and mapped over the horizon
    zk = ca.SX.sym("z", nz)
    wk = ca.SX.sym("w", nw)
    z_next = ca.SX.sym("z_next", nz)
    dk = ca.SX.sym("d", N_D)
    sk_p = ca.SX.sym("s", signals.size)  # the stage signals
    xk, x_next = zk[:N_X], z_next[:N_X]
    vk = wk[:n_u]
    sk = wk[lay.slacks]
    scale = sk_p[-1] if multirate else 1.0  # the interval's length in steps of dt
    ledger_p = sk_p[:ledger.stage_params.size] if multirate else sk_p

    def per_length(term: Any) -> Any:  # a term per interval of dt, over the interval's length
        return scale * term if multirate else term

    gap, dyn_rows, x_end = tr.stage(xk, vk, dk, wk[lay.collocation], x_next, scale)
    # gap rows first (fatrop's structure detection wants them at the head of each stage)
    head = ([gap] if gap is not None else []) + \
        ([z_next[N_X:] - vk] if prev_in_state else [])
    g = head + list(dyn_rows)
    n_eq = sum(int(r.shape[0]) for r in g)
    lbg = [0.0] * n_eq
    ubg = list(lbg)
    eq = [True] * n_eq
    # the interval's terms on the interval-end state variable (equal to the transcription's
    # end point wherever the dynamics hold, and cheaper to differentiate); structured solvers
    # want stage costs and limits in the stage's own variables
    x_phys = SCALING.to_physical(xk)
    x_next_phys = SCALING.to_physical(x_end if structured else x_next)
    crop, energy, emissions, excess, _ = ledger.stage_function(x_phys, x_next_phys, 100 * vk,
                                                               ledger_p)
    energy, emissions = per_length(energy), per_length(emissions)
    if n_s:  # soft limits at the interval end: slack >= excess, slack >= 0
        g.append(excess / slack_unit - sk)
        lbg += [-ca.inf] * n_s
        ubg += [0.0] * n_s
        eq += [False] * n_s
    dosing = m.actuators.delivering("carbon_dioxide") if limits.co2_dosing_stop else ()
    if dosing:  # dosing stops above co2_max: a bound the optimiser cannot outbid
        allowed = co2_dosing_allowed(m, x_phys, limits, 100 * vk)
        rows = [vk[j] - a for j in dosing for a in allowed]
        g.append(ca.vertcat(*rows))
        lbg += [-ca.inf] * len(rows)
        ubg += [0.0] * len(rows)
        eq += [False] * len(rows)
    if st.rate_limit is not None:
        g.append(vk - zk[N_X:])
        lim = st.rate_limit / 100.0
        lbg += [-lim] * n_u
        ubg += [lim] * n_u
        eq += [False] * n_u
    # profit of the interval, term by term from the ledger [EUR]
    crop_term = per_length(ledger.crop_value(x_phys)) if faithful_obj else crop  # level/increment
    profit = crop_term + ca.sum1(energy)
    if eco.co2_in_objective:
        profit = profit + ca.sum1(emissions)
    limit_cost = per_length(ledger.limit_cost(slack_unit * sk)) if n_s else ca.SX(0)
    profit = profit + limit_cost
    move_weight = r_move * 1e4  # EUR per (unit of v)^2 per step
    numerics = move_weight * ca.sumsqr(vk - zk[N_X:]) if prev_in_state else ca.SX(0)
    if n_s:
        numerics = numerics + per_length(st.dt / 3600.0 * st.slack_quadratic * ca.sumsqr(sk))
    stage = ca.Function("stage", [zk, wk, z_next, dk, sk_p],
                        [ca.vertcat(*g), -profit + numerics])
    stage_terms = ca.Function(
        "stage_terms", [zk, wk, z_next, dk, sk_p],
        [crop_term, ca.sum1(energy), ca.sum1(emissions) if eco.co2_in_objective else 0,
         limit_cost, numerics],
        ["z", "w", "z_next", "d", "p"],
        ["crop", "energy", "emissions", "limit_cost", "numerics"])
    # for shooting, the gap rows' own multiplier
    dynamics = ca.vertcat(*head, *dyn_rows)
    lam_s = ca.SX.sym("lam", int(dynamics.shape[0]))
    end_multiplier = ca.Function("end_multiplier", [zk, wk, z_next, dk, sk_p, lam_s],
                                 [ca.jtimes(dynamics, z_next, lam_s, True)])

    # ---- the horizon (MX), stage-wise variable and constraint order
    hz = HorizonNLP(lay, N_D, signals, 0.0 if prev_in_state else move_weight,
                    u_prev_param=not prev_in_state)
    terminal_value = terminal = None
    if not faithful_obj:
        xt, zt, dt_ = ca.SX.sym("xt", N_X), ca.SX.sym("zt", nz), ca.SX.sym("dt", N_D)
        terminal_value = ca.Function(
            "terminal_value", [xt, dt_],
            [ledger.terminal_value(SCALING.to_physical(xt), dt_, st.tail_s)])
        terminal = ca.Function("terminal", [zt, dt_], [-terminal_value(zt[:N_X], dt_)])
    lbw, ubw, inactive = _bounds(m, lay, u_min, u_max)
    return EconomicOCP(
        settings=st, ledger=ledger, transcription=tr, layout=lay, horizon=hz,
        prev_in_state=prev_in_state, stage=stage, terminal=terminal, stage_terms=stage_terms,
        terminal_value=terminal_value, end_multiplier=end_multiplier,
        nlp=hz.plain(stage, terminal), equality=eq * n, lbg=np.array(lbg * n),
        ubg=np.array(ubg * n), row_limits=n_eq, ng_stage=stage.size1_out(0), lbw=lbw, ubw=ubw,
        inactive=inactive, grid=tuple(grid))


#: The stage signal of a day-ahead horizon's stages: the interval's length.
INTERVAL_SIGNAL = Signal("interval", "steps of dt", "the interval's length")

#: Width of the smooth step that stops CO2 dosing at ``co2_max``: dosing is allowed in full
#: 50 ppm below the limit (99.3 %), half at the limit, 5 % at 30 ppm above it. [ppm]
CO2_STOP_WIDTH_PPM = 10.0
#: Dosing the vent stop leaves at full ventilation (fraction of full dosing): it keeps an
#: interior-point solver off the degenerate bounds 0 <= u <= 0.
CO2_VENT_STOP_FLOOR = 0.01
#: Width of the smooth corner where the vent stop begins (softplus). [fraction of the fan]
CO2_VENT_STOP_CORNER = 0.05


def _smooth_stop(value: Any, limit: float, width: float) -> Any:
    """A logistic step from 1 below ``limit`` to 0 above it. 1/(1 + e^z) is written as
    (1 - tanh(z/2))/2: the same function, whose derivative stays finite where e^z overflows
    (an iterate thousands of ppm above the limit made the exponential form's Jacobian
    inf/inf = NaN)."""
    return 0.5 * (1.0 - ca.tanh((value - limit) / (2.0 * width)))


def co2_dosing_allowed(model: GreenhouseModel, x: Any, limits: Limits,
                       u: Any = None) -> list[Any]:
    """The bounds on the CO2 dosing signal, as fractions of full dosing, at state ``x``
    (physical) and inputs ``u`` [%]: a smooth step from 1 below ``co2_max`` to 0 above it
    (width :data:`CO2_STOP_WIDTH_PPM`) and, with ``u`` and ``co2_vent_max`` below 100 %, one
    per ventilating actuator that falls linearly from 1 at ``co2_vent_max`` to
    :data:`CO2_VENT_STOP_FLOOR` at full ventilation, its corner smoothed by a softplus
    (:data:`CO2_VENT_STOP_CORNER`).

    Each is smooth, so that a derivative-based solver sees no kink; the vent bound is concave
    in the fan's signal, so the set it leaves the two inputs is convex (a logistic step in the
    fan, not concave, made the structured SQP stall far more often); and the bounds are
    separate rather than one product, whose saddle IPOPT's start did not get across."""
    ppm = model.outputs(x=x, u=ca.DM.zeros(model.n_u))["co2_ppm"]
    bounds = [_smooth_stop(ppm, limits.co2_max, CO2_STOP_WIDTH_PPM)]
    if u is not None and limits.co2_vent_max < 100.0:
        start, w = limits.co2_vent_max / 100.0, CO2_VENT_STOP_CORNER
        for j in model.actuators.delivering("air_flow"):
            over = w * ca.log1p(ca.exp((u[j] / 100.0 - start) / w))  # ≈ max(0, fan - start)
            bounds.append(1.0 - (1.0 - CO2_VENT_STOP_FLOOR) * over / (1.0 - start))
    return bounds


def _bounds(model: GreenhouseModel, lay: Layout, u_min: tuple[float, ...],
            u_max: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bounds of the decision vector and the inactive actuators: inputs within ``u_min`` ..
    ``u_max`` [%] (0 for an actuator sized to zero), temperatures within [-40, 80] °C,
    concentrations and biomass >= 0, the previous input in 0..1, slacks >= 0."""
    n, nz, n_coll = lay.n, lay.nz, lay.n_coll
    lbw = np.full(lay.size, -np.inf)
    ubw = np.full(lay.size, np.inf)
    inactive = np.array(model.actuators.maxima) <= 0
    umax = np.where(inactive, 0.0, np.array(u_max) / 100.0)
    umin = np.where(inactive, 0.0, np.array(u_min) / 100.0)
    x_lo, x_hi = np.zeros(N_X), np.full(N_X, np.inf)
    x_lo[list(IX.temperatures)] = T_K - 40.0
    x_hi[list(IX.temperatures)] = T_K + 80.0
    x_lo, x_hi = SCALING.to_scaled(x_lo), SCALING.to_scaled(x_hi)
    for k in range(n + 1):
        s = lay.z(k)
        lbw[s] = np.r_[x_lo, np.zeros(nz - N_X)]
        ubw[s] = np.r_[x_hi, np.ones(nz - N_X)]
        if k < n:
            ws = lay.w(k)
            lbw[ws] = np.r_[umin, np.zeros(lay.n_s), np.full(n_coll, -np.inf)]
            ubw[ws] = np.r_[umax, np.full(lay.n_s, np.inf), np.full(n_coll, np.inf)]
    return lbw, ubw, inactive


__all__ = ["EconomicOCP", "economic_ocp", "scaled_rhs"]
