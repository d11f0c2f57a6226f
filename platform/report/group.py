"""Grouping a sweep's trials: figure panels, the lines in a panel and their labels, the
β schedule a trial ran, the return threshold of an env, and the trials of another sweep
that ran one of this sweep's settings (``tte plot --include``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

from tte.algorithms import methods
from tte.platform.report.data import RunData, SweepData
from tte.sweeps.spec import LEARNER_OPTIONS

DEFAULT_THRESHOLDS = {"cartpole": 500.0, "lunarlander": 200.0}  # by env prefix


def ran_beta_schedule(run: RunData) -> str:
    """The β schedule a trial ran: its own, or for ``default`` its method's (``none`` if none)."""
    schedule = run.get("beta_schedule")
    if schedule not in ("default", "none"):
        return schedule
    row = methods.METHODS.get(run.get("method"))
    return row.beta_schedule if row is not None and row.uses_expert else "none"


#: trial params that may differ between trials that are otherwise the same experiment
#: (``seeds_per_trial``: a seed trained in a seed pack is the seed trained alone)
_NOT_THE_SETTING = ("sweep", "seed", "beta_schedule", "seeds_per_trial")


def _setting(run: RunData, lines: Sequence[str] = ()) -> tuple:
    """Every param but the sweep, seed, β schedule, seed pack and the keys ``lines`` draws
    apart (with the overrides that set them)."""
    ignored = {*_NOT_THE_SETTING, *lines, *(f"override.{k}" for k in lines)}
    return tuple(sorted((k, v) for k, v in run.params.items() if k not in ignored))


def include_trials(data: SweepData, other: SweepData) -> list[RunData]:
    """Add to ``data`` the trials of ``other`` that ran one of ``data``'s settings (every
    param but the sweep, seed and β schedule: method, expert, env, budget, evaluation,
    overrides) but for the keys ``data`` draws its lines by; returns them as ``other`` has
    them (their origin there: tracked or archive).

    E.g. the paper schedule is Ours in the ``cartpole`` sweep, so ``tte plot beta --include
    cartpole`` draws it beside the other schedules without running it twice, and ``tte plot
    ablation --include cartpole`` draws Ours with the skip critic (cartpole's) beside Ours
    with a separate critic (lines by ``actor_critic``). Where ``data`` names its schedules,
    every ``default`` one is written out (``paper`` for Ours), its own and the added; a trial
    ``data`` already has (same β schedule and seed) is not added twice.
    """
    lines = [k for k in data.lines if k != "method"]
    settings = {_setting(r, lines) for r in data.runs}
    have = {(_setting(r), r.get("seed"), ran_beta_schedule(r)) for r in data.runs}
    named = any(r.get("beta_schedule") not in ("default", "none") for r in data.runs)
    added = [r for r in other.runs if _setting(r, lines) in settings
             and (_setting(r), r.get("seed"), ran_beta_schedule(r)) not in have]
    data.runs.extend(replace(r, origin="included") for r in added)
    if named:
        data.runs = [replace(r, params={**r.params, "beta_schedule": ran_beta_schedule(r)})
                     if r.get("beta_schedule") == "default" else r for r in data.runs]
    return added


def distinguishing_keys(runs: Sequence[RunData], keys: Sequence[str]) -> list[str]:
    """``keys`` without those every trial shares (one expert throughout, one β schedule),
    ``method`` always kept: labels name only what tells the lines apart."""
    def varies(key: str) -> bool:
        values = {ran_beta_schedule(r) if key == "beta_schedule" else r.get(key) for r in runs}
        return len(values - {"none", "default"}) > 1

    return [k for k in keys if k == "method" or varies(k)]


def threshold_for(data: SweepData, env: str) -> float | None:
    """The sweep's return threshold, else the default of ``env``'s family (None: none)."""
    if data.threshold is not None:
        return float(data.threshold)
    for prefix, value in DEFAULT_THRESHOLDS.items():
        if env.startswith(prefix):
            return value
    return None


def _key(run: RunData, keys: Sequence[str]) -> tuple[str, ...]:
    return tuple(run.get(k) for k in keys)


#: line keys whose values are bare numbers, and the name a label gives them
#: (``Ours (sample_chunk=8)``, ``IBRL (σ=0.5)``)
NAMED_VALUES = {"sample_chunk": "sample_chunk", "degrade_sigma": "σ"}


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
    extras = [f"{NAMED_VALUES[k]}={p}" if k in NAMED_VALUES else p
              for k, p in zip(keys, [run.get(k) for k in keys], strict=True)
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


def sort_key(run: RunData) -> tuple:
    """Methods in the method table's order, then expert and β schedule."""
    return (methods.order(run.get("method")), run.get("expert"), run.get("beta_schedule"))


def lines_of(runs: Sequence[RunData], keys: Sequence[str], labels: Mapping[str, str],
             method_labels: Mapping[str, str]) -> dict[str, list[RunData]]:
    """Runs per line label, methods in the paper's order.  Trials of one label that ran other
    learner options (``LEARNER_OPTIONS``: the critic layout, β horizon and floor, ...) or
    overrode other learner settings (``--override``) are never pooled: each set gets its own
    line, labelled by the options that differ (``default``: not overridden).  Where
    ``runs`` hold trials of the current learner, every line of the earlier learner's trials
    says so (``[earlier learner]``), also a line that has no current trial beside it."""
    out: dict[str, list[RunData]] = {}
    for r in sorted(runs, key=sort_key):
        out.setdefault(line_label(r, keys, labels, method_labels), []).append(r)
    current = any(_options(r) != _UNRECORDED for r in runs)
    split: dict[str, list[RunData]] = {}
    for label, rs in out.items():
        if len({_options(r) for r in rs}) == 1 and len({_overridden(r) for r in rs}) == 1:
            earlier = current and _options(rs[0]) == _UNRECORDED
            split[f"{label} [earlier learner]" if earlier else label] = rs
            continue
        recorded = [_settings_of(r) for r in rs if _options(r) != _UNRECORDED]
        differ = [k for k in dict.fromkeys(k for o in recorded for k in o)
                  if len({o.get(k, "default") for o in recorded}) > 1]
        for r in sorted(rs, key=lambda r: _options(r) == _UNRECORDED):  # the current first
            if _options(r) == _UNRECORDED:
                name = f"{label} [earlier learner]" if current else label
            else:
                o = _settings_of(r)
                shown = ", ".join(f"{k}={o.get(k, 'default')}" for k in differ)
                name = f"{label} [{shown}]" if differ else label
            split.setdefault(name, []).append(r)
    return split


_UNRECORDED = ("none",) * len(LEARNER_OPTIONS)  # a trial archived before options were recorded


def options_recorded(run: RunData) -> bool:
    """The trial's record holds the learner options it ran (a later learner than the first)."""
    return _options(run) != _UNRECORDED


def _options(run: RunData) -> tuple[str, ...]:
    return tuple(run.get(k) for k in LEARNER_OPTIONS)


def _overridden(run: RunData) -> tuple[tuple[str, str], ...]:
    """The learner settings outside ``LEARNER_OPTIONS`` that the trial overrode, sorted."""
    return tuple(sorted((k.removeprefix("override."), v) for k, v in run.params.items()
                        if k.startswith("override.") and k.removeprefix("override.") not in LEARNER_OPTIONS))


def _settings_of(run: RunData) -> dict[str, str]:
    """The trial's learner options and its other overridden settings, by name."""
    return dict(zip(LEARNER_OPTIONS, _options(run), strict=True)) | dict(_overridden(run))
