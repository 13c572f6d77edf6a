"""`ghmpc sweep`: config validation, ids, a 2-worker LocalCluster sweep with a failing
scenario, resume without redoing finished scenarios, --retry-failed, DuckDB and pandas."""

from __future__ import annotations

import datetime as dt

import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from ghmpc.cli import app
from ghmpc.errors import ConfigError
from ghmpc.experiments.storage import load_kpis, query_kpis
from ghmpc.experiments.sweep import config_from_dict, run_sweep, scenario_id

runner = CliRunner()
LOCAL = pytest.mark.allow_hosts(["127.0.0.1", "localhost"])  # dask on TCP localhost only

CONFIG = """
name = "test sweep"
[base]
controller = "rule"
days = 0.05
dt = 300.0
horizon = 2
offline = true
start = 2024-07-15
seed_weight = 50.0   # seedlings whose hour of growth pays less than the rule's energy
economics = "paper"   # at electricity's price (the market's gas heat can cost less)
actuator_scale = [1.0, 1.0, 1.0, 1.0]   # a tuple field, stored as JSON text
[grid]
place = ["Bratislava", "Madrid", "Oslo", "Atlantiss"]   # Atlantiss: not in the offline city list
"""


# ---------------------------------------------------------------- configuration
def test_product_and_stable_ids():
    cfg = config_from_dict({"base": {"days": 0.1, "offline": True},
                            "grid": {"place": ["Oslo", "Rome"], "controller": ["none", "rule"],
                                     "start": [dt.date(2024, 1, 15), "2024-07-15"]}})
    sc = cfg.scenarios()
    assert len(sc) == 8
    ids = [sid for sid, _, _ in sc]
    assert len(set(ids)) == 8
    again = [sid for sid, _, _ in cfg.scenarios()]
    assert ids == again
    assert sc[0][1].start == "2024-01-15"  # TOML dates become ISO strings
    assert scenario_id(sc[0][1]) == scenario_id(sc[0][1].to_dict())
    assert scenario_id(sc[0][1]) != scenario_id({**sc[0][1].to_dict(), "days": 0.2})


@pytest.mark.parametrize("data, words", [
    ({"base": {"contoller": "rule"}}, ["contoller", "controller"]),
    ({"grid": {"place": "Oslo"}}, ["grid.place", "list"]),
    ({"grid": {"days": ["one"]}}, ["days", "float"]),
    ({"bse": {}}, ["bse", "base"]),
    ({"days": 1.0}, ["days", "[base] or [grid]"]),
    ({"base": {"days": 1.0}, "grid": {"days": [2.0]}}, ["both"]),
    ({"grid": {"controller": ["rule", "pid"]}}, ["pid", "controller"]),
])
def test_bad_configs_are_named(data, words):
    with pytest.raises(ConfigError) as err:
        config_from_dict(data).scenarios()
    for w in words:
        assert w in str(err.value)


def test_cli_unknown_key(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[base]\nwether_file = "x.csv"\n')
    res = runner.invoke(app, ["sweep", "--config", str(p), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "wether_file" in res.output and "weather_file" in res.output


# ---------------------------------------------------------------- running
@pytest.fixture(scope="module")
def first_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    cfg_path = out.parent / "sweep.toml"
    cfg_path.write_text(CONFIG)
    res = runner.invoke(app, ["sweep", "--config", str(cfg_path), "--out", str(out),
                              "--workers", "2", "--trajectories"])
    assert res.exit_code == 0, res.output
    return out, cfg_path


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                     dashboard_address=":0")
    yield c
    c.close()


@LOCAL
def test_sweep_dataset(first_sweep):
    out, _ = first_sweep
    frame = load_kpis(out)
    assert len(frame) == 4
    by = frame.set_index("label")
    assert (by.loc[["Bratislava", "Madrid", "Oslo"], "status"] == "ok").all()
    assert by.loc["Atlantiss", "status"] == "failed"
    assert "Atlantiss" in by.loc["Atlantiss", "error"]
    assert by.loc["Atlantiss", "error_type"] == "DataSourceError"
    assert by.loc["Madrid", "eur_total"] < 0  # a rule-based hour costs money
    assert set(frame["season"]) == {"summer"}
    assert frame["worker"].notna().all()
    # the same schema in every file, failed ones included: pandas reads the folder directly
    schemas = {str(pq.read_schema(f)) for f in (out / "kpis").glob("*.parquet")}
    assert len(schemas) == 1
    assert len(pd.read_parquet(out / "kpis")) == 4
    assert len(pd.read_parquet(out / "kpis.parquet")) == 4
    # DuckDB over the folder
    q = query_kpis(out, "SELECT label, eur_total FROM kpis WHERE status = 'ok' ORDER BY label")
    assert list(q["label"]) == ["Bratislava", "Madrid", "Oslo"]
    # trajectories of the finished scenarios
    assert len(list((out / "trajectories").glob("*.parquet"))) == 3
    report = (out / "report.md").read_text()
    for text in ("ghmpc sweep", "Failed scenarios", "Atlantiss", "casadi", "## Data sources",
                 "summary.png"):
        assert text in report, text
    assert (out / "summary.png").is_file()


@LOCAL
def test_resume_and_retry_on_an_existing_cluster(first_sweep, cluster):
    out, cfg_path = first_sweep
    from ghmpc.experiments.sweep import load_config

    cfg = load_config(cfg_path)
    frame = load_kpis(out).set_index("label")
    finished = frame["finished"].to_dict()
    redo = frame.loc["Oslo", "scenario_id"]
    (out / "kpis" / f"{redo}.parquet").unlink()  # as if the sweep had stopped before Oslo
    res = run_sweep(cfg, out, scheduler=cluster.scheduler_address)
    assert res.ran == [redo]
    assert len(res.skipped) == 3
    after = load_kpis(out).set_index("label")
    for label in ("Bratislava", "Madrid", "Atlantiss"):  # not redone, failed one not retried
        assert after.loc[label, "finished"] == finished[label]
    assert after.loc["Atlantiss", "attempt"] == 1
    # --retry-failed runs only the failed one again
    res = run_sweep(cfg, out, scheduler=cluster.scheduler_address, retry_failed=True)
    assert res.ran == [frame.loc["Atlantiss", "scenario_id"]] and res.failed == res.ran
    again = load_kpis(out).set_index("label")
    assert again.loc["Atlantiss", "attempt"] == 2
    assert again.loc["Bratislava", "finished"] == finished["Bratislava"]
