"""``ghmpc/Greenhouse-v0`` (issue 15): the same plant and ledger as ``ghmpc run``."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import ghmpc.env  # noqa: E402,F401  (registers the environment)
from ghmpc.control.kpi import compute_kpis  # noqa: E402
from ghmpc.env import ACTION_NAMES, ENV_ID, STAGE_NAMES, GreenhouseEnv  # noqa: E402
from ghmpc.errors import ParameterError, SolverError  # noqa: E402
from ghmpc.model.climate import STATES  # noqa: E402
from ghmpc.model.model import IX  # noqa: E402
from ghmpc.scenario.run import run_scenario  # noqa: E402
from ghmpc.scenario.settings import RunSettings  # noqa: E402
from ghmpc.sim.simulator import frame_states, trajectory_frame  # noqa: E402

SHORT = RunSettings(controller="rule", days=0.1, offline=True, economics="paper")  # the reference


@pytest.fixture(scope="module")
def rule_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rule")
    return run_scenario(SHORT, out), out


def test_passes_the_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    env = GreenhouseEnv(RunSettings(days=0.02, offline=True, forecast="noisy"))
    with warnings.catch_warnings():
        # advice, not failures: unbounded physical observations, actions in % not [-1, 1]
        warnings.filterwarnings("ignore", message=".*(infinity|symmetric and normalized).*")
        check_env(env, skip_render_check=True)


def test_replaying_a_run_gives_its_trajectory_and_its_net(rule_run):
    run, out = rule_run
    frame = run.result.frame
    n = SHORT.n_steps
    inputs = frame[["u_fan", "u_heater", "u_humidifier", "u_co2"]].to_numpy(float)[:n]
    assert inputs[:, :2].max() > 0  # the rule does act
    env = gym.make(ENV_ID, scenario=out / "scenario.json")  # the run's own scenario file
    obs, _ = env.reset()
    states, total = [obs[:11]], 0.0
    truncated = terminated = False
    for u in inputs:
        obs, r, terminated, truncated, info = env.step(u)
        states.append(obs[:11])
        total += r
    assert truncated and not terminated
    assert np.allclose(np.array(states), frame_states(frame), rtol=1e-12, atol=0)
    # the run charges the rule's decision time as solver energy; the environment has no solver
    eur = run.kpis["eur"]
    solver = eur["energy_solver"] + eur["co2_solver"]
    assert solver < 0
    assert total == pytest.approx(run.kpis["net"] - solver, rel=1e-9, abs=1e-9)
    assert set(info["terms"]) == {"crop", "energy", "emissions", "limit_cost"}


MARKET = RunSettings(economics="market", days=0.05, dt=300, offline=True)


@pytest.fixture(scope="module")
def market_env():
    return GreenhouseEnv(MARKET, forecast_steps=10, forecast_stride=5)


@pytest.mark.parametrize("economics", ["paper", "market"])
def test_an_episode_adds_up_to_the_kpi_net_of_its_trajectory(economics):
    # the market preset prices the boiler at the gas_price signal: the reward must see it
    s = RunSettings(economics=economics, days=0.05, dt=300, offline=True)
    env = GreenhouseEnv(s)
    u = np.array([10.0, 40.0, 5.0, 30.0])
    env.reset()
    states, total, done = [env.x.copy()], 0.0, False
    while not done:
        _, r, terminated, truncated, _ = env.step(u)
        states.append(env.x.copy())
        total += r
        done = terminated or truncated
    assert truncated and not terminated
    n = s.n_steps
    frame = trajectory_frame(env.model, env.series.times[: n + 1], np.array(states),
                             np.tile(u, (n, 1)))
    kpis = compute_kpis(env.model, frame, s.dt, env.series.price[:n],
                        env.series.carbon_intensity[:n], s.economics, s.limits,
                        signals={k: v[:n] for k, v in env.series.signals.items()},
                        seed_dry_weight=env.model.x0(s.seed_weight)[list(IX.crop)])
    assert total == pytest.approx(kpis["net"], rel=1e-9, abs=1e-9)
    heat = "energy_boiler" if economics == "market" else "energy_heater"
    assert kpis["eur"][heat] < -0.1  # the heat is priced, at its carrier's signal
    assert set(env.series.signals) == ({"gas_price"} if economics == "market" else set())


def test_the_action_space_follows_the_installed_actuators(market_env):
    paper = GreenhouseEnv(SHORT)
    assert paper.action_names == ACTION_NAMES == ("u_fan", "u_heater", "u_humidifier", "u_co2")
    assert market_env.action_names == ("u_fan", "u_boiler", "u_humidifier", "u_pure_co2")
    assert market_env.action_space.shape == (4,)
    with pytest.raises(ParameterError, match="u_boiler"):
        market_env.reset()
        market_env.step([1.0, 2.0])


def test_a_market_observation_carries_the_gas_price(market_env):
    env = market_env
    obs, _ = env.reset()
    assert env.signal_names == ("price", "carbon_intensity", "gas_price")
    assert env.stage_names == (*STAGE_NAMES, "gas_price")
    names = env.observation_names
    assert len(names) == obs.shape[0] == env.observation_space.shape[0] == 11 + 10 * 3
    assert names[11 + 7: 11 + 10] == ("price", "carbon_intensity", "gas_price")
    assert names[-3:] == ("price[+10]", "carbon_intensity[+10]", "gas_price[+10]")
    gas = env.series.signals["gas_price"]
    for k in (0, 5, 10):
        suffix = "" if k == 0 else f"[+{k}]"
        assert obs[names.index("gas_price" + suffix)] == gas[k]
        assert obs[names.index("price" + suffix)] == env.series.price[k]
        assert obs[names.index("carbon_intensity" + suffix)] == env.series.carbon_intensity[k]
    obs, *_ = env.step(np.zeros(4))  # the window moves with the step
    assert obs[names.index("gas_price[+5]")] == gas[6]
    assert obs[names.index("price[+5]")] == env.series.price[6]


def test_the_paper_observation_is_the_disturbances_price_and_intensity():
    env = GreenhouseEnv(SHORT, forecast_steps=10, forecast_stride=5)
    obs, _ = env.reset()
    assert env.stage_names == STAGE_NAMES
    assert env.observation_names == (
        *STATES, *STAGE_NAMES, *(f"{name}[+{j}]" for j in (5, 10) for name in STAGE_NAMES))
    sr = env.series
    stages = [np.r_[sr.disturbances[k], sr.price[k], sr.carbon_intensity[k]] for k in (0, 5, 10)]
    assert np.array_equal(obs, np.concatenate([env.inputs.x0, *stages]))


def test_observation_layout_is_named():
    env = GreenhouseEnv(SHORT, forecast_steps=10, forecast_stride=5)
    obs, _ = env.reset()
    names = env.observation_names
    assert len(names) == obs.shape[0] == env.observation_space.shape[0] == 11 + 9 * 3
    assert names[:2] == ("t_cover", "t_air") and names[11] == "t_out"
    assert names[-1] == "carbon_intensity[+10]"
    i = names.index("t_out[+5]")
    assert obs[i] == env.series.disturbances[5, 0]  # perfect forecast: the actual weather
    assert obs[names.index("price")] == env.series.price[0]
    with pytest.raises(ParameterError, match="forecast_steps"):
        GreenhouseEnv(SHORT, forecast_steps=31)


def test_seeds_make_the_noisy_forecast_reproducible():
    s = RunSettings(controller="rule", days=0.05, offline=True, forecast="noisy")
    a, b = GreenhouseEnv(s), GreenhouseEnv(s)
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    assert np.array_equal(oa, ob)
    oc, _ = b.reset(seed=12)
    assert not np.array_equal(oa, oc)
    # without a seed the first reset uses the scenario's forecast_seed, as `ghmpc run` does
    od, _ = GreenhouseEnv(s).reset()
    oe, _ = a.reset(seed=s.forecast_seed)
    assert np.array_equal(od, oe)


def test_a_plant_failure_terminates_with_the_reason(monkeypatch):
    env = GreenhouseEnv(SHORT)
    env.reset()

    def fail(x, u, d):
        raise SolverError("CVODES gave up")

    monkeypatch.setattr(env.sim, "step", fail)
    _, r, terminated, truncated, info = env.step(np.zeros(4))
    assert terminated and not truncated and r == 0.0
    assert "plant failed at step 0" in info["failure"] and "CVODES" in info["failure"]


def test_bad_inputs_are_named():
    env = GreenhouseEnv(SHORT)
    env.reset()
    with pytest.raises(ParameterError, match="action"):
        env.step([1.0, 2.0])
    with pytest.raises(ParameterError, match="scenario"):
        GreenhouseEnv(42)
    with pytest.raises(ParameterError, match="scenario key"):
        GreenhouseEnv({"dayz": 1})


def test_vectorised_plants_step_together(tmp_path):
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps({"days": 0.02, "offline": True}))
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", scenario=str(path))
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, envs.single_observation_space.shape[0])
    obs, rewards, term, trunc, _ = envs.step(np.array([[0, 0, 0, 0], [0, 100, 0, 0]], float))
    assert rewards[1] < rewards[0]  # full heating costs money within one step
    assert obs[1, 1] > obs[0, 1]  # and warms the air
    envs.close()
