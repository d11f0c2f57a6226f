"""Evaluation of the low-level policy alone: deterministic, no expert, no skips."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch


def evaluate_policy(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: gym.Env,
    episodes: int,
    seed: int = 10_000,
) -> np.ndarray:
    """Returns ``[episodes]`` undiscounted returns of ``policy`` on ``env``.

    Episode ``i`` is reset with ``seed + i``, so every evaluation of a run sees the same
    episodes.  ``policy`` maps ``obs [1, obs_dim]`` to an action ``[1, act_dim]`` in [-1, 1];
    ``env`` must take actions in [-1, 1].
    """
    returns = np.zeros(episodes)
    with torch.no_grad():
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            done = False
            while not done:
                a = policy(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy()
                obs, r, terminated, truncated, _ = env.step(a)
                returns[i] += float(r)
                done = terminated or truncated
    return returns
