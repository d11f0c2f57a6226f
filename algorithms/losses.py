"""The learner's losses on one minibatch, free of RLlib (used by the RLlib learner and
by the raw-PyTorch benchmark loop alike).

``m`` holds ``pi, q, skip_q`` and their ``target_*`` copies (see ``rl_module.py``); ``batch``
maps RLlib column names to tensors: ``obs, actions, rewards, new_obs, terminateds`` ``[B, ·]``
and, for skips, ``skip_obs, skip_act, skip_len, skip_ret, skip_discount, skip_next_obs,
skip_term``; IBRL and residual RL add ``expert_act, next_expert_act`` (``expert(s)``,
``expert(s')`` in [-1, 1]).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import torch
import torch.nn.functional as F

from tte.algorithms.ibrl import ibrl_target
from tte.algorithms.residual import residual_action
from tte.algorithms.skip_math import (
    skip_target_critic,
    skip_target_eq4,
    smoothed_target_action,
    td3_target,
)


def target_action(m: Any, next_obs: torch.Tensor, target_noise: float, noise_clip: float) -> torch.Tensor:
    """``π~(s') + clip(N(0, σ²), -c, c)``, clipped to [-1, 1]."""
    a2 = m.target_pi(next_obs)
    return smoothed_target_action(a2, torch.randn_like(a2) * target_noise, noise_clip)


def critic_loss(m: Any, batch: dict, gamma: float, target_noise: float, noise_clip: float) -> torch.Tensor:
    """TD3 twin-critic loss ``Σ_i MSE(Q_i(s, a), y)`` on 1-step transitions."""
    with torch.no_grad():
        next_obs = batch["new_obs"]
        q_next = m.target_q(next_obs, target_action(m, next_obs, target_noise, noise_clip))
        y = td3_target(batch["rewards"], batch["terminateds"], q_next[0], q_next[1], gamma)
    q = m.q(batch["obs"], batch["actions"])
    return F.mse_loss(q[0], y) + F.mse_loss(q[1], y)


def skip_loss(m: Any, batch: dict, skip_target: str, target_noise: float, noise_clip: float) -> torch.Tensor:
    """Skip-critic loss: eq. (4) (``skip_target="eq4"``) or TempoRL's (``"critic"``)."""
    with torch.no_grad():
        next_obs = batch["skip_next_obs"]
        a2 = target_action(m, next_obs, target_noise, noise_clip)
        if skip_target == "eq4":
            y = skip_target_eq4(batch["skip_ret"], batch["skip_discount"], batch["skip_term"],
                                m.target_skip_q(next_obs, a2))
        else:
            q_next = m.target_q(next_obs, a2)
            y = skip_target_critic(batch["skip_ret"], batch["skip_discount"], batch["skip_term"],
                                   torch.minimum(q_next[0], q_next[1]))
    qbar = m.skip_q(batch["skip_obs"], batch["skip_act"])
    pred = qbar.gather(1, (batch["skip_len"].long() - 1).unsqueeze(1)).squeeze(1)
    return F.mse_loss(pred, y)


def twin_skip_loss(m: Any, batch: dict, target_noise: float, noise_clip: float) -> torch.Tensor:
    """Twin skip-critic loss with TD3's clipped double-Q in eq. (4) (``actor_critic="skip"``):
    ``Σ_k MSE(Q̄_k(s, a, j), y)``, ``y = R + γ^j (1 - term) max_j' min_k Q̄~_k(s', π~(s') + ε, j')``."""
    with torch.no_grad():
        next_obs = batch["skip_next_obs"]
        a2 = target_action(m, next_obs, target_noise, noise_clip)
        y = skip_target_eq4(batch["skip_ret"], batch["skip_discount"], batch["skip_term"],
                            m.target_skip_q.pessimistic(next_obs, a2))
    qbar = m.skip_q(batch["skip_obs"], batch["skip_act"])  # [2, B, J]
    col = (batch["skip_len"].long() - 1).view(1, -1, 1).expand(qbar.shape[0], -1, 1)
    pred = qbar.gather(2, col).squeeze(-1)  # [2, B]
    return F.mse_loss(pred[0], y) + F.mse_loss(pred[1], y)


def preact_penalty(pre: torch.Tensor) -> torch.Tensor:
    """``E_s[‖u(s)‖²]`` of the actor's outputs before tanh, ``u [B, act_dim]``.

    Added to an actor loss with a weight λ (the setting ``actor_preact_penalty``), it keeps ``u`` from
    drifting where ``tanh'(u) ≈ 0``: a saturated actor gets no gradient from the critic
    (``tanh'(u)`` is exactly 0 in fp32 from ``|u| ≈ 9``), but always ``2λu/B`` from this (``B`` the batch size).
    """
    return pre.pow(2).sum(-1).mean()


def skip_actor_loss(m: Any, batch: dict, preact_weight: float = 0.0) -> torch.Tensor:
    """The actor through the skip critic alone (Lemma 1: ``Q̄*(s, a, 1) = Q*(s, a)``):
    ``-E[Q̄_1(s, π(s), 1)]``, plus ``preact_weight ·`` :func:`preact_penalty` where it is > 0."""
    obs = batch["obs"]
    if preact_weight == 0.0:
        return -m.skip_q.q1(obs, m.pi(obs))[:, 0].mean()
    pre = m.pi.pre_tanh(obs)
    return -m.skip_q.q1(obs, torch.tanh(pre))[:, 0].mean() + preact_weight * preact_penalty(pre)


def actor_loss(m: Any, batch: dict, preact_weight: float = 0.0) -> torch.Tensor:
    """Deterministic policy gradient ``-E[Q1(s, π(s))]``, plus ``preact_weight ·``
    :func:`preact_penalty` where it is > 0."""
    obs = batch["obs"]
    if preact_weight == 0.0:
        return -m.q.q1(obs, m.pi(obs)).mean()
    pre = m.pi.pre_tanh(obs)
    return -m.q.q1(obs, torch.tanh(pre)).mean() + preact_weight * preact_penalty(pre)


def imitation_loss(m: Any, batch: dict) -> torch.Tensor:
    """DAgger: ``MSE(π(s), expert(s))``."""
    return F.mse_loss(m.pi(batch["obs"]), batch["expert_actions"])


def ibrl_critic_loss(m: Any, batch: dict, gamma: float, target_noise: float,
                     noise_clip: float) -> torch.Tensor:
    """IBRL's twin-critic loss: TD3's, its target bootstrapping on the better of
    ``π~(s') + ε`` and ``expert(s')`` (:func:`~tte.algorithms.ibrl.ibrl_target`)."""
    with torch.no_grad():
        next_obs = batch["new_obs"]
        q_agent = m.target_q(next_obs, target_action(m, next_obs, target_noise, noise_clip))
        q_expert = m.target_q(next_obs, batch["next_expert_act"])
        y = ibrl_target(batch["rewards"], batch["terminateds"], q_agent, q_expert, gamma)
    q = m.q(batch["obs"], batch["actions"])
    return F.mse_loss(q[0], y) + F.mse_loss(q[1], y)


def residual_critic_loss(m: Any, batch: dict, gamma: float, target_noise: float,
                         noise_clip: float, *, scale: float) -> torch.Tensor:
    """Residual RL's twin-critic loss on the executed action, its target at
    ``clip(expert(s') + scale · (π~(s') + ε), -1, 1)``."""
    with torch.no_grad():
        next_obs = batch["new_obs"]
        a2 = residual_action(batch["next_expert_act"],
                             target_action(m, next_obs, target_noise, noise_clip), scale)
        q_next = m.target_q(next_obs, a2)
        y = td3_target(batch["rewards"], batch["terminateds"], q_next[0], q_next[1], gamma)
    q = m.q(batch["obs"], batch["actions"])
    return F.mse_loss(q[0], y) + F.mse_loss(q[1], y)


def residual_actor_loss(m: Any, batch: dict, *, scale: float) -> torch.Tensor:
    """``-E[Q1(s, clip(expert(s) + scale · π(s), -1, 1))]``: the gradient reaches π through
    the executed action."""
    obs = batch["obs"]
    return -m.q.q1(obs, residual_action(batch["expert_act"], m.pi(obs), scale)).mean()


def expert_method_losses(expert_target: bool, residual_scale: float | None) -> dict[str, Any]:
    """The 1-step ``critic`` and ``actor`` losses that replace TD3's (same signatures): IBRL's
    critic with ``expert_target``, residual RL's pair with a ``residual_scale``; none else."""
    if residual_scale is not None:
        return {"critic": partial(residual_critic_loss, scale=residual_scale),
                "actor": partial(residual_actor_loss, scale=residual_scale)}
    return {"critic": ibrl_critic_loss} if expert_target else {}


def compile_loss(fn: Any) -> Any:
    """``torch.compile(fn)`` for the losses (``compile_losses=True``).

    Under bf16 autocast the compiled forward keeps the output layers in fp32 (tested), but
    torch 2.13 traces the compiled backward under the forward's autocast, so the output
    layers' weight gradients are bf16 matmuls like every hidden layer's (relative error
    2.4e-3 against 1.2e-7 in eager, measured).  Tracing the backward without autocast
    (``torch._functorch.config.backward_pass_autocast = "off"``) avoids that but made the
    whole compiled update slower than eager bf16 (``make bench-learner``: 60.7 against
    70.2 steps/s for td3), so it is not used.
    """
    return torch.compile(fn, dynamic=False)


def polyak_update(main: torch.nn.Module, target: torch.nn.Module, tau: float) -> None:
    """``θ~ ← τ θ + (1 - τ) θ~`` in place."""
    with torch.no_grad():
        for p, tp in zip(main.parameters(), target.parameters(), strict=True):
            tp.lerp_(p, tau)
