"""The vector env: Gymnasium 1.x autoreset semantics, arrays in and out,
partial resets, make_vec, and bad arguments."""

import numpy as np
import pytest
import gymnasium
from gymnasium.vector import AutoresetMode, VectorEnv

import robocraft

# 0.5 s episodes (10 steps), no termination rule: episodes end by truncation
# at a known step, so the autoreset can be checked step by step.
CONFIG = {"episode_seconds": 0.5, "terminate": False, "falls": {"pool_size": 8}}


def run_to_end(venv, n):
    zeros = np.zeros((n, 5), dtype=np.float32)
    for k in range(10):
        out = venv.step(zeros)
    return out, zeros


def test_is_a_gymnasium_vector_env_with_batched_spaces():
    venv = robocraft.FallRecoveryVectorEnv(4, "bez1", config=CONFIG, threads=2)
    assert isinstance(venv, VectorEnv)
    assert venv.num_envs == 4 and venv.num_threads == 2
    assert venv.observation_space.shape == (4, 27) and venv.action_space.shape == (4, 5)
    assert venv.single_observation_space.dtype == np.float32
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (4, 27) and obs.dtype == np.float32
    assert infos["fall_index"].shape == (4,) and infos["_fall_index"].all()
    obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert obs.shape == (4, 27) and rew.shape == (4,) and rew.dtype == np.float64
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_
    assert infos["reward/up"].shape == (4,) and infos["_reward/up"].all()
    total = sum(infos[k] for k in ("reward/up", "reward/pitch", "reward/vel", "reward/var", "reward/collision"))
    assert np.allclose(total, rew)


def test_make_vec_uses_the_vector_entry_point():
    venv = gymnasium.make_vec(robocraft.ENV_ID, num_envs=2, robot="bez1", config=CONFIG)
    assert isinstance(venv.unwrapped, robocraft.FallRecoveryVectorEnv)
    venv.reset(seed=1)
    venv.step(np.zeros((2, 5), dtype=np.float32))


def test_next_step_autoreset():
    n = 3
    venv = robocraft.FallRecoveryVectorEnv(n, "bez1", config=CONFIG)
    venv.reset(seed=4)
    (obs, rew, term, trunc, infos), zeros = run_to_end(venv, n)
    assert trunc.all() and not term.any()
    assert infos["_success"].all(), "the last step's info has success"
    final = obs.copy()
    # The next step ignores the actions and resets: reward 0, no flags, the
    # first observation of a new episode, the reset's info.
    obs, rew, term, trunc, infos = venv.step(np.full((n, 5), 6.0, dtype=np.float32))
    assert np.array_equal(rew, np.zeros(n)) and not term.any() and not trunc.any()
    assert infos["_fall_index"].all() and "reward/up" not in infos
    assert not np.array_equal(obs, final)
    # ... which is the observation a fresh env reset the same way returns.
    single = robocraft.FallRecoveryEnv("bez1", config=CONFIG)
    single.reset(seed=4)
    for _ in range(10):
        single.step(np.zeros(5, dtype=np.float32))
    first, _ = single.reset()
    assert np.array_equal(obs[0], first)
    # Then the episode runs again.
    obs, rew, term, trunc, infos = venv.step(zeros)
    assert infos["_reward/up"].all() and (rew > 0).all()


def test_same_step_autoreset_keeps_the_final_observation_in_info():
    n = 2
    nxt = robocraft.FallRecoveryVectorEnv(n, "bez1", config=CONFIG)
    same = robocraft.FallRecoveryVectorEnv(n, "bez1", config=CONFIG, autoreset_mode=AutoresetMode.SAME_STEP)
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    nxt.reset(seed=8)
    same.reset(seed=8)
    (o_next, *_), zeros = run_to_end(nxt, n)
    (o_same, r, term, trunc, infos), _ = run_to_end(same, n)
    assert trunc.all()
    assert infos["_final_obs"].all() and np.array_equal(infos["final_obs"], o_next)
    assert infos["final_info"]["_success"].all()
    reset_obs, *_ = nxt.step(zeros)
    assert np.array_equal(o_same, reset_obs)


def test_disabled_autoreset_and_partial_reset():
    n = 2
    venv = robocraft.FallRecoveryVectorEnv(n, "bez1", config=CONFIG, autoreset_mode="Disabled")
    first, _ = venv.reset(seed=2)
    (last, *_), zeros = run_to_end(venv, n)
    # Finished envs sit out: their rows repeat, with zero reward.
    again, rew, term, trunc, _ = venv.step(zeros)
    assert np.array_equal(again, last) and not rew.any()
    obs, infos = venv.reset(options={"reset_mask": np.array([True, False])})
    assert infos["_fall_index"].tolist() == [True, False]
    assert np.array_equal(obs[1], last[1]) and not np.array_equal(obs[0], last[0])
    obs, rew, *_ = venv.step(zeros)
    assert rew[0] > 0 and rew[1] == 0


def test_reset_with_a_seed_list_and_morphology():
    space = robocraft.DesignSpace("bez1")
    x = space.sample(seed=3)
    venv = robocraft.FallRecoveryVectorEnv(2, "bez1", config=CONFIG)
    a, _ = venv.reset(seed=[5, 6])
    b, _ = venv.reset(seed=5)
    assert np.array_equal(a, b)
    c, _ = venv.reset(seed=5, options={"morphology": x})
    morph = robocraft.FallRecoveryVectorEnv(2, "bez1", morphology=x, config=CONFIG)
    d, _ = morph.reset(seed=5)
    assert np.array_equal(c, d)


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda v: v.step(np.zeros((3, 5), dtype=np.float32)), ValueError, ["shape", "(2, 5)"]),
        (lambda v: v.step(np.zeros((2, 4))), ValueError, ["(2, 5)"]),
        (lambda v: v.step(np.full((2, 5), np.nan)), ValueError, ["finite"]),
        (lambda v: v.reset(seed=[1, 2, 3]), ValueError, ["3 seeds", "2 envs"]),
        (lambda v: v.reset(options={"reset_mask": [True]}), ValueError, ["reset_mask"]),
        (lambda v: v.reset(options={"bogus": 1}), ValueError, ["bogus"]),
    ],
)
def test_bad_arguments_are_python_exceptions(call, exc, words):
    venv = robocraft.FallRecoveryVectorEnv(2, "bez1", config=CONFIG)
    venv.reset(seed=0)
    with pytest.raises(exc) as e:
        call(venv)
    for w in words:
        assert w in str(e.value), str(e.value)
    venv.step(np.zeros((2, 5), dtype=np.float32))  # still usable


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"num_envs": 0}, ["num_envs"]),
        ({"threads": -1}, ["threads"]),
        ({"autoreset_mode": "sometimes"}, ["sometimes"]),
        ({"robot": "nobody"}, ["unknown robot"]),
    ],
)
def test_bad_constructor_arguments(kwargs, words):
    args = {"num_envs": 2, "robot": "bez1", **kwargs}
    with pytest.raises(ValueError) as e:
        robocraft.FallRecoveryVectorEnv(**args)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_step_before_reset_is_an_error():
    venv = robocraft.FallRecoveryVectorEnv(2, "bez1", config=CONFIG)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 5), dtype=np.float32))


def test_step_releases_the_gil():
    """While one thread is inside step() (Rust stepping 48 envs on one
    worker, tens of ms), another runs Python code: the longest pause of a
    Python loop is far shorter than a step. Holding the GIL, the loop would
    stop for the whole step."""
    import threading
    import time

    venv = robocraft.FallRecoveryVectorEnv(48, "bez1", config=CONFIG, threads=1)
    venv.reset(seed=0)
    actions = np.zeros((48, 5), dtype=np.float32)
    venv.step(actions)  # settle the falls first
    durations = []

    def stepping():
        for _ in range(4):
            t = time.perf_counter()
            venv.step(actions)
            durations.append(time.perf_counter() - t)

    worker = threading.Thread(target=stepping)
    last, longest = time.perf_counter(), 0.0
    worker.start()
    while worker.is_alive():
        now = time.perf_counter()
        longest = max(longest, now - last)
        last = now
    worker.join()
    assert longest < 0.5 * min(durations), (longest, durations)
