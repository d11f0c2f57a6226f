"""Named sweeps of the paper and a plug-in API for your own env and expert (``tte.sweeps``).

Built-in sweeps are YAML files next to this module (``cartpole``, ``lunarlander``,
``beta``, ``half``); each defines a grid (method × expert × env × β schedule) and scales
(``paper``: the paper's step budgets and 10 seeds; ``smoke``: 2 seeds, a few thousand
steps).

    import tte.sweeps
    tte.sweeps.run("cartpole", scale="smoke")              # Tune + MLflow
    tte.sweeps.run("cartpole", scale="smoke", resume=True)  # continue an interrupted one

Your own env and expert::

    tte.sweeps.run_custom(
        name="my-pendulum",
        env="Pendulum-v1",                  # gym id, or a picklable factory(env_config) -> Env
        expert=MyExpert(),                  # an object with act(obs), or a zero-arg factory
        methods=["ours", "td3"], seeds=3, steps=20_000)

Both return the path of the Tune experiment; ``tte plot <name>`` draws it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from tte.algorithms.defaults import TABLE2
from tte.algorithms.methods import CUSTOM_DEFAULT
from tte.sweeps.definitions import load, names, scales
from tte.sweeps.spec import PlotSpec, SweepError, SweepSpec, TrialPoint


def custom(name: str, env: Any | Sequence[Any], expert: Any | Sequence[Any] | None = None,
           methods: Sequence[str] = CUSTOM_DEFAULT, seeds: int | Sequence[int] = 3,
           steps: int = 50_000, **kwargs: Any) -> SweepSpec:
    """A :class:`SweepSpec` for your own env(s) and expert(s) (see ``tte.sweeps.run_custom``)."""
    envs = list(env) if isinstance(env, list | tuple) else [env]
    if expert is None:
        experts: list[Any] = []
    else:
        experts = list(expert) if isinstance(expert, list | tuple) else [expert]
    if not isinstance(methods, list | tuple):
        raise SweepError(f"sweep {name!r}: methods must be a list, got {methods!r}")
    kwargs.setdefault("eval_interval", max(1, min(TABLE2.eval_interval, steps // 10)))
    return SweepSpec(name=name, methods=list(methods), envs=envs, experts=experts,
                     seeds=list(seeds) if isinstance(seeds, list | tuple) else seeds,
                     steps=steps, **kwargs)


def run(name: str | SweepSpec, scale: str = "smoke", seeds: int | None = None,
        steps: int | None = None, resume: bool = False, seeds_per_trial: int | None = None,
        **runner_kwargs: Any) -> Path:
    """Run (or with ``resume=True`` continue) a named sweep or a :class:`SweepSpec`.

    ``seeds`` (a count), ``steps`` (real env steps per trial) and ``seeds_per_trial``
    (seeds trained together in one trial, :mod:`tte.sweeps.packs`) override the scale.
    ``runner_kwargs`` go to :func:`tte.platform.run.runner.run_sweep` (``max_concurrent``,
    ``dashboard``, ``trainable``, ...).  Returns the Tune experiment directory.
    """
    spec = name if isinstance(name, SweepSpec) else load(name, scale, seeds=seeds, steps=steps)
    if isinstance(name, SweepSpec):
        spec = spec.with_overrides(seeds=seeds, steps=steps)
    if seeds_per_trial is not None:
        spec = replace(spec, seeds_per_trial=seeds_per_trial)  # replace() validates it
    from tte.platform.run.runner import run_sweep

    return run_sweep(spec, resume=resume, **runner_kwargs)


def run_custom(env: Any, expert: Any = None, methods: Sequence[str] = CUSTOM_DEFAULT,
               seeds: int | Sequence[int] = 3, steps: int = 50_000, name: str = "custom",
               resume: bool = False, runner_kwargs: dict[str, Any] | None = None,
               **spec_kwargs: Any) -> Path:
    """Sweep ``methods`` on your own ``env`` with your own ``expert``.

    ``env``: a gymnasium id, a short name or a picklable ``factory(env_config) -> gym.Env``
    (a list sweeps several).  ``expert``: a registered name, an object with ``act(obs)``
    (and optionally ``act_batch``; picklable: it is shipped to every trial) or a picklable
    zero-arg factory (built inside each trial; a list sweeps several).  Actions are in the
    env's action space.  ``spec_kwargs`` set any :class:`SweepSpec` field (``eval_interval``,
    ``beta_schedules``, ``threshold``, ``overrides``...).  Returns the experiment directory.
    """
    spec = custom(name, env, expert, methods=methods, seeds=seeds, steps=steps, **spec_kwargs)
    from tte.platform.run.runner import run_sweep

    kwargs = {"resume_hint": f"the same run_custom(..., name={name!r}) with resume=True",
              **(runner_kwargs or {})}
    return run_sweep(spec, resume=resume, **kwargs)


__all__ = [
    "PlotSpec",
    "SweepError",
    "SweepSpec",
    "TrialPoint",
    "custom",
    "load",
    "names",
    "run",
    "run_custom",
    "scales",
]
