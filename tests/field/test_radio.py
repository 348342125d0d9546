"""The radio on 127.0.0.1: unicast peers, URL and peer-list checks, RSS sources."""

from __future__ import annotations

import asyncio
import json
import math
import socket
from pathlib import Path

import numpy as np
import pytest

from simfc.errors import InputError
from simfc.field.radio import (
    Datagram,
    ModelRss,
    Radio,
    RadioSpec,
    load_peers,
    parse_proc_arp,
    parse_station_dump,
)
from simfc.field.wire import BROADCAST, Message, Phase, Verifier, encode
from simfc.network.base import MsgKind
from simfc.network.propagation import BAND_5G, rss_dbm
from simfc.scenario import RssSection
from simfc.swarm import build_hierarchy

from .helpers import free_base

KEY = b"k" * 32


def test_unicast_exchange_on_loopback() -> None:
    base = free_base(2, 1, socket.SOCK_DGRAM)
    peers = {0: ("127.0.0.1", base), 1: ("127.0.0.1", base + 1)}
    got: list[Datagram] = []

    async def main() -> None:
        a = await Radio.open(
            RadioSpec("127.0.0.1", base), Verifier(KEY, 2, own=0), peers, got.append
        )
        b = await Radio.open(
            RadioSpec("127.0.0.1", base + 1), Verifier(KEY, 2, own=1), peers, got.append
        )
        try:
            import time

            msg = Message(
                MsgKind.BEACON,
                0,
                BROADCAST,
                1,
                int(time.time() * 1e6),
                Phase.FLOCKING,
                pos=(1.0, 2.0, 3.0),
            )
            a.send(encode(msg, KEY), [1])
            a.send(b"garbage from outside the swarm", [1])
            for _ in range(100):  # bounded: at most 1 s
                if got and b.verifier.counts["malformed"]:
                    break
                await asyncio.sleep(0.01)
        finally:
            a.close()
            b.close()
            await asyncio.sleep(0)

    asyncio.run(main())
    assert len(got) == 1
    assert got[0].msg.pos == (1.0, 2.0, 3.0) and got[0].addr == ("127.0.0.1", base)
    assert got[0].msg.sender == 0


def test_radio_spec() -> None:
    s = RadioSpec.parse("udp://239.255.76.67:14650?iface=127.0.0.1&ttl=2")
    assert s.multicast and s.iface == "127.0.0.1" and s.ttl == 2 and s.port == 14650
    assert not RadioSpec.parse("udp://127.0.0.1:14650").multicast
    for bad in ("tcp://1.2.3.4:5", "udp://host:5", "udp://1.2.3.4", "udp://1.2.3.4:5?x=1"):
        with pytest.raises(InputError, match="--radio"):
            RadioSpec.parse(bad)


def test_unicast_without_peers_is_refused() -> None:
    async def main() -> None:
        await Radio.open(RadioSpec("127.0.0.1", 9), Verifier(KEY, 2), None, lambda d: None)

    with pytest.raises(InputError, match="--peers"):
        asyncio.run(main())


def test_peer_list(tmp_path: Path) -> None:
    from simfc.scenario import SwarmSection

    h = build_hierarchy(SwarmSection(shape=[1, 1]))
    f = tmp_path / "peers.json"
    f.write_text(json.dumps({"L11": "127.0.0.1:1000", "F11": "127.0.0.1:1001"}))
    assert load_peers(f, h) == {0: ("127.0.0.1", 1000), 1: ("127.0.0.1", 1001)}
    f.write_text(json.dumps({"L11": "127.0.0.1:1000"}))
    with pytest.raises(InputError, match="no address for F11"):
        load_peers(f, h)
    f.write_text(json.dumps({"L11": "127.0.0.1:1000", "X": "127.0.0.1:1"}))
    with pytest.raises(InputError, match="bad entry"):
        load_peers(f, h)


STATION_DUMP = """Station 02:00:00:00:01:00 (on wlan0)
\tinactive time:\t40 ms
\tsignal:  \t-42 [-44, -45] dBm
\tsignal avg:\t-43 dBm
Station 02:00:00:00:02:00 (on wlan0)
\tsignal:  \t-67 dBm
"""
ARP = """IP address       HW type     Flags       HW address            Mask     Device
10.0.0.2         0x1         0x2         02:00:00:00:01:00     *        wlan0
10.0.0.3         0x1         0x0         00:00:00:00:00:00     *        wlan0
10.0.0.4         0x1         0x2         02:00:00:00:02:00     *        eth0
"""


def test_iw_and_arp_parsers() -> None:
    assert parse_station_dump(STATION_DUMP) == {
        "02:00:00:00:01:00": -42.0,
        "02:00:00:00:02:00": -67.0,
    }
    assert parse_proc_arp(ARP, "wlan0") == {"10.0.0.2": "02:00:00:00:01:00"}
    assert parse_proc_arp(ARP)["10.0.0.4"] == "02:00:00:00:02:00"


def test_model_rss_is_the_path_loss_model() -> None:
    rss = RssSection(shadowing_sigma_db=0.0)
    m = ModelRss(rss, np.random.default_rng(0))
    assert m.sample(BAND_5G, 30.0, ("127.0.0.1", 1)) == pytest.approx(
        float(rss_dbm(np.array([30.0]), rss.A_5g_dbm, rss.q)[0])
    )
    noisy = ModelRss(RssSection(shadowing_sigma_db=2.0), np.random.default_rng(0))
    samples = [noisy.sample(BAND_5G, 30.0, ("127.0.0.1", 1)) for _ in range(400)]
    assert np.std(samples) == pytest.approx(2.0, rel=0.2)
    assert all(math.isfinite(x) for x in samples)


def test_every_waiting_datagram_is_read_at_once() -> None:
    """A burst of datagrams waiting in the socket is read in one turn of the event loop (not
    one per turn, as asyncio's datagram transport reads: a busy agent then fell behind its
    peers and read them stale)."""
    import time

    base = free_base(2, 1, socket.SOCK_DGRAM)
    peers = {0: ("127.0.0.1", base), 1: ("127.0.0.1", base + 1)}
    got: list[Datagram] = []
    burst = 50

    async def main() -> int:
        a = await Radio.open(
            RadioSpec("127.0.0.1", base), Verifier(KEY, 2, own=0), peers, lambda d: None
        )
        b = await Radio.open(
            RadioSpec("127.0.0.1", base + 1), Verifier(KEY, 2, own=1), peers, got.append
        )
        try:
            for seq in range(1, burst + 1):
                msg = Message(MsgKind.BEACON, 0, BROADCAST, seq, int(time.time() * 1e6),
                              Phase.FLOCKING)  # fmt: skip
                a.send(encode(msg, KEY), [1])
            # on loopback each sendto has queued its datagram in b's socket when it returns
            for _ in range(3):  # three turns: b's reader runs once or twice
                await asyncio.sleep(0)
            return len(got)
        finally:
            a.close()
            b.close()

    assert asyncio.run(main()) == burst
