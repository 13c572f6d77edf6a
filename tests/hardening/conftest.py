"""Fixtures of the hardening tests: isolation from the developer's tokens and cache, a real
weather table to spoil, and helpers that check an error names field, value and range."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

#: A planted fake token: it must never show up in any output, log or cache.
FAKE_TOKEN = "hardening-FAKE-token-7f3a9c0d1e2b"


@pytest.fixture(autouse=True)
def _isolated(monkeypatch, tmp_path):
    """No token from the developer's environment, no cache in the home directory."""
    monkeypatch.delenv("ELECTRICITYMAPS_TOKEN", raising=False)
    monkeypatch.delenv("ENTSOE_TOKEN", raising=False)
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture(scope="session")
def weather_frame() -> pd.DataFrame:
    """Two days of the offline default weather (hourly, UTC), to be spoilt by the tests."""
    from ghmpc.data.offline import default_weather

    return default_weather("2024-10-11", "2024-10-13")


def write_csv(frame: pd.DataFrame, path: Path) -> Path:
    from ghmpc.data.weather import write_weather_csv

    write_weather_csv(frame, path)
    return path


def assert_names(message: str, *parts: str) -> None:
    """Every part (field, value, allowed range) appears in the message."""
    for part in parts:
        assert part in message, f"{part!r} not in {message!r}"
