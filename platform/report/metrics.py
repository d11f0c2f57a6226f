"""The metric maths of the reports, small pure functions (exact tests in
tests/test_platform_plots.py and tests/test_platform_stats.py): curves on the evaluation
grid, median and min-max bands, steps to a return threshold (first crossing and
sustained), normalised area under the curve, and the paired difference of an agent and
its expert on shared episodes.  Statistics across seeds (IQM, probability of improvement,
performance profiles) are :mod:`tte.platform.report.stats`'.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from tte.platform.report.data import Curve


def common_grid(curves: Iterable[Curve]) -> np.ndarray:
    """Sorted union of the curves' steps (the points where some seed was evaluated)."""
    steps = [np.asarray(s, dtype=np.float64) for s, _ in curves]
    return np.unique(np.concatenate(steps)) if steps else np.zeros(0)


def on_grid(curve: Curve, interval: float) -> Curve:
    """The curve with its steps snapped to the evaluation grid ``0, K, 2K, ...``
    (``K = interval``): an evaluation runs up to a skip late and a trial may stop a few steps
    past its budget (100,001), so seeds evaluated "at 100k" share one grid point.  A point
    snapped onto the grid step of the one before it replaces it."""
    steps, values = curve
    if interval <= 0:
        return list(steps), list(values)
    out: dict[float, float] = {}
    for s, v in zip(steps, values, strict=True):
        out[float(round(float(s) / interval) * interval)] = float(v)
    grid = sorted(out)
    return grid, [out[g] for g in grid]


def binned(curve: Curve, interval: float) -> Curve:
    """The mean of the values within half an interval of each grid step ``k K`` (``K =
    interval``): training returns (one per iteration, noisy, their steps drifting off the
    grid as iterations overshoot) as a centred mean on the evaluation grid."""
    steps, values = np.asarray(curve[0], dtype=np.float64), np.asarray(curve[1], dtype=np.float64)
    if len(steps) == 0 or interval <= 0:
        return list(steps), list(values)
    centres = np.round(steps / interval) * interval
    grid = np.unique(centres)
    return grid.tolist(), [float(values[centres == g].mean()) for g in grid]


def align(curves: Sequence[Curve], grid: Sequence[float]) -> np.ndarray:
    """Curves on ``grid``: ``[n_curves, len(grid)]``, linearly interpolated between a
    curve's own points, NaN outside its ``[first, last]`` step (no extrapolation)."""
    grid = np.asarray(grid, dtype=np.float64)
    out = np.full((len(curves), len(grid)), np.nan)
    for i, (s, v) in enumerate(curves):
        s, v = np.asarray(s, dtype=np.float64), np.asarray(v, dtype=np.float64)
        if len(s) == 0:
            continue
        inside = (grid >= s[0]) & (grid <= s[-1])
        out[i, inside] = np.interp(grid[inside], s, v)
    return out


def band(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median, min and max over axis 0 (seeds), ignoring NaN; NaN where all are NaN."""
    m = np.asarray(matrix, dtype=np.float64)
    ok = ~np.all(np.isnan(m), axis=0)
    med, lo, hi = (np.full(m.shape[1], np.nan) for _ in range(3))
    if ok.any():
        med[ok] = np.nanmedian(m[:, ok], axis=0)
        lo[ok] = np.nanmin(m[:, ok], axis=0)
        hi[ok] = np.nanmax(m[:, ok], axis=0)
    return med, lo, hi


def steps_to_threshold(steps: Sequence[float], values: Sequence[float],
                       threshold: float) -> float | None:
    """The first step whose value is >= ``threshold``; None if never reached."""
    for s, v in zip(steps, values, strict=True):
        if v >= threshold:
            return float(s)
    return None


def sustained_steps_to_threshold(steps: Sequence[float], values: Sequence[float],
                                 threshold: float, confirm: int = 2) -> float | None:
    """The first step from which this evaluation and the next ``confirm`` all reach
    ``threshold`` (a lucky spike followed by a drop does not count); None if there is none.
    A crossing among the last ``confirm`` evaluations has nothing to confirm it: None."""
    ok = [v >= threshold for v in values]
    for i in range(len(ok) - confirm):
        if all(ok[i:i + confirm + 1]):
            return float(steps[i])
    return None


def seed_failed(values: Sequence[float], bar: float, last: int = 3) -> bool:
    """Whether a seed ended failed: each of its last ``last`` evaluations is below ``bar``
    (a curve shorter than ``last`` is judged on what it has; an empty one has not failed)."""
    tail = list(values)[-last:]
    return bool(tail) and all(v < bar for v in tail)


def censored_median(values: Sequence[float | None]) -> float | None:
    """Median with None = "not reached" (+inf); None when at most half the seeds reached."""
    if not values:
        return None
    med = float(np.median([math.inf if v is None else v for v in values]))
    return med if math.isfinite(med) else None


def auc_normalised(steps: Sequence[float], values: Sequence[float], reference: float) -> float:
    """Time-averaged value (trapezoid area / step span) divided by ``reference``.

    1.0 means "at the reference score on average over the evaluated steps"; a single
    point gives its value / reference.
    """
    s, v = np.asarray(steps, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if len(s) == 0:
        return math.nan
    if len(s) == 1 or s[-1] == s[0]:
        return float(v[-1] / reference)
    area = float(np.sum((v[1:] + v[:-1]) * np.diff(s)) / 2.0)
    return area / float(s[-1] - s[0]) / reference


def median_min_max(values: Sequence[float]) -> tuple[float, float, float]:
    """``(median, min, max)`` of finite values (NaN triple if none)."""
    a = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if len(a) == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(a)), float(a.min()), float(a.max())


def ratio_of_medians(a: Sequence[float], b: Sequence[float]) -> float:
    """``median(a) / median(b)`` (inf where the denominator is 0 and the numerator > 0)."""
    na, nb = float(np.median(a)), float(np.median(b))
    if nb == 0:
        return math.inf if na > 0 else math.nan
    return na / nb


def paired_difference_ci(a: Sequence[float], b: Sequence[float], n_boot: int = 10_000,
                         ci: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(mean(a - b), lo, hi)`` for paired samples (e.g. an agent's and its expert's return
    on the same seeded episodes): a percentile bootstrap over the pairs (``arch``'s
    ``IIDBootstrap``).  It measures one policy's episodes, not the spread across seeds."""
    from arch.bootstrap import IIDBootstrap

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape or len(a) == 0:
        raise ValueError("need two equally long, non-empty sequences")
    d = a - b
    if np.all(d == d[0]):  # no spread: the interval is the point
        return float(d[0]), float(d[0]), float(d[0])
    lo, hi = IIDBootstrap(d, seed=seed).conf_int(np.mean, reps=n_boot, method="percentile",
                                                 size=ci)[:, 0]
    lo, hi = np.clip([lo, hi], d.min(), d.max())  # a mean of resampled pairs lies within them
    return float(d.mean()), float(lo), float(hi)


def ratio_lower_bound(base_hits: Sequence[float | None], base_last_steps: Sequence[float],
                      hits: Sequence[float | None]) -> float | None:
    """A bound the speed-up median(base)/median(hits) exceeds when the base has not reached.

    A base seed that has not reached the threshold by its last evaluation (step
    ``base_last_steps[i]``) would reach it later, so its steps-to-threshold is more than
    that step; the median is monotone, so replacing "not reached" with the last step gives
    a strict lower bound.  None when ``hits`` has no median (at most half reached).
    """
    mine = censored_median(hits)
    if mine is None or not base_hits:
        return None
    bounded = [last if h is None else h for h, last in zip(base_hits, base_last_steps, strict=True)]
    return float(np.median(bounded)) / mine
