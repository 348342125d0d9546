"""simfc: SIMFC, swarm-intelligence-inspired multi-layer flocking control for UAV networks.

The library behind the ``simfc`` command: validated scenarios (:mod:`simfc.scenario`), the
multi-layer swarm (:mod:`simfc.swarm`), the SIMFC controller (:mod:`simfc.controllers.simfc`),
the step kernel (:mod:`simfc.loop`) and the paper's metrics (:mod:`simfc.metrics`).

In Python (``docs/api.md``)::

    import simfc
    res = simfc.run("line", overrides=["scenario.duration_s=60"], seed=1)
    res.typed_metrics.NTAD, res.trajectory_frame()
"""

from simfc.api import load_run, run
from simfc.controllers.base import FlockingParams, Observation
from simfc.errors import InputError
from simfc.loop import Carry, Sim, StepView
from simfc.results import write_run
from simfc.scenario import Scenario, dump_toml, load
from simfc.simulation import simulate, simulate_batch, simulate_many
from simfc.summary import PairMetrics, RunMetrics, RunResult
from simfc.swarm import Hierarchy, SwarmState, build_hierarchy

__version__ = "0.1.0"

__all__ = [
    "Carry",
    "FlockingParams",
    "Hierarchy",
    "InputError",
    "Observation",
    "PairMetrics",
    "RunMetrics",
    "RunResult",
    "Scenario",
    "Sim",
    "StepView",
    "SwarmState",
    "__version__",
    "build_hierarchy",
    "dump_toml",
    "load",
    "load_run",
    "run",
    "simulate",
    "simulate_batch",
    "simulate_many",
    "write_run",
]
