"""The knowledge core: what each UAV knows, for the simulator (all rows) and a field agent (one).

Each control period, in this order:

1. :func:`take_in`: the deliveries of the previous period (an :class:`Inbox`) update the
   knowledge: every frame's RSS into the EWMA of its (receiver, last-hop sender) link (eq.
   (13)), a status from one's leader places the leader (GNSS direction, fused distance), any
   other state is a neighbour report;
2. :func:`observe`: once a second the neighbours not heard from for twice the neighbour timeout
   are forgotten, and the knowledge becomes the controller's
   :class:`~simfc.controllers.base.Observation` (:func:`~simfc.sensing.realistic_observation`),
   restricted to the pairs the controller may treat as neighbours (:meth:`Rules.neighbor_ok`);
   with ideal sensing, :func:`ideal_observe` gives the truth instead.

Knowledge is kept with ``n`` = UAVs of the batch (pair keys ``i * n + j``); a field agent fills
only its own row. The functions hold no state: the caller keeps the
:class:`~simfc.sensing.Knowledge` and passes it in. (One memo: :func:`table_pairs` keeps, on
the :class:`Rules`, what it derived from a table's keys until the key array is another
object; it gives what computing afresh would.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc import protocol, sensing, separation
from simfc.controllers import ControllerSpec
from simfc.controllers.base import FlockingParams, Observation
from simfc.neighbors import directed
from simfc.network.base import MsgKind
from simfc.network.topology import RadioTopology
from simfc.scenario import Scenario
from simfc.sensing import Knowledge
from simfc.swarm import Hierarchy, SwarmState
from simfc.vec import take_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

STATE_KINDS = (int(MsgKind.STATUS), int(MsgKind.LOCATION), int(MsgKind.BEACON))


@dataclass(frozen=True)
class Rules:
    """What stays fixed in taking in and using knowledge.

    Attributes:
        scenario: the sections shared by the batch (sensing, flocking, timing); for a
            controller that ranges by GNSS (``ControllerSpec.ranging``), its sensing section
            has ``rss_fusion_m = 0`` (RSS never replaces the GNSS distance).
        hierarchy: the (combined) hierarchy, global indices. topology: its radio links.
        leader, has_leader: ``(n,)`` each UAV's leader and whether it has one.
        neighbors: the controller's neighbour scope (``"siblings"`` or ``"all"``).
        radius: the controller's neighbour radius (m).
        neighbor_timeout_s: ``(n,)`` a neighbour report older than this is not used (s).
        params: the controller parameters (threat radius and horizon of the separation
            scheme, :mod:`simfc.separation`).
    """

    scenario: Scenario
    hierarchy: Hierarchy
    topology: RadioTopology
    leader: IntArray
    has_leader: BoolArray
    neighbors: str
    radius: float
    neighbor_timeout_s: FloatArray
    params: FlockingParams
    # what :func:`table_pairs` derived from one table's keys (not copied by ``replace``)
    _pairs: list[Any] = field(default_factory=list, init=False, repr=False, compare=False)

    @classmethod
    def build(
        cls,
        scenario: Scenario,
        hierarchy: Hierarchy,
        topology: RadioTopology,
        spec: ControllerSpec,
        neighbor_timeout_s: FloatArray,
    ) -> Rules:
        params = FlockingParams.from_section(scenario.flocking, scenario.sensing)
        if spec.ranging == "gnss":
            # no RSS range replaces the GNSS one (a fusion distance of 0 m: never)
            sensing = scenario.sensing.model_copy(update={"rss_fusion_m": 0.0})
            scenario = scenario.model_copy(update={"sensing": sensing})
        return cls(
            scenario=scenario,
            hierarchy=hierarchy,
            topology=topology,
            leader=hierarchy.leader_of(),
            has_leader=hierarchy.parent >= 0,
            neighbors=spec.neighbors,
            radius=spec.neighbor_radius(params),
            neighbor_timeout_s=neighbor_timeout_s,
            params=params,
        )

    @property
    def layer_scheme(self) -> bool:
        """The layer separation scheme (:mod:`simfc.separation`) is on."""
        return self.scenario.flocking.threat_scope == "layer"

    def neighbor_ok(self, i: IntArray, j: IntArray) -> BoolArray:
        """Pairs the controller may treat as neighbours (:func:`separation.neighbor_ok`)."""
        return separation.neighbor_ok(
            self.hierarchy, self.neighbors, self.scenario.flocking.threat_scope, i, j
        )


def beacon_idle_s(rules: Rules) -> FloatArray:
    """``(n,)`` each follower's presence-beacon period while nobody needs its beacon
    (:func:`simfc.protocol.beacon_idle_s`), from the neighbour radius, threat radius and
    horizon the controller acts on; 0 without ``protocol.beacon_on_demand``."""
    sc = rules.scenario
    if not sc.protocol.beacon_on_demand:
        return np.zeros(rules.hierarchy.n)
    closing = separation.closing_factor(
        rules.hierarchy, rules.topology.uplink_channel, rules.neighbors, sc.flocking.threat_scope
    )
    return protocol.beacon_idle_s(
        sc.protocol.beacon_s,
        sc.protocol.speed_threshold_mps,
        rules.radius,
        rules.params.threat,
        rules.params.horizon_s,
        closing,
    )


def neighbor_timeout_s(scenario: Scenario, T1_s: float | FloatArray) -> float | FloatArray:
    """The age past which a neighbour report is not used: three location/beacon periods."""
    return 3.0 * np.maximum(T1_s, scenario.protocol.beacon_s)


@dataclass(frozen=True)
class Inbox:
    """Deliveries as the knowledge core takes them in, one row per reception.

    Attributes:
        dst: receiver. src: the message's sender. hop_src: the UAV whose frame reached ``dst``
            on the last hop (the sender for one-hop messages).
        kind: :class:`~simfc.network.base.MsgKind` values. t_arrive: arrival time (s).
        t_sent: the sender's time stamp (s). rss_dbm: RSS of the last-hop frame (NaN: none).
        pos, vel: ``(k, 3)`` the sender's reported state; omega: its turn rate.
    """

    dst: IntArray
    src: IntArray
    hop_src: IntArray
    kind: IntArray
    t_arrive: FloatArray
    t_sent: FloatArray
    rss_dbm: FloatArray
    pos: FloatArray
    vel: FloatArray
    omega: FloatArray

    def __len__(self) -> int:
        return len(self.dst)

    def take(self, rows: IntArray | BoolArray) -> Inbox:
        idx: IntArray = np.flatnonzero(rows) if rows.dtype == np.bool_ else rows.astype(np.intp)
        return Inbox(
            dst=self.dst.take(idx),
            src=self.src.take(idx),
            hop_src=self.hop_src.take(idx),
            kind=self.kind.take(idx),
            t_arrive=self.t_arrive.take(idx),
            t_sent=self.t_sent.take(idx),
            rss_dbm=self.rss_dbm.take(idx),
            pos=take_rows(self.pos, idx),
            vel=take_rows(self.vel, idx),
            omega=self.omega.take(idx),
        )


def start(rules: Rules, state: SwarmState) -> Knowledge:
    """Knowledge at take-off: the formation is set up on the ground, so every UAV knows its
    leader's true state, and no neighbour yet."""
    return sensing.initial_leader_knowledge(Knowledge.empty(rules.hierarchy.n), state, rules.leader)


def take_in(
    rules: Rules, kn: Knowledge, inbox: Inbox, own_est: FloatArray, t: float
) -> tuple[Knowledge, bool]:
    """The period's deliveries into knowledge; also whether any receiver heard its leader.

    Args:
        own_est: ``(n, 3)`` every UAV's own position estimate. t: the control time.
    """
    if len(inbox) == 0:
        return kn, False
    topo, section = rules.topology, rules.scenario.sensing
    has_rss = np.isfinite(inbox.rss_dbm)
    framed = inbox if bool(np.all(has_rss)) else inbox.take(has_rss)
    if len(framed):
        kn = sensing.update_rss(
            kn,
            framed.dst,
            framed.hop_src,
            framed.rss_dbm,
            framed.t_arrive,
            topo.link_band(framed.hop_src, framed.dst),
            section.rss.ewma_weight,
        )
    is_state = np.isin(inbox.kind, STATE_KINDS)
    if not np.any(is_state):
        return kn, False
    got = inbox.take(is_state)
    dst, src = got.dst, got.src
    band = topo.link_band(src, dst)
    r2 = rules.scenario.flocking.r2_m
    f = (rules.leader[dst] == src) & rules.has_leader[dst]
    if np.any(f):
        kn = sensing.update_leader(
            kn,
            section,
            r2,
            dst[f],
            src[f],
            own_est[dst[f]],
            got.pos[f],
            got.vel[f],
            got.omega[f],
            got.t_sent[f],
            band[f],
            t,
        )
    # the layer scheme also keeps clear of one's leader: its statuses are neighbour reports too
    nb = ~f | rules.layer_scheme
    if bool(np.all(nb)):
        kn = sensing.update_neighbors(kn, dst, src, got.pos, got.vel, got.t_sent, band)
    elif np.any(nb):
        kn = sensing.update_neighbors(
            kn, dst[nb], src[nb], got.pos[nb], got.vel[nb], got.t_sent[nb], band[nb]
        )
    return kn, bool(np.any(f))


def table_pairs(rules: Rules, kn: Knowledge) -> tuple[IntArray, IntArray, BoolArray, FloatArray]:
    """The pair ``(i, j)`` of every row of the neighbour table, whether the controller may
    treat it as a neighbour (:meth:`Rules.neighbor_ok`) and its neighbour timeout. They
    change only with the table's keys (a new pair heard, stale ones forgotten; a table's
    ``key`` array is never written in place) or the rules (a change of leader): kept from
    one period to the next until either is another object."""
    got = rules._pairs
    if got and got[0] is kn.key:
        return got[1], got[2], got[3], got[4]
    ki, kj = kn.key // kn.n, kn.key % kn.n
    ok, timeout = rules.neighbor_ok(ki, kj), rules.neighbor_timeout_s[ki]
    got[:] = [kn.key, ki, kj, ok, timeout]
    return ki, kj, ok, timeout


def forget(rules: Rules, kn: Knowledge, t: float) -> Knowledge:
    """Once a second: drop neighbours not heard from for twice the neighbour timeout."""
    if len(kn.key) and t % 1.0 < rules.scenario.timing.T0_s:
        return kn.forget(t, 2.0 * table_pairs(rules, kn)[3])
    return kn


def observe(
    rules: Rules, kn: Knowledge, t: float, own_est: FloatArray, own_vel: FloatArray
) -> tuple[Knowledge, Observation, IntArray]:
    """Forget stale neighbours, then the controller's input from knowledge alone.

    Returns:
        The knowledge after forgetting, the Observation and the neighbour ``j`` of each of its
        pairs (``obs.pair_i`` is ``i``).
    """
    kn = forget(rules, kn, t)
    fl = rules.scenario.flocking
    ki, kj, ok, timeout = table_pairs(rules, kn)
    obs, j, rows = sensing.realistic_observation(
        kn,
        rules.scenario.sensing,
        rules.params.threat,
        fl.r2_m,
        t,
        own_est,
        own_vel,
        rules.has_leader,
        ok,
        timeout,
        rules.radius,
        range_threat=rules.layer_scheme,
        horizon_s=rules.params.horizon_s,
        leader=rules.leader,
        key_ij=(ki, kj),
    )
    if rules.layer_scheme:
        kn, obs = sensing.hold_threats(kn, obs, j, t, fl.threat_hold_s, rows)
    return kn, obs, j


LEADER_UNHEARD_S = 0.5  # no frame of one's leader for this long: five AP beacons missed


def leader_unheard(rules: Rules, kn: Knowledge, t: float) -> BoolArray:
    """``(n,)`` followers that have heard no frame of their leader (no RSS sample of it: its
    link-layer beacons, every 102.4 ms, or any message) for ``LEADER_UNHEARD_S``: their radio
    hears nothing (a fade, a burst of loss, a leader gone quiet). They cannot know who comes
    by, so they beacon as if manoeuvring (:func:`simfc.separation.manoeuvring`): the UAVs near
    them then know them, whatever they hear themselves. Only meaningful with the leaders'
    link-layer beacons sampled (``sensing.rss.ap_beacons``)."""
    out = np.zeros(kn.n, dtype=bool)
    f = np.flatnonzero(rules.has_leader)
    if not len(f):
        return out
    if not len(kn.key):
        out[f] = True
        return out
    rows, found = kn.rows_of(f * kn.n + rules.leader[f])
    stamp = kn.rss_stamp[np.minimum(rows, len(kn.key) - 1)]
    heard = found & (t - stamp <= LEADER_UNHEARD_S + 1e-9)  # (a NaN stamp: never heard)
    out[f] = ~heard
    return out


def status_age(rules: Rules, kn: Knowledge, t: float) -> FloatArray:
    """``(n,)`` the age of each follower's leader's last status (inf: none yet; NaN for the
    UAVs without a leader): what a follower asks its leader about when it grows late
    (:func:`simfc.protocol.request_step`)."""
    return np.where(rules.has_leader, t - kn.leader_stamp, np.nan)


def ideal_observe(
    rules: Rules,
    state: SwarmState,
    pair_i: IntArray,
    pair_j: IntArray,
    pair_offset: FloatArray,
    pair_d: FloatArray,
) -> tuple[Observation, IntArray]:
    """Ideal sensing: the true state, for the true pairs ``(i < j)`` within the radius."""
    keep = rules.neighbor_ok(pair_i, pair_j) & (pair_d < rules.radius)
    i, j, off = directed(pair_i, pair_j, pair_offset, keep)
    obs = sensing.ideal_observation(
        state,
        rules.leader,
        rules.has_leader,
        i,
        j,
        off,
        rules.params.threat,
        rules.params.horizon_s,
    )
    return obs, j


def threat_pairs(obs: Observation, j: IntArray) -> tuple[IntArray, IntArray]:
    """Each UAV's threat set as pairs ``(i, j)``: where its location messages go."""
    rows = np.flatnonzero(obs.pair_threat)
    return obs.pair_i.take(rows), j.take(rows)
