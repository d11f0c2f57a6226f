"""Jump-Start RL (Uchendu et al. 2022): the expert acts for the first ``h`` real steps of an
episode, the agent for the rest; ``h`` shrinks as the agent keeps the return.

- :class:`JumpStartCurriculum`: ``h`` through ``linspace(H0, 0, n)``, advancing a stage when
  the mean of the last ``window`` evaluations of the combined policy at the current ``h`` (a
  full window of them) is within ``tolerance`` of the best such mean so far.
- :func:`draw_guide_steps`: the random-switching variant, ``h ~ U{0, ..., H0 - 1}`` per episode.
- :func:`mean_episode_length`: ``H0``, the expert's mean episode length (real env steps).
- :class:`ExpertFirst`: the combined policy as an evaluation policy.

The transitions of both phases go into one replay buffer and TD3's targets are unchanged;
the agent alone is what the reported evaluation measures (the deployment rule).

Pure: importing it needs neither Ray nor RLlib.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import torch


class JumpStartCurriculum:
    """The horizon curriculum: ``h_i = round(linspace(H0, 0, stages)[i])`` real env steps.

    Args:
        horizon: ``H0``, the expert's mean episode length (real env steps).
        stages: ``n``, stages from ``H0`` down to 0 (at least 2).
        window: evaluations at the current ``h`` averaged by the rule (the last ones); a
            stage is held until it has had that many.
        tolerance: advance when ``mean >= best - tolerance · |best|`` (for positive returns
            that is ``mean >= (1 - tolerance) · best``; the absolute value keeps the rule as
            strict for negative returns).
    """

    def __init__(self, horizon: float, stages: int = 10, window: int = 5,
                 tolerance: float = 0.05) -> None:
        if not (math.isfinite(horizon) and horizon >= 0):
            raise ValueError(f"the expert's horizon H0 must be >= 0 steps, got {horizon!r}")
        if stages < 2 or window < 1 or not 0.0 <= tolerance < 1.0:
            raise ValueError(f"bad curriculum: stages={stages} (>= 2), window={window} (>= 1), "
                             f"tolerance={tolerance} (in [0, 1))")
        self.horizons = np.rint(np.linspace(horizon, 0.0, stages)).astype(int)
        self.window, self.tolerance = int(window), float(tolerance)
        self.stage = 0
        self.returns: list[float] = []  # evaluations at the current stage, oldest first
        self.best = -math.inf

    @property
    def guide_steps(self) -> int:
        """``h`` of the current stage: real steps the expert acts at the start of an episode."""
        return int(self.horizons[self.stage])

    @property
    def done(self) -> bool:
        """The last stage (``h = 0``, the agent alone) is reached."""
        return self.stage == len(self.horizons) - 1

    def record(self, combined_return: float) -> bool:
        """Add one evaluation of the combined policy at the current ``h``; returns whether
        the curriculum advanced to the next stage.  The rule is applied once the stage has had
        ``window`` evaluations (a NaN evaluation is ignored); the best mean is over full
        windows."""
        if math.isnan(combined_return):
            return False
        self.returns = (self.returns + [float(combined_return)])[-self.window:]
        if len(self.returns) < self.window:
            return False
        mean = float(np.mean(self.returns))
        self.best = max(self.best, mean)
        if self.done or mean < self.best - self.tolerance * abs(self.best):
            return False
        self.stage += 1
        self.returns = []
        return True

    def get_state(self) -> dict[str, Any]:
        return {"horizons": self.horizons.tolist(), "stage": self.stage,
                "returns": list(self.returns), "best": self.best}

    def set_state(self, state: dict[str, Any]) -> None:
        self.horizons = np.asarray(state["horizons"], int)
        self.stage, self.returns, self.best = state["stage"], list(state["returns"]), state["best"]


def draw_guide_steps(rng: np.random.Generator, horizon: int) -> int:
    """``h ~ U{0, ..., horizon - 1}`` (0 when ``horizon <= 1``): one episode's expert steps."""
    return int(rng.integers(0, horizon)) if horizon > 1 else 0


def mean_episode_length(expert: Any, env: gym.Env, episodes: int, seed: int) -> float:
    """``H0``: the mean length (real env steps) of ``episodes`` episodes of ``expert`` alone on
    ``env`` (the expert acting in the env's own action space), reset with ``seed + i``."""
    lengths = []
    for i in range(episodes):
        if callable(getattr(expert, "reset", None)):
            expert.reset()
        obs, _ = env.reset(seed=seed + i)
        steps, done = 0, False
        while not done:
            obs, _, terminated, truncated, _ = env.step(expert.act(obs))
            steps, done = steps + 1, bool(terminated or truncated)
        lengths.append(steps)
    return float(np.mean(lengths))


class ExpertFirst:
    """The combined policy of an evaluation episode: ``expert`` (a
    :class:`~tte.algorithms.unit_expert.UnitExpert`) for the first ``guide_steps`` steps,
    then ``agent``; ``obs [1, d] -> action [1, k]`` in ``[-1, 1]``.  ``reset_episode`` (called
    by :func:`~tte.algorithms.evaluation.evaluate_episodes`) restarts the count."""

    def __init__(self, agent: torch.nn.Module, expert: Any, guide_steps: int) -> None:
        self.agent, self.expert, self.guide_steps = agent, expert, int(guide_steps)
        self.steps = 0

    def reset_episode(self) -> None:
        self.steps = 0
        self.expert.reset()

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        self.steps += 1
        if self.steps <= self.guide_steps:
            return torch.as_tensor(self.expert.act(obs[0].numpy()))[None]
        return self.agent(obs)
