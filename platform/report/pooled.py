"""The pooled view: each method's final returns over the expert's score on every task it
ran, as a performance profile (``results/report/profile.png``) and an IQM across tasks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tte.algorithms import methods
from tte.platform.report import stats
from tte.platform.report.evidence import Evidence
from tte.platform.report.style import LineKey, env_title, line_styles


@dataclass
class Pooled:
    tasks: list[str]  # a reader's name of each task
    scores: dict[str, np.ndarray]  # method label -> [runs, tasks], final / expert score
    seeds: int


def pooled_scores(ev: Evidence, spec: Mapping[str, Any]) -> Pooled | None:
    """Normalised final returns of ``spec["methods"]`` on ``spec["tasks"]`` (None: a task or
    a method is missing, or an expert's score)."""
    labels = methods.labels()
    per_method: dict[str, list[list[float]]] = {labels[m]: [] for m in spec["methods"]}
    names = []
    for task in spec["tasks"]:
        sweep, expert = task["sweep"], task["expert"]
        ours = ev.find(sweep, {"expert": expert})
        if ours is None or (score := ev.scores.get((expert, ours.env))) is None:
            return None
        names.append(env_title(ours.env))
        for m in spec["methods"]:
            line = ev.find(sweep, {"method": m, **({"expert": expert} if _uses_expert(m) else {})},
                           ours.env, like=ours)
            if line is None:
                return None
            per_method[labels[m]].append([f / score for f in line.finals])
    matrices = {m: stats.score_matrix(cols) for m, cols in per_method.items()}
    return Pooled(names, matrices, min(m.shape[0] for m in matrices.values()))


def _uses_expert(method: str) -> bool:
    return methods.METHODS[method].uses_expert


def pooled_table(p: Pooled) -> list[str]:
    """Markdown rows: per method, the IQM of the normalised final returns across tasks and
    the probability of improvement over each other method."""
    names = list(p.scores)
    head = "| method | IQM of final / expert score | " + " | ".join(f"P(> {n})" for n in names) + " |"
    rows = [head, "|" + "---|" * (len(names) + 2)]
    for a in names:
        cells = ["–" if a == b else stats.probability_of_improvement(p.scores[a], p.scores[b]).cell(2)
                 for b in names]
        rows.append(f"| {a} | {stats.iqm(p.scores[a]).cell(2)} | " + " | ".join(cells) + " |")
    return rows


def plot_profile(p: Pooled, out: Path) -> Path:
    """The performance profile: the fraction of runs (every seed of every task) whose final
    return exceeds τ times the expert's score."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    taus = np.linspace(-0.5, 1.25, 176)
    prof = stats.performance_profile(p.scores, taus)
    by_label = {methods.METHODS[m].label: m for m in methods.names()}
    styles = line_styles([LineKey(label, by_label.get(label, "")) for label in p.scores])
    fig, ax = plt.subplots(figsize=(6.2, 4.2))
    for label, (curve, band) in prof.items():
        runs = p.scores[label].size
        ax.plot(taus, curve, color=styles[label].color, lw=1.8, label=f"{label} · {runs} runs")
        if band is not None:
            ax.fill_between(taus, band[0], band[1], color=styles[label].color, alpha=0.2, lw=0)
    ax.axvline(1.0, color="k", ls=":", lw=1.3, label="the expert's score")
    ax.set_xlabel("τ: last evaluation return / the expert's score on that task")
    ax.set_ylabel("fraction of runs with a score > τ")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    band_note = ("95 % CI bands: stratified bootstrap" if p.seeds >= stats.MIN_SEEDS else
                 f"{p.seeds} seeds per task: no interval is meaningful, no band")
    ax.set_title(f"Performance profile over {len(p.tasks)} tasks; {band_note}", fontsize=9)
    ax.legend(fontsize=8, loc="lower left")
    fig.text(0.01, -0.01, "Tasks: " + "; ".join(p.tasks), fontsize=7, va="top", wrap=True)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / "profile.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
