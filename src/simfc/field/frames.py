"""The swarm's common frame: geodetic positions <-> east-north-up metres about a reference.

Every autopilot reports its position in its own local frame (ArduPilot's LOCAL_POSITION_NED is
about its EKF origin, in practice its own home), so positions of different UAVs are put into
one common frame from their geodetic fixes (GLOBAL_POSITION_INT latitude, longitude and
altitude above mean sea level) about a *swarm reference point* ``(lat0, lon0, alt0)``:

    east  = (lon - lon0) (N(lat0) + alt0) cos(lat0)
    north = (lat - lat0) (M(lat0) + alt0)
    up    = alt - alt0

with the WGS-84 radii of curvature at the reference latitude, ``M`` in the meridian and ``N``
in the prime vertical (a local tangent-plane, equirectangular projection). At swarm scale it
is exact to millimetres: the horizontal error grows as ``d^2 tan(lat0) / R``, about 5 cm at
1 km and 35 degrees latitude, and ``up`` is the height difference (the tangent plane's own
drop of ``d^2 / 2R``, 8 cm at 1 km, is not applied, so a layer flying at constant altitude
stays at constant ``up``). Beyond a few kilometres use a real geodesy library.

Velocities: MAVLink reports north-east-down; :func:`ned_to_enu` swaps to east-north-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.errors import InputError

FloatArray = NDArray[np.float64]

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

# ArduPilot SITL's default home (Canberra Model Aircraft Club), so a SITL swarm and the
# built-in vehicle simulator agree without flags.
DEFAULT_REF = (-35.363261, 149.165230, 584.0)


@dataclass(frozen=True)
class Reference:
    """The swarm reference point: latitude, longitude (degrees, WGS-84), altitude (m, MSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    @classmethod
    def parse(cls, text: str, field: str = "--ref") -> Reference:
        """``"lat,lon,alt"`` (degrees, degrees, metres).

        Raises:
            InputError: if the text is not three numbers or the point is off the globe.
        """
        try:
            lat, lon, alt = (float(x) for x in text.split(","))
        except ValueError:
            raise InputError(
                field, f"expected LAT,LON,ALT (degrees, degrees, m), got {text!r}"
            ) from None
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
            raise InputError(field, f"{text!r} is not a point on the globe")
        return cls(lat, lon, alt)

    def __str__(self) -> str:
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:.2f}"

    def radii_m(self) -> tuple[float, float]:
        """``(north, east)`` metres per radian of latitude and of longitude at the reference."""
        phi = math.radians(self.lat_deg)
        w = 1.0 - WGS84_E2 * math.sin(phi) ** 2
        meridian = WGS84_A_M * (1.0 - WGS84_E2) / w**1.5
        prime = WGS84_A_M / math.sqrt(w)
        return meridian + self.alt_m, (prime + self.alt_m) * math.cos(phi)


def geodetic_to_enu(
    ref: Reference,
    lat_deg: FloatArray | float,
    lon_deg: FloatArray | float,
    alt_m: FloatArray | float,
) -> FloatArray:
    """East-north-up positions ``(..., 3)`` (m) of geodetic points about ``ref``."""
    rn, re = ref.radii_m()
    dlon = (np.asarray(lon_deg, dtype=np.float64) - ref.lon_deg + 180.0) % 360.0 - 180.0
    east = np.radians(dlon) * re
    north = np.radians(np.asarray(lat_deg, dtype=np.float64) - ref.lat_deg) * rn
    up = np.asarray(alt_m, dtype=np.float64) - ref.alt_m
    return np.stack(np.broadcast_arrays(east, north, up), axis=-1)


def enu_to_geodetic(ref: Reference, enu: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(lat_deg, lon_deg, alt_m)`` of east-north-up points ``(..., 3)`` about ``ref``."""
    rn, re = ref.radii_m()
    p = np.asarray(enu, dtype=np.float64)
    lat = ref.lat_deg + np.degrees(p[..., 1] / rn)
    lon = (ref.lon_deg + np.degrees(p[..., 0] / re) + 180.0) % 360.0 - 180.0
    return lat, lon, ref.alt_m + p[..., 2]


def ned_to_enu(v: FloatArray) -> FloatArray:
    """North-east-down vectors ``(..., 3)`` as east-north-up (and back: the map is its own
    inverse)."""
    a = np.asarray(v, dtype=np.float64)
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


enu_to_ned = ned_to_enu
