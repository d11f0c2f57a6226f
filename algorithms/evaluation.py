"""Evaluation of the low-level policy alone: deterministic, no expert, no skips."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch


@dataclass
class EvaluationEpisodes:
    """``returns [episodes]``; how many ran to the time limit (truncated, not terminated); and
    why the others ended (the env's ``info["termination"]`` where it has one)."""

    returns: np.ndarray
    ran_to_time_limit: int = 0
    terminations: dict[str, int] = field(default_factory=dict)


def evaluate_episodes(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: gym.Env,
    episodes: int,
    seed: int = 10_000,
) -> EvaluationEpisodes:
    """Runs ``policy`` alone for ``episodes`` episodes on ``env``.

    Episode ``i`` is reset with ``seed + i``, so every evaluation of a run sees the same
    episodes.  ``policy`` maps ``obs [1, obs_dim]`` to an action ``[1, act_dim]`` in [-1, 1];
    ``env`` must take actions in [-1, 1].
    """
    out = EvaluationEpisodes(np.zeros(episodes))
    with torch.no_grad():
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            terminated = truncated = False
            while not (terminated or truncated):
                a = policy(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy()
                obs, r, terminated, truncated, info = env.step(a)
                out.returns[i] += float(r)
            if terminated:
                cause = str(info.get("termination", "terminated"))
                out.terminations[cause] = out.terminations.get(cause, 0) + 1
            else:
                out.ran_to_time_limit += 1
    return out


def evaluate_policy(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: gym.Env,
    episodes: int,
    seed: int = 10_000,
) -> np.ndarray:
    """``[episodes]`` undiscounted returns of ``policy`` alone (see :func:`evaluate_episodes`)."""
    return evaluate_episodes(policy, env, episodes, seed).returns
