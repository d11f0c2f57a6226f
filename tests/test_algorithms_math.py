"""Exact checks of the paper's maths: eq. (1), (2), (4), Lemma 1, sub-skips, TD3 target, β."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tte.algorithms.schedules import SCHEDULES, make_beta_schedule
from tte.algorithms.skip_math import (
    skip_return,
    skip_target_critic,
    skip_target_eq4,
    smoothed_target_action,
    subskip_transitions,
    subskips,
    td3_target,
    terminal_subskips,
)
from tte.algorithms.tabular import q_value_iteration, skip_mdp, skip_q_value_iteration


def random_mdp(S: int, A: int, seed: int):
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(S, A))
    expert = rng.random((S, A))
    expert /= expert.sum(axis=1, keepdims=True)
    return P, R, expert


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lemma1_on_random_tabular_mdp(seed):
    P, R, expert = random_mdp(6, 3, seed)
    gamma, J = 0.9, 4
    Q = q_value_iteration(P, R, gamma)
    Pbar, Rbar = skip_mdp(P, R, expert, gamma, J)
    Qbar = skip_q_value_iteration(Pbar, Rbar, gamma)
    np.testing.assert_allclose(Qbar[:, :, 0], Q, atol=1e-9)  # eq. (6)
    assert np.all(Qbar <= Q[:, :, None] + 1e-9)  # eq. (5)
    # a stochastic expert is sub-optimal somewhere: some longer skip is strictly worse
    assert np.any(Qbar[:, :, 1:] < Q[:, :, None] - 1e-6)


def test_skip_mdp_kernel_matches_eq1_by_enumeration():
    P, R, expert = random_mdp(3, 2, 7)
    gamma = 0.8
    Pbar, Rbar = skip_mdp(P, R, expert, gamma, 3)
    s, a = 1, 0
    # j = 2 by hand: P(s1|s,a) Σ_a1 π(a1|s1) P(s2|s1,a1)
    p2 = np.zeros(3)
    r2 = R[s, a]
    for s1 in range(3):
        for a1 in range(2):
            p2 += P[s, a, s1] * expert[s1, a1] * P[s1, a1]
            r2 += gamma * P[s, a, s1] * expert[s1, a1] * R[s1, a1]
    np.testing.assert_allclose(Pbar[s, a, 1], p2)
    np.testing.assert_allclose(Rbar[s, a, 1], r2)
    np.testing.assert_allclose(Pbar.sum(axis=-1), 1.0)


def test_skip_return_is_eq2():
    assert skip_return([1.0, 2.0, 3.0], 0.5) == pytest.approx(1 + 0.5 * 2 + 0.25 * 3)
    assert skip_return([], 0.9) == 0.0


def test_subskip_counts_for_j3():
    starts, lengths = subskips(3, max_skip=4)
    assert sorted(zip(starts.tolist(), lengths.tolist(), strict=True)) == [
        (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (2, 1)]
    assert np.sum(lengths == 1) == 3 and np.sum(lengths == 2) == 2 and np.sum(lengths == 3) == 1
    # J caps the lengths
    _, lengths = subskips(5, max_skip=2)
    assert lengths.max() == 2 and len(lengths) == 5 + 4


def test_subskip_transitions_on_a_deterministic_chain_with_early_termination():
    # chain: each step gives reward k+1; the episode terminates on the 3rd inner step,
    # so a requested skip of 4 executed only 3 steps.
    rewards = np.array([1.0, 2.0, 3.0])
    terminated = np.array([False, False, True])
    g = 0.9
    sub = subskip_transitions(rewards, terminated, g, max_skip=4)
    rows = {(int(s), int(m)): (r, d, t, int(e)) for s, m, r, d, t, e in zip(
        sub["start"], sub["length"], sub["ret"], sub["discount"], sub["terminated"], sub["end"], strict=True)}
    assert set(rows) == {(0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (2, 1)}
    r, d, t, e = rows[(0, 3)]
    assert r == pytest.approx(1 + g * 2 + g**2 * 3) and d == pytest.approx(g**3) and t and e == 2
    r, d, t, e = rows[(0, 2)]
    assert r == pytest.approx(1 + g * 2) and d == pytest.approx(g**2) and not t and e == 1
    r, d, t, e = rows[(1, 2)]
    assert r == pytest.approx(2 + g * 3) and t
    assert not rows[(1, 1)][2] and rows[(2, 1)][2]


def test_a_termination_inside_a_skip_also_teaches_the_longer_skips():
    """Hand-built: a skip asked for j = 4 crashed after n = 2 steps (rewards 1, 2), J = 4.
    From step 0 any m in {3, 4} would have crashed there too, from step 1 any m in {2, 3, 4}:
    those rows carry the executed steps' return and landing state, terminal."""
    g = 0.9
    sub = subskip_transitions(np.array([1.0, 2.0]), np.array([False, True]), g, max_skip=4,
                              terminal_rows=True)
    rows = {(int(s), int(m)): (float(r), float(d), bool(t), int(e)) for s, m, r, d, t, e in zip(
        sub["start"], sub["length"], sub["ret"], sub["discount"], sub["terminated"], sub["end"], strict=True)}
    crash_from_0 = (pytest.approx(1 + g * 2), pytest.approx(g**2), True, 1)
    crash_from_1 = (2.0, pytest.approx(g), True, 1)
    assert rows == {(0, 1): (1.0, pytest.approx(g), False, 0), (0, 2): crash_from_0,
                    (1, 1): crash_from_1,
                    (0, 3): crash_from_0, (0, 4): crash_from_0,
                    (1, 2): crash_from_1, (1, 3): crash_from_1, (1, 4): crash_from_1}
    assert terminal_subskips(2, 3)[0].tolist() == [0, 1, 1]
    assert terminal_subskips(2, 3)[1].tolist() == [3, 2, 3]
    # truncation (or a skip an unavailable expert cut short) is not a termination: no rows
    cut = subskip_transitions(np.array([1.0, 2.0]), np.array([False, False]), g, max_skip=4,
                              terminal_rows=True)
    assert sorted(zip(cut["start"].tolist(), cut["length"].tolist(), strict=True)) == [(0, 1), (0, 2), (1, 1)]
    off = subskip_transitions(np.array([1.0, 2.0]), np.array([False, True]), g, max_skip=4)
    assert len(off["start"]) == 3  # the option off: the executed sub-skips only


def test_td3_target_hand_computed():
    reward = torch.tensor([1.0, 0.5, -1.0])
    terminated = torch.tensor([0.0, 1.0, 0.0])
    q1 = torch.tensor([10.0, 3.0, 2.0])
    q2 = torch.tensor([8.0, 5.0, 4.0])
    y = td3_target(reward, terminated, q1, q2, 0.99)
    # min of twins; terminated -> no bootstrap; truncated rows are not terminated
    torch.testing.assert_close(y, torch.tensor([1 + 0.99 * 8, 0.5, -1 + 0.99 * 2]))


def test_target_policy_smoothing_clips_noise_then_action():
    a = torch.tensor([[0.9, -0.2, 0.0]])
    noise = torch.tensor([[0.3, -0.8, 0.1]])
    out = smoothed_target_action(a, noise, noise_clip=0.5)
    torch.testing.assert_close(out, torch.tensor([[1.0, -0.7, 0.1]]))


def test_skip_targets():
    ret = torch.tensor([2.0, 1.0])
    disc = torch.tensor([0.9**3, 0.9])
    term = torch.tensor([0.0, 1.0])
    next_qbar = torch.tensor([[1.0, 5.0, 3.0], [7.0, 7.0, 7.0]])
    torch.testing.assert_close(skip_target_eq4(ret, disc, term, next_qbar), torch.tensor([2 + 0.9**3 * 5, 1.0]))
    torch.testing.assert_close(skip_target_critic(ret, disc, term, torch.tensor([4.0, 9.0])),
                               torch.tensor([2 + 0.9**3 * 4, 1.0]))


def test_beta_schedules():
    T = 1000
    paper = make_beta_schedule("paper", T, floor=0.05)
    assert paper(0) == 1.0 and paper(49) == 1.0 and paper(50) == 0.05 and paper(999) == 0.05
    assert make_beta_schedule("paper", T)(50) == 0.05  # the default floor
    assert make_beta_schedule("constant", T)(500) == 1.0
    assert make_beta_schedule("constant", T, value=0.0)(0) == 0.0
    lin = make_beta_schedule("linear", T, floor=0.0)
    assert lin(0) == 1.0 and lin(250) == pytest.approx(0.75) and lin(2000) == 0.0
    exp = make_beta_schedule("exponential", T, half_life=0.1, floor=0.0)
    assert exp(100) == pytest.approx(0.5) and exp(200) == pytest.approx(0.25)
    sin = make_beta_schedule("sinusoidal", T, periods=2, decay=False, floor=0.0)
    assert sin(0) == pytest.approx(1.0) and sin(250) == pytest.approx(0.0, abs=1e-12)
    assert sin(500) == pytest.approx(1.0)
    # the shapes share the paper's floor unless told otherwise
    assert make_beta_schedule("linear", T)(2000) == 0.05
    assert make_beta_schedule("exponential", T, half_life=0.1)(700) == 0.05  # 2^-7 < 0.05
    assert make_beta_schedule("exponential", T, half_life=0.1)(200) == pytest.approx(0.25)
    assert make_beta_schedule("sinusoidal", T, periods=2, decay=False)(250) == 0.05
    assert make_beta_schedule("linear", T, floor=0.2)(900) == 0.2
    sind = make_beta_schedule("sinusoidal", T, periods=2)
    assert sind(500) == pytest.approx(0.5)
    for name in SCHEDULES:
        f = make_beta_schedule(name, T)
        assert all(0.0 <= f(t) <= 1.0 for t in range(0, 2000, 37)), name
    with pytest.raises(ValueError, match="unknown beta schedule"):
        make_beta_schedule("cosine", T)
    assert math.isclose(make_beta_schedule("paper", 100)(5), 0.05)


def test_twin_skip_loss_bootstraps_on_max_over_j_of_the_min_over_twins():
    """Eq. (4) with TD3's clipped double-Q, by hand: target twins give Q̄~ = [[1, 5, 3],
    [2, 4, 6]] at s', so max_j' min_k Q̄~_k(s', ·, j') = max(1, 4, 3) = 4."""
    from types import SimpleNamespace

    from tte.algorithms.losses import twin_skip_loss

    class Fixed:  # a twin skip critic with the same [2, J] table in every state
        def __init__(self, table):
            self.table = torch.tensor(table)

        def __call__(self, obs, act):
            return self.table[:, None, :].expand(2, obs.shape[0], -1)

        def pessimistic(self, obs, act):
            return self(obs, act).min(dim=0).values

    m = SimpleNamespace(target_pi=lambda o: torch.zeros(o.shape[0], 1),
                        target_skip_q=Fixed([[1.0, 5.0, 3.0], [2.0, 4.0, 6.0]]),
                        skip_q=Fixed([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]))
    z = torch.zeros(2, 1)
    batch = {"skip_obs": z, "skip_act": z, "skip_next_obs": z, "skip_len": torch.tensor([2, 1]),
             "skip_ret": torch.tensor([2.0, 1.0]), "skip_discount": torch.tensor([0.81, 0.9]),
             "skip_term": torch.tensor([0.0, 1.0])}
    y = torch.tensor([2.0 + 0.81 * 4.0, 1.0])  # the second skip terminated: no bootstrap
    pred = torch.tensor([[1.0, 0.0], [4.0, 3.0]])  # each twin at j = 2 and j = 1
    expected = ((pred[0] - y) ** 2).mean() + ((pred[1] - y) ** 2).mean()
    loss = twin_skip_loss(m, batch, target_noise=0.0, noise_clip=0.5)
    torch.testing.assert_close(loss, expected)
