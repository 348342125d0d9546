"""The controller registry: :class:`ControllerSpec`, names, entry points."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from simfc.controllers.base import Controller, FlockingParams
from simfc.errors import InputError


def _threat_radius(params: FlockingParams) -> float:
    # a threat radius widened for the receivers' errors (simfc.separation.threat_radius)
    # widens the neighbour radius by as much, not four times as much: the horizon's reach
    # is a closing speed's, not the receivers'
    from simfc.separation import scheme_radius

    base = min(params.threat, scheme_radius(params.r1))
    return params.threat + (3.0 if params.horizon_s > 0 else 1.0) * base


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller.

    Attributes:
        control: the pure control function.
        neighbor_radius: the radius (m) within which a UAV must know its neighbours, as a
            function of the parameters (SIMFC: twice the threat radius, four times with a
            threat horizon; a radius widened for the receivers' errors adds the widening
            once: ``r_t + 3 min(r_t, r1 + max(r1, 4 m))``).
        neighbors: which neighbours count: ``"siblings"`` (same leader, the paper's N_i) or
            ``"all"`` (every UAV in range, as boids and Olfati-Saber flock).
        messaging: ``"simfc"`` (Algorithm 2: adaptive leader period, threat-set gating) or
            ``"broadcast"`` (every UAV sends its full state to all its neighbours every
            ``timing.T1_s``, the overhead-blind pattern of the paper's reference [24]).
        ranging: how realistic sensing gets the distance to a neighbour or the leader:
            ``"rss"``, SIMFC's (Sec. IV-A): the smoothed RSS range of eqs (11)-(13) below
            ``sensing.rss_fusion_m``, the GNSS one beyond; ``"gnss"``: always from the
            positions the UAVs report (their GNSS fixes, carried to now with their reported
            velocities) and one's own fix, as laws that flock on broadcast states do
            (``docs/baselines.md``).
    """

    control: Controller
    neighbor_radius: Callable[[FlockingParams], float] = _threat_radius
    neighbors: Literal["siblings", "all"] = "siblings"
    messaging: Literal["simfc", "broadcast"] = "simfc"
    ranging: Literal["rss", "gnss"] = "rss"


_REGISTRY: dict[str, str | ControllerSpec] = {
    "simfc": "simfc.controllers.simfc:SPEC",
    "apf-lf": "simfc.controllers.apf_lf:SPEC",
    "boids": "simfc.controllers.boids:SPEC",
    "olfati-saber": "simfc.controllers.olfati_saber:SPEC",
    "vasarhelyi": "simfc.controllers.vasarhelyi:SPEC",
}


ENTRY_POINT_GROUP = "simfc.controllers"


def _discover() -> None:
    from simfc.plugins import load_entry_points

    for name, value in load_entry_points(ENTRY_POINT_GROUP).items():
        _REGISTRY.setdefault(name, value)


def register(name: str, entry: str | ControllerSpec) -> None:
    """Register a controller under ``name`` (a spec or a ``"module:attribute"`` string)."""
    _REGISTRY[name] = entry


def names() -> list[str]:
    """Registered controller names (built-in, registered and from entry points), sorted."""
    _discover()
    return sorted(_REGISTRY)


def spec(name: str) -> ControllerSpec:
    """The spec of controller ``name``.

    Raises:
        InputError: naming the valid controllers, if ``name`` is not registered.
    """
    entry = _REGISTRY.get(name)
    if entry is None:
        _discover()
        entry = _REGISTRY.get(name)
    if entry is None:
        raise InputError(
            "flocking.controller", f"unknown controller {name!r} (valid: {', '.join(names())})"
        )
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        entry = getattr(importlib.import_module(module), attr)
        if not isinstance(entry, ControllerSpec):
            raise InputError(
                "flocking.controller", f"{name!r} ({module}:{attr}) is not a ControllerSpec"
            )
        _REGISTRY[name] = entry
    return entry


def get(name: str) -> Controller:
    """The control function of controller ``name``."""
    return spec(name).control
