"""Policies (checkpoints and ONNX actors) and the Rust evaluator."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import _robocraft
from ._args import Config, config_args, morphology_arg, store_dir


class Policy:
    """An actor that acts on batches of observations.

    Load one with :meth:`Policy.load`: a checkpoint folder (``robocraft
    train``/``export`` output holding ``agent.json``; default: the shipped
    pretrained multi-design policy) or an ``.onnx`` file (``robocraft export
    --onnx``, or the reference project's published actor).
    """

    def __init__(self, core: "_robocraft.RustPolicy"):
        self._core = core

    @classmethod
    def load(
        cls,
        path: str | os.PathLike | None = None,
        *,
        seed: int = 0,
        action_scale: float = 2 * math.pi,
        observation: str = "reference",
    ) -> "Policy":
        """Loads a policy. ``seed`` seeds the noise of stochastic actions;
        ``action_scale`` (the env's action per unit of output) and
        ``observation`` (the convention it was trained with) apply to ONNX
        files only: a checkpoint records its own."""
        if path is None:
            path = _robocraft.RustPolicy.shipped_path()
        return cls(
            _robocraft.RustPolicy(os.fspath(path), int(seed), float(action_scale), observation)
        )

    @property
    def observation(self) -> str:
        """The observation convention it was trained with: pass
        ``config={"observation": policy.observation}`` to an env that must
        match (the env's default is ``"reference"``)."""
        return self._core.observation

    @property
    def obs_dim(self) -> int:
        return self._core.obs_dim

    @property
    def act_dim(self) -> int:
        return self._core.act_dim

    @property
    def path(self) -> Path:
        return Path(self._core.path)

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        """Actions (rad/s, the env's units) for one observation ``(27,)`` or
        a batch ``(n, 27)``: the policy's mode when ``deterministic``, else a
        sample of the squashed Gaussian. Returns ``(5,)`` or ``(n, 5)`` ``float32``."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim == 1:
            return self._core.act(np.ascontiguousarray(obs[None, :]), bool(deterministic))[0]
        if obs.ndim != 2:
            raise ValueError(f"observations: expected shape (obs_dim,) or (n, obs_dim), got {obs.shape}")
        return self._core.act(np.ascontiguousarray(obs), bool(deterministic))

    __call__ = act

    def export_onnx(self, path: str | os.PathLike) -> Path:
        """Writes a checkpoint policy's actor as ONNX (opset 17; outputs in
        [-1, 1], times 2π for the env), loadable with :meth:`Policy.load`."""
        self._core.export_onnx(os.fspath(path))
        return Path(path)

    def __repr__(self) -> str:
        return f"Policy({str(self.path)!r}, observation={self.observation!r})"


def evaluate(
    policy: Policy | str | os.PathLike | None,
    designs: Sequence[Any] | np.ndarray | None = None,
    falls: int = 10,
    *,
    robot: str = "bez1",
    seed: int = 0,
    num_envs: int = 0,
    config: Config = None,
    store: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """J(π, ψ) of ``policy`` (deterministic) on each of ``designs`` of
    ``robot``, over ``falls`` seeded falls each (the falls of ``robocraft
    eval --seed seed``), run by the Rust evaluator on ``num_envs`` envs in
    parallel (0: one per core), with the GIL released.

    ``designs``: a list of design vectors, ``{parameter: value}`` dicts,
    MJCF paths or ``None`` (the initial design), or an ``(n, dim)`` array;
    ``None`` scores the initial design alone. Returns a dict of NumPy
    arrays, one entry per design: ``mean_return``, ``std_return``,
    ``success_rate``, ``mean_length``, ``terminated_rate``,
    ``mean_final_head_ratio``, ``unstable``, the mean of each reward term,
    and ``hash`` (a list), with ``episodes``, ``episode_seconds`` and
    ``observation``. A ``config`` that sets another observation convention
    than the policy's is a ``ValueError``.
    """
    if not isinstance(policy, Policy):
        policy = Policy.load(policy)
    if designs is None:
        designs = [None]
    elif isinstance(designs, np.ndarray):
        if designs.ndim == 1:
            designs = designs[None, :]
        if designs.ndim != 2:
            raise ValueError(f"designs: expected shape (n, dim), got {designs.shape}")
        designs = [row for row in designs]
    designs = [morphology_arg(d) for d in designs]
    cfg_json, cfg_path = config_args(config)
    if cfg_path is not None:
        raise TypeError("evaluate: pass config as a dict")
    if isinstance(falls, bool) or not isinstance(falls, (int, np.integer)) or falls < 1:
        raise ValueError(f"falls {falls!r}: the number of falls per design, at least 1")
    out = _robocraft.evaluate(
        policy._core, robot, designs, store_dir(store), int(falls), int(seed), int(num_envs), cfg_json
    )
    return {k: (np.asarray(v) if isinstance(v, list) and k != "hash" else v) for k, v in out.items()}
