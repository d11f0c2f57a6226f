"""Expert calls under a time budget, their answers checked: :class:`GuardedExpert`.

The skip env asks its expert through one ``GuardedExpert``: ``act(obs)`` returns a finite
action of the env's action shape, or None, a *fallback* (the skip ends there: j = 1 from
that state on), counted by reason:

- ``unavailable``: the expert raised :class:`~tte.experts.ExpertUnavailable` (a service down);
- ``timeout``: no answer within the budget ``timeout_s`` (or a late call still running);
- ``error``: any other exception (its first traceback is printed once);
- ``invalid``: an answer that is not finite or not of the action's shape (the first is
  printed once, with the offending value).

Errors and invalid answers are the expert's own failures: when more of them than
``failure_fraction × window`` fall in the last ``window`` calls, ``act`` raises
:class:`~tte.algorithms.faults.ExpertFailed` (one line naming the expert and the last
failure), which stops the trial.  Timeouts and an unavailable service are ridden out.

The budget: an in-process expert runs in a worker thread of its own and the caller waits at
most ``timeout_s``.  A call past it is abandoned (its late answer is discarded, its duration
still counts in the latency) and, until it returns, calls fall back at once, so the expert
is never used by two threads.  An expert that bounds its own calls (``enforces_timeout``:
the expert service's client, whose ``ray.get`` times out) is called inline, with its
``timeout_s`` as the budget.  ``timeout_s = inf``: inline, without a budget.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
import traceback
from collections import deque
from typing import Any

import numpy as np

from tte.algorithms.faults import ExpertFailed, one_line, show
from tte.experts.base import ExpertUnavailable, act_batch

REASONS = ("unavailable", "timeout", "error", "invalid")
DEFAULT_TIMEOUT_S = 1.0  # the budget of an expert that states none
_OK, _FALLBACK, _FAILURE = 0, 1, 2  # outcome of a call, in the recent window


def expert_name(expert: Any) -> str:
    """The expert's ``name``, else its class name."""
    return str(getattr(expert, "name", None) or type(expert).__name__)


def budget_of(expert: Any, requested: float | None) -> float:
    """The time budget of one call, s: ``requested``, else the expert's own ``timeout_s``
    (the service client's), else :data:`DEFAULT_TIMEOUT_S`."""
    if requested is not None:
        return float(requested)
    own = getattr(expert, "timeout_s", None)
    if isinstance(own, int | float) and not isinstance(own, bool) and own > 0:
        return float(own)
    return DEFAULT_TIMEOUT_S


def check_action(answer: Any, shape: tuple[int, ...]) -> tuple[np.ndarray | None, str]:
    """``(action float32 [shape], "")`` or ``(None, what is wrong with the answer)``; an
    answer of the right size in another shape (``[[a]]`` for ``[a]``) is reshaped."""
    try:
        a = np.asarray(answer, dtype=np.float32)
    except (TypeError, ValueError):
        return None, f"answered {type(answer).__name__} {str(answer)[:40]!r}, not an action"
    if a.shape != shape:
        if a.size != math.prod(shape):
            return None, f"answered an action of shape {a.shape}, expected {shape}: {show(a)}"
        a = a.reshape(shape)
    if not np.isfinite(a).all():
        return None, f"answered a non-finite action {show(a)}"
    return a, ""


class _Worker:
    """One daemon thread that runs one expert's calls; the caller waits a bounded time."""

    def __init__(self, name: str) -> None:
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._replies: queue.SimpleQueue = queue.SimpleQueue()
        self.busy = False  # a call is running (possibly one the caller gave up on)
        threading.Thread(target=self._loop, name=f"expert-{name}", daemon=True).start()

    def _loop(self) -> None:
        while (item := self._requests.get()) is not None:
            fn, arg = item
            t0 = time.perf_counter()
            try:
                out, exc = fn(arg), None
            except BaseException as e:  # noqa: BLE001 - handed to the caller
                out, exc = None, e
            self._replies.put((out, exc, time.perf_counter() - t0))

    def call(self, fn: Any, arg: Any, timeout_s: float) -> tuple[Any, BaseException | None, float]:
        """``(answer, exception, duration s)`` of ``fn(arg)``; ``TimeoutError`` after
        ``timeout_s`` (the call goes on: ``busy`` until :meth:`late` collects it)."""
        self._requests.put((fn, arg))
        self.busy = True
        try:
            reply = self._replies.get(timeout=timeout_s)
        except queue.Empty:
            raise TimeoutError from None
        self.busy = False
        return reply

    def late(self) -> float | None:
        """The duration (s) of an abandoned call that has returned since (freeing the
        worker), else None."""
        if not self.busy:
            return None
        try:
            _, _, dt = self._replies.get_nowait()
        except queue.Empty:
            return None
        self.busy = False
        return dt

    def stop(self) -> None:
        self._requests.put(None)


class GuardedExpert:
    """``expert`` behind a time budget and an answer check (see the module docstring).

    Args:
        expert: an object with ``act(obs)`` answering in the env's own action space.
        shape: the action's shape.
        timeout_s: the budget of one call, s (None: :func:`budget_of`; inf: none).
        failure_fraction: errors and invalid answers tolerated among the last ``window``
            calls (1: never stop).
        window: calls the failure fraction, fallback rate and median latency look back on.
    """

    def __init__(self, expert: Any, shape: tuple[int, ...], *, timeout_s: float | None = None,
                 failure_fraction: float = 0.05, window: int = 1000) -> None:
        self.expert = expert
        self.name = expert_name(expert)
        self.shape = tuple(shape)
        self.timeout_s = budget_of(expert, timeout_s)
        self.failure_fraction = float(failure_fraction)
        self.window = int(window)
        own = bool(getattr(expert, "enforces_timeout", False))
        if own and timeout_s is not None:
            expert.timeout_s = self.timeout_s
        self._inline = own or math.isinf(self.timeout_s)
        self._worker: _Worker | None = None
        self.counts = dict.fromkeys(REASONS, 0)  # lifetime fallbacks by reason
        self.total = 0  # lifetime fallbacks
        self._outcomes: deque[int] = deque(maxlen=self.window)
        self._recent = [0, 0, 0]  # outcomes in the window, by kind
        self._latency_s: deque[float] = deque(maxlen=self.window)
        self._warned: set[str] = set()

    # -- calls ---------------------------------------------------------------------
    def act(self, obs: np.ndarray) -> np.ndarray | None:
        """The expert's action ``[shape]`` (env units) for ``obs``, or None (a fallback)."""
        answer, exc, timed_out, _ = self._call(self.expert.act, obs)
        return self.settle(answer, exc, timed_out)

    def call_batch(self, obs: np.ndarray) -> tuple[Any, BaseException | None, bool, float | None]:
        """One call for the rows ``obs [N, obs_dim]`` under this guard's budget, neither
        checked nor counted: ``(answers [N, ...], exception, timed out, duration s or
        None)``.  ``act_batch`` for N > 1, ``act`` for one row (the call an env alone
        makes).  Each row is then settled by the guard of the env that asked it
        (:meth:`settle`)."""
        obs = np.asarray(obs)
        if len(obs) == 1:
            answer, exc, timed_out, dt = self._call(self.expert.act, obs[0], record=False)
            return [answer], exc, timed_out, dt
        return self._call(self._batch, obs, record=False)

    def _batch(self, obs: np.ndarray) -> Any:
        return act_batch(self.expert, obs)

    def settle(self, answer: Any, exc: BaseException | None, timed_out: bool,
               latency_s: float | None = None) -> np.ndarray | None:
        """The checked action of one call's outcome, or None: a fallback, counted by reason
        (what :meth:`act` does with its own call's outcome).  ``latency_s``: the duration of
        a call made elsewhere (a batch :meth:`call_batch`), added to this guard's latency."""
        if latency_s is not None:
            self._latency_s.append(latency_s)
        if timed_out:
            reason = "timeout"
            detail = f"gave no answer within {self.timeout_s:g} s (expert_timeout_s)"
        elif exc is None:
            action, detail = check_action(answer, self.shape)
            if action is not None:
                self._record(_OK)
                return action
            reason = "invalid"
        elif isinstance(exc, Exception):
            reason = "unavailable" if isinstance(exc, ExpertUnavailable) else "error"
            detail = f"raised {one_line(exc)}"
        else:
            raise exc  # KeyboardInterrupt, SystemExit: not the expert's answer
        self._fallback(reason, detail, exc)
        return None

    def _call(self, fn: Any, obs: np.ndarray, record: bool = True
              ) -> tuple[Any, BaseException | None, bool, float | None]:
        """``(answer, exception, timed out, duration s or None)`` of ``fn(obs)``; the
        duration joins the latency window when ``record``."""
        if self._inline:
            t0 = time.perf_counter()
            try:
                return fn(obs), None, False, time.perf_counter() - t0
            except BaseException as e:  # noqa: BLE001 - classified by settle()
                return None, e, False, time.perf_counter() - t0
            finally:
                if record:
                    self._latency_s.append(time.perf_counter() - t0)
        worker = self._worker or self._start()
        if (late := worker.late()) is not None:
            self._latency_s.append(late)
        if worker.busy:  # still answering a call given up on: fall back at once
            return None, None, True, None
        try:
            answer, exc, dt = worker.call(fn, obs, self.timeout_s)
        except TimeoutError:
            return None, None, True, None
        if record:
            self._latency_s.append(dt)
        return answer, exc, False, dt

    def _start(self) -> _Worker:
        self._worker = _Worker(self.name)
        return self._worker

    def reset(self, expert: bool = True) -> None:
        """The expert's ``reset()`` (if it has one, and ``expert``), here, unless a late call
        still runs."""
        if self._worker is not None and (late := self._worker.late()) is not None:
            self._latency_s.append(late)
        fn = getattr(self.expert, "reset", None)
        if expert and fn is not None and not (self._worker is not None and self._worker.busy):
            fn()

    def close(self) -> None:
        """Stop the worker thread (a late call finishes on its own)."""
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    # -- counting ------------------------------------------------------------------
    def _record(self, outcome: int) -> None:
        if len(self._outcomes) == self.window:
            self._recent[self._outcomes[0]] -= 1
        self._outcomes.append(outcome)
        self._recent[outcome] += 1

    def _fallback(self, reason: str, detail: str, exc: BaseException | None) -> None:
        self.counts[reason] += 1
        self.total += 1
        failure = reason in ("error", "invalid")
        self._record(_FAILURE if failure else _FALLBACK)
        if reason not in self._warned:
            self._warned.add(reason)
            trace = "".join(traceback.format_exception(exc)) if reason == "error" else ""
            print(f"[tte] warning: expert {self.name!r} {detail}; the skip falls back to "
                  f"j = 1 (the first {reason} fallback: the others are only counted)\n{trace}",
                  end="", file=sys.stderr, flush=True)
        if failure and self._recent[_FAILURE] > self.failure_fraction * self.window:
            raise ExpertFailed(
                f"expert {self.name!r} failed {self._recent[_FAILURE]} of its last "
                f"{len(self._outcomes)} calls, more than expert_failure_fraction = "
                f"{self.failure_fraction:g} of {self.window}; the last one {detail}")

    def stats(self) -> dict[str, float]:
        """``latency_ms``: median duration of the last calls (NaN: none yet);
        ``fallback_rate``: the fraction of the last ``window`` calls that fell back."""
        n = len(self._outcomes)
        latency = float(np.median(self._latency_s)) * 1e3 if self._latency_s else math.nan
        return {"latency_ms": latency,
                "fallback_rate": (n - self._recent[_OK]) / n if n else math.nan}
