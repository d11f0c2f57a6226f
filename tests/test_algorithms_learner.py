"""The RLlib learner: checkpoint/restore, determinism, and that it actually learns."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tte.algorithms import build_config
from tte.algorithms.rllib.algorithm import _skip_wrappers

from conftest import (
    ConstantExpert,
    OneStateBandit,
    PointReachExpert,
    make_bandit,
    module_state,
    small_config,
)


def test_unknown_method_and_missing_expert_are_clear_errors():
    with pytest.raises(ValueError, match="unknown method 'sac'"):
        build_config("sac", "cartpole")
    with pytest.raises(ValueError, match="needs an expert"):
        build_config("ours", "cartpole")
    with pytest.raises(ValueError, match="unknown expert"):
        build_config("ours", "cartpole", "no-such-expert")


def test_method_defaults_and_overrides():
    assert build_config("ours", "cartpole", "mpc").skip_target == "eq4"
    assert build_config("temporl", "cartpole").skip_target == "critic"  # TempoRL's bootstrap
    assert build_config("ours", "cartpole", "mpc", skip_target="critic",
                        actor_critic="separate").skip_target == "critic"
    assert build_config("ours", "cartpole", "mpc").actor_critic == "skip"  # the paper's layout
    assert build_config("temporl", "cartpole").actor_critic == "separate"  # TempoRL's
    assert build_config("td3", "cartpole", actor_critic="skip").actor_critic == "separate"  # J = 1
    with pytest.raises(ValueError, match="needs actor_critic 'separate'"):
        build_config("ours", "cartpole", "mpc", skip_target="critic")
    ours = build_config("ours", "lunarlander-wind", "ppo")
    assert ours.skip_env_settings.max_skip == 10 and ours.skip_env_settings.mode == "expert"
    assert build_config("td3", "cartpole").skip_env_settings.max_skip == 1
    assert build_config("ours_o", "cartpole", "mpc").skip_env_settings.beta()(10**6) == 1.0
    c = build_config("ours", "cartpole", "mpc")
    assert (c.gamma, c.tau, c.train_batch_size_per_learner, c.policy_delay) == (0.99, 0.005, 256, 2)
    assert (c.target_noise, c.noise_clip, c.learning_starts, c.buffer_capacity) == (0.2, 0.5, 1000, 10**6)
    assert c.skip_env_settings.max_skip == 4 and c.actor_lr == c.critic_lr == 3e-4


def test_checkpoint_restore_gives_the_identical_next_update(ray_local, tmp_path):
    config = small_config("ours")
    a = config.build_algo()
    a.train()
    path = a.save_to_path(tmp_path / "ckpt")
    rng_at_save = torch.get_rng_state()

    b = config.build_algo()
    b.restore_from_path(path)
    assert torch.equal(torch.get_rng_state(), rng_at_save)
    assert b.real_steps == a.real_steps and len(b.buffer) == len(a.buffer)
    assert b.buffer.skip.size == a.buffer.skip.size > 0
    before = dict(b.learner_group._learner._num_updates)
    b._learn(3)
    assert b.learner_group._learner._num_updates["default_policy"] == before["default_policy"] + 3
    after_b = module_state(b)

    torch.set_rng_state(rng_at_save)
    a._learn(3)
    after_a = module_state(a)
    assert after_a.keys() == after_b.keys()
    for k in after_a:
        assert torch.equal(after_a[k], after_b[k]), k
    a.stop()
    b.stop()


def test_same_seed_gives_identical_first_metrics(ray_local):
    results = []
    for _ in range(2):
        algo = small_config("ours", seed=3).build_algo()
        results.append(algo.train()["tte"])
        algo.stop()
    assert results[0]["real_env_steps"] == results[1]["real_env_steps"] >= 500
    for key in ("critic_loss", "skip_loss", "eval_return_mean", "train_return_mean", "expert_fraction"):
        a, b = results[0][key], results[1][key]
        assert (math.isnan(a) and math.isnan(b)) or a == b, key


def test_metrics_are_reported_against_real_steps(ray_local):
    algo = small_config("ours").build_algo()
    r = algo.train()["tte"]
    at = [e["eval_at_steps"] for e in r["evaluations"]]  # on the grid 0, K, 2K (+ skip overshoot)
    assert r["real_env_steps"] >= 500 and len(at) == 2 and at[0] == 0 and 500 <= at[1] < 503
    assert r["eval_at_steps"] == at[1]
    assert 0.0 <= r["expert_fraction"] <= 1.0 and r["mean_skip_length"] >= 1.0
    assert r["episodes"] >= 500 // 20 - 1 and not math.isnan(r["skip_loss"])
    assert math.isnan(r["critic_loss"])  # the paper's layout learns no 1-step critic
    # β: paper schedule, 1 for t < T/20 = 200, then the floor
    assert r["beta"] == pytest.approx(0.05)
    # every real step the env took reached the buffer exactly once
    (wrapper,) = _skip_wrappers(algo.env_runner)
    algo.train()
    assert wrapper.real_steps == algo.real_steps == len(algo.buffer)
    algo.stop()


@pytest.mark.slow
@pytest.mark.parametrize("fast", [False, True], ids=["fp32", "bf16_compile"])
def test_td3_learns_point_reach(ray_local, fast):
    """Fails if the TD3 update is wrong: a random policy scores about -14, a good one about -2.

    ``bf16_compile``: the same with bf16 autocast and compiled losses (the fast mode of
    ``make bench-learner``) must learn as well.
    """
    algo = small_config("td3", seed=1, steps_per_iteration=1000, eval_interval=1000,
                        bf16_autocast=fast, compile_losses=fast).build_algo()
    for _ in range(3):
        r = algo.train()["tte"]
    final = r["eval_return_mean"]
    algo._evaluate()
    final = max(final, algo._last_eval["eval_return_mean"])
    algo.stop()
    assert final > -4.0, f"TD3 did not learn PointReach: eval return {final:.2f}"


def test_the_actor_finds_the_best_action_through_the_skip_critic_alone(ray_local):
    """``actor_critic="skip"``: no 1-step critic exists, yet the actor converges to the
    bandit's best action, learned from ``Q̄(s, π(s), 1)``."""
    config = build_config("ours_o", make_bandit, ConstantExpert(-0.9), seed=0, max_skip=3,
                          hidden=(32, 32), batch_size=64, learning_starts=200,
                          eval_interval=1000, eval_episodes=1, steps_per_iteration=1000)
    algo = config.build_algo()
    m = algo.learner_group._learner.module["default_policy"].unwrapped()
    assert m.q is None and m.actor_critic == "skip"
    for _ in range(2):
        algo.train()
    with torch.no_grad():
        a = float(m.pi(torch.tensor([[0.5]]))[0, 0])
    algo.stop()
    assert abs(a - OneStateBandit.best) < 0.05, f"actor at {a:.3f}, best {OneStateBandit.best}"


def test_dagger_imitates_the_expert(ray_local):
    algo = small_config("dagger", seed=2, steps_per_iteration=1000, eval_interval=1000).build_algo()
    for _ in range(2):
        algo.train()
    algo._evaluate()
    pi = algo.actor()
    obs = torch.tensor([[0.0, 0.1], [0.5, -0.5], [-0.2, 0.0]])
    expert = np.stack([PointReachExpert().act(o.numpy()) for o in obs])
    err = float(np.abs(pi(obs).detach().numpy() - expert).mean())
    algo.stop()
    assert err < 0.2, f"DAgger actor far from the expert: mean |Δa| = {err:.3f}"
