"""The expert's part in the algorithm's loop for the guided methods (JSRL, IBRL, residual RL).

:class:`ExpertGuidance` is what ``TTE`` asks, at four points, for whatever the method row
says (through the config: ``jump_start``, ``expert_target``, ``evaluate_with_expert``):

- ``sync``, before sampling: measure ``H0`` once (JSRL: ``jsrl_expert_episodes`` expert
  episodes on the evaluation env) and give every env runner's skip env its expert horizon
  (the curriculum's ``h``, or ``H0`` to draw ``h`` from per episode);
- ``deployed_policy``: the policy the reported evaluation runs: the agent alone, or, for a
  method that needs the expert at deployment, residual RL's ``clip(expert + scale · π)``;
- ``after_evaluation``: JSRL evaluates the combined policy at the current ``h`` and feeds
  the curriculum's advancement rule; IBRL evaluates its hybrid (an extra metric);
- ``metrics`` / ``get_state`` / ``set_state``: the extra ``result["tte"]`` keys and the
  checkpointed curriculum.

The maths is in :mod:`tte.algorithms.jsrl`, :mod:`tte.algorithms.ibrl` and
:mod:`tte.algorithms.residual`.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.core import DEFAULT_MODULE_ID

from tte.algorithms.evaluation import evaluate_policy
from tte.algorithms.ibrl import HybridPolicy
from tte.algorithms.jsrl import ExpertFirst, JumpStartCurriculum, mean_episode_length
from tte.algorithms.residual import ResidualPolicy
from tte.algorithms.rllib import compat
from tte.algorithms.settings import make_base_env
from tte.algorithms.skip_env import SkipMDPWrapper
from tte.algorithms.unit_expert import UnitExpert


def _set_guide(steps: int, random: bool, env_runner: Any) -> None:
    """``set_guide`` on the skip env of an env runner (ours: its env; RLlib's: each sub-env)."""
    env = getattr(env_runner, "env", None)
    for e in (getattr(env, "envs", None) or [env]) if env is not None else []:
        while e is not None and not isinstance(e, SkipMDPWrapper):
            e = getattr(e, "env", None)
        if e is not None:
            e.set_guide(steps, random)


class ExpertGuidance:
    """The guided methods' additions to one ``TTE`` algorithm (inactive for the others:
    every hook is then a no-op and ``deployed_policy`` the agent itself)."""

    def __init__(self, config: Any, eval_env: gym.Env, eval_seed: int) -> None:
        self.config = config
        self.jump_start: str | None = getattr(config, "jump_start", None)
        self.hybrid = bool(getattr(config, "expert_target", False))
        self.with_expert = bool(getattr(config, "evaluate_with_expert", False))
        self.eval_env, self.eval_seed = eval_env, eval_seed
        self.horizon: float | None = None  # H0, real env steps (JSRL)
        self.curriculum: JumpStartCurriculum | None = None
        self._expert: UnitExpert | None = None
        self._metrics: dict[str, float] = {}

    @property
    def active(self) -> bool:
        return bool(self.jump_start or self.hybrid or self.with_expert)

    @property
    def expert(self) -> UnitExpert:
        """The trial's expert in [-1, 1] units (built from its factory on first use)."""
        if self._expert is None:
            settings = self.config.skip_env_settings
            e = settings.expert
            e = e if hasattr(e, "act") else e()
            base = make_base_env(settings.env, settings.env_kwargs)
            box = base.action_space
            base.close()
            self._expert = UnitExpert(e, box.low, box.high)
        return self._expert

    # -- hooks ---------------------------------------------------------------------
    def sync(self, algo: Any) -> None:
        """Give every env runner the current expert horizon (JSRL); measures H0 first."""
        if not self.jump_start:
            return
        if self.horizon is None:
            settings = self.config.skip_env_settings
            env = make_base_env(settings.env, settings.env_kwargs)
            try:
                self.horizon = mean_episode_length(self.expert.expert, env,
                                                   self.config.jsrl_expert_episodes, self.eval_seed)
            finally:
                env.close()
            if self.jump_start == "curriculum":
                self.curriculum = JumpStartCurriculum(self.horizon, self.config.jsrl_stages,
                                                      self.config.jsrl_window,
                                                      self.config.jsrl_tolerance)
        self._push(algo)

    def _push(self, algo: Any) -> None:
        if self.curriculum is not None:
            steps, random = self.curriculum.guide_steps, False
        else:
            steps, random = int(round(self.horizon or 0)), True
        algo.env_runner_group.foreach_env_runner(lambda r: _set_guide(steps, random, r))

    def deployed_policy(self, actor: Any) -> Any:
        """What the reported evaluation runs: ``actor`` alone, or with the expert where the
        method needs it at deployment."""
        if self.with_expert:
            return ResidualPolicy(actor, self.expert, self.config.residual_scale)
        return actor

    def after_evaluation(self, algo: Any, actor: Any) -> None:
        """JSRL: the combined policy at the current ``h`` feeds the curriculum (and the next
        episodes get the new ``h``); IBRL: the hybrid's return."""
        if self.curriculum is not None:
            h = self.curriculum.guide_steps
            ret = self._mean_return(ExpertFirst(actor, self.expert, h))
            self._metrics |= {"combined_return_mean": ret, "guide_steps": float(h)}
            if self.curriculum.record(ret):
                self._push(algo)
            self._metrics |= {"guide_stage": float(self.curriculum.stage),
                              "next_guide_steps": float(self.curriculum.guide_steps)}
        if self.hybrid:
            learner = compat.local_learner(algo.learner_group)
            if learner is not None:  # the target critic lives with a local learner only
                m = learner.module[DEFAULT_MODULE_ID].unwrapped()
                self._metrics["hybrid_return_mean"] = self._mean_return(
                    HybridPolicy(actor, m.target_q, self.expert))

    def _mean_return(self, policy: Any) -> float:
        returns = evaluate_policy(policy, self.eval_env, self.config.eval_episodes,
                                  self.eval_seed, self.config.skip_env_settings.drop_nonfinite_episodes)
        kept = returns[~np.isnan(returns)]
        return float(kept.mean()) if kept.size else math.nan

    def metrics(self) -> dict[str, float]:
        """Extra ``result["tte"]`` keys: ``expert_horizon`` (H0), ``guide_steps`` (h of the
        last evaluation), ``guide_stage``, ``next_guide_steps``, ``combined_return_mean``
        (JSRL); ``hybrid_return_mean`` (IBRL)."""
        extra = dict(self._metrics)
        if self.horizon is not None:
            extra["expert_horizon"] = self.horizon
        return extra

    # -- checkpoints -----------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "metrics": dict(self._metrics),
                "curriculum": self.curriculum.get_state() if self.curriculum else None}

    def set_state(self, state: dict[str, Any] | None) -> None:
        if not state:
            return
        self.horizon, self._metrics = state["horizon"], dict(state["metrics"])
        if state["curriculum"] is not None:
            self.curriculum = JumpStartCurriculum(0.0, self.config.jsrl_stages,
                                                  self.config.jsrl_window, self.config.jsrl_tolerance)
            self.curriculum.set_state(state["curriculum"])
