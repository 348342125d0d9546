"""The ``ideal`` network: every message arrives at once, at every intended receiver.

It is the reference path and the test double (like httpx's ``MockTransport``). The RSS of
each delivery is the shared path-loss model of its one-hop link band, with shadowing, so the
sensing path sees the same statistics as with the other backends.

One instance serves one run (:func:`factory`) or a batch of independent runs
(:func:`factory_many`: global UAV indices, each run's shadowing from its own generator, in the
order it draws alone).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from simfc.batch import BatchLayout
from simfc.network.base import Deliveries, FloatArray, Transmissions
from simfc.network.propagation import rss_dbm
from simfc.network.topology import RadioTopology
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy
from simfc.vec import norm_rows


class IdealNetwork:
    """Deliver everything at its send time."""

    def __init__(
        self,
        scenarios: Sequence[Scenario],
        hierarchies: Sequence[Hierarchy],
        rngs: Sequence[np.random.Generator],
    ):
        layout = BatchLayout.of(hierarchies)
        self.off, self.run = layout.offsets, layout.run
        self.parts = [
            RadioTopology.build(h, s.network.channel)
            for s, h in zip(scenarios, hierarchies, strict=True)
        ]
        self.backbone = np.concatenate([p.backbone for p in self.parts])
        self.rss = scenarios[0].sensing.rss
        if any(s.sensing.rss != self.rss for s in scenarios[1:]):
            raise ValueError("the runs of one ideal backend must share [sensing.rss]")
        self.rngs = list(rngs)
        self.delivered = np.zeros(layout.R, dtype=np.int64)

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        if not len(tx.rx_msg):
            return Deliveries()
        src = tx.src[tx.rx_msg]
        dst = tx.rx_dst
        d = norm_rows(pos[src] - pos[dst])
        both = self.backbone[src] & self.backbone[dst]  # the one-hop link's band
        A = np.where(both, self.rss.A_2g4_dbm, self.rss.A_5g_dbm)
        rss = rss_dbm(d, A, self.rss.q)
        rep = self.run[dst]
        R = len(self.rngs)
        if self.rss.shadowing_sigma_db > 0:
            if R == 1:
                w = self.rngs[0].standard_normal(len(d))
            else:  # each run's draws, in its rows' order
                o = np.argsort(rep, kind="stable")
                cnt = np.bincount(rep, minlength=R).tolist()
                w = np.empty(len(d))
                w[o] = np.concatenate(
                    [g.standard_normal(c) for g, c in zip(self.rngs, cnt, strict=True)]
                )
            rss = rss + self.rss.shadowing_sigma_db * w
        self.delivered += np.bincount(rep, minlength=R)
        out = Deliveries(
            msg_id=tx.msg_id[tx.rx_msg],
            dst=dst.copy(),
            t_arrive=tx.t_sent[tx.rx_msg].copy(),
            hop_src=src,
            rss_dbm=rss,
        )
        if R > 1 and len(rep) > 1 and not (rep[1:] >= rep[:-1]).all():
            o = np.argsort(rep, kind="stable")
            out = Deliveries(
                out.msg_id[o], out.dst[o], out.t_arrive[o], out.hop_src[o], out.rss_dbm[o]
            )
        return out

    def stats_of(self, r: int) -> dict[str, Any]:
        return {"backend": "ideal", "delivered": int(self.delivered[r]), "routing_packets": 0}

    def stats(self) -> dict[str, Any]:
        if len(self.rngs) != 1:
            raise ValueError("this backend carries several runs: use stats_of(r)")
        return self.stats_of(0)

    def close(self) -> None:
        return None


def factory(scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator) -> IdealNetwork:
    return IdealNetwork([scenario], [hierarchy], [rng])


def factory_many(
    scenarios: list[Scenario], hierarchies: list[Hierarchy], rngs: list[np.random.Generator]
) -> IdealNetwork:
    return IdealNetwork(scenarios, hierarchies, rngs)
