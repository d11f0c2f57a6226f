"""The expert protocol: anything with ``act`` (and optionally ``act_batch``) and a name.

Every expert acts in its environment's own action space (for both envs of this
project that is ``Box(-1, 1)``).  Shapes: ``act(obs[obs_dim]) -> action[act_dim]`` and
``act_batch(obs[N, obs_dim]) -> actions[N, act_dim]``.

The learner calls ``act`` under a time budget and checks each answer
(:mod:`tte.algorithms.expert_calls`): an exception, a late answer, or one that is not a
finite action of the right shape makes that skip fall back to j = 1 (counted); too many
failures stop the trial.  Optional attributes: ``timeout_s`` (s), the expert's own budget
per call (default 1 s), and ``enforces_timeout = True`` for an expert that bounds its own
calls (raising :class:`ExpertUnavailable` past ``timeout_s``, like the service client);
``shareable = True`` (on the expert or its factory) for an expert whose answers do not
depend on the calls before (stateless, or the service client): a seed pack's members then
share one object and ask it one ``act_batch`` per lockstep inner step
(:mod:`tte.algorithms.lockstep`).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


class ExpertUnavailable(RuntimeError):
    """Raised by an expert (e.g. a remote service) that cannot answer in time.

    The skip-MDP wrapper catches it, ends the current skip (falls back to j = 1) and
    counts the fallback; the episode goes on.
    """


@runtime_checkable
class Expert(Protocol):
    """What the learner needs from an expert."""

    name: str

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One action for one observation, in the env's action space."""
        ...

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``[N, act_dim]`` for observations ``[N, obs_dim]``."""
        ...


class BaseExpert:
    """Convenience base class: subclasses implement ``act``; ``act_batch`` loops over it."""

    name: str = "expert"

    def act(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        return np.stack([np.asarray(self.act(o), dtype=np.float32) for o in obs])

    def reset(self) -> None:
        """Forget per-episode state (warm starts). Optional; default does nothing."""

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Stable-Baselines3-style alias: ``(action, state)``."""
        return np.asarray(self.act(obs), dtype=np.float32), None


def act_batch(expert: object, obs: np.ndarray) -> np.ndarray:
    """Call ``expert.act_batch`` if it has one, else loop over ``expert.act``."""
    fn = getattr(expert, "act_batch", None)
    if fn is not None:
        return np.asarray(fn(np.asarray(obs)), dtype=np.float32)
    return np.stack([np.asarray(expert.act(o), dtype=np.float32) for o in np.asarray(obs)])
