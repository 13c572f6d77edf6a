"""Shared pieces of the app tests: the script path, an AppTest factory, a live app server."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ghmpc.app.server import serve_app

SRC = Path(__file__).resolve().parents[2] / "src"
MAIN = SRC / "ghmpc" / "app" / "main.py"
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"


def unusual_settings(**changes: Any) -> Any:
    """A scenario in which every field the app shows differs from its default (and one the app
    does not show, ``corrections``), for round trips through the widgets."""
    from ghmpc.scenario.settings import RunSettings

    values: dict[str, Any] = dict(
        controller="rule", days=2.5, dt=240, horizon=12, start="2024-03-02T06:00:00Z",
        co2_cost=False, shape="lean_to", length=31, width=9, wall_height=3.5, roof_tilt=22,
        azimuth=200, place="Vienna", offline=True, seed_weight=70, lettuce_price=0.0061,
        social_cost_co2=2e-4, price_override=0.3, co2_max=1000, t_air_min=12, t_air_max=28,
        rh_max=85, limit_cost=False, price_air_low=1.5, price_air_high=2.5,
        price_co2_high=0.3, price_rh_high=0.07, actuator_scale=(1.5, 0.0, 1.0, 0.5),
        economics="market", heat_source="heat_pump",  # and market's co2_dosing_stop
        corrections="stomatal_resistance_vanthoor")
    return RunSettings(**{**values, **changes})


@pytest.fixture(autouse=True)
def app_data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test's app data (run folders, uploads) in its own temporary folder; the AppTest
    pages run their jobs in the in-process thread pool (``GHMPC_APP_POOL=threads``, two
    threads), so that a test may patch what a run calls. The live server of the e2e test uses
    the default dask pool."""
    folder = tmp_path / "app-data"
    monkeypatch.setenv("GHMPC_APP_DIR", str(folder))
    monkeypatch.setenv("GHMPC_APP_POOL", "threads")
    monkeypatch.setenv("GHMPC_APP_WORKERS", "2")
    for name in ("SCHEDULER", "MAX_JOBS", "MAX_RESULTS", "MAX_DAYS", "KEEP_DAYS", "NICE",
                 "MAX_CLIENT_JOBS", "MAX_QUEUE", "MAX_COST", "MAX_RUN_MIN", "UPLOAD_MB",
                 "DISK_MB"):
        monkeypatch.delenv("GHMPC_APP_" + name, raising=False)
    return folder


@pytest.fixture
def at() -> Any:
    """A new page of the app (``AppTest``), run once without an exception."""
    import streamlit as st
    from streamlit.testing.v1 import AppTest

    from ..waiting import HUNG_S

    # the page's caches (geocoding; the preview, figures and tables) are process-wide
    st.cache_data.clear()
    st.cache_resource.clear()
    app = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    app.run()
    assert not app.exception, [e.value for e in app.exception]
    return app


@pytest.fixture(scope="module")
def served_app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    """``ghmpc app`` of this checkout (``src`` first on its PYTHONPATH) on a free port of
    127.0.0.1, one per test module; yields its URL and its data folder (``GHMPC_APP_DIR``,
    ``<tmp>/app-data``), stops it afterwards."""
    tmp_path = tmp_path_factory.mktemp("app-server")
    env = {**os.environ, "HOME": str(tmp_path), "STREAMLIT_BROWSER_GATHER_USAGE_STATS": "false",
           "GHMPC_APP_DIR": str(tmp_path / "app-data"), "GHMPC_APP_POOL": "dask",
           "GHMPC_APP_WORKERS": "2",
           "PYTHONPATH": os.pathsep.join([str(SRC), *filter(None, [os.environ.get("PYTHONPATH")])])}
    with (tmp_path / "app.log").open("wb") as log, \
            serve_app(env, tmp_path, log, stop_timeout=15) as app:
        yield app.url, tmp_path / "app-data"


@pytest.fixture(scope="module")
def app_server(served_app: tuple[str, Path]) -> str:
    """The URL of :func:`served_app`."""
    return served_app[0]
