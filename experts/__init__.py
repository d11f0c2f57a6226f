"""Experts for guided exploration (``tte.experts``).

``make(name, **options)`` builds one, ``names()`` lists them.  Every expert follows
the protocol in :mod:`tte.experts.base`: ``act(obs)``, ``act_batch(obs[N])`` and ``name``.
"""

from tte.experts.base import BaseExpert, Expert, ExpertUnavailable, act_batch
from tte.experts.registry import ExpertFactory, make, names, register

__all__ = [
    "BaseExpert",
    "Expert",
    "ExpertFactory",
    "ExpertUnavailable",
    "act_batch",
    "make",
    "names",
    "register",
]
