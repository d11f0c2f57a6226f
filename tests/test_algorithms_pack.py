"""A pack trial (``build_config(..., member_seeds=...)``): members as single-seed trials, the
result contract, one member's failure, checkpoints."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

from tte.algorithms import build_config
from tte.algorithms.checkpoint import CheckpointError, load_policy
from tte.algorithms.evaluation import evaluate_policy
from tte.algorithms.ibrl import proposal_values
from tte.algorithms.networks import TwinCritic
from tte.algorithms.rllib.pack import build_member_modules

from conftest import SMALL, make_point_reach, module_state, small_config

SEEDS = [0, 1, 2]


def test_one_seed_is_the_single_seed_trial(ray_local):
    c = small_config("ours", member_seeds=[4])
    assert not c.is_pack and c.seed == 4
    algo = c.build_algo()
    assert algo.pack is None
    algo.stop()


def test_members_start_from_their_single_seed_trials_weights(ray_local):
    pack = small_config("ours", member_seeds=SEEDS).build_algo()
    for k, seed in enumerate(SEEDS):
        single = small_config("ours", seed=seed).build_algo()
        expected = module_state(single)
        got = pack.pack.member_state_dict(k)
        assert got.keys() == expected.keys()
        assert all(torch.equal(got[n], expected[n]) for n in got), seed
        single.stop()
    spaces = (pack.pack.members[0].env.observation_space, pack.pack.members[0].env.action_space)
    modules, _ = build_member_modules(pack.config, spaces, [0, 0])
    assert torch.equal(modules[0].pi.net[0].weight, modules[1].pi.net[0].weight)
    pack.stop()


def test_a_pack_result_holds_every_member_as_a_single_seed_result(ray_local):
    single = small_config("ours", seed=0).build_algo()
    single_keys = set(single.train()["tte"])
    single.stop()
    algo = small_config("ours", member_seeds=SEEDS).build_algo()
    result = algo.train()
    members = result["tte_pack"]
    assert [m["seed"] for m in members] == SEEDS
    assert all(set(m) == single_keys | {"seed", "status", "error"} for m in members)
    assert all(m["status"] == "running" and m["error"] is None for m in members)
    assert {k: v for k, v in members[0].items() if k not in ("seed", "status", "error")} == result["tte"]
    learning_starts, J = algo.config.learning_starts, algo.pack.max_skip
    for k, m in enumerate(members):
        assert m["real_env_steps"] >= algo.config.steps_per_iteration
        assert [e["eval_at_steps"] for e in m["evaluations"]] == [0, 500]  # eval_interval 500
        # every update owed is paid by the end of the iteration, as in a single-seed trial:
        # one per real step from the decision that crosses learning_starts on
        n = algo.pack.learner.num_updates[k]
        assert algo.pack.members[k].update_debt == 0.0
        assert m["real_env_steps"] - learning_starts <= n < m["real_env_steps"] - learning_starts + J
        assert math.isfinite(m["skip_loss"]) and math.isfinite(m["actor_loss"])
    assert len({m["eval_return_mean"] for m in members}) == 3  # three different learners
    algo.stop()


class FailsForSeed(gym.Wrapper):
    """PointReach whose step raises after 30 steps of an env first reset with seed 1."""

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.seed_, self.t = seed, 0
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self.t += 1
        if self.seed_ in self.failing and self.t > 30:
            raise RuntimeError("the simulator crashed")
        return self.env.step(action)


def failing_for(seeds):
    def make(env_kwargs=None):
        env = FailsForSeed(make_point_reach())
        env.failing = seeds
        return env
    return make


def test_a_failing_member_ends_alone_and_every_member_failing_raises(ray_local):
    algo = build_config("td3", failing_for({1}), member_seeds=SEEDS, beta_horizon=4000, **SMALL).build_algo()
    members = algo.train()["tte_pack"]
    assert [m["status"] for m in members] == ["running", "failed", "running"]
    assert members[1]["error"].startswith("member seed 1 (env make, expert none): RuntimeError: the simulator crashed")
    assert members[1]["real_env_steps"] <= 31 and members[0]["real_env_steps"] >= 500
    steps_failed = members[1]["real_env_steps"]
    members = algo.train()["tte_pack"]
    assert members[1]["real_env_steps"] == steps_failed and members[1]["status"] == "failed"
    algo.stop()
    every = build_config("td3", failing_for(set(SEEDS)), member_seeds=SEEDS, beta_horizon=4000,
                         **SMALL).build_algo()
    with pytest.raises(Exception, match="every member of the pack failed: member seed 0"):
        every.train()
    every.stop()


def test_a_restored_pack_holds_every_member(ray_local, tmp_path):
    algo = small_config("ours", member_seeds=SEEDS).build_algo()
    algo.train()
    path = algo.save_to_path(tmp_path / "ckpt")
    other = small_config("ours", member_seeds=SEEDS).build_algo()
    other.restore_from_path(path)
    a, b = algo.pack, other.pack
    assert a.learner.num_updates == b.learner.num_updates
    for k in range(len(SEEDS)):
        sa, sb = a.member_state_dict(k), b.member_state_dict(k)
        assert all(torch.equal(sa[n], sb[n]) for n in sa)
        assert torch.equal(a.pop.generators[k].get_state(), b.pop.generators[k].get_state())
        assert a.members[k].real_steps == b.members[k].real_steps
        assert len(a.members[k].buffer) == len(b.members[k].buffer) > 0
        assert a.members[k].buffer.rng.bit_generator.state == b.members[k].buffer.rng.bit_generator.state
        opt_a, opt_b = (x.learner.optimizers["actor"].state_dict()["state"] for x in (a, b))
        assert all(torch.equal(opt_a[i]["exp_avg"], opt_b[i]["exp_avg"]) for i in opt_a)
        policy = load_policy(path, member=k)
        assert torch.equal(policy.pi.net[0].weight, a.pop.member_actor(k).net[0].weight)
        obs = np.zeros((3, a.obs_dim), np.float32)
        assert policy.predict(obs)[0].shape == (3, 1)
    with pytest.raises(CheckpointError, match="a pack of 3 members: pass member"):
        load_policy(path)
    with pytest.raises(CheckpointError, match="no pack member 3"):
        load_policy(path, member=3)
    # both go on with the same next update
    batch = {k: torch.from_numpy(np.stack([m.buffer.sample(64)[k] for m in a.members]))
             for k in a.members[0].buffer.sample(64)}
    a.learner.update(batch)
    b.learner.update(batch)
    assert all(torch.equal(a.member_state_dict(1)[n], b.member_state_dict(1)[n]) for n in a.member_state_dict(1))
    algo.stop()
    other.stop()


def test_each_member_takes_exactly_the_updates_it_owes(ray_local):
    algo = small_config("ours", member_seeds=SEEDS).build_algo()
    algo.train()
    pack = algo.pack
    before = list(pack.learner.num_updates)
    frozen = pack.member_state_dict(2)
    for m, owed in zip(pack.members, (3.5, 1.0, 0.25), strict=True):
        m.update_debt = owed
    pack._flush()  # rounds a member owes nothing in leave it as it was
    assert [n - b for n, b in zip(pack.learner.num_updates, before, strict=True)] == [3, 1, 0]
    assert [m.update_debt for m in pack.members] == [0.5, 0.0, 0.25]
    got = pack.member_state_dict(2)
    assert all(torch.equal(got[n], frozen[n]) for n in got)
    algo.stop()


def test_a_residual_pack_evaluates_each_member_with_its_expert_as_its_single_seed_trial(ray_local):
    algo = small_config("residual", member_seeds=SEEDS).build_algo()
    members = algo.train()["tte_pack"]
    assert all(m.buffer.with_expert_actions and len(m.buffer) > 0 for m in algo.pack.members)
    for k, seed in enumerate(SEEDS):
        single = small_config("residual", seed=seed).build_algo()
        first = single.train()["tte"]["evaluations"][0]
        single.stop()
        # at step 0 the zero-initialised agent adds nothing: the expert's return, not the
        # return of the agent acting alone
        assert members[k]["evaluations"][0] == first, seed
        assert members[k]["evaluations"][0]["eval_at_steps"] == 0
    first = algo.pack.members[0]  # after learning too, the evaluation deploys agent + expert
    actor, n = algo.pack.pop.member_actor(0), algo.config.eval_episodes
    with_expert = evaluate_policy(first.guidance.deployed_policy(actor), first.eval_env, n, 10_000, False)
    by_itself = evaluate_policy(actor, first.eval_env, n, 10_000, False)
    last = members[0]["evaluations"][-1]["eval_return_mean"]
    assert last == pytest.approx(float(np.mean(with_expert)))
    assert last != pytest.approx(float(np.mean(by_itself)), abs=1e-3)
    algo.stop()


def test_an_ibrl_pack_chooses_and_evaluates_each_member_with_its_own_target_critic(ray_local):
    algo = small_config("ibrl", member_seeds=SEEDS).build_algo()
    pack = algo.pack
    rng = np.random.default_rng(0)
    singles = []
    for k, seed in enumerate(SEEDS):
        single = small_config("ibrl", seed=seed).build_algo()
        module = single.learner_group._learner.module["default_policy"].unwrapped()
        for _ in range(20):  # member k's chooser is its single-seed trial's, value for value
            obs = rng.uniform(-1, 1, pack.obs_dim).astype(np.float32)
            proposals = rng.uniform(-1, 1, (2, pack.pop.act_dim)).astype(np.float32)
            assert torch.equal(proposal_values(pack.pop.member_target_q(k), obs, proposals),
                               proposal_values(module.target_q, obs, proposals))
            assert pack.members[k].env.proposal_scorer(obs, proposals) == \
                module.choose_proposal(obs, proposals)
        singles.append(single)
    members = algo.train()["tte_pack"]
    for k, single in enumerate(singles):
        first = single.train()["tte"]
        # before learning the two trials' hybrids are the same: the same critic, the same expert
        assert members[k]["evaluations"][0] == first["evaluations"][0], k
        assert "eval_hybrid_return_mean" in members[k]["evaluations"][-1]
        assert set(members[k]) == set(first) | {"seed", "status", "error"}
        single.stop()
    assert all(m.buffer.with_expert_actions for m in pack.members)
    assert pack.learner.s.expert_target

    def follows_its_target_critic(p) -> None:  # the scorer reads the live target, not a copy
        for k in range(len(SEEDS)):
            state = p.member_state_dict(k)
            critic = TwinCritic(p.obs_dim, p.pop.act_dim, (64, 64))
            critic.load_state_dict({n[len("target_q."):]: v for n, v in state.items()
                                    if n.startswith("target_q.")})
            obs = rng.uniform(-1, 1, p.obs_dim).astype(np.float32)
            proposals = rng.uniform(-1, 1, (2, p.pop.act_dim)).astype(np.float32)
            assert torch.allclose(proposal_values(p.pop.member_target_q(k), obs, proposals),
                                  proposal_values(critic, obs, proposals), atol=1e-6)

    follows_its_target_critic(pack)  # after training
    state = algo.get_state()
    algo.stop()
    restored = small_config("ibrl", member_seeds=SEEDS).build_algo()
    restored.set_state(state)
    follows_its_target_critic(restored.pack)  # and after a restore
    restored.stop()


def test_a_jsrl_pack_runs_each_members_curriculum_as_its_single_seed_trial(ray_local):
    """PointReach (20 steps): each member measures its own H0 = 20 and evaluates its combined
    policy every 100 of its real steps, 10 times in 1000 steps, as its single-seed trial does
    (``test_jsrl_runs_through_the_learner_and_its_curriculum_advances``); the curriculum's h
    reaches the member's own env, and a checkpoint restores every member's curriculum."""
    kw = dict(steps_per_iteration=1000, jsrl_eval_interval=100, degrade=("bias", 0.5))
    config = small_config("jsrl", member_seeds=SEEDS, **kw)
    algo = config.build_algo()
    members = algo.train()["tte_pack"]
    for k, seed in enumerate(SEEDS):
        single = small_config("jsrl", seed=seed, **kw).build_algo()
        alone = single.train()["tte"]
        single.stop()
        got = members[k]
        assert set(got) == set(alone) | {"seed", "status", "error"}
        assert got["status"] == "running"
        # H0 and the first window (h = H0: the member's own biased expert alone) as alone
        assert got["expert_horizon"] == alone["expert_horizon"] == 20.0
        assert got["combined_evaluations"] == alone["combined_evaluations"] == 10.0
        assert got["guide_stage"] >= 1.0 and np.isfinite(got["combined_return_mean"])
        assert algo.pack.members[k].env.guide_steps == got["next_guide_steps"]
    biases = {float(algo.pack.members[k].guidance.trained[0].expert.bias[0]) for k in range(3)}
    assert len(biases) == 3  # each member's curriculum judges its own seed's biased expert
    state = algo.get_state()
    algo.stop()
    restored = config.build_algo()
    restored.set_state(state)
    for k, m in enumerate(restored.pack.members):
        assert m.guidance.curriculum.stage == members[k]["guide_stage"]
        assert m.guidance.next_curriculum_step == 1100
    again = restored.train()["tte_pack"]  # the restored curriculum guides the envs again
    for k, m in enumerate(restored.pack.members):
        assert again[k]["combined_evaluations"] == 20.0
        assert m.env.guide_steps == m.guidance.curriculum.guide_steps == again[k]["next_guide_steps"]
    restored.stop()


@pytest.mark.parametrize("share", ["auto", "never"])
def test_pack_members_share_a_shareable_expert_and_ask_it_one_batch_per_inner_step(ray_local, share):
    from tte.experts import ExpertFactory

    c = small_config("ours", member_seeds=SEEDS, share_expert=share, steps_per_iteration=300)
    c.env_config["skip_env"] = replace(c.skip_env_settings, expert=ExpertFactory("point_reach"))
    algo = c.build_algo()
    pack = algo.pack
    experts = {id(m.env.expert) for m in pack.members}
    algo.train()
    lock = pack.lockstep
    assert lock.expert_rows > 100
    if share == "auto":  # PointReach's expert is shareable: one object, batched asks
        assert len(experts) == 1
        assert lock.expert_calls < 0.8 * lock.expert_rows  # (members ask at different rounds)
    else:
        assert len(experts) == len(SEEDS)
        assert lock.expert_calls == lock.expert_rows
    algo.stop()
