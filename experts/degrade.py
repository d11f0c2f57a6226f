"""Degraded experts and observations, for asking how bad an expert may be before it stops helping.

Each degradation wraps any expert (or env), so a user's own expert can be degraded too.  The
expert is degraded during training only; the agent is evaluated alone on the clean env.

- :class:`BiasedExpert`: ``clip(a* + b, low, high)`` with one bias ``b ~ U(-σ, σ)^d`` drawn
  from the seed and held fixed (σ in units of the action, ``Box(-1, 1)`` for the envs here).
- :class:`NoisyObservation`: the env's observations become ``o + σ · std_o ⊙ z``,
  ``z ~ N(0, I)`` per step, so the agent and the expert (which acts on what the env returns)
  both see them; ``std_o`` per dimension comes from :func:`observation_std`, a warm-up pass.
- Model mismatch for the MPC is an expert of its own (``mpc_mismatched`` 0.3 m,
  ``mpc_mismatched_strong`` 0.15 m pole half-length against the env's 0.5 m).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from tte.experts.base import BaseExpert
from tte.experts.base import act_batch as _act_batch


def check_level(sigma: float, what: str) -> float:
    """``sigma`` as a float if it is finite and ≥ 0, else ``ValueError`` naming ``what``."""
    try:
        s = float(sigma)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number ≥ 0, got {sigma!r}") from None
    if not math.isfinite(s) or s < 0:
        raise ValueError(f"{what} must be a number ≥ 0, got {sigma!r}")
    return s


def action_bias(sigma: float, act_dim: int, seed: int | None) -> np.ndarray:
    """The fixed bias ``b ~ U(-σ, σ)^act_dim`` of one seed, float32 ``[act_dim]``."""
    s = check_level(sigma, "the action bias σ")
    return np.random.default_rng(seed).uniform(-s, s, size=int(act_dim)).astype(np.float32)


class BiasedExpert(BaseExpert):
    """``base`` with a constant bias on its actions: ``clip(base(obs) + b, low, high)``.

    Args:
        base: any expert (``act``, optionally ``act_batch``), acting in ``[low, high]^d``.
        sigma: half-width of the bias's uniform draw, in action units.
        act_dim: the action's dimension ``d``.
        seed: the draw of ``b`` (one per training seed).
        low, high: the action bounds the result is clipped to.
    """

    def __init__(self, base: Any, sigma: float, act_dim: int, seed: int | None = None,
                 low: float = -1.0, high: float = 1.0) -> None:
        self.base = base
        self.sigma = check_level(sigma, "the action bias σ")
        self.bias = action_bias(self.sigma, act_dim, seed)
        self.low, self.high = float(low), float(high)
        self.name = f"{getattr(base, 'name', 'expert')}+bias{self.sigma:g}"

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = np.asarray(self.base.act(obs), dtype=np.float32)
        return np.clip(a + self.bias, self.low, self.high).astype(np.float32)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        a = _act_batch(self.base, obs)
        return np.clip(a + self.bias[None], self.low, self.high).astype(np.float32)

    def reset(self) -> None:
        fn = getattr(self.base, "reset", None)
        if fn is not None:
            fn()


def observation_std(env: gym.Env, expert: Any, steps: int = 2000, seed: int = 0) -> np.ndarray:
    """Per-dimension standard deviation of the observations ``[obs_dim]`` that ``expert``
    visits on ``env`` over ``steps`` steps (episodes restarted as they end): the warm-up pass
    that scales :class:`NoisyObservation`.  ``expert``'s actions must suit ``env`` as given."""
    if steps < 2:
        raise ValueError(f"the warm-up pass needs at least 2 steps, got {steps}")
    obs, _ = env.reset(seed=seed)
    seen = [np.asarray(obs, dtype=np.float64)]
    for _ in range(steps - 1):
        obs, _, terminated, truncated, _ = env.step(expert.act(obs))
        if terminated or truncated:
            obs, _ = env.reset()
            if hasattr(expert, "reset"):
                expert.reset()
        seen.append(np.asarray(obs, dtype=np.float64))
    return np.std(np.stack(seen), axis=0).astype(np.float32)


class NoisyObservation(gym.ObservationWrapper):
    """``o + σ · std ⊙ z`` with ``z ~ N(0, I)`` drawn per step from the seeded generator.

    Args:
        env: the clean env.
        sigma: the noise level, in units of ``std``.
        std: ``[obs_dim]``, e.g. from :func:`observation_std`.
        seed: the noise generator's seed.
    """

    def __init__(self, env: gym.Env, sigma: float, std: np.ndarray, seed: int | None = None) -> None:
        super().__init__(env)
        self.sigma = check_level(sigma, "the observation noise σ")
        self.std = np.asarray(std, dtype=np.float32)
        shape = env.observation_space.shape
        if self.std.shape != shape or not np.isfinite(self.std).all() or (self.std < 0).any():
            raise ValueError(f"std must be finite, ≥ 0 and of the observation's shape {shape}, "
                             f"got {self.std!r}")
        self._rng = np.random.default_rng(seed)

    def reseed(self, seed: Any) -> None:
        """Restart the noise stream from ``seed`` (anything ``default_rng`` takes), so that a
        series of evaluation episodes sees the same noise wherever it runs."""
        self._rng = np.random.default_rng(seed)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        z = self._rng.standard_normal(self.std.shape).astype(np.float32)
        noisy = np.asarray(observation, dtype=np.float32) + self.sigma * self.std * z
        return noisy.astype(self.observation_space.dtype, copy=False)
