"""One Tune result -> the metrics MLflow logs, stepped on **real env steps**.

The ``tte/...`` keys of the learner (docs/interfaces.md) go at ``tte/real_env_steps``,
evaluation returns at the step where the evaluation ran (``tte/eval_at_steps``), and every
evaluation of an iteration (``tte/evaluations``) at its own step.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from tte.platform.track.store import EVAL_PREFIX, EVAL_STEP_KEY, EVALUATIONS_KEY, STEP_KEY

EXTRA_KEYS = ("time_total_s", "training_iteration")  # logged besides every tte/* key


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}} -> {"a/b": 1}`` (Tune's convention)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "/"))
        else:
            out[key] = v
    return out


def finite(v: Any) -> float | None:
    """``v`` as a float if it is a finite number (not a bool), else None."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        try:
            import numpy as np

            if not isinstance(v, np.number):
                return None
        except ImportError:  # pragma: no cover
            return None
    f = float(v)
    return f if math.isfinite(f) else None


def result_metrics(flat: Mapping[str, Any], last_eval_step: int | None,
                   extra_keys: Iterable[str] = EXTRA_KEYS
                   ) -> tuple[int | None, list[tuple[str, float, int]], int | None]:
    """Turn one flattened Tune result into ``(step, [(key, value, step)], eval_step)``.

    ``step`` is ``tte/real_env_steps`` (None: the result has none, nothing is logged).
    Every finite ``tte/*`` value is logged at ``step``, except the evaluation keys
    (``tte/eval_*``): those go at ``tte/eval_at_steps`` and only when that differs from
    ``last_eval_step`` (a new evaluation).  NaN/None values are skipped.
    """
    step_v = finite(flat.get(STEP_KEY))
    if step_v is None:
        return None, [], last_eval_step
    step = int(step_v)
    out: list[tuple[str, float, int]] = []
    eval_step_v = finite(flat.get(EVAL_STEP_KEY))
    eval_step = int(eval_step_v) if eval_step_v is not None else None
    new_eval = eval_step is not None and eval_step != last_eval_step
    for key, value in flat.items():
        if not key.startswith("tte/"):
            continue
        f = finite(value)
        if f is None:
            continue
        if key.startswith(EVAL_PREFIX):
            if new_eval:
                out.append((key, f, eval_step))
        else:
            out.append((key, f, step))
    for key in extra_keys:
        f = finite(flat.get(key))
        if f is not None:
            out.append((key, f, step))
    if new_eval and any(k.startswith(EVAL_PREFIX) for k, _, _ in out):
        last_eval_step = eval_step
    # every evaluation of the iteration (the learner reports all of them, e.g. step 0 too)
    for e in flat.get(EVALUATIONS_KEY) or []:
        at = finite(e.get("eval_at_steps"))
        if at is None or any(k.startswith(EVAL_PREFIX) and s == int(at) for k, _, s in out):
            continue
        for name, value in e.items():
            f = finite(value)
            if f is not None and name != "eval_at_steps":
                out.append((f"tte/{name}", f, int(at)))
        out.append((EVAL_STEP_KEY, float(at), int(at)))
    return step, out, last_eval_step
