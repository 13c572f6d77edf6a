"""`ghmpc reproduce ablation`, short: every switch under no control, and one NEMPC row."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.experiments.ablation import ablation_variants, run_ablation
from ghmpc.model.parameters import CORRECTION_ITEMS

runner = CliRunner()


@pytest.fixture(scope="module")
def none_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ablation")
    res = runner.invoke(app, ["reproduce", "ablation", "--days", "0.05", "--dt", "300",
                              "--horizon", "4", "--controllers", "none", "--workers", "0",
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_one_row_per_switch(none_run):
    t = pd.read_csv(none_run / "ablation.csv")
    assert list(t["variant"]) == ablation_variants()
    assert set(t["switch"].dropna()) == set(CORRECTION_ITEMS)
    by = t.set_index("variant")
    # the objective switch cannot change a run without an MPC
    assert by.loc["faithful+increment_objective", "d_yield_pct"] == pytest.approx(0.0, abs=1e-9)
    assert by.loc["faithful+increment_objective", "d_profit_eur"] == pytest.approx(0.0, abs=1e-9)
    # the true geometry changes the house and so the climate and the crop
    assert by.loc["faithful+true_geometry", "d_yield_pct"] != pytest.approx(0.0, abs=1e-9)
    assert by.loc["faithful", "d_yield_pct"] == 0.0
    report = (none_run / "report.md").read_text()
    for item in CORRECTION_ITEMS.values():
        assert item in report
    assert "ghmpc reproduce ablation" in report and "## Data sources" in report
    assert (none_run / "ablation.png").is_file()


def test_one_nempc_row(tmp_path):
    res = run_ablation(tmp_path, days=0.05, dt=300.0, horizon=4, controllers=["nempc"],
                       switches=["photosynthetic_uptake"], workers=0)
    assert not res.failed
    assert list(res.table["variant"]) == ["faithful", "faithful+photosynthetic_uptake", "corrected"]
    assert (tmp_path / "nempc" / "faithful+photosynthetic_uptake" / "kpis.json").is_file()
    assert res.table["profit_eur"].notna().all()


def test_unknown_switch_is_named(tmp_path):
    res = runner.invoke(app, ["reproduce", "ablation", "--switches", "reciprocal_radiaton",
                              "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "reciprocal_radiation" in res.output
