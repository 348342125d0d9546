"""The Python API in a few calls: run a scenario, read a finished run back.

    import simfc
    res = simfc.run("line", overrides=["flocking.controller=boids"], seed=3)
    res.typed_metrics.NTAD, res.trajectory_frame(), res.pairs_frame(), res.messages_frame()
    simfc.write_run("runs/x", res); again = simfc.load_run("runs/x")

:func:`run` takes a built-in scenario name, a TOML path or a :class:`~simfc.scenario.Scenario`;
``overrides`` are the ``--set`` strings of the command line and ``seed`` replaces
``scenario.seed``. :func:`simfc.simulate_many` runs many at once; :mod:`simfc.loop` steps a run.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from simfc.errors import InputError
from simfc.loop import Observer
from simfc.scenario import Scenario, apply_overrides, load, validate
from simfc.simulation import simulate
from simfc.summary import RunResult


def scenario_of(
    scenario_or_name: str | Path | Scenario,
    overrides: Sequence[str] = (),
    seed: int | None = None,
) -> Scenario:
    """The validated scenario :func:`run` would fly (raises :class:`InputError`)."""
    sets = list(overrides) + ([f"scenario.seed={int(seed)}"] if seed is not None else [])
    if isinstance(scenario_or_name, Scenario):
        if not sets:
            return scenario_or_name
        raw = scenario_or_name.model_dump(mode="json", exclude_none=True)
        return validate(apply_overrides(raw, sets))
    return load(str(scenario_or_name), sets)


def run(
    scenario_or_name: str | Path | Scenario,
    overrides: Sequence[str] = (),
    seed: int | None = None,
    observers: Sequence[Observer] = (),
) -> RunResult:
    """Fly one scenario to the end.

    Args:
        scenario_or_name: a built-in scenario name (``"line"``, ``"circle"``, ``"prototype"``),
            a TOML file, or a :class:`~simfc.scenario.Scenario`.
        overrides: ``"section.key=value"`` strings, as ``simfc run --set``.
        seed: replaces ``scenario.seed``.
        observers: called after every step with a :class:`~simfc.loop.StepView`.

    Raises:
        InputError: on a bad scenario or override.
    """
    return simulate(scenario_of(scenario_or_name, overrides, seed), observers=observers)


def load_run(folder: str | Path) -> RunResult:
    """A run written by ``simfc run`` or :func:`simfc.write_run`, read back.

    Raises:
        InputError: when the folder lacks one of the three files or one does not parse.
    """
    out = Path(folder)
    for name in ("metrics.json", "trajectory.parquet", "scenario.toml"):
        if not (out / name).is_file():
            raise InputError(str(out), f"is not a run folder (no {name})")
    scenario = load(str(out / "scenario.toml"))
    try:
        metrics = json.loads((out / "metrics.json").read_text())
    except json.JSONDecodeError as exc:
        raise InputError(str(out / "metrics.json"), f"is not JSON ({exc.msg})") from None
    table = pq.read_table(out / "trajectory.parquet")
    columns: dict[str, np.ndarray] = {}
    for name in table.column_names:
        col = table.column(name)
        if name == "id":
            columns[name] = np.asarray(col.cast("string").to_pylist(), dtype=object)
        else:
            columns[name] = col.to_numpy()
    return RunResult(scenario=scenario, metrics=metrics, trajectory=columns)
