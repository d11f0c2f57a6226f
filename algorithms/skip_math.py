"""The skip-MDP maths of the paper as pure functions (eq. 2, eq. 4, sub-skips, TD3 target).

Shapes: ``B`` is a batch, ``J`` the maximum skip length, ``n`` the executed length of one
skip (``n <= J``; shorter when the episode ended inside the skip).
"""

from __future__ import annotations

import numpy as np
import torch


def skip_return(rewards: np.ndarray, gamma: float) -> float:
    """Eq. (2): ``R_expert = Σ_{k=0}^{n-1} γ^k r_k`` for the ``n`` rewards of one skip."""
    rewards = np.asarray(rewards, dtype=np.float64)
    return float(np.sum(gamma ** np.arange(len(rewards)) * rewards))


def subskips(n: int, max_skip: int) -> tuple[np.ndarray, np.ndarray]:
    """Every skip contained in an executed skip of length ``n`` (end of §3.2).

    Returns ``(starts, lengths)``: all pairs with ``0 <= start`` and
    ``1 <= length <= min(max_skip, n - start)``.  For ``n = 3``: three of length 1, two of
    length 2 and one of length 3.
    """
    starts, lengths = [], []
    for i in range(n):
        for m in range(1, min(max_skip, n - i) + 1):
            starts.append(i)
            lengths.append(m)
    return np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)


def subskip_transitions(
    rewards: np.ndarray, terminated: np.ndarray, gamma: float, max_skip: int,
    terminal_rows: bool = False,
) -> dict[str, np.ndarray]:
    """Skip-MDP transitions harvested from one executed skip.

    Args:
        rewards: ``[n]`` rewards of the inner steps.
        terminated: ``[n]`` whether inner step k ended the episode by termination (only the
            last one can be True).
        terminal_rows: when the skip ended by termination, also the skips that would have
            ended there too: from inner step ``i`` every length ``m`` with
            ``n - i < m <= max_skip`` executes the same ``n - i`` steps and the same crash
            (:func:`terminal_subskips`).  Not for truncation or an expert fallback.
    Returns a dict of ``[M]`` arrays: ``start`` (index of the first inner step), ``length``
    (m, the skip length chosen), ``ret`` (``Σ γ^k r`` over the steps it executed),
    ``discount`` (``γ^k`` for the k steps executed), ``terminated`` (at the last step),
    ``end`` (index of the last inner step; its next observation is the landing state).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    n = len(rewards)
    starts, lengths = subskips(n, max_skip)
    executed = lengths
    ended = bool(n) and bool(np.asarray(terminated, dtype=bool)[-1])
    if terminal_rows and ended:
        more_starts, more_lengths = terminal_subskips(n, max_skip)
        starts = np.concatenate([starts, more_starts])
        lengths = np.concatenate([lengths, more_lengths])
        executed = np.concatenate([executed, n - more_starts])
    ret = np.array([skip_return(rewards[i : i + k], gamma) for i, k in zip(starts, executed, strict=True)])
    end = starts + executed - 1
    return {
        "start": starts,
        "length": lengths,
        "ret": ret.astype(np.float32),
        "discount": (gamma**executed).astype(np.float32),
        "terminated": np.asarray(terminated, dtype=bool)[end] if len(end) else np.zeros(0, bool),
        "end": end,
    }


def terminal_subskips(n: int, max_skip: int) -> tuple[np.ndarray, np.ndarray]:
    """The longer skips that a termination after ``n`` inner steps cuts short.

    Returns ``(starts, lengths)``: every pair with ``0 <= start < n`` and
    ``n - start < length <= max_skip``.  For ``n = 2, max_skip = 3``: ``(0, 3)``, ``(1, 2)``,
    ``(1, 3)``.
    """
    starts, lengths = [], []
    for i in range(n):
        for m in range(n - i + 1, max_skip + 1):
            starts.append(i)
            lengths.append(m)
    return np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)


def smoothed_target_action(
    target_action: torch.Tensor, noise: torch.Tensor, noise_clip: float
) -> torch.Tensor:
    """TD3 target policy smoothing: ``clip(a' + clip(ε, -c, c), -1, 1)`` (actions in [-1, 1])."""
    return (target_action + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)


def td3_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q1: torch.Tensor,
    next_q2: torch.Tensor,
    discount: float | torch.Tensor,
) -> torch.Tensor:
    """Clipped double-Q target ``r + γ (1 - terminated) min(Q1', Q2')``, all ``[B]``.

    Truncation (time limit) is *not* termination: it bootstraps.
    """
    return reward + discount * (1.0 - terminated) * torch.minimum(next_q1, next_q2)


def skip_target_eq4(
    skip_ret: torch.Tensor,
    discount: torch.Tensor,
    terminated: torch.Tensor,
    next_qbar: torch.Tensor,
) -> torch.Tensor:
    """Eq. (4) target ``R_expert + γ^j (1 - terminated) max_{j'} Q̄~(s', a', j')``.

    ``next_qbar`` is ``[B, J]``: the target skip critic at ``(s', a' = π~(s'))``; the greedy
    skip policy picks ``j'``.
    """
    return skip_ret + discount * (1.0 - terminated) * next_qbar.max(dim=-1).values


def skip_target_critic(
    skip_ret: torch.Tensor,
    discount: torch.Tensor,
    terminated: torch.Tensor,
    next_q: torch.Tensor,
) -> torch.Tensor:
    """TempoRL's skip target ``R + γ^j (1 - terminated) Q~(s', π~(s'))`` on the 1-step critic."""
    return skip_ret + discount * (1.0 - terminated) * next_q
