"""Sweep specifications: a grid of method × expert × env × β schedule × seed.

A :class:`SweepSpec` is built in Python (``run_custom``) or loaded from a YAML definition
(``sweeps/<name>.yaml``, see :func:`tte.sweeps.definitions.load`).  ``spec.points()`` expands it into one
:class:`TrialPoint` per Tune trial.  Axes only multiply where they matter: methods that
use no expert (``td3``, ``temporl``) run once per env and seed whatever the expert axis
holds, and the β axis only applies to methods that use the expert.

This module is light (no Ray, no torch): the CLI validates a sweep before anything starts.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

from tte.algorithms import degradation as degradations
from tte.algorithms import methods as method_table
from tte.algorithms.defaults import TABLE2
from tte.algorithms.schedules import SCHEDULES
from tte.algorithms.settings import actor_critic_of, beta_floor_of, default_max_skip

#: the param a member of a seed pack adds to its single-seed params (:mod:`tte.sweeps.packs`)
PACK_PARAM = "seeds_per_trial"

# Experts that are expensive to build/query: served once per cluster (platform services).
SERVICE_EXPERTS: tuple[str, ...] = ("mpc", "mpc_mismatched")


class SweepError(ValueError):
    """A malformed or unknown sweep; ``str(err)`` is one line meant for the user."""


def label_of(obj: Any) -> str:
    """A short printable name for an env/expert given as a string, object or factory."""
    if obj is None:
        return "none"
    if isinstance(obj, str):
        return obj
    name = getattr(obj, "name", None)
    if isinstance(name, str) and name:
        return name
    return getattr(obj, "__name__", type(obj).__name__)


@dataclass(frozen=True)
class TrialPoint:
    """One grid point = one Tune trial.  ``env``/``expert`` may be names or objects."""

    sweep: str
    scale: str
    method: str
    env: Any
    expert: Any  # None for methods without an expert
    beta_schedule: str | None
    beta_kwargs: dict[str, Any]
    seed: int
    steps: int  # real env steps the trial trains
    eval_interval: int
    eval_episodes: int
    steps_per_iteration: int
    max_skip: int | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    beta_horizon: int | None = None  # T of the β schedule (None: steps)
    seeds_per_trial: int = 1  # the sweep's seed packs (:mod:`tte.sweeps.packs`); 1: none
    degrade: tuple[str, float] | None = None  # (kind, sigma) of the expert's degradation

    @property
    def horizon(self) -> int:
        """T of the β schedule in real env steps (the sweep's ``beta_horizon``, else steps)."""
        return self.beta_horizon if self.beta_horizon is not None else self.steps

    @property
    def env_name(self) -> str:
        return label_of(self.env)

    @property
    def expert_name(self) -> str:
        return label_of(self.expert)

    @property
    def name(self) -> str:
        """``method-expert-env[-degradation][-beta]-s<seed>``: the trial's name in Tune and
        MLflow (``ours-mpc-cartpole-bias0.25-s0``)."""
        parts = [self.method]
        if self.expert is not None:
            parts.append(self.expert_name)
        parts.append(self.env_name)
        if self.degrade is not None and self.degrade[0] != "none":
            parts.append(f"{self.degrade[0]}{self.degrade[1]:g}")
        if self.beta_schedule is not None:
            parts.append(self.beta_schedule)
        parts.append(f"s{self.seed}")
        return "-".join(parts)

    def params(self) -> dict[str, str]:
        """The curated MLflow params of this trial (strings, immutable once logged)."""
        out = {
            "sweep": self.sweep, "scale": self.scale, "method": self.method,
            "expert": self.expert_name, "env": self.env_name,
            "beta_schedule": self.beta_schedule or "default", "seed": str(self.seed),
            "steps": str(self.steps), "eval_interval": str(self.eval_interval),
            "eval_episodes": str(self.eval_episodes),
            "steps_per_iteration": str(self.steps_per_iteration),
        }
        if self.beta_kwargs:
            out["beta_kwargs"] = ",".join(f"{k}={v}" for k, v in sorted(self.beta_kwargs.items()))
        if self.max_skip is not None:
            out["max_skip"] = str(self.max_skip)
        for k, v in sorted(self.overrides.items()):
            out[f"override.{k}"] = str(v)
        if self.degrade is not None:  # the degradation sweep's cell
            out["degrade_kind"], out["degrade_sigma"] = self.degrade[0], f"{self.degrade[1]:g}"
        if self.seeds_per_trial > 1:  # a member of a seed pack: its single-seed params + K
            out[PACK_PARAM] = str(self.seeds_per_trial)
        return out | self.learner_options()

    def learner_options(self) -> dict[str, str]:  # keys: LEARNER_OPTIONS
        """The learner options this trial runs with, resolved (not only those overridden):
        a trial archived under other options never stands for this one."""
        row = method_table.get(self.method)
        max_skip = self.max_skip if self.max_skip is not None else default_max_skip(self.env)
        floor = beta_floor_of(row, self.beta_schedule, self.beta_kwargs or None)
        return {
            "actor_critic": actor_critic_of(row, self.overrides.get("actor_critic"), max_skip),
            "beta_horizon": str(self.horizon),
            "beta_floor": "none" if floor is None else str(floor),
            "terminal_subskips": str(self.overrides.get("terminal_subskips",
                                                        TABLE2.terminal_subskips)),
            "sample_chunk": str(self.overrides.get("sample_chunk", TABLE2.sample_chunk)),
        }


@dataclass
class PlotSpec:
    """How ``tte plot`` groups runs: one panel per value of ``panels``, one line per ``lines``."""

    panels: list[str] = field(default_factory=lambda: ["env", "expert"])
    lines: list[str] = field(default_factory=lambda: ["method", "beta_schedule"])
    labels: dict[str, str] = field(default_factory=dict)  # line key ("ours/mpc_mismatched") -> label


#: The learner options every trial records, resolved (:meth:`TrialPoint.learner_options`).
LEARNER_OPTIONS = ("actor_critic", "beta_horizon", "beta_floor", "terminal_subskips",
                   "sample_chunk")
GROUP_KEYS = ("method", "env", "expert", "beta_schedule", "actor_critic", "sample_chunk",
              "degrade_kind", "degrade_sigma")


@dataclass
class SweepSpec:
    """A sweep: the grid, its size (seeds, real env steps) and evaluation cadence.

    ``envs`` hold short names (``cartpole``), gymnasium ids or picklable
    ``factory(env_config) -> gym.Env``; ``experts`` hold registered names, expert objects
    (with ``act``) or picklable zero-arg factories.  ``seeds`` is a count (seeds
    ``0..n-1``) or an explicit list.
    """

    name: str
    methods: list[str]
    envs: list[Any]
    experts: list[Any] = field(default_factory=list)
    beta_schedules: list[str | None] = field(default_factory=lambda: [None])
    beta_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)  # per schedule
    seeds: int | list[int] = 10
    steps: int = 100_000
    scale: str = "custom"
    eval_interval: int = TABLE2.eval_interval
    eval_episodes: int = TABLE2.eval_episodes
    steps_per_iteration: int = TABLE2.steps_per_iteration
    max_skip: int | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    beta_horizon: int | None = None  # T of the β schedule, real env steps (None: steps)
    checkpoint_every: int = 10  # iterations between checkpoints (and one at the end)
    max_failures: int = 3  # retries of a crashed trial from its last checkpoint
    service_experts: list[str] = field(default_factory=lambda: list(SERVICE_EXPERTS))
    service_replicas: int = 1
    service_num_cpus: float = 1.0
    threshold: float | None = None  # "solved" return for steps-to-threshold
    #: episodes of each finished trial's final policy evaluated as it finishes, its expert on
    #: the same episodes (``tte evaluate --with-experts``, kept beside the archive); 0: none
    held_out_episodes: int = 0
    #: episodes of each finished trial rolled out with its expert for Fig. 4 (``tte skipmap``,
    #: into ``skip_map.json`` beside the archive, each trial added as it finishes); 0: none
    skipmap_episodes: int = 0
    description: str = ""
    #: False: a question beyond the paper (its "paper" scale is this project's full protocol)
    in_paper: bool = True
    plot: PlotSpec = field(default_factory=PlotSpec)
    skip: tuple[str, ...] = ()  # trial names that finished earlier (the archive): not run
    seeds_per_trial: int = 1  # seeds trained together in one trial (tte.sweeps.packs)
    #: methods whose seeds train one per trial whatever ``seeds_per_trial``; None: the rows of
    #: the method table with ``Method.packable`` False, filled in when the spec is made, so a
    #: saved spec keeps the rule it ran with (a resumed run keeps the trial list it saved)
    single_seed_methods: tuple[str, ...] | None = None
    gpus_per_trial: float = 0.0  # GPUs Tune gives each trial (> 0: the learner on "cuda")
    #: cells (kind, sigma) of the expert's degradation (:mod:`tte.algorithms.degradation`);
    #: [None]: no degradation axis.  A ``mismatch`` cell swaps the MPC for its mismatched one.
    degrade: list[tuple[str, float] | None] = field(default_factory=lambda: [None])

    def __post_init__(self) -> None:
        validate(self)
        if self.single_seed_methods is None:
            self.single_seed_methods = tuple(m for m in self.methods if not method_table.get(m).packable)

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A spec pickled by a version that did not save ``single_seed_methods`` reads back
        with it None (unknown; every method packs): the resume reads it off the saved trial
        names (``tte.platform.run.resume.load_saved_spec``)."""
        state = {"single_seed_methods": None, **state}
        state.pop("split_unpackable", None)
        self.__dict__.update(state)

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)

    def with_overrides(self, seeds: int | None = None, steps: int | None = None) -> SweepSpec:
        """A copy with ``seeds`` (a count) and/or ``steps`` replaced."""
        changes: dict[str, Any] = {}
        if seeds is not None:
            changes["seeds"] = seeds
        if steps is not None:
            changes["steps"] = steps
            changes["eval_interval"] = min(self.eval_interval, steps)
        return replace(self, **changes) if changes else self

    def points(self, include_skipped: bool = False) -> list[TrialPoint]:
        """Expand the grid; expert-free methods ignore the expert (and β) axis.  The trials
        named in ``skip`` are left out unless ``include_skipped``."""
        out: list[TrialPoint] = []
        seen: set[str] = set()
        for method in self.methods:
            row = method_table.get(method)
            experts = self.experts if row.uses_expert else [None]
            betas = self.beta_schedules if row.beta_axis else [None]
            cells = self.degrade if row.uses_expert else [None]
            for env, expert_, cell, beta, seed in itertools.product(
                    self.envs, experts, cells, betas, self.seed_list):
                expert = expert_
                if cell is not None and cell[0] == "mismatch":
                    expert = degradations.mismatch_expert(cell[1])
                p = TrialPoint(
                    sweep=self.name, scale=self.scale, method=method, env=env,
                    expert=expert, beta_schedule=beta, degrade=cell,
                    beta_kwargs=dict(self.beta_kwargs.get(beta or "", {})),
                    seed=seed, steps=self.steps,
                    eval_interval=self.eval_interval,
                    eval_episodes=self.eval_episodes,
                    steps_per_iteration=self.steps_per_iteration,
                    max_skip=self.max_skip, overrides=dict(self.overrides),
                    beta_horizon=self.beta_horizon,
                    seeds_per_trial=1 if method in (self.single_seed_methods or ())
                    else getattr(self, "seeds_per_trial", 1))
                if p.name not in seen:
                    seen.add(p.name)
                    out.append(p)
        # Seed-major order (Tune starts trials in this order): a sweep stopped part-way has
        # every method on its first seeds rather than every seed of its first method; within
        # a seed, the first env's and then the first expert's trials (and the expert-free
        # ones) come first, so the headline comparison (every method on the first env with
        # the first expert) completes first; then the grid's own order (the sort is stable).
        if not include_skipped:
            out = [p for p in out if p.name not in self.skip]
        seed_rank = {s: i for i, s in enumerate(self.seed_list)}
        env_rank = {e: i for i, e in enumerate(self.envs)}
        expert_rank = {label_of(e): i for i, e in enumerate(self.experts)}
        return sorted(out, key=lambda p: (seed_rank[p.seed], env_rank[p.env],
                                          expert_rank.get(label_of(p.expert), 0)))

    def service_expert_names(self) -> list[str]:
        """Registered experts of this sweep that run as shared services."""
        used = {p.expert for p in self.points() if isinstance(p.expert, str)}
        return [e for e in self.service_experts if e in used]

    def describe(self) -> str:
        """One paragraph: the grid and its size."""
        pts = self.points()
        axes = [f"methods={','.join(self.methods)}",
                f"experts={','.join(label_of(e) for e in self.experts) or '-'}",
                f"envs={','.join(label_of(e) for e in self.envs)}"]
        if self.degrade != [None]:
            axes.append("degrade=" + ",".join("none" if c is None or c[0] == "none"
                                              else f"{c[0]}{c[1]:g}" for c in self.degrade))
        if self.beta_schedules != [None]:
            axes.append(f"beta={','.join(str(b) for b in self.beta_schedules)}")
        skipped = len(self.points(include_skipped=True)) - len(pts)
        done = f" ({skipped} finished earlier, not run again)" if skipped else ""
        return (f"{self.name} [{self.scale}]: {' '.join(axes)} seeds={len(self.seed_list)} "
                f"steps={self.steps} -> {len(pts)} trials{done}")


# ------------------------------------------------------------------------- validation

def is_int(x: Any) -> bool:
    """An int that is not a bool."""
    return isinstance(x, int) and not isinstance(x, bool)


def _check_positive_int(name: str, value: Any, where: str) -> None:
    if not is_int(value) or value <= 0:
        raise SweepError(f"{where}: {name} must be a positive integer, got {value!r}")


def validate(spec: SweepSpec) -> None:
    """Raise :class:`SweepError` (one line) unless ``spec`` is runnable."""
    where = f"sweep {spec.name!r}"
    if not isinstance(spec.name, str) or not spec.name or "/" in spec.name:
        raise SweepError(f"sweep name must be a non-empty string without '/', got {spec.name!r}")
    for axis in ("methods", "envs"):
        values = getattr(spec, axis)
        if not isinstance(values, list | tuple) or not values:
            raise SweepError(f"{where}: {axis} must be a non-empty list, got {values!r}")
    for m in spec.methods:
        if m not in method_table.METHODS:
            raise SweepError(f"{where}: unknown method {m!r}; known: {', '.join(method_table.names())}")
    if not isinstance(spec.experts, list | tuple):
        raise SweepError(f"{where}: experts must be a list, got {spec.experts!r}")
    if any(m in method_table.expert_methods() for m in spec.methods) and not spec.experts:
        needs = sorted(set(spec.methods) & method_table.expert_methods())
        raise SweepError(f"{where}: methods {', '.join(needs)} need an expert; experts is empty")
    if not isinstance(getattr(spec, "in_paper", True), bool):  # a spec saved before the field
        raise SweepError(f"{where}: in_paper must be true or false, got {spec.in_paper!r}")
    for env in spec.envs:
        _check_env(env, where)
    for expert in spec.experts:
        _check_expert(expert, where)
    if not isinstance(spec.beta_schedules, list | tuple) or not spec.beta_schedules:
        raise SweepError(f"{where}: beta_schedules must be a non-empty list (use [null] for the "
                         f"method default)")
    for b in spec.beta_schedules:
        if b is not None and b not in SCHEDULES:
            raise SweepError(f"{where}: unknown beta schedule {b!r}; known: "
                             f"{', '.join(SCHEDULES)} (or null for the method default)")
    if not isinstance(spec.beta_kwargs, dict) or not all(
            isinstance(v, dict) for v in spec.beta_kwargs.values()):
        raise SweepError(f"{where}: beta_kwargs must map a schedule to a dict of parameters")
    for b in spec.beta_kwargs:
        if b not in SCHEDULES:
            raise SweepError(f"{where}: beta_kwargs names unknown schedule {b!r}")
    if is_int(spec.seeds):
        _check_positive_int("seeds", spec.seeds, where)
    elif not (isinstance(spec.seeds, list | tuple) and spec.seeds
              and all(is_int(s) and s >= 0 for s in spec.seeds)
              and len(set(spec.seeds)) == len(spec.seeds)):
        raise SweepError(f"{where}: seeds must be a positive integer (a count) or a list of "
                         f"distinct non-negative integers, got {spec.seeds!r}")
    for name in ("steps", "eval_interval", "eval_episodes", "steps_per_iteration",
                 "checkpoint_every", "service_replicas", "seeds_per_trial"):
        _check_positive_int(name, getattr(spec, name), where)
    for name in ("held_out_episodes", "skipmap_episodes"):
        value = getattr(spec, name)
        if not (is_int(value) and value >= 0):
            raise SweepError(f"{where}: {name} must be a non-negative integer, got {value!r}")
    if spec.max_skip is not None:
        _check_positive_int("max_skip", spec.max_skip, where)
    if spec.beta_horizon is not None:
        _check_positive_int("beta_horizon", spec.beta_horizon, where)
    for b, kwargs in spec.beta_kwargs.items():
        _check_schedule_kwargs(b, kwargs, where)
    if not is_int(spec.max_failures) or spec.max_failures < -1:
        raise SweepError(f"{where}: max_failures must be an integer >= -1, got "
                         f"{spec.max_failures!r}")
    for name in ("service_num_cpus", "gpus_per_trial"):
        value = getattr(spec, name)
        if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
            raise SweepError(f"{where}: {name} must be a number >= 0, got {value!r}")
    if not isinstance(spec.overrides, dict):
        raise SweepError(f"{where}: overrides must be a dict, got {spec.overrides!r}")
    if spec.threshold is not None and not (isinstance(spec.threshold, int | float)
                                           and math.isfinite(spec.threshold)):
        raise SweepError(f"{where}: threshold must be a number, got {spec.threshold!r}")
    _check_degrade(spec, where)
    if not (isinstance(spec.skip, tuple) and all(isinstance(n, str) for n in spec.skip)):
        raise SweepError(f"{where}: skip must be a tuple of trial names, got {spec.skip!r}")
    for axis in (spec.plot.panels, spec.plot.lines):
        for k in axis:
            if k not in GROUP_KEYS:
                raise SweepError(f"{where}: plot groups by {k!r}; known: {', '.join(GROUP_KEYS)}")


def _check_degrade(spec: SweepSpec, where: str) -> None:
    """Each cell of the degradation axis is None or a known ``(kind, sigma)``; a ``mismatch``
    cell replaces the MPC, so it needs the expert axis to be ``[mpc]``."""
    if not isinstance(spec.degrade, list | tuple) or not spec.degrade:
        raise SweepError(f"{where}: degrade must be a non-empty list of cells, got {spec.degrade!r}")
    for cell in spec.degrade:
        if cell is None:
            continue
        if not (isinstance(cell, tuple) and len(cell) == 2):
            raise SweepError(f"{where}: a degrade cell must be (kind, sigma), got {cell!r}")
        try:
            degradations.check(*cell)
        except ValueError as exc:
            raise SweepError(f"{where}: {exc}") from None
        if cell[0] != "none" and cell[1] == degradations.CLEAN_LEVEL[cell[0]]:
            raise SweepError(f"{where}: degrade cell {cell[0]} at sigma {cell[1]:g} is the clean "
                             f"expert; list it as the cell none ({{kind: none}} in YAML)")
        if cell[0] == "mismatch" and (list(spec.envs), list(spec.experts)) != (["cartpole"], ["mpc"]):
            raise SweepError(f"{where}: a mismatch cell swaps CartPole's MPC for a mismatched one; "
                             f"it needs envs [cartpole] and experts [mpc], got {spec.envs!r} "
                             f"and {spec.experts!r}")
    if len(set(spec.degrade)) != len(spec.degrade):
        raise SweepError(f"{where}: degrade lists a cell twice: {spec.degrade!r}")


def _check_schedule_kwargs(schedule: str, kwargs: dict[str, Any], where: str) -> None:
    """The schedule takes these parameters and gives a β in [0, 1] (floor included)."""
    try:
        betas = [SCHEDULES[schedule](t, 100, **kwargs) for t in (0, 50, 100)]
    except (TypeError, ValueError, ZeroDivisionError) as exc:
        raise SweepError(f"{where}: beta_kwargs of {schedule!r}: {exc}") from None
    if not all(isinstance(b, int | float) and 0.0 <= b <= 1.0 for b in betas) or \
            not 0.0 <= kwargs.get("floor", 0.0) <= 1.0:
        raise SweepError(f"{where}: beta_kwargs of {schedule!r} give a beta outside [0, 1]: "
                         f"{kwargs!r}")


def _check_env(env: Any, where: str) -> None:
    if isinstance(env, str):
        from tte.envs import env_id  # light: gymnasium only

        try:
            env_id(env)
        except ValueError as exc:
            raise SweepError(f"{where}: {exc}") from None
    elif not callable(env):
        raise SweepError(f"{where}: env must be a name, a gymnasium id or a factory, got {env!r}")


def _check_expert(expert: Any, where: str) -> None:
    if isinstance(expert, str):
        from tte.experts import names  # light: a lazy registry

        if expert not in names():
            raise SweepError(f"{where}: unknown expert {expert!r}; known: {', '.join(names())}")
    elif not (callable(expert) or hasattr(expert, "act")):
        raise SweepError(f"{where}: expert must be a name, an object with act() or a zero-arg "
                         f"factory, got {expert!r}")
