"""The skip-MDP wrapper: who acts, eq. (2) rewards, early termination, β gate, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper
from tte.experts import ExpertUnavailable

from conftest import ChainEnv, ConstantExpert


def make(mode="expert", length=10, beta=None, expert=None, max_skip=4):
    env = ChainEnv(length=length)
    w = SkipMDPWrapper(env, expert=expert if expert is not None else ConstantExpert(0.5), mode=mode,
                       max_skip=max_skip, beta=beta, seed=0)
    w.reset(seed=0)
    return w, env


def test_expert_mode_executes_a_then_j_minus_1_expert_actions():
    w, env = make()
    obs, ret, term, trunc, info = w.step((np.array([-0.3]), 2))  # j = 3
    assert env.actions == pytest.approx([-0.3, 0.5, 0.5])
    skip = info[SKIP_INFO_KEY]
    assert skip.rew.tolist() == [1.0, 2.0, 3.0] and ret == 6.0  # plain sum for RLlib's return
    assert skip.by_expert.tolist() == [False, True, True] and skip.labels is None
    assert obs[0] == 3 and skip.next_obs[-1][0] == 3 and not term


def test_early_termination_inside_a_skip_and_buffer_harvest():
    w, env = make(length=2)
    _, ret, term, _, info = w.step((np.array([0.0]), 3))  # asks j = 4, episode ends after 2
    assert term and len(env.actions) == 2 and info["tte_episode_return"] == 3.0
    buf = SkipReplayBuffer(100, 1, 1, max_skip=4, gamma=0.9, seed=0)
    assert buf.add_skip(info[SKIP_INFO_KEY]) == 2
    assert buf.one.size == 2 and buf.skip.size == 3  # (0,1), (0,2), (1,1)
    rows = {(int(oo[0]), int(n)): (R, g, t) for oo, n, R, g, t in zip(
        buf.skip.data["obs"][:3], buf.skip.data["len"][:3], buf.skip.data["ret"][:3],
        buf.skip.data["discount"][:3], buf.skip.data["term"][:3], strict=True)}
    assert rows[(0, 2)] == pytest.approx((1 + 0.9 * 2, 0.81, 1.0))
    assert rows[(0, 1)] == pytest.approx((1.0, 0.9, 0.0))
    assert rows[(1, 1)] == pytest.approx((2.0, 0.9, 1.0))


def test_beta_zero_forces_j1_and_td3_mode_never_asks():
    expert = ConstantExpert()
    w, env = make(beta=lambda t: 0.0, expert=expert)
    for _ in range(5):
        w.step((np.array([0.1]), 3))
    assert len(env.actions) == 5 and expert.calls == 0
    w, env = make(mode="none", expert=expert)
    w.step((np.array([0.1]), 0))
    assert w.action_space[1].n == 1 and len(env.actions) == 1 and expert.calls == 0


def test_repeat_mode_is_temporl():
    w, env = make(mode="repeat")
    w.step((np.array([0.7]), 3))
    assert env.actions == pytest.approx([0.7] * 4)


class FlakyExpert(ConstantExpert):
    def act(self, obs):
        self.calls += 1
        if self.calls == 2:
            raise ExpertUnavailable("service down")
        return np.array([0.5], np.float32)


def test_unavailable_expert_ends_the_skip_and_is_counted():
    w, env = make(expert=FlakyExpert())
    _, _, _, _, info = w.step((np.array([0.0]), 3))  # expert answers once, then fails
    assert env.actions == pytest.approx([0.0, 0.5]) and info["tte_fallbacks"] == 1
    _, _, _, _, info = w.step((np.array([0.0]), 1))  # next decision: back to normal
    assert info["tte_fallbacks"] == 0 and w.expert_fallbacks == 1 and len(env.actions) == 4


def test_dagger_mode_labels_every_state_and_mixes_by_beta():
    w, env = make(mode="mix", beta=lambda t: 1.0)
    _, _, _, _, info = w.step((np.array([-0.9]), 0))
    assert env.actions == pytest.approx([0.5])  # β = 1: the expert acts
    assert info[SKIP_INFO_KEY].labels.tolist() == [[0.5]]
    w, env = make(mode="mix", beta=lambda t: 0.0)
    _, _, _, _, info = w.step((np.array([-0.9]), 0))
    assert env.actions == pytest.approx([-0.9]) and info[SKIP_INFO_KEY].labels.tolist() == [[0.5]]


def test_warmup_draws_uniform_actions_and_skips():
    env = ChainEnv(length=1000, max_steps=1000)
    w = SkipMDPWrapper(env, expert=ConstantExpert(0.5), mode="expert", max_skip=4, random_steps=50, seed=1)
    w.reset(seed=1)
    lengths = []
    while w.real_steps < 50:
        _, _, _, _, info = w.step((np.array([0.0]), 0))
        lengths.append(len(info[SKIP_INFO_KEY]))
    assert len(set(lengths)) > 1  # j drawn at random, not the agent's j = 1
    assert any(abs(a) > 0.05 and a != 0.5 for a in env.actions)


def test_bad_mode_and_missing_expert():
    with pytest.raises(ValueError, match="unknown skip mode"):
        SkipMDPWrapper(ChainEnv(), mode="bogus")
    with pytest.raises(ValueError, match="needs an expert"):
        SkipMDPWrapper(ChainEnv(), mode="expert")


def test_expert_answers_in_the_env_units_and_is_rescaled():
    import gymnasium as gym

    class WideChain(ChainEnv):
        def __init__(self):
            super().__init__()
            self.action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)

    env = WideChain()
    w = SkipMDPWrapper(env, expert=ConstantExpert(1.0), mode="expert", max_skip=2, seed=0)
    w.reset(seed=0)
    _, _, _, _, info = w.step((np.array([0.5]), 1))
    assert env.actions == pytest.approx([1.0, 1.0])  # agent 0.5 in [-1, 1] -> 1.0; expert 1.0 as is
    assert info[SKIP_INFO_KEY].act.ravel().tolist() == pytest.approx([0.5, 0.5])  # stored in [-1, 1]


def test_unit_action_env_rescales_only_when_needed():
    import gymnasium as gym

    from tte.algorithms.skip_env import unit_action_env

    env = ChainEnv()
    assert unit_action_env(env) is env  # already [-1, 1]
    wide = unit_action_env(gym.make("Pendulum-v1"))  # torque in [-2, 2]
    assert wide.action_space.low[0] == -1.0 and wide.action_space.high[0] == 1.0
    assert wide.action(np.array([1.0], np.float32))[0] == pytest.approx(2.0)  # full torque
