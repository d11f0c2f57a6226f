"""The figures of ``tte plot``, drawn with matplotlib (Agg).

- ``eval_return.png`` (paper Fig. 2/3): evaluation return of the low-level policy alone vs
  real env steps; median over seeds with min–max shading; one line per method (or per
  the sweep's ``plot.lines``), one panel per expert/env variant (``plot.panels``);
  methods without an expert appear in every panel of their env; the expert's score
  (``results/experts.json``, mean return) dotted.
- ``train_eval.png`` (paper Fig. 6): per env, a training-return and an evaluation-return
  panel with every method × expert variant.
- ``beta_schedules.png``: β_t of each line of a sweep that compares β schedules.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tte.algorithms import methods
from tte.platform.report.data import Curve, RunData, SweepData
from tte.platform.report.group import lines_of, panels_of, ran_beta_schedule
from tte.platform.report.metrics import align, band, common_grid


def _draw_band(ax: Any, curves: Sequence[Curve], label: str, color: Any) -> None:
    curves = [c for c in curves if len(c[0])]
    if not curves:
        return
    grid = common_grid(curves)
    med, lo, hi = band(align(curves, grid))
    ax.plot(grid, med, label=f"{label} (n={len(curves)})", color=color, lw=1.6)
    ax.fill_between(grid, lo, hi, color=color, alpha=0.2, lw=0)


def _expert_lines(ax: Any, runs: Sequence[RunData], scores: dict | None, notes: list[str]) -> None:
    if scores is None:
        return
    pairs = sorted({(r.get("expert"), r.get("env")) for r in runs if r.get("expert") != "none"})
    styles = [("k", ":"), ("0.5", ":"), ("k", (0, (3, 1, 1, 1)))]
    for i, (expert, env) in enumerate(pairs):
        if (expert, env) in scores:
            color, ls = styles[i % len(styles)]
            ax.axhline(scores[(expert, env)], color=color, ls=ls, lw=1.3,
                       label=f"Expert ({expert})")
        else:
            notes.append(f"no score for expert {expert!r} on {env!r} in results/experts.json")


def steps_label(steps: float) -> str:
    """A step count as a short tick label: 0, 500, 25k, 1.5M (tick labels that do not collide)."""
    if abs(steps) >= 1e6:
        return f"{steps / 1e6:g}M"
    if abs(steps) >= 1e3:
        return f"{steps / 1e3:g}k"
    return f"{steps:g}"


def _steps_axis(ax: Any) -> None:
    from matplotlib.ticker import FuncFormatter

    ax.set_xlabel("real env steps")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: steps_label(x)))


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _colors(labels: Sequence[str]) -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {lab: cmap(i % 10) for i, lab in enumerate(labels)}


def plot_eval(data: SweepData, out: Path, scores: dict | None, notes: list[str]) -> Path:
    """Fig. 2/3: eval return vs real env steps, one panel per variant."""
    import matplotlib.pyplot as plt

    panels = panels_of(data, data.panels)
    all_labels = list(lines_of(data.runs, data.lines, data.labels, data.method_labels))
    colors = _colors(all_labels)
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.8), squeeze=False, sharey=True)
    for ax, (pkey, runs) in zip(axes[0], panels.items(), strict=True):
        for label, rs in lines_of(runs, data.lines, data.labels, data.method_labels).items():
            _draw_band(ax, [r.eval for r in rs], label, colors[label])
        _expert_lines(ax, runs, scores, notes)
        ax.set_title(" / ".join(v for v in pkey if v != "none"))
        _steps_axis(ax)
        ax.set_ylabel("evaluation return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{data.name} [{data.scale}]\nevaluation without the expert "
                 f"(median, min–max over seeds)", fontsize=10)  # two lines: fits one panel
    return _save(fig, out / "eval_return.png")


def plot_train_eval(data: SweepData, out: Path, scores: dict | None, notes: list[str]) -> Path:
    """Fig. 6: training and evaluation return per env, every method × expert variant."""
    import matplotlib.pyplot as plt

    keys = ["method", "expert", "beta_schedule"]
    envs = sorted({r.get("env") for r in data.runs})
    all_labels = list(lines_of(data.runs, keys, data.labels, data.method_labels))
    colors = _colors(all_labels)
    fig, axes = plt.subplots(len(envs), 2, figsize=(11, 3.8 * len(envs)), squeeze=False)
    for row, env in zip(axes, envs, strict=True):
        runs = [r for r in data.runs if r.get("env") == env]
        groups = lines_of(runs, keys, data.labels, data.method_labels)
        for ax, attr, title in ((row[0], "train", "training return (with the expert)"),
                                (row[1], "eval", "evaluation return (policy alone)")):
            for label, rs in groups.items():
                _draw_band(ax, [getattr(r, attr) for r in rs], label, colors[label])
            _expert_lines(ax, runs, scores, notes if attr == "eval" else [])
            ax.set_title(f"{env}: {title}", fontsize=9)
            _steps_axis(ax)
            ax.set_ylabel("return")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    return _save(fig, out / "train_eval.png")


def _schedule_params(run: RunData, sweep_kwargs: Mapping[str, Mapping]) -> dict:
    """The β schedule parameters a trial ran with: its method's for a ``default``
    schedule, else the sweep definition's ``beta_kwargs``."""
    if run.get("beta_schedule") in ("default", "none"):
        row = methods.METHODS.get(run.get("method"))
        return dict(row.beta_kwargs) if row is not None and row.uses_expert else {}
    return dict(sweep_kwargs.get(run.get("beta_schedule"), {}))


def plot_beta_schedules(data: SweepData, out: Path, notes: list[str]) -> Path | None:
    """β_t over a trial's budget for each line of a sweep that compares β schedules (None
    for any other sweep), in the colours of ``eval_return.png``."""
    if "beta_schedule" not in data.lines:
        return None
    import matplotlib.pyplot as plt

    from tte.algorithms.schedules import SCHEDULES, make_beta_schedule
    from tte.sweeps.definitions import load as load_definition
    from tte.sweeps.spec import SweepError

    groups = lines_of(data.runs, data.lines, data.labels, data.method_labels)
    lines = {label: rs[0] for label, rs in groups.items() if ran_beta_schedule(rs[0]) in SCHEDULES}
    budgets = [float(r.get("steps")) for r in data.runs if r.get("steps").isdigit()]
    if len({ran_beta_schedule(r) for r in lines.values()}) < 2 or not budgets:
        return None
    try:
        sweep_kwargs = load_definition(data.name, data.scale).beta_kwargs
    except SweepError:  # a sweep defined elsewhere: the schedules' defaults
        sweep_kwargs = {}
        notes.append(f"no built-in sweep {data.name!r}: beta_schedules.png draws each named "
                     "schedule with its default parameters")
    total = int(max(budgets))
    t = np.linspace(0, total, 1001)
    colors = _colors(list(groups))
    fig, ax = plt.subplots(figsize=(5.2, 3.0))
    for label, run in lines.items():
        beta = make_beta_schedule(ran_beta_schedule(run), total,
                                  **_schedule_params(run, sweep_kwargs))
        ax.plot(t, [beta(int(x)) for x in t], label=label, color=colors[label], lw=1.4)
    ax.set_title(f"β schedules over T = {steps_label(total)} real steps "
                 "(α_t ~ Bern(β_t); α_t = 0 forces j = 1)", fontsize=8)
    _steps_axis(ax)
    ax.set_ylabel("β_t")
    ax.set_ylim(-0.03, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, out / "beta_schedules.png")
