"""The degradation sweep's figure per axis: normalised score and final return against σ."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tte.algorithms import methods as method_table
from tte.platform.report.degrade_lines import Report, final_list, label, mean_final
from tte.platform.report.degrade_scores import AXES, CLEAN, axis_cells

DODGE = 0.03  # the side step between two methods' points, a fraction of the σ range


def dodged(xs: list[float], index: int, count: int) -> list[float]:
    """The σ levels ``xs`` (two or more distinct) stepped aside for line ``index`` of
    ``count``: by ``DODGE`` of their range per line, the lines centred on the levels."""
    step = DODGE * (max(xs) - min(xs))
    return [x + step * (index - (count - 1) / 2) for x in xs]


def drawn_right_to_left(kind: str, xs: list[float]) -> bool:
    """Whether axis ``kind`` runs from right to left, so that its expert degrades
    rightwards: its clean σ lies above its degraded levels (the mismatch axis's 0.5 m)."""
    return AXES[kind][1] > min(xs)


def plot_axes(report: Report, out: Path) -> list[Path]:
    """``degrade_<kind>.png``, two panels against σ, one line per expert-using method: the
    IQM normalised score (band: the CI, or the range below 5 seeds; a note where no score
    is defined) and the mean final return on the clean env (band: the seeds' range) with
    the degraded expert's J_expert over the seeds run; the references as dotted levels on
    both; the expert degrades from left to right.  Each line's points sit a little to the
    side of σ (the ticks), so that equal values stay visible."""
    import matplotlib.pyplot as plt

    paths = []
    for kind, (xlabel, _) in AXES.items():
        points = axis_cells(report.cells, kind)
        if len(points) < 2:
            continue
        xs = [x for x, _ in points]
        expert_users = [m for m in report.methods if method_table.get(m).uses_expert]
        lines = len(expert_users) + 1  # and the degraded expert's, the last
        fig, (score_ax, return_ax) = plt.subplots(1, 2, figsize=(12.5, 3.9), sharex=True)
        for method in report.methods:
            row = method_table.get(method)
            if not row.uses_expert:
                e, j = report.iqm(method, CLEAN), mean_final(report, method, CLEAN)
                if math.isfinite(e.point):
                    score_ax.axhline(e.point, color=row.color, ls=":")
                if math.isfinite(j):
                    return_ax.axhline(j, color=row.color, ls=":", label=f"{label(method)} (no expert)")
                continue
            style = "--" if row.needs_expert_at_deployment else "-"
            at = dodged(xs, expert_users.index(method), lines)
            est = [report.iqm(method, c) for _, c in points]
            score_ax.plot(at, [e.point for e in est], style, marker="o", color=row.color)
            score_ax.fill_between(at, [e.lo for e in est], [e.hi for e in est], color=row.color, alpha=0.15)
            finals = [final_list(report, method, c) for _, c in points]
            return_ax.plot(at, [np.mean(f) if f else math.nan for f in finals], style, marker="o",
                           color=row.color, label=label(method))
            return_ax.fill_between(at, [min(f) if f else math.nan for f in finals],
                                   [max(f) if f else math.nan for f in finals], color=row.color, alpha=0.15)
        return_ax.plot(dodged(xs, lines - 1, lines),
                       [report.expert_over_run_seeds(c) for _, c in points], "k--", marker="x",
                       label="degraded expert alone (J_expert, the seeds run)")
        if not any(math.isfinite(report.iqm(m, c).point) for m in report.methods for _, c in points
                   if c != CLEAN):
            score_ax.text(0.5, 0.5, "no score defined:\nJ_expert = J_ref in every cell run",
                          transform=score_ax.transAxes, ha="center", va="center", color="0.4")
        score_ax.axhline(0.0, color="0.5", lw=0.8)
        score_ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
        score_ax.set_xticks(xs)
        if drawn_right_to_left(kind, xs):
            score_ax.invert_xaxis()
        score_ax.set(xlabel=xlabel, ylabel="normalised score (IQM)",
                     title=f"CartPole, {kind} (0: degraded expert, 1: J_ref)")
        return_ax.set(xlabel=xlabel, ylabel="final return, clean env (mean over seeds)",
                      title=f"CartPole, {kind}: the agent alone")
        return_ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
        fig.tight_layout()
        path = out / f"degrade_{kind}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths
