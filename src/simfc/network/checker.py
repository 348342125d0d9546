"""The backend checker: invariants every network backend must meet, for any registered backend
(``ideal``, ``channel``, ``ns3``, a plugin's): the network analogue of Gymnasium's
``check_env``. Public as :func:`simfc.network.check_backend`; the project's tests run it on
every built-in backend.

``check_backend(name)`` builds a small scenario from the built-in ``line`` scenario (9 UAVs, two
layers), flies it east at 10 m/s with the followers swaying, and offers every kind of traffic
for 30 s (leader STATUS broadcasts, follower BEACON broadcasts, LOCATION unicasts to a sibling,
PING requests between random UAVs, crossing the backbone), then 3 s with nothing new. It runs
the whole thing twice with one seed and checks:

- every delivery is of a message that was sent, to one of that message's receivers, once at
  most (no duplicate ``(msg_id, dst)``);
- it arrives no earlier than it was sent, within the period of the step that returned it;
- its ``hop_src`` is a UAV and its RSS a finite number;
- the same seed gives identical deliveries and statistics;
- ``stats()`` is a JSON-serialisable dict with a ``routing_packets`` count; ``close()`` works.

It returns a summary (offered and delivered receptions, by kind) for further checks.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from simfc import scenario as sc
from simfc.network.base import Deliveries, MsgKind, Transmissions
from simfc.network.registry import get
from simfc.swarm import hierarchy_of, initial_positions

PERIOD_S = 0.1
TRAFFIC_S = 30.0
DRAIN_S = 3.0


def _traffic(
    parent: np.ndarray, t: float, rng: np.random.Generator, first_id: int
) -> Transmissions:
    """This period's messages: each UAV's turn comes once a second (UAV i at tenth i % 10)."""
    n = len(parent)
    kids = [np.flatnonzero(parent == i).tolist() for i in range(n)]
    rows: list[tuple[int, MsgKind, bool, list[int]]] = []
    tenth = round(t / PERIOD_S) % 10
    for i in range(n):
        if tenth != i % 10:
            continue
        if kids[i]:  # a leader's status to its followers
            rows.append((i, MsgKind.STATUS, True, kids[i]))
        if parent[i] >= 0:  # a follower's beacon to its cluster, its location to a sibling
            sib = [j for j in kids[parent[i]] if j != i]
            rows.append((i, MsgKind.BEACON, True, [*sib, int(parent[i])]))
            if sib:
                rows.append((i, MsgKind.LOCATION, False, sib[:1]))
    a, b = rng.choice(n, 2, replace=False)  # a ping across the swarm
    rows.append((int(a), MsgKind.PING_REQUEST, False, [int(b)]))
    m = len(rows)
    return Transmissions(
        msg_id=np.arange(first_id, first_id + m, dtype=np.int64),
        src=np.asarray([r[0] for r in rows], dtype=np.int64),
        kind=np.asarray([int(r[1]) for r in rows], dtype=np.int64),
        size_bytes=np.full(m, 64, dtype=np.int64),
        t_sent=t + rng.uniform(0.0, PERIOD_S * 0.999, m),
        broadcast=np.asarray([r[2] for r in rows]),
        rx_msg=np.repeat(np.arange(m), [len(r[3]) for r in rows]).astype(np.int64),
        rx_dst=np.asarray([x for r in rows for x in r[3]], dtype=np.int64),
    )


def _run(name: str, overrides: Sequence[str], seed: int) -> tuple[list[Any], dict[str, Any], int]:
    scenario = sc.load("line", list(overrides))
    h = hierarchy_of(scenario)
    rng = np.random.default_rng(seed)
    pos0 = initial_positions(scenario.swarm, h, np.zeros(2), 0.0, scenario.flocking.r1_m, rng)
    net = get(name)(scenario, h, np.random.default_rng(seed + 100))
    steps = round((TRAFFIC_S + DRAIN_S) / PERIOD_S)
    sway = rng.uniform(0.0, 2.0 * np.pi, h.n)
    log: list[Any] = []
    next_id = 0
    for k in range(steps):
        t = k * PERIOD_S
        pos = pos0.copy()
        pos[:, 0] += 10.0 * t
        pos[:, 1] += 5.0 * np.sin(0.3 * t + sway) * (h.parent >= 0)
        if k < round(TRAFFIC_S / PERIOD_S):
            tx = _traffic(h.parent, t, rng, next_id)
            next_id += tx.m
        else:
            tx = Transmissions()
        d = net.step(t, PERIOD_S, pos, tx)
        assert isinstance(d, Deliveries)
        log.append((t, tx, d))
    stats = net.stats()
    net.close()
    return log, stats, h.n


def check_backend(name: str, scenario_overrides: Sequence[str] = ()) -> dict[str, Any]:
    """Run the generic invariants on backend ``name`` (raises AssertionError on a breach).

    Args:
        name: a registered backend (``simfc.network.names()``).
        scenario_overrides: ``key=value`` overrides of the ``line`` scenario.

    Returns:
        ``{"offered": {kind: receptions}, "delivered": {kind: receptions}, "stats": ...}``.
    """
    log, stats, n = _run(name, scenario_overrides, seed=11)
    sent_t: dict[int, float] = {}
    kind_of: dict[int, int] = {}
    intended: set[tuple[int, int]] = set()
    offered: dict[str, int] = {}
    seen: set[tuple[int, int]] = set()
    delivered: dict[str, int] = {}
    for t, tx, d in log:
        for row, dst in zip(tx.rx_msg.tolist(), tx.rx_dst.tolist(), strict=True):
            mid = int(tx.msg_id[row])
            intended.add((mid, dst))
            sent_t[mid] = float(tx.t_sent[row])
            kind_of[mid] = int(tx.kind[row])
            key = MsgKind(kind_of[mid]).name
            offered[key] = offered.get(key, 0) + 1
        lens = {len(d.msg_id), len(d.dst), len(d.t_arrive), len(d.hop_src), len(d.rss_dbm)}
        assert len(lens) == 1, f"{name}: ragged deliveries at t={t}"
        for mid, dst, ta, hop, rss in zip(
            d.msg_id.tolist(), d.dst.tolist(), d.t_arrive.tolist(), d.hop_src.tolist(),
            d.rss_dbm.tolist(), strict=True,
        ):  # fmt: skip
            assert mid in sent_t, f"{name}: delivered message {mid} was never sent"
            assert (mid, dst) in intended, (
                f"{name}: message {mid} delivered to {dst}, not a receiver"
            )
            assert (mid, dst) not in seen, f"{name}: message {mid} delivered twice to {dst}"
            seen.add((mid, dst))
            assert ta >= sent_t[mid] - 1e-12, f"{name}: message {mid} arrived before it was sent"
            assert t - 1e-9 <= ta < t + PERIOD_S + 1e-9, (
                f"{name}: message {mid} arriving at {ta} came out of the step at {t}"
            )
            assert 0 <= hop < n, f"{name}: hop_src {hop} of message {mid} is not a UAV"
            assert np.isfinite(rss), f"{name}: RSS {rss} of message {mid} is not finite"
            key = MsgKind(kind_of[mid]).name
            delivered[key] = delivered.get(key, 0) + 1
    assert isinstance(stats, dict) and "routing_packets" in stats, (
        f"{name}: stats() lacks routing_packets"
    )
    json.dumps(stats)  # goes into metrics.json
    # determinism: the same seed, the same everything
    log2, stats2, _ = _run(name, scenario_overrides, seed=11)
    assert json.dumps(stats2, sort_keys=True) == json.dumps(stats, sort_keys=True), (
        f"{name}: stats differ between two runs with one seed"
    )
    for (t, _, d1), (_, _, d2) in zip(log, log2, strict=True):
        for f in ("msg_id", "dst", "t_arrive", "hop_src", "rss_dbm"):
            assert np.array_equal(getattr(d1, f), getattr(d2, f)), (
                f"{name}: deliveries differ between two runs with one seed (t={t}, {f})"
            )
    return {"offered": offered, "delivered": delivered, "stats": stats}
