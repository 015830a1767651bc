"""Arguments shared by the env, the vector env, the design space and
``evaluate``: settings, robot names and the morphology store."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence, Union

import numpy as np

Config = Union[None, Mapping[str, Any], str, os.PathLike]


def config_args(config: Config) -> tuple[str | None, str | None]:
    """``(json, path)`` for the Rust side: a dict of ``FallRecoveryConfig``
    fields (nested dicts for ``falls`` and ``randomization``), or the path of
    a TOML file (its ``[env]`` table, or the whole file)."""
    if config is None:
        return None, None
    if isinstance(config, Mapping):
        try:
            return json.dumps(dict(config), default=_jsonable), None
        except TypeError as e:
            raise TypeError(f"config: {e}") from None
    if isinstance(config, (str, os.PathLike)):
        return None, os.fspath(config)
    raise TypeError(
        f"config: expected a dict of settings or a TOML file path, got {type(config).__name__}"
    )


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not a setting value")


def robot_names(robot: str | os.PathLike | Sequence[str]) -> list[str]:
    """One robot name (bundled, ``uhg:<name>`` or a profile TOML path) or several."""
    if isinstance(robot, (str, os.PathLike)):
        return [os.fspath(robot)]
    names = [os.fspath(r) for r in robot]
    if not names:
        raise ValueError("robot: name at least one robot")
    return names


def store_dir(store: str | os.PathLike | None) -> str:
    """Where morphologies are written (``<sha256>.xml``): ``store``, else
    ``$ROBOCRAFT_MORPHOLOGY_DIR``, else ``~/.cache/robocraft/morphologies``."""
    if store is not None:
        return os.fspath(store)
    if os.environ.get("ROBOCRAFT_MORPHOLOGY_DIR"):
        return os.environ["ROBOCRAFT_MORPHOLOGY_DIR"]
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(cache) / "robocraft" / "morphologies")


def morphology_arg(morphology: Any) -> Any:
    """A morphology as the Rust side reads it: None, a path, a dict, or a
    design vector (NumPy arrays become lists of floats)."""
    if isinstance(morphology, np.ndarray):
        if morphology.ndim != 1:
            raise ValueError(
                f"morphology: a design vector is one-dimensional, got shape {morphology.shape}"
            )
        return [float(v) for v in morphology]
    return morphology
