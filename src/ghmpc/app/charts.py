"""Plotly figures of the app: the house (a plan and an end view, or in 3-D) with a compass, the
location's data series and the results of a run. Pure functions: data in,
:class:`plotly.graph_objects.Figure` out."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from ghmpc.control.base import Economics, Limits
from ghmpc.control.kpi import SOLVER_LOAD
from ghmpc.model.actuators import ActuatorSpec
from ghmpc.model.geometry import Geometry
from ghmpc.model.model import GreenhouseModel
from ghmpc.sim.simulator import frame_states

#: Label of the solver's load, after the actuators' own (their specs).
_SOLVER_LABEL = "Solver"
_LIMIT_STYLE = {"dash": "dash", "color": "#b22222", "width": 1}
#: Horizontal legends sit at the foot of the figure, in a bottom margin of their own: Plotly's
#: default place, just under the plot area, covers the x axis's tick labels and title.
LEGEND = {"orientation": "h", "yref": "container", "y": 0.0, "yanchor": "bottom",
          "xanchor": "left", "x": 0.0}
#: Bottom margin that holds the tick labels, an axis title and one row of legend. [px]
LEGEND_MARGIN = 90


# ---------------------------------------------------------------------------- the house

def plot_times(times: Any) -> np.ndarray:
    """Times as plotly draws them fastest: UTC ``datetime64`` without a zone (a zone-aware
    series is a list of objects to plotly, copied and encoded one by one on every page run;
    the axis shows the same UTC times)."""
    index = pd.DatetimeIndex(times)
    if index.tz is not None:
        index = index.tz_convert("UTC").tz_localize(None)
    return index.to_numpy()

def cross_section(geo: Geometry, n_facets: int = 8) -> list[tuple[float, float]]:
    """Outline of the house across its length as (t, z) points [m], counter-clockwise from
    the floor's right corner; t runs towards the right side wall (``azimuth + 90°``)."""
    w, h = geo.width / 2.0, geo.wall_height
    if geo.shape == "gable":
        return [(-w, 0.0), (w, 0.0), (w, h), (0.0, geo.ridge_height), (-w, h)]
    if geo.shape == "lean_to":  # low wall on the right, high wall on the left
        return [(-w, 0.0), (w, 0.0), (w, h), (-w, geo.ridge_height)]
    if geo.shape == "tunnel":
        arch = [(w * math.cos(k * math.pi / n_facets), h + w * math.sin(k * math.pi / n_facets))
                for k in range(n_facets + 1)]
        return [(-w, 0.0), (w, 0.0), *arch]
    return [(-w, 0.0), (w, 0.0), (w, h), (-w, h)]


def _to_world(s: float, t: float, azimuth: float) -> tuple[float, float]:
    """Along-length ``s`` (towards the front end, which faces ``azimuth``) and across ``t``
    (towards ``azimuth + 90°``) -> (east, north)."""
    a = math.radians(azimuth)
    return (s * math.sin(a) + t * math.cos(a), s * math.cos(a) - t * math.sin(a))


def house_figure(geo: Geometry) -> go.Figure:
    """The greenhouse in 3-D (east = x, north = y, up = z) with N/E/S/W arrows on the ground."""
    pts = cross_section(geo)
    n = len(pts)
    half = geo.length / 2.0
    xs, ys, zs = [], [], []
    for s in (-half, half):  # back ring, then front ring
        for t, z in pts:
            e, no = _to_world(s, t, geo.azimuth)
            xs.append(e)
            ys.append(no)
            zs.append(z)
    tri_i, tri_j, tri_k = [], [], []
    for ring in (0, n):  # end walls: fans over the convex outline
        for q in range(1, n - 1):
            tri_i.append(ring)
            tri_j.append(ring + q)
            tri_k.append(ring + q + 1)
    for q in range(1, n):  # sides and roof, skipping the floor edge (0 -> 1 is q = 0)
        a, b = q, (q + 1) % n
        tri_i += [a, a]
        tri_j += [b, n + b]
        tri_k += [n + b, n + a]
    fig = go.Figure()
    fig.add_trace(go.Mesh3d(x=xs, y=ys, z=zs, i=tri_i, j=tri_j, k=tri_k, color="#7fc8a9",
                            opacity=0.45, flatshading=True, name="cover", hoverinfo="skip"))
    # edges
    ex: list[float | None] = []
    ey: list[float | None] = []
    ez: list[float | None] = []
    for ring in (0, n):
        for q in range(n + 1):
            p = ring + (q % n)
            ex.append(xs[p])
            ey.append(ys[p])
            ez.append(zs[p])
        ex.append(None)
        ey.append(None)
        ez.append(None)
    for q in range(n):
        ex += [xs[q], xs[n + q], None]
        ey += [ys[q], ys[n + q], None]
        ez += [zs[q], zs[n + q], None]
    fig.add_trace(go.Scatter3d(x=ex, y=ey, z=ez, mode="lines", line={"color": "#2d6a4f", "width": 4},
                               name="edges", hoverinfo="skip"))
    # front end marker: the gable end that faces the azimuth
    fe, fn = _to_world(half, 0.0, geo.azimuth)
    fig.add_trace(go.Scatter3d(x=[fe], y=[fn], z=[geo.wall_height / 2], mode="text",
                               text=["front"], textfont={"color": "#2d6a4f"}, name="front",
                               hoverinfo="skip"))
    # compass
    r = 0.75 * max(geo.length, geo.width) + 2.0
    arrows = {"N": (0.0, 1.0), "E": (1.0, 0.0), "S": (0.0, -1.0), "W": (-1.0, 0.0)}
    for label, (dx, dy) in arrows.items():
        colour = "#c1121f" if label == "N" else "#333333"
        fig.add_trace(go.Scatter3d(x=[0, dx * r], y=[0, dy * r], z=[0, 0], mode="lines",
                                   line={"color": colour, "width": 5}, showlegend=False,
                                   hoverinfo="skip"))
        fig.add_trace(go.Cone(x=[dx * r], y=[dy * r], z=[0], u=[dx], v=[dy], w=[0],
                              sizemode="absolute", sizeref=0.08 * r, anchor="tip",
                              colorscale=[[0, colour], [1, colour]], showscale=False,
                              hoverinfo="skip"))
        fig.add_trace(go.Scatter3d(x=[dx * r * 1.12], y=[dy * r * 1.12], z=[0], mode="text",
                                   text=[label], textfont={"size": 16, "color": colour},
                                   showlegend=False, hoverinfo="skip"))
    span = r * 1.2
    top = max(geo.ridge_height * 1.2, 0.3 * 2 * span)  # true scale, with room above the house
    fig.update_layout(
        scene={"xaxis": {"title": "east [m]", "range": [-span, span]},
               "yaxis": {"title": "north [m]", "range": [-span, span]},
               "zaxis": {"title": "up [m]", "range": [0, top]},
               "aspectmode": "manual",
               "aspectratio": {"x": 1, "y": 1, "z": top / (2 * span)},
               "camera": {"eye": {"x": 0.75, "y": -1.05, "z": 0.55}}},
        showlegend=False, margin={"l": 0, "r": 0, "t": 30, "b": 0}, height=480,
        title=f"{geo.shape.replace('_', '-')} greenhouse, front end facing {geo.azimuth:g}°",
    )
    return fig


def house_plan_figure(geo: Geometry) -> go.Figure:
    """The greenhouse in two flat views at true scale: the plan from above (east right, north
    up) with the front end marked and N/E/S/W arrows, and the end view (the cross-section,
    looking at the front end). Two small SVG drawings, which a browser without a graphics
    card redraws about 0.6 s faster a change than the 3-D view (docs/app.md, layer 1;
    ``benchmarks/bench_app_draw.py``)."""
    half, w = geo.length / 2.0, geo.width / 2.0
    fig = make_subplots(rows=1, cols=2, column_widths=[0.55, 0.45], horizontal_spacing=0.1,
                        subplot_titles=("plan, from above", "end view (front end)"))
    corners = [(-half, -w), (half, -w), (half, w), (-half, w), (-half, -w)]
    px, py = zip(*(_to_world(s, t, geo.azimuth) for s, t in corners), strict=True)
    fig.add_trace(go.Scatter(x=px, y=py, mode="lines", fill="toself", fillcolor="#b7e4c7",
                             line={"color": "#2d6a4f", "width": 2}, name="floor",
                             hoverinfo="skip"), 1, 1)
    if geo.shape in ("gable", "tunnel"):  # the ridge runs along the length
        rx, ry = zip(*(_to_world(s, 0.0, geo.azimuth) for s in (-half, half)), strict=True)
        fig.add_trace(go.Scatter(x=rx, y=ry, mode="lines", name="ridge", hoverinfo="skip",
                                 line={"color": "#2d6a4f", "width": 1, "dash": "dot"}), 1, 1)
    fe, fn = _to_world(half, 0.0, geo.azimuth)
    fig.add_trace(go.Scatter(x=[fe], y=[fn], mode="markers+text", text=["front"],
                             textposition="middle right", marker={"color": "#2d6a4f", "size": 8},
                             textfont={"color": "#2d6a4f"}, name="front", hoverinfo="skip"),
                  1, 1)
    r = 0.6 * max(geo.length, geo.width) + 2.0
    for label, (dx, dy) in {"N": (0.0, 1.0), "E": (1.0, 0.0), "S": (0.0, -1.0),
                            "W": (-1.0, 0.0)}.items():
        colour = "#c1121f" if label == "N" else "#333333"
        fig.add_annotation(x=dx * r, y=dy * r, ax=0.0, ay=0.0, xref="x", yref="y", axref="x",
                           ayref="y", showarrow=True, arrowhead=2, arrowwidth=2,
                           arrowcolor=colour, text="", standoff=0)
        fig.add_trace(go.Scatter(x=[dx * r * 1.15], y=[dy * r * 1.15], mode="text",
                                 text=[label], textfont={"size": 15, "color": colour},
                                 showlegend=False, hoverinfo="skip"), 1, 1)
    span = r * 1.3
    fig.update_xaxes(range=[-span, span], title_text="east [m]", row=1, col=1)
    fig.update_yaxes(range=[-span, span], title_text="north [m]", scaleanchor="x",
                     scaleratio=1, row=1, col=1)
    pts = cross_section(geo)
    tx, tz = zip(*(pts + pts[:1]), strict=True)
    fig.add_trace(go.Scatter(x=tx, y=tz, mode="lines", fill="toself", fillcolor="#7fc8a9",
                             line={"color": "#2d6a4f", "width": 2}, name="cross-section",
                             hoverinfo="skip"), 1, 2)
    top_t = max(pts, key=lambda p: p[1])[0]
    fig.add_trace(go.Scatter(x=[w, top_t], y=[geo.wall_height / 2.0, geo.ridge_height],
                             mode="text", text=[f"wall {geo.wall_height:g} m",
                                                f"ridge {geo.ridge_height:.2f} m"],
                             textposition=["middle right", "top center"],
                             showlegend=False, hoverinfo="skip"), 1, 2)
    room = max(geo.width, geo.ridge_height) * 0.75 + 1.0
    fig.update_xaxes(range=[-room, room], title_text="across [m]", row=1, col=2)
    fig.update_yaxes(range=[0.0, 1.6 * room], title_text="up [m]", scaleanchor="x2",
                     scaleratio=1, row=1, col=2)
    fig.update_layout(
        showlegend=False, margin={"l": 0, "r": 0, "t": 60, "b": 0}, height=420,
        title=f"{geo.shape.replace('_', '-')} greenhouse, front end facing {geo.azimuth:g}°")
    return fig


# ---------------------------------------------------------------------------- location
def weather_figure(weather: pd.DataFrame) -> go.Figure:
    """Outdoor temperature, RH, wind and sunlight (GHI, DNI, DHI) of a weather frame."""
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        specs=[[{"secondary_y": True}], [{}], [{}]],
                        subplot_titles=("temperature and humidity", "wind", "sunlight"))
    t = plot_times(weather.index)
    fig.add_trace(go.Scatter(x=t, y=weather["temp_air"], name="air temperature [°C]"), 1, 1)
    fig.add_trace(go.Scatter(x=t, y=weather["relative_humidity"], name="RH [%]",
                             line={"dash": "dot"}), 1, 1, secondary_y=True)
    fig.add_trace(go.Scatter(x=t, y=weather["wind_speed"], name="wind [m/s]"), 2, 1)
    for col in ("ghi", "dni", "dhi"):
        if col in weather:
            fig.add_trace(go.Scatter(x=t, y=weather[col], name=f"{col.upper()} [W/m²]"), 3, 1)
    fig.update_yaxes(title_text="°C", row=1, col=1)
    fig.update_yaxes(title_text="%", row=1, col=1, secondary_y=True)
    fig.update_yaxes(title_text="m/s", row=2, col=1)
    fig.update_yaxes(title_text="W/m²", row=3, col=1)
    fig.update_layout(height=620, margin={"t": 40, "b": LEGEND_MARGIN}, legend=LEGEND)
    return fig


def irradiance_figure(direct: pd.DataFrame, diffuse: pd.DataFrame) -> go.Figure:
    """Total (direct + diffuse) plane-of-array irradiance per cover surface. [W/m²]"""
    fig = go.Figure()
    for name in direct.columns:
        fig.add_trace(go.Scatter(x=plot_times(direct.index), y=direct[name] + diffuse[name], name=name))
    fig.update_layout(height=380, yaxis_title="W/m² on the surface",
                      title="sunlight on each surface (direct + diffuse)",
                      margin={"t": 40, "b": LEGEND_MARGIN}, legend=LEGEND)
    return fig


def economics_figure(times: pd.DatetimeIndex, price: np.ndarray,
                     carbon_intensity: np.ndarray) -> go.Figure:
    """Electricity price [EUR/kWh] and grid carbon intensity [gCO2eq/kWh]."""
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        subplot_titles=("electricity price", "grid carbon intensity"))
    fig.add_trace(go.Scatter(x=plot_times(times), y=price, name="price [EUR/kWh]", line={"shape": "hv"}), 1, 1)
    fig.add_trace(go.Scatter(x=plot_times(times), y=carbon_intensity, name="carbon intensity [g/kWh]",
                             line={"shape": "hv", "color": "#6c757d"}), 2, 1)
    fig.update_yaxes(title_text="EUR/kWh", row=1, col=1)
    fig.update_yaxes(title_text="gCO2eq/kWh", row=2, col=1)
    fig.update_layout(height=420, margin={"t": 40, "b": 20}, showlegend=False)
    return fig


# ---------------------------------------------------------------------------- results
#: Rows drawn per trajectory chart; longer runs are thinned for drawing only.
MAX_PLOT_ROWS = 2500


def thin(frame: pd.DataFrame, max_rows: int = MAX_PLOT_ROWS) -> pd.DataFrame:
    """Every k-th row (and the last) so that at most about ``max_rows`` are drawn; the KPIs
    and downloads always use the full trajectory."""
    if len(frame) <= max_rows:
        return frame
    k = int(np.ceil(len(frame) / max_rows))
    idx = np.unique(np.r_[np.arange(0, len(frame), k), len(frame) - 1])
    return frame.iloc[idx]


def _outputs(frame: pd.DataFrame, model: GreenhouseModel,
             inputs: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The model's outputs (:attr:`GreenhouseModel.outputs`) at the rows of a trajectory
    table, with ``inputs`` [%] (default: off)."""
    return model.output_values(frame_states(frame), inputs)


def fresh_weight(frame: pd.DataFrame, model: GreenhouseModel) -> pd.Series:
    """Fresh weight of the crop, the model's output. [g m⁻²]"""
    return pd.Series(_outputs(frame, model)["fresh_weight"], index=frame.index)


def growth_figure(frame: pd.DataFrame, model: GreenhouseModel) -> go.Figure:
    """Structural and non-structural dry weight and the fresh weight. [g m⁻²]"""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("dry weight", "fresh weight"))
    fig.add_trace(go.Scatter(x=plot_times(frame["time"]), y=frame["x_sdw"], name="SDW (structural)"), 1, 1)
    fig.add_trace(go.Scatter(x=plot_times(frame["time"]), y=frame["x_nsdw"], name="NSDW (non-structural)"),
                  1, 1)
    fig.add_trace(go.Scatter(x=plot_times(frame["time"]), y=fresh_weight(frame, model),
                             name="fresh weight", line={"color": "#2a9d8f"}), 1, 2)
    fig.update_yaxes(title_text="g/m²")
    fig.update_layout(height=340, margin={"t": 40, "b": LEGEND_MARGIN}, legend=LEGEND)
    return fig


def climate_figure(frame: pd.DataFrame, limits: Limits) -> go.Figure:
    """Temperatures, CO2 and RH with the soft limits as dashed lines."""
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        subplot_titles=("temperatures", "CO2", "relative humidity"))
    t = plot_times(frame["time"])
    for col, label in (("t_air", "air"), ("t_veg", "canopy"), ("t_cover", "cover"),
                       ("d_t_out", "outside")):
        if col in frame:
            fig.add_trace(go.Scatter(x=t, y=frame[col], name=f"{label} [°C]"), 1, 1)
    fig.add_trace(go.Scatter(x=t, y=frame["co2_ppm"], name="CO2 [ppm]"), 2, 1)
    fig.add_trace(go.Scatter(x=t, y=frame["rh"], name="RH [%]"), 3, 1)
    for y, row, text in ((limits.t_air_min, 1, "T min"), (limits.t_air_max, 1, "T max"),
                         (limits.co2_max, 2, "CO2 max"), (limits.rh_max, 3, "RH max")):
        fig.add_hline(y=y, row=row, col=1, line=_LIMIT_STYLE, annotation_text=text,
                      annotation_position="top left")
    fig.update_yaxes(title_text="°C", row=1, col=1)
    fig.update_yaxes(title_text="ppm", row=2, col=1)
    fig.update_yaxes(title_text="%", row=3, col=1)
    fig.update_layout(height=640, margin={"t": 40, "b": LEGEND_MARGIN}, legend=LEGEND)
    return fig


def actuation_figure(frame: pd.DataFrame,
                     actuators: Sequence[ActuatorSpec]) -> go.Figure:
    """The input signal of each of the run's ``actuators``. [%]"""
    fig = go.Figure()
    for spec in actuators:
        fig.add_trace(go.Scatter(x=plot_times(frame["time"]), y=frame[f"u_{spec.name}"], name=spec.label,
                                 line={"shape": "hv", "color": spec.colour}))
    fig.update_layout(height=340, yaxis_title="% of maximum", yaxis_range=[-3, 103],
                      title="actuation", margin={"t": 40, "b": LEGEND_MARGIN}, legend=LEGEND)
    return fig


def energy_series(frame: pd.DataFrame, model: GreenhouseModel, dt: float) -> pd.DataFrame:
    """Cumulative electric energy [kWh] and emissions [kg CO2e] per actuator over time, from
    the ledger the KPIs use (:meth:`ghmpc.control.ledger.Ledger.price_trajectory`: the model's
    electric power at ``clip(u)`` held over each interval, emissions at the frame's carbon
    intensity)."""
    from ghmpc.control.ledger import Ledger

    names = model.input_names
    u = frame[list(model.actuators.input_columns)].to_numpy(float)
    u = np.nan_to_num(u)[:-1]  # the last row has no interval
    ci = np.nan_to_num(frame["carbon_intensity"].to_numpy(float)) if "carbon_intensity" in frame \
        else np.zeros(len(frame))
    ledger = Ledger(model, Economics(), Limits(), dt)
    # the amounts do not depend on prices: any other signal the model's carriers need (a gas
    # price) is given as zero
    extra = {name: np.zeros(len(u)) for name in ledger.stage_params.names
             if name not in ("price", "carbon_intensity")}
    book = ledger.price_trajectory(frame_states(frame), u, np.zeros(len(u)), ci[:-1],
                                   signals=extra)
    kwh, kg = book["energy_kwh"][:, :len(names)], book["emissions_g"][:, :len(names)] / 1000.0
    # row k holds the total up to the start of interval k
    cum_kwh = np.vstack([np.zeros((1, kwh.shape[1])), np.cumsum(kwh, axis=0)])
    cum_kg = np.vstack([np.zeros((1, kg.shape[1])), np.cumsum(kg, axis=0)])
    out = pd.DataFrame({"time": frame["time"]})
    for j, name in enumerate(names):
        out[f"energy_{name}_kwh"] = cum_kwh[:, j]
        out[f"emissions_{name}_kg"] = cum_kg[:, j]
    return out


def energy_figure(frame: pd.DataFrame, model: GreenhouseModel, dt: float,
                  physical: Mapping[str, float]) -> go.Figure:
    """Cumulative energy per actuator over time, and energy and emissions per load (with the
    solver) as bars from the KPIs."""
    es = thin(energy_series(frame, model, dt))  # sums over every row, then thinned
    fig = make_subplots(rows=1, cols=2, column_widths=[0.6, 0.4],
                        specs=[[{}, {"secondary_y": True}]],
                        subplot_titles=("cumulative energy", "energy and emissions per load"))
    from ghmpc.control.ledger import Ledger

    units = Ledger(model, Economics(), Limits(), dt).load_units
    # kWh only: a load drawn in kg (bought CO2) is never stacked onto energy
    specs = [spec for spec, unit in zip(model.actuators.specs, units, strict=True) if unit == "kWh"]
    for spec in specs:
        fig.add_trace(go.Scatter(x=plot_times(es["time"]), y=es[f"energy_{spec.name}_kwh"], stackgroup="e",
                                 name=spec.label, line={"color": spec.colour}), 1, 1)
    loads = [*(spec.name for spec in specs), SOLVER_LOAD]
    labels = [*(spec.label for spec in specs), _SOLVER_LABEL]
    fig.add_trace(go.Bar(x=labels, y=[physical.get(f"energy_{n}_kwh", 0.0) for n in loads],
                         name="energy [kWh]", marker_color="#e9c46a", offsetgroup=0), 1, 2)
    fig.add_trace(go.Bar(x=labels, y=[physical.get(f"emissions_{n}_kg", 0.0) for n in loads],
                         name="emissions [kg CO2e]", marker_color="#6c757d", offsetgroup=1),
                  1, 2, secondary_y=True)
    fig.update_yaxes(title_text="kWh", row=1, col=1)
    fig.update_yaxes(title_text="kWh", row=1, col=2)
    fig.update_yaxes(title_text="kg CO2e", row=1, col=2, secondary_y=True)
    fig.update_layout(height=380, margin={"t": 40, "b": LEGEND_MARGIN}, legend=LEGEND,
                      barmode="group")
    return fig


def solver_figure(frame: pd.DataFrame) -> go.Figure:
    """Wall time and iterations of each decision."""
    fig = make_subplots(specs=[[{"secondary_y": True}]])
    rows = frame.iloc[:-1]
    fig.add_trace(go.Scatter(x=plot_times(rows["time"]), y=rows["solve_time_s"], name="solve time [s]",
                             mode="lines"))
    if "iterations" in rows:
        fig.add_trace(go.Scatter(x=plot_times(rows["time"]), y=rows["iterations"], name="iterations",
                                 mode="lines", line={"dash": "dot"}), secondary_y=True)
    if "fallback" in rows:
        fb = rows[rows["fallback"].fillna(False).astype(bool)]
        if len(fb):
            fig.add_trace(go.Scatter(x=plot_times(fb["time"]), y=fb["solve_time_s"], mode="markers",
                                     name="fallback", marker={"color": "red", "size": 9}))
    fig.update_yaxes(title_text="s")
    fig.update_yaxes(title_text="iterations", secondary_y=True)
    fig.update_layout(height=320, margin={"t": 30, "b": LEGEND_MARGIN}, legend=LEGEND,
                      title="solver per step")
    return fig


def soft_limit_figure(steps: pd.DataFrame) -> go.Figure:
    """Excess beyond each limit per step, in the units its price refers to (> 0: violated)."""
    fig = go.Figure()
    steps = thin(steps)
    for col in [c for c in steps.columns if ": excess" in c]:
        fig.add_trace(go.Scatter(x=plot_times(steps["time"]), y=steps[col], name=col.replace(": excess", ""),
                                 mode="lines"))
    fig.add_hline(y=0, line=_LIMIT_STYLE)
    fig.update_layout(height=320, yaxis_title="excess [price units: K, 100 ppm, %RH]", margin={"t": 30, "b": LEGEND_MARGIN},
                      legend=LEGEND, title="distance beyond each soft limit")
    return fig


def comparison_figure(frames: Mapping[str, pd.DataFrame], model: GreenhouseModel,
                      columns: Sequence[str] = ("fresh", "t_air", "co2_ppm")) -> go.Figure:
    """Several runs overlaid: fresh weight (of ``model``'s crop), air temperature and CO2."""
    titles = {"fresh": "fresh weight [g/m²]", "t_air": "air temperature [°C]",
              "co2_ppm": "CO2 [ppm]", "rh": "RH [%]"}
    fig = make_subplots(rows=len(columns), cols=1, shared_xaxes=False, vertical_spacing=0.08,
                        subplot_titles=[titles.get(c, c) for c in columns])
    palette = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
               "#17becf"]
    for i, (label, frame) in enumerate(frames.items()):
        hours = (pd.to_datetime(frame["time"]) - pd.to_datetime(frame["time"]).iloc[0]) \
            / pd.Timedelta(hours=1)
        for r, col in enumerate(columns, start=1):
            y = fresh_weight(frame, model) if col == "fresh" else frame[col]
            fig.add_trace(go.Scatter(x=hours, y=y, name=label, legendgroup=label,
                                     showlegend=r == 1,
                                     line={"color": palette[i % len(palette)]}), r, 1)
    fig.update_xaxes(title_text="hours from start", row=len(columns), col=1)
    fig.update_layout(height=250 * len(columns), margin={"t": 40, "b": LEGEND_MARGIN},
                      legend=LEGEND)
    return fig
