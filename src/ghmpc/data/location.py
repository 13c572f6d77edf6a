"""A place on Earth, as the data sources and the solar model need it."""

from __future__ import annotations

from dataclasses import dataclass

from ghmpc.errors import check_range


@dataclass(frozen=True)
class Location:
    """A geographic location.

    Parameters
    ----------
    latitude
        Geodetic latitude, north positive. [°], in [-90, 90]
    longitude
        Longitude, east positive. [°], in [-180, 180]
    altitude
        Elevation above sea level. [m]
    name
        Human-readable name (e.g. ``"Bratislava"``).
    timezone
        IANA time-zone name used for display only; all data are UTC internally.
    country
        ISO 3166-1 alpha-2 country code, e.g. ``"SK"`` (used to pick grid and price zones).
    """

    latitude: float
    longitude: float
    altitude: float = 0.0
    name: str = ""
    timezone: str = "UTC"
    country: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "latitude", check_range("latitude", self.latitude, -90, 90, unit="°"))
        object.__setattr__(
            self, "longitude", check_range("longitude", self.longitude, -180, 180, unit="°")
        )
        object.__setattr__(
            self, "altitude", check_range("altitude", self.altitude, -500, 9000, unit="m")
        )


#: The paper's site (ECC 2025 experiment): Bratislava, Slovakia.
BRATISLAVA = Location(48.1486, 17.1077, 140.0, "Bratislava", "Europe/Bratislava", "SK")
