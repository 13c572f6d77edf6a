"""What a new user trips on at the command line (issue 33): foreign files under ``--out``, the
suggested ``--resume`` on a run's own folder, a closed pipe, one error style, things said
rather than done silently, units in ``--help``, and the calm wind of ``simulate``."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from ghmpc.cli import app

from .test_bad_inputs import OUT_COMMANDS, _args, _one_line_error

runner = CliRunner()
RUN = ["run", "--controller", "none", "--days", "0.05", "--dt", "300", "--offline"]
ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ 1. foreign files in --out
def _foreign_folder(tmp_path: Path) -> Path:
    """A folder of the user's own files, two of them named as a run's."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my report\n")
    (mine / "scenario.json").write_text('{"mine": true}\n')
    (mine / "notes.txt").write_text("my notes\n")
    return mine


def _snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): p.read_text() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("command", list(OUT_COMMANDS))
def test_out_with_foreign_files_is_refused(tmp_path, command):
    """``run`` replaced the user's report.md and scenario.json without a word."""
    mine = _foreign_folder(tmp_path)
    before = _snapshot(mine)
    res = runner.invoke(app, _args(OUT_COMMANDS[command], tmp_path, mine))
    _one_line_error(res, f"--out {mine}", "notes.txt")
    assert _snapshot(mine) == before


def test_a_marker_alone_does_not_make_foreign_files_ours(tmp_path):
    out = tmp_path / "run"
    assert runner.invoke(app, [*RUN, "--out", str(out)]).exit_code == 0
    (out / "thesis.docx").write_text("chapter 1")
    res = runner.invoke(app, [*RUN, "--out", str(out), "--overwrite"])
    _one_line_error(res, f"--out {out}", "thesis.docx")
    assert (out / "thesis.docx").read_text() == "chapter 1"


def test_a_folder_of_the_users_files_named_as_a_runs_is_foreign(tmp_path):
    """report.md and scenario.json are a run's names, but without run.json they are not ghmpc's."""
    mine = _foreign_folder(tmp_path)
    (mine / "notes.txt").unlink()
    res = runner.invoke(app, [*RUN, "--out", str(mine)])
    _one_line_error(res, f"--out {mine}", "report.md")
    assert (mine / "report.md").read_text() == "my report\n"


@pytest.mark.parametrize("command", ["run", "simulate", "data fetch", "league"])
def test_empty_out_is_refused(tmp_path, monkeypatch, command):
    """``--out ""`` wrote the run into the current directory."""
    monkeypatch.chdir(tmp_path)
    args = [a for a in OUT_COMMANDS[command]]
    for form in (["--out", ""], ["--out="]):
        res = runner.invoke(app, [*args, *form])
        _one_line_error(res, "--out", "empty")
    assert list(tmp_path.iterdir()) == []


def test_a_league_folder_is_written_again(tmp_path):
    """A league's folder (league.md and one run folder per controller) is ghmpc's own."""
    out = tmp_path / "league"
    args = ["league", "--controllers", "none", "--days", "0.05", "--dt", "300", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    res = runner.invoke(app, [*args, "--resume"])
    assert res.exit_code == 0, res.output


def test_a_stopped_experiments_folder_is_ghmpcs(tmp_path):
    """A table or an ablation stopped before its summary holds only its runs, whose run.json
    sits two folders down (``<controller>/<variant>/``): the folder is ghmpc's own, and the
    ablation's documented reuse of the table's runs (copied into ``nempc/<variant>``) works;
    a user's file beside them is still foreign."""
    from ghmpc.cli_common import foreign_entry

    run = tmp_path / "ablation" / "nempc" / "faithful"
    (run / "trajectory.parts").mkdir(parents=True)
    for name in ("run.json", "experiment.json", "kpis.json", "scenario.json"):
        (run / name).write_text("{}")
    (run / "trajectory.parts" / "part-00000.parquet").write_bytes(b"")
    assert foreign_entry(tmp_path / "ablation") is None
    (tmp_path / "ablation" / "todo.txt").write_text("mine")
    assert foreign_entry(tmp_path / "ablation") == tmp_path / "ablation" / "todo.txt"


# ------------------------------------------------------- 2. the suggested --resume on its folder
@pytest.mark.parametrize("variant", ["corrected", "faithful"])
def test_resume_from_the_runs_own_scenario_file(tmp_path, variant):
    """``run --scenario DIR/scenario.json --out DIR --resume`` answered "the checkpoint belongs
    to another run": run.json kept calm_wind_floor as given (null), scenario.json resolved."""
    out = tmp_path / "run"
    res = runner.invoke(app, [*RUN, "--variant", variant, "--out", str(out)])
    assert res.exit_code == 0, res.output
    kpis = json.loads((out / "kpis.json").read_text())
    res = runner.invoke(app, ["run", "--scenario", str(out / "scenario.json"), "--out", str(out),
                              "--resume"])
    assert res.exit_code == 0, res.output
    assert json.loads((out / "kpis.json").read_text())["total"] == kpis["total"]
    key = json.loads((out / "run.json").read_text())["run_key"]
    scenario = json.loads((out / "scenario.json").read_text())
    assert key["calm_wind_floor"] == scenario["calm_wind_floor"] is not None


def test_resume_a_league_column_from_its_scenario_file(tmp_path):
    """``make run`` (a league with --jit): each controller's folder resumes from its own
    scenario.json, which keeps jit as given (true) where no MPC compiles anything."""
    out = tmp_path / "league"
    res = runner.invoke(app, ["league", "--controllers", "none,rule", "--days", "0.05", "--dt",
                              "300", "--jit", "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("none", "rule"):
        assert json.loads((out / name / "scenario.json").read_text())["jit"] is True
        res = runner.invoke(app, ["run", "--scenario", str(out / name / "scenario.json"),
                                  "--out", str(out / name), "--resume"])
        assert res.exit_code == 0, res.output


def test_a_checkpoint_keyed_on_the_settings_as_given_still_resumes(tmp_path):
    """Folders written before the key held resolved values (calm_wind_floor null) resume."""
    import numpy as np

    from ghmpc.control.closed_loop import key_hash

    out = tmp_path / "run"
    assert runner.invoke(app, [*RUN, "--out", str(out)]).exit_code == 0
    info = json.loads((out / "run.json").read_text())
    legacy = {**info["run_key"], "calm_wind_floor": None}
    assert key_hash(legacy) != info["run_hash"]
    with np.load(out / "checkpoint.npz") as npz:
        data = dict(npz)
    data["run_hash"] = np.array(key_hash(legacy))
    np.savez(out / "checkpoint.npz", **data)
    (out / "run.json").write_text(json.dumps({**info, "run_key": legacy,
                                              "run_hash": key_hash(legacy)}))
    res = runner.invoke(app, [*RUN, "--out", str(out), "--resume"])
    assert res.exit_code == 0, res.output


def test_refused_resume_names_the_settings_that_differ(tmp_path):
    out = tmp_path / "run"
    assert runner.invoke(app, [*RUN, "--out", str(out)]).exit_code == 0
    res = runner.invoke(app, [*RUN, "--seed-weight", "60", "--dt", "240", "--out", str(out),
                              "--resume"])
    _one_line_error(res, "seed_weight: 500.0 there, 60.0 now", "dt: 300.0 there, 240.0 now",
                    "--overwrite")


# ----------------------------------------------------------------------------- 3. closed pipe
def test_a_closed_pipe_does_not_kill_the_run(tmp_path):
    """``ghmpc run ... 2>&1 | head -1`` exited 1 with no message and left only run.json."""
    out = tmp_path / "run"
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first line
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "GHMPC_CACHE_DIR": str(tmp_path / "c")}
    proc = subprocess.run(
        [sys.executable, "-c", "from ghmpc.cli import main; main()", *RUN, "--out", str(out)],
        stdout=write_end, stderr=write_end, env=env, timeout=600, check=False)
    os.close(write_end)
    assert proc.returncode == 0
    assert (out / "kpis.json").is_file() and (out / "report.md").is_file()


# --------------------------------------------------------------------------- 4. one error style
@pytest.mark.parametrize(("args", "parts"), [
    pytest.param([*RUN, "--days", "abc"], ["--days", "'abc'", "number"], id="type error"),
    pytest.param([*RUN, "--foo", "1"], ["--foo", "--forecast"], id="unknown option"),
    pytest.param([*RUN, "--horizn", "5"], ["--horizn", "--horizon"], id="misspelt option"),
    pytest.param(["simulate", "--inputs", "1,2", "--days", "0.05"], ["4 values", "'1,2'"],
                 id="simulate inputs"),
    pytest.param(["data", "fetch", "--start", "2024-10-11"], ["--place"], id="missing option"),
])
def test_usage_errors_are_one_line(tmp_path, args, parts):
    """They came in a 5-6-line Typer box."""
    out = tmp_path / "out"
    res = runner.invoke(app, [*args, "--out", str(out)])
    _one_line_error(res, *parts)
    assert "Possible options: --out" not in res.output
    assert not out.exists()


def test_missing_scenario_file_is_one_line_without_errno(tmp_path):
    missing = tmp_path / "nope.json"
    res = runner.invoke(app, ["run", "--scenario", str(missing), "--out", str(tmp_path / "o")])
    _one_line_error(res, str(missing), "no such file")
    assert "Errno" not in res.output and res.output.count(str(missing)) == 1


def test_yaml_scenario_is_refused_by_name(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text("days: 1\n")
    res = runner.invoke(app, ["run", "--scenario", str(scenario), "--out", str(tmp_path / "o")])
    _one_line_error(res, str(scenario), ".yaml", "JSON", "TOML")
    assert "Expecting value" not in res.output


def test_fetch_of_an_unknown_place_exits_2_and_leaves_no_folder(tmp_path):
    out = tmp_path / "data"
    res = runner.invoke(app, ["data", "fetch", "--place", "Qwxzvillekq", "--start", "2024-10-11",
                              "--offline", "--out", str(out)])
    _one_line_error(res, "Qwxzvillekq")
    assert not out.exists()


def test_table_with_zero_days_errors_before_announcing(tmp_path):
    res = runner.invoke(app, ["reproduce", "table", "--days", "0", "--workers", "0",
                              "--out", str(tmp_path / "t")])
    _one_line_error(res, "days")
    assert "runs of" not in res.output


# ------------------------------------------------------------------------ 5. said, not silent
def _warnings(caplog) -> list[str]:
    """The warnings logged (the CLI's logging set-up writes them to stderr; under pytest its
    capture takes them)."""
    return [f"{r.name}: {r.getMessage()}" for r in caplog.records if r.levelno == logging.WARNING]


def test_a_fuzzy_place_match_is_printed(tmp_path, caplog):
    """The geocoding API answers "Bratislav" with Bratislava: it was said only in kpis.json."""
    import responses

    from ghmpc.data.geocoding import build_request

    payload = json.loads((ROOT / "tests/data/payloads/geocoding_bratislava.json").read_text())
    with responses.RequestsMock(assert_all_requests_are_fired=False) as rsps:
        rsps.add(responses.GET, build_request("Bratislav")[0], json=payload)
        res = runner.invoke(app, ["data", "fetch", "--place", "Bratislav", "--start",
                                  "2024-10-11", "--days", "1", "--out", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    said = [ln for ln in _warnings(caplog) if "'Bratislav'" in ln]
    assert any("Bratislava, SK" in ln and "closest match" in ln for ln in said), said


def test_resume_on_a_missing_folder_says_it_starts_afresh(tmp_path):
    out = tmp_path / "never"
    res = runner.invoke(app, [*RUN, "--out", str(out), "--resume"])
    assert res.exit_code == 0, res.output
    assert f"nothing to resume in {out}" in " ".join(res.stderr.split())
    assert "fresh run" in res.stderr


def test_league_resume_on_a_missing_folder_says_it_per_controller(tmp_path):
    out = tmp_path / "never"
    res = runner.invoke(app, ["league", "--controllers", "none,rule", "--days", "0.05", "--dt",
                              "300", "--resume", "--out", str(out)])
    assert res.exit_code == 0, res.output
    said = " ".join(res.stderr.split())
    for name in ("none", "rule"):
        assert f"nothing to resume in {out / name}" in said


def test_unknown_ghmpc_jit_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("GHMPC_JIT", "maybe")
    res = runner.invoke(app, [*RUN, "--out", str(tmp_path / "o")])
    _one_line_error(res, "GHMPC_JIT", "'maybe'", "0", "1")
    assert not (tmp_path / "o").exists()


def test_an_offline_fetch_says_one_line_per_source(tmp_path, monkeypatch, caplog):
    """No network: 13 urllib3 retry warnings came before the fallback."""
    import urllib3.connection
    import urllib3.util.retry
    from urllib3.exceptions import NewConnectionError

    def refuse(self):
        raise NewConnectionError(self, "no network")

    monkeypatch.setattr(urllib3.connection.HTTPConnection, "_new_conn", refuse)
    monkeypatch.setattr(urllib3.util.retry.Retry, "sleep", lambda self, response=None: None)
    res = runner.invoke(app, ["data", "fetch", "--place", "Bratislava", "--start", "2024-10-11",
                              "--days", "1", "--out", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    warnings = _warnings(caplog)
    assert not [ln for ln in warnings if "urllib3" in ln or "Retrying" in ln], warnings
    assert 1 <= len(warnings) <= 4, warnings  # geocoding, weather, carbon, prices


# ------------------------------------------------------------------------- 6. units in --help
@pytest.mark.parametrize(("command", "units"), [
    (["run"], ["[days]", "[s]", "[m]", "[g/m²]", "[steps]"]),
    (["simulate"], ["[days]", "[s]", "[m]", "[g/m²]"]),
    (["sweep"], ["[base]", "[grid]"]),
    (["reproduce", "table"], ["[days]", "[s]"]),
    (["data", "fetch"], ["[d]"]),
])
def test_help_keeps_its_units(command, units):
    res = runner.invoke(app, [*command, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    for unit in units:
        assert unit in res.output, (unit, res.output)


@pytest.mark.parametrize("command", [["run"], ["league"]])
def test_help_gives_the_paper_presets_values_beside_the_defaults(command):
    """The settings an economics preset sets show what ``--economics paper`` makes of them,
    not only the market's default (a paper run takes the preset's, not the number shown)."""
    from ghmpc.control.presets import PRESETS

    res = runner.invoke(app, [*command, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    market, paper = PRESETS["market"], PRESETS["paper"]
    assert f"(default: {market.lettuce_price}; {paper.lettuce_price} with --economics paper)" in text
    assert f"(default: {market.rh_max}; {paper.rh_max} with --economics paper)" in text
    # a setting no preset touches shows its default alone
    assert "(default: 30.0)" in text and "30.0; " not in text


# ------------------------------------------------------------- 8. simulate through calm wind
def test_faithful_simulate_runs_through_a_calm_day(tmp_path):
    """21 June 2024 of the offline weather has a zero-wind sample; the faithful model's leakage
    fails there (CV_CONV_FAILURE) unless the wind is floored, as scenario runs do."""
    out = tmp_path / "sim"
    res = runner.invoke(app, ["simulate", "--variant", "faithful", "--offline",
                              "--start", "2024-06-21T00:00:00Z", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "calm wind raised to 0.1" in res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["calm_wind_floor"] == pytest.approx(0.1)
    assert any("calm wind raised" in n for n in summary["notes"])
