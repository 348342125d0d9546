"""The field wire format: compact, versioned, signed UDP datagrams (``docs/wire-format.md``).

One datagram is one message: a 21-byte header, a body whose layout depends on the kind, and a
16-byte tag, ``HMAC-SHA256(key, header || body)`` truncated to its first 16 bytes, under the
swarm key (the idea of MAVLink 2 message signing, with a wider tag). All integers are
little-endian.

Header: magic ``b"SF"``, version (1), kind (:class:`~simfc.network.base.MsgKind`), flags
(the sender's phase, :class:`Phase`, in the low 3 bits; bit 3 set once the mission has
started), sender and destination (indices in the scenario's swarm; 0xFFFF: everyone),
sequence number (u32, +1 per datagram of the sender) and time stamp (u64, microseconds since
the UNIX epoch on the sender's clock).

A receiver (:class:`Verifier`) drops, and counts by cause, every datagram that is malformed
(length, magic, kind, sender), of another version, not signed with the swarm key, a replay
(sequence number already seen, or older than the window of :data:`REPLAY_WINDOW` numbers below
the newest accepted from that sender), stale (time stamp older than ``max_age_s``) or from the
future (ahead by more than ``max_skew_s``). A sender that restarts begins again at sequence 1
with a newer time stamp: a sequence number that is not newer is taken as a new session only if
its time stamp is newer than every one accepted from that sender, which no replayed datagram's
can be (within one session, sequence numbers and time stamps grow together); from then on a
datagram stamped before the session began is a replay.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
from collections import Counter
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np

from simfc.errors import InputError
from simfc.network.base import MsgKind

MAGIC = b"SF"
VERSION = 1
HEADER = struct.Struct("<2sBBBHHIQ")
TAG_BYTES = 16
BROADCAST = 0xFFFF
KEY_ENV = "SIMFC_SWARM_KEY"
MIN_KEY_BYTES = 16
REPLAY_WINDOW = 64

# bodies: position in mm and velocity in cm/s (ENU, common frame), omega in 1e-4 rad/s
STATE_BODY = struct.Struct("<3i3h")
STATUS_BODY = struct.Struct("<3i3hh")
ELECT_BODY = struct.Struct("<3i3hH")  # the successor's state and the leader it replaces
PING_SIZE = 64  # the classic ping: 56 data bytes plus an 8-byte ICMP header
PING_BODY = struct.Struct(f"<I{PING_SIZE - HEADER.size - TAG_BYTES - 4}x")

BODIES = {
    MsgKind.STATUS: STATUS_BODY,
    MsgKind.LOCATION: STATE_BODY,
    MsgKind.BEACON: STATE_BODY,
    MsgKind.PING_REQUEST: PING_BODY,
    MsgKind.PING_REPLY: PING_BODY,
    MsgKind.ELECT: ELECT_BODY,
    MsgKind.STATUS_REQUEST: STATE_BODY,  # the asking follower's state
}
SIZES = {kind: HEADER.size + body.size + TAG_BYTES for kind, body in BODIES.items()}

I16 = 32767
I32 = 2**31 - 1
FLAG_MISSION = 0x08


class Phase(IntEnum):
    """What the sender is doing (the low bits of the header's flags)."""

    SETUP = 0  # on the ground: link, mode, arming, take-off
    FLOCKING = 1  # airborne, flying the controller (or, the root, its trajectory)
    HOLD = 2  # airborne, holding position: the leader-silent failsafe
    LANDING = 3


@dataclass(frozen=True)
class Message:
    """One decoded message.

    Attributes:
        kind: the message type. sender, dst: swarm indices (``dst`` :data:`BROADCAST` for all).
        seq: sender's sequence number. stamp_us: sender's clock at sending (us since epoch).
        phase, mission: the sender's :class:`Phase` and whether the mission has started.
        pos, vel: the sender's position (m) and velocity (m/s), ENU in the common frame
            (STATUS, LOCATION, BEACON). omega: turn rate (rad/s, STATUS).
        ref: ping id (PING_REQUEST: its own; PING_REPLY: the request's); ELECT: the index of
            the leader the sender replaces.
    """

    kind: MsgKind
    sender: int
    dst: int = BROADCAST
    seq: int = 0
    stamp_us: int = 0
    phase: Phase = Phase.SETUP
    mission: bool = False
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: float = 0.0
    ref: int = 0


def _fix(x: float, scale: float, limit: int) -> int:
    return int(np.clip(round(x * scale), -limit, limit))


def encode(msg: Message, key: bytes) -> bytes:
    """The signed datagram of ``msg``."""
    flags = int(msg.phase) | (FLAG_MISSION if msg.mission else 0)
    head = HEADER.pack(
        MAGIC, VERSION, int(msg.kind), flags, msg.sender, msg.dst, msg.seq, msg.stamp_us
    )
    if msg.kind in (MsgKind.PING_REQUEST, MsgKind.PING_REPLY):
        body = PING_BODY.pack(msg.ref & 0xFFFFFFFF)
    else:
        pos = [_fix(x, 1000.0, I32) for x in msg.pos]
        vel = [_fix(x, 100.0, I16) for x in msg.vel]
        if msg.kind == MsgKind.STATUS:
            body = STATUS_BODY.pack(*pos, *vel, _fix(msg.omega, 1e4, I16))
        elif msg.kind == MsgKind.ELECT:
            body = ELECT_BODY.pack(*pos, *vel, msg.ref & 0xFFFF)
        else:
            body = STATE_BODY.pack(*pos, *vel)
    data = head + body
    return data + sign(key, data)


def sign(key: bytes, data: bytes) -> bytes:
    """The truncated HMAC-SHA256 tag of ``data``."""
    return hmac.new(key, data, hashlib.sha256).digest()[:TAG_BYTES]


class RejectError(Exception):
    """A datagram that is dropped; ``cause`` names the counter."""

    def __init__(self, cause: str) -> None:
        super().__init__(cause)
        self.cause = cause


def decode(data: bytes, key: bytes, n: int) -> Message:
    """Parse and authenticate a datagram (no replay or age checks: see :class:`Verifier`).

    Raises:
        RejectError: ``malformed``, ``version`` or ``bad_tag``.
    """
    if len(data) < HEADER.size + TAG_BYTES:
        raise RejectError("malformed")
    magic, version, kind_v, flags, sender, dst, seq, stamp = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise RejectError("malformed")
    if version != VERSION:
        raise RejectError("version")
    try:
        kind = MsgKind(kind_v)
    except ValueError:
        raise RejectError("malformed") from None
    body_fmt = BODIES.get(kind)
    if body_fmt is None or len(data) != SIZES[kind]:
        raise RejectError("malformed")
    if not hmac.compare_digest(sign(key, data[:-TAG_BYTES]), data[-TAG_BYTES:]):
        raise RejectError("bad_tag")
    if sender >= n or (dst >= n and dst != BROADCAST) or (flags & 0x07) > max(Phase):
        raise RejectError("malformed")  # signed by the swarm, yet not for this swarm
    fields = body_fmt.unpack_from(data, HEADER.size)
    common = {
        "kind": kind,
        "sender": sender,
        "dst": dst,
        "seq": seq,
        "stamp_us": stamp,
        "phase": Phase(flags & 0x07),
        "mission": bool(flags & FLAG_MISSION),
    }
    if body_fmt is PING_BODY:
        return Message(**common, ref=fields[0])
    pos = (fields[0] / 1000.0, fields[1] / 1000.0, fields[2] / 1000.0)
    vel = (fields[3] / 100.0, fields[4] / 100.0, fields[5] / 100.0)
    omega = fields[6] / 1e4 if kind == MsgKind.STATUS else 0.0
    if kind == MsgKind.ELECT:
        if fields[6] >= n:
            raise RejectError("malformed")
        return Message(**common, pos=pos, vel=vel, ref=fields[6])
    return Message(**common, pos=pos, vel=vel, omega=omega)


@dataclass
class _Stream:
    """Replay state of one sender: the newest sequence number, a bitmap of the window below
    it (bit k: ``top - k`` seen), the newest accepted time stamp, and the time stamp that
    opened the current session (nothing older belongs to it)."""

    top: int
    seen: int
    stamp_us: int
    session_us: int


@dataclass
class Verifier:
    """Accepts datagrams from the swarm, once each, while fresh; counts what it drops.

    Attributes:
        key: the swarm key. n: swarm size. own: this agent's index (its own datagrams, looped
            back by multicast, are dropped and counted as ``own``).
        max_age_s: a time stamp older than this is ``stale``; max_skew_s: one further ahead of
            the receiver's clock is ``future``.
        counts: dropped datagrams per cause, and ``accepted``.
    """

    key: bytes
    n: int
    own: int = -1
    max_age_s: float = 2.0
    max_skew_s: float = 2.0
    counts: Counter[str] = field(default_factory=Counter)
    _streams: dict[int, _Stream] = field(default_factory=dict)

    def accept(self, data: bytes, now_us: int) -> Message | None:
        """The message in ``data`` if it passes every check, else None (counted)."""
        try:
            msg = decode(data, self.key, self.n)
            if msg.sender == self.own:
                raise RejectError("own")
            if msg.stamp_us < now_us - self.max_age_s * 1e6:
                raise RejectError("stale")
            if msg.stamp_us > now_us + self.max_skew_s * 1e6:
                raise RejectError("future")
            self._check_replay(msg)
        except RejectError as exc:
            self.counts[exc.cause] += 1
            return None
        self.counts["accepted"] += 1
        return msg

    def _check_replay(self, msg: Message) -> None:
        st = self._streams.get(msg.sender)
        if st is None:
            # first contact: anything fresh may be a late datagram of the same session
            opened = msg.stamp_us - int(self.max_age_s * 1e6)
            self._streams[msg.sender] = _Stream(msg.seq, 1, msg.stamp_us, opened)
            return
        if msg.stamp_us < st.session_us:
            raise RejectError("replay")  # from a session before the current one
        if msg.seq > st.top:
            shift = msg.seq - st.top
            st.seen = ((st.seen << shift) | 1) & ((1 << REPLAY_WINDOW) - 1)
            st.top = msg.seq
        elif msg.stamp_us > st.stamp_us:
            # not newer by sequence, yet newer than anything accepted: within one session
            # that cannot happen, so the sender restarted (a new session)
            st.top, st.seen, st.session_us = msg.seq, 1, msg.stamp_us
        elif st.top - msg.seq < REPLAY_WINDOW and not st.seen & (1 << (st.top - msg.seq)):
            st.seen |= 1 << (st.top - msg.seq)  # late, but not seen yet
        else:
            raise RejectError("replay")
        st.stamp_us = max(st.stamp_us, msg.stamp_us)


def load_key(path: str | Path | None, env: dict[str, str] | None = None) -> bytes:
    """The swarm key: the file at ``path``, else the ``SIMFC_SWARM_KEY`` environment variable.

    The text is hex (64 hex digits for a 32-byte key) or, if it is not hex, its raw bytes; at
    least 16 bytes are required. ``simfc swarm up`` writes a fresh random key file.

    Raises:
        InputError: no key, an unreadable file, or a key shorter than 16 bytes.
    """
    env = dict(os.environ) if env is None else env
    if path is not None:
        try:
            raw = Path(path).read_bytes().strip()
        except OSError as exc:
            raise InputError("--key-file", f"cannot read {path} ({exc.strerror})") from None
        where = "--key-file"
    elif env.get(KEY_ENV):
        raw = env[KEY_ENV].strip().encode()
        where = KEY_ENV
    else:
        raise InputError("--key-file", f"no swarm key (give --key-file or set {KEY_ENV})")
    try:
        key = bytes.fromhex(raw.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = raw
    if len(key) < MIN_KEY_BYTES:
        raise InputError(where, f"the swarm key must be at least {MIN_KEY_BYTES} bytes")
    return key


def new_key_hex() -> str:
    """A fresh random 32-byte swarm key, as hex."""
    return os.urandom(32).hex()
