"""LunarLander experts: the committed PPO weights and gymnasium's heuristic; the table."""

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.box2d.lunar_lander import heuristic as gym_heuristic

from tte.experts import make
from tte.experts.ppo import WEIGHTS, make_ppo
from tte.experts.table import run_episodes, summarize


def _obs(n=64, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 8)) * np.array([0.5, 0.7, 1.0, 1.0, 0.5, 1.0, 0, 0])
    obs[:, 6:] = rng.integers(0, 2, size=(n, 2))
    return obs.astype(np.float32)


def test_weights_are_small_and_documented():
    assert WEIGHTS.exists() and WEIGHTS.stat().st_size < 1_000_000
    meta = json.loads(WEIGHTS.with_suffix(".json").read_text())
    for key in ("env_steps_total", "wall_time_s", "hyperparameters", "eval_mean_return", "date"):
        assert key in meta


def test_ppo_loads_without_ray():
    code = (
        "import sys; from tte.experts import make; e = make('ppo'); "
        "e.act([0.0] * 8); assert 'ray' not in sys.modules, 'ray imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_ppo_acts_within_bounds():
    expert = make("ppo")
    assert expert.name == "ppo"
    acts = expert.act_batch(_obs() * 20)  # far outside the training distribution
    assert acts.shape == (64, 2) and acts.dtype == np.float32
    assert np.all(np.abs(acts) <= 1.0)
    assert acts.std() > 0  # not a constant policy


def test_ppo_stochastic_differs_and_stays_in_bounds():
    det, sto = make_ppo(), make_ppo(deterministic=False, seed=0)
    obs = _obs()
    a, b = det.act_batch(obs), sto.act_batch(obs)
    assert np.all(np.abs(b) <= 1.0) and not np.array_equal(a, b)


def test_ppo_missing_weights(tmp_path):
    with pytest.raises(FileNotFoundError, match="make expert"):
        make_ppo(tmp_path / "none.pt")


@pytest.mark.parametrize("name", ["ppo", "heuristic"])
def test_act_batch_agrees_with_act(name):
    expert = make(name)
    obs = _obs()
    batch = expert.act_batch(obs)
    single = np.stack([expert.act(o) for o in obs])
    np.testing.assert_allclose(batch, single, atol=1e-6)


def test_heuristic_matches_gymnasium():
    env = gym.make("tte/LunarLander-nowind-v0")
    expert = make("heuristic")
    for o in _obs(32, seed=1):
        np.testing.assert_allclose(expert.act(o), gym_heuristic(env, o.astype(np.float64)), atol=1e-6)
    env.close()


def test_heuristic_positive_return():
    assert run_episodes(make("heuristic"), "tte/LunarLander-nowind-v0", [0])[0] > 0


def test_lockstep_equals_sequential():
    seeds = [0, 1, 2]
    expert = make("heuristic")
    env_id = "tte/LunarLander-wind-v0"
    np.testing.assert_allclose(
        run_episodes(expert, env_id, seeds), run_episodes(expert, env_id, seeds, lockstep=False)
    )


def test_ppo_scores_well_without_wind():
    returns = run_episodes(make("ppo"), "tte/LunarLander-nowind-v0", [100, 101, 102])
    assert np.mean(returns) > 200


def test_summarize_exact():
    assert summarize([1.0, 2.0, 6.0]) == {"mean": 3.0, "std": pytest.approx(np.std([1, 2, 6])), "median": 2.0}


def test_entry_points_reject_bad_input():
    from tte.experts import table, train_ppo

    assert train_ppo.main(["--exp", "nope"]) == 2
    assert table.main(["--envs", "mars"]) == 2
