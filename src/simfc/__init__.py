"""simfc: SIMFC, swarm-intelligence-inspired multi-layer flocking control for UAV networks.

The library behind the ``simfc`` command: validated scenarios (:mod:`simfc.scenario`), the
multi-layer swarm (:mod:`simfc.swarm`), the SIMFC controller (:mod:`simfc.controllers.simfc`),
the run loop (:mod:`simfc.simulation`) and the paper's metrics (:mod:`simfc.metrics`).
"""

from simfc.controllers.base import FlockingParams, Observation
from simfc.errors import InputError
from simfc.results import write_run
from simfc.scenario import Scenario, dump_toml, load
from simfc.simulation import simulate
from simfc.summary import RunResult
from simfc.swarm import Hierarchy, SwarmState, build_hierarchy

__version__ = "0.1.0"

__all__ = [
    "FlockingParams",
    "Hierarchy",
    "InputError",
    "Observation",
    "RunResult",
    "Scenario",
    "SwarmState",
    "__version__",
    "build_hierarchy",
    "dump_toml",
    "load",
    "simulate",
    "write_run",
]
