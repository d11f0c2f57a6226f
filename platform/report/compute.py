"""What the runs cost, from the trial archive's wall times, and what the paper's full
protocol would cost: its grid at the paper scale (``tte.sweeps``) at the real steps per
second measured here, one trial per CPU core."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from tte.platform.report import archive
from tte.platform.report.data import RunData, SweepData, pack_key
from tte.platform.report.group import options_recorded
from tte.platform.report.summary import finite_median


@dataclass(frozen=True)
class Cost:
    """The archived trials of one sweep: how many, their real steps and core-hours (a seed
    pack's wall time counted once, shared by its members), the median real steps per second
    of a trial (a pack member: over its share), and how many have no wall time."""

    sweep: str
    trials: int
    steps: float
    trial_hours: float
    steps_per_s: float
    untimed: int
    current_steps_per_s: float = math.nan  # the same over the trials that recorded learner options


def core_seconds(runs: Sequence[RunData]) -> list[float]:
    """Each run's share of the core time it trained on: its wall time, split evenly between
    the members of a seed pack (one trial, one core, one wall time for all of them)."""
    members = Counter(key for r in runs if (key := pack_key(r)) is not None)
    return [r.wall_s / members[key] if (key := pack_key(r)) is not None else r.wall_s
            for r in runs]


def cost_of(data: SweepData) -> Cost:
    own = [r for r in data.runs if r.get("sweep") == data.name]
    timed = [(r, s) for r, s in zip(own, core_seconds(own), strict=True)
             if r.wall_s > 0 and not math.isnan(r.wall_s)]
    return Cost(data.name, len(own), sum(r.steps_done for r in own),
                sum(s for _, s in timed) / 3600,
                finite_median([r.steps_done / s for r, s in timed]), len(own) - len(timed),
                finite_median([r.steps_done / s for r, s in timed if options_recorded(r)]))


@dataclass(frozen=True)
class Protocol:
    """The paper's protocol of one sweep: its grid at the paper scale, and the trials of
    it the archive holds finished with the same setting (budget, evaluation, learner)."""

    sweep: str
    trials: int
    steps: float
    done: int


def protocol_of(name: str, runs: Sequence[RunData], axes: Mapping[str, Any] | None = None
                ) -> Protocol:
    """``axes``: grid axes replacing the sweep's (as ``tte sweep --betas ...`` does), e.g. the
    β schedules a ``make repro-*`` target runs."""
    from dataclasses import replace

    from tte.sweeps import definitions as sweeps

    spec = sweeps.load(name, "paper")
    if axes:
        spec = replace(spec, **axes)
    points = spec.points()
    done = archive.finished_elsewhere(points, runs)
    return Protocol(name, len(points), float(len(points) * spec.steps), len(done))


def hours_on(trials: int, steps: float, steps_per_s: float, cores: int) -> float:
    """Wall hours for ``trials`` trials of ``steps`` real steps each at ``steps_per_s`` per
    trial, one trial per core (the learner is CPU-bound), in waves of ``cores`` trials: a
    trial is never split, so more cores than trials do not help."""
    if not steps_per_s or math.isnan(steps_per_s) or cores <= 0:
        return math.nan
    return math.ceil(trials / cores) * steps / steps_per_s / 3600


def rate_of(cost: Cost) -> float:
    """The real steps per second a projection uses: the current learner's trials' median
    where there is one, else every trial's."""
    return cost.steps_per_s if math.isnan(cost.current_steps_per_s) else cost.current_steps_per_s


def projection_rows(protocols: Sequence[Protocol], costs: Mapping[str, Cost],
                    machines: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    """Per sweep: the paper's grid, what the archive holds of it, and its wall time on each
    machine at the sweep's measured steps per second."""
    rows = []
    totals = [0.0] * len(machines)
    for p in protocols:
        rate = rate_of(costs[p.sweep]) if p.sweep in costs else math.nan
        cells = [p.sweep, f"{p.trials} × {p.steps / p.trials:,.0f}", f"{p.done} of {p.trials}",
                 "–" if math.isnan(rate) else f"{rate:.1f}"]
        per_trial = p.steps / p.trials
        hours = [hours_on(p.trials, per_trial, rate, int(m["cores"])) for m in machines.values()]
        totals = [t + h for t, h in zip(totals, hours, strict=True)]
        rows.append(cells + [_hours(h) for h in hours])
    if rows:
        rows.append(["all, one after the other", f"{sum(p.trials for p in protocols)} trials",
                     f"{sum(p.done for p in protocols)}", "", *(_hours(t) for t in totals)])
    return rows


def _hours(h: float) -> str:
    if math.isnan(h):
        return "–"
    return f"{h / 24:.1f} days" if h >= 48 else f"{h:.1f} h"


def bench_rows(bench: Mapping[str, Any]) -> list[str]:
    """``make bench-learner`` (``results/bench.json``): steps/s of each learner path on one
    pinned core, and against SB3's TD3 where SB3 ran beside it ("—" otherwise); a seed
    pack's row counts each member's real steps (its ``per``)."""
    latest = bench.get("rows_of_this_run")  # rows the last run re-measured (None: all of them)
    rows = ["| learner path (one pinned core) | real steps/s | × SB3's TD3 |", "|---|---|---|"]
    for name, r in bench.get("results", {}).items():
        ratio = "—" if r.get("vs_sb3") is None else f"{r['vs_sb3']:.2f}"
        per = " per member" if r.get("per") else ""
        mark = " ‡" if latest and name in latest else ""
        rows.append(f"| {name}{mark} | {r['steps_per_s']:.1f}{per} | {ratio} |")
    if latest:
        rows += ["", f"‡ measured in a run of their own ({bench.get('timed_steps')} timed steps "
                     "per entry, without SB3: compare these rows with each other only)."]
    return rows
