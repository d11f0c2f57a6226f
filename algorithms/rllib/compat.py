"""Every use of a private RLlib API, in one place (checked against Ray 2.61).

RLlib's public entry points for acting and learning add per-call overhead that the skip-MDP
learner avoids on its hot paths; these helpers name the private attributes they rely on, so
that an RLlib upgrade breaks here (``tests/test_algorithms_rllib_compat.py``) and nowhere
else.  The learner also overrides ``TorchLearner._uncompiled_update`` (several gradient steps
per call, ``learner.py``), which that test checks still exists.
"""

from __future__ import annotations

from typing import Any

import torch
from ray.rllib.core.columns import Columns

RAY_VERSION_CHECKED = "2.61"


def local_learner(learner_group: Any) -> Any:
    """The ``LearnerGroup``'s learner in this process, or None when its learners are remote
    (``LearnerGroup._learner``, private in Ray 2.61)."""
    return getattr(learner_group, "_learner", None)


def explore(module: Any, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(a [B, act_dim], j - 1 [B])`` of the module's exploration forward on ``obs [B, d]``,
    without RLlib's public ``forward_exploration`` wrapper (``RLModule._forward_exploration``)."""
    return module._forward_exploration({Columns.OBS: obs})[Columns.ACTIONS]


def optimizers(learner: Any) -> list:
    """The learner's optimizers (``Learner._optimizer_parameters``: optimizer -> params)."""
    return list(learner._optimizer_parameters)
