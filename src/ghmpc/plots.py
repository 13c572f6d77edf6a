"""Static figures (matplotlib, no display needed) of trajectories."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def plot_trajectory(frame: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Four panels: temperatures, humidity and CO2, biomass, inputs. Returns the PNG path."""
    t = pd.to_datetime(frame["time"])
    fig, ax = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    for c, lab in (("t_air", "air"), ("t_cover", "cover"), ("t_veg", "canopy"),
                   ("t_medium", "mat"), ("t_floor", "floor")):
        ax[0].plot(t, frame[c], label=lab, lw=1.2 if c == "t_air" else 0.8)
    if "d_t_out" in frame:
        ax[0].plot(t, frame["d_t_out"], "k--", lw=0.8, label="outside")
    ax[0].set_ylabel("temperature [°C]")
    ax[0].legend(ncol=6, fontsize=8)
    ax[1].plot(t, frame["rh"], color="tab:blue")
    ax[1].set_ylabel("RH [%]", color="tab:blue")
    a2 = ax[1].twinx()
    a2.plot(t, frame["co2_ppm"], color="tab:green")
    a2.set_ylabel("CO2 [ppm]", color="tab:green")
    ax[2].plot(t, frame["x_sdw"], label="structural (SDW)")
    ax[2].plot(t, frame["x_nsdw"], label="non-structural (NSDW)")
    ax[2].set_ylabel("dry weight [g/m²]")
    ax[2].legend(fontsize=8)
    for c, lab in (("u_fan", "fan"), ("u_heater", "heater"), ("u_humidifier", "humidifier"),
                   ("u_co2", "CO2")):
        ax[3].step(t, frame[c], where="post", label=lab, lw=0.9)
    ax[3].set_ylabel("input [%]")
    ax[3].set_ylim(-5, 105)
    ax[3].legend(ncol=4, fontsize=8)
    ax[3].set_xlabel("time (UTC)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p
