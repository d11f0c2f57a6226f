"""Experts by name: ``make(name, **options)``, ``names()``, ``register(name, factory)``.

Built-in experts register lazily (their modules import heavy packages such as CasADi
or torch only when the expert is made).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

# name -> "module:callable" (lazy) or a callable
_REGISTRY: dict[str, str | Callable[..., Any]] = {
    "mpc": "tte.experts.mpc:make_mpc",
    "mpc_mismatched": "tte.experts.mpc:make_mpc_mismatched",
    "mpc_mismatched_strong": "tte.experts.mpc:make_mpc_mismatched_strong",
    "ppo": "tte.experts.ppo:make_ppo",
    "heuristic": "tte.experts.heuristic:make_heuristic",
    "half": "tte.experts.half:make_half",
    "point_reach": "tte.envs.point_reach:PointReachExpert",
}


def register(name: str, factory: Callable[..., Any]) -> None:
    """Add a user expert: ``factory(**options)`` must return an object with ``act``."""
    _REGISTRY[name] = factory


def names() -> list[str]:
    """The names ``make`` accepts."""
    return sorted(_REGISTRY)


def _resolve(name: str) -> Callable[..., Any]:
    if name not in _REGISTRY:
        raise ValueError(f"unknown expert {name!r}; known experts: {', '.join(names())}")
    entry = _REGISTRY[name]
    if isinstance(entry, str):
        module, attr = entry.split(":")
        entry = getattr(importlib.import_module(module), attr)
    return entry


def make(name: str, **options: Any) -> Any:
    """Build the expert registered as ``name`` with ``options``."""
    return _resolve(name)(**options)


@dataclass(frozen=True)
class ExpertFactory:
    """A picklable recipe ``() -> expert``; env runners call it in their own process."""

    name: str
    options: dict[str, Any] = field(default_factory=dict)

    def __call__(self) -> Any:
        return make(self.name, **self.options)

    @property
    def shareable(self) -> bool:
        """Whether the expert declares that one object may answer several envs
        (``shareable``; :func:`tte.algorithms.lockstep.pack_experts`)."""
        return bool(getattr(_resolve(self.name), "shareable", False))
