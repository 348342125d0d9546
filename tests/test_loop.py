"""The step kernel: ``init`` + ``step`` + ``finish`` is ``simulate``, and a run can be changed
between steps."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from simfc import loop
from simfc.results import metrics_json
from simfc.scenario import Scenario, load
from simfc.simulation import simulate, simulate_batch
from simfc.summary import RunResult


def _line(seed: int = 1, *sets: str) -> Scenario:
    return load("line", ["scenario.duration_s=15", f"scenario.seed={seed}", *sets])


def _same(a: RunResult, b: RunResult) -> None:
    assert metrics_json(a.metrics) == metrics_json(b.metrics)
    assert a.trajectory.keys() == b.trajectory.keys()
    for k in a.trajectory:
        np.testing.assert_array_equal(a.trajectory[k], b.trajectory[k])


@pytest.mark.parametrize("sets", [(), ("sensing.mode=ideal", "flocking.controller=boids")])
def test_stepping_by_hand_is_simulate_bit_for_bit(sets: tuple[str, ...]) -> None:
    sc = _line(1, *sets)
    sim, carry = loop.init([sc])
    for _ in range(sim.steps):
        carry = loop.step(sim, carry)
    assert carry.k == sim.steps == 150
    _same(loop.finish(sim, carry)[0], simulate(sc))


def test_stepping_a_batch_by_hand_is_each_run_alone() -> None:
    scs = [_line(1), _line(2)]
    sim, carry = loop.init(scs)
    carry = loop.run(sim, carry, 40)  # in two stretches
    carry = loop.run(sim, carry)
    got = loop.finish(sim, carry)
    for sc, res in zip(scs, got, strict=True):
        _same(res, simulate(sc))
    for res, ref in zip(got, simulate_batch(scs), strict=True):
        _same(res, ref)


def _follower_gap(sim: loop.Sim, state_pos: np.ndarray, i: int) -> float:
    h = sim.worlds[0].hierarchy
    return float(np.linalg.norm(state_pos[i] - state_pos[h.parent[i]]))


def test_push_one_uav_off_course_and_the_flock_recovers() -> None:
    scs = [_line(1, "scenario.duration_s=45"), _line(2, "scenario.duration_s=45")]
    sim, carry = loop.init(scs)
    h = sim.worlds[0].hierarchy
    i = int(np.flatnonzero(h.parent >= 0)[-1])  # a follower of run 0
    lead = int(h.parent[i])
    r1, r2 = sim.params.r1, sim.params.r2
    carry = loop.run(sim, carry, 100)  # 10 s: settled
    assert r1 <= _follower_gap(sim, carry.state.pos, i) <= r2
    ref_sim, ref = loop.init(scs)
    ref = loop.run(ref_sim, ref, 100)
    np.testing.assert_array_equal(ref.state.pos, carry.state.pos)
    # UAV i alone is pushed 12 m/s away from its leader, sideways, for 3 s
    away = np.sign(carry.state.pos[i, 1] - carry.state.pos[lead, 1]) or 1.0
    gaps = []
    for _ in range(30):
        vel = carry.state.vel.copy()
        vel[i, 1] += 12.0 * away
        carry = loop.step(sim, replace(carry, state=replace(carry.state, vel=vel)))
        ref = loop.step(ref_sim, ref)
        gaps.append(_follower_gap(sim, carry.state.pos, i))
    carry = loop.run(sim, carry, 30)
    gaps.append(_follower_gap(sim, carry.state.pos, i))
    assert max(gaps) > r2  # off course, beyond the link range of its leader
    # the other run of the batch never noticed
    ref = loop.run(ref_sim, ref, 30)
    rows = sim.layout.rows(1)
    np.testing.assert_array_equal(carry.state.pos[rows], ref.state.pos[rows])
    carry = loop.run(sim, carry, 250)  # 25 s later: back in formation, flying with its leader
    assert r1 <= _follower_gap(sim, carry.state.pos, i) <= r2
    assert np.linalg.norm(carry.state.vel[i] - carry.state.vel[lead]) < 2.0
    res = loop.finish(sim, carry)
    assert res[0].metrics["steps"] == 450 and res[0].metrics["collisions"] == 0


def test_observers_see_every_step_read_only() -> None:
    seen: list[int] = []

    def watch(view: loop.StepView) -> None:
        seen.append(view.k)
        with pytest.raises(ValueError):
            view.state.pos[0, 0] = 1e9
        if view.command is not None:
            with pytest.raises(ValueError):
                view.command[0, 0] = 1e9

    sc = _line(3)
    res = simulate(sc, observers=[watch])
    assert seen == list(range(151))
    _same(res, simulate(sc))
