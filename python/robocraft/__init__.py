"""RoboCraft from Python: the humanoid fall-recovery env of the RoboCraft
Rust toolkit as a Gymnasium env and vector env, its design space and its
policies.

>>> import gymnasium, robocraft
>>> env = gymnasium.make("robocraft/FallRecovery-v0", robot="bez1")
>>> obs, info = env.reset(seed=0)

- :class:`FallRecoveryEnv` (``gymnasium.make("robocraft/FallRecovery-v0")``)
- :class:`FallRecoveryVectorEnv` (``gymnasium.make_vec(...)``): N envs on
  Rust threads, GIL released, NumPy in and out
- :class:`DesignSpace`: a robot's morphology parameters for Python optimisers
- :class:`Policy` and :func:`evaluate`: checkpoints and ONNX actors, and the
  Rust evaluator over a batch of designs

Importing the package loads MuJoCo (``libmujoco.so.3.17.0`` from the
``mujoco`` wheel, or ``$ROBOCRAFT_MUJOCO_LIB``) and points the Rust code
at the robots and the policy shipped inside the package
(``$ROBOCRAFT_ASSETS``, unless already set). See ``docs/python.md``.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
MUJOCO_LIBRARY = "libmujoco.so.3.17.0"


def _load_mujoco() -> Path:
    """Loads MuJoCo's shared library with RTLD_GLOBAL, so that the extension
    module (linked against ``libmujoco.so.3.17.0``) finds it."""
    candidates = []
    if os.environ.get("ROBOCRAFT_MUJOCO_LIB"):
        candidates.append(Path(os.environ["ROBOCRAFT_MUJOCO_LIB"]))
    spec = importlib.util.find_spec("mujoco")
    if spec is not None and spec.submodule_search_locations:
        candidates += [Path(p) / MUJOCO_LIBRARY for p in spec.submodule_search_locations]
    for path in candidates:
        if path.is_file():
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
            return path
    raise ImportError(
        f"robocraft needs MuJoCo 3.17.0 ({MUJOCO_LIBRARY}): install the PyPI wheel "
        "(pip install mujoco==3.17.0) or set ROBOCRAFT_MUJOCO_LIB to the library's path; "
        f"looked at: {', '.join(map(str, candidates)) or 'no candidate (no mujoco package)'}"
    )


MUJOCO_PATH = _load_mujoco()
if (_HERE / "assets" / "robots").is_dir():
    os.environ.setdefault("ROBOCRAFT_ASSETS", str(_HERE / "assets"))

from . import _robocraft  # noqa: E402  (after MuJoCo is loaded)
from .design import DesignSpace  # noqa: E402
from .env import FallRecoveryEnv  # noqa: E402
from .policy import Policy, evaluate  # noqa: E402
from .vector import FallRecoveryVectorEnv  # noqa: E402

__version__ = _robocraft.__version__
ENV_ID = "robocraft/FallRecovery-v0"


def available_robots() -> list[str]:
    """The robots a ``robot=`` argument may name (bundled ones first)."""
    return _robocraft.available_robots()


def assets_dir() -> Path:
    """The folder the bundled robots and the shipped policy are read from."""
    return Path(_robocraft.assets_dir())


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="robocraft.env:FallRecoveryEnv",
            vector_entry_point="robocraft.vector:FallRecoveryVectorEnv",
        )


_register()

__all__ = [
    "ENV_ID",
    "DesignSpace",
    "FallRecoveryEnv",
    "FallRecoveryVectorEnv",
    "Policy",
    "assets_dir",
    "available_robots",
    "evaluate",
]
