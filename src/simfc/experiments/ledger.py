"""The sweep ledger: one SQLite row per finished run, written as each run finishes.

``DIR/ledger.sqlite`` holds table ``runs``, keyed by the run key (a hash of the base scenario's
text, the run's overrides and its seed, see :func:`simfc.experiments.sweep.run_key`):

| column | meaning |
| --- | --- |
| ``key`` | the run key (primary key: a run is in the ledger at most once) |
| ``overrides`` | the run's overrides, a JSON object from dotted key to value |
| ``seed`` | the run's seed |
| ``status`` | ``done`` or ``failed`` |
| ``error`` | ``Type: message`` of the exception that failed the run, else NULL |
| ``traceback`` | its traceback, else NULL |
| ``wall_s`` | the run's wall time (s), in the process that ran it |
| ``metrics`` | the run's ``metrics.json`` text (canonical: sorted keys), NULL if it failed |
| ``finished_at`` | when the row was written (UTC, ISO 8601) |

Only the sweep's parent process writes, one transaction per run, so a sweep killed at any
moment leaves every finished run recorded exactly once and nothing half-written; the journal is
SQLite's write-ahead log, so readers (a progress monitor, another shell) never block it.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

LEDGER_NAME = "ledger.sqlite"

Status = Literal["done", "failed"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    overrides TEXT NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    error TEXT,
    traceback TEXT,
    wall_s REAL,
    metrics TEXT,
    finished_at TEXT NOT NULL
)
"""


@dataclass(frozen=True)
class LedgerRow:
    """One finished run as the ledger keeps it (see the module docstring for the columns)."""

    key: str
    overrides: dict[str, Any]
    seed: int
    status: Status
    error: str | None
    traceback: str | None
    wall_s: float | None
    metrics: str | None
    finished_at: str = ""

    def metrics_dict(self) -> dict[str, Any] | None:
        """The run's metrics, parsed (None for a failed run)."""
        return None if self.metrics is None else json.loads(self.metrics)


class Ledger:
    """The ledger of one sweep folder. Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path, timeout=30.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        with self._db:
            self._db.execute(_SCHEMA)

    def __enter__(self) -> Ledger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()

    def statuses(self) -> dict[str, Status]:
        """The status of every run in the ledger, by key."""
        return dict(self._db.execute("SELECT key, status FROM runs").fetchall())

    def record(self, row: LedgerRow) -> None:
        """Write one finished run (replacing an earlier row of the same key), in one transaction."""
        stamp = row.finished_at or datetime.now(UTC).isoformat(timespec="seconds")
        with self._db:
            self._db.execute(
                "INSERT OR REPLACE INTO runs (key, overrides, seed, status, error, traceback, "
                "wall_s, metrics, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    row.key,
                    json.dumps(row.overrides, sort_keys=True),
                    row.seed,
                    row.status,
                    row.error,
                    row.traceback,
                    row.wall_s,
                    row.metrics,
                    stamp,
                ),
            )

    def rows(self, keys: Iterable[str] | None = None) -> list[LedgerRow]:
        """The rows of ``keys`` in that order (keys not in the ledger are skipped), or all."""
        cur = self._db.execute(
            "SELECT key, overrides, seed, status, error, traceback, wall_s, metrics, finished_at "
            "FROM runs ORDER BY rowid"
        )
        found = {
            r[0]: LedgerRow(
                key=r[0],
                overrides=json.loads(r[1]),
                seed=int(r[2]),
                status=r[3],
                error=r[4],
                traceback=r[5],
                wall_s=r[6],
                metrics=r[7],
                finished_at=r[8],
            )
            for r in cur.fetchall()
        }
        if keys is None:
            return list(found.values())
        return [found[k] for k in keys if k in found]
