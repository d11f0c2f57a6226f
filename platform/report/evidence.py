"""What the results report reads, from ``results/`` alone: every sweep's archived trials
(with the trials other sweeps lend it, ``tte plot --include``), their per-line numbers,
the shared evaluation episodes of ``evaluation.json`` joined to the archived trial they
evaluated, the experts' scores and the skip maps.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tte.platform.locations import RESULTS_DIR
from tte.platform.report import archive
from tte.platform.report.data import ARCHIVE_ONLY, RunData, SweepData
from tte.platform.report.group import include_trials, options_recorded, ran_beta_schedule
from tte.platform.report.load import expert_scores
from tte.platform.report.metrics import paired_difference_ci
from tte.platform.report.summary import LineStats, sweep_stats

SCALE = "paper"
#: ``evaluation.json`` keeps an earlier run's entry of a trial name as ``"<name> @ <run>"``
RUN_MARK = " @ "


def archived(name: str, include: Sequence[str] = (), root: Path | None = None) -> SweepData | None:
    """Sweep ``name`` at the paper scale from the archive alone (None: nothing archived)."""
    runs = archive.load(name, SCALE, root)
    if not runs:
        return None
    plot = archive.plot_spec(name, SCALE, root)
    data = SweepData(name=name, parent_id=ARCHIVE_ONLY, parent_name=ARCHIVE_ONLY, scale=SCALE,
                     runs=runs, panels=plot.get("panels", ["env", "expert"]),
                     lines=plot.get("lines", ["method", "beta_schedule"]),
                     labels=plot.get("labels", {}), method_labels=plot.get("method_labels", {}),
                     threshold=plot.get("threshold"))
    for other in include:
        if (more := archived(other, root=root)) is not None:
            include_trials(data, more)
    return data


def matches(run: RunData, want: Mapping[str, str]) -> bool:
    """The trial has every param of ``want`` (``beta_schedule``: the one it ran)."""
    return all((ran_beta_schedule(run) if k == "beta_schedule" else run.get(k)) == str(v)
               for k, v in want.items() if k != "sweep")


@dataclass(frozen=True)
class Episodes:
    """Returns on the shared evaluation episodes (``tte evaluate``): ``episodes`` seeded
    from ``first_seed``."""

    returns: tuple[float, ...]
    first_seed: int
    ran_to_time_limit: int | None = None

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))


@dataclass
class Evidence:
    """Everything the report is computed from."""

    root: Path
    sweeps: dict[str, SweepData] = field(default_factory=dict)
    lines: dict[str, dict[str, list[LineStats]]] = field(default_factory=dict)
    agents: dict[tuple[str, str], Episodes] = field(default_factory=dict)  # (name, run)
    experts: dict[tuple[str, str, int, int], Episodes] = field(default_factory=dict)
    scores: dict[tuple[str, str], float] = field(default_factory=dict)
    table1: dict[str, Any] = field(default_factory=dict)
    skipmaps: dict[str, dict[str, Any]] = field(default_factory=dict)

    def find(self, sweep: str, want: Mapping[str, str], env: str | None = None,
             like: LineStats | None = None) -> LineStats | None:
        """The line of ``sweep`` whose trials match ``want`` (on ``env``, if given); of
        several (other learner options), one of the same learner as ``like`` (options
        recorded or not) before any other, then the one with the most seeds."""
        found = [ln for e, lines in self.lines.get(sweep, {}).items() if env in (None, e)
                 for ln in lines if ln.runs and matches(ln.runs[0], want)]
        same = options_recorded(like.runs[0]) if like is not None and like.runs else None

        def rank(ln: LineStats) -> tuple[bool, int, bool]:
            mine = options_recorded(ln.runs[0])
            return mine == same, ln.n, mine

        return max(found, key=rank, default=None)

    def siblings(self, line: LineStats) -> list[LineStats]:
        """``line`` and the lines of the same method, expert and β schedule that ran other
        learner options, in the same sweep and env."""
        def key(ln: LineStats) -> tuple[str, ...]:
            run = ln.runs[0]
            return run.get("method"), run.get("expert"), ran_beta_schedule(run)

        for per_env in self.lines.values():
            for lines in per_env.values():
                if any(ln is line for ln in lines):
                    return [ln for ln in lines if ln.runs and key(ln) == key(line)]
        return [line]

    def held_out(self, run: RunData) -> Episodes | None:
        """The trial's final policy on the shared evaluation episodes, if ``tte evaluate``
        ran the checkpoint of the run the archive holds."""
        return self.agents.get((run.name, run.parent_run))

    def expert_on(self, expert: str, env: str, like: Episodes) -> Episodes | None:
        """The expert alone on the same episodes as ``like``."""
        return self.experts.get((expert, env, like.first_seed, len(like.returns)))

    def versus_expert(self, run: RunData, expert: str) -> tuple[float, float, float] | None:
        """``(mean difference, lo, hi)`` of the trial's final policy and ``expert`` on the
        same shared episodes (a bootstrap over those episodes: one policy, not the seeds)."""
        mine = self.held_out(run)
        theirs = self.expert_on(expert, run.get("env"), mine) if mine else None
        if theirs is None:
            return None
        return paired_difference_ci(mine.returns, theirs.returns)


def run_of(checkpoint: str) -> str:
    """The sweep run a checkpoint path belongs to (``.../<scale>-<date>-<time>/trial/...``)."""
    for part in Path(checkpoint).parts:
        if part.startswith(f"{SCALE}-") and part.count("-") == 2:
            return part
    return ""


def _read_evaluations(ev: Evidence, path: Path) -> None:
    doc = json.loads(path.read_text())
    for title, entry in doc.items():
        if not isinstance(entry, dict) or "returns" not in entry:
            continue
        episodes = Episodes(tuple(float(r) for r in entry["returns"]), int(entry["first_seed"]),
                            entry.get("ran_to_time_limit"))
        if title.startswith("expert "):
            expert, env = title[len("expert "):].split(" on ")
            ev.experts[(expert, env, episodes.first_seed, len(episodes.returns))] = episodes
        elif "checkpoint" in entry:
            ev.agents[(title.split(RUN_MARK)[0], run_of(entry["checkpoint"]))] = episodes


def gather(claims: Sequence[Mapping[str, Any]], root: Path | None = None) -> Evidence:
    """The evidence of ``claims`` (their sweeps, with each claim's ``include``) under
    ``root`` (default ``results/``)."""
    root = root or RESULTS_DIR
    ev = Evidence(root)
    wanted: dict[str, list[str]] = {}
    for claim in claims:
        for name in [claim.get("sweep"), *(t.get("sweep") for t in claim["tests"]),
                     *(t.get("reference", {}).get("sweep") for t in claim["tests"])]:
            if name:
                wanted.setdefault(name, [])
        if claim.get("sweep"):
            wanted[claim["sweep"]] = list(claim.get("include", []))
    for name, include in wanted.items():
        if (data := archived(name, include, root)) is not None:
            ev.sweeps[name] = data
            ev.lines[name] = sweep_stats(data)
    for path in sorted(root.glob("*/evaluation.json")):
        _read_evaluations(ev, path)
    ev.scores = expert_scores(root / "experts.json") or {}
    if (root / "experts.json").is_file():
        ev.table1 = json.loads((root / "experts.json").read_text())
    for path in sorted(root.glob("*/skip_map.json")):
        ev.skipmaps[path.parent.name] = json.loads(path.read_text())
    return ev
