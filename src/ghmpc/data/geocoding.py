"""Place names to :class:`~ghmpc.data.location.Location`: Open-Meteo geocoding, offline table.

Online: ``https://geocoding-api.open-meteo.com/v1/search?name=...&count=...&language=en&format=json``
(data from GeoNames, CC BY 4.0). The most relevant result (Open-Meteo ranks by population) is
taken; a name like ``"Greensboro, US"`` or ``"Greensboro, North Carolina"`` keeps only results
whose country code, country or first-level region matches the part after the comma.

Offline: ``tables/places.csv`` ships about 45 well-known cities (approximate centre
coordinates); :mod:`ghmpc.data.sources` uses it when the API cannot be reached.
"""

from __future__ import annotations

import unicodedata
from functools import lru_cache
from importlib import resources
from typing import Any

import pandas as pd
import requests

from ghmpc.data.http import Fetched, full_url, get_json
from ghmpc.data.location import Location
from ghmpc.errors import DataSourceError, ParameterError

SEARCH_URL = "https://geocoding-api.open-meteo.com/v1/search"
SOURCE_NAME = "Open-Meteo geocoding API"
LICENCE = "CC BY 4.0, Open-Meteo.com geocoding (place data from GeoNames, CC BY 4.0)"
OFFLINE_SOURCE_NAME = "ghmpc offline place table (tables/places.csv)"
OFFLINE_LICENCE = "ghmpc (MIT); approximate coordinates from general knowledge"


def split_name(query: str) -> tuple[str, str | None]:
    """Split ``"Name, qualifier"`` into the name and the qualifier (country code, country or
    region), stripping white space; validates the name.

    Raises
    ------
    ParameterError
        When the name is empty or has fewer than 2 characters.
    """
    if not isinstance(query, str):
        raise ParameterError("place", query, "a place name (text)")
    name, _, qualifier = query.partition(",")
    name = " ".join(name.split())
    qualifier = " ".join(qualifier.split()) or None
    if len(name) < 2:
        raise ParameterError(
            "place", query, "a place name of at least 2 characters, e.g. 'Bratislava'"
        )
    return name, qualifier


def build_request(name: str, count: int = 10) -> tuple[str, dict[str, Any]]:
    """URL and query parameters of a geocoding search (pure).

    Parameters
    ----------
    name
        Place name; a qualifier after a comma is not sent (see :func:`parse`).
    count
        Number of results asked for, 1..100.
    """
    place, _ = split_name(name)
    if not 1 <= int(count) <= 100:
        raise ParameterError("count", count, "an integer in [1, 100]")
    return SEARCH_URL, {"name": place, "count": int(count), "language": "en", "format": "json"}


def _fold(text: str) -> str:
    """Lower case without accents: 'Zürich' -> 'zurich'."""
    decomposed = unicodedata.normalize("NFKD", str(text))
    return "".join(c for c in decomposed if not unicodedata.combining(c)).casefold().strip()


def _matches(result: dict[str, Any], qualifier: str) -> bool:
    q = _fold(qualifier)
    fields = (result.get("country_code"), result.get("country"), result.get("admin1"))
    return any(f and _fold(f) == q for f in fields)


def parse(payload: Any, name: str) -> list[Location]:
    """Locations of a geocoding answer, best first (pure).

    Parameters
    ----------
    payload
        Decoded JSON of the search.
    name
        The query (``"Name"`` or ``"Name, qualifier"``), for the qualifier and error messages.

    Raises
    ------
    DataSourceError
        ``no place named 'X' found`` when the answer has no (matching) result, or when a result
        lacks coordinates.
    """
    place, qualifier = split_name(name)
    if not isinstance(payload, dict):
        raise DataSourceError(f"{SOURCE_NAME}: answer is not a JSON object")
    if payload.get("error"):
        raise DataSourceError(
            f"{SOURCE_NAME} reported an error: {payload.get('reason', 'no reason given')}"
        )
    results = payload.get("results") or []
    if qualifier:
        results = [r for r in results if isinstance(r, dict) and _matches(r, qualifier)]
    if not results:
        where = f" in {qualifier!r}" if qualifier else ""
        raise DataSourceError(
            f"no place named {place!r}{where} found; check the spelling, use the English or local "
            "name of a town (e.g. 'Bratislava'), or give a qualifier like 'Greensboro, US'"
        )
    out = []
    for r in results:
        try:
            out.append(
                Location(
                    latitude=float(r["latitude"]),
                    longitude=float(r["longitude"]),
                    altitude=float(r.get("elevation") or 0.0),
                    name=str(r.get("name", place)),
                    timezone=str(r.get("timezone") or "UTC"),
                    country=str(r.get("country_code") or "").upper(),
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DataSourceError(
                f"{SOURCE_NAME}: a result for {place!r} is malformed ({exc})"
            ) from exc
    return out


def search(name: str, session: requests.Session, *, count: int = 10) -> tuple[Location, Fetched]:
    """Geocode ``name`` online: the best :class:`Location` and where it came from.

    Raises
    ------
    DataSourceError
        When the API cannot be reached or fails, or knows no such place.
    """
    url, params = build_request(name, count)
    payload, from_cache = get_json(session, url, params, source_name=SOURCE_NAME)
    return parse(payload, name)[0], Fetched(SOURCE_NAME, full_url(url, params), from_cache, LICENCE)


@lru_cache(maxsize=1)
def load_places() -> pd.DataFrame:
    """The offline place table ``tables/places.csv`` (columns name, country, latitude,
    longitude, altitude, timezone, aliases)."""
    ref = resources.files("ghmpc.data").joinpath("tables", "places.csv")
    with ref.open("r", encoding="utf-8") as fh:
        table = pd.read_csv(fh, comment="#", dtype={"aliases": str}, keep_default_na=False)
    return table


def known_places() -> list[str]:
    """Names in the offline place table."""
    return list(load_places()["name"])


def lookup_offline(name: str) -> Location:
    """Find ``name`` (case- and accent-insensitive, aliases included) in the offline table.

    Raises
    ------
    DataSourceError
        When the table has no such place; the message lists what it has.
    """
    place, qualifier = split_name(name)
    key = _fold(place)
    for row in load_places().itertuples(index=False):
        names = [row.name, *[a for a in str(row.aliases).split("|") if a]]
        if key not in {_fold(n) for n in names}:
            continue
        if qualifier and _fold(qualifier) != _fold(row.country):
            continue
        return Location(
            latitude=float(row.latitude),
            longitude=float(row.longitude),
            altitude=float(row.altitude),
            name=str(row.name),
            timezone=str(row.timezone),
            country=str(row.country),
        )
    raise DataSourceError(
        f"no place named {place!r} in the offline place table; it knows "
        f"{', '.join(known_places())}. Go online, or pick one of these"
    )
