"""Benchmark of the RL vector envs: agent-steps per second with 64 and 1,024 parallel swarms.

Each sub-env is the built-in ``line`` scenario (9 UAVs: 8 followers, the agents of the flocking
env; 3 leaders, the broadcast env's) with its defaults: realistic sensing (GNSS, RSS, knowledge
from messages), the ``channel`` network backend, PingAll off as in the other RL runs
(``pingall.enabled=false``; ``--pingall`` keeps the scenario's). The swarms step as one batch
(:class:`simfc.envs.FlockVectorEnv`, :class:`simfc.envs.BroadcastVectorEnv`); the actions are
random (flocking: the SIMFC command plus a residual of up to 1 m/s; broadcast: each leader sends
with probability 0.1). Time is the step loop alone over the whole 60 s episode after a warm-up
of 3 steps (reset and the final step, which writes the metrics, excluded; ``--steps`` times a
shorter window: the first seconds of an episode are cheaper, fewer messages are in flight, and
step 3-23 alone reads about 20 % faster than the episode); best of ``--repeats``. numpy is
pinned to one thread (one core); on a shared, busy machine ``--clock cpu`` (process CPU time)
is the fairer one-core figure.

Rates: ``agent-steps/s`` = swarms x agents x steps / s (agents: 8 followers per swarm, or one
broadcast decision-maker per swarm), ``UAV-steps/s`` = swarms x 9 x steps / s.

Target (issue 14): >= 1,000,000 agent-steps/s at 1,024 swarms, >= 100x VMAS. VMAS is not
installed here; its figures on this CPU, as measured for the issue (flocking scenario, torch
CPU): 104 agent-steps/s for one 100-agent env, 3,172 for 32 envs of 100 agents.

Usage::

    python benchmarks/bench_rl.py             # 64 and 1,024 swarms
    python benchmarks/bench_rl.py --quick     # fewer steps
    python benchmarks/bench_rl.py --swarms 64 256 --steps 40

Exit status 0 when the 1,024-swarm target was measured and met, 1 otherwise.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from simfc.envs import BroadcastVectorEnv, FlockVectorEnv  # noqa: E402

TARGET = 1_000_000.0  # agent-steps/s at 1,024 swarms
VMAS = {"1 env x 100 agents": 104.0, "32 envs x 100 agents": 3172.0}
UAVS = 9


def time_env(env, steps: int, warmup: int, act, repeats: int) -> tuple[float, float]:
    """Best wall and CPU seconds for ``steps`` steps (after ``warmup``), same episode."""
    best_wall, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        for _ in range(warmup):
            env.step(act())
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            env.step(act())
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best_wall, best_cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--swarms", type=int, nargs="+", default=[64, 1024])
    parser.add_argument(
        "--steps", type=int, default=None, help="timed steps (default: the rest of the episode)"
    )
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="20 timed steps, one repeat")
    parser.add_argument("--pingall", action="store_true", help="keep PingAll on")
    parser.add_argument("--env", choices=["flock", "broadcast", "both"], default="both")
    parser.add_argument(
        "--clock", choices=["wall", "cpu"], default="wall", help="rates from wall or CPU time"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes the swarms are sharded over (above 1: rates from wall time)",
    )
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers: must be at least 1")
    clock_name = "wall" if args.workers > 1 else args.clock
    overrides = ["scenario.duration_s=60"] + ([] if args.pingall else ["pingall.enabled=false"])
    rng = np.random.default_rng(0)
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(
        f"{'env':10} {'swarms':>7} {'steps':>6} {'wall s':>8} {'cpu s':>8} "
        f"{'agent-steps/s':>14} {'UAV-steps/s':>12} {'x VMAS(32x100)':>15}"
    )
    met: bool | None = None
    kinds = ["flock", "broadcast"] if args.env == "both" else [args.env]
    for kind in kinds:
        for R in args.swarms:
            repeats = 1 if args.quick else args.repeats
            if kind == "flock":
                env = FlockVectorEnv(R, "line", overrides, residual=True, workers=args.workers)
                agents = len(env.agent_ids)

                def act(env=env):
                    return rng.uniform(-0.7, 0.7, env.action_space.shape)
            else:
                env = BroadcastVectorEnv(R, "line", overrides, workers=args.workers)
                agents = 1

                def act(env=env):
                    return (rng.random(env.action_space.shape) < 0.1).astype(np.int8)

            episode = env.episode_steps
            steps = args.steps or (20 if args.quick else episode - 3 - 1)
            wall, cpu = time_env(env, steps, 3, act, repeats)
            clock = cpu if clock_name == "cpu" else wall
            rate = R * agents * steps / clock
            uav = R * UAVS * steps / clock
            print(
                f"{kind:10} {R:7d} {steps:6d} {wall:8.3f} {cpu:8.3f} {rate:14,.0f} "
                f"{uav:12,.0f} {rate / VMAS['32 envs x 100 agents']:15.1f}"
            )
            if kind == "flock" and R == 1024:
                met = rate >= TARGET
            env.close()
    print(f"clock: {clock_name}; workers: {args.workers} (each a process with its own batch)")
    print("VMAS (quoted, this CPU): " + ", ".join(f"{k}: {v:,.0f}" for k, v in VMAS.items()))
    if met is None:
        print("target (1,024 swarms, flocking env): not measured")
        return 1
    print(f"target >= {TARGET:,.0f} agent-steps/s at 1,024 swarms: {'met' if met else 'NOT met'}")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
