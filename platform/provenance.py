"""Provenance of a result: the code's commit, the CPU and the time, recorded with it.

A trial's MLflow run carries ``tte.commit`` and ``tte.cpu`` tags from its start, and
``tte.expert_hosting`` where it has an expert; its archive record carries the same fields,
the benchmarks' JSON the commit, CPU and date (:func:`stamp`).  Stdlib only.
"""

from __future__ import annotations

import platform
import subprocess
import time
from functools import cache

from tte.platform.locations import REPO_ROOT

TAG_COMMIT, TAG_CPU, TAG_HOSTING = "tte.commit", "tte.cpu", "tte.expert_hosting"


@cache
def commit() -> str:
    """The checkout's commit (short hash, ``+changes`` if tracked files differ from it), or
    ``unknown`` outside a git checkout."""
    try:
        head = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--short=12", "HEAD"],
                              capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head}+changes" if dirty else head


@cache
def cpu() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def tags() -> dict[str, str]:
    """The provenance tags of an MLflow run started now."""
    return {TAG_COMMIT: commit(), TAG_CPU: cpu()}


def expert_hosting(expert: str | None, services: list[str]) -> str | None:
    """How a trial reaches its ``expert`` (its name param): ``"service"``, a shared Ray actor
    it queries (``services``, the expert services it uses, name it), ``"in_process"``, built
    inside the trial, or None for a trial without an expert (``"none"``)."""
    if not expert or expert == "none":
        return None
    return "service" if expert in services else "in_process"


def stamp() -> dict[str, str]:
    """Commit, CPU and the date (UTC, ISO 8601) for a result written now."""
    return {"commit": commit(), "cpu": cpu(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
