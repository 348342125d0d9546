"""Flocking controllers, chosen by name from a small registry.

A controller is one module with one function of the :class:`Controller` signature and one line
here. Entries are ``"module:function"`` strings, imported on first use.
"""

from __future__ import annotations

import importlib

from simfc.controllers.base import Controller, FlockingParams, Observation
from simfc.errors import InputError

_REGISTRY: dict[str, str | Controller] = {
    "simfc": "simfc.controllers.simfc:control",
}


def register(name: str, entry: str | Controller) -> None:
    """Register a controller under ``name`` (a callable or a ``"module:function"`` string)."""
    _REGISTRY[name] = entry


def names() -> list[str]:
    """Registered controller names, sorted."""
    return sorted(_REGISTRY)


def get(name: str) -> Controller:
    """The controller called ``name``.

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
        _REGISTRY[name] = entry
    return entry


__all__ = ["Controller", "FlockingParams", "Observation", "get", "names", "register"]
