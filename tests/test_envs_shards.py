"""Vector envs sharded over worker processes: the numbers of the same env in one process."""

from __future__ import annotations

import itertools
from multiprocessing.shared_memory import SharedMemory

import numpy as np
import pytest

from simfc.envs import BroadcastVectorEnv, FlockVectorEnv
from simfc.envs.shards import split
from simfc.errors import InputError

SHORT = ["scenario.duration_s=2", "pingall.enabled=false"]


def test_split_covers_every_swarm_in_near_equal_contiguous_shards() -> None:
    for R in (1, 2, 5, 64, 1023):
        for w in (1, 2, 3, 8, 2000):
            shards = split(R, w)
            assert shards[0][0] == 0 and shards[-1][1] == R
            assert all(a[1] == b[0] for a, b in itertools.pairwise(shards))
            sizes = [b - a for a, b in shards]
            assert min(sizes) >= 1 and max(sizes) - min(sizes) <= 1
            assert len(shards) == min(w, R)


def _trace(env, actions) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """Observations, rewards and the final metrics over two episodes (one autoreset)."""
    obs, _ = env.reset(seed=11)
    out = [obs]
    for a in actions:
        obs, rew, term, trunc, info = env.step(a)
        out += [obs, rew, term, trunc]
        if trunc.all():
            out.append(info["final_obs"])
            out.append(np.array([m["NTAD"] for m in info["final_info"]["metrics"]]))
            out.append(np.array([m["control_messages"] for m in info["final_info"]["metrics"]]))
    env.close()
    return out


@pytest.mark.parametrize("workers", [2, 3])
def test_a_sharded_flock_env_gives_the_numbers_of_one_process(workers: int) -> None:
    R = 5
    one = FlockVectorEnv(R, overrides=SHORT, residual=True)
    steps = one.episode_steps + 4  # past the autoreset
    rng = np.random.default_rng(7)
    actions = [rng.uniform(-2.0, 2.0, one.action_space.shape) for _ in range(steps)]
    a = _trace(one, actions)
    b = _trace(FlockVectorEnv(R, overrides=SHORT, residual=True, workers=workers), actions)
    assert len(a) == len(b) and any(np.any(x != 0) for x in a[1:])
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_a_sharded_broadcast_env_gives_the_numbers_of_one_process() -> None:
    R = 4
    one = BroadcastVectorEnv(R, overrides=SHORT)
    rng = np.random.default_rng(2)
    actions = [
        (rng.random(one.action_space.shape) < 0.3).astype(np.int8)
        for _ in range(one.episode_steps + 3)
    ]
    a = _trace(one, actions)
    b = _trace(BroadcastVectorEnv(R, overrides=SHORT, workers=2), actions)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_sharded_bad_input_is_refused_before_any_shard_steps() -> None:
    with pytest.raises(InputError, match="workers"):
        FlockVectorEnv(2, overrides=SHORT, workers=0)
    with pytest.raises(InputError, match="workers"):
        BroadcastVectorEnv(2, overrides=SHORT, workers=-1)
    env = FlockVectorEnv(3, overrides=SHORT, workers=2)
    _obs, _ = env.reset(seed=0)
    zero = np.zeros(env.action_space.shape)
    bad = zero.copy()
    bad[2, 0, 0] = np.nan  # a swarm of the second shard
    with pytest.raises(InputError, match="finite"):
        env.step(bad)
    # nothing stepped: the next step is the first of the episode in every shard
    ref = FlockVectorEnv(3, overrides=SHORT)
    ref.reset(seed=0)
    np.testing.assert_array_equal(env.step(zero)[0], ref.step(zero)[0])
    env.close()
    ref.close()


def test_close_ends_the_workers_and_frees_the_shared_memory() -> None:
    env = FlockVectorEnv(2, overrides=SHORT, workers=2)
    env.reset(seed=1)
    core = env.core
    names = [s.name for s in core._shms.values()]  # type: ignore[union-attr]
    procs = list(core._procs)  # type: ignore[union-attr]
    env.close()
    assert all(not p.is_alive() for p in procs)
    for name in names:
        with pytest.raises(FileNotFoundError):
            SharedMemory(name=name)
