"""Gymnasium environment benchmark (issue 15 target: one episode of 1 day at 120 s with
random actions in <= 2 s). Writes benchmarks/results/env.json.

Run: .venv/bin/python benchmarks/bench_env.py
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from machine import machine_info  # benchmarks/ is the script's folder

import ghmpc.env  # noqa: F401  (registers ghmpc/Greenhouse-v0)
from ghmpc.scenario import RunSettings

OUT = Path(__file__).parent / "results" / "env.json"


def episode(env: gym.Env, seed: int) -> tuple[float, int, float]:  # type: ignore[type-arg]
    t0 = time.perf_counter()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    steps, total, done = 0, 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(env.action_space.sample())
        steps, total, done = steps + 1, total + float(r), term or trunc
    return time.perf_counter() - t0, steps, total


def main() -> None:
    results: dict[str, object] = {}
    for kind in ("perfect", "noisy"):
        s = RunSettings(days=1.0, dt=120.0, offline=True, forecast=kind)
        t0 = time.perf_counter()
        env = gym.make("ghmpc/Greenhouse-v0", scenario=s)
        build = time.perf_counter() - t0
        runs = [episode(env, seed) for seed in range(3)]
        walls = [w for w, _, _ in runs]
        results[kind] = {
            "build_s": build, "episode_s_median": statistics.median(walls),
            "episode_s_max": max(walls), "steps": runs[0][1],
            "ms_per_step": 1e3 * statistics.median(walls) / runs[0][1],
            "random_policy_return_eur": [r for _, _, r in runs],
        }
        print(kind, json.dumps(results[kind]))
    t0 = time.perf_counter()
    envs = gym.make_vec("ghmpc/Greenhouse-v0", num_envs=2, vectorization_mode="async",
                        scenario=RunSettings(days=1.0, offline=True))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    envs.reset(seed=0)
    for _ in range(720):
        envs.step(np.random.default_rng(0).uniform(0, 100, (2, 4)))
    vec = time.perf_counter() - t0
    envs.close()
    results["async_2_plants"] = {"build_s": build, "episode_s": vec, "steps": 720}
    print("async", json.dumps(results["async_2_plants"]))
    results["machine"] = {**machine_info(), "processor": platform.processor(),
                          "note": "2 cores shared with other work when measured"}
    results["target"] = "one 1-day episode at 120 s with random actions <= 2 s (issue 15)"
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(results, indent=2))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
