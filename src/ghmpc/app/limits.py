"""The host's limits on what one run may cost (docs/deploy.md, "Limits").

A run's cost is bounded twice, by the same function, with the same numbers: on the page
(:func:`ghmpc.app.layers.make_settings`, so the Run button stays off and the message names the
setting) and in the worker (:func:`ghmpc.app.pool.work`, against the limits the pool wrote into
the job's file), so a scenario that reaches a worker by another road is refused there too.

* **steps × horizon**: the closed-loop steps times the MPC's horizon (a controller without an
  optimisation counts 1 per step), the size of the work a run asks for; ``GHMPC_APP_MAX_COST``.
* **estimated wall time**: :func:`estimated_run_s`, from the controller registry's
  :attr:`~ghmpc.control.registry.ControllerInfo.prior_step_s` (the time of one step at the
  default horizon) scaled by the horizon, plus the setup; ``GHMPC_APP_MAX_RUN_MIN``.

Nothing here imports Streamlit or dask.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ghmpc.control import registry
from ghmpc.errors import ParameterError
from ghmpc.scenario.settings import RunSettings

#: Prior seconds before the first step (the pool learns it from the runs it finishes, as it
#: learns each controller's step time from its prior in the controller registry,
#: :attr:`ghmpc.control.registry.ControllerInfo.prior_step_s`); measured on 2 cores
#: (docs/app.md, docs/deploy.md).
PRIOR_SETUP_S = 8.0


class RunLimitError(ParameterError):
    """A run costs more than the host allows (the message names the setting to lower)."""


def step_cost(s: RunSettings) -> int:
    """Closed-loop steps × the horizon of each step's optimisation (1 without one)."""
    per = mpc_intervals(s) if registry.has_solver(s.controller) else 1
    return int(s.n_steps) * per


def mpc_intervals(s: RunSettings) -> int:
    """The intervals of one MPC optimisation: the horizon's steps, and a day-ahead horizon's
    coarse ones (:attr:`~ghmpc.control.nmpc.settings.MPCSettings.grid`)."""
    return int(s.horizon) if not s.horizon_hours else int(s.mpc_grid().n_intervals)


def estimated_run_s(controller: str, steps: int, horizon: int,
                    setup_s: float = PRIOR_SETUP_S) -> float:
    """Expected wall time of a run before any run was timed. [s]

    The registry's ``prior_step_s`` is a step at the default horizon; an MPC's step grows
    about linearly with its horizon (the banded KKT systems of a multiple-shooting NLP are
    solved in time linear in their length), a controller without optimisation does not."""
    per = registry.prior_step_times().get(controller, max(registry.prior_step_times().values()))
    if registry.has_solver(controller):
        per *= max(1, int(horizon)) / RunSettings().horizon
    return setup_s + per * int(steps)


def max_horizon(s: RunSettings, max_cost: int) -> int:
    """The longest horizon the host allows for ``s``'s steps (at least 1)."""
    return max(1, int(max_cost) // max(1, int(s.n_steps)))


def check_run_cost(s: RunSettings, max_cost: int, max_run_s: float) -> None:
    """Refuse a run of ``s`` that costs more than ``max_cost`` steps × horizon or is expected
    to take longer than ``max_run_s`` seconds.

    Raises
    ------
    RunLimitError
        Naming the setting, the value, what is allowed and what to lower.
    """
    cost = step_cost(s)
    if cost > max_cost:
        if registry.has_solver(s.controller) and s.horizon_hours:
            raise RunLimitError(
                "horizon_hours", s.horizon_hours, f"a shorter day-ahead horizon for a run of "
                f"{s.n_steps} steps (the host allows {max_cost:,} steps × intervals per "
                f"optimisation, GHMPC_APP_MAX_COST; this one: {cost:,})",
                "shorten the day-ahead horizon or the run, or set it to 0")
        if registry.has_solver(s.controller) and s.n_steps <= max_cost:
            raise RunLimitError(
                "horizon", s.horizon, f"at most {max_horizon(s, max_cost)} steps for a run of "
                f"{s.n_steps} steps (the host allows {max_cost:,} steps × horizon, "
                "GHMPC_APP_MAX_COST)", "shorten the horizon or the run, or raise the sampling "
                "time")
        raise RunLimitError(
            "days", s.days, f"a run of at most {max_cost:,} steps × horizon (the host's "
            f"GHMPC_APP_MAX_COST; this one is {s.n_steps} × "
            f"{cost // max(1, s.n_steps)} = {cost:,})", "shorten the run or raise the sampling "
            "time")
    expected = estimated_run_s(s.controller, s.n_steps, mpc_intervals(s))
    if expected > max_run_s:
        raise RunLimitError(
            "days", s.days, f"a run expected to take at most {max_run_s / 60:g} min (the "
            f"host's GHMPC_APP_MAX_RUN_MIN; this one: about {expected / 60:,.0f} min for "
            f"{s.n_steps} steps of {s.controller})", "shorten the run or the horizon, or raise "
            "the sampling time")


def limits_of(config: Any) -> dict[str, float]:
    """The cost limits of an :class:`~ghmpc.app.config.AppConfig`, as the pool writes them
    into a job's file for its worker."""
    return {"max_cost": int(config.max_cost), "max_run_s": float(config.max_run_min) * 60.0}


def check_job(s: RunSettings, limits: Mapping[str, Any]) -> None:
    """:func:`check_run_cost` with the limits of a job's file (:func:`limits_of`)."""
    check_run_cost(s, int(limits["max_cost"]), float(limits["max_run_s"]))


__all__ = ["PRIOR_SETUP_S", "RunLimitError", "check_job", "check_run_cost", "estimated_run_s",
           "limits_of", "max_horizon", "mpc_intervals", "step_cost"]
