"""A robot's design space, for Python optimisers."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from . import _robocraft
from ._args import morphology_arg, store_dir


class DesignSpace:
    """The morphology parameters of ``robot`` (paper Table I): per link
    group, scales of X, Y, Z and mass; per joint group, servo stiffness and
    damping. A *design vector* holds one factor per parameter (the initial
    design is all ones); :attr:`low` and :attr:`high` bound it. Any method
    taking a design also takes a ``{parameter: value}`` dict.

    For an optimiser: search the box ``[low, high]`` (or ``[0, 1]^dim``
    through :meth:`from_unit`), turn a candidate into an MJCF file with
    :meth:`apply`, and score candidates with :func:`robocraft.evaluate`.

    Args:
        robot: a bundled robot, ``uhg:<name>`` or a profile TOML path.
        store: folder the morphologies' MJCF files go to (``<sha256>.xml``;
            default ``$ROBOCRAFT_MORPHOLOGY_DIR`` or ``~/.cache/robocraft/morphologies``).
    """

    def __init__(self, robot: str | os.PathLike = "bez1", store: str | os.PathLike | None = None):
        self._core = _robocraft.RustDesignSpace(os.fspath(robot), store_dir(store))

    @property
    def robot(self) -> str:
        return self._core.robot

    @property
    def store(self) -> Path:
        return Path(self._core.store)

    @property
    def dim(self) -> int:
        """Number of parameters."""
        return self._core.dim

    def __len__(self) -> int:
        return self.dim

    @property
    def names(self) -> list[str]:
        """Parameter names (e.g. ``knee.scale_z``), in design-vector order."""
        return self._core.names

    @property
    def low(self) -> np.ndarray:
        return self._core.low

    @property
    def high(self) -> np.ndarray:
        return self._core.high

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """``{name: (low, high)}``."""
        return {n: (float(lo), float(hi)) for n, lo, hi in zip(self.names, self.low, self.high)}

    @property
    def initial(self) -> np.ndarray:
        """The initial design: every factor 1."""
        return self._core.initial

    def parameters(self) -> list[dict[str, Any]]:
        """Each parameter's name, group, kind, bounds and what it edits."""
        return self._core.parameters()

    def describe(self) -> str:
        """The table ``robocraft space`` prints."""
        return self._core.describe()

    def point(self, x) -> np.ndarray:
        """The design vector of ``x`` (a vector or a dict), checked against the bounds."""
        return self._core.point(morphology_arg(x))

    def named(self, x) -> dict[str, float]:
        return self._core.named(morphology_arg(x))

    def to_unit(self, x) -> np.ndarray:
        """``x`` in ``[0, 1]^dim`` (the initial design at 0.5; piecewise linear)."""
        return self._core.to_unit(morphology_arg(x))

    def from_unit(self, u) -> np.ndarray:
        """The design vector of ``u ∈ [0, 1]^dim``."""
        return self._core.from_unit([float(v) for v in np.asarray(u, dtype=float).reshape(-1)])

    def sample(self, n: int | None = None, seed: int | None = None) -> np.ndarray:
        """Designs drawn uniformly in the normalised box: one ``(dim,)``
        vector, or ``(n, dim)`` for ``n``; seeded when ``seed`` is given."""
        if n is None:
            return self._core.sample(1, seed)[0]
        if n < 0:
            raise ValueError(f"n {n}: must be non-negative")
        return self._core.sample(int(n), seed)

    def apply(self, x) -> tuple[Path, str]:
        """Compiles the morphology ``x`` (an invalid one is a ``ValueError``
        saying why) and writes its MJCF into the store once: ``(path, hash)``."""
        path, digest = self._core.apply(morphology_arg(x))
        return Path(path), digest

    def __repr__(self) -> str:
        return f"DesignSpace({self.robot!r}, dim={self.dim})"
