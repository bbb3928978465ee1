"""UTM choice on every continent the data may come from: zone, hemisphere, datum, round trips."""

from __future__ import annotations

import numpy as np
import pytest
from pyproj import CRS as PCRS

from lightning_trav.geo.crs import from_wgs84, to_wgs84, utm_crs_for, utm_zone_for

# (place, lon, lat, EPSG): zone = floor((lon + 180) / 6) + 1, 327xx south of the equator.
PLACES = [
    ("Santiago, Chile", -70.65, -33.45, 32719),
    ("Punta Arenas, Chile", -70.92, -53.16, 32719),
    ("Atacama, Chile (zone 19 / 18 border)", -72.05, -24.0, 32718),
    ("Cape Town, South Africa", 18.42, -33.92, 32734),
    ("Johannesburg, South Africa", 28.05, -26.20, 32735),
    ("Quito, Ecuador (just south of the equator)", -78.50, -0.22, 32717),
    ("Munich, Germany", 11.58, 48.14, 32632),
    ("Madrid, Spain (west of Greenwich)", -3.70, 40.42, 32630),
    ("Helsinki, Finland", 24.94, 60.17, 32635),
    ("Tokyo, Japan", 139.69, 35.69, 32654),
    ("Sapporo, Japan", 141.35, 43.06, 32654),
    ("Hobart, Australia", 147.33, -42.88, 32755),
    # North America: NAD83 zones, either side of the 120 W, 102 W and 72 W zone borders
    ("Oregon, west of 120 W", -120.01, 44.0, 26910),
    ("Oregon, east of 120 W", -119.99, 44.0, 26911),
    ("Texas, west of 102 W", -102.01, 31.5, 26913),
    ("Texas, east of 102 W", -101.99, 31.5, 26914),
    ("Vermont, west of 72 W", -72.01, 44.5, 26918),
    ("New Hampshire, east of 72 W", -71.99, 44.5, 26919),
    ("Alberta", -113.5, 53.5, 26912),
    ("Puerto Rico", -66.1, 18.4, 26919),
    # outside NAD83's EPSG area of use although in its longitudes: WGS84 zones
    ("Mexico City", -99.13, 19.43, 32614),
    ("Bogota, Colombia", -74.07, 4.71, 32618),
]


@pytest.mark.parametrize(("place", "lon", "lat", "epsg"), PLACES, ids=[p[0] for p in PLACES])
def test_utm_zone_hemisphere_and_datum(place: str, lon: float, lat: float, epsg: int) -> None:
    crs = utm_crs_for(lon, lat)
    assert crs.to_epsg() == epsg, place
    zone, north = utm_zone_for(lon, lat)
    assert north == (lat >= 0) and zone == epsg % 100
    pc = PCRS.from_epsg(epsg)
    assert pc.utm_zone == f"{zone}{'N' if north else 'S'}"
    # The point lies in the zone's strip: easting within ~ +-3 deg of the central meridian
    e, n = from_wgs84(crs, np.array([lon]), np.array([lat]))
    assert 160_000 < float(e[0]) < 840_000
    # Southern zones have a false northing of 10 000 km: northings stay positive
    assert 0 < float(n[0]) < 10_000_000
    if not north:
        assert float(n[0]) > 10_000_000 + lat * 111_500  # ~ 10 000 km minus the distance to the equator
    lon2, lat2 = to_wgs84(crs, e, n)
    assert float(lon2[0]) == pytest.approx(lon, abs=1e-9) and float(lat2[0]) == pytest.approx(lat, abs=1e-9)


def test_hemisphere_changes_at_the_equator() -> None:
    assert utm_crs_for(-78.5, 0.0).to_epsg() == 32617  # the equator itself is north (lat >= 0)
    assert utm_crs_for(-78.5, -1e-6).to_epsg() == 32717
    assert utm_crs_for(31.0, 1e-6).to_epsg() == 32636 and utm_crs_for(31.0, -1e-6).to_epsg() == 32736
    assert utm_crs_for(-70.65, -33.45, datum="WGS84").to_epsg() == 32719
    assert utm_crs_for(-120.5, 44.0, datum="WGS84").to_epsg() == 32610
    assert utm_crs_for(179.99, -17.0).to_epsg() == 32760 and utm_crs_for(-179.99, -17.0).to_epsg() == 32701  # Fiji
