"""Small builders for the network tests: scenarios with explicit swarms, message tables, and a
runner that steps a backend and keeps what came out."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from simfc import scenario as sc
from simfc.network import Deliveries, MsgKind, NetworkBackend, Transmissions, get
from simfc.swarm import Hierarchy, build_hierarchy

T0 = 0.1


def scenario(
    swarm: dict[str, Any], channel: dict[str, Any] | None = None, **sections: Any
) -> tuple[sc.Scenario, Hierarchy]:
    """A scenario with this ``[swarm]`` table and ``[network.channel]`` settings."""
    raw: dict[str, Any] = {
        "scenario": {"name": "net-test", "seed": 3},
        "swarm": swarm,
        "trajectory": {"kind": "line", "length_m": 100.0},
        "network": {"backend": "channel", "channel": channel or {}},
    }
    raw.update(sections)
    s = sc.validate(raw)
    return s, build_hierarchy(s.swarm)


def backbone(n: int, channel: dict[str, Any] | None = None) -> tuple[sc.Scenario, Hierarchy]:
    """``n`` layer-1 UAVs (L1 is the root, the others follow it): a backbone only."""
    uav = [{"id": "L1", "layer": 1}] + [
        {"id": f"L{k}", "layer": 1, "follows": "L1"} for k in range(2, n + 1)
    ]
    return scenario({"uav": uav}, channel)


def messages(
    t: float,
    src: Sequence[int],
    dst: Sequence[Sequence[int]],
    *,
    kind: int = int(MsgKind.PING_REQUEST),
    size: int = 64,
    broadcast: bool = False,
    first_id: int = 0,
    spread: bool = True,
    rng: np.random.Generator | None = None,
) -> Transmissions:
    """One message per ``src[k]`` to the receivers ``dst[k]``, sent at distinct, evenly spaced
    times of the period starting at ``t`` (all at ``t`` when not ``spread``; at independent
    uniform times in the period's first 90 % with ``rng``)."""
    m = len(src)
    off = (np.arange(m) + 0.5) / max(m, 1) * T0 * 0.9 if spread else np.zeros(m)
    if rng is not None:
        off = rng.uniform(0.0, T0 * 0.9, m)
    rx_msg = np.repeat(np.arange(m), [len(d) for d in dst])
    rx_dst = np.asarray([x for d in dst for x in d], dtype=np.int64)
    return Transmissions(
        msg_id=np.arange(first_id, first_id + m, dtype=np.int64),
        src=np.asarray(src, dtype=np.int64),
        kind=np.full(m, kind, dtype=np.int64),
        size_bytes=np.full(m, size, dtype=np.int64),
        t_sent=t + off,
        broadcast=np.full(m, broadcast),
        rx_msg=rx_msg.astype(np.int64),
        rx_dst=rx_dst,
    )


@dataclass
class Runner:
    """Steps one backend period by period, numbering messages and keeping the deliveries."""

    scenario: sc.Scenario
    hierarchy: Hierarchy
    seed: int = 1
    backend_name: str = "channel"
    t: float = 0.0
    next_id: int = 0
    net: NetworkBackend = field(init=False)
    got: list[Deliveries] = field(default_factory=list)
    sent_at: dict[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        factory = get(self.backend_name)
        self.net = factory(self.scenario, self.hierarchy, np.random.default_rng(self.seed))

    def step(self, pos: np.ndarray, tx: Transmissions | None = None) -> Deliveries:
        tx = tx if tx is not None else Transmissions()
        for i, ts in zip(tx.msg_id.tolist(), tx.t_sent.tolist(), strict=True):
            self.sent_at[i] = ts
        d = self.net.step(self.t, T0, pos, tx)
        self.got.append(d)
        self.t = round(self.t + T0, 9)
        return d

    def send(
        self, pos: np.ndarray, src: Sequence[int], dst: Sequence[Sequence[int]], **kw: Any
    ) -> Deliveries:
        tx = messages(self.t, src, dst, first_id=self.next_id, **kw)
        self.next_id += len(src)
        return self.step(pos, tx)

    def idle(self, pos: np.ndarray, seconds: float) -> None:
        for _ in range(round(seconds / T0)):
            self.step(pos)

    def delivered_ids(self) -> np.ndarray:
        parts = [d.msg_id for d in self.got if d.d]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def delivered_pairs(self) -> set[tuple[int, int]]:
        """The (msg_id, receiver) pairs delivered so far."""
        return {
            (int(m), int(d))
            for dl in self.got
            for m, d in zip(dl.msg_id.tolist(), dl.dst.tolist(), strict=True)
        }

    def stats(self) -> dict[str, Any]:
        return self.net.stats()


def line_positions(xs: Sequence[float], z: float = 100.0) -> np.ndarray:
    """UAVs on the x axis at ``xs`` (m), altitude ``z``."""
    return np.column_stack([np.asarray(xs, float), np.zeros(len(xs)), np.full(len(xs), z)])
