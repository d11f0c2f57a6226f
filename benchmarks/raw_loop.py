"""The learner's updates in a plain PyTorch loop (CleanRL style), for benchmarking.

Same networks (``TTETorchRLModule``), same losses (``tte.algorithms.losses``), same buffer
and skip env as the RLlib algorithm, without RLlib: one gradient update per real env step
after ``learning_starts``.
"""

from __future__ import annotations

import torch

from tte.algorithms import methods
from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.defaults import TABLE2
from tte.algorithms.losses import (
    actor_loss,
    compile_loss,
    critic_loss,
    polyak_update,
    skip_actor_loss,
    skip_loss,
    twin_skip_loss,
)
from tte.algorithms.rllib import compat
from tte.algorithms.rllib.rl_module import TTETorchRLModule
from tte.algorithms.settings import (
    SkipEnvSettings,
    actor_critic_of,
    default_max_skip,
    make_base_env,
)
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper

hp = TABLE2


class RawLoop:
    """``method`` on ``env_name``; ``advance(n)`` runs at least ``n`` more real env steps."""

    def __init__(self, method: str, env_name: str, expert=None, *,
                 learning_starts: int = hp.learning_starts, batch_size: int = hp.batch_size,
                 seed: int = 0, beta_horizon: int = 100_000, bf16: bool = False,
                 compile_losses: bool = False) -> None:
        torch.manual_seed(seed)
        row = methods.get(method)
        self.skip_target = row.skip_target
        settings = SkipEnvSettings.for_method(row, env_name, expert=expert,
                                              max_skip=default_max_skip(env_name),
                                              beta_horizon=beta_horizon,
                                              learning_starts=learning_starts)
        self.actor_critic = actor_critic_of(row, None, settings.max_skip)
        self.env = SkipMDPWrapper(make_base_env(env_name), expert=settings.expert, mode=settings.mode,
                                  max_skip=settings.max_skip, beta=settings.beta(),
                                  random_steps=settings.random_steps, seed=seed)
        m = TTETorchRLModule(observation_space=self.env.observation_space, action_space=self.env.action_space,
                             model_config={"hidden": hp.hidden, "actor_critic": self.actor_critic})
        m.make_target_networks()
        self.m = m
        adam = {"betas": hp.adam_betas, "fused": hp.fused_adam}
        self.opt_pi = torch.optim.Adam(m.pi.parameters(), lr=hp.actor_lr, **adam)
        self.opt_q = (torch.optim.Adam(m.q.parameters(), lr=hp.critic_lr, **adam)
                      if m.q is not None else None)
        self.opt_skip = (torch.optim.Adam(m.skip_q.parameters(), lr=hp.critic_lr, **adam)
                         if m.skip_q is not None else None)
        self.buffer = SkipReplayBuffer(hp.buffer_capacity, self.env.observation_space.shape[0],
                                       self.env.action_space[0].shape[0], settings.max_skip,
                                       hp.gamma, terminal_subskips=hp.terminal_subskips, seed=seed)
        self.learning_starts, self.batch_size = learning_starts, batch_size
        self.obs, _ = self.env.reset(seed=seed)
        self.n_updates = 0
        self.bf16 = bf16
        fns = (critic_loss, skip_loss, actor_loss, twin_skip_loss, skip_actor_loss)
        if compile_losses:
            fns = tuple(compile_loss(f) for f in fns)
        self.critic_loss, self.skip_loss, self.actor_loss, self.twin_skip_loss, self.skip_actor_loss = fns

    @property
    def real_steps(self) -> int:
        return self.env.real_steps

    def advance(self, n: int) -> None:
        target = self.env.real_steps + n
        while self.env.real_steps < target:
            self._decision()

    def _decision(self) -> None:
        m, env = self.m, self.env
        a, j = compat.explore(m, torch.as_tensor(self.obs[None], dtype=torch.float32))
        self.obs, _, term, trunc, info = env.step((a[0].numpy(), int(j[0])))
        n = self.buffer.add_skip(info[SKIP_INFO_KEY])
        if term or trunc:
            self.obs, _ = env.reset()
        if env.real_steps >= self.learning_starts:
            for _ in range(n):
                self._update()

    def _update(self) -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            self._gradient_step()

    @staticmethod
    def _step(opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
        opt.zero_grad(set_to_none=True)
        loss.backward()  # the actor's loss also fills a critic's grads: zeroed before its step
        opt.step()

    def _gradient_step(self) -> None:
        m = self.m
        batch = {k: torch.from_numpy(v) for k, v in self.buffer.sample(self.batch_size).items()}
        self.n_updates += 1
        has_skips = self.opt_skip is not None and "skip_obs" in batch
        if self.actor_critic == "skip":
            if has_skips:
                self._step(self.opt_skip, self.twin_skip_loss(m, batch, hp.target_noise, hp.noise_clip))
            actor = self.skip_actor_loss
        else:
            self._step(self.opt_q, self.critic_loss(m, batch, hp.gamma, hp.target_noise, hp.noise_clip))
            if has_skips:
                self._step(self.opt_skip, self.skip_loss(m, batch, self.skip_target, hp.target_noise,
                                                         hp.noise_clip))
            actor = self.actor_loss
        if self.n_updates % hp.policy_delay == 0 and (self.actor_critic != "skip" or has_skips):
            self._step(self.opt_pi, actor(m, batch))
            for main, target in m.get_target_network_pairs():
                polyak_update(main, target, hp.tau)
