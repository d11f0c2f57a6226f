"""The tables of ``tte plot``: ``summary.md`` and ``curves.csv``.

``summary.md``: per line (:mod:`~tte.platform.report.summary`), the final evaluation
return's IQM and median across seeds (stratified-bootstrap 95 % CIs from 5 seeds, the
range below), the real env steps to the threshold with the sustained criterion and the
first crossing beside it, the normalised AUC, the speed-up over TD3 and TempoRL and the
probability that a seed ends above theirs, the expert's score, the real steps each trial
has run (partial sweeps) and its wall time.  ``curves.csv``: every trial's curves in long
format, for one's own analysis.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tte.algorithms import methods
from tte.platform.report import stats
from tte.platform.report.data import ARCHIVE_ONLY, RunData, SweepData, is_unfinished
from tte.platform.report.group import sort_key
from tte.platform.report.style import DEPLOYMENT_FLAG, deployment_note
from tte.platform.report.summary import (
    LineStats,
    finite_median,
    reached_cell,
    speedup,
    sweep_stats,
)


def _fmt(x: float | None, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:,.{digits}f}" if abs(x) < 1e4 else f"{x:,.0f}"


def versus_cells(line: LineStats, base: LineStats | None) -> tuple[str, str]:
    """``(speed-up, P(final > base))`` of a line against a baseline line ("–" for itself)."""
    if base is None or base is line or not line.n or not base.n:
        return "–", "–"
    sp = speedup(base, line)
    p = stats.probability_of_improvement(np.asarray(line.finals), np.asarray(base.finals))
    return (sp.cell() if sp else "–"), p.cell(2)


def _row(line: LineStats, bases: dict[str, LineStats | None], scores: dict | None) -> str:
    hit = reached_cell(line.sustained) if line.threshold is not None else "–"
    first = reached_cell(line.first) if line.threshold is not None else "–"
    running = sum(1 for r in line.runs if is_unfinished(r))
    if running and line.threshold is not None:
        hit += f"; {running} unfinished"
    cells = [c for b in methods.SPEEDUP_BASELINES for c in versus_cells(line, bases.get(b))]
    expert = line.expert if line.expert != "none" else ""
    score = (scores or {}).get((line.expert, line.env))
    score_cell = (f"{_fmt(score)} ({expert})" if score is not None
                  else ("–" if not expert else f"n/a ({expert})"))
    done = finite_median([r.steps_done for r in line.runs])
    wall = finite_median([r.wall_s for r in line.runs])
    rate = finite_median([r.steps_done / r.wall_s for r in line.runs if r.wall_s > 0])
    wall_cell = f"{wall / 3600:.2f} ({_fmt(rate, 1)})" if not math.isnan(wall) else "–"
    return (f"| {line.label}{deployment_note(line.method)} | {line.n} | {line.iqm.cell()} | {line.median.cell()} | {hit} | "
            f"{first} | {_fmt(finite_median(line.aucs), 3)} | {' | '.join(cells)} | "
            f"{score_cell} | {_fmt(done, 0)} | {wall_cell} |")


def horizon_notes(runs: list) -> list[str]:
    """A line for every budget whose trials ran their β schedule over another horizon (the
    paper's budget, ``beta_horizon``) than the steps they trained."""
    pairs = sorted({(r.get("steps"), r.get("beta_horizon")) for r in runs
                    if r.get("beta_horizon") not in ("none", r.get("steps"))})
    return [f"Trials of {_fmt(float(steps), 0)} steps ran their β schedule over "
            f"beta_horizon = {_fmt(float(horizon), 0)} real env steps, not their own budget "
            f"(the paper's schedule: β = 1 for the first {_fmt(float(horizon) / 20, 0)} steps).\n"
            for steps, horizon in pairs if steps != "none"]


FOOTNOTE = (
    "Final return: each seed's last evaluation (on the evaluation grid). IQM (interquartile "
    "mean) and median across seeds, from `rliable`: with 5 seeds or more a stratified-bootstrap "
    "95 % CI, with fewer the range of the seeds (no interval is meaningful with so few). "
    "Steps to the threshold, sustained: the first evaluation from which the next two also "
    "reach it; first crossing: the first evaluation that does (one lucky evaluation "
    "counts); median over seeds with unreached seeds as later than any step, \"not "
    "reached\" when at most half reached. AUC (norm.): the eval curve's trapezoid area over "
    "its step span, divided by that span and by the threshold; median over seeds. Speed-up "
    "vs TD3 (TempoRL): their median sustained steps to the threshold over the method's; "
    "\"> x×\": the baseline has not reached, x uses its last evaluated step instead. "
    "P(final > TD3): the probability that a seed of the method ends above a seed of TD3 "
    "(Mann-Whitney, ties one half; a CI from 5 seeds each). Unfinished: trials that have "
    "run fewer steps than their budget; their numbers may still change.")


def summary_markdown(data: SweepData, scores: dict | None, notes: list[str]) -> str:
    tracked = sum(1 for r in data.runs if r.origin == "tracked")
    archived = sum(1 for r in data.runs if r.origin == "archive")
    source = (f"MLflow parent run `{data.parent_name}` ({data.parent_id}): {tracked} trial "
              "runs" if data.parent_id != ARCHIVE_ONLY else "No tracked run")
    if archived:
        source += (f"; {archived} finished trials from the archive "
                   f"(`results/{data.name}/trials/{data.scale}/`)")
    lines = [f"# Sweep `{data.name}` [{data.scale}]", "",
             f"{source}. Returns are undiscounted episode returns of the low-level policy "
             f"alone (no expert), except on lines flagged \"{DEPLOYMENT_FLAG}\": those "
             "methods are evaluated with the expert and are not comparable with the others; "
             "steps are real env steps.", ""]
    lines += horizon_notes(data.runs)
    labels = methods.labels()
    versus = " | ".join(f"speed-up vs {labels[b]} | P(final > {labels[b]})"
                        for b in methods.SPEEDUP_BASELINES)
    for env, env_lines in sweep_stats(data).items():
        thr = env_lines[0].threshold if env_lines else None
        bar = _fmt(thr, 0) if thr is not None else "threshold"
        bases = {b: next((ln for ln in env_lines if ln.method == b), None)
                 for b in methods.SPEEDUP_BASELINES}
        header = (f"| method | seeds | final return: IQM | final return: median | steps to "
                  f"{bar}, sustained: median (range; reached) | first crossing of {bar} | "
                  f"AUC (norm.) | {versus} | expert score | steps run (median) | "
                  "wall time per trial: median h (steps/s) |")
        lines += [f"## {env}", "", header, "|" + "---|" * header.count(" | ") + "---|"]
        lines += [_row(ln, bases, scores) for ln in env_lines]
        lines.append("")
    lines += [FOOTNOTE, ""]
    if notes:
        lines += ["Notes:", ""] + [f"- {n}" for n in sorted(set(notes))] + [""]
    return "\n".join(lines)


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
        for run in sorted(data.runs, key=lambda r: (sort_key(r), _seed_number(r))):
            ids = [run.get(k) for k in CURVE_COLUMNS[:5]]
            for curve, (steps, values) in (("eval", run.eval), ("train", run.train)):
                for step, value in zip(steps, values, strict=True):
                    w.writerow([*ids, curve, int(step), f"{value:.6g}"])
    return path
