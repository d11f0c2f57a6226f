"""Figures and tables from the tracked runs: ``tte plot <sweep>`` -> ``results/<sweep>/``.

- ``eval_return.png`` (paper Fig. 2/3): evaluation return of the low-level policy alone vs
  real env steps; median over seeds with min–max shading; one line per method (or per
  the sweep's ``plot.lines``), one panel per expert/env variant (``plot.panels``);
  methods without an expert appear in every panel of their env; the expert's score
  (``results/experts.json``, mean return) dotted.
- ``train_eval.png`` (paper Fig. 6): per env, a training-return and an evaluation-return
  panel with every method × expert variant.
- ``summary.md``: per line, final eval return (median [min, max]), real env steps to
  reach the threshold (median, range over the seeds that reached it, "not reached"),
  normalised area under the eval curve, speed-ups over TD3 and TempoRL with bootstrap
  CIs, the expert's score, the real steps each trial has run (partial sweeps) and its wall
  time.

The metric maths are the small pure functions at the top (exact tests in
tests/test_platform_plots.py).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_DIR = REPO_ROOT / "results"
EVAL_KEY, TRAIN_KEY = "tte/eval_return_mean", "tte/train_return_mean"
DEFAULT_THRESHOLDS = {"cartpole": 500.0, "lunarlander": 200.0}  # by env prefix
METHOD_ORDER = ("ours", "ours_o", "dagger", "temporl", "td3")
ARCHIVE_ONLY = "archive"  # SweepData.parent_id of a sweep drawn from the trial archive alone


def results_dir(name: str, scale: str | None = None) -> Path:
    """Where a sweep's figures and tables go: ``results/<sweep>/`` for the paper scale (what
    the repository reports), ``results/<sweep>/<scale>/`` for any other (a smoke run never
    overwrites the reported figures)."""
    base = RESULTS_DIR / name
    return base if scale in (None, "paper") else base / scale


class PlotError(ValueError):
    """Nothing to plot (unknown sweep, no runs); one line for the user."""


# ------------------------------------------------------------------------ metric maths

Curve = tuple[Sequence[float], Sequence[float]]  # (steps, values), steps increasing


def common_grid(curves: Iterable[Curve]) -> np.ndarray:
    """Sorted union of the curves' steps (the points where some seed was evaluated)."""
    steps = [np.asarray(s, dtype=np.float64) for s, _ in curves]
    return np.unique(np.concatenate(steps)) if steps else np.zeros(0)


def align(curves: Sequence[Curve], grid: Sequence[float]) -> np.ndarray:
    """Curves on ``grid``: ``[n_curves, len(grid)]``, linearly interpolated between a
    curve's own points, NaN outside its ``[first, last]`` step (no extrapolation)."""
    grid = np.asarray(grid, dtype=np.float64)
    out = np.full((len(curves), len(grid)), np.nan)
    for i, (s, v) in enumerate(curves):
        s, v = np.asarray(s, dtype=np.float64), np.asarray(v, dtype=np.float64)
        if len(s) == 0:
            continue
        inside = (grid >= s[0]) & (grid <= s[-1])
        out[i, inside] = np.interp(grid[inside], s, v)
    return out


def band(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Median, min and max over axis 0 (seeds), ignoring NaN; NaN where all are NaN."""
    m = np.asarray(matrix, dtype=np.float64)
    ok = ~np.all(np.isnan(m), axis=0)
    med, lo, hi = (np.full(m.shape[1], np.nan) for _ in range(3))
    if ok.any():
        med[ok] = np.nanmedian(m[:, ok], axis=0)
        lo[ok] = np.nanmin(m[:, ok], axis=0)
        hi[ok] = np.nanmax(m[:, ok], axis=0)
    return med, lo, hi


def steps_to_threshold(steps: Sequence[float], values: Sequence[float],
                       threshold: float) -> float | None:
    """The first step whose value is >= ``threshold``; None if never reached."""
    for s, v in zip(steps, values, strict=True):
        if v >= threshold:
            return float(s)
    return None


def censored_median(values: Sequence[float | None]) -> float | None:
    """Median with None = "not reached" (+inf); None when at most half the seeds reached."""
    if not values:
        return None
    med = float(np.median([math.inf if v is None else v for v in values]))
    return med if math.isfinite(med) else None


def auc_normalised(steps: Sequence[float], values: Sequence[float], reference: float) -> float:
    """Time-averaged value (trapezoid area / step span) divided by ``reference``.

    1.0 means "at the reference score on average over the evaluated steps"; a single
    point gives its value / reference.
    """
    s, v = np.asarray(steps, dtype=np.float64), np.asarray(values, dtype=np.float64)
    if len(s) == 0:
        return math.nan
    if len(s) == 1 or s[-1] == s[0]:
        return float(v[-1] / reference)
    area = float(np.sum((v[1:] + v[:-1]) * np.diff(s)) / 2.0)
    return area / float(s[-1] - s[0]) / reference


def median_min_max(values: Sequence[float]) -> tuple[float, float, float]:
    """``(median, min, max)`` of finite values (NaN triple if none)."""
    a = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if len(a) == 0:
        return math.nan, math.nan, math.nan
    return float(np.median(a)), float(a.min()), float(a.max())


def ratio_of_medians(a: Sequence[float], b: Sequence[float]) -> float:
    """``median(a) / median(b)`` (inf where the denominator is 0 and the numerator > 0)."""
    na, nb = float(np.median(a)), float(np.median(b))
    if nb == 0:
        return math.inf if na > 0 else math.nan
    return na / nb


def bootstrap_ratio_ci(a: Sequence[float], b: Sequence[float], n_boot: int = 2000,
                       ci: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(median(a)/median(b), lo, hi)``: percentile bootstrap CI, ``a`` and ``b``
    resampled independently with replacement (``+inf`` entries are allowed)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    point = ratio_of_medians(a, b)
    rng = np.random.default_rng(seed)
    ma = np.median(a[rng.integers(0, len(a), size=(n_boot, len(a)))], axis=1)
    mb = np.median(b[rng.integers(0, len(b), size=(n_boot, len(b)))], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = ma / mb
    ratios = ratios[~np.isnan(ratios)]
    if len(ratios) == 0:
        return point, math.nan, math.nan
    lo, hi = np.percentile(ratios, [50 * (1 - ci), 50 * (1 + ci)], method="lower")
    return point, float(lo), float(hi)


def paired_difference_ci(a: Sequence[float], b: Sequence[float], n_boot: int = 10_000,
                         ci: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(mean(a - b), lo, hi)`` for paired samples (e.g. an agent's and its expert's return
    on the same seeded episodes): percentile bootstrap CI, the pairs resampled together."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape or len(a) == 0:
        raise ValueError("need two equally long, non-empty sequences")
    d = a - b
    means = d[np.random.default_rng(seed).integers(0, len(d), size=(n_boot, len(d)))].mean(axis=1)
    lo, hi = np.percentile(means, [50 * (1 - ci), 50 * (1 + ci)], method="lower")
    return float(d.mean()), float(lo), float(hi)


def ratio_lower_bound(base_hits: Sequence[float | None], base_last_steps: Sequence[float],
                      hits: Sequence[float | None]) -> float | None:
    """A bound the speed-up median(base)/median(hits) exceeds when the base has not reached.

    A base seed that has not reached the threshold by its last evaluation (step
    ``base_last_steps[i]``) would reach it later, so its steps-to-threshold is more than
    that step; the median is monotone, so replacing "not reached" with the last step gives
    a strict lower bound.  None when ``hits`` has no median (at most half reached).
    """
    mine = censored_median(hits)
    if mine is None or not base_hits:
        return None
    bounded = [last if h is None else h for h, last in zip(base_hits, base_last_steps, strict=True)]
    return float(np.median(bounded)) / mine


# ------------------------------------------------------------------------ data

@dataclass
class RunData:
    """One trial run: its params and curves ``(steps, values)``."""

    params: dict[str, str]
    eval: Curve
    train: Curve
    steps_done: float = math.nan  # real env steps run so far (last tte/real_env_steps)
    wall_s: float = math.nan  # the trial's time_total_s so far
    name: str = ""  # the trial's name (MLflow run name), e.g. ours-mpc-cartpole-s0
    parent_run: str = ""  # the name of the sweep run it belongs to
    origin: str = "tracked"  # tracked (this sweep's MLflow run), archive, included (--include)

    def get(self, key: str) -> str:
        return self.params.get(key, "none")


@dataclass
class SweepData:
    name: str
    parent_id: str
    parent_name: str
    scale: str
    runs: list[RunData]
    panels: list[str] = field(default_factory=lambda: ["env", "expert"])
    lines: list[str] = field(default_factory=lambda: ["method", "beta_schedule"])
    labels: dict[str, str] = field(default_factory=dict)
    method_labels: dict[str, str] = field(default_factory=dict)
    threshold: float | None = None


def load_sweep(name: str, scale: str | None = None, run_id: str | None = None,
               tracking_uri: str | None = None,
               experiment_dir: str | Path | None = None) -> SweepData:
    """The most recently active parent run of sweep ``name`` (or ``run_id``, or the one of
    Tune experiment ``experiment_dir``) and its trials' curves."""
    from tte.platform import tracking

    if not tracking.store_exists(tracking_uri):
        raise PlotError(f"no MLflow store at {tracking_uri or tracking.default_tracking_uri()}; "
                        f"run `make sweep EXP={name}` first")
    c = tracking.client(tracking_uri)
    if run_id:
        try:
            parent = c.get_run(run_id)
        except Exception:
            raise PlotError(f"no MLflow run {run_id!r}") from None
    else:
        parents = tracking.parent_runs(name, tracking_uri, scale=scale)
        if experiment_dir is not None:
            parents = [p for p in parents
                       if p.data.tags.get(tracking.TAG_EXPERIMENT_DIR) == str(experiment_dir)]
        if not parents:
            where = f" at scale {scale!r}" if scale else ""
            raise PlotError(f"no tracked runs of sweep {name!r}{where} in "
                            f"{tracking_uri or tracking.default_tracking_uri()}; run "
                            f"`make sweep EXP={name}` first")
        parent = parents[0]
    children = tracking.child_runs(parent.info.run_id, parent.info.experiment_id, tracking_uri)
    runs = []
    for r in children:
        tried = tracking.attempts(r.info.run_id, mlflow_client=c)  # once per run, both curves
        curves = [tracking.metric_curve(r.info.run_id, key, mlflow_client=c, trial_attempts=tried)
                  for key in (EVAL_KEY, TRAIN_KEY)]
        runs.append(RunData(dict(r.data.params), *curves,
                            steps_done=float(r.data.metrics.get("tte/real_env_steps", math.nan)),
                            wall_s=float(r.data.metrics.get("time_total_s", math.nan)),
                            name=r.info.run_name, parent_run=parent.info.run_name))
    plot = json.loads(parent.data.tags.get("tte.plot", "{}"))
    return SweepData(
        name=name, parent_id=parent.info.run_id, parent_name=parent.info.run_name,
        scale=parent.data.params.get("scale", "?"), runs=runs,
        panels=plot.get("panels", ["env", "expert"]),
        lines=plot.get("lines", ["method", "beta_schedule"]), labels=plot.get("labels", {}),
        method_labels=plot.get("method_labels", {}), threshold=plot.get("threshold"))


def load_with_archive(name: str, scale: str | None = None, run_id: str | None = None,
                      tracking_uri: str | None = None) -> SweepData:
    """:func:`load_sweep`, with the trial archive: the tracked trials that finished are
    archived, and the archived ones that are not tracked join them. With nothing tracked
    (a fresh clone), the archive alone at ``scale`` (default: its only scale, or
    ``paper``)."""
    from tte.platform import archive

    try:
        data = load_sweep(name, scale=scale, run_id=run_id, tracking_uri=tracking_uri)
    except PlotError as exc:
        if run_id:
            raise
        return _archived_sweep(name, scale, exc)
    try:
        archive.save(data)
    except OSError as exc:
        print(f"[tte] warning: finished trials not archived: {exc}", flush=True)
    archive.merge(data, archive.load(name, data.scale))
    return data


def _archived_sweep(name: str, scale: str | None, not_tracked: PlotError) -> SweepData:
    from tte.platform import archive

    held = archive.scales(name)
    if scale is None and len(held) > 1:
        scale = "paper" if "paper" in held else None
        if scale is None:
            raise PlotError(f"{not_tracked}; the archive holds sweep {name!r} at scales "
                            f"{', '.join(held)}: choose one with --scale") from None
    scale = scale or (held[0] if held else None)
    runs = archive.load(name, scale) if scale else []
    if not runs:
        raise not_tracked
    plot = archive.plot_spec(name, scale)
    return SweepData(name=name, parent_id=ARCHIVE_ONLY, parent_name=ARCHIVE_ONLY, scale=scale,
                     runs=runs, panels=plot.get("panels", ["env", "expert"]),
                     lines=plot.get("lines", ["method", "beta_schedule"]),
                     labels=plot.get("labels", {}), method_labels=plot.get("method_labels", {}),
                     threshold=plot.get("threshold"))


def ran_beta_schedule(run: RunData) -> str:
    """The β schedule a trial ran: its own, or for ``default`` its method's (``none`` if none)."""
    schedule = run.get("beta_schedule")
    if schedule not in ("default", "none"):
        return schedule
    from tte.algorithms.methods import METHODS

    row = METHODS.get(run.get("method"))
    return row.beta_schedule if row is not None and row.uses_expert else "none"


#: trial params that may differ between trials that are otherwise the same experiment
_NOT_THE_SETTING = ("sweep", "seed", "beta_schedule")


def _setting(run: RunData) -> tuple:
    return tuple(sorted((k, v) for k, v in run.params.items() if k not in _NOT_THE_SETTING))


def include_trials(data: SweepData, other: SweepData) -> int:
    """Add to ``data`` the trials of ``other`` that ran one of ``data``'s settings (every
    param but the sweep, seed and β schedule: method, expert, env, budget, evaluation,
    overrides); returns how many.

    E.g. the paper schedule is Ours in the ``cartpole`` sweep, so ``tte plot beta --include
    cartpole`` draws it beside the other schedules without running it twice. Where ``data``
    names its schedules, every ``default`` one is written out (``paper`` for Ours), its own
    and the added; a trial ``data`` already has (same β schedule and seed) is not added twice.
    """
    settings = {_setting(r) for r in data.runs}
    have = {(_setting(r), r.get("seed"), ran_beta_schedule(r)) for r in data.runs}
    named = any(r.get("beta_schedule") not in ("default", "none") for r in data.runs)
    added = [replace(r, origin="included") for r in other.runs if _setting(r) in settings
             and (_setting(r), r.get("seed"), ran_beta_schedule(r)) not in have]
    data.runs.extend(added)
    if named:
        data.runs = [replace(r, params={**r.params, "beta_schedule": ran_beta_schedule(r)})
                     if r.get("beta_schedule") == "default" else r for r in data.runs]
    return len(added)


def expert_scores(path: Path | None = None) -> dict[tuple[str, str], float] | None:
    """``{(expert, env): mean return}`` from ``results/experts.json`` (None if absent)."""
    path = path or RESULTS_DIR / "experts.json"
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    table = doc.get("results", doc)
    out: dict[tuple[str, str], float] = {}
    for expert, per_env in table.items():
        if not isinstance(per_env, Mapping):
            continue
        for env, entry in per_env.items():
            value = entry.get("mean") if isinstance(entry, Mapping) else entry
            if isinstance(value, int | float):
                out[(expert, env)] = float(value)
    return out


def threshold_for(data: SweepData, env: str) -> float | None:
    if data.threshold is not None:
        return float(data.threshold)
    for prefix, value in DEFAULT_THRESHOLDS.items():
        if env.startswith(prefix):
            return value
    return None


# ------------------------------------------------------------------------ grouping

def _key(run: RunData, keys: Sequence[str]) -> tuple[str, ...]:
    return tuple(run.get(k) for k in keys)


def line_label(run: RunData, keys: Sequence[str], labels: Mapping[str, str],
               method_labels: Mapping[str, str]) -> str:
    """``labels["ours/mpc_mismatched"]`` if given, else ``Ours (mpc_mismatched)``.

    ``labels`` name a trial by its method/expert(/β schedule), whichever ``keys`` the
    figure draws lines by: a figure with one line per method names the mismatched-expert
    panel's Ours line "Ours_M" too, as the summary table does."""
    def joined(names: Sequence[str]) -> str:
        return "/".join(p for p in (run.get(k) for k in names) if p not in ("none", "default"))

    for name in (joined(keys), joined(["method", "expert", "beta_schedule"])):
        if name in labels:
            return labels[name]
    method = run.get("method")
    base = method_labels.get(method, method) if "method" in keys else ""
    extras = [p for k, p in zip(keys, [run.get(k) for k in keys], strict=True)
              if k != "method" and p not in ("none", "default")]
    if not base:
        return ", ".join(extras) or method_labels.get(method, method)
    return f"{base} ({', '.join(extras)})" if extras else base


def panels_of(data: SweepData, panel_keys: Sequence[str]) -> dict[tuple[str, ...], list[RunData]]:
    """Runs per panel; a run without an expert joins every panel of its other keys."""
    with_expert = [r for r in data.runs if r.get("expert") != "none"]
    keys = sorted({_key(r, panel_keys) for r in with_expert} or
                  {_key(r, panel_keys) for r in data.runs})
    out: dict[tuple[str, ...], list[RunData]] = {k: [] for k in keys}
    for r in data.runs:
        for k in keys:
            if all(r.get(pk) == kv or (pk == "expert" and r.get(pk) == "none")
                   for pk, kv in zip(panel_keys, k, strict=True)):
                out[k].append(r)
    return out


def _sort_key(run: RunData) -> tuple:
    m = run.get("method")
    return (METHOD_ORDER.index(m) if m in METHOD_ORDER else 99, run.get("expert"),
            run.get("beta_schedule"))


def lines_of(runs: Sequence[RunData], keys: Sequence[str], labels: Mapping[str, str],
             method_labels: Mapping[str, str]) -> dict[str, list[RunData]]:
    """Runs per line label, methods in the paper's order."""
    out: dict[str, list[RunData]] = {}
    for r in sorted(runs, key=_sort_key):
        out.setdefault(line_label(r, keys, labels, method_labels), []).append(r)
    return out


# ------------------------------------------------------------------------ figures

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
        from tte.algorithms.methods import METHODS

        row = METHODS.get(run.get("method"))
        return dict(row.beta_kwargs) if row is not None else {}
    return dict(sweep_kwargs.get(run.get("beta_schedule"), {}))


def plot_beta_schedules(data: SweepData, out: Path, notes: list[str]) -> Path | None:
    """β_t over a trial's budget for each line of a sweep that compares β schedules (None
    for any other sweep), in the colours of ``eval_return.png``."""
    if "beta_schedule" not in data.lines:
        return None
    import matplotlib.pyplot as plt

    import tte.sweeps as sweeps
    from tte.algorithms.schedules import SCHEDULES, make_beta_schedule

    groups = lines_of(data.runs, data.lines, data.labels, data.method_labels)
    lines = {label: rs[0] for label, rs in groups.items() if ran_beta_schedule(rs[0]) in SCHEDULES}
    budgets = [float(r.get("steps")) for r in data.runs if r.get("steps").isdigit()]
    if len({ran_beta_schedule(r) for r in lines.values()}) < 2 or not budgets:
        return None
    try:
        sweep_kwargs = sweeps.load(data.name, data.scale).beta_kwargs
    except sweeps.SweepError:  # a sweep defined elsewhere: the schedules' defaults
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


# ------------------------------------------------------------------------ table

def _fmt(x: float | None, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:,.{digits}f}" if abs(x) < 1e4 else f"{x:,.0f}"


def summary_rows(data: SweepData, scores: dict | None) -> list[dict[str, Any]]:
    """One row per (env, line): the numbers of summary.md."""
    keys = ["method", "expert", "beta_schedule"]
    rows: list[dict[str, Any]] = []
    for env in sorted({r.get("env") for r in data.runs}):
        runs = [r for r in data.runs if r.get("env") == env]
        thr = threshold_for(data, env)
        total = max((float(r.get("steps")) for r in runs if r.get("steps") != "none"),
                    default=math.nan)
        per_line = lines_of(runs, keys, data.labels, data.method_labels)
        reach: dict[str, list[float | None]] = {}
        for label, rs in per_line.items():
            curves = [r.eval for r in rs if len(r.eval[0])]
            finals = [c[1][-1] for c in curves]
            ref = thr if thr else (max(abs(f) for f in finals) if finals else 1.0) or 1.0
            aucs = [auc_normalised(c[0], c[1], ref) for c in curves]
            hits = [steps_to_threshold(c[0], c[1], thr) if thr is not None else None
                    for c in curves]
            reach[label] = hits
            expert = rs[0].get("expert")
            rows.append({
                "env": env, "label": label, "method": rs[0].get("method"), "expert": expert,
                "n": len(curves), "final": median_min_max(finals), "threshold": thr,
                "hits": hits, "hit_median": censored_median(hits) if thr is not None else None,
                "auc": median_min_max(aucs)[0],
                "expert_score": (scores or {}).get((expert, env)),
                "total_steps": total,
                "steps_done": _nanmedian([r.steps_done for r in rs]),
                "running": sum(1 for r in rs if _unfinished(r)),
                "wall_s": _nanmedian([r.wall_s for r in rs]),
                "steps_per_s": _nanmedian([r.steps_done / r.wall_s for r in rs if r.wall_s > 0]),
            })
        for base_method, key in (("td3", "speedup"), ("temporl", "speedup_temporl")):
            base = next((lab for lab, rs in per_line.items() if rs[0].get("method") == base_method), None)
            for row in rows:
                if row["env"] != env or base is None or thr is None:
                    continue
                b = [math.inf if h is None else h for h in reach[base]]
                a = [math.inf if h is None else h for h in row["hits"]]
                if row["label"] != base and a and b and censored_median(row["hits"]) is not None:
                    row[key] = bootstrap_ratio_ci(b, a)
                    if math.isinf(row[key][0]):  # the base has not reached (yet): a bound
                        last = [float(r.eval[0][-1]) for r in per_line[base] if len(r.eval[0])]
                        row[key + "_bound"] = ratio_lower_bound(reach[base], last, row["hits"])
    return rows


def _steps_short_of_budget(run: RunData) -> float | None:
    """Real env steps still to run before the budget (<= 0: done); None if either is unknown."""
    target = run.get("steps")
    if target == "none" or math.isnan(run.steps_done):
        return None
    return float(target) - run.steps_done


def _unfinished(run: RunData) -> bool:
    """The trial has run fewer real steps than its budget (still running, or stopped)."""
    short = _steps_short_of_budget(run)
    return short is not None and short > 0


def is_finished(run: RunData) -> bool:
    """The trial has run its whole budget of real env steps (a budget and a count known)."""
    short = _steps_short_of_budget(run)
    return short is not None and short <= 0


def _nanmedian(values: Sequence[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.median(finite)) if finite else math.nan


def _speedup_cell(speedup: tuple[float, float, float] | None, bound: float | None) -> str:
    """``1.56× [1.22, 1.89]``; ``> 5.75×`` when the base has not reached the threshold."""
    if not speedup:
        return "–"
    if math.isinf(speedup[0]) and bound is not None:
        return f"> {bound:.2f}× (base not reached)"
    return f"{speedup[0]:.2f}× [{_fmt(speedup[1], 2)}, {_fmt(speedup[2], 2)}]"


def summary_markdown(data: SweepData, rows: list[dict[str, Any]], notes: list[str]) -> str:
    tracked = sum(1 for r in data.runs if r.origin == "tracked")
    archived = sum(1 for r in data.runs if r.origin == "archive")
    source = (f"MLflow parent run `{data.parent_name}` ({data.parent_id}): {tracked} trial "
              "runs" if data.parent_id != ARCHIVE_ONLY else "No tracked run")
    if archived:
        source += (f"; {archived} finished trials from the archive "
                   f"(`results/{data.name}/trials/{data.scale}/`)")
    lines = [f"# Sweep `{data.name}` [{data.scale}]", "",
             f"{source}. Returns are undiscounted episode returns of the low-level policy "
             "alone (no expert); steps are real env steps.", ""]
    for env in sorted({r["env"] for r in rows}):
        env_rows = [r for r in rows if r["env"] == env]
        thr = env_rows[0]["threshold"]
        lines += [f"## {env}", "",
                  f"| method | seeds | final eval return: median [min, max] | steps to "
                  f"{_fmt(thr, 0) if thr is not None else 'threshold'}: median [range] "
                  f"(reached) | AUC (norm.) | speed-up vs TD3 [95% CI] | vs TempoRL [95% CI] | "
                  f"expert score | steps run (median) | wall time per trial: median h (steps/s) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in env_rows:
            med, lo, hi = r["final"]
            reached = [h for h in r["hits"] if h is not None]
            if thr is None:
                hit = "–"
            elif r["hit_median"] is None:
                hit = f"not reached ({len(reached)}/{r['n']})"
            else:
                hit = (f"{_fmt(r['hit_median'], 0)} [{_fmt(min(reached), 0)}–"
                       f"{_fmt(max(reached), 0)}] ({len(reached)}/{r['n']})")
            if r["running"] and thr is not None:
                hit += f"; {r['running']} unfinished"
            speeds = [_speedup_cell(r.get(key), r.get(key + "_bound"))
                      for key in ("speedup", "speedup_temporl")]
            done = _fmt(r["steps_done"], 0) if not math.isnan(r["steps_done"]) else "–"
            wall = (f"{r['wall_s'] / 3600:.2f} ({_fmt(r['steps_per_s'], 1)})"
                    if not math.isnan(r["wall_s"]) else "–")
            expert = r["expert"] if r["expert"] != "none" else ""
            score = (f"{_fmt(r['expert_score'])} ({expert})" if r["expert_score"] is not None
                     else ("–" if not expert else f"n/a ({expert})"))
            lines.append(f"| {r['label']} | {r['n']} | {_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}] | "
                         f"{hit} | {_fmt(r['auc'], 3)} | {speeds[0]} | {speeds[1]} | {score} | "
                         f"{done} | {wall} |")
        lines.append("")
    lines += ["AUC (norm.): the eval curve's trapezoid area over its step span, divided by "
              "that span and by the threshold (1.0 = at the threshold on average); median "
              "over seeds. Speed-up vs TD3 (vs TempoRL): median steps-to-threshold of TD3 (TempoRL) / "
              "of the method (unreached seeds count as ∞), percentile bootstrap over seeds; "
              "\"> x× (base not reached)\": the base has not reached the threshold, x uses "
              "its last evaluated step instead, so the speed-up is larger than x. "
              "Final eval is the last evaluation so far: compare it with the steps run. "
              "Unfinished: trials that have run fewer steps than their budget (a sweep in "
              "progress); their \"not reached\" may still change.", ""]
    if notes:
        lines += ["Notes:", ""] + [f"- {n}" for n in sorted(set(notes))] + [""]
    return "\n".join(lines)


# ------------------------------------------------------------------------ entry point

def _seed_number(run: RunData) -> int:
    seed = run.get("seed")
    return int(seed) if seed.isdigit() else -1


CURVE_COLUMNS = ("method", "expert", "env", "beta_schedule", "seed", "curve", "step", "value")


def write_curves_csv(data: SweepData, path: Path) -> Path:
    """Every trial's curves in long format, one row per point (``curve``: ``eval`` or
    ``train``; ``step``: real env steps; ``value``: undiscounted episode return)."""
    import csv

    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CURVE_COLUMNS)
        for run in sorted(data.runs, key=lambda r: (_sort_key(r), _seed_number(r))):
            ids = [run.get(k) for k in CURVE_COLUMNS[:5]]
            for curve, (steps, values) in (("eval", run.eval), ("train", run.train)):
                for step, value in zip(steps, values, strict=True):
                    w.writerow([*ids, curve, int(step), f"{value:.6g}"])
    return path


def plot_sweep(name: str, scale: str | None = None, run_id: str | None = None,
               out_dir: str | Path | None = None, tracking_uri: str | None = None,
               experts_json: Path | None = None, threshold: float | None = None,
               finished_only: bool = False, include: Sequence[str] = ()) -> list[Path]:
    """Write ``eval_return.png``, ``train_eval.png``, ``summary.md`` and ``curves.csv``
    (every trial's curves, for one's own analysis), and ``beta_schedules.png`` for a sweep
    that compares β schedules; returns the paths.

    ``threshold`` replaces the sweep's return threshold (steps to threshold, speed-ups, AUC
    normalisation), e.g. a lower bar while no method reaches the paper's yet.
    ``finished_only`` leaves out trials that have not run their full budget (a sweep in
    progress), so that medians compare finished trials only. ``include`` names other sweeps
    whose matching trials join this one's (:func:`include_trials`), from their newest run at
    this run's scale.
    """
    import matplotlib

    matplotlib.use("Agg")
    data = load_with_archive(name, scale=scale, run_id=run_id, tracking_uri=tracking_uri)
    if threshold is not None:
        data.threshold = threshold
    notes: list[str] = []
    for other_name in include:
        try:
            other = load_with_archive(other_name, scale=data.scale, tracking_uri=tracking_uri)
        except PlotError:
            notes.append(f"--include {other_name}: no tracked or archived trial of it at scale "
                         f"{data.scale!r}, nothing included")
            continue
        added = include_trials(data, other)
        notes.append(f"{added} trial(s) from sweep {other_name!r} (run {other.parent_name}) "
                     "included")
    if finished_only:
        data.runs = [r for r in data.runs if not math.isnan(r.steps_done) and not _unfinished(r)]
    if not data.runs:
        raise PlotError(f"sweep {name!r} (run {data.parent_name!r}) has no trials to plot")
    out = Path(out_dir) if out_dir else results_dir(name, data.scale)
    out.mkdir(parents=True, exist_ok=True)
    scores = expert_scores(experts_json)
    if scores is None:
        notes.append("results/experts.json not found (run `make experts-table`): no expert "
                     "score lines")
    paths = [plot_eval(data, out, scores, notes), plot_train_eval(data, out, scores, notes)]
    if (schedules := plot_beta_schedules(data, out, notes)) is not None:
        paths.append(schedules)
    rows = summary_rows(data, scores)
    md = out / "summary.md"
    md.write_text(summary_markdown(data, rows, notes))
    paths.append(md)
    paths.append(write_curves_csv(data, out / "curves.csv"))
    for n in sorted(set(notes)):
        print(f"[tte] note: {n}")
    return paths
