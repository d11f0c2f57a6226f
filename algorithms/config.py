"""``TTEConfig``: RLlib's config builder for the skip-MDP learner, and ``build_config``.

Defaults are Table 2 of the paper: batch 256, γ 0.99, τ 0.005, exploration noise 0.1,
learning starts 1000, target noise 0.2, noise clip 0.5, policy delay 2, Adam 3e-4
(0.9, 0.999), replay 1e6, 400-300 ReLU nets, one gradient update per real env step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig, NotProvided
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.tune.registry import register_env

from tte.algorithms.schedules import SCHEDULES, make_beta_schedule
from tte.algorithms.skip_env import SkipMDPWrapper

SKIP_ENV = "tte-skip-mdp"

#: method -> how it uses the skip MDP (§4 of the paper).
METHODS: dict[str, dict[str, Any]] = {
    "ours": {"mode": "expert", "beta_schedule": "paper", "skip_target": "eq4"},
    "ours_o": {"mode": "expert", "beta_schedule": "constant", "beta_kwargs": {"value": 1.0}, "skip_target": "eq4"},
    "temporl": {"mode": "repeat", "skip_target": "critic"},
    "td3": {"mode": "none"},
    "dagger": {"mode": "dagger", "beta_schedule": "paper", "beta_kwargs": {"offset": 0.0}, "imitation": True},
}
USES_EXPERT = {"ours", "ours_o", "dagger"}


def default_max_skip(env: Any) -> int:
    """J of §4: 4 on CartPole, 10 on LunarLander, 4 otherwise."""
    name = env if isinstance(env, str) else getattr(env, "__name__", "")
    return 10 if "lunar" in name.lower() else 4


def make_base_env(env: str | Callable[..., gym.Env], env_kwargs: dict | None = None) -> gym.Env:
    """The plain env: a short name / gymnasium id (``gym.make``) or ``factory(env_kwargs)``."""
    import tte.envs  # registers the project's envs

    env_kwargs = dict(env_kwargs or {})
    if callable(env):
        return env(env_kwargs)
    return tte.envs.make(env, **env_kwargs)


def make_skip_env(env_config: dict) -> SkipMDPWrapper:
    """RLlib env creator: the base env inside the skip-MDP wrapper (see ``TTEConfig``)."""
    c = dict(env_config)
    return SkipMDPWrapper(
        make_base_env(c["env"], c.get("env_kwargs")),
        expert=c.get("expert"),
        mode=c["mode"],
        max_skip=c["max_skip"],
        beta=c.get("beta"),
        random_steps=c.get("random_steps", 0),
    )


register_env(SKIP_ENV, make_skip_env)


class TTEConfig(AlgorithmConfig):
    """Config of the :class:`~tte.algorithms.algorithm.TTE` algorithm (builder style)."""

    def __init__(self, algo_class: type | None = None) -> None:
        from tte.algorithms.algorithm import TTE

        super().__init__(algo_class=algo_class or TTE)
        # Table 2
        self.gamma = 0.99
        self.tau = 0.005
        self.actor_lr = 3e-4
        self.critic_lr = 3e-4
        self.lr = None
        self.adam_betas = (0.9, 0.999)
        self.policy_delay = 2
        self.target_noise = 0.2
        self.noise_clip = 0.5
        self.train_batch_size_per_learner = 256
        self.learning_starts = 1000
        self.buffer_capacity = 1_000_000
        self.updates_per_step = 1.0
        # the method
        self.skip_target = "eq4"  # or "critic" (TempoRL's bootstrap)
        self.imitation = False  # DAgger: regress the actor on expert labels
        # iteration / evaluation, in real env steps
        self.steps_per_iteration = 1000
        self.eval_interval = 5000
        self.eval_episodes = 5
        self.torch_num_threads = 1
        self.fused_adam = True  # one fused kernel per optimizer step (same maths as Adam)
        self.bf16_autocast = False  # bf16 matmuls in the losses (AMX CPUs); off: fp32 as the paper
        self.compile_losses = False  # torch.compile the three losses (~30-50 s at start-up)
        # RLlib plumbing: one CPU per trial, the skip env's own lean EnvRunner
        from tte.algorithms.env_runner import TTEEnvRunner

        self.env_runner_cls = TTEEnvRunner
        self.num_env_runners = 0
        self.rollout_fragment_length = 1  # skip decisions per sample() (build_config: sample_chunk)
        self.min_sample_timesteps_per_iteration = 0
        self.min_time_s_per_iteration = 0
        self.min_train_timesteps_per_iteration = 0

    def training(
        self,
        *,
        tau: float = NotProvided,
        actor_lr: float = NotProvided,
        critic_lr: float = NotProvided,
        adam_betas: tuple[float, float] = NotProvided,
        policy_delay: int = NotProvided,
        target_noise: float = NotProvided,
        noise_clip: float = NotProvided,
        learning_starts: int = NotProvided,
        buffer_capacity: int = NotProvided,
        updates_per_step: float = NotProvided,
        skip_target: str = NotProvided,
        imitation: bool = NotProvided,
        steps_per_iteration: int = NotProvided,
        eval_interval: int = NotProvided,
        eval_episodes: int = NotProvided,
        torch_num_threads: int = NotProvided,
        fused_adam: bool = NotProvided,
        bf16_autocast: bool = NotProvided,
        compile_losses: bool = NotProvided,
        **kwargs: Any,
    ) -> TTEConfig:
        super().training(**kwargs)
        for key, value in locals().items():
            if key not in ("self", "kwargs", "__class__") and value is not NotProvided:
                setattr(self, key, value)
        return self

    def get_default_rl_module_spec(self) -> RLModuleSpec:
        from tte.algorithms.rl_module import TTETorchRLModule

        return RLModuleSpec(module_class=TTETorchRLModule)

    def get_default_learner_class(self) -> type:
        from tte.algorithms.learner import TTETorchLearner

        return TTETorchLearner

    def validate(self) -> None:
        super().validate()
        if self.skip_target not in ("eq4", "critic"):
            raise ValueError(f"skip_target must be 'eq4' or 'critic', got {self.skip_target!r}")
        from tte.algorithms.env_runner import TTEEnvRunner

        if self.env_runner_cls is TTEEnvRunner and self.num_envs_per_env_runner != 1:
            raise ValueError("TTEEnvRunner steps one env: use num_env_runners for more, not "
                             "num_envs_per_env_runner")
        if self.evaluation_interval:
            raise ValueError("RLlib's evaluation_interval is not used: the algorithm evaluates the "
                             "policy alone every eval_interval real env steps")


def build_config(
    method: str,
    env: str | Callable[..., gym.Env],
    expert: Any = None,
    *,
    seed: int = 0,
    total_steps: int = 100_000,
    beta_schedule: str | None = None,
    beta_kwargs: dict | None = None,
    max_skip: int | None = None,
    eval_interval: int = 5000,
    eval_episodes: int = 5,
    steps_per_iteration: int = 1000,
    env_kwargs: dict | None = None,
    hidden: tuple[int, ...] = (400, 300),
    exploration_noise: float = 0.1,
    skip_epsilon: float = 0.1,
    sample_chunk: int = 8,
    **overrides: Any,
) -> TTEConfig:
    """A ready ``TTEConfig`` for ``method`` on ``env`` with ``expert`` (see docs/interfaces.md).

    ``expert``: an expert name (``tte.experts.make``), an object with ``act``, or a picklable
    zero-arg factory returning one.  ``sample_chunk``: skip decisions sampled per round of
    updates (1 = update after every decision; the default 8 amortises RLlib's per-call
    overhead, measured in ``make bench``, and keeps one gradient update per real env step).  ``overrides`` go to ``config.training(...)``.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    spec = METHODS[method]
    if method in USES_EXPERT and expert is None:
        raise ValueError(f"method {method!r} needs an expert")
    if isinstance(expert, str):
        from tte.experts import ExpertFactory, names

        if expert not in names():
            raise ValueError(f"unknown expert {expert!r}; known: {', '.join(names())}")
        expert = ExpertFactory(expert)
    schedule = beta_schedule or spec.get("beta_schedule", "constant")
    if schedule not in SCHEDULES:
        raise ValueError(f"unknown beta schedule {schedule!r}; known: {', '.join(SCHEDULES)}")
    kwargs = beta_kwargs if beta_kwargs is not None else spec.get("beta_kwargs", {})
    J = max_skip if max_skip is not None else default_max_skip(env)
    learning_starts = overrides.get("learning_starts", 1000)

    config = (
        TTEConfig()
        .environment(
            SKIP_ENV,
            env_config={
                "env": env,
                "env_kwargs": dict(env_kwargs or {}),
                "expert": expert if spec["mode"] in ("expert", "dagger") else None,
                "mode": spec["mode"],
                "max_skip": 1 if spec["mode"] in ("none", "dagger") else J,
                "beta": make_beta_schedule(schedule, total_steps, **kwargs),
                "random_steps": 0 if spec.get("imitation") else learning_starts,
                # recorded for trackers; not used by the env
                "method": method,
                "beta_schedule": schedule,
                "beta_kwargs": dict(kwargs),
                "total_steps": total_steps,
            },
        )
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=sample_chunk)
        .learners(num_learners=0)
        .rl_module(model_config={"hidden": tuple(hidden), "exploration_noise": exploration_noise,
                                 "skip_epsilon": skip_epsilon})
        .debugging(seed=seed)
        .training(**({
            "skip_target": spec.get("skip_target", "eq4"),
            "imitation": spec.get("imitation", False),
            "eval_interval": eval_interval,
            "eval_episodes": eval_episodes,
            "steps_per_iteration": steps_per_iteration,
        } | overrides))
    )
    return config


def training_keys() -> set[str]:
    """The learner settings an override may set: ``TTEConfig.training``'s own and the two
    RLlib ones the learner reads (``gamma``, ``train_batch_size_per_learner``), less what
    the method (``imitation``) and the sweep's evaluation cadence set."""
    import inspect

    own = {n for n, p in inspect.signature(TTEConfig.training).parameters.items()
           if p.kind is p.KEYWORD_ONLY}
    set_elsewhere = {"imitation", "eval_interval", "eval_episodes", "steps_per_iteration"}
    return (own | {"gamma", "train_batch_size_per_learner"}) - set_elsewhere
