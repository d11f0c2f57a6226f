"""``TTEConfig``: RLlib's config builder for the skip-MDP learner.

The defaults are Table 2 of the paper (:data:`tte.algorithms.defaults.TABLE2`); the skip env
of a trial is described by one :class:`~tte.algorithms.settings.SkipEnvSettings` in
``env_config``.  ``tte.algorithms.build_config`` fills both in from the method table.
"""

from __future__ import annotations

from typing import Any

from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.tune.registry import register_env

from tte.algorithms.defaults import TABLE2
from tte.algorithms.methods import ACTOR_CRITICS, SKIP_TARGETS
from tte.algorithms.rllib.env_runner import TTEEnvRunner
from tte.algorithms.rllib.learner import TTETorchLearner
from tte.algorithms.rllib.rl_module import TTETorchRLModule
from tte.algorithms.settings import SkipEnvSettings, make_skip_env

#: RLlib's name of the skip env (its creator takes the ``env_config`` of SkipEnvSettings).
SKIP_ENV = "tte-skip-mdp"
register_env(SKIP_ENV, make_skip_env)

#: The learner's own settings (``config.training(...)``), beyond RLlib's ``gamma`` and
#: ``train_batch_size_per_learner``.
LEARNER_SETTINGS = ("tau", "actor_lr", "critic_lr", "adam_betas", "policy_delay", "target_noise",
                    "noise_clip", "learning_starts", "buffer_capacity", "updates_per_step",
                    "skip_target", "actor_critic", "actor_preact_penalty", "terminal_subskips", "imitation",
                    "steps_per_iteration", "eval_interval",
                    "eval_episodes", "torch_num_threads", "fused_adam", "bf16_autocast",
                    "compile_losses", "jsrl_stages", "jsrl_window", "jsrl_tolerance",
                    "jsrl_expert_episodes", "jsrl_eval_interval", "jsrl_eval_episodes",
                    "residual_scale", "jump_start", "expert_target", "evaluate_with_expert")
#: Settings of :data:`LEARNER_SETTINGS` that come from the method's row, not Table 2.
METHOD_SETTINGS = ("skip_target", "actor_critic", "imitation", "jump_start", "expert_target",
                   "evaluate_with_expert", "residual_scale")


class TTEConfig(AlgorithmConfig):
    """Config of the :class:`~tte.algorithms.rllib.algorithm.TTE` algorithm (builder style);
    ``TTE.get_default_config()`` gives one with its algorithm class set."""

    def __init__(self, algo_class: type | None = None) -> None:
        super().__init__(algo_class=algo_class)
        self.gamma = TABLE2.gamma
        self.lr = None
        self.train_batch_size_per_learner = TABLE2.batch_size
        for key in LEARNER_SETTINGS:
            if key not in METHOD_SETTINGS:
                setattr(self, key, getattr(TABLE2, key))
        self.skip_target = "eq4"  # the method's: "eq4" (the paper) or "critic" (TempoRL's)
        self.actor_critic = "separate"  # the method's: "skip" (the paper) or "separate"
        self.imitation = False  # DAgger: regress the actor on expert labels
        self.jump_start = None  # JSRL: "curriculum" or "random" (the row's jump_start)
        self.expert_target = False  # IBRL: the critic's target also bootstraps on expert(s')
        self.evaluate_with_expert = False  # the row's needs_expert_at_deployment
        self.residual_scale = None  # residual RL: the agent's share of the action; None: not
        self.member_seeds: tuple[int, ...] | None = None  # K > 1 seeds: a pack (rllib/pack.py)
        # members per batched forward/backward of a pack's update: 1 ran fastest on a CPU
        # (make bench-pack, one core of an AMD EPYC, Ours on LunarLander, K = 10: 4.6 real
        # steps/s per member in groups of one against 2.9 with all 10 in one batch)
        self.member_group_size = 1
        # where the update runs ("cpu" or "cuda"; build_config's device); envs act on the CPU
        self.learner_device = "cpu"
        # RLlib plumbing: one CPU per trial, the skip env's own lean EnvRunner
        self.env_runner_cls = TTEEnvRunner
        self.num_env_runners = 0
        self.rollout_fragment_length = TABLE2.sample_chunk  # skip decisions per sample()
        self.min_sample_timesteps_per_iteration = 0
        self.min_time_s_per_iteration = 0
        self.min_train_timesteps_per_iteration = 0

    @property
    def records_expert_actions(self) -> bool:
        """The buffer keeps ``expert(s)`` and ``expert(s')`` per row (IBRL, residual RL)."""
        return bool(self.expert_target) or self.residual_scale is not None

    def training(self, **kwargs: Any) -> TTEConfig:
        """RLlib's ``training(...)``, plus the learner's own :data:`LEARNER_SETTINGS`."""
        own = {k: kwargs.pop(k) for k in list(kwargs) if k in (*LEARNER_SETTINGS, "member_seeds", "member_group_size",
                                                                     "learner_device")}
        super().training(**kwargs)
        for key, value in own.items():
            setattr(self, key, value)
        return self

    @property
    def is_pack(self) -> bool:
        """Whether the trial trains K > 1 members (``member_seeds``) in lockstep."""
        return self.member_seeds is not None and len(self.member_seeds) > 1

    @property
    def skip_env_settings(self) -> SkipEnvSettings:
        """The trial's skip-env settings (the one entry of ``env_config``)."""
        return SkipEnvSettings.from_env_config(self.env_config)

    def get_default_rl_module_spec(self) -> RLModuleSpec:
        return RLModuleSpec(module_class=TTETorchRLModule)

    def get_default_learner_class(self) -> type:
        return TTETorchLearner

    def validate(self) -> None:
        super().validate()
        if self.skip_target not in SKIP_TARGETS:
            raise ValueError(f"skip_target must be one of {', '.join(SKIP_TARGETS)}, "
                             f"got {self.skip_target!r}")
        if self.actor_critic not in ACTOR_CRITICS:
            raise ValueError(f"actor_critic must be one of {', '.join(ACTOR_CRITICS)}, "
                             f"got {self.actor_critic!r}")
        if self.actor_critic == "skip" and self.skip_target != "eq4":
            raise ValueError("actor_critic 'skip' learns no 1-step critic for skip_target "
                             f"{self.skip_target!r} to bootstrap on")
        if self.model_config.get("actor_critic", "separate") != self.actor_critic:
            raise ValueError("model_config['actor_critic'] must match actor_critic "
                             "(build_config sets both)")
        if self.env_runner_cls is TTEEnvRunner and self.num_envs_per_env_runner != 1:
            raise ValueError("TTEEnvRunner steps one env: use num_env_runners for more, not "
                             "num_envs_per_env_runner")
        if self.expert_target and (self.num_env_runners or self.env_runner_cls is not TTEEnvRunner):
            raise ValueError("IBRL's choice between the agent's and the expert's action needs the "
                             "learner's target critic: keep num_env_runners=0 and TTEEnvRunner")
        if self.is_pack:
            if len(set(self.member_seeds)) != len(self.member_seeds):
                raise ValueError(f"member_seeds must differ, got {list(self.member_seeds)}")
            if self.bf16_autocast or self.compile_losses or self.num_env_runners or self.num_learners:
                raise ValueError("a pack (member_seeds) runs fp32, uncompiled, with its envs and "
                                 "its learner in the trial's process")
        if self.evaluation_interval:
            raise ValueError("RLlib's evaluation_interval is not used: the algorithm evaluates the "
                             "policy alone every eval_interval real env steps")
