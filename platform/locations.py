"""Where the platform keeps things on disk: the one module that knows the paths.

- ``runs/`` (``$TTE_RUNS_DIR``, git-ignored): a checkout's run state, the MLflow SQLite
  store and the Tune experiments (``runs/ray_results``, or ``$TTE_STORAGE_PATH``).
- ``results/`` (``$TTE_ARCHIVE_DIR`` for the trial archive): figures, tables and the
  trial archive, kept in the repository.

A Tune experiment of a sweep is ``<storage>/<sweep>/<scale>-<YYYYmmdd-HHMMSS>/``; it holds
the sweep's spec (:data:`SPEC_FILE`) so that it can be resumed.  Stdlib only: every
sub-package of the platform imports it.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent  # platform/locations.py -> the repo
RESULTS_DIR = REPO_ROOT / "results"
SPEC_FILE = "tte_sweep.pkl"  # the SweepSpec of an experiment, for resume (cloudpickle)
SPEC_JSON = "tte_sweep.json"  # the same, readable (and the trials' start order)


def runs_dir() -> Path:
    """``$TTE_RUNS_DIR`` or ``<repo>/runs`` (git-ignored): MLflow DB, Ray results."""
    return Path(os.environ.get("TTE_RUNS_DIR") or REPO_ROOT / "runs").resolve()


def runs_artifacts_dir() -> Path:
    """Where ``mlflow ui`` keeps artifacts (``runs/mlartifacts``)."""
    return runs_dir() / "mlartifacts"


def results_dir(name: str, scale: str | None = None, root: Path | None = None) -> Path:
    """Where a sweep's figures and tables go: ``results/<sweep>/`` for the paper scale (what
    the repository reports), ``results/<sweep>/<scale>/`` for any other (a smoke run never
    overwrites the reported figures); under ``root`` instead of ``results/`` if given."""
    base = (root or RESULTS_DIR) / name
    return base if scale in (None, "paper") else base / scale


def archive_root() -> Path:
    """Root of the trial archive: ``$TTE_ARCHIVE_DIR`` or ``<repo>/results``."""
    return Path(os.environ.get("TTE_ARCHIVE_DIR") or RESULTS_DIR)


def storage_root() -> str:
    """Where Tune experiments live: ``$TTE_STORAGE_PATH`` or ``runs/ray_results``."""
    return os.environ.get("TTE_STORAGE_PATH") or str(runs_dir() / "ray_results")


def sweep_root(name: str) -> Path:
    """The directory of sweep ``name``'s Tune experiments."""
    return Path(storage_root()) / name


def last_written(experiment_dir: Path) -> float:
    """mtime (s) of the newest Tune ``experiment_state-*.json`` of a run; 0 if none."""
    return max((f.stat().st_mtime for f in experiment_dir.glob("experiment_state-*.json")),
               default=0.0)


def experiments(name: str, scale: str | None = None) -> list[Path]:
    """The experiment directories of sweep ``name`` (and scale), most recently active
    first: the one whose Tune state was written last, so a resumed run comes before a run
    started in between. Directories without a state file come last, by name (start
    time)."""
    root = sweep_root(name)
    if not root.is_dir():
        return []
    dirs = [d for d in root.iterdir() if d.is_dir() and (d / SPEC_FILE).is_file()
            and (scale is None or d.name.rsplit("-", 2)[0] == scale)]
    return sorted(dirs, key=lambda d: (last_written(d), d.name), reverse=True)


def latest_experiment(name: str, scale: str | None = None) -> Path | None:
    """The most recently active experiment directory of sweep ``name`` (see
    :func:`experiments`), or None."""
    return next(iter(experiments(name, scale)), None)


def in_repo(path: str | Path) -> str:
    """``path`` as a committed file stores it: under the runs dir as ``runs/ray_results/...``
    (wherever ``$TTE_RUNS_DIR`` puts it), else relative to the repository where it lies
    inside it, else absolute; :func:`from_repo` reads it back."""
    path = Path(path).resolve()
    if path.is_relative_to(runs := runs_dir()):
        return str(Path("runs") / path.relative_to(runs))
    return str(path.relative_to(REPO_ROOT)) if path.is_relative_to(REPO_ROOT) else str(path)


def from_repo(stored: str | Path) -> Path:
    """The absolute path of one that :func:`in_repo` stored."""
    path = Path(stored)
    if path.is_absolute():
        return path
    if path.parts[:1] == ("runs",):
        return runs_dir().joinpath(*path.parts[1:])
    return REPO_ROOT / path
