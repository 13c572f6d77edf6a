"""The MPC's stage-wise (compiled) derivatives and the iteration-cap rule.

With ``jit`` the NLP's gradient, constraint Jacobian and Lagrangian Hessian are assembled from
one stage's SX derivatives compiled to C. They must equal CasADi's own AD of the whole NLP, and
the controller must decide the same as without ``jit``.
"""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ghmpc.control.base import Forecast
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.ladder import Outcome
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.errors import ParameterError
from ghmpc.model import GreenhouseModel
from ghmpc.ocp.codegen import cache_dir, compile_functions
from ghmpc.scenario.weather import DEFAULT_START, prepare_weather
from ghmpc.sim.openloop import initial_state

DT = 300.0


@pytest.fixture(scope="module")
def model():
    return GreenhouseModel()


@pytest.fixture(scope="module")
def weather(model):
    return prepare_weather(model, DEFAULT_START, 200, DT)


@pytest.fixture(autouse=True)
def _own_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


def _reference_derivatives(solver: ca.Function, x, p, lam_f, lam_g):
    W = ca.MX.sym("w", x.shape[0])
    P = ca.MX.sym("p", p.shape[0])
    f = solver.get_function("nlp_f")(W, P)
    g = solver.get_function("nlp_g")(W, P)
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", lam_g.shape[0])
    grad = ca.Function("g", [W, P], [ca.gradient(f, W)])(x, p)
    jac = ca.Function("j", [W, P], [ca.jacobian(g, W)])(x, p)
    hess = ca.Function("h", [W, P, lf, lg],
                       [ca.triu(ca.hessian(lf * f + ca.dot(lg, g), W)[0])])(x, p, lam_f, lam_g)
    return grad, jac, hess


@pytest.mark.parametrize("transcription", ["collocation", "multiple_shooting"])
@pytest.mark.parametrize("objective", ["increment", "faithful"])
def test_stagewise_derivatives_equal_ad_of_the_whole_nlp(model, transcription, objective):
    # interpreted stage functions: the assembly is what is checked here (compiling is below)
    mpc = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=4, dt=DT, transcription=transcription,
                                         objective=objective, derivatives="stagewise"))
    _check_stagewise(mpc)


@pytest.mark.parametrize("extra", [{"terminal_tail_s": 0.0}, {"horizon_hours": 3.0}])
def test_stagewise_derivatives_hold_for_a_flat_terminal_and_a_day_ahead_horizon(model, extra):
    """A terminal value of no curvature (its Hessian block empty) and a day-ahead horizon
    (stages of two lengths, one stage function): the same assembly, equal to AD."""
    mpc = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=4, dt=DT,
                                         derivatives="stagewise", **extra))
    assert mpc.ocp.multirate == ("horizon_hours" in extra)
    _check_stagewise(mpc)


def _check_stagewise(mpc: EconomicMPC) -> None:
    assert mpc.derivatives.startswith("stage-wise")
    s = mpc.solver
    rng = np.random.default_rng(1)
    x = rng.uniform(0.1, 1.0, s.size1_in(s.index_in("x0")))
    p = rng.uniform(0.1, 1.0, s.size1_in(s.index_in("p")))
    lam_g = rng.normal(size=s.size1_in(s.index_in("lam_g0")))
    grad_r, jac_r, hess_r = _reference_derivatives(s, x, p, 0.7, lam_g)
    f_val, grad = s.get_function("nlp_grad_f")(x, p)
    g_val, jac = s.get_function("nlp_jac_g")(x, p)
    hess = s.get_function("nlp_hess_l")(x, p, 0.7, lam_g)
    assert float(f_val) == pytest.approx(float(s.get_function("nlp_f")(x, p)), rel=1e-12)
    assert np.allclose(np.array(g_val), np.array(s.get_function("nlp_g")(x, p)), atol=1e-12)
    scale = max(1.0, float(ca.norm_inf(hess_r)))
    assert float(ca.norm_inf(grad - grad_r)) < 1e-10
    assert float(ca.norm_inf(jac - jac_r)) < 1e-10
    assert float(ca.norm_inf(hess - hess_r)) < 1e-10 * scale


def test_compiled_and_interpreted_controllers_decide_alike(model, weather):
    D = weather.matrix()
    x0 = initial_state(model, weather, np.zeros(4), DT)
    us = []
    for jit in (False, True):
        mpc = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=6, dt=DT, jit=jit))
        mpc.reset(x0, np.zeros(4))
        dec = mpc.decide(0, x0, Forecast(D[:7], np.full(7, 0.06), np.full(7, 200.0)))
        assert dec.converged, dec.status
        us.append(dec.u)
    assert np.allclose(us[0], us[1], atol=1e-4)


def test_compiled_library_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("ghmpc_test_sq", [x], [ca.sumsqr(x)])
    out, note = compile_functions([f], "cache_probe")
    if note.startswith("interpreted"):
        pytest.skip(f"no C compiler here: {note}")
    assert float(out[0]([3.0, 4.0])) == 25.0
    libs = list(cache_dir().glob("cache_probe-*.so"))
    assert len(libs) == 1
    stamp = libs[0].stat().st_mtime_ns
    out2, _ = compile_functions([f], "cache_probe")  # same source: reused, not rebuilt
    assert libs[0].stat().st_mtime_ns == stamp
    assert float(out2[0]([1.0, 2.0])) == 5.0


def test_compilations_run_in_the_background_side_by_side(tmp_path, monkeypatch):
    """Two compilations started one after the other both have cc running before either is
    waited for; each loads its own library, and a cached one starts no compiler."""
    from ghmpc.ocp.codegen import start_compile

    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("ghmpc_test_a", [x], [ca.sumsqr(x)])
    g = ca.Function("ghmpc_test_b", [x], [ca.sum1(x) * 3])
    a, b = start_compile([f], "bg_a"), start_compile([g], "bg_b")
    if a.cc is None:
        pytest.skip("no C compiler here")
    assert a._proc is not None and b._proc is not None  # both started, neither waited for
    (fa,), note_a = a.result()
    (gb,), note_b = b.result()
    assert note_a.startswith("compiled (bg_a-") and note_b.startswith("compiled (bg_b-")
    assert float(fa([3.0, 4.0])) == 25.0 and float(gb([1.0, 2.0])) == 9.0
    assert a.result() is a.result()  # computed once
    again = start_compile([f], "bg_a")
    assert again._proc is None and again.result()[1] == note_a
    assert not list(cache_dir().glob("*.tmp"))


def test_a_compilation_removes_parts_that_killed_compiles_left(tmp_path, monkeypatch):
    import os

    from ghmpc.ocp import codegen

    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(codegen, "find_compiler", lambda: "cc")
    folder = cache_dir()
    folder.mkdir(parents=True)
    old, fresh = folder / "nempc_stage-abc.123.tmp", folder / "nempc_sqp-def.456.tmp"
    for part in (old, fresh):
        part.write_bytes(b"partial")
    past = time.time() - codegen.STALE_PART_S - 60
    os.utime(old, (past, past))
    x = ca.SX.sym("x")
    codegen.Compilation([ca.Function("ghmpc_test_p", [x], [x])], "parts_probe")._wait()
    assert not old.exists() and fresh.exists()


def _gone(pid: int) -> bool:
    """The process ended (a zombie that no one reaps counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state in ("Z", "X")


def test_a_cancel_stops_the_compiler_at_once(tmp_path, monkeypatch):
    """The app's Cancel in the compile phase (issue 33, item 12): while a compile is waited
    for inside ``codegen.cancel_check(check)``, ``check`` is called as cc runs; what it raises
    kills the compiler with its children (gcc's cc1), leaves no partial library and reaches
    the caller. The fake compiler would run for 300 s: the test ends when the check fires,
    not after any time budget."""
    from ghmpc.ocp import codegen

    child = tmp_path / "child.pid"
    fake = tmp_path / "slow-cc"
    fake.write_text(f"#!/bin/sh\nsleep 300 &\necho $! > {child}\nwait\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path / "cache"))

    class Stop(Exception):
        pass

    def check() -> None:
        if child.exists() and child.read_text().strip():  # the compiler is at work
            raise Stop

    x = ca.SX.sym("x")
    with pytest.raises(Stop), codegen.cancel_check(check):
        codegen.start_compile([ca.Function("ghmpc_test_c", [x], [x])], "cancel_probe").result()
    pid = int(child.read_text())
    while not _gone(pid):  # SIGKILL is delivered at once; its end is seen a moment later
        time.sleep(0.05)
    assert not list(cache_dir().glob("*.tmp")) and not list(cache_dir().glob("*.so"))


def test_a_cancel_kills_the_other_compiles_of_the_block(tmp_path, monkeypatch):
    """Two compiles run side by side; a cancel while waiting for the first also stops the
    second, which nothing would wait for any more."""
    from ghmpc.ocp import codegen

    fake = tmp_path / "slow-cc"
    fake.write_text(f"#!/bin/sh\necho $$ >> {tmp_path / 'cc.pids'}\nexec sleep 300\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path / "cache"))
    pids = tmp_path / "cc.pids"

    def check() -> None:
        if pids.exists() and len(pids.read_text().split()) == 2:
            raise KeyboardInterrupt  # any exception, even one that is not an Exception

    x = ca.SX.sym("x")
    with pytest.raises(KeyboardInterrupt), codegen.cancel_check(check):
        first = codegen.start_compile([ca.Function("ghmpc_test_d", [x], [x])], "probe_d")
        codegen.start_compile([ca.Function("ghmpc_test_e", [x], [2 * x])], "probe_e")
        first.result()
    for pid in map(int, pids.read_text().split()):
        while not _gone(pid):
            time.sleep(0.05)


def test_no_compiler_falls_back_to_interpreted(monkeypatch):
    monkeypatch.setattr("ghmpc.ocp.codegen.find_compiler", lambda: None)
    x = ca.SX.sym("x")
    f = ca.Function("ghmpc_test_id", [x], [2 * x])
    out, note = compile_functions([f], "nocc")
    assert out[0] is f and "no C compiler" in note


def test_iteration_cap_applies_only_feasible_iterates(model, weather):
    D = weather.matrix()
    x0 = initial_state(model, weather, np.zeros(4), DT)
    mpc = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=6, dt=DT))
    mpc.reset(x0, np.zeros(4))
    fc = Forecast(D[:7], np.full(7, 0.06), np.full(7, 200.0))
    dec = mpc.decide(0, x0, fc)
    assert dec.converged
    # decide(): a solve reported at the cap on a feasible iterate is applied as it is, with no
    # cold retry; the same report on an infeasible iterate is retried and falls back
    for feasible in (True, False):
        capped = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=6, dt=DT))
        capped.reset(x0, np.zeros(4))
        capped.set_state(mpc.get_state())
        real = capped.ladder._solve

        def at_cap(args, solver=None, real=real, feasible=feasible, mpc=capped):
            out = real(args, solver)
            if not feasible:  # no iterate of the solve met the constraints: forget them
                mpc.ladder._watches[id(solver or mpc.solver)].arm(args["lbx"], args["ubx"],
                                                                  args["lbg"], args["ubg"])
            return Outcome(out.sol, "Maximum_Iterations_Exceeded", out.iterations, False)

        capped.ladder._solve = at_cap
        d2 = capped.decide(1, x0, Forecast(D[1:8], np.full(7, 0.06), np.full(7, 200.0)))
        assert not d2.converged
        if feasible:
            assert "feasible iterate applied" in d2.status and not d2.fallback
            assert capped.counters.suboptimal == 1 and capped.counters.retries == 0
        else:
            assert d2.fallback and "cold retry" in d2.status
            assert capped.counters.suboptimal == 0 and capped.counters.retries == 1


def test_damaged_cached_library_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("ghmpc_test_dot", [x], [ca.sum1(x)])
    real = ca.external
    calls = []

    def flaky(name, path):  # the cached library fails to load once (as a truncated file does)
        calls.append(path)
        if len(calls) == 1:
            raise RuntimeError("cannot open shared object")
        return real(name, path)

    from ghmpc.ocp import codegen

    monkeypatch.setattr(codegen.ca, "external", flaky)
    out, note = compile_functions([f], "damaged_probe")
    if "no C compiler" in note:
        pytest.skip(f"no C compiler here: {note}")
    assert note.startswith("compiled") and len(calls) == 2
    assert float(out[0]([2.0, 5.0])) == 7.0


def test_compiler_error_falls_back_with_the_reason(tmp_path, monkeypatch):
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr("ghmpc.ocp.codegen.find_compiler", lambda: "false")  # exits 1
    x = ca.SX.sym("x")
    f = ca.Function("ghmpc_test_neg", [x], [-x])
    out, note = compile_functions([f], "broken_cc")
    assert out[0] is f and note.startswith("interpreted (compiling failed")
    assert not list(tmp_path.rglob("*.so"))


def test_fatrop_solves_the_same_problem_and_says_so(model):
    """At the default 120-s step (at 300 s fatrop stops at its iteration cap on the corrected
    model's first step, where IPOPT converges: fatrop is the optional solver)."""
    dt = 120.0
    weather = prepare_weather(model, DEFAULT_START, 10, dt)
    D = weather.matrix()
    x0 = initial_state(model, weather, np.zeros(4), dt)
    fc = Forecast(D[:5], np.full(5, 0.06), np.full(5, 200.0))
    obj = {}
    for solver in ("ipopt", "fatrop"):
        mpc = EconomicMPC(model, MPCSettings(horizon=4, dt=dt, solver=solver))
        mpc.reset(x0, np.zeros(4))
        dec = mpc.decide(0, x0, fc)
        assert dec.converged, dec.status
        assert not dec.status.isdigit()  # a readable status, not fatrop's bare code
        obj[solver] = dec.info["objective"]
    assert obj["fatrop"] == pytest.approx(obj["ipopt"], rel=1e-3, abs=1e-4)


def test_jit_without_a_compiler_keeps_the_faster_expanded_derivatives(model, monkeypatch):
    monkeypatch.setattr("ghmpc.ocp.codegen.find_compiler", lambda: None)
    mpc = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=3, dt=DT, jit=True))
    assert mpc.derivatives.startswith("expanded SX") and "no C compiler" in mpc.derivatives
    forced = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=3, dt=DT, jit=True, derivatives="stagewise"))
    assert forced.derivatives.startswith("stage-wise, interpreted")


def test_sqpmethod_with_jit_builds_on_the_expanded_derivatives(model, monkeypatch):
    """CasADi's sqpmethod takes no derivative Functions as options: with ``jit`` it keeps
    the expanded SX derivatives instead of failing to build (``ghmpc run --solver sqp``)."""
    monkeypatch.setattr("ghmpc.ocp.codegen.find_compiler", lambda: "cc")
    mpc = EconomicMPC(model, MPCSettings(solver="sqp", horizon=3, dt=DT, jit=True))
    assert mpc.derivatives == "expanded SX, interpreted"
    assert mpc.solver.class_name() == "Sqpmethod"


def test_compiled_by_default_where_a_compiler_is_found(model, monkeypatch):
    """jit=None: collocation is compiled when a compiler exists, RK4 shooting (minutes to
    compile) only on request; GHMPC_JIT=0 turns the default off and says so."""
    monkeypatch.delenv("GHMPC_JIT", raising=False)
    monkeypatch.setattr("ghmpc.ocp.codegen.find_compiler", lambda: "cc")
    assert MPCSettings().compiled
    assert not MPCSettings(transcription="multiple_shooting").compiled
    assert MPCSettings(transcription="multiple_shooting", jit=True).compiled
    monkeypatch.setattr("ghmpc.ocp.codegen.find_compiler", lambda: None)
    assert not MPCSettings().compiled
    monkeypatch.setenv("GHMPC_JIT", "0")
    mpc = EconomicMPC(model, MPCSettings(solver="ipopt", horizon=3, dt=DT))
    assert mpc.derivatives.startswith("expanded SX") and "not compiled" in mpc.derivatives
    fast = EconomicMPC(model, MPCSettings(horizon=3, dt=DT))
    assert fast.derivatives.startswith("stage-wise SQP + HPIPM, interpreted")
    # the report names the BLASFEO this process mapped under HPIPM
    from ghmpc.ocp import blasfeo
    assert fast.derivatives.endswith(f"; HPIPM's BLASFEO: {blasfeo.status()}")
    assert blasfeo.status() != "not loaded"
    assert "not compiled" in fast.derivatives
    monkeypatch.setenv("GHMPC_JIT", "maybe")
    with pytest.raises(ParameterError, match="GHMPC_JIT"):
        MPCSettings().compiled  # noqa: B018


def test_default_controller_compiles_and_solves(model, weather, monkeypatch):
    """The default (jit=None, a compiler on this machine): the fast path, compiled; its first
    step is IPOPT's (the SQP from the cold guess stops short of the tolerance on this one), the
    next the structured SQP's own."""
    monkeypatch.delenv("GHMPC_JIT", raising=False)
    mpc = EconomicMPC(model, MPCSettings(horizon=5, dt=DT))
    assert mpc.derivatives.startswith("stage-wise SQP + HPIPM, compiled")
    D = weather.matrix()
    x0 = initial_state(model, weather, np.zeros(4), DT)
    mpc.reset(x0, np.zeros(4))
    dec = mpc.decide(0, x0, Forecast(D[:6], np.full(6, 0.1), np.full(6, 200.0)))
    assert dec.converged and dec.status.endswith("(IPOPT start)")
    assert "IPOPT start and fallback: stage-wise, compiled" in mpc.derivatives
    dec = mpc.decide(1, x0, Forecast(D[1:7], np.full(6, 0.1), np.full(6, 200.0)))
    assert dec.converged and dec.status == "Solve_Succeeded", dec.status
    assert mpc.counters.ipopt_fallbacks == 0


def test_on_compile_tells_an_uncached_compile_only(tmp_path, monkeypatch):
    from ghmpc.ocp import codegen

    if codegen.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x")
    f = ca.Function("on_compile_probe", [x], [ca.sin(x) * x])
    started = []
    with codegen.on_compile(lambda: started.append(1)):
        funcs, note = codegen.compile_functions([f], "on_compile_probe")
        assert note.startswith("compiled") and len(started) == 1
        codegen.compile_functions([f], "on_compile_probe")  # cached: nothing starts
    assert len(started) == 1
    codegen.compile_functions([f], "on_compile_probe_2")  # outside the block: not told
    assert len(started) == 1
    assert float(funcs[0](0.5)) == pytest.approx(np.sin(0.5) * 0.5)
