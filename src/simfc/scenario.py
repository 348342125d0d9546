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

import re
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

from simfc import limits as lim
from simfc.errors import InputError
from simfc.fault_schema import ElectionSection, FaultsSection
from simfc.plugins import BUILTIN_TRAJECTORIES, trajectory_kinds

# every number is finite and in a range (simfc.limits; docs/model.md, "Input limits")
PositiveFloat = Annotated[float, Field(gt=0.0, le=lim.MAX_MAGNITUDE, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0.0, le=lim.MAX_MAGNITUDE, allow_inf_nan=False)]
Vec2 = lim.Vec2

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

    name: lim.Name = "unnamed"
    seed: lim.Seed = 1
    duration_s: lim.Duration | None = None


class UavSpec(_Model):
    """One UAV of the explicit swarm form (``[[swarm.uav]]``)."""

    id: Annotated[str, Field(min_length=1, max_length=lim.MAX_NAME)]
    layer: lim.Layer
    follows: Annotated[str, Field(max_length=lim.MAX_NAME)] | None = None
    position_m: Vec2 | None = None


class SwarmSection(_Model):
    """``[swarm]``: the hierarchy in one of three forms, and where each layer flies.

    ``shape = [3, 2]`` (3 backbone leaders, 2 followers each; more entries, more layers),
    ``size = 25`` with ``backbone = 5`` (followers shared out evenly), or an explicit ``uav``
    list. The initial formation puts backbone leaders on a ring of ``leader_spacing_m`` round the
    root and each leader's followers on a ring of ``follower_radius_m`` round it (a sunflower
    spiral for clusters too big for one ring).
    """

    shape: Annotated[list[lim.UavCount], Field(max_length=lim.MAX_DEPTH)] | None = None
    size: lim.UavCount | None = None
    backbone: lim.UavCount | None = None
    uav: Annotated[list[UavSpec], Field(max_length=lim.MAX_LIST)] | None = None
    layer_altitude_m: Annotated[list[lim.Altitude], Field(max_length=lim.MAX_DEPTH)] | None = None
    layer_step_m: lim.Metres = 10.0
    leader_spacing_m: lim.Metres = 40.0
    follower_radius_m: lim.Metres = 15.0
    initial_jitter_m: lim.MetresOrZero = 0.0

    @model_validator(mode="after")
    def _one_form(self) -> SwarmSection:
        forms = [self.shape is not None, self.size is not None, self.uav is not None]
        if sum(forms) != 1:
            raise ValueError("give exactly one of shape, size (with backbone) or uav")
        if self.shape is not None and len(self.shape) < 1:
            raise ValueError("shape must not be empty")
        if self.uav is not None and len(self.uav) == 0:
            raise ValueError("the swarm is empty")
        n = lim.swarm_size(self)
        if n > lim.MAX_UAVS:
            raise ValueError(f"{n} UAVs: more than the {lim.MAX_UAVS} a scenario may hold")
        if self.size is not None:
            backbone = self.backbone if self.backbone is not None else 1
            if backbone > self.size:
                raise ValueError(f"backbone ({backbone}) exceeds size ({self.size})")
        elif self.backbone is not None:
            raise ValueError("backbone is only used with size")
        return self


class FlockingSection(_Model):
    """``[flocking]``: the controller and its parameters (eqs (1)-(8), Table 1).

    ``threat_scope``: ``"layer"`` (default): every UAV of one's layer, heard on the layer's
    channel, is a neighbour, and the threat set is those within ``threat_radius_m`` (default
    ``r1 + max(r1, 4 m)``); ``"siblings"``: the paper's N_i and threat set (3)/(12), siblings
    under the same leader closer than r1 (``threat_radius_m`` default r1).
    ``threat_horizon_s`` (layer scheme): a pair is also a threat when its closest approach
    within this time, at the known velocities, is within the threat radius; it stays one for
    ``threat_hold_s`` after it last was (a noisy range must not switch a resolution on and
    off). See :mod:`simfc.separation`.
    ``band_pull`` (layer scheme): inside the outer fifth of its band a follower is pulled back
    by a quadratic well of this gain (default 0: eq. (4) as printed, no force inside the band;
    an option: 0.1 cleared one dense case and broke another, ``docs/model.md``).
    ``root_gain_per_s`` is the root's path-tracking gain (the root flies its trajectory).
    """

    controller: str = "simfc"
    r1_m: lim.Metres = DEFAULT_R1_M
    r2_m: lim.Metres = DEFAULT_R2_M
    k1: lim.Gain = 0.5
    k2: lim.Gain = 0.5
    v_max_mps: lim.Speed = DEFAULT_V_MAX_MPS
    threat_scope: Literal["siblings", "layer"] = "layer"
    threat_radius_m: lim.Metres | None = None
    threat_horizon_s: lim.DurationOrZero = 3.0
    threat_hold_s: lim.DurationOrZero = 1.0
    band_pull: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.0
    root_gain_per_s: lim.GainOrZero = 0.5

    @model_validator(mode="after")
    def _r1_below_r2(self) -> FlockingSection:
        if self.r1_m >= self.r2_m:
            raise ValueError(f"r1_m ({self.r1_m}) must be less than r2_m ({self.r2_m})")
        t = self.threat_radius_m
        if t is not None and not self.r1_m <= t < self.r2_m:
            raise ValueError(
                f"threat_radius_m ({t}) must be at least r1_m ({self.r1_m}) and below "
                f"r2_m ({self.r2_m})"
            )
        return self


class TrajectorySection(_Model):
    """``[trajectory]``: the root's path (Sec. V).

    ``line``: ``length_m`` along ``heading_deg`` (0 = east, counter-clockwise).
    ``circle``: once round a circle of circumference ``length_m`` (``laps`` times), turning left
    (``turn = "left"``) or right, starting on ``heading_deg``.
    ``waypoints``: straight legs through ``waypoints_m`` at ``speed_mps``, each corner flown as an
    arc at ``turn_rate_dps`` (default 6 deg/s, twice aviation's standard rate: 95 m radius at
    10 m/s; a sharp corner outruns what the followers can learn of it), tangent to both legs;
    0: corners taken at once.
    ``track``: a recorded track, CSV with columns ``t,x,y`` (s, m, m), e.g. a flown root.
    Other kinds come from :func:`simfc.trajectory.register` or the ``simfc.trajectories``
    entry-point group; they read the same keys.
    """

    kind: str = "line"
    length_m: lim.PathLength | None = None
    speed_mps: lim.Speed = DEFAULT_SPEED_MPS
    heading_deg: lim.Angle = 0.0
    start_m: Vec2 = (0.0, 0.0)
    laps: lim.Laps = 1.0
    turn: Literal["left", "right"] = "left"
    waypoints_m: Annotated[list[Vec2], Field(max_length=lim.MAX_LIST)] | None = None
    turn_rate_dps: lim.TurnRateDegOrZero = 6.0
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
    """``[wind]``: mean wind plus an Ornstein-Uhlenbeck gust per UAV (see ``environment``).

    ``gust_correlation``: the correlation coefficient between two UAVs' gusts (0: independent,
    the default; 1: one gust for the whole swarm).
    """

    mean_mps: lim.WindSpeed = 2.0
    direction_deg: lim.Angle = 45.0
    gust_sigma_mps: lim.WindSpeed = 0.5
    gust_tau_s: lim.TimeConstant = 2.0
    gust_correlation: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.0


class VehicleSection(_Model):
    """``[vehicle]``: velocity tracking and the energy model of eq. (10).

    Defaults describe a DJI M100-class quadrotor (the paper's prototype): 3.6 kg, four 13-inch
    rotors, propulsive efficiency 0.7.
    """

    tau_s: lim.TimeConstant = 0.5
    a_max_mps2: lim.Accel = 4.0
    altitude_gain_per_s: lim.Gain = 1.0
    mass_kg: lim.Mass = 3.6
    rotor_area_m2: lim.RotorArea = 0.34
    drag_area_m2: lim.Area = 0.1
    air_density_kgpm3: lim.AirDensity = 1.225
    efficiency: lim.Efficiency = 0.7


class TimingSection(_Model):
    """``[timing]``: the periods of Sec. IV-B (T0 control, T1 threat messages, T21/T22 leader)."""

    T0_s: lim.ControlPeriod = DEFAULT_T0_S
    T1_s: lim.Period = DEFAULT_T1_S
    T21_s: lim.Period = DEFAULT_T21_S
    T22_s: lim.Period = DEFAULT_T22_S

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

    bias_sigma_m: lim.MetresOrZero = 1.5
    bias_tau_s: lim.TimeConstant = 60.0
    noise_sigma_m: lim.MetresOrZero = 0.5
    update_s: lim.Period = 0.2


class RssSection(_Model):
    """``[sensing.rss]``: Wi-Fi RSS ranging, eqs (11)-(13).

    ``RSS = A - 10 q log10(d) + w``, ``w ~ N(0, shadowing_sigma_db^2)`` per packet. The defaults
    are free-space-like air-to-air values: A is the RSS at 1 m for 20 dBm transmit power,
    ``20 - 20 log10(4 pi / lambda)``: -20.0 dBm at 2.4 GHz and -26.4 dBm at 5.2 GHz, with
    q = 2.0 and 2 dB shadowing. ``ewma_weight`` is the alpha of eq. (13).

    ``ap_beacons``: a follower also samples its leader's RSS from the link-layer beacons its
    leader's radio sends every 102.4 ms (the cluster AP's, or on the backbone the ad hoc
    network's), as Wi-Fi stations track their AP's signal: ``round(T0 / 102.4 ms)`` samples
    (at least one) per control period, where the RSS is above the receiver's sensitivity
    (``network.channel``: noise floor + ``sinr_50_db``). They are link-layer frames, not the
    scheme's control messages: ACM does not count them (``docs/model.md``).

    ``overhear``: every frame on a channel a UAV listens on gives it an RSS sample of the
    frame's sender, whoever it is addressed to (a radio that reports the RSS of every frame it
    decodes, as the paper's integrated sensing assumes; a station in plain managed mode drops
    frames for others in its NIC: false). The simulator evaluates them within the neighbour
    list's cutoff, for the last hop of every delivered message.
    """

    A_2g4_dbm: lim.Dbm = -20.0
    A_5g_dbm: lim.Dbm = -26.4
    q: lim.PathLossExponent = 2.0
    shadowing_sigma_db: lim.DbSpread = 2.0
    ewma_weight: lim.Fraction = 0.3
    ap_beacons: bool = True
    overhear: bool = True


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
    rss_fusion_m: lim.Metres | None = None
    leader_timeout_s: lim.Duration = 15.0


class ProtocolSection(_Model):
    """``[protocol]``: Algorithm 2's state-change test and the message sizes.

    A leader's flying state has changed when its turn rate moved by more than
    ``omega_threshold_radps`` (default: a standard-rate turn, 3 deg/s, the smallest manoeuvre
    aviation names) or its speed by more than ``speed_threshold_mps`` (10 % of the paper's
    cruise speed) since its last broadcast; gust noise stays below both. Followers also send a
    presence beacon on their cluster channel every ``beacon_s`` (0: never), so that siblings
    can range them by RSS before they are threats; with the layer separation scheme a follower
    that flies more than ``speed_threshold_mps`` off its leader's velocity beacons every
    ``beacon_fast_s`` (0: never faster). With ``beacon_on_demand`` (default) a follower's beacon
    goes out every ``beacon_s`` only while someone needs it (it knows a UAV other than its
    leader within the neighbour radius, or it manoeuvres), else once every idle period
    (``docs/model.md``, "Presence beacons on demand"); false: every ``beacon_s`` regardless.
    A follower whose leader's last status is older than ``T22 + status_request_s`` asks its
    leader for one (a unicast STATUS_REQUEST, again every ``status_request_s`` while none
    comes), and the leader broadcasts its status at its next control period (0: never ask,
    the paper's Algorithm 2; ``docs/model.md``, "Status requests").
    A leader more than ``status_drift_m`` from where eq. (9) puts it from its last status
    (its followers' prediction, on its own position estimate) sends its status at once, a
    change of state (0: never, the paper's Algorithm 2); a status sent on a change goes out
    again at the next ``status_repeats`` control periods (0: once, the paper's; statuses are
    never acknowledged; ``docs/model.md``, "Statuses on drift").
    ``changes_at_once``: a leader on T21 that sees its state change beyond the thresholds
    sends its status at once, as on T22, where its fix is better than the wait
    (:func:`simfc.protocol.changes_pay`) and its channel does not slow its beacons twofold
    (false: at its next T21 tick, the paper's Algorithm 2; ``docs/model.md``, "Changes at
    once").
    Where a UAV's radio measures its channel busier than ``beacon_busy_target`` (the
    ``channel`` backend's busy ratio), its beacon periods stretch by a factor that integrates
    ``busy / target`` (:func:`simfc.protocol.congestion_step`; 0: never; ``docs/model.md``,
    "Beacons under congestion").
    Sizes are the UDP payloads of the wire format (``docs/wire-format.md``).
    """

    omega_threshold_radps: lim.TurnRate = 0.0524  # a standard-rate turn, 3 deg/s
    speed_threshold_mps: lim.Speed = 1.0
    beacon_s: lim.PeriodOrZero = 1.0
    beacon_fast_s: lim.PeriodOrZero = 0.2
    beacon_on_demand: bool = True
    status_request_s: lim.PeriodOrZero = 2.0
    status_drift_m: lim.MetresOrZero = 3.0
    changes_at_once: bool = True
    status_repeats: Annotated[int, Field(ge=0, le=5)] = 1
    beacon_busy_target: lim.BusyRatio = 0.5
    status_bytes: lim.Payload = 57
    request_bytes: lim.Payload = 55
    location_bytes: lim.Payload = 55
    ping_bytes: lim.Payload = 64


class ChannelSection(_Model):
    """``[network.channel]``: constants of the fast statistical Wi-Fi model (``network/channel``).

    See ``docs/network.md`` for each one's meaning and source.
    """

    noise_floor_dbm: lim.Dbm = -95.0
    cs_threshold_dbm: lim.Dbm = -82.0
    rate_2g4_mbps: lim.Rate = 6.0
    rate_5g_mbps: lim.Rate = 6.0
    sinr_50_db: lim.Db = 5.0
    sinr_slope_db: lim.DbSlope = 1.0
    slot_us: lim.Microseconds = 9.0
    difs_us: lim.Microseconds = 34.0
    cw_min: lim.Window = 15
    retry_limit: lim.Retries = 7
    queue_packets: lim.QueueLength = 50
    msdu_lifetime_ms: lim.MillisecondsOrZero = 524.288  # dot11MaxTransmitMSDULifetime, 512 TU
    cluster_channels: list[int] | None = None
    channel_plan: Literal["auto", "per-layer", "per-cluster"] = "auto"
    per_layer_max_uavs: Annotated[int, Field(ge=1)] = 200
    backbone_channel: int = 1
    hello_s: lim.RoutingPeriod = 2.0
    tc_s: lim.RoutingPeriod = 5.0
    neighbor_hold_s: lim.Period = 6.0
    hello_bytes: lim.Payload = 48
    tc_bytes: lim.Payload = 64
    # added with the channel backend (docs/network.md gives each one's source)
    basic_rate_mbps: lim.Rate = 6.0  # broadcasts and ACKs (802.11a/g mandatory rate)
    sifs_us: lim.Microseconds = 16.0  # 802.11a SIFS (802.11g: 10 us + 6 us signal extension)
    preamble_us: lim.Microseconds = 20.0  # OFDM PLCP preamble (16 us) + SIGNAL symbol (4 us)
    symbol_us: lim.Microseconds = 4.0  # OFDM symbol (3.2 us + 0.8 us guard interval)
    mac_overhead_bytes: lim.Overhead = 36  # MAC header 24 + FCS 4 + LLC/SNAP 8
    ip_udp_overhead_bytes: lim.Overhead = 28  # IPv4 20 + UDP 8
    ack_bytes: lim.Payload = 14  # 802.11 ACK frame
    cw_max: lim.Window = 1023  # 802.11a/g aCWmax
    interference_floor_dbm: lim.Dbm = -95.0  # weaker interferers are ignored (= noise floor)
    interference_margin_db: lim.DbSpread = 10.0  # ... and those this far below what could hurt
    topology_hold_s: lim.Period = 15.0  # OLSR TOP_HOLD_TIME = 3 x TC_INTERVAL
    # frames that join idle interfaces in the same slot go out together, without backoff
    synchronous_starts: bool = True
    # same-slot collisions of a period's first frames from the period's timeline (cliques)
    burst_timeline: bool = True

    @model_validator(mode="after")
    def _channels_exist(self) -> ChannelSection:
        lim.check_channels(self.backbone_channel, self.cluster_channels)
        if self.cw_min > self.cw_max:
            raise ValueError(f"cw_min ({self.cw_min}) must not exceed cw_max ({self.cw_max})")
        return self


class NetworkSection(_Model):
    """``[network]``: which backend carries the messages (``ideal``, ``channel``, ``ns3``).

    ``send_jitter_s``: a message leaves its UAV ``U[0, send_jitter_s)`` after the control tick
    that made it (the UAVs' flight computers are not in lock-step; 0: every message of a period
    leaves at its start). Every backend gets the same departure times.
    ``tick_spread_s``: the UAVs' flight computers are not phase-locked either: each UAV's
    control tick sits a fixed ``U[0, tick_spread_s)`` after the common grid (drawn once per
    run), and its messages leave that much later (0: every UAV ticks at once, so a layer's
    periodic frames all contend in the same few milliseconds).
    """

    backend: str = "channel"
    send_jitter_s: lim.PeriodOrZero = 0.002
    tick_spread_s: lim.PeriodOrZero = 0.05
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
    measurement after a warm-up). ``max_pings_per_s`` bounds the whole swarm's round-robin
    load (default 100 requests/s: a swarm of over 100 UAVs pings each peer less often than
    every ``interval_s``, so a big swarm's backbone is not flooded by the application; None:
    unbounded, the paper's rate at any size).
    """

    enabled: bool = True
    pattern: Literal["round-robin", "all-pairs"] = "round-robin"
    peers: lim.UavCount | None = None
    interval_s: lim.Period = 1.0
    max_pings_per_s: Annotated[float, Field(gt=0.0, le=1.0e6, allow_inf_nan=False)] | None = 100.0
    timeout_s: lim.Period = 1.0
    start_s: lim.DurationOrZero = 10.0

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

    interval_s: lim.Period = 1.0
    record_interval_s: lim.Period = 1.0
    warmup_s: lim.DurationOrZero = 10.0
    connectivity_interval_s: lim.Period = 5.0
    connectivity_max_uavs: Annotated[int, Field(ge=0, le=lim.MAX_CONNECTIVITY_UAVS)] = 500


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
    faults: FaultsSection = FaultsSection()
    election: ElectionSection = ElectionSection()

    @model_validator(mode="after")
    def _cross(self) -> Scenario:
        T0 = self.timing.T0_s
        for key in ("T1_s", "T21_s", "T22_s"):
            if getattr(self.timing, key) < T0 - 1e-12:
                raise ValueError(f"timing.{key} must be at least T0_s ({T0})")
        spread = self.network.tick_spread_s + self.network.send_jitter_s
        if spread > T0 + 1e-12:
            raise ValueError(
                f"network.tick_spread_s + network.send_jitter_s ({spread:g}) must not exceed "
                f"timing.T0_s ({T0}): a message must leave within its control period"
            )
        if self.metrics.interval_s < T0 - 1e-12:
            raise ValueError(f"metrics.interval_s must be at least timing.T0_s ({T0})")
        for key in ("hello_s", "tc_s"):
            every = getattr(self.network.channel, key)
            if every * lim.MAX_ROUTING_PER_PERIOD < T0 - 1e-12:
                raise ValueError(
                    f"network.channel.{key}: {every} s is more than "
                    f"{lim.MAX_ROUTING_PER_PERIOD} packets per node per period T0 ({T0} s)"
                )
        tr = self.trajectory
        path_s = lim.path_duration_s(tr)
        if self.scenario.duration_s is None and path_s > lim.MAX_DURATION_S:
            raise ValueError(
                f"trajectory: the root's path takes {path_s:.3g} s, more than "
                f"{lim.MAX_DURATION_S:g} s (set scenario.duration_s, or a shorter path)"
            )
        if tr.kind != "track" and tr.speed_mps > self.flocking.v_max_mps:
            raise ValueError(
                f"flocking.v_max_mps: {self.flocking.v_max_mps} is below the root's path speed "
                f"(trajectory.speed_mps = {tr.speed_mps}); the swarm could not keep up"
            )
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


_FIELD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*")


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
        head, sep, rest = msg.partition(": ")
        if sep and _FIELD.fullmatch(head):  # a section's check naming its field first
            loc, msg = (f"{loc}.{head}" if loc else head), rest
        raise InputError(loc or source, " ".join(msg.split())) from None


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
