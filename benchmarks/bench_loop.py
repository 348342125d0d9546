"""Benchmark of the core run loop: UAV-steps per second from 10^2 to 10^5 UAVs, on one core.

For each N, the built-in ``line`` scenario with a generated hierarchy of N UAVs
(``swarm.size=N``, ``swarm.backbone=round(sqrt(N))``), ``flocking.r2_m`` large enough that the
spread-out backbone is in range, trajectory samples only every 10 s, and a fixed duration. The
optional subsystems (realistic sensing, radio network, PingAll), where the scenario schema has
them, are set to their ideal/off settings, so the figure is that of the core loop: controller,
dynamics, wind, neighbour list, recorder.

Each N is run several times and the best time kept. ``wall s`` is the whole ``simulate`` call
(setup and metrics included), ``cpu s`` the process CPU time of the same call; the rate and the
ratio use the clock chosen with ``--clock`` (wall by default; on a shared, busy machine the CPU
clock is the fairer "one core" figure, and the script says when wall and CPU disagree).
``loop`` is the rate inside the step loop alone, timed from the progress callback. The issue's
targets (issue 2): at least 2,000,000 UAV-steps/s at N = 10^4, and at most 12x the time per
10x the UAVs from 10^3 to 10^5.

Usage::

    python benchmarks/bench_loop.py            # 10^2 .. 10^5, best of 3 (2 for 10^5)
    python benchmarks/bench_loop.py --quick    # 10^2 .. 10^4, one run each, shorter flight
    python benchmarks/bench_loop.py --clock cpu  # rates from process CPU time

Exit status 0 when every target that was measured is met, 1 otherwise.
"""

from __future__ import annotations

import os

# numpy must see these before it is imported: one core, no BLAS thread pool
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402

from simfc import scenario as sc  # noqa: E402
from simfc.simulation import simulate  # noqa: E402

TARGET_RATE = 2_000_000.0  # UAV-steps/s at N = 10^4
TARGET_N = 10_000
MAX_RATIO = 12.0  # time per 10x UAVs, from 10^3 to 10^5
SIZES = (100, 1_000, 10_000, 100_000)
R2_M = 5000.0

# the ideal / off settings of the optional subsystems, applied where the schema has the key
CORE_OVERRIDES = ("sensing.mode=ideal", "network.backend=ideal", "pingall.enabled=false")
# issue 3: the full loop, realistic sensing and the channel backend (the defaults)
MODES = {
    "core": (CORE_OVERRIDES, 2_000_000.0),
    "full": (("pingall.enabled=false",), 500_000.0),
    # PingAll on at the paper's rate: every UAV one ping a second, to its peers in turn
    "full-ping": (("pingall.start_s=0",), 0.0),
}
MODE = "core"


def _has_key(dotted: str) -> bool:
    model: object = sc.Scenario
    for part in dotted.split("."):
        fields = getattr(model, "model_fields", None)
        if fields is None or part not in fields:
            return False
        model = fields[part].annotation
    return True


def overrides(n: int, duration_s: float) -> list[str]:
    out = [
        f"swarm.size={n}",
        f"swarm.backbone={round(math.sqrt(n))}",
        f"flocking.r2_m={R2_M}",
        "metrics.record_interval_s=10",
        f"scenario.duration_s={duration_s}",
    ]
    out += [o for o in MODES[MODE][0] if _has_key(o.partition("=")[0])]
    return out


@dataclass
class Timing:
    n: int
    steps: int
    wall_s: float
    cpu_s: float
    loop_rate: float
    clock: str = "wall"

    @property
    def time_s(self) -> float:
        return self.cpu_s if self.clock == "cpu" else self.wall_s

    @property
    def rate(self) -> float:
        return self.n * self.steps / self.time_s


def run_once(n: int, duration_s: float, clock: str) -> Timing:
    scenario = sc.load("line", overrides(n, duration_s))
    marks: list[tuple[float, float]] = []
    tick = time.process_time if clock == "cpu" else time.perf_counter

    def progress(done_s: float, _total_s: float) -> None:
        marks.append((tick(), done_s))

    start, cpu0 = time.perf_counter(), time.process_time()
    result = simulate(scenario, progress=progress)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu0
    steps = int(result.metrics["steps"])
    loop_rate = float("nan")
    if len(marks) >= 2:
        (t0, s0), (t1, s1) = marks[0], marks[-1]
        loop_steps = (s1 - s0) / scenario.timing.T0_s
        if t1 > t0:
            loop_rate = n * loop_steps / (t1 - t0)
    return Timing(n=n, steps=steps, wall_s=wall, cpu_s=cpu, loop_rate=loop_rate, clock=clock)


def best_of(n: int, duration_s: float, repeats: int, clock: str) -> Timing:
    runs = [run_once(n, duration_s, clock) for _ in range(repeats)]
    best = min(runs, key=lambda r: r.time_s)
    best.loop_rate = max(r.loop_rate for r in runs)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10^2..10^4, one run, 10 s flight")
    parser.add_argument("--duration", type=float, default=None, help="flight time (s)")
    parser.add_argument("--repeats", type=int, default=None, help="runs per N (best kept)")
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=None, help="swarm sizes (default 10^2..10^5)"
    )
    parser.add_argument(
        "--clock", choices=("wall", "cpu"), default="wall", help="clock for rates and ratios"
    )
    parser.add_argument(
        "--mode",
        choices=tuple(MODES),
        default="core",
        help="core: ideal sensing/network (issue 2); full: realistic sensing + channel backend"
        " (issue 3); full-ping: full with PingAll (one ping per UAV per second)",
    )
    args = parser.parse_args(argv)
    global MODE, TARGET_RATE
    MODE = args.mode
    TARGET_RATE = MODES[MODE][1]
    sizes = tuple(args.sizes) if args.sizes else (SIZES[:3] if args.quick else SIZES)
    duration = args.duration or (10.0 if args.quick else 20.0)
    repeats = args.repeats or (1 if args.quick else 3)

    with contextlib.ExitStack() as stack:
        try:
            from threadpoolctl import threadpool_limits

            stack.enter_context(threadpool_limits(limits=1))
        except ImportError:
            pass
        print(
            f"simfc loop ({MODE}): line scenario, {duration:g} s flight, T0 = 0.1 s; "
            f"python {platform.python_version()}, numpy {np.__version__}, one thread, "
            f"{args.clock} clock"
        )
        print(f"overrides: {' '.join(overrides(0, duration)[2:])}")
        header = (
            f"{'N':>8} {'steps':>6} {'wall s':>9} {'cpu s':>9} {'UAV-steps/s':>13} "
            f"{'loop UAV-steps/s':>17} {'time ratio':>11}"
        )
        print(header)
        print("-" * len(header))
        timings: list[Timing] = []
        for n in sizes:
            # 10^5 UAVs take seconds per run: fewer repeats
            reps = repeats if n < 100_000 else max(1, min(repeats, 2))
            t = best_of(n, duration, reps, args.clock)
            ratio = f"{t.time_s / timings[-1].time_s:10.2f}x" if timings else f"{'-':>11}"
            timings.append(t)
            print(
                f"{t.n:>8} {t.steps:>6} {t.wall_s:>9.3f} {t.cpu_s:>9.3f} {t.rate:>13,.0f} "
                f"{t.loop_rate:>17,.0f} {ratio}",
                flush=True,
            )

    busy = sum(t.cpu_s for t in timings) / max(sum(t.wall_s for t in timings), 1e-12)
    if args.clock == "wall" and busy < 0.8:
        print(
            f"note: the process had the CPU {100 * busy:.0f} % of the wall time (a busy machine);"
            " wall-clock rates are pessimistic, see --clock cpu"
        )

    ok = True
    by_n = {t.n: t for t in timings}
    if TARGET_N in by_n and TARGET_RATE > 0:
        rate = by_n[TARGET_N].rate
        met = rate >= TARGET_RATE
        ok &= met
        print(
            f"target: >= {TARGET_RATE:,.0f} UAV-steps/s at N = {TARGET_N:,}: "
            f"{rate:,.0f} ({'met' if met else 'NOT met'})"
        )
    for small, big in ((1_000, 10_000), (10_000, 100_000)):
        if small in by_n and big in by_n:
            ratio = by_n[big].time_s / by_n[small].time_s
            met = ratio <= MAX_RATIO
            ok &= met
            print(
                f"target: <= {MAX_RATIO:g}x time from N = {small:,} to {big:,}: "
                f"{ratio:.2f}x ({'met' if met else 'NOT met'})"
            )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
