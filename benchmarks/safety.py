"""The safety campaign: generated hierarchies of depth 2-4, 9 to 1,000 UAVs, several radii,
trajectories and winds, many seeds, realistic sensing and the channel backend.

For every case it prints the runs, the collisions (pairs closer than r1), the least separation,
the worst pair's fraction of samples outside [r1, r2] after the first 15 s, and ACM with the
presence beacons' share (the separation scheme's message cost). The pass line is the issue's:
0 collisions and every pair inside [r1, r2] in >= 99 % of its samples after 15 s.

    python benchmarks/safety.py                 # the whole campaign (20 seeds; ~20 min on 2 cores)
    python benchmarks/safety.py --seeds 5 --quick
    python benchmarks/safety.py --scheme siblings   # the paper's sibling-only scheme
    python benchmarks/safety.py --large --seeds 3   # 2,000 and 10,000 UAVs, one run at a time
    python benchmarks/safety.py --set protocol.status_drift_m=1.5   # a trial of any setting
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from simfc import scenario as sc
from simfc.errors import InputError
from simfc.simulation import simulate_many

WAYPOINTS = "trajectory.waypoints_m=[[0,0],[300,0],[300,300],[0,300],[0,60]]"
UNEVEN = [
    # an explicit uneven tree: a deep branch, a wide cluster and a lone follower
    "swarm.uav=["
    + ",".join(
        f"{{id='{i}',layer={lay}{',follows=' + repr(f) if f else ''}}}"
        for i, lay, f in [
            ("A", 1, None),
            ("B", 1, "A"),
            ("C", 1, "A"),
            ("B1", 2, "B"),
            ("B2", 2, "B"),
            ("B11", 3, "B1"),
            ("B12", 3, "B1"),
            ("B111", 4, "B11"),
            ("C1", 2, "C"),
            ("C2", 2, "C"),
            ("C3", 2, "C"),
            ("C4", 2, "C"),
            ("C5", 2, "C"),
            ("C6", 2, "C"),
            ("A1", 2, "A"),
        ]
    )
    + "]",
]

# B1 starts 95 m from its leader B, beyond the root's cluster: it must fly through A1..A3
CROSSING = [
    "swarm.uav=[{id='A',layer=1},{id='B',layer=1,follows='A',position_m=[0,45]},"
    "{id='A1',layer=2,follows='A',position_m=[-8,-20]},"
    "{id='A2',layer=2,follows='A',position_m=[0,-20]},"
    "{id='A3',layer=2,follows='A',position_m=[8,-20]},"
    "{id='B1',layer=2,follows='B',position_m=[0,-50]},"
    "{id='B2',layer=2,follows='B',position_m=[10,55]}]",
    "trajectory.kind=waypoints",
    "trajectory.waypoints_m=[[0,0],[150,0],[150,150]]",
    "pingall.enabled=false",
]

# a minute of the large swarms' flight in 6 m/s wind with gusts
WINDY_MINUTE = ["wind.mean_mps=6", "wind.gust_sigma_mps=1.5", "scenario.duration_s=60"]

# (name, base scenario, overrides)
CASES: list[tuple[str, str, list[str]]] = [
    ("paper line [3,2]", "line", []),
    ("paper circle [3,2]", "circle", []),
    ("[4] line, r 2/30", "line", ["swarm.shape=[4]", "flocking.r2_m=30"]),
    (
        "[5,3] circle, wind 6",
        "circle",
        ["swarm.shape=[5,3]", "wind.mean_mps=6", "wind.gust_sigma_mps=1.5"],
    ),
    (
        "[3,4,3] waypoints, wind 4",
        "line",
        [
            "swarm.shape=[3,4,3]",
            "trajectory.kind=waypoints",
            WAYPOINTS,
            "wind.mean_mps=4",
            "wind.gust_sigma_mps=1",
        ],
    ),
    (
        "[3,4,3] circle, r 5/100",
        "circle",
        ["swarm.shape=[3,4,3]", "flocking.r1_m=5", "flocking.r2_m=100", "swarm.layer_step_m=15"],
    ),
    (
        "[2,3,2,3] line, r 10/100",
        "line",
        ["swarm.shape=[2,3,2,3]", "flocking.r1_m=10", "flocking.r2_m=100", "swarm.layer_step_m=25"],
    ),
    (
        "[2,3,2,3] circle, wind 0",
        "circle",
        ["swarm.shape=[2,3,2,3]", "wind.mean_mps=0", "wind.gust_sigma_mps=0"],
    ),
    ("uneven tree waypoints", "line", [*UNEVEN, "trajectory.kind=waypoints", WAYPOINTS]),
    ("size 200 circle", "circle", ["swarm.size=200"]),
    ("size 500 circle, wind 6", "circle", ["swarm.size=500", *WINDY_MINUTE]),
    # a whole layer manoeuvring at once when the circle turns into the wind: the busy ratio's
    # beacon slowdown and the MSDU lifetime keep its channel out of saturation
    ("size 800 circle, wind 6", "circle", ["swarm.size=800", *WINDY_MINUTE]),
    ("crossing clusters", "line", CROSSING),
    ("crossing clusters, ideal", "line", [*CROSSING, "sensing.mode=ideal"]),
    ("size 1000 line", "line", ["swarm.size=1000", "pingall.enabled=false"]),
    # a narrow band in wind: r1 5 m, r2 40 m (a band of [10, 35] m), 60 UAVs
    (
        "size 60 circle, r 5/40, wind 6",
        "circle",
        ["swarm.size=60", "flocking.r1_m=5", "flocking.r2_m=40", *WINDY_MINUTE],
    ),
    # receivers poorer than the default (4.5 m an axis of a pair's offset, where the
    # default's is 2.2 m) in a dense swarm: the threat radius widened to 13.2 m
    (
        "size 200 circle, GNSS 3 m / 1 m, wind 6",
        "circle",
        [
            "swarm.size=200",
            "sensing.gnss.bias_sigma_m=3",
            "sensing.gnss.noise_sigma_m=1",
            *WINDY_MINUTE,
        ],
    ),
    # receivers that tell bearings only beyond 21.5 m (10.8 m an axis): the threat radius
    # widened to 23.3 m, the start 36.1 m apart, which only a spread layout holds for 200
    (
        "size 200 circle, GNSS 7 m / 3 m, wind 6",
        "circle",
        [
            "swarm.size=200",
            "sensing.gnss.bias_sigma_m=7",
            "sensing.gnss.noise_sigma_m=3",
            *WINDY_MINUTE,
        ],
    ),
    # receivers that cannot tell a bearing at the threat radius (15.8 m an axis): blind on
    # 6 m, the start 2 sigma + r1 = 33.6 m apart
    (
        "size 60 circle, GNSS 10 m / 5 m, wind 6",
        "circle",
        [
            "swarm.size=60",
            "sensing.gnss.bias_sigma_m=10",
            "sensing.gnss.noise_sigma_m=5",
            *WINDY_MINUTE,
        ],
    ),
]
POOR_GNSS = [
    "sensing.gnss.bias_sigma_m=20",
    "sensing.gnss.noise_sigma_m=10",
    "wind.mean_mps=10",
    "wind.gust_sigma_mps=3",
]
BAR = 0.01  # the bar: every pair inside [r1, r2] in >= 99 % of its samples
# cases judged on collisions only: clusters that start apart by design, and 20 m fixes
COLLISIONS_ONLY = {
    "crossing clusters",
    "crossing clusters, ideal",
    "poor GNSS line",
    "poor GNSS circle",
}
# the second line: collisions only (the annulus cannot be kept on 20 m fixes)
POOR_CASES: list[tuple[str, str, list[str]]] = [
    ("poor GNSS line", "line", POOR_GNSS),
    ("poor GNSS circle", "circle", POOR_GNSS),
]
# swarms beyond what one channel per layer carries, on the ideal network with the channel's
# bound raised (docs/safety.md): their layers spread (formation.spread_positions); one run
# per job (a batch of 10^4-UAV runs would hold them all in memory at once)
LARGE_MINUTE = ["network.backend=ideal", "scenario.duration_s=60", "pingall.enabled=false"]
LARGE_CASES: list[tuple[str, str, list[str]]] = [
    (
        "size 2000 line, ideal network",
        "line",
        ["swarm.size=2000", "network.channel.per_layer_max_uavs=2000", *LARGE_MINUTE],
    ),
    (
        "size 10000 line, r 2/100, ideal network",
        "line",
        [
            "swarm.size=10000",
            "network.channel.per_layer_max_uavs=10000",
            "flocking.r2_m=100",
            *LARGE_MINUTE,
        ],
    ),
]
QUICK_S = 60.0


def run_case(
    args: tuple[str, str, list[str], list[int], float | None, str, list[str]],
) -> dict[str, Any]:
    name, base, overrides, seeds, duration, scheme, sets = args
    extra = [f"flocking.threat_scope={scheme}", "metrics.warmup_s=15", *sets]
    if scheme == "siblings":
        extra += ["network.channel.channel_plan=per-cluster", "network.tick_spread_s=0"]
    if duration is not None:
        extra.append(f"scenario.duration_s={duration}")
    t0 = time.perf_counter()
    try:
        scs = [sc.load(base, [*overrides, *extra, f"scenario.seed={s}"]) for s in seeds]
        results = simulate_many(scs)
    except InputError as exc:  # a swarm the start formation cannot hold is refused
        return {"case": name, "refused": str(exc)}
    wall = time.perf_counter() - t0
    coll = sum(r.metrics["collisions"] for r in results)
    seps = [r.metrics["min_separation"] for r in results if r.metrics["min_separation"] is not None]
    outside = max(r.metrics["max_outside_fraction"] for r in results)
    # the bar per run (a max over 20 runs is one seed's figure): pairs outside > 1 %
    strays = [sum(p["outside_fraction"] > BAR for p in r.metrics["pairs"]) for r in results]
    acm = sum(r.metrics["ACM"] for r in results) / len(results)
    beacons = sum(r.metrics["messages"].get("beacon", {}).get("messages", 0) for r in results)
    control = sum(r.metrics["control_messages"] for r in results)
    return {
        "case": name,
        "n": results[0].metrics["n_uavs"],
        "runs": len(results),
        "collisions": coll,
        "min_sep": min(seps) if seps else float("nan"),
        "outside": outside,
        "stray_runs": sum(k > 0 for k in strays),
        "stray_pairs": sum(strays),
        "ACM": acm,
        "beacons": beacons,
        "control": control,
        "wall_s": wall,
        "r1": scs[0].flocking.r1_m,
    }


def merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One case's row from the rows of its jobs (a large case runs a job per seed)."""
    if len(parts) == 1 or any("refused" in p for p in parts):
        return parts[0]
    runs = sum(p["runs"] for p in parts)
    return {
        **parts[0],
        "runs": runs,
        "collisions": sum(p["collisions"] for p in parts),
        "min_sep": min(p["min_sep"] for p in parts),
        "outside": max(p["outside"] for p in parts),
        "stray_runs": sum(p["stray_runs"] for p in parts),
        "stray_pairs": sum(p["stray_pairs"] for p in parts),
        "ACM": sum(p["ACM"] * p["runs"] for p in parts) / runs,
        "beacons": sum(p["beacons"] for p in parts),
        "control": sum(p["control"] for p in parts),
        "wall_s": sum(p["wall_s"] for p in parts),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_S:g} s flights")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheme", choices=["layer", "siblings"], default="layer")
    ap.add_argument("--only", help="run the cases whose name contains this")
    ap.add_argument(
        "--large", action="store_true", help="the large swarms instead (2,000 and 10,000 UAVs)"
    )
    ap.add_argument(
        "--set", action="append", default=[], help="an override for every case (repeat)"
    )
    a = ap.parse_args()
    duration = QUICK_S if a.quick else None
    pool_of = LARGE_CASES if a.large else CASES + POOR_CASES
    cases = [c for c in pool_of if a.only is None or a.only in c[0]]
    jobs = []
    seeds = list(range(1, a.seeds + 1))
    for name, base, ov in cases:
        for part in [[s] for s in seeds] if a.large else [seeds]:
            jobs.append((name, base, ov, part, duration, a.scheme, a.set))
    print(
        f"scheme {a.scheme}; outside = worst pair's fraction outside [r1, r2] after warm-up; "
        f"strays = runs / pairs outside more than {BAR:.0%} of the time"
    )
    print(
        f"{'case':28s} {'n':>5s} {'runs':>4s} {'coll':>4s} {'min sep':>8s} {'outside':>8s} "
        f"{'strays':>7s} "
        f"{'ACM':>8s} {'beacons':>8s} {'wall':>7s}"
    )
    total = 0
    with ProcessPoolExecutor(a.workers) as pool:
        rows: dict[str, list[dict[str, Any]]] = {}
        for job, row in zip(jobs, pool.map(run_case, jobs), strict=True):
            rows.setdefault(job[0], []).append(row)
            if len(rows[job[0]]) < sum(1 for j in jobs if j[0] == job[0]):
                continue
            r = merge(rows[job[0]])
            if "refused" in r:
                print(f"{r['case']:28s} refused: {r['refused']}", flush=True)
                continue
            total += r["collisions"]
            ok = r["collisions"] == 0 and (r["outside"] <= BAR or r["case"] in COLLISIONS_ONLY)
            print(
                f"{r['case']:28s} {r['n']:5d} {r['runs']:4d} {r['collisions']:4d} "
                f"{r['min_sep']:8.2f} {r['outside']:8.4f} "
                f"{str(r['stray_runs']) + '/' + str(r['stray_pairs']):>7s} {r['ACM']:8.1f} "
                f"{r['beacons'] / max(r['control'], 1):8.1%} {r['wall_s']:6.0f}s "
                f"{'ok' if ok else 'FAIL'}",
                flush=True,
            )
    print(f"total collisions: {total}")


if __name__ == "__main__":
    main()
