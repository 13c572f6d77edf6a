"""The one way a scenario is run: :func:`run_scenario` builds the model, the disturbance /
price / carbon frame and the controller from a :class:`~ghmpc.scenario.spec.Scenario`, runs the
closed loop, computes the KPIs and writes the run's files. ``ghmpc run``, ``simulate``,
``league``, the app, the table, the ablation and the sweeps all call it (docs/architecture.md).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ghmpc.control.closed_loop import run_closed_loop
from ghmpc.control.forecast import forecast_error
from ghmpc.control.kpi import compute_kpis
from ghmpc.model.model import IX
from ghmpc.ocp.codegen import on_compile
from ghmpc.scenario.build import PhaseFn, make_controller, prepare_scenario
from ghmpc.scenario.outputs import write_outputs
from ghmpc.scenario.result import ScenarioRun
from ghmpc.scenario.spec import Scenario, run_key


def run_scenario(
    s: Scenario,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    progress: Any = None,
    chunk_steps: int = 360,
    on_row: Any = None,
    plot: bool = True,
    phase: PhaseFn | None = None,
) -> ScenarioRun:
    """Run one scenario; with ``out`` write trajectory.parquet, kpis.json, scenario.json,
    report.md and, with ``plot``, the PNG (:func:`~ghmpc.scenario.outputs.write_outputs`).

    ``progress(done, total)`` and ``on_row(row)`` are called after each step
    (:func:`~ghmpc.control.closed_loop.run_closed_loop`); SIGINT/SIGTERM stop the run with
    :class:`ghmpc.interrupt.RunInterrupted` after its checkpoint is written; ``resume``
    continues from the checkpoint in ``out``.

    ``phase(name)`` is called as each phase of :data:`~ghmpc.scenario.build.RUN_PHASES`
    starts (``compile`` only when the controller's C library is not cached, ``write`` only
    with ``out``), so a front end can say what a run is doing before its first step."""
    say = phase or (lambda _name: None)
    inputs = prepare_scenario(s, phase=say)
    model, weather, series, x0 = inputs.model, inputs.weather, inputs.series, inputs.x0
    n = s.n_steps
    t0 = time.perf_counter()
    say("build")
    with on_compile(lambda: say("compile")):
        controller = make_controller(s, model)
    build_s = time.perf_counter() - t0
    say("run")
    result = run_closed_loop(model, controller, series, series, n, x0, s.dt, u0=np.zeros(model.n_u),
                             out_dir=out, resume=resume, chunk_steps=chunk_steps,
                             run_key=run_key(s), earlier_keys=(run_key(s, resolved=False),),
                             progress=progress, on_row=on_row,
                             forecaster=inputs.forecaster)
    frame = result.frame
    kind = s.control.controller
    # every controller's decisions are charged by one rule, the rule's law as the MPC's solves
    cpu = frame["cpu_time_s"].to_numpy(float)[:n] if "cpu_time_s" in frame else None
    kpis = compute_kpis(model, frame, s.dt, series.price[:n], series.carbon_intensity[:n],
                        s.economics, s.limits, solver_cpu_s=cpu,
                        signals={k: v[:n] for k, v in series.signals.items()},
                        seed_dry_weight=model.x0(s.plant.seed_weight)[list(IX.crop)])
    kpis["meta"] = {**kpis.get("meta", {}), "controller": kind,
                    "build_s": build_s, "wall_s": result.wall_s, "resumed_from": result.resumed_from,
                    "model_variant": model.variant.name, "wind_floor": s.wind_floor,
                    "calm_grid_points": inputs.calm_grid_points,
                    # which derivative path the MPC ran (compiled or interpreted, and why)
                    "mpc_derivatives": getattr(controller, "derivatives", None)}
    # the forecast the controller saw, against the weather the plant lived (docs/forecasts.md)
    seen = int(getattr(controller, "horizon", 0))
    describe = getattr(controller, "describe_horizon", None)
    if describe is not None:  # the MPC's grid: N x dt, and a day-ahead horizon's coarse part
        kpis["meta"]["mpc_horizon"] = describe()
    kpis["forecast"] = {**inputs.forecaster.describe(), "horizon_steps": seen,
                        **forecast_error(inputs.forecaster, n, seen).to_dict()}
    run = ScenarioRun(s, model, weather, result, kpis, inputs.sources, build_s)
    if out is not None:
        say("write")
        write_outputs(run, Path(out), plot=plot)
    return run


__all__ = ["run_scenario"]
