"""How a trial used its skips: real env steps per agent decision and the expert's share of
the real steps, over a window of training (before and after the end of β's expert phase).

The learner logs both once per training iteration (``tte/mean_skip_length``: the
iteration's real steps over its decisions; ``tte/expert_fraction``: its expert-acted real
steps over its real steps), each at the real env step the iteration ended on.  A point
``(s_i, v_i)`` therefore summarises the iteration ``(s_{i-1}, s_i]`` (``s_{-1} = 0``), and
a window's figure weighs each iteration by its real steps ``n_i = s_i − s_{i−1}``::

    steps per decision = Σ n_i / Σ (n_i / L_i)        expert share = Σ n_i f_i / Σ n_i
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from tte.algorithms.methods import METHODS
from tte.platform.report.data import Curve
from tte.platform.report.style import steps_label
from tte.platform.report.summary import LineStats, finite_median


@dataclass(frozen=True)
class SkipUse:
    """One trial over one window of its training."""

    steps_per_decision: float  # real env steps per agent decision (1: never skipped)
    expert_share: float  # fraction of the real env steps the expert acted, in [0, 1]


def _iterations(curve: Curve) -> list[tuple[float, float, float]]:
    """``(start, end, value)`` of each logged iteration, in real env steps."""
    steps, values = curve
    starts = [0.0, *steps[:-1]] if len(steps) else []
    return [(float(a), float(b), float(v)) for a, b, v in zip(starts, steps, values, strict=True)]


def skip_use(skip_length: Curve, expert_fraction: Curve, start: float = 0.0,
             end: float = math.inf) -> SkipUse | None:
    """The iterations that begin at or after ``start`` and end by ``end`` (real env steps),
    aggregated as the module says; None where no iteration lies in the window or the curves
    are not logged at the same steps."""
    if list(skip_length[0]) != list(expert_fraction[0]):
        return None
    steps = decisions = expert_steps = 0.0
    for (a, b, length), (_, _, frac) in zip(_iterations(skip_length),
                                            _iterations(expert_fraction), strict=True):
        if a >= start and b <= end and b > a and length > 0:
            steps += b - a
            decisions += (b - a) / length
            expert_steps += (b - a) * frac
    if steps == 0:
        return None
    return SkipUse(steps_per_decision=steps / decisions, expert_share=expert_steps / steps)


def expert_phase_end(params: dict[str, str], fraction: float) -> float | None:
    """Where β's expert phase ends, ``fraction`` × the trial's β horizon T in real env steps
    (a trial that records no horizon ran β over its own ``steps``); None where it records
    neither."""
    horizon = params.get("beta_horizon", params.get("steps", "none"))
    try:
        return fraction * float(horizon)
    except ValueError:
        return None


def windows(skip_length: Curve, expert_fraction: Curve, split: float
            ) -> tuple[SkipUse | None, SkipUse | None]:
    """The trial before ``split`` real steps and from there to its end."""
    return (skip_use(skip_length, expert_fraction, end=split),
            skip_use(skip_length, expert_fraction, start=split))


def median_range(values: Sequence[float], fmt: str) -> str:
    """``median (range lo–hi)`` of ``values`` in ``fmt``; the value alone where they all read
    the same; "–" for none."""
    vals = [v for v in values if not math.isnan(v)]
    if not vals:
        return "–"
    if fmt.format(min(vals)) == fmt.format(max(vals)):
        return fmt.format(vals[0])
    return (f"{fmt.format(finite_median(vals))} "
            f"(range {fmt.format(min(vals))}–{fmt.format(max(vals))})")


def skip_use_table(lines: Sequence[LineStats], fraction: float) -> list[str]:
    """Per line whose method chooses skips and whose trials logged them: real env steps per
    decision and the expert's share of the real steps during β's expert phase (the first
    ``fraction`` of the β horizon T) and after it, median over those seeds (range); [] where
    no line qualifies."""
    rows, splits = [], set()
    for ln in lines:
        if ln.method not in METHODS or not METHODS[ln.method].uses_skips:
            continue
        before, after = [], []
        for run in ln.runs:
            split = expert_phase_end(run.params, fraction)
            if split is None or not len(run.skip_length[0]):
                continue
            first, rest = windows(run.skip_length, run.expert_fraction, split)
            if first is not None and rest is not None:
                before.append(first)
                after.append(rest)
                splits.add(split)
        if before:
            cells = [median_range([u.steps_per_decision for u in before], "{:.2f}"),
                     median_range([u.steps_per_decision for u in after], "{:.2f}"),
                     median_range([100 * u.expert_share for u in before], "{:.1f} %"),
                     median_range([100 * u.expert_share for u in after], "{:.1f} %")]
            rows.append(f"| {ln.label} | {len(before)} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    phase = steps_label(splits.pop()) if len(splits) == 1 else "T/20"
    return [f"How the lines used their skips while training, in the first {phase} steps "
            "(T/20, the paper schedule's phase of β = 1) and after them: real env steps per "
            "decision and the expert's share of the real env steps, median over the seeds "
            "that logged them (range). Where β falls after T/20 (Ours' paper schedule), only "
            "the share β of the decisions may skip (the DAgger gate α_t); the others take "
            "j = 1.", "",
            f"| line | seeds | steps per decision, first {phase} | after | "
            f"expert's share, first {phase} | after |", "|---|---|---|---|---|---|", *rows]
