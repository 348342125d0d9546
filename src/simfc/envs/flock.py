"""The flocking environment: each follower UAV is an agent that chooses its velocity command.

:class:`FlockEnv` is a PettingZoo ``ParallelEnv`` of one swarm; :class:`FlockVectorEnv` is a
Gymnasium ``VectorEnv`` of ``num_envs`` swarms stepped as one batch (each sub-env a whole swarm:
observations ``(agents, D)``, actions ``(agents, 2)``), which is also the batched parallel env
(per-agent rewards in ``info["agent_rewards"]``). Both sit on :class:`FlockCore`.

Observation of follower i (what it *knows*, the controller's Observation; ``docs/rl.md``):
the predicted leader offset and velocity (eq. (9)), the leader state's age, whether leader
knowledge is held, its own velocity, the scenario controller's command (the residual base), the
ranges (GNSS fused with RSS) of its ``K`` nearest known neighbours and whether each is in its
threat set (eq. (12)). Action: a horizontal velocity ``(2,)`` (m/s), its norm clipped to
``v_max``; with ``residual=True`` it is added to the controller's command. The vertical part is
always the controller's (altitude hold, vertical resolution). Reward: :class:`FlockReward`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from simfc.controllers.base import Observation
from simfc.controllers.simfc import predict_leader
from simfc.envs.core import Episodes, ScenarioLike, draw_seeds, load_scenario, peek
from simfc.envs.shards import ShardedCore, Specs, cores
from simfc.errors import InputError
from simfc.vec import dot_rows, norm_rows

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# (name, width, unit, meaning): the observation layout, in order (docs/rl.md prints it)
BASE_FIELDS: tuple[tuple[str, int, str, str], ...] = (
    ("leader_offset", 3, "m", "predicted leader position minus own GNSS estimate, eq. (9)"),
    ("leader_vel", 3, "m/s", "predicted leader velocity, eq. (9)"),
    ("leader_age", 1, "s", "age of the leader state held (0 without leader knowledge)"),
    ("has_leader", 1, "0/1", "leader knowledge held (fresher than sensing.leader_timeout_s)"),
    ("own_vel", 3, "m/s", "own velocity"),
    ("base_cmd", 2, "m/s", "the scenario controller's horizontal command (the residual base)"),
)
BASE_DIM = sum(w for _, w, _, _ in BASE_FIELDS)


@dataclass(frozen=True)
class FlockReward:
    """Weights of follower i's reward after each control period (all terms are penalties)::

        r_i = -(annulus * [d_iL outside [r1, r2]] + adjust * |d_iL(k+1) - d_iL(k)|
                + collision * #{j : d_ij < r1} + energy * dE_i)

    ``d_iL`` the true follower-leader distance (the recorder's), ``|d(k+1) - d(k)|`` the adjust
    distance of eq. (14) over one control period (its sum over an episode bounds the pair's
    TAD from above), the neighbours closer than r1 (collisions), ``dE_i`` the energy of eq. (10)
    used in the period (J).
    """

    annulus: float = 1.0
    adjust: float = 1.0
    collision: float = 10.0
    energy: float = 1e-3


def obs_layout(k: int) -> list[tuple[str, int, str, str]]:
    """The observation's fields for ``k`` neighbours: name, width, unit, meaning."""
    return [
        *BASE_FIELDS,
        ("neighbor_range", k, "m", "ranges of the k nearest known neighbours (r2: none)"),
        ("neighbor_threat", k, "0/1", "each of those is in the threat set (RSS, eq. (12))"),
    ]


def nearest(
    n: int, pair_i: IntArray, d: FloatArray, flag: NDArray[np.bool_], k: int, pad: float
) -> tuple[FloatArray, FloatArray]:
    """Per row, the ``k`` smallest ``d`` of its pairs (ascending, padded with ``pad``) and the
    pairs' flags, each ``(n, k)``."""
    ranges = np.full((n, k), pad)
    flags = np.zeros((n, k))
    if len(pair_i) == 0 or k == 0:
        return ranges, flags
    order = np.lexsort((d, pair_i))
    i_s = pair_i[order]
    first = np.flatnonzero(np.r_[True, i_s[1:] != i_s[:-1]])
    counts = np.diff(np.r_[first, len(i_s)])
    rank = np.arange(len(i_s)) - np.repeat(first, counts)
    keep = rank < k
    rows, cols = i_s[keep], rank[keep]
    ranges[rows, cols] = np.minimum(d[order][keep], pad)
    flags[rows, cols] = flag[order][keep]
    return ranges, flags


class FlockCore:
    """The flocking task on ``R`` swarms of one scenario, as arrays ``(R, A, ...)``."""

    def __init__(
        self,
        scenario: ScenarioLike = "line",
        overrides: Sequence[str] = (),
        R: int = 1,
        neighbors: int = 4,
        residual: bool = False,
        reward: FlockReward | None = None,
    ) -> None:
        if neighbors < 0:
            raise InputError("neighbors", f"must be at least 0, got {neighbors}")
        self.episodes = Episodes(load_scenario(scenario, overrides), R)
        w = self.episodes.world
        self.R, self.K, self.residual = R, int(neighbors), bool(residual)
        self.reward = reward or FlockReward()
        h = w.hierarchy
        self.followers = np.flatnonzero(h.parent >= 0).astype(np.int64)
        if len(self.followers) == 0:
            raise InputError("swarm", "has no follower UAV: nothing to control")
        self.agent_ids = [h.ids[i] for i in self.followers]
        self.A = len(self.followers)
        n = h.n
        off = np.arange(R, dtype=np.int64)[:, None] * n
        self.rows = (off + self.followers[None, :]).ravel()  # (R * A,) global rows
        self.lead_rows = (off + w.leader[self.followers][None, :]).ravel()
        self.p = w.params
        self.v_max = w.params.v_max
        self.dim = BASE_DIM + 2 * self.K
        self.base = np.zeros((R * n, 3))
        self.d_prev = np.zeros(R * self.A)

    # ------------------------------------------------------------------ spaces

    def obs_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Lower and upper bounds of one agent's observation ``(D,)``."""
        lo = np.full(self.dim, -np.inf)
        hi = np.full(self.dim, np.inf)
        lo[6], lo[7], hi[7] = 0.0, 0.0, 1.0
        k0 = BASE_DIM
        lo[k0:] = 0.0
        hi[k0 : k0 + self.K] = self.p.r2
        hi[k0 + self.K :] = 1.0
        return lo, hi

    # ------------------------------------------------------------------ stepping

    def _distances(self) -> FloatArray:
        carry = self.episodes.carry
        assert carry is not None
        pos = carry.state.pos
        return norm_rows(pos[self.rows] - pos[self.lead_rows])

    def features(self, obs: Observation, base: FloatArray) -> FloatArray:
        """Every agent's observation ``(R, A, D)`` from the Observation and base commands."""
        qL, vL = predict_leader(obs)
        known = obs.has_leader
        full = np.empty((obs.n, self.dim))  # every UAV's row, the agents' taken once
        np.subtract(qL, obs.pos, out=full[:, 0:3])
        full[:, 3:6] = vL
        full[:, 6] = obs.leader_age
        full[:, 7] = known
        full[:, 8:11] = obs.vel
        full[:, 11:13] = base[:, :2]
        if not known.all():
            full[~known, 0:7] = 0.0
        if self.K:
            d = norm_rows(obs.pair_offset)
            ranges, flags = nearest(
                obs.n, obs.pair_i, d, obs.pair_threat.astype(bool), self.K, self.p.r2
            )
            full[:, BASE_DIM : BASE_DIM + self.K] = ranges
            full[:, BASE_DIM + self.K :] = flags
        return full[self.rows].reshape(self.R, self.A, self.dim)

    def reset(self, seeds: Sequence[int]) -> FloatArray:
        """Start every swarm (one seed each); the first observations ``(R, A, D)``."""
        sensed = self.episodes.start(seeds)
        self.base = self.episodes.base_command()
        self.d_prev = self._distances()
        return self.features(sensed.observation, self.base)

    def command(self, actions: FloatArray) -> FloatArray:
        """The commands ``(n, 3)`` the agents' actions ``(R, A, 2)`` give."""
        act = np.asarray(actions, dtype=np.float64).reshape(self.R * self.A, 2)
        if not np.all(np.isfinite(act)):
            raise InputError("actions", "must be finite")
        cmd = self.base.copy()
        rows = self.rows
        if self.residual:
            moved = np.any(act != 0.0, axis=1)  # a zero residual leaves the command as it is
            if moved.all():
                r = rows
                cmd[r, :2] += act
            else:
                r = rows[moved]
                cmd[r, :2] = self.base[r, :2] + act[moved]
        else:
            moved = np.ones(len(rows), dtype=bool)
            r = rows
            cmd[r, :2] = act
        h = cmd[r, :2]
        n2 = dot_rows(h, h)
        over = n2 > self.v_max * self.v_max
        if np.any(over):
            h[over] *= (self.v_max / np.sqrt(n2[over]))[:, None]
            cmd[r, :2] = h
        return cmd

    def step(self, actions: FloatArray) -> tuple[FloatArray, FloatArray, bool]:
        """One control period: observations ``(R, A, D)``, rewards ``(R, A)``, episode over."""
        ep = self.episodes
        assert ep.carry is not None and ep.sim is not None
        cmd = self.command(actions)
        e0 = ep.carry.state.energy[self.rows]
        done = ep.advance(cmd)
        carry = ep.carry
        d = self._distances()
        p, w = self.p, self.reward
        outside = (d < p.r1) | (d > p.r2)
        near = carry.near
        hit = near.d < p.r1
        n = carry.state.pos.shape[0]
        close = np.bincount(near.i[hit], minlength=n) + np.bincount(near.j[hit], minlength=n)
        de = carry.state.energy[self.rows] - e0
        r = -(
            w.annulus * outside
            + w.adjust * np.abs(d - self.d_prev)
            + w.collision * close[self.rows]
            + w.energy * de
        )
        self.d_prev = d
        if done:
            obs = peek(ep.sim, carry)
            self.base = ep.sim.spec.control(obs, ep.sim.params)
        else:
            assert ep.sensed is not None
            obs = ep.sensed.observation
            self.base = ep.base_command()
        return self.features(obs, self.base), r.reshape(self.R, self.A), done

    def metrics(self) -> list[dict[str, Any]]:
        """Each swarm's ``metrics.json`` content once its episode is over."""
        return self.episodes.metrics()

    def close(self) -> None:
        self.episodes.close()


class FlockEnv(ParallelEnv):  # type: ignore[misc]
    """One swarm, PettingZoo Parallel API: agents are the follower UAVs (by id, ``"F21"``...).

    Args:
        scenario: a built-in name, a TOML path or a Scenario; ``overrides``: ``--set`` strings.
        neighbors: the ``K`` nearest neighbours in the observation. residual: the action is
            added to the scenario controller's command. reward: the reward weights.

    The infos of the last step carry each agent's ``"metrics"``: the run's ``metrics.json``
    content (NTAD, ACM, collisions, energy...), as ``simfc run`` would write it. An agent left
    out of a step's actions gives a zero action (with ``residual``: the controller's command).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "simfc_flock_v0",
        "render_modes": [],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: ScenarioLike = "line",
        overrides: Sequence[str] = (),
        neighbors: int = 4,
        residual: bool = False,
        reward: FlockReward | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.core = FlockCore(scenario, overrides, 1, neighbors, residual, reward)
        self.possible_agents = list(self.core.agent_ids)
        self.agents: list[str] = []
        self.render_mode = render_mode
        lo, hi = self.core.obs_bounds()
        v = self.core.v_max
        self._obs_space = {
            a: gymnasium.spaces.Box(lo, hi, dtype=np.float64) for a in self.possible_agents
        }
        self._act_space = {
            a: gymnasium.spaces.Box(-v, v, shape=(2,), dtype=np.float64)
            for a in self.possible_agents
        }
        self.np_random: np.random.Generator | None = None
        self.last_metrics: dict[str, Any] | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._obs_space[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._act_space[agent]

    def _as_dict(self, x: FloatArray) -> dict[str, Any]:
        return {a: x[0, k] for k, a in enumerate(self.possible_agents)}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, FloatArray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
            run_seed = int(seed)
        else:
            if self.np_random is None:
                self.np_random, _ = seeding.np_random()
            run_seed = draw_seeds(self.np_random, 1)[0]
        obs = self.core.reset([run_seed])
        self.agents = list(self.possible_agents)
        self.last_metrics = None
        return self._as_dict(obs), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, Any], ...]:
        if not self.agents:
            raise InputError("step", "the episode is over; call reset()")
        act = np.zeros((1, self.core.A, 2))
        for k, a in enumerate(self.possible_agents):
            if a in actions:
                act[0, k] = actions[a]
        obs, rew, done = self.core.step(act)
        trunc = {a: done for a in self.agents}
        term = {a: False for a in self.agents}
        infos: dict[str, dict[str, Any]] = {a: {} for a in self.agents}
        if done:
            self.last_metrics = self.core.metrics()[0]
            infos = {a: {"metrics": self.last_metrics} for a in self.agents}
        out = (self._as_dict(obs), self._as_dict(rew), term, trunc, infos)
        if done:
            self.agents = []
        return out

    def render(self) -> None:
        return None

    def close(self) -> None:
        self.core.episodes.close()


class FlockVectorEnv(VectorEnv):
    """``num_envs`` swarms as one batch, Gymnasium ``VectorEnv``; the batched parallel env.

    Each sub-env is a whole swarm: observation ``(A, D)``, action ``(A, 2)`` (as
    :class:`FlockEnv`'s agents, in ``agent_ids`` order); the reward of a sub-env is the sum of
    its agents' rewards, each agent's in ``info["agent_rewards"]`` ``(num_envs, A)``. All
    swarms end together; autoreset is same-step (``info["final_obs"]``, and the final
    ``metrics`` in ``info["final_info"]``). ``workers`` above 1 steps the swarms in that many
    processes, one batch each (:class:`simfc.envs.shards.ShardedCore`): the same numbers, on
    as many cores.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 8,
        scenario: ScenarioLike = "line",
        overrides: Sequence[str] = (),
        neighbors: int = 4,
        residual: bool = False,
        reward: FlockReward | None = None,
        workers: int = 1,
    ) -> None:
        make = partial(
            FlockCore,
            scenario,
            tuple(overrides),
            neighbors=neighbors,
            residual=residual,
            reward=reward,
        )

        def specs(c: FlockCore) -> Specs:
            return {
                "obs": ((c.A, c.dim), "float64"),
                "rew": ((c.A,), "float64"),
                "act": ((c.A, 2), "float64"),
            }

        c, core = cores(make, num_envs, workers, specs)
        self.core: FlockCore | ShardedCore = core
        self._sharded = core is not c
        self.num_envs = num_envs
        self.episode_steps = c.episodes.steps  # control periods per episode
        self.agent_ids = list(c.agent_ids)
        lo, hi = c.obs_bounds()
        self.single_observation_space = gymnasium.spaces.Box(
            np.tile(lo, (c.A, 1)), np.tile(hi, (c.A, 1)), dtype=np.float64
        )
        self.single_action_space = gymnasium.spaces.Box(
            -c.v_max, c.v_max, shape=(c.A, 2), dtype=np.float64
        )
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
        self, actions: FloatArray
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        if not self._started:
            raise InputError("step", "call reset() first")
        if self._sharded and not np.all(np.isfinite(np.asarray(actions, dtype=np.float64))):
            raise InputError("actions", "must be finite")  # before any shard steps
        obs, rew, done = self.core.step(actions)
        R = self.num_envs
        trunc = np.full(R, done)
        term = np.zeros(R, dtype=bool)
        infos: dict[str, Any] = {"agent_rewards": rew}
        if done:
            every = np.ones(R, dtype=bool)
            metrics = np.empty(R, dtype=object)
            metrics[:] = self.core.metrics()
            infos.update(
                final_obs=obs,
                _final_obs=every,
                final_info={"metrics": metrics, "_metrics": every},
                _final_info=every,
            )
            obs = self.core.reset(draw_seeds(self._rng_or_new(), R))
        return obs, rew.sum(axis=1), term, trunc, infos

    def _rng_or_new(self) -> np.random.Generator:
        if self._rng is None:
            self._rng, _ = seeding.np_random()
        return self._rng

    def close_extras(self, **kwargs: Any) -> None:
        self.core.close()
