"""A greenhouse model, an economic MPC and a one-day closed loop, step by step.

Run: .venv/bin/python examples/closed_loop.py    (offline, about a minute)

The same run as ``ghmpc run --controller nempc --days 1 --offline``, written out piece by
piece: the scenario gives the model and the weather, price and carbon-intensity series; the
MPC plans over N intervals of DT seconds; the closed loop applies each plan's first move to
the plant (CVODES on the same model) and the ledger prices the result (docs/control.md).
"""

from __future__ import annotations

import numpy as np

from ghmpc.control.closed_loop import run_closed_loop
from ghmpc.control.kpi import compute_kpis
from ghmpc.control.nmpc.controller import EconomicMPC
from ghmpc.control.nmpc.settings import MPCSettings
from ghmpc.control.report import kpi_table, to_markdown
from ghmpc.model import IX
from ghmpc.scenario import Scenario, prepare_scenario

DAYS = 1.0  # length of the closed loop [d]
DT = 120.0  # control interval [s]
N = 30  # MPC horizon [intervals]: 30 x 120 s = 1 h


def main(days: float = DAYS, dt: float = DT, horizon: int = N) -> dict:
    # 1. The scenario: the default 25 x 10 m gable house on the shipped default weather, offline,
    #    with the default (market) economics: a gas boiler, bought CO2, wholesale lettuce.
    s = Scenario.of(days=days, dt=dt, horizon=horizon, offline=True)
    inputs = prepare_scenario(s)  # model, weather, price, carbon intensity, initial state
    model, series = inputs.model, inputs.series

    # 2. The economic MPC: maximise the crop's value minus energy, CO2 and limit costs over
    #    the horizon (the fast structured SQP with an IPOPT start by default).
    settings = MPCSettings(horizon=horizon, dt=dt,
                           objective="increment" if model.variant.increment_objective
                           else "faithful")
    mpc = EconomicMPC(model, settings, economics=s.economics, limits=s.limits)

    # 3. The closed loop: the plant sees the actual weather, the MPC its forecast (here the
    #    same series: a perfect forecast).
    n = s.n_steps
    result = run_closed_loop(model, mpc, series, series, n, inputs.x0, dt,
                             forecaster=inputs.forecaster)

    # 4. The KPIs, from the same ledger the MPC's objective is written with.
    frame = result.frame
    kpis = compute_kpis(model, frame, dt, series.price[:n], series.carbon_intensity[:n],
                        s.economics, s.limits,
                        solver_cpu_s=frame["cpu_time_s"].to_numpy(float)[:n],
                        signals={name: v[:n] for name, v in series.signals.items()},  # gas
                        seed_dry_weight=model.x0(s.plant.seed_weight)[list(IX.crop)])
    converged = np.mean(frame["converged"].to_numpy(bool)[:n])
    print(f"{n} steps of {dt:g} s, horizon {horizon}: {result.wall_s:.1f} s, "
          f"{converged:.1%} of the solves converged")
    print(to_markdown(kpi_table(kpis, specs=model.actuators.specs), floatfmt=",.2f"))
    return kpis


if __name__ == "__main__":
    main()
