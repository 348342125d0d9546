"""Path loss, the one radio model that the network and the RSS sensing share.

Log-distance path loss (the model behind the paper's eq. (11)):
``RSS(d) = A - 10 q log10(d) + w``, with A the RSS at 1 m (dBm), q the path-loss exponent and
``w ~ N(0, sigma^2)`` the shadowing (dB), drawn per packet. Distances below 1 m count as 1 m
(the near field), so the RSS stays finite.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

BAND_2G4 = 0
BAND_5G = 1


def rss_dbm(d: FloatArray, A: FloatArray | float, q: float) -> FloatArray:
    """Mean RSS (dBm) at distance ``d`` (m), without shadowing."""
    return A - 10.0 * q * np.log10(np.maximum(d, 1.0))


def distance_m(rss: FloatArray, A: FloatArray | float, q: float) -> FloatArray:
    """Eq. (11) with w = 0: the distance (m) at which the mean RSS is ``rss``."""
    return np.power(10.0, (A - rss) / (10.0 * q))


def dbm_to_mw(x: FloatArray) -> FloatArray:
    return np.power(10.0, x / 10.0)


def mw_to_dbm(x: FloatArray) -> FloatArray:
    return 10.0 * np.log10(np.maximum(x, 1e-30))
