"""Trained agents on disk: Tune trial dirs and RLlib checkpoints of the TTE algorithm.

A target is a sweep name (its newest experiment under ``runs/ray_results``), a trial dir
(its newest readable ``checkpoint_*``) or a checkpoint dir.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tte.platform.plots import PlotError

MODULE_PATH = Path("learner_group") / "learner" / "rl_module" / "default_policy"


def trial_dirs(targets: Sequence[str], scale: str | None = None) -> tuple[list[tuple[Path, bool]], str | None]:
    """``[(dir, named explicitly)]`` for the targets, and the sweep name if one was given."""
    from tte.platform.runner import latest_experiment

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
    if (path / MODULE_PATH).is_dir():
        return [path]
    ckpts = sorted((p for p in path.glob("checkpoint_*") if (p / MODULE_PATH).is_dir()),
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


def load_module(checkpoints: Sequence[Path]) -> tuple[Any, Path]:
    """The trained ``TTETorchRLModule`` of the newest readable checkpoint (a running sweep
    may be writing or rotating the newest one) and that checkpoint."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    errors = []
    for ckpt in checkpoints:
        try:  # pyarrow wants an absolute path
            module = RLModule.from_checkpoint(str((Path(ckpt) / MODULE_PATH).resolve()))
        except Exception as exc:  # noqa: BLE001 - fall back to the previous checkpoint
            errors.append(f"{ckpt.name}: {exc}")
            continue
        module.eval()
        return module, ckpt
    raise PlotError(f"no readable checkpoint: {'; '.join(errors)}")
