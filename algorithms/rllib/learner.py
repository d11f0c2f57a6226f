"""The RLlib ``TorchLearner``: TD3 on 1-step transitions, eq. (4) on skip transitions.

One call of ``compute_loss_for_module`` is one gradient step on one minibatch (the losses
themselves are in :mod:`tte.algorithms.losses`).  With ``actor_critic="skip"`` (the paper's
layout, Lemma 1):
- twin skip critic ``Q̄_k``: ``R + γ^j (1 - term) max_j' min_k Q̄~_k(s', π~(s') + ε, j')``;
- actor ``π``: ``-Q̄_1(s, π(s), 1)`` every ``policy_delay`` steps, then Polyak targets (τ).

With ``actor_critic="separate"`` (TempoRL's layout):
- twin critic ``Q``: TD3 target (clipped noise, min of the twins), MSE;
- skip critic ``Q̄`` (J > 1): eq. (4) target ``R + γ^j max_j' Q̄~(s', π~(s'), j')``
  or TempoRL's ``R + γ^j Q~(s', π~(s'))`` (``skip_target="critic"``);
- actor ``π``: ``-Q1(s, π(s))`` every ``policy_delay`` steps, then Polyak targets (τ).

``actor_preact_penalty`` λ > 0 adds ``λ E[‖u‖²]`` on the actor's pre-tanh outputs to either
actor loss (:func:`~tte.algorithms.losses.preact_penalty`).
For DAgger imitation the actor instead regresses ``MSE(π(s), expert(s))`` every step.
IBRL and residual RL swap in their own 1-step critic (and actor) losses
(:func:`~tte.algorithms.losses.expert_method_losses`).

A non-finite loss raises :class:`~tte.algorithms.faults.NonFiniteLossError` before its
gradients are applied: the trial stops instead of training on NaN weights.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import torch
from ray.rllib.core.learner.torch.torch_learner import TorchLearner

from tte.algorithms.faults import NonFiniteLossError
from tte.algorithms.losses import (
    actor_loss,
    compile_loss,
    critic_loss,
    expert_method_losses,
    imitation_loss,
    polyak_update,
    skip_actor_loss,
    skip_loss,
    twin_skip_loss,
)
from tte.algorithms.rllib import compat

NUM_UPDATES = "tte_num_updates"


class TTETorchLearner(TorchLearner):
    """TD3 + skip critic learner; the maths is in :mod:`tte.algorithms.skip_math`."""

    def build(self) -> None:
        super().build()
        self.module.foreach_module(lambda mid, m: m.make_target_networks())
        self._num_updates: dict[str, int] = {}
        self._pending: dict[str, dict[str, torch.Tensor]] = {}
        self._loss_fns = {"critic": critic_loss, "skip": skip_loss, "actor": actor_loss,
                          "imitation": imitation_loss, "twin_skip": twin_skip_loss,
                          "skip_actor": skip_actor_loss}
        if self.config.actor_preact_penalty > 0:  # λ E[‖u‖²] on the actor's pre-tanh outputs
            weight = self.config.actor_preact_penalty
            self._loss_fns |= {"actor": partial(actor_loss, preact_weight=weight),
                               "skip_actor": partial(skip_actor_loss, preact_weight=weight)}
        self._loss_fns |= expert_method_losses(self.config.expert_target, self.config.residual_scale)
        if self.config.compile_losses:  # forward + backward graphs fused by inductor (C++ on CPU)
            self._loss_fns = {k: compile_loss(f) for k, f in self._loss_fns.items()}

    def configure_optimizers_for_module(self, module_id: str, config: Any = None) -> None:
        m = self._module[module_id]
        groups = {"actor": (list(m.pi.parameters()), config.actor_lr)}
        if not config.imitation:
            if m.q is not None:
                groups["critic"] = (list(m.q.parameters()), config.critic_lr)
            if m.skip_q is not None:
                groups["skip_critic"] = (list(m.skip_q.parameters()), config.critic_lr)
        for name, (params, lr) in groups.items():
            self.register_optimizer(
                module_id=module_id,
                optimizer_name=name,
                optimizer=torch.optim.Adam(params, betas=config.adam_betas, fused=config.fused_adam),
                params=params,
                lr_or_lr_schedule=lr,
            )

    # -- losses ------------------------------------------------------------------
    def compute_loss_for_module(self, *, module_id: str, config: Any, batch: dict, fwd_out: dict) -> torch.Tensor:
        m = self.module[module_id].unwrapped()
        step = self._num_updates.get(module_id, 0) + 1
        self._num_updates[module_id] = step
        losses: dict[str, torch.Tensor] = {}
        device_type = next(m.pi.parameters()).device.type  # the learner's device (cpu or cuda)
        with torch.autocast(device_type, dtype=torch.bfloat16, enabled=config.bf16_autocast):
            self._losses_into(losses, self._loss_fns, m, config, batch, step)
        self._pending[module_id] = losses
        return sum(losses.values())

    @staticmethod
    def _losses_into(losses: dict, fns: dict, m: Any, config: Any, batch: dict, step: int) -> None:
        if config.imitation:
            losses["actor"] = fns["imitation"](m, batch)
        elif config.actor_critic == "skip":  # one twin skip critic for the actor and j (eq. 4)
            losses["skip_critic"] = fns["twin_skip"](m, batch, config.target_noise, config.noise_clip)
            if step % config.policy_delay == 0:
                losses["actor"] = fns["skip_actor"](m, batch)
        else:
            losses["critic"] = fns["critic"](m, batch, config.gamma, config.target_noise, config.noise_clip)
            if m.skip_q is not None and "skip_obs" in batch:
                losses["skip_critic"] = fns["skip"](m, batch, config.skip_target, config.target_noise,
                                                    config.noise_clip)
            if step % config.policy_delay == 0:
                losses["actor"] = fns["actor"](m, batch)

    def _uncompiled_update(self, batch: dict, **kwargs: Any) -> tuple[dict, dict, dict]:
        """Several gradient steps per call: ``batch`` holds ``n`` minibatches back to back.

        The algorithm sends ``n × train_batch_size`` rows at once, so RLlib converts and
        dispatches once per round instead of once per step; each step below is exactly one
        TD3 (+ skip critic) update on its own ``train_batch_size`` rows.
        """
        B = self.config.train_batch_size_per_learner
        rows = min(len(cols["obs"]) for cols in batch.values())
        loss_per_module: dict = {}
        losses: dict = {}
        for i in range(max(rows // B, 1)):
            minibatch = {mid: {k: v[i * B:(i + 1) * B] for k, v in cols.items()} for mid, cols in batch.items()}
            loss_per_module = {
                mid: self.compute_loss_for_module(module_id=mid, config=self.config.get_config_for_module(mid),
                                                  batch=mb, fwd_out={})
                for mid, mb in minibatch.items()
            }
            losses = {mid: {k: v.detach() for k, v in self._pending[mid].items()} for mid in minibatch}
            for mid, total in loss_per_module.items():
                if not torch.isfinite(total):
                    self._raise_nonfinite(mid, losses[mid])
            self.apply_gradients(self.postprocess_gradients(self.compute_gradients(loss_per_module)))
        for mid, named in losses.items():  # the last step's losses
            for name, value in named.items():
                self.metrics.log_value((mid, f"{name}_loss"), value, window=1)
        return {}, loss_per_module, {}

    def _raise_nonfinite(self, module_id: str, losses: dict[str, torch.Tensor]) -> None:
        name, value = next(((k, v) for k, v in losses.items() if not torch.isfinite(v)),
                           ("total", sum(losses.values())))
        raise NonFiniteLossError(f"{'skip' if name == 'skip_critic' else name}_loss is "
                                 f"{float(value)} at gradient update "
                                 f"{self._num_updates.get(module_id, 0)}")

    # -- gradients: each loss reaches only its own network -------------------------
    def compute_gradients(self, loss_per_module: dict, **kwargs) -> dict:
        for optim in compat.optimizers(self):
            optim.zero_grad(set_to_none=True)
        grads: dict = {}
        for module_id, losses in self._pending.items():
            m = self.module[module_id].unwrapped()
            nets = {"critic": getattr(m, "q", None), "skip_critic": m.skip_q, "actor": m.pi}
            for name, loss in losses.items():
                params = list(nets[name].parameters())
                for p, g in zip(params, torch.autograd.grad(loss, params), strict=True):
                    p.grad = g
            grads[module_id] = list(losses)
        return grads

    def apply_gradients(self, gradients_dict: dict) -> None:
        for module_id, stepped in gradients_dict.items():
            for name in stepped:
                self.get_optimizer(module_id, name).step()
            if "actor" in stepped:  # TD3: targets follow on the delayed (actor) steps
                m = self.module[module_id].unwrapped()
                tau = self.config.get_config_for_module(module_id).tau
                for main, target in m.get_target_network_pairs():
                    polyak_update(main, target, tau)
        self._pending = {}

    def postprocess_gradients(self, gradients_dict: dict) -> dict:
        return gradients_dict  # no clipping in the paper

    # -- checkpoint: the policy-delay phase -----------------------------------------
    def get_state(self, *args, **kwargs) -> dict:
        state = super().get_state(*args, **kwargs)
        state[NUM_UPDATES] = dict(self._num_updates)
        return state

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        if NUM_UPDATES in state:
            self._num_updates = dict(state[NUM_UPDATES])
