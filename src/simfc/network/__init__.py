"""Network backends, chosen by name: ``ideal``, ``channel`` (default), ``ns3``.

Each entry is a ``"module:factory"`` string imported on first use, so ``import simfc`` never
imports ns-3. A factory is ``factory(scenario, hierarchy, rng) -> NetworkBackend``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from simfc.errors import InputError
from simfc.network.base import (
    CONTROL_KINDS,
    Deliveries,
    MsgKind,
    NetworkBackend,
    Transmissions,
)

Factory = Callable[..., NetworkBackend]

_REGISTRY: dict[str, str | Factory] = {
    "ideal": "simfc.network.ideal:factory",
    "channel": "simfc.network.channel:factory",
    "ns3": "simfc.network.ns3:factory",
}

_EXTRAS = {"ns3": "pip install 'simfc[ns3]'"}


def register(name: str, entry: str | Factory) -> None:
    """Register a backend factory under ``name``."""
    _REGISTRY[name] = entry


def names() -> list[str]:
    return sorted(_REGISTRY)


def check(name: str) -> None:
    """Raise :class:`InputError` if ``name`` is not a registered backend."""
    if name not in _REGISTRY:
        raise InputError(
            "network.backend", f"unknown backend {name!r} (valid: {', '.join(names())})"
        )


def get(name: str) -> Factory:
    """The factory of backend ``name``; a missing optional dependency is a one-line error."""
    check(name)
    entry = _REGISTRY[name]
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        try:
            mod: Any = importlib.import_module(module)
        except ImportError as exc:
            hint = _EXTRAS.get(name)
            if hint is None:
                raise
            raise InputError(
                "network.backend",
                f"the {name!r} backend needs an optional "
                f"dependency ({exc.name or exc}); install it with: {hint}",
            ) from None
        entry = getattr(mod, attr)
        _REGISTRY[name] = entry
    return entry


__all__ = [
    "CONTROL_KINDS",
    "Deliveries",
    "MsgKind",
    "NetworkBackend",
    "Transmissions",
    "check",
    "get",
    "names",
    "register",
]
