"""The skip MDP (eq. 1-2) as a gymnasium wrapper, plus the TempoRL, TD3 and DAgger modes.

Action space ``Tuple(Box(-1, 1, (d,)), Discrete(J))``; the skip length is ``j = action[1] + 1``.

Modes:
- ``expert``: execute ``a``, then ``j - 1`` expert actions (the paper's method). At every
  decision ``α_t ~ Bern(β_t)`` and ``α_t = 0`` forces ``j = 1`` (§3.3).
- ``repeat``: TempoRL, execute ``a`` ``j`` times.
- ``none``: TD3, ``j = 1``.
- ``mix`` (DAgger): ``j = 1``; with probability ``β_t`` the expert's action is executed instead of
  the agent's, and the expert's action is recorded as a label for every visited state.

A skip stops early on termination or truncation.  The returned reward is the plain
(undiscounted) sum, so RLlib's episode return stays the true return; everything the learner
needs (the inner 1-step transitions) travels in ``info[SKIP_INFO_KEY]`` as
:class:`SkipTransitions`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from tte.algorithms.methods import MODES
from tte.experts.base import ExpertUnavailable

#: The ``info`` key of every step's :class:`SkipTransitions`.
SKIP_INFO_KEY = "tte_skip"


@dataclass(frozen=True)
class SkipTransitions:
    """The ``n`` real env steps one skip decision executed (``n <= j``: a skip ends early on
    termination, truncation or an unavailable expert), as 1-step transitions.

    Actions are in the agent's ``[-1, 1]`` box.  One object, not a dict of arrays:
    gymnasium's vector-env info merge pre-allocates arrays shaped like the first sub-env's
    values and breaks on differing skip lengths, while an object goes into an object array
    whole (tested).
    """

    obs: np.ndarray
    """``[n, obs_dim]`` float32: the state before each inner step."""
    act: np.ndarray
    """``[n, act_dim]`` float32: the executed action (the agent's first, then the expert's
    or the repeated one)."""
    rew: np.ndarray
    """``[n]`` float32: the env's reward of each step."""
    next_obs: np.ndarray
    """``[n, obs_dim]`` float32: the state after each step."""
    term: np.ndarray
    """``[n]`` bool: the step terminated the episode (not a truncation)."""
    by_expert: np.ndarray
    """``[n]`` bool: the expert chose that step's action."""
    labels: np.ndarray | None = None
    """DAgger only, ``[n, act_dim]`` float32: the expert's action in each state (NaN where
    the expert was unavailable); None in the other modes."""

    def __len__(self) -> int:
        return len(self.rew)


def unit_action_env(env: gym.Env) -> gym.Env:
    """``env`` with its ``Box`` actions rescaled to ``[-1, 1]`` (unchanged if already so)."""
    box = env.action_space
    if np.all(box.low == -1.0) and np.all(box.high == 1.0):
        return env
    return gym.wrappers.RescaleAction(env, -1.0, 1.0)


class SkipMDPWrapper(gym.Wrapper):
    """Turns an env with a ``Box`` action space into the skip MDP of the paper.

    Args:
        env: the base env; its actions are rescaled to ``[-1, 1]`` if they are not already
            (agent actions and recorded transitions live in ``[-1, 1]``).
        expert: an object with ``act(obs)`` answering in the env's own action space (needed
            by the ``expert`` and ``mix`` modes), or a zero-arg factory returning one (called
            lazily, inside the env-runner process).
        mode: one of :data:`MODES`.
        max_skip: ``J``.
        beta: ``t -> β_t`` over real env steps; default constant 1.
        random_steps: real steps of uniform random ``(a, j)`` at the start (TD3's warm-up).
        seed: seeds the wrapper's own RNG (α draws, warm-up actions).
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        expert: Any = None,
        mode: str = "expert",
        max_skip: int = 4,
        beta: Callable[[int], float] | None = None,
        random_steps: int = 0,
        seed: int | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown skip mode {mode!r}; known: {', '.join(MODES)}")
        if not isinstance(env.action_space, gym.spaces.Box):
            raise ValueError(f"the skip MDP needs a Box action space, got {env.action_space}")
        box = env.action_space
        self._low, self._high = box.low.astype(np.float32), box.high.astype(np.float32)
        unit = unit_action_env(env)  # the agent acts in [-1, 1]; the expert in the env's own space
        self._rescaled = unit is not env
        super().__init__(unit)
        if mode in ("none", "mix"):
            max_skip = 1
        if mode in ("expert", "mix") and expert is None:
            raise ValueError(f"mode {mode!r} needs an expert")
        self.mode = mode
        self.max_skip = int(max_skip)
        self.beta = beta or (lambda t: 1.0)
        self.random_steps = int(random_steps)
        self._expert_or_factory = expert
        self._expert: Any = None
        self._rng = np.random.default_rng(seed)
        self.action_space = gym.spaces.Tuple(
            (gym.spaces.Box(-1.0, 1.0, box.shape, np.float32), gym.spaces.Discrete(self.max_skip))
        )
        self.real_steps = 0  # real env steps, global when the algorithm syncs it in
        self.expert_fallbacks = 0  # expert calls that raised ExpertUnavailable
        self._obs: np.ndarray | None = None
        self._episode_return = 0.0

    # -- the expert ---------------------------------------------------------------
    @property
    def expert(self) -> Any:
        """The expert, built from its factory on first use (in this process)."""
        if self._expert is None and self._expert_or_factory is not None:
            e = self._expert_or_factory
            self._expert = e if hasattr(e, "act") else e()
        return self._expert

    def _expert_action(self, obs: np.ndarray) -> np.ndarray | None:
        """The expert's action, or None (counted) when the expert is unavailable."""
        try:
            a = np.asarray(self.expert.act(obs), dtype=np.float32).reshape(self.action_space[0].shape)
        except ExpertUnavailable:
            self.expert_fallbacks += 1
            return None
        if self._rescaled:  # env units -> [-1, 1]
            a = 2.0 * (a - self._low) / (self._high - self._low) - 1.0
        return np.clip(a, -1.0, 1.0)

    # -- gymnasium API ------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        if self._expert is not None and hasattr(self._expert, "reset"):
            self._expert.reset()
        self._obs = obs
        self._episode_return = 0.0
        return obs, info

    def step(self, action):
        a0 = np.asarray(action[0], dtype=np.float32).reshape(self.action_space[0].shape)
        j = int(action[1]) + 1
        fallbacks_before = self.expert_fallbacks
        if self.real_steps < self.random_steps:  # uniform warm-up over (a, j)
            a0 = self._rng.uniform(-1.0, 1.0, a0.shape).astype(np.float32)
            j = int(self._rng.integers(1, self.max_skip + 1))
        if self.mode == "none":
            j = 1
        if self.mode == "expert" and self._rng.random() >= self.beta(self.real_steps):
            j = 1  # α_t = 0: this decision may not use the expert

        obs_l, act_l, rew_l, next_l, term_l, from_expert, labels = [], [], [], [], [], [], []
        s = self._obs
        terminated = truncated = False
        info: dict = {}
        for k in range(j):
            a, by_expert = a0, False
            if self.mode == "mix":
                label = self._expert_action(s)
                labels.append(label if label is not None else np.full_like(a0, np.nan))
                if label is not None and self._rng.random() < self.beta(self.real_steps):
                    a, by_expert = label, True
            elif k > 0 and self.mode == "expert":
                a = self._expert_action(s)
                if a is None:  # service down or slow: end the skip here (j = k)
                    break
                by_expert = True
            s2, r, terminated, truncated, info = self.env.step(a)
            self.real_steps += 1
            obs_l.append(s)
            act_l.append(a)
            rew_l.append(float(r))
            next_l.append(s2)
            term_l.append(bool(terminated))
            from_expert.append(by_expert)
            s = s2
            if terminated or truncated:
                break

        self._obs = s
        ret = float(np.sum(rew_l))
        self._episode_return += ret
        inner = SkipTransitions(
            obs=np.asarray(obs_l, np.float32),
            act=np.asarray(act_l, np.float32),
            rew=np.asarray(rew_l, np.float32),
            next_obs=np.asarray(next_l, np.float32),
            term=np.asarray(term_l, bool),
            by_expert=np.asarray(from_expert, bool),
            labels=np.asarray(labels, np.float32) if labels else None,
        )
        out_info = {SKIP_INFO_KEY: inner, "tte_fallbacks": self.expert_fallbacks - fallbacks_before}
        if terminated or truncated:
            out_info["tte_episode_return"] = self._episode_return
        for key in ("band", "lower", "upper"):  # pass through what plots may need
            if key in info:
                out_info[key] = info[key]
        return s, ret, bool(terminated), bool(truncated), out_info
