"""Evaluation of the low-level policy alone: deterministic, no expert, no skips.

A policy that needs the expert (residual RL's deployed policy, JSRL's combined policy,
IBRL's hybrid) is evaluated the same way; its ``reset_episode()``, where it has one, is
called before every episode.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from tte.algorithms.faults import NonFiniteEnvError, env_label, is_finite, show


@dataclass
class EvaluationEpisodes:
    """``returns [episodes]`` (NaN: dropped at a non-finite value); how many ran to the time
    limit (truncated, not terminated); and why the others ended (the env's
    ``info["termination"]`` where it has one)."""

    returns: np.ndarray
    ran_to_time_limit: int = 0
    terminations: dict[str, int] = field(default_factory=dict)
    dropped: int = 0


def evaluate_episodes(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: gym.Env,
    episodes: int,
    seed: int = 10_000,
    drop_nonfinite: bool = False,
) -> EvaluationEpisodes:
    """Runs ``policy`` alone for ``episodes`` episodes on ``env``.

    Episode ``i`` is reset with ``seed + i``, so every evaluation of a run sees the same
    episodes.  ``policy`` maps ``obs [1, obs_dim]`` to an action ``[1, act_dim]`` in [-1, 1];
    ``env`` must take actions in [-1, 1].  A non-finite observation or reward raises
    :class:`~tte.algorithms.faults.NonFiniteEnvError`, or with ``drop_nonfinite`` ends that
    episode with a NaN return (counted in ``dropped``).
    """
    out = EvaluationEpisodes(np.zeros(episodes))
    with torch.no_grad():
        for i in range(episodes):
            ret, terminated, info, bad = _episode(policy, env, seed + i)
            if bad is not None:
                if not drop_nonfinite:
                    raise _nonfinite_error(env, *bad, episode=i, seed=seed + i)
                out.returns[i], out.dropped = math.nan, out.dropped + 1
                continue
            out.returns[i] = ret
            if terminated:
                cause = str(info.get("termination", "terminated"))
                out.terminations[cause] = out.terminations.get(cause, 0) + 1
            else:
                out.ran_to_time_limit += 1
    return out


def _episode(policy: Callable[[torch.Tensor], torch.Tensor], env: gym.Env, seed: int
             ) -> tuple[float, bool, dict, tuple | None]:
    """One episode: ``(return, terminated, last info, bad)``; ``bad`` is ``(obs, reward,
    step)`` where the env first returned a non-finite value (the episode stops there)."""
    if callable(getattr(policy, "reset_episode", None)):
        policy.reset_episode()
    obs, info = env.reset(seed=seed)
    ret, r, step = 0.0, 0.0, 0
    terminated = truncated = False
    while True:
        if not (math.isfinite(r) and is_finite(obs)):
            return ret, False, info, (obs, r, step)
        if terminated or truncated:
            return ret, bool(terminated), info, None
        a = policy(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy()
        obs, r, terminated, truncated, info = env.step(a)
        r, step = float(r), step + 1
        ret += r


def _nonfinite_error(env: gym.Env, obs: np.ndarray, r: float, step: int, *, episode: int,
                     seed: int) -> NonFiniteEnvError:
    what = f"observation {show(obs)}" if not is_finite(obs) else f"reward {show(r)}"
    where = "on reset" if step == 0 else f"at step {step}"
    return NonFiniteEnvError(f"env {env_label(env)} returned a non-finite {what} {where} of "
                             f"evaluation episode {episode} (seed {seed}); set "
                             "drop_nonfinite_episodes=true to drop such episodes instead")


def evaluate_policy(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: gym.Env,
    episodes: int,
    seed: int = 10_000,
    drop_nonfinite: bool = False,
) -> np.ndarray:
    """``[episodes]`` undiscounted returns of ``policy`` alone (see :func:`evaluate_episodes`)."""
    return evaluate_episodes(policy, env, episodes, seed, drop_nonfinite).returns
