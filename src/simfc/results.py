"""Run output: ``metrics.json``, ``trajectory.parquet`` and the resolved ``scenario.toml``.

Two optional files serve the replay (``simfc view``, ``docs/viewer.md``) and change nothing in
the three above: ``broadcasts.parquet`` (``t, id``: every leader status broadcast, the control
tick that sent it and the leader) and ``leader_age.parquet`` (``t, id, leader_age``: at every
recorded sample, the age of the leader state each follower holds, s). Readers must not need them.

A run is written into a temporary folder beside the destination and renamed into place at the
end, so a failed or interrupted run leaves no half-written folder; in an existing run folder
each file is replaced by an atomic rename once all of the new ones are complete, and nothing
else is touched (the folder itself was checked first: :mod:`simfc.outdir`). ``metrics.json``
is written with sorted keys and NaN as ``null``, so the same scenario and seed give
byte-identical files.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from simfc.scenario import dump_toml
from simfc.summary import TRAJECTORY_COLUMNS, RunResult

RUN_FILES = ("metrics.json", "scenario.toml", "trajectory.parquet")  # what a run folder holds
BROADCAST_COLUMNS = ("t", "id")
LEADER_AGE_COLUMNS = ("t", "id", "leader_age")


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def metrics_json(metrics: dict[str, Any]) -> str:
    """Canonical JSON text of a metrics dict (sorted keys, no NaN)."""
    return json.dumps(_finite(metrics), indent=2, sort_keys=True, allow_nan=False) + "\n"


def trajectory_table(
    columns: dict[str, np.ndarray], names: tuple[str, ...] = TRAJECTORY_COLUMNS
) -> pa.Table:
    """The trajectory columns (or ``names`` of another run table) as an Arrow table with the
    documented schema: ``id`` dictionary-encoded, every other column float64."""
    arrays = {
        name: pa.array(np.asarray(columns[name], dtype=np.float64))
        for name in names
        if name != "id"
    }
    arrays["id"] = pa.array(list(columns["id"]), type=pa.string()).dictionary_encode()
    return pa.table({name: arrays[name] for name in names})


@contextmanager
def atomic_dir(out: Path) -> Iterator[Path]:
    """Yield a temporary folder whose files become ``out``'s only if the block finishes.

    A new ``out`` is the temporary folder renamed into place (all or nothing). An existing
    ``out`` (a folder :func:`simfc.outdir.check_out_dir` accepted) keeps its place: each file is
    replaced on its own by an atomic rename, ``metrics.json`` last, and nothing else in it is
    renamed or deleted.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)
    try:
        yield tmp
        if out.is_dir() and not out.is_symlink():
            names = sorted(os.listdir(tmp), key=lambda name: (name == "metrics.json", name))
            for name in names:
                os.replace(tmp / name, out / name)
            tmp.rmdir()
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` that replaces ``path`` only if the block
    finishes (a reader never sees half a file; a failed write leaves nothing behind)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_run(out: Path, result: RunResult) -> Path:
    """Write a run's three files (and the optional replay files) into ``out`` atomically;
    returns ``out``."""
    with atomic_dir(out) as tmp:
        (tmp / "metrics.json").write_text(metrics_json(result.metrics))
        pq.write_table(trajectory_table(result.trajectory), tmp / "trajectory.parquet")
        if result.broadcasts is not None:
            table = trajectory_table(result.broadcasts, BROADCAST_COLUMNS)
            pq.write_table(table, tmp / "broadcasts.parquet")
        if result.leader_age is not None:
            table = trajectory_table(result.leader_age, LEADER_AGE_COLUMNS)
            pq.write_table(table, tmp / "leader_age.parquet")
        (tmp / "scenario.toml").write_text(dump_toml(result.scenario))
    return Path(out)
