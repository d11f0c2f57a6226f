"""``build_config``: a ready ``TTEConfig`` for one method of the method table on one env."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import fields, replace
from typing import Any

import gymnasium as gym

from tte.algorithms import methods
from tte.algorithms.defaults import TABLE2, Hyperparameters
from tte.algorithms.degradation import Degradation
from tte.algorithms.rllib.algorithm import TTE
from tte.algorithms.rllib.config import LEARNER_SETTINGS, SKIP_ENV, TTEConfig
from tte.algorithms.schedules import SCHEDULES
from tte.algorithms.settings import (
    SkipEnvSettings,
    actor_critic_of,
    check_preact_penalty,
    default_max_skip,
)


def build_config(
    method: str,
    env: str | Callable[..., gym.Env],
    expert: Any = None,
    *,
    seed: int = 0,
    beta_horizon: int = 100_000,
    beta_schedule: str | None = None,
    beta_kwargs: dict | None = None,
    max_skip: int | None = None,
    env_kwargs: dict | None = None,
    member_seeds: Sequence[int] | None = None,
    device: str = "cpu",
    degrade: tuple[str, float] | None = None,
    **settings: Any,
) -> TTEConfig:
    """A ready ``TTEConfig`` for ``method`` on ``env`` with ``expert`` (see docs/interfaces.md).

    ``expert``: an expert name (``tte.experts.make``), an object with ``act``, or a picklable
    zero-arg factory returning one.  ``beta_horizon``: T of the β schedule in real env steps
    (independent of how long the run trains).  ``max_skip``: J (default: 10 on LunarLander,
    4 otherwise).  ``degrade``: ``(kind, sigma)`` of the expert's degradation during training
    (:mod:`tte.algorithms.degradation`), drawn from ``seed``.  ``settings``: any field of :class:`~tte.algorithms.defaults.Hyperparameters`
    (Table 2 and the learner's other settings); the rest keep their defaults.
    ``member_seeds``: K seeds for a pack of K members in one trial (``rllib/pack.py``);
    None or one seed is the single-seed trial (one seed: ``seed`` is that seed).
    ``device``: where the update runs, ``"cpu"`` or ``"cuda"`` (refused where torch sees no
    CUDA device); the envs, the replay buffers and the expert stay on the CPU, and each
    learner call moves its minibatches to the device once.  A single-seed trial's learner
    takes one GPU (``num_gpus_per_learner=1``), a pack puts its population there.
    """
    device = check_device(device)
    if member_seeds is not None:
        member_seeds = tuple(int(s) for s in member_seeds)
        if not member_seeds:
            raise ValueError("member_seeds must hold at least one seed")
        seed = member_seeds[0]
        member_seeds = member_seeds if len(member_seeds) > 1 else None
    row = methods.get(method)
    if row.uses_expert and expert is None:
        raise ValueError(f"method {method!r} needs an expert")
    if isinstance(expert, str):
        from tte.experts import ExpertFactory, names

        if expert not in names():
            raise ValueError(f"unknown expert {expert!r}; known: {', '.join(names())}")
        expert = ExpertFactory(expert)
    if beta_schedule is not None and beta_schedule not in SCHEDULES:
        raise ValueError(f"unknown beta schedule {beta_schedule!r}; known: {', '.join(SCHEDULES)}")
    known = {f.name for f in fields(Hyperparameters)}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ValueError(f"unknown learner setting {unknown[0]!r}; known: {', '.join(sorted(known))}")
    degradation = Degradation(degrade[0], degrade[1], int(seed)) if degrade else None
    hp = replace(TABLE2, **settings)
    hp.validate()
    skip_env = SkipEnvSettings.for_method(
        row, env, expert=expert, max_skip=max_skip if max_skip is not None else default_max_skip(env),
        beta_horizon=beta_horizon, learning_starts=hp.learning_starts,
        beta_schedule=beta_schedule, beta_kwargs=beta_kwargs, env_kwargs=env_kwargs,
        degradation=degradation, expert_timeout_s=hp.expert_timeout_s, expert_failure_fraction=hp.expert_failure_fraction,
        drop_nonfinite_episodes=hp.drop_nonfinite_episodes, residual_scale=hp.residual_scale,
        share_expert=hp.share_expert)
    check_preact_penalty(row, hp.actor_preact_penalty)
    actor_critic = actor_critic_of(row, hp.actor_critic, skip_env.max_skip)
    skip_target = hp.skip_target or row.skip_target
    if actor_critic == "skip" and skip_target != "eq4":
        raise ValueError(f"method {method!r}: skip_target {skip_target!r} needs actor_critic "
                         f"'separate' (the 1-step critic it bootstraps on)")
    learner = {k: getattr(hp, k) for k in LEARNER_SETTINGS if hasattr(hp, k)}
    learner |= {"skip_target": skip_target, "actor_critic": actor_critic, "imitation": row.imitation}
    learner |= {"jump_start": row.jump_start, "expert_target": row.expert_target,
                "evaluate_with_expert": row.needs_expert_at_deployment,
                "residual_scale": hp.residual_scale if row.residual else None}
    return (
        TTE.get_default_config()
        .environment(SKIP_ENV, env_config=skip_env.as_env_config())
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1,
                     rollout_fragment_length=hp.sample_chunk)
        .learners(num_learners=0, num_gpus_per_learner=1 if device == "cuda" else 0)
        .rl_module(model_config={"hidden": tuple(hp.hidden),
                                 "exploration_noise": hp.exploration_noise,
                                 "skip_epsilon": hp.skip_epsilon,
                                 "actor_critic": actor_critic,
                                 "zero_actor_output": row.residual})
        .debugging(seed=seed)
        .training(gamma=hp.gamma, train_batch_size_per_learner=hp.batch_size, member_seeds=member_seeds,
                  learner_device=device, **learner,
                  # on a GPU a pack's K members update in one batch (the CPU's default is 1)
                  **({"member_group_size": len(member_seeds)} if device == "cuda" and member_seeds else {}))
    )


def check_device(device: str) -> str:
    """``device`` if the learner can update there (``"cpu"``, or ``"cuda"`` where torch sees a
    CUDA device); ``ValueError`` (one line) otherwise."""
    import torch

    if device not in ("cpu", "cuda"):
        raise ValueError(f"device must be 'cpu' or 'cuda', got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for, but torch sees no CUDA device here "
                         f"(torch {torch.__version__}, torch.cuda.is_available() is False)")
    return device
