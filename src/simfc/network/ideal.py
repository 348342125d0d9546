"""The ``ideal`` network: every message arrives at once, at every intended receiver.

It is the reference path and the test double (like httpx's ``MockTransport``). The RSS of
each delivery is the shared path-loss model of its one-hop link band, with shadowing, so the
sensing path sees the same statistics as with the other backends.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from simfc.network.base import Deliveries, FloatArray, Transmissions
from simfc.network.propagation import BAND_2G4, rss_dbm
from simfc.network.topology import RadioTopology
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy
from simfc.vec import norm_rows


class IdealNetwork:
    """Deliver everything at its send time."""

    def __init__(self, scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator):
        self.topology = RadioTopology.build(hierarchy, scenario.network.channel)
        self.rss = scenario.sensing.rss
        self.rng = rng
        self.delivered = 0

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        if not len(tx.rx_msg):
            return Deliveries()
        src = tx.src[tx.rx_msg]
        dst = tx.rx_dst
        d = norm_rows(pos[src] - pos[dst])
        band = self.topology.link_band(src, dst)
        A = np.where(band == BAND_2G4, self.rss.A_2g4_dbm, self.rss.A_5g_dbm)
        rss = rss_dbm(d, A, self.rss.q)
        if self.rss.shadowing_sigma_db > 0:
            rss = rss + self.rss.shadowing_sigma_db * self.rng.standard_normal(len(d))
        self.delivered += len(dst)
        return Deliveries(
            msg_id=tx.msg_id[tx.rx_msg],
            dst=dst.copy(),
            t_arrive=tx.t_sent[tx.rx_msg].copy(),
            hop_src=src,
            rss_dbm=rss,
        )

    def stats(self) -> dict[str, Any]:
        return {"backend": "ideal", "delivered": self.delivered, "routing_packets": 0}

    def close(self) -> None:
        return None


def factory(scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator) -> IdealNetwork:
    return IdealNetwork(scenario, hierarchy, rng)
