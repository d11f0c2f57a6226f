"""The private RLlib APIs the learner relies on (``algorithms/rllib/compat.py``) still exist
and behave as the learner expects: this fails first when an RLlib upgrade changes them."""

from __future__ import annotations

import ray
import torch
from ray.rllib.core.learner.learner import Learner
from ray.rllib.core.learner.torch.torch_learner import TorchLearner

from tte.algorithms.rllib import compat
from tte.algorithms.rllib.learner import TTETorchLearner

from conftest import small_config


def test_checked_against_the_installed_ray():
    assert ray.__version__.startswith(compat.RAY_VERSION_CHECKED + ".")


def test_private_rllib_apis_the_learner_uses():
    algo = small_config("ours").build_algo()
    try:
        learner = compat.local_learner(algo.learner_group)
        assert isinstance(learner, Learner)
        opts = compat.optimizers(learner)
        assert len(opts) == 2 and all(isinstance(o, torch.optim.Adam) for o in opts)  # π, Q̄
        module = learner.module["default_policy"]
        obs = torch.zeros(5, algo.env_runner.env.observation_space.shape[0])
        a, j = compat.explore(module, obs)
        assert a.shape == (5, 1) and j.shape == (5,) and int(j.max()) < 3
        # the several-updates-per-call override replaces TorchLearner's own method
        assert "_uncompiled_update" in vars(TorchLearner)
        assert TTETorchLearner._uncompiled_update is not TorchLearner._uncompiled_update
    finally:
        algo.stop()
