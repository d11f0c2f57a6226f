"""Resuming a sweep: the spec an experiment saved, and which experiment a resume continues.

An experiment directory keeps the :class:`~tte.sweeps.SweepSpec` it was started with
(``tte_sweep.pkl``, and ``tte_sweep.json`` with the trials' start order).  A resume of a
spec continues the most recently active experiment of its sweep and scale that has the
same grid and trial settings; ``tte sweep --resume`` (and ``run_sweep(resume=True)``)
otherwise the most recently active one, with its own grid.
"""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path
from typing import Any

from tte.platform.locations import SPEC_FILE, SPEC_JSON, experiments, latest_experiment, sweep_root
from tte.sweeps.packs import describe, pack_size, packs
from tte.sweeps.spec import SweepError, SweepSpec

#: what else two runs of one grid must share to be the same run (``--resume-or-start``)
TRIAL_SETTINGS = ("steps", "eval_interval", "eval_episodes", "steps_per_iteration", "max_skip",
                  "overrides", "beta_kwargs")


def save_spec(spec: SweepSpec, exp_dir: Path, summary: dict[str, Any] | None = None) -> None:
    """Write ``spec`` (cloudpickle: it may hold objects) and a readable summary with the
    trials' start order into ``exp_dir``."""
    import cloudpickle

    exp_dir.mkdir(parents=True, exist_ok=True)
    (exp_dir / SPEC_FILE).write_bytes(cloudpickle.dumps(spec))
    summary = {"describe": describe(spec), **(summary or {}),
               "trial_names": [pack.name for pack in packs(spec)]}
    (exp_dir / SPEC_JSON).write_text(json.dumps(summary, indent=1))


def load_saved_spec(exp_dir: Path) -> SweepSpec:
    """The spec experiment ``exp_dir`` was started with.  One saved by a version that did not
    save which methods kept one seed per trial takes them from its saved trial names."""
    spec = pickle.loads((exp_dir / SPEC_FILE).read_bytes())
    if spec.single_seed_methods is None:
        spec.single_seed_methods = single_seed_methods_of(saved_trial_order(exp_dir) or [],
                                                          spec.methods)
    return spec


#: a pack's seeds label at the end of a trial name (``-s0-s2``, ``-s0+s2+s5``)
_PACK_LABEL = re.compile(r"-s\d+(-s\d+|(\+s\d+)+)$")


def single_seed_methods_of(names: list[str], methods: list[str]) -> tuple[str, ...]:
    """The ``methods`` none of whose trials in ``names`` is a pack (a trial name starts with
    its method; a pack's ends with its seeds label)."""
    packed = {name.split("-", 1)[0] for name in names if _PACK_LABEL.search(name)}
    return tuple(m for m in methods if m not in packed)


def saved_trial_order(exp_dir: Path) -> list[str] | None:
    """The trial names in the order the experiment was started with (None: not saved)."""
    path = exp_dir / SPEC_JSON
    names = json.loads(path.read_text()).get("trial_names") if path.is_file() else None
    return list(names) if isinstance(names, list) else None


def same_grid(a: SweepSpec, b: SweepSpec) -> bool:
    """Same grid and the same trial settings (real-step budget, evaluation, overrides, seed
    packs: what ``--resume-or-start`` continues); the trials each left out as finished
    earlier may differ."""
    def names(spec: Any) -> set[str]:
        return {p.name for p in spec.points(include_skipped=True)}

    return names(a) == names(b) and pack_size(a) == pack_size(b) and all(
        getattr(a, k, None) == getattr(b, k, None) for k in TRIAL_SETTINGS)


def same_grid_experiment(spec: SweepSpec) -> Path | None:
    """The most recently active run of ``spec``'s sweep and scale with its grid and budget
    (what ``--resume-or-start`` continues), or None: runs of other grids beside it (e.g.
    ``--methods ours`` and ``--methods td3`` of one sweep, run side by side) stay apart."""
    for d in experiments(spec.name, spec.scale):
        if same_grid(load_saved_spec(d), spec):
            return d
    return None


def experiment_to_resume(spec: SweepSpec, any_grid: bool = True,
                         required: bool = False) -> Path | None:
    """The experiment a resume of ``spec`` continues: :func:`same_grid_experiment`, else
    with ``any_grid`` the most recently active experiment of the sweep and scale (it runs
    its own grid).  None if there is none; with ``required`` a :class:`SweepError`."""
    found = same_grid_experiment(spec)
    if found is None and any_grid:
        found = latest_experiment(spec.name, spec.scale)
    if found is None and required:
        raise SweepError(f"nothing to resume for sweep {spec.name!r} at scale "
                         f"{spec.scale!r} under {sweep_root(spec.name)}")
    return found
