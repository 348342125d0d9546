"""Flocking controllers, chosen by name from a small registry.

A controller is one module with a :class:`ControllerSpec` (its control function of the
:class:`Controller` signature, the neighbour radius it needs, the message pattern it uses) and
one line here. Entries are ``"module:attribute"`` strings, imported on first use.

A third-party package adds a controller by name through the entry-point group
``simfc.controllers`` (``my-ctrl = "my_pkg.module:SPEC"``), so pool and Dask workers, fresh
processes that look controllers up by name, find it too. :func:`check_controller` is the
checker the project's tests run on every built-in controller.
"""

from __future__ import annotations

from simfc.controllers.base import Controller, FlockingParams, Observation
from simfc.controllers.checker import check_controller
from simfc.controllers.registry import _REGISTRY as _REGISTRY
from simfc.controllers.registry import (
    ENTRY_POINT_GROUP,
    ControllerSpec,
    get,
    names,
    register,
    spec,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "Controller",
    "ControllerSpec",
    "FlockingParams",
    "Observation",
    "check_controller",
    "get",
    "names",
    "register",
    "spec",
]
