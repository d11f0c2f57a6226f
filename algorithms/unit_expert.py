"""The expert in the agent's units: actions rescaled from the env's box to ``[-1, 1]``.

The learner and its replay buffer work in ``[-1, 1]``; an expert answers in its env's own
action space.  :func:`to_unit` is the map between them, :class:`UnitExpert` an expert
wrapped in it (used where the expert acts in an evaluation episode: JSRL's combined policy,
IBRL's hybrid, residual RL's deployed policy).

Pure: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def to_unit(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``action`` (env units, ``[..., k]``) as ``[-1, 1]`` units, clipped to the box (only
    clipped where the box already is ``[-1, 1]``: the answer stays bit-exact)."""
    a = np.asarray(action, np.float32)
    if not (np.all(low == -1.0) and np.all(high == 1.0)):
        a = 2.0 * (a - low) / (high - low) - 1.0
    return np.clip(a, -1.0, 1.0).astype(np.float32)


class UnitExpert:
    """``expert`` answering in ``[-1, 1]``: ``act(obs [d]) -> [k]``, ``act_batch(obs [N, d])
    -> [N, k]``.  ``low``, ``high``: the env's action box (``[k]``); the expert is called
    directly (no time budget: an evaluation runs the expert as deployed)."""

    def __init__(self, expert: Any, low: np.ndarray, high: np.ndarray) -> None:
        self.expert = expert
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return to_unit(self.expert.act(np.asarray(obs)), self.low, self.high)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        batch = getattr(self.expert, "act_batch", None)
        acts = batch(obs) if batch is not None else np.stack([self.expert.act(o) for o in obs])
        return to_unit(acts, self.low, self.high)

    def reset(self) -> None:
        """Forget the expert's per-episode state (an MPC's warm start), where it has one."""
        reset = getattr(self.expert, "reset", None)
        if callable(reset):
            reset()
