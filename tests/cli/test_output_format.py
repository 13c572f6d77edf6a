"""Issue 14, items 7-9: status lines where there is no terminal, ``-q``, one formatting rule
for money, energy and mass, and a ``league.md`` with units, limits and totals over the run."""

from __future__ import annotations

import io
import math

import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.format import fmt_energy_kwh, fmt_mass_kg, fmt_money, fmt_number
from ghmpc.progress import RunProgress, TaskProgress

runner = CliRunner()


@pytest.mark.parametrize(("value", "text"), [
    (53.678, "53.68 EUR"),
    (-1234.5, "-1,234.50 EUR"),
    (-1.41e-06, "> -0.01 EUR"),  # was printed raw
    (3e-12, "0.00 EUR"),
    (-3e-12, "0.00 EUR"),
    (0.0012, "< 0.01 EUR"),
    (-0.004, "> -0.01 EUR"),
    (0.006, "0.01 EUR"),
    (0.0, "0.00 EUR"),
    (math.nan, "n/a"),
    (None, "n/a"),
    ("x", "n/a"),
])
def test_money(value, text):
    assert fmt_money(value) == text


def test_energy_mass_and_other_units():
    assert fmt_energy_kwh(1234.56) == "1,234.6 kWh"
    assert fmt_energy_kwh(0.004) == "< 0.1 kWh"
    assert fmt_energy_kwh(-2e-5) == "> -0.1 kWh"
    assert fmt_mass_kg(12.34) == "12.3 kg"
    assert fmt_mass_kg(12.34, "") == "12.3"
    assert fmt_number(1.5, "h", 1) == "1.5 h"
    assert fmt_number(math.inf, "h") == "n/a"


def test_to_markdown_prints_no_exponents():
    import pandas as pd

    from ghmpc.control.report import to_markdown

    md = to_markdown(pd.DataFrame({"EUR": [-1.41e-06, 0.0012, 53.678]}, index=["a", "b", "c"]))
    assert "e-0" not in md and "-0.00 " not in md
    assert "> -0.01 |" in md and "< 0.01 |" in md and "53.68 |" in md


def _row(t, ok):
    return {"solve_time_s": t, "converged": ok, "solver_status": "Solve_Succeeded"}


def test_status_lines_without_a_terminal():
    """Every ~10 % (and at the end) one line with steps, simulated time, ETA, median solve
    time and share converged; the stream is not a terminal, so no bar."""
    stream = io.StringIO()
    bar = RunProgress(100, "nempc", 120.0, stream=stream, every_s=1e9)
    for k in range(100):
        bar.observe(_row(0.2 if k % 2 else 0.4, k != 0))
        bar(k + 1, 100)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10, lines
    assert lines[0].startswith("nempc: step 10/100 (10 %), 0.3 h of 3.3 h simulated, ETA ")
    assert lines[-1].startswith("nempc: step 100/100 (100 %), 3.3 h of 3.3 h simulated")
    assert lines[-1].endswith("median solve 0.30 s, 99.0 % converged")


def test_status_line_every_interval_of_time(monkeypatch):
    import ghmpc.progress as progress

    now = [0.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: now[0])
    stream = io.StringIO()
    bar = RunProgress(10_000, "rule", 300.0, solver=False, stream=stream, every_s=60.0)
    for k in range(30):  # 30 steps of 10 s: one line after 60 s, one after 120 s ...
        now[0] += 10.0
        bar(k + 1, 10_000)
    lines = stream.getvalue().splitlines()
    # the clock starts at the first step: a line 60 s after it, and every 60 s after that
    assert [ln.split(" (")[0] for ln in lines] == [f"rule: step {k}/10000" for k in (7, 13, 19, 25)]
    assert "ETA 27.8 h" in lines[0]  # 9,993 steps of 10 s and "solve" not in lines[0]


def test_a_first_compile_is_its_own_phase_and_not_in_the_eta(monkeypatch):
    """Issue 33: the C compile before the first step printed "ETA 25.5 h" on the first line;
    it says its own line instead, and the ETA counts the steps only."""
    import ghmpc.progress as progress

    now = [0.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: now[0])
    stream = io.StringIO()
    bar = RunProgress(720, "nempc", 120.0, stream=stream, every_s=60.0)
    bar.phase("build")
    bar.phase("compile")
    now[0] += 125.0  # the compile of a loaded machine
    bar.phase("run")
    for k in range(720):
        now[0] += 0.05
        bar.observe(_row(0.01, True))
        bar(k + 1, 720)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("nempc: compiling the controller's derivatives with the C compiler")
    assert progress.COMPILE_EXPECTED in lines[0]
    assert lines[1] == "nempc: compiled in 2.1 min; running"
    assert lines[2].startswith("nempc: step 72/720 (10 %)")
    assert "ETA 32 s" in lines[2]  # 648 steps of 0.05 s, not the compile's 125 s per 72 steps


def test_a_cached_controller_says_no_compile_line():
    stream = io.StringIO()
    bar = RunProgress(10, "nempc", 120.0, stream=stream, every_s=1e9)
    for name in ("weather", "spin-up", "build", "run"):
        bar.phase(name)
    bar(10, 10)
    assert [ln.split(":")[0] for ln in stream.getvalue().splitlines()] == ["nempc"]
    assert "compil" not in stream.getvalue()


def test_quiet_prints_nothing():
    stream = io.StringIO()
    bar = RunProgress(10, "none", 120.0, quiet=True, stream=stream)
    tasks = TaskProgress(3, "sweep", quiet=True, stream=stream)
    for k in range(10):
        bar(k + 1, 10)
    tasks.update(3, 1)
    assert stream.getvalue() == ""


def test_task_lines():
    stream = io.StringIO()
    tasks = TaskProgress(0, "table", stream=stream, every_s=1e9)
    tasks.start(4)
    for k in range(4):
        tasks.update(k + 1, 1 if k else 0)
        tasks.tick()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 4 and lines[-1].startswith("table: 4 of 4 runs done (100 %), 1 failed")


def test_league_md_has_units_limits_and_totals_over_the_run(tmp_path):
    out = tmp_path / "league"
    res = runner.invoke(app, ["league", "--controllers", "none,rule", "--days", "0.1",
                              "--dt", "300", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    md = " ".join((out / "league.md").read_text().split())
    assert "total over the whole run of 0.1 days, not a rate per day" in md
    # the default (market) preset's limits
    assert "Limits: air 10–30 °C, CO2 at most 1000 ppm, RH at most 87 %" in md
    assert "| Crop value at end (lettuce) [EUR] |" in md
    assert "| Energy [kWh] |" in md and "| Air below limit [h] |" in md
    assert "| KPI (over the run) | none | rule |" in md
    assert "e-0" not in md
    assert "step " not in res.output  # -q
