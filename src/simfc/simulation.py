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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import controllers, dynamics, environment, network
from simfc import metrics as m
from simfc import trajectory as traj
from simfc.comms import Comms
from simfc.controllers.base import FlockingParams
from simfc.errors import InputError
from simfc.limits import check_memory
from simfc.neighbors import NeighborList, pair_offsets
from simfc.recorder import Recorder, RecorderView
from simfc.rng import stream
from simfc.scenario import Scenario, root_duration_s
from simfc.separation import vertical_room
from simfc.swarm import Hierarchy, SwarmState, build_hierarchy, initial_positions, layer_altitudes
from simfc.vec import norm_rows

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
    tr = traj.build(scenario.trajectory)
    check_track_speed(scenario, tr)
    check_memory(scenario)  # before the hierarchy: a swarm too big for memory fails here
    h = build_hierarchy(scenario.swarm, scenario.flocking)
    duration = root_duration_s(scenario)
    alt = layer_altitudes(scenario.swarm, h.depth)
    return World(
        scenario=scenario,
        hierarchy=h,
        trajectory=tr,
        params=replace(
            FlockingParams.from_section(scenario.flocking),
            dz_max=vertical_room(scenario.flocking, alt),
        ),
        leader=h.leader_of(),
        has_leader=h.parent >= 0,
        z_ref=alt[h.layer - 1],
        duration_s=duration,
        steps=max(1, math.ceil(duration / scenario.timing.T0_s - 1e-9)),
    )


def check_track_speed(scenario: Scenario, tr: traj.Trajectory) -> None:
    """A recorded track's mean speed must not exceed ``v_max`` (the schema checks the other
    kinds' ``speed_mps``): the swarm could not keep up with its root."""
    if scenario.trajectory.kind != "track" or tr.duration_s <= 0:
        return
    mean = tr.length_m / tr.duration_s
    v_max = scenario.flocking.v_max_mps
    if mean > v_max:
        raise InputError(
            "flocking.v_max_mps",
            f"{v_max} is below the recorded track's mean speed ({mean:.3g} m/s); "
            "the swarm could not keep up",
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
        world.params.r2,
        world.params.threat,
        world.scenario.flocking.threat_scope,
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
    """A finished run: its metrics (``metrics.json``) and recorded trajectory columns; for the
    replay, each follower's leader age at the recorded samples (``t, id, leader_age``) and every
    status broadcast (``t, id``: the tick that sent it, the leader)."""

    scenario: Scenario
    metrics: dict[str, Any]
    trajectory: dict[str, NDArray[np.generic]] = field(repr=False)
    leader_age: dict[str, NDArray[np.generic]] | None = field(default=None, repr=False)
    broadcasts: dict[str, NDArray[np.generic]] | None = field(default=None, repr=False)


def root_command(world: World, state: SwarmState, t: float) -> FloatArray:
    """The root's velocity command ``(3,)``: its trajectory's velocity plus path correction."""
    s = world.trajectory.sample(t)
    r = world.hierarchy.root
    cmd = np.zeros(3)
    cmd[:2] = s.vel[0] + world.scenario.flocking.root_gain_per_s * (s.pos[0] - state.pos[r, :2])
    return cmd


def _near_pairs(
    state: SwarmState, nl: NeighborList
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """The listed pairs closer than the list's cutoff: ``(i, j, q_i - q_j, distance)``."""
    off, d = pair_offsets(state.pos, nl.i, nl.j)
    close = d < nl.cutoff
    return nl.i[close], nl.j[close], off[close], d[close]


# Sections that every run of a batch must share (they enter the vectorised step as scalars).
SHARED_SECTIONS = ("flocking", "vehicle", "metrics", "sensing", "network", "pingall", "protocol")


# Backends that hold process-wide state (ns-3 has one simulator per process) run alone.
UNBATCHABLE_BACKENDS = frozenset({"ns3"})


def _batch_key(world: World) -> tuple[Any, ...]:
    sc = world.scenario
    if sc.network.backend in UNBATCHABLE_BACKENDS:
        return (id(world),)
    shared = tuple(getattr(sc, name).model_dump_json() for name in SHARED_SECTIONS)
    extra = (sc.wind.mean_mps, sc.wind.direction_deg, sc.timing.T0_s)
    return (world.steps, *shared, *extra)


def batch_groups(scenarios: list[Scenario]) -> list[list[int]]:
    """Indices of ``scenarios`` grouped into batches that can run as one vectorised state."""
    groups: dict[tuple[Any, ...], list[int]] = {}
    for k, sc in enumerate(scenarios):
        groups.setdefault(_batch_key(build_world(sc)), []).append(k)
    return list(groups.values())


def simulate(
    scenario: Scenario, progress: Callable[[float, float], None] | None = None
) -> RunResult:
    """Run ``scenario`` to the end and return its metrics and trajectory.

    Args:
        scenario: a validated scenario.
        progress: called as ``progress(t_done_s, duration_s)`` now and then.
    """
    return simulate_batch([scenario], progress)[0]


def simulate_many(scenarios: list[Scenario]) -> list[RunResult]:
    """Run many scenarios, batching those that can share one vectorised state."""
    out: list[RunResult | None] = [None] * len(scenarios)
    for group in batch_groups(scenarios):
        for k, res in zip(group, simulate_batch([scenarios[k] for k in group]), strict=True):
            out[k] = res
    return [r for r in out if r is not None]


def simulate_batch(
    scenarios: list[Scenario], progress: Callable[[float, float], None] | None = None
) -> list[RunResult]:
    """Run several scenarios as one vectorised state (replicas, parameter variants).

    The runs share nothing but the arrays: every random stream, network backend, PingAll and
    metric is per run, and every operation is row-wise or per run, so each run's numbers are
    exactly those it gives alone. They must agree on the sections in ``SHARED_SECTIONS``, the
    control period, the mean wind and the run length (:func:`batch_groups` sorts them out).

    Raises:
        InputError: on a bad scenario. ValueError: if the runs cannot share a batch.
    """
    worlds = [build_world(sc) for sc in scenarios]
    if len({_batch_key(w) for w in worlds}) != 1:
        raise ValueError("these scenarios cannot run as one batch; use simulate_many")
    w0 = worlds[0]
    sc0 = w0.scenario
    p = w0.params
    T0 = w0.T0
    R = len(worlds)
    spec = controllers.spec(sc0.flocking.controller)
    control = spec.control
    hs = [w.hierarchy for w in worlds]
    sizes = [h.n for h in hs]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    replica = np.repeat(np.arange(R), sizes)
    roots = np.asarray([w.hierarchy.root for w in worlds], dtype=np.int64) + off[:-1]
    root_of = roots[replica]
    z_ref = np.concatenate([w.z_ref for w in worlds])
    steps = w0.steps
    # the roots' paths at every control time, sampled once
    times: FloatArray = np.arange(steps + 1, dtype=np.float64) * T0
    paths = [w.trajectory.sample(times) for w in worlds]
    path_pos = np.stack([s.pos for s in paths], axis=1)  # (steps + 1, R, 2)
    path_vel = np.stack([s.vel for s in paths], axis=1)
    gain = sc0.flocking.root_gain_per_s
    wind_rngs = [stream(w.scenario.scenario.seed, "wind") for w in worlds]
    w_mean = environment.mean_wind(sc0.wind)
    gust = np.concatenate(
        [
            environment.initial_gusts(w.scenario.wind, w.hierarchy.n, g)
            for w, g in zip(worlds, wind_rngs, strict=True)
        ]
    )

    states = [initial_state(w) for w in worlds]
    state = SwarmState(
        t=0.0,
        pos=np.concatenate([s.pos for s in states]),
        vel=np.concatenate([s.vel for s in states]),
        omega=np.concatenate([s.omega for s in states]),
        energy=np.zeros(int(off[-1])),
        distance=np.zeros(int(off[-1])),
    )
    cutoff = max(2.0 * p.r1, spec.neighbor_radius(p))
    skin = max(2.0 * p.r1, 0.25 * cutoff)
    nl = NeighborList.build(state.pos, state.pos[root_of], cutoff, skin, group=replica)
    rec = Recorder(hs, p.r1, p.r2, T0, sc0.metrics)
    comms = Comms([w.scenario for w in worlds], hs, spec, state)
    # pairs closer than the cutoff: exactly the same set whenever the list was built
    near = _near_pairs(state, nl)
    rec.observe(0, state, near[0], near[1], near[3], comms.leader_age(0.0))
    report_every = max(1, steps // 100)
    prev_cmd = state.vel.copy()
    try:
        for k in range(steps):
            t = k * T0
            new_gust = (
                np.concatenate(
                    [
                        environment.step_gusts(w.scenario.wind, gust[off[r] : off[r + 1]], T0, g)
                        for r, (w, g) in enumerate(zip(worlds, wind_rngs, strict=True))
                    ]
                )
                if R > 1
                else environment.step_gusts(sc0.wind, gust, T0, wind_rngs[0])
            )
            # sensing -> controller -> protocol and network
            obs, own_est = comms.observe(t, state, *near)
            v_cmd = control(obs, p)
            v_cmd[roots, :2] = path_vel[k] + gain * (path_pos[k] - state.pos[roots, :2])
            v_cmd[roots, 2] = 0.0
            comms.send(t, state, own_est, near[0], near[1])
            # dynamics
            pos, vel = dynamics.step(
                sc0.vehicle, p.v_max, state.pos, state.vel, v_cmd, z_ref, new_gust - gust, T0
            )
            gust = new_gust
            omega = dynamics.turn_rate(prev_cmd, v_cmd, state.omega, T0)
            prev_cmd = v_cmd
            energy = state.energy + dynamics.energy_step(sc0.vehicle, vel, w_mean + gust, T0)
            step_len = pos - state.pos
            state = SwarmState(
                t=(k + 1) * T0,
                pos=pos,
                vel=vel,
                omega=omega,
                energy=energy,
                distance=state.distance + norm_rows(step_len),
            )
            # neighbour list, recorder
            nl = nl.update(state.pos, state.pos[root_of])
            near = _near_pairs(state, nl)
            rec.observe(k + 1, state, near[0], near[1], near[3], comms.leader_age(state.t))
            if progress is not None and (k + 1) % report_every == 0:
                progress(state.t, steps * T0)
        comms.settle()
    finally:
        comms.close()
    results = []
    for r, w in enumerate(worlds):
        a, b = int(off[r]), int(off[r + 1])
        sr = SwarmState(
            t=state.t,
            pos=state.pos[a:b],
            vel=state.vel[a:b],
            omega=state.omega[a:b],
            energy=state.energy[a:b],
            distance=state.distance[a:b],
        )
        view = rec.replica(r)
        metrics = summarize(w, sr, view, nl)
        metrics.update(comms.summary(r, state.t))
        sent_t, sender = comms.broadcasts(r)
        results.append(
            RunResult(
                scenario=w.scenario,
                metrics=metrics,
                trajectory=view.trajectory_columns(),
                leader_age=view.leader_age_columns(),
                broadcasts={
                    "t": sent_t,
                    "id": np.asarray(w.hierarchy.ids, dtype=object)[sender],
                },
            )
        )
    return results


def _clean(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def summarize(
    world: World, state: SwarmState, rec: RecorderView, nl: NeighborList
) -> dict[str, Any]:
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
        "claims": {
            "EECR_below_3pct": eecr_ok,
            "AAD_below_0.025": aad_ok,
            "within_r1_r2_after_warmup": bool(np.all(outside == 0.0)),
            "no_collisions": len(collisions) == 0,
        },
    }
