"""``tte/PointReach-v0``: a tiny continuous task for tests and demos, with its expert.

Move a point to a target on a line in 20 steps.  obs ``[x, target]`` (m), action
``dx ∈ [-1, 1]`` (scaled by 0.25 m), reward ``-|x - target|`` per step.  A random policy
scores about -14, :class:`PointReachExpert` (a proportional controller) about -2.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class PointReachEnv(gym.Env):
    """See the module docstring; the 20-step limit comes from the gymnasium registration."""

    def __init__(self, config: dict | None = None) -> None:
        self.observation_space = gym.spaces.Box(-3.0, 3.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-1, 1))
        self.target = float(self.np_random.uniform(-1, 1))
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.target], np.float32)

    def step(self, action):
        self.x = float(np.clip(self.x + 0.25 * float(np.asarray(action).reshape(-1)[0]), -3, 3))
        return self._obs(), -abs(self.x - self.target), False, False, {}


class PointReachExpert:
    """Proportional controller ``clip(4 (target - x), -1, 1)`` (near-optimal)."""

    name = "point_reach"
    shareable = True  # stateless: one object can answer a whole pack

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        return np.clip(np.array([4.0 * (obs[1] - obs[0])], np.float32), -1.0, 1.0)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        return np.clip(4.0 * (obs[:, 1:2] - obs[:, 0:1]), -1.0, 1.0).astype(np.float32)


def make_point_reach(config: dict | None = None) -> gym.Env:
    """The env with its 20-step limit (a factory usable as ``build_config(env=...)``)."""
    return gym.wrappers.TimeLimit(PointReachEnv(config), 20)
