"""Shared fixtures. The tests import the installed wheel (`make test-python`
runs them from this folder, so the source tree's `python/robocraft` is
not on the path); morphologies go to a temporary store."""

import os
import tempfile

import pytest

# Before robocraft is imported anywhere: every morphology written by the
# tests lands in a fresh folder.
os.environ.setdefault("ROBOCRAFT_MORPHOLOGY_DIR", tempfile.mkdtemp(prefix="robocraft-morph-"))

import robocraft  # noqa: E402

# Short episodes and a small pool of falls keep the suite to seconds: a
# fall costs 1000 physics steps to settle, once per (robot, fall).
FAST = {"episode_seconds": 1.0, "falls": {"pool_size": 8}}


@pytest.fixture
def fast_config():
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in FAST.items()}


@pytest.fixture(scope="session")
def shipped_policy():
    return robocraft.Policy.load()
