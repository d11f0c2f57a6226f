"""Exact skip MDPs for small tabular problems (eq. 1, 2 and Lemma 1 of the paper).

Shapes: ``S`` states, ``A`` actions, ``J`` skip lengths. ``P[s, a, s']`` is the transition
kernel, ``R[s, a]`` the expected reward, ``expert[s, a]`` the expert's action
probabilities.  Used by the tests to check Lemma 1 exactly.
"""

from __future__ import annotations

import numpy as np


def skip_mdp(
    P: np.ndarray, R: np.ndarray, expert: np.ndarray, gamma: float, max_skip: int
) -> tuple[np.ndarray, np.ndarray]:
    """Build ``P_expert[s, a, j-1, s']`` (eq. 1) and ``R_expert[s, a, j-1]`` (eq. 2, expected).

    Skip ``j``: take ``a``, then ``j - 1`` actions drawn from ``expert``.
    """
    S, A, _ = P.shape
    P_exp = np.einsum("sa,sat->st", expert, P)  # one expert step: [S, S]
    r_exp = np.einsum("sa,sa->s", expert, R)  # expected expert reward: [S]
    Pbar = np.zeros((S, A, max_skip, S))
    Rbar = np.zeros((S, A, max_skip))
    dist = P.copy()  # state distribution after the first action: [S, A, S]
    ret = R.copy()
    for j in range(max_skip):
        Pbar[:, :, j] = dist
        Rbar[:, :, j] = ret
        ret = ret + gamma ** (j + 1) * dist @ r_exp
        dist = dist @ P_exp
    return Pbar, Rbar


def q_value_iteration(
    P: np.ndarray, R: np.ndarray, gamma: float, tol: float = 1e-12, max_iter: int = 100_000
) -> np.ndarray:
    """Optimal ``Q*[s, a]`` of the MDP by value iteration."""
    Q = np.zeros(R.shape)
    for _ in range(max_iter):
        Q_new = R + gamma * P @ Q.max(axis=1)
        if np.max(np.abs(Q_new - Q)) < tol:
            return Q_new
        Q = Q_new
    return Q


def skip_q_value_iteration(
    Pbar: np.ndarray, Rbar: np.ndarray, gamma: float, tol: float = 1e-12, max_iter: int = 100_000
) -> np.ndarray:
    """Optimal ``Q̄*[s, a, j-1]`` of the skip MDP: the discount of skip j is ``γ^j`` (eq. 4)."""
    S, A, J, _ = Pbar.shape
    disc = gamma ** np.arange(1, J + 1)  # [J]
    Q = np.zeros((S, A, J))
    for _ in range(max_iter):
        V = Q.reshape(S, -1).max(axis=1)  # max over (a', j')
        Q_new = Rbar + disc[None, None, :] * (Pbar @ V)
        if np.max(np.abs(Q_new - Q)) < tol:
            return Q_new
        Q = Q_new
    return Q
