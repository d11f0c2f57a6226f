"""Per-line numbers of a sweep, the one place ``summary.md`` and the results report take
them from: each seed's final evaluation return, its steps to the return threshold (first
crossing and sustained), its normalised AUC, and the statistics across seeds
(:mod:`~tte.platform.report.stats`).

Every curve is first put on the evaluation grid
(:func:`~tte.platform.report.metrics.on_grid`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from tte.platform.report import stats
from tte.platform.report.data import RunData, SweepData
from tte.platform.report.figures import curves_of, eval_interval
from tte.platform.report.group import distinguishing_keys, lines_of, threshold_for
from tte.platform.report.metrics import (
    auc_normalised,
    censored_median,
    ratio_lower_bound,
    seed_failed,
    steps_to_threshold,
    sustained_steps_to_threshold,
)

LINE_KEYS = ("method", "expert", "beta_schedule")  # the lines of the tables


def _seed(run: RunData) -> int:
    seed = run.get("seed")
    return int(seed) if seed.isdigit() else -1


@dataclass
class LineStats:
    """One line (method × expert × β schedule, with its learner options) on one env."""

    env: str
    label: str
    runs: list[RunData]
    threshold: float | None
    interval: float
    curves: list = field(init=False)

    def __post_init__(self) -> None:
        self.runs = sorted((r for r in self.runs if len(r.eval[0])), key=_seed)
        self.curves = curves_of(self.runs, "eval", self.interval)

    @property
    def method(self) -> str:
        return self.runs[0].get("method") if self.runs else "none"

    @property
    def expert(self) -> str:
        return self.runs[0].get("expert") if self.runs else "none"

    @property
    def n(self) -> int:
        return len(self.runs)

    @property
    def seeds(self) -> list[int]:
        return [_seed(r) for r in self.runs]

    @property
    def finals(self) -> list[float]:
        """Each seed's last evaluation return."""
        return [float(c[1][-1]) for c in self.curves]

    @property
    def last_steps(self) -> list[float]:
        return [float(c[0][-1]) for c in self.curves]

    def _hits(self, confirm: int) -> list[float | None]:
        if self.threshold is None:
            return [None] * self.n
        if confirm == 0:
            return [steps_to_threshold(s, v, self.threshold) for s, v in self.curves]
        return [sustained_steps_to_threshold(s, v, self.threshold, confirm) for s, v in self.curves]

    @cached_property
    def first(self) -> list[float | None]:
        """Steps to the threshold, first crossing (one lucky evaluation counts)."""
        return self._hits(0)

    @cached_property
    def sustained(self) -> list[float | None]:
        """Steps to the threshold, sustained: the first evaluation from which the next two
        also reach it."""
        return self._hits(2)

    #: a seed whose last evaluations all stay below this share of the threshold failed
    FAILED_SHARE = 0.1
    FAILED_LAST = 3

    @property
    def failed_bar(self) -> float | None:
        """The return below which a seed's last evaluations count as failed."""
        return None if self.threshold is None else self.FAILED_SHARE * self.threshold

    @cached_property
    def failed(self) -> int | None:
        """Seeds whose last ``FAILED_LAST`` evaluations are all below :attr:`failed_bar`
        (a seed that collapsed and did not recover); None without a threshold."""
        if self.failed_bar is None:
            return None
        return sum(seed_failed(v, self.failed_bar, self.FAILED_LAST) for _, v in self.curves)

    def sustained_at(self, bar: float) -> list[float | None]:
        """Steps to the return ``bar`` instead of the threshold, sustained as above."""
        return [sustained_steps_to_threshold(s, v, bar, 2) for s, v in self.curves]

    @property
    def aucs(self) -> list[float]:
        ref = self.threshold or (max((abs(f) for f in self.finals), default=1.0) or 1.0)
        return [auc_normalised(s, v, ref) for s, v in self.curves]

    @cached_property
    def iqm(self) -> stats.Estimate:
        return stats.iqm(np.asarray(self.finals))

    @cached_property
    def median(self) -> stats.Estimate:
        return stats.median(np.asarray(self.finals))

    def at_budget(self) -> bool:
        """Every seed ran its whole budget."""
        return all(r.steps_done >= float(r.get("steps")) for r in self.runs
                   if r.get("steps").isdigit()) and bool(self.runs)


def line_stats(data: SweepData, env: str) -> list[LineStats]:
    """The lines of ``env`` in the method table's order."""
    runs = [r for r in data.runs if r.get("env") == env]
    thr = threshold_for(data, env)
    interval = eval_interval(runs)
    keys = distinguishing_keys(runs, LINE_KEYS)
    return [LineStats(env, label, rs, thr, interval)
            for label, rs in lines_of(runs, keys, data.labels, data.method_labels).items()]


def sweep_stats(data: SweepData) -> dict[str, list[LineStats]]:
    """``{env: lines}`` of a sweep."""
    return {env: line_stats(data, env) for env in sorted({r.get("env") for r in data.runs})}


@dataclass(frozen=True)
class Speedup:
    """median(base steps) / median(line steps), sustained criterion; ``bound``: the base has
    not reached on most seeds, so the ratio is larger than ``ratio`` (its unreached seeds
    count at their last evaluation)."""

    ratio: float
    bound: bool

    def cell(self) -> str:
        return f"> {self.ratio:.2f}×" if self.bound else f"{self.ratio:.2f}×"


def speedup(base: LineStats, line: LineStats) -> Speedup | None:
    """How many times fewer steps ``line`` needs than ``base`` to reach the threshold
    (sustained); None when ``line`` has no median (at most half its seeds reached)."""
    mine = censored_median(line.sustained)
    if mine is None or not base.n or mine <= 0:
        return None
    theirs = censored_median(base.sustained)
    if theirs is not None:
        return Speedup(theirs / mine, False)
    bound = ratio_lower_bound(base.sustained, base.last_steps, line.sustained)
    return None if bound is None else Speedup(bound, True)


def reached_cell(hits: Sequence[float | None], fmt=lambda x: f"{x:,.0f}") -> str:
    """``55,000 (range 50,000–55,000; 2/3)``: the censored median, the range of the seeds
    that reached, how many reached; ``not reached (1/3)`` when at most half did."""
    reached = [h for h in hits if h is not None]
    med = censored_median(list(hits))
    if med is None:
        return f"not reached ({len(reached)}/{len(hits)})"
    return (f"{fmt(med)} (range {fmt(min(reached))}–{fmt(max(reached))}; "
            f"{len(reached)}/{len(hits)})")


def finite_median(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.median(finite)) if finite else math.nan
