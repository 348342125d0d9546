"""A flight read back for figures and the viewer: a simulation run or a field flight.

Both kinds of folder become one :class:`RunData`: sample times, positions and velocities of
every UAV in hierarchy order, the metrics, and what the replay can show of the messaging (each
follower's leader age, the leaders' status broadcasts).

- A **simulation run folder** (``simfc run``): ``metrics.json``, ``trajectory.parquet``,
  ``scenario.toml``, and the optional ``broadcasts.parquet`` and ``leader_age.parquet``
  (:mod:`simfc.results`); a folder without the optional files replays without broadcasts and
  leader ages.
- A **field flight folder** (``simfc swarm up``): ``flight.parquet`` or the agent logs
  ``log/*.jsonl`` (:mod:`simfc.field.flightlog`), and ``metrics.json`` when ``simfc metrics`` or
  ``swarm up`` wrote one (else the metrics are computed from the flight). The agents' samples are
  merged on the root's clock and resampled on a uniform grid over the mission window (from the
  mission start to the first landing, as the flight's metrics), every control period T0, or
  coarser so that a long flight keeps at most ``FIELD_MAX_SAMPLES`` samples; the leader ages are
  the agents' own; the status broadcasts are the leaders' ``status_sent`` events.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from simfc.errors import InputError
from simfc.results import RUN_FILES
from simfc.scenario import Scenario
from simfc.swarm import Hierarchy

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FIELD_MAX_SAMPLES = 3000
STATUS_EVENT = "status_sent"


@dataclass(frozen=True)
class RunData:
    """One flight, read back.

    Attributes:
        scenario: the resolved scenario. hierarchy: its hierarchy.
        t: sample times ``(K,)`` (s). pos, vel: ``(K, n, 3)`` (m, m/s), UAVs in hierarchy order.
        metrics: the run's ``metrics.json``.
        leader_age: ``(K, n)`` age of the leader state each follower holds (s; NaN for the root
            and where unknown), or None when the folder does not record it.
        broadcast_t, broadcast_uav: ``(B,)`` time of each status broadcast (s) and its leader
            (hierarchy index); empty when the folder does not record them.
        kind: ``"simulation"`` or ``"field"``. path: the folder read.
    """

    scenario: Scenario
    hierarchy: Hierarchy
    t: FloatArray
    pos: FloatArray
    vel: FloatArray
    metrics: dict[str, Any]
    leader_age: FloatArray | None = None
    broadcast_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    broadcast_uav: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    kind: str = "simulation"
    path: Path = Path(".")


def is_run_folder(d: Path) -> bool:
    """Does ``d`` hold a simulation run's three files?"""
    return all((d / f).is_file() for f in RUN_FILES)


def is_flight_folder(d: Path) -> bool:
    """Is ``d`` a field flight (a ``flight.parquet`` file, or a folder with one or with agent
    logs)?"""
    if d.is_file():
        return d.suffix == ".parquet"
    return (d / "flight.parquet").is_file() or any((d / "log").glob("*.jsonl"))


def load_run(run_dir: str | Path) -> RunData:
    """Read a simulation run folder or a field flight folder.

    Raises:
        InputError: the path is neither, or its files do not match.
    """
    d = Path(run_dir)
    if d.is_dir() and is_run_folder(d):
        return _load_simulation(d)
    if d.exists() and is_flight_folder(d):
        return _load_flight(d)
    missing = [f for f in RUN_FILES if not (d / f).is_file()]
    raise InputError(
        str(d),
        f"not a run folder (no {', '.join(missing)}) nor a field flight folder "
        "(no flight.parquet or log/*.jsonl)",
    )


def _index(h: Hierarchy, ids: list[str], d: Path, what: str) -> IntArray:
    where = {uid: k for k, uid in enumerate(h.ids)}
    unknown = sorted(set(ids) - set(where))
    if unknown:
        raise InputError(str(d), f"{what} has UAVs not in the scenario ({unknown[0]}, ...)")
    return np.fromiter((where[u] for u in ids), dtype=np.int64, count=len(ids))


def _read_table(path: Path) -> Any:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(str(path), f"cannot read it ({exc})") from None


def _load_simulation(d: Path) -> RunData:
    from simfc import scenario as scn
    from simfc.swarm import hierarchy_of

    sc = scn.load(str(d / "scenario.toml"))
    h = hierarchy_of(sc)
    table = _read_table(d / "trajectory.parquet")
    try:
        metrics = json.loads((d / "metrics.json").read_text())
        cols = {c: table.column(c) for c in ("t", "id", "x", "y", "z", "vx", "vy", "vz")}
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(str(d), f"cannot read the run ({exc})") from None
    idx = _index(h, [str(x) for x in cols["id"].to_pylist()], d, "trajectory")
    t, k = np.unique(cols["t"].to_numpy().astype(np.float64), return_inverse=True)
    pos = np.full((len(t), h.n, 3), np.nan)
    vel = np.full((len(t), h.n, 3), np.nan)
    for c, name in enumerate(("x", "y", "z")):
        pos[k, idx, c] = cols[name].to_numpy()
        vel[k, idx, c] = cols["v" + name].to_numpy()
    age = None
    if (d / "leader_age.parquet").is_file():
        at = _read_table(d / "leader_age.parquet")
        ai = _index(h, [str(x) for x in at.column("id").to_pylist()], d, "leader_age.parquet")
        ak = np.searchsorted(t, at.column("t").to_numpy().astype(np.float64))
        ok = ak < len(t)
        age = np.full((len(t), h.n), np.nan)
        age[ak[ok], ai[ok]] = at.column("leader_age").to_numpy()[ok]
    bt, bu = np.zeros(0), np.zeros(0, dtype=np.int64)
    if (d / "broadcasts.parquet").is_file():
        btab = _read_table(d / "broadcasts.parquet")
        bt = btab.column("t").to_numpy().astype(np.float64)
        bu = _index(h, [str(x) for x in btab.column("id").to_pylist()], d, "broadcasts.parquet")
    return RunData(sc, h, t, pos, vel, metrics, age, bt, bu, "simulation", d)


def field_grid(t_end: float, T0: float) -> FloatArray:
    """The resampling grid of a field flight: ``[0, t_end]`` every T0, thinned to at most
    ``FIELD_MAX_SAMPLES`` samples (a whole number of control periods apart)."""
    span = max(t_end, 0.0)
    step = T0 * max(1, math.ceil(span / T0 / (FIELD_MAX_SAMPLES - 1) - 1e-9))
    return np.asarray(step * np.arange(math.floor(span / step + 1e-9) + 1), dtype=np.float64)


def _load_flight(d: Path) -> RunData:
    from simfc.field.flightlog import flight_metrics, mission_window, read_flight, resample
    from simfc.swarm import hierarchy_of

    flight = read_flight(d)
    sc = flight.scenario
    h = hierarchy_of(sc)
    _, end = mission_window(flight)
    t = field_grid(end, sc.timing.T0_s)
    pos, vel, _ = resample(flight, t)
    c = flight.columns
    ids = np.asarray(c["id"], dtype=object)
    t_all = np.asarray(c["t"], dtype=np.float64)
    ages = np.asarray(c["leader_age"], dtype=np.float64)
    age = np.full((len(t), h.n), np.nan)
    for k, uid in enumerate(h.ids):
        sel = np.flatnonzero(ids == uid)
        if len(sel) and h.parent[k] >= 0:
            order = sel[np.argsort(t_all[sel], kind="stable")]
            j = np.searchsorted(t_all[order], t, side="right") - 1
            inside = j >= 0
            age[inside, k] = ages[order][j[inside]]
    status = [e for e in flight.events if e.get("event") == STATUS_EVENT and e["id"] in h.ids]
    bt = np.asarray([float(e["t"]) for e in status], dtype=np.float64)
    bu = np.asarray([h.index(str(e["id"])) for e in status], dtype=np.int64)
    folder = d if d.is_dir() else d.parent
    metrics_path = folder / "metrics.json"
    try:
        metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else None
    except (OSError, ValueError) as exc:
        raise InputError(str(metrics_path), f"cannot read it ({exc})") from None
    if metrics is None:
        metrics = flight_metrics(flight)
    metrics = {**metrics, "source": "field"}
    return RunData(sc, h, t, pos, vel, metrics, age, bt, bu, "field", folder)
