"""The degradation sweep's grid so far: per cell and method, how many seeds have finished,
and the command that runs the rest."""

from __future__ import annotations

from collections.abc import Collection, Sequence

from tte.platform.report.degrade_lines import cell_name, label
from tte.platform.report.degrade_scores import CLEAN, Cell
from tte.sweeps.spec import TrialPoint


def point_cell(point: TrialPoint) -> Cell:
    """The cell of a grid point; the clean cell for a method that uses no expert."""
    return CLEAN if point.degrade is None else (point.degrade[0], float(point.degrade[1]))


def progress_table(points: Sequence[TrialPoint], finished: Collection[str],
                   command: str) -> list[str]:
    """One row per cell of the grid, one column per method: ``finished/seeds`` of that
    line (``–`` where the grid has no such line), then the count over the grid and
    ``command``, which runs what is left (a finished trial is not run again)."""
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
    return out
