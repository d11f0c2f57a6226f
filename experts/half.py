"""The "half" expert (paper §4.2, Fig. 4): a base expert that acts randomly in a region.

Where ``region(obs)`` holds the action is uniform in ``[-1, 1]^act_dim``; elsewhere it is the
base expert's action.  Default (LunarLander): random where ``x = obs[0] < 0``.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any

import numpy as np

from tte.experts.base import BaseExpert
from tte.experts.base import act_batch as _act_batch

#: ``(index, op, threshold)`` comparison names.
_OPS: dict[str, Callable[[Any, Any], Any]] = {
    "lt": operator.lt,
    "le": operator.le,
    "gt": operator.gt,
    "ge": operator.ge,
}

Region = tuple[int, str, float] | Callable[[np.ndarray], np.ndarray]
DEFAULT_REGION: tuple[int, str, float] = (0, "lt", 0.0)


def region_mask(region: Region, obs: np.ndarray) -> np.ndarray:
    """Boolean mask ``[N]`` of the rows of ``obs [N, obs_dim]`` that lie in ``region``.

    ``region`` is ``(index, op, threshold)`` with op in lt/le/gt/ge (``obs[:, index] op
    threshold``) or a callable ``obs [N, obs_dim] -> bool [N]``.
    """
    obs = np.atleast_2d(obs)
    if callable(region):
        mask = np.asarray(region(obs), dtype=bool).reshape(-1)
    else:
        index, op, threshold = region
        if op not in _OPS:
            raise ValueError(f"unknown region op {op!r}; known: {', '.join(_OPS)}")
        mask = _OPS[op](obs[:, int(index)], threshold)
    if mask.shape != (obs.shape[0],):
        raise ValueError(f"region mask has shape {mask.shape}, expected ({obs.shape[0]},)")
    return mask


class HalfExpert(BaseExpert):
    """``base`` outside ``region``, uniform random actions in ``[-1, 1]`` inside it."""

    def __init__(self, base: Any, region: Region = DEFAULT_REGION, seed: int | None = None) -> None:
        self.base = base
        self.region = region
        self.name = f"half({getattr(base, 'name', 'expert')})"
        self._rng = np.random.default_rng(seed)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs))
        actions = _act_batch(self.base, obs).copy()
        mask = region_mask(self.region, obs)
        if mask.any():
            actions[mask] = self._rng.uniform(-1.0, 1.0, size=(int(mask.sum()), actions.shape[1]))
        return actions

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.act_batch(np.asarray(obs)[None])[0]

    def reset(self) -> None:
        if hasattr(self.base, "reset"):
            self.base.reset()


def make_half(
    base: str | Any = "ppo", region: Region | None = None, seed: int | None = None, **base_options: Any
) -> HalfExpert:
    """Wrap ``base`` (a name for :func:`tte.experts.make` or an expert object)."""
    if isinstance(base, str):
        from tte.experts.registry import make

        base = make(base, **base_options)
    elif base_options:
        raise ValueError("base_options are only used when base is an expert name")
    return HalfExpert(base, DEFAULT_REGION if region is None else region, seed)
