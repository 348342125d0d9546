"""Re-election: the kernel's rules on hand-built cases, and the flock surviving a lost UAV.

The kernel cases check each rule of ``docs/model.md`` ("The election protocol"): the best rank
among those heard, the split brain resolved by the better rank, the lost leader rejoining, a
loop of leaders undone. The runs check the claims: the cluster of a crashed leader follows a
live UAV again, within r2; a crashed root's place is taken by a backbone UAV that flies the
mission on; a silent leader that comes back follows its successor; the same seed gives the
same failure and the same metrics; without faults the election changes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from simfc import election, loop
from simfc import scenario as sc
from simfc.sensing import Knowledge
from simfc.simulation import simulate

Make = Callable[..., sc.Scenario]

# a 7-UAV tree: 0 root; 1, 2 backbone; 3, 4 follow 1; 5, 6 follow 2
PARENT = np.array([-1, 0, 0, 1, 1, 2, 2], dtype=np.int64)
BACKBONE = np.array([True, True, True, False, False, False, False])


def _members() -> election.Membership:
    return election.Membership.start(
        PARENT, BACKBONE, np.zeros(7, dtype=np.int64), np.array([0], dtype=np.int64)
    )


def _knowledge(heard: list[tuple[int, int, float]], leader_stamp: float = 0.0) -> Knowledge:
    """Knowledge in which ``i`` heard ``j``'s beacon at ``t`` for each ``(i, j, t)``."""
    kn = Knowledge.empty(7)
    keys = np.array([i * 7 + j for i, j, _ in heard], dtype=np.int64)
    order = np.argsort(keys)
    kn, rows = kn.with_keys(keys[order], np.zeros(len(keys), dtype=np.int64))
    stamp = kn.nb_stamp.copy()
    stamp[rows] = np.array([t for *_, t in heard])[order]
    pos = kn.nb_pos.copy()
    pos[rows] = np.arange(len(keys))[order][:, None] * np.array([1.0, 0.0, 0.0])
    return replace(kn, nb_stamp=stamp, nb_pos=pos, leader_stamp=np.full(7, leader_stamp))


ACTIVE = np.ones(7, dtype=bool)


def test_a_silent_leader_is_declared_lost_after_the_timeout_only() -> None:
    m = _members()
    kn = _knowledge([], leader_stamp=10.0)
    assert not election.lost(m, kn, 24.9, 15.0, ACTIVE).any()
    got = election.lost(m, kn, 25.1, 15.0, ACTIVE)
    assert got.tolist() == [False] + [True] * 6  # every follower, not the root
    off = ACTIVE.copy()
    off[3] = False  # a UAV whose radio is off does not elect
    assert not election.lost(m, kn, 25.1, 15.0, off)[3]


def test_the_best_ranked_candidate_heard_wins() -> None:
    m = _members()
    # 4 heard 3 recently; 6 heard 5 long ago (stale); 3 heard nobody
    kn = _knowledge([(4, 3, 19.0), (6, 5, 5.0), (4, 0, 19.5)], leader_stamp=0.0)
    pick = election.choose(m, kn, 20.0, np.array([3, 4, 6]), 3.0)
    assert pick.tolist() == [3, 3, 6]  # 0 is no candidate (it does not follow 1)


def test_detection_takes_over_and_the_others_follow() -> None:
    m = _members()
    kn = _knowledge([(4, 3, 19.0)], leader_stamp=0.0)
    active = np.array([True, True, True, True, True, False, False])  # 2's cluster is fine
    kn = replace(kn, leader_stamp=np.array([0, 20, 20, 0, 0, 20, 20], dtype=float))
    succ, moved = election.step(m, kn, 20.0, 15.0, 3.0, active, 3)
    assert succ.tolist() == [3]
    assert m.parent[3] == 0 and m.took_over[3] == 1  # attached to the lost leader's leader
    assert m.parent[4] == 3
    assert sorted(moved.tolist()) == [3, 4]
    assert m.announce_left[3] == 3
    assert election.due_announcements(m, 20.0, 1.0, ACTIVE).tolist() == [3]
    assert election.due_announcements(m, 20.5, 1.0, ACTIVE).tolist() == []
    assert election.due_announcements(m, 21.0, 1.0, ACTIVE).tolist() == [3]


def test_split_brain_the_better_rank_wins_and_the_loser_follows() -> None:
    m = _members()
    kn = replace(_knowledge([]), leader_stamp=np.array([20, 20, 20, 0, 0, 20, 20], dtype=float))
    succ, _ = election.step(m, kn, 20.0, 15.0, 3.0, ACTIVE, 3)
    assert sorted(succ.tolist()) == [3, 4]  # neither heard the other: both took over
    # 3's ELECT reaches 4, 4's reaches 3
    who, _ = election.heard_elect(m, 20.1, np.array([4, 3]), np.array([3, 4]), np.array([1, 1]))
    assert who.tolist() == [4]
    assert m.parent[4] == 3 and m.took_over[4] == -1 and m.parent[3] == 0


def test_the_root_is_replaced_by_the_best_backbone_uav_and_its_cluster_waits() -> None:
    parent = np.array([-1, 0, 0, 0, 3], dtype=np.int64)  # 3: a follower of the root's cluster
    bb = np.array([True, True, True, False, False])
    m = election.Membership.start(parent, bb, np.zeros(5, dtype=np.int64), np.array([0]))
    kn = Knowledge.empty(5)
    kn = replace(kn, leader_stamp=np.array([0.0, 0.0, 0.0, 0.0, 20.0]))
    kn2, _ = kn.with_keys(np.array([1 * 5 + 2, 2 * 5 + 1]), np.zeros(2, dtype=np.int64))
    kn2 = replace(kn2, nb_stamp=np.array([19.0, 19.0]))
    active = np.array([False, True, True, True, True])
    # 3 detects first, alone: no backbone UAV has become root yet, so it waits
    succ, _ = election.step(m, kn2, 20.0, 15.0, 3.0, np.array([False, False, False, True, True]), 3)
    assert succ.tolist() == [] and m.parent[3] == 0
    succ, _ = election.step(m, kn2, 20.1, 15.0, 3.0, active, 3)
    assert m.root[0] == 1 and m.parent[1] == -1  # the best-ranked backbone UAV
    assert m.parent[2] == 1
    assert m.parent[3] == 1 and m.took_over[3] == 0  # attached to the new root


def test_the_lost_leader_rejoins_its_successor_without_a_fight() -> None:
    m = _members()
    m.parent[3], m.took_over[3] = 0, 1
    m.parent[4] = 3
    who, hurry = election.heard_elect(m, 30.0, np.array([1, 0]), np.array([3, 3]), np.array([1, 1]))
    assert m.parent[1] == 3  # the old leader now follows its successor
    assert hurry.tolist() == [0]  # the successor's new leader sends its status at once
    assert 1 in who.tolist()


def test_a_change_that_closes_a_loop_is_undone() -> None:
    m = _members()
    # 1 took over from 3 (which never led it) and would follow 3's successor 4 -> 1 -> ... loop
    m.parent[3] = 4
    m.parent[4] = 1
    before = PARENT.copy()
    before[3], before[4] = 1, 1
    m.parent[1] = 3  # 1 -> 3 -> 4 -> 1
    election._acyclic(m, before, np.array([1, 3]))
    nxt = np.where(m.parent >= 0, m.parent, np.arange(7))
    for _ in range(8):
        nxt = nxt[nxt]
    assert (m.parent[nxt] < 0).all()  # every chain reaches the root again


def test_cluster_pairs_name_the_cluster_taken_over() -> None:
    m = _members()
    m.parent[3], m.took_over[3] = 0, 1  # 3 replaced 1; 4 still follows 1
    m.parent[6] = 3  # (a UAV that already follows 3)
    s, j = election.cluster_pairs(m, np.array([3]))
    assert set(zip(s.tolist(), j.tolist(), strict=True)) == {(3, 3), (3, 4), (3, 6)}


def test_reseed_takes_the_new_leaders_beacon_or_nothing() -> None:
    kn = _knowledge([(4, 3, 19.0)])
    out = election.reseed_leader(kn, np.array([4, 5]), np.array([3, 0]), 20.0)
    assert out.leader_stamp[4] == 19.0 and out.leader_stamp[5] == -math.inf
    at, _ = kn.rows_of(np.array([4 * 7 + 3]))
    assert np.array_equal(out.leader_pos[4], kn.nb_pos[at[0]])


# --------------------------------------------------------------------------- runs

LINE = ("scenario.duration_s=70",)


def _run(*extra: str) -> dict[str, Any]:
    return simulate(sc.load("line", [*LINE, *extra])).metrics


@pytest.fixture(scope="module")
def crash_l12() -> tuple[dict[str, Any], Any]:
    s = sc.load("line", [*LINE, 'faults.uav=[{id = "L12", at_s = 12.0}]'])
    res = simulate(s)
    return res.metrics, {**res.trajectory, "age": res.leader_age}


def test_a_crashed_leaders_cluster_reforms_under_a_live_leader(
    crash_l12: tuple[dict[str, Any], Any],
) -> None:
    m, traj = crash_l12
    f = m["faults"]
    (ev,) = f["events"]
    timeout = 15.0
    # the timeout runs from the last status, at most a T22 before the crash
    assert timeout - 5.0 - 0.2 <= ev["detect_s"] <= timeout + 0.2
    assert ev["reform_s"] is not None and ev["reform_s"] >= ev["detect_s"]
    assert ev["collisions"] == 0 and f["collisions"] == 0
    assert f["crashed"] == ["L12"]
    lead = f["leaders"]
    for uav in ("F21", "F22"):  # L12's followers
        assert lead[uav] not in (None, "L12")
    assert "L12" not in lead.values()
    # the crashed UAV lies on the ground from the crash on
    ids = np.asarray(traj["id"])
    t = np.asarray(traj["t"])
    z = np.asarray(traj["z"])
    after = (ids == "L12") & (t >= 13.0)
    assert np.all(z[after] == 0.0)
    # the successors hear their new leaders' statuses (every backend delivers them): the
    # leader knowledge of F21 and F22 is fresh again at the end
    age = traj["age"]
    a_ids, a_t, a_v = (np.asarray(age[k]) for k in ("id", "t", "leader_age"))
    for uav in ("F21", "F22"):
        late = (a_ids == uav) & (a_t >= 60.0)
        assert late.any() and np.all(a_v[late] <= 5.0 + 0.5), (uav, a_v[late].max())
    # ELECTs are control messages, in ACM
    msgs = m["messages"]
    assert msgs["elect"]["messages"] == ev["messages"] > 0
    kinds = ("status", "location", "beacon", "elect", "status_request")
    assert m["control_messages"] == sum(msgs[k]["messages"] for k in kinds if k in msgs)
    # the orphans asked the crashed leader for its status until they re-elected
    assert msgs["status_request"]["messages"] > 0


def test_the_root_is_replaced_and_the_new_root_flies_the_mission_on() -> None:
    s = sc.load("line", [*LINE, "faults.uav=[{root = true, at_s = 12.0}]"])
    sim, carry = loop.init([s])
    ids = sim.worlds[0].hierarchy.ids
    while carry.k < sim.steps:
        carry = loop.step(sim, carry)
        if carry.state.t >= 40.0 and carry.k % 10 == 0:
            root = int(carry.comms.roots[0])
            if ids[root] != "L11":
                v = carry.state.vel[root, :2]
                assert np.hypot(*(v - sim.path_vel[carry.k - 1, 0])) < 1.5  # the path's velocity
    m = loop.finish(sim, carry)[0].metrics
    f = m["faults"]
    lead = f["leaders"]
    assert lead["L12"] is None  # the best-ranked backbone UAV is the root
    assert lead["L13"] == "L12"
    assert "L11" not in lead.values()
    assert f["events"][0]["reform_s"] is not None
    assert f["collisions"] == 0


def test_a_silent_leader_that_comes_back_follows_its_successor() -> None:
    m = _run('faults.uav=[{id = "L13", kind = "silent", at_s = 12.0, until_s = 45.0}]')
    f = m["faults"]
    lead = f["leaders"]
    succ = lead["L13"]
    assert succ in ("F31", "F32")  # rejoined its own cluster's successor
    assert lead[succ] == "L11"  # which follows L13's old leader
    assert f["events"][0]["until_s"] == 45.0
    assert f["collisions"] == 0


def test_the_same_seed_gives_the_same_failure_and_metrics() -> None:
    extra = ("faults.uav=[{random_leader_layer = 1, at_range_s = [5.0, 20.0]}]",)
    a, b = _run(*extra), _run(*extra)
    assert a == b
    c = _run("scenario.seed=2", *extra)
    assert c["faults"]["events"][0]["t_s"] != a["faults"]["events"][0]["t_s"]


def test_without_the_election_the_orphans_hold(crash_l12: tuple[dict[str, Any], Any]) -> None:
    m = _run('faults.uav=[{id = "L12", at_s = 12.0}]', "election.enabled=false")
    ev = m["faults"]["events"][0]
    assert ev["reform_s"] is None and ev["detect_s"] is None
    assert m["faults"]["reelections"] == 0
    assert ev["orphan_uav_s"] > crash_l12[0]["faults"]["events"][0]["orphan_uav_s"]


def test_without_faults_the_election_changes_nothing(make_scenario: Make) -> None:
    on = simulate(make_scenario("scenario.duration_s=30")).metrics
    off = simulate(make_scenario("scenario.duration_s=30", "election.enabled=false")).metrics
    assert on == off
    assert "faults" not in on


def test_runs_with_faults_give_the_same_numbers_batched_or_alone() -> None:
    from simfc.simulation import batch_groups, simulate_many

    cases = [
        (1, "faults.link=[{loss = 0.3, burst_s = 1.0}]"),
        (2, "faults.link=[{loss = 0.3, burst_s = 1.0}]"),
        (3, "faults.uav=[{random_leader_layer = 1, at_range_s = [5.0, 20.0]}]"),
        (4, "faults.gnss=[{from_s = 10.0, until_s = 20.0}]"),
        (5, "faults.uav=[{root = true, at_s = 10.0}]"),
    ]
    scs = [sc.load("line", ["scenario.duration_s=45", f"scenario.seed={k}", ov]) for k, ov in cases]
    assert batch_groups(scs) == [[0, 1, 2, 3, 4]]  # one vectorised batch
    batched = simulate_many(scs)
    for s, b in zip(scs, batched, strict=True):
        assert simulate(s).metrics == b.metrics
