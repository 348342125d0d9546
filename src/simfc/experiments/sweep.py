"""Sweeps: a base scenario, a grid of overrides and a list of seeds, run to a ledger and a table.

A sweep file is TOML::

    base = "line"                       # a built-in scenario or a path (relative: to this file)
    seeds = [1, 2, 3]                   # or seeds = 10, meaning 1..10 (default: the base's seed)

    [set]                               # optional: overrides applied to every run
    "scenario.duration_s" = 60

    [grid]                              # dotted scenario keys, each a list of values
    "timing.T22_s" = [3, 5, 8]
    "flocking.controller" = ["simfc", "boids"]

    [[cases]]                           # optional: values that vary together (zipped)
    "timing.T21_s" = 1
    "metrics.interval_s" = 2

The runs are the Cartesian product cases x grid x seeds (Mesa's ``batch_run``). Every key is
checked against the scenario schema and every run's scenario is validated before anything
runs. A run is identified by its key, :func:`run_key`: a hash of the base scenario's text, the
run's overrides and its seed. Finished runs are recorded in ``DIR/ledger.sqlite``
(:mod:`simfc.experiments.ledger`) as each finishes, so the same sweep run again resumes: it does
not redo a finished run. ``DIR/results.parquet`` then holds one row per finished run: ``key``,
one column per grid (and case) key, ``seed``, ``status``, ``error``, ``wall_s`` and the scalar
metrics ``NTAD, NAAD, D_L, min_separation, collisions`` (and ``ACM``, ``NLP`` when runs report
them).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import sys
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from simfc import controllers, network
from simfc import limits as lim
from simfc import scenario as scn
from simfc.errors import InputError
from simfc.experiments.executors import (
    Executor,
    Outcome,
    check_executor_args,
    execute,
    execute_batch,
    make_executor,
)
from simfc.experiments.ledger import LEDGER_NAME, Ledger, LedgerRow
from simfc.results import atomic_file
from simfc.scenario import Scenario

RESULTS_NAME = "results.parquet"
# what a sweep folder holds: the ledger (and SQLite's journals), the table (and its temporary)
SWEEP_FILES = (f"{LEDGER_NAME}", f"{LEDGER_NAME}-*", RESULTS_NAME, f".{RESULTS_NAME}.*.tmp")
SCALAR_METRICS = ("NTAD", "NAAD", "D_L", "min_separation", "collisions")
OPTIONAL_METRICS = ("ACM", "NLP")
KEY_LENGTH = 16  # hex digits of the run key (64 bits)
MAX_RUNS = 1_000_000  # runs of one sweep (cases x grid x seeds): the ledger's and the table's


class SweepSpec(BaseModel):
    """A validated sweep file (see the module docstring).

    ``base`` is a built-in scenario name or a scenario file path; :func:`load_sweep` makes a
    relative path absolute against the sweep file's folder.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: lim.Name | None = None
    base: str
    seeds: list[lim.Seed] | None = None
    set: dict[str, Any] = {}
    grid: dict[str, list[Any]] | None = None
    cases: list[dict[str, Any]] | None = None

    @field_validator("seeds", mode="before")
    @classmethod
    def _seed_count(cls, v: Any) -> Any:
        if isinstance(v, int) and not isinstance(v, bool):
            if not 1 <= v <= MAX_RUNS:
                raise ValueError(f"a seed count must be between 1 and {MAX_RUNS} (got {v})")
            return list(range(1, v + 1))
        return v

    @model_validator(mode="after")
    def _shape(self) -> SweepSpec:
        if self.seeds is not None:
            if not self.seeds:
                raise ValueError("seeds: the list is empty")
            if any(s < 0 for s in self.seeds):
                raise ValueError("seeds: seeds must be >= 0")
            if len(set(self.seeds)) != len(self.seeds):
                raise ValueError("seeds: a seed is listed twice")
        if self.grid is None and self.cases is None:
            raise ValueError("grid: required (a [grid] of dotted keys, or [[cases]])")
        if self.grid is not None and not self.grid:
            raise ValueError("grid: is empty (give at least one key with a list of values)")
        for key, values in (self.grid or {}).items():
            if not values:
                raise ValueError(f"grid.{_q(key)}: the list of values is empty")
        if self.cases is not None and not self.cases:
            raise ValueError("cases: the list is empty")
        for where, value in _values(self):
            if not _all_finite(value):
                raise ValueError(f"{where}: {toml_value(value)} is not a finite number")
        runs = max(1, len(self.cases or [])) * len(self.seeds or [0])
        for values in (self.grid or {}).values():
            runs *= len(values)
        if runs > MAX_RUNS:
            raise ValueError(f"grid: {runs} runs, more than the {MAX_RUNS} a sweep may hold")
        seen: dict[str, str] = {}
        tables = [("set", self.set), *[("cases", c) for c in self.cases or []]]
        tables.append(("grid", dict(self.grid or {})))
        for where, table in tables:
            for key in table:
                if key == "scenario.seed":
                    raise ValueError(f"{where}.{_q(key)}: give seeds with the top-level 'seeds'")
                if seen.get(key, where) != where:
                    raise ValueError(f"{where}.{_q(key)}: also given in [{seen[key]}]")
                seen[key] = where
        return self

    def varying_keys(self) -> list[str]:
        """The keys that vary between runs (case keys, then grid keys), each once."""
        keys: dict[str, None] = {}
        for case in self.cases or []:
            keys.update(dict.fromkeys(case))
        keys.update(dict.fromkeys(self.grid or {}))
        return list(keys)


def _values(spec: SweepSpec) -> Iterator[tuple[str, Any]]:
    """Every value of the sweep file, with where it is (``grid."timing.T22_s"``)."""
    for key, v in spec.set.items():
        yield f"set.{_q(key)}", v
    for k, case in enumerate(spec.cases or []):
        for key, v in case.items():
            yield f"cases.{k}.{_q(key)}", v
    for key, values in (spec.grid or {}).items():
        for v in values:
            yield f"grid.{_q(key)}", v


def _all_finite(v: Any) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, list | tuple):
        return all(_all_finite(x) for x in v)
    if isinstance(v, dict):
        return all(_all_finite(x) for x in v.values())
    return True


def _q(key: str) -> str:
    return f'"{key}"' if "." in key else key


def _loc(loc: tuple[int | str, ...]) -> str:
    return ".".join(_q(str(p)) for p in loc)


def parse_sweep(text: str, source: str = "sweep", folder: Path | None = None) -> SweepSpec:
    """Parse and validate a sweep file's text; a relative ``base`` path resolves in ``folder``.

    Raises:
        InputError: one line naming the field and the reason.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, f"not valid TOML ({exc})") from None
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key (valid: base, seeds, set, grid, cases, name)"
        elif err["type"] == "missing":
            msg = "required key is missing"
        elif err["loc"][:1] == ("grid",) and err["type"] == "list_type":
            msg = "must be a list of values"
        loc = _loc(tuple(err["loc"]))
        if not loc:  # a whole-file check: its message starts with the field
            loc, _, msg = msg.partition(": ") if ": " in msg else (source, "", msg)
        raise InputError(loc, msg) from None
    base = Path(spec.base)
    if folder is not None and not base.is_absolute() and (folder / base).is_file():
        spec = spec.model_copy(update={"base": str((folder / base).resolve())})
    return spec


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (see :func:`parse_sweep`)."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(
            str(p), f"cannot be read ({getattr(exc, 'strerror', None) or exc})"
        ) from None
    return parse_sweep(text, str(p), p.resolve().parent)


# --------------------------------------------------------------------------- expansion


@dataclass(frozen=True)
class RunItem:
    """One run of a sweep.

    Attributes:
        key: the run key (:func:`run_key`).
        scenario: the run's validated scenario (seed included).
        overrides: every override of the run, dotted key to value (the ledger's record).
        params: the overrides that vary across the sweep (the table's columns).
        seed: the run's seed.
    """

    key: str
    scenario: Scenario
    overrides: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0


def toml_value(v: Any) -> str:
    """A value as one line of TOML, the form ``--set key=value`` parses."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return (
            "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
        )
    raise InputError("sweep", f"cannot use {v!r} as a scenario value")


def run_key(base_text: str, overrides: dict[str, Any], seed: int) -> str:
    """The stable key of a run: a hash of the base text, the overrides (sorted) and the seed."""
    h = hashlib.sha256()
    h.update(base_text.encode())
    h.update(b"\0")
    h.update(json.dumps(sorted(overrides.items()), separators=(",", ":")).encode())
    h.update(b"\0")
    h.update(str(int(seed)).encode())
    return h.hexdigest()[:KEY_LENGTH]


def scenario_key(scenario: Scenario) -> str:
    """The key of a run given as a whole scenario: a hash of its resolved TOML."""
    return run_key(scn.dump_toml(scenario), {}, scenario.scenario.seed)


def base_text(base: str) -> str:
    """The text of the base scenario (a built-in's, or the file's)."""
    path = Path(base)
    if base in scn.builtin_names() and not path.is_file():
        return scn.builtin_text(base)
    return path.read_text()


def _check_keys(keys: Sequence[str], where: str) -> None:
    for key in keys:
        try:
            scn.apply_overrides({}, [f"{key}=0"])
        except InputError as exc:
            reason = exc.reason.replace(f"unknown key {key!r}", "not a key of the scenario schema")
            raise InputError(f"{where}.{_q(key)}", reason) from None


def _label(overrides: dict[str, Any], seed: int) -> str:
    parts = [f"{k}={toml_value(v)}" for k, v in overrides.items()]
    return ", ".join([*parts, f"seed={seed}"])


def expand(spec: SweepSpec) -> list[RunItem]:
    """Every run of the sweep, validated, in order: cases, then grid (last key fastest), seeds.

    Raises:
        InputError: an unknown key, or a run whose scenario does not validate (the message
            names the run).
    """
    _check_keys(list(spec.set), "set")
    for case in spec.cases or []:
        _check_keys(list(case), "cases")
    grid = dict(spec.grid or {})
    _check_keys(list(grid), "grid")
    try:
        base_seed = scn.load(spec.base).scenario.seed
    except InputError as exc:  # the base file's own field, named with the file
        if exc.field == "scenario":
            raise InputError("base", exc.reason) from None
        raise InputError("base", f"{spec.base} is not a valid scenario: {exc}") from None
    text = base_text(spec.base)
    seeds = spec.seeds if spec.seeds is not None else [base_seed]
    items: list[RunItem] = []
    seen: set[str] = set()
    checked: set[tuple[str, str]] = set()
    checked_memory: set[str] = set()
    for case in spec.cases or [{}]:
        for values in itertools.product(*grid.values()):
            params = {**case, **dict(zip(grid, values, strict=True))}
            overrides = {**spec.set, **params}
            for seed in seeds:
                key = run_key(text, overrides, seed)
                if key in seen:
                    continue
                seen.add(key)
                sets = [f"{k}={toml_value(v)}" for k, v in overrides.items()]
                try:
                    sc = scn.load(spec.base, [*sets, f"scenario.seed={seed}"])
                    names = (sc.flocking.controller, sc.network.backend)
                    if names not in checked:
                        controllers.spec(names[0])
                        network.check(names[1])
                        checked.add(names)
                    size = (lim.swarm_size(sc.swarm), sc.scenario.duration_s, sc.metrics)
                    size_key = repr(size) + sc.trajectory.model_dump_json()
                    if size_key not in checked_memory:
                        lim.check_memory(sc)
                        checked_memory.add(size_key)
                except InputError as exc:
                    raise InputError(
                        exc.field, f"{exc.reason} (in the run {_label(overrides, seed)})"
                    ) from None
                items.append(RunItem(key, sc, overrides, params, seed))
    return items


# --------------------------------------------------------------------------- running


def _as_item(x: RunItem | Scenario) -> RunItem:
    if isinstance(x, RunItem):
        return x
    return RunItem(scenario_key(x), x, {}, {}, x.scenario.seed)


def _progress(total: int, already: int, description: str) -> Any:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(
        TextColumn("[bold]sweep[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("done {task.fields[done]}, failed {task.fields[failed]}"),
        TextColumn("elapsed"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
    )
    if already:
        bar.console.print(f"resuming: {already} runs already finished, {total} to run")
    bar.console.print(f"running {total} runs on {description}")
    return bar


def run_many(
    items: Sequence[RunItem | Scenario],
    out_dir: str | Path,
    workers: int | None = None,
    dask_address: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    executor: Executor | None = None,
    batch_size: int = 1,
) -> pa.Table:
    """Run every item not yet finished in ``out_dir``'s ledger; return (and write) the table.

    Args:
        items: runs (or whole scenarios, keyed by :func:`scenario_key`); duplicate keys run once.
        out_dir: the sweep folder (``ledger.sqlite``, ``results.parquet``).
        workers: local processes (default: all cores; 1: serially in this process).
        dask_address: a Dask scheduler (``tcp://HOST:PORT``) instead of the local pool.
        progress: show a progress bar on stderr.
        retry_failed: run again the runs the ledger records as failed.
        executor: use this executor instead of making one from ``workers``/``dask_address``.
        batch_size: run up to this many compatible runs as one vectorised state per task
            (:func:`simfc.simulation.simulate_batch`: the same numbers, much less overhead for
            small swarms); 1 runs each on its own.

    Returns:
        The results table: one row per finished item, in the order of ``items``.
    """
    own = None  # an executor made here, closed here
    if executor is None:
        check_executor_args(workers, dask_address)  # before anything is written
        if dask_address is not None:  # an unreachable scheduler fails before it, too
            own = make_executor(workers, dask_address)
    out = Path(out_dir)
    runs: dict[str, RunItem] = {}
    for x in items:
        it = _as_item(x)
        runs.setdefault(it.key, it)
    order = list(runs)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with Ledger(out / LEDGER_NAME) as ledger:
            status = ledger.statuses()
            todo = [
                runs[k]
                for k in order
                if k not in status or (retry_failed and status[k] == "failed")
            ]
            if not todo and progress:
                print(f"all {len(order)} runs already finished in {out}", file=sys.stderr)
            if todo:
                if executor is None and own is None:
                    own = make_executor(workers, dask_address)
                ex = executor if executor is not None else own
                assert ex is not None
                _execute(ledger, ex, todo, len(order) - len(todo), progress, batch_size)
            rows = ledger.rows(order)
    finally:
        if own is not None:
            own.close()
    table = results_table(rows, runs)
    write_table(table, out / RESULTS_NAME)
    return table


def _batches(todo: list[RunItem], batch_size: int, workers: int) -> list[list[int]]:
    """Indices of ``todo`` in tasks: compatible runs together, at most ``batch_size`` each, cut
    finely enough to keep every worker busy, the costliest first (longest-first scheduling)."""
    if batch_size <= 1:
        return [[i] for i in range(len(todo))]
    from simfc.simulation import batch_groups
    from simfc.swarm import hierarchy_of
    from simfc.world import steps

    groups = batch_groups([it.scenario for it in todo])
    size = max(1, min(batch_size, -(-len(todo) // max(1, 2 * workers))))
    tasks = [g[k : k + size] for g in groups for k in range(0, len(g), size)]

    def cost(task: list[int]) -> int:
        return sum(steps(todo[i].scenario) * hierarchy_of(todo[i].scenario).n for i in task)

    return sorted(tasks, key=cost, reverse=True)


def _execute(
    ledger: Ledger,
    ex: Executor,
    todo: list[RunItem],
    already: int,
    progress: bool,
    batch_size: int = 1,
) -> None:
    bar = _progress(len(todo), already, ex.description) if progress else None
    counts = {"done": 0, "failed": 0}
    task = None
    if bar is not None:
        bar.start()
        task = bar.add_task("runs", total=len(todo), done=0, failed=0)
    tasks = _batches(todo, batch_size, getattr(ex, "workers", 2))
    outcomes: Iterator[tuple[int, Any]]
    try:
        if batch_size <= 1:
            stream = ex.run(execute, [it.scenario for it in todo], [it.key for it in todo])
            outcomes = ((i, [o] if not isinstance(o, BaseException) else o) for i, o in stream)
        else:
            outcomes = ex.run(
                execute_batch,
                [[todo[i].scenario for i in t] for t in tasks],
                ["+".join(todo[i].key for i in t) for t in tasks],
            )
        for k, result in outcomes:
            members = [k] if batch_size <= 1 else tasks[k]
            if bar is not None:
                bar.advance(task, len(members))
            if isinstance(result, BaseException):
                continue  # lost to the executor, not failed: the next resume runs it again
            for i, outcome in zip(members, result, strict=True):
                _record(ledger, todo[i], outcome)
                counts[outcome["status"]] += 1
            if bar is not None:
                bar.update(task, done=counts["done"], failed=counts["failed"])
    finally:
        if bar is not None:
            bar.stop()


def _record(ledger: Ledger, item: RunItem, outcome: Outcome) -> None:
    ledger.record(
        LedgerRow(
            key=item.key,
            overrides=item.overrides,
            seed=item.seed,
            status="done" if outcome["status"] == "done" else "failed",
            error=outcome["error"],
            traceback=outcome["traceback"],
            wall_s=outcome["wall_s"],
            metrics=outcome["metrics"],
        )
    )


def _column(values: list[Any]) -> pa.Array:
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())


def results_table(rows: Sequence[LedgerRow], runs: dict[str, RunItem]) -> pa.Table:
    """The results table of finished ``rows`` (see the module docstring for the columns)."""
    params: dict[str, None] = {}
    for it in runs.values():
        params.update(dict.fromkeys(it.params))
    metrics = [r.metrics_dict() or {} for r in rows]
    names = list(SCALAR_METRICS) + [m for m in OPTIONAL_METRICS if any(m in x for x in metrics)]
    cols: dict[str, pa.Array] = {"key": pa.array([r.key for r in rows], type=pa.string())}
    for p in params:
        cols[p] = _column([runs[r.key].params.get(p) if r.key in runs else None for r in rows])
    cols["seed"] = pa.array([r.seed for r in rows], type=pa.int64())
    cols["status"] = pa.array([r.status for r in rows], type=pa.string())
    cols["error"] = pa.array([r.error for r in rows], type=pa.string())
    cols["wall_s"] = pa.array([r.wall_s for r in rows], type=pa.float64())
    for name in names:
        kind = pa.int64() if name in ("collisions", "NLP") else pa.float64()
        vals = [x.get(name) for x in metrics]
        if kind == pa.int64() and any(isinstance(v, float) for v in vals):
            kind = pa.float64()
        cols[name] = pa.array(vals, type=kind)
    return pa.table(cols)


def write_table(table: pa.Table, path: Path) -> None:
    """Write ``table`` as Parquet atomically (a temporary file renamed into place)."""
    with atomic_file(path) as tmp:
        pq.write_table(table, tmp)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    workers: int | None = None,
    dask_address: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
) -> pa.Table:
    """Expand ``spec`` and run it into ``out_dir`` (see :func:`run_many`); returns the table."""
    items = expand(spec)
    return run_many(
        items,
        out_dir,
        workers=workers,
        dask_address=dask_address,
        progress=progress,
        retry_failed=retry_failed,
    )
