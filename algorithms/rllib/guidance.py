"""The expert's part in the algorithm's loop for the guided methods (JSRL, IBRL, residual RL).

:class:`ExpertGuidance` is what ``TTE`` asks, at five points, for whatever the method row
says (through the config: ``jump_start``, ``expert_target``, ``evaluate_with_expert``):

- ``sync``, before sampling: measure ``H0`` once (JSRL: ``jsrl_expert_episodes`` episodes
  of the expert as it trains, degraded where the trial degrades it, on the training env) and
  give every env runner's skip env its expert horizon (the curriculum's ``h``, or ``H0`` to
  draw ``h`` from per episode);
- ``deployed_policy``: the policy the reported evaluation runs: the agent alone, or, for a
  method that needs the expert at deployment, residual RL's ``clip(expert + scale · π)``
  with the clean expert;
- ``curriculum_step``, every ``jsrl_eval_interval`` real steps (its own cadence, see
  ``next_curriculum_step``): JSRL evaluates the combined policy at the current ``h`` as it
  trains (the trial's expert and training env) and feeds the advancement rule;
- ``after_evaluation``: IBRL evaluates its hybrid with the clean expert (an evaluation key of
  its own, ``eval_hybrid_return_mean``, archived as the record's ``eval_hybrid`` curve);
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

from tte.algorithms.degradation import clean_expert, degrade, resolve
from tte.algorithms.evaluation import evaluate_policy
from tte.algorithms.ibrl import HybridPolicy
from tte.algorithms.jsrl import ExpertFirst, JumpStartCurriculum, mean_episode_length
from tte.algorithms.residual import ResidualPolicy
from tte.algorithms.rllib import compat
from tte.algorithms.settings import make_base_env
from tte.algorithms.skip_env import SkipMDPWrapper, unit_action_env
from tte.algorithms.unit_expert import UnitExpert


def _set_guide(steps: int, random: bool, env_runner: Any) -> None:
    """``set_guide`` on the skip env of an env runner (ours: its env; RLlib's: each sub-env)."""
    env = getattr(env_runner, "env", None)
    for e in (getattr(env, "envs", None) or [env]) if env is not None else []:
        while e is not None and not isinstance(e, SkipMDPWrapper):
            e = getattr(e, "env", None)
        if e is not None:
            e.set_guide(steps, random)


def _reseed_noise(env: gym.Env, seed: Any) -> None:
    """Restart the observation noise of ``env`` (an ``obs_noise`` cell's training env) from
    ``seed``; other envs are left as they are."""
    from tte.experts.degrade import NoisyObservation

    while env is not None:
        if isinstance(env, NoisyObservation):
            env.reseed(seed)
            return
        env = getattr(env, "env", None)


class ExpertGuidance:
    """The guided methods' additions to one ``TTE`` algorithm (inactive for the others:
    every hook is then a no-op and ``deployed_policy`` the agent itself)."""

    def __init__(self, config: Any, eval_env: gym.Env, eval_seed: int,
                 settings: Any = None) -> None:
        self.config = config
        #: the trial's ``SkipEnvSettings`` (a pack member's: its degradation drawn from its seed)
        self.settings = settings if settings is not None else config.skip_env_settings
        self.jump_start: str | None = getattr(config, "jump_start", None)
        self.hybrid = bool(getattr(config, "expert_target", False))
        self.with_expert = bool(getattr(config, "evaluate_with_expert", False))
        self.eval_env, self.eval_seed = eval_env, eval_seed
        self.horizon: float | None = None  # H0, real env steps (JSRL)
        self.curriculum: JumpStartCurriculum | None = None
        self.combined_evaluations = 0  # JSRL: evaluations of the combined policy so far
        self._curriculum_due = int(getattr(config, "jsrl_eval_interval", 1))  # real steps
        self._expert: UnitExpert | None = None
        self._trained: tuple[UnitExpert, gym.Env] | None = None
        self._metrics: dict[str, float] = {}

    @property
    def active(self) -> bool:
        return bool(self.jump_start or self.hybrid or self.with_expert)

    def _unit(self, expert: Any) -> UnitExpert:
        settings = self.settings
        base = make_base_env(settings.env, settings.env_kwargs)
        box = base.action_space
        base.close()
        return UnitExpert(resolve(expert), box.low, box.high)

    @property
    def expert(self) -> UnitExpert:
        """The trial's clean expert in [-1, 1] units, the one deployment uses (built on first
        use; a ``mismatch`` cell's is the MPC of the env's own model)."""
        if self._expert is None:
            settings = self.settings
            self._expert = self._unit(clean_expert(settings.expert, settings.degradation))
        return self._expert

    @property
    def trained(self) -> tuple[UnitExpert, gym.Env]:
        """``(expert, env)`` as the trial trains: its expert (degraded by the trial's
        degradation) in [-1, 1] units and the training env (noisy for ``obs_noise``), taking
        actions in [-1, 1]."""
        if self._trained is None:
            settings = self.settings
            expert, env = degrade(settings.expert, make_base_env(settings.env, settings.env_kwargs),
                                  settings.degradation)
            self._trained = (self._unit(expert), unit_action_env(env))
        return self._trained

    # -- hooks ---------------------------------------------------------------------
    def sync(self, algo: Any) -> None:
        """Give every env runner the current expert horizon (JSRL); measures H0 first."""
        if not self.jump_start:
            return
        self.measure_horizon()
        self._push(algo)

    def measure_horizon(self) -> None:
        """JSRL: measure H0 (once) and start the curriculum at it."""
        if self.horizon is None:
            expert, env = self.trained
            self.horizon = mean_episode_length(expert, env, self.config.jsrl_expert_episodes,
                                               self.eval_seed)
            if self.jump_start == "curriculum":
                self.curriculum = JumpStartCurriculum(self.horizon, self.config.jsrl_stages,
                                                      self.config.jsrl_window,
                                                      self.config.jsrl_tolerance)

    def guide(self) -> tuple[int, bool]:
        """``(steps, random)`` for ``SkipMDPWrapper.set_guide``: the curriculum's ``h``, or
        ``H0`` to draw ``h`` from per episode (``jsrl_random``)."""
        if self.curriculum is not None:
            return self.curriculum.guide_steps, False
        return int(round(self.horizon or 0)), True

    def _push(self, algo: Any) -> None:
        steps, random = self.guide()
        algo.env_runner_group.foreach_env_runner(lambda r: _set_guide(steps, random, r))

    def deployed_policy(self, actor: Any) -> Any:
        """What the reported evaluation runs: ``actor`` alone, or with the expert where the
        method needs it at deployment."""
        if self.with_expert:
            return ResidualPolicy(actor, self.expert, self.config.residual_scale)
        return actor

    @property
    def next_curriculum_step(self) -> float:
        """Real env steps at which :meth:`curriculum_step` is next due (JSRL's curriculum:
        ``K, 2K, ...`` with ``K = jsrl_eval_interval``; ``inf`` without a curriculum)."""
        return math.inf if self.curriculum is None else self._curriculum_due

    def curriculum_step(self, algo: Any, actor: Any, real_steps: int) -> None:
        """JSRL, once ``real_steps`` reaches :attr:`next_curriculum_step`: evaluate the
        combined policy and give the next episodes of every env runner the new ``h``
        (:meth:`evaluate_curriculum`)."""
        if self.evaluate_curriculum(actor, real_steps):
            self._push(algo)

    def evaluate_curriculum(self, actor: Any, real_steps: int) -> bool:
        """JSRL, once ``real_steps`` reaches :attr:`next_curriculum_step`: evaluate the
        combined policy at the current ``h`` (the trial's expert for ``h`` steps, then
        ``actor``, on the training env, ``jsrl_eval_episodes`` episodes) and feed the
        advancement rule; True when ``h`` moved (the envs need :meth:`guide` again)."""
        if self.curriculum is None or real_steps < self.next_curriculum_step:
            return False
        interval = self.config.jsrl_eval_interval  # on a fixed grid: K, 2K, ... real steps
        self._curriculum_due = (real_steps // interval + 1) * interval
        self.combined_evaluations += 1
        expert, env = self.trained
        _reseed_noise(env, [self.eval_seed, self.combined_evaluations])  # resumes alike
        h = self.curriculum.guide_steps
        ret = self._mean_return(ExpertFirst(actor, expert, h), env, self.config.jsrl_eval_episodes)
        self._metrics |= {"combined_return_mean": ret, "guide_steps": float(h),
                          "combined_evaluations": float(self.combined_evaluations)}
        moved = self.curriculum.record(ret)
        self._metrics |= {"guide_stage": float(self.curriculum.stage),
                          "next_guide_steps": float(self.curriculum.guide_steps)}
        return moved

    def after_evaluation(self, algo: Any, actor: Any) -> dict[str, float]:
        """The evaluation's extra keys: IBRL's ``eval_hybrid_return_mean``, the hybrid's
        return with the clean expert on the evaluation's episodes; ``{}`` otherwise."""
        learner = compat.local_learner(algo.learner_group) if self.hybrid else None
        if learner is None:  # the target critic lives with a local learner only
            return {}
        return self.hybrid_evaluation(actor, learner.module[DEFAULT_MODULE_ID].unwrapped().target_q)

    def hybrid_evaluation(self, actor: Any, target_q: Any) -> dict[str, float]:
        """IBRL: ``{"eval_hybrid_return_mean": ...}``, the hybrid of ``actor`` and the clean
        expert chosen by ``target_q`` (a twin critic, ``ibrl.TwinQ``) on the evaluation's
        episodes; ``{}`` for the other methods."""
        if not self.hybrid:
            return {}
        return {"eval_hybrid_return_mean": self._mean_return(
            HybridPolicy(actor, target_q, self.expert), self.eval_env, self.config.eval_episodes)}

    def _mean_return(self, policy: Any, env: gym.Env, episodes: int) -> float:
        returns = evaluate_policy(policy, env, episodes, self.eval_seed,
                                  self.settings.drop_nonfinite_episodes)
        kept = returns[~np.isnan(returns)]
        return float(kept.mean()) if kept.size else math.nan

    def metrics(self) -> dict[str, float]:
        """Extra ``result["tte"]`` keys: ``expert_horizon`` (H0), ``guide_steps`` (h of the
        last combined evaluation), ``guide_stage``, ``next_guide_steps``,
        ``combined_return_mean``, ``combined_evaluations`` (JSRL)."""
        extra = dict(self._metrics)
        if self.horizon is not None:
            extra["expert_horizon"] = self.horizon
        return extra

    # -- checkpoints -----------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"horizon": self.horizon, "metrics": dict(self._metrics),
                "combined_evaluations": self.combined_evaluations,
                "curriculum_due": self._curriculum_due,
                "curriculum": self.curriculum.get_state() if self.curriculum else None}

    def set_state(self, state: dict[str, Any] | None) -> None:
        if not state:
            return
        self.horizon, self._metrics = state["horizon"], dict(state["metrics"])
        self.combined_evaluations = int(state.get("combined_evaluations", 0))
        self._curriculum_due = int(state.get("curriculum_due", self._curriculum_due))
        if state["curriculum"] is not None:
            self.curriculum = JumpStartCurriculum(0.0, self.config.jsrl_stages,
                                                  self.config.jsrl_window, self.config.jsrl_tolerance)
            self.curriculum.set_state(state["curriculum"])
