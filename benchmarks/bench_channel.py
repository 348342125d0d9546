"""Micro-benchmark of the ``channel`` network backend: microseconds per UAV-step.

For each N, the built-in ``line`` scenario with a generated hierarchy of N UAVs
(``swarm.size=N``, ``swarm.backbone=round(sqrt(N))``, as ``bench_loop.py``), in its initial
formation, flying east at 10 m/s as a rigid body. The traffic is that of the protocol without
PingAll: every leader broadcasts a STATUS (64 B) to its followers once a second, every follower
broadcasts a BEACON (48 B) to its cluster (its leader and siblings) once a second, each UAV at
its own random phase; the backend adds its own HELLO/TC traffic on the backbone. Only
``backend.step`` is timed (building the messages is not), after a warm-up long enough for the
backbone routing to converge.

Usage::

    python benchmarks/bench_channel.py                 # N = 10^3 and 10^4
    python benchmarks/bench_channel.py --sizes 1000 --steps 50
    python benchmarks/bench_channel.py --sizes 9 --replicas 60   # 60 small swarms, one batch

With ``--replicas R``, R swarms of N UAVs (each with its own seed) run as one batch through the
backend's ``factory_many``; the figures are per UAV-step over the whole batch.

The issue's budget for the channel model: well under 2 us per UAV per step at N = 10^4 (the
whole loop must reach 500,000 UAV-steps/s). Exit status 0 when the N = 10^4 figure is under
2 us, 1 otherwise.
"""

from __future__ import annotations

import os

# numpy must see these before it is imported: one core, no BLAS thread pool
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from simfc import scenario as sc  # noqa: E402
from simfc.network import MsgKind, Transmissions, get, get_many  # noqa: E402
from simfc.swarm import build_hierarchy, initial_positions  # noqa: E402

BUDGET_US = 2.0  # per UAV-step at N = 10^4
SIZES = (1_000, 10_000)
STATUS_BYTES, BEACON_BYTES = 64, 48
SPEED_MPS = 10.0


class Traffic:
    """STATUS (leader -> followers) and BEACON (follower -> cluster) broadcasts, 1/s each."""

    def __init__(self, parent: np.ndarray, rng: np.random.Generator):
        n = len(parent)
        self.n = n
        self.phase = rng.uniform(0.0, 1.0, n)
        f = np.flatnonzero(parent >= 0)
        # children of each node, as CSR
        order = f[np.argsort(parent[f], kind="stable")]
        self.kids = order
        self.kid_ptr = np.searchsorted(parent[order], np.arange(n + 1))
        self.parent = parent
        self.next_id = 0

    def members(self, i: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For nodes ``i``: (row, child) pairs of their children."""
        lo, hi = self.kid_ptr[i], self.kid_ptr[i + 1]
        cnt = hi - lo
        row = np.repeat(np.arange(len(i)), cnt)
        off = np.repeat(lo - (np.cumsum(cnt) - cnt), cnt)
        return row, self.kids[np.arange(len(row)) + off]

    def at(self, t: float, dt: float) -> Transmissions:
        lo, hi = t % 1.0, (t % 1.0) + dt
        due = np.flatnonzero(((self.phase >= lo) & (self.phase < hi)) | (self.phase < hi - 1.0))
        leads = due[self.kid_ptr[due + 1] > self.kid_ptr[due]]
        fol = due[self.parent[due] >= 0]
        src = np.concatenate([leads, fol])
        kind = np.r_[
            np.full(len(leads), int(MsgKind.STATUS)), np.full(len(fol), int(MsgKind.BEACON))
        ]
        size = np.where(kind == int(MsgKind.STATUS), STATUS_BYTES, BEACON_BYTES)
        r1, d1 = self.members(leads)
        r2, d2 = self.members(self.parent[fol])  # the follower's cluster (siblings) ...
        keep = d2 != fol[r2]
        r2, d2 = r2[keep] + len(leads), d2[keep]
        r3 = np.arange(len(fol)) + len(leads)  # ... and its leader
        rx_msg = np.concatenate([r1, r2, r3])
        rx_dst = np.concatenate([d1, d2, self.parent[fol]])
        o = np.argsort(rx_msg, kind="stable")
        m = len(src)
        ids = np.arange(self.next_id, self.next_id + m)
        self.next_id += m
        t_sent = t + (self.phase[src] - lo) % 1.0
        return Transmissions(
            msg_id=ids,
            src=src,
            kind=kind,
            size_bytes=size,
            t_sent=np.minimum(t_sent, t + dt * (1 - 1e-9)),
            broadcast=np.ones(m, dtype=bool),
            rx_msg=rx_msg[o],
            rx_dst=rx_dst[o],
        )


def _batch(parts: list[Transmissions], sizes: list[int], id_stride: int) -> Transmissions:
    """The replicas' messages as one table: global UAV indices, message ids apart."""
    off = np.concatenate([[0], np.cumsum(sizes)])
    shifted = [
        Transmissions(
            msg_id=p.msg_id + r * id_stride,
            src=p.src + off[r],
            kind=p.kind,
            size_bytes=p.size_bytes,
            t_sent=p.t_sent,
            broadcast=p.broadcast,
            rx_msg=p.rx_msg,
            rx_dst=p.rx_dst + off[r],
        )
        for r, p in enumerate(parts)
    ]
    return Transmissions.concat(shifted)


def run(n: int, steps: int, warmup: int, seed: int = 1, replicas: int = 1) -> dict[str, float]:
    scenario = sc.load(
        "line",
        [f"swarm.size={n}", f"swarm.backbone={round(math.sqrt(n))}", "pingall.enabled=false"],
    )
    h = build_hierarchy(scenario.swarm)
    rngs = [np.random.default_rng(seed + 17 * r) for r in range(replicas)]
    pos0s = [
        initial_positions(scenario.swarm, h, np.zeros(2), 0.0, scenario.flocking.r1_m, g)
        for g in rngs
    ]
    traffics = [Traffic(h.parent, g) for g in rngs]
    nets = [np.random.default_rng(seed + 1 + 17 * r) for r in range(replicas)]
    if replicas == 1:
        net = get("channel")(scenario, h, nets[0])
        traffic, pos0 = traffics[0], pos0s[0]
    else:
        many = get_many("channel")
        assert many is not None
        net = many([scenario] * replicas, [h] * replicas, nets)
        pos0 = np.concatenate(pos0s)
    dt = scenario.timing.T0_s
    spent = cpu = 0.0
    receptions = 0
    delivered = 0
    for k in range(warmup + steps):
        t = k * dt
        pos = pos0 + np.array([SPEED_MPS * t, 0.0, 0.0])
        if replicas == 1:
            tx = traffic.at(t, dt)
        else:
            tx = _batch([tr.at(t, dt) for tr in traffics], [h.n] * replicas, 1 << 40)
        start, start_cpu = time.perf_counter(), time.process_time()
        d = net.step(t, dt, pos, tx)
        took, took_cpu = time.perf_counter() - start, time.process_time() - start_cpu
        if k >= warmup:
            spent += took
            cpu += took_cpu
            receptions += len(tx.rx_msg)
            delivered += d.d
    st = net.stats() if replicas == 1 else net.stats_of(0)
    total = n * replicas
    return {
        "n": total,
        "us_per_uav_step": spent / (total * steps) * 1e6,
        "cpu_us_per_uav_step": cpu / (total * steps) * 1e6,
        "ms_per_step": spent / steps * 1e3,
        "rx_per_step": receptions / steps,
        "delivery": delivered / max(receptions, 1),
        "routing_per_s": st["routing_packets"] / ((warmup + steps) * dt),
        "links": st["routing"]["symmetric_links"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--steps", type=int, default=100, help="timed control periods")
    parser.add_argument("--warmup", type=int, default=100, help="untimed periods first")
    parser.add_argument("--replicas", type=int, default=1, help="swarms of N run as one batch")
    args = parser.parse_args(argv)
    print(
        f"simfc channel backend: line scenario, T0 = 0.1 s, STATUS + BEACON 1/s, no PingAll; "
        f"python {platform.python_version()}, numpy {np.__version__}, one thread"
    )
    header = (
        f"{'N':>7} {'us/UAV-step':>12} {'CPU us':>7} {'ms/step':>9} {'receptions/step':>16} "
        f"{'delivered':>10} {'routing pkt/s':>14} {'bb links':>9}"
    )
    print(header)
    print("-" * len(header))
    ok = True
    for n in args.sizes:
        r = run(n, args.steps, args.warmup, replicas=args.replicas)
        label = str(n) if args.replicas == 1 else f"{args.replicas}x{n}"
        print(
            f"{label:>7} {r['us_per_uav_step']:>12.3f} {r['cpu_us_per_uav_step']:>7.3f} "
            f"{r['ms_per_step']:>9.2f} "
            f"{r['rx_per_step']:>16,.0f} {r['delivery']:>10.3f} {r['routing_per_s']:>14,.0f} "
            f"{r['links']:>9,}",
            flush=True,
        )
        if n == 10_000 and args.replicas == 1:
            met = r["us_per_uav_step"] < BUDGET_US
            ok &= met
            print(
                f"budget: < {BUDGET_US:g} us per UAV-step at N = 10,000: "
                f"{r['us_per_uav_step']:.3f} ({'met' if met else 'NOT met'})"
            )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
