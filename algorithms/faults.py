"""The faults that stop a trial: a non-finite env, a diverged learner, a failing expert.

Each is a :class:`TrialFault`, whose message is one line that names what failed and where.
A fault comes from the trial's own env, expert or settings, so a retry from the last
checkpoint would repeat it: the Tune trainable does not retry one
(:mod:`tte.platform.run.trainables`).  Pure: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class TrialFault(RuntimeError):
    """A fault of the trial's own env, expert or learner; its message is one line."""


class NonFiniteEnvError(TrialFault):
    """The env returned a non-finite observation or reward."""


class NonFiniteLossError(TrialFault):
    """A learner loss became non-finite (training diverged)."""


class ExpertFailed(TrialFault):
    """The expert failed (raised, or answered no valid action) on more than its allowed
    share of recent calls."""


def env_label(env: Any) -> str:
    """A gymnasium env's id (``Pendulum-v1``), else its class name."""
    spec = getattr(env, "spec", None)
    return str(getattr(spec, "id", None) or type(getattr(env, "unwrapped", env)).__name__)


def show(value: Any) -> str:
    """A short text of an observation, action or reward (4 significant digits)."""
    arr = np.asarray(value, dtype=np.float64)
    return np.array2string(arr, precision=4, threshold=8) if arr.ndim else f"{float(arr):.4g}"


def is_finite(value: Any) -> bool:
    """Every entry of ``value`` (an array or a number) is finite."""
    return bool(np.isfinite(value).all())


def one_line(exc: BaseException | None) -> str:
    """What a failed trial reports: a :class:`TrialFault`'s message, else the exception's
    type and its message's last line.  Looks inside Ray's wrappers (their ``cause``: a
    ``RayTaskError(NonFiniteEnvError)`` is a ``TrialFault`` whose text is a traceback)."""
    for _ in range(5):
        cause = getattr(exc, "cause", None)
        if not isinstance(cause, BaseException) or cause is exc:
            break
        exc = cause
    if exc is None:
        return "unknown error"
    if isinstance(exc, TrialFault):
        return str(exc)
    lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
    return f"{type(exc).__name__}: {lines[-1].strip()}" if lines else type(exc).__name__
