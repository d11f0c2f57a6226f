"""A degradation sweep's finished trials and the numbers per line (method × cell) that its
report's tables, figures and text read: normalised scores (:mod:`tte.platform.report.degrade_scores`)
against each seed's own degraded expert, their IQM and P(Ours > X) (:mod:`tte.platform.report.stats`,
``rliable``), final returns."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from tte.algorithms import methods as method_table
from tte.platform.report import stats
from tte.platform.report.data import RunData
from tte.platform.report.degrade_scores import (
    CLEAN,
    Cell,
    cell_of,
    final_return,
    reference_return,
    scores_by_line,
    seed_of,
)
from tte.platform.report.style import deployment_note

EXPERT_EPISODES = 5  # J_expert's episodes per training seed where the trials' own count differs


def cell_name(cell: Cell) -> str:
    """``clean``, ``bias 0.25``, ``obs_noise 0.3``, ``mismatch 0.15``."""
    return "clean" if cell == CLEAN else f"{cell[0]} {cell[1]:g}"


def label(method: str) -> str:
    """The method's label with the deployment flag where it needs the expert there."""
    return method_table.get(method).label + deployment_note(method)


class Report:
    """A degradation sweep's trials with every number its figures and tables need."""

    def __init__(self, runs: Sequence[RunData], j_expert: Mapping[tuple[str, float, int], float],
                 expert_episodes: int = EXPERT_EPISODES):
        self.runs = list(runs)
        self.j_expert = dict(j_expert)
        self.expert_episodes = expert_episodes
        self.ref_method, self.j_ref = reference_return(self.runs)
        self.scores = scores_by_line(self.runs, self.j_expert, self.j_ref)
        self.methods = sorted({m for m, _ in self.scores}, key=method_table.order)
        self.cells = sorted({c for _, c in self.scores}, key=lambda c: (c != CLEAN, c))

    def iqm(self, method: str, cell: Cell) -> stats.Estimate:
        """IQM of the normalised score over the line's seeds (NaN scores left out)."""
        values = [s for s in self.scores.get((method, cell), []) if math.isfinite(s)]
        return stats.iqm(np.asarray(values, dtype=np.float64))

    def improvement(self, method: str, cell: Cell) -> stats.Estimate | None:
        """P(Ours > ``method``) on the normalised scores of ``cell``; None where either has
        no finite score or ``method`` is Ours."""
        ours = [s for s in self.scores.get((method_table.PROPOSED, cell), []) if math.isfinite(s)]
        other = [s for s in self.scores.get((method, cell), []) if math.isfinite(s)]
        if method == method_table.PROPOSED or not ours or not other:
            return None
        return stats.probability_of_improvement(np.asarray(ours), np.asarray(other))

    def degraded_cells(self, *methods: str) -> list[Cell]:
        """The cells other than clean where every one of ``methods`` has a finite score."""
        return [c for c in self.cells if c != CLEAN and all(
            any(math.isfinite(v) for v in self.scores.get((m, c), [])) for m in methods)]

    def matrix(self, method: str, cells: Sequence[Cell]) -> np.ndarray:
        """``[seeds, cells]`` normalised scores of ``method`` (finite ones, as many seeds per
        cell as the cell with fewest)."""
        return stats.score_matrix([[v for v in self.scores[(method, c)] if math.isfinite(v)]
                                   for c in cells])

    def pooled_iqm(self, method: str) -> tuple[stats.Estimate, int]:
        """IQM of ``method``'s normalised scores over every degraded cell it ran (a
        stratified bootstrap over cells), and the count of those cells."""
        cells = self.degraded_cells(method)
        if not cells:
            return stats.Estimate(math.nan, math.nan, math.nan, 0, False), 0
        return stats.iqm(self.matrix(method, cells), pooled=True), len(cells)

    def pooled_improvement(self, method: str) -> stats.Estimate | None:
        """P(Ours > ``method``) over the degraded cells both ran (averaged over cells);
        None for Ours itself or where they share no cell."""
        cells = self.degraded_cells(method_table.PROPOSED, method)
        if method == method_table.PROPOSED or not cells:
            return None
        return stats.probability_of_improvement(self.matrix(method_table.PROPOSED, cells),
                                                self.matrix(method, cells), pooled=True)

    def expert_at_reference(self, cell: Cell) -> bool:
        """Every measured seed's degraded expert scores J_ref in ``cell``: no score there is
        defined."""
        values = [v for (k, s, _), v in self.j_expert.items() if (k, s) == cell]
        return bool(values) and all(abs(v - self.j_ref) < 1e-9 for v in values)

    def line_expert(self, method: str, cell: Cell) -> float:
        """Mean J_expert over the seeds of ``method``'s trials in ``cell`` (the experts its
        scores are measured against)."""
        values = [self.j_expert[key] for r in self.runs if r.get("method") == method
                  and cell_of(r) == cell and (key := (*cell, seed_of(r))) in self.j_expert]
        return float(np.mean(values)) if values else math.nan

    def expert_over_run_seeds(self, cell: Cell) -> float:
        """Mean J_expert over the seeds that the expert-using trials in ``cell`` ran (what
        its lines are measured against while the cell's seeds are partly in); NaN: none."""
        seeds = {seed_of(r) for r in self.runs if cell_of(r) == cell
                 and method_table.get(r.get("method")).uses_expert}
        values = [v for (k, s, seed), v in self.j_expert.items() if (k, s) == cell and seed in seeds]
        return float(np.mean(values)) if values else math.nan

    def cell_expert(self, cell: Cell) -> float:
        """Mean J_expert of a cell over the seeds measured."""
        values = [v for (k, s, _), v in self.j_expert.items() if (k, s) == cell]
        return float(np.mean(values)) if values else math.nan


def final_list(report: Report, method: str, cell: Cell, curve: str = "eval") -> list[float]:
    """The finite final returns of ``method``'s trials in ``cell`` on ``curve``."""
    return [j for r in report.runs if r.get("method") == method and cell_of(r) == cell
            and math.isfinite(j := final_return(r, curve))]


def mean_final(report: Report, method: str, cell: Cell, curve: str = "eval") -> float:
    """The mean final return of ``method``'s trials in ``cell`` on ``curve`` (the clean env;
    see :func:`~tte.platform.report.degrade_scores.final_return`; NaN: none)."""
    js = final_list(report, method, cell, curve)
    return float(np.mean(js)) if js else math.nan
