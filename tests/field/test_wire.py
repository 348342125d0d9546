"""The wire format: round trips, sizes, and every datagram that must be dropped (and counted)."""

from __future__ import annotations

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from simfc.errors import InputError
from simfc.fault_schema import ElectionSection
from simfc.field import wire
from simfc.field.wire import BROADCAST, Message, Phase, RejectError, Verifier, decode, encode
from simfc.network.base import MsgKind
from simfc.scenario import ProtocolSection

KEY = bytes(range(32))
N = 4
NOW = 1_800_000_000_000_000  # us since the epoch


def _msg(kind: MsgKind, seq: int = 1, stamp: int = NOW, sender: int = 1, **kw: object) -> Message:
    base: dict[str, object] = {
        "kind": kind,
        "sender": sender,
        "dst": 2
        if kind in (MsgKind.LOCATION, MsgKind.PING_REQUEST, MsgKind.PING_REPLY)
        else BROADCAST,
        "seq": seq,
        "stamp_us": stamp,
        "phase": Phase.FLOCKING,
        "mission": True,
    }
    if kind in (MsgKind.PING_REQUEST, MsgKind.PING_REPLY):
        base["ref"] = 77
    else:
        base["pos"] = (12.345, -678.901, 20.0)
        base["vel"] = (1.23, -4.56, 0.07)
        if kind == MsgKind.STATUS:
            base["omega"] = -0.0523
        if kind == MsgKind.ELECT:
            base["ref"] = 3
    base.update(kw)
    return Message(**base)  # type: ignore[arg-type]


KINDS = [
    MsgKind.STATUS,
    MsgKind.LOCATION,
    MsgKind.BEACON,
    MsgKind.PING_REQUEST,
    MsgKind.PING_REPLY,
    MsgKind.ELECT,
    MsgKind.STATUS_REQUEST,
]


@pytest.mark.parametrize("kind", KINDS)
def test_round_trip(kind: MsgKind) -> None:
    msg = _msg(kind)
    data = encode(msg, KEY)
    assert len(data) == wire.SIZES[kind]
    assert decode(data, KEY, N) == msg  # the values above are exact at mm, cm/s, 1e-4 rad/s


def test_quantisation_and_clipping() -> None:
    msg = _msg(MsgKind.STATUS, pos=(0.00049, 1e7, -1e7), vel=(1e6, 0.004, -0.006), omega=9.0)
    got = decode(encode(msg, KEY), KEY, N)
    assert got.pos[0] == 0.0 and got.pos[1] == pytest.approx(2147483.647)
    assert got.vel == (327.67, 0.0, -0.01)
    assert got.omega == pytest.approx(3.2767)


def test_sizes_are_the_scenario_defaults() -> None:
    p = ProtocolSection()
    assert wire.SIZES[MsgKind.STATUS] == p.status_bytes
    assert wire.SIZES[MsgKind.LOCATION] == wire.SIZES[MsgKind.BEACON] == p.location_bytes
    assert wire.SIZES[MsgKind.PING_REQUEST] == wire.SIZES[MsgKind.PING_REPLY] == p.ping_bytes
    assert wire.SIZES[MsgKind.ELECT] == ElectionSection().elect_bytes


def test_an_elect_naming_a_uav_outside_the_swarm_is_malformed() -> None:
    data = encode(_msg(MsgKind.ELECT, ref=N), KEY)
    with pytest.raises(RejectError) as exc:
        decode(data, KEY, N)
    assert exc.value.cause == "malformed"


def test_other_key_replay_stale_future_own_are_dropped_and_counted() -> None:
    v = Verifier(KEY, N, own=0, max_age_s=2.0, max_skew_s=2.0)
    good = encode(_msg(MsgKind.STATUS, seq=10), KEY)
    assert v.accept(good, NOW) is not None
    assert v.accept(good, NOW) is None  # the same datagram again
    assert v.accept(encode(_msg(MsgKind.STATUS, seq=11), b"another swarm's key!!"), NOW) is None
    assert v.accept(encode(_msg(MsgKind.STATUS, seq=12, stamp=NOW - 3_000_000), KEY), NOW) is None
    assert v.accept(encode(_msg(MsgKind.STATUS, seq=13, stamp=NOW + 3_000_000), KEY), NOW) is None
    assert v.accept(encode(_msg(MsgKind.STATUS, seq=1, sender=0), KEY), NOW) is None
    assert v.accept(b"\x00" * 10, NOW) is None
    assert v.accept(encode(_msg(MsgKind.STATUS, seq=14, sender=9), KEY), NOW) is None  # n = 4
    future_version = bytearray(encode(_msg(MsgKind.STATUS, seq=15), KEY))
    future_version[2] = 2
    assert v.accept(bytes(future_version), NOW) is None
    assert dict(v.counts) == {
        "accepted": 1,
        "replay": 1,
        "bad_tag": 1,
        "stale": 1,
        "future": 1,
        "own": 1,
        "malformed": 2,
        "version": 1,
    }


def test_replay_window_and_restart() -> None:
    v = Verifier(KEY, N)

    def send(seq: int, stamp: int = NOW) -> bool:
        return v.accept(encode(_msg(MsgKind.BEACON, seq=seq, stamp=stamp), KEY), NOW) is not None

    assert send(100, NOW - 1000)
    assert send(98, NOW - 1100)  # late, within the window, not seen: accepted once
    assert not send(98, NOW - 1100)
    assert not send(100 - wire.REPLAY_WINDOW, NOW - 5000)  # older than the window
    assert send(101, NOW - 900)
    # the sender restarted: sequence 1 again, with a newer time stamp
    assert send(1, NOW - 100)
    assert send(2, NOW - 50)
    assert not send(101, NOW - 900)  # the old session's datagrams are replays now
    assert v.counts["replay"] == 3


def test_mutated_datagrams_never_escape() -> None:
    """10,000 mutations of valid datagrams: each is dropped (counted), none raises."""
    rng = random.Random(6)
    v = Verifier(KEY, N)
    valid = [encode(_msg(k, seq=s), KEY) for s, k in enumerate(KINDS * 4, start=1000)]
    mutated = 0
    for _ in range(10_000):
        original = rng.choice(valid)
        data = bytearray(original)
        op = rng.randrange(5)
        if op == 0:  # flip bits (a bit flipped twice is no mutation: flip again)
            while bytes(data) == original:
                for _ in range(rng.randint(1, 4)):
                    data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif op == 1:  # truncate
            data = data[: rng.randrange(len(data))]
        elif op == 2:  # extend
            data += bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
        elif op == 3:  # a header field replaced
            at = rng.randrange(wire.HEADER.size)
            data[at] = (data[at] + rng.randint(1, 255)) % 256
        else:  # random bytes of a plausible length
            data = bytearray(
                rng.randrange(256) for _ in range(rng.choice([0, 21, 37, 55, 57, 64, 200]))
            )
        mutated += 1
        assert v.accept(bytes(data), NOW) is None
    assert v.counts["accepted"] == 0
    assert sum(v.counts.values()) == mutated
    assert v.counts["bad_tag"] > 0 and v.counts["malformed"] > 0


@given(st.binary(max_size=120))
def test_arbitrary_bytes_are_rejected(data: bytes) -> None:
    v = Verifier(KEY, N)
    assert v.accept(data, NOW) is None
    assert sum(v.counts.values()) == 1


def test_load_key(tmp_path: object) -> None:
    from pathlib import Path

    d = Path(str(tmp_path))
    hexfile = d / "k.hex"
    hexfile.write_text(KEY.hex() + "\n")
    assert wire.load_key(hexfile, env={}) == KEY
    raw = d / "k.raw"
    raw.write_bytes(b"a passphrase that is long enough")
    assert wire.load_key(raw, env={}) == b"a passphrase that is long enough"
    assert wire.load_key(None, env={wire.KEY_ENV: KEY.hex()}) == KEY
    with pytest.raises(InputError, match="no swarm key"):
        wire.load_key(None, env={})
    with pytest.raises(InputError, match="at least 16 bytes"):
        wire.load_key(None, env={wire.KEY_ENV: "abcd"})
    with pytest.raises(InputError, match="cannot read"):
        wire.load_key(d / "missing", env={})
