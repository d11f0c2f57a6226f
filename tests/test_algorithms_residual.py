"""Residual RL: the executed action, the zero-initialised agent starting exactly at the
expert's actions, the losses through the executed action, evaluation with the expert."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from tte.algorithms.defaults import check_overrides
from tte.algorithms.losses import residual_actor_loss, residual_critic_loss
from tte.algorithms.networks import Actor
from tte.algorithms.residual import ResidualPolicy, residual_action, zero_output_layer
from tte.algorithms.skip_env import SkipMDPWrapper
from tte.algorithms.unit_expert import UnitExpert

from conftest import ConstantExpert, PointReachEnv, PointReachExpert, small_config


def test_the_executed_action_is_the_expert_plus_the_scaled_agent_clipped():
    e = np.array([0.9, 0.2, -0.5], np.float32)
    a = np.array([1.0, -1.0, 0.5], np.float32)
    assert residual_action(e, a, 0.3).tolist() == pytest.approx([1.0, -0.1, -0.35])
    t = residual_action(torch.tensor(e), torch.tensor(a), 0.3)
    assert t.tolist() == pytest.approx([1.0, -0.1, -0.35])
    with pytest.raises(ValueError, match="residual_scale must be positive"):
        check_overrides({"residual_scale": 0})


def test_the_zero_initialised_agent_executes_exactly_the_experts_actions():
    torch.manual_seed(0)
    actor = Actor(2, 1, (16, 16))
    zero_output_layer(actor)
    obs = torch.rand(50, 2) * 2 - 1
    assert torch.equal(actor(obs), torch.zeros(50, 1))
    policy = ResidualPolicy(actor, UnitExpert(PointReachExpert(), np.array([-1.0]), np.array([1.0])), 0.3)
    with torch.no_grad():
        for o in obs:
            assert policy(o[None]).numpy().tolist() == [PointReachExpert().act(o.numpy()).tolist()]


def test_the_env_executes_the_residual_and_records_expert_here_and_next():
    env = SkipMDPWrapper(PointReachEnv(), expert=ConstantExpert(0.8), mode="add_to_expert",
                         residual_scale=0.5, seed=0)
    env.reset(seed=0)
    info = env.step((np.array([0.6], np.float32), 0))[-1]
    skip = info["tte_skip"]
    assert skip.act.tolist() == [[1.0]] and skip.by_expert.tolist() == [True]  # clip(0.8 + 0.3)
    assert skip.expert_act[:, 0].tolist() == pytest.approx([0.8])
    info = env.step((np.array([-1.0], np.float32), 0))[-1]
    assert info["tte_skip"].act[:, 0].tolist() == pytest.approx([0.3])  # 0.8 - 0.5


def test_the_losses_go_through_the_executed_action():
    """``Q1(s, a) = -(a - 0.5)²``: the actor's gradient at π = 0 with expert 0.2 pushes π
    up (towards 0.5 - 0.2 = 0.3 / scale); the critic's target is at clip(e' + s · π~)."""
    pi = torch.nn.Linear(1, 1)
    torch.nn.init.zeros_(pi.weight)
    torch.nn.init.zeros_(pi.bias)

    def q_twin(obs, act):
        q = -(act[:, 0] - 0.5) ** 2
        return torch.stack([q, q])

    m = SimpleNamespace(pi=pi, q=SimpleNamespace(q1=lambda s, a: q_twin(s, a)[0]),
                        target_pi=lambda s: torch.full((len(s), 1), 1.0), target_q=q_twin)
    batch = {"obs": torch.zeros(4, 1), "expert_act": torch.full((4, 1), 0.2)}
    loss = residual_actor_loss(m, batch, scale=0.3)
    assert float(loss.detach()) == pytest.approx(0.3 ** 2)
    loss.backward()
    assert float(pi.bias.grad) == pytest.approx(-2 * 0.3 * 0.3)  # d/db (0.2 + 0.3 b - 0.5)²
    m.q = lambda s, a: torch.zeros(2, len(s))
    batch |= {"actions": torch.zeros(1, 1), "new_obs": torch.zeros(1, 1),
              "rewards": torch.tensor([1.0]), "terminateds": torch.tensor([0.0]),
              "next_expert_act": torch.tensor([[0.1]]), "obs": torch.zeros(1, 1)}
    y = 1.0 + 0.5 * -((0.1 + 0.3 * 1.0) - 0.5) ** 2
    loss = residual_critic_loss(m, batch, 0.5, 0.0, 0.5, scale=0.3)
    assert float(loss) == pytest.approx(2 * y ** 2)


class CountingExpert(PointReachExpert):
    calls = 0

    def act(self, obs):
        CountingExpert.calls += 1
        return super().act(obs)


def test_residual_starts_at_the_expert_and_is_evaluated_with_it(ray_local):
    from tte.algorithms import build_config
    from tte.algorithms.evaluation import evaluate_policy
    from tte.envs.point_reach import make_point_reach

    from conftest import SMALL

    config = build_config("residual", make_point_reach, CountingExpert(), seed=0, max_skip=3,
                          **(SMALL | {"learning_starts": 0, "exploration_noise": 0.0}))
    assert config.evaluate_with_expert and config.residual_scale == 0.3
    algo = config.build_algo()
    infos = algo.env_runner.sample(num_decisions=30)  # before any update: π = 0
    executed = np.concatenate([i["tte_skip"].act for i in infos])
    expert = np.concatenate([i["tte_skip"].expert_act for i in infos])
    assert np.array_equal(executed, expert)
    before = CountingExpert.calls
    first = algo.train()["tte"]["evaluations"][0]  # at step 0, before any update
    alone = evaluate_policy(lambda o: torch.as_tensor(PointReachExpert().act(o[0].numpy()))[None],
                            algo._eval_env, 5, algo._eval_seed)
    algo.stop()
    assert first["eval_at_steps"] == 0 and first["eval_return_mean"] == pytest.approx(alone.mean())
    assert CountingExpert.calls - before >= 500 + 2 * 5 * 20  # training steps, two evaluations
    trained = small_config("residual", seed=0, steps_per_iteration=1000).build_algo()
    r = trained.train()["tte"]
    trained.stop()
    assert r["eval_return_mean"] > -4.0 and r["expert_fraction"] == 1.0


def test_tte_evaluate_runs_a_residual_trial_with_its_expert():
    from tte.algorithms.policy import SkipPolicy
    from tte.platform.report.evaluate import evaluate_policy as evaluate_trial
    from tte.platform.report.evaluate import with_its_expert

    actor = Actor(2, 1, (8,))
    zero_output_layer(actor)
    policy = SkipPolicy(actor)
    params = {"method": "residual", "name": "r", "overrides": {"residual_scale": 0.5},
              "params": {"expert": "point_reach"}}
    deployed = with_its_expert(policy, params, "pointreach")
    assert deployed.scale == 0.5
    assert with_its_expert(policy, {"method": "td3"}, "pointreach") is None
    with_expert = evaluate_trial(policy, "pointreach", 3, 0, deployed)
    expert = ResidualPolicy(lambda o: torch.zeros(1, 1), deployed.expert, 0.5)  # the expert alone
    assert with_expert["returns"] == evaluate_trial(policy, "pointreach", 3, 0, expert)["returns"]
    assert with_expert["returns"] != evaluate_trial(policy, "pointreach", 3, 0)["returns"]
