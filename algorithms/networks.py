"""The paper's networks (appendix B): 400-300 ReLU MLPs; the twin critic fused into one.

Shapes: ``obs [B, obs_dim]``, ``act [B, act_dim]``; critics return ``[B]`` (twin: ``[2, B]``),
the skip critic ``[B, J]`` (column ``j - 1`` is ``Q̄(s, a, j)``).

Under bf16 autocast (``bf16_autocast=True``) the hidden layers run in bf16 but every output
layer runs in fp32: a bf16 Q-value of 100 is only resolved to ±0.25, as coarse as a
CartPole reward, while the output layers cost < 1 % of the FLOPs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from tte.algorithms.defaults import TABLE2


class FP32Linear(nn.Linear):
    """``nn.Linear`` that stays fp32 under autocast on the input's device (same parameters and
    state-dict keys; the nets here are fp32, so the input is cast to fp32)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        with torch.autocast(x.device.type, enabled=False):
            return super().forward(x.float())


def _fp32_affine(b: torch.Tensor, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """``b + x @ w`` in fp32 whatever the autocast state on ``x``'s device (``baddbmm`` or
    ``addmm`` by rank)."""
    with torch.autocast(x.device.type, enabled=False):
        x = x.float()
        return torch.baddbmm(b, x, w) if x.dim() == 3 else torch.addmm(b, x, w)


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int], out_act: nn.Module | None = None) -> nn.Sequential:
    """``Linear -> ReLU`` for each hidden width, then a linear output (optionally ``out_act``)."""
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(FP32Linear(d, out_dim))
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic low-level policy ``π(s) ∈ [-1, 1]^act_dim``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = TABLE2.hidden) -> None:
        super().__init__()
        self.net = mlp(obs_dim, act_dim, hidden, nn.Tanh())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)

    def pre_tanh(self, obs: torch.Tensor) -> torch.Tensor:
        """``[B, act_dim]``: the output before the squashing, ``π(s) = tanh(u)``."""
        return self.net[:-1](obs)


class TwinCritic(nn.Module):
    """Two independent ``Q(s, a)`` MLPs evaluated together with batched matmuls.

    Each member is initialised as ``nn.Linear`` would be (uniform ±1/√fan_in), independently.
    ``out_dim`` outputs per member (1 for ``Q(s, a)``; see :class:`TwinSkipCritic`).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = TABLE2.hidden, n: int = 2,
                 out_dim: int = 1) -> None:
        super().__init__()
        dims = [obs_dim + act_dim, *hidden, out_dim]
        self.n = n
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for d_in, d_out in zip(dims[:-1], dims[1:], strict=True):
            bound = 1.0 / math.sqrt(d_in)
            self.weights.append(nn.Parameter(torch.empty(n, d_in, d_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n, 1, d_out).uniform_(-bound, bound)))

    def members(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[n, B, out_dim]``: every member's outputs."""
        x = torch.cat([obs, act], dim=-1).expand(self.n, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if i < last:
                x = torch.relu(torch.baddbmm(b, x, w))
            else:
                x = _fp32_affine(b, x, w)
        return x

    def first(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[B, out_dim]``: the first member alone (the actor's objective)."""
        x = torch.cat([obs, act], dim=-1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if i < last:
                x = torch.relu(torch.addmm(b[0], x, w[0]))
            else:
                x = _fp32_affine(b[0], x, w[0])
        return x

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[n, B]``: every member's ``Q(s, a)``."""
        return self.members(obs, act).squeeze(-1)

    def q1(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[B]``: the first member's ``Q(s, a)``."""
        return self.first(obs, act).squeeze(-1)


class TwinSkipCritic(TwinCritic):
    """Two independent skip critics ``Q̄_k(s, a, ·)``, ``[2, B, J]`` (column ``j - 1`` is
    ``Q̄_k(s, a, j)``): TD3's clipped double-Q for eq. (4) when the actor learns from ``Q̄``
    (``actor_critic="skip"``)."""

    def __init__(self, obs_dim: int, act_dim: int, max_skip: int,
                 hidden: Sequence[int] = TABLE2.hidden) -> None:
        super().__init__(obs_dim, act_dim, hidden, n=2, out_dim=max_skip)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[2, B, J]``."""
        return self.members(obs, act)

    def q1(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[B, J]``: the first member."""
        return self.first(obs, act)

    def pessimistic(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``[B, J]``: ``min_k Q̄_k(s, a, j)`` (what the skip policy and the target use)."""
        return self.members(obs, act).min(dim=0).values


class SkipCritic(nn.Module):
    """``Q̄(s, a, ·)``: one output per skip length, ``[B, J]``."""

    def __init__(self, obs_dim: int, act_dim: int, max_skip: int, hidden: Sequence[int] = TABLE2.hidden) -> None:
        super().__init__()
        self.net = mlp(obs_dim + act_dim, max_skip, hidden)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=-1))
