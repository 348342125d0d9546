"""The 802.11a/g OFDM PHY of the ``channel`` backend: frame airtime, mean RSS, packet error rate.

Airtime: preamble + SIGNAL, then ``ceil((16 + 8 (payload + MAC/LLC/IP/UDP overheads) + 6) / bits
per symbol)`` 4-us symbols; a unicast adds SIFS + ACK at the basic rate. Mean RSS is the shared
log-distance path loss (:mod:`~simfc.network.propagation`, with the RSS sensing's parameters);
the packet error rate is a logistic function of the SINR, one curve for every rate and size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.network.base import FloatArray, IntArray
from simfc.network.propagation import distance_m
from simfc.scenario import ChannelSection, RssSection

BoolArray = NDArray[np.bool_]

SERVICE_TAIL_BITS = 16 + 6  # OFDM SERVICE field and tail bits around the PSDU


@dataclass(frozen=True)
class Phy:
    """The constants of :class:`ChannelSection` in SI units (per band where they differ)."""

    slot: float
    sifs: float
    difs: float
    preamble: float
    symbol: float
    overhead_bytes: int
    rate_bps: FloatArray  # (2,) unicast data rate by band
    basic_bps: float
    ack_s: float
    A: FloatArray  # (2,) mean RSS at 1 m by band (dBm)
    q: float
    sigma_db: float
    noise_dbm: float
    noise_mw: float
    r_cs: FloatArray  # (2,) carrier-sense (and link) range by band (m)
    r_int: FloatArray  # (2,) distance of the interference floor by band (m)

    @classmethod
    def build(cls, ch: ChannelSection, rss: RssSection) -> Phy:
        A = np.array([rss.A_2g4_dbm, rss.A_5g_dbm])
        pre, sym, basic = ch.preamble_us * 1e-6, ch.symbol_us * 1e-6, ch.basic_rate_mbps * 1e6
        return cls(
            slot=ch.slot_us * 1e-6,
            sifs=ch.sifs_us * 1e-6,
            difs=ch.difs_us * 1e-6,
            preamble=pre,
            symbol=sym,
            overhead_bytes=ch.mac_overhead_bytes + ch.ip_udp_overhead_bytes,
            rate_bps=np.array([ch.rate_2g4_mbps, ch.rate_5g_mbps]) * 1e6,
            basic_bps=basic,
            ack_s=float(_airtime(np.array([ch.ack_bytes]), basic, pre, sym)[0]),
            A=A,
            q=rss.q,
            sigma_db=rss.shadowing_sigma_db,
            noise_dbm=ch.noise_floor_dbm,
            noise_mw=10.0 ** (ch.noise_floor_dbm / 10.0),
            r_cs=distance_m(np.full(2, ch.cs_threshold_dbm), A, rss.q),
            r_int=distance_m(np.full(2, ch.interference_floor_dbm), A, rss.q),
        )

    def airtime(self, payload_bytes: IntArray, rate_bps: FloatArray | float) -> FloatArray:
        """Duration (s) of a data frame carrying ``payload_bytes`` of UDP payload."""
        return _airtime(payload_bytes + self.overhead_bytes, rate_bps, self.preamble, self.symbol)

    def frame_air(self, band: IntArray, size: IntArray, unicast: BoolArray) -> FloatArray:
        """Airtime of frames: unicasts at their band's data rate, the others at the basic rate."""
        return self.airtime(size, np.where(unicast, self.rate_bps[band], self.basic_bps))

    def mean_rss(self, d2: FloatArray, band: IntArray) -> FloatArray:
        """Mean RSS (dBm) at squared distance ``d2`` (m^2): ``A - 10 q log10(max(d, 1))``."""
        return self.A[band] - 5.0 * self.q * np.log10(np.maximum(d2, 1.0))


class AirTable:
    """:meth:`Phy.frame_air` looked up by (band, unicast, size): the same numbers, computed
    once per payload size."""

    def __init__(self, phy: Phy):
        self.phy = phy
        self.tab = np.zeros((4, 0))

    def __call__(self, band: IntArray, size: IntArray, unicast: BoolArray) -> FloatArray:
        try:
            out: FloatArray = self.tab[band * 2 + unicast, size]
        except IndexError:  # a payload bigger than any so far
            self._grow(int(size.max()))
            out = self.tab[band * 2 + unicast, size]
        return out

    def _grow(self, top: int) -> None:
        if top >= self.tab.shape[1]:
            sizes = np.arange(max(2 * top, 256), dtype=np.int64)
            ones = np.ones(len(sizes), dtype=np.int64)
            self.tab = np.stack(
                [
                    self.phy.frame_air(b * ones, sizes, np.full(len(sizes), u))
                    for b in (0, 1)
                    for u in (False, True)
                ]
            )


def _airtime(
    psdu_bytes: IntArray, rate_bps: FloatArray | float, preamble: float, symbol: float
) -> FloatArray:
    n_sym = np.ceil((SERVICE_TAIL_BITS + 8.0 * psdu_bytes) / (np.asarray(rate_bps) * symbol) - 1e-9)
    return preamble + n_sym * symbol


def per_logistic(sinr_db: FloatArray, sinr_50_db: float, slope_db: float) -> FloatArray:
    """Packet error rate at ``sinr_db``: 1/2 at ``sinr_50_db``, falling e-fold per ``slope_db``."""
    z = np.minimum(np.maximum((sinr_db - sinr_50_db) / slope_db, -60.0), 60.0)  # a clip
    out: FloatArray = 1.0 / (1.0 + np.exp(z))
    return out
