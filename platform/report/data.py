"""What a report is made of: a sweep's trials (:class:`RunData`) and their grouping
(:class:`SweepData`), and whether a trial has run its whole budget.

A curve is ``(steps, values)``: real env steps (increasing) and undiscounted episode returns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from tte.sweeps.spec import PACK_PARAM

EVAL_KEY, TRAIN_KEY = "tte/eval_return_mean", "tte/train_return_mean"
NOISY_KEY = "tte/eval_noisy_return_mean"  # an observation-noise trial's policy on its noisy env
HYBRID_KEY = "tte/eval_hybrid_return_mean"  # IBRL's hybrid (agent or clean expert) at each evaluation
SKIP_LENGTH_KEY = "tte/mean_skip_length"  # per iteration: real env steps / agent decisions
EXPERT_FRACTION_KEY = "tte/expert_fraction"  # per iteration: expert-acted / all real env steps
ARCHIVE_ONLY = "archive"  # SweepData.parent_id of a sweep drawn from the trial archive alone


class PlotError(ValueError):
    """Nothing to report (unknown sweep, no runs, no checkpoint); one line for the user."""


Curve = tuple[Sequence[float], Sequence[float]]  # (steps, values), steps increasing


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
    provenance: dict[str, str] = field(default_factory=dict)  # commit, cpu, expert_hosting, started, finished
    status: str = ""  # the tracked run's MLflow status (FAILED: never archived); "" if untracked
    eval_noisy: Curve = ((), ())  # the evaluations on the noisy env (observation-noise trials)
    eval_hybrid: Curve = ((), ())  # IBRL: its hybrid with the clean expert, on the same episodes
    skip_length: Curve = ((), ())  # per training iteration: real env steps per agent decision
    expert_fraction: Curve = ((), ())  # per training iteration: the expert's share of real steps

    def get(self, key: str) -> str:
        return self.params.get(key, "none")


def pack_key(run: RunData) -> tuple | None:
    """What the members of one seed pack share: their sweep run, the trial's wall time (one
    clock for all members) and every param but the seed; None for a trial that trained
    alone.  Not their start or end: each member's tracked run opens and closes on its own,
    a second or so apart."""
    if int(run.params.get(PACK_PARAM, "1") or 1) <= 1:
        return None
    return (run.parent_run, run.wall_s,
            tuple(sorted((k, v) for k, v in run.params.items() if k != "seed")))


@dataclass
class SweepData:
    """A sweep's trials and how its figures group them (``panels``, ``lines``, labels) and
    the return threshold its tables measure against (None: by env, see
    :func:`tte.platform.report.group.threshold_for`)."""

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


def _steps_short_of_budget(run: RunData) -> float | None:
    """Real env steps still to run before the budget (<= 0: done); None if either is unknown."""
    target = run.get("steps")
    if target == "none" or math.isnan(run.steps_done):
        return None
    return float(target) - run.steps_done


def is_unfinished(run: RunData) -> bool:
    """The trial has run fewer real steps than its budget (still running, or stopped)."""
    short = _steps_short_of_budget(run)
    return short is not None and short > 0


def is_finished(run: RunData) -> bool:
    """The trial has run its whole budget of real env steps (a budget and a count known)."""
    short = _steps_short_of_budget(run)
    return short is not None and short <= 0
