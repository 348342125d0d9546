"""The run loop as three functions: ``init``, ``step``, ``finish``.

In the manner of JAX MD's ``(init_fn, apply_fn)`` and Brax's ``pipeline.step``, a run is

    sim, carry = init(scenarios)
    for _ in range(sim.steps):
        carry = step(sim, carry)
    results = finish(sim, carry)

:class:`Sim` is what stays fixed (worlds, controller and its parameters, the batch layout, the
roots' paths, the observers); :class:`Carry` is what changes (swarm state, gusts, previous
command, neighbour list, and the run's knowledge, protocol, PingAll and network state held by
:class:`~simfc.comms.Comms`, and the recorder). Between two steps a caller may replace any
array of the carry (``dataclasses.replace(carry, state=...)``: push a UAV off course, cut its
radio) and go on. The random generators, the network backend and the knowledge tables inside a
carry advance in place, so a carry is used once: ``step`` consumes it and returns the next.

Each step follows ``DESIGN.md`` "The loop": environment (gusts), knowledge (deliveries into an
Observation), controller (the root flies :func:`~simfc.world.root_commands`), messaging and
network (Algorithm 2), dynamics, then the observers with a read-only :class:`StepView`.
A step is :func:`sense` (knowledge), :func:`command` (controller) and :func:`advance` (the
rest); a caller that flies other commands (a learning agent, :mod:`simfc.envs`) calls
``sense``, makes its commands from what was sensed, and ``advance``.

Many runs share one carry (a batch, :mod:`simfc.batch`): every random stream, backend, PingAll
and metric is per run and every operation row-wise or per run, so each run's numbers are those
it gives alone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import controllers, dynamics, environment
from simfc.batch import BatchLayout
from simfc.comms import Comms, Sensed
from simfc.controllers import ControllerSpec
from simfc.controllers.base import FlockingParams, Observation
from simfc.neighbors import NeighborList, pair_offsets
from simfc.recorder import Recorder
from simfc.rng import stream
from simfc.scenario import Scenario
from simfc.summary import RunResult, summarize
from simfc.swarm import SwarmState
from simfc.vec import norm_rows
from simfc.world import World, build_world, initial_state, root_commands

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class NearPairs:
    """The listed pairs closer than the neighbour list's cutoff (i < j, global indices).

    Attributes:
        i, j: ``(p,)`` the pair. offset: ``(p, 3)`` ``q_i - q_j`` (m). d: ``(p,)`` distance (m).
    """

    i: IntArray
    j: IntArray
    offset: FloatArray
    d: FloatArray

    @classmethod
    def of(cls, state: SwarmState, nl: NeighborList) -> NearPairs:
        off, d = pair_offsets(state.pos, nl.i, nl.j)
        close = d < nl.cutoff
        return cls(nl.i[close], nl.j[close], off[close], d[close])


@dataclass(frozen=True)
class StepView:
    """What an observer sees after a step (arrays read-only).

    Attributes:
        k: control periods done (0: the start, before any step). state: the swarm after them.
        near: the neighbour pairs closer than the cutoff, in ``state``.
        sensed: what the knowledge core gave this step (None at ``k = 0``): the Observation,
            the own position estimates, the threat sets and the deliveries taken in.
        command: ``(n, 3)`` the velocity commands flown this step (None at ``k = 0``).
        sim: the run's fixed part.
    """

    k: int
    state: SwarmState
    near: NearPairs
    sensed: Sensed | None
    command: FloatArray | None
    sim: Sim

    @property
    def observation(self) -> Observation | None:
        """What the controller was given this step."""
        return None if self.sensed is None else self.sensed.observation


Observer = Callable[[StepView], None]


@dataclass(frozen=True)
class Sim:
    """What stays fixed through a batch of runs.

    Attributes:
        worlds: each run's :class:`~simfc.world.World`. layout: where each run's UAVs sit.
        spec, params: the controller and its parameters. T0: control period (s).
        steps: control periods in each run. roots: ``(R,)`` global index of each run's root.
        root_of: ``(n,)`` each UAV's root. z_ref: ``(n,)`` each UAV's layer altitude (m).
        path_pos, path_vel: ``(steps + 1, R, 2)`` the roots' paths at every control time.
        observers: called after every step (and once at the start) with a :class:`StepView`.
    """

    worlds: tuple[World, ...]
    layout: BatchLayout
    spec: ControllerSpec
    params: FlockingParams
    T0: float
    steps: int
    roots: IntArray
    root_of: IntArray
    z_ref: FloatArray
    path_pos: FloatArray = field(repr=False)
    path_vel: FloatArray = field(repr=False)
    observers: tuple[Observer, ...] = ()

    @property
    def scenario(self) -> Scenario:
        """The first run's scenario (the sections a batch shares come from it)."""
        return self.worlds[0].scenario


@dataclass(frozen=True)
class Carry:
    """What changes from step to step.

    Attributes:
        k: control periods done. state: the swarm. gust: ``(n, 3)`` each UAV's gust (m/s).
        prev_command: ``(n, 3)`` last step's commands (for the turn rate).
        neighbors, near: the neighbour list and its pairs closer than the cutoff.
        comms: knowledge, protocol timers, network backend and PingAll of every run.
        recorder: distances, collisions and samples of every run.
        gusts: every run's gust process (its wind generator, drawn ahead in blocks).
    """

    k: int
    state: SwarmState
    gust: FloatArray
    prev_command: FloatArray
    neighbors: NeighborList
    near: NearPairs
    comms: Comms
    recorder: Recorder
    gusts: environment.GustSteps


def _read_only(a: NDArray[Any]) -> NDArray[Any]:
    v = a.view()
    v.flags.writeable = False
    return v


def _notify(sim: Sim, carry: Carry, sensed: Sensed | None, cmd: FloatArray | None) -> None:
    s = carry.state
    carry.recorder.observe(
        carry.k, s, carry.near.i, carry.near.j, carry.near.d, carry.comms.leader_age(s.t)
    )
    res = carry.comms.resilience
    if res is not None:
        knows = None if sensed is None else sensed.observation.has_leader
        res.observe(s.t, s.pos, carry.near.i, carry.near.j, carry.near.d, knows)
    if not sim.observers:
        return
    view = StepView(
        k=carry.k,
        state=replace(s, pos=_read_only(s.pos), vel=_read_only(s.vel)),
        near=carry.near,
        sensed=sensed,
        command=None if cmd is None else _read_only(cmd),
        sim=sim,
    )
    for observer in sim.observers:
        observer(view)


def init(
    scenarios: Sequence[Scenario] | Sequence[World], observers: Sequence[Observer] = ()
) -> tuple[Sim, Carry]:
    """The fixed part and the first carry of a batch of runs (one scenario: a batch of one).

    The runs must be able to share a batch (:func:`simfc.simulation.batch_groups`).

    Raises:
        InputError: on a bad scenario.
    """
    worlds = tuple(w if isinstance(w, World) else build_world(w) for w in scenarios)
    w0 = worlds[0]
    sc0 = w0.scenario
    p = w0.params
    T0 = w0.T0
    layout = BatchLayout.of([w.hierarchy for w in worlds])
    spec = controllers.spec(sc0.flocking.controller)
    roots = np.asarray([w.hierarchy.root for w in worlds], dtype=np.int64) + layout.offsets[:-1]
    steps = w0.steps
    times: FloatArray = np.arange(steps + 1, dtype=np.float64) * T0
    paths = [w.trajectory.sample(times) for w in worlds]
    sim = Sim(
        worlds=worlds,
        layout=layout,
        spec=spec,
        params=p,
        T0=T0,
        steps=steps,
        roots=roots,
        root_of=roots[layout.run],
        z_ref=np.concatenate([w.z_ref for w in worlds]),
        path_pos=np.stack([s.pos for s in paths], axis=1),
        path_vel=np.stack([s.vel for s in paths], axis=1),
        observers=tuple(observers),
    )
    wind_rngs = tuple(stream(w.scenario.scenario.seed, "wind") for w in worlds)
    gust = np.concatenate(
        [
            environment.initial_gusts(w.scenario.wind, w.hierarchy.n, g)
            for w, g in zip(worlds, wind_rngs, strict=True)
        ]
    )
    states = [initial_state(w) for w in worlds]
    n = layout.n
    state = SwarmState(
        t=0.0,
        pos=np.concatenate([s.pos for s in states]),
        vel=np.concatenate([s.vel for s in states]),
        omega=np.concatenate([s.omega for s in states]),
        energy=np.zeros(n),
        distance=np.zeros(n),
    )
    cutoff = max(2.0 * p.r1, spec.neighbor_radius(p))
    skin = max(2.0 * p.r1, 0.25 * cutoff)
    nl = NeighborList.build(state.pos, state.pos[sim.root_of], cutoff, skin, group=layout.run)
    hs = [w.hierarchy for w in worlds]
    carry = Carry(
        k=0,
        state=state,
        gust=gust,
        prev_command=state.vel.copy(),
        neighbors=nl,
        near=NearPairs.of(state, nl),
        comms=Comms([w.scenario for w in worlds], hs, spec, state),
        recorder=Recorder(hs, p.r1, p.r2, T0, sc0.metrics),
        gusts=environment.GustSteps(
            [w.scenario.wind for w in worlds], layout.sizes.tolist(), T0, wind_rngs, gust.shape[1]
        ),
    )
    _notify(sim, carry, None, None)
    return sim, carry


def _gusts(sim: Sim, carry: Carry) -> FloatArray:
    """Environment: every run's gusts one period on, each from its own generator."""
    return carry.gusts.step(carry.gust)


def _fly(sim: Sim, carry: Carry, cmd: FloatArray, gust: FloatArray) -> SwarmState:
    """Dynamics: the vehicles fly the commands under their limits and the wind; eq. (10)."""
    s, vehicle, T0 = carry.state, sim.scenario.vehicle, sim.T0
    pos, vel = dynamics.step(
        vehicle, sim.params.v_max, s.pos, s.vel, cmd, sim.z_ref, gust - carry.gust, T0
    )
    dead = carry.comms.dead
    flown = norm_rows(pos - s.pos)
    if np.any(dead):  # a crashed UAV lies on the ground where it fell
        pos[dead] = carry.comms.ground[dead]
        vel[dead] = 0.0
        flown[dead] = 0.0  # (its fall is not distance flown: D_L, eq. (20))
    w_mean = environment.mean_wind(sim.scenario.wind)
    return SwarmState(
        t=(carry.k + 1) * T0,
        pos=pos,
        vel=vel,
        omega=dynamics.turn_rate(carry.prev_command, cmd, s.omega, T0),
        energy=s.energy + dynamics.energy_step(vehicle, vel, w_mean + gust, T0),
        distance=s.distance + flown,
    )


def sense(sim: Sim, carry: Carry) -> Sensed:
    """The knowledge half of a step: what every UAV knows at the carry's time (GNSS fixes,
    the previous period's deliveries taken in, the controller's Observation).

    It advances the carry's knowledge in place: call :func:`advance` with its result next, once.
    """
    near, comms = carry.near, carry.comms
    t = carry.k * sim.T0
    comms.advance_faults(t, carry.state)  # faults due now
    return comms.observe(t, carry.state, near.i, near.j, near.offset, near.d)  # and election


def command(sim: Sim, sensed: Sensed) -> FloatArray:
    """The scenario controller's commands ``(n, 3)`` on ``sensed`` (the roots' rows unused)."""
    return sim.spec.control(sensed.observation, sim.params)


def advance(sim: Sim, carry: Carry, sensed: Sensed, cmd: FloatArray) -> Carry:
    """The rest of a step on the commands ``cmd`` ``(n, 3)`` (any source: the controller, a
    learned policy): the roots' rows take their path commands horizontally (in place; their
    vertical resolution stays), then
    messaging and network, dynamics, observers. Consumes ``carry``."""
    k, state, near = carry.k, carry.state, carry.near
    t = k * sim.T0
    comms = carry.comms
    gust = _gusts(sim, carry)  # environment (its own random streams: order-free)
    gain = sim.scenario.flocking.root_gain_per_s  # the roots fly their paths
    roots = comms.roots  # (after an election, the new roots)
    path = comms.path_from(roots, state.pos, sim.path_pos[k])  # a new root: from where it is
    # (keeping the controller's vertical resolution: the root keeps clear too)
    cmd[roots, :2] = root_commands(path, sim.path_vel[k], state.pos[roots], gain)[:, :2]
    comms.send(t, state, sensed, near.i, near.j)  # messaging and network
    new_state = _fly(sim, carry, cmd, gust)  # dynamics
    nl = carry.neighbors.update(new_state.pos, new_state.pos[roots[sim.layout.run]])
    new = replace(
        carry,
        k=k + 1,
        state=new_state,
        gust=gust,
        prev_command=cmd,
        neighbors=nl,
        near=NearPairs.of(new_state, nl),
    )
    _notify(sim, new, sensed, cmd)  # observers: recorder, progress, viewers
    return new


def step(sim: Sim, carry: Carry) -> Carry:
    """One control period T0 of every run of the batch (consumes ``carry``): environment,
    knowledge (:func:`sense`), controller (:func:`command`), the rest (:func:`advance`)."""
    sensed = sense(sim, carry)
    return advance(sim, carry, sensed, command(sim, sensed))


def run(sim: Sim, carry: Carry, steps: int | None = None) -> Carry:
    """``steps`` more steps (default: to the end of the run)."""
    todo = sim.steps - carry.k if steps is None else steps
    for _ in range(todo):
        carry = step(sim, carry)
    return carry


def close(carry: Carry) -> None:
    """Release the network backends (idempotent; :func:`finish` calls it)."""
    carry.comms.close()


def finish(sim: Sim, carry: Carry) -> list[RunResult]:
    """Each run's :class:`~simfc.summary.RunResult`: metrics and trajectory columns."""
    try:
        carry.comms.settle()
    finally:
        close(carry)
    state, layout = carry.state, sim.layout
    results = []
    for r, w in enumerate(sim.worlds):
        rows = layout.rows(r)
        sr = SwarmState(
            t=state.t,
            pos=state.pos[rows],
            vel=state.vel[rows],
            omega=state.omega[rows],
            energy=state.energy[rows],
            distance=state.distance[rows],
        )
        view = carry.recorder.replica(r)
        metrics = summarize(w, sr, view, carry.neighbors)
        metrics.update(carry.comms.summary(r, state.t))
        res = carry.comms.resilience
        block = None if res is None else res.summary(r, w.hierarchy.ids, state.t)
        if block is not None:
            metrics["faults"] = block
        sent_t, sender = carry.comms.broadcasts(r)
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
