"""The fall-recovery env as a ``gymnasium.Env``."""

from __future__ import annotations

import os
from typing import Any, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _robocraft
from ._args import Config, config_args, morphology_arg, robot_names, store_dir

RESET_OPTIONS = ("morphology", "fall")


class FallRecoveryEnv(gymnasium.Env):
    """The paper's humanoid fall-recovery task, simulated by RoboCraft's
    Rust env (MuJoCo 3.17, 20 Hz control over 2 ms physics).

    Args:
        robot: a bundled robot (``"bez1"``, ..., see
            :func:`robocraft.available_robots`), ``"uhg:<name>"``, a profile
            TOML path, or a list of them (each episode draws one).
        morphology: run every episode on this morphology of the robot: a
            design vector (see :class:`robocraft.DesignSpace`), a
            ``{parameter: value}`` dict, or an MJCF path.
        config: settings of the Rust ``FallRecoveryConfig`` as a dict
            (``{"episode_seconds": 5.0, "randomization": {"enabled": False}}``)
            or a TOML file; unknown fields are a ``ValueError``.
        render_mode: ``None`` or ``"rgb_array"`` (MuJoCo's renderer, side camera).
        width, height: picture size of ``render()``.
        store: folder morphologies' MJCF files are written to.

    Spaces: observations ``Box(27,)`` and actions ``Box(5,)`` in rad/s
    (``[-2π, 2π]``), both ``float32``, the Rust env's bounds. ``reset``
    takes ``options={"morphology": ..., "fall": index | (seed, index)}``.
    ``step``'s info holds the reward terms (``reward/up``, ``reward/pitch``,
    ``reward/velocity``, ``reward/variation``, ``reward/collision``),
    ``head_height`` and ``trunk_pitch``; the last step of an episode adds
    ``success`` (bool) and ``head_ratio``. The env truncates itself at
    ``config["episode_seconds"]`` (10 s by default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        robot: str | os.PathLike | Sequence[str] = "bez1",
        morphology: Any = None,
        config: Config = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        store: str | os.PathLike | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r}: expected None or one of {self.metadata['render_modes']}"
            )
        cfg_json, cfg_path = config_args(config)
        self._store = store_dir(store)
        self._core = _robocraft.RustEnv(
            robot_names(robot), self._store, cfg_json, cfg_path, morphology_arg(morphology)
        )
        low, high = self._core.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        low, high = self._core.action_bounds()
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._core.control_dt)}
        self._size = (int(width), int(height))
        self._renderer = None

    @property
    def max_episode_steps(self) -> int:
        """Control steps until the env truncates an episode."""
        return self._core.max_episode_steps

    @property
    def robot_hash(self) -> str | None:
        """Content hash of the current episode's robot (its morphology)."""
        return self._core.robot_hash

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(
                f"reset options {unknown}: the options are {list(RESET_OPTIONS)}"
            )
        return self._core.reset(
            None if seed is None else int(seed),
            morphology_arg(options.get("morphology")),
            options.get("fall"),
        )

    def step(self, action):
        action = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        return self._core.step(action)

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode: make the env with render_mode='rgb_array'"
            )
            return None
        state = self._core.render_state()
        if state is None:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            self._renderer = _robocraft.RustRenderer(*self._size)
        path, reference_height, qpos = state
        return self._renderer.render(path, reference_height, qpos)

    def close(self):
        self._renderer = None
