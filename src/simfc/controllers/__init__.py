"""Flocking controllers, chosen by name from a small registry.

A controller is one module with a :class:`ControllerSpec` (its control function of the
:class:`Controller` signature, the neighbour radius it needs, the message pattern it uses) and
one line here. Entries are ``"module:attribute"`` strings, imported on first use.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from simfc.controllers.base import Controller, FlockingParams, Observation
from simfc.errors import InputError


def _threat_radius(params: FlockingParams) -> float:
    return (4.0 if params.horizon_s > 0 else 2.0) * params.threat


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller.

    Attributes:
        control: the pure control function.
        neighbor_radius: the radius (m) within which a UAV must know its neighbours, as a
            function of the parameters (SIMFC: twice the threat radius, four times with a
            threat horizon).
        neighbors: which neighbours count: ``"siblings"`` (same leader, the paper's N_i) or
            ``"all"`` (every UAV in range, as boids and Olfati-Saber flock).
        messaging: ``"simfc"`` (Algorithm 2: adaptive leader period, threat-set gating) or
            ``"broadcast"`` (every UAV sends its full state to all its neighbours every
            ``timing.T1_s``, the overhead-blind pattern of the paper's reference [24]).
    """

    control: Controller
    neighbor_radius: Callable[[FlockingParams], float] = _threat_radius
    neighbors: Literal["siblings", "all"] = "siblings"
    messaging: Literal["simfc", "broadcast"] = "simfc"


_REGISTRY: dict[str, str | ControllerSpec] = {
    "simfc": "simfc.controllers.simfc:SPEC",
    "apf-lf": "simfc.controllers.apf_lf:SPEC",
    "boids": "simfc.controllers.boids:SPEC",
    "olfati-saber": "simfc.controllers.olfati_saber:SPEC",
    "vasarhelyi": "simfc.controllers.vasarhelyi:SPEC",
}


def register(name: str, entry: str | ControllerSpec) -> None:
    """Register a controller under ``name`` (a spec or a ``"module:attribute"`` string)."""
    _REGISTRY[name] = entry


def names() -> list[str]:
    """Registered controller names, sorted."""
    return sorted(_REGISTRY)


def spec(name: str) -> ControllerSpec:
    """The spec of controller ``name``.

    Raises:
        InputError: naming the valid controllers, if ``name`` is not registered.
    """
    entry = _REGISTRY.get(name)
    if entry is None:
        raise InputError(
            "flocking.controller", f"unknown controller {name!r} (valid: {', '.join(names())})"
        )
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        entry = getattr(importlib.import_module(module), attr)
        assert isinstance(entry, ControllerSpec)
        _REGISTRY[name] = entry
    return entry


def get(name: str) -> Controller:
    """The control function of controller ``name``."""
    return spec(name).control


__all__ = [
    "Controller",
    "ControllerSpec",
    "FlockingParams",
    "Observation",
    "get",
    "names",
    "register",
    "spec",
]
