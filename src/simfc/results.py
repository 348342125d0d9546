"""Run output: ``metrics.json``, ``trajectory.parquet`` and the resolved ``scenario.toml``.

A run is written into a temporary folder beside the destination and renamed into place at the
end, so a failed or interrupted run leaves no half-written folder; an existing destination is
replaced only once the new one is complete. ``metrics.json`` is written with sorted keys and
NaN as ``null``, so the same scenario and seed give byte-identical files.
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


def trajectory_table(columns: dict[str, np.ndarray]) -> pa.Table:
    """The trajectory columns as an Arrow table with the documented schema."""
    arrays = {name: pa.array(columns[name]) for name in TRAJECTORY_COLUMNS if name != "id"}
    arrays["id"] = pa.array(columns["id"].tolist(), type=pa.string()).dictionary_encode()
    return pa.table({name: arrays[name] for name in TRAJECTORY_COLUMNS})


@contextmanager
def atomic_dir(out: Path) -> Iterator[Path]:
    """Yield a temporary folder that becomes ``out`` only if the block finishes."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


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
    """Write a run's three files into ``out`` atomically; returns ``out``."""
    with atomic_dir(out) as tmp:
        (tmp / "metrics.json").write_text(metrics_json(result.metrics))
        pq.write_table(trajectory_table(result.trajectory), tmp / "trajectory.parquet")
        (tmp / "scenario.toml").write_text(dump_toml(result.scenario))
    return Path(out)
