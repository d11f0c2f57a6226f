"""The YAML sweep definitions (``sweeps/<name>.yaml``): reading, checking, and turning one
scale of a definition into a :class:`~tte.sweeps.spec.SweepSpec`.

Light (no Ray, no torch), like :mod:`tte.sweeps.spec`: the CLI checks a definition before
anything starts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from tte.algorithms.defaults import TABLE2
from tte.sweeps.spec import SERVICE_EXPERTS, PlotSpec, SweepError, SweepSpec, is_int

DEFINITIONS_DIR = Path(__file__).resolve().parent

_TOP_KEYS = {"name", "description", "grid", "seeds", "threshold", "scales", "beta_kwargs",
             "plot", "service", "max_failures", "max_skip", "beta_horizon", "in_paper"}
_GRID_KEYS = {"method", "expert", "env", "beta_schedule", "degrade"}
_CELL_KEYS = {"kind", "sigma"}
_SCALE_KEYS = {"steps", "seeds", "eval_interval", "eval_episodes", "steps_per_iteration",
               "checkpoint_every", "max_skip", "overrides", "beta_horizon", "seeds_per_trial",
               "methods", "held_out_episodes", "skipmap_episodes"}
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
        if key == "degrade":
            continue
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


def scale_methods(methods: list[str], body: dict[str, Any], where: str) -> list[str]:
    """The grid's methods, or the subset a scale's ``methods:`` names (in the grid's order)."""
    subset = body.get("methods")
    if subset is None:
        return list(methods)
    if not isinstance(subset, list) or not subset or not set(subset) <= set(methods):
        raise SweepError(f"{where}: a scale's methods must be a non-empty subset of grid.method "
                         f"{methods!r}, got {subset!r}")
    return [m for m in methods if m in subset]


def degrade_cells(cells: list | None, where: str) -> list[tuple[str, float] | None]:
    """``grid.degrade`` (``[{kind: bias, sigma: 0.25}, ...]``) as ``(kind, sigma)`` cells;
    absent: ``[None]``, no degradation axis.  The cells' values are checked by the spec."""
    if cells is None:
        return [None]
    out: list[tuple[str, float] | None] = []
    for cell in cells:
        if not isinstance(cell, dict) or "kind" not in cell:
            raise SweepError(f"{where}: a grid.degrade cell must be a mapping with 'kind' "
                             f"(and 'sigma'), got {cell!r}")
        _check_keys(cell, _CELL_KEYS, f"{where}: grid.degrade cell")
        if cell["kind"] != "none" and "sigma" not in cell:
            raise SweepError(f"{where}: grid.degrade {cell['kind']!r} needs its sigma")
        sigma = cell.get("sigma", 0.0)
        if isinstance(sigma, bool) or not isinstance(sigma, int | float):
            raise SweepError(f"{where}: grid.degrade {cell['kind']!r}: sigma must be a number "
                             f">= 0, got {sigma!r}")
        out.append((str(cell["kind"]), float(sigma)))
    return out


def parse_cells(text: str) -> list[tuple[str, float] | None]:
    """A command line's degradation cells, ``"none, bias:0.25, mismatch:0.3"`` ->
    ``[("none", 0.0), ("bias", 0.25), ("mismatch", 0.3)]`` (``kind`` or ``kind:sigma``, as
    ``grid.degrade`` in YAML); their values are checked by the spec."""
    cells: list[dict[str, Any]] = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        kind, sep, sigma = (s.strip() for s in item.partition(":"))
        cell: dict[str, Any] = {"kind": kind}
        if sep:
            try:
                cell["sigma"] = float(sigma)
            except ValueError:
                raise SweepError(f"--cells {item!r}: sigma must be a number") from None
        elif kind != "none":
            raise SweepError(f"--cells {item!r}: give the level as {kind}:SIGMA")
        cells.append(cell)
    if not cells:
        raise SweepError("--cells: name at least one cell, e.g. none,bias:0.25")
    return degrade_cells(cells, "--cells")


def scales(name: str) -> list[str]:
    """The scales a sweep defines (``paper``, ``smoke``, ...)."""
    return list(read_definition(name)["scales"])


def load(name: str, scale: str = "smoke", seeds: int | None = None,
         steps: int | None = None, seeds_per_trial: int | None = None) -> SweepSpec:
    """The :class:`SweepSpec` of a built-in sweep (or a YAML path) at ``scale``.

    ``seeds`` (a count), ``steps`` (real env steps) and ``seeds_per_trial`` (the seed
    packs, :mod:`tte.sweeps.packs`) override the scale's values.
    Raises :class:`SweepError` with one line on any problem.
    """
    raw = read_definition(name)
    path = definition_path(name)
    if scale not in raw["scales"]:
        raise SweepError(f"sweep {path.stem!r} has no scale {scale!r}; known: "
                         f"{', '.join(raw['scales'])}")
    for label, value in (("seeds", seeds), ("steps", steps),
                         ("seeds_per_trial", seeds_per_trial)):
        if value is not None and (not is_int(value) or value <= 0):
            raise SweepError(f"{label} must be a positive integer, got {value!r}")
    body = raw["scales"][scale]
    grid = raw["grid"]
    degrade = degrade_cells(raw["grid"].get("degrade"), path.name)
    service = raw.get("service", {})
    plot = raw.get("plot", {})
    steps_ = steps if steps is not None else body["steps"]
    eval_interval = body.get("eval_interval", TABLE2.eval_interval)
    if steps is not None and is_int(eval_interval):
        eval_interval = min(eval_interval, steps)
    kwargs: dict[str, Any] = dict(
        name=path.stem, scale=scale, methods=scale_methods(grid["method"], body, path.name),
        envs=list(grid["env"]),
        experts=list(grid.get("expert", [])),
        beta_schedules=list(grid.get("beta_schedule", [None])), degrade=degrade,
        beta_kwargs=raw.get("beta_kwargs", {}) or {},
        seeds=seeds if seeds is not None else body.get("seeds", raw.get("seeds", 10)),
        steps=steps_, eval_interval=eval_interval,
        eval_episodes=body.get("eval_episodes", TABLE2.eval_episodes),
        steps_per_iteration=body.get("steps_per_iteration", TABLE2.steps_per_iteration),
        checkpoint_every=body.get("checkpoint_every", 10),
        held_out_episodes=body.get("held_out_episodes", 0),
        skipmap_episodes=body.get("skipmap_episodes", 0),
        seeds_per_trial=seeds_per_trial if seeds_per_trial is not None
        else body.get("seeds_per_trial", 1),
        max_skip=body.get("max_skip", raw.get("max_skip")),
        beta_horizon=body.get("beta_horizon", raw.get("beta_horizon")),
        overrides=body.get("overrides", {}) or {},
        max_failures=raw.get("max_failures", 3),
        service_experts=list(service.get("experts", SERVICE_EXPERTS)),
        service_replicas=service.get("replicas", 1),
        service_num_cpus=service.get("num_cpus", 1.0),
        threshold=raw.get("threshold"), description=str(raw.get("description", "")).strip(),
        in_paper=raw.get("in_paper", True),
        plot=PlotSpec(panels=list(plot.get("panels", ["env", "expert"])),
                      lines=list(plot.get("lines", ["method", "beta_schedule"])),
                      labels=dict(plot.get("labels", {}))),
    )
    return SweepSpec(**kwargs)
