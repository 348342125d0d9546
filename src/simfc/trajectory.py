"""Root trajectories: where the root leader should be, how fast it goes and how fast it turns.

A trajectory maps time to the root's horizontal position ``(n, 2)`` (m, east-north), velocity
``(n, 2)`` (m/s) and turn rate omega ``(n,)`` (rad/s, positive counter-clockwise), vectorised over
an array of times. Headings are counter-clockwise from east.

- ``line``: constant velocity along a heading; past its length it keeps going.
- ``circle``: constant speed and angular velocity omega = +-v / R (paper Sec. V-A, eq. (9)'s
  "cruise with constant omega"); past its laps it keeps circling.
- ``waypoints``: straight legs at constant speed; corners are taken at once (omega is 0 on the
  legs); at the last point it hovers.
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
    vel = np.stack([speed * np.cos(phi), speed * np.sin(phi)], axis=-1)
    turn = np.abs(omega * tau) > 1e-9
    safe_w = np.where(turn, omega, 1.0)
    dx = np.where(
        turn, speed * (np.sin(phi) - np.sin(heading)) / safe_w, speed * tau * np.cos(heading)
    )
    dy = np.where(
        turn, speed * (np.cos(heading) - np.cos(phi)) / safe_w, speed * tau * np.sin(heading)
    )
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


def waypoints(points: list[tuple[float, float]], speed_mps: float) -> Trajectory:
    """Straight legs through ``points`` at ``speed_mps``; hovers at the last point."""
    p = np.asarray(points, dtype=np.float64)
    seg = np.diff(p, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 0
    p_start, seg, seg_len = p[:-1][keep], seg[keep], seg_len[keep]
    if len(seg_len) == 0:
        raise InputError("trajectory.waypoints_m", "all waypoints are the same point")
    t0 = np.concatenate([[0.0], np.cumsum(seg_len / speed_mps)])
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    return Trajectory(
        t0=t0,
        p0=np.vstack([p_start, p[-1:]]),
        speed=np.append(np.full(len(seg), speed_mps), 0.0),
        heading0=np.append(heading, heading[-1]),
        omega=np.zeros(len(seg) + 1),
        duration_s=float(t0[-1]),
        length_m=float(seg_len.sum()),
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
        return waypoints(list(section.waypoints_m), section.speed_mps)
    assert section.file is not None
    return track(read_track_csv(section.file))
