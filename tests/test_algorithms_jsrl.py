"""JSRL: the horizon curriculum's advancement rule, the random horizon, the jump-start env
mode, H0, and the method through the real learner."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tte.algorithms.defaults import check_overrides
from tte.algorithms.evaluation import evaluate_policy
from tte.algorithms.jsrl import (
    ExpertFirst,
    JumpStartCurriculum,
    draw_guide_steps,
    mean_episode_length,
)
from tte.algorithms.skip_env import SkipMDPWrapper
from tte.algorithms.unit_expert import UnitExpert

from conftest import ChainEnv, ConstantExpert, PointReachExpert, make_point_reach, small_config


def test_the_curriculum_steps_down_linspace_and_advances_on_a_full_window_near_the_best():
    c = JumpStartCurriculum(20.0, stages=10, window=5, tolerance=0.05)
    assert c.horizons.tolist() == [20, 18, 16, 13, 11, 9, 7, 4, 2, 0]
    for _ in range(4):  # a stage is held until it has had a full window of evaluations
        assert not c.record(100.0)
    assert c.record(100.0) and c.guide_steps == 18  # the first full mean is the best so far
    assert c.returns == [] and c.best == 100.0  # the window is of the current h only
    for _ in range(5):
        assert not c.record(90.0)  # mean 90 < 0.95 · 100
    assert not c.record(100.0)  # last 5: [90, 90, 90, 90, 100], mean 92
    assert not c.record(100.0)  # [90, 90, 90, 100, 100], mean 94
    assert c.record(100.0) and c.guide_steps == 16  # [90, 90, 100, 100, 100], mean 96 >= 95
    assert c.best == 100.0
    assert not c.record(float("nan")) and c.returns == []  # a NaN evaluation is ignored
    calls = 0
    while not c.done:
        calls += 1
        advanced = c.record(100.0)
        assert advanced == (calls % 5 == 0)
    assert calls == 7 * 5  # the 7 stages left, 5 evaluations each
    assert c.guide_steps == 0 and c.stage == 9
    assert not any(c.record(100.0) for _ in range(5))  # stays at h = 0


def test_the_rule_is_as_strict_for_negative_returns():
    c = JumpStartCurriculum(10.0, stages=2, window=1, tolerance=0.05)
    c.best = -10.0
    assert not c.record(-10.6)  # below -10 - 0.05 · 10 = -10.5
    assert c.record(-10.4) and c.done and c.guide_steps == 0


def test_the_curriculum_checkpoints_and_rejects_bad_settings():
    c = JumpStartCurriculum(7.0, stages=3, window=2)
    c.record(1.0)
    c.record(1.0)
    c.record(3.0)
    again = JumpStartCurriculum(0.0, stages=3, window=2)
    again.set_state(c.get_state())
    assert (again.stage, again.guide_steps, again.best, again.returns) == (1, 4, 1.0, [3.0])
    with pytest.raises(ValueError, match="bad curriculum"):
        JumpStartCurriculum(10.0, stages=1)
    with pytest.raises(ValueError, match="H0 must be >= 0"):
        JumpStartCurriculum(float("nan"))
    for bad, message in (({"jsrl_stages": 1}, "jsrl_stages must be >= 2"),
                         ({"jsrl_tolerance": 1.0}, r"jsrl_tolerance must be in \[0, 1\)"),
                         ({"jsrl_window": 0}, "jsrl_window must be positive"),
                         ({"jsrl_eval_interval": 0}, "jsrl_eval_interval must be positive"),
                         ({"jsrl_eval_episodes": -1}, "jsrl_eval_episodes must be positive"),
                         ({"jsrl_expert_episodes": 0}, "jsrl_expert_episodes must be positive")):
        with pytest.raises(ValueError, match=message):
            check_overrides(bad)


def test_the_random_horizon_is_drawn_uniformly_in_range():
    rng = np.random.default_rng(0)
    draws = np.array([draw_guide_steps(rng, 5) for _ in range(2000)])
    assert set(draws.tolist()) == {0, 1, 2, 3, 4}
    assert abs(draws.mean() - 2.0) < 0.15
    assert draw_guide_steps(rng, 1) == 0 and draw_guide_steps(rng, 0) == 0


def _episode(env: SkipMDPWrapper, agent_action: float = -0.5) -> list[bool]:
    env.reset()  # unseeded, as the env runner resets after its first episode
    by_expert, done = [], False
    while not done:
        _, _, term, trunc, info = env.step((np.array([agent_action], np.float32), 0))
        by_expert += info["tte_skip"].by_expert.tolist()
        done = term or trunc
    return by_expert


def test_the_expert_acts_for_the_first_h_steps_then_the_agent():
    base = ChainEnv(length=10)
    env = SkipMDPWrapper(base, expert=ConstantExpert(0.5), mode="jump_start", seed=0)
    assert env.max_skip == 1
    env.set_guide(3)
    assert _episode(env) == [True] * 3 + [False] * 7
    assert base.actions == [0.5] * 3 + [-0.5] * 7
    env.set_guide(0)
    assert not any(_episode(env))


def test_the_random_variant_redraws_h_per_episode_in_range():
    env = SkipMDPWrapper(ChainEnv(length=10), expert=ConstantExpert(0.5), mode="jump_start", seed=1)
    env.set_guide(6, random=True)
    counts = []
    for _ in range(200):
        flags = _episode(env)
        h = sum(flags)
        assert flags == [True] * h + [False] * (10 - h)  # the expert first, then the agent
        counts.append(h)
    assert set(counts) == set(range(6))


def test_h0_is_the_experts_mean_episode_length_and_the_combined_policy_hands_over():
    assert mean_episode_length(ConstantExpert(0.5), ChainEnv(length=7), 3, seed=0) == 7.0
    assert mean_episode_length(PointReachExpert(), make_point_reach(), 2, seed=0) == 20.0
    base = ChainEnv(length=6)
    agent = torch.nn.Linear(1, 1)
    torch.nn.init.zeros_(agent.weight)
    torch.nn.init.constant_(agent.bias, -0.25)
    policy = ExpertFirst(agent, UnitExpert(ConstantExpert(0.75), np.array([-1.0]), np.array([1.0])), 2)
    evaluate_policy(policy, base, episodes=2)
    assert base.actions == [0.75, 0.75, -0.25, -0.25, -0.25, -0.25] * 2  # reset each episode


def test_jsrl_runs_through_the_learner_and_its_curriculum_advances(ray_local):
    """PointReach (20 steps): H0 = 20.  The combined policy is evaluated every 100 real steps,
    10 times in 1000 steps; the first 5 (h = 20: the expert alone) make the first full window
    and advance the curriculum, the next 5 at h = 18 may advance it once more."""
    from tte.algorithms.rllib.algorithm import _skip_wrappers

    config = small_config("jsrl", seed=0, steps_per_iteration=1000, jsrl_eval_interval=100)
    algo = config.build_algo()
    r = algo.train()["tte"]
    assert r["expert_horizon"] == 20.0 and r["combined_evaluations"] == 10.0
    assert r["guide_stage"] in (1.0, 2.0) and np.isfinite(r["combined_return_mean"])
    assert r["next_guide_steps"] == (18.0 if r["guide_stage"] == 1.0 else 16.0)
    assert 0.5 < r["expert_fraction"] < 1.0  # the expert's first h steps of every episode
    (wrapper,) = _skip_wrappers(algo.env_runner)
    assert wrapper.guide_steps == r["next_guide_steps"] and not wrapper.guide_random
    state = algo.get_state()
    algo.stop()
    assert state["tte"]["guidance"]["curriculum"]["stage"] == r["guide_stage"]
    restored = config.build_algo()  # a checkpoint restores the curriculum where it was
    restored.set_state(state)
    curriculum = restored._guidance.curriculum
    assert (curriculum.stage, curriculum.best) == (r["guide_stage"], state["tte"]["guidance"]["curriculum"]["best"])
    assert restored._guidance.next_curriculum_step == 1100
    restored.stop()


def test_jsrl_judges_its_curriculum_on_the_expert_it_trains_with_and_deploys_the_clean_one():
    """A bias cell: the curriculum's combined policy (and H0) use the biased expert the skip env
    trains with; deployment (residual RL, IBRL's hybrid) uses the clean one."""
    from tte.algorithms.rllib.guidance import ExpertGuidance
    from tte.experts.degrade import BiasedExpert

    config = small_config("jsrl", seed=3, degrade=("bias", 0.5))
    guidance = ExpertGuidance(config, make_point_reach(), eval_seed=0)
    trained, env = guidance.trained
    assert isinstance(trained.expert, BiasedExpert) and not isinstance(guidance.expert.expert, BiasedExpert)
    obs, _ = env.reset(seed=0)
    clean = guidance.expert.act(obs)
    assert np.allclose(trained.act(obs), np.clip(clean + trained.expert.bias, -1.0, 1.0))
    seen = []  # what the curriculum's evaluation runs, and where
    guidance._mean_return = lambda policy, env, episodes: seen.append((policy, env, episodes)) or 1.0
    guidance._push = lambda algo: None
    guidance.horizon = 20.0
    guidance.curriculum = JumpStartCurriculum(20.0, stages=3, window=1)
    guidance.curriculum_step(None, torch.nn.Linear(2, 1), real_steps=999)  # not due yet
    assert seen == []
    guidance.curriculum_step(None, torch.nn.Linear(2, 1), real_steps=1003)
    ((policy, where, episodes),) = seen
    assert policy.expert is trained and where is env and episodes == 5
    assert (policy.guide_steps, guidance.curriculum.stage, guidance.next_curriculum_step) == (20, 1, 2000)


def test_a_mismatch_cells_jsrl_trains_with_the_mismatched_mpc_and_deploys_the_envs_own():
    from tte.algorithms import build_config
    from tte.algorithms.rllib.guidance import ExpertGuidance

    config = build_config("jsrl", "cartpole", "mpc_mismatched", seed=0, degrade=("mismatch", 0.3))
    guidance = ExpertGuidance(config, None, eval_seed=0)
    assert guidance.trained[0].expert.name == "mpc_mismatched"
    assert guidance.expert.expert.name == "mpc"


def test_jsrl_random_learns_point_reach(ray_local):
    """A random policy scores about -14: the agent alone must learn from the mixed episodes."""
    algo = small_config("jsrl_random", seed=0, steps_per_iteration=1000, eval_interval=1000).build_algo()
    for _ in range(2):
        r = algo.train()["tte"]
    algo.stop()
    assert r["expert_horizon"] == 20.0 and "guide_stage" not in r
    assert 0.3 < r["expert_fraction"] < 0.65  # E[h] / 20 = 9.5 / 20
    assert r["eval_return_mean"] > -4.0, f"JSRL (random h) did not learn: {r['eval_return_mean']:.2f}"
