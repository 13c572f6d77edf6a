"""The fast path (structured SQP with HPIPM QPs, started and backed up by IPOPT): the same
plans as IPOPT on the same NLP, Newton steps where the problem is convex, and honest statuses."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from ghmpc.control.base import Economics, Forecast, Limits
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.ladder import Outcome
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.model import GreenhouseModel
from ghmpc.ocp import sqp_kernels
from ghmpc.ocp.sqp import PARTS, StructuredSQP
from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
from ghmpc.sim.openloop import initial_state
from ghmpc.sim.simulator import PlantSimulator

DT = 120.0
N = 10


@pytest.fixture(scope="module")
def setting():
    model = GreenhouseModel()
    weather = prepare_weather(model, DEFAULT_START, 40, DT)
    return model, weather.matrix(), initial_state(model, weather, np.zeros(4), DT)


def _forecast(D, k):
    return Forecast(D[k: k + N + 1], np.full(N + 1, 0.0612), np.full(N + 1, 200.0))


def _next_state(model, D, x0, dec):
    """The plant's state after step 0's input: what a closed loop plans step 1 from (the
    shifted plan then starts where the plant is, so one SQP iteration comes near feasible)."""
    return PlantSimulator(model, DT).step(x0, dec.u, D[0])


def _mpc(model, solver, transcription="collocation", **kw):
    # the paper's prices and limits: the market's RH limit lies where this start's RH is, and a
    # constraint that is active with a zero multiplier slows Newton's steps to a zig-zag that
    # converges in ~10 iterations, not the 2-3 these tests count
    return EconomicMPC(model, MPCSettings(horizon=N, dt=DT, transcription=transcription,
                                          solver=solver, **kw),
                       economics=Economics.of_preset("paper"), limits=Limits.of_preset("paper"))


@pytest.mark.parametrize("transcription", ["collocation", "multiple_shooting"])
def test_sqp_plans_what_ipopt_plans(setting, transcription):
    """Closed-loop steps from the cold start: the first is IPOPT's (the converged start), the
    later ones the SQP's own, converged to the tolerance, with IPOPT's inputs, objective and
    planned states on the same problem."""
    model, D, x0 = setting
    # IPOPT at 1e-8: at 1e-6 its barrier iterate can sit 1e-4 (relative) above the optimum
    sqp, ipopt = _mpc(model, "hpipm", transcription), _mpc(model, "ipopt", transcription, tol=1e-8)
    sim = PlantSimulator(model, DT, rtol=1e-8, atol=1e-8)
    x = x0.copy()
    for mpc in (sqp, ipopt):
        mpc.reset(x0, np.zeros(4))
    for k in range(4):
        a, b = sqp.decide(k, x, _forecast(D, k)), ipopt.decide(k, x, _forecast(D, k))
        assert a.converged and b.status.startswith("Solve"), (a.status, b.status)
        if k == 0:  # the SQP from the cold guess, converged: no IPOPT start needed
            assert a.status == "Solve_Succeeded (SQP start)"
        else:  # the structured SQP's own step: no IPOPT involved
            assert a.status == "Solve_Succeeded"
            assert a.info["kkt_primal"] <= 1e-6 and a.info["kkt_dual"] <= 1e-6
        np.testing.assert_allclose(a.u, b.u, atol=0.05)  # %
        # the same optimum of two forms of one problem (the SQP's state carries the previous
        # input; IPOPT's move penalty couples the stages' inputs): equal within tolerances
        # (IPOPT's start at 1e-6 is an interior iterate up to 1e-4 above the optimum; later,
        # an SQP iterate within 1e-6 of stationarity is within about 1e-6 EUR of it: 1.03e-6
        # measured on the corrected model with D1-D10)
        assert a.info["objective"] == pytest.approx(b.info["objective"],
                                                    rel=1e-3 if k == 0 else 1e-5,
                                                    abs=0.0 if k == 0 else 2e-6)
        np.testing.assert_allclose(sqp.planned_states(), ipopt.planned_states(), rtol=1e-5,
                                   atol=1e-4)
        x = sim.step(x, b.u, D[k])
    assert sqp.counters.sqp_starts == 1 and sqp.counters.ipopt_starts == 0
    assert sqp.counters.ipopt_fallbacks == 0


def test_sqp_at_its_iteration_cap_hands_the_step_to_ipopt(setting):
    """An SQP stopped before the tolerance is met is not applied: IPOPT solves the step from
    the same guess, and the status says both."""
    from dataclasses import replace

    model, D, x0 = setting
    # the whole plan shifted (warm_end 0): a start that needs more than one SQP iteration,
    # so that max_iter 1 stops the SQP short of the tolerance
    mpc = _mpc(model, "hpipm", warm_end=0)
    mpc.reset(x0, np.zeros(4))
    x1 = _next_state(model, D, x0, mpc.decide(0, x0, _forecast(D, 0)))
    mpc.solver.opt = replace(mpc.solver.opt, max_iter=1)
    calls = []
    real = mpc.ladder._solve

    def spy(args, solver=None):
        out = real(args, solver)
        calls.append((solver, args, out.sol))
        return out

    mpc.ladder._solve = spy  # type: ignore[method-assign]
    dec = mpc.decide(1, x1, _forecast(D, 1))
    st = mpc.solver.stats()
    # IPOPT warm-started from the SQP's (nearly feasible) iterate and its multipliers
    (sqp_solver, _, sqp_sol), (ipopt_solver, ipopt_args, _) = calls
    assert sqp_solver is None and ipopt_solver is mpc.ladder._ipopt_handover
    assert st["primal_residual"] <= 1e-3
    np.testing.assert_array_equal(ipopt_args["x0"], sqp_sol["x"])
    np.testing.assert_array_equal(ipopt_args["lam_g0"], sqp_sol["lam_g"])
    assert st["return_status"] == "Maximum_Iterations_Exceeded"
    assert st["dual_residual"] > 1e-6 or st["primal_residual"] > 1e-6
    assert "IPOPT after SQP: Maximum_Iterations_Exceeded" in dec.status
    assert dec.converged and not dec.fallback  # IPOPT converged
    assert mpc.counters.ipopt_fallbacks == 1


def test_sqp_converges_back_to_its_solution_quadratically(setting):
    """The SQP's residuals are the NLP's: its own solution passes the check with no step, and
    from a perturbed copy it returns to it with steps that converge faster than linearly."""
    model, D, x0 = setting
    mpc, captured = _capturing(model)
    mpc.decide(0, x0, _forecast(D, 0))  # IPOPT
    dec = mpc.decide(1, x0, _forecast(D, 1))  # the SQP
    assert dec.status == "Solve_Succeeded"
    warm = mpc._warm
    args = {k: captured[k] for k in ("p", "lbx", "ubx", "lbg", "ubg")}
    sol = mpc.solver(x0=warm["x"], lam_x0=warm["lam_x"], lam_g0=warm["lam_g"], **args)
    st = mpc.solver.stats()
    assert st["return_status"] == "Solve_Succeeded" and st["iter_count"] == 0
    rng = np.random.default_rng(3)
    lay = mpc.ocp.layout
    w = warm["x"].copy()
    for k in range(1, N + 1):  # states off by up to 1e-3 (scaled)
        w[lay.z(k)] += 1e-3 * rng.uniform(-1, 1, lay.nz) * (np.arange(lay.nz) < 11)
    residuals = []
    real_res = mpc.solver._residuals

    def record(*a, **kw):
        r = real_res(*a, **kw)
        residuals.append(max(r))
        return r

    from dataclasses import replace

    opt = mpc.solver.opt
    # the Newton steps alone (the QP's own multipliers): faster than linear
    mpc.solver.opt = replace(opt, estimate_multipliers=False)
    mpc.solver._residuals = record  # type: ignore[method-assign]
    sol = mpc.solver(x0=w, lam_x0=warm["lam_x"], lam_g0=warm["lam_g"], **args)
    st = mpc.solver.stats()
    assert st["return_status"] == "Solve_Succeeded", residuals
    assert len(residuals) <= 5
    assert residuals[2] < 1e-2 * residuals[1]
    # the starting point's residuals are recorded apart from the last iterate's
    assert max(st["start_primal_residual"], st["start_dual_residual"]) == residuals[0]
    assert st["start_primal_residual"] > st["primal_residual"]
    # both points meet the tolerance (1e-6); in the flattest directions that leaves a few
    # 1e-5 between them (3.6e-5 with the row penalty's path to warm["x"]), against the 1e-3
    # perturbation
    np.testing.assert_allclose(sol["x"], warm["x"], atol=1e-4)
    # with the first-order multiplier estimate (the default): no more iterations
    mpc.solver.opt = opt
    n_newton = len(residuals) - 1
    sol = mpc.solver(x0=w, lam_x0=warm["lam_x"], lam_g0=warm["lam_g"], **args)
    st = mpc.solver.stats()
    assert st["return_status"] == "Solve_Succeeded" and st["iter_count"] <= n_newton
    np.testing.assert_allclose(sol["x"], warm["x"], atol=1e-4)
    # the solve's wall time by part: every part of a Newton step ran, within the total
    parts = st["t_wall_parts"]
    assert set(parts) == set(PARTS)
    for name in ("evaluate", "hessian", "condense", "reduce", "hpipm", "residuals"):
        assert parts[name] > 0.0, name
    assert sum(parts.values()) <= st["t_wall_total"]


def _capturing(model):
    """A fast-path controller that keeps the arguments of its last solve."""
    mpc = _mpc(model, "hpipm")
    mpc.reset(np.zeros(11), np.zeros(4))
    captured: dict = {}
    real = mpc.ladder._solve

    def grab(args, solver=None):
        captured.update(args)
        return real(args, solver)

    mpc.ladder._solve = grab  # type: ignore[method-assign]
    return mpc, captured


def _random_ocp(rng, n, nz, nq, negative=False):
    ns = nz + nq
    H = []
    for _ in range(n):
        L = rng.normal(size=(ns, ns))
        Hk = L @ L.T / ns
        # indefinite in the state: curvature a stage-wise clip would have to change
        Hk[:nz, :nz] -= 0.5 * np.eye(nz)
        H.append(Hk)
    H = np.array(H)
    if negative:
        H[1, nz:, nz:] -= 5.0 * np.eye(nq)  # a reduced Hessian that is not convex
    Ht = np.eye(nz) * 0.3
    AB = rng.normal(size=(n, nz, ns)) * 0.5
    b = rng.normal(size=(n, nz)) * 0.1
    g = rng.normal(size=(n, ns))
    gt = rng.normal(size=nz)
    return H, Ht, AB, b, g, gt


def _solve_dense(H, Ht, AB, b, g, gt, nz):
    """The equality-constrained OCP (dz_0 = 0) as one dense KKT system: its step and the
    dynamics multipliers."""
    n = H.shape[0]
    step, mult, _ = _solve_dense_rows(H, Ht, AB, b, g, gt, nz, [])
    return step, mult[nz: nz + n * nz].reshape(n, nz)


def test_curvature_shift_keeps_the_newton_step_and_makes_every_block_convex():
    """Where the horizon's reduced Hessian is positive definite, the shifted QP has the same
    step and (after the correction) the same dynamics multipliers as the original, although
    its stage blocks were indefinite; every shifted block is positive semidefinite."""
    rng = np.random.default_rng(7)
    n, nz, nq = 5, 3, 2
    H, Ht, AB, b, g, gt = _random_ocp(rng, n, nz, nq)
    assert min(np.linalg.eigvalsh(Hk).min() for Hk in H) < 0  # a stage-wise clip would change it
    step, pi = _solve_dense(H, Ht, AB, b, g, gt, nz)
    active = np.zeros((n, nq), bool)
    Hs, gs, P_next, _ = sqp_kernels.shift_curvature(H, Ht, g, AB, b, nz, 1e-9, active)
    for Hk in Hs:
        assert np.linalg.eigvalsh(0.5 * (Hk + Hk.T)).min() > -1e-9
    step_s, pi_s = _solve_dense(Hs, 1e-9 * np.eye(nz), AB, b, gs, gt, nz)
    np.testing.assert_allclose(step_s, step, atol=1e-7)
    ns = nz + nq
    dz_next = np.array([step[(k + 1) * ns:(k + 1) * ns + nz] for k in range(n)])
    np.testing.assert_allclose(pi_s + np.einsum("kij,kj->ki", P_next, dz_next), pi, atol=1e-6)


def test_curvature_shift_convexifies_a_nonconvex_stage():
    """A stage whose reduced Hessian is not positive definite gets positive semidefinite
    blocks (the QP solver can take it), and a control held at a bound keeps no coupling."""
    rng = np.random.default_rng(8)
    n, nz, nq = 4, 3, 2
    H, Ht, AB, b, g, gt = _random_ocp(rng, n, nz, nq, negative=True)
    active = np.zeros((n, nq), bool)
    active[2, 0] = True
    Hs, _, _, _ = sqp_kernels.shift_curvature(H, Ht, g, AB, b, nz, 1e-6, active)
    for Hk in Hs:
        assert np.linalg.eigvalsh(0.5 * (Hk + Hk.T)).min() > -1e-9
    held = nz + 0
    assert np.all(Hs[2, held, :held] == 0) and np.all(Hs[2, held, held + 1:] == 0)
    assert Hs[2, held, held] > 0


def test_multiplier_estimate_zeroes_stationarity_in_all_but_the_free_controls(setting):
    """The first-order estimate leaves a stationarity residual only in the free controls: in
    every state and collocation variable it is exact, and a control at a bound gets the
    multiplier its gradient asks for when the sign allows."""
    model, D, x0 = setting
    mpc, captured = _capturing(model)
    mpc.decide(0, x0, _forecast(D, 0))
    sqp, warm, lay = mpc.solver, mpc._warm, mpc.ocp.layout
    w = warm["x"].copy()
    rng = np.random.default_rng(5)
    for k in range(1, N + 1):
        w[lay.z(k)] += 1e-4 * rng.uniform(-1, 1, lay.nz)
    lbx, ubx = np.asarray(captured["lbx"]), np.asarray(captured["ubx"])
    w = np.clip(w, lbx, ubx)
    ev = sqp._evaluate(w, np.asarray(captured["p"]))
    lam_g, lam_x = sqp._multiplier_estimate(ev, warm["lam_g"], warm["lam_x"], w, lbx, ubx)
    L = lam_g.reshape(N, sqp.ng)
    stat = sqp._scatter(ev["grad"] + np.einsum("kgy,kg->ky", ev["jac"], L), ev.get("tgrad"))
    stat += lam_x
    free_q = np.zeros(sqp.nv, bool)
    for k in range(N):
        free_q[lay.w(k).start: lay.w(k).start + sqp.nq] = True
    free_q[lay.z(0)] = True  # the initial state is a parameter
    assert np.abs(stat[~free_q]).max() < 1e-9 * max(1.0, np.abs(stat).max())
    # bound multipliers only at bounds, with the sign that holds the control there
    held = lam_x != 0
    at_lower = np.isclose(w, lbx, atol=1e-6)
    at_upper = np.isclose(w, ubx, atol=1e-6)
    q = free_q.copy()
    q[lay.z(0)] = False
    assert np.all((at_lower | at_upper)[held & q])
    assert np.all(lam_x[held & q & at_lower] < 0) and np.all(lam_x[held & q & at_upper] > 0)


def test_a_failed_warm_hand_over_tries_ipopt_from_the_shifted_guess(setting):
    """When the IPOPT warm-started from the SQP's iterate fails, IPOPT from the shifted guess
    solves the step before any cold retry or fallback."""
    from dataclasses import replace

    model, D, x0 = setting
    # the whole plan shifted (warm_end 0): a start that needs more than one SQP iteration,
    # so that max_iter 1 stops the SQP short of the tolerance
    mpc = _mpc(model, "hpipm", warm_end=0)
    mpc.reset(x0, np.zeros(4))
    x1 = _next_state(model, D, x0, mpc.decide(0, x0, _forecast(D, 0)))
    mpc.solver.opt = replace(mpc.solver.opt, max_iter=1)  # the SQP hands the step over
    real = mpc.ladder._solve
    used = []

    def fail_warm(args, solver=None):
        used.append(solver)
        if solver is not None and solver is mpc.ladder._ipopt_handover:
            return Outcome(None, "Restoration_Failed", 3, False)
        return real(args, solver)

    mpc.ladder._solve = fail_warm  # type: ignore[method-assign]
    dec = mpc.decide(1, x1, _forecast(D, 1))
    assert used[1] is mpc.ladder._ipopt_handover and used[2] is mpc.ladder._ipopt and len(used) == 3
    assert dec.converged and not dec.fallback
    assert "IPOPT after SQP: Maximum_Iterations_Exceeded" in dec.status
    assert mpc.counters.retries == 0


def test_feasibility_sweep_solves_the_linearised_dynamics_stage_by_stage():
    """The dynamics-only Newton step: with the controls held, every stage's linearised rows
    ``E_z dz_k + E_r dr_k + e_k`` vanish along the chain ``dz_0 = 0``, ``dz_{k+1}`` = the end
    of ``dr_k``, including a row whose single entry is divided out."""
    rng = np.random.default_rng(3)
    n, nz, nq, n_alg = 5, 3, 2, 4
    ns, n_eq = nz + nq, n_alg + nz
    E = rng.normal(size=(n, n_eq, ns + n_eq))
    E[:, :, ns:] += 4 * np.eye(n_eq)  # well conditioned E_r
    # the last row: one entry in E_r, in a column no other row has (a previous-input row)
    E[:, -1, ns:] = 0.0
    E[:, :, -1] = 0.0
    E[:, -1, -1] = 2.0
    e = rng.normal(size=(n, n_eq))
    core = np.arange(n_eq - 1)
    dr = sqp_kernels.feasibility_sweep(E, e, nz, ns, core, core, np.array([n_eq - 1]),
                                       np.array([n_eq - 1]))
    dz = np.zeros(nz)
    for k in range(n):
        rows = E[k, :, :nz] @ dz + E[k, :, ns:] @ dr[k] + e[k]
        np.testing.assert_allclose(rows, 0.0, atol=1e-12)
        dz = dr[k, -nz:]
    # the controls' columns play no part
    E2 = E.copy()
    E2[:, :, nz:ns] = 9.0
    np.testing.assert_allclose(
        sqp_kernels.feasibility_sweep(E2, e, nz, ns, core, core, np.array([n_eq - 1]),
                                      np.array([n_eq - 1])), dr)


def test_feasibility_step_returns_perturbed_states_to_the_solution(setting):
    """From a converged plan whose states (not controls) were moved off the dynamics, the
    dynamics-only step with the controls held restores the plan to the tolerances; a moved
    control it cannot restore, and it keeps the iterate then (None)."""
    model, D, x0 = setting
    mpc, captured = _capturing(model)
    mpc.decide(0, x0, _forecast(D, 0))
    sqp, warm, lay = mpc.solver, mpc._warm, mpc.ocp.layout
    args = {k: np.asarray(captured[k]) for k in ("p", "lbx", "ubx", "lbg", "ubg")}
    rng = np.random.default_rng(7)
    w = warm["x"].copy()
    for k in range(1, N + 1):
        w[lay.z(k)][: 11] += 1e-5 * rng.uniform(-1, 1, 11)
    ev = sqp._evaluate(w, args["p"])
    pr, _ = sqp._residuals(w, ev, warm["lam_g"], warm["lam_x"], args["lbx"], args["ubx"],
                           args["lbg"], args["ubg"])
    assert pr > 1e-6  # the moved states violate the dynamics
    done = sqp._try_sweep(w, ev, args["p"], warm["lam_g"], warm["lam_x"], args["lbx"],
                          args["ubx"], args["lbg"], args["ubg"])
    assert done is not None
    w_s, _, _, _, pr_s, du_s = done
    assert pr_s <= 1e-6 and du_s <= 1e-6
    np.testing.assert_allclose(w_s, warm["x"], atol=1e-6)  # moved by 1e-5, back within tol
    # a moved input: the states follow it, the plan is no longer optimal
    w2 = warm["x"].copy()
    w2[lay.w(3)][0] = np.clip(w2[lay.w(3)][0] + 0.2, 0.0, 1.0) if w2[lay.w(3)][0] < 0.5 \
        else w2[lay.w(3)][0] - 0.2
    ev2 = sqp._evaluate(w2, args["p"])
    assert sqp._try_sweep(w2, ev2, args["p"], warm["lam_g"], warm["lam_x"], args["lbx"],
                          args["ubx"], args["lbg"], args["ubg"]) is None


def test_soft_limit_slacks_are_the_sqps_elastic_controls(setting):
    """The controls the feasibility step may move to take up a soft limit's excess are found
    from the stage's Jacobian pattern (a free control in one inequality row and no other
    row): exactly the soft limits' slacks, each with its own row."""
    model, _, _ = setting
    mpc = _mpc(model, "hpipm")
    lay = mpc.ocp.layout
    # the soft limits' slacks are the SQP's elastic controls (one row each, no other row)
    rows, cols = mpc.solver._elastic
    assert rows.tolist() == list(range(lay.n_s))
    assert cols.tolist() == [lay.nz + j for j in range(lay.slacks.start, lay.slacks.stop)]


@pytest.mark.parametrize("salvage", ["any", "off"])
def test_the_warm_hand_over_has_its_own_iteration_cap(setting, salvage):
    """The warm-started IPOPT stops at ``handover_max_iter`` (here 1). Its nearly feasible
    iterate is then applied, repaired, without IPOPT from the shifted guess (``salvage_warm
    = "any"``); with ``"off"`` IPOPT from the shifted guess, with the settings' cap, solves
    the step."""
    from dataclasses import replace

    model, D, x0 = setting
    mpc = _mpc(model, "hpipm", handover_max_iter=1, salvage_warm=salvage)
    mpc.reset(x0, np.zeros(4))
    x1 = _next_state(model, D, x0, mpc.decide(0, x0, _forecast(D, 0)))
    # a step 1 the SQP's one iteration leaves near feasible (3.5e-4, within handover_near)
    # but one IPOPT iteration does not finish: the plant's air 2 % more humid than planned
    x1[7] *= 1.02
    mpc.solver.opt = replace(mpc.solver.opt, max_iter=1)  # the SQP hands the step over
    dec = mpc.decide(1, x1, _forecast(D, 1))
    warm = mpc.ladder._ipopt_handover.stats()
    assert warm["iter_count"] == 1 and warm["return_status"] == "Maximum_Iterations_Exceeded"
    assert "warm IPOPT: Maximum_Iterations_Exceeded" in dec.status
    assert not dec.fallback
    if salvage == "any":
        assert mpc.ladder._ipopt is None  # IPOPT from the shifted guess was never built
        assert "(feasible iterate applied)" in dec.status and not dec.converged
        assert dec.info["kkt_primal"] <= 1e-6
    else:
        assert 1 < mpc.ladder._ipopt.stats()["iter_count"] <= mpc.settings.max_iter
        assert dec.converged


def test_ipopt_instances_are_built_on_first_use_and_only_the_fallback_expanded(setting):
    """The cold start's IPOPT and the warm hand-over solve the MX problem (cheap to build);
    the fallback from the shifted guess, built when first needed, the expanded SX one."""
    from dataclasses import replace

    model, D, x0 = setting
    # the whole plan shifted (warm_end 0): a start that needs more than one SQP iteration,
    # so that max_iter 1 stops the SQP short of the tolerance
    mpc = _mpc(model, "hpipm", warm_end=0)
    mpc.reset(x0, np.zeros(4))
    # the SQP stops short of the tolerance: IPOPT starts the run, then takes the step over
    mpc.solver.opt = replace(mpc.solver.opt, max_iter=1)
    first = mpc.decide(0, x0, _forecast(D, 0))
    assert first.converged and first.status.endswith("(IPOPT start)"), first.status
    assert (mpc.counters.ipopt_starts, mpc.counters.sqp_starts) == (1, 0)
    x1 = _next_state(model, D, x0, first)
    assert mpc.ladder._ipopt_start is not None and mpc.ladder._ipopt_handover is None and mpc.ladder._ipopt is None
    assert mpc.ladder._ipopt_start.get_function("nlp_f").class_name() == "MXFunction"
    real = mpc.ladder._solve

    def fail_warm(args, solver=None):
        if solver is not None and solver is mpc.ladder._ipopt_handover:
            return Outcome(None, "Restoration_Failed", 3, False)
        return real(args, solver)

    mpc.ladder._solve = fail_warm  # type: ignore[method-assign]
    built = mpc.ladder.build_s
    assert built > 0.0  # the start's build, timed
    dec = mpc.decide(1, x1, _forecast(D, 1))
    assert "IPOPT after SQP" in dec.status and dec.converged
    # the hand-over's and the fallback's builds are timed too (a run's one-time costs), and
    # a step that reuses them builds nothing
    built_again = mpc.ladder.build_s
    assert built_again > built
    mpc.decide(2, _next_state(model, D, x1, dec), _forecast(D, 2))
    assert mpc.ladder.build_s == built_again
    for solver in (mpc.ladder._ipopt_handover,):
        assert solver.get_function("nlp_f").class_name() == "MXFunction"
        assert solver.get_function("nlp_g").class_name() == "MXFunction"
    assert mpc.ladder._ipopt.get_function("nlp_f").class_name() == "SXFunction"
    assert mpc.ladder._ipopt.get_function("nlp_g").class_name() == "SXFunction"


def test_fallback_warnings_are_the_first_few_and_every_100th(setting, caplog):
    """A run with many failed steps warns for the first ``fallback_warnings`` and then every
    100th; each one still holds the input and counts in the controller's stats."""
    import logging

    from ghmpc.control.nmpc import controller as ctl

    model, D, x0 = setting
    mpc = _mpc(model, "hpipm")
    mpc.reset(x0, np.full(4, 20.0))
    with caplog.at_level(logging.WARNING, logger=ctl.__name__):
        decisions = [mpc._fallback(k, "Restoration_Failed", 0.0, 0.0, 0) for k in range(250)]
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    shown = mpc.settings.fallback_warnings
    assert len(warned) == shown + 2  # and fallbacks 100 and 200
    assert "step 0:" in warned[0] and "the last input held (fallback 1 of this run)" in warned[0]
    assert "the first 5 and every 100th are shown" in warned[shown - 1]
    assert "step 99:" in warned[-2] and "step 199:" in warned[-1]
    assert mpc.counters.fallbacks == 250 and all(d.fallback for d in decisions)
    np.testing.assert_allclose(decisions[-1].u, np.full(4, 20.0))


def _solve_dense_rows(H, Ht, AB, b, g, gt, nz, rows):
    """As :func:`_solve_dense`, with extra equality rows ``(k, a, c)``: ``a . ds_k = c``."""
    n, ns = H.shape[0], H.shape[1]
    nv = n * ns + nz
    K = np.zeros((nv, nv))
    f = np.zeros(nv)
    for k in range(n):
        K[k * ns:(k + 1) * ns, k * ns:(k + 1) * ns] = H[k]
        f[k * ns:(k + 1) * ns] = g[k]
    K[n * ns:, n * ns:] = Ht
    f[n * ns:] = gt
    A, c = [np.eye(nz, nv)], [np.zeros(nz)]
    for k in range(n):
        r = np.zeros((nz, nv))
        r[:, k * ns:(k + 1) * ns] = AB[k]
        r[:, (k + 1) * ns:(k + 1) * ns + nz] -= np.eye(nz)
        A.append(r)
        c.append(-b[k])
    for k, a, ck in rows:
        r = np.zeros((1, nv))
        r[0, k * ns:(k + 1) * ns] = a
        A.append(r)
        c.append(np.array([ck]))
    A_, c_ = np.vstack(A), np.concatenate(c)
    kkt = np.block([[K, A_.T], [A_, np.zeros((A_.shape[0], A_.shape[0]))]])
    sol = np.linalg.solve(kkt, np.concatenate([-f, c_]))
    return sol[:nv], sol[nv:], A_


def test_row_penalty_lets_the_shift_see_what_an_active_row_holds():
    """A control with negative curvature that an active inequality row pins (a soft limit's
    row at its bound) makes the stage-wise recursion change the QP, although the horizon is
    convex on the rows' active set; the row penalty (``SQPOptions.row_penalty``) vanishes
    there, so with it the recursion changes nothing and the convexified QP has the exact
    step of that active set, and the same multipliers."""
    from types import SimpleNamespace

    rng = np.random.default_rng(11)
    n, nz, nq = 4, 3, 2
    ns = nz + nq
    H, Ht, AB, b, g, gt = _random_ocp(rng, n, nz, nq)
    H[:, :nz, :nz] += np.eye(nz)  # convex in the states ...
    H[1, nz, nz] -= 6.0  # ... but stage 1's first control has negative curvature
    a = np.zeros(ns)
    a[:nz] = rng.normal(size=nz) * 0.3
    a[nz] = 1.0  # the row holds that control (given the state)
    g_in, hi = 0.2, 0.5
    step, mult, A = _solve_dense_rows(H, Ht, AB, b, g, gt, nz, [(1, a, hi - g_in)])
    # the horizon's Hessian is positive definite on the null space of the dynamics and row
    Z = scipy.linalg.null_space(A)
    K = scipy.linalg.block_diag(*H, Ht)
    assert np.linalg.eigvalsh(Z.T @ K @ Z).min() > 0
    active = np.zeros((n, nq), bool)
    _, _, _, n_flat = sqp_kernels.shift_curvature(H, Ht, g, AB, b, nz, 1e-6, active)
    assert n_flat > 0  # without the row, the recursion sees the negative direction

    Gr = np.zeros((n, 1, ns))
    Gr[1, 0] = a
    gin = np.zeros((n, 1))
    gin[1, 0] = g_in
    rows_at = np.zeros((n, 1), np.int64)
    rows_at[1, 0] = 1
    owner = SimpleNamespace(n=n, ng=1, n_eq=0, opt=SimpleNamespace(row_penalty=30.0))
    Hp, gp = StructuredSQP._row_penalty(owner, H, g, Gr, gin, np.full(n, -np.inf),
                                        np.full(n, hi), rows_at)
    Hs, gs, P_next, n_flat = sqp_kernels.shift_curvature(Hp, Ht, gp, AB, b, nz, 1e-9, active)
    assert n_flat == 0
    for Hk in Hs:
        assert np.linalg.eigvalsh(0.5 * (Hk + Hk.T)).min() > -1e-9
    step_s, mult_s, _ = _solve_dense_rows(Hs, 1e-9 * np.eye(nz), AB, b, gs, gt, nz,
                                          [(1, a, hi - g_in)])
    np.testing.assert_allclose(step_s, step, atol=1e-7)
    # the row's multiplier (the last one) is unchanged: the penalty's gradient is zero there
    np.testing.assert_allclose(mult_s[-1], mult[-1], atol=1e-6)


def test_a_nan_in_a_jacobian_stops_the_sqp_as_an_invalid_number(setting):
    """A NaN in a derivative alone (the function values finite) must end the SQP with its own
    status, not raise from the multiplier estimate's factorisation and end the run: the step
    goes to IPOPT like any other the SQP does not converge."""
    model, D, x0 = setting
    mpc = _mpc(model, "hpipm")
    mpc.reset(x0, np.zeros(4))
    x1 = _next_state(model, D, x0, mpc.decide(0, x0, _forecast(D, 0)))
    real = mpc.solver._evaluate_now
    calls = []

    def poisoned(w, p, lam_g=None):
        ev = real(w, p, lam_g)
        calls.append(1)
        # the second is the point after the first step (the first is the start), whose
        # multipliers are estimated from it
        if len(calls) == 2:
            ev["jac"] = ev["jac"].copy()
            ev["jac"][0, 0, 0] = np.nan
        return ev

    mpc.solver._evaluate_now = poisoned  # type: ignore[method-assign]
    dec = mpc.decide(1, x1, _forecast(D, 1))
    assert mpc.solver.stats()["return_status"] == "Invalid_Number_Detected"
    assert "IPOPT after SQP: Invalid_Number_Detected" in dec.status
    assert dec.converged and np.all(np.isfinite(dec.u))


def _start_residuals(model, D, x0, warm_end, steps=6):
    """The market preset's closed loop on the fast path: per step after the first two, the
    SQP's start residual (the larger of primal and dual) and its iterations."""
    mpc = EconomicMPC(model, MPCSettings(horizon=N, dt=DT, warm_end=warm_end))
    mpc.reset(x0, np.zeros(4))
    plant, x, out = PlantSimulator(model, DT), x0, []
    for k in range(steps):
        dec = mpc.decide(k, x, _forecast(D, k))
        st = mpc.solver.stats()
        if k >= 2:
            out.append((max(st["start_primal_residual"], st["start_dual_residual"]),
                        st["iter_count"]))
        x = plant.step(x, dec.u, D[k])
    return mpc, out


def test_the_warm_start_keeps_the_plans_end_at_the_end(setting):
    """The plan's last interval stays at the horizon's end, moved by the plan's drift over the
    interval repeated before it, the rest shifted by one: the market preset's plans end in an
    arc that every plan has again, and this start is nearer the next optimum than the whole
    plan shifted (docs/control.md, "The warm start")."""
    model, D, x0 = setting
    mpc, kept = _start_residuals(model, D, x0, warm_end=1)
    _, shifted = _start_residuals(model, D, x0, warm_end=0)
    # (measured: 0.24 against 1.06, one SQP iteration a step against two)
    assert np.median([r for r, _ in kept]) < 0.5 * np.median([r for r, _ in shifted])
    assert sum(i for _, i in kept) < sum(i for _, i in shifted)
    # the layout of the start: shifted stages, the repeated one, the kept end joined to it
    lay, old = mpc.ocp.layout, mpc._warm["x"]
    new = mpc._shifted_warm()["x"]
    for k in range(N - 2):
        np.testing.assert_array_equal(new[lay.z(k)], old[lay.z(k + 1)])
        np.testing.assert_array_equal(new[lay.w(k)], old[lay.w(k + 1)])
    drift = old[lay.z(N - 1)][:11] - old[lay.z(N - 2)][:11]
    np.testing.assert_allclose(new[lay.z(N - 2)][:11], old[lay.z(N - 1)][:11], atol=1e-12)
    for k in (N - 1, N):
        np.testing.assert_allclose(new[lay.z(k)][:11], old[lay.z(k)][:11] + drift, atol=1e-12)
    np.testing.assert_array_equal(new[lay.w(N - 1)][: lay.nu + lay.n_s],
                                  old[lay.w(N - 1)][: lay.nu + lay.n_s])


def _count_calls(obj, name):
    """The list that records each call of ``obj``'s method ``name`` from now on."""
    calls: list[int] = []
    real = getattr(obj, name)

    def counted(*args):
        calls.append(1)
        return real(*args)

    setattr(obj, name, counted)
    return calls


def test_a_sweep_takes_up_a_soft_limits_excess_with_one_evaluation(setting):
    """A control moved off the plan moves the states the sweep computes, and with them a soft
    limit's excess where that limit is exceeded (here RH after the first interval): the
    limit's slack takes it up, predicted from the rows' linearisation, so that the swept
    point is evaluated once and every row holds; where the prediction leaves a row violated
    (a larger move) it is corrected again, with a second evaluation."""
    from ghmpc.ocp.feasibility import max_violation

    model, D, x0 = setting
    mpc, captured = _capturing(model)
    mpc.decide(0, x0, _forecast(D, 0))
    sqp, warm, lay = mpc.solver, mpc._warm, mpc.ocp.layout
    args = {k: np.asarray(captured[k]) for k in ("p", "lbx", "ubx", "lbg", "ubg")}
    slack = lay.w(0).start + lay.slacks.start + 3  # the RH limit's, at the first interval
    assert warm["x"][slack] > 0.1  # the start is humid: that limit is exceeded
    fan = lay.w(0).start
    real = sqp._evaluate
    calls = _count_calls(sqp, "_evaluate")
    for move, evaluations in ((-1e-4, 1), (-0.3, 2)):
        w = warm["x"].copy()
        w[fan] += move  # less ventilation: more humid air after the first interval
        ev = real(w, args["p"])
        calls.clear()
        swept = sqp._sweep(w, ev, args["p"], args["lbx"], args["ubx"], args["lbg"], args["ubg"])
        assert swept is not None
        w_s, ev_s = swept
        assert len(calls) == evaluations
        assert w_s[slack] > warm["x"][slack]  # the slack took up the extra humidity
        # the soft limits' rows hold at the swept point (a large move leaves the dynamics
        # violated after the one Newton step: that is for the QP to finish)
        limit_rows = (np.arange(N)[:, None] * sqp.ng + sqp.n_eq + sqp._elastic[0]).ravel()
        assert np.max(ev_s["g"][limit_rows] - args["ubg"][limit_rows]) <= 1e-9
        if evaluations == 1:
            assert max_violation(w_s, ev_s["g"], args["lbx"], args["ubx"], args["lbg"],
                                 args["ubg"]) <= 1e-6


def test_a_later_iterate_comes_with_its_hessian_where_the_last_solve_needed_one(setting):
    """Where the last solve went on from an iteration, that iteration's point is evaluated
    with its Hessian in one call (``fused_hessian``) instead of the two calls it takes apart;
    the iterations and the solution are those of the separate calls."""
    from dataclasses import replace

    model, D, x0 = setting
    mpc, captured = _capturing(model)
    mpc.reset(x0, np.zeros(4))
    x1 = _next_state(model, D, x0, mpc.decide(0, x0, _forecast(D, 0)))
    x1[7] *= 1.02  # the plant's air 2 % more humid than planned: more than one iteration
    dec = mpc.decide(1, x1, _forecast(D, 1))
    assert dec.status == "Solve_Succeeded"
    args = dict(captured)  # the SQP's arguments at step 1
    sqp = mpc.solver
    calls = _count_calls(sqp, "_hessian")
    runs = {}
    for fused in (False, True):
        sqp.opt = replace(sqp.opt, fused_hessian=fused)
        sqp(**args)  # the last solve: the same step
        calls.clear()
        out = sqp(**args)
        runs[fused] = (out, sqp.stats(), len(calls))
    apart, fused = runs[False], runs[True]
    iters = apart[1]["iter_count"]
    assert iters >= 2 and apart[1]["success"]
    assert (fused[1]["iter_count"], fused[1]["return_status"]) == (iters, "Solve_Succeeded")
    assert apart[2] == iters - 1 and fused[2] == 0  # Hessians computed apart from the point
    # two points within the tolerance of one optimum, whose inputs' curvature is small:
    # the plans agree to 1e-5 (scaled; 1e-3 % of an input) and their costs to 1e-9
    np.testing.assert_allclose(fused[0]["x"], apart[0]["x"], atol=1e-5)
    assert fused[0]["f"] == pytest.approx(apart[0]["f"], rel=1e-9, abs=1e-9)
