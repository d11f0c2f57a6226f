"""Reading a sweep back from MLflow: its parent runs, their trial runs, and curves.

A trial continued from a checkpoint re-reports the steps after it; :func:`metric_curve`
keeps the trajectory of the attempt that produced the final agent.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tte.platform.locations import last_written
from tte.platform.track.store import (
    PARENT_TAG,
    TAG_ACTIVE_SINCE,
    TAG_EXPERIMENT_DIR,
    TAG_ROLE,
    client,
    quote,
)


def parent_runs(experiment_name: str, tracking_uri: str | None = None,
                scale: str | None = None) -> list[Any]:
    """Parent runs of a sweep, most recently active first: a resumed run counts from its
    resume, so it comes before a run started (and left) in between. ``scale`` filters on
    the param."""
    c = client(tracking_uri)
    exp = c.get_experiment_by_name(experiment_name)
    if exp is None:
        return []
    flt = f"tags.`{TAG_ROLE}` = 'parent'"
    if scale:
        flt += f" and params.scale = '{quote(scale)}'"
    runs = c.search_runs([exp.experiment_id], filter_string=flt,
                         order_by=["attributes.start_time DESC"], max_results=1000)
    return sorted(runs, key=last_active, reverse=True)


def last_active(parent: Any) -> float:
    """When a parent run was last active (s since the epoch): the latest of its start, its
    end, its last resume, and the last write of its Tune experiment state (a run in
    progress writes it every few seconds)."""
    since = parent.data.tags.get(TAG_ACTIVE_SINCE, "")
    ms = [parent.info.start_time or 0, parent.info.end_time or 0,
          int(since) if since.isdigit() else 0]
    exp_dir = parent.data.tags.get(TAG_EXPERIMENT_DIR)
    return max(max(ms) / 1000, last_written(Path(exp_dir)) if exp_dir else 0.0)


def child_runs(parent_run_id: str, experiment_id: str, tracking_uri: str | None = None) -> list:
    """Trial runs nested under ``parent_run_id``."""
    c = client(tracking_uri)
    return list(c.search_runs([experiment_id], filter_string=f"tags.`{PARENT_TAG}` = "
                              f"'{parent_run_id}'", max_results=50_000))


_FETCH = object()  # metric_curve: read the trial's attempts from the store


def metric_curve(run_id: str, key: str, tracking_uri: str | None = None,
                 mlflow_client: Any = None, trial_attempts: Any = _FETCH
                 ) -> tuple[list[int], list[float]]:
    """``(steps, values)`` of one metric along the trial's final trajectory, sorted by step.

    A trial continued from a checkpoint re-reports the steps after it: what the abandoned
    attempt logged after that checkpoint is dropped (see :func:`final_trajectory`), so the
    curve is that of the run that produced the final agent.  ``trial_attempts``: the
    run's :func:`attempts`, when the caller already has them (several curves of one run).
    """
    c = mlflow_client or client(tracking_uri)
    if trial_attempts is _FETCH:
        trial_attempts = attempts(run_id, mlflow_client=c)
    points = [(m.timestamp, m.step, m.value) for m in c.get_metric_history(run_id, key)]
    return final_trajectory(points, trial_attempts)


def attempts(run_id: str, tracking_uri: str | None = None,
             mlflow_client: Any = None) -> list[tuple[int, int]] | None:
    """``(first timestamp, restored-at real steps)`` of each attempt of a trial, from the
    trainable's ``tte/attempt`` id and ``tte/restored_at_steps``; None if not logged."""
    c = mlflow_client or client(tracking_uri)
    ids = c.get_metric_history(run_id, "tte/attempt")
    if not ids:
        return None
    restored = {(m.timestamp, m.step): int(m.value)
                for m in c.get_metric_history(run_id, "tte/restored_at_steps")}
    first: dict[float, tuple[int, int]] = {}
    for m in sorted(ids, key=lambda m: m.timestamp):
        if m.value not in first:
            first[m.value] = (m.timestamp, restored.get((m.timestamp, m.step), 0))
    return sorted(first.values())


def final_trajectory(points: Sequence[tuple[int, int, float]],
                     attempts: Sequence[tuple[int, int]] | None = None
                     ) -> tuple[list[int], list[float]]:
    """``(steps, values)`` from ``(timestamp, step, value)`` points of one metric.

    With ``attempts`` (``(start timestamp, restored-at step)`` each), a point is dropped if
    a later attempt restarted from a checkpoint before its step.  Without (a trainable that
    does not report its attempts), a point at or below an earlier point's step starts a new
    attempt.  Either way a step logged twice keeps its later value.
    """
    ordered = sorted(points, key=lambda p: (p[0], p[1]))
    if attempts is not None:
        ordered = [p for p in ordered
                   if not any(start > p[0] and restored < p[1] for start, restored in attempts)]
    kept: list[tuple[int, float]] = []
    for _, step, value in ordered:
        while kept and kept[-1][0] >= step:
            kept.pop()
        kept.append((step, value))
    return [s for s, _ in kept], [v for _, v in kept]
