"""The broadcast environment (Gymnasium Env and VectorEnv): Gymnasium's env checker,
Algorithm 2 as policy equals ``simfc run``, the return is the trade-off of NTAD and control
messages, determinism alone and batched, autoreset, the registered ids."""

from __future__ import annotations

import json

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import simfc
from simfc.envs import (
    BROADCAST_ID,
    Algorithm2Rule,
    BroadcastEnv,
    BroadcastVectorEnv,
)
from simfc.errors import InputError
from simfc.results import metrics_json

SHORT = ["scenario.duration_s=5"]
MEDIUM = ["scenario.duration_s=20"]
PRINTED = [  # Algorithm 2 as printed
    "protocol.status_drift_m=0",
    "protocol.status_repeats=0",
    "protocol.changes_at_once=false",
]


def run_metrics(scenario: str, overrides: list[str], seed: int) -> dict:
    return json.loads(metrics_json(simfc.run(scenario, overrides, seed=seed).metrics))


def test_gymnasium_env_checker() -> None:
    check_env(gymnasium.make(BROADCAST_ID, overrides=SHORT).unwrapped)


def fly(env: BroadcastEnv, seed: int, policy, on_reset=None) -> tuple[list, list, dict]:
    obs, _ = env.reset(seed=seed)
    if on_reset is not None:
        on_reset()
    observations, rewards = [obs], []
    done = False
    while not done:
        obs, r, term, done, info = env.step(policy(obs))
        assert not term
        observations.append(obs)
        rewards.append(r)
    assert info["metrics"] == env.last_metrics
    return observations, rewards, info["metrics"]


@pytest.mark.parametrize(
    ("scenario", "timing"),
    [("line", []), ("circle", ["timing.T21_s=1", "timing.T22_s=3"])],
)
def test_algorithm2_as_policy_is_simfc_run(scenario: str, timing: list[str]) -> None:
    env = BroadcastEnv(scenario, MEDIUM + timing)
    rule = Algorithm2Rule(env.core)
    _, _, metrics = fly(env, 5, lambda _: rule()[0], rule.reset)
    assert metrics == run_metrics(scenario, MEDIUM + timing + PRINTED, 5)


def test_rule_with_other_periods_is_simfc_run_with_those_periods() -> None:
    env = BroadcastEnv("line", MEDIUM)
    rule = Algorithm2Rule(env.core, T21_s=3.0, T22_s=5.0)
    _, _, metrics = fly(env, 9, lambda _: rule()[0], rule.reset)
    timing = ["timing.T21_s=3", "timing.T22_s=5"]
    assert metrics == run_metrics("line", MEDIUM + timing + PRINTED, 9)


@pytest.mark.parametrize("cost", [0.0, 0.1, 2.0])
def test_return_is_ntad_plus_weighted_messages(cost: float) -> None:
    env = BroadcastEnv("circle", MEDIUM, message_cost=cost)
    rng = np.random.default_rng(1)
    _, rewards, m = fly(env, 3, lambda _: rng.random(env.core.L) < 0.2)
    expected = -(m["NTAD"] + cost * m["control_messages"])
    assert sum(rewards) == pytest.approx(expected, rel=1e-12, abs=1e-9)
    assert m["control_messages"] == pytest.approx(m["ACM"] * 20.0, rel=1e-12)


def test_the_action_is_the_broadcasts() -> None:
    """Every leader every period: L * steps status broadcasts; never: none, and the followers'
    knowledge of their leaders only ages (from the state set up on the ground), and the
    formation keeping pays for it."""
    env = BroadcastEnv("line", MEDIUM)
    L = env.core.L
    steps = env.core.episodes.steps
    _, _, always = fly(env, 1, lambda _: np.ones(L, dtype=np.int8))
    assert always["status_broadcasts"] == L * steps
    obs, _, never = fly(env, 1, lambda _: np.zeros(L, dtype=np.int8))
    assert never["status_broadcasts"] == 0
    assert never["messages"].get("status") is None or never["messages"]["status"]["messages"] == 0
    since = np.array([o[:, 0] for o in obs])
    np.testing.assert_allclose(since[:, 0], np.arange(steps + 1) * 0.1, atol=1e-9)
    assert never["leader_age_max_s"] > always["leader_age_max_s"]
    assert never["NTAD"] > 2.0 * always["NTAD"]


def test_observation_tracks_the_last_broadcast() -> None:
    env = BroadcastEnv("circle", SHORT)
    env.reset(seed=0)
    L = env.core.L
    send_every = 7
    for k in range(30):
        act = np.full(L, int(k % send_every == 0), dtype=np.int8)
        obs, *_ = env.step(act)
        # sent at k - (k % 7); the state is one period later
        assert obs[:, 0] == pytest.approx(np.full(L, (k % send_every + 1) * 0.1), abs=1e-9)
        assert env.observation_space.contains(obs)


def test_same_seed_same_episode_alone_and_in_a_vector_env() -> None:
    R, seed = 3, 40
    venv = BroadcastVectorEnv(R, "circle", SHORT)
    vobs, _ = venv.reset(seed=seed)
    alone = [BroadcastEnv("circle", SHORT) for _ in range(R)]
    obs = [env.reset(seed=seed + r)[0] for r, env in enumerate(alone)]
    rng = np.random.default_rng(0)
    done = False
    while not done:
        for r in range(R):
            np.testing.assert_array_equal(vobs[r], obs[r])
        act = (rng.random((R, venv.core.L)) < 0.3).astype(np.int8)
        vobs, vrew, _, vtrunc, info = venv.step(act)
        for r, env in enumerate(alone):
            obs[r], rew, _, done, _ = env.step(act[r])
            assert vrew[r] == rew
        if done:
            assert vtrunc.all()
            for r, env in enumerate(alone):
                np.testing.assert_array_equal(info["final_obs"][r], obs[r])
                assert info["final_info"]["metrics"][r] == env.last_metrics
    # autoreset: the next episode began (its first observation: nothing sent yet)
    np.testing.assert_array_equal(vobs[:, :, 0], 0.0)
    assert venv.core.episodes.carry.k == 0


def test_vector_env_next_episodes_are_seeded() -> None:
    def second_episode(seed: int) -> list[int]:
        venv = BroadcastVectorEnv(2, "line", ["scenario.duration_s=0.5"])
        venv.reset(seed=seed)
        for _ in range(venv.core.episodes.steps):
            venv.step(np.ones(venv.action_space.shape, dtype=np.int8))
        return venv.core.episodes.seeds

    assert second_episode(3) == second_episode(3)
    assert second_episode(3) != second_episode(4)


def test_make_and_make_vec_by_registered_id() -> None:
    env = gymnasium.make(BROADCAST_ID, scenario="circle", overrides=SHORT)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 5)
    venv = gymnasium.make_vec(
        BROADCAST_ID, num_envs=4, vectorization_mode="vector_entry_point", overrides=SHORT
    )
    vobs, _ = venv.reset(seed=0)
    assert vobs.shape == (4, 3, 5)
    assert venv.observation_space.contains(vobs)


def test_bad_input_is_refused() -> None:
    with pytest.raises(InputError, match=r"flocking\.controller"):
        BroadcastEnv(overrides=["flocking.controller=boids"])
    with pytest.raises(InputError, match="message_cost"):
        BroadcastEnv(message_cost=-1.0)
    with pytest.raises(InputError, match="num_envs"):
        BroadcastVectorEnv(0)
    env = BroadcastEnv(overrides=["scenario.duration_s=0.1"])
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.int8))
    with pytest.raises(InputError, match="reset"):
        env.step(np.zeros(3, dtype=np.int8))
