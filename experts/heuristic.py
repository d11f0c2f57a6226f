"""Gymnasium's hand-written LunarLander controller (continuous version) as an expert.

``act`` calls :func:`gymnasium.envs.box2d.lunar_lander.heuristic`; ``act_batch`` is the same
rule vectorised over rows.  Observation: 8 floats (x, y, vx, vy, angle, angular velocity,
leg contacts); action: ``[main, lateral]`` in ``[-1, 1]``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from tte.experts.base import BaseExpert

# gymnasium's heuristic only reads ``env.unwrapped.continuous``.
_CONTINUOUS_ENV = SimpleNamespace(unwrapped=SimpleNamespace(continuous=True))


class HeuristicExpert(BaseExpert):
    """Gymnasium's PD-like lander: steer the angle towards the pad, hover proportionally."""

    name = "heuristic"

    def act(self, obs: np.ndarray) -> np.ndarray:
        from gymnasium.envs.box2d.lunar_lander import heuristic

        a = heuristic(_CONTINUOUS_ENV, np.asarray(obs, dtype=np.float64))
        return np.asarray(a, dtype=np.float32)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        s = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        angle_targ = np.clip(s[:, 0] * 0.5 + s[:, 2] * 1.0, -0.4, 0.4)
        hover_targ = 0.55 * np.abs(s[:, 0])
        angle_todo = (angle_targ - s[:, 4]) * 0.5 - s[:, 5] * 1.0
        hover_todo = (hover_targ - s[:, 1]) * 0.5 - s[:, 3] * 0.5
        contact = (s[:, 6] != 0) | (s[:, 7] != 0)
        angle_todo = np.where(contact, 0.0, angle_todo)
        hover_todo = np.where(contact, -s[:, 3] * 0.5, hover_todo)
        a = np.stack([hover_todo * 20 - 1, -angle_todo * 20], axis=1)
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def make_heuristic() -> HeuristicExpert:
    """The continuous gymnasium heuristic lander."""
    return HeuristicExpert()
