"""Residual RL (Silver et al. 2018): the agent learns a correction to the expert.

Executed action ``clip(expert(s) + scale · π(s), -1, 1)`` (:func:`residual_action`,
``scale`` = ``residual_scale``, 0.3); the actor's output layer starts at zero
(:func:`zero_output_layer`), so the untrained agent executes exactly the expert's actions.
The critic is on the executed action: ``Q(s, a_exec)``, its target at
``clip(expert(s') + scale · (π~(s') + ε))`` and the actor's objective
``Q(s, clip(expert(s) + scale · π(s)))``, with ``expert(s)`` and ``expert(s')`` recorded at
collection.  It needs the expert at deployment: its evaluation runs :class:`ResidualPolicy`.

Pure: importing it needs neither Ray nor RLlib.
"""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
import torch

Array = TypeVar("Array", np.ndarray, torch.Tensor)


def residual_action(expert_act: Array, agent_act: Array, scale: float) -> Array:
    """``clip(expert_act + scale · agent_act, -1, 1)`` (``[..., k]``, numpy or torch; torch
    keeps the gradient inside the box)."""
    if isinstance(expert_act, torch.Tensor):
        return (expert_act + scale * agent_act).clamp(-1.0, 1.0)
    return np.clip(expert_act + scale * agent_act, -1.0, 1.0).astype(np.float32)


def zero_output_layer(actor: torch.nn.Module) -> None:
    """Zero the weight and bias of the actor's last linear layer: ``π(s) = tanh(0) = 0``."""
    last = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()


class ResidualPolicy:
    """The deployed residual policy ``clip(expert(s) + scale · π(s), -1, 1)``; ``obs [1, d] ->
    action [1, k]``.  ``expert``: a :class:`~tte.algorithms.unit_expert.UnitExpert`."""

    def __init__(self, agent: torch.nn.Module, expert: Any, scale: float) -> None:
        self.agent, self.expert, self.scale = agent, expert, float(scale)

    def reset_episode(self) -> None:
        self.expert.reset()

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        a_e = torch.as_tensor(self.expert.act(obs[0].numpy()))[None]
        return residual_action(a_e, self.agent(obs), self.scale)
