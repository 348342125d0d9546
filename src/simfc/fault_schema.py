"""The ``[faults]`` and ``[election]`` sections of a scenario (validated like every other).

Faults are events between control periods (``docs/model.md``, "Faults and re-election"):

- ``[[faults.uav]]``: a UAV fails at ``at_s`` (or at a time drawn in ``at_range_s`` from the
  run's seed): ``kind = "crash"`` (it falls out of the swarm: on the ground, radio off, for
  good) or ``"silent"`` (its radio is off and it keeps flying; with ``until_s`` the radio comes
  back and the UAV rejoins). The UAV is named by ``id``, or drawn from the run's seed among the
  leaders (UAVs with followers) of layer ``random_leader_layer``; ``root = true`` names the root.
- ``[[faults.link]]``: receptions are lost with mean probability ``loss`` in ``[from_s,
  until_s)``; with ``burst_s > 0`` losses come in bursts (a Gilbert-Elliott chain: all lost
  in the bad state, whose mean sojourn is ``burst_s``), per receiving UAV (``scope = "uav"``)
  or per radio channel (``scope = "channel"``); ``uavs`` / ``channels`` restrict it.
  ``model``: who draws the loss: ``"simfc"`` (at the network's output, the same draws on every
  backend), ``"ns3"`` (ns-3's own ``RateErrorModel`` on the receivers' PHYs, the ``ns3``
  backend only, i.i.d. only: ns-3 has no time-based burst model), ``"auto"`` (the default:
  ``"ns3"`` where it can, on the ``ns3`` backend for an i.i.d. entry, else ``"simfc"``).
- ``[[faults.gnss]]``: ``kind = "outage"`` (no fixes: the UAVs dead-reckon, with a velocity
  error of ``drift_mps``) or ``"jump"`` (the fixes are off by ``jump_m``) in a window.
- ``[[faults.rss]]``: every RSS sample the listed UAVs take is off by ``bias_db`` in a window.

What needs the hierarchy or the run's length (unknown ids, times past the end) is checked when
the world is built (:func:`simfc.faults.check`), in one line naming the field.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from simfc import limits as lim

Probability = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
Time = lim.DurationOrZero
UavId = Annotated[str, Field(min_length=1, max_length=lim.MAX_NAME)]
MAX_FAULTS = 1_000  # entries of one list (a scenario, not a fault log)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _Window(_Model):
    """A time window ``[from_s, until_s)`` (``until_s`` unset: to the end of the run)."""

    from_s: Time = 0.0
    until_s: Time | None = None

    @model_validator(mode="after")
    def _ordered(self) -> _Window:
        if self.until_s is not None and self.until_s <= self.from_s:
            raise ValueError(f"until_s: {self.until_s} is not after from_s ({self.from_s})")
        return self


class UavFault(_Model):
    """One ``[[faults.uav]]`` entry: which UAV fails, when, and how."""

    kind: Literal["crash", "silent"] = "crash"
    id: UavId | None = None
    random_leader_layer: lim.Layer | None = None
    root: bool = False
    at_s: Time | None = None
    at_range_s: tuple[Time, Time] | None = None
    until_s: Time | None = None

    @model_validator(mode="after")
    def _one_of(self) -> UavFault:
        named = sum([self.id is not None, self.random_leader_layer is not None, self.root])
        if named != 1:
            raise ValueError("give exactly one of id, random_leader_layer, root = true")
        if (self.at_s is None) == (self.at_range_s is None):
            raise ValueError("at_s: give exactly one of at_s and at_range_s")
        if self.at_range_s is not None and self.at_range_s[1] <= self.at_range_s[0]:
            raise ValueError(f"at_range_s: {list(self.at_range_s)} is not an interval")
        if self.until_s is not None:
            if self.kind == "crash":
                raise ValueError('until_s: a crashed UAV does not come back (kind = "silent")')
            first = self.at_s if self.at_s is not None else self.at_range_s[1]  # type: ignore[index]
            if self.until_s <= first:
                raise ValueError(f"until_s: {self.until_s} is not after the failure ({first})")
        return self


class LinkFault(_Window):
    """One ``[[faults.link]]`` entry: reception loss in a window, i.i.d. or in bursts."""

    loss: Probability = 0.0
    burst_s: lim.DurationOrZero = 0.0
    scope: Literal["uav", "channel"] = "uav"
    uavs: Annotated[list[UavId], Field(min_length=1, max_length=lim.MAX_UAVS)] | None = None
    channels: (
        Annotated[list[Annotated[int, Field(ge=1, le=196)]], Field(min_length=1, max_length=64)]
        | None
    ) = None
    model: Literal["auto", "simfc", "ns3"] = "auto"

    @model_validator(mode="after")
    def _scoped(self) -> LinkFault:
        if self.channels is not None and self.scope != "channel":
            raise ValueError('channels: only with scope = "channel"')
        if self.uavs is not None and self.scope != "uav":
            raise ValueError('uavs: only with scope = "uav"')
        if self.burst_s > 0 and self.loss >= 1.0:
            raise ValueError("loss: bursts need loss < 1 (a chain that never leaves the bad state)")
        if self.model == "ns3" and self.burst_s > 0:
            raise ValueError(
                'model: "ns3" draws i.i.d. loss only (ns-3 has no time-based burst model); '
                'use model = "simfc" or "auto" for burst_s > 0'
            )
        return self

    def native(self, backend: str) -> bool:
        """Is this entry's loss drawn by ns-3's own error model on ``backend``?"""
        return backend == "ns3" and self.model != "simfc" and self.burst_s == 0 and self.loss > 0


class GnssFault(_Window):
    """One ``[[faults.gnss]]`` entry: an outage or a jump of the listed UAVs' fixes."""

    kind: Literal["outage", "jump"] = "outage"
    uavs: Annotated[list[UavId], Field(min_length=1, max_length=lim.MAX_UAVS)] | None = None
    drift_mps: Annotated[float, Field(ge=0.0, le=lim.MAX_SPEED_MPS, allow_inf_nan=False)] = 0.2
    jump_m: lim.Vec2 = (0.0, 0.0)


class RssFault(_Window):
    """One ``[[faults.rss]]`` entry: a bias on every RSS sample the listed UAVs take."""

    uavs: Annotated[list[UavId], Field(min_length=1, max_length=lim.MAX_UAVS)] | None = None
    bias_db: lim.Db = 0.0


class FaultsSection(_Model):
    """``[faults]``: the run's failures; empty lists (the default) change nothing."""

    uav: Annotated[list[UavFault], Field(max_length=MAX_FAULTS)] = []
    link: Annotated[list[LinkFault], Field(max_length=MAX_FAULTS)] = []
    gnss: Annotated[list[GnssFault], Field(max_length=MAX_FAULTS)] = []
    rss: Annotated[list[RssFault], Field(max_length=MAX_FAULTS)] = []

    @property
    def any(self) -> bool:
        return bool(self.uav or self.link or self.gnss or self.rss)


class ElectionSection(_Model):
    """``[election]``: re-election of a leader that has fallen silent (``docs/model.md``).

    ``timeout_s``: a follower that has heard nothing from its leader for this long, while it
    still hears others, declares it lost (unset: ``sensing.leader_timeout_s``).
    ``announce_repeats``: ELECT messages a successor sends, every ``announce_s``.
    ``enabled = false``: followers hold, as the paper's protocol does.
    """

    enabled: bool = True
    timeout_s: lim.Duration | None = None
    announce_repeats: Annotated[int, Field(ge=1, le=100)] = 3
    announce_s: lim.Period = 1.0
    elect_bytes: lim.Payload = 57  # the wire format's ELECT datagram (docs/wire-format.md)
