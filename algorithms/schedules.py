"""β schedules of the DAgger-style regularisation (paper §3.3 and §4).

At every skip decision ``α_t ~ Bern(β_t)``; ``α_t = 0`` forces ``j = 1`` (no expert).
``t`` and ``T`` are real environment steps (a skip of length j counts j).
Every schedule is a pure function ``(t, T, **params) -> β ∈ [0, 1]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial

#: β never falls below this, except where a schedule is told otherwise (``floor=``): a few
#: expert actions stay through training (the paper's offset), and every schedule but
#: ``constant`` shares it so that a comparison of schedules compares shapes, not floors.
DEFAULT_FLOOR = 0.05


def beta_paper(t: int, T: int, *, floor: float = DEFAULT_FLOOR, fraction: float = 1 / 20) -> float:
    """Parameter-free schedule of Ross et al. adapted to RL: ``1(t < T/20)`` plus a floor.

    ``β = 1`` for ``t < fraction·T``, then ``floor`` (the paper's offset).
    """
    return 1.0 if t < fraction * T else floor


def beta_constant(t: int, T: int, *, value: float = 1.0) -> float:
    """``β = value`` always: 1 is *Ours_O* (no regularisation), 0 never uses the expert."""
    return value


def beta_linear(t: int, T: int, *, start: float = 1.0, end: float = 0.0,
                floor: float = DEFAULT_FLOOR) -> float:
    """Linear from ``start`` at ``t = 0`` to ``end`` at ``t = T``, constant after; at least
    ``floor``."""
    frac = min(max(t / T, 0.0), 1.0)
    return max(start + (end - start) * frac, floor)


def beta_exponential(t: int, T: int, *, start: float = 1.0, half_life: float = 0.05,
                     floor: float = DEFAULT_FLOOR) -> float:
    """Exponential decay ``start · 2^(-t / (half_life · T))`` (half-life as a fraction of T);
    at least ``floor``."""
    return max(start * 0.5 ** (t / (half_life * T)), floor)


def beta_sinusoidal(t: int, T: int, *, periods: float = 4.0, decay: bool = True,
                    floor: float = DEFAULT_FLOOR) -> float:
    """``½(1 + cos(2π · periods · t/T))``, times a linear decay to 0 at ``T`` if ``decay``;
    at least ``floor``."""
    wave = 0.5 * (1.0 + math.cos(2.0 * math.pi * periods * t / T))
    return max(wave * (max(1.0 - t / T, 0.0) if decay else 1.0), floor)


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
