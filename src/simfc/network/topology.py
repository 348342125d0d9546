"""The paper's two-layer radio topology (Sec. V-A), derived from the hierarchy.

Every UAV has an *uplink*: layer-1 UAVs are on the 2.4 GHz ad hoc backbone (one shared channel),
every other UAV is a station of its leader's 5 GHz access point. Every UAV with followers runs an
*AP* for them on a 5 GHz channel from ``cluster_channels`` (default the eight non-overlapping
5 GHz channels): with ``channel_plan = "per-layer"`` (the paper's assumption d; the default
``"auto"`` uses it while no layer has more than ``per_layer_max_uavs`` UAVs)
the APs serving one layer share that layer's channel, so the UAVs of a layer hear each other;
with ``"per-cluster"`` the channels are cycled over the clusters, which then interfere only
when they share one (and never hear each other otherwise).

Routes follow the tree: a message from a follower climbs to its layer-1 ancestor through the
APs, crosses the backbone (multi-hop, as the routing tables say), and descends to the
destination; two UAVs of one cluster talk through their AP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from simfc.network.propagation import BAND_2G4, BAND_5G
from simfc.scenario import ChannelSection
from simfc.swarm import Hierarchy

IntArray = NDArray[np.int64]

DEFAULT_5G_CHANNELS = (36, 40, 44, 48, 149, 153, 157, 161)


def plan_of(section: ChannelSection, hierarchy: Hierarchy) -> str:
    """The channel plan in force: ``"auto"`` is per-layer while no layer below the backbone
    holds more than ``per_layer_max_uavs`` UAVs (one 5 GHz channel then carries the layer's
    frames in about a third of its airtime: 196 UAVs kept a channel ~35 % busy, 500 made it
    ~90 % busy and the flock failed), per-cluster beyond."""
    if section.channel_plan != "auto":
        return section.channel_plan
    counts = np.bincount(hierarchy.layer)[2:]
    return (
        "per-layer"
        if counts.size == 0 or counts.max() <= section.per_layer_max_uavs
        else ("per-cluster")
    )


@dataclass(frozen=True)
class RadioTopology:
    """Channels and tree routes of the swarm.

    Attributes:
        backbone: ``(n,)`` True for layer-1 UAVs (on the 2.4 GHz ad hoc channel).
        cluster: ``(n,)`` index of the cluster whose AP a UAV is a station of (-1 for layer 1);
            a cluster is named by its AP, so ``cluster[i] == parent[i]`` below layer 1.
        ap_channel: ``(n,)`` 5 GHz channel of the UAV's own AP (-1 if it has no followers).
        uplink_channel: ``(n,)`` channel of the UAV's uplink (the backbone channel for layer 1).
        gateway: ``(n,)`` the layer-1 ancestor of each UAV (itself for layer 1).
    """

    hierarchy: Hierarchy
    backbone: NDArray[np.bool_]
    ap_channel: IntArray
    uplink_channel: IntArray
    gateway: IntArray
    backbone_channel: int

    @classmethod
    def build(cls, hierarchy: Hierarchy, section: ChannelSection) -> RadioTopology:
        n = hierarchy.n
        parent = hierarchy.parent
        backbone = hierarchy.layer == 1
        leads = np.zeros(n, dtype=bool)
        leads[parent[parent >= 0]] = True
        chans = tuple(section.cluster_channels or DEFAULT_5G_CHANNELS)
        ap = np.full(n, -1, dtype=np.int64)
        if plan_of(section, hierarchy) == "per-layer":
            # the paper's assumption d: the UAVs of one layer share a channel
            ap[leads] = np.asarray(chans)[(hierarchy.layer[leads] - 1) % len(chans)]
        else:
            ap[leads] = np.asarray([chans[k % len(chans)] for k in range(int(leads.sum()))])
        up = np.where(backbone, section.backbone_channel, ap[np.maximum(parent, 0)])
        gateway = np.arange(n)
        for _ in range(hierarchy.depth):
            climb = ~backbone[gateway]
            gateway = np.where(climb, parent[gateway], gateway)
        return cls(
            hierarchy=hierarchy,
            backbone=backbone,
            ap_channel=ap,
            uplink_channel=up.astype(np.int64),
            gateway=gateway.astype(np.int64),
            backbone_channel=section.backbone_channel,
        )

    @classmethod
    def concat(
        cls, parts: list[RadioTopology], hierarchy: Hierarchy, offsets: IntArray
    ) -> RadioTopology:
        """Several runs' topologies side by side (global indices, each run's own channels)."""
        if len(parts) == 1:
            return parts[0]
        return cls(
            hierarchy=hierarchy,
            backbone=np.concatenate([p.backbone for p in parts]),
            ap_channel=np.concatenate([p.ap_channel for p in parts]),
            uplink_channel=np.concatenate([p.uplink_channel for p in parts]),
            gateway=np.concatenate([p.gateway + o for p, o in zip(parts, offsets, strict=False)]),
            backbone_channel=parts[0].backbone_channel,
        )

    def link_band(self, a: IntArray, b: IntArray) -> IntArray:
        """Band of the one-hop link between ``a`` and ``b``: 2.4 GHz between two layer-1 UAVs
        (the backbone), else 5 GHz (a cluster, through or to its AP)."""
        return np.where(self.backbone[a] & self.backbone[b], BAND_2G4, BAND_5G)

    def link_channel(self, a: IntArray, b: IntArray) -> IntArray:
        """Channel of the one-hop link between ``a`` and ``b`` (leader and follower, two
        backbone nodes, or two stations of one AP)."""
        parent = self.hierarchy.parent
        bb = self.backbone[a] & self.backbone[b]
        a_leads_b = parent[b] == a
        return np.where(
            bb,
            self.backbone_channel,
            np.where(a_leads_b, self.ap_channel[a], self.uplink_channel[a]),
        )

    def tree_up(self, i: int) -> list[int]:
        """``i`` and its leaders up to (and with) its layer-1 gateway."""
        path = [i]
        parent = self.hierarchy.parent
        while not self.backbone[path[-1]]:
            path.append(int(parent[path[-1]]))
        return path

    def route(self, src: int, dst: int, backbone_path: list[int] | None) -> list[int] | None:
        """Hop sequence from ``src`` to ``dst``: up the tree, across the backbone, down.

        ``backbone_path`` is the backbone route between the two gateways (from the routing
        tables; ``None`` if there is none). Two UAVs under one AP meet at the AP, without the
        backbone. Returns None if there is no route.
        """
        up = self.tree_up(src)
        down = self.tree_up(dst)
        common = set(up) & set(down)
        if common:
            # the lowest common node of the two chains
            meet = next(x for x in up if x in common)
            return up[: up.index(meet) + 1] + list(reversed(down[: down.index(meet)]))
        if backbone_path is None:
            return None
        return up[:-1] + backbone_path + list(reversed(down[:-1]))
