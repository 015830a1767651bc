"""N fall-recovery envs on Rust threads as a ``gymnasium.vector.VectorEnv``."""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _robocraft
from ._args import Config, config_args, morphology_arg, robot_names, store_dir

RESET_OPTIONS = ("morphology", "fall", "reset_mask")


class FallRecoveryVectorEnv(VectorEnv):
    """``num_envs`` :class:`robocraft.FallRecoveryEnv` stepped together on
    Rust threads with the GIL released; actions, observations, rewards and
    flags are NumPy arrays (no Python object per env), infos Gymnasium's
    dict of arrays with a ``_key`` mask per key.

    ``gymnasium.make_vec("robocraft/FallRecovery-v0", num_envs=8, robot="bez1")``
    makes one (the spec's ``vector_entry_point``).

    Autoreset (Gymnasium 1.x semantics, ``metadata["autoreset_mode"]``):

    - ``AutoresetMode.NEXT_STEP`` (the default, Gymnasium's and EnvPool's):
      the step that ends an episode returns its last observation with
      ``terminated``/``truncated`` set; the env's next ``step`` ignores its
      action and resets it, returning the new episode's first observation
      with reward 0, both flags false and the reset's info.
    - ``AutoresetMode.SAME_STEP``: an env is reset within the step that
      ended its episode; the returned observation is the new episode's
      first, and ``info["final_obs"]`` / ``info["final_info"]`` (masked by
      ``info["_final_obs"]``) hold the finished episode's last ones.
    - ``AutoresetMode.DISABLED``: a finished env is stepped no further (its
      rows repeat) until ``reset(options={"reset_mask": mask})`` resets it.

    ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list gives one seed
    per env), so env ``i`` follows the same trajectory as a single env reset
    with that seed. Options: ``morphology`` and ``fall`` (as the single
    env's, for every env reset), ``reset_mask`` (reset only those envs).

    Args:
        num_envs: number of envs.
        robot, morphology, config, store: as :class:`robocraft.FallRecoveryEnv`.
        threads: Rust worker threads (0: one per core, at most one per env).
        autoreset_mode: an ``AutoresetMode`` or its value.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 8,
        robot: str | os.PathLike | Sequence[str] = "bez1",
        morphology: Any = None,
        config: Config = None,
        threads: int = 0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        store: str | os.PathLike | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(
                "the vector env does not render: make single envs with render_mode='rgb_array'"
            )
        mode = AutoresetMode(autoreset_mode)
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs {num_envs!r}: must be a positive int")
        if not isinstance(threads, (int, np.integer)) or threads < 0:
            raise ValueError(f"threads {threads!r}: must be a non-negative int (0: one per core)")
        cfg_json, cfg_path = config_args(config)
        self._store = store_dir(store)
        self._core = _robocraft.RustVectorEnv(
            int(num_envs),
            robot_names(robot),
            self._store,
            cfg_json,
            cfg_path,
            morphology_arg(morphology),
            int(threads),
            {
                AutoresetMode.NEXT_STEP: "next_step",
                AutoresetMode.SAME_STEP: "same_step",
                AutoresetMode.DISABLED: "disabled",
            }[mode],
        )
        self.num_envs = int(num_envs)
        low, high = self._core.observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        low, high = self._core.action_bounds()
        self.single_action_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = None
        self._was_reset = False

    @property
    def num_threads(self) -> int:
        """Rust worker threads."""
        return self._core.num_threads

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ):
        n = self.num_envs
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
            if len(seeds) != n:
                raise ValueError(f"seed: {len(seeds)} seeds given for {n} envs")
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"reset options {unknown}: the options are {list(RESET_OPTIONS)}")
        mask = options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(
                    f"reset_mask: expected a bool array of shape ({n},), got {mask.dtype} {mask.shape}"
                )
            if not self._was_reset and not mask.all():
                raise ValueError("the first reset must reset every env (no reset_mask)")
        obs, infos = self._core.reset(
            seeds, mask, morphology_arg(options.get("morphology")), options.get("fall")
        )
        self._was_reset = True
        return obs, infos

    def step(self, actions):
        if not self._was_reset:
            raise RuntimeError("step called before reset: call reset() first")
        actions = np.ascontiguousarray(actions, dtype=np.float32)
        return self._core.step(actions)

    def close_extras(self, **kwargs):
        self._core = None
