"""The tables of ``tte plot``: ``summary.md`` and ``curves.csv``.

``summary.md``: per line, final eval return (median [min, max]), real env steps to reach the
threshold (median, range over the seeds that reached it, "not reached"), normalised area
under the eval curve, speed-ups over TD3 and TempoRL with bootstrap CIs, the expert's score,
the real steps each trial has run (partial sweeps) and its wall time.  ``curves.csv``: every
trial's curves in long format, for one's own analysis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tte.algorithms import methods
from tte.platform.report.data import ARCHIVE_ONLY, RunData, SweepData, is_unfinished
from tte.platform.report.group import lines_of, sort_key, threshold_for
from tte.platform.report.metrics import (
    auc_normalised,
    bootstrap_ratio_ci,
    censored_median,
    median_min_max,
    ratio_lower_bound,
    steps_to_threshold,
)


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
                "running": sum(1 for r in rs if is_unfinished(r)),
                "wall_s": _nanmedian([r.wall_s for r in rs]),
                "steps_per_s": _nanmedian([r.steps_done / r.wall_s for r in rs if r.wall_s > 0]),
            })
        for base_method in methods.SPEEDUP_BASELINES:
            key = f"speedup_{base_method}"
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


def horizon_notes(runs: list) -> list[str]:
    """A line for every budget whose trials ran their β schedule over another horizon (the
    paper's budget, ``beta_horizon``) than the steps they trained."""
    pairs = sorted({(r.get("steps"), r.get("beta_horizon")) for r in runs
                    if r.get("beta_horizon") not in ("none", r.get("steps"))})
    return [f"Trials of {_fmt(float(steps), 0)} steps ran their β schedule over "
            f"beta_horizon = {_fmt(float(horizon), 0)} real env steps, not their own budget "
            f"(the paper's schedule: β = 1 for the first {_fmt(float(horizon) / 20, 0)} steps).\n"
            for steps, horizon in pairs if steps != "none"]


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
    lines += horizon_notes(data.runs)
    labels = methods.labels()
    speedup_headers = " | ".join(
        f"{'speed-up vs' if i == 0 else 'vs'} {labels[b]} [95% CI]"
        for i, b in enumerate(methods.SPEEDUP_BASELINES))
    for env in sorted({r["env"] for r in rows}):
        env_rows = [r for r in rows if r["env"] == env]
        thr = env_rows[0]["threshold"]
        lines += [f"## {env}", "",
                  f"| method | seeds | final eval return: median [min, max] | steps to "
                  f"{_fmt(thr, 0) if thr is not None else 'threshold'}: median [range] "
                  f"(reached) | AUC (norm.) | {speedup_headers} | "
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
            speeds = [_speedup_cell(r.get(f"speedup_{b}"), r.get(f"speedup_{b}_bound"))
                      for b in methods.SPEEDUP_BASELINES]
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
