"""``TTEEnvRunner``: RLlib's ``EnvRunner`` for the skip MDP, without connectors or episodes.

The learner needs from sampling only what the skip env already puts in ``info``: the inner
transitions of every decision (``info[SKIP_INFO_KEY]``), fallbacks and finished-episode
returns.  RLlib's ``SingleAgentEnvRunner`` builds a ``SingleAgentEpisode`` per step and runs
two connector pipelines around the module (about 0.7 ms per decision on one core, measured
by ``make bench-learner``); this runner steps one ``SkipMDPWrapper`` with the module's
exploration forward directly.  ``sample()`` returns one ``info`` dict per decision, and
``get_metrics()`` gives RLlib's usual ``env_runners/*`` keys (real env steps sampled, training
episode returns and lengths).

Weights: the algorithm's ``sync_weights`` reaches ``set_state`` as with any EnvRunner; when the
runner lives in the learner's process the algorithm may instead call :meth:`share_module`
so that acting always uses the learner's current actor (no copies).  In ``propose`` mode
(IBRL) the skip env asks the runner's module which proposal to execute
(``SkipMDPWrapper.proposal_scorer``): that needs the shared module, whose target critic it is.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import ray
import torch
from ray.rllib.core import COMPONENT_RL_MODULE, DEFAULT_MODULE_ID
from ray.rllib.env import INPUT_ENV_SINGLE_SPACES, INPUT_ENV_SPACES
from ray.rllib.env.env_runner import EnvRunner
from ray.rllib.utils.checkpoints import Checkpointable
from ray.rllib.utils.metrics import (
    EPISODE_LEN_MEAN,
    EPISODE_RETURN_MAX,
    EPISODE_RETURN_MEAN,
    EPISODE_RETURN_MIN,
    NUM_ENV_STEPS_SAMPLED,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    NUM_EPISODES,
    NUM_EPISODES_LIFETIME,
    WEIGHTS_SEQ_NO,
)

from tte.algorithms.rllib import compat
from tte.algorithms.settings import make_skip_env
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper


class TTEEnvRunner(EnvRunner, Checkpointable):
    """One skip-wrapped env and one inference-only ``TTETorchRLModule``."""

    def __init__(self, *, config: Any, **kwargs: Any) -> None:
        super().__init__(config=config, **kwargs)
        self._weights_seq_no = 0
        self._obs: np.ndarray | None = None
        self._first_reset = True
        self._shared = False
        self._episode_len = 0  # real env steps of the running episode
        self.make_env()
        self.make_module()

    # -- construction --------------------------------------------------------------
    def make_env(self) -> None:
        if self.env is not None:
            self.env.close()
        self.env: SkipMDPWrapper = make_skip_env(self.config.env_config)
        self.env.proposal_scorer = lambda obs, proposals: self.module.choose_proposal(obs, proposals)
        self._obs, self._first_reset, self._episode_len = None, True, 0

    def make_module(self) -> None:
        spec = self.config.get_rl_module_spec(spaces=self.get_spaces(), inference_only=True)
        self.module, self._shared = spec.build(), False

    def share_module(self, module: Any) -> None:
        """Act with ``module`` itself (the learner's, same process) instead of a synced copy."""
        self.module, self._shared = module, True

    def get_spaces(self) -> dict:
        spaces = (self.env.observation_space, self.env.action_space)
        return {INPUT_ENV_SPACES: spaces, INPUT_ENV_SINGLE_SPACES: spaces, DEFAULT_MODULE_ID: spaces}

    def assert_healthy(self) -> None:
        assert self.env is not None and self.module is not None

    # -- sampling ------------------------------------------------------------------
    def sample(self, *, num_decisions: int | None = None, max_steps: int | None = None,
               **kwargs: Any) -> list[dict]:
        """Takes ``num_decisions`` (default ``rollout_fragment_length``) skip decisions, or
        fewer once ``max_steps`` real env steps are done (a skip may end up to J - 1 past it).

        Returns one ``info`` dict per decision, as the skip env returned it.
        """
        n = num_decisions or int(self.config.rollout_fragment_length)
        infos: list[dict] = []
        steps = 0
        device = next(self.module.parameters()).device  # the learner's, when it is shared
        for _ in range(n):
            if max_steps is not None and steps >= max_steps:
                break
            if self._obs is None:
                self._obs, _ = self.env.reset(seed=self._seed if self._first_reset else None)
                self._first_reset = False
            obs = torch.from_numpy(np.asarray(self._obs, dtype=np.float32)[None]).to(device)
            a, j = compat.explore(self.module, obs)
            next_obs, _, terminated, truncated, info = self.env.step((a[0].cpu().numpy(), int(j[0])))
            self._obs = None if (terminated or truncated) else next_obs
            infos.append(info)
            n = len(info[SKIP_INFO_KEY])
            steps += n
            self._episode_len += n
            if "tte_episode_return" in info:
                self._log_episode(float(info["tte_episode_return"]), self._episode_len)
                self._episode_len = 0
        self.num_env_steps_sampled_lifetime += steps
        self.metrics.log_value(NUM_ENV_STEPS_SAMPLED, steps, reduce="sum")
        self.metrics.log_value(NUM_ENV_STEPS_SAMPLED_LIFETIME, steps, reduce="lifetime_sum")
        return infos

    def _log_episode(self, ret: float, length: int) -> None:
        """RLlib's usual ``env_runners/*`` episode stats (skip-MDP training episodes, with
        the expert's steps; real env steps for the length), smoothed like RLlib's own."""
        win = max(1, int(np.ceil(self.config.metrics_num_episodes_for_smoothing
                                 / (self.config.num_env_runners or 1))))
        self.metrics.log_value(EPISODE_RETURN_MEAN, ret, window=win)
        self.metrics.log_value(EPISODE_RETURN_MIN, ret, reduce="min", window=win)
        self.metrics.log_value(EPISODE_RETURN_MAX, ret, reduce="max", window=win)
        self.metrics.log_value(EPISODE_LEN_MEAN, length, window=win)
        self.metrics.log_value(NUM_EPISODES, 1, reduce="sum")
        self.metrics.log_value(NUM_EPISODES_LIFETIME, 1, reduce="lifetime_sum")

    def get_metrics(self) -> dict:
        return self.metrics.reduce()

    # -- state: the module's weights and the step counter -------------------------------
    def get_state(self, components: Any = None, *, not_components: Any = None, **kwargs: Any) -> dict:
        state: dict = {NUM_ENV_STEPS_SAMPLED_LIFETIME: self.num_env_steps_sampled_lifetime}
        if self._check_component(COMPONENT_RL_MODULE, components, not_components):
            state[COMPONENT_RL_MODULE] = self.module.get_state(inference_only=True)
            state[WEIGHTS_SEQ_NO] = self._weights_seq_no
        return state

    def set_state(self, state: dict) -> None:
        if COMPONENT_RL_MODULE in state:
            seq_no = state.get(WEIGHTS_SEQ_NO, 0)
            if seq_no == 0 or self._weights_seq_no < seq_no:
                weights = state[COMPONENT_RL_MODULE]
                if isinstance(weights, ray.ObjectRef):
                    weights = ray.get(weights)
                weights = weights.get(DEFAULT_MODULE_ID, weights)
                if weights is not None and not self._shared:  # shared: already the learner's
                    self.module.set_state(weights)
            if seq_no > 0:
                self._weights_seq_no = seq_no
        if NUM_ENV_STEPS_SAMPLED_LIFETIME in state:
            self.num_env_steps_sampled_lifetime = state[NUM_ENV_STEPS_SAMPLED_LIFETIME]

    def get_ctor_args_and_kwargs(self) -> tuple:
        return (), {"config": self.config}

    def get_checkpointable_components(self) -> list:
        # Shared: the module is the learner's, which checkpoints (and restores) it itself.
        return [] if self._shared else [(COMPONENT_RL_MODULE, self.module)]

    def stop(self) -> None:
        if self.env is not None:
            self.env.close()
