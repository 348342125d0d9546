"""Scenarios: validated, frozen parameter models loaded from TOML.

A scenario is everything one run needs: the swarm, the controller's parameters (paper Table 1),
the root's trajectory, the wind, the vehicles, the timing of the protocol and the metrics. It is a
tree of pydantic v2 models, each frozen and with ``extra="forbid"``, so an unknown key or a bad
value is refused before anything runs, with the dotted name of the field in the message.

Built-in scenarios live as TOML files in ``simfc/data/scenarios``; :func:`load` takes a built-in
name or a path, :func:`apply_overrides` applies ``--set key=value`` pairs, and :func:`dump_toml`
writes the fully resolved scenario so that a run can be repeated exactly.

Units are SI throughout and carried in the key names (``r1_m``, ``T0_s``, ``v_max_mps``).
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from simfc.errors import InputError
from simfc.plugins import BUILTIN_TRAJECTORIES, trajectory_kinds

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Vec2 = tuple[float, float]

# Defaults, named (paper Table 1 where the paper gives them).
DEFAULT_R1_M = 2.0
DEFAULT_R2_M = 70.0
DEFAULT_V_MAX_MPS = 15.0
DEFAULT_SPEED_MPS = 10.0
DEFAULT_T0_S = 0.1
DEFAULT_T1_S = 1.0
DEFAULT_T21_S = 3.0  # Table 2 is run with (T21, T22) = (3 s, 5 s): Table 3's row equals it
DEFAULT_T22_S = 5.0


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ScenarioSection(_Model):
    """``[scenario]``: name, root seed and duration (``None``: until the root's path ends)."""

    name: str = "unnamed"
    seed: Annotated[int, Field(ge=0)] = 1
    duration_s: PositiveFloat | None = None


class UavSpec(_Model):
    """One UAV of the explicit swarm form (``[[swarm.uav]]``)."""

    id: Annotated[str, Field(min_length=1)]
    layer: Annotated[int, Field(ge=1)]
    follows: str | None = None
    position_m: Vec2 | None = None


class SwarmSection(_Model):
    """``[swarm]``: the hierarchy in one of three forms, and where each layer flies.

    ``shape = [3, 2]`` (3 backbone leaders, 2 followers each; more entries, more layers),
    ``size = 25`` with ``backbone = 5`` (followers shared out evenly), or an explicit ``uav``
    list. The initial formation puts backbone leaders on a ring of ``leader_spacing_m`` round the
    root and each leader's followers on a ring of ``follower_radius_m`` round it (a sunflower
    spiral for clusters too big for one ring).
    """

    shape: list[Annotated[int, Field(ge=1)]] | None = None
    size: Annotated[int, Field(ge=1)] | None = None
    backbone: Annotated[int, Field(ge=1)] | None = None
    uav: list[UavSpec] | None = None
    layer_altitude_m: list[float] | None = None
    layer_step_m: PositiveFloat = 10.0
    leader_spacing_m: PositiveFloat = 40.0
    follower_radius_m: PositiveFloat = 15.0
    initial_jitter_m: NonNegFloat = 0.0

    @model_validator(mode="after")
    def _one_form(self) -> SwarmSection:
        forms = [self.shape is not None, self.size is not None, self.uav is not None]
        if sum(forms) != 1:
            raise ValueError("give exactly one of shape, size (with backbone) or uav")
        if self.shape is not None and len(self.shape) < 1:
            raise ValueError("shape must not be empty")
        if self.uav is not None and len(self.uav) == 0:
            raise ValueError("the swarm is empty")
        if self.size is not None:
            backbone = self.backbone if self.backbone is not None else 1
            if backbone > self.size:
                raise ValueError(f"backbone ({backbone}) exceeds size ({self.size})")
        elif self.backbone is not None:
            raise ValueError("backbone is only used with size")
        return self


class FlockingSection(_Model):
    """``[flocking]``: the controller and its parameters (eqs (1)-(8), Table 1).

    ``threat_scope``: the paper's threat set (3) is among siblings under the same leader;
    ``"layer"`` widens it to every UAV of the same layer (cross-cluster collision avoidance).
    ``root_gain_per_s`` is the root's path-tracking gain (the root flies its trajectory).
    """

    controller: str = "simfc"
    r1_m: PositiveFloat = DEFAULT_R1_M
    r2_m: PositiveFloat = DEFAULT_R2_M
    k1: PositiveFloat = 0.5
    k2: PositiveFloat = 0.5
    v_max_mps: PositiveFloat = DEFAULT_V_MAX_MPS
    threat_scope: Literal["siblings", "layer"] = "siblings"
    root_gain_per_s: NonNegFloat = 0.5

    @model_validator(mode="after")
    def _r1_below_r2(self) -> FlockingSection:
        if self.r1_m >= self.r2_m:
            raise ValueError(f"r1_m ({self.r1_m}) must be less than r2_m ({self.r2_m})")
        return self


class TrajectorySection(_Model):
    """``[trajectory]``: the root's path (Sec. V).

    ``line``: ``length_m`` along ``heading_deg`` (0 = east, counter-clockwise).
    ``circle``: once round a circle of circumference ``length_m`` (``laps`` times), turning left
    (``turn = "left"``) or right, starting on ``heading_deg``.
    ``waypoints``: straight legs through ``waypoints_m`` at ``speed_mps`` (turns are corners).
    ``track``: a recorded track, CSV with columns ``t,x,y`` (s, m, m), e.g. a flown root.
    Other kinds come from :func:`simfc.trajectory.register` or the ``simfc.trajectories``
    entry-point group; they read the same keys.
    """

    kind: str = "line"
    length_m: PositiveFloat | None = None
    speed_mps: PositiveFloat = DEFAULT_SPEED_MPS
    heading_deg: float = 0.0
    start_m: Vec2 = (0.0, 0.0)
    laps: PositiveFloat = 1.0
    turn: Literal["left", "right"] = "left"
    waypoints_m: list[Vec2] | None = None
    file: str | None = None

    @field_validator("kind")
    @classmethod
    def _kind_known(cls, kind: str) -> str:
        if kind not in BUILTIN_TRAJECTORIES:
            valid = trajectory_kinds()
            if kind not in valid:
                raise ValueError(f"unknown trajectory kind {kind!r} (valid: {', '.join(valid)})")
        return kind

    @model_validator(mode="after")
    def _kind_fields(self) -> TrajectorySection:
        if self.kind in ("line", "circle") and self.length_m is None:
            raise ValueError(f"length_m is required for a {self.kind} trajectory")
        if self.kind == "waypoints" and (self.waypoints_m is None or len(self.waypoints_m) < 2):
            raise ValueError("waypoints_m needs at least two points")
        if self.kind == "track" and not self.file:
            raise ValueError("file (a CSV of t,x,y) is required for a track trajectory")
        return self


class WindSection(_Model):
    """``[wind]``: mean wind plus an Ornstein-Uhlenbeck gust per UAV (see ``environment``)."""

    mean_mps: NonNegFloat = 2.0
    direction_deg: float = 45.0
    gust_sigma_mps: NonNegFloat = 0.5
    gust_tau_s: PositiveFloat = 2.0


class VehicleSection(_Model):
    """``[vehicle]``: velocity tracking and the energy model of eq. (10).

    Defaults describe a DJI M100-class quadrotor (the paper's prototype): 3.6 kg, four 13-inch
    rotors, propulsive efficiency 0.7.
    """

    tau_s: PositiveFloat = 0.5
    a_max_mps2: PositiveFloat = 4.0
    altitude_gain_per_s: PositiveFloat = 1.0
    mass_kg: PositiveFloat = 3.6
    rotor_area_m2: PositiveFloat = 0.34
    drag_area_m2: PositiveFloat = 0.1
    air_density_kgpm3: PositiveFloat = 1.225
    efficiency: Annotated[float, Field(gt=0.0, le=1.0)] = 0.7


class TimingSection(_Model):
    """``[timing]``: the periods of Sec. IV-B (T0 control, T1 threat messages, T21/T22 leader)."""

    T0_s: PositiveFloat = DEFAULT_T0_S
    T1_s: PositiveFloat = DEFAULT_T1_S
    T21_s: PositiveFloat = DEFAULT_T21_S
    T22_s: PositiveFloat = DEFAULT_T22_S

    @model_validator(mode="after")
    def _t21_le_t22(self) -> TimingSection:
        if self.T21_s > self.T22_s:
            raise ValueError(f"T21_s ({self.T21_s}) must not exceed T22_s ({self.T22_s})")
        return self


class GnssSection(_Model):
    """``[sensing.gnss]``: a low-precision GNSS receiver (Sec. IV-A).

    The fix error per axis (horizontal) is a slowly varying bias (first-order Gauss-Markov with
    standard deviation ``bias_sigma_m`` and correlation time ``bias_tau_s``) plus white noise
    ``noise_sigma_m``; a fix is taken every ``update_s``. Defaults: a consumer L1 receiver
    (about 2.5 m CEP), 5 Hz.
    """

    bias_sigma_m: NonNegFloat = 1.5
    bias_tau_s: PositiveFloat = 60.0
    noise_sigma_m: NonNegFloat = 0.5
    update_s: PositiveFloat = 0.2


class RssSection(_Model):
    """``[sensing.rss]``: Wi-Fi RSS ranging, eqs (11)-(13).

    ``RSS = A - 10 q log10(d) + w``, ``w ~ N(0, shadowing_sigma_db^2)`` per packet. The defaults
    are free-space-like air-to-air values: A is the RSS at 1 m for 20 dBm transmit power,
    ``20 - 20 log10(4 pi / lambda)``: -20.0 dBm at 2.4 GHz and -26.4 dBm at 5.2 GHz, with
    q = 2.0 and 2 dB shadowing. ``ewma_weight`` is the alpha of eq. (13).
    """

    A_2g4_dbm: float = -20.0
    A_5g_dbm: float = -26.4
    q: PositiveFloat = 2.0
    shadowing_sigma_db: NonNegFloat = 2.0
    ewma_weight: Annotated[float, Field(gt=0.0, le=1.0)] = 0.3


class SensingSection(_Model):
    """``[sensing]``: ``mode = "realistic"`` (knowledge from messages, GNSS and RSS) or
    ``"ideal"`` (every UAV knows the true state of its leader and neighbours: the ablation).

    ``rss_fusion_m``: below this GNSS-estimated distance the RSS range replaces the GNSS one
    (the paper: RSS "when the distance is less than r2"; ``None`` means r2).
    ``leader_timeout_s``: a follower that has heard nothing from its leader for this long
    holds its position.
    """

    mode: Literal["realistic", "ideal"] = "realistic"
    gnss: GnssSection = GnssSection()
    rss: RssSection = RssSection()
    rss_fusion_m: PositiveFloat | None = None
    leader_timeout_s: PositiveFloat = 15.0


class ProtocolSection(_Model):
    """``[protocol]``: Algorithm 2's state-change test and the message sizes.

    A leader's flying state has changed when its turn rate moved by more than
    ``omega_threshold_radps`` (default: a standard-rate turn, 3 deg/s, the smallest manoeuvre
    aviation names) or its speed by more than ``speed_threshold_mps`` (10 % of the paper's
    cruise speed) since its last broadcast; gust noise stays below both. Followers also send a
    presence beacon on their cluster channel every ``beacon_s`` (0: never), so that siblings
    can range them by RSS before they are threats.
    Sizes are the UDP payloads of the wire format (``docs/wire-format.md``).
    """

    omega_threshold_radps: PositiveFloat = 0.0524  # a standard-rate turn, 3 deg/s
    speed_threshold_mps: PositiveFloat = 1.0
    beacon_s: NonNegFloat = 1.0
    status_bytes: Annotated[int, Field(ge=1)] = 57
    location_bytes: Annotated[int, Field(ge=1)] = 55
    ping_bytes: Annotated[int, Field(ge=1)] = 64


class ChannelSection(_Model):
    """``[network.channel]``: constants of the fast statistical Wi-Fi model (``network/channel``).

    See ``docs/network.md`` for each one's meaning and source.
    """

    noise_floor_dbm: float = -95.0
    cs_threshold_dbm: float = -82.0
    rate_2g4_mbps: PositiveFloat = 6.0
    rate_5g_mbps: PositiveFloat = 6.0
    sinr_50_db: float = 5.0
    sinr_slope_db: PositiveFloat = 1.0
    slot_us: PositiveFloat = 9.0
    difs_us: PositiveFloat = 34.0
    cw_min: Annotated[int, Field(ge=1)] = 15
    retry_limit: Annotated[int, Field(ge=0)] = 7
    queue_packets: Annotated[int, Field(ge=1)] = 50
    cluster_channels: list[int] | None = None
    backbone_channel: int = 1
    hello_s: PositiveFloat = 2.0
    tc_s: PositiveFloat = 5.0
    neighbor_hold_s: PositiveFloat = 6.0
    hello_bytes: Annotated[int, Field(ge=1)] = 48
    tc_bytes: Annotated[int, Field(ge=1)] = 64
    # added with the channel backend (docs/network.md gives each one's source)
    basic_rate_mbps: PositiveFloat = 6.0  # broadcasts and ACKs (802.11a/g mandatory rate)
    sifs_us: PositiveFloat = 16.0  # 802.11a SIFS (802.11g: 10 us + 6 us signal extension)
    preamble_us: PositiveFloat = 20.0  # OFDM PLCP preamble (16 us) + SIGNAL symbol (4 us)
    symbol_us: PositiveFloat = 4.0  # OFDM symbol (3.2 us + 0.8 us guard interval)
    mac_overhead_bytes: Annotated[int, Field(ge=0)] = 36  # MAC header 24 + FCS 4 + LLC/SNAP 8
    ip_udp_overhead_bytes: Annotated[int, Field(ge=0)] = 28  # IPv4 20 + UDP 8
    ack_bytes: Annotated[int, Field(ge=1)] = 14  # 802.11 ACK frame
    cw_max: Annotated[int, Field(ge=1)] = 1023  # 802.11a/g aCWmax
    interference_floor_dbm: float = -95.0  # weaker interferers are ignored (= noise floor)
    interference_margin_db: NonNegFloat = 10.0  # ... and those this far below what could hurt
    topology_hold_s: PositiveFloat = 15.0  # OLSR TOP_HOLD_TIME = 3 x TC_INTERVAL
    # frames that join idle interfaces in the same slot go out together, without backoff
    synchronous_starts: bool = True
    # same-slot collisions of a period's first frames from the period's timeline (cliques)
    burst_timeline: bool = True


class NetworkSection(_Model):
    """``[network]``: which backend carries the messages (``ideal``, ``channel``, ``ns3``).

    ``send_jitter_s``: a message leaves its UAV ``U[0, send_jitter_s)`` after the control tick
    that made it (the UAVs' flight computers are not in lock-step; 0: every message of a period
    leaves at its start). Every backend gets the same departure times.
    """

    backend: str = "channel"
    send_jitter_s: NonNegFloat = 0.002
    channel: ChannelSection = ChannelSection()


class PingAllSection(_Model):
    """``[pingall]``: every UAV pings all the others (Sec. V-A), NLP counts the losses.

    ``pattern``: ``"round-robin"`` (the paper's OMNeT++ PingApp with ``destAddr = "*"``: each
    UAV sends one echo request every ``interval_s``, to its peers in turn, so over n - 1
    intervals it has pinged every other UAV) or ``"all-pairs"`` (each UAV pings every peer every
    ``interval_s``: n - 1 times the load, a stress test). ``peers`` (all-pairs only): ping k
    random peers per UAV instead of all, for big swarms. A ping is lost when the request or the
    reply is lost, or the reply is not back within ``timeout_s``. ``enabled = false`` turns the
    application off. Pings start after ``start_s`` (10 s: routing has converged, as in any
    measurement after a warm-up).
    """

    enabled: bool = True
    pattern: Literal["round-robin", "all-pairs"] = "round-robin"
    peers: Annotated[int, Field(ge=1)] | None = None
    interval_s: PositiveFloat = 1.0
    timeout_s: PositiveFloat = 1.0
    start_s: NonNegFloat = 10.0

    @model_validator(mode="after")
    def _peers_with_all_pairs(self) -> PingAllSection:
        if self.peers is not None and self.pattern != "all-pairs":
            raise ValueError('peers is only used with pattern = "all-pairs"')
        return self


class MetricsSection(_Model):
    """``[metrics]``: the metric interval of eqs (14)-(20) and what is recorded.

    ``interval_s`` is Δt of eq. (16) (the paper's MAD of ~4 m implies about 1 s).
    ``record_interval_s`` is the sample period of ``trajectory.parquet``. ``warmup_s`` is the
    convergence time excluded from the time-outside-[r1, r2] fraction. Connectivity (components
    and algebraic connectivity of the r2-link graph) is sampled every
    ``connectivity_interval_s`` for swarms of up to ``connectivity_max_uavs``.
    """

    interval_s: PositiveFloat = 1.0
    record_interval_s: PositiveFloat = 1.0
    warmup_s: NonNegFloat = 10.0
    connectivity_interval_s: PositiveFloat = 5.0
    connectivity_max_uavs: Annotated[int, Field(ge=0)] = 500


class Scenario(_Model):
    """A whole scenario. Every section has defaults except what identifies the swarm."""

    scenario: ScenarioSection = ScenarioSection()
    swarm: SwarmSection
    flocking: FlockingSection = FlockingSection()
    trajectory: TrajectorySection
    wind: WindSection = WindSection()
    vehicle: VehicleSection = VehicleSection()
    timing: TimingSection = TimingSection()
    sensing: SensingSection = SensingSection()
    protocol: ProtocolSection = ProtocolSection()
    network: NetworkSection = NetworkSection()
    pingall: PingAllSection = PingAllSection()
    metrics: MetricsSection = MetricsSection()

    @model_validator(mode="after")
    def _cross(self) -> Scenario:
        T0 = self.timing.T0_s
        for key in ("T1_s", "T21_s", "T22_s"):
            if getattr(self.timing, key) < T0 - 1e-12:
                raise ValueError(f"timing.{key} must be at least T0_s ({T0})")
        if self.metrics.interval_s < T0 - 1e-12:
            raise ValueError(f"metrics.interval_s must be at least timing.T0_s ({T0})")
        return self


# --------------------------------------------------------------------------- loading


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    folder = resources.files("simfc") / "data" / "scenarios"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario.

    Raises:
        InputError: if ``name`` is not a built-in scenario.
    """
    if name not in builtin_names():
        raise InputError(
            "scenario",
            f"unknown built-in scenario {name!r} (built-in: {', '.join(builtin_names())})",
        )
    return (resources.files("simfc") / "data" / "scenarios" / f"{name}.toml").read_text()


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, f"not valid TOML ({exc})") from None


def read_raw(spec: str) -> tuple[dict[str, Any], Path | None]:
    """Read a scenario's raw TOML table from a built-in name or a file path.

    Returns the table and the folder relative paths in it resolve against (``None`` for
    built-ins).
    """
    path = Path(spec)
    if spec in builtin_names() and not path.is_file():
        return _parse_toml(builtin_text(spec), spec), None
    if not path.is_file():
        raise InputError(
            "scenario",
            f"{spec!r} is neither a built-in scenario ({', '.join(builtin_names())}) nor a file",
        )
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), f"cannot be read ({exc})") from None
    return _parse_toml(text, str(path)), path.resolve().parent


def validate(raw: dict[str, Any], source: str = "scenario") -> Scenario:
    """Validate a raw table into a :class:`Scenario`, or raise a one-line :class:`InputError`."""
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "required key is missing"
        raise InputError(loc or source, msg) from None


def load(spec: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Load a scenario by built-in name or TOML path and apply ``key=value`` overrides.

    A relative ``trajectory.file`` in a scenario file is resolved against the file's folder.

    Raises:
        InputError: on anything wrong with the scenario or the overrides.
    """
    raw, base = read_raw(spec)
    raw = apply_overrides(raw, overrides)
    traj = raw.get("trajectory")
    if base is not None and isinstance(traj, dict) and isinstance(traj.get("file"), str):
        f = Path(traj["file"])
        if not f.is_absolute():
            traj["file"] = str((base / f).resolve())
    return validate(raw, spec)


# --------------------------------------------------------------------------- overrides


def _section_model(path: list[str]) -> None:
    """Check that a dotted key names a field of the scenario schema."""
    model: type[BaseModel] | None = Scenario
    for i, part in enumerate(path):
        if model is None or part not in model.model_fields:
            raise InputError("--set", f"unknown key {'.'.join(path)!r}")
        annotation = model.model_fields[part].annotation
        model = (
            annotation
            if isinstance(annotation, type) and issubclass(annotation, BaseModel)
            else None
        )
        if model is None and i != len(path) - 1:
            raise InputError("--set", f"unknown key {'.'.join(path)!r}")
    if model is not None:
        raise InputError("--set", f"{'.'.join(path)!r} is a section, not a key")


def parse_value(text: str) -> Any:
    """Parse an override value as a TOML value (``0.2``, ``[3, 2]``, ``true``), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """Return a copy of ``raw`` with ``section.key=value`` overrides applied.

    Setting one of the swarm's forms (``shape``, ``size``, ``uav``) drops the others.
    """
    out: dict[str, Any] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError("--set", f"expected key=value, got {item!r}")
        path = key.split(".")
        _section_model(path)
        node = out
        for part in path[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = {}
            node[part] = child = dict(child)
            node = child
        node[path[-1]] = parse_value(value.strip())
        if path[0] == "swarm" and path[-1] in ("shape", "size", "uav"):
            for other in ("shape", "size", "uav", "backbone"):
                if other != path[-1] and not (path[-1] == "size" and other == "backbone"):
                    node.pop(other, None)
    return out


def dump_toml(scenario: Scenario) -> str:
    """The fully resolved scenario as TOML; :func:`validate` of it gives the same scenario."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    return tomli_w.dumps(data)
