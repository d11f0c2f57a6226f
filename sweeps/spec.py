"""Sweep specifications: a grid of method × expert × env × β schedule × seed.

A :class:`SweepSpec` is built in Python (``run_custom``) or loaded from a YAML definition
(``sweeps/<name>.yaml``, see :func:`load`).  ``spec.points()`` expands it into one
:class:`TrialPoint` per Tune trial.  Axes only multiply where they matter: methods that
use no expert (``td3``, ``temporl``) run once per env and seed whatever the expert axis
holds, and the β axis only applies to methods that use the expert.

This module is light (no Ray, no torch): the CLI validates a sweep before anything starts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

# The learner's vocabulary (docs/interfaces.md); tests check it against tte.algorithms.
METHODS: tuple[str, ...] = ("ours", "ours_o", "temporl", "td3", "dagger")
EXPERT_METHODS: frozenset[str] = frozenset({"ours", "ours_o", "dagger"})
BETA_METHODS: frozenset[str] = frozenset({"ours", "ours_o"})
BETA_SCHEDULES: tuple[str, ...] = ("paper", "constant", "linear", "exponential", "sinusoidal")
# Experts that are expensive to build/query: served once per cluster (platform/services.py).
SERVICE_EXPERTS: tuple[str, ...] = ("mpc", "mpc_mismatched")
METHOD_LABELS: dict[str, str] = {
    "ours": "Ours", "ours_o": "Ours_O", "temporl": "TempoRL", "td3": "TD3", "dagger": "DAgger",
}
DEFINITIONS_DIR = Path(__file__).resolve().parent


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
    steps: int  # real env steps T
    eval_interval: int
    eval_episodes: int
    steps_per_iteration: int
    max_skip: int | None = None
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def env_name(self) -> str:
        return label_of(self.env)

    @property
    def expert_name(self) -> str:
        return label_of(self.expert)

    @property
    def name(self) -> str:
        """``method-expert-env[-beta]-s<seed>``: the trial's name in Tune and MLflow."""
        parts = [self.method]
        if self.expert is not None:
            parts.append(self.expert_name)
        parts.append(self.env_name)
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
        return out


@dataclass
class PlotSpec:
    """How ``tte plot`` groups runs: one panel per value of ``panels``, one line per ``lines``."""

    panels: list[str] = field(default_factory=lambda: ["env", "expert"])
    lines: list[str] = field(default_factory=lambda: ["method", "beta_schedule"])
    labels: dict[str, str] = field(default_factory=dict)  # line key ("ours/mpc_mismatched") -> label


GROUP_KEYS = ("method", "env", "expert", "beta_schedule")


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
    eval_interval: int = 5000
    eval_episodes: int = 5
    steps_per_iteration: int = 1000
    max_skip: int | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    checkpoint_every: int = 10  # iterations between checkpoints (and one at the end)
    max_failures: int = 3  # retries of a crashed trial from its last checkpoint
    service_experts: list[str] = field(default_factory=lambda: list(SERVICE_EXPERTS))
    service_replicas: int = 1
    service_num_cpus: float = 1.0
    threshold: float | None = None  # "solved" return for steps-to-threshold
    description: str = ""
    plot: PlotSpec = field(default_factory=PlotSpec)
    skip: tuple[str, ...] = ()  # trial names that finished earlier (the archive): not run

    def __post_init__(self) -> None:
        validate(self)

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
            experts = self.experts if method in EXPERT_METHODS else [None]
            betas = self.beta_schedules if method in BETA_METHODS else [None]
            for env in self.envs:
                for expert in experts:
                    for beta in betas:
                        for seed in self.seed_list:
                            p = TrialPoint(
                                sweep=self.name, scale=self.scale, method=method, env=env,
                                expert=expert, beta_schedule=beta,
                                beta_kwargs=dict(self.beta_kwargs.get(beta or "", {})),
                                seed=seed, steps=self.steps,
                                eval_interval=self.eval_interval,
                                eval_episodes=self.eval_episodes,
                                steps_per_iteration=self.steps_per_iteration,
                                max_skip=self.max_skip, overrides=dict(self.overrides))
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
        if self.beta_schedules != [None]:
            axes.append(f"beta={','.join(str(b) for b in self.beta_schedules)}")
        skipped = len(self.points(include_skipped=True)) - len(pts)
        done = f" ({skipped} finished earlier, not run again)" if skipped else ""
        return (f"{self.name} [{self.scale}]: {' '.join(axes)} seeds={len(self.seed_list)} "
                f"steps={self.steps} -> {len(pts)} trials{done}")


# ------------------------------------------------------------------------- validation

def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _check_positive_int(name: str, value: Any, where: str) -> None:
    if not _is_int(value) or value <= 0:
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
        if m not in METHODS:
            raise SweepError(f"{where}: unknown method {m!r}; known: {', '.join(METHODS)}")
    if not isinstance(spec.experts, list | tuple):
        raise SweepError(f"{where}: experts must be a list, got {spec.experts!r}")
    if any(m in EXPERT_METHODS for m in spec.methods) and not spec.experts:
        needs = sorted(set(spec.methods) & EXPERT_METHODS)
        raise SweepError(f"{where}: methods {', '.join(needs)} need an expert; experts is empty")
    for env in spec.envs:
        _check_env(env, where)
    for expert in spec.experts:
        _check_expert(expert, where)
    if not isinstance(spec.beta_schedules, list | tuple) or not spec.beta_schedules:
        raise SweepError(f"{where}: beta_schedules must be a non-empty list (use [null] for the "
                         f"method default)")
    for b in spec.beta_schedules:
        if b is not None and b not in BETA_SCHEDULES:
            raise SweepError(f"{where}: unknown beta schedule {b!r}; known: "
                             f"{', '.join(BETA_SCHEDULES)} (or null for the method default)")
    if not isinstance(spec.beta_kwargs, dict) or not all(
            isinstance(v, dict) for v in spec.beta_kwargs.values()):
        raise SweepError(f"{where}: beta_kwargs must map a schedule to a dict of parameters")
    for b in spec.beta_kwargs:
        if b not in BETA_SCHEDULES:
            raise SweepError(f"{where}: beta_kwargs names unknown schedule {b!r}")
    if _is_int(spec.seeds):
        _check_positive_int("seeds", spec.seeds, where)
    elif not (isinstance(spec.seeds, list | tuple) and spec.seeds
              and all(_is_int(s) and s >= 0 for s in spec.seeds)
              and len(set(spec.seeds)) == len(spec.seeds)):
        raise SweepError(f"{where}: seeds must be a positive integer (a count) or a list of "
                         f"distinct non-negative integers, got {spec.seeds!r}")
    for name in ("steps", "eval_interval", "eval_episodes", "steps_per_iteration",
                 "checkpoint_every", "service_replicas"):
        _check_positive_int(name, getattr(spec, name), where)
    if spec.max_skip is not None:
        _check_positive_int("max_skip", spec.max_skip, where)
    if not _is_int(spec.max_failures) or spec.max_failures < -1:
        raise SweepError(f"{where}: max_failures must be an integer >= -1, got "
                         f"{spec.max_failures!r}")
    if not isinstance(spec.service_num_cpus, int | float) or spec.service_num_cpus < 0:
        raise SweepError(f"{where}: service_num_cpus must be a number >= 0")
    if not isinstance(spec.overrides, dict):
        raise SweepError(f"{where}: overrides must be a dict, got {spec.overrides!r}")
    if spec.threshold is not None and not (isinstance(spec.threshold, int | float)
                                           and math.isfinite(spec.threshold)):
        raise SweepError(f"{where}: threshold must be a number, got {spec.threshold!r}")
    if not (isinstance(spec.skip, tuple) and all(isinstance(n, str) for n in spec.skip)):
        raise SweepError(f"{where}: skip must be a tuple of trial names, got {spec.skip!r}")
    for axis in (spec.plot.panels, spec.plot.lines):
        for k in axis:
            if k not in GROUP_KEYS:
                raise SweepError(f"{where}: plot groups by {k!r}; known: {', '.join(GROUP_KEYS)}")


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


# --------------------------------------------------------------------------- loading

_TOP_KEYS = {"name", "description", "grid", "seeds", "threshold", "scales", "beta_kwargs",
             "plot", "service", "max_failures", "max_skip"}
_GRID_KEYS = {"method", "expert", "env", "beta_schedule"}
_SCALE_KEYS = {"steps", "seeds", "eval_interval", "eval_episodes", "steps_per_iteration",
               "checkpoint_every", "max_skip", "overrides"}
_SERVICE_KEYS = {"experts", "replicas", "num_cpus"}
_PLOT_KEYS = {"panels", "lines", "labels"}


def names() -> list[str]:
    """The built-in sweeps (``sweeps/*.yaml``)."""
    return sorted(p.stem for p in DEFINITIONS_DIR.glob("*.yaml"))


def definition_path(name: str) -> Path:
    """``cartpole`` -> the packaged YAML; a path to a ``.yaml`` file is used as is."""
    if name.endswith((".yaml", ".yml")):
        path = Path(name)
        if not path.is_file():
            raise SweepError(f"sweep definition {name!r} does not exist")
        return path
    path = DEFINITIONS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise SweepError(f"unknown sweep {name!r}; known: {', '.join(names())} "
                         f"(or a path to a .yaml definition)")
    return path


def read_definition(name: str) -> dict[str, Any]:
    """The raw (checked) mapping of a YAML sweep definition."""
    path = definition_path(name)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise SweepError(f"{path.name}: not valid YAML{at}") from None
    where = path.name
    if not isinstance(raw, dict):
        raise SweepError(f"{where}: a sweep definition must be a mapping")
    _check_keys(raw, _TOP_KEYS, where)
    for key in ("grid", "scales"):
        if not isinstance(raw.get(key), dict):
            raise SweepError(f"{where}: '{key}' must be a mapping")
    _check_keys(raw["grid"], _GRID_KEYS, f"{where}: grid")
    for key in ("method", "env"):
        if key not in raw["grid"]:
            raise SweepError(f"{where}: grid needs '{key}'")
    for key, values in raw["grid"].items():
        if not isinstance(values, list):
            raise SweepError(f"{where}: grid.{key} must be a list, got {values!r}")
        if key != "beta_schedule" and not all(isinstance(v, str) for v in values):
            raise SweepError(f"{where}: grid.{key} must be a list of names, got {values!r}")
    for scale, body in raw["scales"].items():
        if not isinstance(body, dict):
            raise SweepError(f"{where}: scale {scale!r} must be a mapping")
        _check_keys(body, _SCALE_KEYS, f"{where}: scale {scale!r}")
        if "steps" not in body:
            raise SweepError(f"{where}: scale {scale!r} needs 'steps'")
    for key, allowed in (("service", _SERVICE_KEYS), ("plot", _PLOT_KEYS)):
        if key in raw:
            if not isinstance(raw[key], dict):
                raise SweepError(f"{where}: '{key}' must be a mapping")
            _check_keys(raw[key], allowed, f"{where}: {key}")
    if "name" in raw and raw["name"] != path.stem:
        raise SweepError(f"{where}: name {raw['name']!r} differs from the file name {path.stem!r}")
    return raw


def _check_keys(mapping: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(map(str, mapping)) - allowed)
    if unknown:
        raise SweepError(f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}")


def scales(name: str) -> list[str]:
    """The scales a sweep defines (``paper``, ``smoke``, ...)."""
    return list(read_definition(name)["scales"])


def load(name: str, scale: str = "smoke", seeds: int | None = None,
         steps: int | None = None) -> SweepSpec:
    """The :class:`SweepSpec` of a built-in sweep (or a YAML path) at ``scale``.

    ``seeds`` (a count) and ``steps`` (real env steps) override the scale's values.
    Raises :class:`SweepError` with one line on any problem.
    """
    raw = read_definition(name)
    path = definition_path(name)
    if scale not in raw["scales"]:
        raise SweepError(f"sweep {path.stem!r} has no scale {scale!r}; known: "
                         f"{', '.join(raw['scales'])}")
    for label, value in (("seeds", seeds), ("steps", steps)):
        if value is not None and (not _is_int(value) or value <= 0):
            raise SweepError(f"{label} must be a positive integer, got {value!r}")
    body = raw["scales"][scale]
    grid = raw["grid"]
    service = raw.get("service", {})
    plot = raw.get("plot", {})
    steps_ = steps if steps is not None else body["steps"]
    eval_interval = body.get("eval_interval", 5000)
    if steps is not None and _is_int(eval_interval):
        eval_interval = min(eval_interval, steps)
    kwargs: dict[str, Any] = dict(
        name=path.stem, scale=scale, methods=list(grid["method"]), envs=list(grid["env"]),
        experts=list(grid.get("expert", [])),
        beta_schedules=list(grid.get("beta_schedule", [None])),
        beta_kwargs=raw.get("beta_kwargs", {}) or {},
        seeds=seeds if seeds is not None else body.get("seeds", raw.get("seeds", 10)),
        steps=steps_, eval_interval=eval_interval,
        eval_episodes=body.get("eval_episodes", 5),
        steps_per_iteration=body.get("steps_per_iteration", 1000),
        checkpoint_every=body.get("checkpoint_every", 10),
        max_skip=body.get("max_skip", raw.get("max_skip")),
        overrides=body.get("overrides", {}) or {},
        max_failures=raw.get("max_failures", 3),
        service_experts=list(service.get("experts", SERVICE_EXPERTS)),
        service_replicas=service.get("replicas", 1),
        service_num_cpus=service.get("num_cpus", 1.0),
        threshold=raw.get("threshold"), description=str(raw.get("description", "")).strip(),
        plot=PlotSpec(panels=list(plot.get("panels", ["env", "expert"])),
                      lines=list(plot.get("lines", ["method", "beta_schedule"])),
                      labels=dict(plot.get("labels", {}))),
    )
    return SweepSpec(**kwargs)


def custom(name: str, env: Any | Sequence[Any], expert: Any | Sequence[Any] | None = None,
           methods: Sequence[str] = ("ours", "td3"), seeds: int | Sequence[int] = 3,
           steps: int = 50_000, **kwargs: Any) -> SweepSpec:
    """A :class:`SweepSpec` for your own env(s) and expert(s) (see ``tte.sweeps.run_custom``)."""
    envs = list(env) if isinstance(env, list | tuple) else [env]
    if expert is None:
        experts: list[Any] = []
    else:
        experts = list(expert) if isinstance(expert, list | tuple) else [expert]
    if not isinstance(methods, list | tuple):
        raise SweepError(f"sweep {name!r}: methods must be a list, got {methods!r}")
    kwargs.setdefault("eval_interval", max(1, min(5000, steps // 10)))
    return SweepSpec(name=name, methods=list(methods), envs=envs, experts=experts,
                     seeds=list(seeds) if isinstance(seeds, list | tuple) else seeds,
                     steps=steps, **kwargs)

