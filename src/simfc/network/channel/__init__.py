"""The ``channel`` network: a fast statistical model of the paper's two-layer Wi-Fi (Sec. V-A).

Radio layout (:class:`~simfc.network.topology.RadioTopology`): layer 1 shares one 2.4 GHz ad hoc
channel; every leader runs a 5 GHz AP for its followers on its cluster's channel. A message is
one or more *frames*: a broadcast is one frame per channel its receivers listen on (no ACK, no
retry, basic rate); a unicast is routed (:mod:`simfc.network.routing`) and every hop is a frame
on that hop's channel, with its own success draw, ACK and up to ``retry_limit`` retries.

One control period ``[t, t + dt)`` at a time, all frames as arrays:

1. *Airtime* (:mod:`.phy`, 802.11a/g OFDM), each attempt adding DIFS + a backoff of
   ``U{0..CW}`` slots (CW doubling per retry).
2. *Contention* (:mod:`.mac`), per channel, from the load the period offers (new frames,
   backlog, routing, and the later hops of the period's multi-hop packets): medium share
   ``a = 1 - (rho - u) / max(1, rho)`` from the carrier-sense neighbourhood's load ``rho``, and
   the probability of meeting a same-slot contender (Bianchi's per-slot attempt probability).
3. *Hidden terminals* (:mod:`.mac`, :mod:`.radio`): transmitters beyond carrier-sense range
   overlap a frame with probability ``1 - exp(-lambda (T_frame + T_other))``; the powers of
   those that overlap add up as interference at each receiver.
4. *Reception* (:mod:`.radio`): ``RSS = A - 10 q log10(d) + w`` (shadowing ``w`` per reception
   and attempt), ``SINR = RSS - 10 log10(N + I)``, logistic packet error rate; a loss is a
   *collision* or a *per_error*.
5. *Queueing* (:mod:`.mac`): every transmitter interface is a FIFO (the Lindley recursion);
   frames that cannot start within the period wait for the next one; beyond ``queue_packets``
   waiting frames an interface drops the newest (*queue_drop*).

Multi-hop packets are resolved hop level by hop level within the period; a packet whose hop
ends after the period stays inside the backend and comes out of a later ``step``. Deliveries
carry the RSS of the last hop's frame. See ``docs/network.md`` for every constant.

Modules: :mod:`.phy` (airtime, RSS, PER), :mod:`.tables` (the row tables), :mod:`.frames`
(messages to frames and jobs, routing traffic, receptions), :mod:`.routes` (the route cache),
:mod:`.mac` (contention, hidden terminals, queues), :mod:`.radio` (attempts and retries),
:mod:`.stats` (counters), :mod:`.replicas` (a batch of runs in one instance), :mod:`.backend`
(the backend and its factories).

One instance serves one run (:func:`factory`) or a batch of independent runs
(:func:`factory_many`): global UAV indices, every run's numbers bit-identical to those it gets
alone.
"""

from __future__ import annotations

from simfc.network.channel.backend import ChannelNetwork, factory, factory_many
from simfc.network.channel.mac import Contention, Timeline, contention, schedule
from simfc.network.channel.phy import SERVICE_TAIL_BITS, Phy, per_logistic
from simfc.network.channel.radio import Rx
from simfc.network.channel.replicas import Layout, Streams
from simfc.network.channel.routes import RouteCache
from simfc.network.channel.stats import (
    DELAY_BINS_PER_DECADE,
    DELAY_DECADES,
    DELAY_MIN_S,
    Counters,
)
from simfc.network.channel.tables import (
    CAUSES,
    COLLISION,
    DATA,
    HELLO,
    NO_ROUTE,
    PER_ERROR,
    QUEUE_DROP,
    RETRY_EXHAUSTED,
    TC,
    TC_RELAY,
    Frames,
    Jobs,
    Pending,
    Receptions,
)

__all__ = [
    "CAUSES",
    "COLLISION",
    "DATA",
    "DELAY_BINS_PER_DECADE",
    "DELAY_DECADES",
    "DELAY_MIN_S",
    "HELLO",
    "NO_ROUTE",
    "PER_ERROR",
    "QUEUE_DROP",
    "RETRY_EXHAUSTED",
    "SERVICE_TAIL_BITS",
    "TC",
    "TC_RELAY",
    "ChannelNetwork",
    "Contention",
    "Counters",
    "Frames",
    "Jobs",
    "Layout",
    "Pending",
    "Phy",
    "Receptions",
    "RouteCache",
    "Rx",
    "Streams",
    "Timeline",
    "contention",
    "factory",
    "factory_many",
    "per_logistic",
    "schedule",
]
