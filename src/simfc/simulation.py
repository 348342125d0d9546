"""The run loop: one scenario, one seed, from the first control period to the last.

Each control period T0 (``DESIGN.md``, "The loop"):

1. environment: the gusts move on (:mod:`simfc.environment`);
2. sensing: each UAV's knowledge becomes an :class:`~simfc.controllers.base.Observation`;
3. controller: Algorithm 1 (or another registered controller) on that knowledge, all UAVs at
   once; the root instead tracks its trajectory;
4. dynamics: the vehicles fly the commands under their limits and the wind; energy, eq. (10);
5. recorder: distances, collisions, samples.

This module is the one stateful place; every step above is a pure function of arrays. A step
costs a fixed number of vectorised operations plus the neighbour list's occasional rebuild, so
its cost grows as O(N log N).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import controllers, dynamics, environment, network
from simfc import metrics as m
from simfc import trajectory as traj
from simfc.comms import Comms
from simfc.controllers.base import FlockingParams
from simfc.neighbors import NeighborList, pair_offsets
from simfc.recorder import Recorder
from simfc.rng import stream
from simfc.scenario import Scenario, root_duration_s
from simfc.swarm import Hierarchy, SwarmState, build_hierarchy, initial_positions, layer_altitudes

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

EECR_CLAIM = 0.03  # the paper's claim (Sec. V-A): EECR below 3 % for every pair
AAD_CLAIM = 0.025  # ... and AAD below 0.025 m/s


@dataclass(frozen=True)
class World:
    """What stays fixed through a run: hierarchy, trajectory, parameters, index arrays."""

    scenario: Scenario
    hierarchy: Hierarchy
    trajectory: traj.Trajectory
    params: FlockingParams
    leader: IntArray
    has_leader: NDArray[np.bool_]
    z_ref: FloatArray
    duration_s: float
    steps: int

    @property
    def T0(self) -> float:
        return self.scenario.timing.T0_s


def build_world(scenario: Scenario) -> World:
    """Check and assemble everything a run needs (raises :class:`InputError` on bad input)."""
    controllers.spec(scenario.flocking.controller)  # unknown names fail here, early
    network.check(scenario.network.backend)
    h = build_hierarchy(scenario.swarm)
    tr = traj.build(scenario.trajectory)
    duration = root_duration_s(scenario)
    alt = layer_altitudes(scenario.swarm, h.depth)
    return World(
        scenario=scenario,
        hierarchy=h,
        trajectory=tr,
        params=FlockingParams.from_section(scenario.flocking),
        leader=h.leader_of(),
        has_leader=h.parent >= 0,
        z_ref=alt[h.layer - 1],
        duration_s=duration,
        steps=max(1, math.ceil(duration / scenario.timing.T0_s - 1e-9)),
    )


def initial_state(world: World) -> SwarmState:
    """Everyone at the formation's start, flying the root's initial velocity (Table 1)."""
    s0 = world.trajectory.sample(0.0)
    heading = math.atan2(s0.vel[0, 1], s0.vel[0, 0])
    pos = initial_positions(
        world.scenario.swarm,
        world.hierarchy,
        s0.pos[0],
        heading,
        world.params.r1,
        stream(world.scenario.scenario.seed, "init"),
    )
    n = world.hierarchy.n
    vel = np.zeros((n, 3))
    vel[:, :2] = s0.vel[0]
    return SwarmState(
        t=0.0,
        pos=pos,
        vel=vel,
        omega=np.full(n, float(s0.omega[0])),
        energy=np.zeros(n),
        distance=np.zeros(n),
    )


@dataclass
class RunResult:
    """A finished run: its metrics (``metrics.json``) and recorded trajectory columns."""

    scenario: Scenario
    metrics: dict[str, Any]
    trajectory: dict[str, NDArray[np.generic]] = field(repr=False)


def root_command(world: World, state: SwarmState, t: float) -> FloatArray:
    """The root's velocity command ``(3,)``: its trajectory's velocity plus path correction."""
    s = world.trajectory.sample(t)
    r = world.hierarchy.root
    cmd = np.zeros(3)
    cmd[:2] = s.vel[0] + world.scenario.flocking.root_gain_per_s * (s.pos[0] - state.pos[r, :2])
    return cmd


def simulate(
    scenario: Scenario, progress: Callable[[float, float], None] | None = None
) -> RunResult:
    """Run ``scenario`` to the end and return its metrics and trajectory.

    Args:
        scenario: a validated scenario.
        progress: called as ``progress(t_done_s, duration_s)`` now and then.
    """
    world = build_world(scenario)
    sc = scenario
    h = world.hierarchy
    p = world.params
    T0 = world.T0
    spec = controllers.spec(sc.flocking.controller)
    control = spec.control
    seed = sc.scenario.seed
    wind_rng = stream(seed, "wind")
    w_mean = environment.mean_wind(sc.wind)
    gust = environment.initial_gusts(sc.wind, h.n, wind_rng)

    state = initial_state(world)
    cutoff = max(2.0 * p.r1, 1.5 * spec.neighbor_radius(p))
    skin = max(2.0 * p.r1, 0.25 * cutoff)
    nl = NeighborList.build(state.pos, state.pos[h.root], cutoff, skin)
    rec = Recorder(h, p.r1, p.r2, T0, sc.metrics)
    comms = Comms(sc, h, spec, state)
    off, d = pair_offsets(state.pos, nl.i, nl.j)
    rec.observe(0, state, nl.i, nl.j, d)
    report_every = max(1, world.steps // 100)
    prev_cmd = state.vel.copy()
    try:
        for k in range(world.steps):
            t = k * T0
            new_gust = environment.step_gusts(sc.wind, gust, T0, wind_rng)
            # sensing -> controller -> protocol and network
            obs, own_est = comms.observe(t, state, nl, off, d)
            v_cmd = control(obs, p)
            v_cmd[h.root] = root_command(world, state, t)
            comms.send(t, state, own_est, nl)
            # dynamics
            pos, vel = dynamics.step(
                sc.vehicle,
                p.v_max,
                state.pos,
                state.vel,
                v_cmd,
                world.z_ref,
                new_gust - gust,
                T0,
            )
            gust = new_gust
            omega = dynamics.turn_rate(prev_cmd, v_cmd, state.omega, T0)
            prev_cmd = v_cmd
            energy = state.energy + dynamics.energy_step(sc.vehicle, vel, w_mean + gust, T0)
            step_len = pos - state.pos
            state = SwarmState(
                t=(k + 1) * T0,
                pos=pos,
                vel=vel,
                omega=omega,
                energy=energy,
                distance=state.distance + np.sqrt(np.einsum("ij,ij->i", step_len, step_len)),
            )
            # neighbour list, recorder
            nl = nl.update(state.pos, state.pos[h.root])
            off, d = pair_offsets(state.pos, nl.i, nl.j)
            rec.observe(k + 1, state, nl.i, nl.j, d)
            if progress is not None and (k + 1) % report_every == 0:
                progress(state.t, world.steps * T0)
    finally:
        comms.close()
    metrics = summarize(world, state, rec, nl)
    metrics.update(comms.summary(state.t))
    return RunResult(scenario=sc, metrics=metrics, trajectory=rec.trajectory_columns())


def _clean(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def summarize(world: World, state: SwarmState, rec: Recorder, nl: NeighborList) -> dict[str, Any]:
    """The run's ``metrics.json`` content."""
    h = world.hierarchy
    d = np.asarray(rec.d_samples)
    D_L = float(state.distance[h.root])
    pm = m.pair_metrics(d, rec.dt_metric, D_L)
    n_t = d.shape[0] - 1
    ntad, naad = m.network_totals(pm, n_t, rec.dt_metric)
    outside = rec.outside / max(rec.checked, 1)
    pairs = [
        {
            "follower": h.ids[f],
            "leader": h.ids[lead],
            "TAD": float(pm.TAD[k]),
            "AAD": float(pm.AAD[k]),
            "MAD": float(pm.MAD[k]),
            "EECR": _clean(float(pm.EECR[k])),
            "min_distance": float(rec.d_min[k]),
            "max_distance": float(rec.d_max[k]),
            "outside_fraction": float(outside[k]),
        }
        for k, (f, lead) in enumerate(zip(rec.follower.tolist(), rec.leader.tolist(), strict=True))
    ]
    collisions = rec.collisions()
    root_energy = float(state.energy[h.root])
    energy = {h.ids[i]: float(state.energy[i]) for i in range(h.n)}
    eecr_ok = bool(np.all(pm.EECR < EECR_CLAIM)) if len(pm.EECR) else True
    aad_ok = bool(np.all(pm.AAD < AAD_CLAIM)) if len(pm.AAD) else True
    return {
        "scenario": world.scenario.scenario.name,
        "seed": world.scenario.scenario.seed,
        "controller": world.scenario.flocking.controller,
        "n_uavs": h.n,
        "duration": n_t * rec.dt_metric,
        "steps": world.steps,
        "T0": world.T0,
        "metric_interval": rec.dt_metric,
        "pairs": pairs,
        "NTAD": ntad,
        "NAAD": naad,
        "D_L": D_L,
        "min_separation": _clean(rec.min_separation(nl.cutoff)),
        "collisions": len(collisions),
        "collision_pairs": [[h.ids[a], h.ids[b]] for a, b in collisions[:50]],
        "max_outside_fraction": float(outside.max()) if len(outside) else 0.0,
        "order": {"mean": float(np.mean(rec.order)), "min": float(np.min(rec.order))},
        "connectivity": {
            "components_max": max(rec.components) if rec.components else None,
            "algebraic_min": _clean(min(rec.algebraic)) if rec.algebraic else None,
            "algebraic_mean": _clean(float(np.mean(rec.algebraic))) if rec.algebraic else None,
        },
        "energy_J": energy,
        "energy_total_J": float(state.energy.sum()),
        "extra_energy_ratio": {
            h.ids[i]: (float(state.energy[i]) - root_energy) / root_energy
            for i in range(h.n)
            if i != h.root and root_energy > 0
        },
        "neighbor_list_builds": nl.builds,
        "claims": {
            "EECR_below_3pct": eecr_ok,
            "AAD_below_0.025": aad_ok,
            "within_r1_r2_after_warmup": bool(np.all(outside == 0.0)),
            "no_collisions": len(collisions) == 0,
        },
    }
