"""The skip-MDP learner of the paper (``tte.algorithms``).

``build_config(method, env, expert=None, **settings)`` returns a ready ``TTEConfig``;
``config.build_algo().train()`` trains, and ``config.algo_class`` is a Tune trainable.
The methods are the rows of :mod:`tte.algorithms.methods`; the defaults are Table 2
(:mod:`tte.algorithms.defaults`).

Everything but the ``rllib`` sub-package is free of Ray: the maths (``skip_math``,
``schedules``, ``tabular``), the networks and losses, the skip env and its settings, the
replay buffer and the evaluation.  ``build_config``, ``TTE`` and ``TTEConfig`` are imported
from ``tte.algorithms.rllib`` on first use.
"""

from __future__ import annotations

from typing import Any

from tte.algorithms.methods import METHODS

_FROM_RLLIB = ("TTE", "TTEConfig", "build_config")


def __getattr__(name: str) -> Any:
    if name in _FROM_RLLIB:
        from tte.algorithms import rllib

        return getattr(rllib, name)
    raise AttributeError(f"module 'tte.algorithms' has no attribute {name!r}")


__all__ = ["METHODS", *_FROM_RLLIB]
