"""The common frame: geodetic <-> ENU about the swarm reference, against exact ECEF geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simfc.errors import InputError
from simfc.field.frames import (
    WGS84_A_M,
    WGS84_E2,
    Reference,
    enu_to_geodetic,
    geodetic_to_enu,
    ned_to_enu,
)

REF = Reference(-35.363261, 149.165230, 584.0)


def _ecef(lat: float, lon: float, h: float) -> np.ndarray:
    p, lam = math.radians(lat), math.radians(lon)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * math.sin(p) ** 2)
    return np.array(
        [
            (n + h) * math.cos(p) * math.cos(lam),
            (n + h) * math.cos(p) * math.sin(lam),
            (n * (1.0 - WGS84_E2) + h) * math.sin(p),
        ]
    )


def _exact_enu(ref: Reference, lat: float, lon: float, h: float) -> np.ndarray:
    """The true local tangent-plane ENU coordinates (ECEF difference rotated)."""
    d = _ecef(lat, lon, h) - _ecef(ref.lat_deg, ref.lon_deg, ref.alt_m)
    p, lam = math.radians(ref.lat_deg), math.radians(ref.lon_deg)
    rot = np.array(
        [
            [-math.sin(lam), math.cos(lam), 0.0],
            [-math.sin(p) * math.cos(lam), -math.sin(p) * math.sin(lam), math.cos(p)],
            [math.cos(p) * math.cos(lam), math.cos(p) * math.sin(lam), math.sin(p)],
        ]
    )
    return rot @ d


def test_round_trip_is_exact() -> None:
    enu = np.array([[0.0, 0.0, 0.0], [123.4, -567.8, 20.0], [-1500.0, 800.0, -3.0]])
    lat, lon, alt = enu_to_geodetic(REF, enu)
    np.testing.assert_allclose(geodetic_to_enu(REF, lat, lon, alt), enu, atol=1e-6)


@pytest.mark.parametrize("east, north", [(1000.0, 0.0), (0.0, 1000.0), (-700.0, 700.0)])
def test_horizontal_error_at_one_km_is_centimetres(east: float, north: float) -> None:
    lat, lon, alt = enu_to_geodetic(REF, np.array([east, north, 0.0]))
    exact = _exact_enu(REF, float(lat), float(lon), float(alt))
    # the horizontal error the module docstring states (a few cm at 1 km)
    assert np.hypot(*(exact[:2] - np.array([east, north]))) < 0.1
    # up is the altitude difference; the tangent plane drops d^2 / 2R below it
    assert exact[2] == pytest.approx(-(east**2 + north**2) / (2 * 6.371e6), abs=0.01)


def test_a_metre_north_is_a_metre() -> None:
    lat0, _, _ = enu_to_geodetic(REF, np.array([0.0, 0.0, 0.0]))
    lat1, _, _ = enu_to_geodetic(REF, np.array([0.0, 1.0, 0.0]))
    assert float(lat1 - lat0) * 111_000 == pytest.approx(1.0, rel=0.01)


def test_ned_enu_swap() -> None:
    np.testing.assert_array_equal(ned_to_enu(np.array([1.0, 2.0, 3.0])), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu(ned_to_enu(np.array([1.0, 2.0, 3.0]))), [1, 2, 3])


def test_parse_reference() -> None:
    assert Reference.parse("-35.5,149.1,584") == Reference(-35.5, 149.1, 584.0)
    for bad in ("1,2", "a,b,c", "95,0,0", "0,200,0"):
        with pytest.raises(InputError, match="--ref"):
            Reference.parse(bad)
