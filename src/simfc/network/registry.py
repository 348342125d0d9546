"""The registry of network backends: names, factories, batch factories, entry points."""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from simfc.errors import InputError
from simfc.network.base import Deliveries, FloatArray, NetworkBackend, Transmissions


class BatchNetwork(Protocol):
    """A backend carrying a batch of independent runs at once (global UAV indices)."""

    def step(self, t: float, dt: float, pos: FloatArray, tx: Transmissions) -> Deliveries:
        """As :meth:`NetworkBackend.step`, for every run's UAVs and messages."""
        ...

    def stats_of(self, r: int) -> dict[str, Any]:
        """Run ``r``'s counters: those a single instance carrying run ``r`` alone reports."""
        ...

    def close(self) -> None: ...


Factory = Callable[..., NetworkBackend]
ManyFactory = Callable[..., BatchNetwork]

_REGISTRY: dict[str, str | Factory] = {
    "ideal": "simfc.network.ideal:factory",
    "channel": "simfc.network.channel:factory",
    "ns3": "simfc.network.ns3:factory",
}

_EXTRAS = {"ns3": "pip install 'simfc[ns3]'"}

# backends with process-wide state (ns-3: one simulator per process) run in batches of one
_ALONE: set[str] = {"ns3"}

ENTRY_POINT_GROUP = "simfc.network_backends"

# where a string entry came from, to find the module's ``factory_many``; explicit batch factories
_MODULES: dict[str, str] = {}
_MANY: dict[str, ManyFactory] = {}


def register(
    name: str, entry: str | Factory, many: ManyFactory | None = None, alone: bool = False
) -> None:
    """Register a backend factory under ``name``.

    Args:
        many: its batch factory, if any (a ``"module:factory"`` entry's module may offer one
            as ``factory_many`` instead).
        alone: the backend holds process-wide state and runs one run at a time.
    """
    _REGISTRY[name] = entry
    _MODULES.pop(name, None)
    _MANY.pop(name, None)
    _ALONE.discard(name)
    if many is not None:
        _MANY[name] = many
    if alone:
        _ALONE.add(name)


def _discover() -> None:
    from simfc.plugins import load_entry_points

    for name, value in load_entry_points(ENTRY_POINT_GROUP).items():
        _REGISTRY.setdefault(name, value)


def names() -> list[str]:
    _discover()
    return sorted(_REGISTRY)


def runs_alone(name: str) -> bool:
    """Does backend ``name`` run only in a batch of one (declared in its registry entry)?"""
    return name in _ALONE


def check(name: str) -> None:
    """Raise :class:`InputError` if ``name`` is not a registered backend, or is ``ns3`` and
    its bindings are installed where their loader cannot find them."""
    if name not in _REGISTRY:
        _discover()
    if name not in _REGISTRY:
        raise InputError(
            "network.backend", f"unknown backend {name!r} (valid: {', '.join(names())})"
        )
    if name == "ns3":
        problem = ns3_install_problem()
        if problem is not None:
            raise InputError("network.backend", problem)


def ns3_install_problem() -> str | None:
    """Why the installed ``ns3`` wheel cannot load ns-3, or None (not installed is not this).

    The wheel's loader drops every ns-3 library whose path contains the word "test" (its way
    of skipping ns-3's test libraries), so bindings installed under, say, ``/tmp/test-env``
    load no module at all and fail later with "'ns3' is not a known C++ enum".
    """
    import importlib.util

    try:
        spec = importlib.util.find_spec("ns3")
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    places = list(spec.submodule_search_locations or [])
    if spec.origin:
        places.append(os.path.dirname(spec.origin))
    for place in places:
        if "test" in place:
            return (
                f"the ns3 bindings are installed in {place}, a path containing 'test', and "
                "their loader skips every ns-3 library on such a path; install simfc[ns3] "
                "in an environment whose path has no 'test' in it"
            )
    return None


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
        _MODULES[name] = module
    return entry


def get_many(name: str) -> ManyFactory | None:
    """The batch factory of backend ``name``: its module's ``factory_many``, or the one given
    to :func:`register`; None when it has none."""
    get(name)
    if name in _MANY:
        return _MANY[name]
    module = _MODULES.get(name)
    if module is None:
        return None
    many: ManyFactory | None = getattr(importlib.import_module(module), "factory_many", None)
    return many


def open_batch(
    name: str,
    scenarios: Sequence[Any],
    hierarchies: Sequence[Any],
    rngs: Sequence[np.random.Generator],
) -> BatchNetwork:
    """Backend ``name`` for a batch of runs: its own batch factory, else one instance per run
    behind :class:`~simfc.network.adapter.PerRun`. Each run gets its ``rngs[r]``."""
    many = get_many(name)
    if many is not None:
        return many(list(scenarios), list(hierarchies), list(rngs))
    from simfc.network.adapter import PerRun

    factory = get(name)
    return PerRun(
        [factory(s, h, g) for s, h, g in zip(scenarios, hierarchies, rngs, strict=True)],
        [h.n for h in hierarchies],
    )
