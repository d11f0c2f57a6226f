"""β schedules of the DAgger-style regularisation (paper §3.3 and §4).

At every skip decision ``α_t ~ Bern(β_t)``; ``α_t = 0`` forces ``j = 1`` (no expert).
``t`` and ``T`` are real environment steps (a skip of length j counts j).
Every schedule is a pure function ``(t, T, **params) -> β ∈ [0, 1]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial


def beta_paper(t: int, T: int, *, offset: float = 0.05, fraction: float = 1 / 20) -> float:
    """Parameter-free schedule of Ross et al. adapted to RL: ``1(t < T/20)`` plus an offset.

    ``β = 1`` for ``t < fraction·T``, then ``offset`` (a small floor that keeps a few expert
    actions through training).
    """
    return 1.0 if t < fraction * T else offset


def beta_constant(t: int, T: int, *, value: float = 1.0) -> float:
    """``β = value`` always: 1 is *Ours_O* (no regularisation), 0 never uses the expert."""
    return value


def beta_linear(t: int, T: int, *, start: float = 1.0, end: float = 0.0) -> float:
    """Linear from ``start`` at ``t = 0`` to ``end`` at ``t = T``, constant after."""
    frac = min(max(t / T, 0.0), 1.0)
    return start + (end - start) * frac


def beta_exponential(t: int, T: int, *, start: float = 1.0, half_life: float = 0.05) -> float:
    """Exponential decay ``start · 2^(-t / (half_life · T))`` (half-life as a fraction of T)."""
    return start * 0.5 ** (t / (half_life * T))


def beta_sinusoidal(t: int, T: int, *, periods: float = 4.0, decay: bool = True) -> float:
    """``½(1 + cos(2π · periods · t/T))``, times a linear decay to 0 at ``T`` if ``decay``."""
    wave = 0.5 * (1.0 + math.cos(2.0 * math.pi * periods * t / T))
    return wave * (max(1.0 - t / T, 0.0) if decay else 1.0)


SCHEDULES: dict[str, Callable[..., float]] = {
    "paper": beta_paper,
    "constant": beta_constant,
    "linear": beta_linear,
    "exponential": beta_exponential,
    "sinusoidal": beta_sinusoidal,
}


def make_beta_schedule(name: str, total_steps: int, **params: float) -> Callable[[int], float]:
    """A picklable ``t -> β_t`` for schedule ``name`` over ``total_steps`` real steps."""
    if name not in SCHEDULES:
        raise ValueError(f"unknown beta schedule {name!r}; known: {', '.join(SCHEDULES)}")
    if total_steps <= 0:
        raise ValueError(f"total_steps must be positive, got {total_steps}")
    return partial(_evaluate, SCHEDULES[name], total_steps, params)


def _evaluate(fn: Callable[..., float], T: int, params: dict, t: int) -> float:
    return float(fn(t, T, **params))
