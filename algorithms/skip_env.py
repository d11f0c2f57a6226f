"""The skip MDP (eq. 1-2) as a gymnasium wrapper, plus the TempoRL, TD3 and DAgger modes.

Action space ``Tuple(Box(-1, 1, (d,)), Discrete(J))``; the skip length is ``j = action[1] + 1``.

Modes:
- ``expert``: execute ``a``, then ``j - 1`` expert actions (the paper's method). At every
  decision ``α_t ~ Bern(β_t)`` and ``α_t = 0`` forces ``j = 1`` (§3.3).
- ``repeat``: TempoRL, execute ``a`` ``j`` times.
- ``none``: TD3, ``j = 1``.
- ``mix`` (DAgger): ``j = 1``; with probability ``β_t`` the expert's action is executed instead of
  the agent's, and the expert's action is recorded as a label for every visited state.
- ``jump_start`` (JSRL): ``j = 1``; the expert acts for the first ``h`` real steps of every
  episode (``set_guide``: a fixed ``h`` or one drawn per episode), then the agent.
- ``propose`` (IBRL): ``j = 1``; the agent's and the expert's actions are both proposed and
  ``proposal_scorer(obs, proposals [2, k]) -> index`` (the env runner's target critic)
  picks the one executed.
- ``add_to_expert`` (residual RL): ``j = 1``; executes ``clip(expert(s) + residual_scale · a, -1, 1)``.

``propose`` and ``add_to_expert`` record ``expert(s)`` and ``expert(s')`` of every step
(``SkipTransitions.expert_act`` / ``next_expert_act``): one expert query per real step, as
the answer at ``s'`` is the proposal at the next step, plus one at the last state of a
truncated episode (a terminated one needs none: its target does not bootstrap).

A skip stops early on termination or truncation.  The returned reward is the plain
(undiscounted) sum, so RLlib's episode return stays the true return; everything the learner
needs (the inner 1-step transitions) travels in ``info[SKIP_INFO_KEY]`` as
:class:`SkipTransitions`.

Faults at the boundary: the expert is asked through a
:class:`~tte.algorithms.expert_calls.GuardedExpert` (a time budget; an exception, a timeout
or an answer that is not a finite action of the right shape is a counted fallback that ends
the skip).  A non-finite observation or reward from the env raises
:class:`~tte.algorithms.faults.NonFiniteEnvError` naming the env and the step, or, with
``drop_nonfinite_episodes``, ends that episode there (its bad step is not recorded; counted).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np

from tte.algorithms.expert_calls import REASONS, GuardedExpert, expert_name
from tte.algorithms.faults import (
    ExpertFailed,
    NonFiniteEnvError,
    env_label,
    is_finite,
    one_line,
    show,
)
from tte.algorithms.jsrl import draw_guide_steps
from tte.algorithms.methods import MODES
from tte.algorithms.residual import residual_action
from tte.algorithms.unit_expert import to_unit

_T = TypeVar("_T")
#: The ``info`` key of every step's :class:`SkipTransitions`.
SKIP_INFO_KEY = "tte_skip"
MAX_DROPS_IN_A_ROW = 100  # dropped episodes without one valid step between: an error
#: Modes whose every step may be the expert's (j = 1 throughout).
GUIDED_MODES = ("jump_start", "propose", "add_to_expert")
#: Modes that record ``expert(s)`` and ``expert(s')`` of every step.
RECORDING_MODES = ("propose", "add_to_expert")
#: A generator that yields the observations ``[obs_dim]`` the expert is asked at, is sent
#: the answers (in [-1, 1], or None: a fallback) and returns ``T``.
ExpertAsks = Generator[np.ndarray, "np.ndarray | None", _T]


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
    """``[n]`` bool: the expert chose that step's action (residual RL: the expert's answer is part
    of it)."""
    labels: np.ndarray | None = None
    """DAgger only, ``[n, act_dim]`` float32: the expert's action in each state (NaN where
    the expert was unavailable); None in the other modes."""
    expert_act: np.ndarray | None = None
    """``propose`` / ``add_to_expert`` only, ``[n, act_dim]`` float32: ``expert(s)`` in [-1, 1]
    (NaN where unavailable); None in the other modes."""
    next_expert_act: np.ndarray | None = None
    """``propose`` / ``add_to_expert`` only, ``[n, act_dim]``: ``expert(s')`` (NaN where
    unavailable; zeros after a termination, where no target bootstraps)."""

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
        expert_timeout_s, expert_failure_fraction: the expert's time budget per call and
            the share of failed calls that stops the trial (:class:`GuardedExpert`).
        drop_nonfinite_episodes: end an episode at a non-finite observation or reward
            (counted) instead of raising :class:`NonFiniteEnvError`.
        residual_scale: the agent's share of the executed action in ``add_to_expert`` mode.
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
        expert_timeout_s: float | None = None,
        expert_failure_fraction: float = 0.05,
        drop_nonfinite_episodes: bool = False,
        residual_scale: float = 0.3,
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
        if mode in ("none", "mix", *GUIDED_MODES):
            max_skip = 1
        if mode in ("expert", "mix", *GUIDED_MODES) and expert is None:
            raise ValueError(f"mode {mode!r} needs an expert")
        self.mode = mode
        self.max_skip = int(max_skip)
        self.beta = beta or (lambda t: 1.0)
        self.random_steps = int(random_steps)
        self._expert_or_factory = expert
        self._expert: Any = None
        self._guard: GuardedExpert | None = None
        self.reset_expert = True  # False: an expert shared with other envs (lockstep)
        self._guard_settings = {"timeout_s": expert_timeout_s,
                                "failure_fraction": expert_failure_fraction}
        self._reported = dict.fromkeys(REASONS, 0)  # fallbacks already put in an info
        self.drop_nonfinite_episodes = bool(drop_nonfinite_episodes)
        self.dropped_episodes = 0  # episodes ended at a non-finite value (drop mode)
        self._drops_in_a_row = 0
        self._episode_steps = 0
        self._rng = np.random.default_rng(seed)
        self.residual_scale = float(residual_scale)
        self.guide_steps, self.guide_random = 0, False  # jump_start: h, or H0 to draw from
        self._episode_guide = 0  # h of the running episode
        self.proposal_scorer: Callable[[np.ndarray, np.ndarray], int] | None = None
        self._cached: tuple[bool, np.ndarray | None] = (False, None)  # expert at self._obs
        self.action_space = gym.spaces.Tuple(
            (gym.spaces.Box(-1.0, 1.0, box.shape, np.float32), gym.spaces.Discrete(self.max_skip))
        )
        self.real_steps = 0  # real env steps, global when the algorithm syncs it in
        self._obs: np.ndarray | None = None
        self._episode_return = 0.0

    # -- the expert ---------------------------------------------------------------
    @property
    def expert(self) -> Any:
        """The expert, built from its factory on first use (in this process)."""
        if self._expert is None and self._expert_or_factory is not None:
            e = self._expert_or_factory
            try:
                self._expert = e if hasattr(e, "act") else e()
            except Exception as exc:  # a fault of the trial's expert: one line, not retried
                raise ExpertFailed(f"expert {expert_name(e)!r} could not be built: "
                                   f"{one_line(exc)}") from exc
        return self._expert

    @property
    def built_expert(self) -> Any:
        """The expert object if there is one yet (given as an object, or built), else None."""
        e = self._expert_or_factory
        return self._expert if self._expert is not None else (e if hasattr(e, "act") else None)

    @property
    def guarded_expert(self) -> GuardedExpert:
        """The expert behind its time budget and answer check (built on first use)."""
        if self._guard is None:
            self._guard = GuardedExpert(self.expert, self._low.shape, **self._guard_settings)
        return self._guard

    @property
    def expert_fallbacks(self) -> int:
        """Expert calls that fell back (any reason), since this env was built."""
        return self._guard.total if self._guard is not None else 0

    def expert_stats(self) -> dict[str, float]:
        """The expert's median latency (ms) and fallback rate over its recent calls (NaN
        before the first)."""
        if self._guard is None:
            return {"latency_ms": math.nan, "fallback_rate": math.nan}
        return self._guard.stats()

    def _new_fallbacks(self) -> dict[str, int]:
        """Fallbacks by reason since the last call."""
        counts = self._guard.counts if self._guard is not None else self._reported
        new = {k: n - self._reported[k] for k, n in counts.items() if n != self._reported[k]}
        self._reported = dict(counts)
        return new

    def _expert_action(self, obs: np.ndarray) -> np.ndarray | None:
        """The expert's action in [-1, 1], or None: a fallback (counted by the guard)."""
        return self.agent_units(self.guarded_expert.act(obs))

    def agent_units(self, a: np.ndarray | None) -> np.ndarray | None:
        """A checked expert action (env units) in the agent's [-1, 1]; None stays None."""
        if a is None:
            return None
        if self._rescaled:  # env units -> [-1, 1]
            return to_unit(a, self._low, self._high)
        return np.clip(a, -1.0, 1.0)

    def settle_expert(self, answer: Any, exc: BaseException | None, timed_out: bool,
                      latency_s: float | None = None) -> np.ndarray | None:
        """This env's row of a batched expert call (:mod:`tte.algorithms.lockstep`) as
        :meth:`_expert_action` would have returned it: checked and counted by this env's
        guard, in [-1, 1], or None (a fallback)."""
        return self.agent_units(self.guarded_expert.settle(answer, exc, timed_out, latency_s))

    # -- the guided modes (JSRL, IBRL, residual RL) ----------------------------------
    def set_guide(self, steps: int, random: bool = False) -> None:
        """``jump_start``: the expert acts for the first ``steps`` real steps of each episode
        from the next reset on, or, with ``random``, for ``h ~ U{0, ..., steps - 1}`` drawn
        per episode."""
        self.guide_steps, self.guide_random = int(steps), bool(random)

    def _expert_here(self, s: np.ndarray) -> ExpertAsks[np.ndarray | None]:
        """``expert(s)`` at the current state, asked once (cached from the previous step)."""
        known, a = self._cached
        return a if known else (yield s)

    def _guided_action(self, a0: np.ndarray, s: np.ndarray
                       ) -> ExpertAsks[tuple[np.ndarray, bool, np.ndarray | None]]:
        """``(executed action, by the expert, expert(s) or None)`` of a guided mode."""
        if self.mode == "jump_start":
            a = (yield s) if self._episode_steps < self._episode_guide else None
            return (a0, False, None) if a is None else (a, True, None)
        e = yield from self._expert_here(s)
        if e is None:  # unavailable: the agent's own action (not recorded: no expert(s))
            return a0, False, None
        if self.mode == "add_to_expert":
            return residual_action(e, a0, self.residual_scale), True, e
        if self.proposal_scorer is None:
            raise RuntimeError("mode 'propose' needs a proposal_scorer (TTEEnvRunner sets it)")
        chosen = self.proposal_scorer(s, np.stack([a0, e]))
        return (e, True, e) if chosen == 1 else (a0, False, e)

    def _expert_next(self, s2: np.ndarray, terminated: bool) -> ExpertAsks[np.ndarray]:
        """``expert(s')``, cached as the next step's ``expert(s)`` (zeros after a
        termination: nothing bootstraps there; NaN where unavailable)."""
        if terminated:
            self._cached = (False, None)
            return np.zeros(self._low.shape, np.float32)
        a = yield s2
        self._cached = (True, a)
        return a if a is not None else np.full(self._low.shape, np.nan, np.float32)

    # -- gymnasium API ------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        while not is_finite(obs):  # drop mode: count it and try another episode
            self._nonfinite(obs, 0.0, "on reset")
            obs, info = self.env.reset(options=options)
        if self._guard is not None:
            self._guard.reset(expert=self.reset_expert)
        self._obs = obs
        self._episode_return = 0.0
        self._episode_steps = 0
        self._cached = (False, None)
        self._episode_guide = (draw_guide_steps(self._rng, self.guide_steps) if self.guide_random
                               else self.guide_steps)
        return obs, info

    def _nonfinite(self, obs: Any, reward: float, where: str) -> None:
        """Raise :class:`NonFiniteEnvError`, or in drop mode count a dropped episode."""
        what = f"observation {show(obs)}" if not is_finite(obs) else f"reward {show(reward)}"
        if not self.drop_nonfinite_episodes:
            raise NonFiniteEnvError(f"env {env_label(self.env)} returned a non-finite {what} "
                                    f"{where}; set drop_nonfinite_episodes=true to drop such "
                                    "episodes instead")
        self.dropped_episodes += 1
        self._drops_in_a_row += 1
        if self._drops_in_a_row > MAX_DROPS_IN_A_ROW:
            raise NonFiniteEnvError(f"env {env_label(self.env)} returned non-finite values in "
                                    f"{self._drops_in_a_row} episodes in a row without one "
                                    f"valid step; the last: {what} {where}")

    def close(self) -> None:
        if self._guard is not None:
            self._guard.close()
        super().close()

    def step(self, action):
        """One skip decision ``(a, j - 1)``: :meth:`stepping`, its expert asks answered one
        by one by this env's guarded expert."""
        steps = self.stepping(action)
        try:
            obs = next(steps)
            while True:
                obs = steps.send(self._expert_action(obs))
        except StopIteration as done:
            return done.value

    def stepping(self, action) -> ExpertAsks[tuple]:
        """:meth:`step` as a generator: it yields each observation ``[obs_dim]`` the expert
        is asked at and takes back the answer, in [-1, 1] or None (a fallback), as
        :meth:`_expert_action` returns it; it returns what :meth:`step` returns.  Several
        envs stepped in lockstep answer their asks in one batch
        (:meth:`tte.algorithms.lockstep.Lockstep.step`)."""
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
        here_l, there_l = [], []  # expert(s), expert(s') (recording modes)
        s = self._obs
        terminated = truncated = dropped = False
        info: dict = {}
        for k in range(j):
            a, by_expert, here = a0, False, None
            if self.mode in GUIDED_MODES:
                a, by_expert, here = yield from self._guided_action(a0, s)
            elif self.mode == "mix":
                label = yield s
                labels.append(label if label is not None else np.full_like(a0, np.nan))
                if label is not None and self._rng.random() < self.beta(self.real_steps):
                    a, by_expert = label, True
            elif k > 0 and self.mode == "expert":
                a = yield s
                if a is None:  # service down or slow: end the skip here (j = k)
                    break
                by_expert = True
            s2, r, terminated, truncated, info = self.env.step(a)
            r = float(r)
            if not (math.isfinite(r) and is_finite(s2)):  # raises, unless drop mode
                self._nonfinite(s2, r, f"at real env step {self.real_steps + 1} (step "
                                       f"{self._episode_steps + 1} of its episode)")
                dropped = truncated = True
                break
            self.real_steps += 1
            self._episode_steps += 1
            self._drops_in_a_row = 0
            obs_l.append(s)
            act_l.append(a)
            rew_l.append(r)
            next_l.append(s2)
            term_l.append(bool(terminated))
            from_expert.append(by_expert)
            if self.mode in RECORDING_MODES:
                nan = np.full(self._low.shape, np.nan, np.float32)
                here_l.append(here if here is not None else nan)
                there_l.append((yield from self._expert_next(s2, bool(terminated))))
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
            expert_act=np.asarray(here_l, np.float32) if here_l else None,
            next_expert_act=np.asarray(there_l, np.float32) if there_l else None,
        )
        out_info = {SKIP_INFO_KEY: inner, "tte_fallbacks": self.expert_fallbacks - fallbacks_before}
        if out_info["tte_fallbacks"]:
            out_info["tte_fallback_reasons"] = self._new_fallbacks()
        if dropped:
            out_info["tte_dropped_episodes"] = 1  # not a training episode: no return
        elif terminated or truncated:
            out_info["tte_episode_return"] = self._episode_return
        for key in ("band", "lower", "upper"):  # pass through what plots may need
            if key in info:
                out_info[key] = info[key]
        return s, ret, bool(terminated), bool(truncated), out_info
