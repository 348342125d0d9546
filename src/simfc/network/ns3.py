"""The ``ns3`` backend: packet-level 802.11 and OLSR on ns-3, in lock-step with the swarm.

The radio network of the paper (Sec. V-A) is built in ns-3 (the ``ns3`` PyPI package, Python
bindings through cppyy) from the hierarchy's :class:`RadioTopology`:

- layer-1 UAVs: one 802.11g ad hoc device each on the 2.4 GHz backbone channel, OLSR on it;
- every UAV that leads UAVs below layer 1: an 802.11a access point on its cluster's 5 GHz
  channel; each UAV below layer 1: one station device, associated with its leader's AP;
- addresses: the backbone is 10.0.0.0/16, cluster ``c`` is 10.(c+1).0.0/16 (AP ``.0.1``);
- routes: OLSR between layer-1 UAVs, each announcing the subnets of its whole subtree by HNA;
  static routes along the tree (a station's default route is its AP; a leader below layer 1
  routes its followers' subnets down), so a packet climbs the tree, crosses the backbone and
  descends, as :meth:`RadioTopology.route` says.

Co-simulation, one control period per :meth:`NS3Network.step`: the UAVs' positions (and the
velocities they imply) go into ns-3's ``ConstantVelocityMobilityModel``; every copy of the
period's messages is scheduled, at its send time, as one UDP packet (a unicast row to the
destination's address on the interface facing the sender, routed by ns-3; a broadcast row as
one subnet broadcast per link it needs: the sender's AP, its uplink cell, or the backbone);
ns-3 runs to ``t + dt`` (``Simulator.Stop`` + ``Run``); the receptions buffered in C++ come
back as :class:`Deliveries`. Each packet leaves its host a random ``U[0, 2 ms)`` after its
``t_sent`` (hosts are not in lock-step; same-instant 802.11 starts always collide). The payload
is ``size_bytes`` long (at least 8) and starts with the ``msg_id`` as a little-endian int64.
A reception counts only if Python declared it (the ``(msg_id, dst)`` pairs of
``rx_msg``/``rx_dst``), once; a broadcast overheard by others or a duplicate is counted apart,
so an unknown or unsent message never comes out.

``hop_src`` and ``rss_dbm`` are those of the 802.11 data frame that carried the packet to
``dst`` (its transmitter address and the signal power of the PHY's ``MonitorSnifferRx`` trace):
a sibling's message arrives through the AP, so its last hop is the leader.

ns-3 runs a warm-up before the swarm's time 0 (by default ``3 tc_s + 2 hello_s``: OLSR
converges, stations associate), at the first step's positions; its clock is then the swarm's
plus the warm-up. The per-packet work (sends, receptions, traces) is C++ (``ns3_helper.cpp``,
compiled once per process with ``cppyy.cppdef``), so Python never hands ns-3 a callable.
ns-3 has one global simulator: one :class:`NS3Network` runs at a time in a process (a new one
closes the previous one); :meth:`~NS3Network.close` destroys it (``Simulator::Destroy``).

See ``docs/ns3.md`` for what each scenario parameter maps to.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from simfc.errors import InputError
from simfc.limits import CHANNELS_2G4, CHANNELS_5G
from simfc.network.base import (
    BoolArray,
    Deliveries,
    FloatArray,
    IntArray,
    MsgKind,
    Transmissions,
)
from simfc.network.propagation import BAND_2G4, rss_dbm
from simfc.network.topology import RadioTopology
from simfc.scenario import ChannelSection, RssSection, Scenario
from simfc.swarm import Hierarchy

NS3_VERSION = "3.44"
PORT = 5005  # the UDP port of simfc's messages (OLSR uses 698)
EXPIRE_S = 30.0  # a reception not arrived this long after its send is counted lost
MAX_SPEED_MPS = 200.0  # a faster implied velocity is a jump (a test moving a UAV): speed 0
SEND_JITTER_S = 0.0  # extra wait per send, U[0, this) (the loop jitters: network.send_jitter_s)
ARP_DEAD_S = 1.0  # a failed ARP resolution is retried after this (ns-3's default is 100 s)
WARMUP_TC = 3.0  # default warm-up: 3 TC intervals ...
WARMUP_HELLO = 2.0  # ... plus 2 HELLO intervals

ERP_OFDM_RATES = (6, 9, 12, 18, 24, 36, 48, 54)  # 802.11a/g data rates (Mbit/s)
F_REF_5G_HZ = 5.2e9  # the 5 GHz band's reference frequency (RssSection: A_5g at 5.2 GHz)
C_MPS = 299_792_458.0

_BASE = 10 << 24  # 10.0.0.0
_MASK16 = 0xFFFF0000
_HOSTS16 = 0x0000FFFF
LOSS_STREAM = 1000  # ns-3 random stream of the first [[faults.link]] error model


# --------------------------------------------------------------------------- importing ns-3


def _import_bindings() -> tuple[Any, Any]:
    """Import ``ns`` and ``cppyy`` (about 8 s), with the harmless start-up noise filtered.

    The bindings search for their libraries in the working directory, recursively, so the
    import runs from the package's own folder. ``ImportError`` if ns-3 is not installed.
    """
    if importlib.util.find_spec("ns3") is None or importlib.util.find_spec("cppyy") is None:
        raise ModuleNotFoundError("No module named 'ns3'", name="ns3")
    from simfc.network import ns3_install_problem

    problem = ns3_install_problem()
    if problem is not None:
        raise InputError("network.backend", problem)
    spec = importlib.util.find_spec("ns3")
    # the package's own folder (``ns3`` is a namespace package: no ``__init__``, no origin);
    # never the user's working directory, where other environments' ns-3 builds may lie
    places = list(spec.submodule_search_locations or []) if spec else []
    if spec and spec.origin:
        places.insert(0, os.path.dirname(spec.origin))
    if not places:
        raise InputError("network.backend", "cannot locate the ns3 package's folder")
    where = places[0]
    cwd = os.getcwd()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as err:
        os.dup2(err.fileno(), 2)
        try:
            os.chdir(where)
            ns_mod = importlib.import_module("ns")
            cppyy = importlib.import_module("cppyy")
        except ImportError:
            raise
        except Exception as exc:  # the bindings' own loader refuses (e.g. two ns-3 builds)
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(
                "network.backend", f"ns-3's Python bindings do not load: {first}"
            ) from None
        finally:
            os.chdir(cwd)
            os.dup2(saved, 2)
            os.close(saved)
            err.seek(0)
            noise = err.read().decode(errors="replace").splitlines()
    kept = [line for line in noise if line.strip() and "runStaticInitializersOnce" not in line]
    if kept:
        print("\n".join(kept), file=sys.stderr)
    return ns_mod.ns, cppyy


ns, cppyy = _import_bindings()
_helper_ready = False
_active: NS3Network | None = None


def _helper() -> Any:
    """The C++ helper namespace, compiled on first use (once per process)."""
    global _helper_ready
    if not _helper_ready:
        source = (resources.files("simfc.network") / "ns3_helper.cpp").read_text()
        cppyy.cppdef(source)
        _helper_ready = True
    return cppyy.gbl.simfc_ns3


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class AddressPlan:
    """IPv4 addresses and routes of the swarm (addresses as ``uint32`` in int64 arrays).

    Attributes:
        up_addr: ``(n,)`` address on the uplink (backbone device or station device).
        ap_addr: ``(n,)`` address of the UAV's own AP (0 if it has no stations).
        up_bcast: ``(n,)`` broadcast address of the uplink's subnet.
        ap_bcast: ``(n,)`` broadcast address of the AP's subnet (0 if none).
        ap_channel: ``(n,)`` 5 GHz channel of the UAV's AP (-1 if none).
        routes: ``(k, 5)`` static routes ``node, network, mask, gateway, interface``
            (interface 1 is the uplink, 2 the AP).
        hna: ``(h, 3)`` OLSR host-network associations ``node, network, mask``.
    """

    up_addr: IntArray
    ap_addr: IntArray
    up_bcast: IntArray
    ap_bcast: IntArray
    ap_channel: IntArray
    routes: IntArray
    hna: IntArray


def plan_addresses(topology: RadioTopology) -> AddressPlan:
    """Addresses, subnets and routes of the two-layer network (any depth of hierarchy).

    A UAV runs an AP if it has followers below layer 1; cluster ``c`` (APs in UAV order) is
    10.(c+1).0.0/16. Layer-1 UAVs announce, by OLSR HNA, every cluster subnet of their subtree;
    each leader below layer 1 is reached through its own leader's AP, so the leaders above it
    route its subnet down to it.
    """
    h = topology.hierarchy
    n = h.n
    parent = h.parent
    bb = topology.backbone
    sta = ~bb
    has_ap = np.zeros(n, dtype=bool)
    has_ap[parent[sta]] = True
    aps = np.flatnonzero(has_ap)
    net = np.zeros(n, dtype=np.int64)
    net[aps] = _BASE + ((np.arange(len(aps), dtype=np.int64) + 1) << 16)
    if len(aps) and net[aps].max() >= (224 << 24):
        raise InputError("swarm", f"{len(aps)} clusters: more than the ns-3 address plan holds")
    ap_addr = np.where(has_ap, net + 1, 0).astype(np.int64)
    ap_bcast = np.where(has_ap, net | _HOSTS16, 0).astype(np.int64)
    up_addr = np.zeros(n, dtype=np.int64)
    bb_idx = np.flatnonzero(bb)
    if len(bb_idx) > _HOSTS16 - 2:
        raise InputError("swarm", f"{len(bb_idx)} backbone UAVs: more than a /16 holds")
    up_addr[bb_idx] = _BASE + 1 + np.arange(len(bb_idx), dtype=np.int64)
    # station k of a cluster (in UAV order) is .2 + k
    sta_idx = np.flatnonzero(sta)
    order = np.argsort(parent[sta_idx], kind="stable")
    sorted_par = parent[sta_idx][order]
    first = np.searchsorted(sorted_par, sorted_par, side="left")
    rank = np.empty(len(sta_idx), dtype=np.int64)
    rank[order] = np.arange(len(sta_idx)) - first
    if len(rank) and rank.max() > _HOSTS16 - 3:
        raise InputError("swarm", "a cluster with more stations than a /16 holds")
    up_addr[sta_idx] = net[parent[sta_idx]] + 2 + rank
    up_bcast = np.where(bb, _BASE | _HOSTS16, ap_bcast[np.maximum(parent, 0)]).astype(np.int64)

    routes: list[tuple[int, int, int, int, int]] = []
    hna: list[tuple[int, int, int]] = []
    for i in sta_idx.tolist():  # a station's default route: its AP
        routes.append((i, 0, 0, int(ap_addr[parent[i]]), 1))
    for u in aps.tolist():
        if bb[u]:
            hna.append((u, int(net[u]), _MASK16))
            continue
        child, p = u, int(parent[u])
        while True:  # every leader above u routes u's subnet down towards u
            routes.append((p, int(net[u]), _MASK16, int(up_addr[child]), 2))
            if bb[p]:
                hna.append((p, int(net[u]), _MASK16))
                break
            child, p = p, int(parent[p])
    ap_channel = np.where(has_ap, topology.ap_channel, -1).astype(np.int64)
    return AddressPlan(
        up_addr=up_addr,
        ap_addr=ap_addr,
        up_bcast=up_bcast,
        ap_bcast=ap_bcast,
        ap_channel=ap_channel,
        routes=np.asarray(routes, dtype=np.int64).reshape(-1, 5),
        hna=np.asarray(hna, dtype=np.int64).reshape(-1, 3),
    )


def ip_str(addr: int) -> str:
    """Dotted form of a ``uint32`` address."""
    return ".".join(str((int(addr) >> s) & 0xFF) for s in (24, 16, 8, 0))


def _mode(rate_mbps: float, field: str, prefix: str) -> str:
    r = round(rate_mbps)
    if abs(rate_mbps - r) > 1e-9 or r not in ERP_OFDM_RATES:
        rates = ", ".join(map(str, ERP_OFDM_RATES))
        raise InputError(field, f"ns-3 802.11a/g rates are {rates} Mbit/s, not {rate_mbps:g}")
    return f"{prefix}{r}Mbps"


def friis_loss_1m_db(f_hz: float) -> float:
    """Free-space path loss at 1 m, ``20 log10(4 pi f / c)`` (dB)."""
    return 20.0 * math.log10(4.0 * math.pi * f_hz / C_MPS)


def ns3_parameters(channel: ChannelSection, rss: RssSection, seed: int) -> dict[str, Any]:
    """The ns-3 settings a scenario maps to (``docs/ns3.md``): checked, as plain values.

    Transmit power: ``A + L0`` with ``L0`` the free-space loss at 1 m at the band's reference
    frequency, and ``LogDistancePropagationLossModel(exponent q, 1 m, L0)``, so the mean RSS at
    1 m is ``A`` and at ``d`` is ``A - 10 q log10(d)`` (``propagation.rss_dbm``).

    Raises:
        InputError: a rate or channel that ns-3's 802.11a/g cannot use.
    """
    if channel.backbone_channel not in CHANNELS_2G4:
        raise InputError(
            "network.channel.backbone_channel",
            f"{channel.backbone_channel} is not a 2.4 GHz channel (1-13)",
        )
    for k, c in enumerate(channel.cluster_channels or ()):
        if c not in CHANNELS_5G:
            raise InputError(
                f"network.channel.cluster_channels.{k}",
                f"{c} is not a 20 MHz 5 GHz channel ns-3 knows "
                f"(36-64, 100-144, 149-165, in steps of 4)",
            )
    f24 = (2407 + 5 * channel.backbone_channel) * 1e6
    L24 = friis_loss_1m_db(f24)
    L5 = friis_loss_1m_db(F_REF_5G_HZ)
    thermal_dbm = -174.0 + 10.0 * math.log10(20e6)  # 20 MHz channel
    return {
        "seed": 1 + seed % (2**31 - 2),
        "exponent": rss.q,
        "txPower24": rss.A_2g4_dbm + L24,
        "txPower5": rss.A_5g_dbm + L5,
        "refLoss24": L24,
        "refLoss5": L5,
        "shadowSigma": rss.shadowing_sigma_db,
        "noiseFigure": max(0.0, channel.noise_floor_dbm - thermal_dbm),
        "ccaSensitivity": channel.cs_threshold_dbm,
        "rxSensitivity": min(-101.0, channel.cs_threshold_dbm),
        "mode24": _mode(channel.rate_2g4_mbps, "network.channel.rate_2g4_mbps", "ErpOfdmRate"),
        "mode5": _mode(channel.rate_5g_mbps, "network.channel.rate_5g_mbps", "OfdmRate"),
        "backboneChannel": channel.backbone_channel,
        "retryLimit": max(1, channel.retry_limit),
        "cwMin": channel.cw_min,
        "queuePackets": channel.queue_packets,
        "helloS": channel.hello_s,
        "tcS": channel.tc_s,
        "arpDeadS": ARP_DEAD_S,
        "port": PORT,
        "expireNs": int(EXPIRE_S * 1e9),
    }


def default_warmup_s(channel: ChannelSection) -> float:
    """Warm-up before time 0: ``3 tc_s + 2 hello_s`` (19 s with the defaults)."""
    return WARMUP_TC * channel.tc_s + WARMUP_HELLO * channel.hello_s


def _i64(x: Any) -> IntArray:
    return np.ascontiguousarray(x, dtype=np.int64)


def _f64(x: Any) -> FloatArray:
    return np.ascontiguousarray(x, dtype=np.float64)


# --------------------------------------------------------------------------- the backend


class NS3Network:
    """The ns-3 network of one run (see the module docstring).

    Args:
        scenario: the run's scenario (``network.channel``, ``sensing.rss``, the seed).
        hierarchy: who follows whom (the radio topology follows from it).
        rng: the network's stream: it draws ns-3's run number (``RngSeedManager::SetRun``);
            the seed (``SetSeed``) is the scenario's.
        warmup_s: ns-3 time run before the swarm's time 0 (``None``: :func:`default_warmup_s`).
        send_jitter_s: each packet leaves its host ``U[0, send_jitter_s)`` after ``t_sent``
            (drawn from ``rng``; default 0). The simulation loop already hands over departure
            times with the scenario's ``network.send_jitter_s``; this is for drivers that
            hand over a period's messages at one instant (802.11 stations that start sending
            at the same instant on an idle medium always collide).
    """

    def __init__(
        self,
        scenario: Scenario,
        hierarchy: Hierarchy,
        rng: np.random.Generator,
        *,
        warmup_s: float | None = None,
        send_jitter_s: float = SEND_JITTER_S,
    ) -> None:
        global _active
        channel = scenario.network.channel
        self.params = ns3_parameters(channel, scenario.sensing.rss, scenario.scenario.seed)
        self.topology = RadioTopology.build(hierarchy, channel)
        self.plan = plan_addresses(self.topology)
        self.rss = scenario.sensing.rss
        self.rng = rng
        self.warmup_s = default_warmup_s(channel) if warmup_s is None else float(warmup_s)
        if self.warmup_s < 0:
            raise InputError("warmup_s", "must not be negative")
        if send_jitter_s < 0:
            raise InputError("send_jitter_s", "must not be negative")
        self._jitter_ns = round(send_jitter_s * 1e9)
        self.n = hierarchy.n
        self._parent = hierarchy.parent
        self._depth = hierarchy.depth
        self._offset_ns = round(self.warmup_s * 1e9)
        self._started = False
        self._prev: tuple[float, FloatArray] | None = None
        self._self_delivered = 0
        self._last_stats: dict[str, int] = {}
        if _active is not None:
            _active.close()
        helper = _helper()
        net = helper.NewNet()
        self._net: Any = net
        _active = self
        try:
            for key, value in self.params.items():
                setattr(net.p, key, value)
            net.p.run = int(rng.integers(1, 2**31))
            plan, bb = self.plan, self.topology.backbone
            net.Build(
                self.n,
                _i64(self._parent),
                _i64(bb),
                _i64(plan.ap_channel),
                _i64(plan.up_addr),
                _i64(np.full(self.n, _MASK16)),
                _i64(plan.ap_addr),
                _i64(np.full(self.n, _MASK16)),
            )
            if len(plan.routes):
                r = plan.routes
                net.AddRoutes(
                    len(r),
                    _i64(r[:, 0]),
                    _i64(r[:, 1]),
                    _i64(r[:, 2]),
                    _i64(r[:, 3]),
                    _i64(r[:, 4]),
                )
            if len(plan.hna):
                a = plan.hna
                net.AddHna(len(a), _i64(a[:, 0]), _i64(a[:, 1]), _i64(a[:, 2]))
            self._add_loss_models(net, scenario, hierarchy)
        except Exception:
            self.close()
            raise

    def _add_loss_models(self, net: Any, scenario: Scenario, hierarchy: Hierarchy) -> None:
        """``[[faults.link]]`` entries whose loss ns-3 draws (:meth:`LinkFault.native`): a
        ``RateErrorModel`` per entry on the receiving devices' PHYs, enabled over the entry's
        window, dropping only the frames that carry a message (``ns3_helper.cpp``,
        ``MessageErrorModel``); its random stream is ``LOSS_STREAM + k`` of the run's ns-3
        seed and run number. The simulator does not draw these entries' loss again."""
        for k, lf in enumerate(scenario.faults.link):
            if not lf.native("ns3"):
                continue
            if lf.scope == "uav" and lf.uavs is not None:
                nodes = np.asarray([hierarchy.ids.index(u) for u in lf.uavs], dtype=np.int64)
            else:
                nodes = np.arange(self.n, dtype=np.int64)
            chans = np.asarray(
                lf.channels if lf.scope == "channel" and lf.channels else [], dtype=np.int64
            )
            until = -1 if lf.until_s is None else round(lf.until_s * 1e9) + self._offset_ns
            net.AddLoss(
                float(lf.loss),
                round(lf.from_s * 1e9) + self._offset_ns,
                until,
                LOSS_STREAM + k,
                len(nodes),
                _i64(nodes),
                len(chans),
                _i64(chans) if len(chans) else _i64(np.zeros(1, dtype=np.int64)),
            )

    # ----------------------------------------------------------------- the interface

    def start(self, pos: FloatArray) -> None:
        """Run ns-3's warm-up with the UAVs standing at ``pos``; the first :meth:`step` does
        it if it has not been called."""
        net = self._live()
        pos = self._check_pos(pos)
        if not self._started:
            net.SetMotion(self.n, pos.ravel(), np.zeros(3 * self.n))
            net.RunUntil(self._offset_ns)
            self._started = True

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        net = self._live()
        pos = self._check_pos(pos)
        self.start(pos)
        vel = np.zeros_like(pos)
        if self._prev is not None and t > self._prev[0]:
            vel = (pos - self._prev[1]) / (t - self._prev[0])
            vel[np.linalg.norm(vel, axis=1) > MAX_SPEED_MPS] = 0.0
        self._prev = (t, pos.copy())
        net.RunUntil(self._ns(t))  # the caller may have skipped time
        net.SetMotion(self.n, pos.ravel(), vel.ravel())
        own = self._submit(net, tx)
        net.RunUntil(self._ns(t + dt))
        return self._drain(net, pos, tx, own)

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {"backend": "ns3", "ns3_version": NS3_VERSION}
        raw = self._raw_stats() if self._net is not None else self._last_stats
        by_kind: dict[str, dict[str, int]] = {}
        whats = ("requested", "packets_sent", "no_route_at_source", "received", "lost")
        for kind in MsgKind:
            if kind == MsgKind.ELECT and not any(raw.get(f"{w}.{int(kind)}", 0) for w in whats):
                continue  # re-election is rare: its counters appear once it happens
            for what in whats:
                v = raw.get(f"{what}.{int(kind)}", 0)
                by_kind.setdefault(what, {})[kind.name.lower()] = v
        out.update(by_kind)
        out["delivered"] = sum(by_kind["received"].values()) + self._self_delivered
        out["routing_packets"] = raw.get("olsr_packets", 0)
        out["routing_bytes"] = raw.get("olsr_bytes", 0)  # OLSR packet bytes (no UDP/IP)
        out["routing_messages"] = raw.get("olsr_messages", 0)
        out["pending"] = raw.get("pending", 0)
        out["unexpected_receptions"] = raw.get("unexpected", 0)
        out["rss_fallback"] = raw.get("rss_fallback", 0)
        out["frames"] = {"2g4": raw.get("frames_2g4", 0), "5g": raw.get("frames_5g", 0)}
        out["ns3_events"] = raw.get("events", 0)
        if raw.get("loss_model_devices", 0):  # [[faults.link]] on ns-3's own error models
            out["loss_model"] = {
                "devices": raw.get("loss_model_devices", 0),
                "message_frames": raw.get("loss_model_messages", 0),
                "dropped": raw.get("loss_model_drops", 0),
            }
        out["drops"] = {
            "arp": raw.get("arp_drops", 0),
            **{k.removeprefix("ip_drop."): v for k, v in raw.items() if k.startswith("ip_")},
            **{
                "mac_" + k.removeprefix("mac_drop."): v
                for k, v in raw.items()
                if k.startswith("mac_drop.")
            },
        }
        out["warmup_s"] = self.warmup_s
        return out

    def close(self) -> None:
        """Destroy the simulation (``Simulator::Destroy``); the backend is unusable after."""
        global _active
        if self._net is not None:
            self._last_stats = self._raw_stats()
            net, self._net = self._net, None
            _helper().DeleteNet(net)
        if _active is self:
            _active = None

    def __enter__(self) -> NS3Network:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- inspection

    def olsr_routes(self, i: int) -> int:
        """Number of OLSR routing-table entries at backbone UAV ``i`` (-1 if not backbone)."""
        return int(self._live().OlsrRoutes(i))

    def associated(self, i: int) -> bool:
        """Whether UAV ``i``'s uplink is up (a station associated with its AP)."""
        return bool(self._live().Associated(i))

    def now_s(self) -> float:
        """ns-3's clock in swarm time (negative during the warm-up)."""
        return (int(self._live().NowNs()) - self._offset_ns) * 1e-9

    # ----------------------------------------------------------------- internals

    def _raw_stats(self) -> dict[str, int]:
        lines = str(self._live().Stats()).splitlines()
        return {key: int(value) for key, _, value in (ln.rpartition(" ") for ln in lines)}

    def _check_pos(self, pos: FloatArray) -> FloatArray:
        pos = _f64(pos)
        if pos.shape != (self.n, 3):
            raise ValueError(f"pos must be ({self.n}, 3), got {pos.shape}")
        return pos

    def _live(self) -> Any:
        if self._net is None:
            raise RuntimeError("this ns-3 network is closed (ns-3 runs one network at a time)")
        return self._net

    def _ns(self, t: float) -> int:
        return self._offset_ns + round(t * 1e9)

    def _ns_array(self, t: FloatArray) -> IntArray:
        return self._offset_ns + np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)

    def _facing_address(self, src: IntArray, dst: IntArray) -> IntArray:
        """``dst``'s address on the interface facing ``src``: its AP if ``dst`` leads the
        cluster chain above ``src``, else its uplink."""
        bb = self.topology.backbone
        above = np.zeros(len(src), dtype=bool)
        cur = src.copy()
        for _ in range(self._depth):
            climb = ~bb[cur]
            cur = np.where(climb, self._parent[cur], cur)
            above |= climb & (cur == dst)
        return np.where(above, self.plan.ap_addr[dst], self.plan.up_addr[dst])

    def _broadcast_links(self, s: IntArray, r: IntArray) -> IntArray:
        """The subnet broadcast address reaching ``r`` from ``s`` in one hop (0: none)."""
        bb = self.topology.backbone
        par = self._parent
        via_ap = (par[r] == s) & ~bb[r]
        via_bb = bb[s] & bb[r]
        via_up = ~bb[s] & ((r == par[s]) | ((par[r] == par[s]) & ~bb[r]))
        return np.where(
            via_ap,
            self.plan.ap_bcast[s],
            np.where(via_bb, _BASE | _HOSTS16, np.where(via_up, self.plan.up_bcast[s], 0)),
        ).astype(np.int64)

    def _submit(self, net: Any, tx: Transmissions) -> BoolArray:
        """Declare the receptions and schedule the sends; returns the rows to self."""
        rows = tx.rx_msg
        src = tx.src[rows]
        dst = tx.rx_dst
        own = src == dst
        if not len(rows) or own.all():
            return own
        keep = ~own
        rows, src, dst = rows[keep], src[keep], dst[keep]
        t_ns = self._ns_array(tx.t_sent)
        net.ExpectRx(
            len(rows),
            _i64(tx.msg_id[rows]),
            _i64(dst),
            _i64(src),
            _i64(tx.kind[rows]),
            _i64(t_ns[rows]),
        )
        bcast = tx.broadcast[rows]
        # unicast: one packet per reception, to the destination's facing address
        u = ~bcast
        urows = rows[u]
        uaddr = self._facing_address(src[u], dst[u])
        # broadcast: one packet per (row, subnet) the receivers need
        b = bcast
        baddr = self._broadcast_links(src[b], dst[b])
        brow = rows[b]
        ok = baddr != 0
        pairs = np.unique(np.stack([brow[ok], baddr[ok]], axis=1), axis=0).reshape(-1, 2)
        send_row = np.concatenate([urows, pairs[:, 0]])
        send_addr = np.concatenate([uaddr, pairs[:, 1]])
        send_t = t_ns[send_row]
        if self._jitter_ns > 0:
            send_t = send_t + self.rng.integers(0, self._jitter_ns, len(send_row))
        order = np.argsort(send_t, kind="stable")
        send_row, send_addr, send_t = send_row[order], send_addr[order], send_t[order]
        if len(send_row):
            net.Submit(
                len(send_row),
                _i64(send_t),
                _i64(tx.src[send_row]),
                _i64(send_addr),
                _i64(tx.size_bytes[send_row]),
                _i64(tx.msg_id[send_row]),
                _i64(tx.kind[send_row]),
            )
        return own

    def _drain(self, net: Any, pos: FloatArray, tx: Transmissions, own: BoolArray) -> Deliveries:
        k = int(net.RxCount())
        msg = np.zeros(k, dtype=np.int64)
        dst = np.zeros(k, dtype=np.int64)
        t_ns = np.zeros(k, dtype=np.int64)
        hop = np.zeros(k, dtype=np.int64)
        rss = np.zeros(k, dtype=np.float64)
        src = np.zeros(k, dtype=np.int64)
        if k:
            net.TakeRx(msg, dst, t_ns, hop, rss, src)
        t_arrive: FloatArray = ((t_ns - self._offset_ns) * 1e-9).astype(np.float64)
        lost_hop = hop < 0
        if lost_hop.any():  # no sniffed frame (should not happen): the sender, mean RSS
            hop[lost_hop] = src[lost_hop]
            rss[lost_hop] = self._model_rss(pos, src[lost_hop], dst[lost_hop])
        if own.any():  # a UAV's message to itself never leaves it
            rows = tx.rx_msg[own]
            me = tx.src[rows]
            self._self_delivered += len(rows)
            msg = np.concatenate([msg, tx.msg_id[rows]])
            dst = np.concatenate([dst, me])
            t_arrive = np.concatenate([t_arrive, tx.t_sent[rows]])
            hop = np.concatenate([hop, me])
            rss = np.concatenate([rss, self._model_rss(pos, me, me)])
        return Deliveries(msg_id=msg, dst=dst, t_arrive=t_arrive, hop_src=hop, rss_dbm=rss)

    def _model_rss(self, pos: FloatArray, a: IntArray, b: IntArray) -> FloatArray:
        d = np.linalg.norm(pos[a] - pos[b], axis=1)
        band = self.topology.link_band(a, b)
        A = np.where(band == BAND_2G4, self.rss.A_2g4_dbm, self.rss.A_5g_dbm)
        return rss_dbm(d, A, self.rss.q)


def factory(scenario: Scenario, hierarchy: Hierarchy, rng: np.random.Generator) -> NS3Network:
    return NS3Network(scenario, hierarchy, rng)
