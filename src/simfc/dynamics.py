"""Vehicle dynamics and energy: how a UAV flies the velocity it is told to fly.

Each vehicle's autopilot tracks the commanded horizontal ground velocity (it measures ground
velocity by GNSS, so a steady wind is compensated) as a first-order lag with time constant
``tau_s`` and an acceleration limit ``a_max_mps2``; the altitude is held at the layer's by a
proportional loop. A gust's change over the step is a disturbance the autopilot has not seen
yet: it enters the ground velocity at once and is worked off with the same lag. The flown speed
never exceeds ``v_max`` (the vehicle's limit). Positions integrate by the trapezoid rule.

Energy is eq. (10), ``E = (v_hat + v)(m g + f_d) d / (v eta)``, accumulated per step with
``d = v dt``, so ``dE = (v_hat + v)(m g + f_d) dt / eta``: ``v`` the ground speed, ``f_d`` the
drag ``0.5 rho C_d A |v - w|^2`` on the air-relative speed, ``v_hat`` the hover induced velocity
``sqrt(m g / (2 rho A_rotor))``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from simfc.scenario import VehicleSection
from simfc.vec import dot_rows, norm_rows

FloatArray = NDArray[np.float64]
G = 9.80665


def clip_norm(v: FloatArray, limit: float) -> FloatArray:
    """Scale the rows of ``v`` whose norm exceeds ``limit`` down to ``limit``."""
    n2 = dot_rows(v, v)
    over = n2 > limit * limit
    if not np.any(over):
        return v
    out = v.copy()
    out[over] *= (limit / np.sqrt(n2[over]))[:, None]
    return out


def step(
    vehicle: VehicleSection,
    v_max: float,
    pos: FloatArray,
    vel: FloatArray,
    v_cmd: FloatArray,
    z_ref: FloatArray,
    gust_change: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray]:
    """Advance positions and velocities ``(n, 3)`` by ``dt`` toward ``v_cmd`` (horizontal).

    Args:
        vehicle: the vehicle parameters. v_max: speed limit (m/s).
        pos, vel: current state ``(n, 3)``. v_cmd: commanded velocity ``(n, 3)``; its vertical
            part is added to the altitude hold toward ``z_ref`` ``(n,)`` (a vertical
            command of v m/s holds the UAV ``v / altitude_gain_per_s`` m off its layer).
        gust_change: change of the horizontal gust over the step ``(n, 2)`` (m/s).
        dt: step (s).
    """
    target = np.empty_like(v_cmd)
    target[:, :2] = v_cmd[:, :2]
    target[:, 2] = np.clip(
        vehicle.altitude_gain_per_s * (z_ref - pos[:, 2]) + v_cmd[:, 2], -0.5 * v_max, 0.5 * v_max
    )
    target = clip_norm(target, v_max)
    k = min(1.0, dt / vehicle.tau_s)
    dv = clip_norm((target - vel) * k, vehicle.a_max_mps2 * dt)
    new_vel = vel + dv
    new_vel[:, :2] += gust_change
    new_vel = clip_norm(new_vel, v_max)
    new_pos = pos + 0.5 * dt * (vel + new_vel)
    return new_pos, new_vel


def induced_velocity(vehicle: VehicleSection) -> float:
    """Hover induced velocity ``sqrt(m g / (2 rho A))`` (m/s), momentum theory."""
    return math.sqrt(
        vehicle.mass_kg * G / (2.0 * vehicle.air_density_kgpm3 * vehicle.rotor_area_m2)
    )


def energy_step(
    vehicle: VehicleSection, vel: FloatArray, wind: FloatArray, dt: float
) -> FloatArray:
    """Energy ``(n,)`` (J) used over ``dt`` at ground velocity ``vel`` in ``wind`` ``(n, 2)``,
    eq. (10) with ``d = |v| dt``."""
    air = vel[:, :2] - wind
    f_d = 0.5 * vehicle.air_density_kgpm3 * vehicle.drag_area_m2 * dot_rows(air, air)
    speed = norm_rows(vel)
    v_hat = induced_velocity(vehicle)
    return (v_hat + speed) * (vehicle.mass_kg * G + f_d) * dt / vehicle.efficiency


def turn_rate(
    old_vel: FloatArray, new_vel: FloatArray, omega: FloatArray, dt: float, smoothing_s: float = 2.0
) -> FloatArray:
    """Smoothed turn rate ``(n,)`` (rad/s) from the change of horizontal heading over ``dt``.

    The raw rate is ``wrap(heading_new - heading_old) / dt`` (0 for a UAV barely moving); an
    EWMA with time constant ``smoothing_s`` keeps gust noise out of the omega that eq. (9) uses.
    """
    cross = old_vel[:, 0] * new_vel[:, 1] - old_vel[:, 1] * new_vel[:, 0]
    dot = old_vel[:, 0] * new_vel[:, 0] + old_vel[:, 1] * new_vel[:, 1]
    raw = np.arctan2(cross, dot) / dt
    moving = (np.hypot(old_vel[:, 0], old_vel[:, 1]) > 0.1) & (
        np.hypot(new_vel[:, 0], new_vel[:, 1]) > 0.1
    )
    raw = np.where(moving, raw, 0.0)
    w = min(1.0, dt / smoothing_s)
    return (1.0 - w) * omega + w * raw
