"""The degradation wrappers on hand-computed inputs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from tte.experts.degrade import BiasedExpert, NoisyObservation, action_bias, observation_std


class Fixed:
    name = "fixed"

    def __init__(self, action):
        self.action = np.asarray(action, np.float32)
        self.resets = 0

    def act(self, obs):
        return self.action

    def reset(self):
        self.resets += 1


class Ramp(gym.Env):
    """Observation ``[t, 5]`` at step t of an episode of 4 steps (t = 0..3)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0, 5.0], np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([self.t, 5.0], np.float32), 0.0, self.t == 3, False, {}


def test_bias_is_drawn_once_per_seed_within_sigma():
    b = action_bias(0.25, 3, seed=7)
    assert b.shape == (3,) and (np.abs(b) <= 0.25).all()
    np.testing.assert_array_equal(b, action_bias(0.25, 3, seed=7))
    assert not np.array_equal(b, action_bias(0.25, 3, seed=8))
    np.testing.assert_array_equal(action_bias(0.0, 2, seed=1), np.zeros(2, np.float32))


def test_bias_is_uniform_on_minus_sigma_to_sigma_across_seeds():
    """U(-σ, σ): both signs, out to the edges, mean 0 (a draw from U(0, σ) or N(0, σ) fails)."""
    draws = np.concatenate([action_bias(0.5, 3, seed=s) for s in range(400)])
    assert (np.abs(draws) <= 0.5).all() and draws.min() < -0.48 and draws.max() > 0.48
    assert abs(draws.mean()) < 0.03  # its standard error is 0.5 / sqrt(3 · 1200) ≈ 0.008
    counts, _ = np.histogram(draws, bins=4, range=(-0.5, 0.5))
    assert counts.min() > 0.8 * len(draws) / 4  # flat: each quarter of the range holds its share


def test_biased_expert_adds_the_fixed_bias_and_clips():
    expert = BiasedExpert(Fixed([0.9, -0.2]), sigma=0.5, act_dim=2, seed=3)
    b = action_bias(0.5, 2, seed=3)
    expected = np.clip(np.array([0.9, -0.2], np.float32) + b, -1.0, 1.0)
    for _ in range(3):  # held fixed from call to call
        np.testing.assert_allclose(expert.act(np.zeros(4)), expected, rtol=0, atol=1e-7)
    batch = expert.act_batch(np.zeros((5, 4)))
    assert batch.shape == (5, 2)
    np.testing.assert_allclose(batch, np.tile(expected, (5, 1)), rtol=0, atol=1e-7)
    assert expert.name == "fixed+bias0.5"
    big = BiasedExpert(Fixed([0.9]), sigma=0.5, act_dim=1, seed=0)
    big.bias = np.array([0.4], np.float32)  # 0.9 + 0.4 is past the bound
    np.testing.assert_array_equal(big.act(None), np.array([1.0], np.float32))
    base = Fixed([0.0])
    BiasedExpert(base, 0.1, 1).reset()
    assert base.resets == 1


@pytest.mark.parametrize("sigma", [-0.1, float("nan"), float("inf"), "a lot"])
def test_bad_levels_are_rejected(sigma):
    with pytest.raises(ValueError, match="σ"):
        BiasedExpert(Fixed([0.0]), sigma, 1)
    with pytest.raises(ValueError, match="σ"):
        NoisyObservation(Ramp(), sigma, np.ones(2, np.float32))


def test_observation_std_of_a_known_trajectory():
    # 7 observations: the reset's t = 0, steps t = 1, 2, the terminal t = 3 replaced by the
    # next reset's 0, then 1, 2 and again 0: two resets of the expert.
    expert = Fixed([0.0])
    std = observation_std(Ramp(), expert, steps=7)
    t = np.array([0, 1, 2, 0, 1, 2, 0], np.float64)
    np.testing.assert_allclose(std, [t.std(), 0.0], rtol=1e-6)
    assert expert.resets == 2
    with pytest.raises(ValueError, match="2 steps"):
        observation_std(Ramp(), expert, steps=1)


def test_noisy_observation_adds_scaled_seeded_noise():
    std = np.array([2.0, 0.0], np.float32)
    env = NoisyObservation(Ramp(), sigma=0.3, std=std, seed=11)
    z = np.random.default_rng(11).standard_normal((2, 2)).astype(np.float32)
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.zeros(1, np.float32))
    np.testing.assert_allclose(obs0, np.array([0.0, 5.0]) + 0.3 * std * z[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(obs1, np.array([1.0, 5.0]) + 0.3 * std * z[1], rtol=0, atol=1e-6)
    assert obs1[1] == 5.0  # a dimension of zero spread gets no noise
    env.reseed(4)  # the stream restarts: the same noise wherever the series runs
    z4 = np.random.default_rng(4).standard_normal(2).astype(np.float32)
    obs2, *_ = env.step(np.zeros(1, np.float32))
    np.testing.assert_allclose(obs2, np.array([2.0, 5.0]) + 0.3 * std * z4, rtol=0, atol=1e-6)
    clean = NoisyObservation(Ramp(), sigma=0.0, std=std, seed=11)
    np.testing.assert_array_equal(clean.reset()[0], np.array([0.0, 5.0], np.float32))
    with pytest.raises(ValueError, match="shape"):
        NoisyObservation(Ramp(), 0.1, np.ones(3, np.float32))
