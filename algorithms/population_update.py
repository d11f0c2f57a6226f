"""One gradient update of every member of a :class:`~tte.algorithms.population.Population` at once.

The maths is the single-seed learner's (:mod:`tte.algorithms.losses`, stepped as
``tte.algorithms.rllib.learner.TTETorchLearner`` steps it): every loss of one update is
computed from the same weights, each loss's gradients reach only its own network, then the
optimizers step and, on the actor's (delayed) steps, the targets follow by Polyak averaging.

- ``actor_critic="skip"``: twin skip critic by eq. (4) with TD3's clipped double-Q; actor
  ``-Q̄_1(s, π(s), 1)`` every ``policy_delay`` updates.
- ``actor_critic="separate"``: TD3 twin critic; skip critic by eq. (4) or TempoRL's target
  (``skip_target="critic"``); actor ``-Q_1(s, π(s))`` every ``policy_delay`` updates.
- ``imitation`` (DAgger): the actor regresses the expert's labels every update.
- ``expert_target`` (IBRL, the ``"separate"`` layout without skips): the critic's target
  bootstraps on the better of ``π~(s') + ε`` and the recorded ``expert(s')``
  (``losses.ibrl_critic_loss``); the actor is TD3's.
- ``residual_scale`` (residual RL, the ``"separate"`` layout without skips): the critic's
  target action and the actor's are ``clip(expert + scale · π, -1, 1)`` with the recorded
  ``expert(s')`` and ``expert(s)`` (``losses.residual_critic_loss`` / ``residual_actor_loss``).

Batches are ``{column: Tensor [K, B, ...]}`` (member ``k``'s minibatch at index ``k``; the
columns of :meth:`tte.algorithms.buffer.SkipReplayBuffer.sample`).  Each member's losses are
summed into one scalar per loss, so a backward pass never mixes members; Adam runs over each
member's own slices of the stacked weights (with its own step count), so it is exactly the
single-seed optimizer per member.  Target smoothing noise comes from the member's generator.
A member out of the round's ``mask`` (or no longer ``Population.active``) draws no noise, takes
no step and keeps its optimizer state: it is frozen (its rows in the batch may hold anything).

Pure torch (no Ray).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F

from tte.algorithms.faults import NonFiniteLossError
from tte.algorithms.ibrl import ibrl_target
from tte.algorithms.losses import preact_penalty
from tte.algorithms.population import Population, critic_input
from tte.algorithms.residual import residual_action
from tte.algorithms.skip_math import (
    skip_target_critic,
    skip_target_eq4,
    smoothed_target_action,
    td3_target,
)


class MemberLossError(NonFiniteLossError):
    """A member's loss became non-finite; ``member`` is its index in the population."""

    def __init__(self, message: str, member: int) -> None:
        super().__init__(message)
        self.member = member


@dataclass(frozen=True)
class UpdateSettings:
    """The learner's settings an update needs (Table 2 names; see ``defaults.py``)."""

    gamma: float = 0.99
    tau: float = 0.005
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    adam_betas: tuple[float, float] = (0.9, 0.999)
    policy_delay: int = 2
    target_noise: float = 0.2
    noise_clip: float = 0.5
    skip_target: str = "eq4"
    actor_critic: str = "separate"
    actor_preact_penalty: float = 0.0
    imitation: bool = False
    expert_target: bool = False
    residual_scale: float | None = None
    fused_adam: bool = True

    @classmethod
    def of(cls, config: Any) -> UpdateSettings:
        """The settings of an object with these attributes (a ``TTEConfig``)."""
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})


# -- the losses, one scalar per member ------------------------------------------------
def _mse(pred: torch.Tensor, y: torch.Tensor, k: int) -> torch.Tensor:
    """Member ``k``'s ``F.mse_loss`` (the single-seed reduction, per member)."""
    return F.mse_loss(pred[k], y[k])


def _column(skip_len: torch.Tensor, max_skip: int) -> torch.Tensor:
    """``j - 1``, Q̄'s column of skip length ``j`` (clamped to the J columns: the rows of a
    member out of the round are not skips and must not break the gather)."""
    return (skip_len.long() - 1).clamp(0, max_skip - 1)


def target_noise(pop: Population, members: list[int], batch_size: int, scale: float) -> torch.Tensor:
    """``[K, B, act_dim]``: ``scale · N(0, 1)`` from each member's generator (0 for others)."""
    z = torch.zeros((pop.size, batch_size, pop.act_dim), device=pop.device)
    for k in members:
        z[k] = torch.randn((batch_size, pop.act_dim), generator=pop.generators[k], device=pop.device)
    return z * scale


def target_action(pop: Population, next_obs: torch.Tensor, members: list[int],
                  s: UpdateSettings) -> torch.Tensor:
    """``[K, B, act_dim]``: ``π~(s') + clip(N(0, σ²), -c, c)``, clipped to [-1, 1]."""
    a2 = pop.targets["pi"](next_obs)
    return smoothed_target_action(a2, target_noise(pop, members, a2.shape[1], s.target_noise),
                                  s.noise_clip)


def critic_losses(pop: Population, b: dict, members: list[int], s: UpdateSettings) -> dict[int, torch.Tensor]:
    """TD3 twin-critic loss of each member (``losses.critic_loss``; residual RL's target
    action on the recorded ``expert(s')`` with a ``residual_scale``; IBRL's target on the
    better of the two proposals at ``s'`` with ``expert_target``)."""
    with torch.no_grad():
        next_obs = b["new_obs"]
        a2 = target_action(pop, next_obs, members, s)
        if s.residual_scale is not None:
            a2 = residual_action(b["next_expert_act"], a2, s.residual_scale)
        q_next = pop.targets["q"](critic_input(next_obs, a2)).squeeze(-1)  # [K, 2, B]
        if s.expert_target:
            q_expert = pop.targets["q"](critic_input(next_obs, b["next_expert_act"])).squeeze(-1)
            y = ibrl_target(b["rewards"], b["terminateds"], q_next.transpose(0, 1),
                            q_expert.transpose(0, 1), s.gamma)
        else:
            y = td3_target(b["rewards"], b["terminateds"], q_next[:, 0], q_next[:, 1], s.gamma)
    q = pop.nets["q"](critic_input(b["obs"], b["actions"])).squeeze(-1)
    return {k: _mse(q[:, 0], y, k) + _mse(q[:, 1], y, k) for k in members}


def skip_losses(pop: Population, b: dict, members: list[int], s: UpdateSettings) -> dict[int, torch.Tensor]:
    """Single skip critic's loss of each member: eq. (4) or TempoRL's (``losses.skip_loss``)."""
    with torch.no_grad():
        next_obs = b["skip_next_obs"]
        a2 = target_action(pop, next_obs, members, s)
        if s.skip_target == "eq4":
            y = skip_target_eq4(b["skip_ret"], b["skip_discount"], b["skip_term"],
                                pop.targets["skip_q"](critic_input(next_obs, a2)))
        else:
            q_next = pop.targets["q"](critic_input(next_obs, a2)).squeeze(-1)
            y = skip_target_critic(b["skip_ret"], b["skip_discount"], b["skip_term"],
                                   torch.minimum(q_next[:, 0], q_next[:, 1]))
    qbar = pop.nets["skip_q"](critic_input(b["skip_obs"], b["skip_act"]))  # [K, B, J]
    pred = qbar.gather(2, _column(b["skip_len"], qbar.shape[-1]).unsqueeze(-1)).squeeze(-1)
    return {k: _mse(pred, y, k) for k in members}


def twin_skip_losses(pop: Population, b: dict, members: list[int], s: UpdateSettings) -> dict[int, torch.Tensor]:
    """Twin skip critic's loss of each member, eq. (4) with clipped double-Q
    (``losses.twin_skip_loss``)."""
    with torch.no_grad():
        next_obs = b["skip_next_obs"]
        a2 = target_action(pop, next_obs, members, s)
        next_q = pop.targets["skip_q"](critic_input(next_obs, a2)).min(dim=1).values  # [K, B, J]
        y = skip_target_eq4(b["skip_ret"], b["skip_discount"], b["skip_term"], next_q)
    qbar = pop.nets["skip_q"](critic_input(b["skip_obs"], b["skip_act"]))  # [K, 2, B, J]
    K, n, B, _ = qbar.shape
    col = _column(b["skip_len"], qbar.shape[-1]).view(K, 1, B, 1).expand(K, n, B, 1)
    pred = qbar.gather(3, col).squeeze(-1)  # [K, 2, B]
    return {k: _mse(pred[:, 0], y, k) + _mse(pred[:, 1], y, k) for k in members}


def actor_losses(pop: Population, b: dict, members: list[int], preact_weight: float = 0.0,
                 ) -> dict[int, torch.Tensor]:
    """``-E[Q_1(s, π(s))]`` per member; through ``Q̄_1(s, π(s), 1)`` in the ``"skip"`` layout
    (``losses.actor_loss`` / ``losses.skip_actor_loss``), plus ``preact_weight ·
    E[‖u‖²]`` on the pre-tanh outputs ``u`` where it is > 0 (``losses.preact_penalty``)."""
    obs = b["obs"]
    pre = pop.nets["pi"](obs, squash=False)  # [K, B, act_dim]
    x = critic_input(obs, torch.tanh(pre))
    if "q" in pop.nets:
        v = pop.nets["q"].first(x).squeeze(-1)  # [K, B]
    else:
        v = pop.nets["skip_q"].first(x)[..., 0]  # [K, B] of [K, B, J]
    if preact_weight == 0.0:
        return {k: -v[k].mean() for k in members}
    return {k: -v[k].mean() + preact_weight * preact_penalty(pre[k]) for k in members}


def residual_actor_losses(pop: Population, b: dict, members: list[int], scale: float,
                          ) -> dict[int, torch.Tensor]:
    """``-E[Q_1(s, clip(expert(s) + scale · π(s), -1, 1))]`` per member
    (``losses.residual_actor_loss``)."""
    obs = b["obs"]
    a = residual_action(b["expert_act"], pop.nets["pi"](obs), scale)
    v = pop.nets["q"].first(critic_input(obs, a)).squeeze(-1)  # [K, B]
    return {k: -v[k].mean() for k in members}


def imitation_losses(pop: Population, b: dict, members: list[int]) -> dict[int, torch.Tensor]:
    """DAgger's ``MSE(π(s), expert(s))`` per member (``losses.imitation_loss``)."""
    pred = pop.nets["pi"](b["obs"])
    return {k: _mse(pred, b["expert_actions"], k) for k in members}


# -- the update ----------------------------------------------------------------------
#: which stacked net each loss trains
LOSS_NET = {"actor": "pi", "critic": "q", "skip_critic": "skip_q"}


class PopulationLearner:
    """Adam over every member's slices, and :meth:`update`: one gradient step of all members.

    ``group_size``: members per batched forward and backward (default all K).  The maths is
    the same for any size (each member's slices are its own); which size runs fastest
    depends on the machine (``make bench-pack`` compares groups of one with one batch).
    """

    def __init__(self, pop: Population, settings: UpdateSettings, group_size: int | None = None) -> None:
        self.pop, self.s = pop, settings
        K = pop.size
        G = min(group_size or K, K)
        #: the members' groups, each one batched forward and backward: ``(first member, view)``
        self.groups = [(k0, pop.group(k0, min(k0 + G, K))) for k0 in range(0, K, G)]
        self.views = {n: [net.member_views(k) for k in range(K)] for n, net in pop.nets.items()}
        self.target_views = {n: [net.member_views(k) for k in range(K)] for n, net in pop.targets.items()}
        groups = {"actor": settings.actor_lr}
        if not settings.imitation:
            groups |= {g: settings.critic_lr for g in ("critic", "skip_critic") if LOSS_NET[g] in pop.nets}
        self.optimizers = {
            g: torch.optim.Adam([v for k in range(K) for v in self.views[LOSS_NET[g]][k]], lr=lr,
                                betas=settings.adam_betas, fused=settings.fused_adam)
            for g, lr in groups.items()}
        #: gradient updates each member has taken (its policy-delay phase)
        self.num_updates = [0] * K

    def _losses(self, pop: Population, b: dict, members: list[int],
                actor_members: list[int]) -> dict[str, dict[int, torch.Tensor]]:
        s = self.s
        if s.imitation:
            return {"actor": imitation_losses(pop, b, members)}
        out: dict[str, dict[int, torch.Tensor]] = {}
        if s.actor_critic == "skip":
            out["skip_critic"] = twin_skip_losses(pop, b, members, s)
        else:
            out["critic"] = critic_losses(pop, b, members, s)
            if "skip_q" in pop.nets and "skip_obs" in b:
                out["skip_critic"] = skip_losses(pop, b, members, s)
        if actor_members and s.residual_scale is not None:
            out["actor"] = residual_actor_losses(pop, b, actor_members, s.residual_scale)
        elif actor_members:
            out["actor"] = actor_losses(pop, b, actor_members, s.actor_preact_penalty)
        return out

    def update(self, batch: dict[str, torch.Tensor], mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """One gradient update of every active member in ``mask`` (``[K]`` bool; default all)
        on its own minibatch ``batch[col][k]``.

        ``batch`` may be on the CPU: it is moved to the population's device once, here.
        Returns each loss per member, ``{name: [K]}`` on the CPU (NaN where a member did not
        take it).
        Raises :class:`MemberLossError` naming the first member whose loss is non-finite,
        before any gradient is applied (no member steps in that call).
        """
        pop, s = self.pop, self.s
        take = pop.active if mask is None else pop.active & mask
        members = [k for k in range(pop.size) if take[k]]
        if not members:
            return {}
        batch = {c: v.to(pop.device) for c, v in batch.items()}
        steps = {k: self.num_updates[k] + 1 for k in members}
        actor_members = [k for k in members if s.imitation or steps[k] % s.policy_delay == 0]
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        losses: dict[str, dict[int, torch.Tensor]] = {}
        for k0, group in self.groups:  # losses and gradients; nothing applied yet
            local = [k - k0 for k in members if k0 <= k < k0 + group.size]
            if not local:
                continue
            part = {c: v[k0:k0 + group.size] for c, v in batch.items()}
            got = self._losses(group, part, local, [k - k0 for k in actor_members if k - k0 in local])
            for i in local:
                total = sum(per[i] for per in got.values() if i in per)
                if not torch.isfinite(total):
                    self._raise_nonfinite(k0 + i, {n: per[i] for n, per in got.items() if i in per},
                                          steps[k0 + i])
            for name, per in got.items():
                net = LOSS_NET[name]
                grads = torch.autograd.grad(sum(per.values()), group.nets[net].parameters())
                for i, value in per.items():
                    for view, g in zip(self.views[net][k0 + i], grads, strict=True):
                        view.grad = g[i]
                    losses.setdefault(name, {})[k0 + i] = value.detach()
        for name in losses:
            self.optimizers[name].step()
        with torch.no_grad():  # TD3: the targets follow on the delayed (actor) steps
            for k in actor_members:
                for net, targets in self.target_views.items():
                    for tp, p in zip(targets[k], self.views[net][k], strict=True):
                        tp.lerp_(p, s.tau)
        for k in members:
            self.num_updates[k] = steps[k]
        nan = torch.full((pop.size,), float("nan"))
        return {name: nan.index_put((torch.tensor(list(per)),), torch.stack(list(per.values())).cpu())
                for name, per in losses.items()}

    def _raise_nonfinite(self, k: int, losses: dict[str, torch.Tensor], step: int) -> None:
        name, value = next(((n, v.detach()) for n, v in losses.items() if not torch.isfinite(v)),
                           ("total", sum(v.detach() for v in losses.values())))
        raise MemberLossError(f"member {k} (seed {self.pop.seeds[k]}): "
                              f"{'skip' if name == 'skip_critic' else name}_loss is {float(value)} "
                              f"at gradient update {step}", member=k)

    # -- checkpoint ----------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """The population's state plus the optimizers' and the update counts."""
        return {"population": self.pop.get_state(),
                "optimizers": {g: opt.state_dict() for g, opt in self.optimizers.items()},
                "num_updates": list(self.num_updates)}

    def set_state(self, state: dict[str, Any]) -> None:
        self.pop.set_state(state["population"])
        for g, opt in self.optimizers.items():
            opt.load_state_dict(state["optimizers"][g])
        self.num_updates = list(state["num_updates"])
