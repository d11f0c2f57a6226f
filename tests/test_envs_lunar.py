"""LunarLander presets of Table 1: wind/turbulence, API conformance, seeding."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tte.envs  # noqa: F401
from tte.envs.lunar_lander import WIND_PRESETS, make_lunar_lander

EXPECTED = {"nowind": (False, 0.0, 0.0), "wind": (True, 15.0, 1.5), "maxwind": (True, 20.0, 2.0)}


@pytest.mark.parametrize("preset", sorted(EXPECTED))
def test_preset_wind_and_turbulence(preset):
    env = gym.make(f"tte/LunarLander-{preset}-v0")
    u = env.unwrapped
    enabled, wind, turb = EXPECTED[preset]
    assert WIND_PRESETS[preset] == (wind, turb)
    assert u.continuous is True
    assert u.enable_wind is enabled
    if enabled:
        assert (u.wind_power, u.turbulence_power) == (wind, turb)
    assert env.spec.max_episode_steps == 1000
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space.shape == (8,)
    env.close()


@pytest.mark.parametrize("preset", sorted(EXPECTED))
def test_env_checker(preset):
    check_env(make_lunar_lander(preset), skip_render_check=True)


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown LunarLander preset"):
        make_lunar_lander("storm")


def _rollout(env_id: str, seed: int, steps: int = 150) -> np.ndarray:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append(np.append(obs, r))
        if term or trunc:
            break
    env.close()
    return np.concatenate(out)


@pytest.mark.parametrize("preset", ["nowind", "maxwind"])
def test_deterministic_under_seed(preset):
    env_id = f"tte/LunarLander-{preset}-v0"
    a, b = _rollout(env_id, 7), _rollout(env_id, 7)
    np.testing.assert_array_equal(a, b)
    c = _rollout(env_id, 8)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_wind_changes_dynamics():
    """Same seed and actions: the wind preset drifts the lander away from the no-wind path."""
    a = _rollout("tte/LunarLander-nowind-v0", 3, 60)
    b = _rollout("tte/LunarLander-maxwind-v0", 3, 60)
    n = min(len(a), len(b))
    assert not np.allclose(a[:n], b[:n])
