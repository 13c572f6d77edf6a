"""Grid carbon intensity [gCO2eq/kWh]: ElectricityMaps, UK Carbon Intensity API, yearly table.

Sources
-------
* **ElectricityMaps v3** (``https://api.electricitymap.org/v3/carbon-intensity/latest|history|forecast``,
  by ``zone=`` or ``lat=``/``lon=``, header ``auth-token`` from ``$ELECTRICITYMAPS_TOKEN``):
  ``history`` covers the last 24 hours, ``forecast`` the next hours (plan dependent), ``latest``
  the current hour. Lifecycle emission factors.
* **UK Carbon Intensity API** (``https://api.carbonintensity.org.uk/intensity/{from}/{to}``, no
  token, National Energy System Operator, CC BY 4.0) for Great Britain, half-hourly, 2017-09
  onwards and about two days ahead; the "actual" value is used where it exists, else the
  "forecast". Requests are split into pieces of at most 14 days.
* **Yearly table** ``tables/carbon_intensity_yearly.csv``: yearly averages per country after
  Ember / Our World in Data (CC BY 4.0), with a world-average row (``WORLD``) for countries not
  in the table; see ``carbon_intensity_yearly.json`` for source and accuracy.

Carbon frames: a tz-aware UTC index of whole hours and one column ``carbon_intensity``
[gCO2eq/kWh]; the value stamped ``t`` is the mean over ``[t, t + 1 h)``.
"""

from __future__ import annotations

import json
import logging
import os
from functools import lru_cache
from importlib import resources
from typing import Any, Literal

import pandas as pd
import requests

from ghmpc.data.http import Fetched, full_url, get_json, utc_now
from ghmpc.data.location import Location
from ghmpc.data.prices import check_period, hourly_grid
from ghmpc.errors import DataSourceError, ParameterError

log = logging.getLogger(__name__)

TOKEN_ENV = "ELECTRICITYMAPS_TOKEN"
ELECTRICITYMAPS_URL = "https://api.electricitymap.org/v3/carbon-intensity"
ELECTRICITYMAPS_NAME = "ElectricityMaps API v3"
ELECTRICITYMAPS_LICENCE = "ElectricityMaps API terms of use (see electricitymaps.com)"
UK_URL = "https://api.carbonintensity.org.uk/intensity"
UK_NAME = "UK Carbon Intensity API (NESO)"
UK_LICENCE = "CC BY 4.0, National Energy System Operator (carbonintensity.org.uk)"
#: Longest period of one UK Carbon Intensity request. [d]
UK_MAX_DAYS = 14
#: How far back ElectricityMaps' history endpoint reaches. [h]
HISTORY_HOURS = 24
#: How far ahead the ElectricityMaps forecast is assumed to reach at most. [h]
FORECAST_HOURS = 72
WORLD = "WORLD"
OFFLINE_SOURCE_NAME = (
    "ghmpc yearly carbon-intensity table (tables/carbon_intensity_yearly.csv, after Ember / "
    "Our World in Data)"
)
COLUMN = "carbon_intensity"

Endpoint = Literal["latest", "history", "forecast"]


# ---------------------------------------------------------------------------- ElectricityMaps
def build_electricitymaps_request(
    endpoint: Endpoint, *, location: Location | None = None, zone: str | None = None
) -> tuple[str, dict[str, Any]]:
    """URL and query parameters of an ElectricityMaps carbon-intensity request (pure).

    Parameters
    ----------
    endpoint
        ``"latest"``, ``"history"`` or ``"forecast"``.
    location
        Place, sent as ``lat``/``lon`` (rounded to 3 decimals) when no ``zone`` is given.
    zone
        ElectricityMaps zone key, e.g. ``"SK"``, ``"DK-DK1"``.

    The token is not part of the request built here; :func:`fetch_electricitymaps` adds it as
    a header.
    """
    if endpoint not in ("latest", "history", "forecast"):
        raise ParameterError("endpoint", endpoint, "'latest', 'history' or 'forecast'")
    if zone:
        params: dict[str, Any] = {"zone": str(zone)}
    elif location is not None:
        params = {"lat": round(location.latitude, 3), "lon": round(location.longitude, 3)}
    else:
        raise ParameterError("zone", zone, "a zone key or a location")
    return f"{ELECTRICITYMAPS_URL}/{endpoint}", params


def parse_electricitymaps(payload: Any) -> pd.DataFrame:
    """Carbon frame from an ElectricityMaps answer of any of the three endpoints (pure).

    ``latest`` gives one row; ``history`` and ``forecast`` their lists. Stamps are the start of
    each hour, values [gCO2eq/kWh]; rows without a value are dropped.

    Raises
    ------
    DataSourceError
        When the answer has no usable value.
    """
    if not isinstance(payload, dict):
        raise DataSourceError(f"{ELECTRICITYMAPS_NAME}: answer is not a JSON object")
    if "history" in payload:
        entries = payload["history"]
    elif "forecast" in payload:
        entries = payload["forecast"]
    elif "data" in payload:
        entries = payload["data"]
    elif "carbonIntensity" in payload:
        entries = [payload]
    else:
        message = (
            payload.get("message") or payload.get("error") or "no carbon intensity in the answer"
        )
        raise DataSourceError(f"{ELECTRICITYMAPS_NAME}: {message}")
    if not isinstance(entries, list):
        raise DataSourceError(f"{ELECTRICITYMAPS_NAME}: the answer's list is malformed")
    stamps, values = [], []
    for e in entries:
        if not isinstance(e, dict) or e.get("carbonIntensity") is None or not e.get("datetime"):
            continue
        stamps.append(e["datetime"])
        values.append(e["carbonIntensity"])
    if not stamps:
        raise DataSourceError(f"{ELECTRICITYMAPS_NAME}: the answer holds no carbon-intensity value")
    try:
        idx = pd.to_datetime(stamps, utc=True, format="ISO8601")
        vals = pd.to_numeric(pd.Series(values), errors="raise").to_numpy(float)
    except (TypeError, ValueError) as exc:
        raise DataSourceError(f"{ELECTRICITYMAPS_NAME}: unreadable values ({exc})") from exc
    frame = pd.DataFrame({COLUMN: vals}, index=pd.DatetimeIndex(idx, name="time")).sort_index()
    frame = frame[~frame.index.duplicated(keep="first")]
    if (frame[COLUMN] < 0).any() or (frame[COLUMN] > 2000).any():
        raise DataSourceError(
            f"{ELECTRICITYMAPS_NAME}: carbon intensity outside [0, 2000] gCO2eq/kWh"
        )
    return frame


def fetch_electricitymaps(
    endpoint: Endpoint,
    session: requests.Session,
    *,
    location: Location | None = None,
    zone: str | None = None,
) -> tuple[Any, bool, str]:
    """Send an ElectricityMaps request with the token from ``$ELECTRICITYMAPS_TOKEN``.

    Returns
    -------
    ``(payload, from_cache, url)``; the URL holds no token (it travels in a header).

    Raises
    ------
    DataSourceError
        When the token is not set, or the request fails.
    """
    token = os.environ.get(TOKEN_ENV, "").strip()
    if not token:
        raise DataSourceError(
            f"{TOKEN_ENV} is not set; get an ElectricityMaps API token and export it"
        )
    url, params = build_electricitymaps_request(endpoint, location=location, zone=zone)
    payload, from_cache = get_json(
        session, url, params, source_name=ELECTRICITYMAPS_NAME, headers={"auth-token": token}
    )
    return payload, from_cache, full_url(url, params)


def get_electricitymaps(
    start: Any,
    end: Any,
    location: Location,
    session: requests.Session,
    *,
    zone: str | None = None,
    now: Any = None,
) -> tuple[pd.DataFrame, Fetched]:
    """Hourly carbon intensity from ElectricityMaps for the part of ``[start, end]`` that its
    history (last 24 h) and forecast endpoints cover (not filled to the period).

    Raises
    ------
    DataSourceError
        When the period lies wholly outside ``[now - 24 h, now + 72 h]``, the token is missing,
        or a request fails.
    """
    s, e = check_period(start, end)
    n = pd.Timestamp(utc_now() if now is None else now)
    n = n.tz_localize("UTC") if n.tz is None else n.tz_convert("UTC")
    if e < n - pd.Timedelta(hours=HISTORY_HOURS) or s > n + pd.Timedelta(hours=FORECAST_HOURS):
        raise DataSourceError(
            f"{ELECTRICITYMAPS_NAME}: {s:%Y-%m-%d %H:%M} .. {e:%Y-%m-%d %H:%M}Z is outside what the "
            f"history and forecast endpoints cover (the last {HISTORY_HOURS} h and the next hours)"
        )
    parts, urls, cached = [], [], []
    endpoints: list[Endpoint] = []
    if s < n:
        endpoints.append("history")
    if e > n:
        endpoints.append("forecast")
    for ep in endpoints:
        payload, from_cache, url = fetch_electricitymaps(ep, session, location=location, zone=zone)
        parts.append(parse_electricitymaps(payload))
        urls.append(url)
        cached.append(from_cache)
    frame = pd.concat(parts).sort_index()
    frame = frame[~frame.index.duplicated(keep="first")]
    frame = frame[COLUMN].resample("h").mean().dropna().to_frame(COLUMN)
    frame.attrs = {"source": ELECTRICITYMAPS_NAME}
    return frame, Fetched(
        ELECTRICITYMAPS_NAME,
        urls[0],
        all(cached),
        ELECTRICITYMAPS_LICENCE,
        (f"endpoints: {', '.join(endpoints)}",),
    )


def get_latest(
    location: Location, session: requests.Session, *, zone: str | None = None
) -> tuple[float, pd.Timestamp]:
    """Current carbon intensity [gCO2eq/kWh] and its hour from ElectricityMaps ``latest``."""
    payload, _, _ = fetch_electricitymaps("latest", session, location=location, zone=zone)
    frame = parse_electricitymaps(payload)
    return float(frame[COLUMN].iloc[-1]), frame.index[-1]


# ---------------------------------------------------------------------------- UK Carbon Intensity
def build_uk_request(start: Any, end: Any) -> tuple[str, dict[str, Any]]:
    """URL of a UK Carbon Intensity request for ``[start, end]`` (pure; at most 14 days)."""
    s, e = check_period(start, end)
    if e - s > pd.Timedelta(days=UK_MAX_DAYS):
        raise ParameterError(
            "end", str(e), f"at most {UK_MAX_DAYS} days after start for one request"
        )
    return f"{UK_URL}/{s:%Y-%m-%dT%H:%MZ}/{e:%Y-%m-%dT%H:%MZ}", {}


def parse_uk(payload: Any) -> pd.DataFrame:
    """Half-hourly carbon frame from a UK Carbon Intensity answer (pure): stamps are each
    block's ``from``; the value is ``actual`` where given, else ``forecast``.

    Raises
    ------
    DataSourceError
        When the answer is an error or holds no value.
    """
    if not isinstance(payload, dict):
        raise DataSourceError(f"{UK_NAME}: answer is not a JSON object")
    if "error" in payload:
        err = payload["error"]
        msg = err.get("message") if isinstance(err, dict) else err
        raise DataSourceError(f"{UK_NAME} reported an error: {msg}")
    data = payload.get("data")
    if not isinstance(data, list):
        raise DataSourceError(f"{UK_NAME}: answer has no 'data' list")
    stamps, values = [], []
    for block in data:
        if not isinstance(block, dict):
            continue
        intensity = block.get("intensity") or {}
        value = intensity.get("actual")
        if value is None:
            value = intensity.get("forecast")
        if value is None or not block.get("from"):
            continue
        stamps.append(block["from"])
        values.append(value)
    if not stamps:
        raise DataSourceError(f"{UK_NAME}: the answer holds no carbon-intensity value")
    try:
        idx = pd.to_datetime(stamps, utc=True, format="ISO8601")
    except (TypeError, ValueError) as exc:
        raise DataSourceError(f"{UK_NAME}: unreadable time stamps ({exc})") from exc
    frame = pd.DataFrame(
        {COLUMN: pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(float)},
        index=pd.DatetimeIndex(idx, name="time"),
    ).sort_index()
    return frame[~frame.index.duplicated(keep="first")].dropna()


def get_uk(start: Any, end: Any, session: requests.Session) -> tuple[pd.DataFrame, Fetched]:
    """Hourly carbon intensity for Great Britain from the UK Carbon Intensity API (not filled)."""
    s, e = check_period(start, end)
    s, e = s.floor("h"), e.ceil("h")
    parts, cached, first_url = [], [], None
    t = s
    while t < e:
        t_next = min(t + pd.Timedelta(days=UK_MAX_DAYS), e)
        url, params = build_uk_request(t, t_next)
        payload, from_cache = get_json(session, url, params, source_name=UK_NAME)
        parts.append(parse_uk(payload))
        cached.append(from_cache)
        first_url = first_url or url
        t = t_next
    frame = pd.concat(parts).sort_index()
    frame = frame[~frame.index.duplicated(keep="first")]
    frame = frame[COLUMN].resample("h").mean().dropna().to_frame(COLUMN)
    frame.attrs = {"source": UK_NAME}
    return frame, Fetched(
        UK_NAME, first_url, all(cached), UK_LICENCE, ("half-hourly values averaged to hours",)
    )


# ---------------------------------------------------------------------------- yearly table
@lru_cache(maxsize=1)
def load_yearly_table() -> pd.DataFrame:
    """The table ``tables/carbon_intensity_yearly.csv`` (country, year, carbon_intensity, note)."""
    ref = resources.files("ghmpc.data").joinpath("tables", "carbon_intensity_yearly.csv")
    with ref.open("r", encoding="utf-8") as fh:
        return pd.read_csv(fh, comment="#", keep_default_na=False, na_values=[""])


@lru_cache(maxsize=1)
def yearly_table_info() -> dict[str, Any]:
    """The JSON sidecar of the yearly table (source, licence, accuracy)."""
    ref = resources.files("ghmpc.data").joinpath("tables", "carbon_intensity_yearly.json")
    return json.loads(ref.read_text(encoding="utf-8"))


def yearly_intensity(country: str, year: int) -> tuple[float, str, int]:
    """Yearly average carbon intensity of a country.

    Parameters
    ----------
    country
        ISO 3166-1 alpha-2 code; unknown (or empty) codes use the world average.
    year
        Wanted year; when the table lacks it, the latest earlier year is used, else the
        earliest year in the table.

    Returns
    -------
    ``(value [gCO2eq/kWh], country used, year used)``.
    """
    table = load_yearly_table()
    code = str(country or "").strip().upper()
    rows = table[table["country"] == code]
    if rows.empty:
        code = WORLD
        rows = table[table["country"] == WORLD]
    earlier = rows[rows["year"] <= int(year)]
    row = (
        earlier.loc[earlier["year"].idxmax()]
        if not earlier.empty
        else rows.loc[rows["year"].idxmin()]
    )
    return float(row["carbon_intensity"]), code, int(row["year"])


def default_carbon_intensity(start: Any, end: Any, country: str) -> tuple[pd.DataFrame, Fetched]:
    """Offline carbon frame: the yearly average of the country, constant over the period's hours.

    Returns
    -------
    ``(frame, fetched)``; ``fetched.notes`` says which country row and year were used, and
    whether the world average stood in for an unknown country.
    """
    grid = hourly_grid(start, end)
    value, used, year = yearly_intensity(country, grid[0].year)
    info = yearly_table_info()
    notes = [f"yearly average {value:g} gCO2eq/kWh of {used} in {year}, constant over the period"]
    if used == WORLD:
        notes.append(f"country {country or '(none)'!r} is not in the table: world average used")
    if year != grid[0].year:
        notes.append(f"the table has no {grid[0].year} value for {used}: {year} used")
    frame = pd.DataFrame({COLUMN: float(value)}, index=grid)
    source = OFFLINE_SOURCE_NAME
    frame.attrs = {"source": source}
    return frame, Fetched(source, None, False, str(info.get("licence", "CC BY 4.0")), tuple(notes))
