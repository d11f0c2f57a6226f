"""IBRL: the executed proposal is the larger pessimistic-Q one, the critic's target takes the
max over the agent's and the expert's next action, expert(s') is recorded at one query per
step, and the method runs through the real learner."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.ibrl import choose_proposal, ibrl_target, proposal_values
from tte.algorithms.losses import ibrl_critic_loss
from tte.algorithms.skip_env import SkipMDPWrapper

from conftest import ConstantExpert, PointReachEnv, small_config


def twin(obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """A hand-built twin critic: ``Q1 = 2a``, ``Q2 = 1 - a`` (``[2, B]``)."""
    a = act[:, 0]
    return torch.stack([2.0 * a, 1.0 - a])


def test_the_proposal_with_the_larger_min_of_the_twins_is_chosen():
    q = proposal_values(twin, np.zeros(2), np.array([[0.9], [0.2]], np.float32))
    assert q.flatten().tolist() == pytest.approx([1.8, 0.4, 0.1, 0.8])
    assert choose_proposal(q) == 1  # min 0.1 against 0.4, though Q1 alone prefers 0.9
    q = proposal_values(twin, np.zeros(2), np.array([[0.2], [0.9]], np.float32))
    assert choose_proposal(q) == 0
    assert choose_proposal(torch.tensor([[1.0, 1.0], [2.0, 2.0]])) == 0  # a tie: the agent's


def test_the_target_takes_the_max_over_agent_and_expert():
    q_agent = torch.tensor([[2.0, 5.0], [3.0, 6.0]])  # min [2, 5]
    q_expert = torch.tensor([[4.0, 1.0], [5.0, 0.0]])  # min [4, 0]
    y = ibrl_target(torch.tensor([1.0, 1.0]), torch.tensor([0.0, 0.0]), q_agent, q_expert, 0.9)
    assert y.tolist() == pytest.approx([1.0 + 0.9 * 4.0, 1.0 + 0.9 * 5.0])
    y = ibrl_target(torch.tensor([1.0]), torch.tensor([1.0]), q_agent[:, :1], q_expert[:, :1], 0.9)
    assert y.tolist() == [1.0]  # no bootstrap after a termination


def test_the_critic_loss_regresses_on_that_target():
    """Target actor at 0.9 (noise off), expert(s') at 0.2: the target bootstraps on the
    expert (min 0.4 > 0.1); with Q(s, a) = 0 the loss is 2 · mean(y²)."""
    m = SimpleNamespace(target_pi=lambda s: torch.full((len(s), 1), 0.9), target_q=twin,
                        q=lambda s, a: torch.zeros(2, len(s)))
    batch = {"obs": torch.zeros(3, 2), "actions": torch.zeros(3, 1), "new_obs": torch.zeros(3, 2),
             "rewards": torch.tensor([1.0, 0.0, 1.0]), "terminateds": torch.tensor([0.0, 0.0, 1.0]),
             "next_expert_act": torch.full((3, 1), 0.2)}
    y = torch.tensor([1.0 + 0.5 * 0.4, 0.5 * 0.4, 1.0])
    loss = ibrl_critic_loss(m, batch, gamma=0.5, target_noise=0.0, noise_clip=0.5)
    assert float(loss) == pytest.approx(2 * float((y ** 2).mean()))


class TimedEnv(PointReachEnv):
    """PointReach with a 5-step limit of its own (truncation, no termination)."""

    def step(self, action):
        self.t = getattr(self, "t", 0) + 1
        obs, r, term, _, info = super().step(action)
        return obs, r, term, self.t % 5 == 0, info


def test_the_env_executes_the_chosen_proposal_and_records_expert_next_with_one_query_a_step():
    expert = ConstantExpert(0.5)
    env = SkipMDPWrapper(TimedEnv(), expert=expert, mode="propose", seed=0)
    env.proposal_scorer = lambda obs, proposals: int(obs[0] > 0)  # the expert right of 0
    obs, _ = env.reset(seed=3)
    buffer = SkipReplayBuffer(100, 2, 1, 1, 0.99, with_expert_actions=True)
    done, steps = False, 0
    while not done:
        x = float(obs[0])
        obs, _, term, trunc, info = env.step((np.array([-0.25], np.float32), 0))
        skip = info["tte_skip"]
        assert skip.act.tolist() == [[0.5 if x > 0 else -0.25]]
        assert skip.by_expert.tolist() == [x > 0]
        assert skip.expert_act.tolist() == [[0.5]] and skip.next_expert_act.tolist() == [[0.5]]
        buffer.add_skip(skip)
        done, steps = term or trunc, steps + 1
    assert steps == 5 and expert.calls == steps + 1  # s_0, then each s' (the last: truncated)
    assert buffer.sample(4)["next_expert_act"].tolist() == [[0.5]] * 4
    with pytest.raises(RuntimeError, match="needs a proposal_scorer"):
        env.proposal_scorer = None
        env.reset()
        env.step((np.array([0.0], np.float32), 0))


def test_ibrl_needs_the_runner_beside_the_learner():
    with pytest.raises(ValueError, match="needs the learner's target critic"):
        small_config("ibrl").env_runners(num_env_runners=1).validate()


def test_ibrl_learns_point_reach_and_reports_the_hybrid(ray_local):
    """A random policy scores about -14 and the expert about -2: the agent alone must learn."""
    algo = small_config("ibrl", seed=1, steps_per_iteration=1000, eval_interval=1000).build_algo()
    assert algo.buffer.with_expert_actions
    for _ in range(2):
        r = algo.train()["tte"]
    algo.stop()
    assert r["eval_return_mean"] > -4.0, f"IBRL did not learn: {r['eval_return_mean']:.2f}"
    assert np.isfinite(r["eval_hybrid_return_mean"]) and 0.0 < r["expert_fraction"] < 1.0
    assert all(np.isfinite(e["eval_hybrid_return_mean"]) for e in r["evaluations"])


class HandCritic(torch.nn.Module):
    """A twin critic from a function ``(obs, act) -> [2, B]`` (a module, as the RL module holds)."""

    def __init__(self, fn) -> None:
        super().__init__()
        self.fn = fn

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.fn(obs, act)


def test_the_module_scores_proposals_with_the_target_critic_not_the_online_one():
    import gymnasium as gym

    from tte.algorithms.rllib.rl_module import TTETorchRLModule

    m = TTETorchRLModule(observation_space=gym.spaces.Box(-1, 1, (2,)),
                         action_space=gym.spaces.Tuple((gym.spaces.Box(-1, 1, (1,)), gym.spaces.Discrete(1))),
                         model_config={"hidden": (8, 8)})
    m.make_target_networks()
    m.target_q = HandCritic(twin)  # min of the twins: 0.1 for 0.9, 0.4 for 0.2
    m.q = HandCritic(lambda obs, act: torch.stack([act[:, 0], act[:, 0]]))  # would pick 0.9
    proposals = np.array([[0.9], [0.2]], np.float32)
    assert m.choose_proposal(np.zeros(2, np.float32), proposals) == 1
    m.target_q = HandCritic(lambda obs, act: torch.stack([act[:, 0], act[:, 0]]))
    assert m.choose_proposal(np.zeros(2, np.float32), proposals) == 0
