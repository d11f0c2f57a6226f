"""Statistics across seeds, from the ``rliable`` package (Agarwal et al., 2021): the
interquartile mean and the median of final returns with stratified-bootstrap 95 % CIs,
the probability of improvement of one method over another, and performance profiles of
several pooled tasks.

A score matrix is ``[runs, tasks]``: one row per seed, one column per task (one env and
expert setting).  With fewer than :data:`MIN_SEEDS` runs a bootstrap only reshuffles the few
values there are (its "interval" is the range of the extreme pairings), so no interval is
computed: an :class:`Estimate` then carries the range of the runs and says so.  A ``pooled``
estimate over several tasks (the degradation sweep's cells, 3 seeds each) has its interval
once every task has at least 2 runs and all tasks together :data:`MIN_SEEDS`: the stratified
bootstrap resamples each task's runs on its own, so its variety grows with the tasks.

The bootstrap draws from NumPy's global generator (``rliable`` uses ``np.random``); every
call here seeds it and puts its state back, so results are reproducible and nothing else
is disturbed.  Being reproducible, an interval is computed once per statistic, scores, seed
and resample count, and reused (a report asks for the same line's IQM in several tables).
The probability of improvement, a Mann-Whitney test per resample, bootstraps
``IMPROVEMENT_REPS`` resamples, the count of ``rliable``'s own example; the IQM and the
median ``REPS``.  Both are read at each call (the test suite bootstraps fewer resamples,
except where it regenerates the committed report).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

MIN_SEEDS = 5  # fewer runs per task: the range, no interval
REPS = 20_000  # bootstrap resamples of the IQM and the median
IMPROVEMENT_REPS = 2_000  # of the probability of improvement
SEED = 0


@dataclass(frozen=True)
class Estimate:
    """A statistic over runs: ``point`` with ``[lo, hi]``, a stratified-bootstrap 95 % CI
    when ``interval``, else the range of the runs (fewer than :data:`MIN_SEEDS` runs; NaN
    where a range means nothing, e.g. a probability)."""

    point: float
    lo: float
    hi: float
    n: int
    interval: bool

    def cell(self, digits: int = 1) -> str:
        """``412.3 [95 % CI 380.1, 450.0]``, or ``412.3 (range 326.0–492.2)`` / ``0.67 (no
        interval)`` below :data:`MIN_SEEDS` runs."""
        p = _num(self.point, digits)
        if self.interval:
            return f"{p} [95 % CI {_num(self.lo, digits)}, {_num(self.hi, digits)}]"
        if math.isnan(self.lo):
            return f"{p} (no interval)"
        return f"{p} (range {_num(self.lo, digits)} to {_num(self.hi, digits)})"


def _num(x: float, digits: int) -> str:
    return "–" if math.isnan(x) else f"{x:,.{digits}f}"


@contextmanager
def _seeded(seed: int) -> Iterator[None]:
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def score_matrix(per_task: Sequence[Sequence[float]]) -> np.ndarray:
    """``[runs, tasks]`` from one sequence of per-seed scores per task; tasks with more
    runs than the others keep their first ones (rliable needs as many runs per task)."""
    n = min((len(t) for t in per_task), default=0)
    return np.asarray([list(t)[:n] for t in per_task], dtype=np.float64).T.reshape(n, len(per_task))


_INTERVALS: dict[tuple, tuple[float, float]] = {}  # (statistic, scores..., seed, reps) -> CI


def _interval(name: str, arrays: list[np.ndarray], func: Callable[..., float], seed: int,
              reps: int) -> tuple[float, float]:
    """rliable's stratified-bootstrap 95 % CI of ``func(*arrays)``, computed once per
    statistic, scores, seed and resample count."""
    key = (name, *((a.shape, a.tobytes()) for a in arrays), seed, reps)
    if key not in _INTERVALS:
        from rliable import library as rly

        with _seeded(seed):
            _, cis = rly.get_interval_estimates({"x": arrays}, lambda *a: np.array([func(*a)]),
                                                reps=reps)
        _INTERVALS[key] = (float(cis["x"][0, 0]), float(cis["x"][1, 0]))
    return _INTERVALS[key]


def has_interval(runs: int, tasks: int, pooled: bool = False) -> bool:
    """Whether a score matrix of ``runs`` per task over ``tasks`` gets a bootstrap interval:
    :data:`MIN_SEEDS` runs, or, ``pooled`` over several tasks, at least 2 runs per task and
    :data:`MIN_SEEDS` in all."""
    if runs >= MIN_SEEDS:
        return True
    return pooled and tasks > 1 and runs >= 2 and runs * tasks >= MIN_SEEDS


def _over_runs(scores: np.ndarray, name: str, func: Callable[[np.ndarray], float], seed: int,
               reps: int | None, pooled: bool = False) -> Estimate:
    reps = REPS if reps is None else reps
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[:, None]
    n = scores.shape[0]
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, False)
    point = float(func(scores))
    if not has_interval(n, scores.shape[1], pooled):
        return Estimate(point, float(scores.min()), float(scores.max()), n, False)
    return Estimate(point, *_interval(name, [scores], func, seed, reps), n, True)


def iqm(scores: np.ndarray, seed: int = SEED, reps: int | None = None,
        pooled: bool = False) -> Estimate:
    """The interquartile mean (25 % trimmed mean) over every run and task (``reps``
    resamples, default :data:`REPS`; ``pooled``: see :func:`has_interval`)."""
    from rliable import metrics

    return _over_runs(scores, "iqm", metrics.aggregate_iqm, seed, reps, pooled)


def median(scores: np.ndarray, seed: int = SEED, reps: int | None = None) -> Estimate:
    """The median over every run and task (``rliable``'s ``aggregate_median`` is the
    median of the task means, which for one task is its mean)."""
    return _over_runs(scores, "median", lambda x: float(np.median(x)), seed, reps)


def probability_of_improvement(x: np.ndarray, y: np.ndarray, seed: int = SEED,
                               reps: int | None = None, pooled: bool = False) -> Estimate:
    """P(X > Y): the chance that a run of X scores higher than a run of Y on the same task
    (Mann-Whitney U over the run pairs, ties counting one half), averaged over tasks; a
    95 % CI (``reps`` resamples, default :data:`IMPROVEMENT_REPS`) when both have at least
    :data:`MIN_SEEDS` runs (``pooled``: see :func:`has_interval`)."""
    from rliable import metrics

    x, y = (np.asarray(a, dtype=np.float64) for a in (x, y))
    x, y = (a[:, None] if a.ndim == 1 else a for a in (x, y))
    n = min(x.shape[0], y.shape[0])
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0, False)
    point = float(metrics.probability_of_improvement(x, y))
    if not has_interval(n, x.shape[1], pooled):
        return Estimate(point, math.nan, math.nan, n, False)
    reps = IMPROVEMENT_REPS if reps is None else reps
    lo, hi = _interval("improvement", [x, y], metrics.probability_of_improvement, seed, reps)
    return Estimate(point, lo, hi, n, True)


def probability_sooner(x: Sequence[float | None], y: Sequence[float | None],
                       seed: int = SEED, reps: int | None = None) -> Estimate:
    """P(X reaches the bar in fewer steps than Y), from per-seed steps to threshold
    (None: not reached, later than any step; two that never reach tie)."""
    def negated(hits: Sequence[float | None]) -> np.ndarray:
        return -np.asarray([math.inf if h is None else h for h in hits], dtype=np.float64)

    return probability_of_improvement(negated(x), negated(y), seed, reps)


def performance_profile(scores: Mapping[str, np.ndarray], taus: Sequence[float],
                        seed: int = SEED, reps: int = 2_000
                        ) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
    """Per method, the fraction of runs (over every task) whose score exceeds each tau,
    with its 95 % CI band ``[2, len(taus)]`` where every task has :data:`MIN_SEEDS` runs
    (else None)."""
    from rliable import library as rly

    taus = np.asarray(taus, dtype=np.float64)
    out: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    for name, m in scores.items():
        m = np.asarray(m, dtype=np.float64)
        profile = np.array([np.mean(m > t) for t in taus])
        band = None
        if m.shape[0] >= MIN_SEEDS:
            with _seeded(seed):
                _, cis = rly.create_performance_profile({name: m}, taus, reps=reps)
            band = cis[name]
        out[name] = (profile, band)
    return out
