"""Command-line interface: ``ghmpc simulate``, ``ghmpc run``, ``ghmpc data ...``."""

from __future__ import annotations

import json
import logging
import platform
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from ghmpc import __version__
from ghmpc.errors import GhmpcError

app = typer.Typer(
    help="ghmpc: greenhouse climate simulation and economic MPC of lettuce production.",
    no_args_is_help=True,
    add_completion=False,
)
log = logging.getLogger("ghmpc")

try:  # the data sources need the optional 'data' extra
    from ghmpc.data import cli as _data_cli

    app.add_typer(_data_cli.app, name="data", help="Fetch weather, carbon intensity and prices.")
except ImportError:  # pragma: no cover - depends on the installed extras
    pass


def _fail(exc: Exception) -> None:
    typer.secho(f"error: {exc}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


def _parse_inputs(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise typer.BadParameter(f"expected 4 comma-separated percentages, got {text!r}") from None
    if len(vals) != 4 or any(not 0 <= v <= 100 for v in vals):
        raise typer.BadParameter(f"expected 4 values in [0, 100] (fan,heater,humidifier,co2), got {text!r}")
    return vals


def build_model(variant: str, shape: str, length: float, width: float, wall_height: float,
                roof_tilt: float, azimuth: float):  # type: ignore[no-untyped-def]
    """Model from CLI options (shared by ``simulate`` and ``run``)."""
    from ghmpc.model import GreenhouseModel, make_geometry, variant_by_name

    v = variant_by_name(variant)
    geo = make_geometry(shape, length=length, width=width, wall_height=wall_height,
                        roof_tilt=roof_tilt, azimuth=azimuth, faithful=not v.true_geometry)
    return GreenhouseModel(geometry=geo, variant=v)


def location_from_options(latitude: float | None, longitude: float | None):  # type: ignore[no-untyped-def]
    from ghmpc.data.location import Location

    if latitude is None and longitude is None:
        return None
    if latitude is None or longitude is None:
        raise typer.BadParameter("give both --latitude and --longitude")
    return Location(latitude, longitude, 0.0, f"{latitude:g}, {longitude:g}")


Variant_ = Annotated[str, typer.Option("--variant", help="faithful | corrected")]
Shape_ = Annotated[str, typer.Option("--shape", help="gable | lean_to | flat | tunnel")]


@app.command()
def simulate(
    days: Annotated[float, typer.Option(help="length of the run [days]")] = 1.0,
    dt: Annotated[float, typer.Option(help="sampling time [s]")] = 120.0,
    inputs: Annotated[str, typer.Option(help="constant inputs fan,heater,humidifier,co2 [%]")] = "0,0,0,0",
    out: Annotated[Path, typer.Option(help="output folder")] = Path("results/simulate"),
    weather: Annotated[Path | None, typer.Option(help="weather CSV (time + pvlib columns)")] = None,
    place: Annotated[str | None, typer.Option(help="place name (online with cache/offline fallback)")] = None,
    start: Annotated[str | None, typer.Option(help="start time, ISO (UTC)")] = None,
    variant: Variant_ = "corrected",
    shape: Shape_ = "gable",
    length: Annotated[float, typer.Option(help="[m]")] = 25.0,
    width: Annotated[float, typer.Option(help="[m]")] = 10.0,
    wall_height: Annotated[float, typer.Option(help="[m]")] = 4.0,
    roof_tilt: Annotated[float, typer.Option(help="[°]")] = 30.0,
    azimuth: Annotated[float, typer.Option(help="direction the gable end faces [°, N=0, E=90]")] = 90.0,
    latitude: Annotated[float | None, typer.Option(help="[°N]")] = None,
    longitude: Annotated[float | None, typer.Option(help="[°E]")] = None,
    seed_weight: Annotated[float, typer.Option(help="seedling fresh weight [g/m²]")] = 50.0,
    synthetic: Annotated[bool, typer.Option(help="synthetic clear-sky weather (labelled)")] = False,
    offline: Annotated[bool, typer.Option(help="never go online")] = False,
    spin_up: Annotated[bool, typer.Option(help="25 h climate spin-up before the run")] = True,
) -> None:
    """Open-loop simulation with constant inputs; writes trajectory.csv, summary.json, a PNG."""
    from ghmpc.plots import plot_trajectory
    from ghmpc.sim.openloop import simulate_open_loop
    from ghmpc.sim.scenario import parse_start, prepare_weather

    t_wall = time.perf_counter()
    u = _parse_inputs(inputs)
    try:
        if days <= 0 or days > 366:
            raise typer.BadParameter(f"--days must be in (0, 366], got {days}")
        model = build_model(variant, shape, length, width, wall_height, roof_tilt, azimuth)
        n = int(round(days * 86400 / dt))
        if n < 1:
            raise typer.BadParameter(f"--days {days} is shorter than one step of {dt} s")
        w = prepare_weather(model, parse_start(start), n, dt, weather_file=weather,
                            location=location_from_options(latitude, longitude), place=place,
                            synthetic=synthetic, offline=offline)
        res = simulate_open_loop(model, w, u, dt, n, seed_fresh_weight=seed_weight, spin=spin_up)
    except GhmpcError as exc:
        _fail(exc)
        return
    out.mkdir(parents=True, exist_ok=True)
    from ghmpc.sim.simulator import TRAJECTORY_COLUMNS

    frame = res.frame
    cols = list(TRAJECTORY_COLUMNS) + [c for c in frame.columns if c not in TRAJECTORY_COLUMNS]
    frame[cols].to_csv(out / "trajectory.csv", index=False, date_format="%Y-%m-%dT%H:%M:%SZ")
    plot_trajectory(frame, out / "trajectory.png",
                    f"open loop, inputs {u} %, {w.location.name}, {variant}")
    last = frame.iloc[-1]
    summary = {
        "command": "ghmpc " + " ".join(sys.argv[1:]),
        "ghmpc_version": __version__,
        "python": platform.python_version(),
        "settings": {
            "days": days, "dt_s": dt, "steps": n, "inputs_pct": u, "start": str(w.times[0]),
            "seed_fresh_weight_g_m2": seed_weight, "spin_up": spin_up,
            "location": {"name": w.location.name, "latitude": w.location.latitude,
                         "longitude": w.location.longitude, "altitude": w.location.altitude},
            "model": model.describe(),
        },
        "data_sources": w.sources,
        "notes": w.notes,
        "final": {"t_air_C": float(last["t_air"]), "rh_pct": float(last["rh"]),
                  "co2_ppm": float(last["co2_ppm"]), "x_sdw_g_m2": float(last["x_sdw"]),
                  "x_nsdw_g_m2": float(last["x_nsdw"])},
        "timing_s": {"spin_up": res.spin_up_s, "build": res.build_s,
                     "integration": res.integrate_s, "wall": time.perf_counter() - t_wall},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    for note in w.notes:
        typer.secho(f"note: {note}", fg=typer.colors.YELLOW, err=True)
    typer.echo(f"wrote {out / 'trajectory.csv'}, {out / 'summary.json'}, {out / 'trajectory.png'}")


@app.callback()
def _main(verbose: Annotated[bool, typer.Option("--verbose", "-v")] = False) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")


def main() -> None:  # entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
