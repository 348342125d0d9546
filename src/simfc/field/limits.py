"""The autopilot's own limits against what the scenario needs.

An autopilot caps the velocity a companion commands: ArduPilot Copter limits GUIDED velocity
control to ``WPNAV_SPEED`` (1000 cm/s by default), climbs to ``WPNAV_SPEED_UP`` and descents
to ``WPNAV_SPEED_DN``; PX4 to ``MPC_XY_VEL_MAX`` (12 m/s), ``MPC_Z_VEL_MAX_UP`` and
``MPC_Z_VEL_MAX_DN``. A swarm whose root cruises at the cap has followers that can never
catch up once they fall behind (the 9-UAV line: every vehicle topped out at 10.34 m/s).

:func:`judge` compares the values read from the vehicle (PARAM_REQUEST_READ) with the
scenario's needs, one :class:`LimitCheck` per parameter:

- horizontal cap below the root's cruise speed (the trajectory's fastest leg): ``refuse``
  (the mission cannot be flown; the agent exits with status 2 before arming);
- horizontal cap below the scenario's ``flocking.v_max_mps``: ``warn`` (followers that fall
  behind catch up more slowly than the simulator's);
- climb or descent cap below the altitude hold's largest command (``v_max / 2``, as
  :func:`simfc.dynamics.step`), acceleration cap below ``vehicle.a_max_mps2``: ``note`` (logged
  as an event only: they slow the take-off and landing and the turns, not the formation; the
  stock defaults of both autopilots are below the prototype scenario's here).

With ``--set-vehicle-limits`` the agent raises every parameter below its need to the need
(PARAM_SET, rounded up to the parameter's unit) and puts the old values back at the end of
the flight (:func:`raised_values`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from simfc.field.autopilot import Autopilot, LimitKind, LimitParam
from simfc.scenario import Scenario
from simfc.world import World

Verdict = Literal["ok", "note", "warn", "refuse", "unknown"]


@dataclass(frozen=True)
class LimitCheck:
    """One parameter read from the vehicle against the scenario's need.

    Attributes:
        param: the parameter. value: as read (its own unit; None: the vehicle did not answer).
        need_si: what the scenario needs (m/s or m/s^2). hard_si: below this the mission cannot
            be flown (only the horizontal cap has one: the root's cruise speed; else 0).
        verdict: ``ok``, ``warn``, ``refuse`` or ``unknown`` (not read).
    """

    param: LimitParam
    value: float | None
    need_si: float
    hard_si: float
    verdict: Verdict

    @property
    def value_si(self) -> float | None:
        return None if self.value is None else self.value * self.param.to_si

    def describe(self) -> str:
        unit = "m/s^2" if self.param.kind == "accel" else "m/s"
        if self.value_si is None:
            return f"{self.param.name} could not be read"
        what = {
            "xy": "the root's cruise speed" if self.verdict == "refuse" else "flocking.v_max_mps",
            "up": "the altitude hold's climb (v_max / 2)",
            "down": "the altitude hold's descent (v_max / 2)",
            "accel": "vehicle.a_max_mps2",
        }[self.param.kind]
        need = self.hard_si if self.verdict == "refuse" else self.need_si
        return (
            f"{self.param.name} = {self.value:g} ({self.value_si:.2f} {unit}) is below "
            f"{what}, {need:.2f} {unit}"
        )


def needs(sc: Scenario, world: World) -> dict[LimitKind, tuple[float, float]]:
    """``kind -> (need, hard need)`` in m/s (m/s^2 for ``accel``)."""
    v_max = sc.flocking.v_max_mps
    cruise = float(np.max(world.trajectory.speed)) if len(world.trajectory.speed) else 0.0
    return {
        "xy": (max(v_max, cruise), cruise),
        "up": (0.5 * v_max, 0.0),
        "down": (0.5 * v_max, 0.0),
        "accel": (sc.vehicle.a_max_mps2, 0.0),
    }


def judge(
    autopilot: Autopilot, values: dict[str, float | None], sc: Scenario, world: World
) -> list[LimitCheck]:
    """The checks of ``autopilot``'s limit parameters read as ``values``."""
    need = needs(sc, world)
    out = []
    for p in autopilot.limits:
        value = values.get(p.name)
        want, hard = need[p.kind]
        verdict: Verdict
        if value is None:
            verdict = "unknown"
        elif value * p.to_si + 1e-9 < hard:
            verdict = "refuse"
        elif value * p.to_si + 1e-9 < want:
            verdict = "warn" if p.kind == "xy" else "note"
        else:
            verdict = "ok"
        out.append(LimitCheck(p, value, want, hard, verdict))
    return out


def raised_values(checks: list[LimitCheck]) -> dict[str, float]:
    """The new value (in the parameter's unit) of every parameter below its need."""
    out: dict[str, float] = {}
    for c in checks:
        if c.verdict in ("note", "warn", "refuse"):
            out[c.param.name] = math.ceil(c.need_si / c.param.to_si - 1e-9)
    return out
