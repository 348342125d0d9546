"""Faults at run time: UAV failures, link loss, GNSS outages and jumps, RSS bias.

:func:`check` refuses what the schema (:mod:`simfc.fault_schema`) cannot check alone: unknown
UAV ids, a layer with no leader, times past the end of the run. :class:`FaultPlan` resolves a
batch's faults to global arrays once, drawing what the scenario leaves to chance (a random
leader of a layer, a random time) from each run's ``faults`` stream; :class:`FaultState` is
what changes: who is down now, the Gilbert-Elliott chains of the link-loss entries and the
generators of the loss draws.

Every backend honours the loss model because it is applied where deliveries come out of the
network (:meth:`FaultState.deliveries`), before the knowledge core and the counters: a UAV
whose radio is off neither sends (:meth:`FaultState.transmissions`) nor receives, a routed
message whose tree route crosses a UAV whose radio is off is lost, and each reception is lost
with the entry's probability (i.i.d., or in the bursts of the chain). Nothing here draws from
another subsystem's stream, so a run without faults is the run it always was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc.batch import BatchLayout
from simfc.errors import InputError
from simfc.fault_schema import FaultsSection, GnssFault, LinkFault
from simfc.network.base import Deliveries, Transmissions
from simfc.network.topology import RadioTopology
from simfc.rng import stream
from simfc.scenario import ChannelSection, Scenario
from simfc.swarm import Hierarchy

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def _ids(h: Hierarchy, where: str, ids: list[str] | None) -> BoolArray:
    """The mask of the UAVs named in ``ids`` (all when None)."""
    if ids is None:
        return np.ones(h.n, dtype=bool)
    out = np.zeros(h.n, dtype=bool)
    for k, uid in enumerate(ids):
        if uid not in h.ids:
            raise InputError(f"{where}.{k}", f"no UAV called {uid!r} in this swarm")
        out[h.ids.index(uid)] = True
    return out


def leaders_of_layer(h: Hierarchy, layer: int) -> IntArray:
    """The UAVs of ``layer`` that have followers, in index order."""
    leads = np.zeros(h.n, dtype=bool)
    leads[h.parent[h.parent >= 0]] = True
    return np.flatnonzero(leads & (h.layer == layer)).astype(np.int64)


def check(
    section: FaultsSection,
    h: Hierarchy,
    duration_s: float,
    backend: str = "channel",
    channels: ChannelSection | None = None,
) -> None:
    """Refuse faults that name no UAV of the swarm (or a radio channel it does not use, with
    ``channels``) or fall outside the run, a UAV that crashes twice, or ns-3's error models
    asked of another backend (one line)."""
    used = None
    if channels is not None and any(lf.channels for lf in section.link):
        topo = RadioTopology.build(h, channels)
        used = {topo.backbone_channel, *topo.ap_channel[topo.ap_channel >= 0].tolist()}
    for k, lf in enumerate(section.link):
        if lf.model == "ns3" and backend != "ns3":
            raise InputError(
                f"faults.link.{k}.model",
                f'"ns3" (ns-3\'s own error model) needs network.backend = "ns3", not {backend!r}',
            )
        unused = sorted(set(lf.channels or ()) - used) if used is not None else []
        if unused:
            raise InputError(
                f"faults.link.{k}.channels",
                f"the swarm uses no channel {', '.join(map(str, unused))} (its channels: "
                f"{', '.join(map(str, sorted(used or ())))})",
            )
    crashes: dict[str, int] = {}  # the entry that crashes each named UAV
    for k, f in enumerate(section.uav):
        where = f"faults.uav.{k}"
        if f.id is not None and f.id not in h.ids:
            raise InputError(f"{where}.id", f"no UAV called {f.id!r} in this swarm")
        who = f.id if f.id is not None else (h.ids[h.root] if f.root else None)
        if f.kind == "crash" and who is not None:
            if who in crashes:
                raise InputError(
                    where,
                    f"{who} already crashes in faults.uav.{crashes[who]} (a UAV crashes once)",
                )
            crashes[who] = k
        if f.random_leader_layer is not None and not len(
            leaders_of_layer(h, f.random_leader_layer)
        ):
            raise InputError(
                f"{where}.random_leader_layer", f"layer {f.random_leader_layer} has no leader"
            )
        last = f.at_s if f.at_s is not None else f.at_range_s[1]  # type: ignore[index]
        key = "at_s" if f.at_s is not None else "at_range_s"
        if last >= duration_s:
            raise InputError(f"{where}.{key}", f"{last} is not within the run (0-{duration_s:g} s)")
    for name in ("link", "gnss", "rss"):
        for k, w in enumerate(getattr(section, name)):
            if w.from_s >= duration_s:
                raise InputError(
                    f"faults.{name}.{k}.from_s",
                    f"{w.from_s} is not within the run (0-{duration_s:g} s)",
                )
            _ids(h, f"faults.{name}.{k}.uavs", getattr(w, "uavs", None))


@dataclass(frozen=True)
class UavEvents:
    """The batch's UAV failures, one row each (global indices).

    Attributes:
        uav: the failing UAV. run: its run. entry: its ``faults.uav`` index in the run.
        crash: crash (else radio silence). t_s: when. until_s: when the radio comes back (inf).
    """

    uav: IntArray
    run: IntArray
    entry: IntArray
    crash: BoolArray
    t_s: FloatArray
    until_s: FloatArray

    def __len__(self) -> int:
        return len(self.uav)


@dataclass(frozen=True)
class Window:
    """A resolved link, GNSS or RSS entry: global UAV mask, time window, parameters."""

    uavs: BoolArray
    from_s: float
    until_s: float
    run: int
    offset: int  # the run's first UAV: a run's draws are those it makes alone
    size: int  # the run's UAVs
    link: LinkFault | None = None
    native: bool = False  # a link entry whose loss ns-3's own error model draws (not here)
    gnss: GnssFault | None = None
    bias_db: float = 0.0
    drift: FloatArray | None = None  # (n, 2) velocity error of a GNSS outage (m/s)

    def on(self, t: float) -> bool:
        return self.from_s <= t + 1e-9 < self.until_s


@dataclass(frozen=True)
class FaultPlan:
    """Everything the batch's faults resolve to, fixed for the run."""

    events: UavEvents
    links: tuple[Window, ...]
    gnss: tuple[Window, ...]
    rss: tuple[Window, ...]

    @property
    def empty(self) -> bool:
        return not (len(self.events) or self.links or self.gnss or self.rss)

    @classmethod
    def build(
        cls, scenarios: list[Scenario], hs: list[Hierarchy], layout: BatchLayout
    ) -> FaultPlan:
        rows: list[tuple[int, int, int, bool, float, float]] = []
        links: list[Window] = []
        gnss: list[Window] = []
        rss: list[Window] = []
        n = layout.n
        for r, (sc, h) in enumerate(zip(scenarios, hs, strict=True)):
            fs, off = sc.faults, int(layout.offsets[r])
            if not fs.any:
                continue
            rng = stream(sc.scenario.seed, "faults")
            for k, f in enumerate(fs.uav):
                if f.id is not None:
                    u = h.ids.index(f.id)
                elif f.root:
                    u = h.root
                else:
                    cand = leaders_of_layer(h, int(f.random_leader_layer or 1))
                    if f.random_leader_layer == 1:
                        cand = cand[cand != h.root]  # "a leader": the root has its own entry
                        if not len(cand):
                            cand = leaders_of_layer(h, 1)
                    u = int(cand[rng.integers(len(cand))])
                if f.at_s is not None:
                    t = f.at_s
                else:
                    lo, hi = f.at_range_s  # type: ignore[misc]
                    t = float(lo + (hi - lo) * rng.random())
                until = np.inf if f.until_s is None else f.until_s
                rows.append((u + off, r, k, f.kind == "crash", t, until))

            def spread(mask: BoolArray, _off: int = off, _m: int = h.n) -> BoolArray:
                out = np.zeros(n, dtype=bool)
                out[_off : _off + _m] = mask
                return out

            for k, lf in enumerate(fs.link):
                mask = spread(_ids(h, f"faults.link.{k}.uavs", lf.uavs))
                until = np.inf if lf.until_s is None else lf.until_s
                native = lf.native(sc.network.backend)
                links.append(Window(mask, lf.from_s, until, r, off, h.n, link=lf, native=native))
            for k, gf in enumerate(fs.gnss):
                mask = spread(_ids(h, f"faults.gnss.{k}.uavs", gf.uavs))
                until = np.inf if gf.until_s is None else gf.until_s
                ang = rng.random(h.n) * 2.0 * np.pi
                drift = np.zeros((n, 2))
                drift[off : off + h.n] = gf.drift_mps * np.stack([np.cos(ang), np.sin(ang)], 1)
                gnss.append(Window(mask, gf.from_s, until, r, off, h.n, gnss=gf, drift=drift))
            for k, rf in enumerate(fs.rss):
                mask = spread(_ids(h, f"faults.rss.{k}.uavs", rf.uavs))
                until = np.inf if rf.until_s is None else rf.until_s
                rss.append(Window(mask, rf.from_s, until, r, off, h.n, bias_db=rf.bias_db))
        cols: list[Any] = list(zip(*rows, strict=True)) if rows else [[]] * 6
        events = UavEvents(
            uav=np.asarray(cols[0], dtype=np.int64),
            run=np.asarray(cols[1], dtype=np.int64),
            entry=np.asarray(cols[2], dtype=np.int64),
            crash=np.asarray(cols[3], dtype=bool),
            t_s=np.asarray(cols[4], dtype=np.float64),
            until_s=np.asarray(cols[5], dtype=np.float64),
        )
        return cls(events, tuple(links), tuple(gnss), tuple(rss))


def ancestors(topo: RadioTopology) -> IntArray:
    """``(n, depth)`` each UAV's radio ancestors up to its layer-1 gateway (-1 past it): the
    APs a routed message climbs through (the tree of the radio plan, fixed at take-off)."""
    h = topo.hierarchy
    n, depth = h.n, h.depth
    out = np.full((n, max(depth, 1)), -1, dtype=np.int64)
    cur = np.arange(n)
    for level in range(depth):
        up = ~topo.backbone[cur] & (cur >= 0)
        nxt = np.where(up, h.parent[np.maximum(cur, 0)], -1)
        out[:, level] = nxt
        cur = np.where(up, nxt, -1)
    return out


@dataclass
class FaultState:
    """What the faults change from period to period (one per batch; arrays over all UAVs)."""

    plan: FaultPlan
    n: int
    layout: BatchLayout
    topo: RadioTopology
    T0: float
    dead: BoolArray = field(init=False)
    silent: BoolArray = field(init=False)
    fired: BoolArray = field(init=False)
    back: BoolArray = field(init=False)
    bad: list[BoolArray] = field(init=False)
    rngs: list[np.random.Generator] = field(init=False)
    anc: IntArray = field(init=False)
    gnss_last: FloatArray | None = None

    def __post_init__(self) -> None:
        self.dead = np.zeros(self.n, dtype=bool)
        self.silent = np.zeros(self.n, dtype=bool)
        self.fired = np.zeros(len(self.plan.events), dtype=bool)
        self.back = np.zeros(len(self.plan.events), dtype=bool)
        self.rngs = []
        self.anc = ancestors(self.topo)
        self.bad = []

    @classmethod
    def start(
        cls, plan: FaultPlan, scenarios: list[Scenario], layout: BatchLayout, topo: RadioTopology
    ) -> FaultState:
        st = cls(plan, layout.n, layout, topo, scenarios[0].timing.T0_s)
        st.rngs = [stream(s.scenario.seed, "loss") for s in scenarios]
        for w in plan.links:
            lf = w.link
            assert lf is not None
            size = w.size if lf.scope == "uav" else 256
            st.bad.append(st.rngs[w.run].random(size) < lf.loss)
        return st

    @property
    def radio_off(self) -> BoolArray:
        return self.dead | self.silent

    def advance(self, t: float) -> tuple[IntArray, IntArray]:
        """Apply the UAV failures due at ``t``; returns the rows of :class:`UavEvents` that
        fired now and those whose radio came back now."""
        ev = self.plan.events
        now = np.flatnonzero(~self.fired & (ev.t_s <= t + 1e-9))
        if len(now):
            self.fired[now] = True
            crash = now[ev.crash[now]]
            self.dead[ev.uav[crash]] = True
            self.silent[ev.uav[now[~ev.crash[now]]]] = True
        back = np.flatnonzero(self.fired & ~self.back & (ev.until_s <= t + 1e-9))
        if len(back):
            self.back[back] = True
            self.silent[ev.uav[back]] = False
        for w, bad in zip(self.plan.links, self.bad, strict=True):
            lf = w.link
            assert lf is not None
            if lf.burst_s > 0 and w.on(t):
                g = self.rngs[w.run]
                p_bg = 1.0 - np.exp(-self.T0 / lf.burst_s)
                p_gb = min(1.0, p_bg * lf.loss / (1.0 - lf.loss))
                u = g.random(len(bad))
                bad[:] = np.where(bad, u >= p_bg, u < p_gb)
        return now, back

    def transmissions(self, tx: Transmissions) -> Transmissions:
        """The period's transmissions without those of UAVs whose radio is off."""
        off = self.radio_off
        if not tx.m or not np.any(off[tx.src]):
            return tx
        keep = ~off[tx.src]
        new_row = np.cumsum(keep) - 1
        rk = keep[tx.rx_msg]
        return Transmissions(
            msg_id=tx.msg_id[keep],
            src=tx.src[keep],
            kind=tx.kind[keep],
            size_bytes=tx.size_bytes[keep],
            t_sent=tx.t_sent[keep],
            broadcast=tx.broadcast[keep],
            rx_msg=new_row[tx.rx_msg[rk]],
            rx_dst=tx.rx_dst[rk],
        )

    def _relayed_through_off(self, src: IntArray, dst: IntArray) -> BoolArray:
        """Routed messages whose tree route climbs through a UAV whose radio is off."""
        off = self.radio_off
        a_s, a_d = self.anc[src], self.anc[dst]
        # the route meets at the lowest common ancestor (or crosses the backbone); the
        # ancestors above it are not on the route
        common = (a_s[:, :, None] == a_d[:, None, :]) & (a_s[:, :, None] >= 0)
        first_s = np.where(common.any(axis=(2)), np.arange(a_s.shape[1]), a_s.shape[1]).min(axis=1)
        first_d = np.where(common.any(axis=(1)), np.arange(a_d.shape[1]), a_d.shape[1]).min(axis=1)
        lvl = np.arange(a_s.shape[1])
        on_s = (lvl[None, :] <= first_s[:, None]) & (a_s >= 0)
        on_d = (lvl[None, :] < first_d[:, None]) & (a_d >= 0)
        hit_s = on_s & off[np.maximum(a_s, 0)]
        hit_d = on_d & off[np.maximum(a_d, 0)]
        return hit_s.any(axis=1) | hit_d.any(axis=1)

    def deliveries(
        self, dl: Deliveries, src: IntArray, broadcast: BoolArray, t: float
    ) -> Deliveries:
        """The network's deliveries after the faults: receivers whose radio is off, routes
        through a UAV whose radio is off and the link-loss draws take theirs; RSS biases.

        Args:
            src: ``(d,)`` each delivery's sender. broadcast: ``(d,)`` sent as a broadcast.
        """
        if dl.d == 0:
            return dl
        keep = ~self.radio_off[dl.dst]
        uni = ~broadcast
        if np.any(uni) and np.any(self.radio_off):
            keep[uni] &= ~self._relayed_through_off(src[uni], dl.dst[uni])
        for w, bad in zip(self.plan.links, self.bad, strict=True):
            lf = w.link
            assert lf is not None
            if not w.on(t) or lf.loss <= 0.0 or w.native:
                continue
            rows = np.flatnonzero(self.layout.run[dl.dst] == w.run)
            if lf.scope == "uav":
                rows = rows[w.uavs[dl.dst[rows]]]
                key = dl.dst[rows] - w.offset
            else:
                chan = self.topo.link_channel(dl.hop_src[rows], dl.dst[rows])
                if lf.channels is not None:
                    sel = np.isin(chan, lf.channels)
                    rows, chan = rows[sel], chan[sel]
                key = chan
            if not len(rows):
                continue
            lost = bad[key] if lf.burst_s > 0 else self.rngs[w.run].random(len(rows)) < lf.loss
            keep[rows[lost]] = False
        rss = dl.rss_dbm
        for w in self.plan.rss:
            if w.on(t) and w.bias_db != 0.0:
                rss = np.where(w.uavs[dl.dst], rss + w.bias_db, rss)
        if bool(np.all(keep)) and rss is dl.rss_dbm:
            return dl
        return Deliveries(
            dl.msg_id[keep], dl.dst[keep], dl.t_arrive[keep], dl.hop_src[keep], rss[keep]
        )

    def gnss_estimate(self, t: float, est: FloatArray, vel: FloatArray) -> FloatArray:
        """Own position estimates under GNSS outages (dead reckoning from the last estimate
        with a velocity error) and jumps (the fixes off by ``jump_m``)."""
        if not self.plan.gnss:
            return est
        out = est.copy()
        last = self.gnss_last
        for w in self.plan.gnss:
            g = w.gnss
            assert g is not None
            if not w.on(t):
                continue
            if g.kind == "jump":
                out[w.uavs, 0] += g.jump_m[0]
                out[w.uavs, 1] += g.jump_m[1]
            elif last is not None:
                assert w.drift is not None
                m = w.uavs
                out[m, :2] = last[m, :2] + (vel[m, :2] + w.drift[m]) * self.T0
        self.gnss_last = out.copy()
        return out
