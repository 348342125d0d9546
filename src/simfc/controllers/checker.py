"""The controller checker: what every registered controller must do, like Gymnasium's
``check_env``. Public as :func:`simfc.controllers.check_controller`; the project's tests run it
on every built-in controller, and a plugin's author can run it on theirs.

On observations of a small two-layer swarm (true states, every follower with fresh leader
knowledge and its neighbours within the controller's radius, and the same with some rows
without leader knowledge) it checks that the control function:

- returns a finite ``(n, 3)`` float array, one row per UAV;
- leaves its input untouched and gives the same output for the same input (it is pure);
- holds (zero velocity) where a row has no leader knowledge;
- commands horizontal velocities no faster than ``v_max`` (eq. (8));
- does not depend on the order or presence of other rows (row ``i`` alone, as a field agent
  calls it, gives row ``i`` of the whole);
- and that its spec's neighbour radius is a positive distance.
"""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np

from simfc.controllers.base import FlockingParams, Observation
from simfc.controllers.registry import ControllerSpec, spec
from simfc.neighbors import NeighborList, directed, pair_offsets
from simfc.scenario import load
from simfc.sensing import ideal_observation
from simfc.swarm import SwarmState, hierarchy_of, initial_positions


def _observation(sc_spec: ControllerSpec, seed: int) -> tuple[Observation, FlockingParams]:
    sc = load("line", ["swarm.shape=[3,3]"])
    params = FlockingParams.from_section(sc.flocking, sc.sensing)
    h = hierarchy_of(sc)
    rng = np.random.default_rng(seed)
    pos = initial_positions(sc.swarm, h, np.zeros(2), 0.0, params.r1, rng)
    pos[:, :2] += rng.normal(0.0, 0.5 * params.r1, (h.n, 2))
    vel = np.zeros((h.n, 3))
    vel[:, :2] = np.array([8.0, 0.0]) + rng.normal(0.0, 1.0, (h.n, 2))
    state = SwarmState(0.0, pos, vel, rng.normal(0.0, 0.05, h.n), np.zeros(h.n), np.zeros(h.n))
    radius = sc_spec.neighbor_radius(params)
    cutoff = max(radius, 2.0 * params.r1)
    nl = NeighborList.build(pos, pos[[h.root] * h.n], cutoff, cutoff)
    off, d = pair_offsets(pos, nl.i, nl.j)
    i, j, o = directed(nl.i, nl.j, off, d < radius)
    has_leader = h.parent >= 0
    obs = ideal_observation(state, h.leader_of(), has_leader, i, j, o, params.r1)
    return replace(obs, leader_age=rng.uniform(0.0, 0.5, h.n) * has_leader), params


def check_controller(name_or_spec: str | ControllerSpec, seeds: int = 3) -> None:
    """Run the controller invariants (raises AssertionError naming the one broken)."""
    s = spec(name_or_spec) if isinstance(name_or_spec, str) else name_or_spec
    label = name_or_spec if isinstance(name_or_spec, str) else "controller"
    base = _observation(s, 0)[1]
    radius = s.neighbor_radius(base)
    assert np.isfinite(radius) and radius > 0, f"{label}: neighbour radius {radius} is not > 0"
    assert s.neighbors in ("siblings", "all"), f"{label}: unknown neighbour scope {s.neighbors}"
    assert s.messaging in ("simfc", "broadcast"), f"{label}: unknown messaging {s.messaging}"
    for seed in range(seeds):
        obs, params = _observation(s, seed)
        lost = obs.has_leader & (np.arange(obs.n) % 3 == 2)
        for o in (obs, replace(obs, has_leader=obs.has_leader & ~lost)):
            copies = {f.name: np.array(getattr(o, f.name), copy=True) for f in fields(o)}
            out = s.control(o, params)
            for f in fields(o):
                assert np.array_equal(getattr(o, f.name), copies[f.name]), (
                    f"{label}: the control function changed its input ({f.name})"
                )
            assert isinstance(out, np.ndarray) and out.shape == (o.n, 3), (
                f"{label}: returned {getattr(out, 'shape', type(out))}, expected ({o.n}, 3)"
            )
            assert np.issubdtype(out.dtype, np.floating), f"{label}: non-float commands"
            assert np.all(np.isfinite(out)), f"{label}: non-finite commands"
            assert np.array_equal(out, s.control(o, params)), f"{label}: not deterministic"
            follow = o.has_leader
            assert np.all(out[~follow] == 0.0), f"{label}: no hold where leader knowledge is lost"
            assert np.all(out[:, 2] == 0.0), f"{label}: the command is not horizontal"
            speed = np.hypot(out[:, 0], out[:, 1])
            assert np.all(speed <= params.v_max * (1 + 1e-9)), f"{label}: faster than v_max"
            for i in np.flatnonzero(follow)[:4].tolist():
                alone = s.control(o.row(i), params)
                np.testing.assert_allclose(
                    alone[0], out[i], rtol=0, atol=1e-12,
                    err_msg=f"{label}: row {i} alone differs from row {i} of the whole",
                )  # fmt: skip
