"""The figures of ``tte plot``, drawn with matplotlib (Agg).

- ``eval_return.png`` (paper Fig. 2/3): evaluation return of the low-level policy alone vs
  real env steps; median over seeds with min–max shading; one line per method (or per
  the sweep's ``plot.lines``), one panel per expert/env variant (``plot.panels``);
  methods without an expert appear in every panel of their env; the expert's score
  (``results/experts.json``, mean return) dotted, above the curves.
- ``train_eval.png`` (paper Fig. 6): per env, a training-return panel (with the expert,
  mean per evaluation interval) and an evaluation-return panel.
- ``beta_schedules.png``: β_t of each line of a sweep that compares β schedules.

Every curve is on the evaluation grid (:func:`~tte.platform.report.metrics.on_grid`), each
method in its colour from the method table (:mod:`~tte.platform.report.style`), titles
name the env setting and the budget, and the y-range keeps the claim's range readable.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tte.algorithms import methods
from tte.platform.report.data import Curve, RunData, SweepData
from tte.platform.report.group import (
    distinguishing_keys,
    lines_of,
    options_recorded,
    panels_of,
    ran_beta_schedule,
)
from tte.platform.report.metrics import align, band, binned, common_grid, on_grid
from tte.platform.report.style import (
    LineKey,
    LineStyle,
    budget_text,
    deployment_note,
    env_title,
    expert_title,
    line_styles,
    steps_label,
    view_limits,
)

if TYPE_CHECKING:
    from tte.sweeps.spec import SweepSpec

__all__ = ["plot_beta_schedules", "plot_eval", "plot_train_eval", "steps_label"]


def eval_interval(runs: Sequence[RunData]) -> float:
    """The trials' evaluation interval (param ``eval_interval``; else the median gap of
    their evaluations; 0 if unknown)."""
    given = {r.get("eval_interval") for r in runs} - {"none"}
    if len(given) == 1 and (value := given.pop()).replace(".", "", 1).isdigit():
        return float(value)
    gaps = [d for r in runs for d in np.diff(np.asarray(r.eval[0], dtype=np.float64))]
    return float(np.median(gaps)) if gaps else 0.0


def curves_of(runs: Sequence[RunData], attr: str, interval: float) -> list[Curve]:
    """Each trial's eval curve on the evaluation grid, or its train curve as the mean per
    evaluation interval."""
    shape = binned if attr == "train" else on_grid
    return [shape(getattr(r, attr), interval) for r in runs if len(getattr(r, attr)[0])]


def _band_of(curves: Sequence[Curve]) -> tuple[np.ndarray, ...]:
    grid = common_grid(curves)
    return (grid, *band(align(curves, grid)))


class _Panel:
    """What one axes draws: bands per line and the expert lines, then its limits."""

    def __init__(self, ax: Any) -> None:
        self.ax = ax
        self.meds: list[np.ndarray] = []
        self.lows: list[np.ndarray] = []
        self.highs: list[np.ndarray] = []
        self.refs: list[float] = []

    def line(self, curves: Sequence[Curve], label: str, style: LineStyle) -> None:
        if not curves:
            return
        grid, med, lo, hi = _band_of(curves)
        n = len(curves)
        self.ax.plot(grid, med, color=style.color, ls=style.linestyle, lw=1.7, zorder=3,
                     label=f"{label} · {n} seed{'s' if n != 1 else ''}")
        self.ax.fill_between(grid, lo, hi, color=style.color, alpha=0.16, lw=0, zorder=2)
        self.meds.append(med)
        self.lows.append(lo)
        self.highs.append(hi)

    def experts(self, runs: Sequence[RunData], scores: Mapping | None, notes: list[str]) -> None:
        if scores is None:
            return
        pairs = sorted({(r.get("expert"), r.get("env")) for r in runs if r.get("expert") != "none"})
        for i, (expert, env) in enumerate(pairs):
            if (expert, env) not in scores:
                notes.append(f"no score for expert {expert!r} on {env!r} in results/experts.json")
                continue
            score = scores[(expert, env)]
            self.ax.axhline(score, color="k" if i == 0 else "0.45", ls=":", lw=1.6, zorder=6,
                            label=f"expert: {expert_title(expert)} ({score:.0f})")
            self.refs.append(score)

    def finish(self, title: str, ylabel: str = "return", clip: bool = True) -> None:
        """Title, axes and legend; ``clip``: let a low transient leave the frame (an
        evaluation panel), else show the whole range (a training panel, whose dip after
        the expert-only phase is the point of Fig. 6)."""
        ax = self.ax
        limits = view_limits(self.meds, self.lows, self.highs, self.refs, keep=0.75 if clip else 0.0)
        ax.set_ylim(limits.lo, limits.hi)
        if limits.clipped_below is not None:
            ax.text(0.01, 0.015, f"y clipped below {limits.lo:.0f} (lowest {limits.clipped_below:.0f})",
                    transform=ax.transAxes, fontsize=6.5, color="0.3", va="bottom", zorder=7,
                    bbox={"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 1.5})
        ax.set_title(title, fontsize=9)
        _steps_axis(ax)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=2,
                  frameon=False)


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


def _paper_scale(name: str) -> SweepSpec | None:
    from tte.sweeps.definitions import load as load_definition
    from tte.sweeps.spec import SweepError

    try:
        return load_definition(name, "paper")
    except SweepError:
        return None


def paper_budget(name: str) -> tuple[int | None, float | None]:
    """Seeds and steps of the paper's protocol for sweep ``name`` (its paper scale)."""
    spec = _paper_scale(name)
    return (None, None) if spec is None else (len(spec.seed_list), float(spec.steps))


def protocol_source(name: str) -> str:
    """What the full protocol of sweep ``name`` is called beside its budget: ``"paper"``,
    or ``"protocol"`` for a sweep that is not in the paper (``in_paper: false``)."""
    spec = _paper_scale(name)
    return "paper" if spec is None or spec.in_paper else "protocol"


def budget_of(runs: Sequence[RunData], name: str,
              lines: Mapping[str, Sequence[RunData]] | None = None) -> str:
    """``3 seeds × 300k steps (paper: 10 × 1M)`` for the trials of a figure; ``5–7 seeds``
    where its ``lines`` (label -> trials) hold different numbers of seeds; ``(protocol:
    5 × 100k)`` for a sweep that is not in the paper."""
    budgets = sorted({float(r.get("steps")) for r in runs if r.get("steps").isdigit()})
    counts = [len({r.get("seed") for r in rs}) for rs in (lines or {"": runs}).values() if rs]
    seeds, fewest = max(counts, default=0), min(counts, default=0)
    if len(budgets) != 1:
        return f"up to {seeds} seeds, {' / '.join(steps_label(b) for b in budgets)} steps"
    spec = _paper_scale(name)
    if spec is None:
        return budget_text(seeds, budgets[0], fewest=fewest)
    return budget_text(seeds, budgets[0], len(spec.seed_list), float(spec.steps),
                       "paper" if spec.in_paper else "protocol", fewest)


def style_keys(groups: Mapping[str, Sequence[RunData]]) -> list[LineKey]:
    """The style key of each line (label -> its trials) of a figure."""
    experts: dict[str, list[str]] = {}
    current = {rs[0].get("method") for rs in groups.values() if options_recorded(rs[0])}
    for rs in groups.values():
        ranks = experts.setdefault(rs[0].get("method"), [])
        if rs[0].get("expert") not in ranks:
            ranks.append(rs[0].get("expert"))
    one_decision = {rs[0].get("method") for rs in groups.values() if rs[0].get("sample_chunk") == "1"}

    def ablated(run: RunData) -> bool:
        row = methods.METHODS.get(run.get("method"))
        return row is not None and (
            run.get("actor_critic") not in ("none", row.actor_critic)
            or (run.get("sample_chunk") not in ("none", "1") and run.get("method") in one_decision))

    return [LineKey(label, rs[0].get("method"), ran_beta_schedule(rs[0]),
                    experts[rs[0].get("method")].index(rs[0].get("expert")),
                    not options_recorded(rs[0]) and rs[0].get("method") in current,
                    ablated(rs[0]))
            for label, rs in groups.items()]


def _styles(data: SweepData, keys: Sequence[str]) -> dict[str, LineStyle]:
    return line_styles(style_keys(lines_of(data.runs, keys, data.labels, data.method_labels)))


def panel_title(pkey: Sequence[str], panel_keys: Sequence[str]) -> str:
    """``CartPole, moving constraints · mismatched MPC (model pole 0.3 m)``."""
    parts = []
    for k, v in zip(panel_keys, pkey, strict=True):
        if v == "none":
            continue
        parts.append(env_title(v) if k == "env" else expert_title(v) if k == "expert" else v)
    return " · ".join(parts)


def plot_eval(data: SweepData, out: Path, scores: dict | None, notes: list[str]) -> Path:
    """Fig. 2/3: eval return vs real env steps, one panel per variant."""
    import matplotlib.pyplot as plt

    panels = panels_of(data, data.panels)
    styles = _styles(data, data.lines)
    interval = eval_interval(data.runs)
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(5.4 * n, 4.9), squeeze=False)
    for ax, (pkey, runs) in zip(axes[0], panels.items(), strict=True):
        panel = _Panel(ax)
        groups = lines_of(runs, data.lines, data.labels, data.method_labels)
        for label, rs in groups.items():
            panel.line(curves_of(rs, "eval", interval), label + deployment_note(rs[0].get("method")),
                       styles[label])
        panel.experts(runs, scores, notes)
        panel.finish(f"{panel_title(pkey, data.panels)}\n{budget_of(runs, data.name, groups)}",
                     "evaluation return")
    fig.suptitle("Evaluation return of the policy alone (no expert)\nmedian and min–max over "
                 "seeds", fontsize=10)
    return _save(fig, out / "eval_return.png")


def plot_train_eval(data: SweepData, out: Path, scores: dict | None, notes: list[str]) -> Path:
    """Fig. 6: per env, training return (with the expert) and evaluation return (alone)
    side by side, every method × expert variant."""
    import matplotlib.pyplot as plt

    keys = distinguishing_keys(data.runs, ["method", "expert", "beta_schedule"])
    envs = sorted({r.get("env") for r in data.runs})
    styles = _styles(data, keys)
    interval = eval_interval(data.runs)
    fig, axes = plt.subplots(len(envs), 2, figsize=(11.5, 5.2 * len(envs)), squeeze=False)
    for row, env in zip(axes, envs, strict=True):
        runs = [r for r in data.runs if r.get("env") == env]
        groups = lines_of(runs, keys, data.labels, data.method_labels)
        for ax, attr, title in (
                (row[0], "train", f"training return, with the expert (mean over "
                                  f"{steps_label(interval)} steps)"),
                (row[1], "eval", "evaluation return, policy alone")):
            panel = _Panel(ax)
            for label, rs in groups.items():
                panel.line(curves_of(rs, attr, interval),
                           label + deployment_note(rs[0].get("method")), styles[label])
            panel.experts(runs, scores, notes if attr == "eval" else [])
            panel.finish(f"{env_title(env)}: {title}\n{budget_of(runs, data.name, groups)}",
                         clip=attr == "eval")
    fig.suptitle("Training and evaluation return: median and min–max over seeds", fontsize=10)
    return _save(fig, out / "train_eval.png")


def _schedule_params(run: RunData, sweep_kwargs: Mapping[str, Mapping]) -> dict:
    """The β schedule parameters a trial ran with: its method's for a ``default``
    schedule, else the sweep definition's ``beta_kwargs``."""
    if run.get("beta_schedule") in ("default", "none"):
        row = methods.METHODS.get(run.get("method"))
        return dict(row.beta_kwargs) if row is not None and row.uses_expert else {}
    return dict(sweep_kwargs.get(run.get("beta_schedule"), {}))


def _horizon(runs: Sequence[RunData]) -> int | None:
    """The β horizon the trials ran (param ``beta_horizon``, else their budget)."""
    given = [r.get("beta_horizon") for r in runs]
    values = [float(v) for v in given if v.isdigit()] or \
        [float(r.get("steps")) for r in runs if r.get("steps").isdigit()]
    return int(max(values)) if values else None


def plot_beta_schedules(data: SweepData, out: Path, notes: list[str]) -> Path | None:
    """β_t over the β horizon for each line of a sweep that compares β schedules (None
    for any other sweep), in the styles of ``eval_return.png``."""
    if "beta_schedule" not in data.lines:
        return None
    import matplotlib.pyplot as plt

    from tte.algorithms.schedules import SCHEDULES, make_beta_schedule
    from tte.sweeps.definitions import load as load_definition
    from tte.sweeps.spec import SweepError

    groups = lines_of(data.runs, data.lines, data.labels, data.method_labels)
    lines = {label: rs[0] for label, rs in groups.items() if ran_beta_schedule(rs[0]) in SCHEDULES}
    total = _horizon(data.runs)
    if len({ran_beta_schedule(r) for r in lines.values()}) < 2 or not total:
        return None
    try:
        sweep_kwargs = load_definition(data.name, data.scale).beta_kwargs
    except SweepError:  # a sweep defined elsewhere: the schedules' defaults
        sweep_kwargs = {}
        notes.append(f"no built-in sweep {data.name!r}: beta_schedules.png draws each named "
                     "schedule with its default parameters")
    t = np.linspace(0, total, 1001)
    styles = _styles(data, data.lines)
    fig, ax = plt.subplots(figsize=(5.4, 3.1))
    for label, run in lines.items():
        beta = make_beta_schedule(ran_beta_schedule(run), total,
                                  **_schedule_params(run, sweep_kwargs))
        ax.plot(t, [beta(int(x)) for x in t], label=label, color=styles[label].color,
                ls=styles[label].linestyle, lw=1.5)
    ax.set_title(f"β schedules over T = {steps_label(total)} real steps "
                 "(α_t ~ Bern(β_t); α_t = 0 forces j = 1)", fontsize=8)
    _steps_axis(ax)
    ax.set_ylabel("β_t")
    ax.set_ylim(-0.03, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, out / "beta_schedules.png")
