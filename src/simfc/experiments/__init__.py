"""Experiments: sweeps of many runs over a local process pool or a Dask cluster.

:func:`run_sweep` runs a :class:`SweepSpec` (a base scenario, a grid of overrides, seeds) into a
folder with a resumable SQLite ledger and a Parquet table of results; :func:`run_many` runs any
list of scenarios the same way (the layer ``simfc reproduce`` builds on).
"""

from simfc.experiments.executors import (
    DaskExecutor,
    Executor,
    PoolExecutor,
    SerialExecutor,
    execute,
    make_executor,
)
from simfc.experiments.ledger import Ledger, LedgerRow
from simfc.experiments.sweep import (
    RunItem,
    SweepSpec,
    expand,
    load_sweep,
    parse_sweep,
    run_key,
    run_many,
    run_sweep,
    scenario_key,
)

__all__ = [
    "DaskExecutor",
    "Executor",
    "Ledger",
    "LedgerRow",
    "PoolExecutor",
    "RunItem",
    "SerialExecutor",
    "SweepSpec",
    "execute",
    "expand",
    "load_sweep",
    "make_executor",
    "parse_sweep",
    "run_key",
    "run_many",
    "run_sweep",
    "scenario_key",
]
