"""The trial archive: finished trials' curves, kept with the results in the repository.

Run state (Tune experiments, checkpoints, the MLflow SQLite file) lives under ``runs/``,
which is git-ignored and belongs to one checkout. What a fresh clone keeps of a finished
trial is its archive record, one small JSON file::

    results/<sweep>/trials/<scale>/<trial name>-<steps>steps.json
    {"name": ..., "params": {...}, "steps_done": ..., "wall_s": ..., "run": ...,
     "eval": [[step, return], ...], "train": [[step, return], ...]}

and ``sweep.json`` beside them, how the sweep's plots group its trials (panels, lines,
labels, threshold), for a plot drawn from the archive alone.

``params`` are the trial's MLflow params (:meth:`tte.sweeps.TrialPoint.params`): a record
stands for a grid point only if every param matches. ``tte plot`` and ``tte sweep`` write
records of the finished trials they see; ``tte plot`` draws the tracked trials and the
archived ones it has not tracked, and ``tte sweep --resume-or-start`` does not run again a
trial that the archive holds as finished, under this sweep or another (every param but the
sweep's name matches: the ``wind`` sweep's trials are the windy part of ``lunarlander``'s
grid). ``$TTE_ARCHIVE_DIR`` replaces ``results/``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from tte.platform.plots import RESULTS_DIR, RunData, SweepData, is_finished

RECORDS = "*steps.json"  # a trial record's file name: <trial name>-<steps>steps.json
PLOT_FILE = "sweep.json"


def archive_root() -> Path:
    """``$TTE_ARCHIVE_DIR`` or ``<repo>/results``."""
    return Path(os.environ.get("TTE_ARCHIVE_DIR") or RESULTS_DIR)


def trials_dir(sweep: str, scale: str, root: Path | None = None) -> Path:
    """Where the records of ``sweep`` at ``scale`` live."""
    return (root or archive_root()) / sweep / "trials" / scale


def _same_trial(run: RunData) -> tuple:
    return tuple(sorted(run.params.items()))


def to_record(run: RunData) -> dict[str, Any]:
    """The JSON record of one trial (NaN wall time: ``null``)."""
    return {"name": run.name, "params": dict(sorted(run.params.items())),
            "steps_done": run.steps_done,
            "wall_s": None if math.isnan(run.wall_s) else round(run.wall_s, 1), "run": run.run,
            "eval": [[int(s), float(v)] for s, v in zip(*run.eval, strict=True)],
            "train": [[int(s), float(v)] for s, v in zip(*run.train, strict=True)]}


def from_record(record: dict[str, Any]) -> RunData:
    def curve(points: Sequence[Sequence[float]]) -> tuple[list[int], list[float]]:
        return [int(s) for s, _ in points], [float(v) for _, v in points]

    wall = record.get("wall_s")
    return RunData(params={k: str(v) for k, v in record["params"].items()},
                   eval=curve(record["eval"]), train=curve(record["train"]),
                   steps_done=float(record["steps_done"]),
                   wall_s=math.nan if wall is None else float(wall),
                   name=record["name"], run=record.get("run", ""), archived=True)


def record_path(run: RunData, sweep: str, scale: str, root: Path | None = None) -> Path:
    return trials_dir(sweep, scale, root) / f"{run.name}-{run.get('steps')}steps.json"


def save(data: SweepData, root: Path | None = None) -> list[Path]:
    """Write a record for each finished, tracked trial of ``data`` (an archived one is
    already there); returns the files written or rewritten (a record whose content has
    not changed is left alone)."""
    written = []
    plot = {"panels": data.panels, "lines": data.lines, "labels": data.labels,
            "method_labels": data.method_labels, "threshold": data.threshold}
    for run in data.runs:
        if run.archived or not run.name or not is_finished(run):
            continue
        path = record_path(run, data.name, data.scale, root)
        text = json.dumps(to_record(run), indent=1) + "\n"
        if path.is_file() and path.read_text() == text:
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    if written:
        (trials_dir(data.name, data.scale, root) / PLOT_FILE).write_text(
            json.dumps(plot, indent=1) + "\n")
    return written


def plot_spec(sweep: str, scale: str, root: Path | None = None) -> dict[str, Any]:
    """The grouping ``save`` wrote for ``sweep`` at ``scale`` ({} if none)."""
    path = trials_dir(sweep, scale, root) / PLOT_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def load(sweep: str, scale: str, root: Path | None = None) -> list[RunData]:
    """The archived trials of ``sweep`` at ``scale`` (none: ``[]``); raises
    :class:`~tte.platform.plots.PlotError` naming a file that is not a record."""
    from tte.platform.plots import PlotError

    runs = []
    for path in sorted(trials_dir(sweep, scale, root).glob(RECORDS)):
        try:
            runs.append(from_record(json.loads(path.read_text())))
        except (ValueError, KeyError, TypeError) as exc:
            raise PlotError(f"{path} is not a trial record ({exc})") from None
    return runs


def load_all(scale: str, root: Path | None = None,
             among: Callable[[str], bool] = lambda sweep: True) -> list[RunData]:
    """The archived trials at ``scale`` of every sweep whose name passes ``among``."""
    base = root or archive_root()
    sweeps = sorted(p.parent.parent.name for p in base.glob(f"*/trials/{scale}")
                    if p.is_dir()) if base.is_dir() else []
    return [run for sweep in sweeps if among(sweep) for run in load(sweep, scale, root)]


def scales(sweep: str, root: Path | None = None) -> list[str]:
    """The scales the archive holds trials of for ``sweep``."""
    base = (root or archive_root()) / sweep / "trials"
    return sorted(p.name for p in base.iterdir() if p.is_dir() and any(p.glob(RECORDS))) \
        if base.is_dir() else []


def merge(data: SweepData, archived: Sequence[RunData]) -> int:
    """Add to ``data`` the archived trials it does not track itself (same params); returns
    how many. A tracked trial wins over its record: it may have run further."""
    have = {_same_trial(r) for r in data.runs}
    added = [r for r in archived if _same_trial(r) not in have]
    data.runs.extend(added)
    return len(added)


def _same_setting(params: dict[str, str]) -> tuple:
    return tuple(sorted((k, v) for k, v in params.items() if k != "sweep"))


def finished_names(points: Iterable[Any], runs: Sequence[RunData]) -> tuple[str, ...]:
    """Names of the grid ``points`` (:class:`~tte.sweeps.TrialPoint`) that one of ``runs``
    ran to the end with the point's params (in whichever sweep: its name may differ)."""
    done = {_same_setting(r.params) for r in runs if is_finished(r)}
    return tuple(p.name for p in points if _same_setting(p.params()) in done)
