"""The checkpoint reader without RLlib (``tte.algorithms.checkpoint``) and ``SkipPolicy``:
the policy read from a real Algorithm checkpoint acts exactly as the RLlib module does."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

from tte.algorithms.checkpoint import (
    MODULE_PATH,
    CheckpointError,
    is_checkpoint,
    load_policy,
    read_module_state,
)
from tte.algorithms.networks import TwinSkipCritic

from conftest import small_config


def _rllib_inference(module, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(a, j)`` of the RLlib module's own inference, j as a skip length (1..J)."""
    with torch.no_grad():
        a, j = module._forward_inference({"obs": torch.as_tensor(obs)})["actions"]
    return a.numpy(), j.numpy() + 1


LAYOUTS = {"ours": {}, "ours_separate": {"actor_critic": "separate"}, "td3": {}}


@pytest.fixture(scope="module", params=list(LAYOUTS))
def saved(request, ray_local, tmp_path_factory):
    """An untrained algorithm saved as a checkpoint, and its learner module: Ours with the
    paper's twin skip critic (J = 3), Ours with TempoRL's layout (a skip critic beside a 1-step
    critic) and TD3 (no skip critic)."""
    method = request.param.split("_")[0]
    algo = small_config(method, **LAYOUTS[request.param]).build_algo()
    path = tmp_path_factory.mktemp(request.param) / "checkpoint_000000"
    algo.save_to_path(str(path))
    module = algo.learner_group._learner.module["default_policy"]
    module.eval()
    yield request.param, path, module
    algo.stop()


def test_the_pure_policy_acts_as_the_rllib_module(saved):
    from ray.rllib.core.rl_module.rl_module import RLModule

    method, path, learner_module = saved
    assert is_checkpoint(path)
    policy = load_policy(path)
    restored = RLModule.from_checkpoint(str((path / MODULE_PATH).resolve()))
    restored.eval()
    obs = np.random.default_rng(0).uniform(-3, 3, (257, 2)).astype(np.float32)
    action, j = policy.predict(obs)
    assert action.shape == (257, 1) and action.dtype == np.float32 and j.shape == (257,)
    assert np.all(np.abs(action) <= 1) and np.all((1 <= j) & (j <= policy.max_skip))
    for module in (learner_module, restored):
        expected_a, expected_j = _rllib_inference(module, obs)
        np.testing.assert_array_equal(action, expected_a)
        np.testing.assert_array_equal(j, expected_j)
    if method.startswith("ours"):
        assert policy.max_skip == 3 and policy.skip_q is not None
        twin = method == "ours"
        assert isinstance(policy.skip_q, TwinSkipCritic) == twin and (restored.q is None) == twin
        assert len(set(j.tolist())) > 1  # random nets choose several lengths: a real check
    else:
        assert policy.max_skip == 1 and policy.skip_q is None and set(j.tolist()) == {1}
    one_a, one_j = policy.predict(obs[0])  # a single observation: no batch dimension
    assert one_a.shape == (1,) and one_j.shape == () and int(one_j) == int(j[0])


def test_exploring_predict_stays_in_range(saved):
    _, path, _ = saved
    policy = load_policy(path)
    obs = np.zeros((500, 2), dtype=np.float32)
    a, j = policy.predict(obs, deterministic=False, rng=np.random.default_rng(1))
    a0, _ = policy.predict(obs)
    assert np.all(np.abs(a) <= 1) and not np.array_equal(a, a0)  # noise on the action
    assert np.all((1 <= j) & (j <= policy.max_skip))
    if policy.max_skip > 1:
        assert len(set(j.tolist())) == policy.max_skip  # ε-greedy reaches every length


def test_what_is_not_a_readable_checkpoint(saved, tmp_path):
    _, path, _ = saved
    state = read_module_state(path)
    assert "pi.net.0.weight" in set(state)
    assert not is_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="no readable module state"):
        load_policy(tmp_path)
    evil = tmp_path / "evil"
    (evil / MODULE_PATH).mkdir(parents=True)
    (evil / MODULE_PATH / "metadata.json").write_text(json.dumps({"state_file": "module_state"}))
    (evil / MODULE_PATH / "module_state.pkl").write_bytes(pickle.dumps({"x": print}))
    with pytest.raises(CheckpointError, match="not a plain state dict"):
        load_policy(evil)
    other = tmp_path / "other"
    (other / MODULE_PATH).mkdir(parents=True)
    (other / MODULE_PATH / "metadata.json").write_text(json.dumps({"state_file": "module_state"}))
    layout = {k: v for k, v in state.items() if k.startswith("pi.")}
    layout["skip_q.blocks.0"] = np.zeros((2, 3, 4), np.float32)  # neither critic's
    (other / MODULE_PATH / "module_state.pkl").write_bytes(pickle.dumps(layout))
    with pytest.raises(CheckpointError, match="another layout"):
        load_policy(other)  # never a policy that silently chooses j = 1
