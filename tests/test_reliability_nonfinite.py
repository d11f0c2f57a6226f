"""NaN never gets into training silently: a non-finite observation or reward from the env
stops the trial with one line naming the env and the step (or, with
``drop_nonfinite_episodes``, ends that episode, counted), in training and in evaluation,
and a non-finite loss stops the trial before its gradients are applied."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
import torch

from tte.algorithms.evaluation import evaluate_episodes
from tte.algorithms.faults import NonFiniteEnvError, NonFiniteLossError, one_line
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper

from conftest import ChainEnv, ConstantExpert, module_state


class NaNAt(gym.Wrapper):
    """``env`` whose observation (or reward) is NaN at the given step numbers (1-based,
    counted over the env's life) or on the given resets."""

    def __init__(self, env: gym.Env, steps=(), resets=(), what: str = "obs") -> None:
        super().__init__(env)
        self.bad_steps, self.bad_resets, self.what = set(steps), set(resets), what
        self.steps = self.resets = 0

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.resets += 1
        return (np.full_like(obs, np.nan) if self.resets in self.bad_resets else obs), info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps += 1
        if self.steps in self.bad_steps:
            if self.what == "obs":
                obs = np.array([np.nan] * len(obs), np.float32)
            else:
                r = math.inf
        return obs, r, term, trunc, info


def wrapper(env: gym.Env, **kw) -> SkipMDPWrapper:
    w = SkipMDPWrapper(env, expert=ConstantExpert(0.5), mode="expert", max_skip=4, seed=0, **kw)
    w.reset(seed=0)
    return w


@pytest.mark.parametrize("what, shown", [("obs", "observation [nan]"), ("reward", "reward inf")])
def test_a_nonfinite_env_value_is_one_clear_error_naming_env_and_step(what, shown):
    w = wrapper(NaNAt(ChainEnv(length=100), steps=[6], what=what))
    w.step((np.array([0.0]), 3))  # steps 1-4
    with pytest.raises(NonFiniteEnvError) as raised:
        w.step((np.array([0.0]), 3))  # step 6 is the second of this skip
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(f"env ChainEnv returned a non-finite {shown} at real env step 6 "
                              "(step 6 of its episode)")
    assert "drop_nonfinite_episodes=true" in message


def test_drop_mode_ends_the_episode_at_the_bad_step_and_counts_it():
    env = NaNAt(ChainEnv(length=100), steps=[6])
    w = wrapper(env, drop_nonfinite_episodes=True)
    w.step((np.array([0.0]), 3))
    obs, ret, term, trunc, info = w.step((np.array([0.0]), 3))
    skip = info[SKIP_INFO_KEY]
    assert len(skip) == 1 and np.isfinite(skip.next_obs).all()  # step 5 kept, step 6 not
    assert trunc and not term and np.isfinite(obs).all() and ret == 5.0
    assert info["tte_dropped_episodes"] == 1 and "tte_episode_return" not in info
    assert w.dropped_episodes == 1 and w.real_steps == 5
    w.reset()
    _, _, _, _, info = w.step((np.array([0.0]), 0))  # the next episode goes on normally
    assert "tte_dropped_episodes" not in info and len(info[SKIP_INFO_KEY]) == 1


def test_a_nonfinite_reset_is_an_error_or_in_drop_mode_another_episode():
    with pytest.raises(NonFiniteEnvError, match="non-finite observation \\[nan\\] on reset"):
        wrapper(NaNAt(ChainEnv(), resets=[1]))
    w = wrapper(NaNAt(ChainEnv(), resets=[1, 2]), drop_nonfinite_episodes=True)
    assert w.dropped_episodes == 2 and np.isfinite(w._obs).all()
    with pytest.raises(NonFiniteEnvError, match="101 episodes in a row"):
        wrapper(NaNAt(ChainEnv(), resets=range(1, 200)), drop_nonfinite_episodes=True)


def test_evaluation_meets_nonfinite_values_the_same_way():
    env = NaNAt(ChainEnv(length=5), steps=[8])  # episode 0: steps 1-5, episode 1: 6-10

    def policy(obs):
        return torch.zeros(1, 1)

    with pytest.raises(NonFiniteEnvError, match="at step 3 of evaluation episode 1 \\(seed 11\\)"):
        evaluate_episodes(policy, env, 3, seed=10)
    env = NaNAt(ChainEnv(length=5), steps=[8])
    out = evaluate_episodes(policy, env, 3, seed=10, drop_nonfinite=True)
    assert out.dropped == 1 and np.isnan(out.returns[1])
    assert out.returns[[0, 2]].tolist() == [15.0, 15.0] and out.terminations == {"terminated": 2}


class NaNPendulum(gym.Wrapper):
    """Pendulum-v1 whose observation is NaN now and then (every ``every``-th step)."""

    def __init__(self, every: int) -> None:
        super().__init__(gym.make("Pendulum-v1"))
        self.every, self.steps = every, 0

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps += 1
        if self.steps % self.every == 0:
            obs = np.full_like(obs, np.nan)
        return obs, r, term, trunc, info


def make_nan_pendulum(env_kwargs=None) -> gym.Env:
    return NaNPendulum(**(env_kwargs or {"every": 250}))  # after the 200-step evaluation


def _pendulum(**settings):
    from tte.algorithms import build_config

    return build_config("td3", make_nan_pendulum, seed=0, hidden=(16, 16), batch_size=16,
                        learning_starts=50, eval_interval=100_000, eval_episodes=1,
                        steps_per_iteration=600, **settings).build_algo()


def test_a_pendulum_with_nan_observations_stops_training_with_one_line(ray_local):
    algo = _pendulum()
    try:
        with pytest.raises(NonFiniteEnvError) as raised:
            algo.train()
    finally:
        algo.stop()
    assert str(raised.value).startswith("env Pendulum-v1 returned a non-finite observation "
                                        "[nan nan nan] at real env step 250 (step 50 of "
                                        "its episode)")


def test_drop_mode_trains_on_with_finite_losses_and_counts_the_drops(ray_local):
    algo = _pendulum(drop_nonfinite_episodes=True)
    try:
        r = algo.train()["tte"]
    finally:
        algo.stop()
    assert r["dropped_episodes"] == 2 and r["real_env_steps"] >= 600  # NaN at 250 and 500
    assert math.isfinite(r["critic_loss"]) and math.isfinite(r["actor_loss"])


def huge_reward_point_reach(env_kwargs=None) -> gym.Env:
    """PointReach with finite rewards so large that the squared TD error overflows."""
    from tte.envs.point_reach import make_point_reach

    return gym.wrappers.TransformReward(make_point_reach(), lambda r: 1e30 * (r - 1.0))


def test_a_nonfinite_loss_stops_the_trial_before_it_learns_from_it(ray_local):
    from tte.algorithms import build_config

    algo = build_config("td3", huge_reward_point_reach, seed=0, hidden=(16, 16),
                        batch_size=16, learning_starts=50, eval_interval=100_000,
                        eval_episodes=1, steps_per_iteration=200).build_algo()
    try:
        with pytest.raises(NonFiniteLossError) as raised:
            algo.train()
        weights = module_state(algo)
    finally:
        algo.stop()
    message = str(raised.value)
    assert "\n" not in message
    assert re.match(r"critic_loss is inf at gradient update 1, at real env step \d+: training "
                    r"diverged", message), message
    assert all(torch.isfinite(v).all() for v in weights.values())  # its gradients not applied


def test_one_line_finds_the_fault_inside_rays_wrappers():
    class Wrapped(RuntimeError):  # like ray.exceptions.RayTaskError: a traceback and a cause
        def __init__(self, cause):
            super().__init__("Traceback (most recent call last):\n  ...\n" + str(cause))
            self.cause = cause

    fault = NonFiniteLossError("critic_loss is nan at gradient update 3")
    assert one_line(Wrapped(fault)) == "critic_loss is nan at gradient update 3"
    assert one_line(Wrapped(ValueError("bad\nvalue"))) == "ValueError: value"
    assert one_line(KeyError("x")) == "KeyError: 'x'"
