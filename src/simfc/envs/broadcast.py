"""The communication-policy environment: the leaders' status broadcasts, made learnable.

The agent decides, each control period and for each leader (each UAV with followers), whether
that leader broadcasts its status now: Algorithm 2's T21/T22 timers (the knob of the paper's
Table 3) are replaced by the action; everything else (followers' location messages and
beacons, the network, knowledge, SIMFC flight) runs as in ``simfc run``. The reward trades the
growth of NTAD (eq. (18)) against control messages (ACM's count)::

    r_k = -(NTAD_{k+1} - NTAD_k) - message_cost * (M_{k+1} - M_k)

so an episode's return is ``-(NTAD + message_cost * ACM * duration)``.

:class:`BroadcastEnv` is a Gymnasium ``Env`` (one swarm); :class:`BroadcastVectorEnv` a
``VectorEnv`` of ``num_envs`` swarms stepped as one batch. :class:`Algorithm2Rule` gives
Algorithm 2's own decision as an action (the fixed-period baseline, run through the env).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from functools import partial
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from simfc import protocol
from simfc.envs.core import Episodes, ScenarioLike, draw_seeds, load_scenario
from simfc.envs.shards import ShardedCore, Specs, cores
from simfc.errors import InputError
from simfc.messaging import Algorithm2, Due
from simfc.network.base import MsgKind
from simfc.protocol import Periods, ProtocolState
from simfc.scenario import ProtocolSection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# (name, unit, meaning): one leader's observation row
FIELDS: tuple[tuple[str, str, str], ...] = (
    ("since_status", "s", "time since this leader's last status broadcast (take-off: 0)"),
    ("speed_change", "m/s", "|speed - speed at the last broadcast| (Algorithm 2's test)"),
    ("omega_change", "rad/s", "|omega - omega at the last broadcast| (Algorithm 2's test)"),
    ("speed", "m/s", "the leader's horizontal speed"),
    ("omega", "rad/s", "the leader's turn rate"),
)
F = len(FIELDS)


class AgentStatus(Algorithm2):
    """Algorithm 2 with the leaders' status decision taken from :attr:`decision` (``(n,)``
    bool, set before each step); followers' locations and beacons as Algorithm 2."""

    name: ClassVar[str] = "simfc"

    def __init__(self, is_leader: BoolArray) -> None:
        self.is_leader = is_leader
        self.decision = np.zeros(len(is_leader), dtype=bool)
        self.last_sent = np.zeros(len(is_leader))

    def due(
        self,
        periods: Periods,
        section: ProtocolSection,
        st: ProtocolState,
        t: float,
        speed: FloatArray,
        omega: FloatArray,
        manoeuvring: BoolArray | None = None,
        needed: BoolArray | None = None,
        status_age: FloatArray | None = None,
        pos: FloatArray | None = None,
        vel: FloatArray | None = None,
    ) -> tuple[ProtocolState, Due]:
        # (no status requests, no drift test: when the leaders send is the agent's decision)
        send = self.decision & self.is_leader
        changed = protocol.state_changed(section, speed, omega, st)
        st = replace(
            st,
            ref_speed=np.where(send, speed, st.ref_speed),
            ref_omega=np.where(send, omega, st.ref_omega),
            status_sent=st.status_sent + send,
            changes=st.changes + (send & changed),
        )
        self.last_sent = np.where(send, t, self.last_sent)
        st, loc, bea = protocol.follower_step(periods, section, st, t, manoeuvring, needed)
        return st, {MsgKind.STATUS: send, MsgKind.LOCATION: loc, MsgKind.BEACON: bea}


class BroadcastCore:
    """The broadcast task on ``R`` swarms of one scenario, as arrays ``(R, L, ...)``."""

    def __init__(
        self,
        scenario: ScenarioLike = "line",
        overrides: Sequence[str] = (),
        R: int = 1,
        message_cost: float = 0.1,
    ) -> None:
        sc = load_scenario(scenario, overrides)
        if sc.flocking.controller != "simfc":
            raise InputError(
                "flocking.controller", "must be simfc: the env replaces Algorithm 2's decision"
            )
        if message_cost < 0:
            raise InputError("message_cost", f"must be at least 0, got {message_cost}")
        self.episodes = Episodes(sc, R)
        self.R, self.message_cost = R, float(message_cost)
        h = self.episodes.world.hierarchy
        is_leader = np.zeros(h.n, dtype=bool)
        is_leader[h.parent[h.parent >= 0]] = True
        self.leaders = np.flatnonzero(is_leader).astype(np.int64)
        self.leader_ids = [h.ids[i] for i in self.leaders]
        self.L = len(self.leaders)
        n = h.n
        self.rows = (np.arange(R, dtype=np.int64)[:, None] * n + self.leaders[None, :]).ravel()
        self.policy: AgentStatus | None = None
        self.m_prev = np.zeros(R, dtype=np.int64)

    def observe(self) -> FloatArray:
        """Every leader's observation ``(R, L, F)``."""
        carry = self.episodes.carry
        assert carry is not None and self.policy is not None
        st, rows = carry.comms.proto, self.rows
        s = carry.state
        speed = np.hypot(s.vel[rows, 0], s.vel[rows, 1])
        out = np.empty((len(rows), F))
        out[:, 0] = s.t - self.policy.last_sent[rows]
        out[:, 1] = np.abs(speed - st.ref_speed[rows])
        out[:, 2] = np.abs(s.omega[rows] - st.ref_omega[rows])
        out[:, 3] = speed
        out[:, 4] = s.omega[rows]
        return out.reshape(self.R, self.L, F)

    def reset(self, seeds: Sequence[int]) -> FloatArray:
        self.episodes.start(seeds)
        carry = self.episodes.carry
        assert carry is not None
        self.policy = AgentStatus(carry.comms.is_leader)
        carry.comms.policy = self.policy
        self.m_prev = self.episodes.control_messages()
        return self.observe()

    def step(self, actions: NDArray[Any]) -> tuple[FloatArray, FloatArray, bool]:
        """One control period: observations ``(R, L, F)``, rewards ``(R,)``, episode over."""
        assert self.policy is not None
        act = np.asarray(actions).reshape(self.R * self.L)
        decision = np.zeros(len(self.policy.decision), dtype=bool)
        decision[self.rows] = act.astype(bool)
        self.policy.decision = decision
        ep = self.episodes
        done = ep.advance(ep.base_command())
        m = ep.control_messages()
        reward = -(ep.last_ad() + self.message_cost * (m - self.m_prev))
        self.m_prev = m
        return self.observe(), reward, done

    def metrics(self) -> list[dict[str, Any]]:
        """Each swarm's ``metrics.json`` content once its episode is over."""
        return self.episodes.metrics()

    def close(self) -> None:
        self.episodes.close()


class Algorithm2Rule:
    """Algorithm 2's status decision (T21/T22 timers, state-change test) as an action for a
    :class:`BroadcastCore`: the fixed-period baseline flown through the env.

    Call :meth:`reset` after the env's reset, then ``rule()`` before each step for the
    ``(R, L)`` action. Its timers start as ``simfc run``'s, so flying its actions gives the
    metrics of ``simfc run`` with the same T21/T22 (``timing.T21_s``, ``timing.T22_s``) and
    Algorithm 2 as printed (``protocol.status_drift_m = 0``, ``protocol.status_repeats = 0``,
    ``protocol.changes_at_once = false``).
    """

    def __init__(self, core: BroadcastCore, T21_s: float | None = None, T22_s: float | None = None):
        self.core = core
        self.T21_s, self.T22_s = T21_s, T22_s
        self.st: ProtocolState | None = None

    def reset(self) -> None:
        carry = self.core.episodes.carry
        assert carry is not None
        self.st = carry.comms.proto
        p = carry.comms.periods
        self.periods = replace(
            p,
            T21_s=p.T21_s if self.T21_s is None else self.T21_s,
            T22_s=p.T22_s if self.T22_s is None else self.T22_s,
        )
        T22 = np.broadcast_to(
            np.asarray(self.periods.T22_s, dtype=np.float64), self.st.status_due.shape
        )
        # (Algorithm 2 as printed: a change on T21 waits for the tick)
        at_once = np.zeros(self.st.status_due.shape, dtype=bool)
        self.st = replace(self.st, status_period=T22.copy(), at_once=at_once)

    def __call__(self) -> NDArray[np.int8]:
        ep = self.core.episodes
        assert ep.carry is not None and ep.sim is not None and self.st is not None
        s = ep.carry.state
        speed = np.hypot(s.vel[:, 0], s.vel[:, 1])
        t = ep.carry.k * ep.sim.T0
        # Algorithm 2 as printed: no copies of a change's status (a change on T21 at the next
        # tick: the timers' at_once, reset; no drift test, which needs the leaders' position
        # estimates of the step to come)
        section = ep.sim.scenario.protocol.model_copy(update={"status_repeats": 0})
        self.st, send = protocol.leader_step(self.periods, section, self.st, t, speed, s.omega)
        return send[self.core.rows].reshape(self.core.R, self.core.L).astype(np.int8)


def _box(core: BroadcastCore) -> gymnasium.spaces.Box:
    """One swarm's observation space ``(L, F)``: speeds are within v_max (the dynamics clip
    them; a margin for rounding), turn rates within pi / T0 (an EWMA of heading changes per
    period), times within the episode."""
    w = core.episodes.world
    v = w.params.v_max * (1.0 + 1e-6)
    om = math.pi / w.T0 * (1.0 + 1e-6)
    hi = np.array([w.steps * w.T0 + w.T0, v, 2.0 * om, v, om])
    lo = np.array([0.0, 0.0, 0.0, 0.0, -om])
    return gymnasium.spaces.Box(
        np.tile(lo, (core.L, 1)), np.tile(hi, (core.L, 1)), dtype=np.float64
    )


class BroadcastEnv(gymnasium.Env):
    """One swarm's status broadcasts, Gymnasium API.

    Observation ``(L, F)``: one row per leader (``leader_ids``), the fields of ``FIELDS``.
    Action ``MultiBinary(L)``: 1 = that leader broadcasts its status now. Reward: see the
    module. The last step's info holds ``"metrics"`` (the run's ``metrics.json`` content).

    Args:
        scenario, overrides: as ``simfc run`` (the controller must be ``simfc``).
        message_cost: NTAD metres one control message is worth (the trade-off weight).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        scenario: ScenarioLike = "line",
        overrides: Sequence[str] = (),
        message_cost: float = 0.1,
        render_mode: str | None = None,
    ) -> None:
        self.core = BroadcastCore(scenario, overrides, 1, message_cost)
        self.leader_ids = list(self.core.leader_ids)
        self.observation_space = _box(self.core)
        self.action_space = gymnasium.spaces.MultiBinary(self.core.L)
        self.render_mode = render_mode
        self._done = True
        self.last_metrics: dict[str, Any] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        super().reset(seed=seed)
        run_seed = int(seed) if seed is not None else draw_seeds(self.np_random, 1)[0]
        obs = self.core.reset([run_seed])
        self._done = False
        self.last_metrics = None
        return obs[0], {}

    def step(self, action: NDArray[Any]) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise InputError("step", "the episode is over; call reset()")
        obs, rew, done = self.core.step(np.asarray(action).reshape(1, self.core.L))
        info: dict[str, Any] = {}
        if done:
            self._done = True
            self.last_metrics = self.core.metrics()[0]
            info["metrics"] = self.last_metrics
        return obs[0], float(rew[0]), False, done, info

    def close(self) -> None:
        self.core.episodes.close()


class BroadcastVectorEnv(VectorEnv):
    """``num_envs`` swarms' status broadcasts as one batch, Gymnasium ``VectorEnv``.

    All swarms end together; autoreset is same-step: the final observation is in
    ``info["final_obs"]`` and each run's metrics in ``info["final_info"]["metrics"]``.
    ``reset(seed=s)`` flies sub-env ``r`` with scenario seed ``s + r``. ``workers`` above 1
    steps the swarms in that many processes, one batch each
    (:class:`simfc.envs.shards.ShardedCore`): the same numbers, on as many cores.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 8,
        scenario: ScenarioLike = "line",
        overrides: Sequence[str] = (),
        message_cost: float = 0.1,
        workers: int = 1,
    ) -> None:
        make = partial(BroadcastCore, scenario, tuple(overrides), message_cost=message_cost)

        def specs(c: BroadcastCore) -> Specs:
            return {"obs": ((c.L, F), "float64"), "rew": ((), "float64"), "act": ((c.L,), "int8")}

        c, core = cores(make, num_envs, workers, specs)
        self.core: BroadcastCore | ShardedCore = core
        self.num_envs = num_envs
        self.episode_steps = c.episodes.steps  # control periods per episode
        self.leader_ids = list(c.leader_ids)
        self.single_observation_space = _box(c)
        self.single_action_space = gymnasium.spaces.MultiBinary(c.L)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rng: np.random.Generator | None = None
        self._started = False

    def _seeds(self, seed: int | Sequence[int] | None) -> list[int]:
        if seed is None:
            if self._rng is None:
                self._rng, _ = seeding.np_random()
            return draw_seeds(self._rng, self.num_envs)
        if isinstance(seed, int):
            self._rng, _ = seeding.np_random(seed)
            return [seed + r for r in range(self.num_envs)]
        seeds = [int(s) for s in seed]
        self._rng, _ = seeding.np_random(seeds[0])
        return seeds

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        obs = self.core.reset(self._seeds(seed))
        self._started = True
        return obs, {}

    def step(
        self, actions: NDArray[Any]
    ) -> tuple[FloatArray, FloatArray, BoolArray, BoolArray, dict[str, Any]]:
        if not self._started:
            raise InputError("step", "call reset() first")
        obs, rew, done = self.core.step(actions)
        R = self.num_envs
        infos: dict[str, Any] = {}
        if done:
            every = np.ones(R, dtype=bool)
            metrics = np.empty(R, dtype=object)
            metrics[:] = self.core.metrics()
            infos = {
                "final_obs": obs,
                "_final_obs": every,
                "final_info": {"metrics": metrics, "_metrics": every},
                "_final_info": every,
            }
            obs = self.core.reset(self._seeds(None))
        return obs, rew, np.zeros(R, dtype=bool), np.full(R, done), infos

    def close_extras(self, **kwargs: Any) -> None:
        self.core.close()
