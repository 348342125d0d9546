"""One ``channel`` backend for a batch of runs: every run's deliveries and statistics are
bit-identical to those of a backend carrying that run alone, whatever company it keeps.

The runs are small swarms of different shapes and seeds, spread out so that the backbone needs
multi-hop routes that break and heal, clusters share channels and hidden terminals matter, with
lossy settings so that every random draw counts (shadowing, slot collisions, overlaps, retries,
queue drops); traffic of every kind, including pings across the swarm and messages to oneself.
In the batch the runs' messages are interleaved row by row (each run's in its own order).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from simfc import network
from simfc.network import Deliveries, MsgKind, Transmissions
from simfc.network.channel import ChannelNetwork, factory, factory_many
from simfc.network.ideal import factory as ideal_factory
from simfc.network.ideal import factory_many as ideal_factory_many
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy

from .helpers import T0, scenario

FIELDS = ("msg_id", "dst", "t_arrive", "hop_src", "rss_dbm")
LOSSY = {"sinr_50_db": 14.0, "retry_limit": 2, "queue_packets": 3, "cluster_channels": [36, 40]}
SIZES = np.array([48, 64, 300, 1200])
ID_STRIDE = 1_000_000  # run r's messages are numbered from r * ID_STRIDE (global ids)


class Run:
    """One run's swarm, its own traffic and motion (from its own generator)."""

    def __init__(self, shape: list[int], seed: int, channel: dict[str, Any], pings: int = 4):
        self.scenario, self.hierarchy = scenario({"shape": shape}, channel)
        self.seed = seed
        self.pings = pings
        self.rng = np.random.default_rng(seed)
        h = self.hierarchy
        n = h.n
        self.n = n
        self.kids = [np.flatnonzero(h.parent == i).tolist() for i in range(n)]
        self.next_id = 0
        # backbone on a line far enough apart to need relays; followers round their leader
        spacing = self.rng.uniform(600.0, 1100.0)
        self.base = np.zeros((n, 3))
        bb = np.flatnonzero(h.layer == 1)
        self.base[bb, 0] = np.arange(len(bb)) * spacing
        for i in np.flatnonzero(h.layer > 1).tolist():
            r, a = self.rng.uniform(20.0, 650.0), self.rng.uniform(0.0, 2.0 * np.pi)
            self.base[i] = self.base[h.parent[i]] + [r * np.cos(a), r * np.sin(a), 0.0]
        self.base[:, 2] = 100.0 - 10.0 * (h.layer - 1)
        self.sway = self.rng.uniform(0.0, 2.0 * np.pi, n)

    def positions(self, t: float) -> np.ndarray:
        """The swarm breathes (backbone links come and go) and flies east, sideways swaying."""
        pos = self.base.copy()
        pos[:, 0] *= 1.0 + 0.35 * np.sin(0.08 * t)
        pos[:, 0] += 10.0 * t
        pos[:, 1] += 40.0 * np.sin(0.3 * t + self.sway)
        return pos

    def traffic(self, t: float) -> Transmissions:
        """This period's messages, run-local UAV indices, global message ids."""
        rng, n, parent = self.rng, self.n, self.hierarchy.parent
        rows: list[tuple[int, MsgKind, bool, list[int]]] = []
        for i in range(n):
            if self.kids[i] and rng.random() < 0.2:
                rows.append((i, MsgKind.STATUS, True, self.kids[i]))
            if parent[i] >= 0:
                sib = [j for j in self.kids[parent[i]] if j != i]
                if rng.random() < 0.2:  # to the cluster, and now and then to a non-partner
                    extra = [int(rng.integers(n))] if rng.random() < 0.2 else []
                    rows.append((i, MsgKind.BEACON, True, [*sib, int(parent[i]), *extra]))
                if sib and rng.random() < 0.15:
                    rows.append((i, MsgKind.LOCATION, False, sib[:1]))
        for _ in range(int(rng.integers(0, self.pings + 1))):  # across the swarm, or to oneself
            a, b = (int(x) for x in rng.integers(0, n, 2))
            rows.append((a, MsgKind.PING_REQUEST, False, [b]))
        if rng.random() < 0.1:  # a broadcast nobody is meant to hear
            rows.append((int(rng.integers(n)), MsgKind.BEACON, True, []))
        m = len(rows)
        ids = np.arange(self.next_id, self.next_id + m, dtype=np.int64)
        self.next_id += m
        return Transmissions(
            msg_id=ids + self.seed * ID_STRIDE,
            src=np.asarray([r[0] for r in rows], dtype=np.int64),
            kind=np.asarray([int(r[1]) for r in rows], dtype=np.int64),
            size_bytes=SIZES[rng.integers(0, len(SIZES), m)].astype(np.int64),
            t_sent=t + rng.uniform(0.0, T0 * 0.999, m),
            broadcast=np.asarray([r[2] for r in rows], dtype=bool),
            rx_msg=np.repeat(np.arange(m), [len(r[3]) for r in rows]).astype(np.int64),
            rx_dst=np.asarray([x for r in rows for x in r[3]], dtype=np.int64),
        )


def interleave(
    parts: list[Transmissions], off: np.ndarray, rng: np.random.Generator
) -> Transmissions:
    """The runs' messages as one table with global UAV indices, rows (and receptions) of the
    runs shuffled together, each run's in its own order."""
    owner = np.concatenate([np.full(p.m, r) for r, p in enumerate(parts)]).astype(np.int64)
    rng.shuffle(owner)
    row_of = [np.flatnonzero(owner == r) for r in range(len(parts))]  # run r's rows, in order
    m = len(owner)
    cols: dict[str, np.ndarray] = {
        "msg_id": np.zeros(m, np.int64),
        "src": np.zeros(m, np.int64),
        "kind": np.zeros(m, np.int64),
        "size_bytes": np.zeros(m, np.int64),
        "t_sent": np.zeros(m),
        "broadcast": np.zeros(m, bool),
    }
    for r, p in enumerate(parts):
        g = row_of[r]
        for k in cols:
            cols[k][g] = getattr(p, k)
        cols["src"][g] += off[r]
    rx_owner = np.concatenate([np.full(len(p.rx_msg), r) for r, p in enumerate(parts)])
    rng.shuffle(rx_owner)
    rx_msg = np.zeros(len(rx_owner), np.int64)
    rx_dst = np.zeros(len(rx_owner), np.int64)
    for r, p in enumerate(parts):
        at = np.flatnonzero(rx_owner == r)
        rx_msg[at] = row_of[r][p.rx_msg]
        rx_dst[at] = p.rx_dst + off[r]
    return Transmissions(**cols, rx_msg=rx_msg, rx_dst=rx_dst)


def compare(
    runs: list[Run],
    periods: int,
    alone_factory: Any = factory,
    many_factory: Any = factory_many,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Step the batch and each run alone on the same messages; assert every delivery array
    and every run's statistics are identical. Returns the runs' statistics."""
    scs: list[Scenario] = [r.scenario for r in runs]
    hs: list[Hierarchy] = [r.hierarchy for r in runs]
    rng_of = [np.random.default_rng(1000 + r.seed) for r in runs]  # the backends' streams
    alone = [alone_factory(s, h, np.random.default_rng(1000 + r.seed)) for s, h, r in
             zip(scs, hs, runs, strict=True)]  # fmt: skip
    batch = many_factory(scs, hs, rng_of)
    off = np.concatenate([[0], np.cumsum([r.n for r in runs])])
    shuffle = np.random.default_rng(seed)
    for k in range(periods):
        t = round(k * T0, 9)
        pos = [r.positions(t) for r in runs]
        tx = [r.traffic(t) if k < periods - 30 else Transmissions() for r in runs]
        got = batch.step(t, T0, np.concatenate(pos), interleave(tx, off, shuffle))
        run_of = np.searchsorted(off, got.dst, side="right") - 1
        assert np.all(np.diff(run_of) >= 0), "the batch's deliveries are grouped by run"
        for r, net in enumerate(alone):
            d = net.step(t, T0, pos[r], tx[r])
            sel = run_of == r
            mine = Deliveries(
                got.msg_id[sel], got.dst[sel] - off[r], got.t_arrive[sel],
                got.hop_src[sel] - off[r], got.rss_dbm[sel],
            )  # fmt: skip
            for f in FIELDS:
                a, b = getattr(mine, f), getattr(d, f)
                assert a.dtype == b.dtype and np.array_equal(a, b), (
                    f"run {r} (seed {runs[r].seed}), period {k}: {f} differs in the batch"
                )
    stats = [net.stats() for net in alone]
    for r, st in enumerate(stats):
        assert json.dumps(batch.stats_of(r), sort_keys=True) == json.dumps(st, sort_keys=True)
    return stats


@pytest.mark.parametrize(
    ("shapes", "channel", "periods"),
    [
        ([[3, 2], [4, 1], [2, 2, 1], [3, 2]], LOSSY, 400),
        ([[5, 1], [3, 3]], {"retry_limit": 1, "queue_packets": 2, "sinr_50_db": 16.0}, 300),
        ([[4, 2], [2, 1], [6, 1]], {"cluster_channels": [36]}, 300),
        # clusters bigger than a k-d tree leaf: their pairs come from a tree per (run, channel)
        ([[2, 20], [3, 2], [2, 18]], {"cluster_channels": [36], "sinr_50_db": 12.0}, 150),
    ],
)
def test_a_batch_is_bit_identical_to_its_runs_alone(
    shapes: list[list[int]], channel: dict[str, Any], periods: int
) -> None:
    runs = [Run(shape, seed=11 + 7 * k, channel=channel) for k, shape in enumerate(shapes)]
    stats = compare(runs, periods)
    # the settings bite: losses of every cause but the rare ones, multi-hop, routing
    lost = {c: sum(s["lost"][c] for s in stats) for c in stats[0]["lost"]}
    assert sum(s["delivered"] for s in stats) > 0
    assert lost["per_error"] > 0 and lost["retry_exhausted"] + lost["no_route"] > 0
    assert sum(s["attempts"] for s in stats) > sum(s["frames_sent"] for s in stats)
    assert all(s["routing"]["topology_refreshes"] >= 1 for s in stats)  # routes were found


def test_lossy_batch_loses_to_collisions_and_queues_too() -> None:
    busy = {**LOSSY, "queue_packets": 1, "cluster_channels": [36]}
    runs = [
        Run([4, 2], seed=5, channel=busy, pings=40),
        Run([3, 3], seed=6, channel=busy, pings=40),
    ]
    stats = compare(runs, 300)
    lost = {c: sum(s["lost"][c] for s in stats) for c in stats[0]["lost"]}
    assert lost["collision"] > 0 and lost["queue_drop"] > 0
    assert sum(s["attempt_failures"]["collision"] for s in stats) > 0


def test_one_run_through_the_batch_path_is_the_run_alone() -> None:
    compare([Run([3, 2], seed=3, channel=LOSSY)], 200)


def test_the_same_run_twice_in_a_batch_gives_the_same_numbers_twice() -> None:
    a, b = Run([3, 2], seed=9, channel=LOSSY), Run([3, 2], seed=9, channel=LOSSY)
    b.seed = 9  # same messages, same streams
    stats = compare([a, b], 200)
    assert json.dumps(stats[0], sort_keys=True) == json.dumps(stats[1], sort_keys=True)


def test_the_ideal_backend_batches_too() -> None:
    runs = [Run([3, 2], seed=1, channel={}), Run([2, 1], seed=2, channel={})]
    compare(runs, 100, ideal_factory, ideal_factory_many)


def test_runs_of_one_backend_must_share_the_channel_settings() -> None:
    a, b = Run([2, 1], seed=1, channel={}), Run([2, 1], seed=2, channel=LOSSY)
    rngs = [np.random.default_rng(0), np.random.default_rng(1)]
    with pytest.raises(ValueError, match="share"):
        factory_many([a.scenario, b.scenario], [a.hierarchy, b.hierarchy], rngs)


def test_a_batch_has_no_single_stats() -> None:
    runs = [Run([2, 1], seed=1, channel={}), Run([2, 1], seed=2, channel={})]
    net = factory_many(
        [r.scenario for r in runs], [r.hierarchy for r in runs], [np.random.default_rng(0)] * 2
    )
    with pytest.raises(ValueError, match="stats_of"):
        net.stats()
    assert net.stats_of(1)["backend"] == "channel"


def test_the_registry_finds_batch_factories() -> None:
    assert network.get_many("channel") is factory_many
    assert network.get_many("ideal") is ideal_factory_many

    def lone(scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator) -> Any:
        return ideal_factory(scenario, hierarchy, rng)

    network.register("lone-test", lone)
    try:
        assert network.get_many("lone-test") is None
        network.register("lone-test", lone, many=ideal_factory_many)
        assert network.get_many("lone-test") is ideal_factory_many
    finally:
        network.registry._REGISTRY.pop("lone-test", None)
        network.registry._MANY.pop("lone-test", None)


def test_the_factory_is_a_batch_of_one() -> None:
    r = Run([2, 1], seed=4, channel={})
    assert isinstance(factory(r.scenario, r.hierarchy, np.random.default_rng(0)), ChannelNetwork)


def test_the_package_exports_exist() -> None:
    import simfc.network.channel as ch

    assert len(set(ch.__all__)) == len(ch.__all__)  # (ruff keeps the list sorted)
    assert all(hasattr(ch, name) for name in ch.__all__)


def test_a_simulated_batch_with_the_channel_is_bit_identical_to_its_runs_alone(
    make_scenario: Any,
) -> None:
    """The whole loop, with one channel backend for the batch: each run as it is alone."""
    from simfc.results import metrics_json
    from simfc.simulation import simulate, simulate_batch

    built: list[int] = []

    def single(*args: Any) -> Any:
        built.append(1)
        return factory(*args)

    def many(scenarios: list[Scenario], *args: Any) -> Any:
        built.append(len(scenarios))
        return factory_many(scenarios, *args)

    network.register("channel-counted", single, many=many)
    common = (
        "network.backend=channel-counted",
        "wind.gust_sigma_mps=0.5",
        "pingall.start_s=0",
        "network.channel.sinr_50_db=38.0",
        "network.channel.retry_limit=1",
        "swarm.follower_radius_m=40.0",
    )
    try:
        runs = [
            make_scenario(*common, f"scenario.seed={seed}", f"timing.T22_s={T22}")
            for seed, T22 in ((1, 5.0), (2, 8.0), (3, 5.0))
        ]
        alone = [simulate(r) for r in runs]
        built.clear()
        together = simulate_batch(runs)
        assert built == [3]  # one backend for the three runs
    finally:
        network.registry._REGISTRY.pop("channel-counted", None)
        network.registry._MANY.pop("channel-counted", None)
    for a, b in zip(alone, together, strict=True):
        assert metrics_json(a.metrics) == metrics_json(b.metrics)
        for k, col in a.trajectory.items():
            assert np.array_equal(col, b.trajectory[k]), k
    assert sum(sum(r.metrics["network"]["lost"].values()) for r in alone) > 0  # draws mattered
