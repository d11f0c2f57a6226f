"""``tte plot <sweep>`` -> ``results/<sweep>/``: load -> group -> figures and tables.

The pipeline: :mod:`~tte.platform.report.load` (MLflow + the trial archive),
:mod:`~tte.platform.report.group` (``--include``, panels and lines),
:mod:`~tte.platform.report.figures` and :mod:`~tte.platform.report.tables`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from tte.platform.locations import results_dir
from tte.platform.report.data import ARCHIVE_ONLY, PlotError, SweepData, is_unfinished
from tte.platform.report.figures import plot_beta_schedules, plot_eval, plot_train_eval
from tte.platform.report.group import include_trials
from tte.platform.report.load import expert_scores, load_with_archive
from tte.platform.report.tables import summary_markdown, write_curves_csv


def plot_sweep(name: str, scale: str | None = None, run_id: str | None = None,
               out_dir: str | Path | None = None, tracking_uri: str | None = None,
               experts_json: Path | None = None, threshold: float | None = None,
               finished_only: bool = False, include: Sequence[str] = ()) -> list[Path]:
    """Write ``eval_return.png``, ``train_eval.png``, ``summary.md`` and ``curves.csv``
    (every trial's curves, for one's own analysis), ``beta_schedules.png`` for a sweep
    that compares β schedules, and for the degradation sweep its figures per axis and
    ``benchmark.md`` (:mod:`~tte.platform.report.degrade_report`; at the paper scale
    ``docs/benchmark.md``); returns the paths.

    ``threshold`` replaces the sweep's return threshold (steps to threshold, speed-ups, AUC
    normalisation), e.g. a lower bar while no method reaches the paper's yet.
    ``finished_only`` leaves out trials that have not run their full budget (a sweep in
    progress), so that medians compare finished trials only. ``include`` names other sweeps
    whose matching trials join this one's (:func:`include_trials`), from their newest run at
    this run's scale.
    """
    import matplotlib

    matplotlib.use("Agg")
    data = load_with_archive(name, scale=scale, run_id=run_id, tracking_uri=tracking_uri)
    if threshold is not None:
        data.threshold = threshold
    notes: list[str] = []
    for other_name in include:
        try:
            other = load_with_archive(other_name, scale=data.scale, tracking_uri=tracking_uri)
        except PlotError:
            notes.append(f"--include {other_name}: no tracked or archived trial of it at scale "
                         f"{data.scale!r}, nothing included")
            continue
        added = include_trials(data, other)
        archived = sum(r.origin == "archive" for r in added)
        sources = [f"{n} from {where}" for n, where in (
            (len(added) - archived, f"its run {other.parent_name}"), (archived, "its archive")) if n]
        notes.append(f"{len(added)} trial(s) from sweep {other_name!r} included"
                     + (f" ({', '.join(sources)})" if sources else ""))
    if finished_only:
        data.runs = [r for r in data.runs if not math.isnan(r.steps_done) and not is_unfinished(r)]
    if not data.runs:
        raise PlotError(f"sweep {name!r} (run {data.parent_name!r}) has no trials to plot")
    out = Path(out_dir) if out_dir else results_dir(name, data.scale)
    out.mkdir(parents=True, exist_ok=True)
    scores = expert_scores(experts_json)
    if scores is None:
        notes.append("results/experts.json not found (run `make experts-table`): no expert "
                     "score lines")
    paths = [plot_eval(data, out, scores, notes), plot_train_eval(data, out, scores, notes)]
    if (schedules := plot_beta_schedules(data, out, notes)) is not None:
        paths.append(schedules)
    md = out / "summary.md"
    md.write_text(summary_markdown(data, scores, notes))
    paths.append(md)
    paths.append(write_curves_csv(data, out / "curves.csv"))
    if any("degrade_kind" in r.params for r in data.runs):  # the degradation sweep
        from tte.platform.report import degrade_report

        doc = degrade_report.DOC if data.scale == "paper" and out_dir is None else None
        paths += degrade_report.write_report(data.runs, data.scale, out, doc=doc,
                                             every_cell=doc is not None)
    if data.parent_id != ARCHIVE_ONLY:
        _attach(data, paths, tracking_uri)
    for n in sorted(set(notes)):
        print(f"[tte] note: {n}")
    return paths


def _attach(data: SweepData, paths: Sequence[Path], tracking_uri: str | None) -> None:
    """The figures and tables as artifacts of the sweep's parent run (``report/``), where
    the MLflow UI shows them beside the per-method curves; a warning if that fails."""
    from tte.platform.track.aggregate import log_artifacts

    try:
        log_artifacts(data.parent_id, paths, tracking_uri)
    except Exception as exc:  # noqa: BLE001 - the files are written; the upload is a bonus
        print(f"[tte] warning: figures not attached to MLflow run {data.parent_name}: {exc}",
              flush=True)
