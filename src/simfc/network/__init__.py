"""Network backends, chosen by name: ``ideal``, ``channel`` (default), ``ns3``.

Each entry is a ``"module:factory"`` string imported on first use, so ``import simfc`` never
imports ns-3. A factory is ``factory(scenario, hierarchy, rng) -> NetworkBackend``.

The run loop sees one interface, :class:`BatchNetwork` (global UAV indices over a batch of
runs, :mod:`simfc.batch`), opened by :func:`open_batch`: a backend module's own
``factory_many(scenarios, hierarchies, rngs)`` when it offers one (:func:`get_many`), else one
instance per run behind an adapter (:class:`~simfc.network.adapter.PerRun`). A backend that
holds process-wide state (ns-3) says so in its registry entry (``alone=True``) and always runs
in a batch of one (:func:`runs_alone`).

Third-party backends register by name with :func:`register` or through the entry-point group
``simfc.network_backends`` (an entry ``name = "module:factory"``), so pool and Dask workers
find them too. :func:`check_backend` is the conformance check the project's tests run on every
backend.
"""

from __future__ import annotations

from simfc.network.base import CONTROL_KINDS, Deliveries, MsgKind, NetworkBackend, Transmissions
from simfc.network.checker import check_backend
from simfc.network.registry import (
    ENTRY_POINT_GROUP,
    BatchNetwork,
    check,
    get,
    get_many,
    names,
    ns3_install_problem,
    open_batch,
    register,
    runs_alone,
)

__all__ = [
    "CONTROL_KINDS",
    "ENTRY_POINT_GROUP",
    "BatchNetwork",
    "Deliveries",
    "MsgKind",
    "NetworkBackend",
    "Transmissions",
    "check",
    "check_backend",
    "get",
    "get_many",
    "names",
    "ns3_install_problem",
    "open_batch",
    "register",
    "runs_alone",
]
