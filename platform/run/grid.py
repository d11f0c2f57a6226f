"""A sweep's grid as Tune sees it: one ``config["tte"]`` per trial (``param_space``), the
experts the trials get, and the params and tags of the sweep's MLflow parent run.

A trial is a grid point, or with ``seeds_per_trial > 1`` a seed pack
(:mod:`tte.sweeps.packs`): its config is its first member's, named after the pack, with
``members`` (each member's seed, trial name and params: those of the single-seed trial
plus ``seeds_per_trial``), which the trainable trains together and the MLflow callback
tracks as one run each.

Expensive experts (``spec.service_experts``: the MPCs) reach trials as a
``ServiceExpertFactory`` of the shared service (:mod:`tte.platform.run.services`); cheap
ones are built inside each trial (``tte.experts.ExpertFactory``).
"""

from __future__ import annotations

import json
from typing import Any

from ray import tune

from tte.algorithms import methods
from tte.sweeps.packs import Pack, describe, pack_size, packs, seeds_label
from tte.sweeps.spec import SweepError, SweepSpec, TrialPoint

SERVICE_TIMEOUT_S = 2.0  # an expert call slower than this falls back to j = 1

PROGRESS_COLUMNS = {
    "tte/real_env_steps": "real steps",
    "tte/eval_return_mean": "eval return",
    "tte/train_return_mean": "train return",
    "tte/expert_fraction": "expert frac",
    "tte/mean_skip_length": "skip len",
    "tte/expert_latency_ms": "expert ms",  # median of the recent calls
    "tte/expert_fallback_rate": "fallbacks",  # share of the recent calls that fell back
    "time_total_s": "time (s)",
}


def expert_for_trial(expert: Any, service_experts: set[str]) -> Any:
    """What a trial gets as ``expert=``: a service client factory, an ExpertFactory or as is."""
    if expert is None or not isinstance(expert, str):
        return expert
    if expert in service_experts:
        from tte.platform.run.services import ServiceExpertFactory

        return ServiceExpertFactory(expert, namespace="tte", timeout_s=SERVICE_TIMEOUT_S)
    from tte.experts import ExpertFactory

    return ExpertFactory(expert)


def point_config(point: TrialPoint, service_experts: set[str]) -> dict[str, Any]:
    """The ``config["tte"]`` of one trial (plain dict; env/expert may be objects)."""
    uses_service = isinstance(point.expert, str) and point.expert in service_experts
    return {
        "name": point.name, "params": point.params(),
        "services": [point.expert] if uses_service else [],
        "method": point.method, "env": point.env,
        "expert": expert_for_trial(point.expert, service_experts),
        "beta_schedule": point.beta_schedule, "beta_kwargs": dict(point.beta_kwargs),
        "seed": point.seed, "steps": point.steps, "beta_horizon": point.horizon,
        "eval_interval": point.eval_interval,
        "eval_episodes": point.eval_episodes, "steps_per_iteration": point.steps_per_iteration,
        "max_skip": point.max_skip, "overrides": dict(point.overrides),
        "degrade": list(point.degrade) if point.degrade else None,
    }


def pack_config(pack: Pack, service_experts: set[str]) -> dict[str, Any]:
    """The ``config["tte"]`` of one trial: :func:`point_config` of a grid point, or of a seed
    pack's first member with the pack's name, seeds label and ``members``."""
    config = point_config(pack.lead, service_experts)
    if not pack.packed:
        return config
    label = seeds_label(pack.seeds)
    return {**config, "name": pack.name, "params": {**config["params"], "seed": label},
            "members": [{"seed": m.seed, "name": m.name, "params": m.params()}
                        for m in pack.members]}


def trial_names(spec: SweepSpec) -> list[str]:
    """The names of ``spec``'s Tune trials (grid points, or seed packs), in start order."""
    return [pack.name for pack in packs(spec)]


def param_space(spec: SweepSpec, order: list[str] | None = None) -> dict[str, Any]:
    """Tune's grid: one :func:`pack_config` per trial, in ``order`` (trial names) if given.

    A restore must pass the original order: Tune matches its placeholders for the objects
    (expert factories) to grid entries by position.
    """
    services = set(spec.service_expert_names())
    trials = packs(spec)
    if order is not None:
        by_name = {t.name: t for t in trials}
        if sorted(by_name) != sorted(order):
            raise SweepError("the saved trial list does not match the saved sweep's grid")
        trials = [by_name[name] for name in order]
    configs = [pack_config(t, services) for t in trials]
    if getattr(spec, "gpus_per_trial", 0) > 0:  # Tune gives each trial a GPU: learn on it
        configs = [{**c, "device": "cuda"} for c in configs]
    return {"tte": tune.grid_search(configs)}


def trial_name(trial: Any) -> str:
    """A trial's name in Tune and MLflow: its grid point's (``ours-mpc-cartpole-s0``)."""
    return trial.config["tte"]["name"]


def trial_dirname(trial: Any) -> str:
    """A trial's directory: its name and Tune's trial id."""
    return f"{trial.config['tte']['name']}_{trial.trial_id}"


def progress_reporter(spec: SweepSpec) -> tune.CLIReporter:
    """Tune's table with the useful ``tte/...`` columns."""
    return tune.CLIReporter(
        metric_columns=dict(PROGRESS_COLUMNS),
        parameter_columns={"tte/params/method": "method", "tte/params/expert": "expert",
                           "tte/params/seed": "seed"},
        max_report_frequency=30, sort_by_metric=False)


def parent_params(spec: SweepSpec) -> dict[str, str]:
    """The MLflow params of the sweep's parent run (``trials``: the grid points; with seed
    packs also ``seeds_per_trial`` and ``packs``, the Tune trials)."""
    out = {"sweep": spec.name, "scale": spec.scale, "steps": str(spec.steps),
           "seeds": str(len(spec.seed_list)), "trials": str(len(spec.points())),
           "methods": ",".join(spec.methods), "eval_interval": str(spec.eval_interval)}
    if pack_size(spec) > 1:
        out |= {"seeds_per_trial": str(pack_size(spec)), "packs": str(len(packs(spec)))}
    return out


def parent_tags(spec: SweepSpec) -> dict[str, str]:
    """The MLflow tags of the sweep's parent run; ``tte.plot``: how ``tte plot`` groups it."""
    plot = {"panels": spec.plot.panels, "lines": spec.plot.lines, "labels": spec.plot.labels,
            "threshold": spec.threshold, "method_labels": methods.labels()}
    return {"tte.sweep": spec.name, "tte.scale": spec.scale, "tte.plot": json.dumps(plot),
            "description": spec.description or describe(spec)}
