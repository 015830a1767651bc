"""Seeding: the Python env follows the Rust env's trajectory bit for bit,
the same seed gives the same episode, and vector env i is a single env
seeded seed + i."""

import os

import numpy as np
import pytest

import robocraft
from robocraft import _robocraft

CONFIG = {"episode_seconds": 2.0, "falls": {"pool_size": 8}}


def actions(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-2 * np.pi, 2 * np.pi, size=(n, 5)).astype(np.float32)


def python_rollout(env, seed, acts):
    obs, _ = env.reset(seed=seed)
    out, rewards, flags = [obs], [], []
    for a in acts:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        flags.append((term, trunc))
        if term or trunc:
            break
    return np.array(out), np.array(rewards), flags


@pytest.mark.parametrize("robot, seed", [("bez1", 0), ("bez1", 11), ("op3_rot", 5)])
def test_same_trajectory_as_the_rust_env(robot, seed):
    import json

    acts = actions(40, seed)
    env = robocraft.FallRecoveryEnv(robot, config=CONFIG)
    obs, rewards, flags = python_rollout(env, seed, acts)
    r_obs, r_rewards, r_term, r_trunc = _robocraft.rust_rollout(
        [robot], os.environ["ROBOCRAFT_MORPHOLOGY_DIR"], seed, acts, json.dumps(CONFIG)
    )
    assert obs.shape == r_obs.shape and len(rewards) == len(r_rewards)
    assert np.array_equal(obs, r_obs), "observations differ from the Rust env's"
    assert np.array_equal(rewards, r_rewards), "rewards differ from the Rust env's"
    assert flags == list(zip(r_term.tolist(), r_trunc.tolist()))


def test_same_seed_same_episode_other_seed_another():
    env = robocraft.FallRecoveryEnv("bez1", config=CONFIG)
    acts = actions(30, 1)
    a = python_rollout(env, 42, acts)
    python_rollout(env, 7, acts)  # something in between
    b = python_rollout(env, 42, acts)
    c = python_rollout(env, 43, acts)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0][0], c[0][0])


def test_two_envs_with_one_seed_agree_and_unseeded_resets_continue_the_stream():
    e1 = robocraft.FallRecoveryEnv("bez1", config=CONFIG)
    e2 = robocraft.FallRecoveryEnv("bez1", config=CONFIG)
    o1 = [e1.reset(seed=9)[0]] + [e1.reset()[0] for _ in range(3)]
    o2 = [e2.reset(seed=9)[0]] + [e2.reset()[0] for _ in range(3)]
    for a, b in zip(o1, o2):
        assert np.array_equal(a, b)
    assert not np.array_equal(o1[1], o1[2])


def test_vector_env_i_is_the_single_env_seeded_seed_plus_i():
    n, seed = 3, 20
    venv = robocraft.FallRecoveryVectorEnv(n, "bez1", config=CONFIG, threads=2)
    obs, _ = venv.reset(seed=seed)
    acts = actions(25, 3)
    batched = [obs]
    for a in acts:
        obs, *_ = venv.step(np.repeat(a[None, :], n, axis=0))
        batched.append(obs)
    batched = np.array(batched)  # (steps + 1, n, 27)
    for i in range(n):
        single = robocraft.FallRecoveryEnv("bez1", config=CONFIG)
        o, _, flags = python_rollout(single, seed + i, acts)
        steps = len(o)
        # Up to the end of env i's first episode the rows are the same.
        assert np.array_equal(batched[:steps, i], o), f"env {i}"
