"""Input limits: the range of every number a scenario may hold, and what a run needs of memory.

Every number of the scenario schema is finite and inside a physical range, every integer has a
bound: a value outside is refused by the schema, in one line, before anything runs. The ranges
are generous (they refuse what no experiment means, not what is merely unusual); the ones that
are a physical choice are written down, with their reason, in ``docs/model.md`` ("Input
limits"). The constrained types here (``Metres``, ``Seconds``, ``Dbm``...) are what
:mod:`simfc.scenario` declares its fields with.

:func:`memory_estimate_bytes` is a model of the memory a run holds at its peak (state, recorded
samples, the trajectory table), and :func:`check_memory` refuses a scenario whose estimate is
more than this machine has available.
"""

from __future__ import annotations

import math
import os
import re
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import AfterValidator, Field

from simfc.errors import InputError

if TYPE_CHECKING:
    from simfc.scenario import Scenario, SwarmSection, TrajectorySection

# --------------------------------------------------------------------------- the limits

MAX_MAGNITUDE = 1.0e9  # a backstop for any number without a range of its own
MAX_UAVS = 1_000_000  # the schema's hard limit; the memory estimate is the practical one
MAX_DEPTH = 32  # layers of the hierarchy
MAX_COORD_M = 1.0e6  # |x|, |y| of any position in the local ENU frame (1000 km)
MAX_LENGTH_M = 1.0e6  # a root path (1000 km)
MIN_ALTITUDE_M = -1.0e3  # below the frame's reference (a valley under the take-off point)
MAX_ALTITUDE_M = 2.0e4  # far above any multirotor's ceiling
MAX_DISTANCE_M = 1.0e4  # spacings, ranges (r1, r2), GNSS errors: far beyond Wi-Fi range
MAX_SPEED_MPS = 100.0  # the fastest racing multirotors; v_max, path speed
MAX_WIND_MPS = 40.0  # above hurricane force (32.7 m/s): no UAV flies in it
MAX_ACCEL_MPS2 = 100.0  # about 10 g
MAX_GAIN_PER_S = 100.0  # controller gains k1, k2 and the path-tracking gain (1/s)
MAX_DURATION_S = 86_400.0  # one day of flight
MIN_T0_S = 1.0e-3  # a control period below 1 ms is beyond any flight computer
MAX_PERIOD_S = 3_600.0  # protocol, metric and sensing periods
MIN_ROUTING_PERIOD_S = 1.0e-3  # OLSR HELLO/TC intervals (RFC 3626's defaults: 2 s, 5 s) ...
MAX_ROUTING_PER_PERIOD = 1_000  # ... and at most this many of each per node per period T0
MAX_ANGLE_DEG = 360.0  # headings and directions: [-360, 360]
MAX_TURN_RADPS = 10.0  # state-change threshold on the turn rate
MIN_DBM = -150.0  # power levels (dBm): far below thermal noise in 20 MHz (-101 dBm)
MAX_DBM = 50.0  # ... and above any Wi-Fi transmitter's 1 m power (30 dBm EIRP)
MAX_DB = 100.0  # margins, SINRs and shadowing spreads (dB)
MAX_BYTES = 65_507  # the largest UDP payload over IPv4
MAX_RATE_MBPS = 10_000.0  # above 802.11ax's 9.6 Gbit/s
MIN_RATE_MBPS = 0.1
MAX_US = 1.0e4  # 802.11 timing constants (us): slots, IFS, preambles, symbols
MAX_CW = 65_535  # contention windows
MAX_RETRIES = 255  # dot11LongRetryLimit's range
MAX_QUEUE = 100_000  # packets per interface queue
MAX_MASS_KG = 1_000.0
MIN_ROTOR_AREA_M2 = 1.0e-3  # four 1.8 cm rotors: a toy; below it eq. (10) means nothing
MAX_AREA_M2 = 100.0
MIN_AIR_DENSITY = 0.05  # about 20 km up
MAX_AIR_DENSITY = 2.0  # above any air at the surface (1.4 kg/m^3 at -40 C)
MIN_EFFICIENCY = 0.01
MAX_SEED = 2**63 - 1  # fits int64 (the ledger, Parquet)
MAX_NAME = 64  # characters of a scenario or sweep name (a folder name)
MAX_LIST = 100_000  # waypoints, explicit UAVs
MAX_CONNECTIVITY_UAVS = 5_000  # the algebraic connectivity is an eigenproblem of this size

# Wi-Fi channel numbers the radio models know (20 MHz channels; ns-3 knows the same).
CHANNELS_2G4 = tuple(range(1, 14))
CHANNELS_5G = (*range(36, 65, 4), *range(100, 145, 4), *range(149, 166, 4))

# A scenario or sweep name becomes a folder name: letters, digits and . _ + -, not starting
# with a dot (no "..", no hidden folder, no separator).
NAME_PATTERN = re.compile(r"[A-Za-z0-9_+-][A-Za-z0-9._+-]*")


def check_name(value: str) -> str:
    """A name that is safe as one folder name (``runs/NAME-seed1``), else ``ValueError``."""
    if len(value) > MAX_NAME or not NAME_PATTERN.fullmatch(value):
        raise ValueError(
            f"{value[:80]!r} is not a plain folder name (letters, digits and . _ + -, not "
            f"starting with '.', at most {MAX_NAME} characters)"
        )
    return value


def check_channels(backbone: int, cluster: list[int] | None) -> None:
    """``ValueError`` unless ``backbone`` is a 2.4 GHz channel and every cluster channel a
    5 GHz one (a non-empty list, or None for the default)."""
    if backbone not in CHANNELS_2G4:
        raise ValueError(f"backbone_channel: {backbone} is not a 2.4 GHz channel (1-13)")
    if cluster is None:
        return
    if not cluster:
        raise ValueError(
            "cluster_channels: the list is empty (leave it out for the default channels)"
        )
    for k, c in enumerate(cluster):
        if c not in CHANNELS_5G:
            raise ValueError(
                f"cluster_channels.{k}: {c} is not a 20 MHz 5 GHz channel (36-64, 100-144, "
                "149-165, in steps of 4)"
            )


def _num(lo: float | None = None, hi: float | None = None, *, open_lo: bool = False) -> Any:
    """A finite float's ``Field``, ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""
    return Field(
        allow_inf_nan=False,
        gt=lo if open_lo else None,
        ge=None if open_lo else lo,
        le=hi,
    )


Finite = Annotated[float, _num()]
Coordinate = Annotated[float, _num(-MAX_COORD_M, MAX_COORD_M)]
Altitude = Annotated[float, _num(MIN_ALTITUDE_M, MAX_ALTITUDE_M)]
Metres = Annotated[float, _num(0.0, MAX_DISTANCE_M, open_lo=True)]
MetresOrZero = Annotated[float, _num(0.0, MAX_DISTANCE_M)]
PathLength = Annotated[float, _num(0.0, MAX_LENGTH_M, open_lo=True)]
Speed = Annotated[float, _num(0.0, MAX_SPEED_MPS, open_lo=True)]
WindSpeed = Annotated[float, _num(0.0, MAX_WIND_MPS)]
Accel = Annotated[float, _num(0.0, MAX_ACCEL_MPS2, open_lo=True)]
Gain = Annotated[float, _num(0.0, MAX_GAIN_PER_S, open_lo=True)]
GainOrZero = Annotated[float, _num(0.0, MAX_GAIN_PER_S)]
Angle = Annotated[float, _num(-MAX_ANGLE_DEG, MAX_ANGLE_DEG)]
TurnRate = Annotated[float, _num(0.0, MAX_TURN_RADPS, open_lo=True)]
TurnRateDegOrZero = Annotated[float, _num(0.0, math.degrees(MAX_TURN_RADPS))]
Duration = Annotated[float, _num(0.0, MAX_DURATION_S, open_lo=True)]
DurationOrZero = Annotated[float, _num(0.0, MAX_DURATION_S)]
ControlPeriod = Annotated[float, _num(MIN_T0_S, MAX_PERIOD_S)]
Period = Annotated[float, _num(0.0, MAX_PERIOD_S, open_lo=True)]
PeriodOrZero = Annotated[float, _num(0.0, MAX_PERIOD_S)]
RoutingPeriod = Annotated[float, _num(MIN_ROUTING_PERIOD_S, MAX_PERIOD_S)]
TimeConstant = Annotated[float, _num(MIN_T0_S, MAX_DURATION_S)]
Dbm = Annotated[float, _num(MIN_DBM, MAX_DBM)]
Db = Annotated[float, _num(-MAX_DB, MAX_DB)]
DbSpread = Annotated[float, _num(0.0, MAX_DB)]
DbSlope = Annotated[float, _num(0.01, MAX_DB)]
PathLossExponent = Annotated[float, _num(1.0, 10.0)]
Fraction = Annotated[float, _num(0.0, 1.0, open_lo=True)]
BusyRatio = Annotated[float, _num(0.0, 10.0)]  # a channel's offered load (above 1: saturated)
Efficiency = Annotated[float, _num(MIN_EFFICIENCY, 1.0)]
Rate = Annotated[float, _num(MIN_RATE_MBPS, MAX_RATE_MBPS)]
Microseconds = Annotated[float, _num(0.1, MAX_US)]
MillisecondsOrZero = Annotated[float, _num(0.0, MAX_PERIOD_S * 1e3)]
Mass = Annotated[float, _num(0.0, MAX_MASS_KG, open_lo=True)]
RotorArea = Annotated[float, _num(MIN_ROTOR_AREA_M2, MAX_AREA_M2)]
Area = Annotated[float, _num(0.0, MAX_AREA_M2, open_lo=True)]
AirDensity = Annotated[float, _num(MIN_AIR_DENSITY, MAX_AIR_DENSITY)]
Laps = Annotated[float, _num(0.0, 1.0e4, open_lo=True)]
Payload = Annotated[int, Field(ge=1, le=MAX_BYTES)]
Overhead = Annotated[int, Field(ge=0, le=MAX_BYTES)]
Window = Annotated[int, Field(ge=1, le=MAX_CW)]
Retries = Annotated[int, Field(ge=0, le=MAX_RETRIES)]
QueueLength = Annotated[int, Field(ge=1, le=MAX_QUEUE)]
UavCount = Annotated[int, Field(ge=1, le=MAX_UAVS)]
Layer = Annotated[int, Field(ge=1, le=MAX_DEPTH)]
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]
Name = Annotated[str, AfterValidator(check_name)]
Vec2 = tuple[Coordinate, Coordinate]


# --------------------------------------------------------------------------- swarm size


def swarm_size(section: SwarmSection) -> int:
    """The number of UAVs a ``[swarm]`` section describes, without building the hierarchy."""
    if section.shape is not None:
        total, level = 0, 1
        for count in section.shape:
            level *= count
            total += level
            if total > MAX_UAVS:  # stop before the product grows without bound
                return total
        return total
    if section.size is not None:
        return section.size
    return len(section.uav or ())


def path_duration_s(tr: TrajectorySection) -> float:
    """How long the root's path takes (0 for a recorded track: its file is checked when it is
    read, :func:`simfc.trajectory.read_track_csv`); for waypoints, at most (the corners'
    arcs cut the legs short)."""
    if tr.kind in ("line", "circle"):
        laps = tr.laps if tr.kind == "circle" else 1.0
        return (tr.length_m or 0.0) * laps / tr.speed_mps
    if tr.kind == "waypoints" and tr.waypoints_m:
        legs = zip(tr.waypoints_m[:-1], tr.waypoints_m[1:], strict=True)
        return sum(math.dist(a, b) for a, b in legs) / tr.speed_mps
    return 0.0


# --------------------------------------------------------------------------- memory

# Bytes per UAV held through a run, whatever its length: the swarm state, the knowledge
# arrays (leader state, neighbour reports and RSS per neighbour), the neighbour list and the
# network backend's queues and tables. Measured (peak resident memory of a 2 s line flight,
# docs/model.md "Input limits"): 4 KB per UAV at 10,000 UAVs, 7 KB at 50,000; taken 3 x.
BYTES_PER_UAV = 20_000
# Bytes per UAV per recorded sample: positions and velocities kept (48), the trajectory
# columns made of them at the end (7 x 8 + an object pointer), the Arrow table and the
# Parquet writer's buffers (about as much again).
BYTES_PER_RECORD = 280
BYTES_PER_METRIC_SAMPLE = 16  # the follower-leader distance of each pair, and the order
BASE_BYTES = 200_000_000  # the interpreter, numpy, scipy, pyarrow (115 MiB measured)


def memory_estimate_bytes(scenario: Scenario, n_uavs: int | None = None) -> int:
    """An estimate of a run's peak memory (bytes): per UAV, per recorded sample, per metric
    sample, plus the interpreter's share."""
    from simfc.world import run_duration_s

    n = swarm_size(scenario.swarm) if n_uavs is None else n_uavs
    duration = run_duration_s(scenario)
    records = duration / max(scenario.metrics.record_interval_s, scenario.timing.T0_s) + 1
    samples = duration / max(scenario.metrics.interval_s, scenario.timing.T0_s) + 1
    per_uav = BYTES_PER_UAV + records * BYTES_PER_RECORD + samples * BYTES_PER_METRIC_SAMPLE
    return int(BASE_BYTES + n * per_uav)


def available_memory_bytes() -> int:
    """Memory this process may still use: ``MemAvailable`` (Linux), else the physical memory."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (OSError, ValueError, AttributeError):
        return 2**62


def check_memory(scenario: Scenario, runs: int = 1, available: int | None = None) -> None:
    """Refuse a scenario whose estimated peak memory (``runs`` of it at once) is more than
    this machine has available.

    Raises:
        InputError: on ``swarm`` with the estimate and what is available.
    """
    need = runs * memory_estimate_bytes(scenario)
    have = available_memory_bytes() if available is None else available
    if need > have:
        n = swarm_size(scenario.swarm)
        raise InputError(
            "swarm",
            f"{n} UAVs for {_fmt_s(scenario)} need about {_gib(need)} of memory; this machine "
            f"has {_gib(have)} available (fewer UAVs, a shorter run, or a longer "
            "metrics.record_interval_s)",
        )


def _gib(n: int) -> str:
    return f"{n / 2**30:.1f} GiB"


def _fmt_s(scenario: Scenario) -> str:
    from simfc.world import run_duration_s

    return f"{run_duration_s(scenario):g} s"
