"""What a new user trips on in a run's outputs (issue 33, items 9 and 10): the report states
the prices, areas and time zone it rests on, prints tiny amounts as "< 0.01", the terminal's
table has units, the "report:" line comes once, and ``trajectory.png`` shows the limits, the
outside weather, a readable CO2 axis, the site's local time and the fresh weight."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import matplotlib.dates as mdates
import numpy as np
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.format import fmt_energy_kwh, fmt_money, fmt_number

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]
#: A day of the offline Greensboro weather around the June solstice, no control.
RUN = ["--days", "1", "--dt", "600", "--offline", "--start", "2024-06-21T00:00:00Z"]
#: A decimal that the old two-significant-digit rule printed for a tiny amount.
LONG_DECIMAL = re.compile(r"(?<![\d.])-?0\.000\d")


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "none"
    res = runner.invoke(app, ["run", "--controller", "none", *RUN, "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    return out


# ------------------------------------------------------------------ 9. reports
def test_the_report_states_prices_areas_and_time_zone(run_folder):
    md = " ".join((run_folder / "report.md").read_text().split())
    assert "time zone America/New_York" in md
    assert "floor 250 m², cultivated 187.5 m²" in md  # 25 × 10 m, 75 % cultivated
    assert "lettuce 1.80 EUR/kg fresh weight" in md  # the default (market) preset's
    assert "social cost of carbon 990 EUR/t CO2e" in md
    assert "German Environment Agency" in md  # the source of the default rate


def test_a_changed_rate_is_stated_as_the_scenario_s(tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", "--controller", "none", "--days", "0.05", "--dt", "300",
                              "--offline", "--social-cost-co2", "0.0002", "--lettuce-price",
                              "0.004", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    md = " ".join((out / "report.md").read_text().split())
    assert "social cost of carbon 200 EUR/t CO2e (set in the scenario, social_cost_co2)" in md
    assert "lettuce 4.00 EUR/kg fresh weight" in md


@pytest.mark.parametrize(("value", "text"), [
    (5.8e-8, "< 0.01"), (-1.4e-6, "> -0.01"), (0.0049, "< 0.01"), (0.005, "0.01"),
    (1e-12, "0.00"), (-1e-12, "0.00"),
])
def test_tiny_amounts_print_as_below_the_last_decimal(value, text):
    assert fmt_number(value) == text
    assert fmt_money(value) == f"{text} EUR"


def test_tiny_energy_prints_at_its_own_decimal():
    assert fmt_energy_kwh(0.004) == "< 0.1 kWh"
    assert fmt_energy_kwh(-0.04) == "> -0.1 kWh"


def test_no_report_prints_a_long_decimal(run_folder):
    """Degree-hours of 0.000000058 K·h and solver rows of -0.0000014 EUR came from the
    two-significant-digit rule; every table now prints them as "< 0.01"."""
    from ghmpc.control.report import limits_table, to_markdown

    md = (run_folder / "report.md").read_text()
    assert not LONG_DECIMAL.search(md), LONG_DECIMAL.search(md)
    import json

    kpis = json.loads((run_folder / "kpis.json").read_text())
    kpis["degree_hours"]["air_high"] = 5.8e-8
    table = to_markdown(limits_table(kpis))
    assert "< 0.01 |" in table and not LONG_DECIMAL.search(table)


def test_the_terminal_table_has_units_and_one_report_line(tmp_path):
    out = tmp_path / "league"
    res = runner.invoke(app, ["league", "--controllers", "none,rule", "--days", "0.05",
                              "--dt", "300", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert re.search(r"\| Crop value at end \(lettuce\) \[EUR\] +\|", res.output)
    assert re.search(r"\| Net \(total \+ limit cost\) \[EUR\] +\|", res.output)
    assert not LONG_DECIMAL.search(res.output)
    assert res.output.count("report:") == 1
    assert f"per controller: {out}/<controller>/report.md" in res.output


def test_make_run_adds_no_report_line_of_its_own():
    """``make run`` printed "report:" twice: once from the league command, once from its
    recipe. ``make -n`` lists the recipe without running it."""
    res = subprocess.run(["make", "-n", "run", "PYTHON=true"], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    assert "ghmpc league" in res.stdout
    assert "report:" not in res.stdout


# ------------------------------------------------------------------ 10. trajectory.png
@pytest.fixture(scope="module")
def figure(run_folder, tmp_path_factory):
    """The figure that ``write_outputs`` saves as trajectory.png, from the same run."""
    import ghmpc.plots as plots
    from ghmpc.scenario import RunSettings, run_scenario

    made = []
    original = plots.trajectory_figure

    def keep(*args, **kwargs):
        made.append(original(*args, **kwargs))
        return made[-1]

    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "trajectory_figure", keep)
    try:
        # small seedlings, whose photosynthesis leaves the CO2 near the outside's: the axis
        # test below needs a narrow CO2 range
        s = RunSettings.from_dict({"controller": "none", "days": 1, "dt": 600, "offline": True,
                                   "start": "2024-06-21T00:00:00Z", "seed_weight": 50.0})
        run = run_scenario(s, tmp_path_factory.mktemp("fig") / "none")
    finally:
        mp.undo()
    return made[-1], run


def _labels(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend()
            for t in ax.get_legend().get_texts()]


def test_the_plot_draws_the_limits_and_the_outside_weather(figure):
    fig, _run = figure
    labels = _labels(fig)
    for part in ("air band 10–30 °C", "RH limit 87 %", "CO2 limit 1000 ppm", "RH outside",
                 "outside global radiation", "fresh weight"):
        assert any(part in lab for lab in labels), (part, labels)


def test_the_co2_axis_spans_at_least_200_ppm(figure):
    fig, run = figure
    co2 = run.result.frame["co2_ppm"]
    assert co2.max() - co2.min() < 50  # no control: the CO2 stays near the outside's
    (axis,) = [ax for ax in fig.axes if ax.get_ylabel() == "CO2 [ppm]"]
    low, high = axis.get_ylim()
    assert high - low >= 200 and low <= co2.min() and high >= co2.max()


def test_the_time_axis_is_the_site_s_local_time(figure):
    """Greensboro is on UTC-4 in June: the run's first sample, 00:00 UTC on the 21st, is
    drawn at 20:00 on the 20th, and the sun's highest point (17:20 UTC) at 13:20."""
    fig, run = figure
    assert run.weather.location.timezone == "America/New_York"
    (air,) = [ln for ax in fig.axes for ln in ax.lines if ln.get_label() == "air"]
    first = mdates.num2date(mdates.date2num(air.get_xdata()[0]))
    assert (first.day, first.hour) == (20, 20), first
    (axis,) = [ax for ax in fig.axes if ax.get_ylabel() == "radiation [W/m²]"]
    xy = axis.collections[0].get_paths()[0].vertices
    ghi = run.weather.weather["ghi"]
    noon = run.weather.disturbances["sun_elevation"].idxmax()  # 17:20 UTC
    assert noon.hour == 17
    at_1320 = np.flatnonzero(xy[:, 0] == mdates.date2num(noon.tz_localize(None)
                                                          - np.timedelta64(4, "h")))
    assert at_1320.size and xy[at_1320[0], 1] == pytest.approx(ghi[noon])
    assert ghi[noon] != pytest.approx(ghi[noon - np.timedelta64(4, "h")])
    assert any(ax.get_xlabel() == "local time (America/New_York)" for ax in fig.axes)


def test_the_plot_shows_the_fresh_weight_of_the_report(figure):
    fig, run = figure
    (line,) = [ln for ax in fig.axes for ln in ax.lines if ln.get_label() == "fresh weight"]
    p = run.kpis["physical"]
    np.testing.assert_allclose(line.get_ydata()[-1], p["fresh_weight_end_g_m2"], rtol=1e-9)
