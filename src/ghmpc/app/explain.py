"""Why the controller did what it did: soft limits per step and their marginal cost.

The economic MPC keeps its soft limits (CO2 max, air temperature band, RH max) with slack
variables priced in its objective (:mod:`ghmpc.control.nempc`): per interval of ``dt`` it pays
``dt/3600 · (w_lin · s + w_quad · s²)`` EUR for a violation ``s`` measured in units of 100 ppm,
1 K, 1 K and 10 %RH. The Lagrange multiplier of a limit at the optimum is the marginal value of
relaxing it; for a violated limit it equals the slack's marginal penalty
``w_lin + 2 · w_quad · s`` EUR per unit per hour, and for a limit that is just met it lies
between 0 and ``w_lin``. The NMPC also records the solver's own multipliers of the first
interval (``lam_*`` per limit, ``shadow_t_air`` in EUR/K and ``shadow_co2`` in EUR/kg for the
dynamics; see :meth:`ghmpc.control.nempc.EconomicMPC._shadow_prices`), which the app shows
next to these figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ghmpc.control.base import Limits

#: Violation units of the MPC's slacks, per limit: (label, trajectory column, unit size, unit).
LIMITS: tuple[tuple[str, str, float, str], ...] = (
    ("CO2 above max", "co2_ppm", 100.0, "100 ppm"),
    ("air below min", "t_air", 1.0, "K"),
    ("air above max", "t_air", 1.0, "K"),
    ("RH above max", "rh", 10.0, "10 %RH"),
)
#: A limit within this many of its units counts as "at the limit" (binding, not violated).
AT_LIMIT_TOL = 0.02


@dataclass(frozen=True)
class SlackWeights:
    """Linear and quadratic slack penalties of the MPC. [EUR per unit per hour]"""

    linear: float = 1.0
    quadratic: float = 1.0

    @classmethod
    def of_mpc(cls) -> SlackWeights:
        """The weights the economic MPC uses by default."""
        from ghmpc.control.nempc import MPCSettings

        lin, quad = MPCSettings().slack_weights
        return cls(float(lin), float(quad))


def _excess(frame: pd.DataFrame, limits: Limits) -> dict[str, np.ndarray]:
    """Signed distance beyond each limit, in slack units (positive = violated), per row."""
    co2 = frame["co2_ppm"].to_numpy(float)
    t = frame["t_air"].to_numpy(float)
    rh = frame["rh"].to_numpy(float)
    return {
        "CO2 above max": (co2 - limits.co2_max) / 100.0,
        "air below min": limits.t_air_min - t,
        "air above max": t - limits.t_air_max,
        "RH above max": (rh - limits.rh_max) / 10.0,
    }


def multiplier_columns(frame: pd.DataFrame) -> list[str]:
    """Columns holding solver multipliers (``lam_*``, ``shadow_*``), when the controller records
    them (the NMPC does)."""
    return [c for c in frame.columns if str(c).startswith(("lam_", "shadow_"))]


def soft_limit_steps(frame: pd.DataFrame, limits: Limits,
                     weights: SlackWeights | None = None) -> pd.DataFrame:
    """Per step and limit: the value, the excess in slack units, whether the limit is
    ``violated``, ``at limit`` or ``inactive``, and the marginal cost of one more unit of
    violation [EUR per unit per hour] (a range ``0..w_lin`` when just at the limit).

    The state at the end of each interval stands for that interval (as in the KPIs).
    """
    w = SlackWeights.of_mpc() if weights is None else weights
    ex = _excess(frame, limits)
    times = frame["time"].iloc[1:].reset_index(drop=True)
    cols: dict[str, object] = {"time": times}
    for label, column, _size, unit in LIMITS:
        e = ex[label][1:]
        state = np.where(e > AT_LIMIT_TOL, "violated",
                         np.where(e >= -AT_LIMIT_TOL, "at limit", "inactive"))
        marginal = np.where(e > AT_LIMIT_TOL, w.linear + 2 * w.quadratic * np.clip(e, 0, None),
                            np.where(e >= -AT_LIMIT_TOL, w.linear, 0.0))
        cols[f"{label}: {column}"] = frame[column].to_numpy(float)[1:]
        cols[f"{label}: excess [{unit}]"] = e
        cols[f"{label}: state"] = state
        cols[f"{label}: marginal cost [EUR/{unit}/h]"] = marginal
    return pd.DataFrame(cols)


def soft_limit_summary(frame: pd.DataFrame, limits: Limits, dt: float,
                       weights: SlackWeights | None = None) -> pd.DataFrame:
    """Per limit: hours violated and at the limit, the largest excess, and the slack penalty
    the MPC's objective would charge for the whole trajectory [EUR]."""
    w = SlackWeights.of_mpc() if weights is None else weights
    ex = _excess(frame, limits)
    h = dt / 3600.0
    rows = []
    for label, _column, _size, unit in LIMITS:
        e = ex[label][1:]
        s = np.clip(e, 0, None)
        rows.append({
            "limit": label,
            "unit": unit,
            "hours violated": float(np.count_nonzero(e > AT_LIMIT_TOL) * h),
            "hours at limit": float(np.count_nonzero(np.abs(e) <= AT_LIMIT_TOL) * h),
            "largest excess [unit]": float(np.nanmax(e)) if e.size else float("nan"),
            "slack penalty [EUR]": float(h * (w.linear * s.sum() + w.quadratic * (s**2).sum())),
        })
    return pd.DataFrame(rows)


def explanation_text(weights: SlackWeights | None = None, multipliers: bool = False) -> str:
    """What the explanation view shows, in plain words."""
    w = SlackWeights.of_mpc() if weights is None else weights
    if multipliers:
        return "Shown: the solver's own Lagrange multipliers of the soft limits, per step."
    return (
        "**What is shown.** The controller does not hand its Lagrange multipliers to the "
        "closed loop, so they are *not* shown. Instead, for every step and soft limit, the "
        "table says whether the limit was violated, just met (within "
        f"{AT_LIMIT_TOL:g} of a unit) or inactive, and the marginal cost of one more unit of "
        "violation in the MPC's objective. The MPC prices a violation s (units: 100 ppm CO2, "
        f"1 K, 10 %RH) at {w.linear:g}·s + {w.quadratic:g}·s² EUR per hour, so its marginal "
        f"cost is {w.linear:g} + {2 * w.quadratic:g}·s EUR per unit per hour. At the optimum "
        "that is what the multiplier of a violated limit equals; for a limit that is just met "
        f"the multiplier lies between 0 and {w.linear:g}. For the rule-based and no-control "
        "runs these are the prices the MPC *would* have charged."
    )
