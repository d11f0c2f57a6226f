"""``SkipEnvSettings``: everything the skip env of one trial needs, as one typed object.

``build_config`` builds it from the method table (:mod:`tte.algorithms.methods`); RLlib
carries it to every env runner as the only entry of ``env_config`` (:data:`ENV_CONFIG_KEY`),
and :func:`make_skip_env` turns it into a :class:`~tte.algorithms.skip_env.SkipMDPWrapper`.
The β horizon is its own field, independent of how long a run trains.

Pure: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from tte.algorithms.degradation import Degradation, degrade
from tte.algorithms.methods import Method
from tte.algorithms.schedules import make_beta_schedule
from tte.algorithms.skip_env import SkipMDPWrapper

#: The key of RLlib's ``env_config`` that holds the settings.
ENV_CONFIG_KEY = "skip_env"


@dataclass(frozen=True)
class SkipEnvSettings:
    """How one trial's env is built and how its skips are gated.

    ``env``: a short name / gymnasium id (``tte.envs.make``) or ``factory(env_kwargs) -> Env``.
    ``expert``: an object with ``act(obs)`` or a zero-arg factory (None for expert-free modes).
    ``beta_horizon``: T of the β schedule, in real env steps (``β_t = 1(t < T/20)`` for the
    paper's schedule).  ``random_steps``: real steps of uniform random ``(a, j)`` at the start.
    ``expert_timeout_s``, ``expert_failure_fraction``, ``drop_nonfinite_episodes``: how the
    env meets a slow or failing expert and non-finite values
    (:class:`~tte.algorithms.skip_env.SkipMDPWrapper`).  ``residual_scale``: the agent's share
    of the executed action in ``add_to_expert`` mode.  ``degradation``: the expert's (and with
    ``obs_noise`` the training env's) degradation (:mod:`tte.algorithms.degradation`); the
    evaluation env is built without it.  ``share_expert``: whether a pack's members share
    one expert (:func:`tte.algorithms.lockstep.pack_experts`); a single-seed trial has one
    anyway.
    """

    env: str | Callable[..., gym.Env]
    mode: str
    max_skip: int
    beta_schedule: str
    beta_horizon: int
    beta_kwargs: dict[str, Any] = field(default_factory=dict)
    expert: Any = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    random_steps: int = 0
    expert_timeout_s: float | None = None
    expert_failure_fraction: float = 0.05
    drop_nonfinite_episodes: bool = False
    residual_scale: float = 0.3
    degradation: Degradation | None = None
    share_expert: str = "auto"

    @classmethod
    def for_method(cls, method: Method, env: Any, *, expert: Any, max_skip: int,
                   beta_horizon: int, learning_starts: int, beta_schedule: str | None = None,
                   beta_kwargs: dict | None = None, env_kwargs: dict | None = None,
                   degradation: Degradation | None = None, **faults: Any) -> SkipEnvSettings:
        """The settings of ``method`` (a row of the method table) on ``env``; ``faults``:
        ``expert_timeout_s``, ``expert_failure_fraction``, ``drop_nonfinite_episodes`` (and
        ``residual_scale``, ``share_expert``)."""
        if beta_horizon <= 0:
            raise ValueError(f"beta_horizon must be positive, got {beta_horizon}")
        schedule = beta_schedule or method.beta_schedule
        return cls(
            env=env, mode=method.mode,
            max_skip=max_skip if method.uses_skips else 1,
            beta_schedule=schedule,
            beta_kwargs=schedule_kwargs(method, schedule, beta_kwargs),
            beta_horizon=int(beta_horizon),
            expert=expert if method.uses_expert else None,
            env_kwargs=dict(env_kwargs or {}),
            random_steps=0 if method.imitation else int(learning_starts),
            degradation=degradation if method.uses_expert else None,
            **faults,
        )

    def beta(self) -> Callable[[int], float]:
        """The picklable ``t -> β_t`` over real env steps."""
        return make_beta_schedule(self.beta_schedule, self.beta_horizon, **self.beta_kwargs)

    def as_env_config(self) -> dict[str, SkipEnvSettings]:
        """RLlib's ``env_config``: these settings, nothing else."""
        return {ENV_CONFIG_KEY: self}

    @staticmethod
    def from_env_config(env_config: Any) -> SkipEnvSettings:
        """The settings inside RLlib's ``env_config`` (a dict or RLlib's ``EnvContext``)."""
        settings = env_config.get(ENV_CONFIG_KEY) if hasattr(env_config, "get") else None
        if not isinstance(settings, SkipEnvSettings):
            raise TypeError(f"env_config has no SkipEnvSettings under {ENV_CONFIG_KEY!r}: "
                            f"build the config with tte.algorithms.build_config")
        return settings


def actor_critic_of(method: Method, requested: str | None, max_skip: int) -> str:
    """The critic the actor of ``method`` maximises: ``requested`` or the method's, and
    ``separate`` wherever there are no skips (J = 1: no skip critic to learn from)."""
    if not method.uses_skips or max_skip <= 1:
        return "separate"
    return requested or method.actor_critic


def check_preact_penalty(method: Method, weight: float) -> None:
    """``ValueError`` where ``method``'s actor has no loss that ``actor_preact_penalty``
    (``weight`` > 0) adds to: DAgger regresses on labels, residual RL has its own actor loss."""
    if weight > 0 and (method.imitation or method.residual):
        raise ValueError(f"actor_preact_penalty applies to the actor losses of TD3 and the skip "
                         f"critic, not to {method.name}'s actor")


def beta_floor_of(method: Method, beta_schedule: str | None, beta_kwargs: dict | None) -> float | None:
    """The floor of the β schedule ``method`` runs (None: its schedule has none, or it uses no
    expert)."""
    import inspect

    from tte.algorithms.schedules import SCHEDULES

    if not method.uses_expert:
        return None
    schedule = beta_schedule or method.beta_schedule
    floor = inspect.signature(SCHEDULES[schedule]).parameters.get("floor")
    if floor is None:
        return None
    return float(schedule_kwargs(method, schedule, beta_kwargs).get("floor", floor.default))


def schedule_kwargs(method: Method, schedule: str, beta_kwargs: dict | None) -> dict[str, Any]:
    """The parameters of β schedule ``schedule``: ``beta_kwargs`` if given, else the
    method's own where it is the method's schedule (DAgger's floor of 0), else none."""
    if beta_kwargs is not None:
        return dict(beta_kwargs)
    return dict(method.beta_kwargs) if schedule == method.beta_schedule else {}


def default_max_skip(env: Any) -> int:
    """J of §4: 10 on LunarLander, 4 on CartPole and otherwise."""
    name = env if isinstance(env, str) else getattr(env, "__name__", "")
    return 10 if "lunar" in name.lower() else 4


def make_base_env(env: str | Callable[..., gym.Env], env_kwargs: dict | None = None) -> gym.Env:
    """The plain env: a short name / gymnasium id (``tte.envs.make``) or ``factory(env_kwargs)``."""
    import tte.envs  # registers the project's envs

    env_kwargs = dict(env_kwargs or {})
    if callable(env):
        return env(env_kwargs)
    return tte.envs.make(env, **env_kwargs)


def check_env(env: str | Callable[..., gym.Env], env_kwargs: dict | None = None) -> None:
    """Build ``env`` once and check it has what the skip MDP needs (a 1-d ``Box``
    observation and a ``Box`` action space); ``ValueError`` (one line) otherwise."""
    name = env if isinstance(env, str) else getattr(env, "__name__", type(env).__name__)
    try:
        built = make_base_env(env, env_kwargs)
    except Exception as exc:  # noqa: BLE001 - any failure to build is the user's input
        lines = str(exc).strip().splitlines() or [""]
        raise ValueError(f"env {name!r} could not be built: {type(exc).__name__}: "
                         f"{lines[-1]}") from None
    try:
        obs, act = built.observation_space, built.action_space
        if not isinstance(act, gym.spaces.Box):
            raise ValueError(f"env {name!r}: the skip MDP needs a Box action space, got {act}")
        if not (isinstance(obs, gym.spaces.Box) and len(obs.shape) == 1):
            raise ValueError(f"env {name!r}: the learner needs a 1-d Box observation space, "
                             f"got {obs}")
    finally:
        built.close()


def make_skip_env(settings: SkipEnvSettings | Any) -> SkipMDPWrapper:
    """The base env inside the skip-MDP wrapper, the expert and env degraded by the
    settings' ``degradation``; takes the settings or an ``env_config``."""
    if not isinstance(settings, SkipEnvSettings):
        settings = SkipEnvSettings.from_env_config(settings)
    expert, env = degrade(settings.expert, make_base_env(settings.env, settings.env_kwargs),
                          settings.degradation)
    return SkipMDPWrapper(
        env,
        expert=expert,
        mode=settings.mode,
        max_skip=settings.max_skip,
        beta=settings.beta(),
        random_steps=settings.random_steps,
        expert_timeout_s=settings.expert_timeout_s,
        expert_failure_fraction=settings.expert_failure_fraction,
        drop_nonfinite_episodes=settings.drop_nonfinite_episodes,
        residual_scale=settings.residual_scale,
    )


def make_noisy_eval_env(settings: SkipEnvSettings) -> gym.Env | None:
    """The noisy env of an ``obs_noise`` trial, for a second evaluation beside the clean one
    (the same ``std_o`` warm-up and noise seed as training); None for any other trial."""
    d = settings.degradation
    if d is None or d.kind != "obs_noise":
        return None
    return degrade(settings.expert, make_base_env(settings.env, settings.env_kwargs), d)[1]
