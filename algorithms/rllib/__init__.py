"""The skip-MDP learner as a custom RLlib algorithm (new API stack): the only part of
``tte.algorithms`` that imports Ray.

``config.py`` (``TTEConfig``, the builder), ``build.py`` (``build_config`` from the method
table), ``algorithm.py`` (``TTE``: sampling, replay, evaluation), ``learner.py`` (the
losses' gradient steps), ``rl_module.py`` (the networks), ``env_runner.py`` (the lean skip-env
sampler) and ``compat.py`` (every private RLlib API they use).
"""

from tte.algorithms.rllib.algorithm import TTE
from tte.algorithms.rllib.build import build_config
from tte.algorithms.rllib.config import TTEConfig

__all__ = ["TTE", "TTEConfig", "build_config"]
