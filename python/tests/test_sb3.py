"""Stable-Baselines3's env checker, where SB3 is installed (it pulls torch,
so the CI venv leaves it out: see docs/python.md for the run with it)."""

import warnings

import pytest

import robocraft

sb3 = pytest.importorskip(
    "stable_baselines3", reason="stable-baselines3 is not installed (not in the CI venv; docs/python.md)"
)

# SB3 advises [-1, 1] actions; its SAC rescales any Box itself.
ADVISORY = ("symmetric and normalized", "infinity", "action space")


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    env = robocraft.FallRecoveryEnv("bez1", config={"episode_seconds": 1.0, "falls": {"pool_size": 8}})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ADVISORY)]
    assert not unexpected, unexpected
