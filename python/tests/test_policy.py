"""Policies and the Rust evaluator."""

import numpy as np
import pytest

import robocraft

CONFIG = {"episode_seconds": 1.0, "falls": {"pool_size": 8}}


def observations(n, seed=0):
    env = robocraft.FallRecoveryEnv("bez1", config=CONFIG)
    return np.stack([env.reset(seed=seed + i)[0] for i in range(n)])


def test_shipped_policy_acts_on_batches(shipped_policy):
    p = shipped_policy
    assert p.obs_dim == 27 and p.act_dim == 5 and p.observation in ("reference", "delayed")
    obs = observations(6)
    a = p.act(obs)
    assert a.shape == (6, 5) and a.dtype == np.float32
    assert (np.abs(a) <= 2 * np.pi + 1e-5).all()
    assert np.array_equal(p.act(obs), a), "deterministic actions repeat"
    assert np.array_equal(p.act(obs[2]), a[2]), "a row's action does not depend on the batch"
    assert p(obs[0]).shape == (5,)


def test_stochastic_actions_are_seeded_samples():
    obs = observations(4)
    p1 = robocraft.Policy.load(seed=3)
    p2 = robocraft.Policy.load(seed=3)
    s1, s2 = p1.act(obs, deterministic=False), p2.act(obs, deterministic=False)
    assert np.array_equal(s1, s2)
    assert not np.array_equal(s1, p1.act(obs))
    assert not np.array_equal(p1.act(obs, deterministic=False), s1), "the noise stream moves on"


def test_onnx_export_and_load_act_alike(shipped_policy, tmp_path):
    path = shipped_policy.export_onnx(tmp_path / "actor.onnx")
    onnx = robocraft.Policy.load(path, observation=shipped_policy.observation)
    assert onnx.observation == shipped_policy.observation
    obs = observations(5)
    assert np.allclose(onnx.act(obs), shipped_policy.act(obs), atol=1e-4)


@pytest.mark.parametrize(
    "path, exc, words",
    [
        ("/no/such/policy", FileNotFoundError, ["no such file"]),
        (__file__, ValueError, ["checkpoint folder", ".onnx"]),
    ],
)
def test_bad_policy_paths(path, exc, words):
    with pytest.raises(exc) as e:
        robocraft.Policy.load(path)
    for w in words:
        assert w in str(e.value)


def test_not_onnx_bytes(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x00\x01 definitely not protobuf \xff" * 10)
    with pytest.raises(ValueError, match="ONNX"):
        robocraft.Policy.load(bad)


def test_bad_observation_batches(shipped_policy):
    with pytest.raises(ValueError, match="26 columns"):
        shipped_policy.act(np.zeros((3, 26)))
    with pytest.raises(ValueError, match="non-finite"):
        shipped_policy.act(np.full((1, 27), np.nan))
    with pytest.raises(ValueError, match="shape"):
        shipped_policy.act(np.zeros((2, 2, 27)))


def test_evaluate_matches_a_python_loop_over_the_same_falls(shipped_policy):
    """evaluate() runs the Rust evaluator; the same falls stepped from
    Python (episode i: reset seed seed*1_000_003 + i, fall (seed ^
    0xE7A15EED, i), as robocraft eval) give the same returns."""
    space = robocraft.DesignSpace("bez1")
    x = space.sample(seed=11)
    seed, falls = 2, 3
    scores = robocraft.evaluate(shipped_policy, [None, x], falls=falls, robot="bez1", seed=seed, config=CONFIG)
    assert scores["mean_return"].shape == (2,) and len(scores["hash"]) == 2
    assert scores["hash"][1] == space.apply(x)[1]
    for k, design in enumerate([None, x]):
        env = robocraft.FallRecoveryEnv("bez1", morphology=design, config=CONFIG)
        returns, successes = [], []
        for i in range(falls):
            obs, _ = env.reset(seed=seed * 1_000_003 + i, options={"fall": (seed ^ 0xE7A15EED, i)})
            ret = 0.0
            while True:
                obs, r, term, trunc, info = env.step(shipped_policy.act(obs))
                ret += r
                if term or trunc:
                    break
            returns.append(ret)
            successes.append(info["success"])
        assert scores["mean_return"][k] == pytest.approx(np.mean(returns), rel=1e-9)
        assert scores["success_rate"][k] == pytest.approx(np.mean(successes))


def test_evaluate_arguments():
    with pytest.raises(ValueError, match="falls"):
        robocraft.evaluate(None, None, falls=0)
    with pytest.raises(ValueError, match="observation"):
        robocraft.evaluate(None, None, falls=1, config={**CONFIG, "observation": "delayed"})
    with pytest.raises(ValueError, match="design 0"):
        robocraft.evaluate(None, [object()], falls=1, config=CONFIG)
    out = robocraft.evaluate(None, np.ones((1, robocraft.DesignSpace("bez1").dim)), falls=1, config=CONFIG)
    assert out["mean_return"].shape == (1,)
