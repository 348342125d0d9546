"""Benchmark of the ``ns3`` backend: wall time per simulated second and the real-time factor.

:class:`~simfc.network.ns3.NS3Network` is driven directly, control period by control period
(T0 = 0.1 s), with the positions of the built-in ``line`` scenario's formation
(``world.build_world`` / ``initial_state``) flying east at 10 m/s, and a SIMFC-like load:

- leader status: every 5 s (T22) per leader, one broadcast to its followers;
- beacon: every 1 s per follower, one broadcast to its radio cell (a station's AP and sibling
  stations; the backbone for a layer-1 follower);
- PingAll (``--no-ping`` turns it off), scheduled by :class:`simfc.pingall.PingAll`: at the
  paper's rate (OMNeT++'s PingApp to every node: one request per UAV per second, to its peers
  in turn), or with ``--all-pairs`` every UAV pings every peer every second (n - 1 times the
  load, a stress); a request is answered, by a unicast reply, in the control period it arrives
  in.

Each UAV's timers have a random phase (fixed seed); every message leaves ``U[0, 2 ms)`` after
its control tick (``network.send_jitter_s``, as in the simulation loop). Two swarms: the paper's
9 UAVs (``swarm.shape = [3, 2]``) and 30 UAVs (``swarm.shape = [3, 9]``). ``wall/sim s`` is the
wall time of the step loop over the simulated time (ns-3's warm-up and the build are timed
apart), ``RTF`` is simulated over wall time, ``cpu/sim s`` the process's CPU time per simulated
second (what the figure would be on an otherwise idle machine), ``in step`` the share of the
loop spent inside ``NS3Network.step`` (the rest is this script's load generator). Targets: 9
UAVs at least 20x real time, 30 UAVs at least 5x, both with PingAll at the paper's rate. Peak
memory is the process's maximum resident set (ns-3 and cppyy included).

Usage::

    python benchmarks/bench_ns3.py               # 9 and 30 UAVs, 60 s each, with PingAll
    python benchmarks/bench_ns3.py --quick       # 20 s each
    python benchmarks/bench_ns3.py --no-ping --duration 120
    python benchmarks/bench_ns3.py --all-pairs   # every UAV pings every peer every second
    python benchmarks/bench_ns3.py --sizes 30 --ping-peers 5   # all-pairs to 5 peers per UAV

Exit status 0 when every target that was measured is met, 1 otherwise.
"""

from __future__ import annotations

import os

# numpy must see these before it is imported: no BLAS thread pool beside ns-3
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402

from simfc import scenario as sc  # noqa: E402
from simfc.network.base import Deliveries, MsgKind, Transmissions  # noqa: E402
from simfc.pingall import PingAll  # noqa: E402
from simfc.rng import stream  # noqa: E402
from simfc.scenario import PingAllSection  # noqa: E402
from simfc.world import build_world, initial_state  # noqa: E402

T0_S = 0.1
SPEED_MPS = 10.0
STATUS_S = 5.0
BEACON_S = 1.0
PING_S = 1.0
SIZES = {9: [3, 2], 30: [3, 9]}
TARGET_RTF = {9: 20.0, 30: 5.0}
STATUS_BYTES, BEACON_BYTES, PING_BYTES = 64, 48, 64


@dataclass
class Result:
    n: int
    sim_s: float
    wall_s: float
    cpu_s: float
    step_s: float
    build_s: float
    warmup_wall_s: float
    offered: dict[str, int]
    delivered: dict[str, int]
    routing_packets: int

    @property
    def wall_per_sim_s(self) -> float:
        return self.wall_s / self.sim_s

    @property
    def rtf(self) -> float:
        return self.sim_s / self.wall_s


class Load:
    """The synthetic SIMFC-like traffic: phases, message ids, pending ping replies."""

    def __init__(
        self,
        parent: np.ndarray,
        backbone: np.ndarray,
        ping: bool,
        rng: np.random.Generator,
        peers: int | None = None,
        all_pairs: bool = False,
    ) -> None:
        n = len(parent)
        self.n = n
        self.parent = parent
        self.leaders = np.unique(parent[parent >= 0])
        self.followers = np.flatnonzero(parent >= 0)
        # a follower's radio cell: the backbone for layer 1, else its AP and sibling stations
        self.cell = {}
        for i in self.followers.tolist():
            if backbone[i]:
                c = np.flatnonzero(backbone)
            else:
                c = np.concatenate([[parent[i]], np.flatnonzero((parent == parent[i]) & ~backbone)])
            self.cell[i] = c[c != i]
        self.ping = ping
        self.phase_status = rng.random(n) * STATUS_S
        self.phase_beacon = rng.random(n) * BEACON_S
        self.next_id = 0
        self.replies: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        # PingAll's own schedule (simfc.pingall): round-robin (the paper's OMNeT++ PingApp, one
        # request per UAV per second) or all-pairs (every peer every second, or k of them)
        section = PingAllSection(
            start_s=0.0,
            interval_s=PING_S,
            pattern="all-pairs" if all_pairs or peers else "round-robin",
            peers=peers,
        )
        self.pingall = PingAll.start(section, n, rng)

    @staticmethod
    def _fires(t: float, phase: np.ndarray, period: float) -> np.ndarray:
        """Whether a timer of ``period`` and ``phase`` fires in ``[t, t + T0)``."""
        k = np.ceil((t - phase) / period - 1e-9)
        return phase + k * period < t + T0_S - 1e-9

    def _table(
        self,
        t_sent: np.ndarray,
        src: np.ndarray,
        kind: int,
        size: int,
        broadcast: bool,
        rx_msg: np.ndarray,
        rx_dst: np.ndarray,
    ) -> Transmissions:
        m = len(src)
        ids = np.arange(self.next_id, self.next_id + m, dtype=np.int64)
        self.next_id += m
        return Transmissions(
            msg_id=ids,
            src=src.astype(np.int64),
            kind=np.full(m, int(kind), dtype=np.int64),
            size_bytes=np.full(m, size, dtype=np.int64),
            t_sent=t_sent.astype(np.float64),
            broadcast=np.full(m, broadcast),
            rx_msg=rx_msg.astype(np.int64),
            rx_dst=rx_dst.astype(np.int64),
        )

    def _broadcasts(
        self,
        t: float,
        senders: np.ndarray,
        receivers: dict[int, np.ndarray],
        kind: int,
        size: int,
    ) -> Transmissions:
        """One broadcast per sender at ``t``, to ``receivers[sender]``."""
        if not len(senders):
            return Transmissions()
        dsts = [receivers[i] for i in senders.tolist()]
        rows = np.repeat(np.arange(len(senders)), [len(d) for d in dsts])
        return self._table(
            np.full(len(senders), t), senders, kind, size, True, rows, np.concatenate(dsts)
        )

    def messages(self, t: float) -> Transmissions:
        parts: list[Transmissions] = []
        # status: each leader to its followers; beacon: each follower to its radio cell
        lead = self.leaders[self._fires(t, self.phase_status[self.leaders], STATUS_S)]
        kids = {j: np.flatnonzero(self.parent == j) for j in lead.tolist()}
        parts.append(self._broadcasts(t, lead, kids, MsgKind.STATUS, STATUS_BYTES))
        fol = self.followers[self._fires(t, self.phase_beacon[self.followers], BEACON_S)]
        parts.append(self._broadcasts(t, fol, self.cell, MsgKind.BEACON, BEACON_BYTES))
        if self.ping:
            # replies to the requests that arrived in the previous period
            for req_src, req_dst, t_arr in self.replies:
                m = len(req_src)
                parts.append(
                    self._table(
                        np.maximum(t_arr, t),
                        req_dst,
                        MsgKind.PING_REPLY,
                        PING_BYTES,
                        False,
                        np.arange(m),
                        req_src,
                    )
                )
            self.replies = []
            a, b = self.pingall.requests(t)
            if len(a):
                parts.append(
                    self._table(
                        np.full(len(a), t),
                        a,
                        MsgKind.PING_REQUEST,
                        PING_BYTES,
                        False,
                        np.arange(len(a)),
                        b,
                    )
                )
        return Transmissions.concat(parts)

    def received(self, d: Deliveries, kind: np.ndarray, src: np.ndarray) -> None:
        """Queue a reply to every request in ``d`` (``kind``/``src`` of each delivery)."""
        req = kind == MsgKind.PING_REQUEST
        if req.any():
            self.replies.append((src[req], d.dst[req], d.t_arrive[req]))


def run(
    n: int,
    duration_s: float,
    ping: bool,
    seed: int = 1,
    peers: int | None = None,
    all_pairs: bool = False,
) -> Result:
    from simfc.network.ns3 import NS3Network

    scenario = sc.load("line", [f"swarm.shape={SIZES[n]}", f"scenario.seed={seed}"])
    world = build_world(scenario)
    state = initial_state(world)
    parent = world.hierarchy.parent
    heading = np.array([1.0, 0.0, 0.0])
    t_build = time.perf_counter()
    net = NS3Network(
        scenario,
        world.hierarchy,
        stream(seed, "channel"),
        send_jitter_s=scenario.network.send_jitter_s,  # as the simulation loop does
    )
    build_s = time.perf_counter() - t_build
    load = Load(
        parent, world.hierarchy.layer == 1, ping, np.random.default_rng(seed), peers, all_pairs
    )
    offered = {k.name.lower(): 0 for k in MsgKind}
    delivered = {k.name.lower(): 0 for k in MsgKind}
    # msg_id -> kind and sender (ids are consecutive from 0)
    kind_of = np.zeros(0, dtype=np.int64)
    src_of = np.zeros(0, dtype=np.int64)
    try:
        t_warm = time.perf_counter()
        net.start(state.pos)  # ns-3's warm-up, timed apart
        warmup_wall = time.perf_counter() - t_warm
        steps = math.ceil(duration_s / T0_S - 1e-9)
        in_step = 0.0
        cpu0 = time.process_time()
        start = time.perf_counter()
        for k in range(steps):
            t = k * T0_S
            tx = load.messages(t)
            if tx.m:
                kind_of = np.concatenate([kind_of[: tx.msg_id[0]], tx.kind])
                src_of = np.concatenate([src_of[: tx.msg_id[0]], tx.src])
            kinds, counts = np.unique(tx.kind[tx.rx_msg], return_counts=True)
            for kind, count in zip(kinds.tolist(), counts.tolist(), strict=True):
                offered[MsgKind(kind).name.lower()] += count
            pos = state.pos + SPEED_MPS * heading * t
            t_step = time.perf_counter()
            d = net.step(t, T0_S, pos, tx)
            in_step += time.perf_counter() - t_step
            kinds, counts = np.unique(kind_of[d.msg_id], return_counts=True)
            for kind, count in zip(kinds.tolist(), counts.tolist(), strict=True):
                delivered[MsgKind(kind).name.lower()] += count
            load.received(d, kind_of[d.msg_id], src_of[d.msg_id])
        wall = time.perf_counter() - start
        cpu = time.process_time() - cpu0
        routing = int(net.stats()["routing_packets"])
    finally:
        net.close()
    return Result(
        n=n,
        sim_s=steps * T0_S,
        wall_s=wall,
        cpu_s=cpu,
        step_s=in_step,
        build_s=build_s,
        warmup_wall_s=warmup_wall,
        offered=offered,
        delivered=delivered,
        routing_packets=routing,
    )


def _ratio(r: Result, kind: str) -> str:
    o = r.offered[kind]
    return f"{r.delivered[kind] / o:6.1%}" if o else f"{'-':>6}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 s of flight per swarm")
    parser.add_argument("--duration", type=float, default=None, help="flight time (s)")
    parser.add_argument("--no-ping", action="store_true", help="control traffic only")
    parser.add_argument("--sizes", type=int, nargs="+", default=None, choices=sorted(SIZES))
    parser.add_argument(
        "--ping-peers", type=int, default=None, help="all-pairs, to K random peers per UAV"
    )
    parser.add_argument(
        "--all-pairs",
        action="store_true",
        help="every UAV pings every peer every second (n - 1 times the paper's rate)",
    )
    args = parser.parse_args(argv)
    duration = args.duration or (20.0 if args.quick else 60.0)
    sizes = args.sizes or sorted(SIZES)
    ping = not args.no_ping

    t_import = time.perf_counter()
    import simfc.network.ns3 as ns3_backend

    import_s = time.perf_counter() - t_import
    print(
        f"simfc ns3 backend: ns-3 {ns3_backend.NS3_VERSION}, python {platform.python_version()}; "
        f"line formation at {SPEED_MPS:g} m/s, T0 = {T0_S:g} s, {duration:g} s per swarm; "
        f"status every {STATUS_S:g} s, beacon every {BEACON_S:g} s"
        + (f", PingAll every {PING_S:g} s" if ping else ", no PingAll")
        + (" round-robin" if ping and not (args.all_pairs or args.ping_peers) else "")
        + (" to every peer" if ping and args.all_pairs and not args.ping_peers else "")
        + (f" to {args.ping_peers} peers per UAV" if ping and args.ping_peers else "")
    )
    print(f"import of ns-3 and the bindings: {import_s:.1f} s")
    header = (
        f"{'UAVs':>5} {'build s':>8} {'warm-up s':>10} {'wall s':>8} {'wall/sim s':>11} "
        f"{'RTF':>7} {'cpu/sim s':>10} {'in step':>8} {'status':>7} {'beacon':>7} "
        f"{'ping rq':>7} {'ping rp':>7} {'OLSR pk':>8}"
    )
    print(header)
    print("-" * len(header))
    ok = True
    for n in sizes:
        r = run(n, duration, ping, peers=args.ping_peers, all_pairs=args.all_pairs)
        print(
            f"{r.n:>5} {r.build_s:>8.2f} {r.warmup_wall_s:>10.3f} {r.wall_s:>8.2f} "
            f"{r.wall_per_sim_s * 1e3:>8.1f} ms {r.rtf:>6.1f}x "
            f"{r.cpu_s / r.sim_s * 1e3:>7.1f} ms {r.step_s / r.wall_s:>8.0%} "
            f"{_ratio(r, 'status'):>7} "
            f"{_ratio(r, 'beacon'):>7} {_ratio(r, 'ping_request'):>7} "
            f"{_ratio(r, 'ping_reply'):>7} {r.routing_packets:>8}",
            flush=True,
        )
        if ping and not (args.ping_peers or args.all_pairs):
            met = r.rtf >= TARGET_RTF[n]
            ok &= met
            print(
                f"       target: >= {TARGET_RTF[n]:g}x real time with PingAll: "
                f"{r.rtf:.1f}x ({'met' if met else 'NOT met'})"
            )
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"peak resident memory: {peak_mb:.0f} MB")
    print(
        "cpu/sim s: process CPU time per simulated second (the machine's other load aside); "
        "in step: share of the loop spent in NS3Network.step; delivery columns: fraction of "
        "intended receptions delivered"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
