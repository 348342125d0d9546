"""Root trajectories: where the root leader should be, how fast it goes and how fast it turns.

A trajectory maps time to the root's horizontal position ``(n, 2)`` (m, east-north), velocity
``(n, 2)`` (m/s) and turn rate omega ``(n,)`` (rad/s, positive counter-clockwise), vectorised over
an array of times. Headings are counter-clockwise from east.

- ``line``: constant velocity along a heading; past its length it keeps going.
- ``circle``: constant speed and angular velocity omega = +-v / R (paper Sec. V-A, eq. (9)'s
  "cruise with constant omega"); past its laps it keeps circling.
- ``waypoints``: straight legs at constant speed joined by arcs at ``turn_rate_dps`` (corners
  taken at once when it is 0; omega is 0 on the legs); at the last point it hovers.
- ``track``: a recorded ``t,x,y`` track (a manually flown root, Sec. V-B) interpolated linearly;
  velocity and omega by central differences; after the last sample it hovers.
"""

from __future__ import annotations

import csv
import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from simfc import plugins
from simfc.errors import InputError
from simfc.limits import MAX_COORD_M, MAX_DURATION_S, MAX_SPEED_MPS
from simfc.scenario import TrajectorySection

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Sample:
    """Trajectory at some times: ``pos (n, 2)`` m, ``vel (n, 2)`` m/s, ``omega (n,)`` rad/s."""

    pos: FloatArray
    vel: FloatArray
    omega: FloatArray


@dataclass(frozen=True)
class Trajectory:
    """A root path as knots of piecewise motion.

    Each segment k starts at time ``t0[k]`` at ``p0[k]`` with speed ``speed[k]``, heading
    ``heading0[k]`` and constant turn rate ``omega[k]`` (a straight leg has omega 0);
    ``turn_rate``, if given, is the omega reported instead (a recorded track moves in straight
    pieces but reports its turns). Lines, circles and waypoint paths are a few segments; a
    recorded track is many. ``duration_s`` is when the path ends; :meth:`sample` extrapolates
    the last segment beyond it.
    """

    t0: FloatArray
    p0: FloatArray
    speed: FloatArray
    heading0: FloatArray
    omega: FloatArray
    duration_s: float
    length_m: float
    turn_rate: FloatArray | None = None

    def sample(self, t: FloatArray | float) -> Sample:
        """Position, velocity and omega at times ``t`` (s from the start)."""
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k = np.clip(np.searchsorted(self.t0, tt, side="right") - 1, 0, len(self.t0) - 1)
        tau = np.maximum(tt - self.t0[k], 0.0)
        s, h, w = self.speed[k], self.heading0[k], self.omega[k]
        pos, vel = arc(self.p0[k], s, h, w, tau)
        reported = w if self.turn_rate is None else self.turn_rate[k]
        return Sample(pos=pos, vel=vel, omega=reported.copy())


def arc(
    p0: FloatArray, speed: FloatArray, heading: FloatArray, omega: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Closed-form motion at constant speed and turn rate (the integral of eq. (9)).

    Args:
        p0: start positions ``(n, 2)`` (m).
        speed: ``(n,)`` m/s. heading: ``(n,)`` rad. omega: ``(n,)`` rad/s. tau: ``(n,)`` s.

    Returns:
        Positions ``(n, 2)`` and velocities ``(n, 2)`` after ``tau``.
    """
    phi = heading + omega * tau
    c_phi, s_phi, c_h, s_h = np.cos(phi), np.sin(phi), np.cos(heading), np.sin(heading)
    vel = np.stack([speed * c_phi, speed * s_phi], axis=-1)
    turn = np.abs(omega * tau) > 1e-9
    safe_w = np.where(turn, omega, 1.0)
    dx = np.where(turn, speed * (s_phi - s_h) / safe_w, speed * tau * c_h)
    dy = np.where(turn, speed * (c_h - c_phi) / safe_w, speed * tau * s_h)
    return p0 + np.stack([dx, dy], axis=-1), vel


def _one(
    t0: float,
    p0: tuple[float, float],
    speed: float,
    heading: float,
    omega: float,
    duration: float,
    length: float,
) -> Trajectory:
    return Trajectory(
        t0=np.array([t0]),
        p0=np.array([p0], dtype=np.float64),
        speed=np.array([speed]),
        heading0=np.array([heading]),
        omega=np.array([omega]),
        duration_s=duration,
        length_m=length,
    )


def line(
    start: tuple[float, float], heading_rad: float, length_m: float, speed_mps: float
) -> Trajectory:
    """A straight line of ``length_m`` at ``speed_mps``."""
    return _one(0.0, start, speed_mps, heading_rad, 0.0, length_m / speed_mps, length_m)


def circle(
    start: tuple[float, float],
    heading_rad: float,
    circumference_m: float,
    speed_mps: float,
    laps: float = 1.0,
    turn: str = "left",
) -> Trajectory:
    """``laps`` times round a circle of ``circumference_m``, starting on ``heading_rad``."""
    radius = circumference_m / (2.0 * math.pi)
    omega = (speed_mps / radius) * (1.0 if turn == "left" else -1.0)
    length = circumference_m * laps
    return _one(0.0, start, speed_mps, heading_rad, omega, length / speed_mps, length)


def waypoints(
    points: list[tuple[float, float]], speed_mps: float, turn_rate_dps: float = 0.0
) -> Trajectory:
    """Straight legs through ``points`` at ``speed_mps``; hovers at the last point.

    With ``turn_rate_dps > 0`` each corner is flown as a circular arc at that turn rate
    (radius ``R = v / omega``), tangent to both legs, so the path turns the way a vehicle
    can and reports its omega (eq. (9) predicts along it); the arc's radius shrinks where
    its tangent points would pass the middle of a leg. The path then passes inside the
    corner points instead of through them; a reversal (a 180 degree corner) has no such arc
    and is turned at once. 0: corners are taken at once.
    """
    p = np.asarray(points, dtype=np.float64)
    seg = np.diff(p, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 0
    p_start, seg, seg_len = p[:-1][keep], seg[keep], seg_len[keep]
    if len(seg_len) == 0:
        raise InputError("trajectory.waypoints_m", "all waypoints are the same point")
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    if turn_rate_dps > 0.0 and len(seg) > 1:
        return _filleted(p_start, seg_len, heading, p[-1], speed_mps, math.radians(turn_rate_dps))
    t0 = np.concatenate([[0.0], np.cumsum(seg_len / speed_mps)])
    return Trajectory(
        t0=t0,
        p0=np.vstack([p_start, p[-1:]]),
        speed=np.append(np.full(len(seg), speed_mps), 0.0),
        heading0=np.append(heading, heading[-1]),
        omega=np.zeros(len(seg) + 1),
        duration_s=float(t0[-1]),
        length_m=float(seg_len.sum()),
    )


def _filleted(
    p_start: FloatArray,
    seg_len: FloatArray,
    heading: FloatArray,
    end: FloatArray,
    speed: float,
    omega_max: float,
) -> Trajectory:
    """Legs joined by tangent arcs: leg, arc, leg, ..., hover (see :func:`waypoints`)."""
    turn = np.angle(np.exp(1j * np.diff(heading)))  # signed corner angles in (-pi, pi]
    half = np.tan(np.abs(turn) / 2.0)
    radius = np.full(len(turn), speed / omega_max)
    # the tangent points may take at most half of each adjacent leg
    room = 0.5 * np.minimum(seg_len[:-1], seg_len[1:])
    cut = np.divide(room, half, out=np.full(len(turn), np.inf), where=half > 1e-12)
    radius = np.where(np.abs(turn) < math.pi - 1e-6, np.minimum(radius, cut), 0.0)
    tangent = radius * half
    before = np.append(0.0, tangent)  # taken off each leg's start
    after = np.append(tangent, 0.0)  # ... and its end
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    leg_start = p_start + direction * before[:, None]
    leg_len = seg_len - before - after
    arc_len = radius * np.abs(turn)
    n_seg = len(seg_len)
    t0, p0, hd, om, lengths = [], [], [], [], []
    t = 0.0
    for k in range(n_seg):  # a few corners: this loop is over the path's pieces, not UAVs
        t0.append(t)
        p0.append(leg_start[k])
        hd.append(heading[k])
        om.append(0.0)
        lengths.append(leg_len[k])
        t += leg_len[k] / speed
        if k < n_seg - 1 and arc_len[k] > 1e-9:
            t0.append(t)
            p0.append(leg_start[k] + direction[k] * leg_len[k])
            hd.append(heading[k])
            om.append(math.copysign(speed / radius[k], turn[k]))
            lengths.append(arc_len[k])
            t += arc_len[k] / speed
    t0.append(t)
    p0.append(end)
    hd.append(heading[-1])
    om.append(0.0)
    m = len(t0)
    return Trajectory(
        t0=np.asarray(t0),
        p0=np.asarray(p0, dtype=np.float64),
        speed=np.append(np.full(m - 1, speed), 0.0),
        heading0=np.asarray(hd),
        omega=np.asarray(om),
        duration_s=t,
        length_m=float(sum(lengths)),
    )


def read_track_csv(path: str | Path) -> FloatArray:
    """Read a recorded track: CSV with a header naming ``t``, ``x``, ``y`` (s, m, m).

    Raises:
        InputError: if the file is missing, malformed, or its times do not increase.
    """
    field = "trajectory.file"
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise InputError(field, f"cannot read {path} ({exc.strerror})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        reason = " ".join(str(exc).split())
        raise InputError(field, f"{path} is not a UTF-8 CSV text file ({reason})") from None
    if not rows or not {"t", "x", "y"} <= set(rows[0]):
        raise InputError(field, f"{path} needs a header with columns t,x,y")
    try:
        data = np.array([[float(r["t"]), float(r["x"]), float(r["y"])] for r in rows])
    except (TypeError, ValueError):
        raise InputError(field, f"{path} has a row that is not three numbers") from None
    if not np.all(np.isfinite(data)):
        raise InputError(field, f"{path} has a value that is not a finite number")
    if len(data) < 2 or np.any(np.diff(data[:, 0]) <= 0):
        raise InputError(field, f"{path} needs at least two rows with increasing times")
    if np.any(np.abs(data[:, 1:]) > MAX_COORD_M):
        raise InputError(field, f"{path} has a position beyond +-{MAX_COORD_M:g} m")
    if data[-1, 0] - data[0, 0] > MAX_DURATION_S:
        raise InputError(field, f"{path} lasts more than {MAX_DURATION_S:g} s")
    step = np.hypot(np.diff(data[:, 1]), np.diff(data[:, 2]))
    fastest = float(np.max(step / np.diff(data[:, 0])))
    if fastest > MAX_SPEED_MPS:
        raise InputError(
            field, f"{path} moves at {fastest:.3g} m/s somewhere, above {MAX_SPEED_MPS:g} m/s"
        )
    return data


def track(data: FloatArray) -> Trajectory:
    """A recorded track ``(n, 3)`` of ``t, x, y``, as straight segments between its samples.

    Positions stay exactly on the recorded points; the reported omega is the heading's rate of
    change between neighbouring segments, so eq. (9) predicts the recorded turns.
    """
    t = data[:, 0] - data[0, 0]
    p = data[:, 1:3]
    d = np.diff(p, axis=0)
    dt = np.diff(t)
    speed = np.hypot(d[:, 0], d[:, 1]) / dt
    raw_heading = np.arctan2(d[:, 1], d[:, 0])
    moving = speed > 0
    # a pause keeps the last heading it had while moving
    idx = np.maximum.accumulate(np.where(moving, np.arange(len(speed)), 0))
    heading = np.unwrap(np.where(moving[idx], raw_heading[idx], 0.0))
    mid = t[:-1] + 0.5 * dt
    turn_rate = np.gradient(heading, mid) if len(mid) > 1 else np.zeros(1)
    return Trajectory(
        t0=t.copy(),
        p0=p.copy(),
        speed=np.append(speed, 0.0),
        heading0=np.append(heading, heading[-1]),
        omega=np.zeros(len(t)),
        duration_s=float(t[-1]),
        length_m=float(np.sum(speed * dt)),
        turn_rate=np.append(turn_rate, 0.0),
    )


Builder = Callable[[TrajectorySection], Trajectory]

_REGISTRY: dict[str, str | Builder] = {}


def register(name: str, builder: str | Builder) -> None:
    """Add trajectory kind ``name``: ``builder(section) -> Trajectory`` (or its
    ``"module:function"`` string), reading the ``[trajectory]`` keys it needs. A package can
    instead declare it in the entry-point group ``simfc.trajectories``, which worker
    processes also see."""
    if name in plugins.BUILTIN_TRAJECTORIES:
        raise ValueError(f"{name!r} is a built-in trajectory kind")
    _REGISTRY[name] = builder
    plugins.registered_trajectories.add(name)


def _builder(kind: str) -> Builder:
    entry = _REGISTRY.get(kind)
    if entry is None:
        entry = plugins.load_entry_points(plugins.TRAJECTORIES).get(kind)
    if entry is None:
        valid = ", ".join(plugins.trajectory_kinds())
        raise InputError("trajectory.kind", f"unknown trajectory kind {kind!r} (valid: {valid})")
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        entry = getattr(importlib.import_module(module), attr)
        _REGISTRY[kind] = entry
    return entry


def build(section: TrajectorySection) -> Trajectory:
    """The trajectory a ``[trajectory]`` section describes."""
    if section.kind not in plugins.BUILTIN_TRAJECTORIES:
        return _builder(section.kind)(section)
    heading = math.radians(section.heading_deg)
    if section.kind == "line":
        assert section.length_m is not None
        return line(section.start_m, heading, section.length_m, section.speed_mps)
    if section.kind == "circle":
        assert section.length_m is not None
        return circle(
            section.start_m,
            heading,
            section.length_m,
            section.speed_mps,
            section.laps,
            section.turn,
        )
    if section.kind == "waypoints":
        assert section.waypoints_m is not None
        return waypoints(list(section.waypoints_m), section.speed_mps, section.turn_rate_dps)
    assert section.file is not None
    return track(read_track_csv(section.file))
