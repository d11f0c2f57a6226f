"""The degradation sweep's numbers: each trial's cell, its final return, the reference
return and the normalised score (pure; no Ray, no plotting).

A trial's **cell** is ``(kind, sigma)`` from its params ``degrade_kind`` / ``degrade_sigma``
(:mod:`tte.algorithms.degradation`); the expert-free references (TD3, TempoRL) record none
and belong to the clean cell ``("none", 0.0)``.

The **normalised score** of a trial is ``(J − J_expert) / |J_ref − J_expert|``:

- ``J``: the trial's final return, its last evaluation on the clean env (the agent alone;
  residual RL with the clean expert).
- ``J_expert``: the mean return of the trial's degraded expert (the same degradation, drawn
  from the same seed) acting alone on the clean env's dynamics (with ``obs_noise`` it acts
  on noisy observations), on the trial's evaluation episodes
  (:mod:`tte.platform.report.degrade_experts`).
- ``J_ref``: the best act-alone line of the clean cell (every method but those that need
  the expert at deployment, the references included), by its mean final return over seeds.

0 is the degraded expert; the reference is 1 where it beats the expert and −1 where the
expert beats it (the clean MPC on CartPole does). The absolute value keeps a higher return a
higher score in every cell, so that cells pool and rank alike; without it a cell whose expert
beats the reference would rank the methods upside down. It is undefined (NaN) where
``J_ref = J_expert`` (e.g. the clean MPC and a reference that both score the maximum).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

from tte.algorithms import methods as method_table
from tte.platform.report.data import RunData

Cell = tuple[str, float]
CLEAN: Cell = ("none", 0.0)
#: The axes of the figures, each drawn against σ with the clean cell at its σ = 0 (mismatch:
#: at the env's own pole half-length, 0.5 m).
AXES: dict[str, tuple[str, float]] = {
    "bias": ("action bias σ (action units; actions in [-1, 1])", 0.0),
    "obs_noise": ("observation noise σ (× std of the observation)", 0.0),
    "mismatch": ("MPC model pole half-length (m; the env's is 0.5)", 0.5),
}


def cell_of(run: RunData) -> Cell:
    """``(kind, sigma)`` of a trial; the clean cell for one that records no degradation."""
    kind = run.get("degrade_kind")
    if kind == "none":
        return CLEAN
    return kind, float(run.get("degrade_sigma"))


def final_return(run: RunData, curve: str = "eval") -> float:
    """The trial's last finite evaluation return (NaN if it has none) on ``curve``: ``eval``
    (the clean env), ``eval_noisy`` (its noisy env) or ``eval_hybrid`` (IBRL's hybrid)."""
    values = getattr(run, curve)[1]
    finite = [float(v) for v in values if math.isfinite(float(v))]
    return finite[-1] if finite else math.nan


def seed_of(run: RunData) -> int:
    return int(run.get("seed"))


def normalised_score(j: float, j_expert: float, j_ref: float) -> float:
    """``(j − j_expert) / |j_ref − j_expert|``, increasing in ``j``; NaN where
    ``j_ref = j_expert`` or any is NaN."""
    den = abs(j_ref - j_expert)
    if not all(math.isfinite(x) for x in (j, j_expert, j_ref)) or abs(den) < 1e-9:
        return math.nan
    return (j - j_expert) / den


def acts_alone(method: str) -> bool:
    """The method's agent acts without the expert at deployment."""
    return not method_table.get(method).needs_expert_at_deployment


def reference_return(runs: Iterable[RunData]) -> tuple[str, float]:
    """``(method, J_ref)``: the act-alone method of the clean cell with the largest mean
    final return over its seeds; ``("none", NaN)`` without one."""
    finals: dict[str, list[float]] = {}
    for run in runs:
        if cell_of(run) == CLEAN and acts_alone(run.get("method")):
            j = final_return(run)
            if math.isfinite(j):
                finals.setdefault(run.get("method"), []).append(j)
    if not finals:
        return "none", math.nan
    best = max(finals, key=lambda m: sum(finals[m]) / len(finals[m]))
    return best, sum(finals[best]) / len(finals[best])


def scores_by_line(runs: Sequence[RunData], expert_returns: Mapping[tuple[str, float, int], float],
                   j_ref: float) -> dict[tuple[str, Cell], list[float]]:
    """Per ``(method, cell)``, the normalised score of each seed (seed order), each trial
    against its own cell's and seed's ``J_expert`` (``expert_returns[(kind, sigma, seed)]``;
    a missing one gives NaN)."""
    out: dict[tuple[str, Cell], list[tuple[int, float]]] = {}
    for run in runs:
        cell = cell_of(run)
        j_expert = expert_returns.get((*cell, seed_of(run)), math.nan)
        score = normalised_score(final_return(run), j_expert, j_ref)
        out.setdefault((run.get("method"), cell), []).append((seed_of(run), score))
    return {k: [s for _, s in sorted(v)] for k, v in out.items()}


def axis_cells(cells: Iterable[Cell], kind: str) -> list[tuple[float, Cell]]:
    """The ``(x, cell)`` points of one axis, x increasing: the clean cell at the axis's own x
    (:data:`AXES`) and every cell of ``kind`` at its σ."""
    seen = set(cells)
    points = [(s, c) for c in seen if c[0] == kind for s in [c[1]]]
    if CLEAN in seen:
        points.append((AXES[kind][1], CLEAN))
    return sorted(points)
