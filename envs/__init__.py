"""Environments of the paper (``tte.envs``), registered with gymnasium on import.

- ``tte/ConstrainedCartPole-v0``: cart-pole inside a moving sinusoidal band (appendix A.1).
- ``tte/LunarLander-{nowind,wind,maxwind}-v0``: continuous LunarLander-v3 with the wind /
  turbulence presets of Table 1.
- ``tte/PointReach-v0``: a tiny continuous task for tests and demos (expert ``point_reach``).

``make(name, **kwargs)`` accepts the short names of :data:`ENV_IDS` or any gymnasium id.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from tte.envs.lunar_lander import WIND_PRESETS

ENV_IDS: dict[str, str] = {
    "cartpole": "tte/ConstrainedCartPole-v0",
    "pointreach": "tte/PointReach-v0",
    **{f"lunarlander-{p}": f"tte/LunarLander-{p}-v0" for p in WIND_PRESETS},
}


def _register() -> None:
    if "tte/ConstrainedCartPole-v0" not in gym.registry:
        gym.register(
            id="tte/ConstrainedCartPole-v0",
            entry_point="tte.envs.constrained_cartpole:ConstrainedCartPoleEnv",
            max_episode_steps=500,
        )
    if "tte/PointReach-v0" not in gym.registry:
        gym.register(id="tte/PointReach-v0", entry_point="tte.envs.point_reach:PointReachEnv",
                     max_episode_steps=20)
    for preset in WIND_PRESETS:
        env_id = f"tte/LunarLander-{preset}-v0"
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="tte.envs.lunar_lander:make_lunar_lander",
                kwargs={"preset": preset},
                max_episode_steps=1000,
            )


_register()


def env_id(name: str) -> str:
    """Short name (``cartpole``, ``lunarlander-wind``, ...) or gymnasium id -> gymnasium id."""
    if name in ENV_IDS:
        return ENV_IDS[name]
    if name in gym.registry:
        return name
    raise ValueError(f"unknown env {name!r}; known: {', '.join(ENV_IDS)} or a gymnasium id")


def make(name: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` for a short name or gymnasium id."""
    return gym.make(env_id(name), **kwargs)


__all__ = ["ENV_IDS", "WIND_PRESETS", "env_id", "make"]
