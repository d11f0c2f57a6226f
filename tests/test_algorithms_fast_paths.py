"""The speed-ups of the learner keep its maths: the lean env runner, bf16 autocast with fp32
output layers, and ``torch.compile`` of the losses."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch
from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

from tte.algorithms.losses import compile_loss, critic_loss
from tte.algorithms.networks import Actor, SkipCritic, TwinCritic
from tte.algorithms.rllib.env_runner import TTEEnvRunner
from tte.algorithms.rllib.rl_module import TTETorchRLModule
from tte.algorithms.skip_env import SKIP_INFO_KEY

from conftest import module_state, small_config


def test_output_layers_stay_fp32_under_bf16_autocast():
    """A Q-value of 100.1 survives bf16 autocast (bf16 alone would give 100.0: spacing 0.5)."""
    twin, skip, actor = TwinCritic(3, 1, (16, 16)), SkipCritic(3, 1, 4, (16, 16)), Actor(3, 1, (16, 16))
    with torch.no_grad():
        twin.weights[-1].zero_()
        twin.biases[-1].fill_(100.1)
        skip.net[-1].weight.zero_()
        skip.net[-1].bias.fill_(100.1)
    obs, act = torch.randn(5, 3), torch.rand(5, 1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert torch.bfloat16 == torch.relu(skip.net[0](torch.cat([obs, act], -1))).dtype  # hidden: bf16
        for q in (twin(obs, act), twin.q1(obs, act), skip(obs, act)):
            assert q.dtype == torch.float32
            assert torch.allclose(q, torch.full_like(q, 100.1), atol=1e-5)
        assert actor(obs).dtype == torch.float32


def _module(seed: int = 0) -> TTETorchRLModule:
    torch.manual_seed(seed)
    m = TTETorchRLModule(observation_space=gym.spaces.Box(-1, 1, (4,)),
                         action_space=gym.spaces.Tuple((gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(1))),
                         model_config={"hidden": (32, 32)})
    m.make_target_networks()
    return m


@pytest.mark.slow
def test_compiled_forward_keeps_fp32_output_layers_under_autocast():
    """A Q-value of 100.1 through a bf16 hidden layer and the fp32 head, compiled."""
    twin = TwinCritic(3, 1, (16, 16))
    with torch.no_grad():
        twin.weights[-1].zero_()
        twin.biases[-1].fill_(100.1)
    obs, act = torch.randn(5, 3), torch.rand(5, 1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        q = compile_loss(lambda o, a: twin(o, a))(obs, act)
    assert q.dtype == torch.float32 and torch.allclose(q, torch.full_like(q, 100.1), atol=1e-5)


@pytest.mark.slow
def test_compiled_critic_loss_equals_eager():
    """``torch.compile`` of a loss: same value and gradients (no target noise, so no RNG)."""
    g = torch.Generator().manual_seed(1)
    batch = {"obs": torch.randn(64, 4, generator=g), "actions": torch.rand(64, 2, generator=g) * 2 - 1,
             "rewards": torch.randn(64, generator=g), "new_obs": torch.randn(64, 4, generator=g),
             "terminateds": (torch.rand(64, generator=g) < 0.2).float()}
    eager, compiled = _module(), _module()
    fn = compile_loss(critic_loss)
    l_eager = critic_loss(eager, batch, 0.99, 0.0, 0.5)
    l_comp = fn(compiled, batch, 0.99, 0.0, 0.5)
    assert torch.allclose(l_eager, l_comp, rtol=1e-5, atol=1e-6)
    l_eager.backward()
    l_comp.backward()
    for p, q in zip(eager.q.parameters(), compiled.q.parameters(), strict=True):
        assert torch.allclose(p.grad, q.grad, rtol=1e-4, atol=1e-6)


def test_lean_runner_stops_at_max_steps_and_acts_with_the_learner_module(ray_local):
    algo = small_config("ours").build_algo()
    runner = algo.env_runner
    assert isinstance(runner, TTEEnvRunner) and algo._acts_with_learner_module
    assert runner.module is algo.learner_group._learner.module["default_policy"]
    infos = runner.sample(num_decisions=50, max_steps=5)
    steps = [len(i[SKIP_INFO_KEY]) for i in infos]
    assert sum(steps[:-1]) < 5 <= sum(steps) < 5 + 3  # stops once 5 real steps are done (J = 3)
    algo.stop()


@pytest.mark.parametrize("remote", [False, True], ids=["local", "remote"])
def test_lean_runner_reports_rllibs_env_runner_stats(ray_local, remote):
    """``env_runners/*`` carries RLlib's usual keys: real steps and the training episodes."""
    config = small_config("ours", steps_per_iteration=300)
    algo = (config.env_runners(num_env_runners=1) if remote else config).build_algo()
    result = algo.train()
    stats, tte = result["env_runners"], result["tte"]
    assert stats["num_env_steps_sampled"] == tte["real_env_steps"] == algo.real_steps
    assert stats["num_episodes"] == algo.episodes > 0
    # fewer episodes than the smoothing window so far: the same mean as tte's
    assert stats["episode_return_mean"] == pytest.approx(tte["train_return_mean"], rel=1e-5)
    assert stats["episode_return_min"] <= stats["episode_return_mean"] <= stats["episode_return_max"]
    assert 1 <= stats["episode_len_mean"] <= tte["real_env_steps"]
    algo.stop()


def test_remote_runner_gets_synced_weights_and_fills_the_buffer(ray_local):
    """With a remote ``TTEEnvRunner`` the weights travel by ``sync_weights``; nothing is lost."""
    from tte.algorithms import build_config

    from conftest import SMALL

    config = build_config("ours", "pointreach", "point_reach", max_skip=3, **(SMALL | {"steps_per_iteration": 300}))
    algo = config.env_runners(num_env_runners=1).build_algo()  # names only: the worker imports tte
    assert not algo._acts_with_learner_module
    r = algo.train()["tte"]
    assert r["real_env_steps"] >= 300 and len(algo.buffer) == algo.real_steps
    remote = algo.env_runner_group.foreach_env_runner(
        lambda er: {k: v for k, v in er.module.get_state().items() if k.startswith("pi.")},
        local_env_runner=False)[0]
    local = {k: v for k, v in module_state(algo).items() if k.startswith("pi.")}
    assert all(torch.allclose(torch.as_tensor(remote[k]), local[k]) for k in local)
    algo.stop()


def test_stock_rllib_runner_still_works(ray_local):
    algo = small_config("ours", steps_per_iteration=300).env_runners(env_runner_cls=SingleAgentEnvRunner).build_algo()
    r = algo.train()["tte"]
    assert r["real_env_steps"] >= 300 and len(algo.buffer) == algo.real_steps
    algo.stop()
