"""CasADi MPC expert: bounds, fallbacks, batching, closed-loop balance, mismatch."""

from __future__ import annotations

import numpy as np
import pytest

import tte.experts
from tte.envs.band_configs import episode_length
from tte.envs.constrained_cartpole import ConstrainedCartPoleEnv
from tte.experts.mpc import MPCExpert, make_mpc, make_mpc_mismatched

BAND = {"speed": 0.9, "amplitude": 0.8, "width": 1.0}


@pytest.fixture(scope="module")
def expert() -> MPCExpert:
    return make_mpc()


@pytest.fixture(scope="module")
def mismatched() -> MPCExpert:
    return make_mpc_mismatched()


def _obs(rng: np.random.Generator) -> np.ndarray:
    c, w, speed = rng.uniform(-0.8, 0.8), rng.uniform(0.5, 2.0), rng.uniform(0.3, 1.5)
    c_dot = rng.uniform(-1, 1) * speed * 0.8
    state = rng.uniform(-0.1, 0.1, 4) + [c, c_dot, 0, 0]
    return np.array([*state, c - w / 2, c + w / 2, c_dot, speed], dtype=np.float32)


def test_registry_names(expert: MPCExpert, mismatched: MPCExpert) -> None:
    assert expert.name == "mpc" and mismatched.name == "mpc_mismatched"
    assert mismatched.options.pole_half_length == 0.3 and expert.options.pole_half_length == 0.5
    assert "mpc" in tte.experts.names()
    strong = tte.experts.make("mpc_mismatched_strong")
    assert strong.name == "mpc_mismatched_strong" and strong.options.pole_half_length == 0.15
    with pytest.raises(ValueError, match="unknown MPC options"):
        MPCExpert(horizn=3)


def test_actions_within_bounds(expert: MPCExpert) -> None:
    rng = np.random.default_rng(0)
    obs = np.stack([_obs(rng) for _ in range(20)])
    obs[0, 2], obs[1, 3], obs[2, 0] = 0.3, -3.0, obs[2, 5] + 0.5  # hard / already-violating states
    expert.reset()
    acts = expert.act_batch(obs)
    assert acts.shape == (20, 1) and acts.dtype == np.float32
    assert np.all(np.isfinite(acts)) and np.all(np.abs(acts) <= 1.0)


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_solver_failure_returns_fallback(expert: MPCExpert, monkeypatch: pytest.MonkeyPatch, mode: str) -> None:
    env = ConstrainedCartPoleEnv(band_configs=[BAND])
    obs, _ = env.reset(seed=0)
    expert.reset()
    a0 = expert.act(obs)  # stores a plan
    obs1, *_ = env.step(a0)

    def broken(w0, o, warm):
        if mode == "raise":
            raise RuntimeError("solver exploded")
        return np.full_like(w0, np.nan), float("nan"), np.full(8, np.nan)

    monkeypatch.setattr(expert, "_solver", broken)
    fb, solves = expert.n_fallbacks, expert.n_solves
    a1 = expert.act(obs1)  # warm: the shifted plan's next input
    assert expert.n_fallbacks == fb + 1 and expert.n_solves == solves + 1
    assert np.all(np.isfinite(a1)) and abs(a1[0]) <= 1.0
    shifted = expert.problem.shift(expert._plans[(expert._ptr - 1) % len(expert._plans)])
    assert a1[0] == pytest.approx(np.clip(shifted[expert.problem.iu[0]], -1, 1), abs=1e-6)
    expert.reset()
    a2 = expert.act(obs1)  # cold: LQR
    assert expert.n_fallbacks == fb + 2
    assert a2[0] == pytest.approx(expert._lqr(obs1.astype(np.float64)), abs=1e-6)
    batch = expert.act_batch(np.stack([obs, obs1]))
    assert batch.shape == (2, 1) and np.all(np.isfinite(batch)) and expert.n_fallbacks == fb + 4


def test_act_batch_agrees_with_act(expert: MPCExpert) -> None:
    configs = [BAND, {"speed": 0.6, "amplitude": 0.5, "width": 1.5}, {"speed": 1.2, "amplitude": 0.3, "width": 1.0}]
    envs = [ConstrainedCartPoleEnv(band_configs=[c]) for c in configs]
    singles = [make_mpc() for _ in envs]
    expert.reset()
    obs = np.stack([e.reset(seed=i)[0] for i, e in enumerate(envs)])
    warm0 = expert.n_warm
    for _ in range(25):
        batch = expert.act_batch(obs)
        one = np.stack([s.act(o) for s, o in zip(singles, obs, strict=True)])
        np.testing.assert_allclose(batch, one, atol=1e-6)
        obs = np.stack([e.step(a)[0] for e, a in zip(envs, batch, strict=True)])
    assert expert.n_warm - warm0 >= 3 * 20  # rows warm-start from their own plans


def test_fast_solver_matches_ipopt_when_converged() -> None:
    env = ConstrainedCartPoleEnv(band_configs=[BAND])
    obs, _ = env.reset(seed=3)
    fast, ipopt = make_mpc(cold_iters=10), make_mpc(solver="ipopt")
    assert fast.act(obs)[0] == pytest.approx(ipopt.act(obs)[0], abs=0.02)


def _episode(expert: MPCExpert, seed: int, band: dict, steps: int) -> int:
    return episode_length(ConstrainedCartPoleEnv(band_configs=[band]), expert, seed, band, steps)


def test_nominal_balances(expert: MPCExpert) -> None:
    fb = expert.n_fallbacks
    for seed in range(3):
        assert _episode(expert, seed, BAND, 200) == 200
    assert expert.n_fallbacks == fb


def test_mismatched_differs(expert: MPCExpert, mismatched: MPCExpert) -> None:
    rng = np.random.default_rng(1)
    obs = np.stack([_obs(rng) for _ in range(5)])
    expert.reset()
    mismatched.reset()
    diff = np.abs(expert.act_batch(obs) - mismatched.act_batch(obs))
    assert diff.max() > 0.05
