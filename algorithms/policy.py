"""``SkipPolicy``: a trained agent's actor π and skip critic Q̄, usable without RLlib.

A small SB3-style API over the two networks the agent acts with
(:mod:`tte.algorithms.networks`); :func:`tte.algorithms.checkpoint.load_policy` builds one
from a checkpoint.

    policy = load_policy(checkpoint_dir)
    action, j = policy.predict(obs)   # obs [B, obs_dim] -> action [B, act_dim] in [-1, 1],
                                      #                    j [B] in 1..J (the skip length)

Deterministic, ``a = π(s)`` and ``j = argmax_j Q̄(s, a, j)`` (the min of the twins for a
twin skip critic; j = 1 without a skip critic),
as the trained RLlib module's inference; with ``deterministic=False`` as its exploration
(Gaussian noise on ``a``, ε-greedy ``j``).  Pure: torch and numpy.
"""

from __future__ import annotations

import numpy as np
import torch

from tte.algorithms.networks import Actor, SkipCritic, TwinSkipCritic


class SkipPolicy:
    """The acting part of a trained agent: ``pi`` (actor) and ``skip_q`` (skip critic or None).

    ``exploration_noise`` (σ of the action noise) and ``skip_epsilon`` (ε of the skip
    choice) apply to ``predict(..., deterministic=False)`` only (Table 2: 0.1 and 0.1).
    """

    def __init__(self, pi: Actor, skip_q: SkipCritic | TwinSkipCritic | None = None,
                 exploration_noise: float = 0.1, skip_epsilon: float = 0.1) -> None:
        self.pi = pi.eval()
        self.skip_q = skip_q.eval() if skip_q is not None else None
        self.exploration_noise = float(exploration_noise)
        self.skip_epsilon = float(skip_epsilon)

    @property
    def max_skip(self) -> int:
        """J: the longest skip the policy chooses (1 without a skip critic)."""
        if self.skip_q is None:
            return 1
        if isinstance(self.skip_q, TwinSkipCritic):
            return int(self.skip_q.weights[-1].shape[-1])
        return int(self.skip_q.net[-1].out_features)

    def predict(self, obs: np.ndarray, deterministic: bool = True,
                rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(action, j)`` for observations ``obs [B, obs_dim]``: ``action [B, act_dim]``
        (float32, in [-1, 1]) and ``j [B]`` (int64, in 1..J).  A single observation
        ``[obs_dim]`` gives ``action [act_dim]`` and a 0-d ``j``.  ``rng`` draws the
        exploration noise (``deterministic=False``; default: a fresh generator)."""
        x = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        single = x.dim() == 1
        if single:
            x = x.unsqueeze(0)
        with torch.no_grad():
            a = self.pi(x)
            if not deterministic:
                rng = rng or np.random.default_rng()
                noise = torch.as_tensor(rng.standard_normal(a.shape), dtype=a.dtype)
                a = (a + self.exploration_noise * noise).clamp(-1.0, 1.0)
            if self.skip_q is None:
                j = torch.zeros(x.shape[0], dtype=torch.long)
            elif isinstance(self.skip_q, TwinSkipCritic):  # as the module acts: min of the twins
                j = self.skip_q.pessimistic(x, a).argmax(dim=-1)
            else:
                j = self.skip_q(x, a).argmax(dim=-1)
        action, j = a.numpy(), j.numpy() + 1
        if not deterministic and self.max_skip > 1:
            explore = rng.random(j.shape) < self.skip_epsilon
            j = np.where(explore, rng.integers(1, self.max_skip + 1, j.shape), j)
        return (action[0], j[0]) if single else (action, j)

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """``π(obs)``, torch in and out (``obs [B, obs_dim]``): the low-level policy alone,
        as :func:`tte.algorithms.evaluation.evaluate_episodes` runs it."""
        with torch.no_grad():
            return self.pi(obs)
