"""The world of a run: what stays fixed from the first control period to the last.

:func:`build_world` checks and assembles a scenario's hierarchy, root trajectory, controller
parameters and index arrays once; :func:`initial_state` places the swarm at its start
formation; :func:`root_command` is the root's velocity command (it flies its trajectory). The
run loop (:mod:`simfc.loop`) and a field agent (:mod:`simfc.field.core`) both start from here,
so neither needs the other. Run length and step count are computed here too, from the built
trajectory, not in the schema.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from simfc import controllers, faults, network
from simfc import trajectory as traj
from simfc.controllers.base import FlockingParams
from simfc.errors import InputError
from simfc.limits import check_memory
from simfc.rng import stream
from simfc.scenario import Scenario
from simfc.separation import (
    may_spread,
    start_radius,
    threat_radius,
    vertical_room,
    widened_for_bearings,
)
from simfc.swarm import Hierarchy, SwarmState, hierarchy_of, initial_positions, layer_altitudes

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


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


def run_duration_s(scenario: Scenario, trajectory: traj.Trajectory | None = None) -> float:
    """The run's duration: ``scenario.duration_s`` or the time the root's path takes."""
    if scenario.scenario.duration_s is not None:
        return scenario.scenario.duration_s
    tr = trajectory if trajectory is not None else traj.build(scenario.trajectory)
    return tr.duration_s


def step_count(duration_s: float, T0_s: float) -> int:
    """Number of control periods ``T0_s`` in a run of ``duration_s`` (at least one)."""
    return max(1, math.ceil(duration_s / T0_s - 1e-9))


def steps(scenario: Scenario) -> int:
    """Number of control periods T0 in the run."""
    return step_count(run_duration_s(scenario), scenario.timing.T0_s)


def build_world(scenario: Scenario) -> World:
    """Check and assemble everything a run needs (raises :class:`InputError` on bad input)."""
    controllers.spec(scenario.flocking.controller)  # unknown names fail here, early
    network.check(scenario.network.backend)
    tr = traj.build(scenario.trajectory)
    check_track_speed(scenario, tr)
    check_memory(scenario)  # before the hierarchy: a swarm too big for memory fails here
    h = hierarchy_of(scenario)
    duration = run_duration_s(scenario, tr)
    faults.check(scenario.faults, h, duration, scenario.network.backend, scenario.network.channel)
    alt = layer_altitudes(scenario.swarm, h.depth)
    return World(
        scenario=scenario,
        hierarchy=h,
        trajectory=tr,
        params=replace(
            FlockingParams.from_section(scenario.flocking, scenario.sensing),
            dz_max=vertical_room(scenario.flocking, alt),
            alt_gain=scenario.vehicle.altitude_gain_per_s,
        ),
        leader=h.leader_of(),
        has_leader=h.parent >= 0,
        z_ref=alt[h.layer - 1],
        duration_s=duration,
        steps=step_count(duration, scenario.timing.T0_s),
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
    sc = world.scenario

    def lay_out(r_threat: float, spread: bool) -> FloatArray:
        return initial_positions(
            sc.swarm,
            world.hierarchy,
            s0.pos[0],
            heading,
            world.params.r1,
            stream(sc.scenario.seed, "init"),
            world.params.r2,
            r_threat,
            sc.flocking.threat_scope,
            spread,
        )

    # the UAVs start outside the threat radius the run flies with (world.params.threat,
    # widened for the receivers' errors; for blind receivers, where their fixes still tell
    # bearings: separation.start_radius) where the formation holds it; else on the scheme's
    # (the shape chosen from swarm.size is chosen to hold the wider one where some shape
    # does, swarm.build_hierarchy)
    scheme, wide = threat_radius(sc.flocking), start_radius(sc.flocking, sc.sensing)

    def start(spread: bool) -> FloatArray:
        try:
            return lay_out(wide, spread)
        except InputError as exc:
            if wide == scheme:
                raise
            if widened_for_bearings(sc.sensing, sc.flocking):
                # the wide radius flown from the scheme's lattice makes threats of every
                # neighbour at once (a [5, 8] circle on 5 m / 2 m fixes: collisions in 2 runs
                # of 3, none flown blind on 6 m): refused, with the way to fly it blind
                from simfc.sensing import bearing_sigma_m

                sigma = bearing_sigma_m(sc.sensing.gnss)
                raise InputError(
                    exc.field,
                    f"{exc.reason}; sensing.gnss's errors ({sigma:.1f} m an axis of a pair's "
                    f"offset) need same-layer UAVs {wide + sc.flocking.r1_m:.1f} m apart for "
                    f"the {world.params.threat:.1f} m threat radius (or set "
                    f"flocking.threat_radius_m = {scheme:g} to fly them blind on the scheme's "
                    "radius)",
                ) from None
            return lay_out(scheme, spread)

    # the compact greedy packing wherever it holds the tree; the spread layers where the
    # greedy one leaves the deep layers too little room (formation.spread_positions)
    try:
        pos = start(False)
    except InputError:
        if not may_spread(sc.sensing, sc.flocking):
            raise
        pos = start(True)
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


def root_command(world: World, state: SwarmState, t: float) -> FloatArray:
    """The root's velocity command ``(3,)``: its trajectory's velocity plus path correction."""
    s = world.trajectory.sample(t)
    r = world.hierarchy.root
    gain = world.scenario.flocking.root_gain_per_s
    return root_commands(s.pos[:1], s.vel[:1], state.pos[[r]], gain)[0]


def root_commands(
    path_pos: FloatArray, path_vel: FloatArray, root_pos: FloatArray, gain_per_s: float
) -> FloatArray:
    """:func:`root_command` for the roots of a batch at once: ``(R, 3)`` from each root's path
    point and velocity ``(R, 2)`` and its position ``(R, 3)``."""
    cmd = np.zeros((len(root_pos), 3))
    cmd[:, :2] = path_vel + gain_per_s * (path_pos - root_pos[:, :2])
    return cmd
