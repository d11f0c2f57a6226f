"""Continuous LunarLander-v3 with the wind / turbulence presets of Table 1 of the paper."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

#: preset name -> (wind_power, turbulence_power); Table 1 of the paper.
#: Use ``gym.make("tte/LunarLander-<preset>-v0")`` for the 1000-step time limit.
WIND_PRESETS: dict[str, tuple[float, float]] = {
    "nowind": (0.0, 0.0),
    "wind": (15.0, 1.5),
    "maxwind": (20.0, 2.0),
}


def make_lunar_lander(preset: str = "nowind", **kwargs: Any) -> gym.Env:
    """The raw (unwrapped) continuous LunarLander-v3 with ``preset`` wind (``nowind``, ``wind``, ``maxwind``).

    Action: ``Box(-1, 1, (2,))`` (main engine, lateral engines); observation: 8 floats
    (x, y, vx, vy, angle, angular velocity, left/right leg contact).
    """
    if preset not in WIND_PRESETS:
        raise ValueError(f"unknown LunarLander preset {preset!r}; known: {', '.join(WIND_PRESETS)}")
    from gymnasium.envs.box2d.lunar_lander import LunarLander

    wind_power, turbulence_power = WIND_PRESETS[preset]
    return LunarLander(
        continuous=True,
        enable_wind=wind_power > 0,
        wind_power=wind_power if wind_power > 0 else 15.0,
        turbulence_power=turbulence_power if wind_power > 0 else 1.5,
        **kwargs,
    )
