"""Imitation-Bootstrapped RL (Hu et al. 2023) with the queryable expert as the proposal policy.

Acting: propose ``a_RL = π(s) + ε`` and ``a_E = expert(s)``; execute the proposal with the
larger pessimistic target-critic value ``min_k Q~_k(s, a)`` (:func:`choose_proposal`; a tie
goes to the agent).  Learning: the 1-step critic's target bootstraps on the better of the
two proposals at ``s'`` (:func:`ibrl_target`), with ``expert(s')`` recorded when the
transition was collected (the env queries the expert at ``s'`` anyway, to propose the next
action).  The actor is TD3's.  The reported evaluation is the agent alone; the hybrid
(:class:`HybridPolicy`) is an extra metric.

Pure: importing it needs neither Ray nor RLlib.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

#: A twin critic: ``(obs [B, d], act [B, k]) -> [2, B]``.
TwinQ = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def proposal_values(critic: TwinQ, obs: np.ndarray | torch.Tensor,
                    proposals: np.ndarray | torch.Tensor) -> torch.Tensor:
    """``[2, P]``: the twin critic at one state ``obs [d]`` for each of ``proposals [P, k]``."""
    params = critic.parameters() if isinstance(critic, torch.nn.Module) else iter(())
    device = next(params, torch.empty(0)).device  # the critic's (the learner's: cpu or cuda)
    proposals = torch.as_tensor(proposals, dtype=torch.float32, device=device)
    obs = torch.as_tensor(obs, dtype=torch.float32, device=device).reshape(1, -1).expand(len(proposals), -1)
    with torch.no_grad():
        return critic(obs, proposals)


def choose_proposal(q_twins: torch.Tensor) -> int:
    """Index of the proposal with the largest ``min_k Q_k`` (``q_twins [2, P]``); ties: the
    first (the agent's)."""
    return int(torch.argmax(q_twins.min(dim=0).values))


def choose(critic: TwinQ, obs: np.ndarray | torch.Tensor,
           proposals: np.ndarray | torch.Tensor) -> int:
    """IBRL's choice at one state ``obs [d]``: the index of the proposal of ``proposals
    [P, k]`` (the agent's first) with the largest ``min_k Q_k`` of ``critic``."""
    return choose_proposal(proposal_values(critic, obs, proposals))


def ibrl_target(rew: torch.Tensor, term: torch.Tensor, q_agent: torch.Tensor,
                q_expert: torch.Tensor, gamma: float) -> torch.Tensor:
    """``[B]``: ``r + γ (1 - term) max(min_k Q~_k(s', π~(s') + ε), min_k Q~_k(s', expert(s')))``;
    ``q_agent``, ``q_expert`` ``[2, B]``."""
    best = torch.maximum(q_agent.min(dim=0).values, q_expert.min(dim=0).values)
    return rew + gamma * (1.0 - term) * best


class HybridPolicy:
    """IBRL's executed policy without exploration noise: ``π(s)`` or ``expert(s)``, whichever
    ``critic`` values more; ``obs [1, d] -> action [1, k]``.  ``expert``: a
    :class:`~tte.algorithms.unit_expert.UnitExpert`."""

    def __init__(self, agent: torch.nn.Module, critic: TwinQ, expert: Any) -> None:
        self.agent, self.critic, self.expert = agent, critic, expert

    def reset_episode(self) -> None:
        self.expert.reset()

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        a_rl = self.agent(obs)[0]
        a_e = torch.as_tensor(self.expert.act(obs[0].numpy()))
        proposals = torch.stack([a_rl, a_e])
        return proposals[choose(self.critic, obs[0], proposals)][None]
