"""Constrained CartPole: physics, band, termination, seeding, checker, rendering."""

from __future__ import annotations

import math

import casadi as ca
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tte.envs  # noqa: F401  (registers the ids)
from tte.envs.constrained_cartpole import (
    THETA_LIMIT,
    CartPoleParams,
    ConstrainedCartPoleEnv,
    band_bounds,
    cartpole_ode,
    load_band_configs,
    predict_band_centre,
    predict_band_rate,
    rk4_step,
)


@pytest.fixture
def env() -> ConstrainedCartPoleEnv:
    return gym.make("tte/ConstrainedCartPole-v0").unwrapped


def test_ode_matches_gymnasium_cartpole() -> None:
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv

    ref = CartPoleEnv()
    ref.reset(seed=0)
    for state, action in [([0.1, 0.2, 0.05, -0.3], 1), ([-1.0, -0.5, -0.15, 0.8], 0)]:
        s = np.array(state)
        ref.state = s.copy()
        ref.step(action)  # gymnasium: one Euler step of dt = 0.02 with force +-10 N
        force = 10.0 if action == 1 else -10.0
        np.testing.assert_allclose(ref.state, s + 0.02 * cartpole_ode(s, force), atol=1e-12)


def test_ode_numpy_and_casadi_agree() -> None:
    s, f = np.array([0.3, -0.2, 0.1, 0.4]), 3.0
    sym = ca.SX.sym("s", 4)
    fn = ca.Function("f", [sym], [rk4_step(sym, f, 0.02, CartPoleParams(half_length=0.3))])
    np.testing.assert_allclose(
        np.asarray(fn(s)).ravel(), rk4_step(s, f, 0.02, CartPoleParams(half_length=0.3)), atol=1e-12
    )


def test_band_prediction_is_exact() -> None:
    speed, amp, width, phase = 1.3, 0.7, 1.0, 0.4
    lo, up, c_dot = band_bounds(2.0, speed, amp, width, phase)
    c = (lo + up) / 2
    for tau in (0.02, 0.5, 1.7):
        lo_t, up_t, cd_t = band_bounds(2.0 + tau, speed, amp, width, phase)
        assert predict_band_centre(c, c_dot, speed, tau) == pytest.approx((lo_t + up_t) / 2, abs=1e-12)
        assert predict_band_rate(c, c_dot, speed, tau) == pytest.approx(cd_t, abs=1e-12)


def test_checker_and_spaces(env: ConstrainedCartPoleEnv) -> None:
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (8,) and env.observation_space.dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert gym.make("tte/ConstrainedCartPole-v0").spec.max_episode_steps == 500


def test_seeding_is_deterministic(env: ConstrainedCartPoleEnv) -> None:
    def rollout(seed: int) -> np.ndarray:
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(30):
            obs, r, term, _, _ = env.step(env.action_space.sample())
            out.append(np.append(obs, [r, term]))
            if term:
                break
        return np.concatenate(out)

    a, b = rollout(7), rollout(7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:8], rollout(8)[:8])


def test_reset_draws_stored_configs_and_starts_in_band(env: ConstrainedCartPoleEnv) -> None:
    stored = {(c.speed, c.amplitude, c.width) for c in load_band_configs()}
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        b = info["band"]
        assert (b["speed"], b["amplitude"], b["width"]) in stored
        assert obs[4] < obs[0] < obs[5]
        assert abs(obs[0] - (obs[4] + obs[5]) / 2) <= 0.05 + 1e-6
        assert env.observation_space.contains(obs)


def test_band_moves_as_specified(env: ConstrainedCartPoleEnv) -> None:
    band = {"speed": 1.2, "amplitude": 0.8, "width": 1.0, "phase": 0.3}
    obs, info = env.reset(seed=0, options=band)
    for k in range(1, 101):
        lo, up, _ = env.bounds()
        env.state = np.array([(lo + up) / 2, 0.0, 0.0, 0.0])  # keep it alive
        obs, _, term, _, info = env.step(np.zeros(1, dtype=np.float32))
        t = k * 0.02
        assert info["t"] == pytest.approx(t)
        if k % 20 == 0:
            exp_lo, exp_up, exp_cd = band_bounds(t, 1.2, 0.8, 1.0, 0.3)
            np.testing.assert_allclose(obs[4:8], [exp_lo, exp_up, exp_cd, 1.2], atol=1e-6)
            exp_c = 0.8 * math.sin(1.2 * t + 0.3)
            assert (obs[4] + obs[5]) / 2 == pytest.approx(exp_c, abs=1e-6)


def test_leaving_the_band_terminates(env: ConstrainedCartPoleEnv) -> None:
    band = {"speed": 0.5, "amplitude": 0.5, "width": 1.0, "phase": 0.0}
    for side in (+1, -1):
        env.reset(seed=0, options=band)
        lo, up, _ = env.bounds()
        edge = up if side > 0 else lo
        env.state = np.array([edge - side * 0.005, side * 2.0, 0.0, 0.0])
        obs, r, term, trunc, info = env.step(np.array([side], dtype=np.float32))
        assert term and not trunc and r == 1.0 and info["termination"] == "band"
        assert (obs[0] > obs[5]) if side > 0 else (obs[0] < obs[4])
    env.reset(seed=0, options=band)  # centred cart, pole past 12 degrees
    lo, up, _ = env.bounds()
    env.state = np.array([(lo + up) / 2, 0.0, 0.25, 1.0])
    _, _, term, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert term and info["termination"] == "pole_angle"
    env.reset(seed=0, options=band)
    assert "termination" not in env.step(np.zeros(1, dtype=np.float32))[4]
    # constant force drives the cart out of a narrow, slow band (or drops the pole) quickly
    env.reset(seed=1, options={"speed": 0.3, "amplitude": 0.2, "width": 0.5})
    steps, term = 0, False
    while not term and steps < 500:
        term = env.step(np.ones(1, dtype=np.float32))[2]
        steps += 1
    assert term and steps < 100


def test_inside_band_upright_does_not_terminate(env: ConstrainedCartPoleEnv) -> None:
    env.reset(seed=0, options={"speed": 0.5, "amplitude": 0.5, "width": 1.0, "phase": 0.0})
    lo, up, _ = env.bounds()
    env.state = np.array([(lo + up) / 2, 0.0, 0.0, 0.0])
    assert not env.step(np.zeros(1, dtype=np.float32))[2]


def test_angle_limit_terminates(env: ConstrainedCartPoleEnv) -> None:
    env.reset(seed=0, options={"speed": 0.5, "amplitude": 0.5, "width": 1.0, "phase": 0.0})
    lo, up, _ = env.bounds()
    env.state = np.array([(lo + up) / 2, 0.0, THETA_LIMIT + 0.01, 0.5])
    assert env.step(np.zeros(1, dtype=np.float32))[2]


def test_render_rgb_array() -> None:
    env = gym.make("tte/ConstrainedCartPole-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8
    red = (img[..., 0] == 200) & (img[..., 1] == 30)
    cols = np.unique(np.nonzero(red)[1])
    assert len(cols) >= 2 and np.diff(cols).max() > 10  # two separate band lines
