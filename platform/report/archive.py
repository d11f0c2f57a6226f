"""The trial archive: finished trials' curves, kept with the results in the repository.

Run state (Tune experiments, checkpoints, the MLflow SQLite file) lives under ``runs/``,
which is git-ignored and belongs to one checkout. What a fresh clone keeps of a finished
trial is its archive record, one small JSON file::

    results/<sweep>/trials/<scale>/<trial name>-<steps>steps-<setting hash>.json
    {"name": ..., "params": {...}, "steps_done": ..., "wall_s": ..., "parent_run": ...,
     "provenance": {"commit": ..., "cpu": ..., "expert_hosting": ..., "started": ...,
                    "finished": ...},
     "eval": [[step, return], ...], "train": [[step, return], ...]}

(and ``"eval_noisy"``, the same pairs on the noisy env, for an observation-noise trial;
``"eval_hybrid"``, IBRL's hybrid with the clean expert on the evaluations' episodes;
``"skip_length"`` and ``"expert_fraction"``, ``[step, value]`` per training iteration:
real env steps per agent decision and the expert's share of the real steps, where the
trial logged them, see :mod:`tte.platform.report.skip_use`)

(``expert_hosting``: ``service`` or ``in_process``, see :func:`tte.platform.provenance.expert_hosting`;
absent for a trial without an expert, and in records written before trials were tagged with it)

and ``sweep.json`` beside them, how the sweep's plots group its trials (panels, lines,
labels, threshold), for a plot drawn from the archive alone.

``params`` are the trial's MLflow params (:meth:`tte.sweeps.TrialPoint.params`); its
*setting* is every param but the sweep's name and ``seeds_per_trial``: a seed trained in a
seed pack (:mod:`tte.sweeps.packs`, its record's params say the pack size) is the same
experiment as that seed trained alone, so either stands for the other, and it is one
record (one file) whichever ran it last. ``tte plot`` and ``tte sweep`` (as each
trial ends) write records of the finished trials they track; ``tte plot`` draws the tracked
trials and the archived ones they do not replace, and ``tte sweep --resume-or-start`` does
not run again a trial whose setting the archive holds as finished, under this sweep or
another (the ``wind`` sweep's trials are the windy part of ``lunarlander``'s grid), and
copies that record into this sweep's archive so that its plots show it.
``$TTE_ARCHIVE_DIR`` replaces ``results/`` (:mod:`tte.platform.locations`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from tte.platform.locations import archive_root
from tte.platform.report.data import PlotError, RunData, SweepData, is_finished

PLOT_FILE = "sweep.json"  # the plot grouping; every other *.json in a trials dir is a record


def trials_dir(sweep: str, scale: str, root: Path | None = None) -> Path:
    """Where the records of ``sweep`` at ``scale`` live."""
    return (root or archive_root()) / sweep / "trials" / scale


#: the curves a record holds only where its trial has them (RunData fields, record keys)
OPTIONAL_CURVES = ("eval_noisy", "eval_hybrid", "skip_length", "expert_fraction")

#: params that do not make a trial another experiment (the seed pack it trained in)
NOT_SETTING = ("seeds_per_trial",)


def _trial_key(run: RunData) -> tuple:
    return tuple(sorted((k, v) for k, v in run.params.items() if k not in NOT_SETTING))


def setting_key(params: dict[str, str]) -> tuple:
    """What makes two trials the same experiment: every param but the sweep's name and
    :data:`NOT_SETTING`."""
    return tuple(sorted((k, v) for k, v in params.items()
                        if k != "sweep" and k not in NOT_SETTING))


def to_record(run: RunData) -> dict[str, Any]:
    """The JSON record of one trial: curves as ``[real env steps, episode return]`` pairs,
    ``wall_s`` in seconds (0.1 s; ``null`` if unknown); ``eval_noisy`` and ``eval_hybrid``
    only where the trial has such evaluations; ``skip_length`` and ``expert_fraction`` only
    where it logged them."""
    record = {"name": run.name, "params": dict(sorted(run.params.items())),
              "steps_done": run.steps_done,
              "wall_s": None if math.isnan(run.wall_s) else round(run.wall_s, 1),
              "parent_run": run.parent_run,
              "provenance": dict(run.provenance),
              "eval": [[int(s), float(v)] for s, v in zip(*run.eval, strict=True)],
              "train": [[int(s), float(v)] for s, v in zip(*run.train, strict=True)]}
    for key in OPTIONAL_CURVES:
        if len((curve := getattr(run, key))[0]):
            record[key] = [[int(s), float(v)] for s, v in zip(*curve, strict=True)]
    return record


def from_record(record: dict[str, Any]) -> RunData:
    def curve(points: Sequence[Sequence[float]]) -> tuple[list[int], list[float]]:
        return [int(s) for s, _ in points], [float(v) for _, v in points]

    wall = record.get("wall_s")
    return RunData(params={k: str(v) for k, v in record["params"].items()},
                   eval=curve(record["eval"]), train=curve(record["train"]),
                   steps_done=float(record["steps_done"]),
                   wall_s=math.nan if wall is None else float(wall),
                   name=record["name"], parent_run=record.get("parent_run", ""),
                   origin="archive", provenance=dict(record.get("provenance", {})),
                   **{key: curve(record.get(key, [])) for key in OPTIONAL_CURVES})


def record_path(run: RunData, sweep: str, scale: str, root: Path | None = None) -> Path:
    """``<name>-<steps>steps-<hash>.json``: the hash of the setting keeps apart trials of
    one name that differ in a param the name leaves out (an override, the evaluation)."""
    digest = hashlib.sha1(json.dumps(setting_key(run.params)).encode()).hexdigest()[:8]
    return trials_dir(sweep, scale, root) / f"{run.name}-{run.get('steps')}steps-{digest}.json"


def _write(path: Path, content: dict[str, Any]) -> bool:
    """Write ``content`` as JSON unless the file already says exactly that."""
    text = json.dumps(content, indent=1) + "\n"
    if path.is_file() and path.read_text() == text:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return True


def _archivable(run: RunData) -> bool:
    """A trial this sweep tracks itself (not one read from the archive or taken from another
    sweep) that ran its whole budget and did not fail."""
    return run.origin == "tracked" and is_finished(run) and run.status != "FAILED"


def save(data: SweepData, root: Path | None = None) -> list[Path]:
    """Write a record for each finished trial ``data`` tracks itself (:func:`_archivable`),
    and the plot grouping; returns the records written or rewritten (one whose content has
    not changed is left alone).  A failed trial is never archived."""
    written = [path for run in data.runs
               if run.name and _archivable(run)
               and _write(path := record_path(run, data.name, data.scale, root), to_record(run))]
    if any(_archivable(run) for run in data.runs):
        _write(trials_dir(data.name, data.scale, root) / PLOT_FILE,
               {"panels": data.panels, "lines": data.lines, "labels": data.labels,
                "method_labels": data.method_labels, "threshold": data.threshold})
    return written


def adopt(runs: Iterable[RunData], sweep: str, scale: str, root: Path | None = None) -> list[Path]:
    """Copy the records of ``runs`` (finished under another sweep) into ``sweep``'s archive,
    params unchanged (they still name the sweep that ran them); returns the new files."""
    return [path for run in runs
            if _write(path := record_path(run, sweep, scale, root), to_record(run))]


def load(sweep: str, scale: str, root: Path | None = None) -> list[RunData]:
    """The archived trials of ``sweep`` at ``scale`` (none: ``[]``); raises
    :class:`~tte.platform.report.data.PlotError` naming a file that is not a record."""
    runs = []
    for path in sorted(trials_dir(sweep, scale, root).glob("*.json")):
        if path.name == PLOT_FILE:
            continue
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


def plot_spec(sweep: str, scale: str, root: Path | None = None) -> dict[str, Any]:
    """The grouping :func:`save` wrote for ``sweep`` at ``scale`` ({} if none)."""
    path = trials_dir(sweep, scale, root) / PLOT_FILE
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except ValueError:
        raise PlotError(f"{path} is not JSON") from None


def scales(sweep: str, root: Path | None = None) -> list[str]:
    """The scales the archive holds trials of for ``sweep``."""
    base = (root or archive_root()) / sweep / "trials"
    return sorted(p.name for p in base.iterdir()
                  if p.is_dir() and any(f.name != PLOT_FILE for f in p.glob("*.json"))) \
        if base.is_dir() else []


def merge(data: SweepData, archived: Sequence[RunData]) -> int:
    """Add to ``data`` the archived trials it does not track itself (same params); returns
    how many. A tracked trial that has run at least as far as its record replaces it (it
    may have run further); one that has run less (a re-run in progress) gives way to it."""
    records = {_trial_key(r): r for r in archived}
    behind = {key for r in data.runs if (key := _trial_key(r)) in records
              and not (r.steps_done >= records[key].steps_done)}  # NaN: behind
    data.runs = [r for r in data.runs if _trial_key(r) not in behind]
    have = {_trial_key(r) for r in data.runs}
    added = [r for r in archived if _trial_key(r) not in have]
    data.runs.extend(added)
    return len(added)


def finished_elsewhere(points: Iterable[Any], runs: Sequence[RunData]) -> dict[str, RunData]:
    """``{point name: record}`` for the grid ``points`` (:class:`~tte.sweeps.TrialPoint`)
    that one of ``runs`` ran to the end with the point's setting (in whichever sweep)."""
    done = {setting_key(r.params): r for r in runs if is_finished(r)}
    return {p.name: done[key] for p in points if (key := setting_key(p.params())) in done}
