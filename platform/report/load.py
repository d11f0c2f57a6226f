"""Loading a sweep for a report: its trials from the MLflow store (the most recently
active parent run) merged with the trial archive, or the archive alone (a fresh clone),
and the experts' scores of ``results/experts.json``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tte.platform import provenance
from tte.platform.locations import RESULTS_DIR
from tte.platform.report import archive
from tte.platform.report.data import (
    ARCHIVE_ONLY,
    EVAL_KEY,
    EXPERT_FRACTION_KEY,
    HYBRID_KEY,
    NOISY_KEY,
    SKIP_LENGTH_KEY,
    TRAIN_KEY,
    PlotError,
    RunData,
    SweepData,
)
from tte.platform.track import read, store


def load_sweep(name: str, scale: str | None = None, run_id: str | None = None,
               tracking_uri: str | None = None,
               experiment_dir: str | Path | None = None) -> SweepData:
    """The most recently active parent run of sweep ``name`` (or ``run_id``, or the one of
    Tune experiment ``experiment_dir``) and its trials' curves."""
    if not store.store_exists(tracking_uri):
        raise PlotError(f"no MLflow store at {tracking_uri or store.default_tracking_uri()}; "
                        f"run `make sweep EXP={name}` first")
    c = store.client(tracking_uri)
    if run_id:
        try:
            parent = c.get_run(run_id)
        except Exception:
            raise PlotError(f"no MLflow run {run_id!r}") from None
    else:
        parents = read.parent_runs(name, tracking_uri, scale=scale)
        if experiment_dir is not None:
            parents = [p for p in parents
                       if p.data.tags.get(store.TAG_EXPERIMENT_DIR) == str(experiment_dir)]
        if not parents:
            where = f" at scale {scale!r}" if scale else ""
            raise PlotError(f"no tracked runs of sweep {name!r}{where} in "
                            f"{tracking_uri or store.default_tracking_uri()}; run "
                            f"`make sweep EXP={name}` first")
        parent = parents[0]
    children = read.child_runs(parent.info.run_id, parent.info.experiment_id, tracking_uri)
    runs = []
    for r in children:
        tried = read.attempts(r.info.run_id, mlflow_client=c)  # once per run, both curves
        curves = [read.metric_curve(r.info.run_id, key, mlflow_client=c, trial_attempts=tried)
                  for key in (EVAL_KEY, TRAIN_KEY)]
        noisy, hybrid, skips, expert = (
            read.metric_curve(r.info.run_id, key, mlflow_client=c, trial_attempts=tried)
            if key in r.data.metrics else ((), ())
            for key in (NOISY_KEY, HYBRID_KEY, SKIP_LENGTH_KEY, EXPERT_FRACTION_KEY))
        runs.append(RunData(dict(r.data.params), *curves, eval_noisy=noisy, eval_hybrid=hybrid,
                            skip_length=skips, expert_fraction=expert,
                            steps_done=float(r.data.metrics.get("tte/real_env_steps", math.nan)),
                            wall_s=float(r.data.metrics.get("time_total_s", math.nan)),
                            name=r.info.run_name, parent_run=parent.info.run_name,
                            provenance=_provenance(r), status=r.info.status))
    plot = json.loads(parent.data.tags.get("tte.plot", "{}"))
    return SweepData(
        name=name, parent_id=parent.info.run_id, parent_name=parent.info.run_name,
        scale=parent.data.params.get("scale", "?"), runs=runs,
        panels=plot.get("panels", ["env", "expert"]),
        lines=plot.get("lines", ["method", "beta_schedule"]), labels=plot.get("labels", {}),
        method_labels=plot.get("method_labels", {}), threshold=plot.get("threshold"))


def _provenance(run: Any) -> dict[str, str]:
    """Commit and CPU the trial ran with, how it reached its expert (its tags, see
    :mod:`tte.platform.provenance`), and when it started and last ended."""
    def iso(ms: int | None) -> str | None:
        return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(ms / 1000)) if ms else None

    out = {"commit": run.data.tags.get(provenance.TAG_COMMIT),
           "cpu": run.data.tags.get(provenance.TAG_CPU),
           "expert_hosting": run.data.tags.get(provenance.TAG_HOSTING),
           "started": iso(run.info.start_time), "finished": iso(run.info.end_time)}
    return {k: v for k, v in out.items() if v}


def load_with_archive(name: str, scale: str | None = None, run_id: str | None = None,
                      tracking_uri: str | None = None) -> SweepData:
    """:func:`load_sweep`, with the trial archive: the tracked trials that finished are
    archived, and the archived ones that are not tracked join them. With nothing tracked
    (a fresh clone), the archive alone at ``scale`` (default: its only scale, or
    ``paper``)."""
    try:
        data = load_sweep(name, scale=scale, run_id=run_id, tracking_uri=tracking_uri)
    except PlotError as exc:
        if run_id:
            raise
        return _archived_sweep(name, scale, exc)
    try:
        archive.save(data)
    except OSError as exc:
        print(f"[tte] warning: finished trials not archived: {exc}", flush=True)
    archive.merge(data, archive.load(name, data.scale))
    return data


def _archived_sweep(name: str, scale: str | None, not_tracked: PlotError) -> SweepData:
    held = archive.scales(name)
    if scale is None and len(held) > 1:
        scale = "paper" if "paper" in held else None
        if scale is None:
            raise PlotError(f"{not_tracked}; the archive holds sweep {name!r} at scales "
                            f"{', '.join(held)}: choose one with --scale") from None
    scale = scale or (held[0] if held else None)
    runs = archive.load(name, scale) if scale else []
    if not runs:
        raise not_tracked
    plot = archive.plot_spec(name, scale)
    return SweepData(name=name, parent_id=ARCHIVE_ONLY, parent_name=ARCHIVE_ONLY, scale=scale,
                     runs=runs, panels=plot.get("panels", ["env", "expert"]),
                     lines=plot.get("lines", ["method", "beta_schedule"]),
                     labels=plot.get("labels", {}), method_labels=plot.get("method_labels", {}),
                     threshold=plot.get("threshold"))


def expert_scores(path: Path | None = None) -> dict[tuple[str, str], float] | None:
    """``{(expert, env): mean return}`` from ``results/experts.json`` (None if absent)."""
    path = path or RESULTS_DIR / "experts.json"
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    table = doc.get("results", doc)
    out: dict[tuple[str, str], float] = {}
    for expert, per_env in table.items():
        if not isinstance(per_env, Mapping):
            continue
        for env, entry in per_env.items():
            value = entry.get("mean") if isinstance(entry, Mapping) else entry
            if isinstance(value, int | float):
                out[(expert, env)] = float(value)
    return out


def save_tracked(sweep: str, scale: str, experiment_dir: str | Path | None = None,
                 tracking_uri: str | None = None) -> list[Path]:
    """:func:`archive.save` for the tracked run of Tune experiment ``experiment_dir``
    (default: the sweep's most recently active run) in MLflow store ``tracking_uri``
    (default: the project's); ``[]`` if the store tracks no run of ``sweep`` at ``scale``."""
    try:
        data = load_sweep(sweep, scale=scale, experiment_dir=experiment_dir,
                          tracking_uri=tracking_uri)
    except PlotError:  # nothing tracked: nothing to archive
        return []
    return archive.save(data)
