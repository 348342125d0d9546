"""The baselines on a fair footing (issue 11): the knowledge they steer by, and their flights.

- :func:`simfc.controllers.base.pairs_with_leader`: a follower keeps apart from its leader too,
  whose state realistic sensing keeps as leader knowledge, not as a neighbour report; with
  ideal sensing the leader's pair is not counted twice;
- ``ControllerSpec.ranging = "gnss"``: the baselines' distances come from reported positions,
  never from the smoothed RSS range (which lags a closing pair by seconds at one frame per T1);
- each baseline flies the paper's line under default (realistic) sensing with no pair closer
  than r1, at seeds where the old knowledge made it collide.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from simfc import controllers, knowledge, sensing
from simfc.controllers import apf_lf, boids, olfati_saber
from simfc.controllers.base import FlockingParams, Observation, pairs_with_leader, within
from simfc.network.propagation import BAND_5G, rss_dbm
from simfc.network.topology import RadioTopology
from simfc.scenario import load
from simfc.swarm import hierarchy_of

BASELINES = ("apf-lf", "boids", "olfati-saber", "vasarhelyi")
P = FlockingParams(r1=2.0, r2=70.0, k1=0.5, k2=0.5, v_max=15.0)


def realistic_obs(
    pos: list[list[float]],
    vel: list[list[float]],
    leader: list[int],
    pairs: list[tuple[int, int]],
    age: float = 0.0,
) -> Observation:
    """An observation as realistic sensing builds it: the leader only as leader knowledge
    (stamped ``age`` ago), the listed directed pairs ``(i, j)`` as neighbour reports."""
    q = np.asarray(pos, dtype=np.float64)
    v = np.asarray(vel, dtype=np.float64)
    lead = np.asarray(leader)
    has = lead >= 0
    li = np.where(has, lead, np.arange(len(q)))
    pi = np.asarray([a for a, _ in pairs], dtype=np.int64)
    pj = np.asarray([b for _, b in pairs], dtype=np.int64)
    return Observation(
        pos=q,
        vel=v,
        has_leader=has,
        leader_pos=q[li] - v[li] * age,
        leader_vel=v[li],
        leader_omega=np.zeros(len(q)),
        leader_age=np.where(has, age, 0.0),
        pair_i=pi,
        pair_offset=q[pi] - q[pj] if len(pairs) else np.zeros((0, 3)),
        pair_vel=v[pj] if len(pairs) else np.zeros((0, 3)),
        pair_threat=np.zeros(len(pairs), dtype=bool),
    )


# --------------------------------------------------------------------------- the leader as a pair


def test_the_leader_is_added_as_a_pair_at_its_predicted_state() -> None:
    # root 0; 1 and 2 follow 0; 3 follows 1. Only 2 -> 3 is a neighbour report.
    pos = [[0, 0, 100], [0, 20, 100], [15, 0, 90], [5, 25, 90]]
    vel = [[10, 0, 0], [10, 0, 0], [9, 1, 0], [10, -1, 0]]
    obs = realistic_obs(pos, vel, [-1, 0, 0, 1], [(2, 3)], age=0.5)
    qL, vL = controllers.simfc.predict_leader(obs)
    got = pairs_with_leader(obs, qL, vL)
    # the report first, then one pair per follower (the root has none)
    np.testing.assert_array_equal(got.i, [2, 1, 2, 3])
    np.testing.assert_array_equal(got.is_leader, [False, True, True, True])
    q, v = np.asarray(pos, float), np.asarray(vel, float)
    np.testing.assert_allclose(got.offset[0], q[2] - q[3])
    # a straight flight: eq. (9) carries the stamped state 0.5 s on to the leader's true one
    np.testing.assert_allclose(got.offset[1:], q[[1, 2, 3]] - q[[0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(got.vel[1:], v[[0, 0, 1]])


def test_an_ideal_leader_pair_is_replaced_not_doubled() -> None:
    pos = [[0, 0, 100], [0, 6, 100], [8, 0, 100]]
    vel = [[10, 0, 0], [10, 1, 0], [10, -1, 0]]
    every = [(i, j) for i in range(3) for j in range(3) if i != j]
    obs = realistic_obs(pos, vel, [-1, 0, 0], every)  # offsets exact, age 0: as ideal sensing
    got = pairs_with_leader(obs, obs.leader_pos, obs.leader_vel)
    assert len(got.i) == len(every)
    key = sorted(zip(got.i.tolist(), np.round(got.offset, 9).tolist(), strict=True))
    want = sorted(zip(obs.pair_i.tolist(), np.round(obs.pair_offset, 9).tolist(), strict=True))
    assert key == want
    assert int(got.is_leader.sum()) == 2
    # apf-lf's command on row 1, by hand: the leader (6 m) and UAV 2 (10 m) both repel
    rho = apf_lf.repulsion_range(P)
    q = np.asarray(pos, dtype=np.float64)
    expect = np.array([10.0, 0.0, 0.0])
    for j in (0, 2):
        off = q[1] - q[j]
        dist = float(np.linalg.norm(off))
        assert dist < rho
        expect += 2 * P.k2 * (rho - dist) * off / dist
    expect *= min(1.0, P.v_max / np.linalg.norm(expect))  # the sum saturated at v_max
    np.testing.assert_allclose(apf_lf.control(obs, P)[1], expect)


def test_pairs_the_sensing_core_marks_as_the_leader_are_replaced() -> None:
    obs = realistic_obs([[0, 0, 100], [0, 12, 100]], [[10, 0, 0]] * 2, [-1, 0], [(1, 0)])
    # a neighbour report of the leader, GNSS-placed 1 m off, marked as the leader's
    fields: dict[str, Any] = {f: getattr(obs, f) for f in obs.__dataclass_fields__}
    fields["pair_offset"] = obs.pair_offset + np.array([1.0, 0.0, 0.0])
    fields["pair_leader"] = np.array([True])  # (a field of Observation where sensing marks it)
    marked = SimpleNamespace(**fields)
    got = pairs_with_leader(marked, obs.leader_pos, obs.leader_vel)  # type: ignore[arg-type]
    assert len(got.i) == 1 and bool(got.is_leader[0])
    np.testing.assert_allclose(got.offset[0], [0.0, 12.0, 0.0])


def test_within_keeps_the_pairs_inside_the_radius() -> None:
    rng = np.random.default_rng(3)
    obs = realistic_obs(
        rng.uniform(-30, 30, (6, 3)).tolist(),
        np.zeros((6, 3)).tolist(),
        [-1, 0, 0, 1, 1, 2],
        [(i, j) for i in range(6) for j in range(6) if i != j],
    )
    got = pairs_with_leader(obs, obs.leader_pos, obs.leader_vel)
    near = within(got, 20.0)
    d = np.sqrt((got.offset**2).sum(axis=1))
    assert len(near.i) == int((d < 20.0).sum())
    np.testing.assert_array_equal(near.i, got.i[d < 20.0])
    assert np.all(np.sqrt((near.offset**2).sum(axis=1)) < 20.0)


def test_apf_repels_from_a_leader_known_only_as_leader() -> None:
    # follower 6 m behind its leader, nothing in the neighbour table: [24]'s repulsion from
    # every known UAV within rho acts on the leader, 2 k2 (rho - d) away from it
    obs = realistic_obs([[0, 0, 100], [-6, 0, 100]], [[10, 0, 0]] * 2, [-1, 0], [])
    v = apf_lf.control(obs, P)
    rho = apf_lf.repulsion_range(P)
    np.testing.assert_allclose(v[1], [10.0 - 2 * P.k2 * (rho - 6.0), 0.0, 0.0])


def test_boids_rest_distance_needs_the_leader_as_a_pair() -> None:
    """A lone boid at the published rest distance d = k2 D / (k2 + K_MIG) from its leader,
    at rest relative to it, is commanded the leader's velocity (pull and push balance); without
    the leader among its pairs the migration alone would pull it in."""
    D = boids.separation_distance(P)
    k_mig = boids.MIGRATION_WEIGHT * P.k1
    d = P.k2 * D / (P.k2 + k_mig)
    obs = realistic_obs([[0, 0, 100], [-d, 0, 100]], [[10, 0, 0]] * 2, [-1, 0], [])
    # cohesion and alignment toward the leader (its only neighbour) are part of the rules
    v = boids.control(obs, P)
    expect = 10.0 + boids.COHESION_GAIN * d  # cohesion toward the centroid (the leader)
    np.testing.assert_allclose(v[1], [expect, 0.0, 0.0], atol=1e-12)


def test_olfati_lattice_term_acts_on_the_leader() -> None:
    obs = realistic_obs([[0, 0, 100], [-8, 0, 100]], [[10, 0, 0]] * 2, [-1, 0], [])
    d, r = olfati_saber.desired_distance(P), olfati_saber.interaction_range(P)
    grad, cons = olfati_saber.alpha_terms(
        2, np.array([1]), np.array([[-8.0, 0, 0]]), np.array([[10.0, 0, 0]]), obs.vel, d, r
    )
    u = olfati_saber.acceleration(obs, P)
    np.testing.assert_allclose(u[1], grad[1] + cons[1] + olfati_saber.gamma_term(obs)[1])
    assert grad[1, 0] < 0.0  # 8 m < d: the leader repels


# --------------------------------------------------------------------------- ranging


def _rules(controller: str) -> knowledge.Rules:
    sc = load("line", [f'flocking.controller="{controller}"'])
    h = hierarchy_of(sc)
    topo = RadioTopology.build(h, sc.network.channel)
    spec = controllers.spec(controller)
    return knowledge.Rules.build(sc, h, topo, spec, np.full(h.n, 3.0))


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_range_by_gnss(name: str) -> None:
    assert controllers.spec(name).ranging == "gnss"
    section = _rules(name).scenario.sensing
    # a fresh RSS estimate saying 30 m, the GNSS positions 5 m: the knowledge keeps 5 m
    erss = rss_dbm(np.array([30.0]), section.rss.A_5g_dbm, section.rss.q)
    band = np.array([BAND_5G])
    d = sensing.fused_distance(section, 70.0, np.array([5.0]), erss, np.zeros(1), band, 0.0)
    assert d[0] == 5.0


def test_simfc_keeps_the_papers_rss_ranging() -> None:
    assert controllers.spec("simfc").ranging == "rss"
    section = _rules("simfc").scenario.sensing
    assert section.rss_fusion_m is None
    erss = rss_dbm(np.array([30.0]), section.rss.A_5g_dbm, section.rss.q)
    band = np.array([BAND_5G])
    d = sensing.fused_distance(section, 70.0, np.array([5.0]), erss, np.zeros(1), band, 0.0)
    assert d[0] == pytest.approx(30.0)


# --------------------------------------------------------------------------- flights

# seeds at which each law collided on the line before (benchmarks/baselines_safety.py):
# apf-lf 1 and 3, boids 2 and 13, olfati-saber every seed; Vasarhelyi's never did
SEEDS = {"apf-lf": (1, 3), "boids": (2, 13), "olfati-saber": (1, 2), "vasarhelyi": (1, 2)}


@pytest.mark.parametrize("name", BASELINES)
def test_paper_line_without_collisions_under_realistic_sensing(name: str) -> None:
    from simfc.simulation import simulate_many

    scs = [
        load("line", [f'flocking.controller="{name}"', f"scenario.seed={s}"]) for s in SEEDS[name]
    ]
    assert scs[0].sensing.mode == "realistic"
    for sc, res in zip(scs, simulate_many(scs), strict=True):
        m = res.metrics
        assert m["controller"] == name and m["seed"] == sc.scenario.seed
        assert m["duration"] == pytest.approx(100.0)  # the whole 1000 m line
        assert m["collisions"] == 0, m["collision_pairs"]
        assert m["min_separation"] > sc.flocking.r1_m
        assert m["max_outside_fraction"] == 0.0  # every pair inside [r1, r2] after warm-up
        # the same from the trajectory: no two UAVs closer than r1 at any recorded sample
        tr = res.trajectory
        n = m["n_uavs"]
        pos = np.stack([tr["x"], tr["y"], tr["z"]], axis=1).astype(np.float64).reshape(-1, n, 3)
        gap = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=3)
        gap[:, np.arange(n), np.arange(n)] = np.inf
        assert gap.min() >= m["min_separation"] - 1e-9


# --------------------------------------------------------------------------- apf-lf's footing


def test_apf_repulsion_acts_at_the_closest_approach_within_the_horizon() -> None:
    # UAV 2 is 27 m from follower 1 (beyond rho), coming at it at 10 m/s, to pass 10 m abeam
    pos = [[0, -22, 100], [0, 0, 100], [25, 10, 100]]
    vel = [[0, 0, 0], [0, 0, 0], [-10, 0, 0]]
    obs = realistic_obs(pos, vel, [-1, 0, 0], [(1, 2)])
    D, rho = apf_lf.desired_distance(P), apf_lf.repulsion_range(P)
    pull = np.array([0.0, -2 * P.k1 * (22.0 - D), 0.0])
    np.testing.assert_allclose(apf_lf.control(obs, P)[1], pull)  # horizon 0: no push yet
    dq = np.array([-25.0, -10.0, 0.0])  # q_1 - q_2
    dv = np.array([10.0, 0.0, 0.0])  # v_1 - v_2
    t_star = -(dq @ dv) / (dv @ dv)
    assert t_star == pytest.approx(2.5)
    ahead = dq + dv * t_star  # [0, -10, 0]
    push = 2 * P.k2 * (rho - np.linalg.norm(ahead)) * ahead / np.linalg.norm(ahead)
    got = apf_lf.control(obs, replace(P, horizon_s=3.0))[1]
    assert np.linalg.norm(pull + push) < P.v_max
    np.testing.assert_allclose(got, pull + push)
    # a horizon shorter than t*: the offset at the horizon's end, 5 m farther off
    short = dq + dv * 2.0
    push = 2 * P.k2 * (rho - np.linalg.norm(short)) * short / np.linalg.norm(short)
    np.testing.assert_allclose(apf_lf.control(obs, replace(P, horizon_s=2.0))[1], pull + push)


def test_apf_priority_keeps_the_repulsion_whole() -> None:
    # follower 1 is 60 m from its leader (the pull alone exceeds v_max), UAV 2 12 m beside it
    pos = [[0, 0, 100], [-60, 0, 100], [-60, 12, 100]]
    vel = [[10, 0, 0], [10, 0, 0], [10, 0, 0]]
    obs = realistic_obs(pos, vel, [-1, 0, 0], [(1, 2)])
    D, rho = apf_lf.desired_distance(P), apf_lf.repulsion_range(P)
    att = np.array([2 * P.k1 * (60.0 - D), 0.0, 0.0])
    rep = np.array([0.0, -2 * P.k2 * (rho - 12.0), 0.0])
    v_l = np.array([10.0, 0.0, 0.0])
    plain = apf_lf.control(obs, P)[1]  # the sum, saturated: the push is scaled with the pull
    total = v_l + att + rep
    np.testing.assert_allclose(plain, total / np.linalg.norm(total) * P.v_max)
    # priority: |alpha att + (v_L + rep)| = v_max, solved for alpha independently
    b = v_l + rep
    alpha = max(np.roots([att @ att, 2 * att @ b, b @ b - P.v_max**2]).real)
    assert 0.0 < alpha < 1.0
    got = apf_lf.control(obs, replace(P, priority=True))[1]
    np.testing.assert_allclose(got, alpha * att + b)
    assert np.linalg.norm(got) == pytest.approx(P.v_max)
    assert got[1] == pytest.approx(rep[1])  # the whole push
