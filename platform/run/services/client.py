"""The client side of an expert service: :class:`ExpertClient` follows the expert
protocol and turns every failure into :class:`tte.experts.ExpertUnavailable`;
:class:`ServiceExpertFactory` builds one inside each env runner.

Client counters are cumulative and are reported to the service every
``report_interval_s``, so they survive its restarts.
"""

from __future__ import annotations

import os
import time
import uuid
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import ray
from ray.exceptions import GetTimeoutError, RayActorError

from tte.experts import ExpertUnavailable
from tte.platform.run.services.actor import SAMPLE_WINDOW, percentiles
from tte.platform.run.services.pool import resolve_service

_CLIENT_WINDOW = 256  # round-trip samples a client reports


class ExpertClient:
    """The expert protocol, answered by a named service (resolved lazily, in this process).

    Every failure raises :class:`ExpertUnavailable` (and is counted by reason): no answer
    within ``timeout_s`` (``"timeout"``), a dead or restarting replica (``"unavailable"``),
    no such service (``"missing"``).  After a failure the handles are dropped (re-resolved
    on the next call) and, for ``retry_after_s``, calls fail at once (``"backoff"``) rather
    than each waiting ``timeout_s`` on a restarting service.  Replicas are used round-robin;
    ``act_batch`` splits its rows over the replicas of a pool.

    It bounds its own calls (``enforces_timeout``): the skip env's
    :class:`~tte.algorithms.expert_calls.GuardedExpert` calls it inline and sets
    ``timeout_s`` to the trial's ``expert_timeout_s`` when one is given.
    """

    enforces_timeout = True
    shareable = True  # one client can serve a pack: every member's answer comes from the service

    def __init__(self, service: str, *, namespace: str = "tte", timeout_s: float = 1.0,
                 retry_after_s: float = 0.25, report_interval_s: float = 5.0) -> None:
        self.name = service
        self.namespace = namespace
        self.timeout_s = float(timeout_s)
        self.retry_after_s = float(retry_after_s)
        self.report_interval_s = float(report_interval_s)
        self.client_id = f"{uuid.uuid4().hex[:12]}-{os.getpid()}"
        self._handles: list[Any] | None = None
        self._next = 0
        self._blocked_until = 0.0
        self._last_report = time.perf_counter()
        self.calls = 0  # attempted act/act_batch calls
        self.fallbacks = 0  # of which raised ExpertUnavailable
        self.fallback_reasons: dict[str, int] = {}
        self._rtt_ms: deque[float] = deque(maxlen=SAMPLE_WINDOW)

    # ---- expert protocol
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action ``[act_dim]`` for one observation ``[obs_dim]``."""
        return self._call("act", np.asarray(obs))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``[N, act_dim]`` for observations ``[N, obs_dim]`` (split over replicas)."""
        return self._call("act_batch", np.asarray(obs))

    def reset(self) -> None:
        """Nothing per-episode lives in the client."""

    # ---- internals
    def _fail(self, reason: str, msg: str, service_down: bool = True) -> ExpertUnavailable:
        self.fallbacks += 1
        self.fallback_reasons[reason] = self.fallback_reasons.get(reason, 0) + 1
        if service_down:  # re-resolve on the next call, after the back-off
            self._handles = None
            self._blocked_until = time.perf_counter() + self.retry_after_s
        return ExpertUnavailable(f"expert service {self.name!r} ({self.namespace}): {msg}")

    def _call(self, method: str, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        t0 = time.perf_counter()
        if t0 < self._blocked_until:
            raise self._fail("backoff", "backing off after a failure", service_down=False)
        if self._handles is None:
            if not ray.is_initialized():
                raise RuntimeError("ExpertClient needs Ray initialised in this process")
            try:
                self._handles = resolve_service(self.name, self.namespace)
            except ValueError:
                raise self._fail("missing", "no such actor") from None
            self._next = int.from_bytes(os.urandom(2), "little") % len(self._handles)
        handles = self._handles
        if method == "act_batch" and len(handles) > 1 and len(obs) > 1:
            chunks = np.array_split(obs, min(len(handles), len(obs)))
            refs = [self._pick(handles).act_batch.remote(c) for c in chunks]
        else:
            refs = [getattr(self._pick(handles), method).remote(obs)]
        try:
            outs = ray.get(refs, timeout=self.timeout_s)
        except GetTimeoutError:
            for ref in refs:
                try:
                    ray.cancel(ref)  # don't let a stale request cost a solve later
                except Exception:  # noqa: BLE001 - best effort
                    pass
            raise self._fail("timeout", f"no answer within {self.timeout_s} s") from None
        except RayActorError as exc:
            raise self._fail("unavailable", type(exc).__name__) from None
        except ExpertUnavailable as exc:  # the hosted expert itself gave up
            raise self._fail("expert", str(exc), service_down=False) from None
        out = outs[0] if len(outs) == 1 else np.concatenate(outs)
        t1 = time.perf_counter()
        self._rtt_ms.append((t1 - t0) * 1e3)
        if t1 - self._last_report >= self.report_interval_s:
            self.report()
        return out

    def _pick(self, handles: list[Any]) -> Any:
        h = handles[self._next % len(handles)]
        self._next += 1
        return h

    def stats(self) -> dict[str, Any]:
        """Cumulative counters of this client and its recent round trips (ms)."""
        return {"client_id": self.client_id, "pid": os.getpid(), "calls": self.calls,
                "fallbacks": self.fallbacks, "fallback_reasons": dict(self.fallback_reasons),
                "rtt_ms": percentiles(self._rtt_ms),
                "rtt_samples": list(self._rtt_ms)[-_CLIENT_WINDOW:]}

    def report(self) -> None:
        """Send :meth:`stats` to the service now (fire-and-forget; the sweep logs it)."""
        self._last_report = time.perf_counter()
        if self._handles is None:
            return
        stats = self.stats()
        for h in self._handles:
            try:
                h.report.remote(self.client_id, stats)
            except Exception:  # noqa: BLE001 - reporting must never fail a call
                pass

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_handles"] = None  # handles are resolved in the process that uses them
        return state


@dataclass(frozen=True)
class ServiceExpertFactory:
    """Picklable ``() -> ExpertClient``: pass it as ``expert=`` to ``build_config``.  A
    pack builds one client for all its members (``shareable``), which asks the service one
    batch per lockstep round."""

    shareable = True

    name: str
    namespace: str = "tte"
    timeout_s: float = 1.0
    retry_after_s: float = 0.25
    report_interval_s: float = 5.0

    def __call__(self) -> ExpertClient:
        return ExpertClient(self.name, namespace=self.namespace, timeout_s=self.timeout_s,
                            retry_after_s=self.retry_after_s,
                            report_interval_s=self.report_interval_s)
