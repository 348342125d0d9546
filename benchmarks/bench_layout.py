"""Benchmark of the start formations of large swarms: wall time to choose a hierarchy from
``swarm.size`` alone and to lay it out, 10^3 to 10^5 UAVs.

For each N, the built-in ``line`` scenario with ``swarm.size=N`` alone, the channel's bound
raised to N (``network.channel.per_layer_max_uavs``: one channel a layer, as on the ideal
network, which carries any load) and the least r2 of ``R2_M`` at which N UAVs fit in eight
layers. Past about 1,500 UAVs at r2 = 70 m the compact lattice packing has no room and the
layers spread (``simfc.formation.spread_positions``). It prints the hierarchy's layer counts,
the seconds to choose it (``swarm.hierarchy_of``: the shapes tried lay out until one fits),
the seconds to lay it out (``world.initial_state``), the least same-layer gap (at least the
scheme's ``r_t + r1``, 8 m at the defaults; 9.6 m where the formation holds the radius
widened for the receivers) and the least and largest distance of a follower from its leader
(inside the envelope's ``[inner, outer]``); it checks both and exits 1 where one fails.

    python benchmarks/bench_layout.py              # 10^3, 10^4 and 10^5 UAVs (~5 min)
    python benchmarks/bench_layout.py --sizes 10000
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

from simfc import scenario as sc
from simfc.formation import Envelope
from simfc.separation import threat_radius
from simfc.swarm import hierarchy_of
from simfc.world import build_world, initial_state

# r2 for each N: 70 m (the default) holds 10^4 in eight layers, 10^5 needs 250 m
R2_M = {1_000: 70.0, 10_000: 70.0, 100_000: 250.0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=sorted(R2_M))
    a = ap.parse_args()
    print(
        f"{'N':>7} {'r2 m':>6} {'layers':<44} {'choose s':>9} {'lay out s':>10} "
        f"{'gap m':>7} {'lead m':>13}"
    )
    ok = True
    for n in a.sizes:
        r2 = R2_M.get(n, 70.0)
        s = sc.load(
            "line",
            [
                f"swarm.size={n}",
                f"network.channel.per_layer_max_uavs={n}",
                f"flocking.r2_m={r2}",
                "network.backend=ideal",
            ],
        )
        t0 = time.perf_counter()
        hierarchy_of(s)
        t1 = time.perf_counter()
        w = build_world(s)  # (the hierarchy's shape is memoised: swarm.auto_shape)
        t2 = time.perf_counter()
        pos = initial_state(w).pos
        t3 = time.perf_counter()
        h = w.hierarchy
        # the gap held: the start radius where the formation holds it, else the scheme's
        # (world.initial_state)
        env = Envelope.of(s.flocking.r1_m, r2, threat_radius(s.flocking))
        gap = min(
            float(cKDTree(pos[h.layer == k]).query(pos[h.layer == k], k=2)[0][:, 1].min())
            for k in np.unique(h.layer)
            if np.sum(h.layer == k) > 1
        )
        f = np.flatnonzero(h.parent >= 0)
        d = np.linalg.norm(pos[f] - pos[h.parent[f]], axis=1)
        valid = gap >= env.min_gap - 1e-6 and d.min() >= env.inner - 1e-6
        valid = valid and d.max() <= env.outer + 1e-6
        ok = ok and valid
        counts = " ".join(str(c) for c in np.bincount(h.layer)[1:])
        print(
            f"{n:>7} {r2:>6g} {counts:<44} {t1 - t0:>9.1f} {t3 - t2:>10.1f} {gap:>7.2f} "
            f"{d.min():>5.1f}-{d.max():<5.1f}{'' if valid else '  INVALID'}",
            flush=True,
        )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
