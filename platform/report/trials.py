"""Trained agents on disk: Tune trial dirs and their checkpoints, read without RLlib.

A target is a sweep name (its most recently active experiment, :mod:`tte.platform.locations`),
a trial dir (its newest readable ``checkpoint_*``) or a checkpoint dir.  A seed pack's
trial holds one agent per member (:func:`agents`).  The agent of a
checkpoint is read by :func:`tte.algorithms.checkpoint.load_policy`.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tte.algorithms.checkpoint import CheckpointError, is_checkpoint, load_policy
from tte.algorithms.policy import SkipPolicy
from tte.platform.locations import latest_experiment
from tte.platform.report.data import PlotError


def trial_dirs(targets: Sequence[str], scale: str | None = None) -> tuple[list[tuple[Path, bool]], str | None]:
    """``[(dir, named explicitly)]`` for the targets, and the sweep name if one was given."""
    dirs: list[tuple[Path, bool]] = []
    name = None
    for target in targets:
        if Path(target).exists():
            dirs.append((Path(target), True))
            continue
        exp = latest_experiment(target, scale)
        if exp is None:
            raise PlotError(f"{target!r} is neither a path nor a sweep with runs under runs/ray_results")
        name = target
        dirs += [(d, False) for d in sorted(exp.iterdir()) if d.is_dir() and list(d.glob("checkpoint_*"))]
    if not dirs:
        raise PlotError(f"no trials with checkpoints in {', '.join(targets)}")
    return dirs, name


def find_checkpoints(path: Path) -> list[Path]:
    """Checkpoint dirs, newest first: the path itself, or a trial dir's ``checkpoint_*``."""
    path = Path(path)
    if is_checkpoint(path):
        return [path]
    ckpts = sorted((p for p in path.glob("checkpoint_*") if is_checkpoint(p)),
                   key=lambda p: p.name, reverse=True)
    if not ckpts:
        raise PlotError(f"no RLlib checkpoint with a learner module under {path}")
    return ckpts


def trial_params(checkpoint: Path) -> dict[str, Any]:
    """The trial's grid point (``params.json`` next to the checkpoint), or {}."""
    for candidate in (checkpoint / "params.json", checkpoint.parent / "params.json"):
        if candidate.is_file():
            return json.loads(candidate.read_text()).get("tte", {})
    return {}


def agents(params: dict[str, Any], default: str) -> list[tuple[str, int | None]]:
    """``[(title, member)]``: the agents a trial's checkpoint holds: one, titled by the
    trial's name (``default`` if unknown), ``member`` None; or for a seed pack's trial
    (``params["members"]``), each member by its own trial name and its index in the pack; a
    pack left with one member trained it alone, so it holds that one agent as a single trial."""
    members = params.get("members")
    if members and len(members) > 1:
        return [(str(m["name"]), i) for i, m in enumerate(members)]
    if members:
        return [(str(members[0]["name"]), None)]
    return [(str(params.get("name", default)), None)]


def newest_policy(checkpoints: Sequence[Path], member: int | None = None
                  ) -> tuple[SkipPolicy, Path]:
    """The trained policy of the newest readable checkpoint (a running sweep may be writing
    or rotating the newest one) and that checkpoint; of a seed pack's ``member`` (its index)
    if given, through ``load_policy(checkpoint, member=...)``."""
    if member is not None and "member" not in inspect.signature(load_policy).parameters:
        raise PlotError(f"{checkpoints[0].parent} holds a seed pack: reading its members needs "
                        "tte.algorithms.checkpoint.load_policy(..., member=i), which this "
                        "checkout does not have")
    errors = []
    for ckpt in checkpoints:
        try:
            if member is None:
                return load_policy(ckpt), ckpt
            return load_policy(ckpt, member=member), ckpt
        except CheckpointError as exc:  # fall back to the previous checkpoint
            errors.append(f"{ckpt.name}: {exc}")
    raise PlotError(f"no readable checkpoint: {'; '.join(errors)}")
