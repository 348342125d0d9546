"""The agent's code path is the simulator's: same knowledge in, same command out.

An observer of the simulator's step kernel records, every control period, the deliveries each
UAV absorbs (message contents, arrival time, RSS), its own
position estimate and velocity, the command the controller returned and the threat sets.
Each follower's :class:`~simfc.field.core.AgentCore` is then fed exactly that UAV's share
(as an agent receives it over the radio and from its autopilot) and must give the same
command and the same threat set, period after period.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from simfc import sensing
from simfc.controllers.base import Observation
from simfc.field.core import AgentCore, Outgoing, Received, observation_row
from simfc.loop import StepView
from simfc.network.base import MsgKind
from simfc.scenario import Scenario, validate
from simfc.simulation import simulate
from simfc.world import build_world, initial_state

RAW: dict[str, Any] = {
    "scenario": {"name": "equivalence", "seed": 3, "duration_s": 40.0},
    "swarm": {
        "uav": [
            {"id": "L11", "layer": 1},
            {"id": "L12", "layer": 1, "follows": "L11"},
            # two siblings 3 m apart, inside r1: they range each other by RSS and repel
            {"id": "F11", "layer": 2, "follows": "L11", "position_m": [0.0, -12.0]},
            {"id": "F12", "layer": 2, "follows": "L11", "position_m": [3.0, -12.0]},
            {"id": "F21", "layer": 2, "follows": "L12"},
        ],
        "layer_altitude_m": [20.0, 15.0],
        "leader_spacing_m": 38.0,
    },
    "flocking": {"controller": "simfc", "r1_m": 5.0, "r2_m": 40.0, "v_max_mps": 6.0},
    "trajectory": {"kind": "circle", "length_m": 400.0, "speed_mps": 3.0},
    "wind": {"mean_mps": 2.0, "gust_sigma_mps": 0.6},
    "network": {"backend": "ideal"},
    "pingall": {"enabled": False},
}


def _record() -> tuple[Scenario, list[dict[str, Any]], list[Any]]:
    records: list[dict[str, Any]] = []
    commands: list[Any] = []

    def watch(view: StepView) -> None:
        if view.sensed is None:  # the start, before any step
            return
        got = view.sensed
        inbox = got.inbox
        rec: dict[str, Any] = {"t": (view.k - 1) * view.sim.T0}
        empty = np.zeros(0, dtype=np.int64)
        for name in ("dst", "t_arrive", "kind", "src", "pos", "vel", "omega"):
            rec[name] = getattr(inbox, name).copy() if inbox is not None else empty
        rec["rss"] = inbox.rss_dbm.copy() if inbox is not None else empty
        rec["hop"] = inbox.hop_src.copy() if inbox is not None else empty
        rec["stamp"] = inbox.t_sent.copy() if inbox is not None else empty
        rec["own_est"], rec["vel_own"] = got.own_est.copy(), got.observation.vel.copy()
        rec["threat"] = (got.threat_i.copy(), got.threat_j.copy())
        link = got.link_rss  # the leaders' link-layer beacons' RSS (sensing.rss.ap_beacons)
        assert link is not None and link.d > 0
        rec["link"] = (link.dst.copy(), link.hop_src.copy(), link.t_arrive.copy(), link.rss_dbm)
        records.append(rec)
        assert view.command is not None
        commands.append(view.command.copy())

    sc = validate(RAW)
    simulate(sc, observers=[watch])
    return sc, records, commands


def test_agent_core_gives_the_simulators_commands() -> None:
    sc, records, commands = _record()
    assert len(records) == len(commands) == 400
    agent_sc = sc
    world = build_world(agent_sc)
    state0 = initial_state(world)
    threats_seen = 0
    for i in np.flatnonzero(world.has_leader):
        core = AgentCore(agent_sc, int(i), world)
        # the formation is set up on the ground, as in the simulator: the leader's state is known
        core.kn = sensing.initial_leader_knowledge(core.kn, state0, world.leader)
        for k, (rec, cmd) in enumerate(zip(records, commands, strict=True)):
            mine = np.flatnonzero(rec["dst"] == i)
            inbox = [
                Received(
                    kind=MsgKind(int(rec["kind"][m])),
                    src=int(rec["hop"][m]),
                    pos=tuple(rec["pos"][m]),
                    vel=tuple(rec["vel"][m]),
                    omega=float(rec["omega"][m]),
                    t_sent=float(rec["stamp"][m]),
                    t_arrive=float(rec["t_arrive"][m]),
                    rss_dbm=float(rec["rss"][m]),
                )
                for m in mine
            ]
            t = rec["t"]
            core.absorb(t, rec["own_est"][i], inbox)
            ldst, lsrc, lt, lrss = rec["link"]
            mine = ldst == i
            assert np.all(lsrc[mine] == world.leader[i])
            core.link_rss(int(world.leader[i]), lrss[mine], lt[mine])
            obs = core.observe(t, rec["own_est"][i], rec["vel_own"][i])
            got = core.command(obs, t, rec["own_est"][i])
            np.testing.assert_allclose(
                got, cmd[i], rtol=0, atol=1e-12, err_msg=f"UAV {i}, step {k}"
            )
            ti, tj = rec["threat"]
            assert core.threat == [int(j) for j in tj[ti == i]], f"UAV {i}, step {k}"
            threats_seen += len(core.threat)
    # the scenario exercised the threat potential and the follow potential's outer branch
    assert threats_seen > 0
    assert any(np.any(np.abs(c[1:]) > 0) for c in commands)


def test_observation_row_keeps_one_uav() -> None:
    n = 3
    obs = Observation(
        pos=np.arange(9.0).reshape(3, 3),
        vel=np.zeros((n, 3)),
        has_leader=np.array([False, True, True]),
        leader_pos=np.ones((n, 3)),
        leader_vel=np.zeros((n, 3)),
        leader_omega=np.zeros(n),
        leader_age=np.array([0.0, 1.0, 2.0]),
        pair_i=np.array([1, 2, 1]),
        pair_offset=np.arange(9.0).reshape(3, 3),
        pair_vel=np.zeros((3, 3)),
        pair_threat=np.array([True, False, False]),
    )
    row = observation_row(obs, 1)
    assert row.n == 1 and row.leader_age.tolist() == [1.0]
    assert row.pair_i.tolist() == [0, 0] and row.pair_offset[:, 0].tolist() == [0.0, 6.0]
    assert row.pair_threat.tolist() == [True, False]


def test_intended_receivers_follow_the_simulator() -> None:
    sc = validate({**RAW, "flocking": {**RAW["flocking"], "controller": "simfc"}})
    f11 = AgentCore(sc, 2)  # F11: leader L11, sibling F12 on L11's AP, sibling L12 on the backbone
    assert f11.intended(MsgKind.STATUS, 0, 65535)
    assert not f11.intended(MsgKind.STATUS, 1, 65535)
    assert f11.intended(MsgKind.BEACON, 3, 65535) and not f11.intended(MsgKind.BEACON, 1, 65535)
    assert f11.intended(MsgKind.LOCATION, 3, 2) and not f11.intended(MsgKind.LOCATION, 3, 4)
    # the layer scheme: the beacon is heard on the layer's channel, by F12 and by F21 of
    # L12's cluster; the paper's scheme (one channel per cluster, siblings): F12 alone
    assert f11.recipients(Outgoing(MsgKind.BEACON)) == [3, 4]
    paper = validate(
        {
            **RAW,
            "flocking": {**RAW["flocking"], "controller": "simfc", "threat_scope": "siblings"},
            "network": {"channel": {"channel_plan": "per-cluster"}},
        }
    )
    assert AgentCore(paper, 2).recipients(Outgoing(MsgKind.BEACON)) == [3]
    assert AgentCore(sc, 0).recipients(Outgoing(MsgKind.STATUS, 1)) == [1]


def test_a_field_leader_answers_a_status_request_and_a_late_follower_asks() -> None:
    """The field core runs the same status requests as the simulator: a leader agent that
    received a STATUS_REQUEST broadcasts its status at its next period (not on its T22 timer);
    a follower agent whose leader's last status is older than T22 + status_request_s sends a
    STATUS_REQUEST to its leader (by unicast), none while its statuses are fresh."""
    sc = validate({**RAW, "flocking": {**RAW["flocking"], "controller": "simfc"}})
    lead = AgentCore(sc, 0)  # L11
    lead.start_protocol(0.0, 10.0)
    assert MsgKind.STATUS in [m.kind for m in lead.due(0.0, 10.0, False)]  # take-off
    assert MsgKind.STATUS not in [m.kind for m in lead.due(1.0, 10.0, False)]
    lead.absorb(1.1, np.zeros(3), [Received(MsgKind.STATUS_REQUEST, 2, t_sent=1.05, t_arrive=1.1)])
    assert MsgKind.STATUS in [m.kind for m in lead.due(1.2, 10.0, False)]
    f11 = AgentCore(sc, 2)  # F11, led by L11
    f11.start_protocol(0.0, 10.0)
    status = Received(MsgKind.STATUS, 0, (0.0, 0.0, 100.0), (10.0, 0.0, 0.0), 0.0, 0.0, 0.01)
    f11.absorb(0.1, np.array([20.0, 0.0, 90.0]), [status])
    asked = []
    for k in range(2, 120):
        t = k * 0.1
        f11.observe(t, np.array([20.0 + t * 10.0, 0.0, 90.0]), np.array([10.0, 0.0, 0.0]))
        out = f11.due(t, 10.0, False)
        asked += [(round(t, 1), m.dst) for m in out if m.kind == MsgKind.STATUS_REQUEST]
    late = sc.timing.T22_s + sc.protocol.status_request_s
    assert asked and asked[0][0] >= late and all(dst == 0 for _, dst in asked)
    assert [t for t, _ in asked][:2] == pytest.approx([asked[0][0], asked[0][0] + 2.0])


def test_a_field_leader_sends_its_status_when_it_drifts_off_its_last_one() -> None:
    """The field core runs the simulator's drift test on the agent's own position: a leader
    agent that starts climbing at 2 m/s at t = 1 s (Algorithm 2's speed and turn-rate test
    sees nothing) sends its status once it is more than ``status_drift_m`` (3 m) above where
    its last status puts it, then a copy a control period later; without the position
    (``pos=None``) it keeps to its T22 timer."""
    sc = validate({**RAW, "flocking": {**RAW["flocking"], "controller": "simfc"}})
    assert sc.protocol.status_drift_m == 3.0 and sc.protocol.status_repeats == 1
    T0 = sc.timing.T0_s

    def statuses(with_pos: bool) -> list[float]:
        lead = AgentCore(sc, 0)  # L11
        lead.start_protocol(0.0, 10.0)
        sent = []
        for k in range(round(4.0 / T0)):
            t = k * T0
            climb = 2.0 if t > 1.0 + 1e-9 else 0.0
            pos = np.array([10.0 * t, 0.0, 100.0 + 2.0 * max(t - 1.0, 0.0)])
            vel = np.array([10.0, 0.0, climb])
            out = lead.due(t, 10.0, False, pos if with_pos else None, vel if with_pos else None)
            if any(m.kind == MsgKind.STATUS for m in out):
                sent.append(round(t, 6))
        return sent

    # 3 m above the level prediction after 1.5 s of climb: the first period past 2.5 s
    first = round(1.0 + math.floor(1.5 / T0 + 1e-9) * T0 + T0, 6)
    assert statuses(True) == pytest.approx([0.0, first, first + T0])
    assert statuses(False) == [0.0]  # T22 = 5 s: nothing more before 4 s


@pytest.mark.parametrize(("noise_m", "at_once"), [(0.5, True), (10.0, False)])
def test_a_field_leader_sends_a_change_on_t21_at_once_where_its_fix_pays(
    noise_m: float, at_once: bool
) -> None:
    """The field core's leader runs the simulator's changes-at-once rule on its own receiver:
    it speeds up by 2 m/s at 1 s (a change on T22, sent at once, T21 from then) and again at
    1.5 s, on T21. With the default receiver's 0.5 m of noise that second change goes out at
    once; with 10 m it waits for the T21 tick, as Algorithm 2 prints it (no copies here)."""
    raw = {**RAW, "flocking": {**RAW["flocking"], "controller": "simfc"}}
    sensing_raw = dict(raw.get("sensing", {}))
    sensing_raw["gnss"] = {**sensing_raw.get("gnss", {}), "noise_sigma_m": noise_m}
    sc = validate({**raw, "sensing": sensing_raw, "protocol": {"status_repeats": 0}})
    T0, T21 = sc.timing.T0_s, sc.timing.T21_s
    lead = AgentCore(sc, 0)  # L11
    lead.start_protocol(0.0, 10.0)
    assert bool(lead.proto.at_once[0]) is at_once
    sent = []
    for k in range(round((1.5 + T21) / T0)):
        t = k * T0
        speed = 10.0 + 2.0 * (t >= 1.0 - 1e-9) + 2.0 * (t >= 1.5 - 1e-9)
        if any(m.kind == MsgKind.STATUS for m in lead.due(t, speed, False)):
            sent.append(round(t, 6))
    assert sent[:2] == [0.0, 1.0]
    assert sent[2] == pytest.approx(1.5 if at_once else 1.0 + T21)
