"""The RLlib ``TorchRLModule``: actor π, twin critic Q, skip critic Q̄ and their targets.

``model_config["actor_critic"]``: ``"separate"`` (TempoRL's layout: the actor maximises a
TD3 twin critic Q on 1-step data, Q̄ only picks j) or ``"skip"`` (the paper's: one twin skip
critic Q̄ for both, no Q).

Action space ``Tuple(Box(-1, 1, (d,)), Discrete(J))``; the module returns ``(a, j - 1)``.
Exploration: Gaussian noise on ``a`` (σ = 0.1, Table 2) and ε-greedy over
``argmax_j Q̄(s, a, j)`` (ε = 0.1).  The uniform warm-up and the β gate live in the skip env,
which knows the real step count.  ``model_config["zero_actor_output"]`` (residual RL): the
actor's output layer starts at zero.  :meth:`TTETorchRLModule.choose_proposal` is IBRL's
choice between the agent's and the expert's action.
"""

from __future__ import annotations

import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.utils import make_target_network
from ray.rllib.core.rl_module.apis import InferenceOnlyAPI, TargetNetworkAPI
from ray.rllib.core.rl_module.torch import TorchRLModule

from tte.algorithms.defaults import TABLE2
from tte.algorithms.ibrl import choose
from tte.algorithms.networks import Actor, SkipCritic, TwinCritic, TwinSkipCritic
from tte.algorithms.residual import zero_output_layer


class TTETorchRLModule(TorchRLModule, TargetNetworkAPI, InferenceOnlyAPI):
    """Networks of the skip-MDP learner; the losses live in the Learner."""

    def setup(self) -> None:
        cfg = self.model_config
        box, skips = self.action_space[0], self.action_space[1]
        obs_dim, act_dim = self.observation_space.shape[0], box.shape[0]
        hidden = tuple(cfg.get("hidden", TABLE2.hidden))
        self.act_dim, self.max_skip = act_dim, int(skips.n)
        self.exploration_noise = float(cfg.get("exploration_noise", TABLE2.exploration_noise))
        self.skip_epsilon = float(cfg.get("skip_epsilon", TABLE2.skip_epsilon))
        self.actor_critic = str(cfg.get("actor_critic", "separate"))
        self.pi = Actor(obs_dim, act_dim, hidden)
        if cfg.get("zero_actor_output", False):
            zero_output_layer(self.pi)
        if self.actor_critic == "skip":
            self.skip_q = TwinSkipCritic(obs_dim, act_dim, self.max_skip, hidden)
            self.q = None
        else:
            self.skip_q = SkipCritic(obs_dim, act_dim, self.max_skip, hidden) if self.max_skip > 1 else None
            self.q = None if self.inference_only else TwinCritic(obs_dim, act_dim, hidden)

    # -- TargetNetworkAPI --------------------------------------------------------
    def make_target_networks(self) -> None:
        self.target_pi = make_target_network(self.pi)
        if self.q is not None:
            self.target_q = make_target_network(self.q)
        if self.skip_q is not None:
            self.target_skip_q = make_target_network(self.skip_q)

    def get_target_network_pairs(self) -> list[tuple[torch.nn.Module, torch.nn.Module]]:
        pairs = [(self.pi, self.target_pi)]
        if self.q is not None:
            pairs.append((self.q, self.target_q))
        if self.skip_q is not None:
            pairs.append((self.skip_q, self.target_skip_q))
        return pairs

    def forward_target(self, batch: dict) -> dict:  # targets are used directly in the loss
        raise NotImplementedError

    # -- InferenceOnlyAPI --------------------------------------------------------
    def get_non_inference_attributes(self) -> list[str]:
        return ["q", "target_pi", "target_q", "target_skip_q"]

    # -- acting ------------------------------------------------------------------
    def _skip_choice(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        if self.skip_q is None:
            return torch.zeros(obs.shape[0], dtype=torch.long, device=obs.device)
        if isinstance(self.skip_q, TwinSkipCritic):
            return self.skip_q.pessimistic(obs, act).argmax(dim=-1)
        return self.skip_q(obs, act).argmax(dim=-1)

    def _forward_inference(self, batch: dict, **kwargs) -> dict:
        with torch.no_grad():
            obs = batch[Columns.OBS]
            a = self.pi(obs)
            return {Columns.ACTIONS: (a, self._skip_choice(obs, a))}

    def _forward_exploration(self, batch: dict, t: int = 0, **kwargs) -> dict:
        with torch.no_grad():
            obs = batch[Columns.OBS]
            a = self.pi(obs)
            a = (a + self.exploration_noise * torch.randn_like(a)).clamp(-1.0, 1.0)
            j = self._skip_choice(obs, a)
            if self.max_skip > 1:
                explore = torch.rand(j.shape, device=j.device) < self.skip_epsilon
                j = torch.where(explore, torch.randint(0, self.max_skip, j.shape, device=j.device), j)
            return {Columns.ACTIONS: (a, j)}

    def choose_proposal(self, obs, proposals) -> int:
        """IBRL: the index of ``proposals [P, k]`` (agent's first) at ``obs [d]`` with the
        largest ``min_k Q~_k``; needs the target critic (the learner's module, shared)."""
        if getattr(self, "target_q", None) is None:
            raise RuntimeError("choosing between proposals needs the target critic: run the "
                               "env runner in the learner's process (num_env_runners=0)")
        return choose(self.target_q, obs, proposals)

    def _forward_train(self, batch: dict, **kwargs) -> dict:
        return {}  # every forward pass of training is in the Learner's loss
