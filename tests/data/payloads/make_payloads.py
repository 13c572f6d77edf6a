"""Write the hand-made API payload fixtures of tests/data/payloads/.

The payloads follow the documented response shapes of each API, filled with synthetic,
smooth values (no recorded data, no tokens). Regenerate with

    .venv/bin/python tests/data/payloads/make_payloads.py

The Open-Meteo radiation values are exact preceding-interval means of the synthetic
"true" instantaneous curve :func:`true_ghi`, so the tests can check the interval-centre shift.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).parent
LAT, LON, ELEV = 48.15, 17.1, 140.0


def true_ghi(hours_utc: np.ndarray) -> np.ndarray:
    """Synthetic clear-day GHI [W/m²]: a half sine from 05:00 to 17:00 UTC, peak 600 W/m²."""
    h = np.mod(hours_utc, 24.0)
    return np.where((h > 5) & (h < 17), 600.0 * np.sin(np.pi * (h - 5) / 12), 0.0)


def _hours(idx: pd.DatetimeIndex) -> np.ndarray:
    t0 = idx[0].normalize()
    return (idx - t0).total_seconds().to_numpy() / 3600.0


def _block(idx: pd.DatetimeIndex, step_h: float, with_cloud: bool) -> dict:
    h = _hours(idx)
    # preceding-interval means of the true curve, by fine quadrature
    sub = np.linspace(-step_h, 0.0, 241)
    ghi = np.array([true_ghi(x + sub).mean() for x in h])
    block: dict = {"time": [t.strftime("%Y-%m-%dT%H:%M") for t in idx]}
    block["temperature_2m"] = np.round(12 + 5 * np.sin(2 * np.pi * (h - 9) / 24), 1).tolist()
    block["relative_humidity_2m"] = (
        np.round(75 - 15 * np.sin(2 * np.pi * (h - 9) / 24)).astype(int).tolist()
    )
    block["wind_speed_10m"] = np.round(3 + 1.5 * np.cos(2 * np.pi * h / 24), 2).tolist()
    block["shortwave_radiation"] = np.round(ghi, 1).tolist()
    block["direct_normal_irradiance"] = np.round(ghi * 1.1, 1).tolist()
    block["diffuse_radiation"] = np.round(ghi * 0.3, 1).tolist()
    if with_cloud:
        block["cloud_cover"] = np.round(40 + 30 * np.sin(2 * np.pi * h / 48)).astype(int).tolist()
    return block


def _units(with_cloud: bool) -> dict:
    u = {
        "time": "iso8601",
        "temperature_2m": "°C",
        "relative_humidity_2m": "%",
        "wind_speed_10m": "m/s",
        "shortwave_radiation": "W/m²",
        "direct_normal_irradiance": "W/m²",
        "diffuse_radiation": "W/m²",
    }
    if with_cloud:
        u["cloud_cover"] = "%"
    return u


def _head() -> dict:
    return {
        "latitude": LAT,
        "longitude": LON,
        "generationtime_ms": 0.61,
        "utc_offset_seconds": 0,
        "timezone": "GMT",
        "timezone_abbreviation": "GMT",
        "elevation": ELEV,
    }


def openmeteo(start: str, end_date: str, *, quarter: bool, null_tail_h: int = 0) -> dict:
    hourly_idx = pd.date_range(start, pd.Timestamp(end_date) + pd.Timedelta(hours=23), freq="1h")
    out = _head()
    out["hourly_units"] = _units(True)
    out["hourly"] = _block(hourly_idx, 1.0, True)
    if null_tail_h:
        for k, v in out["hourly"].items():
            if k != "time":
                v[-null_tail_h:] = [None] * null_tail_h
    if quarter:
        q_idx = pd.date_range(
            start, pd.Timestamp(end_date) + pd.Timedelta(hours=23, minutes=45), freq="15min"
        )
        out["minutely_15_units"] = _units(False)
        out["minutely_15"] = _block(q_idx, 0.25, False)
    return out


def entsoe_day_ahead(start: str, hours: int) -> str:
    """ENTSO-E Publication_MarketDocument (A44, day-ahead prices) for SK, hourly, EUR/MWh:
    price of hour i = 80 + i."""
    end = (pd.Timestamp(start) + pd.Timedelta(hours=hours)).strftime("%Y-%m-%dT%H:%MZ")
    points = "".join(
        f"<Point><position>{i + 1}</position><price.amount>{80 + i:.2f}</price.amount></Point>"
        for i in range(hours)
    )
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        '<Publication_MarketDocument xmlns="urn:iec62325.351:tc57wg16:451-3:publicationdocument:7:3">\n'
        "<mRID>fixture</mRID><revisionNumber>1</revisionNumber><type>A44</type>\n"
        f"<period.timeInterval><start>{start}</start><end>{end}</end></period.timeInterval>\n"
        "<TimeSeries><mRID>1</mRID><businessType>A62</businessType>\n"
        '<in_Domain.mRID codingScheme="A01">10YSK-SEPS-----K</in_Domain.mRID>\n'
        '<out_Domain.mRID codingScheme="A01">10YSK-SEPS-----K</out_Domain.mRID>\n'
        "<currency_Unit.name>EUR</currency_Unit.name><price_Measure_Unit.name>MWH</price_Measure_Unit.name>\n"
        "<curveType>A01</curveType>\n"
        f"<Period><timeInterval><start>{start}</start><end>{end}</end></timeInterval>"
        f"<resolution>PT60M</resolution>\n{points}\n</Period>\n"
        "</TimeSeries></Publication_MarketDocument>\n"
    )


ENTSOE_NO_MATCHING_DATA = (
    '<?xml version="1.0" encoding="utf-8"?>\n'
    '<Acknowledgement_MarketDocument xmlns="urn:iec62325.351:tc57wg16:451-1:acknowledgementdocument:7:0">'
    "<mRID>fixture</mRID><Reason><code>999</code>"
    "<text>No matching data found for Data item Energy Prices [12.1.D]</text></Reason>"
    "</Acknowledgement_MarketDocument>\n"
)


def write(name: str, payload: object) -> None:
    (HERE / name).write_text(
        json.dumps(payload, ensure_ascii=False, indent=1) + "\n", encoding="utf-8"
    )


def main() -> None:
    # forecast: 2024-10-11 .. 2024-10-12 (tests pass now=2024-10-10T12:00Z)
    write("openmeteo_forecast.json", openmeteo("2024-10-11", "2024-10-12", quarter=True))
    write(
        "openmeteo_historical_forecast.json", openmeteo("2024-10-11", "2024-10-12", quarter=False)
    )
    write("openmeteo_archive.json", openmeteo("2024-10-11", "2024-10-12", quarter=False))
    write(
        "openmeteo_archive_lagging.json",
        openmeteo("2024-10-11", "2024-10-12", quarter=False, null_tail_h=20),
    )
    write(
        "openmeteo_error.json",
        {
            "error": True,
            "reason": "Parameter 'start_date' is out of allowed range from 2022-01-01 to 2026-12-30",
        },
    )

    write(
        "geocoding_bratislava.json",
        {
            "results": [
                {
                    "id": 3060972,
                    "name": "Bratislava",
                    "latitude": 48.14816,
                    "longitude": 17.10674,
                    "elevation": 152.0,
                    "feature_code": "PPLC",
                    "country_code": "SK",
                    "admin1_id": 3343955,
                    "timezone": "Europe/Bratislava",
                    "population": 423737,
                    "country_id": 3057568,
                    "country": "Slovakia",
                    "admin1": "Bratislava Region",
                }
            ],
            "generationtime_ms": 0.52,
        },
    )
    write(
        "geocoding_greensboro.json",
        {
            "results": [
                {
                    "id": 4469146,
                    "name": "Greensboro",
                    "latitude": 36.07264,
                    "longitude": -79.79198,
                    "elevation": 272.0,
                    "feature_code": "PPLA2",
                    "country_code": "US",
                    "timezone": "America/New_York",
                    "population": 299035,
                    "country": "United States",
                    "admin1": "North Carolina",
                },
                {
                    "id": 4061234,
                    "name": "Greensboro",
                    "latitude": 32.70415,
                    "longitude": -87.59585,
                    "elevation": 67.0,
                    "feature_code": "PPLA2",
                    "country_code": "US",
                    "timezone": "America/Chicago",
                    "population": 2233,
                    "country": "United States",
                    "admin1": "Alabama",
                },
            ],
            "generationtime_ms": 0.8,
        },
    )
    write("geocoding_empty.json", {"generationtime_ms": 0.31})

    # ElectricityMaps v3 (documented shapes of carbon-intensity/latest|history|forecast)
    write(
        "electricitymaps_latest.json",
        {
            "zone": "SK",
            "carbonIntensity": 118,
            "datetime": "2024-10-11T10:00:00.000Z",
            "updatedAt": "2024-10-11T09:48:12.117Z",
            "createdAt": "2024-10-08T10:46:01.231Z",
            "emissionFactorType": "lifecycle",
            "isEstimated": True,
            "estimationMethod": "TIME_SLICER_AVERAGE",
        },
    )
    t0 = pd.Timestamp("2024-10-10T11:00Z")
    hist = []
    for i in range(24):
        t = t0 + pd.Timedelta(hours=i)
        hist.append(
            {
                "zone": "SK",
                "carbonIntensity": int(110 + 20 * np.sin(2 * np.pi * i / 24)),
                "datetime": t.strftime("%Y-%m-%dT%H:%M:%S.000Z"),
                "updatedAt": "2024-10-11T09:48:12.117Z",
                "createdAt": "2024-10-08T10:46:01.231Z",
                "emissionFactorType": "lifecycle",
                "isEstimated": i > 20,
                "estimationMethod": "TIME_SLICER_AVERAGE" if i > 20 else None,
            }
        )
    write("electricitymaps_history.json", {"zone": "SK", "history": hist})
    t1 = pd.Timestamp("2024-10-11T11:00Z")
    fc = [
        {
            "carbonIntensity": int(120 + 25 * np.cos(2 * np.pi * i / 24)),
            "datetime": (t1 + pd.Timedelta(hours=i)).strftime("%Y-%m-%dT%H:%M:%S.000Z"),
        }
        for i in range(24)
    ]
    write(
        "electricitymaps_forecast.json",
        {"zone": "SK", "forecast": fc, "updatedAt": "2024-10-11T09:48:12.117Z"},
    )
    write(
        "electricitymaps_401.json", {"status": "error", "message": "Invalid authentication token"}
    )

    # UK Carbon Intensity API /intensity/{from}/{to}: half-hourly blocks
    t2 = pd.Timestamp("2024-10-11T00:00Z")
    data = []
    for i in range(96):  # two days
        a = t2 + pd.Timedelta(minutes=30 * i)
        b = a + pd.Timedelta(minutes=30)
        fcv = int(180 + 60 * np.sin(2 * np.pi * (i - 20) / 48))
        data.append(
            {
                "from": a.strftime("%Y-%m-%dT%H:%MZ"),
                "to": b.strftime("%Y-%m-%dT%H:%MZ"),
                "intensity": {
                    "forecast": fcv,
                    "actual": (fcv - 5 if i < 80 else None),
                    "index": "moderate",
                },
            }
        )
    write("uk_carbon_intensity.json", {"data": data})
    # ENTSO-E day-ahead prices (XML; entsoe-py parses it): 4 days from 2024-10-09T22:00Z
    (HERE / "entsoe_day_ahead_sk.xml").write_text(
        entsoe_day_ahead("2024-10-09T22:00Z", 96), encoding="utf-8"
    )
    (HERE / "entsoe_no_matching_data.xml").write_text(ENTSOE_NO_MATCHING_DATA, encoding="utf-8")
    write(
        "uk_error.json",
        {
            "error": {
                "code": "400 Bad Request",
                "message": "Please enter a valid start datetime in ISO8601 format YYYY-MM-DDThh:mmZ",
            }
        },
    )


if __name__ == "__main__":
    main()
