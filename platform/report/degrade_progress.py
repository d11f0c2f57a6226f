"""The degradation sweep's grid so far: per cell and method, how many seeds have finished,
the command that runs the rest and about how long the rest takes."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

from tte.platform.report.data import RunData, pack_key
from tte.platform.report.degrade_lines import cell_name, label
from tte.platform.report.degrade_scores import CLEAN, Cell
from tte.sweeps.spec import TrialPoint


def point_cell(point: TrialPoint) -> Cell:
    """The cell of a grid point; the clean cell for a method that uses no expert."""
    return CLEAN if point.degrade is None else (point.degrade[0], float(point.degrade[1]))


def seconds_per_seed(runs: Sequence[RunData], hosting: str = "in_process") -> dict[str, float]:
    """Per method: the mean wall time of one seed over its finished ``runs``, in seconds. The
    members of a seed pack (:func:`~tte.platform.report.data.pack_key`) share its wall time.
    Where some of a method's runs reached their expert as ``hosting`` says (their
    provenance's ``expert_hosting``), only those count: the rest of the grid runs that way."""
    packs: dict[tuple, list[RunData]] = {}
    for r in runs:
        if math.isfinite(r.wall_s):
            key = (r.get("method"), pack_key(r) or r.name)
            packs.setdefault(key, []).append(r)
    so_hosted = {key: any(r.provenance.get("expert_hosting") == hosting for r in pack)
                 for key, pack in packs.items()}
    hosted = {method for (method, *_), yes in so_hosted.items() if yes}
    per_seed: dict[str, list[float]] = {}
    for key, pack in packs.items():
        method = key[0]
        if method in hosted and not so_hosted[key]:
            continue
        walls = [r.wall_s for r in pack]
        per_seed.setdefault(method, []).extend([max(walls) / len(walls)] * len(walls))
    return {m: sum(v) / len(v) for m, v in per_seed.items()}


def time_left(points: Sequence[TrialPoint], finished: Collection[str],
              per_seed: Mapping[str, float]) -> tuple[float, list[str]]:
    """Seconds of trial time that the unfinished ``points`` take at ``per_seed`` (see
    :func:`seconds_per_seed`), and the methods left that no finished trial has timed."""
    rest = [p.method for p in points if p.name not in finished]
    untimed = [m for m in dict.fromkeys(rest) if m not in per_seed]
    return sum(per_seed.get(m, 0.0) for m in rest), untimed


def time_left_text(points: Sequence[TrialPoint], finished: Collection[str],
                   per_seed: Mapping[str, float]) -> str:
    """One sentence: about how many hours of trial time the rest of the grid takes."""
    seconds, untimed = time_left(points, finished, per_seed)
    each = ", ".join(f"{label(m)} {per_seed[m] / 3600:.2f} h" for m in dict.fromkeys(
        p.method for p in points) if m in per_seed)
    text = (f"At the finished trials' mean wall time per seed ({each}; a pack's time shared "
            "among its seeds; only the trials that reached their expert as that command does, "
            f"where a method has such), the rest takes about {seconds / 3600:.0f} h of trial time, "
            "less in wall time where trials run side by side")
    if untimed:
        text += f"; not counted: {', '.join(label(m) for m in untimed)}, not timed yet"
    return text + "."


def progress_table(points: Sequence[TrialPoint], finished: Collection[str],
                   command: str, per_seed: Mapping[str, float] | None = None) -> list[str]:
    """One row per cell of the grid, one column per method: ``finished/seeds`` of that
    line (``–`` where the grid has no such line), then the count over the grid and
    ``command``, which runs what is left (a finished trial is not run again), and, given
    ``per_seed`` (:func:`seconds_per_seed`), about how long that takes."""
    methods = list(dict.fromkeys(p.method for p in points))
    cells = list(dict.fromkeys(point_cell(p) for p in points))
    lines: dict[tuple[str, Cell], list[bool]] = {}
    for p in points:
        lines.setdefault((p.method, point_cell(p)), []).append(p.name in finished)
    out = ["| cell | " + " | ".join(label(m) for m in methods) + " |",
           "|---|" + "---|" * len(methods)]
    for cell in cells:
        row = [f"{sum(done)}/{len(done)}" if (done := lines.get((m, cell))) else "–"
               for m in methods]
        out.append(f"| {cell_name(cell)} | " + " | ".join(row) + " |")
    done = sum(p.name in finished for p in points)
    out.append("")
    if done == len(points):
        out.append(f"All {len(points)} seed-trials of the grid have finished.")
    else:
        out.append(f"{done} of the grid's {len(points)} seed-trials have finished. "
                   f"{command} runs the other {len(points) - done}; `tte sweep` with "
                   "`--cells` and `--methods` runs a part of them.")
        if per_seed:
            out.append("")
            out.append(time_left_text(points, finished, per_seed))
    return out
