"""Geocoding: Open-Meteo search, qualifiers, no result, offline table and fallback."""

from __future__ import annotations

import pytest
import requests
from responses import matchers

from ghmpc.data import geocoding, sources
from ghmpc.data.location import Location
from ghmpc.errors import DataSourceError, ParameterError

REQUIRED_PLACES = (
    "Bratislava Vienna Prague Budapest Berlin Amsterdam Paris London Madrid Rome Warsaw "
    "Copenhagen Stockholm Oslo Helsinki Athens Lisbon Dublin Brussels Zurich Greensboro"
).split()


def test_build_request():
    url, params = geocoding.build_request("  Bratislava ")
    assert url == "https://geocoding-api.open-meteo.com/v1/search"
    assert params == {"name": "Bratislava", "count": 10, "language": "en", "format": "json"}
    assert geocoding.build_request("Greensboro, US", count=3)[1]["name"] == "Greensboro"


@pytest.mark.parametrize("bad", ["", " ", "X", None])
def test_bad_names(bad):
    with pytest.raises(ParameterError):
        geocoding.build_request(bad)


def test_search(session, mocked, payload):
    mocked.get(
        geocoding.SEARCH_URL,
        json=payload("geocoding_bratislava.json"),
        match=[
            matchers.query_param_matcher(
                {"name": "Bratislava", "count": "10", "language": "en", "format": "json"}
            )
        ],
    )
    loc, fetched = geocoding.search("Bratislava", session)
    assert loc == Location(48.14816, 17.10674, 152.0, "Bratislava", "Europe/Bratislava", "SK")
    assert fetched.source == "Open-Meteo geocoding API" and not fetched.from_cache


@pytest.mark.parametrize(
    ("query", "lat", "tz"),
    [
        ("Greensboro", 36.07264, "America/New_York"),
        ("Greensboro, US", 36.07264, "America/New_York"),
        ("Greensboro, Alabama", 32.70415, "America/Chicago"),
    ],
)
def test_parse_qualifier(payload, query, lat, tz):
    loc = geocoding.parse(payload("geocoding_greensboro.json"), query)[0]
    assert (loc.latitude, loc.timezone, loc.country) == (lat, tz, "US")


def test_no_result(payload):
    with pytest.raises(DataSourceError, match=r"no place named 'Atlantis' found.*spelling"):
        geocoding.parse(payload("geocoding_empty.json"), "Atlantis")
    with pytest.raises(DataSourceError, match=r"no place named 'Greensboro' in 'FR' found"):
        geocoding.parse(payload("geocoding_greensboro.json"), "Greensboro, FR")


def test_offline_table_has_the_required_places():
    names = geocoding.known_places()
    for place in REQUIRED_PLACES:
        assert place in names
    assert len(names) >= 40
    table = geocoding.load_places()
    assert table["country"].str.fullmatch(r"[A-Z]{2}").all()
    for row in table.itertuples():
        Location(row.latitude, row.longitude, row.altitude, row.name, row.timezone, row.country)
    g = geocoding.lookup_offline("Greensboro")
    assert (g.latitude, g.longitude, g.altitude, g.timezone, g.country) == (
        36.1,
        -79.95,
        273.0,
        "America/New_York",
        "US",
    )


@pytest.mark.parametrize(
    ("query", "name"),
    [("wien", "Vienna"), ("Zürich", "Zurich"), ("ZURICH", "Zurich"), ("Praha, CZ", "Prague")],
)
def test_offline_lookup_aliases_and_accents(query, name):
    assert geocoding.lookup_offline(query).name == name


def test_offline_unknown_lists_known_places():
    with pytest.raises(DataSourceError, match=r"offline place table; it knows .*Bratislava"):
        geocoding.lookup_offline("Atlantis")


def test_sources_geocode_falls_back_when_unreachable(session, mocked):
    mocked.get(geocoding.SEARCH_URL, body=requests.exceptions.ConnectionError("no network"))
    loc, meta = sources.geocode("Bratislava", session=session)
    assert loc.country == "SK" and loc.name == "Bratislava"
    assert meta.fallback_used and meta.kind == "offline default"
    assert "cannot connect" in meta.fallback_reason
    assert "places.csv" in meta.source


def test_sources_geocode_no_place_is_an_error(session, mocked, payload):
    mocked.get(geocoding.SEARCH_URL, json=payload("geocoding_empty.json"))
    with pytest.raises(DataSourceError, match="no place named 'Bratislavx' found"):
        sources.geocode("Bratislavx", session=session)


def test_sources_geocode_live_then_cache(session, mocked, payload):
    mocked.get(geocoding.SEARCH_URL, json=payload("geocoding_bratislava.json"))
    _, m1 = sources.geocode("Bratislava", session=session)
    _, m2 = sources.geocode("Bratislava", session=session)
    assert (m1.kind, m1.cache_hit, m2.kind, m2.cache_hit) == ("live", False, "cache", True)
    assert m1.url.startswith("https://geocoding-api.open-meteo.com/v1/search?name=Bratislava")


def test_sources_geocode_offline_touches_no_network(mocked):
    loc, meta = sources.geocode("Oslo", offline=True)
    assert loc.country == "NO" and meta.fallback_reason == "offline mode requested"
    assert len(mocked.calls) == 0
