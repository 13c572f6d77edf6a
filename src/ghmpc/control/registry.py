"""The controllers a scenario can run, in one registry: each one's name, label, factory,
settings class, whether it solves an optimisation problem and its prior step time.

The scenario (its ``controller`` setting and :func:`~ghmpc.scenario.build.make_controller`),
the command line (the choices of ``--controller`` and ``ghmpc league --controllers``), the app
(its controller choice and labels), the app's run pool (its ETA before a run has finished) and
the reports (their labels) read this registry only. Adding a controller is a module with its
class and one :func:`register` call::

    register(ControllerInfo("hold", "hold the last input", make_hold, prior_step_s=0.002))

A factory takes the scenario and its model and returns the controller
(:class:`~ghmpc.control.base.Controller`); the scenario is passed as it is, so that a factory
reads the settings it needs (``scenario.control.horizon``, ``scenario.dt``,
``scenario.economics``) without this layer importing the scenario's.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from ghmpc.control.base import Controller
from ghmpc.control.nmpc.settings import DAY_AHEAD_HOURS, MPCSettings
from ghmpc.control.rule import RuleSettings
from ghmpc.errors import ParameterError
from ghmpc.setting import build_settings

#: ``factory(scenario, model) -> controller``.
Factory = Callable[[Any, Any], Controller]


@dataclass(frozen=True)
class ControllerInfo:
    """What the front ends and the scenario know about one controller.

    Attributes
    ----------
    name
        Its name in ``scenario.json``, on the command line and in the app.
    label
        Its description in help texts, the app and reports ("economic MPC").
    factory
        ``factory(scenario, model) -> controller``.
    settings
        The class of its own settings (None: it has none).
    has_solver
        Whether it solves an optimisation problem each step: a horizon, solver statistics,
        the objective's switches and the solver's CPU energy in the KPIs.
    prior_step_s
        Expected wall time per closed-loop step before any run has been timed, for the app's
        ETAs (the pool learns the real one from finished runs). [s]
    compiled
        ``compiled(scenario) -> bool``: whether the controller runs compiled derivatives for
        that scenario (the ``jit`` a run's checkpoint key records); None: it compiles nothing.
    variants
        League columns beyond the plain one: suffix -> flat settings of that column
        (``{"money": {"co2_cost": False}}`` makes ``nempc-money``).
    scenario_settings
        Fields of its settings class that the scenario sets itself (the horizon, the sampling
        time, ...): a scenario's ``controller_options`` may not name them.
    """

    name: str
    label: str
    factory: Factory
    settings: type | None = None
    has_solver: bool = False
    prior_step_s: float = 0.01
    compiled: Callable[[Any], bool] | None = None
    variants: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    scenario_settings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ParameterError("controller name", self.name, "letters, digits and _")
        if not self.prior_step_s > 0:
            raise ParameterError(f"prior_step_s of {self.name}", self.prior_step_s, "a time > 0 s")


_REGISTRY: dict[str, ControllerInfo] = {}


def register(info: ControllerInfo, *, replace: bool = False) -> ControllerInfo:
    """Add a controller (``replace``: over one of the same name); returns ``info``."""
    if info.name in _REGISTRY and not replace:
        raise ParameterError("controller name", info.name, "a name not registered yet")
    _REGISTRY[info.name] = info
    return info


def unregister(name: str) -> None:
    """Remove a controller (a test's own, once it is done)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """The registered controllers' names, in the order they were registered."""
    return tuple(_REGISTRY)


def controllers() -> tuple[ControllerInfo, ...]:
    """The registered controllers, in the order they were registered."""
    return tuple(_REGISTRY.values())


def labels() -> dict[str, str]:
    """Name -> label of every registered controller."""
    return {i.name: i.label for i in _REGISTRY.values()}


def get(name: str, what: str = "controller") -> ControllerInfo:
    """The controller ``name``; an unknown name is a :class:`ParameterError` (``what`` names
    the setting) listing the known ones, with the closest as a hint."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        near = difflib.get_close_matches(str(name), list(_REGISTRY), n=1)
        raise ParameterError(what, name, f"one of {list(_REGISTRY)}",
                             f"did you mean {near[0]!r}?" if near else "") from None


def has_solver(name: str) -> bool:
    """Whether the controller ``name`` solves an optimisation problem (False if unknown)."""
    info = _REGISTRY.get(name)
    return info is not None and info.has_solver


def league_names() -> dict[str, tuple[str, dict[str, Any]]]:
    """Every league column a controller offers: ``name`` and ``name-<variant>`` -> (controller,
    flat settings of that column)."""
    out: dict[str, tuple[str, dict[str, Any]]] = {}
    for info in _REGISTRY.values():
        out[info.name] = (info.name, {})
        for suffix, flat in info.variants.items():
            out[f"{info.name}-{suffix}"] = (info.name, dict(flat))
    return out


def prior_step_times() -> dict[str, float]:
    """Name -> :attr:`ControllerInfo.prior_step_s` of every registered controller. [s]"""
    return {i.name: i.prior_step_s for i in _REGISTRY.values()}


# ---------------------------------------------------------------------------- the built-ins
def _no_control(scenario: Any, model: Any) -> Controller:
    from ghmpc.control.rule import NoControl

    return NoControl()


def _rule_based(scenario: Any, model: Any) -> Controller:
    from ghmpc.control.rule import RuleBasedController

    return RuleBasedController(model, _options(scenario, RuleSettings), dt=scenario.dt)


def _mpc_settings(scenario: Any, model: Any = None) -> MPCSettings:
    c = scenario.control
    increment = model is not None and model.variant.increment_objective
    objective: Literal["increment", "faithful"] = "increment" if increment else "faithful"
    return build_settings(MPCSettings, c.controller_options, "controller_options",
                          horizon=c.horizon, horizon_hours=c.horizon_hours, dt=scenario.dt,
                          solver=c.solver,
                          transcription=c.transcription, objective=objective, jit=c.jit)


def _options(scenario: Any, cls: type) -> Any:
    """The settings ``cls`` of a scenario's ``controller_options``."""
    return build_settings(cls, scenario.control.controller_options, "controller_options")


def _economic_mpc(scenario: Any, model: Any) -> Controller:
    # the MPC's modules load numba and the structured SQP's kernels: only a run that uses
    # the MPC pays for them
    from ghmpc.control.nmpc.controller import EconomicMPC

    return EconomicMPC(model, _mpc_settings(scenario, model), economics=scenario.economics,
                       limits=scenario.limits)


def _mpc_compiled(scenario: Any) -> bool:
    return bool(_mpc_settings(scenario).compiled)


def _clairvoyant(scenario: Any, model: Any) -> Controller:
    from ghmpc.control.bound import ClairvoyantBound, guide_hours

    return ClairvoyantBound(model, economics=scenario.economics, limits=scenario.limits,
                            dt=scenario.dt, n_steps=scenario.n_steps, jit=scenario.control.jit,
                            guide_horizon=scenario.control.horizon,
                            guide_hours=guide_hours(scenario.control.horizon_hours))


def _bound_compiled(scenario: Any) -> bool:
    from ghmpc.control.bound import bound_settings

    return bool(bound_settings(scenario.dt, scenario.control.jit).compiled)


#: The controller of a scenario that names none.
DEFAULT_CONTROLLER = "nempc"
#: The controller that applies nothing: the league's zero of a controller's gain.
NO_CONTROL = "none"
#: The clairvoyant bound (:mod:`ghmpc.control.bound`): it knows the whole period, so its
#: league column runs once, on the actual weather, and scales every column's gain.
BOUND = "bound"


# prior step times measured on 2 cores (docs/app.md, docs/deploy.md)
register(ControllerInfo(NO_CONTROL, "everything off", _no_control, prior_step_s=0.002))
register(ControllerInfo("rule", "grower's rules", _rule_based, RuleSettings, prior_step_s=0.004))
register(ControllerInfo("nempc", "economic MPC", _economic_mpc, MPCSettings, has_solver=True,
                        prior_step_s=0.1, compiled=_mpc_compiled,
                        scenario_settings=("horizon", "horizon_hours", "dt", "solver",
                                           "transcription", "objective", "jit"),
                        variants={"money": {"co2_cost": False},
                                  "day": {"horizon_hours": DAY_AHEAD_HOURS}}))
# the clairvoyant bound: one whole-period solve (beyond 2 days, windows) with the plant's own
# series (docs/control.md); its "step" is its guide's closed loop (the day-ahead NMPC) and
# that solve over the steps: 0.10-0.15 s a step for 1 and 3 days of either preset and 15
# paper days, 0.39 s for 15 market days (benchmarks/results/bound.json, the guide's wall
# time and the solve's CPU on a shared host): about the longest period's, so no wait is
# promised short
register(ControllerInfo(BOUND, "clairvoyant bound (whole period, perfect knowledge)",
                        _clairvoyant, prior_step_s=0.4,
                        compiled=_bound_compiled))

__all__ = ["BOUND", "DEFAULT_CONTROLLER", "NO_CONTROL", "ControllerInfo", "Factory", "controllers", "get", "has_solver",
           "labels", "league_names", "names", "prior_step_times", "register", "unregister"]
