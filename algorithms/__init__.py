"""The skip-MDP learner of the paper as a custom RLlib algorithm (``tte.algorithms``).

``build_config(method, env, expert=None, **overrides)`` returns a ready ``TTEConfig``;
``config.build_algo().train()`` trains, and ``config.algo_class`` is a Tune trainable.
Methods: ``ours``, ``ours_o``, ``temporl``, ``td3``, ``dagger``.
"""

from tte.algorithms.algorithm import TTE
from tte.algorithms.config import METHODS, USES_EXPERT, TTEConfig, build_config

__all__ = ["METHODS", "TTE", "TTEConfig", "USES_EXPERT", "build_config"]
